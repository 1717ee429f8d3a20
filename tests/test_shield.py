"""The safety shield (drl_safety.controllers.shield) and MOBIL (controllers.mobil), on hand-built
observations and small point-mass / kinematic-bicycle simulations (no SUMO)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from drl_safety import rss
from drl_safety.controllers.constant import ConstantController
from drl_safety.controllers.mobil import IdmParams, idm_acceleration, mobil
from drl_safety.controllers.shield import (
    BRAKE_COMMANDS,
    DRIVE_SPEEDS_MPS,
    FLAG_NAMES,
    N_NEIGHBOURS,
    NEIGHBOURS_KEY,
    NEIGHBOURS_SHAPE,
    EgoLimits,
    Other,
    Shield,
    ShieldConfig,
    edge_steering_bounds,
    ego_state,
    lateral_unsafe,
    neighbours_array,
    parse_neighbours,
    predicted_lateral_extremes,
    road_edges,
    steady_lat_accel,
)
from drl_safety.controllers.tracking import TrackingController
from drl_safety.env.sensors import LANE_CHOICE_KEY, TRACK_PRESETS
from drl_safety.errors import ConfigError
from drl_safety.world.vehicle import VehicleModel, VehicleParams

DT = 0.1  # [s] env step
W = 3.2  # [m] lane width
L_CAR, W_CAR = 4.6, 1.8  # [m] every car here
ANGLES = TRACK_PRESETS["gym_torcs"]


def straight_track(left_room: float, right_room: float, heading: float = 0.0) -> np.ndarray:
    """Rangefinders [m] from the car centre on a straight road whose edges lie ``left_room`` /
    ``right_room`` metres to the side; ``heading`` [rad] is the car's heading relative to it."""
    out = []
    for a in ANGLES:
        s = math.sin(math.radians(a) + heading)
        if s > 1e-12:
            r = left_room / s
        elif s < -1e-12:
            r = right_room / -s
        else:
            r = 200.0
        out.append(min(r, 200.0))
    return np.array(out, dtype=np.float32)


def make_obs(
    *,
    v: float = 20.0,
    vy: float = 0.0,
    offset: float = 0.0,
    heading_error: float = 0.0,
    limit: float = 25.0,
    lanes_left: int = 1,
    lanes_right: int = 1,
    rows: Sequence[Sequence[float]] = (),
) -> dict[str, np.ndarray]:
    """An observation on a straight road with ``lanes_left`` / ``lanes_right`` lanes beside the
    ego's, all of width W, and the neighbours ``rows`` (neighbours_array rows)."""
    left = (lanes_left + 0.5) * W - offset
    right = (lanes_right + 0.5) * W + offset
    return {
        "speedX": np.array([v], np.float32),
        "speedY": np.array([vy], np.float32),
        "laneOffset": np.array([offset], np.float32),
        "laneHeadingError": np.array([heading_error], np.float32),
        "laneWidth": np.array([W], np.float32),
        "speedLimit": np.array([limit], np.float32),
        "trackPos": np.array([0.0], np.float32),
        "track": straight_track(left, right, -heading_error),
        NEIGHBOURS_KEY: neighbours_array(rows),
    }


def car(s_gap: float, d: float, v: float, v_lat: float = 0.0, decel: float = 4.5) -> list[float]:
    """A neighbour row of a passenger car."""
    return [s_gap, d, v, v_lat, L_CAR, W_CAR, decel]


def ahead(bumper_gap: float) -> float:
    """Centre-to-centre s_gap of a car ``bumper_gap`` metres ahead (bumper to bumper)."""
    return bumper_gap + L_CAR


def linear_limits(b_max: float = 8.0, a_drive: float = 3.0) -> EgoLimits:
    """A car whose deceleration is exactly -command * b_max and acceleration command * a_drive."""
    return EgoLimits(
        brake_decel_mps2=tuple(c * b_max for c in BRAKE_COMMANDS),
        drive_accel_mps2=(a_drive,) * len(DRIVE_SPEEDS_MPS),
    )


def accel_of(cmd: float, limits: EgoLimits, v: float) -> float:
    """The point-mass acceleration [m/s^2] of an acceleration command (the shield's mapping)."""
    return cmd * limits.drive_accel(v) if cmd >= 0.0 else -limits.decel_at(-cmd)


def advance(x: float, v: float, a: float, dt: float) -> tuple[float, float]:
    """Exact constant-acceleration step of a point mass that stops at v = 0 (no reversing)."""
    if a < 0.0 and v + a * dt < 0.0:
        t = v / -a
        return x + v * t + 0.5 * a * t * t, 0.0
    return x + v * dt + 0.5 * a * dt * dt, v + a * dt


# --------------------------------------------------------------------------------------------
# The observation key


def test_neighbours_array_layout_sorting_padding_and_range() -> None:
    rows = [car(50.0, 0.0, 10.0), car(-5.0, 3.2, 20.0), car(250.0, 0.0, 5.0)]
    arr = neighbours_array(rows)
    assert arr.shape == NEIGHBOURS_SHAPE == (N_NEIGHBOURS, 8) and arr.dtype == np.float32
    assert arr[0].tolist() == pytest.approx([1.0, *car(-5.0, 3.2, 20.0)])  # nearest first
    assert arr[1, 1] == 50.0
    assert not arr[2:].any()  # beyond 200 m dropped, the rest zero padding
    many = neighbours_array([car(float(i + 1), 0.0, 1.0) for i in range(30)])
    assert many[:, 0].sum() == N_NEIGHBOURS and many[-1, 1] == 16.0
    with pytest.raises(ValueError, match="row 0"):
        neighbours_array([[1.0, 0.0, math.nan, 0.0, 4.6, 1.8, 4.5]])
    parsed = parse_neighbours(
        {NEIGHBOURS_KEY: neighbours_array([car(9.0, 0.0, 3.0, decel=0.0)])}, 9.0
    )
    assert len(parsed) == 1 and parsed[0].decel == 9.0  # no decel given: the fallback


# --------------------------------------------------------------------------------------------
# Ego limits from the vehicle model


def test_ego_limits_defaults_are_those_of_the_default_vehicle() -> None:
    derived = EgoLimits.from_vehicle(VehicleParams())
    assert derived == EgoLimits(lateral_accel_max_mps2=derived.lateral_accel_max_mps2)
    assert derived.lateral_accel_max_mps2 == pytest.approx(EgoLimits().lateral_accel_max_mps2)
    p = VehicleParams()
    # Below the front axle's friction limit the brake is linear: F_b c / m.
    assert derived.decel_at(0.5) == pytest.approx(0.5 * p.max_brake_force / p.mass, abs=1e-3)
    # Full brake: the front axle saturates (with load transfer), so less than F_b / m, < mu g.
    assert 8.5 < derived.max_decel_mps2 < p.max_brake_force / p.mass < p.mu * p.gravity
    for c in (0.1, 0.37, 0.9, 0.97):
        assert derived.decel_at(derived.brake_command(derived.decel_at(c))) == pytest.approx(
            derived.decel_at(c)
        )
    assert derived.brake_command(100.0) == 1.0 and derived.brake_command(-1.0) == 0.0


# --------------------------------------------------------------------------------------------
# Longitudinal


