"""The next traffic light on the ego's route: its observation keys and red-light entries.

:class:`drl_safety.world.sim.Sim` reads SUMO's view of the ego's next signals
(``vehicle.getNextTLS``: distance from the front bumper to each stop line, and the state of the
link the ego's route uses); this module turns the nearest one within
:data:`~drl_safety.env.sensors.SIGNAL_RANGE_M` into the ``signalDistance`` / ``signalState``
keys and detects red-light entries.

SUMO's link states map to :data:`~drl_safety.env.sensors.SIGNAL_STATES` as follows: ``r``
(red) and ``u`` (red-amber, before green) are red; ``y``/``Y`` are amber; ``G``/``g``
(green), ``s`` (green after a stop, as a right turn on red) and ``o``/``O`` (signal off) are
green, i.e. no signal asks the car to stop.

A **red-light entry** is a step in which the ego's front bumper crosses a stop line whose
state was red when the step began (the state the controller saw): the signal the ego
approached at the previous step, within the distance it could cover in the step (its speed
times the step, plus :data:`CROSSING_TOLERANCE_M`), is no longer ahead of it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from drl_safety.env.sensors import SIGNAL_RANGE_M, SIGNAL_STATES

#: SUMO's link-state characters and the state they count as.
_STATE_OF_CHAR = {
    "r": "red",
    "u": "red",
    "y": "amber",
    "Y": "amber",
    "G": "green",
    "g": "green",
    "s": "green",
    "o": "green",
    "O": "green",
}
#: Slack [m] on the distance the ego may cover in a step when a stop line disappears from
#: ahead of it (SUMO maps our placed ego onto its lane with centimetre noise).
CROSSING_TOLERANCE_M = 2.0


def signal_state(sumo_char: str) -> str:
    """One of SIGNAL_STATES for a SUMO link-state character (module docstring)."""
    try:
        return _STATE_OF_CHAR[sumo_char]
    except KeyError:
        raise ValueError(f"unknown SUMO signal state {sumo_char!r}") from None


@dataclass(frozen=True, slots=True)
class SignalAhead:
    """The next signal on the ego's route: stop-line distance from the front bumper [m],
    state (one of SIGNAL_STATES), the traffic light's id and the link index."""

    distance_m: float
    state: str
    tls_id: str
    link_index: int

    @classmethod
    def from_sumo(cls, tls_id: str, link_index: int, distance_m: float, char: str) -> SignalAhead:
        """From one entry of SUMO's ``getNextTLS``."""
        return cls(float(distance_m), signal_state(char), str(tls_id), int(link_index))


def nearest_signal(
    entries: Iterable[tuple[str, int, float, str]], range_m: float = SIGNAL_RANGE_M
) -> SignalAhead | None:
    """The first signal ahead (distance >= 0) within ``range_m`` of SUMO's ``getNextTLS``
    entries (nearest first: ``(tls id, link index, distance, state char)``), or None."""
    for tls_id, index, dist, char in entries:
        if dist > range_m:
            return None
        if dist >= 0.0:
            return SignalAhead.from_sumo(tls_id, index, dist, char)
    return None


def signal_obs(
    sig: SignalAhead | None, range_m: float = SIGNAL_RANGE_M
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """The ``signalDistance`` (1,) and ``signalState`` (3,) keys: ``range_m`` and zeros with no
    signal within ``range_m``."""
    state = np.zeros(len(SIGNAL_STATES), np.float32)
    if sig is None or sig.distance_m > range_m:
        return np.array([range_m], np.float32), state
    state[SIGNAL_STATES.index(sig.state)] = 1.0
    return np.array([max(sig.distance_m, 0.0)], np.float32), state


class RedLightWatch:
    """Detects red-light entries step by step (module docstring)."""

    def __init__(self) -> None:
        self._prev: SignalAhead | None = None

    def reset(self, sig: SignalAhead | None) -> None:
        """Start an episode at the reset's reading."""
        self._prev = sig

    def update(self, sig: SignalAhead | None, reach_m: float) -> bool:
        """Note this step's reading; whether the ego crossed a red stop line in the step.

        ``reach_m``: the distance the ego could have covered in the step [m] (>= 0)."""
        prev, self._prev = self._prev, sig
        if prev is None or prev.distance_m > reach_m + CROSSING_TOLERANCE_M:
            return False
        same = sig is not None and (sig.tls_id, sig.link_index) == (prev.tls_id, prev.link_index)
        return not same and prev.state == "red"
