"""Road model built from a SUMO ``.net.xml`` with sumolib: lanes, carriageway, drivable area.

The drivable area is the union of every lane (normal and internal, each its centreline buffered
by half its width) and every junction shape; rangefinders measure to its boundary. Lane queries
(nearest lane, lateral offset, lane heading) use a lazily filled uniform grid over the lane
centreline segments, so a query costs a handful of numpy operations on ~10-50 candidates.
"""

from __future__ import annotations

import functools
import heapq
import itertools
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
import sumolib
from numpy.typing import NDArray
from shapely.geometry import LineString, Polygon

from drl_safety.errors import NetworkError, RouteError
from drl_safety.world.geometry import FloatArray

LANE_CELL_M = 8.0  # grid cell of the lane-segment index [m]
BOUNDARY_CELL_M = 25.0  # grid cell of the boundary-segment index [m]
HINT_EDGE_MARGIN_M = 0.3  # the projection fast path is not used this close to a lane edge [m]
# on_road_near answers at once this far inside a lane's polygon [m]: far more than the drivable
# area's 5 mm simplification can move its boundary into a lane (its 5 cm closing only adds)
ON_LANE_MARGIN_M = 0.05
KINK_RAD = math.radians(10.0)  # a lane centreline turning more at a vertex has a kink there
KINK_BLEND_M = 4.0  # the heading turns linearly over this length [m] centred on a kink
BOUNDARY_HEADING_BUCKETS = 16  # heading buckets of boundary_segments_toward (per turn)
CONE_MARGIN_RAD = 1e-3  # its cones are widened by this much on both sides [rad]
CONE_SIDE_MARGIN_M = 0.01  # and drop a segment only this far outside [m]
MAX_CONE_RAD = 0.5 * math.pi - 0.05  # wider cones (half-angle) do not cull
_ConeKey = tuple[int, int, int, tuple[float, float], int]  # cell x, y, bucket, spread, reach


@dataclass(frozen=True, slots=True)
class LaneInfo:
    """Static description of one lane (normal or internal)."""

    lane_id: str
    edge_id: str  # for internal lanes: the normal edge the lane comes from
    index: int  # among the ego-drivable lanes of its (from-)edge, 0 = the rightmost of them
    width: float  # [m]
    speed: float  # speed limit [m/s]
    length: float  # [m]
    internal: bool
    centre_offset: float  # lane centre relative to the carriageway centre, left positive [m]
    half_width: float  # half width of the carriageway the lane belongs to [m]
    sumo_index: int = -1  # SUMO's lane index on its (from-)edge (sidewalks counted), 0 = rightmost


@dataclass(frozen=True, slots=True)
class LanePoint:
    """Projection of a point onto its nearest lane centreline."""

    lane: int  # index into Road.lanes
    s: float  # distance along the lane [m]
    lateral: float  # signed offset from the lane centreline, left positive [m]
    heading: float  # lane heading at the projection [rad]
    segment: int = -1  # index of the centreline segment (a hint for the next query)


@dataclass(frozen=True)
class Route:
    """An ego route: a connected sequence of normal edges, possibly a closed loop.

    Route coordinate: distance [m] from the start of the first edge, internal (junction) lanes
    between consecutive edges included, so a lap of a closed loop is ``length`` metres.
    """

    edges: tuple[str, ...]
    closed: bool
    length: float  # [m], one pass
    edge_start: dict[str, float]  # route coordinate of each edge's start [m]
    via_start: dict[str, float]  # route coordinate of the start of internal lanes on the route
    # Road lane indices the route can use: every drivable lane of its edges and the internal
    # lanes (all parts) that join consecutive edges; a projection restricted to them never
    # jumps to a crossing lane inside a junction
    lanes: frozenset[int] = frozenset()
    # edge -> the Road lane indices of its lanes that connect to the route's next edge (SUMO's
    # "best lanes", simplified); absent for the last edge of an open route
    connecting: dict[str, tuple[int, ...]] = field(default_factory=dict)


EGO_VCLASS = "passenger"  # SUMO vehicle class of the ego (DEFAULT_VEHTYPE's)


