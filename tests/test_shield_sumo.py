"""The safety shield (drl_safety.controllers.shield) in real SUMO: the issue's behaviour tests.

Each test writes a scenario TOML on a builtin net, wraps a constant inner controller (one that
would crash on its own) in the shield, and runs one episode through the experiment runner, so
the shield sees the env's real ``neighbours`` observation, rangefinders and vehicle dynamics.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from drl_safety.controllers.constant import ConstantController
from drl_safety.controllers.shield import EgoLimits, EgoState, Other, Shield, ShieldConfig
from drl_safety.experiments.runner import make_env_for, run_episode
from drl_safety.experiments.scenario import Scenario, load_scenario
from drl_safety.world.vehicle import VehicleParams

pytestmark = pytest.mark.sumo

V0 = 20.0  # [m/s] the ego's (and the other car's) start speed
L_CAR, W_CAR = 4.6, 1.8  # [m] the ego and SUMO's passenger cars (vType length 4.6 here)


def _scenario(tmp_path: Path, body: str, name: str) -> Scenario:
    path = tmp_path / f"{name}.toml"
    path.write_text(f'name = "{name}"\n' + body)
    return load_scenario(path)


def _run(
    scenario: Scenario, steer: float, accel: float, cfg: ShieldConfig
) -> tuple[dict[str, Any], pd.DataFrame, Shield]:
    return _run_inner(scenario, ConstantController(steer, accel), cfg)


class _Hiding:
    """Runs ``shield`` on observations without the keys ``hidden`` (a shield without those
    sensors); the inner controller still gets them all."""

    def __init__(self, shield: Shield, hidden: tuple[str, ...]) -> None:
        self.shield, self.hidden, self.name = shield, hidden, shield.name

    def reset(self, seed: int | None = None) -> None:
        self.shield.reset(seed)

    def act(self, obs: Any) -> Any:
        self.shield.inner = _Fixed(self.shield.inner, obs)
        try:
            return self.shield.act({k: v for k, v in obs.items() if k not in self.hidden})
        finally:
            self.shield.inner = self.shield.inner.inner

    @property
    def last_commands(self) -> dict[str, Any]:
        return self.shield.last_commands


class _Fixed:
    """``inner`` acting on ``obs`` whatever it is passed."""

    def __init__(self, inner: Any, obs: Any) -> None:
        self.inner, self.obs = inner, obs

    def act(self, obs: Any) -> Any:
        del obs
        return self.inner.act(self.obs)


def _run_inner(
    scenario: Scenario, inner: Any, cfg: ShieldConfig, hidden: tuple[str, ...] = ()
) -> tuple[dict[str, Any], pd.DataFrame, Shield]:
    shield = Shield(inner, cfg, VehicleParams(), step_length_s=scenario.step_length_s)
    controller: Any = _Hiding(shield, hidden) if hidden else shield
    env = make_env_for(scenario, controller)
    try:
        record, trace = run_episode(env, controller, seed=0, trace=True)
    finally:
        env.close()
    assert trace is not None
    return record, trace, shield


def test_a_leader_braking_at_its_maximum_from_exactly_the_safe_distance_is_not_hit(
    tmp_path: Path,
) -> None:
    """Full throttle behind a leader at the same speed, exactly the shield's RSS safe distance
    ahead, that brakes at 9 m/s^2 (SUMO's passenger emergencyDecel, the most the shield
    assumes of anyone) to a stop 0.2 s later."""
    cfg = ShieldConfig(lane_changes=False)
    probe = Shield(ConstantController(0.0, 1.0), cfg, VehicleParams(), step_length_s=0.1)
    ego = EgoState(V0, 0.0, V0, 0.0, 0.0, 0.0, 3.2, 25.0)
    leader = Other(50.0, 0.0, V0, 0.0, L_CAR, W_CAR, cfg.b_max_other_min_mps2)
    gap = probe.ego_safe_distance(ego, leader)
    assert 20.0 < gap < 40.0  # what RSS says at 20 m/s (not a vacuous test)
    sc = _scenario(
        tmp_path,
        f"""net = "straight_3lane"
