"""The dependency direction of docs/ARCHITECTURE.md, checked by parsing imports with ``ast``.

world -> (nothing of ours above it); env -> world; controllers -> env.sensors only (numpy);
agents -> nothing of SUMO; experiments and the ``python -m`` entry points may use everything.
"""

from __future__ import annotations

import ast
from pathlib import Path

import drl_safety

PKG = Path(drl_safety.__file__).parent
STDLIB_AND_NUMPY = {
    "numpy",
    "math",
    "dataclasses",
    "typing",
    "collections",
    "__future__",
    "drl_safety",
    "enum",
    "functools",
    "itertools",
    "os",
    "numbers",
    "bisect",
    "types",
    "tomllib",
    "pathlib",
}
#: Pure modules: numpy and the standard library only, testable on hand-built states.
LEAVES = (
    "config.py",
    "errors.py",
    "paths.py",
    "rss.py",
    "world/geometry.py",
    "world/vehicle.py",
    "env/sensors.py",
    *(
        f"controllers/{p.name}"
        for p in (PKG / "controllers").glob("*.py")
        if p.name != "ddpg_policy.py"
    ),
)


def _imports(path: Path) -> set[str]:
    """Top-level names of every absolute import of the file (``drl_safety.x.y`` kept whole)."""
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "drl_safety":
                names.update(f"drl_safety.{a.name}" for a in node.names)
            else:
                names.add(node.module)
    return names


def _roots(path: Path) -> set[str]:
    return {name.split(".")[0] for name in _imports(path)}


def _ours(path: Path) -> set[str]:
    """The drl_safety subpackage (or top-level module) of each of our imports."""
    return {".".join(n.split(".")[:2]) for n in _imports(path) if n.startswith("drl_safety.")}


def test_only_sim_imports_libsumo() -> None:
    users = sorted(
        str(p.relative_to(PKG)) for p in PKG.rglob("*.py") if {"libsumo", "traci"} & _roots(p)
    )
    assert users == ["world/gui.py", "world/sim.py"]


def test_only_the_gui_runner_uses_traci() -> None:
    """libsumo has no GUI: world/gui.py alone drives SUMO through TraCI (for sumo-gui)."""
    users = sorted(str(p.relative_to(PKG)) for p in PKG.rglob("*.py") if "traci" in _roots(p))
    assert users == ["world/gui.py"]
    assert "libsumo" not in _roots(PKG / "world" / "gui.py")


def test_leaves_import_only_numpy_and_stdlib() -> None:
    assert "env/sensors.py" in LEAVES and "controllers/apf.py" in LEAVES
    for leaf in LEAVES:
        extra = _roots(PKG / leaf) - STDLIB_AND_NUMPY
        assert not extra, f"{leaf} imports {extra}"


def test_world_does_not_look_up() -> None:
    for p in (PKG / "world").rglob("*.py"):
        above = _ours(p) & {
            "drl_safety.env",
            "drl_safety.controllers",
            "drl_safety.agents",
            "drl_safety.experiments",
        }
        assert not above, f"world/{p.name} imports {above}"
        assert "gymnasium" not in _roots(p), p.name


def test_env_uses_only_the_world() -> None:
    for p in (PKG / "env").rglob("*.py"):
        above = _ours(p) & {"drl_safety.controllers", "drl_safety.agents", "drl_safety.experiments"}
        assert not above, f"env/{p.name} imports {above}"


def test_controllers_see_observations_not_sumo() -> None:
    for p in (PKG / "controllers").rglob("*.py"):
        bad = _roots(p) & {"libsumo", "sumolib", "traci", "shapely", "gymnasium"}
        assert not bad, f"controllers/{p.name} imports {bad}"
        ours = {n for n in _imports(p) if n.startswith("drl_safety.")}
        allowed = (
            "drl_safety.controllers",
            "drl_safety.errors",
            "drl_safety.config",
            "drl_safety.paths",
            "drl_safety.env.sensors",
            "drl_safety.io",
            "drl_safety.rss",
            "drl_safety.world.geometry",  # pure numpy rectangles (checked below)
        )
        assert all(n.startswith(allowed) for n in ours), f"controllers/{p.name} imports {ours}"
    geometry = PKG / "world" / "geometry.py"
    assert _roots(geometry) <= {"__future__", "bisect", "math", "numpy"}, _roots(geometry)
    assert not _ours(geometry)


def test_agents_know_nothing_of_sumo() -> None:
    for p in (PKG / "agents").rglob("*.py"):
        bad = _roots(p) & {"libsumo", "sumolib", "traci", "shapely"}
        assert not bad, f"{p.name} imports {bad}"
        above = _ours(p) & {"drl_safety.world", "drl_safety.env", "drl_safety.experiments"}
        assert not above, f"agents/{p.name} imports {above}"


def test_no_flat_modules_left_behind() -> None:
    """Besides the subpackages, the top level holds entry points and the shared basics only."""
    top = sorted(p.name for p in PKG.glob("*.py"))
    assert top == sorted(
        [
            "__init__.py",
            "__main__.py",
            "analyze.py",
            "batch.py",
            "config.py",
            "errors.py",
            "evaluate.py",
            "figure6.py",
            "goal.py",
            "io.py",
            "paths.py",
            "rss.py",
            "train.py",
        ]
    )
