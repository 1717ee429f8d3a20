"""Action modes: what a learned policy's two outputs mean, and how they become the env's
(steering, acceleration) commands. Pure numpy, from the observation dict only.

- ``direct`` (the paper's; every policy trained before this module): the outputs *are* the
  env's commands, steering as a fraction of full lock, acceleration as a throttle (> 0) or brake
  (< 0) fraction.
- ``lat_accel_speed`` (beyond the paper): output 0 is a **lateral acceleration** command,
  ``u0 * lat_accel_max`` (the cornering limit of :class:`~drl_safety.controllers.shield.
  EgoLimits`), turned into the wheel angle of the linear single-track model's steady state,
  ``atan(L a / v^2) + K a`` (``K`` the understeer gradient;
  :func:`~drl_safety.controllers.shield.wheel_angle_for`); output 1
  is a **target speed** ``(1 + u1) / 2 * speed_ratio_max`` times the lane's ``speedLimit``,
  held by a proportional law ``speed_gain_per_s * (v_target - v)`` converted to a throttle
  fraction of the full-throttle bound or to the brake command that gives at least that
  deceleration (the shield's own conversion). Optionally (``curve_lat_accel_fraction`` > 0,
  off by default) the target is also capped by the **curve speed** of the map's
  ``curvatureAhead``: at most ``sqrt(f a_max / |kappa|)`` in each curve seen ahead, reached by
  braking at ``curve_decel_mps2`` (:meth:`LatAccelSpeedCommands.curve_speed`), as a production
  car's curve-speed assistant caps its cruise control; the learner still chooses any speed
  below it and does all the steering.
  Optionally too (``curvature_feedforward``, off by default) output 0 is a lateral acceleration
  *on top of* what the lane's curvature under the car needs, ``v^2 kappa_0`` (the first
  ``curvatureAhead`` value), the sum clipped to ``+-lat_accel_fraction a_max``: output 0 then
  follows the lane's curve and the learner does the feedback (offset, heading, corrections),
  as a lane-keeping controller adds its feedback to a curvature feed-forward (a residual
  action, Silver et al. 2018, "Residual Policy Learning").

Why the second mode: with ``direct``, the steering that matters at highway speed is a sliver of
the output range (at 30 m/s a command of 0.1 asks for 12 m/s^2, past the grip), so the actor's
smallest changes and its exploration noise are lateral jerks, and every policy we trained
steered bang-bang (README, Training); and the speed limit is something the policy must learn
to find in its inputs rather than the unit of its output. A lateral-acceleration and
target-speed interface is how production driving stacks command a car (curvature and speed
set-points); the vehicle's response (lag, saturation, slip) is still the env's, unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from drl_safety.config import Config, param
from drl_safety.controllers.shield import EgoLimits, VehicleLike, ego_state, wheel_angle_for
from drl_safety.env.sensors import CURVATURE_AHEAD_M
from drl_safety.errors import ConfigError

ACTION_MODES = ("direct", "lat_accel_speed")
DEFAULT_ACTION_MODE = "direct"
ACTION_NAMES = {
    "direct": ("steering", "acceleration"),
    "lat_accel_speed": ("lateral_acceleration", "target_speed"),
}


def check_action_mode(mode: object, source: str = "action_mode") -> str:
    """``mode`` if it is a known action mode, else a ConfigError naming it."""
    if not isinstance(mode, str) or mode not in ACTION_MODES:
        raise ConfigError(
            source, "action_mode", mode, f"unknown action mode; known: {ACTION_MODES}"
        )
    return mode


@dataclass(frozen=True)
class LatAccelSpeedConfig(Config):
    """Gains of the ``lat_accel_speed`` action mode."""

    speed_ratio_max: float = param(
        1.1, gt=0.0, le=2.0, help="the target speed at output +1, as a share of the speed limit"
    )
    speed_gain_per_s: float = param(
        1.5, gt=0.0, le=20.0, unit="1/s", help="acceleration asked per m/s of speed error"
    )
    lat_accel_fraction: float = param(
        1.0,
        gt=0.0,
        le=1.5,
        help="the lateral acceleration at output +-1, as a share of the linear single-track "
        "model's cornering limit (that model overstates what saturating tyres give: at 1.25 "
        "the env's car reaches 93-95 % of its grip, the shield's grip rule)",
    )
    curve_lat_accel_fraction: float = param(
        0.0,
        ge=0.0,
        le=1.0,
        help="0: off; else the target speed is capped so that every curve of curvatureAhead "
        "needs at most this share of the cornering limit (the curve-speed cap)",
    )
    curve_decel_mps2: float = param(
        2.0,
        gt=0.0,
        le=10.0,
        unit="m/s^2",
        help="the curve-speed cap's braking towards a curve ahead",
    )
    curvature_feedforward: bool = param(
        False,
        help="output 0 adds to the lateral acceleration v^2 kappa the lane's curvature under the "
        "car needs (the sum clipped to +-lat_accel_fraction of the cornering limit)",
    )


class LatAccelSpeedCommands:
    """``(u_lat, u_speed) -> (steering, acceleration)`` commands (module docstring)."""

    def __init__(
        self, limits: EgoLimits | None = None, cfg: LatAccelSpeedConfig | None = None
    ) -> None:
        self.limits = EgoLimits() if limits is None else limits
        self.cfg = LatAccelSpeedConfig() if cfg is None else cfg

    def steering(self, u_lat: float, v_mps: float, feedforward_mps2: float = 0.0) -> float:
        """Steering command in [-1, 1] for output ``u_lat`` at speed ``v_mps``, on top of the
        lateral acceleration ``feedforward_mps2`` (the sum clipped to the output's range)."""
        lim = self.limits
        a_max = self.cfg.lat_accel_fraction * lim.lateral_accel_max_mps2
        a = min(max(u_lat, -1.0), 1.0) * a_max
        if feedforward_mps2:
            a = min(max(a + feedforward_mps2, -a_max), a_max)
        delta = wheel_angle_for(max(v_mps, 1.0), a, lim)
        return min(max(delta / lim.max_wheel_angle_rad, -1.0), 1.0)

    def target_speed(self, u_speed: float, speed_limit_mps: float) -> float:
        """Target speed [m/s] for output ``u_speed`` under ``speed_limit_mps``."""
        u = min(max(u_speed, -1.0), 1.0)
        return 0.5 * (1.0 + u) * self.cfg.speed_ratio_max * speed_limit_mps

    def curve_speed(self, curvature_ahead: np.ndarray, v_mps: float) -> float:
        """The curve-speed cap [m/s] for the ``curvatureAhead`` values (signed, 1/m, at
        :data:`~drl_safety.env.sensors.CURVATURE_AHEAD_M`); inf when it is off.

        A curve seen at sample ``i`` may begin anywhere after sample ``i - 1``, so it is taken
        to begin there (at 0 m for the first), less the distance the proportional speed law
        lags by (``v / speed_gain_per_s``): the cap is the least over the samples of
        ``sqrt(v_i^2 + 2 b max(d_{i-1} - v / k, 0))``, ``v_i = sqrt(f a_max / |kappa_i|)``."""
        f = self.cfg.curve_lat_accel_fraction
        if f <= 0.0:
            return math.inf
        a_lat = f * self.limits.lateral_accel_max_mps2
        lag_m = v_mps / self.cfg.speed_gain_per_s
        cap = math.inf
        before = 0.0
        for kappa, d in zip(
            np.asarray(curvature_ahead, float).ravel(), CURVATURE_AHEAD_M, strict=True
        ):
            if abs(kappa) > 1e-9:
                dist = max(before - lag_m, 0.0)
                cap = min(
                    cap, math.sqrt(a_lat / abs(kappa) + 2.0 * self.cfg.curve_decel_mps2 * dist)
                )
            before = d
        return cap

    def acceleration(
        self, u_speed: float, v_mps: float, speed_limit_mps: float, cap_mps: float = math.inf
    ) -> float:
        """Acceleration command in [-1, 1]: throttle fraction or brake command for the
        proportional law towards :meth:`target_speed`, at most ``cap_mps``."""
        target = min(self.target_speed(u_speed, speed_limit_mps), cap_mps)
        want = self.cfg.speed_gain_per_s * (target - v_mps)
        lim = self.limits
        if want < 0.0:
            return -lim.brake_command(-want)
        cap = lim.drive_accel(v_mps)
        return 1.0 if cap <= 0.0 else min(1.0, want / cap)

    def __call__(self, action: np.ndarray, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """The env command (2,) float32 for the policy output ``action`` in observation
        ``obs`` (reads ``speedX``, ``speedY``, ``laneHeadingError``, ``speedLimit`` and, with the
        curve-speed cap or the feed-forward, ``curvatureAhead``)."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (2,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action {action!r}: expected 2 finite values")
        ego = ego_state(obs)
        cap, feedforward = math.inf, 0.0
        if self.cfg.curve_lat_accel_fraction > 0.0 or self.cfg.curvature_feedforward:
            if "curvatureAhead" not in obs:
                raise KeyError(
                    "the curve-speed cap and the curvature feed-forward need the "
                    "curvatureAhead observation key"
                )
            curvature = np.asarray(obs["curvatureAhead"], dtype=np.float64).ravel()
            if self.cfg.curve_lat_accel_fraction > 0.0:
                cap = self.curve_speed(curvature, ego.speed)
            if self.cfg.curvature_feedforward:
                feedforward = ego.v_long * ego.v_long * float(curvature[0])
        return np.array(
            [
                self.steering(a[0], ego.speed, feedforward),
                self.acceleration(a[1], ego.speed, ego.speed_limit, cap),
            ],
            dtype=np.float32,
        )


def make_commands(
    mode: str,
    cfg: LatAccelSpeedConfig | None = None,
    vehicle: EgoLimits | VehicleLike | None = None,
) -> LatAccelSpeedCommands | None:
    """The converter of action mode ``mode`` (None: ``direct``, the outputs are the commands)
    for the car ``vehicle`` (its ``VehicleParams`` or limits; None: the default car): a wheel
    angle is a share of *its* lock, an acceleration of *its* drive and brakes."""
    check_action_mode(mode)
    if mode == "direct":
        return None
    return LatAccelSpeedCommands(EgoLimits.of(vehicle), cfg)


__all__ = [
    "ACTION_MODES",
    "ACTION_NAMES",
    "DEFAULT_ACTION_MODE",
    "LatAccelSpeedCommands",
    "LatAccelSpeedConfig",
    "check_action_mode",
    "make_commands",
    "wheel_angle_for",
]