def test_a_free_road_passes_the_inner_command_unchanged() -> None:
    shield = Shield(ConstantController(0.1, 0.7), step_length_s=DT)
    for obs in (
        make_obs(),
        make_obs(rows=[car(-60.0, 0.0, 15.0), car(120.0, W, 20.0)]),  # nobody near the path
        {k: v for k, v in make_obs().items() if k != NEIGHBOURS_KEY},  # no neighbours key
    ):
        out = shield.act(obs)
        assert out.tolist() == pytest.approx([0.1, 0.7])
        assert shield.intervened is False and not any(shield.reasons.values())
        assert shield.last_commands["inner"].tolist() == pytest.approx([0.1, 0.7])
        assert shield.last_commands["shield"].tolist() == pytest.approx([0.1, 0.7])
        assert not shield.last_commands["flags"].any()
    assert shield.name == "constant+shield"


@pytest.mark.parametrize(
    ("v_ego", "v_lead", "limits"),
    [
        (20.0, 20.0, linear_limits()),
        (25.0, 15.0, linear_limits()),
        (30.0, 30.0, EgoLimits.from_vehicle(VehicleParams())),
        (15.0, 12.0, EgoLimits.from_vehicle(VehicleParams())),
    ],
)
def test_a_leader_braking_at_its_maximum_from_the_safe_distance_is_not_hit(
    v_ego: float, v_lead: float, limits: EgoLimits
) -> None:
    """1-D point masses at the 0.1 s step: the inner controller floors the throttle, the
    leader brakes at its maximum (its decel column, taken as given) from exactly the RSS safe
    distance."""
    b_lead = 8.0
    cfg = ShieldConfig(b_max_other_min_mps2=0.0, stop_margin_m=0.0)  # RSS exactly, column as is
    shield = Shield(ConstantController(0.0, 1.0), cfg, vehicle=limits, step_length_s=DT)
    a0 = limits.drive_accel(v_ego)
    gap = rss.longitudinal_safe_distance(v_ego, v_lead, DT, a0, shield.b_min_ego, b_lead)
    x_e, x_l = 0.0, gap + L_CAR
    v_e, v_l = v_ego, v_lead
    gaps, cmds = [], []
    for _ in range(400):
        row = car(x_l - x_e, 0.0, v_l, decel=b_lead)
        cmd = float(shield.act(make_obs(v=v_e, rows=[row]))[1])
        cmds.append(cmd)
        x_e, v_e = advance(x_e, v_e, accel_of(cmd, limits, v_e), DT)
        x_l, v_l = advance(x_l, v_l, -b_lead, DT)
        gaps.append(x_l - x_e - L_CAR)
    assert v_e == 0.0 and v_l == 0.0
    assert min(gaps) > -1e-6  # never touched
    assert min(cmds) < 0.0 and cmds[0] == pytest.approx(1.0)  # safe first, then braked
    assert gaps[-1] < 1.0  # and not by braking much harder than needed


def test_a_slow_leader_inside_the_safe_distance_brings_at_least_the_proper_braking() -> None:
    limits = EgoLimits()
    shield = Shield(ConstantController(0.0, 0.5), vehicle=limits, step_length_s=DT)
    gap = 30.0
    obs = make_obs(v=25.0, rows=[car(ahead(gap), 0.0, 10.0, decel=4.5)])
    out = shield.act(obs)
    assert gap < rss.longitudinal_safe_distance(25.0, 10.0, DT, 0.0, shield.b_min_ego, 4.5)
    assert out[1] < 0.0
    assert limits.decel_at(-float(out[1])) >= rss.proper_braking(gap, 25.0, 10.0, 4.5) - 1e-9
    assert shield.reasons["longitudinal"] and shield.intervened
    assert shield.last_commands["flags"][FLAG_NAMES.index("longitudinal")] == 1.0
    assert shield.last_commands["gap"][0] == pytest.approx(gap)
    # Inside a zero gap: full brake.
    assert shield.act(make_obs(v=25.0, rows=[car(ahead(-0.1), 0.0, 10.0)]))[1] == -1.0


def test_acceleration_is_capped_where_full_throttle_would_violate_the_safe_distance() -> None:
    limits = linear_limits(a_drive=3.0)
    cfg = ShieldConfig(b_max_other_min_mps2=0.0, stop_margin_m=0.0)  # RSS, the column (4.5)
    shield = Shield(ConstantController(0.0, 1.0), cfg, vehicle=limits, step_length_s=DT)
    b_min = shield.b_min_ego
    d0 = rss.longitudinal_safe_distance(20.0, 20.0, DT, 0.0, b_min, 4.5)
    d3 = rss.longitudinal_safe_distance(20.0, 20.0, DT, 3.0, b_min, 4.5)
    gap = 0.5 * (d0 + d3)
    cmd = float(shield.act(make_obs(v=20.0, rows=[car(ahead(gap), 0.0, 20.0)]))[1])
    assert 0.0 < cmd < 1.0
    # That acceleration puts the ego exactly at the safe distance after the response.
    a = accel_of(cmd, limits, 20.0)
    assert rss.longitudinal_safe_distance(20.0, 20.0, DT, a, b_min, 4.5) == pytest.approx(gap)


def test_a_cut_in_inside_the_safe_distance_gets_the_proper_response() -> None:
    limits = EgoLimits()
    cfg = ShieldConfig(keep_right=False)  # rule 7 would follow the slower car on the left
    shield = Shield(ConstantController(0.0, 0.3), cfg, vehicle=limits, step_length_s=DT)
    gap = 12.0
    # Centred in the left lane and moving straight: not in the path, nothing to do.
    out = shield.act(make_obs(v=20.0, rows=[car(ahead(gap), W, 15.0)]))
    assert out.tolist() == pytest.approx([0.0, 0.3])
    # Moving right into the ego's lane (its right side already over the line): brake.
    out = shield.act(make_obs(v=20.0, rows=[car(ahead(gap), 2.3, 15.0, v_lat=-1.0)]))
    assert out[1] < 0.0 and shield.reasons["longitudinal"]
    assert limits.decel_at(-float(out[1])) >= rss.proper_braking(gap, 20.0, 15.0, 4.5) - 1e-9


def test_rule_7_follows_a_slower_car_on_the_left_above_60_kmh_only() -> None:
    limits = EgoLimits()
    shield = Shield(ConstantController(0.0, 0.3), vehicle=limits, step_length_s=DT)
    left_car = car(ahead(12.0), W, 15.0)  # centred in the lane to the left, 5 m/s slower
    out = shield.act(make_obs(v=20.0, rows=[left_car]))
    assert out[1] < 0.3 and shield.reasons["longitudinal"]
    # it brakes, at the ego's comfortable b_min (the command is float32)
    assert out[1] < 0.0
    assert limits.decel_at(-float(out[1])) == pytest.approx(shield.b_min_ego, rel=1e-5)
    # below 60 km/h passing on the right is allowed; a faster car on the left is no concern;
    # nor is one in the lane to the right
    for v, row in ((16.0, car(ahead(12.0), W, 10.0)), (20.0, car(ahead(12.0), W, 25.0))):
        out = shield.act(make_obs(v=v, rows=[row]))
        assert out.tolist() == pytest.approx([0.0, 0.3])
    out = shield.act(make_obs(v=20.0, rows=[car(ahead(12.0), -W, 15.0)]))
    assert out.tolist() == pytest.approx([0.0, 0.3])


