"""The controller interface and small helpers shared by the controllers.

A controller maps an observation dict (keys and units in docs/ARCHITECTURE.md) to an action
``np.ndarray`` of shape (2,), float32: (steering, acceleration), both in [-1, 1]; steering +1 is
full left, acceleration > 0 throttle and < 0 brake.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import numpy as np

#: Shape of an action: (steering, acceleration).
ACTION_SHAPE = (2,)


class Controller(Protocol):
    """Anything that drives the ego car from observations.

    Optional attributes a runner may look for: ``last_commands: dict[str, np.ndarray]`` (the
    blends fill it every step) and the class attribute ``requires_sumo_driver = True`` (the ego is
    then driven by SUMO itself).
    """

    name: str

    def reset(self, seed: int | None = None) -> None:
        """Start a new episode; ``seed`` seeds any internal randomness."""
        ...

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Return the action (2,) float32 (steering, acceleration) in [-1, 1] for ``obs``."""
        ...


def clip_unit(x: float) -> float:
    """Clip a scalar command to [-1, 1] (NaN passes through so that the env rejects it)."""
    return min(max(x, -1.0), 1.0)


def make_action(steering: float, acceleration: float) -> np.ndarray:
    """Pack (steering, acceleration) into a (2,) float32 action clipped to [-1, 1]."""
    return np.array([clip_unit(steering), clip_unit(acceleration)], dtype=np.float32)


def obs_scalar(obs: Mapping[str, np.ndarray], key: str) -> float:
    """Read the single value of a (1,)-shaped observation entry as a Python float."""
    return float(obs[key][0])
