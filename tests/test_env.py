"""The gymnasium env on real SUMO networks: API contract, determinism, termination, bad input."""

from __future__ import annotations

import math
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import drl_safety
from drl_safety.env.render import save_video
from drl_safety.errors import ConfigError, NetworkError, RouteError
from drl_safety.world.traffic import TrafficSpec

pytestmark = pytest.mark.sumo  # every test here runs a SUMO simulation


def test_check_env_passes(env_factory) -> None:
    env = env_factory("train_circuit", ego_speed=10.0, max_steps=50)
    check_env(env, skip_render_check=True)


def test_gymnasium_make_default_route_and_spaces() -> None:
    env = gym.make(drl_safety.ENV_ID, net_file="train_circuit", route_file=None, ego_route=None)
    try:
        base = env.unwrapped
        assert base.route.closed and base.route.edges[0] == "tr0"  # the loop, picked for us
        assert env.action_space.shape == (2,)
        obs, info = env.reset(seed=0)
        assert set(obs) == set(env.observation_space.spaces)
        assert obs["track"].shape == (19,) and obs["opponents"].shape == (36,)
        assert info["termination"] is None
    finally:
        env.close()


def _rollout(env, seed: int, n: int, action=(0.0, 0.5)) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rows = []
    for _ in range(n):
        obs, r, term, trunc, info = env.step(np.array(action, np.float32))
        rows.append([info["x"], info["y"], info["speed_mps"], r, *obs["opponents"]])
        if term or trunc:
            break
    env.close()  # libsumo: one simulation per process
    return np.array(rows)


def test_same_seed_same_trajectory_with_traffic(env_factory) -> None:
    spec = TrafficSpec(density_veh_per_km_lane=15.0)
    a = _rollout(env_factory("highway", ego_speed=20.0, traffic=spec), 7, 60)
    b = _rollout(env_factory("highway", ego_speed=20.0, traffic=spec), 7, 60)
    c = _rollout(env_factory("highway", ego_speed=20.0, traffic=spec), 8, 60)
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)
    assert np.any(a[:, 4:] < 200.0)  # opponents were seen


def test_straight_drive_distance_and_reward(env_factory) -> None:
    env = env_factory("straight_3lane", ego_speed=20.0, ego_lane=1, max_steps=20)
    env.reset(seed=0)
    total = 0.0
    for _ in range(20):
        _, r, _, trunc, info = env.step(np.array([0.0, 0.0], np.float32))
        total += r
    assert trunc and info["truncated_reason"] == "time_limit"
    # 2 s at ~20 m/s (coasting loses a little to drag): about 40 m; reward = v [km/h] / 150
    assert 38.5 < info["distance_m"] < 40.01
    assert total == pytest.approx(info["distance_m"] / 0.1 * 3.6 / 150.0, rel=0.02)
    assert info["reward_terms"].keys() == {"speed_along_axis"}


def test_leaving_the_road_terminates(env_factory) -> None:
    env = env_factory("straight_3lane", ego_speed=15.0, ego_lane=2)
    env.reset(seed=0)
    for _ in range(200):
        _, _, term, trunc, info = env.step(np.array([1.0, 0.0], np.float32))
        if term or trunc:
            break
    assert term and info["termination"] == "off_road"
    assert info["off_road"]


def test_too_fast_for_the_curve_slides_off(env_factory) -> None:
    # 40 m/s into the 80 m curve of the circle (R 100 m) at full lock: lateral demand far above
    # mu g, the car slides wide and leaves the road
    env = env_factory("circle", ego_speed=40.0, ego_lane=0)
    env.reset(seed=0)
    for _ in range(300):
        obs, _, term, _, info = env.step(np.array([0.3, 1.0], np.float32))
        if term:
            break
    assert info["termination"] == "off_road"
    assert obs["track"][0] == -1.0  # TORCS: rangefinders read -1 off the road


