"""The ``laneChoice`` key: the lanes the ego may change to on its route edge.

For the ego's reference lane (:mod:`drl_safety.env.route`, the lane ``laneOffset`` and the
``neighbours`` rows are measured against) the key holds, in the order of
:data:`~drl_safety.env.sensors.LANE_CHOICE_FIELDS`:

- ``lanesLeft``, ``lanesRight``: the number of the edge's lanes the ego may drive on
  (same direction, its vehicle class allowed) to the left / right of the reference lane; the
  opposite carriageway, sidewalks, bus and bike lanes are not counted;
- ``leftContinues``, ``hereContinues``, ``rightContinues``: 1 where the lane to the left, the
  reference lane itself, the lane to the right connects to the route's next edge (SUMO's
  "best lanes", :attr:`drl_safety.world.road.Route.connecting`), else 0 (0 also where there
  is no such lane); on the last edge of an open route, and on edges off the route, every lane
  continues;
- ``inJunction``: 1 on an internal (junction) lane, where there is no lane to change to
  (both counts 0, ``hereContinues`` 1).

The values depend only on the lane, so they are computed once per lane and cached; each call
returns a copy (an env returns fresh observation data every step).

The ``turnAhead`` key (:class:`TurnAhead`): the distance along the reference lane to its end
(the route's next junction; 0 on an internal lane) and the radius of the junction path from
that lane to the route's next edge: the heading change from the path's first to its last
segment over the length between those segments' midpoints (an internal lane: its own shape);
where the lane has no connection to the next edge, the
tightest of the edge's paths. Capped at :data:`~drl_safety.env.sensors.TURN_RANGE_M`; both
capped on the last edge of an open route. The radius is cached per lane; the distance costs a
subtraction a step.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import sumolib
from numpy.typing import NDArray

from drl_safety.env.sensors import LANE_CHOICE_FIELDS, TURN_RANGE_M
from drl_safety.world.geometry import wrap_angle
from drl_safety.world.road import LanePoint, Road, Route, via_chain


class LaneChoices:
    """The ``laneChoice`` values of each lane of ``road`` for ``route`` (module docstring)."""

    def __init__(self, road: Road, route: Route) -> None:
        self.road = road
        self.route = route
        self._cache: dict[int, NDArray[np.float32]] = {}

    def __call__(self, lane: int) -> NDArray[np.float32]:
        """The key's values for Road lane index ``lane`` (a fresh array)."""
        out = self._cache.get(lane)
        if out is None:
            out = self._cache[lane] = np.array(self._compute(lane), np.float32)
        return out.copy()

    def _compute(self, lane: int) -> tuple[float, ...]:
        info = self.road.lanes[lane]
        if info.internal:
            return (0.0, 0.0, 0.0, 1.0, 0.0, 1.0)
        by_index = {self.road.lanes[k].index: k for k in self.road.edge_lanes[info.edge_id]}
        conn = self.route.connecting.get(info.edge_id)

        def continues(index: int) -> float:
            k = by_index.get(index)
            if k is None:
                return 0.0
            return 1.0 if conn is None or not conn or k in conn else 0.0

        i = info.index
        left = sum(1 for j in by_index if j > i)
        right = sum(1 for j in by_index if j < i)
        values = (left, right, continues(i + 1), continues(i), continues(i - 1), 0.0)
        assert len(values) == len(LANE_CHOICE_FIELDS)
        return tuple(float(v) for v in values)


def _shape_radius(shape: list[tuple[float, float]]) -> float:
    """Radius [m] of a polyline path, capped: the heading change from its first to its last
    segment over the path length between those segments' midpoints (a straight segment, or
    one segment alone, turns by nothing)."""
    if len(shape) < 3:
        return TURN_RANGE_M
    seg = [math.dist(p, q) for p, q in itertools.pairwise(shape)]
    (x0, y0), (x1, y1) = shape[0], shape[1]
    (x2, y2), (x3, y3) = shape[-2], shape[-1]
    turn = wrap_angle(math.atan2(y3 - y2, x3 - x2) - math.atan2(y1 - y0, x1 - x0))
    length = sum(seg) - 0.5 * (seg[0] + seg[-1])
    return min(TURN_RANGE_M, length / max(abs(turn), 1e-9))


class TurnAhead:
    """The ``turnAhead`` values of the ego's reference lane for ``route`` (module docstring)."""

    def __init__(self, road: Road, route: Route) -> None:
        self.road = road
        self.route = route
        self._next = {e: route.edges[i + 1] for i, e in enumerate(route.edges[:-1])}
        if route.closed:
            self._next[route.edges[-1]] = route.edges[0]
        self._radius: dict[int, float] = {}

    def __call__(self, lp: LanePoint) -> NDArray[np.float32]:
        """The key's values at the reference lane point ``lp`` (a fresh array)."""
        radius = self._radius.get(lp.lane)
        if radius is None:
            radius = self._radius[lp.lane] = self._compute(lp.lane)
        info = self.road.lanes[lp.lane]
        if radius >= TURN_RANGE_M:
            return np.array([TURN_RANGE_M, TURN_RANGE_M], np.float32)
        dist = 0.0 if info.internal else min(TURN_RANGE_M, max(0.0, info.length - lp.s))
        return np.array([dist, radius], np.float32)

    def _compute(self, lane: int) -> float:
        info = self.road.lanes[lane]
        net = self.road.net
        if info.internal:
            return _shape_radius(net.getLane(info.lane_id).getShape())
        nxt = self._next.get(info.edge_id)
        if nxt is None:
            return TURN_RANGE_M
        own = [self._path_radius(c) for c in self._conns(info.lane_id, nxt)]
        if own:
            return min(own)
        radii = [
            self._path_radius(c)
            for k in self.road.edge_lanes[info.edge_id]
            for c in self._conns(self.road.lanes[k].lane_id, nxt)
        ]
        return min(radii, default=TURN_RANGE_M)

    def _conns(self, lane_id: str, to_edge: str) -> list[sumolib.net.connection.Connection]:
        lane = self.road.net.getLane(lane_id)
        return [c for c in lane.getOutgoing() if c.getTo().getID() == to_edge]

    def _path_radius(self, conn: sumolib.net.connection.Connection) -> float:
        """The junction path's radius: its internal lanes' shapes joined."""
        net = self.road.net
        shape: list[tuple[float, float]] = []
        for v in via_chain(net, conn):
            part = [tuple(p[:2]) for p in net.getLane(v).getShape()]
            shape += part[1:] if shape and math.dist(shape[-1], part[0]) < 1e-6 else part
        return _shape_radius(shape)


__all__ = ["LaneChoices", "TurnAhead"]
