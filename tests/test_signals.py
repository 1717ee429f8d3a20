"""Traffic lights: the signal observation, stopping for red (and comfortable amber) in the
tracker and the safety layer, and counted red-light entries, on a purpose-built signalised
crossing (tests/signal_helpers.py) in real SUMO."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from signal_helpers import GRID_ROUTE, build_grid, build_signal_net, crossing_env

from drl_safety.controllers import ConstantController, ShieldConfig, make_controller
from drl_safety.controllers.config import TrackingConfig
from drl_safety.controllers.shield import FLAG_NAMES, Shield
from drl_safety.controllers.signals import SignalStop, read_signal, stopping_decel
from drl_safety.controllers.tracking import TrackingController, tracking_commands
from drl_safety.env.sensors import SIGNAL_DISTANCE_KEY, SIGNAL_RANGE_M, SIGNAL_STATE_KEY
from drl_safety.env.signals import (
    RedLightWatch,
    SignalAhead,
    nearest_signal,
    signal_obs,
    signal_state,
)
from drl_safety.errors import ConfigError
from drl_safety.experiments.metrics import EpisodeMetrics
from drl_safety.experiments.runner import run_episode


def sig_obs(distance: float | None, state: str = "red") -> dict[str, np.ndarray]:
    """The two signal keys for a signal ``distance`` m ahead (None: no signal)."""
    sig = None if distance is None else SignalAhead(distance, state, "c", 0)
    d, s = signal_obs(sig)
    return {SIGNAL_DISTANCE_KEY: d, SIGNAL_STATE_KEY: s}


def lane_obs(speed: float, **extra: np.ndarray) -> dict[str, np.ndarray]:
    base = {
        "laneHeadingError": np.array([0.0], np.float32),
        "laneOffset": np.array([0.0], np.float32),
        "speedX": np.array([speed], np.float32),
        "speedY": np.array([0.0], np.float32),
        "speedLimit": np.array([13.89], np.float32),
        "laneWidth": np.array([3.2], np.float32),
        "track": np.full(19, 200.0, np.float32),
    }
    return base | extra


# ------------------------------------------------------------------------------ pure parts
def test_sumo_link_states_map_to_three() -> None:
    assert [signal_state(c) for c in "ruyYGgsoO"] == (
        ["red", "red", "amber", "amber"] + ["green"] * 5
    )
    with pytest.raises(ValueError, match="'x'"):
        signal_state("x")


def test_signal_obs_is_fixed_size_and_empty_without_a_signal() -> None:
    d, s = signal_obs(SignalAhead(42.5, "amber", "c", 3))
    assert d.tolist() == [42.5] and s.tolist() == [0.0, 1.0, 0.0]
    d, s = signal_obs(None)
    assert d.tolist() == [SIGNAL_RANGE_M] and s.tolist() == [0.0, 0.0, 0.0]
    d, s = signal_obs(SignalAhead(SIGNAL_RANGE_M + 1.0, "red", "c", 3))  # out of range: none
    assert s.sum() == 0.0 and read_signal({SIGNAL_DISTANCE_KEY: d, SIGNAL_STATE_KEY: s}) is None


def test_nearest_signal_is_the_first_ahead_within_range() -> None:
    entries = [("a", 0, -0.2, "r"), ("b", 2, 35.0, "y"), ("c", 1, 90.0, "G")]
    assert nearest_signal(entries) == SignalAhead(35.0, "amber", "b", 2)
    assert nearest_signal([("c", 1, 250.0, "r")]) is None  # beyond 200 m
    assert nearest_signal([]) is None


def test_red_light_watch_counts_a_crossing_on_red_only() -> None:
    w = RedLightWatch()
    w.reset(SignalAhead(3.0, "red", "c", 1))
    assert not w.update(SignalAhead(1.6, "red", "c", 1), reach_m=1.4)  # still ahead
    assert w.update(None, reach_m=1.4)  # gone within reach: crossed on red
    w.reset(SignalAhead(1.0, "green", "c", 1))
    assert not w.update(None, reach_m=1.4)  # crossed on green
    w.reset(SignalAhead(50.0, "red", "c", 1))
    assert not w.update(None, reach_m=1.4)  # vanished far away (left the route): no crossing
    w.reset(SignalAhead(0.5, "red", "c", 1))
    assert w.update(SignalAhead(120.0, "red", "d", 0), reach_m=1.0)  # the next one appears


def test_stopping_decel_hand_values() -> None:
    assert stopping_decel(25.0, 10.0) == pytest.approx(2.0)  # 100 / 50
    assert stopping_decel(0.0, 1.0) == float("inf") and stopping_decel(-1.0, 0.0) == 0.0


def test_signal_stop_red_always_amber_when_comfortable_and_kept() -> None:
    stop = SignalStop(comfort_decel_mps2=4.5, margin_m=1.0)
    assert stop.stop_distance(sig_obs(5.0, "red"), 20.0) == pytest.approx(4.0)
    assert stop.stop_distance(sig_obs(80.0, "green"), 20.0) is None
    assert stop.stop_distance(sig_obs(None), 20.0) is None
    assert stop.stop_distance({}, 20.0) is None  # observations without the keys
    # amber at 10 m/s: 100 / (2 * 12) = 4.17 <= 4.5 -> stop; and kept while amber ...
    assert stop.stop_distance(sig_obs(13.0, "amber"), 10.0) == pytest.approx(12.0)
    assert stop.stop_distance(sig_obs(3.0, "amber"), 6.0) == pytest.approx(2.0)  # 9 m/s^2 now
    # ... a new amber phase decides afresh: 100 / (2 * 10) = 5 > 4.5 -> go, and kept
    stop.stop_distance(sig_obs(60.0, "green"), 10.0)
    assert stop.stop_distance(sig_obs(11.0, "amber"), 10.0) is None
    assert stop.stop_distance(sig_obs(30.0, "amber"), 1.0) is None


def test_tracker_and_shield_unchanged_without_a_signal_asking_to_stop() -> None:
    cfg = TrackingConfig()
    base = lane_obs(8.0)
    want = np.asarray(tracking_commands(0.0, 0.0, 8.0, float(np.float32(13.89)), cfg), np.float32)
    for extra in ({}, sig_obs(None), sig_obs(30.0, "green")):
        assert np.array_equal(TrackingController(cfg).act(base | extra), want)
        plain = Shield(TrackingController(cfg)).act(base)
        assert np.array_equal(Shield(TrackingController(cfg)).act(base | extra), plain)


def test_shield_brakes_for_red_and_flags_it() -> None:
    shield = Shield(ConstantController(0.0, 1.0))
    out = shield.act(lane_obs(13.0) | sig_obs(20.0, "red"))
    assert out[1] < 0.0  # 13^2 / (2 * 19) = 4.4 m/s^2 needed: it brakes
    assert shield.last_commands["flags"][FLAG_NAMES.index("signal")] == 1.0
    far = shield.act(lane_obs(13.0) | sig_obs(150.0, "red"))
    assert far[1] == 1.0  # far enough: full throttle is still safe


def test_shield_signal_decel_is_validated() -> None:
    with pytest.raises(ConfigError, match="signal_decel_mps2"):
        Shield(ConstantController(), ShieldConfig(signal_decel_mps2=50.0))
    with pytest.raises(ConfigError, match="signal_decel_mps2"):
        ShieldConfig.from_dict({"signal_decel_mps2": -1.0})


def test_metrics_count_red_light_entries_and_a_red_wait_is_no_standstill() -> None:
    m = EpisodeMetrics()
    m.start({"sim_time_s": 0.0, "long_accel_mps2": 0.0})
    info = {
        "sim_time_s": 0.1,
        "long_accel_mps2": 0.0,
        "collision": False,
        "off_road": False,
        "min_ttc_s": np.inf,
        "min_gap_m": np.inf,
        "lat_accel_mps2": 0.0,
        "lane_offset_m": 0.0,
        "speed_mps": 0.0,
        "signal_state": "red",
        "signal_distance_m": 1.2,
        "red_light_entry": False,
    }
    obs = {"neighbours": np.zeros((16, 8), np.float32), "laneWidth": np.array([3.2])}
    m.update(info, obs=obs)
    m.update(info | {"sim_time_s": 0.2, "red_light_entry": True}, obs=obs)
    m.update(info | {"sim_time_s": 0.3, "signal_state": None}, obs=obs)
    rec = m.record()
    assert rec["red_light_entries"] == 1
    assert rec["standstill_s"] == pytest.approx(0.1)  # only the step without a red light


# ------------------------------------------------------------------------------ real SUMO
@pytest.fixture(scope="module")
def crossing(tmp_path_factory: pytest.TempPathFactory):
    return build_signal_net(tmp_path_factory.mktemp("signal_net"))


@pytest.mark.sumo
@pytest.mark.parametrize("name", ["tracking", "tracking+shield", "blend+shield"])
def test_controllers_stop_at_red_and_go_on_green(name: str, crossing, env_factory) -> None:
    env = crossing_env(env_factory, crossing)
    record, trace = run_episode(env, make_controller(name), seed=0, trace=True)
    assert trace is not None
    red = trace[trace["signal_state"] == "red"]
    assert len(red) > 0
    # it waits: standing, front bumper 0.5-2 m before the stop line, while red
    waiting = red[red["speed_mps"] < 0.1]
    assert len(waiting) > 50
    assert waiting["signal_distance_m"].between(0.9, 2.0).all()
    assert red["signal_distance_m"].min() > 0.5
    # it crosses once green and drives to the end of its route
    assert record["red_light_entries"] == 0
    assert record["termination"] == "end_of_road"
    crossed_at = trace.loc[trace["x_m"] > crossing.stop_line_x, "t_s"].min()
    assert crossing.red_s < crossed_at < crossing.red_s + crossing.green_s


@pytest.mark.sumo
@pytest.mark.parametrize("name", ["constant", "ddpg"])
def test_controllers_ignoring_signals_enter_on_red(name: str, crossing, env_factory) -> None:
    env = crossing_env(env_factory, crossing)
    ctrl = ConstantController(0.0, 0.3) if name == "constant" else make_controller(name)
    record, trace = run_episode(env, ctrl, seed=0, trace=True)
    assert trace is not None
    assert record["red_light_entries"] == 1
    entry = trace[trace["red_light_entry"].astype(bool)]
    assert entry["t_s"].iloc[0] < crossing.red_s  # it was red then


@pytest.mark.sumo
def test_signal_keys_on_a_net_without_traffic_lights(env_factory) -> None:
    env = env_factory("straight_1lane", ego_speed=10.0, max_steps=5)
    obs, info = env.reset(seed=0)
    for _ in range(3):
        obs, *_, info = env.step(np.zeros(2))
    assert obs[SIGNAL_DISTANCE_KEY].tolist() == [SIGNAL_RANGE_M]
    assert obs[SIGNAL_STATE_KEY].tolist() == [0.0, 0.0, 0.0]
    assert info["signal_state"] is None and info["red_light_entry"] is False
    assert env.observation_space.contains(obs)


@pytest.mark.sumo
def test_signal_observation_on_the_crossing(crossing, env_factory) -> None:
    env = crossing_env(env_factory, crossing)
    obs, info = env.reset(seed=0)  # the stop line 288 m ahead: out of range
    assert obs[SIGNAL_STATE_KEY].tolist() == [0.0, 0.0, 0.0]
    assert obs[SIGNAL_DISTANCE_KEY].tolist() == [SIGNAL_RANGE_M]
    env.close()
    env = crossing_env(env_factory, crossing, ego_start_pos_m=150.0)
    obs, info = env.reset(seed=0)
    assert obs[SIGNAL_STATE_KEY].tolist() == [1.0, 0.0, 0.0]  # red
    # rear bumper 150 m along the approach, front bumper 4.6 m further
    want = crossing.stop_line_x - (crossing.start_x + 150.0 + 4.6)
    assert obs[SIGNAL_DISTANCE_KEY][0] == pytest.approx(want, abs=0.2)
    assert info["signal_state"] == "red" and env.observation_space.contains(obs)


def test_signal_net_helper_puts_the_stop_line_where_expected(crossing) -> None:
    assert Path(crossing.net).is_file()
    assert 280.0 < crossing.stop_line_x < 300.0


@pytest.mark.sumo
@pytest.mark.parametrize("name", ["tracking", "tracking+shield"])
@pytest.mark.parametrize(("green_s", "stops"), [(15.2, True), (18.1, False)])
def test_amber_stop_only_when_comfortable(
    name: str, green_s: float, stops: bool, tmp_path: Path, env_factory
) -> None:
    """At 13.5 m/s, 4.5 m/s^2 stops within 20.4 m (+1 m margin): amber about 50 m before the
    line -> stop (and wait through the red); about 10 m before -> go on, crossing on amber."""
    net = build_signal_net(tmp_path, red_s=3.1, green_s=green_s)
    amber_at = net.red_s + green_s
    env = crossing_env(env_factory, net)
    record, trace = run_episode(env, make_controller(name), seed=0, trace=True)
    assert trace is not None
    at_amber = trace[trace["t_s"] >= amber_at + 0.15].iloc[0]
    assert at_amber["signal_state"] == "amber"
    assert (40.0 < at_amber["signal_distance_m"] < 60.0) == stops
    assert record["red_light_entries"] == 0
    crossed = trace.loc[trace["x_m"] > net.stop_line_x, "t_s"]
    if stops:
        assert crossed.empty and trace["speed_mps"].iloc[-1] < 0.1
        moving = trace[trace["speed_mps"] > 1.0]  # (the model reports braking at a stand)
        assert -moving["long_accel_mps2"].min() < 4.5 + 1.0  # a comfortable stop
    else:
        assert amber_at < crossed.min() < amber_at + net.amber_s


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("name", "entries"), [("tracking+shield", 0), ("blend+shield", 0), ("ddpg", 4)]
)
def test_a_row_of_signals_on_a_grid_city(name: str, entries: int, tmp_path: Path, env_factory):
    """netgenerate's grid, SUMO's default programmes, four signalised crossings in a row."""
    env = env_factory(
        str(build_grid(tmp_path)), ego_route=list(GRID_ROUTE), ego_speed=8.0, max_steps=1500
    )
    record, trace = run_episode(env, make_controller(name), seed=0, trace=True)
    assert trace is not None
    assert record["termination"] == "end_of_road" and record["collision"] == 0
    assert record["red_light_entries"] == entries
    red = trace[trace["signal_state"] == "red"]
    assert (red["speed_mps"] < 0.1).any() == (entries == 0)  # the shielded ones wait at a red