ego_route = ["s0"]
duration_s = 12.0
[ego]
lane = 1
speed_mps = {V0}
start_pos_m = 20.0
[[events]]
type = "braking_leader"
gap_m = {gap:.3f}
speed_mps = {V0}
brake_at_s = 0.2
decel_mps2 = 9.0
to_speed_mps = 0.0
""",
        "braking_leader_at_safe_distance",
    )
    record, trace, _ = _run(sc, 0.0, 1.0, cfg)
    assert record["collision"] == 0, record
    assert record["off_road"] == 0
    assert record["min_gap_m"] > 0.0
    # It braked as soon as the leader did, with the proper response (about 4.5 m/s^2 here:
    # enough to stop behind the leader's stopping point, not a panic stop) ...
    assert trace["shield_accel"].iloc[2] < -0.3
    assert trace["flags_1"].iloc[2] == 1.0
    # ... and stopped behind the stopped leader, close to it (not braking much harder than
    # needed).
    assert trace["speed_mps"].iloc[-1] < 0.5
    assert 0.5 < trace["min_gap_m"].iloc[-1] < 5.0  # about the standstill margin
    assert trace["shield_accel"].iloc[0] > 0.95  # safe at first: (to rounding) untouched


def test_a_car_alongside_is_not_steered_into(tmp_path: Path) -> None:
    """The inner controller steers left all the time; a car drives alongside in the left
    lane at the same speed (centres level)."""
    sc = _scenario(
        tmp_path,
        f"""net = "straight_3lane"
ego_route = ["s0"]
duration_s = 8.0
[ego]
lane = 1
speed_mps = {V0}
start_pos_m = 50.0
[[events]]
type = "slow_vehicle"
ahead_m = 0.0
speed_mps = {V0}
lane = 2
""",
        "car_alongside",
    )
    cfg = ShieldConfig(lane_changes=False)
    record, trace, _ = _run(sc, 0.3, 0.3, cfg)
    assert record["collision"] == 0, record
    assert record["off_road"] == 0
    assert trace["flags_2"].max() == 1.0  # the lateral rule acted
    beside = trace[trace["min_gap_m"] < 2.0]
    assert len(beside) >= 8  # the car really was alongside for a while (0.8 s or more)
    # While it is beside: the ego stays in its lane, its footprint inside the lane line.
    assert (beside["lane_index"] == 1).all()
    assert (beside["lane_offset_m"] + 0.5 * W_CAR < 1.6 + 0.1).all()


@pytest.mark.parametrize("steer", [-0.3, 0.5])
def test_the_road_edge_is_not_crossed(tmp_path: Path, steer: float) -> None:
    """A one-lane road; the inner controller steers constantly to one side at 20 m/s."""
    sc = _scenario(
        tmp_path,
        f"""net = "straight_1lane"
ego_route = ["s0"]
duration_s = 8.0
[ego]
speed_mps = {V0}
""",
        "edge",
    )
    record, trace, shield = _run(sc, steer, 0.0, ShieldConfig())
    assert record["termination"] == "time_limit", record
    assert record["off_road"] == 0
    assert trace["flags_3"].max() == 1.0  # the edge rule acted
    half_lane = 0.5 * 3.2
    outer = (trace["lane_offset_m"].abs() + 0.5 * W_CAR).max()
    assert outer < half_lane  # the footprint stayed on the (one-lane) road
    assert outer > half_lane - shield.cfg.road_edge_margin_m - 0.3  # it went to the margin


def test_a_cut_in_inside_the_safe_distance_gets_the_proper_response(tmp_path: Path) -> None:
    """A slower car cuts in from the left 8 m ahead; the shield brakes at least as hard as
    RSS's proper braking, and any contact is the other car's fault."""
    sc = _scenario(
        tmp_path,
        f"""net = "straight_3lane"
