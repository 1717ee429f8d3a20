"""Scenario TOML loading and validation, and the scripted events in real SUMO episodes."""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from drl_safety.controllers import AdaptiveBlend, ConstantController
from drl_safety.errors import ConfigError
from drl_safety.experiments.runner import make_controller_for, make_env_for
from drl_safety.experiments.scenario import load_scenario, load_scenarios
from drl_safety.world.events import EVENT_TYPES, BrakingLeader, CutIn, RampFlow, SlowVehicle
from drl_safety.world.road_networks import NET_DIR
from drl_safety.world.traffic import TrafficSpec, VType

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"

BASE = """
name = "t"
net = "straight_3lane"
ego_route = ["s0"]
duration_s = 5.0
[ego]
lane = 1
speed_mps = 10.0
start_pos_m = 10.0
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


def expect_error(path: Path, key: str, value: str) -> ConfigError:
    """Loading ``path`` fails naming the file, ``key`` and ``value``."""
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    err = info.value
    assert err.source == str(path)
    assert err.key_path == key
    assert str(path) in str(err) and key in str(err) and value in str(err)
    return err


def test_shipped_suite_loads_and_covers_the_situations() -> None:
    scenarios = load_scenarios([SCENARIO_DIR])
    names = {s.name for s in scenarios}
    assert len(scenarios) >= 12
    assert {
        "fig6a_curve",
        "fig6b_opponent_ahead",
        "fig6c_opponent_rear_left",
        "fig6d_curve_two_opponents",
    } <= names
    kinds = {e.type for s in scenarios for e in s.events}
    assert kinds == set(EVENT_TYPES)
    densities = sorted(s.traffic.density_veh_per_km_lane for s in scenarios if s.traffic)
    assert {8.0, 20.0, 40.0} <= set(densities)
    assert all(30.0 <= s.duration_s <= 90.0 for s in scenarios)
    fig6d = next(s for s in scenarios if s.name == "fig6d_curve_two_opponents")
    assert fig6d.ego.lateral_offset_m != 0.0 and len(fig6d.events) == 2


def test_valid_file_gives_typed_scenario(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "seeds = [3, 5]\n"
        + BASE
        + """
        [traffic]
        density_veh_per_km_lane = 12
        car_follow_model = "IDM"
        [traffic.vtypes.car]
        share = 0.75
        [traffic.vtypes.truck]
        share = 0.25
        length = 12.0
        [[events]]
        type = "slow_vehicle"
        ahead_m = 40
        speed_mps = 5
        [controller]
        alpha = 0.5
        beta = 0.25
        gamma = 0.25
        [controller.apf]
        k_fx = 10
    """,
    )
    s = load_scenario(path)
    assert s.net_file == NET_DIR / "straight_3lane.net.xml"
    assert s.seeds == (3, 5) and s.max_steps == 50
    assert s.traffic is not None and s.traffic.car_follow_model == "IDM"
    assert [v.name for v in s.traffic.vtypes] == ["car", "truck"]
    assert s.traffic.vtypes[1].length == 12.0
    assert (s.controller.blend.alpha, s.controller.apf.k_fx) == (0.5, 10.0)
    event = s.make_events()[0]
    assert isinstance(event, SlowVehicle) and event.speed_mps == 5.0
    assert s.make_events()[0] is not event  # fresh state per env
    assert load_scenario(write(tmp_path, "seeds = 4\n" + BASE, "c.toml")).seeds == (0, 1, 2, 3)


@pytest.mark.parametrize(
    ("extra", "key", "value"),
    [
        ("[colour]\nred = 1\n", "colour", "{'red': 1}"),
        (
            "[traffic]\ndensity_veh_per_km_lane = 5\n"
            "[traffic.vtypes.car]\nshare = 1.0\nwheels = 4\n",
            "traffic.vtypes.car.wheels",
            "4",
        ),
        ("[[events]]\ntype = 'cut_in'\nahead = 5\n", "events[0].ahead", "5"),
        ("[controller.apf]\nk_fz = 1\n", "controller.apf.k_fz", "1"),
    ],
)
def test_unknown_keys_at_any_depth(tmp_path: Path, extra: str, key: str, value: str) -> None:
    err = expect_error(write(tmp_path, BASE + extra), key, value)
    assert "unknown key" in err.reason


@pytest.mark.parametrize(
    ("old", "new", "key", "value", "reason"),
    [
        ("duration_s = 5.0", "duration_s = '5'", "duration_s", "'5'", "must be a number"),
        ("lane = 1", "lane = 1.0", "ego.lane", "1.0", "must be an integer"),
        ("lane = 1", "lane = true", "ego.lane", "True", "must be an integer"),
        ("duration_s = 5.0", "duration_s = nan", "duration_s", "nan", "finite"),
        ("speed_mps = 10.0", "speed_mps = inf", "ego.speed_mps", "inf", "finite"),
        ("speed_mps = 10.0", "speed_mps = -1.0", "ego.speed_mps", "-1.0", "in [0, 70] m/s"),
        ("speed_mps = 10.0", "speed_mps = 71", "ego.speed_mps", "71", "in [0, 70] m/s"),
        ("start_pos_m = 10.0", "start_pos_m = -1", "ego.start_pos_m", "-1", ">= 0 m"),
        ("duration_s = 5.0", "duration_s = 0.0", "duration_s", "0.0", "in (0, 3600] s"),
        ("lane = 1", "lane = 3", "ego.lane", "3", "3 lanes"),
        ("start_pos_m = 10.0", "start_pos_m = 999.0", "ego.start_pos_m", "999.0", "must start"),
        ('ego_route = ["s0"]', 'ego_route = "s0"', "ego_route", "'s0'", "list of strings"),
    ],
)
def test_wrong_types_and_ranges(
    tmp_path: Path, old: str, new: str, key: str, value: str, reason: str
) -> None:
    err = expect_error(write(tmp_path, BASE.replace(old, new)), key, value)
    assert reason in err.reason


def test_missing_required_key(tmp_path: Path) -> None:
    expect_error(write(tmp_path, BASE.replace("duration_s = 5.0", "")), "duration_s", "None")


def test_traffic_values_are_checked(tmp_path: Path) -> None:
    dense = BASE + "[traffic]\ndensity_veh_per_km_lane = 500\n"
    expect_error(write(tmp_path, dense), "traffic.density_veh_per_km_lane", "500")
    model = BASE + "[traffic]\ndensity_veh_per_km_lane = 5\ncar_follow_model = 'Foo'\n"
    expect_error(write(tmp_path, model), "traffic.car_follow_model", "Foo")
    shares = BASE + (
        "[traffic]\ndensity_veh_per_km_lane = 5\n"
        "[traffic.vtypes.a]\nshare = 0.5\n[traffic.vtypes.b]\nshare = 0.4\n"
    )
    err = expect_error(write(tmp_path, shares), "traffic.vtypes.*.share", "0.4")
    assert "sum to 0.9" in err.reason


@pytest.mark.parametrize(
    ("table", "key", "value", "reason"),
    [
        ("speed_factor_mean = 3.5", "traffic.speed_factor_mean", "3.5", "in (0, 3]"),
        ("speed_factor_mean = 0", "traffic.speed_factor_mean", "0", "in (0, 3]"),
        ("speed_factor_dev = 1.5", "traffic.speed_factor_dev", "1.5", "in [0, 1]"),
        ("lc_eagerness = 101", "traffic.lc_eagerness", "101", "in [0, 100]"),
        ("count = -1", "traffic.count", "-1", ">= 0"),
        ("count = 2.5", "traffic.count", "2.5", "an integer"),
        ("clear_zone_m = -1", "traffic.clear_zone_m", "-1", ">= 0"),
        ("inflow = 1", "traffic.inflow", "1", "true or false"),
        ("[traffic.vtypes.car]\nlength = 0", "traffic.vtypes.car.length", "0", "> 0 m"),
        ("[traffic.vtypes.car]\nmin_gap = -1", "traffic.vtypes.car.min_gap", "-1", ">= 0"),
        ("[traffic.vtypes.car]\nsigma = 2", "traffic.vtypes.car.sigma", "2", "in [0, 1]"),
        ("[traffic.vtypes.car]\nname = 'x'", "traffic.vtypes.car.name", "x", "unknown key"),
        ("[traffic.vtypes.car]\ntau = nan", "traffic.vtypes.car.tau", "nan", "finite"),
        ("vtypes = 3", "traffic.vtypes", "3", "table"),
    ],
)
def test_traffic_bounds_are_the_traffic_specs(
    tmp_path: Path, table: str, key: str, value: str, reason: str
) -> None:
    text = BASE + "[traffic]\ndensity_veh_per_km_lane = 5\n" + table + "\n"
    err = expect_error(write(tmp_path, text), key, value)
    assert reason in err.reason


def test_traffic_spec_and_vtype_have_the_loaders_bounds() -> None:
    # one declaration per field: the same bounds hold when built in code
    with pytest.raises(ConfigError, match=r"^TrafficSpec: speed_factor_mean = 5\.0"):
        TrafficSpec(speed_factor_mean=5.0)
    with pytest.raises(ConfigError, match=r"^TrafficSpec: lc_eagerness = 200\.0"):
        TrafficSpec(lc_eagerness=200.0)
    with pytest.raises(ConfigError, match=r"^VType: share = 0\.0"):
        VType(share=0.0)
    assert VType(min_gap=0.0, sigma=0.0).min_gap == 0.0
    with pytest.raises(ConfigError, match="density_veh_per_km_lane"):
        TrafficSpec(density_veh_per_km_lane=250.0)


def test_traffic_density_is_required(tmp_path: Path) -> None:
    path = write(tmp_path, BASE + "[traffic]\ncount = 3\n")
    err = expect_error(path, "traffic.density_veh_per_km_lane", "None")
    assert "required" in err.reason


@pytest.mark.parametrize(
    ("table", "key", "value"),
    [
        ("lateral_offset_m = 6.0", "ego.lateral_offset_m", "6.0"),
        ("lateral_offset_m = 1.7", "ego.lateral_offset_m", "1.7"),  # beyond the lane's half width
        ("max_speed = 1", "ego.max_speed", "1"),
        ("random_start = 1", "ego.random_start", "1"),
        ("colour = 1", "ego.colour", "1"),
    ],
)
def test_ego_values_are_checked(tmp_path: Path, table: str, key: str, value: str) -> None:
    expect_error(write(tmp_path, BASE + table + "\n"), key, value)


def test_controller_gains_name_their_key_path(tmp_path: Path) -> None:
    gain = BASE + "[controller.apf]\nk_fx = -1\n"
    err = expect_error(write(tmp_path, gain), "controller.apf.k_fx", "-1")
    assert ">= 0" in err.reason
    adaptive = BASE + "[controller.adaptive]\nd_far_m = 4.0\n"
    expect_error(write(tmp_path, adaptive, "a.toml"), "controller.adaptive.d_far_m", "4.0")
    step = BASE + "[controller.adaptive]\nstep_s = 0.1\n"  # the step comes from step_length_s
    expect_error(write(tmp_path, step, "b.toml"), "controller.adaptive.step_s", "0.1")
    nested = BASE + "[controller.blend]\nalpha = 1.0\n"  # weights are [controller]'s own keys
    err = expect_error(write(tmp_path, nested, "c.toml"), "controller.blend", "alpha")
    assert "alpha, beta, gamma" in err.reason


def test_event_errors_name_their_index(tmp_path: Path) -> None:
    text = BASE + (
        "[[events]]\ntype = 'slow_vehicle'\n[[events]]\ntype = 'braking_leader'\ngap_m = -3\n"
    )
    err = expect_error(write(tmp_path, text), "events[1].gap_m", "-3")
    assert "> 0 m" in err.reason
    no_type = BASE + "[[events]]\ngap_m = 3\n"
    expect_error(write(tmp_path, no_type, "n.toml"), "events[0].type", "None")
    fixed = BASE + "[[events]]\ntype = 'slow_vehicle'\nindex = 3\n"
    expect_error(write(tmp_path, fixed, "f.toml"), "events[0].index", "3")
    side = BASE + "[[events]]\ntype = 'cut_in'\nside = 'up'\n"
    expect_error(write(tmp_path, side, "s.toml"), "events[0].side", "up")
    lane = BASE + "[[events]]\ntype = 'slow_vehicle'\nlane = -1\n"
    expect_error(write(tmp_path, lane, "l.toml"), "events[0].lane", "-1")
    expect_error(write(tmp_path, "events = [1]\n" + BASE, "t.toml"), "events[0]", "1")


def test_the_adaptive_blend_gets_the_scenario_step_length(tmp_path: Path) -> None:
    text = BASE.replace("duration_s = 5.0", "duration_s = 5.0\nstep_length_s = 0.05")
    scenario = load_scenario(write(tmp_path, text))
    controller = make_controller_for(scenario, "adaptive", policy_path=None)
    assert isinstance(controller, AdaptiveBlend) and controller.step_s == 0.05
    other = AdaptiveBlend(ConstantController())  # assumes the default 0.1 s
    with pytest.raises(ConfigError, match=r"step_length_s = 0\.05") as err:
        make_env_for(scenario, other)
    assert str(scenario.source) in str(err.value)


@pytest.mark.parametrize(
    ("name", "driver", "accel"),
    [("sumo", "sumo", "vtype"), ("sumo-ego-accel", "sumo", "ego"), ("tracking", "python", "vtype")],
)
def test_the_env_lets_sumo_drive_as_the_controller_asks(
    tmp_path: Path, name: str, driver: str, accel: str
) -> None:
    scenario = load_scenario(write(tmp_path, BASE))
    env = make_env_for(scenario, make_controller_for(scenario, name, policy_path=None))
    try:
        assert (env.config.ego_driver, env.config.sumo_accel) == (driver, accel)
    finally:
        env.close()


def test_weights_must_sum_to_one(tmp_path: Path) -> None:
    path = write(tmp_path, BASE + "[controller]\nalpha = 0.5\nbeta = 0.3\ngamma = 0.3\n")
    err = expect_error(path, "controller.alpha+beta+gamma", "1.1")
    assert "sum to 1" in err.reason
    partial = write(tmp_path, BASE + "[controller]\nalpha = 1.0\n", "p.toml")
    expect_error(partial, "controller.alpha,beta,gamma", "alpha")


def test_seeds_validation(tmp_path: Path) -> None:
    expect_error(write(tmp_path, "seeds = [1, 1]\n" + BASE), "seeds", "[1, 1]")
    expect_error(write(tmp_path, "seeds = 0\n" + BASE), "seeds", "0")
    expect_error(write(tmp_path, "seeds = [1, -2]\n" + BASE), "seeds[1]", "-2")


def test_missing_files_and_unknown_net_name(tmp_path: Path) -> None:
    missing_net = BASE.replace('"straight_3lane"', '"nets/none.net.xml"')
    err = expect_error(write(tmp_path, missing_net), "net", "nets/none.net.xml")
    assert str(tmp_path) in err.reason  # resolved against the scenario folder
    expect_error(write(tmp_path, BASE.replace('"straight_3lane"', '"motorway"')), "net", "motorway")
    routes = 'routes = "traffic.rou.xml"\n' + BASE
    expect_error(write(tmp_path, routes), "routes", "traffic.rou.xml")


def test_ego_route_edges_must_exist_and_connect(tmp_path: Path) -> None:
    err = expect_error(
        write(tmp_path, BASE.replace('["s0"]', '["s0", "s9"]')), "ego_route[1]", "s9"
    )
    assert "no such edge" in err.reason
    highway = BASE.replace('"straight_3lane"', '"highway"').replace('["s0"]', '["h0", "h2"]')
    err = expect_error(write(tmp_path, highway), "ego_route[1]", "h2")
    assert "not reachable" in err.reason


def test_events_are_validated(tmp_path: Path) -> None:
    unknown = BASE + "[[events]]\ntype = 'meteor'\n"
    expect_error(write(tmp_path, unknown), "events[0].type", "meteor")
    beyond = BASE + "[[events]]\ntype = 'slow_vehicle'\nahead_m = 2000\n"
    expect_error(write(tmp_path, beyond), "events[0].ahead_m", "2000")
    no_lane = BASE.replace("lane = 1", "lane = 0") + "[[events]]\ntype = 'cut_in'\nside = 'right'\n"
    err = expect_error(write(tmp_path, no_lane), "events[0].ahead_m", "15.0")
    assert "lane -1" in err.reason
    bad_speed = BASE + "[[events]]\ntype = 'braking_leader'\nspeed_mps = 5\nto_speed_mps = 8\n"
    expect_error(write(tmp_path, bad_speed), "events[0].to_speed_mps", "8.0")
    period = BASE + "[[events]]\ntype = 'braking_leader'\nperiod_s = 1.0\nhold_s = 2.0\n"
    expect_error(write(tmp_path, period), "events[0].period_s", "1.0")
    ramp = BASE + "[[events]]\ntype = 'ramp_flow'\nroute = ['r0']\n"
    expect_error(write(tmp_path, ramp), "events[0].route[0]", "r0")
    decel = BASE + "[[events]]\ntype = 'braking_leader'\ndecel_mps2 = 0\n"
    expect_error(write(tmp_path, decel), "events[0].decel_mps2", "0")


def test_events_relative_to_ego_need_a_fixed_start(tmp_path: Path) -> None:
    text = BASE.replace("start_pos_m = 10.0", "random_start = true")
    path = write(tmp_path, text + "[[events]]\ntype = 'slow_vehicle'\n")
    expect_error(path, "events[0].type", "slow_vehicle")


def test_paths_resolve_relative_to_the_scenario_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    shutil.copy(NET_DIR / "straight_3lane.net.xml", tmp_path / "road.net.xml")
    text = BASE.replace('"straight_3lane"', '"../road.net.xml"')
    path = write(tmp_path, text, "deep/s.toml")
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert load_scenario(path).net_file == (tmp_path / "road.net.xml").resolve()


def test_invalid_toml_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_scenario(write(tmp_path, "name = \n"))
    with pytest.raises(ConfigError, match="scenario file not found"):
        load_scenario(tmp_path / "nope.toml")


def test_duplicate_names_in_a_batch(tmp_path: Path) -> None:
    write(tmp_path, BASE, "a.toml")
    write(tmp_path, BASE, "b.toml")
    with pytest.raises(ConfigError, match="the same name"):
        load_scenarios([tmp_path])


# ---------------------------------------------------------------------------------- events
def drive(
    tmp_path: Path,
    events: str,
    steps: int,
    ego: str = "",
    net: str = "straight_3lane",
    route: str = '["s0"]',
    top: str = "",
):
    """Run the scenario with a constant zero action; yield the env after every step. ``top``:
    top-level keys."""
    text = BASE.replace("duration_s = 5.0", "duration_s = 60.0\n" + top) + ego + events
    text = text.replace('"straight_3lane"', f'"{net}"').replace('["s0"]', route)
    scenario = load_scenario(write(tmp_path, text))
    controller = ConstantController()
    env = make_env_for(scenario, controller)
    try:
        env.reset(seed=0)
        for _ in range(steps):
            env.step(controller.act({}))
            yield env
    finally:
        env.close()


@pytest.mark.sumo
def test_braking_leader_brakes_at_its_rate_and_holds(tmp_path: Path) -> None:
    events = """
        [[events]]
        type = "braking_leader"
        gap_m = 40.0
        speed_mps = 12.0
        brake_at_s = 2.0
        decel_mps2 = 4.0
        to_speed_mps = 2.0
    """
    speeds, times = [], []
    for env in drive(tmp_path, textwrap.dedent(events), 80):
        speeds.append(env.sim.vehicle_pose("event0_braking_leader")[3])
        times.append(env.sim.time_s)
        assert env.sim.vehicle_lane("event0_braking_leader")[1] == 1
    speeds_a, times_a = np.array(speeds), np.array(times)
    assert np.allclose(speeds_a[times_a < 1.9], 12.0, atol=0.05)
    braking = (times_a > 2.3) & (times_a < 4.3)
    rate = -np.diff(speeds_a)[braking[1:]] / 0.1
    assert np.allclose(rate, 4.0, atol=0.3)
    assert np.allclose(speeds_a[times_a > 5.0], 2.0, atol=0.05)


@pytest.mark.sumo
def test_cut_in_moves_into_the_ego_lane_at_its_time(tmp_path: Path) -> None:
    events = '[[events]]\ntype = "cut_in"\nahead_m = 5.0\nspeed_mps = 10.0\nat_s = 1.0\n'
    lanes = {}
    for env in drive(tmp_path, events, 30):
        lanes[round(env.sim.time_s, 1)] = env.sim.vehicle_lane("event0_cut_in")[1]
    assert lanes[0.5] == 2 and lanes[3.0] == 1


def test_lane_change_duration_is_validated(tmp_path: Path) -> None:
    for bad in ("-1.0", "11.0"):
        text = BASE.replace("[ego]", f"lane_change_duration_s = {bad}\n[ego]")
        expect_error(write(tmp_path, text), "lane_change_duration_s", bad)
    assert load_scenario(write(tmp_path, BASE)).lane_change_duration_s == 3.0


def _cut_in_lateral_track(tmp_path: Path, duration: str) -> tuple[np.ndarray, np.ndarray]:
    """(times, lateral positions) of a cut-in vehicle sent to the ego lane at 1 s."""
    events = '[[events]]\ntype = "cut_in"\nahead_m = 20.0\nspeed_mps = 10.0\nat_s = 1.0\n'
    times, ys = [], []
    for env in drive(tmp_path, events, 50, top=duration):
        times.append(env.sim.time_s)
        ys.append(env.sim.vehicle_pose("event0_cut_in")[1])
    return np.array(times), np.array(ys)


@pytest.mark.sumo
def test_lane_changes_take_lane_change_duration_s(tmp_path: Path) -> None:
    """With ``lane_change_duration_s = 0`` (SUMO's own default) a changing car moves a whole
    lane in one step; with ``lane_change_duration_s = 2`` the same cut-in crosses the middle
    80 % of the lane in about 1.6 s (one lane width per 2 s; SUMO then eases it onto the lane
    centre)."""
    t0, y0 = _cut_in_lateral_track(tmp_path, "lane_change_duration_s = 0.0")
    t2, y2 = _cut_in_lateral_track(tmp_path, "lane_change_duration_s = 2.0")
    width = abs(y0[0] - y0[-1])
    assert width == pytest.approx(abs(y2[0] - y2[-1]), abs=0.05) and width > 2.5

    def crossing_s(t: np.ndarray, y: np.ndarray) -> float:
        moving = np.abs(y - y[0]) > 0.1 * width
        arrived = np.abs(y - y[-1]) < 0.1 * width
        return float(t[np.argmax(arrived)] - t[np.argmax(moving)])

    assert crossing_s(t0, y0) <= 0.15
    assert 1.3 <= crossing_s(t2, y2) <= 2.0
    assert np.max(np.abs(np.diff(y2))) / 0.1 <= 1.2 * width / 2.0


@pytest.mark.sumo
def test_slow_vehicle_keeps_its_lane_and_speed(tmp_path: Path) -> None:
    events = '[[events]]\ntype = "slow_vehicle"\nahead_m = 30.0\nspeed_mps = 6.0\nlane = 0\n'
    for env in drive(tmp_path, events, 60):
        lane = env.sim.vehicle_lane("event0_slow_vehicle")[1]
        assert lane == 0 and env.sim.vehicle_pose("event0_slow_vehicle")[3] <= 6.0 + 1e-6


@pytest.mark.sumo
def test_slow_vehicle_gap_is_bumper_to_bumper(tmp_path: Path) -> None:
    events = '[[events]]\ntype = "slow_vehicle"\nahead_m = 20.0\nspeed_mps = 10.0\n'
    env = next(iter(drive(tmp_path, events, 1)))
    assert env.last_info["min_gap_m"] == pytest.approx(20.0, abs=0.1)


@pytest.mark.sumo
def test_ramp_flow_inserts_vehicles_on_the_ramp(tmp_path: Path) -> None:
    events = """
        [[events]]
        type = "ramp_flow"
        route = ["r0", "hm", "h3"]
        rate_veh_per_h = 3600.0
        speed_mps = 15.0
    """
    seen: set[str] = set()
    for env in drive(
        tmp_path,
        textwrap.dedent(events),
        100,
        net="highway",
        route='["h0", "h1", "h2", "hm", "h3", "h4"]',
    ):
        for vid in env.sim.vehicle_ids():
            if vid.startswith("event0_ramp") and vid not in seen:
                seen.add(vid)
                assert env.sim.vehicle_lane(vid)[0] == "r0"  # enters on the ramp
    assert 3 <= len(seen) <= 25  # Poisson, mean 10 in 10 s


def test_event_classes_check_their_parameters_directly() -> None:
    from drl_safety.world.events import EgoPlacement

    ego = EgoPlacement(("a",), (2,), (0.0,), (100.0,), 100.0, False, 0, 0.0, 4.6)
    with pytest.raises(ConfigError, match="side"):
        CutIn(ego, side="up")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="gap_m"):
        BrakingLeader(ego, gap_m=-1.0)
    with pytest.raises(ConfigError, match="end_s"):
        RampFlow(("a",), start_s=5.0, end_s=1.0)
    loop = EgoPlacement(("a", "b"), (2, 2), (0.0, 60.0), (50.0, 45.0), 110.0, True, 0, 90.0, 4.6)
    edges, pos, lanes = loop.locate(10.0, 5.0)  # front at 109.6 -> junction -> wraps to a
    assert edges[0] == "a" and pos == 0.0 and lanes == 2
    edges, pos, _ = loop.locate(-80.0, 5.0)  # front at 19.6 on a
    assert edges[:2] == ("a", "b") and pos == pytest.approx(19.6)


@pytest.mark.sumo
def test_the_vehicle_table_is_the_ego_car_for_the_env_and_the_controllers(tmp_path: Path) -> None:
    """``[vehicle]`` (VehicleParams fields) reaches the env's car model and every controller's
    model of it; at full lock from 5 m/s a car with 35 degrees of lock turns more in 1 s than
    the default 21 degrees (a real run in SUMO, the env's own dynamics)."""
    turned = {}
    for lock in (None, 0.610865):
        text = BASE.replace("speed_mps = 10.0", "speed_mps = 5.0").replace("lane = 1", "lane = 0")
        if lock is not None:
            text += f"[vehicle]\nmax_wheel_angle = {lock}\n"
        scenario = load_scenario(write(tmp_path, text, f"v{lock}.toml"))
        shield = make_controller_for(scenario, "tracking+shield", policy_path=None)
        want = 0.366519 if lock is None else lock
        assert scenario.vehicle.max_wheel_angle == want
        assert shield.limits.max_wheel_angle_rad == want  # type: ignore[attr-defined]
        learner: Any = make_controller_for(scenario, "ddpg+shield", policy_path=None)
        assert learner.limits.max_wheel_angle_rad == want  # the layer's model of the car
        assert learner.inner._commands.limits.max_wheel_angle_rad == want  # the policy's
        env = make_env_for(scenario, ConstantController(1.0, 0.0))
        try:
            assert env.params == scenario.vehicle
            env.reset(seed=0)
            assert env.state is not None
            h0 = env.state.psi
            for _ in range(10):
                env.step(np.array([1.0, 0.0], np.float32))
            turned[lock] = env.state.psi - h0  # small: no wrap-around
        finally:
            env.close()
    assert 0.0 < turned[None] < turned[0.610865]


def test_vehicle_values_are_checked(tmp_path: Path) -> None:
    expect_error(
        write(tmp_path, BASE + "[vehicle]\nmax_wheel_angle = 2.0\n"),
        "vehicle.max_wheel_angle",
        "2.0",
    )
    err = expect_error(
        write(tmp_path, BASE + "[vehicle]\nlock = 0.5\n", "u.toml"), "vehicle.lock", "0.5"
    )
    assert "max_wheel_angle" in err.reason  # the valid keys are listed
    gears = BASE + "[vehicle]\ngear_ratios = [3.5, 4.0]\n"
    expect_error(write(tmp_path, gears, "g.toml"), "vehicle.gear_ratios[1]", "4.0")
