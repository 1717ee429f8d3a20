"""SUMO's traffic sees our ego on the lane it occupies (drl_safety.env.placement), in real SUMO."""

from __future__ import annotations

import libsumo
import numpy as np
import pytest

pytestmark = pytest.mark.sumo


def _hold_lane(obs: dict[str, np.ndarray], offset: float, accel: float) -> np.ndarray:
    steer = 2.0 * float(obs["laneHeadingError"][0]) - 0.3 * (float(obs["laneOffset"][0]) - offset)
    return np.array([steer, accel], np.float32)


@pytest.mark.parametrize("offset", [0.0, 0.9])
def test_a_faster_follower_in_the_egos_lane_brakes_for_it(env_factory, offset: float) -> None:
    """A SUMO car 80 m behind the ego in its lane at 30 m/s (no lane changes allowed) gets the
    ego as its leader from its insertion on and slows to the ego's speed, without a collision;
    also with the ego 0.9 m off its lane centre (its footprint still inside the lane)."""
    env = env_factory(
        "highway", ego_speed=15.0, ego_lane=1, ego_start_pos_m=200.0, ego_lateral_offset_m=offset
    )
    obs, _ = env.reset(seed=0)
    env.sim.add_route("r", list(env.route.edges))
    env.sim.add_vehicle("f", "r", depart_lane=1, depart_pos=120.0, depart_speed=30.0)
    env.sim.set_lane_change_mode("f", 0)
    leaders, speeds = [], []
    for _ in range(200):
        obs, _, term, _, info = env.step(_hold_lane(obs, offset, 0.05))
        assert not term, info["termination"]
        if "f" not in env.sim.vehicle_ids():  # SUMO inserts it when its insertion gap is free
            continue
        leader = libsumo.vehicle.getLeader("f", 200.0)
        leaders.append(leader[0] if leader else "")
        speeds.append(libsumo.vehicle.getSpeed("f"))
        assert abs(info["lane_offset_m"] - offset) < 0.3
    assert env.placer.on_lane_steps == 200 and env.placer.free_steps == 0
    assert len(leaders) >= 150 and leaders.count("ego") == len(leaders)
    assert max(speeds) > 29.0 and speeds[-1] < 30.0 - 8.0  # it braked
    assert abs(speeds[-1] - info["speed_mps"]) < 1.0  # and follows at the ego's speed
    _, gap = libsumo.vehicle.getLeader("f", 200.0)
    assert 0.0 < gap < 60.0


def test_sumo_puts_the_ego_where_our_dynamics_put_it(env_factory) -> None:
    """After each step SUMO's ego front bumper lies at our footprint's front along the lane, at
    our speed along it (moveTo one step behind plus setSpeed)."""
    env = env_factory("train_circuit", ego_speed=20.0, ego_lane=1)
    obs, _ = env.reset(seed=0)
    for _ in range(120):
        obs, _, term, _, info = env.step(_hold_lane(obs, 0.0, 0.3))
        assert not term
        x, y, _, v = env.sim.vehicle_pose("ego")
        st = env.state
        assert abs(v - info["speed_along_axis_mps"]) < 1e-6
        along = (x - st.x) * np.cos(st.psi) + (y - st.y) * np.sin(st.psi)
        assert abs(along) < 0.05 and np.hypot(x - st.x, y - st.y) < 0.3
    assert env.placer.on_lane_steps >= 110


def test_off_its_lane_the_ego_is_placed_freely(env_factory) -> None:
    """Once its centre is beyond its lane's edge (drifting off the rightmost lane) the ego is
    placed with moveToXY; before that, with moveTo."""
    env = env_factory("highway", ego_speed=15.0, ego_lane=0, ego_start_pos_m=200.0)
    obs, _ = env.reset(seed=0)
    half_width = 0.5 * float(obs["laneWidth"][0])
    for _ in range(30):  # steer right: off the rightmost lane
        _, _, term, _, info = env.step(np.array([-0.15, 0.0], np.float32))
        beyond = abs(info["lane_offset_m"]) > half_width
        assert env.placer.free_steps == (1 if beyond else 0), info["lane_offset_m"]
        if beyond or term:
            break
    assert env.placer.on_lane_steps > 0 and env.placer.free_steps == 1