ego_route = ["s0"]
duration_s = 10.0
[ego]
lane = 1
speed_mps = {V0}
start_pos_m = 20.0
[[events]]
type = "cut_in"
side = "left"
ahead_m = 8.0
speed_mps = 14.0
at_s = 1.0
""",
        "cut_in_close",
    )
    cfg = ShieldConfig(lane_changes=False)
    record, trace, shield = _run(sc, 0.0, 0.5, cfg)
    braking = trace[(trace["flags_1"] == 1.0) & (trace["shield_accel"] < 0.0)]
    assert len(braking) > 0  # it answered the cut-in by braking
    first = braking.iloc[0]
    assert first["t_s"] < 2.5  # promptly
    # Where the gap was inside the safe distance, braking was at least the proper braking:
    # a brake command whose deceleration covers RSS's for that gap and those speeds.
    limits = EgoLimits.from_vehicle(VehicleParams())
    assert limits.decel_at(-float(trace["shield_accel"].min())) > 4.0
    if record["collision"]:
        assert record["ego_at_fault"] == 0, record
    assert record["off_road"] == 0
    assert shield.intervened is not None


@pytest.mark.parametrize(
    ("car_speed", "keep_right", "passes"),
    [(22.0, True, False), (22.0, False, True), (14.0, True, True)],
)
def test_no_overtaking_on_the_right_above_60_kmh(
    tmp_path: Path, car_speed: float, keep_right: bool, passes: bool
) -> None:
    """Rule 7: full throttle from 25 m/s behind a slower car in the lane to the left. Above
    60 km/h the shield follows it instead of passing (SUMO's lcOvertakeRight 0); with the
    rule off, or with the car below 60 km/h (SUMO's congested exception), the ego passes."""
    sc = _scenario(
        tmp_path,
        f"""net = "straight_3lane"
ego_route = ["s0"]
duration_s = 12.0
[ego]
lane = 1
speed_mps = 25.0
start_pos_m = 20.0
[[events]]
type = "slow_vehicle"
ahead_m = 20.0
speed_mps = {car_speed}
lane = 2
""",
        "keep_right",
    )
    cfg = ShieldConfig(lane_changes=False, keep_right=keep_right)
    record, trace, _ = _run(sc, 0.0, 1.0, cfg)
    assert record["collision"] == 0, record
    # the car's front started 20 m + one car length ahead of the ego's and gains car_speed t;
    # the ego's front gains its displacement along the straight road
    moved = (
        (trace["x_m"] - trace["x_m"].iloc[0]) ** 2 + (trace["y_m"] - trace["y_m"].iloc[0]) ** 2
    ) ** 0.5
    lead = 20.0 + L_CAR + car_speed * (trace["t_s"] - trace["t_s"].iloc[0])
    ahead_of_it = bool((moved > lead).any())
    assert ahead_of_it == passes
    if not passes:
        assert trace["flags_1"].max() == 1.0
        assert trace["speed_mps"].iloc[-20:].mean() == pytest.approx(car_speed, abs=1.5)


class _BangBang:
    """Full lock one way for 0.4 s, then the other way, at full throttle: a bang-bang learner."""

    name = "bang_bang"

    def __init__(self) -> None:
        self._step = 0

    def reset(self, seed: int | None = None) -> None:
        self._step = 0

    def act(self, obs: Any) -> Any:
        import numpy as np

        self._step += 1
        return np.array([1.0 if (self._step // 4) % 2 == 0 else -1.0, 1.0], np.float32)


@pytest.mark.parametrize("grip", [False, True])
def test_rule_8_keeps_a_bang_bang_steerer_inside_its_grip(tmp_path: Path, grip: bool) -> None:
    """At 25 m/s on the empty highway, full throttle and full lock flipping every 0.4 s: the
    other rules keep the car on the road, but it scrubs along at the tyres' limit (measured:
    7.5 m/s^2 of 7.85, 23 m/s); with rule 8 it stays inside the grip (5.6 m/s^2) and keeps
    its speed (27.6 m/s), the shield changing every command (intervention 1.0). In the car
    without the kickdown: with it, full throttle in 2nd leaves the rear tyres less grip for
    cornering, and the unshielded car scrubs at 0.88 of the limit instead."""
    scenario = _scenario(
        tmp_path,
        'net = "highway"\nduration_s = 8.0\n[ego]\nlane = 1\nspeed_mps = 25.0\n'
        "[vehicle]\nkickdown_rpm = 0.0\n",
        f"bang_bang_{grip}",
    )
    record, _, _ = _run_inner(scenario, _BangBang(), ShieldConfig(grip_steer_limit=grip))
    a_lat_max = EgoLimits.from_vehicle(VehicleParams()).lateral_accel_max_mps2
    assert record["termination"] == "time_limit", record
    if grip:
        assert record["max_lat_accel_mps2"] < 0.8 * a_lat_max, record
        assert record["mean_speed_mps"] > 27.0, record
        assert record["shield_active_frac"] > 0.9
    else:
        assert record["max_lat_accel_mps2"] > 0.9 * a_lat_max, record
        assert record["mean_speed_mps"] < 25.0, record


@pytest.mark.parametrize("evade", [False, True])
def test_rule_9_gets_out_of_the_way_of_a_car_moving_over(tmp_path: Path, evade: bool) -> None:
    """A car alongside on the left (its rear 2 m behind the ego's front, the same 20 m/s)
    moves into the ego's lane over 3 s (SUMO's continuous lane change) at t = 1 s, not
    looking. Without rule 9 the shield only keeps the ego from steering towards it, and it
    hits the ego (its fault); with rule 9 the ego changes to the free right lane and is not
    touched."""
    sc = _scenario(
        tmp_path,
        f"""net = "straight_3lane"
ego_route = ["s0"]
duration_s = 8.0
lane_change_duration_s = 3.0
[ego]
lane = 1
speed_mps = {V0}
start_pos_m = 30.0
[[events]]
type = "cut_in"
side = "left"
ahead_m = -2.0
speed_mps = {V0}
at_s = 1.0
""",
        f"merge_beside_{evade}",
    )
    cfg = ShieldConfig(lane_changes=False, keep_right=False, evade_intruders=evade)
    record, trace, _ = _run(sc, 0.0, 0.25, cfg)
    if evade:
        assert record["collision"] == 0, record
        assert trace["lane_index"].iloc[-1] == 0
    else:
        assert record["collision"] == 1, record
        assert record["ego_at_fault"] == 0, record


def _merge_section(
    tmp_path: Path, lane: int, duration_s: float, events: str, name: str
) -> Scenario:
    """The ego at 20 m/s on lane ``lane`` of the highway's merge section ``hm``, 20 m in, on
    to ``h3`` and ``h4``; ``events``: TOML tables appended."""
    body = f"""net = "highway"
ego_route = ["hm", "h3", "h4"]
duration_s = {duration_s}
[ego]
lane = {lane}
speed_mps = {V0}
start_pos_m = 20.0
"""
    return _scenario(tmp_path, body + events, name)


@pytest.mark.parametrize("lane_rules", [False, True])
def test_a_lane_that_runs_out_is_not_drifted_into(tmp_path: Path, lane_rules: bool) -> None:
    """The highway's merge section ``hm``: its lane 0 (the on-ramp's acceleration lane) runs
    out at the next junction. From lane 1 (which continues) the inner controller drifts right
    all the time. Rule 2b keeps it out of the ending lane and it passes the junction on the
    road; without the ``laneChoice`` and ``turnAhead`` keys (the rangefinders alone: a lane
    like any other) it drifts into the ending lane and leaves the road where that lane
    stops."""
    sc = _merge_section(tmp_path, 1, 14.0, "", f"ending_lane_drift_{lane_rules}")
    cfg = ShieldConfig(lane_changes=False)
    inner = ConstantController(-0.02, 0.2)
    if lane_rules:
        record, trace, _ = _run_inner(sc, inner, cfg)
        on_hm = trace[trace["edge_id"] == "hm"]
        assert record["off_road"] == 0, record
        assert record["termination"] == "time_limit", record
        assert (trace["edge_id"] == "h3").any()  # it got past the junction
        assert trace["flags_2"].max() == 1.0  # the lane line held it
        # its footprint never went more than the margin over the line to the ending lane
        lane1 = on_hm[on_hm["lane_index"] == 1]
        assert len(lane1) == len(on_hm)
        assert (lane1["lane_offset_m"] - 0.5 * W_CAR > -1.6 - 0.15).all()
    else:
        record, trace, _ = _run_inner(sc, inner, cfg, hidden=("laneChoice", "turnAhead"))
        assert record["off_road"] == 1, record


@pytest.mark.parametrize("lane_end", [False, True])
def test_a_car_in_a_lane_that_runs_out_drops_back_and_merges_behind(
    tmp_path: Path, lane_end: bool
) -> None:
    """The ego starts in the acceleration lane (``hm`` lane 0, which runs out 229 m on) at
    20 m/s with a car alongside in lane 1 at the same speed (SUMO's car-following, no lane
    changes); the inner controller holds its lane and a little throttle and never moves over.
    The shield's strategic change cannot start while the car is beside; rule 10 (the lane's
    end as a standing obstacle) makes the ego drop back, the change starts once the gap opens,
    and the ego ends on ``h3`` behind the car, on the road and untouched. Without rule 10
    (no ``turnAhead`` key) it reaches the lane's end beside the car and leaves the road."""
    beside = f"""[[events]]
type = "slow_vehicle"
ahead_m = -2.0
speed_mps = {V0}
lane = 1
"""
    sc = _merge_section(tmp_path, 0, 16.0, beside, f"ending_lane_boxed_{lane_end}")
    cfg = ShieldConfig(keep_right=False)
    hidden = () if lane_end else ("turnAhead",)
    record, trace, _ = _run_inner(sc, ConstantController(0.0, 0.2), cfg, hidden)
    if lane_end:
        assert record["collision"] == 0, record
        assert record["off_road"] == 0, record
        assert record["termination"] == "time_limit", record
        assert (trace["edge_id"] == "h3").any()
        # it dropped back: braked (the longitudinal rule) and slowed below the car's speed
        assert trace["flags_1"].max() == 1.0
        assert trace["speed_mps"].min() < V0 - 2.0
        # and merged: a shield lane change to the left happened
        assert (trace["target_lane"] == 1.0).any()
    else:
        assert record["off_road"] == 1 or record["collision"] == 1, record
