"""A controller that always returns the same action: a baseline and a stand-in learning part."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from drl_safety.controllers.base import make_action


class ConstantController:
    """Always returns ``(steering, acceleration)``, each finite and in [-1, 1]."""

    def __init__(self, steering: float = 0.0, acceleration: float = 0.0, name: str = "constant"):
        """Fix the action; out-of-range or non-finite values raise ValueError."""
        for label, value in (("steering", steering), ("acceleration", acceleration)):
            if not (math.isfinite(value) and -1.0 <= value <= 1.0):
                raise ValueError(f"ConstantController {label} must be in [-1, 1], got {value!r}")
        self.name = name
        self._action = make_action(steering, acceleration)

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset."""

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """The fixed action (a fresh (2,) float32 array, safe to modify)."""
        return self._action.copy()
