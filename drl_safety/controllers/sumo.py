"""The ``sumo`` baselines: the ego is handed to SUMO's own car-following and lane-change models.

A reference for what SUMO's traffic itself achieves on the same scenario. The runner builds the
env with ``ego_driver="sumo"`` for it (``requires_sumo_driver``); its actions are ignored.

- ``sumo``: SUMO's driver in its own car (its vType: 2.6 m/s^2 at any speed, a point mass).
- ``sumo-ego-accel``: SUMO's driver in our car's acceleration: every step SUMO's maximum
  acceleration for the ego is what our drivetrain gives at full throttle from the ego's speed and
  gear (``EnvConfig.sumo_accel = "ego"``; at 25 m/s in top gear about 1.0 m/s^2). It separates
  what the car costs in distance from what the controller costs.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Literal

import numpy as np

#: Whose acceleration SUMO's driver has (the env's ``sumo_accel``).
SumoAccel = Literal["vtype", "ego"]


class SumoDriverController:
    """Placeholder controller whose env lets SUMO drive the ego (``sumo_accel``: whose
    acceleration SUMO's driver has)."""

    requires_sumo_driver = True

    def __init__(self, sumo_accel: SumoAccel = "vtype") -> None:
        self.sumo_accel: SumoAccel = sumo_accel
        self.name = "sumo" if sumo_accel == "vtype" else "sumo-ego-accel"

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset."""

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Zeros: the env ignores the action when SUMO drives."""
        return np.zeros(2, dtype=np.float32)
