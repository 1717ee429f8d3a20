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
(the route's next junction, whether or not the path through it turns; 0 on an internal lane:
the shield's lane-end rule stops before the end of a lane that does not continue) and the
radius of the junction path from that lane to the route's next edge: the heading change from
the path's first to its last segment over the length between those segments' midpoints (an
internal lane: its own shape); where the lane has no connection to the next edge, the
tightest of the edge's paths. Capped at :data:`~drl_safety.env.sensors.TURN_RANGE_M`; both
capped on the last edge of an open route. The radius is cached per lane; the distance costs a
subtraction a step.

The ``pathAhead`` key (:class:`PathAhead`): where the route goes from the reference lane, as a
navigation map says it: the reference lane's centreline continued along the route (from a
normal lane the junction path to the route's next edge, from its own lane where it connects,
else from the nearest lane of its edge that does, then the lane that path leads to, and so on;
from an internal lane its next part, then its target lane), sampled at
:data:`~drl_safety.env.sensors.PATH_AHEAD_M` metres of path ahead of the ego's projection, in
the ego frame (x forward, y left, from the car's centre). Past the route's end the last
segment is continued straight. The polyline is cached per lane; a step costs sixteen
interpolations and eight rotations in plain floats (bit for bit ``np.interp``'s).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import sumolib
from numpy.typing import NDArray

from drl_safety.env.sensors import LANE_CHOICE_FIELDS, PATH_AHEAD_M, TURN_RANGE_M
from drl_safety.world.geometry import interp_at, wrap_angle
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
        if not info.internal and info.edge_id not in self._next:
            return np.array([TURN_RANGE_M, TURN_RANGE_M], np.float32)  # the route ends here
        dist = 0.0 if info.internal else min(TURN_RANGE_M, max(0.0, info.length - lp.s))
        return np.array([dist, min(radius, TURN_RANGE_M)], np.float32)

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


#: The cached path of a lane reaches at least this far past the lane's end [m].
PATH_REACH_M = max(PATH_AHEAD_M) + 10.0
_MAX_PARTS = 16  # lanes joined into one lane's path at most


class PathAhead:
    """The ``pathAhead`` values of the ego's reference lane for ``route`` (module docstring)."""

    def __init__(self, road: Road, route: Route, ahead_m: tuple[float, ...] = PATH_AHEAD_M) -> None:
        self.road = road
        self.route = route
        self.ahead_m = np.asarray(ahead_m, dtype=np.float64)
        self._ahead = self.ahead_m.tolist()
        self._next = {e: route.edges[i + 1] for i, e in enumerate(route.edges[:-1])}
        if route.closed:
            self._next[route.edges[-1]] = route.edges[0]
        self._paths: dict[int, tuple[list[float], list[float], list[float]]] = {}

    def __call__(self, lp: LanePoint, x: float, y: float, psi: float) -> NDArray[np.float32]:
        """The key's values for the reference lane point ``lp`` of the ego at ``(x, y)`` with
        heading ``psi`` [rad] (a fresh (n, 2) array)."""
        out = np.empty((len(self._ahead), 2), np.float32)
        out.ravel()[:] = self.values(lp, x, y, psi)
        return out

    def values(self, lp: LanePoint, x: float, y: float, psi: float) -> list[float]:
        """:meth:`__call__`'s values, row by row (x forward, y left of each point), as floats.

        Plain floats: for eight points, the numpy calls' overhead was most of the cost; each
        value is computed as ``np.interp`` and the rotation computed it (the same roundings).
        """
        path = self._paths.get(lp.lane)
        if path is None:
            path = self._paths[lp.lane] = self._build(lp.lane)
        arc, px, py = path
        c, s = math.cos(psi), math.sin(psi)
        out: list[float] = []
        for a in self._ahead:
            where = lp.s + a
            dx = interp_at(where, arc, px) - x
            dy = interp_at(where, arc, py) - y
            out += (c * dx + s * dy, c * dy - s * dx)
        return out

    def _shape(self, lane_id: str) -> list[tuple[float, float]]:
        k = self.road.lane_index.get(lane_id)
        if k is not None:
            return [(float(p[0]), float(p[1])) for p in self.road.lane_shapes[k]]
        return [(float(p[0]), float(p[1])) for p in self.road.net.getLane(lane_id).getShape()]

    def _onward(self, lane_id: str) -> list[str]:
        """The lanes (internal parts, then a normal lane) the route's path takes after
        ``lane_id``; empty where it ends."""
        net = self.road.net
        lane = net.getLane(lane_id)
        if lane.getEdge().getFunction() == "internal":
            out = lane.getOutgoing()
            if not out:
                return []
            c = out[0]
            via = c.getViaLaneID()
            return [via] if via and via != lane_id else [c.getToLane().getID()]
        edge = lane.getEdge().getID()
        nxt = self._next.get(edge)
        if nxt is None:
            return []
        conns = [c for c in lane.getOutgoing() if c.getTo().getID() == nxt]
        if not conns:
            here = lane.getIndex()
            alternatives = [
                c
                for k in self.route.connecting.get(edge, ())
                for c in net.getLane(self.road.lanes[k].lane_id).getOutgoing()
                if c.getTo().getID() == nxt
            ]
            alternatives.sort(key=lambda c: abs(c.getFromLane().getIndex() - here))
            conns = alternatives[:1]
        conns = [c for c in conns if self.road.drivable(c.getToLane())] or conns
        if not conns:
            return []
        here = lane.getIndex()
        c = min(conns, key=lambda c: abs(c.getToLane().getIndex() - here))
        return [*via_chain(net, c), c.getToLane().getID()]

    def _build(self, lane: int) -> tuple[list[float], list[float], list[float]]:
        """Arc lengths and points (x, y) of lane ``lane``'s path, continued (module
        docstring)."""
        pts = self._shape(self.road.lanes[lane].lane_id)
        arc = [0.0]
        for p, q in itertools.pairwise(pts):
            arc.append(arc[-1] + math.dist(p, q))
        own = arc[-1]
        current = self.road.lanes[lane].lane_id
        seen = {current}
        parts = 0
        while arc[-1] - own < PATH_REACH_M and parts < _MAX_PARTS:
            onward = self._onward(current)
            if not onward or onward[-1] in seen:
                break
            for lid in onward:
                seen.add(lid)
                for q in self._shape(lid):
                    d = math.dist(pts[-1], q)
                    if d > 1e-6:
                        pts.append(q)
                        arc.append(arc[-1] + d)
            current = onward[-1]
            parts += 1
        # continued straight past the end
        (x0, y0), (x1, y1) = pts[-2] if len(pts) > 1 else pts[-1], pts[-1]
        d = math.hypot(x1 - x0, y1 - y0)
        ux, uy = ((x1 - x0) / d, (y1 - y0) / d) if d > 1e-9 else (1.0, 0.0)
        pts.append((x1 + ux * 1e3, y1 + uy * 1e3))
        arc.append(arc[-1] + 1e3)
        return arc, [p[0] for p in pts], [p[1] for p in pts]


__all__ = ["LaneChoices", "PathAhead", "TurnAhead"]
