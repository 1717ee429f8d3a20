"""Generated traffic in real SUMO: every vehicle asked for is on the road from the first step,
and none appears later anywhere but at the route's entry (no vehicle from nowhere)."""

from __future__ import annotations

import pytest

from drl_safety.env.driving_env import SumoDrivingEnv
from drl_safety.world.traffic import TrafficGenerator, TrafficSpec


def _lane_km(env: SumoDrivingEnv) -> float:
    road = env.road
    edges = env.route.edges
    return sum(len(road.edge_lanes[e]) * road.net.getEdge(e).getLength() for e in edges) / 1e3


@pytest.mark.parametrize(
    ("net", "density"),
    [("highway", 40.0), ("train_circuit", 30.0)],
)
def test_dense_traffic_is_all_inserted_at_once(net: str, density: float) -> None:
    env = SumoDrivingEnv(
        net, ego_driver="sumo", max_steps=400, traffic=TrafficSpec(density_veh_per_km_lane=density)
    )
    try:
        _, info = env.reset(seed=3)
        asked = round(density * _lane_km(env))
        # all but a few of the requested vehicles inserted at their slots at the first step
        assert info["n_traffic_inserted"] >= 0.97 * asked
        assert len(env.sim.vehicle_ids()) - 1 == info["n_traffic_inserted"]
        entry = env.route.edges[0]
        n_entry_lanes = len(env.road.edge_lanes[entry])
        seen = set(env.sim.vehicle_ids())
        late: list[tuple[str, str, float]] = []
        for _ in range(300):
            env.step(env.action_space.sample() * 0.0)
            # the inflow queues at most one vehicle per entry lane
            assert len(env.sim.pending_vehicle_ids()) <= n_entry_lanes
            for veh in set(env.sim.vehicle_ids()) - seen:
                edge, _, pos = env.sim.vehicle_lane(veh)
                late.append((edge, veh, pos))
            seen = set(env.sim.vehicle_ids())
        if net == "train_circuit":  # a closed loop has no inflow: nobody is added later
            assert late == []
        else:  # the open highway's inflow: new vehicles only at the route's entry
            assert late, "the inflow added no vehicle in 30 s"
            for edge, veh, pos in late:
                assert edge == entry and pos < 10.0, (veh, edge, pos)
    finally:
        env.close()


def test_clear_ahead_is_the_start_speeds_stopping_distance() -> None:
    env = SumoDrivingEnv("train_circuit")
    gen = TrafficGenerator(TrafficSpec(), env.road, env.route)
    # 20 m/s: 1 s of headway (20 m) + 20^2 / (2 x 4.5) = 44.44 m
    assert gen.clear_ahead_m(20.0) == pytest.approx(20.0 + 400.0 / 9.0)
    assert gen.clear_ahead_m(3.0) == 20.0  # at least clear_zone_m
    spec = TrafficSpec(clear_headway_s=0.0, clear_decel_mps2=9.0)
    assert TrafficGenerator(spec, env.road, env.route).clear_ahead_m(30.0) == pytest.approx(50.0)


@pytest.mark.parametrize("net", ["highway", "train_circuit"])
def test_nobody_stands_in_front_of_a_fast_start(net: str) -> None:
    """Dense traffic departs at the speed safe behind its leaders, a standstill where it is
    jammed; none of it starts inside the ego's stopping distance ahead, in any lane."""
    speed = 25.0
    env = SumoDrivingEnv(
        net,
        ego_speed=speed,
        ego_lane=1,
        max_steps=10,
        traffic=TrafficSpec(density_veh_per_km_lane=45.0),
    )
    try:
        obs, info = env.reset(seed=1)
        assert info["n_traffic_inserted"] > 100
        nb = obs["neighbours"]
        present = nb[:, 0] > 0
        ahead = present & (nb[:, 1] > 0)
        clear = 1.0 * speed + speed**2 / (2 * 4.5)  # the defaults: 94.4 m
        # from the ego's rear bumper (its route coordinate) to the other's front (its slot)
        reach = nb[ahead, 1] + 0.5 * nb[ahead, 5] + 0.5 * env.params.length
        assert reach.size == 0 or reach.min() >= clear - 0.5  # less what 0.1 s moved
        assert present.sum() > 5  # but traffic all around it
    finally:
        env.close()