class Road:
    """Geometry and topology of one SUMO network, as the ego (vehicle class ``vclass``) sees it.

    Only lanes that allow ``vclass`` are part of the road: sidewalks, bike lanes, tram tracks
    are neither drivable area nor lanes to project onto, and the carriageway of an edge (for
    ``trackPos``) is the span of its drivable lanes.
    """

    def __init__(self, net_file: str | os.PathLike[str], vclass: str = EGO_VCLASS) -> None:
        path = Path(net_file)
        if not path.is_file():
            raise NetworkError(f"net file not found: {str(net_file)!r}")
        try:
            net = sumolib.net.readNet(str(path), withInternal=True)
        except Exception as exc:  # sumolib raises SAX/parse errors of several types
            raise NetworkError(
                f"net file {str(path)!r} is not a valid SUMO network: {exc}"
            ) from exc
        self.vclass = vclass
        edges = [
            e
            for e in net.getEdges(withInternal=False)
            if e.getFunction() == "" and any(ln.allows(vclass) for ln in e.getLanes())
        ]
        if not edges:
            raise NetworkError(
                f"net file {str(path)!r} contains no edges with lanes that allow {vclass!r}"
            )
        self.path = path
        self.net = net
        self._build_lanes(net)
        self._build_area(net)
        self._lane_cells: dict[tuple[int, int], NDArray[np.intp]] = {}
        # the cells' segments (read-only: shared by every query of the cell), by cell and reach
        self._boundary_arrays: dict[tuple[int, int, int], tuple[FloatArray, FloatArray]] = {}
        # and those a fan of rays can see, by cell, heading bucket, spread and reach
        self._boundary_cones: dict[_ConeKey, tuple[FloatArray, FloatArray]] = {}
        self._mask_segments: dict[frozenset[int], tuple[NDArray[np.bool_], NDArray[np.intp]]] = {}

    def drivable(self, lane: sumolib.net.lane.Lane) -> bool:
        """Whether the ego's vehicle class may use a sumolib lane."""
        return bool(lane.allows(self.vclass))

    def _drivable_lanes(self, edge: sumolib.net.edge.Edge) -> list[sumolib.net.lane.Lane]:
        return [ln for ln in edge.getLanes() if self.drivable(ln)]

    # ----------------------------------------------------------------------------- building
    def _build_lanes(self, net: sumolib.net.Net) -> None:
        """Every drivable normal and internal lane's :class:`LaneInfo` and shape, then the
        segment table."""
        lanes: list[LaneInfo] = []
        shapes: list[FloatArray] = []
        self.lane_index: dict[str, int] = {}
        self.edge_lanes: dict[str, list[int]] = {}
        self.via_to_edge: dict[str, str] = {}
        via_from = _internal_lane_sources(net)
        for edge in net.getEdges(withInternal=True):
            internal = edge.getFunction() == "internal"
            if not internal and edge.getFunction() != "":
                continue
            for lane in edge.getLanes():
                shape = np.asarray(lane.getShape(), dtype=float)[:, :2]
                if shape.shape[0] < 2 or not self.drivable(lane):
                    continue
                info = self._lane_info(lane, internal, via_from.get(lane.getID()))
                self.lane_index[info.lane_id] = len(lanes)
                if not internal:
                    self.edge_lanes.setdefault(info.edge_id, []).append(len(lanes))
                lanes.append(info)
                shapes.append(shape)
        self.lanes = tuple(lanes)
        self.lane_shapes = tuple(shapes)
        self._link_paths(net)
        self._build_segments(shapes)
        self._lane_half = [0.5 * ln.width for ln in lanes]
        self.max_half_width = max(ln.width for ln in lanes) / 2.0

    def _lane_info(
        self, lane: sumolib.net.lane.Lane, internal: bool, src: sumolib.net.lane.Lane | None
    ) -> LaneInfo:
        """A lane's info; an internal lane takes its carriageway from the lane feeding it (the
        drivable lanes of that lane's edge)."""
        edge = lane.getEdge()
        if internal and src is None:
            # an internal lane without a feeding lane: a one-lane road
            ref_edge, ref = edge.getID(), lane
            carriageway = [lane]
        elif internal:
            assert src is not None
            ref_edge, ref = src.getEdge().getID(), src
            carriageway = self._drivable_lanes(src.getEdge())
            for conn in src.getOutgoing():
                if lane.getID() in via_chain(self.net, conn):
                    self.via_to_edge[lane.getID()] = conn.getTo().getID()
        else:
            ref_edge, ref = edge.getID(), lane
            carriageway = self._drivable_lanes(edge)
        widths = [ln.getWidth() for ln in carriageway]
        ref_pos = next((k for k, ln in enumerate(carriageway) if ln is ref), 0)
        total = float(sum(widths))
        centre = sum(widths[:ref_pos]) + widths[ref_pos] / 2.0
        return LaneInfo(
            lane_id=lane.getID(),
            edge_id=ref_edge,
            index=ref_pos,
            width=float(lane.getWidth()),
            speed=float(lane.getSpeed()),
            length=float(lane.getLength()),
            internal=internal,
            centre_offset=centre - total / 2.0,
            half_width=total / 2.0,
            sumo_index=int(ref.getIndex()),
        )

    def _build_segments(self, shapes: Sequence[FloatArray]) -> None:
        """The table of every lane-centreline segment (numpy, plus plain floats for ``project``)."""
        seg_a, seg_d, seg_lane, seg_s = [], [], [], []
        for k, shp in enumerate(shapes):
            d = np.diff(shp, axis=0)
            ln = np.hypot(d[:, 0], d[:, 1])
            keep = ln > 1e-9
            s0 = np.concatenate([[0.0], np.cumsum(ln)[:-1]])
            seg_a.append(shp[:-1][keep])
            seg_d.append(d[keep])
            seg_lane.append(np.full(int(keep.sum()), k))
            seg_s.append(s0[keep])
        self.seg_a = np.concatenate(seg_a)
        self.seg_d = np.concatenate(seg_d)
        self.seg_len2 = (self.seg_d**2).sum(axis=1)
        self.seg_len = np.sqrt(self.seg_len2)
        self.seg_lane = np.concatenate(seg_lane)
        self.seg_s = np.concatenate(seg_s)
        self.seg_heading = np.arctan2(self.seg_d[:, 1], self.seg_d[:, 0])
        self._find_kinks()
        self.seg_mid = self.seg_a + 0.5 * self.seg_d
        # plain-float copies for the per-step fast path of ``project``
        self._seg_rows = list(
            zip(
                self.seg_a[:, 0].tolist(),
                self.seg_a[:, 1].tolist(),
                self.seg_d[:, 0].tolist(),
                self.seg_d[:, 1].tolist(),
                self.seg_len2.tolist(),
                self.seg_len.tolist(),
                self.seg_lane.tolist(),
                self.seg_s.tolist(),
                self.seg_heading.tolist(),
                strict=True,
            )
        )

    def _find_kinks(self) -> None:
        """Mark the lanes whose centreline turns by more than :data:`KINK_RAD` at a vertex,
        or (internal lanes) where they join the lane before or after them in their junction
        path; along them :meth:`project` gives the heading of the chord over
        :data:`KINK_BLEND_M` around the point, which turns smoothly, across such joints too."""
        same = self.seg_lane[1:] == self.seg_lane[:-1]
        turn = np.where(
            same, (np.diff(self.seg_heading) + math.pi) % (2.0 * math.pi) - math.pi, 0.0
        )
        kinked = set(self.seg_lane[1:][np.abs(turn) > KINK_RAD].tolist())
        for k, nxt in self._path_next.items():
            a, b = self.lane_shapes[k], self.lane_shapes[nxt]
            ha = math.atan2(a[-1, 1] - a[-2, 1], a[-1, 0] - a[-2, 0])
            hb = math.atan2(b[1, 1] - b[0, 1], b[1, 0] - b[0, 0])
            if abs(wrap(hb - ha)) > KINK_RAD:
                kinked.update(x for x in (k, nxt) if self.lanes[x].internal)
        # the internal lanes before and after a kinked one on its path blend with it too
        for k in list(kinked):
            kinked.update(
                x
                for x in (self._path_prev.get(k), self._path_next.get(k))
                if x is not None and self.lanes[x].internal
            )
        self._kinked = [int(k) in kinked for k in self.seg_lane.tolist()]
        self._lane_cum: dict[int, FloatArray] = {}

    def _link_paths(self, net: sumolib.net.Net) -> None:
        """The lane before and after each internal lane along its junction path."""
        self._path_next: dict[int, int] = {}
        self._path_prev: dict[int, int] = {}
        for info in self.lanes:
            if info.internal:
                continue
            for conn in net.getLane(info.lane_id).getOutgoing():
                ids = [info.lane_id, *via_chain(net, conn), conn.getToLane().getID()]
                idx = [self.lane_index.get(x) for x in ids]
                for u, v in itertools.pairwise(idx):
                    if u is not None and v is not None:
                        if self.lanes[u].internal:
                            self._path_next[u] = v
                        if self.lanes[v].internal:
                            self._path_prev[v] = u

    def _point_at(self, lane: int, s: float) -> FloatArray:
        """The point at arc length ``s`` along a lane's centreline, continued into the lane
        before (``s < 0``) or after it on an internal lane's path, else clamped."""
        total = self._lane_total(lane)
        if s < 0.0 and lane in self._path_prev:
            prev = self._path_prev[lane]
            return self._point_at_clamped(prev, self._lane_total(prev) + s)
        if s > total and lane in self._path_next:
            return self._point_at_clamped(self._path_next[lane], s - total)
        return self._point_at_clamped(lane, s)

    def _lane_cumulative(self, lane: int) -> FloatArray:
        """Arc length [m] at each shape point of a lane (cached)."""
        cum = self._lane_cum.get(lane)
        if cum is None:
            d = np.diff(self.lane_shapes[lane], axis=0)
            cum = self._lane_cum[lane] = np.concatenate([[0.0], np.cumsum(np.hypot(*d.T))])
        return cum

    def _lane_total(self, lane: int) -> float:
        return float(self._lane_cumulative(lane)[-1])

    def _point_at_clamped(self, lane: int, s: float) -> FloatArray:
        cum = self._lane_cumulative(lane)
        shp = self.lane_shapes[lane]
        s = min(max(s, 0.0), float(cum[-1]))
        i = min(int(np.searchsorted(cum, s, side="right")) - 1, len(cum) - 2)
        f = (s - cum[i]) / max(cum[i + 1] - cum[i], 1e-12)
        return shp[i] + f * (shp[i + 1] - shp[i])

    def _heading(self, seg: int, along: float, heading: float) -> float:
        """The lane heading [rad] ``along`` metres into segment ``seg``: on a kinked lane the
        direction of the chord over :data:`KINK_BLEND_M` centred on the point (one-sided at
        the lane's ends), else the segment's."""
        if not self._kinked[seg]:
            return heading
        lane = int(self.seg_lane[seg])
        s = float(self.seg_s[seg]) + along
        d = self._point_at(lane, s + 0.5 * KINK_BLEND_M) - self._point_at(
            lane, s - 0.5 * KINK_BLEND_M
        )
        return math.atan2(float(d[1]), float(d[0]))

    def _build_area(self, net: sumolib.net.Net) -> None:
        """The drivable area: lane polygons, the wedges at angled lane joints, junctions."""
        polys = [
            LineString(shp).buffer(info.width / 2.0, cap_style="flat", join_style="round")
            for info, shp in zip(self.lanes, self.lane_shapes, strict=True)
        ]
        polys.extend(self._joint_wedges(net))
        self._walking_areas = _walking_areas(net)
        for node in net.getNodes():
            poly = self._junction_area(node)
            if poly is not None:
                polys.append(poly)
        # a 5 cm closing removes slivers between lane polygons and junction shapes
        area = (
            shapely.union_all(polys)
            .buffer(0.05, join_style="mitre")
            .buffer(-0.05, join_style="mitre")
        )
        area = shapely.simplify(area, 0.005)
        shapely.prepare(area)
        self.area = area
        rings = []
        geoms = getattr(area, "geoms", [area])
        for g in geoms:
            rings.append(np.asarray(g.exterior.coords))
            rings.extend(np.asarray(r.coords) for r in g.interiors)
        self.bnd_a = np.concatenate([r[:-1] for r in rings])[:, :2].copy()
        self.bnd_d = np.concatenate([np.diff(r, axis=0) for r in rings])[:, :2].copy()
        self.bnd_mid = self.bnd_a + 0.5 * self.bnd_d
        self.bnd_half = 0.5 * np.hypot(self.bnd_d[:, 0], self.bnd_d[:, 1])
        minx, miny, maxx, maxy = area.bounds
        self.bounds = (float(minx), float(miny), float(maxx), float(maxy))

    def _junction_area(self, node: sumolib.net.node.Node) -> Polygon | None:
        """A junction's drivable part: its shape where every lane at it is drivable, else its
        shape clipped to the hull of its drivable lanes' ends and internal lanes, less SUMO's
        walking areas (the sidewalk corners); None without a usable shape or drivable lane."""
        shape = node.getShape()
        if shape is None or len(shape) < 3:
            return None
        poly = Polygon([p[:2] for p in shape])
        if not poly.is_valid or poly.area <= 0:
            return None
        lanes = [ln for e in (*node.getIncoming(), *node.getOutgoing()) for ln in e.getLanes()]
        if all(self.drivable(ln) for ln in lanes):
            return poly
        pts: list[FloatArray] = []
        for ln in lanes:
            k = self.lane_index.get(ln.getID())
            if k is None:
                continue
            shp = self.lane_shapes[k]
            incoming = ln.getEdge().getToNode() is node
            pts.append(_cross_section(shp, self.lanes[k].width, at_end=incoming))
        for conn in node.getConnections():
            for via in via_chain(self.net, conn):
                k = self.lane_index.get(via)
                if k is not None:
                    pts.append(self.lane_shapes[k])
        if not pts:
            return None
        hull = shapely.MultiPoint(np.concatenate(pts)).convex_hull
        clipped = poly.intersection(hull)
        walks = [w for w in self._walking_areas.get(node.getID(), ()) if w.is_valid]
        if walks:  # SUMO's walking areas: the sidewalk corners (the lanes themselves stay)
            clipped = clipped.difference(shapely.union_all(walks))
        return clipped if clipped.area > 0 else None

    def _joint_wedges(self, net: sumolib.net.Net) -> list[Polygon]:
        """Quadrilaterals closing the wedge-shaped gaps where one drivable lane ends and the
        next begins at an angle (flat lane ends meet only on one side there). Only joints whose
        gap is deeper than the 5 cm closing of the area fills get one."""
        out: list[Polygon] = []
        for edge in net.getEdges(withInternal=True):
            for lane in edge.getLanes():
                a = self.lane_index.get(lane.getID())
                if a is None:
                    continue
                for conn in lane.getOutgoing():
                    b = self.lane_index.get(conn.getViaLaneID() or conn.getToLane().getID())
                    if b is not None:
                        wedge = self._wedge(a, b)
                        if wedge is not None:
                            out.append(wedge)
        return out

    def _wedge(self, a: int, b: int) -> Polygon | None:
        """The quadrilateral between lane ``a``'s end and lane ``b``'s start, if they meet
        (< 0.5 m apart) at an angle that leaves a gap deeper than 2 cm."""
        sa, sb = self.lane_shapes[a], self.lane_shapes[b]
        if math.dist(sa[-1], sb[0]) > 0.5:
            return None
        da, db = sa[-1] - sa[-2], sb[1] - sb[0]
        turn = abs(wrap(math.atan2(db[1], db[0]) - math.atan2(da[1], da[0])))
        half = 0.5 * max(self.lanes[a].width, self.lanes[b].width)
        if half * math.sin(min(turn, 0.5 * math.pi)) < 0.02:
            return None
        end = _cross_section(sa, self.lanes[a].width, at_end=True)
        start = _cross_section(sb, self.lanes[b].width, at_end=False)
        quad = shapely.MultiPoint(np.concatenate([end, start])).convex_hull
        return quad if isinstance(quad, Polygon) and quad.area > 0 else None

    # ----------------------------------------------------------------------------- queries
    def on_road(self, x: float, y: float) -> bool:
        """Whether the point lies on the drivable area (lanes and junctions)."""
        return bool(shapely.contains_xy(self.area, x, y))

    def on_road_near(self, x: float, y: float, segment: int) -> bool:
        """:meth:`on_road`, answered without the area test where the point lies alongside
        lane centreline segment ``segment`` (e.g. a projection's ``segment``): its foot
        strictly inside the segment, at most the lane's half width less
        :data:`ON_LANE_MARGIN_M` from it. That rectangle is part of the lane's polygon, so of
        the drivable area. Elsewhere, or with ``segment`` < 0, the area test decides."""
        if segment >= 0:
            ax, ay, dx, dy, len2, ln, lane, _, _ = self._seg_rows[segment]
            px, py = x - ax, y - ay
            along = px * dx + py * dy  # foot at along / len2 of the segment
            reach = (self._lane_half[lane] - ON_LANE_MARGIN_M) * ln
            if 0.0 < along < len2 and abs(dx * py - dy * px) <= reach:
                return True
        return self.on_road(x, y)

    def _lane_candidates(self, x: float, y: float) -> NDArray[np.intp]:
        key = (math.floor(x / LANE_CELL_M), math.floor(y / LANE_CELL_M))
        cand = self._lane_cells.get(key)
        if cand is None:
            cx = (key[0] + 0.5) * LANE_CELL_M
            cy = (key[1] + 0.5) * LANE_CELL_M
            reach = LANE_CELL_M * 0.7072 + self.max_half_width + 6.0
            dist = _segment_distance(cx, cy, self.seg_a, self.seg_d, self.seg_len2)
            cand = np.flatnonzero(dist <= reach)
            self._lane_cells[key] = cand
        return cand

    def project(
        self, x: float, y: float, hint: int = -1, lanes: frozenset[int] | None = None
    ) -> LanePoint:
        """Nearest lane centreline to ``(x, y)``: lane, arc length, lateral offset, heading.

        ``lanes`` restricts the search to those Road lanes (a route's :attr:`Route.lanes`):
        the nearest of them, however far; ``hint`` must then come from a projection with the
        same ``lanes``.

        ``hint`` is the ``segment`` of the previous projection: when the point still lies on
        that lane, projecting inside one of the next few segments and not within
        ``HINT_EDGE_MARGIN_M`` of the lane's edges, that is the answer (no other centreline
        can be nearer) and no search is made; the result is the same as without the hint.
        """
        if hint >= 0:
            rows = self._seg_rows
            lane = rows[hint][6]
            first = max(hint - 1, 0)
            last = min(hint + 3, len(rows))
            best_d2 = math.inf
            best = None
            for k in range(first, last):
                ax, ay, dx, dy, len2, ln, klane, s0, head = rows[k]
                if klane != lane:
                    continue
                px, py = x - ax, y - ay
                t = min(max((px * dx + py * dy) / len2, 0.0), 1.0)
                qx, qy = px - t * dx, py - t * dy
                d2 = qx * qx + qy * qy
                if d2 < best_d2:
                    best_d2, best = d2, (k, t, px, py)
            # the nearest segment of the window, if the point projects inside it (not onto an
            # end) and lies within the lane, is the nearest of all: the other lanes'
            # centrelines are a lane width away. Otherwise search.
            if best is not None and 0.0 < best[1] < 1.0:
                k, t, px, py = best
                ax, ay, dx, dy, len2, ln, klane, s0, head = rows[k]
                lateral = (dx * py - dy * px) / ln
                # away from the lane's edges: there, adjacent centrelines (offset polylines,
                # not exactly parallel in curves) can be nearer, so search
                if abs(lateral) <= self._lane_half[lane] - HINT_EDGE_MARGIN_M:
                    if self._kinked[k]:
                        head = self._heading(k, t * ln, head)
                    return LanePoint(lane, s0 + t * ln, lateral, head, k)
        cand = self._lane_candidates(x, y)
        if lanes is not None:
            keep, everywhere = self._lane_mask(lanes)
            cand = cand[keep[self.seg_lane[cand]]]
            if cand.size == 0:
                cand = everywhere
        elif cand.size == 0:
            cand = np.arange(self.seg_a.shape[0])
        a = self.seg_a[cand]
        d = self.seg_d[cand]
        px = x - a[:, 0]
        py = y - a[:, 1]
        t = np.clip((px * d[:, 0] + py * d[:, 1]) / self.seg_len2[cand], 0.0, 1.0)
        qx = px - t * d[:, 0]
        qy = py - t * d[:, 1]
        k = int(np.argmin(qx * qx + qy * qy))
        seg = int(cand[k])
        dx, dy = d[k, 0], d[k, 1]
        ln = self.seg_len[seg]
        lateral = (dx * py[k] - dy * px[k]) / ln  # cross(d, p) / |d|: left positive
        s = self.seg_s[seg] + float(t[k]) * ln
        heading = float(self.seg_heading[seg])
        if self._kinked[seg]:
            heading = self._heading(seg, float(t[k]) * ln, heading)
        return LanePoint(int(self.seg_lane[seg]), float(s), float(lateral), heading, seg)

    def _lane_mask(self, lanes: frozenset[int]) -> tuple[NDArray[np.bool_], NDArray[np.intp]]:
        """A lane set as a boolean mask over the lanes and the indices of its segments."""
        cached = self._mask_segments.get(lanes)
        if cached is None:
            keep = np.zeros(len(self.lanes), dtype=bool)
            keep[list(lanes)] = True
            cached = (keep, np.flatnonzero(keep[self.seg_lane]))
            self._mask_segments[lanes] = cached
        return cached

    def boundary_segments(self, x: float, y: float, reach: float) -> tuple[FloatArray, FloatArray]:
        """Boundary segments that may lie within ``reach`` [m] of ``(x, y)`` (a superset)."""
        key = (math.floor(x / BOUNDARY_CELL_M), math.floor(y / BOUNDARY_CELL_M), int(reach))
        cached = self._boundary_arrays.get(key)
        if cached is None:
            cx = (key[0] + 0.5) * BOUNDARY_CELL_M
            cy = (key[1] + 0.5) * BOUNDARY_CELL_M
            r = reach + BOUNDARY_CELL_M * 0.7072
            dist = np.hypot(self.bnd_mid[:, 0] - cx, self.bnd_mid[:, 1] - cy) - self.bnd_half
            cand = np.flatnonzero(dist <= r)
            a, d = self.bnd_a[cand], self.bnd_d[cand]
            a.setflags(write=False)
            d.setflags(write=False)
            cached = self._boundary_arrays[key] = (a, d)
        return cached

    def boundary_segments_toward(
        self, x: float, y: float, heading: float, reach: float, spread: tuple[float, float]
    ) -> tuple[FloatArray, FloatArray]:
        """The segments of :meth:`boundary_segments` that a ray from ``(x, y)`` may hit when
        its direction lies within ``spread = (lo, hi)`` [rad] of ``heading`` (a superset).

        Cached per grid cell and heading bucket (1/:data:`BOUNDARY_HEADING_BUCKETS` of a
        turn): a ray from anywhere in the cell, with any heading of the bucket, lies in a
        cone (:func:`_cone_segments`); the segments wholly outside it are left out. A spread
        wider than about 170 degrees with the bucket (no cone fits): all of them.
        """
        width = 2.0 * math.pi / BOUNDARY_HEADING_BUCKETS
        alpha = 0.5 * (spread[1] - spread[0] + width) + CONE_MARGIN_RAD  # the cone's half-angle
        if alpha > MAX_CONE_RAD:
            return self.boundary_segments(x, y, reach)
        bucket = math.floor(heading / width) % BOUNDARY_HEADING_BUCKETS
        cell = (math.floor(x / BOUNDARY_CELL_M), math.floor(y / BOUNDARY_CELL_M))
        key = (*cell, bucket, spread, int(reach))
        cached = self._boundary_cones.get(key)
        if cached is None:
            mid = (bucket + 0.5) * width + 0.5 * (spread[0] + spread[1])
            centre = ((cell[0] + 0.5) * BOUNDARY_CELL_M, (cell[1] + 0.5) * BOUNDARY_CELL_M)
            seg_a, seg_d = self.boundary_segments(x, y, reach)
            cached = _cone_segments(seg_a, seg_d, centre, BOUNDARY_CELL_M * 0.7072, mid, alpha)
            self._boundary_cones[key] = cached
        return cached

    def lane_pose(self, lane: int, s: float) -> tuple[float, float, float]:
        """Point ``(x, y)`` [m] and heading [rad] at arc length ``s`` along a lane centreline."""
        shp = self.lane_shapes[lane]
        d = np.diff(shp, axis=0)
        ln = np.hypot(d[:, 0], d[:, 1])
        cum = np.concatenate([[0.0], np.cumsum(ln)])
        s = float(np.clip(s, 0.0, cum[-1]))
        i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(ln) - 1))
        f = (s - cum[i]) / ln[i] if ln[i] > 0 else 0.0
        p = shp[i] + f * d[i]
        return float(p[0]), float(p[1]), float(math.atan2(d[i, 1], d[i, 0]))

    # ----------------------------------------------------------------------------- routes
    def make_route(self, edges: Sequence[str] | None) -> Route:
        """Validate an ego route (or pick a default one) and build its coordinate system."""
        if edges is None:
            edges = self.default_route()
        edges = tuple(str(e) for e in edges)
        if not edges:
            raise RouteError("ego route is empty")
        unknown = [e for e in edges if e not in self.edge_lanes]
        if unknown:
            not_drivable = [e for e in unknown if e in self._all_edge_ids()]
            why = (
                f" ({not_drivable} have no lane that allows {self.vclass!r})"
                if not_drivable
                else ""
            )
            raise RouteError(f"ego route names edges not in {self.path.name}: {unknown}{why}")
        for k, (a, b) in enumerate(itertools.pairwise(edges)):
            if not self._connected(a, b):
                nxt = sorted(self._successors(a, u_turns=True))
                raise RouteError(
                    f"ego route is not connected: its first gap is after edge {k}: {a!r} does not "
                    f"lead to {b!r} (for {self.vclass!r}); {a!r} leads to {nxt}"
                )
        # a loop: the last edge leads on to the first (a turnaround there does not count)
        closed = edges[0] in self._successors(edges[-1], u_turns=False)
        edge_start: dict[str, float] = {}
        via_start: dict[str, float] = {}
        lanes: set[int] = set()
        connecting: dict[str, tuple[int, ...]] = {}
        pos = 0.0
        seq = list(edges) + ([edges[0]] if closed else [])
        for i, e in enumerate(edges):
            edge_start.setdefault(e, pos)
            lanes.update(self.edge_lanes[e])
            pos += self.net.getEdge(e).getLength()
            if i + 1 < len(seq):
                chains = self._via_chains(e, seq[i + 1])
                for chain in chains:
                    part = pos
                    for via in chain:
                        via_start.setdefault(via, part)
                        lanes.add(self.lane_index[via])
                        part += self.lanes[self.lane_index[via]].length
                connecting.setdefault(e, self._connecting_lanes(e, seq[i + 1]))
                pos += self._via_length(chains)
        return Route(edges, closed, pos, edge_start, via_start, frozenset(lanes), connecting)

    def _all_edge_ids(self) -> set[str]:
        return {e.getID() for e in self.net.getEdges(withInternal=False)}

    def _connections(self, a: str, b: str) -> list[sumolib.net.connection.Connection]:
        """Connections from drivable lanes of edge ``a`` to drivable lanes of edge ``b``."""
        return [
            conn
            for lane in self.net.getEdge(a).getLanes()
            if self.drivable(lane)
            for conn in lane.getOutgoing()
            if conn.getTo().getID() == b and self.drivable(conn.getToLane())
        ]

    def _connected(self, a: str, b: str) -> bool:
        return bool(self._connections(a, b))

    def _successors(self, a: str, *, u_turns: bool) -> set[str]:
        """Edges the ego can drive onto from edge ``a`` (turnarounds only with ``u_turns``)."""
        out = set()
        for lane in self.net.getEdge(a).getLanes():
            if not self.drivable(lane):
                continue
            for conn in lane.getOutgoing():
                to = conn.getTo().getID()
                if to not in self.edge_lanes or not self.drivable(conn.getToLane()):
                    continue
                if u_turns or conn.getDirection() != "t":
                    out.add(to)
        return out

    def _via_chains(self, a: str, b: str) -> list[list[str]]:
        """The internal-lane paths (drivable parts only) from edge ``a`` to edge ``b``."""
        out = []
        for conn in self._connections(a, b):
            chain = [v for v in via_chain(self.net, conn) if v in self.lane_index]
            if chain:
                out.append(chain)
        return out

    def _connecting_lanes(self, a: str, b: str) -> tuple[int, ...]:
        """Road lane indices of edge ``a``'s lanes that continue onto edge ``b``: they have a
        connection to it, other than a lane drop (a minor link into a lane of ``b`` that a
        major link from another lane of ``a`` also enters: an on-ramp's acceleration lane,
        which ends, as SUMO's strategic lane change knows)."""
        conns = self._connections(a, b)
        major = {c.getToLane().getID() for c in conns if c.getState() == "M"}
        ids = {
            c.getFromLane().getID()
            for c in conns
            if c.getState() != "m" or c.getToLane().getID() not in major
        }
        if not ids:  # only minor links (e.g. a priority junction): every one of them continues
            ids = {c.getFromLane().getID() for c in conns}
        return tuple(k for k in self.edge_lanes[a] if self.lanes[k].lane_id in ids)

    def _via_length(self, chains: list[list[str]]) -> float:
        lengths = [sum(self.lanes[self.lane_index[v]].length for v in c) for c in chains]
        return float(np.mean(lengths)) if lengths else 0.0

    def default_route(self) -> tuple[str, ...]:
        """A sensible ego route: the loop of a closed circuit, else a plausible trip (the
        longest of the shortest no-U-turn paths from the network's entry edges)."""
        normal = sorted(self.edge_lanes)
        out = {e: sorted(self._successors(e, u_turns=False)) for e in normal}
        # closed loop: follow unique successors from each edge
        for start in normal:
            path = [start]
            seen = {start}
            cur = start
            while len(out[cur]) == 1:
                nxt = out[cur][0]
                if nxt == start:
                    return tuple(path)
                if nxt in seen:
                    break
                path.append(nxt)
                seen.add(nxt)
                cur = nxt
        return longest_shortest_path(out, {e: self.net.getEdge(e).getLength() for e in normal})

    def route_coordinate(self, route: Route, lane: int, s: float) -> float | None:
        """Route coordinate [m] of a point at ``s`` along ``lane``; None when off the route."""
        info = self.lanes[lane]
        if info.internal:
            base = route.via_start.get(info.lane_id)
            return None if base is None else base + s
        base = route.edge_start.get(info.edge_id)
        return None if base is None else base + s

    def route_pose(self, route: Route, coord: float, lane_index: int) -> tuple[float, float, float]:
        """Pose ``(x, y, heading)`` at a route coordinate [m] on a lane index (clamped)."""
        if route.closed:
            coord %= route.length
        for e in reversed(route.edges):
            start = route.edge_start[e]
            if coord >= start:
                lanes = self.edge_lanes[e]
                lane = lanes[int(np.clip(lane_index, 0, len(lanes) - 1))]
                return self.lane_pose(lane, coord - start)
        e = route.edges[0]
        return self.lane_pose(self.edge_lanes[e][0], 0.0)

    def validate_route_file(self, route_file: str | os.PathLike[str]) -> Path:
        """Check a SUMO route file exists, parses and names only edges of this network."""
        path = Path(route_file)
        if not path.is_file():
            raise NetworkError(f"route file not found: {str(route_file)!r}")
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as exc:
            raise NetworkError(f"route file {str(path)!r} is not valid XML: {exc}") from exc
        unknown: set[str] = set()
        known = self._all_edge_ids()
        for el in root.iter():
            names: list[str] = []
            if el.tag == "route" and "edges" in el.attrib:
                names = el.attrib["edges"].split()
            for key in ("from", "to"):
                if el.tag in ("trip", "flow") and key in el.attrib:
                    names.append(el.attrib[key])
            unknown.update(n for n in names if n not in known)
        if unknown:
            raise NetworkError(
                f"route file {str(path)!r} names edges not in {self.path.name}: {sorted(unknown)}"
            )
        return path


