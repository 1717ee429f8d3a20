"""Generated traffic in real SUMO: every vehicle asked for is on the road from the first step,
and none appears later anywhere but at the route's entry (no vehicle from nowhere)."""

from __future__ import annotations

import pytest

from drl_safety.env.driving_env import SumoDrivingEnv
from drl_safety.world.traffic import TrafficSpec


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
