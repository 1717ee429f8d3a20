"""The ``neighbours`` observation on real SUMO: road (Frenet) coordinates of the ego's lane."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drl_safety.env.sensors import (
    DDPG_KEYS,
    N_NEIGHBOURS,
    NEIGHBOUR_COLUMNS,
    NEIGHBOUR_POSES_KEY,
    NEIGHBOUR_POSES_SHAPE,
    NEIGHBOURS_KEY,
    NEIGHBOURS_SHAPE,
    OBS_LAYOUT,
    flat_size,
    flatten,
    mirror_map,
)

pytestmark = pytest.mark.sumo

HOLD = np.array([0.0, -1.0], np.float32)  # the ego stands still (full brake)
DEFAULT_LEN = 5.0  # SUMO's DEFAULT_VEHTYPE length [m]
EGO_LEN = 4.6


def _place(env, veh_id: str, lane: int, front_pos: float, speed: float = 0.0) -> None:
    """A SUMO car on the ego route with its front bumper at ``front_pos`` [m] on the first edge,
    held at ``speed`` without lane changes."""
    sim = env.unwrapped.sim
    route_id = f"r_{veh_id}"
    sim.add_route(route_id, list(env.unwrapped.route.edges) * 2)
    sim.add_vehicle(veh_id, route_id, depart_lane=lane, depart_pos=front_pos, depart_speed=speed)


def _hold(env, veh_id: str, speed: float = 0.0) -> None:
    sim = env.unwrapped.sim
    sim.set_speed(veh_id, speed)
    sim.set_lane_change_mode(veh_id, 0)


def _row(obs, i: int = 0) -> dict[str, float]:
    return dict(zip(NEIGHBOUR_COLUMNS, (float(v) for v in obs[NEIGHBOURS_KEY][i]), strict=True))


def test_layout_matches_the_shield_spec() -> None:
    from drl_safety.controllers import shield

    assert NEIGHBOURS_KEY == shield.NEIGHBOURS_KEY
    assert NEIGHBOURS_SHAPE == shield.NEIGHBOURS_SHAPE == (16, 8)
    assert NEIGHBOUR_COLUMNS == shield.NEIGHBOUR_COLUMNS
    assert NEIGHBOURS_KEY not in DDPG_KEYS
    assert OBS_LAYOUT[NEIGHBOURS_KEY][0] == 128
    obs = {k: np.zeros(OBS_LAYOUT[k][0], np.float32) for k in DDPG_KEYS}
    assert flatten(obs).shape == (flat_size(),)  # the defaults are unchanged
    obs[NEIGHBOURS_KEY] = np.ones(NEIGHBOURS_SHAPE, np.float32)
    assert flatten(obs, (NEIGHBOURS_KEY,)).shape == (128,)
    perm, sign = mirror_map((NEIGHBOURS_KEY,))
    assert list(perm) == list(range(128))
    assert sign.reshape(NEIGHBOURS_SHAPE)[0].tolist() == [1, 1, -1, 1, -1, 1, 1, 1]
    assert NEIGHBOUR_POSES_KEY not in DDPG_KEYS
    assert OBS_LAYOUT[NEIGHBOUR_POSES_KEY][0] == 64
    perm, sign = mirror_map((NEIGHBOUR_POSES_KEY,))
    assert list(perm) == list(range(64))
    assert sign.reshape(NEIGHBOUR_POSES_SHAPE)[0].tolist() == [1, -1, -1, 1]  # y, heading


@pytest.mark.parametrize(("lane", "want_d"), [(1, 0.0), (2, 3.2), (0, -3.2)])
def test_a_car_ahead_reads_gap_and_lane(env_factory, lane: int, want_d: float) -> None:
    env = env_factory("straight_3lane", ego_lane=1, ego_start_pos_m=50.0, max_steps=100)
    obs, _ = env.reset(seed=0)
    assert obs[NEIGHBOURS_KEY].shape == NEIGHBOURS_SHAPE
    assert not obs[NEIGHBOURS_KEY].any()  # nobody yet: all padding
    gap = 17.0  # bumper to bumper
    _place(env, "lead", lane, 50.0 + EGO_LEN + gap + DEFAULT_LEN)
    obs, *_ = env.step(HOLD)
    _hold(env, "lead")
    for _ in range(3):
        obs, *_ = env.step(HOLD)
    r = _row(obs)
    assert r["present"] == 1.0
    assert r["s_gap"] == pytest.approx(gap + 0.5 * (EGO_LEN + DEFAULT_LEN), abs=0.05)
    assert r["d"] == pytest.approx(want_d, abs=0.05)
    assert r["v_long"] == pytest.approx(0.0, abs=1e-6)
    assert r["v_lat"] == pytest.approx(0.0, abs=1e-6)
    assert (r["length"], r["width"]) == (pytest.approx(5.0), pytest.approx(1.8))
    assert r["decel"] == pytest.approx(4.5)  # SUMO's default decel
    assert not obs[NEIGHBOURS_KEY][1:].any()
    assert env.observation_space.contains(obs)


def test_rows_are_sorted_nearest_first_and_padded(env_factory) -> None:
    env = env_factory(
        "straight_3lane",
        ego_lane=1,
        ego_start_pos_m=300.0,
        max_steps=100,
        neighbour_decel="emergencyDecel",
    )
    env.reset(seed=0)
    spots = [(0, 420.0), (1, 380.0), (2, 330.0), (1, 250.0), (2, 600.0)]
    for k, (lane, pos) in enumerate(spots):
        _place(env, f"v{k}", lane, pos)
    env.step(HOLD)
    for k in range(len(spots)):
        _hold(env, f"v{k}")
    obs, *_ = env.step(HOLD)
    nb = obs[NEIGHBOURS_KEY]
    n = int(nb[:, 0].sum())
    assert n == len(spots) - 1  # the one 600 m away (centre to centre > 200 m) is dropped
    dist = np.hypot(nb[:n, 1], nb[:n, 2])
    assert np.all(np.diff(dist) >= 0.0)
    assert not nb[n:].any()
    assert np.all(nb[:n, 7] == pytest.approx(9.0))  # SUMO's default emergencyDecel


def test_more_than_16_vehicles_keeps_the_16_nearest(env_factory) -> None:
    env = env_factory("straight_3lane", ego_lane=1, ego_start_pos_m=300.0, max_steps=100)
    env.reset(seed=0)
    fronts = [320.0 + 12.0 * k for k in range(12)]
    spots = [(lane, f) for f in fronts for lane in (0, 2)]  # 24 cars, none in the ego lane
    for k, (lane, pos) in enumerate(spots):
        _place(env, f"v{k}", lane, pos)
    env.step(HOLD)
    for k in range(len(spots)):
        _hold(env, f"v{k}")
    obs, *_ = env.step(HOLD)
    nb = obs[NEIGHBOURS_KEY]
    assert nb[:, 0].sum() == N_NEIGHBOURS
    ego_centre = 300.0 + 0.5 * EGO_LEN
    want = sorted(math.hypot(f - 2.5 - ego_centre, 3.2) for _, f in spots)[:N_NEIGHBOURS]
    np.testing.assert_allclose(np.hypot(nb[:, 1], nb[:, 2]), want, atol=0.05)


def test_on_a_curve_the_lane_assignment_holds_where_ego_frame_y_does_not(env_factory) -> None:
    """Circle of radius 100 m: a car 40 m ahead in the next lane is centred in its lane (d =
    lane width) and at the arc-length gap, while its ego-frame y is several metres off."""
    env = env_factory("circle", ego_lane=0, ego_start_pos_m=10.0, max_steps=100)
    env.reset(seed=0)
    _place(env, "lead", 1, 10.0 + EGO_LEN + 40.0 + DEFAULT_LEN)
    env.step(HOLD)
    _hold(env, "lead")
    obs, *_ = env.step(HOLD)
    r = _row(obs)
    u = env.unwrapped
    width = u.road.lanes[u.road.edge_lanes["c0"][0]].width
    assert r["d"] == pytest.approx(width, abs=0.1)
    # the gap along the ego's (outer, right) lane centreline: SUMO's positions scaled to it
    scale = u._lane_scale[u.road.edge_lanes["c0"][0]]
    assert r["s_gap"] == pytest.approx((40.0 + 0.5 * (EGO_LEN + DEFAULT_LEN)) * scale, abs=0.2)
    # what the ego frame would say
    x, y, _, _ = u.sim.vehicle_pose("lead")
    st = u.state
    ego_y = math.cos(st.psi) * (y - st.y) - math.sin(st.psi) * (x - st.x)
    assert abs(ego_y - width) > 4.0  # the ego frame would put it two lanes over


def test_neighbour_poses_are_the_same_cars_in_the_ego_frame(env_factory) -> None:
    """``neighbourPoses``, row for row with ``neighbours``: on the circle (radius 100 m) a car
    40 m ahead in the next lane at 5 m/s is where SUMO says, seen from the ego's centre along
    its heading (x forward, y left: several metres left where the road curves left), its
    heading relative to the ego's the road's turn between them, its speed SUMO's; padding
    rows are zeros."""
    env = env_factory("circle", ego_lane=0, ego_start_pos_m=10.0, max_steps=100)
    env.reset(seed=0)
    _place(env, "lead", 1, 10.0 + EGO_LEN + 40.0 + DEFAULT_LEN, speed=5.0)
    env.step(HOLD)
    _hold(env, "lead", 5.0)
    obs, *_ = env.step(HOLD)
    u = env.unwrapped
    poses = obs[NEIGHBOUR_POSES_KEY]
    assert poses.shape == NEIGHBOUR_POSES_SHAPE
    assert obs[NEIGHBOURS_KEY][0, 0] == 1.0 and not obs[NEIGHBOURS_KEY][1:].any()
    assert not poses[1:].any()
    x, y, h, _ = u.sim.vehicle_pose("lead")
    st = u.state
    c, s = math.cos(st.psi), math.sin(st.psi)
    want_x = c * (x - st.x) + s * (y - st.y)
    want_y = c * (y - st.y) - s * (x - st.x)
    assert poses[0, 0] == pytest.approx(want_x, abs=1e-3)
    assert poses[0, 1] == pytest.approx(want_y, abs=1e-3)
    assert want_x > 40.0 and want_y > 4.0  # ahead, and left where the circle bends
    rel = math.remainder(h - st.psi, 2.0 * math.pi)
    assert poses[0, 2] == pytest.approx(rel, abs=1e-5)
    assert 0.3 < rel < 0.7  # about 50 m of a 100 m circle: 0.5 rad
    assert poses[0, 3] == pytest.approx(5.0, abs=0.05)


def test_gaps_are_continuous_around_a_circuit_with_traffic(env_factory) -> None:
    """Through junctions (internal lanes: the Road's projection) the road coordinates of each
    vehicle move by its relative speed only; its lateral position stays on a lane centre."""
    from drl_safety.world.traffic import TrafficSpec

    env = env_factory(
        "test_circuit",
        ego_lane=1,
        ego_speed=15.0,
        traffic=TrafficSpec(density_veh_per_km_lane=12.0),
        max_steps=400,
    )
    obs, _ = env.reset(seed=3)
    u = env.unwrapped
    dt = u.config.step_length
    prev: dict[str, tuple[float, float]] = {}
    checked = 0
    ego_lane = None
    for _ in range(250):
        steer = 2.0 * float(obs["laneHeadingError"][0]) - 0.3 * float(obs["laneOffset"][0])
        accel = 0.3 if obs["speedX"][0] < 15.0 else 0.0
        obs, _, term, trunc, info = env.step(np.array([steer, accel], np.float32))
        if term or trunc:
            break
        if info["lane_index"] != ego_lane:  # a new reference lane: arc lengths along it
            ego_lane, prev = info["lane_index"], {}
        e = u._history[-1]
        nb = obs[NEIGHBOURS_KEY]
        now = {}
        for j, vid in enumerate(e.ids):
            s_gap, d = float(nb[j, 1]), float(nb[j, 2])
            now[vid] = (s_gap, float(nb[j, 3]))
            if vid in prev:
                moved = s_gap - prev[vid][0]
                rel = (prev[vid][1] - float(obs["speedX"][0])) * dt
                assert abs(moved - rel) < 0.6, (vid, moved, rel)
                checked += 1
            # centred in a lane (SUMO cars keep their lane centre), relative to the ego's lane
            if abs(s_gap) < 60.0:
                lanes_off = d / 3.2
                assert abs(lanes_off - round(lanes_off)) < 0.15, (vid, s_gap, d)
        prev = now
    assert checked > 100


def test_a_car_off_the_route_is_placed_in_the_ego_lanes_local_frame(env_factory) -> None:
    """A car standing on the on-ramp (not on the ego route): the Road's projection fallback,
    relative position along and across the ego lane's local direction."""
    env = env_factory("highway", ego_lane=0, ego_start_pos_m=1800.0, max_steps=100)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    sim.add_route("ramp", ["r0", "hm"])
    sim.add_vehicle("ramp_car", "ramp", depart_lane=0, depart_pos=250.0, depart_speed=0.0)
    env.step(HOLD)
    _hold(env, "ramp_car")
    obs, *_ = env.step(HOLD)
    u = env.unwrapped
    assert u.sim.vehicle_lane("ramp_car")[0] == "r0"
    x, y, _, _ = u.sim.vehicle_pose("ramp_car")
    st = u.state
    lp = u.road.project(st.x, st.y)
    c, s = math.cos(lp.heading), math.sin(lp.heading)
    want_s = c * (x - st.x) + s * (y - st.y)
    want_d = lp.lateral + c * (y - st.y) - s * (x - st.x)
    j = u._history[-1].ids.index("ramp_car")
    r = _row(obs, j)
    assert r["s_gap"] == pytest.approx(want_s, abs=0.01)
    assert r["d"] == pytest.approx(want_d, abs=0.01)
    assert r["v_long"] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("chord_rule", [False, True])
def test_a_car_beside_on_a_later_pass_of_the_route_is_beside(
    env_factory, tmp_path, monkeypatch, chord_rule: bool
) -> None:
    """On the test town the route goes north on ``7#0`` and comes back south on ``-7#0`` (the
    other carriageway of the same street): a car standing on ``-7#0`` right beside the ego is
    far ahead in route coordinates. Measured along the route it is no car beside (out of range,
    or 100 m or more away; the shield never saw a car waiting beside it this way, the town's
    collisions in tight turns); where the arc length disagrees with the distance by that much,
    the car is measured in the ego lane's local frame, as one off the route."""
    import sumolib
    from road_helpers import build_city

    import drl_safety.env.driving_env as de

    if not chord_rule:
        monkeypatch.setattr(de, "ROUTE_GAP_SLACK_M", math.inf)
    city = build_city(tmp_path)
    net = sumolib.net.readNet(str(city))
    path, _ = net.getShortestPath(net.getEdge("7#0"), net.getEdge("-7#0"))
    edges = [e.getID() for e in path]
    env = env_factory(city, ego_route=edges, ego_lane=1, ego_start_pos_m=30.0, max_steps=50)
    env.reset(seed=0)
    u = env.unwrapped
    sim = u.sim
    sim.add_route("r_beside", ["-7#0"])
    length = net.getEdge("-7#0").getLength()
    sim.add_vehicle("beside", "r_beside", depart_lane=1, depart_pos=length - 28.0, depart_speed=0.0)
    env.step(HOLD)
    _hold(env, "beside")
    obs, *_ = env.step(HOLD)
    x, y, _, _ = sim.vehicle_pose("beside")
    st = u.state
    assert math.hypot(x - st.x, y - st.y) < 8.0  # really beside the ego
    ids = u._history[-1].ids
    if not chord_rule:
        assert "beside" not in ids or abs(_row(obs, ids.index("beside"))["s_gap"]) > 50.0
        return
    r = _row(obs, ids.index("beside"))
    lp = u.road.project(st.x, st.y)
    c, s = math.cos(lp.heading), math.sin(lp.heading)
    assert r["s_gap"] == pytest.approx(c * (x - st.x) + s * (y - st.y), abs=0.01)
    assert abs(r["s_gap"]) < 8.0
    assert r["d"] == pytest.approx(lp.lateral + c * (y - st.y) - s * (x - st.x), abs=0.01)
    assert r["d"] > 2.0  # the other carriageway, to the ego's left