MAX_ROUTE_SOURCES = 64  # entry edges tried by :func:`longest_shortest_path`


def longest_shortest_path(out: dict[str, list[str]], length: dict[str, float]) -> tuple[str, ...]:
    """The longest (by length, ties by edge ids) of the shortest paths from the graph's
    sources (edges without predecessors; every edge where there are none) to any edge.

    ``out``: successors of each edge; ``length``: each edge's length [m]. A shortest path
    never turns back on itself, so it is a plausible trip; at most :data:`MAX_ROUTE_SOURCES`
    sources (evenly spread over their sorted ids) are tried.
    """
    has_pred = {o for succ in out.values() for o in succ}
    sources = sorted(e for e in out if e not in has_pred) or sorted(out)
    if len(sources) > MAX_ROUTE_SOURCES:
        step = len(sources) / MAX_ROUTE_SOURCES
        sources = [sources[int(k * step)] for k in range(MAX_ROUTE_SOURCES)]
    best: tuple[float, tuple[str, ...]] = (-1.0, ())
    for src in sources:
        dist = {src: length[src]}
        prev: dict[str, str] = {}
        heap = [(length[src], src)]
        while heap:
            d, e = heapq.heappop(heap)
            if d > dist[e]:
                continue
            for o in out[e]:
                nd = d + length[o]
                if nd < dist.get(o, math.inf) - 1e-9:
                    dist[o], prev[o] = nd, e
                    heapq.heappush(heap, (nd, o))
        far = max(sorted(dist), key=lambda e: dist[e])
        if dist[far] > best[0] + 1e-9:
            path = [far]
            while path[-1] in prev:
                path.append(prev[path[-1]])
            best = (dist[far], tuple(reversed(path)))
    return best[1]


