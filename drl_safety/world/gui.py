"""Watching an episode live in ``sumo-gui``: the one place that drives SUMO through TraCI.

libsumo runs SUMO inside this process and has no GUI; ``sumo-gui`` is a separate program that
only TraCI (a socket) can drive. :func:`traci_backend` therefore swaps, for the duration of a
``with`` block, the SUMO API that :mod:`drl_safety.world.sim` calls (its module attribute
``libsumo``) for :class:`TraciApi`: TraCI's client, which has the same functions, with
``start`` running ``sumo-gui`` (started at once, closed at the end, ``--delay`` between steps,
the view tracking the ego). Everything else (the env, the controllers, the seeds) is
unchanged, so the episode is the same one the headless run drives.

:func:`require_display` checks first that there is a display to open a window on; without one
it raises :class:`GuiError` saying what to do instead (``--video``, or ``xvfb-run``).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import traci

from drl_safety.errors import DrlSafetyError
from drl_safety.world import sim as sim_module

#: Delay between simulation steps in the GUI [ms]: 100 ms is real time at the default step.
DEFAULT_DELAY_MS = 100


class GuiError(DrlSafetyError, RuntimeError):
    """``sumo-gui`` cannot run here (no display, no binary)."""


def display_problem(environ: dict[str, str] | None = None) -> str | None:
    """Why no window can be opened here (None: a display is configured). On Linux and other
    X11/Wayland systems a display needs ``DISPLAY`` or ``WAYLAND_DISPLAY``."""
    env = os.environ if environ is None else environ
    if sys.platform in ("win32", "darwin"):
        return None
    if env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"):
        return None
    return "neither DISPLAY nor WAYLAND_DISPLAY is set (no X11 or Wayland display)"


def require_display(environ: dict[str, str] | None = None) -> Path:
    """The ``sumo-gui`` binary, after checking that it exists and a display is there; else
    :class:`GuiError` with what to do instead."""
    problem = display_problem(environ)
    if problem is not None:
        raise GuiError(
            f"--gui needs a display for sumo-gui, and this machine has none: {problem}. Record "
            "the episode headless instead with --video out.gif (or .mp4), or run under a virtual "
            "display: xvfb-run -a python -m drl_safety.evaluate ... --gui"
        )
    binary = Path(sim_module.sumo_binary("sumo-gui"))
    if not binary.is_file():
        raise GuiError(f"--gui: no sumo-gui binary at {binary} (install eclipse-sumo)")
    return binary


class TraciApi:
    """libsumo's interface as :mod:`drl_safety.world.sim` uses it, on TraCI (module docstring).

    Attributes TraCI's module lacks at its top level (the variable constants such as
    ``VAR_POSITION``) come from ``traci.constants``.
    """

    def __init__(
        self, binary: str | os.PathLike[str], extra_args: Sequence[str], track_ego: bool
    ) -> None:
        self.binary = str(binary)
        self.extra_args = list(extra_args)
        self.track_ego = track_ego
        self._track_pending = False

    def __getattr__(self, name: str) -> Any:
        if hasattr(traci, name):
            return getattr(traci, name)
        return getattr(traci.constants, name)

    def start(self, args: Sequence[str]) -> Any:
        """Start ``binary`` with sim.py's arguments (its own binary dropped) plus the GUI's."""
        result = traci.start([self.binary, *args[1:], *self.extra_args])
        self._track_pending = self.track_ego
        return result

    def simulationStep(self) -> None:
        """One step; the first time the ego is in the simulation, the view starts tracking it."""
        traci.simulationStep()
        if self._track_pending and sim_module.EGO_ID in traci.vehicle.getIDList():
            traci.gui.trackVehicle(traci.gui.DEFAULT_VIEW, sim_module.EGO_ID)
            traci.gui.setZoom(traci.gui.DEFAULT_VIEW, 800.0)
            self._track_pending = False


def gui_args(delay_ms: int) -> list[str]:
    """sumo-gui's own options: start at once, quit at the end, ``delay_ms`` per step."""
    if delay_ms < 0:
        raise ValueError(f"--gui-delay-ms must be >= 0, got {delay_ms}")
    return ["--start", "true", "--quit-on-end", "true", "--delay", str(int(delay_ms))]


@contextmanager
def traci_backend(
    binary: str | os.PathLike[str] | None = None,
    extra_args: Sequence[str] | None = None,
    *,
    delay_ms: int = DEFAULT_DELAY_MS,
) -> Iterator[TraciApi]:
    """Within the block, :mod:`drl_safety.world.sim` drives SUMO through TraCI: ``binary``
    (None: ``sumo-gui``, after :func:`require_display`) with ``extra_args`` (None:
    :func:`gui_args` of ``delay_ms``). The GUI view tracks the ego. Restored on exit."""
    if binary is None:
        binary = require_display()
        track = True
    else:
        track = Path(binary).name.startswith("sumo-gui")
    api = TraciApi(binary, gui_args(delay_ms) if extra_args is None else extra_args, track)
    saved = sim_module.libsumo
    setattr(sim_module, "libsumo", api)  # noqa: B010 (a module attribute of another type)
    try:
        yield api
    finally:
        setattr(sim_module, "libsumo", saved)  # noqa: B010
