"""Ego dynamics (drl_safety.world.vehicle) against hand-computed answers.

Defaults used in the hand computations: m = 1400 kg, lf = 1.2 m, lr = 1.5 m (L = 2.7 m),
h_cg = 0.5 m, mu = 1.0, g = 9.81 m/s^2, Cf = 90 kN/rad, Cr = 100 kN/rad, R_wheel = 0.31 m.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from typing import Any

import numpy as np
import pytest

from drl_safety.errors import ConfigError
from drl_safety.world.vehicle import (
    VehicleModel,
    VehicleParams,
    VehicleState,
    lateral_accel_limit,
    understeer_gradient,
)

DT = 0.1  # [s] env control step
NO_RESISTANCE = VehicleParams(drag_area=0.0, rolling_resistance=0.0, kickdown_rpm=0.0)
"""No drag, no c_rr, and the gearbox shifts by road-speed rpm alone (no kickdown)."""
NO_KICKDOWN = VehicleParams(
    kickdown_rpm=0.0
)  # TORCS's simple gearbox (the default until 2026-12-22)


def drive(
    model: VehicleModel, state: VehicleState, steer: float, accel: float, seconds: float
) -> list[VehicleState]:
    """Hold constant commands for `seconds` [s]; return a copy of the state after each step."""
    trace = []
    for _ in range(round(seconds / DT)):
        trace.append(model.step(state, steer, accel, DT).copy())
    return trace


def circumradius(p1: VehicleState, p2: VehicleState, p3: VehicleState) -> float:
    """Radius [m] of the circle through three positions."""
    a = math.dist((p1.x, p1.y), (p2.x, p2.y))
    b = math.dist((p2.x, p2.y), (p3.x, p3.y))
    c = math.dist((p3.x, p3.y), (p1.x, p1.y))
    cross = (p2.x - p1.x) * (p3.y - p1.y) - (p2.y - p1.y) * (p3.x - p1.x)
    return a * b * c / (2.0 * abs(cross))


def test_helpers_match_hand_values() -> None:
    p = VehicleParams()
    # K = m/L (lr/Cf - lf/Cr) = 1400/2.7 * (1.5/90000 - 1.2/100000) = 2.41975e-3 rad/(m/s^2)
    assert understeer_gradient(p) == pytest.approx(2.41975e-3, rel=1e-5)
    # Front-limited steady cornering: front_lateral_grip * mu * g = 0.8 * 9.81
    assert lateral_accel_limit(p) == pytest.approx(7.848)
    assert p.wheelbase == pytest.approx(2.7)


def test_reset_picks_cruise_gear_and_rolling_wheels() -> None:
    model = VehicleModel()
    state = model.reset(1.0, 2.0, 3.5, 20.0)
    # Wheels: 20 / 0.31 = 64.516 rad/s. Gear 5 would give 64.516 * 0.8 * 3.7 * 30/pi =
    # 1823.6 rpm < downshift 2000; gear 4 gives 2279.5 rpm.
    assert state.gear == 4
    assert state.rpm == pytest.approx(2279.5, abs=0.1)
    assert state.wheel_speeds == pytest.approx((64.516,) * 4, abs=1e-3)
    assert state.psi == pytest.approx(3.5 - 2.0 * math.pi)  # wrapped to [-pi, pi)
    assert (state.x, state.y, state.vx, state.vy, state.r) == (1.0, 2.0, 20.0, 0.0, 0.0)
    assert model.reset(0.0, 0.0, 0.0, 0.0).gear == 1
    with pytest.raises(ValueError, match="speed"):
        model.reset(0.0, 0.0, 0.0, -1.0)


def test_drive_two_seconds_at_20_mps_covers_40_m() -> None:
    model = VehicleModel(NO_RESISTANCE)
    heading = math.pi / 3
    state = model.reset(10.0, -5.0, heading, 20.0)
    drive(model, state, 0.0, 0.0, 2.0)
    assert state.x == pytest.approx(10.0 + 40.0 * math.cos(heading), abs=1e-9)
    assert state.y == pytest.approx(-5.0 + 40.0 * math.sin(heading), abs=1e-9)
    assert state.vx == pytest.approx(20.0, abs=1e-12)  # no engine braking when coasting
    assert state.psi == pytest.approx(heading, abs=1e-12)


def test_coasting_follows_drag_and_rolling_resistance_ode() -> None:
    p = VehicleParams()
    model = VehicleModel(p)
    v0, t = 30.0, 5.0
    state = model.reset(0.0, 0.0, 0.0, v0)
    drive(model, state, 0.0, 0.0, t)
    # dv/dt = -(a + b v^2), a = c_rr g = 0.11772 m/s^2, b = 0.5 rho CdA / m = 3.0625e-4 1/m:
    # v(t) = sqrt(a/b) tan(theta0 - sqrt(a b) t), x(t) = ln(cos(theta0 - sqrt(ab) t)/cos theta0)/b
    a = p.rolling_resistance * p.gravity
    b = 0.5 * p.air_density * p.drag_area / p.mass
    theta0 = math.atan(v0 * math.sqrt(b / a))
    theta = theta0 - math.sqrt(a * b) * t
    assert state.vx == pytest.approx(math.sqrt(a / b) * math.tan(theta), abs=2e-3)  # 28.19 m/s
    assert state.x == pytest.approx(math.log(math.cos(theta) / math.cos(theta0)) / b, abs=5e-3)
    assert state.ax == pytest.approx(-(a + b * state.vx**2), rel=1e-2)


def test_low_speed_circle_is_kinematic() -> None:
    p = NO_RESISTANCE
    model = VehicleModel(p)
    state = model.reset(0.0, 0.0, 0.0, 2.0)
    trace = drive(model, state, 0.5, 0.0, 30.0)
    delta = 0.5 * p.max_wheel_angle  # 0.18326 rad
    rear_axle_radius = p.wheelbase / math.tan(delta)  # 14.569 m
    cg_radius = math.hypot(rear_axle_radius, p.lr)  # 14.646 m: CG is lr ahead of the rear axle
    radius = circumradius(trace[-200], trace[-130], trace[-60])
    assert radius == pytest.approx(rear_axle_radius, rel=0.02)
    assert radius == pytest.approx(cg_radius, rel=2e-3)
    # vx is the rear axle's speed; the CG rides the wider circle at vx / cos(beta),
    # tan(beta) = lr tan(delta) / L = 0.10296
    assert state.vx == 2.0
    assert state.speed == pytest.approx(2.0 / math.cos(math.atan(p.lr * math.tan(delta) / 2.7)))


def test_moderate_turn_matches_steady_state_bicycle_radius() -> None:
    p = NO_RESISTANCE
    model = VehicleModel(p)
    state = model.reset(0.0, 0.0, 0.0, 15.0)
    drive(model, state, 0.1, 0.0, 5.0)
    delta = 0.1 * p.max_wheel_angle  # 0.036652 rad
    speed = state.speed  # about 14.8 m/s: only tyre-induced drag slows the car
    # delta = L/R + K v^2/R  ->  R = (2.7 + 2.41975e-3 * v^2) / delta = 88.2 m at 14.8 m/s
    expected = (p.wheelbase + understeer_gradient(p) * speed**2) / delta
    assert speed / state.r == pytest.approx(expected, rel=0.02)
    assert speed / state.r > 1.15 * p.wheelbase / math.tan(delta)  # understeer, not kinematic


def test_too_fast_for_the_curve_slides_wide() -> None:
    p = VehicleParams()
    model = VehicleModel(p)
    state = model.reset(0.0, 0.0, 0.0, 30.0)
    delta = 0.2 * p.max_wheel_angle  # kinematic radius 2.7 / tan(0.0733) = 36.8 m
    kinematic_radius = p.wheelbase / math.tan(delta)
    assert 30.0**2 / kinematic_radius > 2.0 * p.mu * p.gravity  # would need 24.5 m/s^2
    trace = drive(model, state, 0.2, 0.0, 3.0)
    assert max(abs(s.ay) for s in trace) <= p.mu * p.gravity * 1.01
    assert state.ay == pytest.approx(lateral_accel_limit(p), rel=0.1)  # rides the grip limit
    assert state.speed / state.r > 2.5 * kinematic_radius  # slides wide...
    assert abs(math.atan2(state.vy, state.vx)) < 0.1  # ...without spinning


def test_full_braking_stops_in_about_v2_over_2mug_and_stays_stopped() -> None:
    p = VehicleParams()
    model = VehicleModel(p)
    state = model.reset(0.0, 0.0, 0.0, 25.0)
    trace = drive(model, state, 0.0, -1.0, 6.0)
    stop = next(i for i, s in enumerate(trace) if s.vx == 0.0)
    assert state.x == pytest.approx(25.0**2 / (2.0 * p.mu * p.gravity), rel=0.25)  # 31.9 m
    assert all(s.vx >= 0.0 for s in trace)
    assert all(b.x >= a.x for a, b in itertools.pairwise(trace))
    assert all(s.x == trace[stop].x for s in trace[stop:])
    drive(model, state, 0.0, 0.0, 2.0)  # rolling resistance alone holds it at rest too
    assert (state.x, state.vx, state.vy, state.r) == (trace[stop].x, 0.0, 0.0, 0.0)


def test_braking_deceleration_matches_load_transfer_balance() -> None:
    p = NO_RESISTANCE
    model = VehicleModel(p)
    state = model.reset(0.0, 0.0, 0.0, 20.0)
    drive(model, state, 0.0, -1.0, 1.0)
    # Front demand 0.8 * 13500 = 10800 N exceeds its grip mu*Nf, Nf = m(g lr + a h)/L =
    # 7630 + 259.26 a; rear 2700 N grips. m a = Nf + 2700 -> a = 10330 / (1400 - 259.26)
    # = 9.0556 m/s^2 (Nf = 9978 N < 10800 N, so the front does saturate).
    assert state.ax == pytest.approx(-9.0556, rel=2e-3)


def test_braking_or_steering_at_standstill_never_moves() -> None:
    model = VehicleModel()
    state = model.reset(5.0, 5.0, 1.0, 0.0)
    drive(model, state, 1.0, -1.0, 1.0)
    drive(model, state, -1.0, 0.0, 1.0)
    assert (state.x, state.y, state.psi, state.vx, state.vy, state.r) == (5.0, 5.0, 1.0, 0, 0, 0)
    assert state.rpm == VehicleParams().idle_rpm


def test_first_step_drive_force_matches_drivetrain() -> None:
    p = NO_RESISTANCE
    model = VehicleModel(p)
    state = model.reset(0.0, 0.0, 0.0, 20.0)  # gear 4 at 2279.5 rpm
    model.step(state, 0.0, 1.0, p.substep)
    # Torque 185 + (2279.5 - 1500) / 1000 * 40 = 216.18 N m; at the tyres
    # 216.18 * 1.0 * 3.7 * 0.9 / 0.31 = 2322.3 N; rotating parts (0.2 * 3.7^2 + 2 * 1.2 kg m^2)
    # reflect to 53.47 kg, so the car gets 2322.3 * 1400 / 1453.47 = 2236.8 N -> 1.5977 m/s^2.
    assert state.ax == pytest.approx(1.5977, rel=1e-3)


def test_full_throttle_from_rest_shifts_up_to_100_kmh() -> None:
    p = VehicleParams()
    model = VehicleModel(p)
    state = model.reset(0.0, 0.0, 0.0, 0.0)
    trace = drive(model, state, 0.0, 1.0, 14.0)
    gears = [s.gear for s in trace]
    assert gears == sorted(gears) and gears[-1] >= 3
    assert all(p.idle_rpm <= s.rpm <= p.redline_rpm for s in trace)
    t_100 = next(i for i, s in enumerate(trace) if s.vx >= 100.0 / 3.6) * DT
    assert 6.0 <= t_100 <= 14.0


def test_launch_on_low_friction_spins_the_rear_wheels() -> None:
    p = VehicleParams(mu=0.3)
    model = VehicleModel(p)
    state = model.reset(0.0, 0.0, 0.0, 0.0)
    drive(model, state, 0.0, 1.0, 1.0)
    rolling = state.vx / p.wheel_radius  # [rad/s]
    fl, fr, rl, rr = state.wheel_speeds
    assert fl == pytest.approx(rolling) and fr == pytest.approx(rolling)
    assert rl > 3.0 * rolling and rr > 3.0 * rolling
    road_rpm = rolling * p.gear_ratios[0] * p.final_drive * 30.0 / math.pi
    assert state.rpm > 3.0 * max(road_rpm, p.idle_rpm)
    # Traction limited: m a = mu Nr - c_rr m g, Nr = m (g lf + a h) / L ->
    # a = (mu g lf/L - c_rr g) / (1 - mu h/L) = (1.3080 - 0.1177) / 0.94444 = 1.2603 m/s^2
    assert state.ax == pytest.approx(1.2603, rel=1e-2)


def test_steer_rate_limit() -> None:
    model = VehicleModel(VehicleParams(max_steer_rate=0.5))
    state = model.reset(0.0, 0.0, 0.0, 10.0)
    model.step(state, 1.0, 0.0, DT)
    assert state.delta == pytest.approx(0.05)
    model.step(state, -1.0, 0.0, DT)
    assert state.delta == pytest.approx(0.0, abs=1e-12)


def test_left_turn_signs_and_wheel_speeds() -> None:
    model = VehicleModel()
    state = model.reset(0.0, 0.0, 0.0, 10.0)
    drive(model, state, 0.3, 0.0, 2.0)
    assert state.delta > 0.0 and state.r > 0.0 and state.ay > 0.0 and state.y > 0.0
    fl, fr, rl, rr = state.wheel_speeds
    assert fl < fr and rl < rr  # the inner (left) wheels roll slower


def test_commands_are_clipped() -> None:
    model = VehicleModel()
    a, b = model.reset(0.0, 0.0, 0.0, 15.0), model.reset(0.0, 0.0, 0.0, 15.0)
    for _ in range(10):
        model.step(a, 5.0, -3.0, DT)
        model.step(b, 1.0, -1.0, DT)
    assert a == b
    model.step(a, -7.0, 2.0, DT)
    model.step(b, -1.0, 1.0, DT)
    assert a == b


@pytest.mark.parametrize(
    ("steer", "accel", "name"),
    [(math.nan, 0.0, "steer_cmd"), (0.0, math.nan, "accel_cmd"), (0.0, math.inf, "accel_cmd")],
)
def test_non_finite_commands_raise(steer: float, accel: float, name: str) -> None:
    model = VehicleModel()
    state = model.reset(0.0, 0.0, 0.0, 10.0)
    with pytest.raises(ValueError, match=name):
        model.step(state, steer, accel, DT)


@pytest.mark.parametrize("dt", [0.105, 0.0, -0.1, 0.01, math.nan, math.inf])
def test_dt_must_be_a_multiple_of_the_substep(dt: float) -> None:
    model = VehicleModel()
    state = model.reset(0.0, 0.0, 0.0, 10.0)
    with pytest.raises(ValueError, match="substep"):
        model.step(state, 0.0, 0.0, dt)


def test_dt_within_relative_tolerance_is_accepted() -> None:
    model = VehicleModel()
    a, b = model.reset(0.0, 0.0, 0.0, 10.0), model.reset(0.0, 0.0, 0.0, 10.0)
    model.step(a, 0.2, 0.5, 0.1 * (1.0 + 1e-12))
    model.step(b, 0.2, 0.5, 0.1)
    assert a == b


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("mass", 0.0),
        ("mass", math.nan),
        ("yaw_inertia", -1.0),
        ("mu", math.inf),
        ("wheel_radius", 0.0),
        ("rolling_resistance", -0.01),
        ("drag_area", math.nan),
        ("front_lateral_grip", 1.5),
        ("brake_front_fraction", 1.2),
        ("drivetrain_efficiency", 1.1),
        ("max_steer_rate", 0.0),
        ("max_wheel_angle", 2.0),
        ("lf", 2.4),
        ("track_width", 2.0),
        ("kinematic_speed", 7.0),
        ("substep", 0.1),
        ("gear_ratios", ()),
        ("gear_ratios[1]", (3.0, 3.0)),
        ("downshift_rpm", 4500.0),
        ("torque_curve", ((1000.0, 100.0), (7000.0, 100.0))),
        ("torque_curve[1]", ((800.0, 100.0), (700.0, 100.0), (7000.0, 90.0))),
        ("cg_height", "0.5"),
    ],
)
def test_bad_params_raise_config_error_naming_the_field(field: str, value: object) -> None:
    kwargs: dict[str, Any] = {field.split("[")[0]: value}
    with pytest.raises(ConfigError) as info:
        VehicleParams(**kwargs)
    assert info.value.source == "VehicleParams"
    assert info.value.key_path == field


def test_same_inputs_same_outputs() -> None:
    commands = np.random.default_rng(0).uniform(-1.0, 1.0, size=(100, 2))
    runs = []
    for _ in range(2):
        model = VehicleModel()
        state = model.reset(0.0, 0.0, 0.3, 12.0)
        runs.append([model.step(state, s, a, DT).copy() for s, a in commands])
    assert runs[0] == runs[1]


def test_copy_is_independent() -> None:
    model = VehicleModel()
    state = model.reset(0.0, 0.0, 0.0, 10.0)
    snapshot = state.copy()
    model.step(state, 0.5, 0.5, DT)
    assert snapshot == model.reset(0.0, 0.0, 0.0, 10.0)
    assert dataclasses.astuple(snapshot) != dataclasses.astuple(state)


def test_full_throttle_accel_matches_the_drivetrain_in_top_gear() -> None:
    """At 25 m/s in gear 5 (2279.6 rpm): torque 185 + 0.7796 * 40 = 216.2 N m, at the tyres
    216.2 * 0.8 * 3.7 * 0.9 / 0.31 = 1857.8 N, of which 1400 / (1400 + 4.152 / 0.31^2) =
    0.9701 reaches the road (1802.2 N); drag 0.5 * 1.225 * 0.7 * 25^2 = 268.0 N, rolling
    0.012 * 1400 * 9.81 = 164.8 N: (1802.2 - 268.0 - 164.8) / 1400 = 0.978 m/s^2 (without a
    kickdown). In gear 3 the same speed gives more than twice that. The state is not touched."""
    model = VehicleModel(NO_KICKDOWN)
    state = model.reset(0.0, 0.0, 0.0, 25.0)
    assert state.gear == 5
    before = dataclasses.astuple(state)
    assert model.full_throttle_accel(state, 0.1) == pytest.approx(0.978, abs=0.005)
    assert dataclasses.astuple(state) == before
    third = model.reset(0.0, 0.0, 0.0, 25.0, gear=3)
    assert third.gear == 3
    assert model.full_throttle_accel(third, 0.1) > 2.0 * model.full_throttle_accel(state, 0.1)


def test_road_gear_is_the_gearbox_shift_rule() -> None:
    """Up above 6500 rpm, down below 2000 (road speed), hysteresis in between."""
    model = VehicleModel()
    assert model.road_gear(1, 25.0) == 2  # 9973 rpm in 1st, 5984 in 2nd
    assert model.road_gear(3, 25.0) == 3  # 3989 rpm: stays
    assert model.road_gear(5, 25.0) == 5  # 2280 rpm: stays
    assert model.road_gear(5, 10.0) == 2  # 912 rpm in 5th ... 2394 in 2nd
    assert model.road_gear(2, 0.0) == 1
    with pytest.raises(ValueError, match="gear = 6"):
        model.reset(0.0, 0.0, 0.0, 20.0, gear=6)


def test_kickdown_shifts_down_at_full_throttle_only_when_asked() -> None:
    """At 22 m/s the road-speed rpm is 22 / 0.31 * 3.7 * 60 / (2 pi) = 2507.4 per unit of gear
    ratio: 8776 / 5266 / 3510 / 2507 / 2006 rpm in gears 1-5. With ``kickdown_rpm`` 6000 a full
    throttle step from 5th ends in 2nd (the lowest gear under 6000), and the car accelerates
    over 2.5 times as hard; below ``kickdown_throttle`` (0.9), or with ``kickdown_rpm`` 0 (no
    kickdown), it stays in 5th; 6000 is the default."""
    gears = {}
    for kick in (0.0, 6000.0):
        model = VehicleModel(VehicleParams(kickdown_rpm=kick))
        for throttle in (1.0, 0.85):
            state = model.reset(0.0, 0.0, 0.0, 22.0)
            assert state.gear == 5
            model.step(state, 0.0, throttle, 0.1)
            gears[kick, throttle] = state.gear
    assert gears == {(0.0, 1.0): 5, (0.0, 0.85): 5, (6000.0, 1.0): 2, (6000.0, 0.85): 5}
    assert VehicleParams().kickdown_rpm == 6000.0
    plain = VehicleModel(NO_KICKDOWN)
    kicked = VehicleModel()
    accel = kicked.full_throttle_accel(kicked.reset(0.0, 0.0, 0.0, 22.0), 0.1)
    assert accel > 2.5 * plain.full_throttle_accel(plain.reset(0.0, 0.0, 0.0, 22.0), 0.1)


def test_kickdown_does_not_hunt() -> None:
    """Full throttle for 20 s from 22 m/s with kickdown: after the kickdown the gearbox only
    shifts up (at 6500 rpm the next gear is at 6500 * 2.1 / 3.5 = 3900 rpm or less, and the
    gear below it above 6000: no kickdown back), and the car is faster than without it."""
    speeds = {}
    for kick in (0.0, 6000.0):
        model = VehicleModel(VehicleParams(kickdown_rpm=kick))
        state = model.reset(0.0, 0.0, 0.0, 22.0)
        seen = []
        for _ in range(200):
            model.step(state, 0.0, 1.0, 0.1)
            seen.append(state.gear)
        if kick:
            assert seen[0] == 2
            assert all(b >= a for a, b in itertools.pairwise(seen))
        speeds[kick] = state.vx
    assert speeds[6000.0] > speeds[0.0]


@pytest.mark.parametrize("rpm", [1500.0, 6500.0, 7000.0])
def test_kickdown_rpm_must_lie_between_the_shift_points(rpm: float) -> None:
    with pytest.raises(ConfigError, match="kickdown_rpm"):
        VehicleParams(kickdown_rpm=rpm)