# --------------------------------------------------------------------------------------------
# Lateral


def test_a_car_alongside_on_the_left_blocks_steering_left_but_not_right() -> None:
    cfg = ShieldConfig(lane_changes=False)
    row = car(1.0, 2.3, 20.0)  # overlapping along the lane, 0.5 m of lateral gap
    obs = make_obs(v=20.0, vy=0.4, rows=[row])  # drifting left at 0.4 m/s
    ego = ego_state(obs)
    other = parse_neighbours(obs, 9.0)[0]
    assert lateral_unsafe(ego, other, EgoLimits(), cfg, DT)
    left = Shield(ConstantController(0.5, 0.0), cfg, step_length_s=DT)
    out = left.act(obs)
    assert out[0] < 0.5 and left.reasons["lateral"]
    assert out[0] <= 0.0  # does not steer towards it at all (centred, aligned: hold)
    # Inside the lateral safe distance the ego must move away at least as the best recovery
    # does (about -0.07 here); steering away harder is free, and there is no braking.
    right = Shield(ConstantController(-0.1, 0.0), cfg, step_length_s=DT)
    assert right.act(obs).tolist() == pytest.approx([-0.1, 0.0])
    assert not right.reasons["lateral"]
    gentle = Shield(ConstantController(-0.02, 0.0), cfg, step_length_s=DT)
    assert gentle.act(obs)[0] < -0.02 and gentle.reasons["lateral"]
    # The same car with a safe lateral gap (centred in its lane, nobody drifting): free.
    free = Shield(ConstantController(0.05, 0.0), cfg, step_length_s=DT)
    assert free.act(make_obs(v=20.0, rows=[car(1.0, W, 20.0)]))[0] == pytest.approx(0.5 * 0.1)


# --------------------------------------------------------------------------------------------
# Road edge


def test_edge_bounds_keep_the_predicted_footprint_inside() -> None:
    limits, cfg = EgoLimits(), ShieldConfig()
    obs = make_obs(v=20.0, offset=-0.3, heading_error=0.02, lanes_left=0, lanes_right=0)
    ego = ego_state(obs)
    edges = road_edges(obs, ANGLES, ego)
    assert edges.measured
    assert edges.right == pytest.approx(0.5 * W - 0.3, abs=1e-4)
    assert edges.left == pytest.approx(0.5 * W + 0.3, abs=1e-4)
    assert edges.curvature == pytest.approx(0.0, abs=1e-6)
    lo, hi = edge_steering_bounds(ego, edges, limits, cfg.edge_horizon_s, cfg.road_edge_margin_m)
    assert -1.0 < lo < hi < 1.0
    top, bottom = predicted_lateral_extremes(ego, lo, limits, cfg.edge_horizon_s)
    assert bottom >= -(edges.right - cfg.road_edge_margin_m) - 1e-6
    _, bottom_more = predicted_lateral_extremes(ego, lo - 0.01, limits, cfg.edge_horizon_s)
    assert bottom_more < -(edges.right - cfg.road_edge_margin_m)  # lo is the tightest bound
    top, _ = predicted_lateral_extremes(ego, hi, limits, cfg.edge_horizon_s)
    assert top <= edges.left - cfg.road_edge_margin_m + 1e-6


def test_steady_lat_accel_solves_the_single_track_model() -> None:
    # K = 0: the kinematic bicycle, a = v^2 tan(delta) / L.
    kin = EgoLimits(understeer_gradient_rad_per_mps2=0.0)
    assert steady_lat_accel(20.0, 0.05, kin) == pytest.approx(400.0 * math.tan(0.05) / 2.7)
    # K = 0.0024 rad/(m/s^2), L = 2.7 m, v = 25 m/s, delta = 0.02 rad: small angles give
    # a = delta / (L / v^2 + K) = 0.02 / (0.00432 + 0.0024) = 2.976 m/s^2; the exact root of
    # delta = atan(L a / v^2) + K a lies a hair above it (atan is below its argument).
    lim = EgoLimits(wheelbase_m=2.7, understeer_gradient_rad_per_mps2=0.0024)
    a = steady_lat_accel(25.0, 0.02, lim)
    assert a == pytest.approx(0.02 / (2.7 / 625.0 + 0.0024), rel=1e-3)
    assert math.atan(2.7 * a / 625.0) + 0.0024 * a == pytest.approx(0.02, abs=1e-12)
    assert steady_lat_accel(25.0, -0.02, lim) == pytest.approx(-a)
    assert steady_lat_accel(0.05, 0.3, lim) == 0.0  # standing: no lateral acceleration


def _vehicle_model_excursions(cfg: ShieldConfig) -> list[tuple[float, float]]:
    """(predicted, real) left extreme [m] of the footprint: the env's vehicle model commanded
    ``cmd`` for one step from a straight, turning or flipping state, then steering right as
    hard as rule 8 allows until its course is back parallel; the prediction the shield's
    lateral and edge rules make of it (road straight along the heading at the decision)."""
    p = VehicleParams()
    model = VehicleModel(p)
    shield = Shield(ConstantController(0.0, 0.0), cfg, p, step_length_s=DT)
    lim = shield.limits

    def ext(psi: float) -> float:
        return 0.5 * lim.width_m * abs(math.cos(psi)) + 0.5 * lim.length_m * abs(math.sin(psi))

    out = []
    for v in (8.0, 20.0, 35.0):
        for prev in (-0.2, 0.0, 0.2):
            for cmd in (0.02, 0.1, 0.4, 1.0):
                st = model.reset(0.0, 0.0, 0.0, v)
                a_m = 0.0
                for _ in range(3 if prev else 0):
                    lo, hi = shield.grip_steer_bounds(st.speed, a_m)
                    c = min(max(prev, lo), hi)
                    model.step(st, c, 0.0, DT)
                    a_m = shield._lat_accel_after(st.speed, c, a_m)
                x0, y0, psi0 = st.x, st.y, st.psi
                lo, hi = shield.grip_steer_bounds(st.speed, a_m)
                c = min(max(cmd, lo), hi)
                course = math.atan2(st.vy, st.vx)
                ego = ego_state(make_obs(v=st.speed, offset=0.0))
                ego = type(ego)(
                    st.speed * math.cos(course),
                    st.speed * math.sin(course),
                    st.speed,
                    0.0,
                    0.0,
                    0.0,
                    W,
                    30.0,
                )
                top = shield._peaks(ego, c, 0.0)[0]
                real = ext(0.0)
                steer = c
                for _ in range(40):
                    model.step(st, steer, 0.0, DT)
                    a_m = shield._lat_accel_after(st.speed, steer, a_m)
                    y = -(st.x - x0) * math.sin(psi0) + (st.y - y0) * math.cos(psi0)
                    real = max(real, y + ext(st.psi - psi0))
                    if st.psi - psi0 + math.atan2(st.vy, st.vx) <= 0.0 and st.r <= 0.0:
                        break
                    steer = max(-1.0, shield.grip_steer_bounds(st.speed, a_m)[0])
                out.append((top, real))
    return out


