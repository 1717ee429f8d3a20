"""Where SUMO gets our ego each step: on the lane our own projection found, where it can.

``moveTo(lane, pos)`` (:meth:`Sim.place_ego_on_lane`) puts the ego on the lane it occupies,
at its position and speed, before SUMO's step plans the traffic: the cars behind it on that
lane follow it, lane changers see it there, and SUMO's step pays no lane search. ``moveToXY``
(:meth:`Sim.place_ego`, free placement) stays where ``moveTo`` cannot say where the ego is:
on a junction-internal lane, off every lane of its SUMO route, beyond its lane's edges (the
centre outside the lane), driving backwards, or within one step of the lane's start or end.
"""

from __future__ import annotations

import math

from drl_safety.world.road import LanePoint, Road, Route
from drl_safety.world.sim import Sim
from drl_safety.world.vehicle import VehicleState


class EgoPlacer:
    """Pushes our ego's pose into SUMO (see the module docstring)."""

    def __init__(self, road: Road, route: Route, ego_length: float, lane_scale: list[float]):
        edges = set(route.edges)
        self.road = road
        self.half_length = 0.5 * ego_length
        # per Road lane: (SUMO lane id, SUMO length, shape length / SUMO length, half width)
        # for a normal lane of the ego route; None where moveTo cannot be used
        self._lanes = [
            (ln.lane_id, ln.length, scale, 0.5 * ln.width)
            if not ln.internal and ln.edge_id in edges and ln.length > 0
            else None
            for ln, scale in zip(road.lanes, lane_scale, strict=True)
        ]
        self.on_lane_steps = 0  # steps placed with moveTo (for tests and benchmarks)
        self.free_steps = 0  # steps placed with moveToXY

    def place(self, sim: Sim, st: VehicleState, lp: LanePoint) -> None:
        """Place the ego at ``st`` (centre pose) whose projection is ``lp``."""
        lane = self._lanes[lp.lane]
        if lane is not None and abs(lp.lateral) <= lane[3]:
            lane_id, length, scale, _ = lane
            err = lp.heading - st.psi
            c = math.cos(err)
            v = st.vx * c + st.vy * math.sin(err)  # speed along the lane [m/s]
            front = (lp.s + self.half_length * c) / scale  # front bumper [m, SUMO units]
            if v >= 0.0 and front <= length and sim.place_ego_on_lane(lane_id, front, v):
                self.on_lane_steps += 1
                return
        sim.release_ego_speed()
        sim.place_ego(st.x, st.y, st.psi)
        self.free_steps += 1
