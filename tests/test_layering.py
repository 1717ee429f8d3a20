"""The dependency direction of docs/ARCHITECTURE.md, checked by parsing imports with ast."""

from __future__ import annotations

import ast
from pathlib import Path

import drl_safety

PKG = Path(drl_safety.__file__).parent
LEAVES = (
    "geometry.py",
    "vehicle.py",
    "controllers/apf.py",
    "controllers/tracking.py",
    "controllers/blend.py",
    "controllers/base.py",
    "controllers/config.py",
)
LEAF_ALLOWED = {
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
}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_only_sim_imports_libsumo() -> None:
    users = sorted(
        str(p.relative_to(PKG)) for p in PKG.rglob("*.py") if {"libsumo", "traci"} & _imports(p)
    )
    assert users == ["sim.py"]


def test_leaves_import_only_numpy_and_stdlib() -> None:
    for leaf in LEAVES:
        extra = _imports(PKG / leaf) - LEAF_ALLOWED
        assert not extra, f"{leaf} imports {extra}"


def test_agents_know_nothing_of_sumo() -> None:
    for p in (PKG / "agents").rglob("*.py"):
        bad = _imports(p) & {"libsumo", "sumolib", "traci", "shapely"}
        assert not bad, f"{p.name} imports {bad}"
        src = p.read_text()
        assert "drl_safety.sim" not in src and "drl_safety.env" not in src, p.name
