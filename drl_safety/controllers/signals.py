"""Stopping for traffic lights, from the ``signalDistance`` / ``signalState`` observation keys.

Shared by the lane tracker (:mod:`drl_safety.controllers.tracking`) and the safety layer
(:mod:`drl_safety.controllers.shield`). Pure numpy: the signal is what the observation says
(:mod:`drl_safety.env.signals`).

The rule (:class:`SignalStop`): the car's front bumper stops ``margin_m`` before the stop line

- on **red**, always (braking as hard as it must: a red line is never crossed on purpose);
- on **amber**, when it can stop there braking at most the comfortable deceleration
  ``comfort_decel_mps2``: ``v**2 / (2 (distance - margin)) <= comfort_decel_mps2``. The
  decision is taken at the first amber step and kept while the signal stays amber (the
  required deceleration of a car that keeps going only grows, and one that stops must not turn
  back into a go because its own braking lagged);
- on **green** or with no signal ahead: nothing (the command is unchanged).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from drl_safety.env.sensors import SIGNAL_DISTANCE_KEY, SIGNAL_STATE_KEY, SIGNAL_STATES

RED, AMBER, GREEN = (SIGNAL_STATES.index(s) for s in ("red", "amber", "green"))


def read_signal(obs: Mapping[str, np.ndarray]) -> tuple[float, int] | None:
    """``(stop-line distance [m], state index into SIGNAL_STATES)`` of the signal ahead, or None
    (keys absent, as in observations built before signals, or no signal within range)."""
    if SIGNAL_STATE_KEY not in obs or SIGNAL_DISTANCE_KEY not in obs:
        return None
    state = np.asarray(obs[SIGNAL_STATE_KEY], dtype=float).ravel()
    if state.size != len(SIGNAL_STATES) or not np.any(state > 0.5):
        return None
    return float(np.asarray(obs[SIGNAL_DISTANCE_KEY]).ravel()[0]), int(np.argmax(state))


def stopping_decel(distance_m: float, speed_mps: float) -> float:
    """Constant deceleration [m/s^2] that stops a car at ``speed_mps`` within ``distance_m``
    (``inf`` where the distance is <= 0 and the car moves, 0 when it stands)."""
    v = max(speed_mps, 0.0)
    if v == 0.0:
        return 0.0
    return math.inf if distance_m <= 0.0 else v * v / (2.0 * distance_m)


class SignalStop:
    """Whether to stop for the signal ahead, and where (module docstring)."""

    def __init__(self, comfort_decel_mps2: float, margin_m: float) -> None:
        if not (math.isfinite(comfort_decel_mps2) and comfort_decel_mps2 > 0.0):
            raise ValueError(f"comfort_decel_mps2 must be > 0, got {comfort_decel_mps2!r}")
        if not (math.isfinite(margin_m) and margin_m >= 0.0):
            raise ValueError(f"margin_m must be >= 0, got {margin_m!r}")
        self.comfort_decel_mps2 = float(comfort_decel_mps2)
        self.margin_m = float(margin_m)
        self._amber_stop: bool | None = None  # the decision kept through an amber phase

    def reset(self) -> None:
        """Forget the amber decision (a new episode)."""
        self._amber_stop = None

    def stop_distance(self, obs: Mapping[str, np.ndarray], speed_mps: float) -> float | None:
        """Distance [m] from the front bumper to where the car must stand (the stop line less
        the margin; may be <= 0), or None where the signal lets it go."""
        sig = read_signal(obs)
        if sig is None or sig[1] == GREEN:
            self._amber_stop = None
            return None
        distance = sig[0] - self.margin_m
        if sig[1] == RED:
            self._amber_stop = None
            return distance
        if self._amber_stop is None:
            need = stopping_decel(distance, speed_mps)
            self._amber_stop = need <= self.comfort_decel_mps2
        return distance if self._amber_stop else None