def test_lateral_predictions_cover_the_vehicle_model() -> None:
    """Both lateral models (the kinematic one and ``lagged_lateral_model``, the default)
    bound what the env's car does within a few centimetres (both miss by 5-6 cm at most,
    inside the 0.3 m edge and 0.6 m vehicle margins), and the lagged one wastes less room."""
    kin = _vehicle_model_excursions(ShieldConfig(lagged_lateral_model=False))
    lag = _vehicle_model_excursions(ShieldConfig(lagged_lateral_model=True))
    for rows in (kin, lag):
        assert min(top - real for top, real in rows) >= -0.06
    excess_kin = sum(top - real for top, real in kin) / len(kin)
    excess_lag = sum(top - real for top, real in lag) / len(lag)
    assert 0.0 < excess_lag < 0.8 * excess_kin
    # From each state (4 commands, ascending) a bigger command is never predicted to move less.
    for i in range(0, len(lag), 4):
        tops = [top for top, _ in lag[i : i + 4]]
        assert tops == sorted(tops)


def kinematic_step(
    y: float, psi: float, v: float, steer: float, limits: EgoLimits, dt: float
) -> tuple[float, float]:
    """Kinematic bicycle (the shield's own prediction model) on a straight road, substeps."""
    n = 10
    for _ in range(n):
        r = v * math.tan(steer * limits.max_wheel_angle_rad) / limits.wheelbase_m
        cap = limits.lateral_accel_max_mps2 / v
        r = min(max(r, -cap), cap)
        y += v * math.sin(psi + 0.5 * r * dt / n) * dt / n
        psi += r * dt / n
    return y, psi


@pytest.mark.parametrize("lagged", [True, False])
@pytest.mark.parametrize("v0", [10.0, 20.0, 30.0])
@pytest.mark.parametrize("steer", [-1.0, -0.3, 0.4])
def test_the_road_edge_is_not_crossed(steer: float, v0: float, lagged: bool) -> None:
    """A one-lane road; the inner controller steers constantly to one side; the env's own car
    model drives (tyres, yaw lag, understeer: the shield's prediction is a model of it, not the
    car). Hovering at the clamp the real car eats into the 0.3 m margin (measured: down to
    0.21 m at 20 m/s and 0.11-0.13 m at 30 m/s with either lateral model), but it never
    reaches the edge."""
    cfg = ShieldConfig(lagged_lateral_model=lagged)
    shield = Shield(ConstantController(steer, 0.0), cfg, VehicleParams(), step_length_s=DT)
    model = VehicleModel(VehicleParams())
    st = model.reset(0.0, 0.0, 0.0, v0)
    half = 0.5 * W
    edge_gaps = []
    for _ in range(60):
        obs = make_obs(
            v=st.vx, vy=st.vy, offset=st.y, heading_error=-st.psi, lanes_left=0, lanes_right=0
        )
        out = shield.act(obs)
        model.step(st, float(out[0]), 0.3 if v0 < 25.0 else 0.0, DT)
        ext = 0.5 * W_CAR * abs(math.cos(st.psi)) + 0.5 * L_CAR * abs(math.sin(st.psi))
        edge_gaps.append(min(half - (st.y + ext), half + (st.y - ext)))
    assert min(edge_gaps) > 0.08  # never at the edge
    assert min(edge_gaps) < cfg.road_edge_margin_m + 0.1  # it did go towards the edge
    assert shield.reasons["edge"] or any(g < 0.5 for g in edge_gaps)


def curve_track(radius: float, left_room: float, right_room: float) -> np.ndarray:
    """Rangefinders [m] against a left curve of ``radius`` (edges concentric circles)."""
    track = []
    for a in ANGLES:
        th = math.radians(a)
        dy = math.sin(th)  # ray from (0, 0) at angle th; the curve is centred at (0, R)
        hits = []
        for rad in (radius - left_room, radius + right_room):
            # |(t dx, t dy) - (0, R)| = rad
            b = -2.0 * dy * radius
            c = radius * radius - rad * rad
            disc = b * b - 4.0 * c
            if disc >= 0.0:
                hits += [
                    t for t in ((-b - math.sqrt(disc)) / 2, (-b + math.sqrt(disc)) / 2) if t > 0
                ]
        track.append(min([200.0, *hits]))
    return np.array(track, np.float32)


def test_a_curved_edge_is_fitted() -> None:
    """Rays against a left curve of radius 100 m (edges concentric circles)."""
    radius, left_room, right_room = 100.0, 5.0, 5.0
    obs = make_obs(v=20.0, lanes_left=0, lanes_right=0)
    obs["track"] = curve_track(radius, left_room, right_room)
    edges = road_edges(obs, ANGLES, ego_state(obs))
    assert edges.curvature == pytest.approx(1.0 / radius, rel=0.25)
    assert edges.left == pytest.approx(left_room, abs=0.3)
    assert edges.right == pytest.approx(right_room, abs=0.3)


def test_too_fast_for_a_steady_curve_brakes_to_the_grip_speed() -> None:
    """R 100 m: 80 % of the 7.85 m/s^2 cornering limit allows sqrt(0.8 * 7.85 * 100) = 25 m/s
    (within the fit's accuracy); at 30 m/s the shield brakes once the curve has been seen for
    curvature_steps steps, at no more than b_min; at 20 m/s it does nothing."""
    cfg = ShieldConfig()
    fast = Shield(ConstantController(0.0, 1.0), cfg, step_length_s=DT)
    obs = make_obs(v=30.0, lanes_left=0, lanes_right=0, limit=40.0)
    obs["track"] = curve_track(100.0, 5.0, 5.0)
    outs = [fast.act(obs) for _ in range(cfg.curvature_steps)]
    assert all(o[1] == pytest.approx(1.0) for o in outs[:-1])  # not yet a steady curve
    assert outs[-1][1] < 0.0 and fast.reasons["speed"]
    assert fast.limits.decel_at(-float(outs[-1][1])) <= fast.b_min_ego + 0.5  # brake table step
    assert 20.0 < fast.max_speed(ego_state(obs), road_edges(obs, ANGLES, ego_state(obs))) < 30.0
    slow = Shield(ConstantController(0.0, 1.0), cfg, step_length_s=DT)
    obs20 = make_obs(v=20.0, lanes_left=0, lanes_right=0, limit=40.0)
    obs20["track"] = obs["track"]
    for _ in range(cfg.curvature_steps + 2):
        out = slow.act(obs20)
    assert not slow.reasons["speed"]
    # On a straight road nothing caps the speed (speed_limit_cap is off by default) ...
    free = Shield(ConstantController(0.0, 1.0), cfg, step_length_s=DT)
    for _ in range(cfg.curvature_steps + 2):
        out = free.act(make_obs(v=30.0, limit=25.0))
    assert out[1] == pytest.approx(1.0)
    # ... and with it, the lane's speed limit does.
    legal = Shield(
        ConstantController(0.0, 1.0), ShieldConfig(speed_limit_cap=True), step_length_s=DT
    )
    assert legal.act(make_obs(v=30.0, limit=25.0))[1] < 0.0 and legal.reasons["speed"]