def test_collision_with_sumo_vehicle(tmp_path: Path, env_factory) -> None:
    # a crawling vehicle from a route file, 80 m ahead on the ego's lane: driving into it is a
    # collision, found by our footprint check (SUMO alone misses moveToXY collisions)
    routes = tmp_path / "block.rou.xml"
    routes.write_text(
        '<routes><vType id="slow" maxSpeed="0.1"/>'
        '<vehicle id="block" type="slow" depart="0" departPos="80" departSpeed="0">'
        '<route edges="s0"/></vehicle></routes>'
    )
    env = env_factory("straight_1lane", route_file=routes, ego_speed=15.0)
    env.reset(seed=0)
    for _ in range(200):
        _, _, term, _, info = env.step(np.array([0.0, 0.5], np.float32))
        if term:
            break
    assert info["termination"] == "collision" and info["collision"]


def test_traffic_sees_and_reacts_to_ego(env_factory) -> None:
    # the ego stops on a one-lane road; the SUMO vehicles behind it must brake, not pass through
    spec = TrafficSpec(count=6, speed_factor_dev=0.0, clear_zone_m=30.0)
    env = env_factory(
        "straight_1lane", ego_speed=5.0, ego_start_pos_m=500.0, traffic=spec, max_steps=400
    )
    env.reset(seed=3)
    gaps = []
    for _ in range(300):
        _, _, term, _, info = env.step(np.array([0.0, -1.0], np.float32))
        gaps.append(info["min_gap_m"])
        assert not term, info["termination"]
    assert info["speed_mps"] == 0.0
    assert min(gaps) > 0.5  # followers queued behind the stopped ego


def test_backwards_terminates(env_factory) -> None:
    env = env_factory("straight_3lane", ego_speed=5.0, ego_lane=1)
    env.reset(seed=0)
    env.unwrapped.state.psi = math.pi  # turned around on the road
    _, _, term, _, info = env.step(np.array([0.0, 0.0], np.float32))
    assert term and info["termination"] == "backwards"


def test_stall_timeout(env_factory) -> None:
    env = env_factory("straight_3lane", ego_speed=0.0, stall_timeout_s=1.0)
    env.reset(seed=0)
    steps = 0
    for _ in range(30):
        _, _, term, _, info = env.step(np.array([0.0, -1.0], np.float32))
        steps += 1
        if term:
            break
    assert info["termination"] == "stalled" and steps == 10


def test_action_is_clipped_and_nan_rejected(env_factory) -> None:
    env = env_factory("straight_3lane", ego_speed=10.0, ego_lane=1)
    env.reset(seed=0)
    env.step(np.array([5.0, 0.0], np.float32))
    assert env.state.delta == pytest.approx(0.366519, rel=1e-6)  # clipped to full lock
    before = env.state.copy()
    t = env.sim.time_s
    with pytest.raises(ValueError, match="not finite"):
        env.step(np.array([np.nan, 0.0], np.float32))
    assert env.sim.time_s == t and env.state.x == before.x  # no step was taken
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    env.step(np.array([0.0, 0.0], np.float32))  # still usable


def test_bad_input_errors_name_the_culprit(tmp_path: Path, env_factory) -> None:
    from drl_safety.env.driving_env import SumoDrivingEnv

    with pytest.raises(NetworkError, match=r"no_such\.net\.xml"):
        SumoDrivingEnv(str(tmp_path / "no_such.net.xml"))
    bad = tmp_path / "bad.net.xml"
    bad.write_text("<net><edge id='x'")
    with pytest.raises(NetworkError, match=r"bad\.net\.xml"):
        SumoDrivingEnv(str(bad))
    routes = tmp_path / "r.rou.xml"
    routes.write_text('<routes><route id="r" edges="tr0 nowhere"/></routes>')
    with pytest.raises(NetworkError, match="nowhere"):
        SumoDrivingEnv("train_circuit", route_file=routes)
    with pytest.raises(NetworkError, match="route file not found"):
        SumoDrivingEnv("train_circuit", route_file=tmp_path / "missing.rou.xml")
    with pytest.raises(RouteError, match="'tr0' does not lead to 'tr2'"):
        SumoDrivingEnv("train_circuit", ego_route=["tr0", "tr2"])
    with pytest.raises(RouteError, match="bogus"):
        SumoDrivingEnv("train_circuit", ego_route=["tr0", "bogus"])
    with pytest.raises(ConfigError, match="sensor_preset = 'nope'"):
        SumoDrivingEnv("train_circuit", sensor_preset="nope")
    with pytest.raises(ConfigError, match="ego_lane"):
        SumoDrivingEnv("train_circuit", ego_lane=7)
    with pytest.raises(ConfigError, match="reward"):
        SumoDrivingEnv("train_circuit", reward="fast")
    # the process stays usable: a good env still runs
    env = env_factory("train_circuit", ego_speed=5.0)
    env.reset(seed=0)
    env.step(np.zeros(2, np.float32))