def wrap(angle: float) -> float:
    """An angle [rad] wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _cross_section(shape: FloatArray, width: float, *, at_end: bool) -> FloatArray:
    """The two corners (2, 2) of a lane's flat end (``at_end``) or start, ``width`` apart."""
    p, q = (shape[-1], shape[-2]) if at_end else (shape[0], shape[1])
    d = p - q if at_end else q - p
    n = np.array([-d[1], d[0]]) / max(float(np.hypot(d[0], d[1])), 1e-9)
    return np.array([p + 0.5 * width * n, p - 0.5 * width * n])


def _segment_distance(
    x: float, y: float, a: FloatArray, d: FloatArray, len2: FloatArray
) -> FloatArray:
    """Distance [m] from a point to each segment ``a + t d``, t in [0, 1]."""
    px = x - a[:, 0]
    py = y - a[:, 1]
    t = np.clip((px * d[:, 0] + py * d[:, 1]) / len2, 0.0, 1.0)
    return np.hypot(px - t * d[:, 0], py - t * d[:, 1])


@functools.lru_cache(maxsize=16)
def _load_cached(path: str, mtime_ns: int, size: int) -> Road:
    return Road(path)


def load_road(net_file: str | os.PathLike[str]) -> Road:
    """A :class:`Road` for ``net_file``, cached per process by path, mtime and size."""
    path = Path(net_file)
    if not path.is_file():
        raise NetworkError(f"net file not found: {str(net_file)!r}")
    st = path.stat()
    return _load_cached(str(path.resolve()), st.st_mtime_ns, st.st_size)