def test_the_others_braking_is_at_least_the_emergency_floor() -> None:
    obs = make_obs(rows=[car(ahead(30.0), 0.0, 20.0, decel=4.5)])
    default = parse_neighbours(obs, 9.0, ShieldConfig().b_max_other_min_mps2)[0]
    assert default.decel == pytest.approx(9.0)
    assert parse_neighbours(obs, 9.0)[0].decel == pytest.approx(4.5)  # the column as given
    # So the default safe distance is the one against a leader braking at 9 m/s^2.
    shield = Shield(ConstantController(0.0, 1.0), step_length_s=DT)
    shield.act(obs)
    ego = ego_state(obs)
    want = shield.cfg.stop_margin_m + rss.longitudinal_safe_distance(
        20.0, 20.0, DT, shield.limits.drive_accel(20.0), shield.b_min_ego, 9.0
    )
    assert shield.ego_safe_distance(ego, default) == pytest.approx(want)


# --------------------------------------------------------------------------------------------
# MOBIL and lane changes


def test_the_inner_controller_crosses_lane_lines_only_into_acceptable_lanes() -> None:
    """Steering left at 0.3: free on an empty road; with a car in the left lane 15 m ahead
    at the ego's speed (inside the ego's safe distance: not safe), it is held in its lane.
    (Rule 8 off: 0.3 is above the grip's cap at 20 m/s, 0.196.)"""
    cfg = ShieldConfig(lane_changes=False, grip_steer_limit=False)
    empty = Shield(ConstantController(0.3, 0.0), cfg, step_length_s=DT)
    assert empty.act(make_obs(v=20.0, offset=0.5)).tolist() == pytest.approx([0.3, 0.0])
    blocked = Shield(ConstantController(0.3, 0.0), cfg, step_length_s=DT)
    obs = make_obs(v=20.0, offset=0.5, rows=[car(ahead(15.0), W, 20.0)])
    ego, others = ego_state(obs), parse_neighbours(obs, 9.0, 9.0)
    assert not blocked.lane_safe(ego, others, 1)
    out = blocked.act(obs)
    assert out[0] < 0.3 and blocked.reasons["lateral"]
    assert out[1] == pytest.approx(0.0)  # not in the path: no braking


def test_a_lane_change_at_highway_speed_is_gentle() -> None:
    """The change's steering makes the car cross at about lane_change_lat_speed_mps, not at
    full lock: at 30 m/s the first command is small."""
    cfg = ShieldConfig()
    shield = Shield(ConstantController(0.0, 0.5), cfg, step_length_s=DT)
    slow = car(ahead(40.0), 0.0, 15.0)
    out = shield.act(make_obs(v=30.0, limit=33.0, lanes_right=0, rows=[slow]))
    assert shield.last_commands["target_lane"][0] == 1.0
    assert 0.0 < out[0] < 0.2
    tr = shield.tracking
    e_max = cfg.lane_change_lat_speed_mps * tr.eta_1 * tr.e_scale_m / (tr.eta_2 * 30.0)
    assert out[0] == pytest.approx(tr.eta_2 * e_max / tr.e_scale_m, abs=1e-3)


def test_idm_and_mobil_by_hand() -> None:
    p = IdmParams()
    assert idm_acceleration(10.0, 20.0, None, 0.0, p) == pytest.approx(2.6 * (1 - 0.5**4))
    # Standing behind a standing car at exactly s0: a (1 - 0 - 1) = 0.
    assert idm_acceleration(0.0, 20.0, p.min_gap_m, 0.0, p) == pytest.approx(0.0)
    # A free left lane behind a slow leader: change (selfish and polite alike).
    ego = (0.0, 20.0, L_CAR)
    slow = (40.0, 10.0, L_CAR)
    for polite in (0.0, 0.5):
        res = mobil(ego, slow, None, None, None, v0=25.0, params=p, politeness=polite,
                    a_threshold=0.1, b_safe=4.0)  # fmt: skip
        assert res.change and res.safe and res.incentive > 0.1
    # A fast follower close behind in the target lane would brake harder than b_safe: refuse,
    # although the ego gains.
    fast = (-25.0, 25.0, L_CAR)
    res = mobil(ego, slow, None, None, fast, v0=25.0, params=p, politeness=0.0, a_threshold=0.1,
                b_safe=4.0)  # fmt: skip
    assert res.follower_accel_new < -4.0 and not res.safe and not res.change
    assert res.incentive > 0.1


def test_shield_overtakes_a_slow_leader_on_the_free_left_lane() -> None:
    # Right lane of three: there is no lane to the right.
    rows = [car(ahead(40.0), 0.0, 10.0)]
    obs = make_obs(v=20.0, lanes_left=2, lanes_right=0, rows=rows)
    shield = Shield(ConstantController(0.0, 0.3), step_length_s=DT)
    assert shield.lane_exists(ego_state(obs), road_edges(obs, ANGLES, ego_state(obs)), 1)
    assert not shield.lane_exists(ego_state(obs), road_edges(obs, ANGLES, ego_state(obs)), -1)
    out = shield.act(obs)
    assert shield.last_commands["target_lane"][0] == 1.0 and shield.reasons["lane_change"]
    assert out[0] > 0.0  # steering left
    # The same with a fast car close behind in the left lane: refused (b_safe and RSS).
    rows_f = [*rows, car(-25.0, W, 25.0)]
    refused = Shield(ConstantController(0.0, 0.3), step_length_s=DT)
    out = refused.act(make_obs(v=20.0, lanes_left=2, lanes_right=0, rows=rows_f))
    assert refused.last_commands["target_lane"][0] == 0.0 and out[0] == pytest.approx(0.0)
    # A slow car far behind in the left lane does not stop it.
    rows_ok = [*rows, car(-80.0, W, 20.0)]
    ok = Shield(ConstantController(0.0, 0.3), step_length_s=DT)
    ok.act(make_obs(v=20.0, lanes_left=2, lanes_right=0, rows=rows_ok))
    assert ok.last_commands["target_lane"][0] == 1.0
    # lane_changes = false: never.
    off = Shield(ConstantController(0.0, 0.3), ShieldConfig(lane_changes=False), step_length_s=DT)
    off.act(obs)
    assert off.last_commands["target_lane"][0] == 0.0


