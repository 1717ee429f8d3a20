"""Validated, frozen configuration of the safety-based controllers (paper Table 1 defaults).

Each config is a :class:`drl_safety.config.Config`: every field declares its unit, help text and
bounds once (:func:`drl_safety.config.param`); a bad value raises
:class:`drl_safety.errors.ConfigError` naming the source, the key and the value. ``from_dict``
builds a config from a plain mapping (a scenario TOML table such as ``[controller.apf]``) and
rejects unknown keys.
"""

from __future__ import annotations

from dataclasses import dataclass

from drl_safety.config import Config, param
from drl_safety.env.sensors import SENSOR_RANGE_M

#: Tolerance on ``alpha + beta + gamma == 1`` (paper eq 13).
WEIGHT_SUM_TOL = 1e-6


@dataclass(frozen=True)
class ApfConfig(Config):
    """Repulsive artificial potential field (paper eqs 16-19, Table 1)."""

    k_fx: float = param(
        20.0, ge=0.0, unit="command m^eta", help="steering gain on the lateral force (Table 1: 20)"
    )
    k_fy: float = param(
        10.0,
        ge=0.0,
        unit="command m^eta",
        help="acceleration gain on the longitudinal force (Table 1: 10)",
    )
    eta: float = param(1.5, gt=0.0, help="distance exponent of the repulsion (Table 1: 1.5)")
    d_min_m: float = param(
        1.0, gt=0.0, unit="m", help="distances are clamped to at least this (finite force)"
    )
    active_range_m: float = param(
        SENSOR_RANGE_M,
        le=SENSOR_RANGE_M,
        unit="m",
        help="sectors reading >= this contribute nothing; > d_min_m and at most the sensor"
        " range, so that the 'no opponent' reading never counts as an opponent",
    )

    def check(self) -> None:
        """active_range_m must exceed d_min_m."""
        if not self.active_range_m > self.d_min_m:
            raise self.fail("active_range_m", f"must be > d_min_m = {self.d_min_m:g} m")


@dataclass(frozen=True)
class TrackingConfig(Config):
    """Lane-centre path tracking (paper eq 20, Table 1) plus the speed rule for tau_p."""

    eta_1: float = param(3.18, ge=0.0, unit="command/rad", help="heading-error gain (Table 1)")
    eta_2: float = param(
        2.0, ge=0.0, unit="command", help="lateral-error gain per unit of e (Table 1: 2)"
    )
    e_scale_m: float = param(
        7.0,
        gt=0.0,
        unit="m",
        help="reference half-width: e = -laneOffset / e_scale_m (see tracking.py for why 7)",
    )
    k_v: float = param(
        2.0, gt=0.0, help="speed-error gain: tau_p = k_v (v_target - v) / max(v_target, 1 m/s)"
    )
    target_speed_factor: float = param(
        1.0, gt=0.0, help="v_target = factor * lane speed limit (if target_speed_mps is unset)"
    )
    target_speed_mps: float | None = param(
        None, gt=0.0, unit="m/s", help="fixed target speed; none: use the lane speed limit"
    )
    slow_steer_threshold: float = param(
        0.5, gt=0.0, unit="command", help="|delta_p| (unclipped) above this lowers the target"
    )
    slow_factor: float = param(
        0.6, gt=0.0, le=1.0, help="target-speed multiplier while steering hard"
    )
    signal_decel_mps2: float = param(
        4.5,
        gt=0.0,
        unit="m/s^2",
        help="comfortable deceleration for traffic lights: on amber the tracker stops only if "
        "it can stop braking at most this (SUMO's passenger decel; half the default ego's full "
        "brake, as the shield's b_min)",
    )
    signal_margin_m: float = param(
        1.0, ge=0.0, unit="m", help="the front bumper stops this far before a stop line"
    )


@dataclass(frozen=True)
class BlendConfig(Config):
    """Weights of the learning, APF and tracking commands (paper eqs 11-13, Table 1); they
    sum to 1 within 1e-6."""

    alpha: float = param(0.4, ge=0.0, le=1.0, help="weight of the learning policy (0.4)")
    beta: float = param(0.3, ge=0.0, le=1.0, help="weight of the APF (0.3)")
    gamma: float = param(
        0.3, ge=0.0, le=1.0, help="weight of path tracking (0.3); the paper's eq 12 writes lambda"
    )

    def check(self) -> None:
        """The weights sum to 1 (eq 13)."""
        total = self.alpha + self.beta + self.gamma
        if abs(total - 1.0) > WEIGHT_SUM_TOL:
            raise self.fail("alpha+beta+gamma", "weights must sum to 1 (eq 13)", total)

    def safety_only(self) -> BlendConfig:
        """The APF + tracking part alone: (0, beta, gamma) renormalised to sum to 1."""
        safety = self.beta + self.gamma
        if safety <= 0.0:
            raise self.fail("beta+gamma", "must be > 0 for the safety-only blend", safety)
        return BlendConfig(alpha=0.0, beta=self.beta / safety, gamma=self.gamma / safety)


@dataclass(frozen=True)
class AdaptiveBlendConfig(Config):
    """Risk-adaptive schedule of the learning weight (beyond the paper; see blend.AdaptiveBlend).

    The learning weight far away (alpha_max) is the base BlendConfig's alpha. The time between
    consecutive observations (for the closing rate) is not configured here: it is the env's step
    length, given to :class:`~drl_safety.controllers.blend.AdaptiveBlend` by whoever builds the
    env (``drl_safety.experiments.runner.make_controller_for``).
    """

    alpha_min: float = param(
        0.0, ge=0.0, le=1.0, help="learning weight when the risk distance is <= d_near_m"
    )
    d_near_m: float = param(
        8.0, ge=0.0, unit="m", help="risk distance at and below which alpha = alpha_min"
    )
    d_far_m: float = param(
        40.0, unit="m", help="risk distance at and above which alpha = alpha_max (> d_near_m)"
    )
    ahead_half_angle_deg: float = param(
        30.0,
        ge=0.0,
        le=180.0,
        unit="deg",
        help="sectors whose centre is within +- this of straight ahead...",
    )
    ahead_weight: float = param(
        1.0, ge=1.0, help="...have their distance divided by this (1 = plain minimum)"
    )
    ttc_near_s: float = param(
        1.5, ge=0.0, unit="s", help="time to collision at and below which alpha = alpha_min"
    )
    ttc_far_s: float = param(
        5.0,
        unit="s",
        help="time to collision at and above which the TTC adds no risk (> ttc_near_s)",
    )
    apf_share: float = param(
        1.0,
        ge=0.0,
        le=1.0,
        help="fraction of the freed weight that goes to the APF, the rest to the tracker"
        " (beta / (beta + gamma) keeps the base split)",
    )
    path_only: bool = param(
        True, help="only opponents within ahead_half_angle_deg of ahead or behind count"
    )
    adapt_steering: bool = param(
        False, help="schedule the steering weights too (default: acceleration only)"
    )

    def check(self) -> None:
        """The far thresholds lie beyond the near ones."""
        if not self.d_far_m > self.d_near_m:
            raise self.fail("d_far_m", f"must be > d_near_m = {self.d_near_m:g} m")
        if not self.ttc_far_s > self.ttc_near_s:
            raise self.fail("ttc_far_s", f"must be > ttc_near_s = {self.ttc_near_s:g} s")
