"""Controllers: pure-numpy maps from an observation dict to a (steering, acceleration) action.

``make_controller(name, ...)`` builds one of ``CONTROLLER_NAMES``; ``controller_weights`` gives the
(alpha, beta, gamma) columns of the batch CSV. ``X+shield`` wraps controller ``X`` in the RSS
safety layer (:mod:`drl_safety.controllers.shield`). The DDPG policy loader and the SUMO driver are
imported only when a controller that needs them is built.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from drl_safety.controllers.apf import ApfController, apf_commands, apf_forces
from drl_safety.controllers.base import Controller
from drl_safety.controllers.blend import DEFAULT_STEP_S, AdaptiveBlend, Blend, Weights
from drl_safety.controllers.config import (
    AdaptiveBlendConfig,
    ApfConfig,
    BlendConfig,
    TrackingConfig,
)
from drl_safety.controllers.constant import ConstantController
from drl_safety.controllers.safe_speed import SAFE_SPEED_SUFFIX, SumoSafeSpeedCap
from drl_safety.controllers.shield import EgoLimits, Shield, ShieldConfig, VehicleLike
from drl_safety.controllers.tracking import TrackingController, tracking_commands
from drl_safety.errors import ConfigError

BASE_CONTROLLER_NAMES = (
    "ddpg",
    "apf",
    "tracking",
    "apf+tracking",
    "blend",
    "adaptive",
    "sumo",
    "sumo-ego-accel",
)

#: Suffix of a shielded controller's name: ``blend+shield`` is ``blend`` inside the safety layer.
SHIELD_SUFFIX = "+shield"

#: Controllers the safety layer can wrap (SUMO's own driver ignores actions: nothing to shield).
SHIELDABLE = ("ddpg", "apf", "tracking", "apf+tracking", "blend", "adaptive")

CONTROLLER_NAMES = (
    *BASE_CONTROLLER_NAMES,
    *(f"{n}{SHIELD_SUFFIX}" for n in SHIELDABLE),
    *(f"{n}{SAFE_SPEED_SUFFIX}" for n in SHIELDABLE),
)

#: Weights of the controllers that are one part alone.
_PART_WEIGHTS: dict[str, Weights] = {
    "ddpg": (1.0, 0.0, 0.0),
    "apf": (0.0, 1.0, 0.0),
    "tracking": (0.0, 0.0, 1.0),
}


def _load_ddpg(
    policy_path: str | os.PathLike[str] | None, vehicle: VehicleLike | EgoLimits | None
) -> Controller:
    """Load the DDPG policy (None: the shipped default policy) for the car ``vehicle``."""
    from drl_safety.controllers.ddpg_policy import DDPGPolicy

    path = None if policy_path is None else Path(policy_path)
    policy: Controller = DDPGPolicy.load(path, vehicle=vehicle)
    return policy


def _wrapped(
    inner_name: str,
    suffix: str,
    *,
    shield: ShieldConfig | None,
    vehicle: VehicleLike | EgoLimits | None,
    track_angles_deg: Sequence[float] | None,
    step_s: float,
    **inner_kwargs: Any,
) -> Controller:
    """``inner_name`` built by :func:`make_controller`, inside the layer named by ``suffix``."""
    inner = make_controller(inner_name, step_s=step_s, vehicle=vehicle, **inner_kwargs)
    if suffix == SAFE_SPEED_SUFFIX:
        return SumoSafeSpeedCap(inner, vehicle, step_length_s=step_s)
    tracking = inner_kwargs.get("tracking")
    return Shield(
        inner,
        shield,
        vehicle,
        step_length_s=step_s,
        tracking=tracking,
        track_angles_deg=track_angles_deg,
    )


def make_controller(
    name: str,
    *,
    learning: Controller | None = None,
    policy_path: str | os.PathLike[str] | None = None,
    blend: BlendConfig | None = None,
    apf: ApfConfig | None = None,
    tracking: TrackingConfig | None = None,
    adaptive: AdaptiveBlendConfig | None = None,
    shield: ShieldConfig | None = None,
    vehicle: VehicleLike | EgoLimits | None = None,
    track_angles_deg: Sequence[float] | None = None,
    step_s: float = DEFAULT_STEP_S,
) -> Controller:
    """Build the controller called ``name`` (one of CONTROLLER_NAMES).

    "ddpg" loads the policy at ``policy_path`` (None: the shipped one). "blend" and "adaptive"
    use ``learning`` as their learning part if given, else that DDPG policy; both take their
    weights from ``blend`` (adaptive: alpha_max = blend.alpha) and "adaptive" its schedule from
    ``adaptive``, and the time between its observations from ``step_s`` (the env's step length
    [s]: pass it whenever the env's step is not the default). "apf+tracking" uses ``blend``'s
    beta : gamma renormalised. ``X+shield`` builds ``X`` and wraps it in the safety layer with
    ``shield`` (its config), ``vehicle`` (the ego's VehicleParams: its braking and grip),
    ``track_angles_deg`` (the env's rangefinder angles) and ``step_s``; ``X+sumo-safe-speed``
    caps ``X``'s acceleration by SUMO's own safe speed (the trivial layer). Configs a controller
    does not use are ignored; None means defaults. Unknown names raise ConfigError.
    """
    for suffix in (SHIELD_SUFFIX, SAFE_SPEED_SUFFIX):
        if name.endswith(suffix) and name[: -len(suffix)] in SHIELDABLE:
            return _wrapped(
                name[: -len(suffix)],
                suffix,
                learning=learning,
                policy_path=policy_path,
                blend=blend,
                apf=apf,
                tracking=tracking,
                adaptive=adaptive,
                shield=shield,
                vehicle=vehicle,
                track_angles_deg=track_angles_deg,
                step_s=step_s,
            )
    if name == "ddpg":
        return _load_ddpg(policy_path, vehicle)
    if name == "apf":
        return ApfController(apf)
    if name == "tracking":
        return TrackingController(tracking)
    if name == "apf+tracking":
        weights = (BlendConfig() if blend is None else blend).safety_only()
        return Blend(None, weights, apf, tracking, name="apf+tracking")
    if name == "blend":
        part = _load_ddpg(policy_path, vehicle) if learning is None else learning
        return Blend(part, blend, apf, tracking, name="blend")
    if name == "adaptive":
        part = _load_ddpg(policy_path, vehicle) if learning is None else learning
        return AdaptiveBlend(part, blend, adaptive, apf, tracking, name="adaptive", step_s=step_s)
    if name in ("sumo", "sumo-ego-accel"):
        from drl_safety.controllers.sumo import SumoDriverController

        driver: Controller = SumoDriverController("vtype" if name == "sumo" else "ego")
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
    (nan, nan, nan). A shielded controller reports its inner controller's weights.
    """
    if isinstance(controller, Shield | SumoSafeSpeedCap):
        return controller_weights(controller.inner)
    if isinstance(controller, Blend):
        return controller.nominal_weights
    return _PART_WEIGHTS.get(controller.name, (math.nan, math.nan, math.nan))


__all__ = [
    "BASE_CONTROLLER_NAMES",
    "CONTROLLER_NAMES",
    "SHIELD_SUFFIX",
    "AdaptiveBlend",
    "AdaptiveBlendConfig",
    "ApfConfig",
    "ApfController",
    "Blend",
    "BlendConfig",
    "ConstantController",
    "Controller",
    "Shield",
    "ShieldConfig",
    "TrackingConfig",
    "TrackingController",
    "apf_commands",
    "apf_forces",
    "controller_weights",
    "make_controller",
    "tracking_commands",
]
