"""The road networks shipped in ``sumo_net/`` and how to find them (and netconvert).

A network is named by a builtin name (``"train_circuit"``, ...), which maps to
``sumo_net/NAME.net.xml`` in this repository, by ``"generated:SEED"``, a procedurally generated
circuit (:mod:`drl_safety.world.road_generator`, built into ``sumo_net/generated/`` on first
use), or by a path to a SUMO ``.net.xml`` file. ``sumo_net/build.py`` regenerates the builtin
networks; ``sumo_net/README.md`` describes them.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

from drl_safety.errors import NetworkError
from drl_safety.paths import NET_DIR

BUILTIN_NETS: tuple[str, ...] = (
    "train_circuit",
    "test_circuit",
    "highway",
    "straight_1lane",
    "straight_3lane",
    "circle",
    "town",
)
"""Names accepted by :func:`resolve_net`; each is ``NET_DIR / f"{name}.net.xml"``."""

_NET_SUFFIXES: tuple[str, ...] = (".net.xml", ".xml")
GENERATED_PREFIX: str = "generated:"
"""Prefix of the names of generated roads: ``"generated:123"`` is the road of seed 123."""


def resolve_net(name_or_path: str | os.PathLike[str]) -> Path:
    """Return the absolute path of a network given by builtin name, generated name or path.

    A builtin name (see :data:`BUILTIN_NETS`) gives ``NET_DIR / "NAME.net.xml"``.
    ``"generated:SEED"`` gives the generated road of that seed (an integer >= 0), built into the
    cache folder on first use (:func:`drl_safety.world.road_generator.generated_road`). Anything
    else is taken as a path (relative to the current working directory) that must name an
    existing file ending in ``.net.xml`` or ``.xml``.

    Raises:
        NetworkError: the builtin network file is missing (not built), a generated name has no
            valid seed, or the path does not exist, is not a file, or has the wrong suffix. The
            message names the given value and lists the builtin names.
    """
    text = os.fspath(name_or_path)
    builtins = ", ".join(BUILTIN_NETS) + ", generated:SEED"
    if isinstance(name_or_path, str) and text.startswith(GENERATED_PREFIX):
        from drl_safety.world import road_generator  # it builds roads with netconvert_binary

        return road_generator.generated_road(road_generator.parse_name(text))
    if isinstance(name_or_path, str) and text in BUILTIN_NETS:
        path = NET_DIR / f"{text}.net.xml"
        if not path.is_file():
            raise NetworkError(
                f"builtin network {text!r}: {path} is missing; rebuild it with "
                f"'python sumo_net/build.py {text}' (builtin networks: {builtins})"
            )
        return path
    path = Path(text)
    if not text.endswith(_NET_SUFFIXES):
        raise NetworkError(
            f"network {text!r} is neither a builtin network name ({builtins}) "
            f"nor a path ending in .net.xml or .xml"
        )
    if not path.is_file():
        raise NetworkError(
            f"network file {text!r} does not exist (resolved to {path.resolve()}); "
            f"builtin networks: {builtins}"
        )
    return path.resolve()


def netconvert_binary() -> Path:
    """Return the path of SUMO's ``netconvert`` executable.

    Looks in ``$SUMO_HOME/bin`` when ``SUMO_HOME`` is set, then in the ``bin`` folder of the
    ``eclipse-sumo`` Python package (``sumo.SUMO_HOME``), and finally on ``PATH``.

    Raises:
        NetworkError: no netconvert executable was found; the message lists the places tried.
    """
    exe = "netconvert.exe" if sys.platform == "win32" else "netconvert"
    homes: list[str] = []
    tried: list[str] = []
    env_home = os.environ.get("SUMO_HOME")
    if env_home:
        homes.append(env_home)
    try:
        import sumo  # the eclipse-sumo wheel, which ships the binaries

        homes.append(str(sumo.SUMO_HOME))
    except ImportError:
        tried.append("python package 'sumo' (eclipse-sumo): not installed")
    for home in homes:
        candidate = Path(home) / "bin" / exe
        if candidate.is_file():
            return candidate
        tried.append(str(candidate))
    on_path = shutil.which(exe)
    if on_path is not None:
        return Path(on_path)
    tried.append(f"{exe} on PATH")
    raise NetworkError("netconvert not found; tried: " + "; ".join(tried))