def _cone_segments(
    seg_a: FloatArray,
    seg_d: FloatArray,
    centre: tuple[float, float],
    radius: float,
    mid: float,
    alpha: float,
) -> tuple[FloatArray, FloatArray]:
    """The segments a ray may hit that starts within ``radius`` of ``centre`` with a direction
    within ``alpha`` (< 90 degrees) of ``mid`` [rad] (read-only arrays).

    Every such ray lies in the cone of half-angle ``alpha`` around ``mid`` whose apex is
    ``radius / sin(alpha)`` behind ``centre`` (the circle is inscribed in it, and the cone is
    convex); a segment with both ends more than CONE_SIDE_MARGIN_M outside one of its sides
    cannot be hit.
    """
    back = radius / math.sin(alpha)
    apex = np.array([centre[0] - back * math.cos(mid), centre[1] - back * math.sin(mid)])
    p0 = seg_a - apex
    p1 = p0 + seg_d
    keep = np.ones(seg_a.shape[0], dtype=bool)
    for side in (-1.0, 1.0):  # the cone's right and left sides, their outward normals
        edge = mid + side * alpha  # the side's direction [rad]
        nx, ny = -side * math.sin(edge), side * math.cos(edge)
        out0 = p0[:, 0] * nx + p0[:, 1] * ny > CONE_SIDE_MARGIN_M
        out1 = p1[:, 0] * nx + p1[:, 1] * ny > CONE_SIDE_MARGIN_M
        keep &= ~(out0 & out1)
    a, d = seg_a[keep], seg_d[keep]
    a.setflags(write=False)
    d.setflags(write=False)
    return a, d


