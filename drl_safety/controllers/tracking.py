"""Path tracking of the current lane's centreline (paper section 3.2.3, eq 20).

Steering (eq 20): ``delta_p = eta_1 * dPsi + eta_2 * e``, clipped to [-1, 1], with

- ``dPsi = obs["laneHeadingError"]`` [rad]: lane heading minus car heading; positive when the lane
  turns left of the car, so the car steers left (steering +1 is full left);
- ``e = -obs["laneOffset"] / e_scale_m`` [-]: the lateral offset of the car centre from the lane
  centre (left positive) divided by a reference half-width; a car left of the centre steers right.

Why ``e_scale_m = 7`` m. Linearise a kinematic bicycle about the lane centre: wheel angle
``0.366519 * cmd`` [rad], wheelbase L = 2.7 m, speed v, lateral offset y, heading error psi:
``y' = v psi``, ``psi' = (v / L) * 0.366519 * cmd``, ``cmd = -eta_1 psi - eta_2 y / e_scale``, so

    y'' + (a eta_1 / v) y' + (a eta_2 / e_scale) y = 0,   a = 0.366519 v**2 / L.

Its damping ratio ``zeta = eta_1 sqrt(0.366519 / L) / (2 sqrt(eta_2 / e_scale))`` does not depend
on speed; with Table 1's eta_1 = 3.18, eta_2 = 2, zeta >= 1 (no oscillation) needs
``e_scale >= 4 eta_2 L / (0.366519 eta_1**2) = 5.83`` m. TORCS's trackPos, the paper's e, is the
offset normalised by the track half-width (about 5-7.5 m), which is why the paper's gains are
well damped; 7 m gives zeta = 1.10. Keep it configurable for other vehicles.

Acceleration ``tau_p`` (the paper only says: slow down when the steering command is large): hold
a target speed ``v_t`` = ``target_speed_mps`` if set, else ``target_speed_factor *
obs["speedLimit"]``; while the unclipped ``|delta_p| > slow_steer_threshold`` the target is
multiplied by ``slow_factor``. ``tau_p = clip(k_v * (v_t - speedX) / max(v_t, 1 m/s), -1, 1)``.

Traffic lights (:class:`TrackingController` only; the blends' tracking part is unchanged):
where :class:`~drl_safety.controllers.signals.SignalStop` says stop (red; amber when
``signal_decel_mps2`` suffices), the target is capped by the braking profile
``sqrt(2 b max(D - t_lead v, 0))`` to the stop point ``D`` (``signal_margin_m`` before the stop
line), ``b = signal_decel_mps2``, ``t_lead = SIGNAL_LEAD_S``: the speed law lags its target by
about that much; within SIGNAL_STAND_M of the stop point the target is 0 (no creeping up to
it). Simulated with the default vehicle (stops from 5-13.5 m/s, 15-50 m ahead) the car
stands 0.4-0.45 m short of the stop point, braking at most 3.7-4.9 m/s^2 above 1 m/s (0.3 s
lead: 8.9, the lag caught up by a late hard brake). Without a signal asking to stop the
commands are those above.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from drl_safety.controllers.base import clip_unit, make_action, obs_scalar
from drl_safety.controllers.config import TrackingConfig
from drl_safety.controllers.signals import SignalStop

#: Lead [s] of the stopping profile over the speed law's lag (module docstring).
SIGNAL_LEAD_S = 0.6
#: Within this distance [m] of the stop point the tracker's target speed is 0.
SIGNAL_STAND_M = 0.5


def tracking_steering(heading_error_rad: float, lane_offset_m: float, cfg: TrackingConfig) -> float:
    """Unclipped eq 20 steering demand from the heading error [rad] and lane offset [m, left +]."""
    return cfg.eta_1 * heading_error_rad - cfg.eta_2 * lane_offset_m / cfg.e_scale_m


def tracking_commands(
    heading_error_rad: float,
    lane_offset_m: float,
    speed_mps: float,
    speed_limit_mps: float,
    cfg: TrackingConfig,
    stop_m: float | None = None,
) -> tuple[float, float]:
    """(delta_p, tau_p) in [-1, 1] from lane heading error [rad], lane offset [m, left +],
    forward speed [m/s] and the lane speed limit [m/s]; ``stop_m``: distance [m] of the front
    bumper to where it must stand (a signal), None: none."""
    delta = tracking_steering(heading_error_rad, lane_offset_m, cfg)
    if cfg.target_speed_mps is None:
        v_target = cfg.target_speed_factor * speed_limit_mps
    else:
        v_target = cfg.target_speed_mps
    if abs(delta) > cfg.slow_steer_threshold:
        v_target *= cfg.slow_factor
    if stop_m is not None:
        room = max(stop_m - SIGNAL_LEAD_S * max(speed_mps, 0.0), 0.0)
        v_stop = 0.0 if stop_m < SIGNAL_STAND_M else math.sqrt(2.0 * cfg.signal_decel_mps2 * room)
        v_target = min(v_target, v_stop)
    tau = cfg.k_v * (v_target - speed_mps) / max(v_target, 1.0)
    return clip_unit(delta), clip_unit(tau)


class TrackingController:
    """Lane-centre path tracking alone as a controller.

    Reads ``laneHeadingError``, ``laneOffset``, ``speedX`` and ``speedLimit``, and stops for
    traffic lights (``signalDistance``, ``signalState``; module docstring).
    """

    name = "tracking"

    def __init__(self, cfg: TrackingConfig | None = None) -> None:
        """Use ``cfg`` (default: Table 1 gains, e_scale 7 m)."""
        self.cfg = TrackingConfig() if cfg is None else cfg
        self.signals = SignalStop(self.cfg.signal_decel_mps2, self.cfg.signal_margin_m)

    def reset(self, seed: int | None = None) -> None:
        """Forget the amber decision (the only state)."""
        self.signals.reset()

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        """(delta_p, tau_p) as a (2,) float32 action."""
        speed = obs_scalar(obs, "speedX")
        steer, accel = tracking_commands(
            obs_scalar(obs, "laneHeadingError"),
            obs_scalar(obs, "laneOffset"),
            speed,
            obs_scalar(obs, "speedLimit"),
            self.cfg,
            self.signals.stop_distance(obs, speed),
        )
        return make_action(steer, accel)