def test_reset_close_cycles_do_not_leak(env_factory) -> None:
    env = env_factory("highway", ego_speed=20.0, traffic=TrafficSpec(count=20))
    fds = []
    for i in range(15):
        env.reset(seed=i)
        env.step(np.zeros(2, np.float32))
        env.close()
        env.close()  # idempotent
        fds.append(len(os.listdir("/proc/self/fd")))
    assert fds[-1] <= fds[2]
    env.reset(seed=99)  # reusable after close


def test_render_rgb_array_and_gif(tmp_path: Path, env_factory) -> None:
    env = env_factory(
        "highway", ego_speed=20.0, traffic=TrafficSpec(count=30), render_mode="rgb_array"
    )
    env.reset(seed=1)
    frames = []
    for _ in range(5):
        env.step(np.zeros(2, np.float32))
        frames.append(env.render())
    f = frames[-1]
    assert f.shape == (400, 400, 3) and f.dtype == np.uint8
    assert len(np.unique(f.reshape(-1, 3), axis=0)) > 4  # road, grass, ego, rays...
    out = save_video(frames, tmp_path / "ep.gif")
    assert out.stat().st_size > 1000


def test_sumo_driver_mode_follows_sumo(env_factory) -> None:
    env = env_factory("train_circuit", ego_speed=10.0, ego_driver="sumo", max_steps=300)
    env.reset(seed=0)
    for _ in range(300):
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        if term or trunc:
            break
    assert not term and info["distance_m"] > 500.0  # SUMO drove the ego 30 s along the loop
    assert info["speed_mps"] > 18.0  # near the 22.22 m/s limit
    assert abs(info["lane_offset_m"]) < 0.3


@pytest.mark.parametrize(("seed", "start"), [(0, 20.0), (1, 20.0), (2, 20.0), (0, 30.0)])
def test_sumo_driver_cruises_at_the_limit_whatever_the_seed(
    env_factory, seed: int, start: float
) -> None:
    """SUMO's driver of the ego has speed factor 1 (DEFAULT_VEHTYPE's own is drawn per car
    around 1 with deviation 0.1): on the empty 25 m/s straight it settles at the limit, and a
    start above the limit is accepted (SUMO refuses one where the type allows no deviation)."""
    env = env_factory("straight_3lane", ego_speed=start, ego_lane=1, ego_driver="sumo")
    env.reset(seed=seed)
    speeds = []
    for _ in range(150):
        _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        speeds.append(info["speed_mps"])
        if term or trunc:
            break
    # once settled never above the limit, and within SUMO's dawdling (Krauss sigma) of it
    assert max(speeds[-100:]) <= 25.0 + 1e-3
    assert np.mean(speeds[-50:]) > 24.5