def test_closed_loop_overtake_ends_centred_in_the_left_lane_without_contact() -> None:
    """Kinematic ego (shield commands; the inner controller keeps its lane) behind a 12 m/s
    car on a 3-lane straight."""
    limits = EgoLimits()
    shield = Shield(TrackingController(), vehicle=limits, step_length_s=DT)
    x, y, psi, v = 0.0, 0.5 * W, 0.0, 20.0  # y from the right road edge
    x_l, y_l, v_l = 45.0, 0.5 * W, 12.0
    lanes_seen, gaps = set(), []
    for _ in range(150):
        lane = min(2, max(0, int(y // W)))
        offset = y - (lane + 0.5) * W
        row = car(x_l - x, y_l - (lane + 0.5) * W, v_l)
        obs = make_obs(v=v, offset=offset, heading_error=-psi, lanes_left=2 - lane,
                       lanes_right=lane, rows=[row])  # fmt: skip
        out = shield.act(obs)
        y, psi = kinematic_step(y, psi, max(v, 0.5), float(out[0]), limits, DT)
        x += v * math.cos(psi) * DT
        v = max(0.0, v + accel_of(float(out[1]), limits, v) * DT)
        x_l += v_l * DT
        lanes_seen.add(lane)
        if abs(y - y_l) < W_CAR:
            gaps.append(x_l - x - L_CAR)
    assert lanes_seen == {0, 1}
    assert abs(y - 1.5 * W) < 0.3 and abs(psi) < 0.05
    assert not gaps or min(gaps) > 0.0
    assert x > x_l  # overtaken
    assert shield.last_commands["target_lane"][0] == 0.0  # the change has ended


# --------------------------------------------------------------------------------------------
# Configuration


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("politeness", 2.0),
        ("b_lat_min_mps2", 0.0),
        ("rho_s", math.nan),
        ("b_min_ego_fraction", 1.5),
        ("road_edge_margin_m", -0.1),
        ("lane_changes", "yes"),
    ],
)
def test_config_errors_name_key_and_value(key: str, value: object) -> None:
    with pytest.raises(ConfigError) as err:
        ShieldConfig(**{key: value})  # type: ignore[arg-type]
    assert err.value.key_path == key and key in str(err.value) and repr(value) in str(err.value)


def test_config_cross_checks_and_shield_checks() -> None:
    with pytest.raises(ConfigError, match="b_safe_mps2"):
        ShieldConfig(b_safe_mps2=10.0)
    with pytest.raises(ConfigError, match="unknown key"):
        ShieldConfig.from_dict({"rho": 1.0})
    with pytest.raises(ConfigError, match=r"rho_s = 0\.05.*step length"):
        Shield(ConstantController(), ShieldConfig(rho_s=0.05), step_length_s=0.1)
    with pytest.raises(ConfigError, match=r"b_min_ego_mps2 = 20\.0"):
        Shield(ConstantController(), ShieldConfig(b_min_ego_mps2=20.0))
    with pytest.raises(ConfigError, match="step_length_s"):
        Shield(ConstantController(), step_length_s=0.0)
    with pytest.raises(ConfigError, match="brake_decel_mps2"):
        EgoLimits(brake_decel_mps2=(0.0, 1.0))
    shield = Shield(ConstantController(), ShieldConfig(rho_s=0.5), step_length_s=0.1)
    assert shield.rho_s == 0.5
    assert Shield(ConstantController(), step_length_s=0.2).rho_s == 0.2


def test_reset_forgets_the_lane_change_and_resets_the_inner() -> None:
    class Counting(ConstantController):
        resets = 0

        def reset(self, seed: int | None = None) -> None:
            Counting.resets += 1

    shield = Shield(Counting(0.0, 0.3), step_length_s=DT)
    shield.act(make_obs(v=20.0, lanes_left=2, lanes_right=0, rows=[car(ahead(40.0), 0.0, 10.0)]))
    assert shield.last_commands["target_lane"][0] == 1.0
    shield.reset(seed=3)
    assert Counting.resets == 1
    out = shield.act(make_obs(v=20.0, lanes_left=2, lanes_right=0))
    assert shield.last_commands["target_lane"][0] == 0.0 and out[0] == pytest.approx(0.0)


def test_far_lane_check_waits_for_a_car_alongside_beyond_the_target_lane() -> None:
    """An on-ramp car two lanes to the right, alongside (1 m ahead bumper to bumper), may merge
    into the lane the ego would change into: with ``far_lane_check`` that lane is not safe
    until the car is more than ``far_lane_margin_m`` (2.5 m) away along the lane; a car two
    lanes over on the other side, or beyond the margin, changes nothing; off, only the
    target lane counts."""
    ramp_car = car(ahead(1.0), -2 * W, 20.0)
    obs = make_obs(v=20.0, lanes_left=1, lanes_right=2, rows=[ramp_car])
    ego, others = ego_state(obs), parse_neighbours(obs, 9.0)
    on = Shield(ConstantController(0.0, 0.0), ShieldConfig(), step_length_s=DT)  # the default
    off = Shield(ConstantController(0.0, 0.0), ShieldConfig(far_lane_check=False), step_length_s=DT)
    assert off.lane_safe(ego, others, -1)
    assert not on.lane_safe(ego, others, -1)
    assert on.far_lane_alongside(ego, others, -1) and not on.far_lane_alongside(ego, others, 1)
    assert on.lane_safe(ego, others, 1)  # the lane on the left has nobody beyond it
    # Behind by 2.6 m bumper to bumper (more than the margin): no longer alongside.
    behind = parse_neighbours(make_obs(v=20.0, rows=[car(-ahead(2.6), -2 * W, 20.0)]), 9.0)
    assert not on.far_lane_alongside(ego, behind, -1)
    with pytest.raises(ConfigError, match="far_lane_margin_m"):
        ShieldConfig(far_lane_margin_m=-1.0)


def test_mobil_b_safe_refuses_a_change_that_rss_would_allow() -> None:
    """Slow traffic: the new follower (10 m/s, 14 m behind bumper to bumper) keeps its RSS
    distance to the 3 m/s ego, but IDM says it would brake at more than b_safe = 4 m/s^2."""
    # selfish: only the safety criterion can refuse; RSS without the standstill margin
    cfg = ShieldConfig(politeness=0.0, stop_margin_m=0.0)
    slow = car(ahead(10.0), 0.0, 0.5)
    follower_gap = 14.0
    rows = [slow, car(-(follower_gap + L_CAR), W, 10.0)]
    obs = make_obs(v=3.0, lanes_left=1, lanes_right=0, rows=rows)
    shield = Shield(ConstantController(0.0, 0.2), cfg, step_length_s=DT)
    ego, others = ego_state(obs), parse_neighbours(obs, 9.0)
    assert shield.lane_safe(ego, others, 1)  # RSS: fine
    a_new = idm_acceleration(10.0, 25.0, follower_gap, 3.0, cfg.idm)
    assert a_new < -cfg.b_safe_mps2  # MOBIL: not
    shield.act(obs)
    assert shield.last_commands["target_lane"][0] == 0.0
    # With the follower farther back the change is made.
    rows[1] = car(-(30.0 + L_CAR), W, 10.0)
    shield.act(make_obs(v=3.0, lanes_left=1, lanes_right=0, rows=rows))
    assert shield.last_commands["target_lane"][0] == 1.0


def test_the_inner_controllers_own_records_are_kept() -> None:
    inner = ConstantController(0.2, 0.4)
    inner.last_commands = {"learning": np.array([0.2, 0.4], np.float32)}  # type: ignore[attr-defined]
    shield = Shield(inner, step_length_s=DT)
    shield.act(make_obs())
    assert shield.last_commands["inner/learning"].tolist() == pytest.approx([0.2, 0.4])
    assert set(shield.last_commands) >= {"inner", "shield", "flags", "gap", "safe_distance"}


# ------------------------------------------------------------------ rule 3b: tight junction turns
def _right_turn_path(radius: float, start: float) -> np.ndarray:
    """``pathAhead`` points: straight for ``start`` metres, then a right arc of ``radius``."""
    from drl_safety.env.sensors import PATH_AHEAD_M

    pts = []
    for d in PATH_AHEAD_M:
        if d <= start:
            pts.append((d, 0.0))
        else:
            a = (d - start) / radius
            pts.append((start + radius * math.sin(a), -radius * (1.0 - math.cos(a))))
    return np.asarray(pts, np.float32)


def test_rule_3b_steers_along_the_path_before_a_tight_turn() -> None:
    """A junction path of radius 5 m, 3 m ahead at 8 m/s: the shield replaces the inner
    command's steering by pure pursuit (right, flag ``turn``) and slows down for the arc;
    10 m ahead at 2 m/s (outside 2 s and 6 m) the inner command passes unchanged."""
    from drl_safety.controllers.shield import FLAG_NAMES
    from drl_safety.env.sensors import PATH_AHEAD_KEY, TURN_AHEAD_KEY

    shield = Shield(ConstantController(0.0, 1.0))
    obs = make_obs(v=8.0, lanes_left=0, lanes_right=0)
    obs[TURN_AHEAD_KEY] = np.array([3.0, 5.0], np.float32)
    obs[PATH_AHEAD_KEY] = _right_turn_path(5.0, 3.0)
    steer, accel = shield.act(obs)
    flags = shield.last_commands["flags"]
    assert steer < -0.2 and flags[FLAG_NAMES.index("turn")] == 1.0
    assert accel < 0.0 and flags[FLAG_NAMES.index("speed")] == 1.0
    shield.reset()
    slow = make_obs(v=2.0, lanes_left=0, lanes_right=0)
    slow[TURN_AHEAD_KEY] = np.array([10.0, 5.0], np.float32)
    slow[PATH_AHEAD_KEY] = _right_turn_path(5.0, 10.0)
    assert shield.act(slow)[0] == 0.0
    assert shield.last_commands["flags"][FLAG_NAMES.index("turn")] == 0.0


def test_rule_3b_is_off_without_a_tight_turn() -> None:
    """A wide junction path (radius 100 m), or no pathAhead key: rule 3b does nothing."""
    from drl_safety.env.sensors import PATH_AHEAD_KEY, TURN_AHEAD_KEY

    shield = Shield(ConstantController(0.2, 0.0))
    obs = make_obs(v=10.0, lanes_left=0, lanes_right=0)
    obs[TURN_AHEAD_KEY] = np.array([0.0, 100.0], np.float32)
    obs[PATH_AHEAD_KEY] = _right_turn_path(100.0, 0.0)
    assert shield.act(obs)[0] == pytest.approx(0.2)
    shield.reset()
    obs[TURN_AHEAD_KEY] = np.array([0.0, 5.0], np.float32)
    del obs[PATH_AHEAD_KEY]
    assert shield.act(obs)[0] == pytest.approx(0.2)


def test_rule_8_caps_steering_at_the_grip_of_the_speed() -> None:
    """By hand, default car (L 2.7 m, cornering limit 7.848 m/s^2, understeer gradient
    K = 1400 / 2.7 (1.5 / 90 000 - 1.2 / 100 000) = 0.0024198 rad/(m/s^2), full lock
    0.366519 rad): held, at 22 m/s atan(2.7 x 7.848 / 22^2) + K 7.848 = 0.043749 + 0.018990 =
    0.062742 rad = 0.17118 of full lock; at 30 m/s 0.11604; at 5 m/s full lock.

    One step (response time 0.1 s, yaw lag 0.2 s: e = exp(-0.5) = 0.60653) from a car going
    straight may ask for the lateral acceleration 7.848 / (1 - e) = 19.946 m/s^2 (it gets only
    1 - e of the way there before the next decision): atan(2.7 x 19.946 / 484) + K 19.946 =
    0.159073 rad = 0.43402 of lock. Once the model says the car is at the limit, the held cap
    0.17118 is the bound on that side and the other side opens to -0.69416. (All at the grip
    fraction 1.0; the default, 1.25, scales the lateral accelerations.)"""
    assert ShieldConfig().grip_steer_limit and ShieldConfig().grip_lat_accel_fraction == 1.25
    shield = Shield(
        ConstantController(0.9, 0.0), ShieldConfig(grip_lat_accel_fraction=1.0), step_length_s=DT
    )
    assert shield.limits.understeer_gradient_rad_per_mps2 == pytest.approx(0.0024198, rel=1e-4)
    assert shield.grip_steer_cap(22.0) == pytest.approx(0.17118, rel=1e-4)
    assert shield.grip_steer_cap(30.0) == pytest.approx(0.11604, rel=1e-4)
    assert shield.grip_steer_cap(5.0) == 1.0
    assert shield.grip_steer_cap(0.0) == 1.0
    assert shield.grip_steer_bounds(22.0, 0.0) == pytest.approx((-0.43402, 0.43402), abs=1e-4)
    assert shield.grip_steer_bounds(22.0, 7.848) == pytest.approx((-0.69416, 0.17118), abs=1e-4)
    grip = FLAG_NAMES.index("grip")
    out = shield.act(make_obs(v=22.0))  # 0.9 from straight: capped at 0.434
    assert out[0] == pytest.approx(0.43402, abs=1e-3)
    assert shield.last_commands["flags"][grip] == 1.0
    for _ in range(30):  # held: the model's lateral acceleration settles at the limit
        out = shield.act(make_obs(v=22.0))
    assert out[0] == pytest.approx(0.17118, abs=1e-3)
    flipper = Shield(
        ConstantController(0.3, 0.0), ShieldConfig(grip_lat_accel_fraction=1.0), step_length_s=DT
    )
    assert flipper.act(make_obs(v=22.0))[0] == pytest.approx(0.3)  # a short 0.3 is left alone
    assert flipper.last_commands["flags"][grip] == 0.0
    off = Shield(
        ConstantController(0.9, 0.0), ShieldConfig(grip_steer_limit=False), step_length_s=DT
    )
    off.act(make_obs(v=22.0))
    assert off.last_commands["flags"][grip] == 0.0
    # Half the grip: the held cap's lateral acceleration halves.
    half = Shield(
        ConstantController(0.9, 0.0), ShieldConfig(grip_lat_accel_fraction=0.5), step_length_s=DT
    )
    expected = (math.atan(2.7 * 3.924 / 22.0**2) + 0.0024197531 * 3.924) / 0.366519
    assert half.grip_steer_cap(22.0) == pytest.approx(expected, rel=1e-6)


def test_rule_8_keeps_the_car_inside_its_grip_on_the_env_model() -> None:
    """On the env's own car (world/vehicle.py, non-linear tyres), steering held at the default
    cap (fraction 1.25) from 15 to 40 m/s peaks at 90-98 % of the cornering limit; full lock
    at 30 m/s goes past it (the transient grip, up to mu g) and scrubs off more than 5 m/s in
    3 s."""
    model = VehicleModel(VehicleParams())
    shield = Shield(ConstantController(0.0, 0.0), step_length_s=DT)
    for v in (15.0, 20.0, 30.0, 40.0):
        cap = shield.grip_steer_cap(v)
        s = model.reset(0.0, 0.0, 0.0, v)
        peak = 0.0
        for _ in range(50):
            s = model.step(s, cap, 0.0, DT)
            peak = max(peak, abs(s.ay))
        assert 0.9 * 7.848 <= peak <= 0.98 * 7.848, (v, peak)
    s_lock = model.reset(0.0, 0.0, 0.0, 30.0)
    peak = 0.0
    for _ in range(30):
        s_lock = model.step(s_lock, 1.0, 0.0, DT)
        peak = max(peak, abs(s_lock.ay))
    assert peak > 7.848
    assert s_lock.speed < 25.0


# Rule 9: evade a car closing in from the side


def _evading(**cfg: object) -> Shield:
    config = ShieldConfig(evade_intruders=True, lane_changes=False, keep_right=False, **cfg)
    return Shield(ConstantController(0.0, 0.5), config, step_length_s=DT)


def test_rule_9_finds_the_intruder_by_hand() -> None:
    """A car in the left lane (d = W = 3.2 m: lateral gap 3.2 - 1.8 = 1.4 m) moving right at
    1 m/s touches in 1.4 s: an intruder when it overlaps the ego along the lane meanwhile;
    not when it keeps its lane, moves away, is too slow sideways or passes clear ahead."""
    shield = _evading()
    ego = ego_state(make_obs(v=20.0))

    def found(row: list[float]) -> tuple[Other, float, float] | None:
        return shield.intruder(ego, parse_neighbours({"neighbours": neighbours_array([row])}, 4.5))

    hit = found(car(2.0, W, 20.0, v_lat=-1.0))
    assert hit is not None and hit[1] == 1.0 and hit[2] == pytest.approx(1.4)
    assert found(car(2.0, -W, 20.0, v_lat=1.0))[1] == -1.0  # from the right
    assert found(car(2.0, W, 20.0)) is None  # keeps its lane
    assert found(car(2.0, W, 20.0, v_lat=1.0)) is None  # moves away
    assert found(car(2.0, W, 20.0, v_lat=-0.2)) is None  # below evade_closing_min_mps
    assert found(car(2.0, W + 3.0, 20.0, v_lat=-1.0)) is None  # 4.4 s away: past the horizon
    # 30 m ahead at the same speed: never alongside before contact (rule 1's business).
    assert found(car(30.0, W, 20.0, v_lat=-1.0)) is None
    # 30 m ahead but 20 m/s slower: the ego comes alongside within the 1.4 s.
    assert found(car(30.0, W, 0.0, v_lat=-1.0)) is not None


def test_rule_9_changes_lane_away_where_it_can_else_moves_over_in_its_lane() -> None:
    """With a free lane on the right the shield starts a lane change to it (target -1) and
    steers right; with no lane there it steers right within its own lane; the flag is set."""
    evade = FLAG_NAMES.index("evade")
    intruder = car(2.0, W, 20.0, v_lat=-1.0)
    free = _evading()
    out = free.act(make_obs(v=20.0, lanes_right=1, rows=[intruder]))
    assert free.last_commands["target_lane"][0] == -1.0
    assert out[0] < 0.0 and free.last_commands["flags"][evade] == 1.0
    boxed = _evading()
    out = boxed.act(make_obs(v=20.0, lanes_right=0, rows=[intruder]))
    assert boxed.last_commands["target_lane"][0] == 0.0
    assert out[0] < 0.0 and boxed.last_commands["flags"][evade] == 1.0
    # A lane on the right that does not continue along the route (an on-ramp's acceleration
    # lane, laneChoice [lanesLeft, lanesRight, left, here, right continues, inJunction]): no
    # change into it, the ego moves over in its own lane.
    ending = make_obs(v=20.0, lanes_right=1, rows=[intruder])
    ending[LANE_CHOICE_KEY] = np.array([1, 1, 1, 1, 0, 0], np.float32)
    kept = _evading()
    out = kept.act(ending)
    assert kept.last_commands["target_lane"][0] == 0.0
    assert out[0] < 0.0 and kept.last_commands["flags"][evade] == 1.0
    ending[LANE_CHOICE_KEY] = np.array([1, 1, 1, 1, 1, 0], np.float32)  # it continues: change
    goes = _evading()
    goes.act(ending)
    assert goes.last_commands["target_lane"][0] == -1.0
    off = Shield(
        ConstantController(0.0, 0.5),
        ShieldConfig(lane_changes=False, keep_right=False, evade_intruders=False),
        step_length_s=DT,
    )
    out = off.act(make_obs(v=20.0, lanes_right=0, rows=[intruder]))
    assert out[0] == pytest.approx(0.0) and off.last_commands["flags"][evade] == 0.0


def test_rule_9_drops_back_or_passes_whichever_clears_sooner() -> None:
    """No lane to escape to. A car alongside 2 m ahead (centres) at the ego's speed: dropping
    back needs the gap to grow by 0.5 (4.6 + 4.6) + 1 - 2 = 3.6 m, braking clears it before
    passing would (passing needs 7.6 m at the drive's 2-3 m/s^2): it brakes. The same car
    2 m behind and 5 m/s slower is passed: no braking (the inner 0.5 stands)."""
    ahead_car = car(2.0, W, 20.0, v_lat=-1.0)
    s1 = _evading()
    out = s1.act(make_obs(v=20.0, lanes_right=0, rows=[ahead_car]))
    assert out[1] < 0.0
    behind_slow = car(-2.0, W, 15.0, v_lat=-1.0)
    s2 = _evading()
    out = s2.act(make_obs(v=20.0, lanes_right=0, rows=[behind_slow]))
    assert out[1] == pytest.approx(0.5)
    # Contact 0.5 s away: b_min cannot drop back 3.6 m in time (0.5 b t^2 = 0.56 m), so
    # full brake.
    close = car(2.0, 1.8 + 0.5, 20.0, v_lat=-1.0)
    s3 = _evading()
    out = s3.act(make_obs(v=20.0, lanes_right=0, rows=[close]))
    assert out[1] == pytest.approx(-1.0)


def test_incentive_memory_changes_lanes_once_it_is_safe_after_the_leader_braked() -> None:
    """Stop-and-go in the ego's lane, the left lane flowing: while the leader brakes the left
    lane is the better one (MOBIL's incentive, 13 m/s^2, clipped to 4.5) but a car 10 m behind
    in it makes it unsafe by RSS; once that car has passed and the leader is back at the left
    lane's speed, this step's incentive is 0 and plain MOBIL stays. With
    ``incentive_memory_s`` 3 s the average of the last steps still wants the left lane (20
    steps at 4.5 m/s^2: 4.5 (1 - (29/30)^20) = 2.2), and the ego changes at the first safe
    step, as SUMO's LC2013 does with its accumulated speed gain."""
    left_leader = car(ahead(25.0), W, 15.0)
    # 10 m behind in the left lane at the ego's speed: inside RSS, mild for MOBIL (-5.7 m/s^2)
    braking = [car(ahead(15.0), 0.0, 5.0), left_leader, car(-(L_CAR + 10.0), W, 15.0)]
    flowing = [car(ahead(25.0), 0.0, 15.0), left_leader]

    def target_after(cfg: ShieldConfig) -> list[float]:
        shield = Shield(ConstantController(0.0, 0.3), cfg, step_length_s=DT)
        seen = []
        for rows in [braking] * 20 + [flowing]:
            shield.act(make_obs(v=15.0, lanes_left=1, lanes_right=0, rows=rows))
            seen.append(float(shield.last_commands["target_lane"][0]))
        return seen

    plain = target_after(ShieldConfig())
    memory = target_after(ShieldConfig(incentive_memory_s=3.0))
    assert plain == [0.0] * 21
    assert memory == [0.0] * 20 + [1.0]
    one_step = Shield(ConstantController(0.0, 0.3), ShieldConfig(incentive_memory_s=3.0))
    one_step.act(make_obs(v=15.0, lanes_left=1, lanes_right=0, rows=flowing))
    assert one_step.last_commands["target_lane"][0] == 0.0  # nothing remembered: no change
    with pytest.raises(ConfigError, match="incentive_memory_s"):
        ShieldConfig(incentive_memory_s=-1.0)
