"""The ``sumo`` baseline: the ego is handed to SUMO's own car-following and lane-change models.

A reference for what SUMO's traffic itself achieves on the same scenario. The runner builds the
env with ``ego_driver="sumo"`` for it (``requires_sumo_driver``); its actions are ignored.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


class SumoDriverController:
    """Placeholder controller whose env lets SUMO drive the ego."""

    name = "sumo"
    requires_sumo_driver = True

    def reset(self, seed: int | None = None) -> None:
        """Nothing to reset."""

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """Zeros: the env ignores the action when SUMO drives."""
        return np.zeros(2, dtype=np.float32)