def test_sumo_driver_with_our_cars_acceleration(env_factory) -> None:
    """``sumo_accel="ego"``: SUMO's driver gets, every step, what our car gives at full
    throttle. From 18 m/s on the empty 25 m/s straight, in a car without the kickdown (our
    gearbox stays in 4th, about 1.3-1.0 m/s^2 over these speeds), it gains at most what full
    throttle gives that car in the same time, and far less than with its vType's 2.6 m/s^2;
    the gear it reports follows our gearbox."""
    from drl_safety.world.vehicle import VehicleModel, VehicleParams

    no_kickdown = VehicleParams(kickdown_rpm=0.0)
    gains = {}
    for accel in ("vtype", "ego"):
        env = env_factory(
            "straight_3lane",
            ego_speed=18.0,
            ego_lane=1,
            ego_driver="sumo",
            sumo_accel=accel,
            vehicle=no_kickdown,
        )
        _, info = env.reset(seed=0)
        start, gears = info["speed_mps"], []
        for _ in range(30):
            _, _, term, trunc, info = env.step(np.zeros(2, np.float32))
            gears.append(env.state.gear)
            assert not (term or trunc)
        gains[accel] = info["speed_mps"] - start
        env.close()
    model = VehicleModel(no_kickdown)
    car = model.reset(0.0, 0.0, 0.0, 18.0)
    for _ in range(30):
        model.step(car, 0.0, 1.0, 0.1)
    assert gains["vtype"] > 4.0  # 2.6 m/s^2 less SUMO's dawdling, over 3 s
    assert 0.5 * (car.vx - 18.0) < gains["ego"] <= car.vx - 18.0 + 0.05
    assert gains["ego"] < 0.6 * gains["vtype"]
    assert gears == [4] * 30


def test_sumo_accel_needs_sumo_driver() -> None:
    from drl_safety.env.config import EnvConfig

    with pytest.raises(ConfigError, match="sumo_accel"):
        EnvConfig(net_file="straight_3lane", sumo_accel="ego")
    with pytest.raises(ConfigError, match="sumo_accel"):
        EnvConfig(net_file="straight_3lane", ego_driver="sumo", sumo_accel="fast")


def test_async_vector_env_one_sumo_per_process() -> None:
    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make(drl_safety.ENV_ID, net_file="train_circuit", ego_speed=10.0)] * 2
    )
    try:
        obs, _ = envs.reset(seed=[1, 2])
        assert obs["track"].shape == (2, 19)
        for _ in range(5):
            obs, r, _, _, _ = envs.step(np.zeros((2, 2), np.float32))
        assert np.all(r > 0)
    finally:
        envs.close()


def test_reward_variants_and_terms(env_factory) -> None:
    # 30 m/s on a 25 m/s road, on the centre line of the middle lane, heading along it
    for name, expected in (("paper", 30.0), ("gym_torcs", 30.0), ("gym_torcs_limit", 25.0)):
        env = env_factory("straight_3lane", ego_speed=30.0, ego_lane=1, reward=name)
        env.reset(seed=0)
        _, r, _, _, info = env.step(np.array([0.0, 0.0], np.float32))
        v = info["speed_mps"]
        assert info["reward_terms"]["speed_along_axis"] == pytest.approx(
            min(v, expected) * 3.6 / 150, rel=1e-3
        )
        assert r == pytest.approx(sum(info["reward_terms"].values()))
        env.close()


def test_a_sumo_collision_counts_only_where_the_footprints_touch() -> None:
    """SUMO's lane-based report is confirmed by the footprint gap of the car it names: 0.05 m
    (within 0.1) counts, 1.46 m (seen: a car moving over while the ego straddled the line)
    does not; a partner outside the neighbours, or none named, keeps SUMO's word."""
    from drl_safety.env.driving_env import SUMO_CONTACT_TOL_M, sumo_contact_confirmed

    ids = ("a", "b")
    assert SUMO_CONTACT_TOL_M == 0.1
    assert sumo_contact_confirmed(["a"], ids, np.array([0.05, 3.0]))
    assert not sumo_contact_confirmed(["a"], ids, np.array([1.46, 3.0]))
    assert sumo_contact_confirmed(["a", "b"], ids, np.array([1.46, 0.1]))
    assert sumo_contact_confirmed(["c"], ids, np.array([1.46, 3.0]))
    assert sumo_contact_confirmed([], ids, np.array([1.46, 3.0]))
