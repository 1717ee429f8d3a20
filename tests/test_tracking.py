"""Lane-centre path tracking (eq 20): hand-computed commands, signs, speed rule, closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drl_safety.controllers.config import TrackingConfig
from drl_safety.controllers.tracking import TrackingController, tracking_commands
from drl_safety.errors import ConfigError

CFG = TrackingConfig()
WHEEL_RAD_PER_CMD = 0.366519  # full-lock wheel angle [rad] (docs/ARCHITECTURE.md)
WHEELBASE_M = 2.7


def lane_obs(
    heading_error: float, offset: float, speed: float, limit: float
) -> dict[str, np.ndarray]:
    """The observation entries the tracker reads."""
    return {
        "laneHeadingError": np.array([heading_error], dtype=np.float32),
        "laneOffset": np.array([offset], dtype=np.float32),
        "speedX": np.array([speed], dtype=np.float32),
        "speedLimit": np.array([limit], dtype=np.float32),
    }


def test_hand_computed_commands() -> None:
    # delta = 3.18 * 0.1 - 2 * 0.7 / 7 = 0.318 - 0.2 = 0.118; |delta| < 0.5 so v_t = 25 m/s;
    # tau = 2 * (25 - 20) / 25 = 0.4.
    steer, accel = tracking_commands(0.1, 0.7, 20.0, 25.0, CFG)
    assert steer == pytest.approx(0.118)
    assert accel == pytest.approx(0.4)
    action = TrackingController().act(lane_obs(0.1, 0.7, 20.0, 25.0))
    assert action.dtype == np.float32 and action.shape == (2,)
    assert action == pytest.approx([0.118, 0.4], abs=1e-6)


def test_sign_conventions() -> None:
    assert tracking_commands(0.05, 0.0, 20.0, 20.0, CFG)[0] > 0.0  # lane turns left: steer left
    assert tracking_commands(-0.05, 0.0, 20.0, 20.0, CFG)[0] < 0.0
    assert tracking_commands(0.0, 1.0, 20.0, 20.0, CFG)[0] < 0.0  # car left of centre: right
    assert tracking_commands(0.0, -1.0, 20.0, 20.0, CFG)[0] > 0.0
    assert tracking_commands(0.0, 0.0, 20.0, 20.0, CFG) == (0.0, 0.0)  # centred at target


def test_slows_when_steering_hard() -> None:
    # delta = 3.18 * 0.2 + 2 * 1.75 / 7 = 1.136 > 0.5: clipped to 1, v_t = 0.6 * 25 = 15 m/s;
    # tau = 2 * (15 - 20) / 15 = -0.6667.
    steer, accel = tracking_commands(0.2, -1.75, 20.0, 25.0, CFG)
    assert steer == 1.0
    assert accel == pytest.approx(-2.0 / 3.0)
    # Same speed with a gentle demand: keeps v_t = 25, tau = 2 * 5 / 25 = 0.4.
    assert tracking_commands(0.0, -0.35, 20.0, 25.0, CFG)[1] == pytest.approx(0.4)


def test_target_speed_options() -> None:
    fixed = TrackingConfig(target_speed_mps=10.0)
    assert tracking_commands(0.0, 0.0, 15.0, 30.0, fixed)[1] == pytest.approx(-1.0)  # 2*-5/10
    assert tracking_commands(0.0, 0.0, 0.0, 30.0, fixed)[1] == 1.0  # 2*10/10 = 2 -> clipped
    half = TrackingConfig(target_speed_factor=0.5)
    assert tracking_commands(0.0, 0.0, 10.0, 30.0, half)[1] == pytest.approx(2.0 * 5.0 / 15.0)
    # Zero speed limit: the 1 m/s floor keeps tau finite: 2 * (0 - 0.3) / 1 = -0.6.
    assert tracking_commands(0.0, 0.0, 0.3, 0.0, CFG)[1] == pytest.approx(-0.6)


@pytest.mark.parametrize("speed", [15.0, 30.0])
@pytest.mark.parametrize("dt", [0.02, 0.1])
def test_closed_loop_converges_without_oscillation(speed: float, dt: float) -> None:
    """Linear kinematic bicycle on a straight lane: y' = v psi, psi' = v/L * 0.3665 * cmd."""
    ctrl = TrackingController()
    y0 = 3.2  # a full lane to the left [m]
    y, psi = y0, 0.0
    offsets = []
    for _ in range(round(10.0 / dt)):
        steer = float(ctrl.act(lane_obs(-psi, y, speed, speed))[0])
        y, psi = y + speed * psi * dt, psi + speed / WHEELBASE_M * WHEEL_RAD_PER_CMD * steer * dt
        offsets.append(y)
    assert abs(offsets[-1]) < 0.1
    assert max(abs(o) for o in offsets[round(5.0 / dt) :]) < 0.1  # settled within 5 s
    assert -min(offsets) < 0.1 * y0  # overshoot below 10 % of the initial offset


def test_damping_ratio_of_the_default_scale() -> None:
    """zeta = eta_1 sqrt(0.366519 / L) / (2 sqrt(eta_2 / e_scale)) from the module docstring."""
    zeta = CFG.eta_1 * math.sqrt(WHEEL_RAD_PER_CMD / WHEELBASE_M) / (2.0 * math.sqrt(0.2857142857))
    assert zeta == pytest.approx(1.0960, abs=1e-3)
    critical = 4.0 * CFG.eta_2 * WHEELBASE_M / (WHEEL_RAD_PER_CMD * CFG.eta_1**2)
    assert critical == pytest.approx(5.828, abs=1e-3)
    assert CFG.e_scale_m > critical


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"e_scale_m": 0.0}, "e_scale_m"),
        ({"eta_1": math.inf}, "eta_1"),
        ({"k_v": 0.0}, "k_v"),
        ({"slow_factor": 0.0}, "slow_factor"),
        ({"slow_factor": 1.5}, "slow_factor"),
        ({"slow_steer_threshold": -0.1}, "slow_steer_threshold"),
        ({"target_speed_mps": -3.0}, "target_speed_mps"),
    ],
)
def test_invalid_tracking_config_names_the_parameter(kwargs: dict[str, float], key: str) -> None:
    with pytest.raises(ConfigError, match=f"TrackingConfig: {key} = "):
        TrackingConfig(**kwargs)


def test_tracking_config_from_dict() -> None:
    cfg = TrackingConfig.from_dict({"e_scale_m": 6, "target_speed_mps": 12.5})
    assert cfg.e_scale_m == 6.0 and isinstance(cfg.e_scale_m, float)
    assert cfg.target_speed_mps == 12.5
    assert TrackingConfig.from_dict({}) == TrackingConfig()
    with pytest.raises(ConfigError, match=r"s\.toml: tracking\.eta3 = 1: unknown key"):
        TrackingConfig.from_dict({"eta3": 1}, "s.toml", key_prefix="tracking.")