def _walking_areas(net: sumolib.net.Net) -> dict[str, list[Polygon]]:
    """Junction id -> the polygons of SUMO's walking areas there (edges ``:NODE_wK``)."""
    out: dict[str, list[Polygon]] = {}
    for edge in net.getEdges(withInternal=True):
        if edge.getFunction() != "walkingarea":
            continue
        node = edge.getID()[1:].rsplit("_w", 1)[0]
        for lane in edge.getLanes():
            shape = lane.getShape()
            if len(shape) >= 3:
                out.setdefault(node, []).append(Polygon([p[:2] for p in shape]))
    return out


def _internal_lane_sources(net: sumolib.net.Net) -> dict[str, sumolib.net.lane.Lane]:
    """Internal (junction) lane id -> the normal lane feeding it (for every part of a
    multi-part junction path: the normal lane its first part leaves from)."""
    via_from: dict[str, sumolib.net.lane.Lane] = {}
    for edge in net.getEdges(withInternal=False):
        for lane in edge.getLanes():
            for conn in lane.getOutgoing():
                for via in via_chain(net, conn):
                    via_from.setdefault(via, lane)
    return via_from


def via_chain(net: sumolib.net.Net, conn: sumolib.net.connection.Connection) -> list[str]:
    """The internal lanes, in driving order, that a connection between two normal lanes
    crosses its junction on (several parts where SUMO splits the path at an internal stop)."""
    out: list[str] = []
    via = conn.getViaLaneID()
    target = conn.getToLane().getID()
    while via and via not in out and len(out) < 8:
        out.append(via)
        try:
            lane = net.getLane(via)
        except KeyError:  # sumolib names only lanes it read
            break
        nxt = [c for c in lane.getOutgoing() if c.getToLane().getID() == target]
        via = nxt[0].getViaLaneID() if nxt else ""
    return out


def _depart_time(text: str | None) -> float | None:
    """A SUMO departure time in seconds ("57600", "57600.5" or "16:00:00"); None otherwise
    ("now", "triggered", missing)."""
    if not text:
        return None
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            return sum(v * 60.0**k for k, v in enumerate(reversed(parts)))
        return float(text)
    except ValueError:
        return None


def earliest_departure(route_file: str | os.PathLike[str]) -> float | None:
    """The earliest departure [s] in a SUMO route file: ``depart`` of vehicles, trips,
    persons and containers, ``begin`` of flows (None when it has none with a time)."""
    earliest: float | None = None
    for _, el in ET.iterparse(route_file, events=("start",)):
        key = "begin" if el.tag in ("flow", "personFlow", "containerFlow") else "depart"
        t = _depart_time(el.attrib.get(key))
        if t is not None and (earliest is None or t < earliest):
            earliest = t
    return earliest
