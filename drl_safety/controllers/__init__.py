"""Controllers: pure-numpy maps from an observation dict to a (steering, acceleration) action.

``make_controller(name, ...)`` builds one of ``CONTROLLER_NAMES``; ``controller_weights`` gives the
(alpha, beta, gamma) columns of the batch CSV. The DDPG policy loader and the SUMO driver are
imported only when a controller that needs them is built.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from drl_safety.controllers.apf import ApfController, apf_commands, apf_forces
from drl_safety.controllers.base import Controller
from drl_safety.controllers.blend import AdaptiveBlend, Blend, Weights
from drl_safety.controllers.config import (
    AdaptiveBlendConfig,
    ApfConfig,
    BlendConfig,
    TrackingConfig,
)
from drl_safety.controllers.constant import ConstantController
from drl_safety.controllers.tracking import TrackingController, tracking_commands
from drl_safety.errors import ConfigError

CONTROLLER_NAMES = ("ddpg", "apf", "tracking", "apf+tracking", "blend", "adaptive", "sumo")

#: Weights of the controllers that are one part alone.
_PART_WEIGHTS: dict[str, Weights] = {
    "ddpg": (1.0, 0.0, 0.0),
    "apf": (0.0, 1.0, 0.0),
    "tracking": (0.0, 0.0, 1.0),
}


def _load_ddpg(policy_path: str | os.PathLike[str] | None) -> Controller:
    """Load the DDPG policy; None loads the shipped default policy."""
    from drl_safety.controllers.ddpg_policy import DDPGPolicy

    policy: Controller = DDPGPolicy.load(None if policy_path is None else Path(policy_path))
    return policy


def make_controller(
    name: str,
    *,
    learning: Controller | None = None,
    policy_path: str | os.PathLike[str] | None = None,
    blend: BlendConfig | None = None,
    apf: ApfConfig | None = None,
    tracking: TrackingConfig | None = None,
    adaptive: AdaptiveBlendConfig | None = None,
) -> Controller:
    """Build the controller called ``name`` (one of CONTROLLER_NAMES).

    "ddpg" loads the policy at ``policy_path`` (None: the shipped one). "blend" and "adaptive"
    use ``learning`` as their learning part if given, else that DDPG policy; both take their
    weights from ``blend`` (adaptive: alpha_max = blend.alpha) and "adaptive" its schedule from
    ``adaptive``. "apf+tracking" uses ``blend``'s beta : gamma renormalised. Configs a controller
    does not use are ignored; None means defaults. Unknown names raise ConfigError.
    """
    if name == "ddpg":
        return _load_ddpg(policy_path)
    if name == "apf":
        return ApfController(apf)
    if name == "tracking":
        return TrackingController(tracking)
    if name == "apf+tracking":
        weights = (BlendConfig() if blend is None else blend).safety_only()
        return Blend(None, weights, apf, tracking, name="apf+tracking")
    if name == "blend":
        part = _load_ddpg(policy_path) if learning is None else learning
        return Blend(part, blend, apf, tracking, name="blend")
    if name == "adaptive":
        part = _load_ddpg(policy_path) if learning is None else learning
        return AdaptiveBlend(part, blend, adaptive, apf, tracking, name="adaptive")
    if name == "sumo":
        from drl_safety.controllers.sumo import SumoDriverController

        driver: Controller = SumoDriverController()
        return driver
    raise ConfigError(
        "make_controller",
        "controller",
        name,
        f"unknown controller; valid: {', '.join(CONTROLLER_NAMES)}",
    )


def controller_weights(controller: Controller) -> Weights:
    """(alpha, beta, gamma) of a controller for the batch CSV.

    Blends give their configured weights (the adaptive blend its far-field weights, alpha_max;
    per-step weights are in ``last_commands["weights"]``); "ddpg" (1, 0, 0), "apf" (0, 1, 0),
    "tracking" (0, 0, 1); anything else, e.g. "sumo" (SUMO's own driver, no blend of these parts),
    (nan, nan, nan).
    """
    if isinstance(controller, Blend):
        return controller.nominal_weights
    return _PART_WEIGHTS.get(controller.name, (math.nan, math.nan, math.nan))


__all__ = [
    "CONTROLLER_NAMES",
    "AdaptiveBlend",
    "AdaptiveBlendConfig",
    "ApfConfig",
    "ApfController",
    "Blend",
    "BlendConfig",
    "ConstantController",
    "Controller",
    "TrackingConfig",
    "TrackingController",
    "apf_commands",
    "apf_forces",
    "controller_weights",
    "make_controller",
    "tracking_commands",
]
