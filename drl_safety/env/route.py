"""The env's lane reference along the ego route, and the start lane.

The lane the env measures ``laneOffset``, ``laneHeadingError`` (``angle``) and the route
progress against is the ego route's, not merely the nearest centreline: the projection is
restricted to the route's lanes (its edges' drivable lanes and the internal lanes joining
consecutive edges, :attr:`drl_safety.world.road.Route.lanes`), so inside a junction the
reference is the internal lane that leads to the route's next edge, never a crossing one; and
within :data:`BEST_LANE_LOOKAHEAD_M` of an edge's end, on a lane that does not connect to the
route's next edge, the reference moves to the nearest lane that does (SUMO's "best lanes"), so
a lane tracker changes lanes in time to take its turn. ``trackPos`` (the position across the
carriageway) does not depend on which of an edge's lanes is the reference.
"""

from __future__ import annotations

from drl_safety.errors import ConfigError
from drl_safety.world.road import LanePoint, Road, Route

#: Distance [m] before an edge's end from which the reference is a lane that connects onward.
BEST_LANE_LOOKAHEAD_M = 100.0


class LaneReference:
    """Projects the ego onto its route's lanes (see the module docstring)."""

    def __init__(self, road: Road, route: Route) -> None:
        self.road = road
        self.route = route
        # Road lane -> (connecting lanes of its edge, edge length [m]) where it does not
        # connect onward itself
        self._detour: dict[int, tuple[tuple[int, ...], float]] = {}
        for edge, conn in route.connecting.items():
            if not conn:
                continue
            length = road.net.getEdge(edge).getLength()
            for k in road.edge_lanes[edge]:
                if k not in conn:
                    self._detour[k] = (conn, length)

    def project(self, x: float, y: float, hint: int = -1) -> LanePoint:
        """The ego's point on its reference lane (``segment``: the hint for the next call)."""
        return self.reference(self.locate(x, y, hint))

    def locate(self, x: float, y: float, hint: int = -1) -> LanePoint:
        """The ego's point on the route lane it occupies (where SUMO is told it is)."""
        return self.road.project(x, y, hint, self.route.lanes)

    def reference(self, lp: LanePoint) -> LanePoint:
        """The reference lane's point for the occupied lane's point ``lp`` (see the module
        docstring: a lane that does not connect onward hands over near the edge's end)."""
        detour = self._detour.get(lp.lane)
        if detour is None:
            return lp
        conn, length = detour
        lanes = self.road.lanes
        scale = length / max(lanes[lp.lane].length, 1e-9)
        if length - lp.s * scale > BEST_LANE_LOOKAHEAD_M:
            return lp
        across = lanes[lp.lane].centre_offset + lp.lateral  # from the carriageway centre
        best = min(conn, key=lambda k: abs(lanes[k].centre_offset - across))
        return LanePoint(best, lp.s, across - lanes[best].centre_offset, lp.heading, lp.segment)


def start_lane(road: Road, edge: str, ego_lane: int | None, source: str) -> int:
    """The position among ``edge``'s drivable lanes (0 = the rightmost of them) of the start
    lane ``ego_lane`` (SUMO's lane index; None: the rightmost drivable lane).

    Raises:
        ConfigError: the edge has no such lane, or the lane does not allow the ego's vehicle
            class (the message names the edge, the lane and what the lane allows).
    """
    if ego_lane is None:
        return 0
    lanes = road.net.getEdge(edge).getLanes()
    if ego_lane >= len(lanes):
        raise ConfigError(
            source, "ego_lane", ego_lane, f"edge {edge!r} has lanes 0..{len(lanes) - 1}"
        )
    lane = lanes[ego_lane]
    if not road.drivable(lane):
        allowed = sorted(lane.getPermissions())
        ok = [ln.getIndex() for ln in lanes if road.drivable(ln)]
        raise ConfigError(
            source,
            "ego_lane",
            ego_lane,
            f"lane {lane.getID()!r} of edge {edge!r} allows only {allowed}, not the ego's "
            f"{road.vclass!r}; lanes that do: {ok}",
        )
    return next(k for k, ln in enumerate(x for x in lanes if road.drivable(x)) if ln is lane)
