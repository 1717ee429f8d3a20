"""Road model built from a SUMO ``.net.xml`` with sumolib: lanes, carriageway, drivable area.

The drivable area is the union of every lane (normal and internal, each its centreline buffered
by half its width) and every junction shape; rangefinders measure to its boundary. Lane queries
(nearest lane, lateral offset, lane heading) use a lazily filled uniform grid over the lane
centreline segments, so a query costs a handful of numpy operations on ~10-50 candidates.
"""

from __future__ import annotations

import functools
import itertools
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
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


@dataclass(frozen=True, slots=True)
class LaneInfo:
    """Static description of one lane (normal or internal)."""

    lane_id: str
    edge_id: str  # for internal lanes: the normal edge the lane comes from
    index: int  # lane index on its (from-)edge, 0 = rightmost
    width: float  # [m]
    speed: float  # speed limit [m/s]
    length: float  # [m]
    internal: bool
    centre_offset: float  # lane centre relative to the carriageway centre, left positive [m]
    half_width: float  # half width of the carriageway the lane belongs to [m]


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


class Road:
    """Geometry and topology of one SUMO network."""

    def __init__(self, net_file: str | os.PathLike[str]) -> None:
        path = Path(net_file)
        if not path.is_file():
            raise NetworkError(f"net file not found: {str(net_file)!r}")
        try:
            net = sumolib.net.readNet(str(path), withInternal=True)
        except Exception as exc:  # sumolib raises SAX/parse errors of several types
            raise NetworkError(
                f"net file {str(path)!r} is not a valid SUMO network: {exc}"
            ) from exc
        edges = [e for e in net.getEdges(withInternal=False) if e.getFunction() == ""]
        if not edges:
            raise NetworkError(f"net file {str(path)!r} contains no drivable edges")
        self.path = path
        self.net = net
        self._build_lanes(net)
        self._build_area(net)
        self._lane_cells: dict[tuple[int, int], NDArray[np.intp]] = {}
        self._boundary_cells: dict[tuple[int, int], NDArray[np.intp]] = {}
        # the cells' segments themselves (read-only: shared by every query of the cell)
        self._boundary_arrays: dict[tuple[int, int], tuple[FloatArray, FloatArray]] = {}

    # ----------------------------------------------------------------------------- building
    def _build_lanes(self, net: sumolib.net.Net) -> None:
        """Every normal and internal lane's :class:`LaneInfo` and shape, then the segment table."""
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
                if shape.shape[0] < 2:
                    continue
                info = self._lane_info(lane, internal, via_from.get(lane.getID()))
                self.lane_index[info.lane_id] = len(lanes)
                if not internal:
                    self.edge_lanes.setdefault(info.edge_id, []).append(len(lanes))
                lanes.append(info)
                shapes.append(shape)
        self.lanes = tuple(lanes)
        self.lane_shapes = tuple(shapes)
        self._build_segments(shapes)
        self._lane_half = [0.5 * ln.width for ln in lanes]
        self.max_half_width = max(ln.width for ln in lanes) / 2.0

    def _lane_info(
        self, lane: sumolib.net.lane.Lane, internal: bool, src: sumolib.net.lane.Lane | None
    ) -> LaneInfo:
        """A lane's info; an internal lane takes its carriageway from the lane feeding it."""
        edge = lane.getEdge()
        if internal and src is None:
            # internal lanes of a multi-part junction path: no feeding lane, a one-lane road
            ref_edge, ref_index = edge.getID(), lane.getIndex()
            widths = [lane.getWidth()]
            ref_pos = 0
        elif internal:
            assert src is not None
            ref_edge = src.getEdge().getID()
            ref_index = src.getIndex()
            widths = [ln.getWidth() for ln in src.getEdge().getLanes()]
            ref_pos = ref_index
            for conn in src.getOutgoing():
                if conn.getViaLaneID() == lane.getID():
                    self.via_to_edge[lane.getID()] = conn.getTo().getID()
        else:
            ref_edge, ref_index = edge.getID(), lane.getIndex()
            widths = [ln.getWidth() for ln in edge.getLanes()]
            ref_pos = ref_index
        total = float(sum(widths))
        centre = sum(widths[:ref_pos]) + widths[ref_pos] / 2.0
        return LaneInfo(
            lane_id=lane.getID(),
            edge_id=ref_edge,
            index=ref_index,
            width=float(lane.getWidth()),
            speed=float(lane.getSpeed()),
            length=float(lane.getLength()),
            internal=internal,
            centre_offset=centre - total / 2.0,
            half_width=total / 2.0,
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

    def _build_area(self, net: sumolib.net.Net) -> None:
        polys = [
            LineString(shp).buffer(info.width / 2.0, cap_style="flat", join_style="round")
            for info, shp in zip(self.lanes, self.lane_shapes, strict=True)
        ]
        for node in net.getNodes():
            shape = node.getShape()
            if shape is not None and len(shape) >= 3:
                poly = Polygon([p[:2] for p in shape])
                if poly.is_valid and poly.area > 0:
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

    # ----------------------------------------------------------------------------- queries
    def on_road(self, x: float, y: float) -> bool:
        """Whether the point lies on the drivable area (lanes and junctions)."""
        return bool(shapely.contains_xy(self.area, x, y))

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

    def project(self, x: float, y: float, hint: int = -1) -> LanePoint:
        """Nearest lane centreline to ``(x, y)``: lane, arc length, lateral offset, heading.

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
                    return LanePoint(lane, s0 + t * ln, lateral, head, k)
        cand = self._lane_candidates(x, y)
        if cand.size == 0:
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
        return LanePoint(
            int(self.seg_lane[seg]), float(s), float(lateral), float(self.seg_heading[seg]), seg
        )

    def boundary_segments(self, x: float, y: float, reach: float) -> tuple[FloatArray, FloatArray]:
        """Boundary segments that may lie within ``reach`` [m] of ``(x, y)`` (a superset)."""
        key = (math.floor(x / BOUNDARY_CELL_M), math.floor(y / BOUNDARY_CELL_M), int(reach))
        cand = self._boundary_cells.get(key[:2])
        if cand is None:
            cx = (key[0] + 0.5) * BOUNDARY_CELL_M
            cy = (key[1] + 0.5) * BOUNDARY_CELL_M
            r = reach + BOUNDARY_CELL_M * 0.7072
            dist = np.hypot(self.bnd_mid[:, 0] - cx, self.bnd_mid[:, 1] - cy) - self.bnd_half
            cand = np.flatnonzero(dist <= r)
            self._boundary_cells[key[:2]] = cand
            a, d = self.bnd_a[cand], self.bnd_d[cand]
            a.setflags(write=False)
            d.setflags(write=False)
            self._boundary_arrays[key[:2]] = (a, d)
        return self._boundary_arrays[key[:2]]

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
            raise RouteError(f"ego route names edges not in {self.path.name}: {unknown}")
        for a, b in itertools.pairwise(edges):
            if not self._connected(a, b):
                raise RouteError(f"ego route is not connected: edge {a!r} does not lead to {b!r}")
        closed = len(edges) >= 1 and self._connected(edges[-1], edges[0])
        edge_start: dict[str, float] = {}
        via_start: dict[str, float] = {}
        pos = 0.0
        seq = list(edges) + ([edges[0]] if closed else [])
        for i, e in enumerate(edges):
            edge_start.setdefault(e, pos)
            pos += self.net.getEdge(e).getLength()
            if i + 1 < len(seq):
                for via in self._via_lanes(e, seq[i + 1]):
                    via_start.setdefault(via, pos)
                pos += self._via_length(e, seq[i + 1])
        return Route(edges, closed, pos, edge_start, via_start)

    def _connected(self, a: str, b: str) -> bool:
        return any(o.getID() == b for o in self.net.getEdge(a).getOutgoing())

    def _via_lanes(self, a: str, b: str) -> list[str]:
        out = []
        for lane in self.net.getEdge(a).getLanes():
            for conn in lane.getOutgoing():
                if conn.getTo().getID() == b and conn.getViaLaneID():
                    out.append(conn.getViaLaneID())
        return out

    def _via_length(self, a: str, b: str) -> float:
        lengths = [
            self.lanes[self.lane_index[v]].length
            for v in self._via_lanes(a, b)
            if v in self.lane_index
        ]
        return float(np.mean(lengths)) if lengths else 0.0

    def default_route(self) -> tuple[str, ...]:
        """A sensible ego route: the loop of a closed circuit, else the longest simple path."""
        normal = sorted(self.edge_lanes)
        out = {
            e: sorted(
                o.getID() for o in self.net.getEdge(e).getOutgoing() if o.getID() in self.edge_lanes
            )
            for e in normal
        }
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
        # open road: the longest simple path (by length) from an edge without predecessors
        has_pred = {o for e in normal for o in out[e]}
        sources = [e for e in normal if e not in has_pred] or normal
        best: tuple[float, tuple[str, ...]] = (-1.0, ())
        budget = [20000]

        def walk(e: str, path: tuple[str, ...], length: float) -> None:
            nonlocal best
            budget[0] -= 1
            length += self.net.getEdge(e).getLength()
            path = (*path, e)
            nxt = [o for o in out[e] if o not in path]
            if not nxt or budget[0] <= 0:
                if length > best[0]:
                    best = (length, path)
                return
            for o in nxt:
                walk(o, path, length)

        for s in sources:
            walk(s, (), 0.0)
        return best[1]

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
        for el in root.iter():
            names: list[str] = []
            if el.tag == "route" and "edges" in el.attrib:
                names = el.attrib["edges"].split()
            for key in ("from", "to"):
                if el.tag in ("trip", "flow") and key in el.attrib:
                    names.append(el.attrib[key])
            unknown.update(n for n in names if n not in self.edge_lanes)
        if unknown:
            raise NetworkError(
                f"route file {str(path)!r} names edges not in {self.path.name}: {sorted(unknown)}"
            )
        return path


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


def _internal_lane_sources(net: sumolib.net.Net) -> dict[str, sumolib.net.lane.Lane]:
    """Internal (junction) lane id -> the normal lane feeding it."""
    via_from: dict[str, sumolib.net.lane.Lane] = {}
    for edge in net.getEdges(withInternal=False):
        for lane in edge.getLanes():
            for conn in lane.getOutgoing():
                via = conn.getViaLaneID()
                if via:
                    via_from[via] = lane
    return via_from
