"""Build SUMO road networks from a turtle description: plain-XML sources, then netconvert.

Used by ``sumo_net/build.py`` (the builtin networks) and by
:mod:`drl_safety.world.road_generator` (procedurally generated circuits).

Tracks are drawn with a "turtle": a list of straights (length L [m]) and arcs (radius R [m],
signed angle [deg], positive = left / counter-clockwise). Arcs are sampled into edge shape
points at most ``SAMPLE_STEP`` metres apart (every point lies exactly on the arc). A closed
loop leaves the lengths of two non-parallel straights open; :func:`solve_closure` solves the
2x2 linear system that makes the loop close exactly. Edge shapes are carriageway centrelines
(``spreadType="center"``), so the lane centres of an N-lane edge are offset by
``(i - (N - 1) / 2) * lane_width`` to the left of the shape for lane i (0 = rightmost).

The lane width is a property of each network (:attr:`NetSpec.lane_width`, default
:data:`DEFAULT_LANE_WIDTH` = 3.2 m, that of every builtin network). Output is deterministic:
the same :class:`NetSpec` gives the same source bytes, and :func:`run_netconvert` removes the
build time from netconvert's header so the ``.net.xml`` is byte-reproducible too.
"""

from __future__ import annotations

import math
import re
import subprocess
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drl_safety.world.road_networks import netconvert_binary

DEFAULT_LANE_WIDTH: float = 3.2  # [m] lane width of every builtin network
SAMPLE_STEP: float = 2.0  # [m] largest arc length between consecutive shape points
JUNCTION_LENGTH: float = 1.0  # [m] gap left between edges at a straight-through node
CLOSURE_TOL: float = 1e-3  # [m] largest allowed gap between the end and start of a loop
COORD_FMT: str = "{:.3f}"  # coordinates written with mm resolution


def netconvert_options(lane_width: float = DEFAULT_LANE_WIDTH) -> tuple[str, ...]:
    """Options given to netconvert for every network (coordinates as written, internal lanes
    kept, the network's lane width as the default)."""
    return (
        "--offset.disable-normalization",
        "true",
        "--no-turnarounds",
        "true",
        "--no-internal-links",
        "false",
        "--default.lanewidth",
        f"{lane_width}",
        "--precision",
        "3",
    )


NETCONVERT_OPTIONS: tuple[str, ...] = netconvert_options()
"""The options of a network with the default lane width (the builtin networks)."""


# ---------------------------------------------------------------------------------------------
# Turtle geometry
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Straight:
    """A straight piece of road.

    Attributes:
        length: length [m]; ``None`` for one of the two straights solved by loop closure.
        nodes: fractions of the length (0 < f <= 1) at which a network node is placed.
    """

    length: float | None
    nodes: tuple[float, ...] = ()


@dataclass(frozen=True)
class Arc:
    """A circular arc of constant radius.

    Attributes:
        radius: radius of the carriageway centreline [m], > 0.
        angle_deg: signed turning angle [deg]; positive turns left (counter-clockwise).
        pieces: number of chords the arc is sampled into; ``None`` picks the smallest number
            whose chords span at most ``SAMPLE_STEP`` metres of arc.
        nodes: fractions of the arc (0 < f <= 1, each a multiple of 1/pieces) at which a
            network node is placed.
    """

    radius: float
    angle_deg: float
    pieces: int | None = None
    nodes: tuple[float, ...] = ()

    @property
    def length(self) -> float:
        """Arc length [m]."""
        return self.radius * abs(math.radians(self.angle_deg))

    def n_pieces(self) -> int:
        """Number of chords this arc is sampled into."""
        if self.pieces is not None:
            return self.pieces
        return max(1, math.ceil(self.length / SAMPLE_STEP - 1e-9))


Segment = Straight | Arc


@dataclass(frozen=True)
class Pose:
    """Position [m] and heading [rad, CCW from +x] of the turtle."""

    x: float
    y: float
    heading: float


def _unit(heading: float) -> np.ndarray:
    """Unit vector of a heading [rad]."""
    return np.array([math.cos(heading), math.sin(heading)])


def _arc_point(start: Pose, radius: float, turn: float) -> Pose:
    """Pose after driving an arc of ``radius`` [m] that turns by ``turn`` [rad] (signed)."""
    sign = 1.0 if turn > 0 else -1.0
    # The centre lies on the inside of the turn; rotating about it by ``turn`` moves the point.
    cx = start.x - sign * radius * math.sin(start.heading)
    cy = start.y + sign * radius * math.cos(start.heading)
    h = start.heading + turn
    return Pose(cx + sign * radius * math.sin(h), cy - sign * radius * math.cos(h), h)


def solve_closure(segments: Sequence[Segment], start: Pose) -> list[Segment]:
    """Return ``segments`` with the two open straights given the lengths that close the loop.

    The loop closes when the sum of all displacements is zero. Straights' directions depend
    only on the arcs before them, so the two unknown lengths enter linearly: solve
    ``L1 * u1 + L2 * u2 = -(displacement of everything else)``.

    Raises:
        ValueError: not exactly two open straights, the two are (nearly) parallel, or a solved
            length is not positive.
    """
    heading = start.heading
    rest = np.zeros(2)
    directions: list[np.ndarray] = []
    open_idx: list[int] = []
    for i, seg in enumerate(segments):
        if isinstance(seg, Straight):
            if seg.length is None:
                directions.append(_unit(heading))
                open_idx.append(i)
            else:
                rest += seg.length * _unit(heading)
        else:
            turn = math.radians(seg.angle_deg)
            end = _arc_point(Pose(0.0, 0.0, heading), seg.radius, turn)
            rest += np.array([end.x, end.y])
            heading = end.heading
    if len(open_idx) != 2:
        raise ValueError(f"loop closure needs exactly 2 open straights, got {len(open_idx)}")
    matrix = np.column_stack(directions)
    if abs(np.linalg.det(matrix)) < 0.1:  # |sin(angle between them)| < 0.1
        raise ValueError(f"open straights {open_idx} are nearly parallel; closure ill-posed")
    lengths = np.linalg.solve(matrix, -rest)
    if not np.all(lengths > 0.0):
        raise ValueError(f"closure gives non-positive straight lengths {lengths.tolist()}")
    solved = list(segments)
    for i, length in zip(open_idx, lengths, strict=True):
        old = solved[i]
        assert isinstance(old, Straight)
        solved[i] = Straight(float(length), old.nodes)
    return solved


@dataclass(frozen=True)
class Trace:
    """A sampled path: points [m], the indices of the points that are nodes, the end pose."""

    points: list[tuple[float, float]]
    node_indices: list[int]
    end: Pose
    max_chord_turn: float  # [rad] largest heading change between an arc's chords


def trace(segments: Sequence[Segment], start: Pose) -> Trace:
    """Sample ``segments`` driven from ``start`` into a polyline with node markers.

    Point 0 (the start) is always a node. Straights contribute their end point (and any node
    points on them); arcs contribute every sample point, each exactly on the circle.
    """
    points: list[tuple[float, float]] = [(start.x, start.y)]
    nodes = [0]
    pose = start
    max_turn = 0.0
    for seg in segments:
        if isinstance(seg, Straight):
            if seg.length is None:
                raise ValueError("trace() needs solved straights; call solve_closure() first")
            if any(not 0.0 < f <= 1.0 for f in seg.nodes):
                raise ValueError(f"straight node fractions {seg.nodes} not in (0, 1]")
            u = _unit(pose.heading)
            for f in sorted(seg.nodes):
                x, y = pose.x + f * seg.length * u[0], pose.y + f * seg.length * u[1]
                points.append((x, y))
                nodes.append(len(points) - 1)
            if 1.0 not in seg.nodes:
                points.append((pose.x + seg.length * u[0], pose.y + seg.length * u[1]))
            pose = Pose(*points[-1], pose.heading)
        else:
            n = seg.n_pieces()
            turn = math.radians(seg.angle_deg)
            max_turn = max(max_turn, abs(turn) / n)
            node_steps = set()
            for f in seg.nodes:
                k = round(f * n)
                if not math.isclose(k, f * n, abs_tol=1e-9) or not 0 < k <= n:
                    raise ValueError(f"arc node fraction {f} is not a multiple of 1/{n}")
                node_steps.add(k)
            for k in range(1, n + 1):
                q = _arc_point(pose, seg.radius, turn * k / n)
                points.append((q.x, q.y))
                if k in node_steps:
                    nodes.append(len(points) - 1)
            pose = _arc_point(pose, seg.radius, turn)
    return Trace(points, nodes, pose, max_turn)


def check_loop(tr: Trace, start: Pose, direction: int) -> None:
    """Assert a traced loop is closed (< CLOSURE_TOL) and heading-continuous.

    Args:
        tr: the traced loop.
        start: its start pose.
        direction: +1 for a counter-clockwise loop (net turn +360 deg), -1 for clockwise.
    """
    gap = math.hypot(tr.end.x - start.x, tr.end.y - start.y)
    assert gap < CLOSURE_TOL, f"loop does not close: gap {gap:.6f} m"
    net_turn = tr.end.heading - start.heading
    assert math.isclose(net_turn, direction * 2.0 * math.pi, abs_tol=1e-9), (
        f"net turn {math.degrees(net_turn):.6f} deg, expected {360 * direction}"
    )
    pts = np.array(tr.points)
    pts[-1] = pts[0]
    chords = np.diff(pts, axis=0)
    chords = chords[np.hypot(chords[:, 0], chords[:, 1]) > 1e-9]
    headings = np.arctan2(chords[:, 1], chords[:, 0])
    turns = np.angle(np.exp(1j * np.diff(np.concatenate([headings, headings[:1]]))))
    # Rounding coordinates to mm moves chord headings by < 1e-3 rad on 2 m chords.
    assert np.max(np.abs(turns)) <= tr.max_chord_turn + 1e-3, "heading discontinuity in loop"


# ---------------------------------------------------------------------------------------------
# Network description
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NodeSpec:
    """A network node at (x, y) [m]; ``type`` is a SUMO node type or "" to let netconvert pick."""

    id: str
    x: float
    y: float
    type: str = ""


@dataclass(frozen=True)
class EdgeSpec:
    """A one-way edge: its centreline ``shape`` [m], lane count, speed limit [m/s], priority."""

    id: str
    from_node: str
    to_node: str
    shape: tuple[tuple[float, float], ...]
    num_lanes: int
    speed: float
    priority: int = 1
    spread_type: str = "center"  # "right": lanes right of the shape (two-way streets)


@dataclass(frozen=True)
class ConnectionSpec:
    """An explicit lane-to-lane connection across a node (lane 0 = rightmost)."""

    from_edge: str
    to_edge: str
    from_lane: int
    to_lane: int


@dataclass(frozen=True)
class NetSpec:
    """Everything needed to write a network's plain-XML sources (one lane width for all)."""

    name: str
    nodes: tuple[NodeSpec, ...]
    edges: tuple[EdgeSpec, ...]
    connections: tuple[ConnectionSpec, ...] = ()
    lane_width: float = DEFAULT_LANE_WIDTH  # [m] every lane of the network
    netconvert_extra: tuple[str, ...] = ()  # options added to netconvert_options()


def split_edges(
    tr: Trace,
    *,
    closed: bool,
    edge_ids: Sequence[str],
    node_ids: Sequence[str],
    num_lanes: int,
    speed: float,
    priority: int = 1,
    junction_length: float = JUNCTION_LENGTH,
) -> tuple[list[NodeSpec], list[EdgeSpec]]:
    """Cut a traced path into edges at its node points.

    For a closed path the last point is replaced by the start point (closure already checked),
    so the final edge ends exactly at the first node. For an open path the end is a node.
    At every node between two edges, the shapes stop ``junction_length / 2`` metres short of
    the node (along the straight the node sits on), leaving netconvert a junction of that
    length whose internal lanes are short straight pieces, not zero-length ones.
    """
    pts = list(tr.points)
    idx = list(tr.node_indices)
    if closed:
        pts[-1] = pts[0]
        idx.append(len(pts) - 1)
    elif idx[-1] != len(pts) - 1:
        idx.append(len(pts) - 1)
    n_edges = len(idx) - 1
    n_nodes = n_edges if closed else n_edges + 1
    if len(edge_ids) != n_edges or len(node_ids) != n_nodes:
        raise ValueError(
            f"path has {n_edges} edges / {n_nodes} nodes, got {len(edge_ids)} edge ids and "
            f"{len(node_ids)} node ids"
        )
    nodes = [NodeSpec(node_ids[k], *pts[idx[k]]) for k in range(n_nodes)]
    edges = []
    half = junction_length / 2.0
    for k in range(n_edges):
        to_node = node_ids[(k + 1) % n_nodes]
        shape = list(pts[idx[k] : idx[k + 1] + 1])
        if closed or k > 0:
            shape[0] = _towards(shape[0], shape[1], half)
        if closed or k < n_edges - 1:
            shape[-1] = _towards(shape[-1], shape[-2], half)
        edges.append(
            EdgeSpec(edge_ids[k], node_ids[k], to_node, tuple(shape), num_lanes, speed, priority)
        )
    return nodes, edges


def _towards(p: tuple[float, float], q: tuple[float, float], d: float) -> tuple[float, float]:
    """Point ``d`` metres from p towards q; the chord p-q must be longer than 2 * d."""
    length = math.hypot(q[0] - p[0], q[1] - p[1])
    if length <= 2.0 * d:
        raise ValueError(f"chord of {length:.3f} m at {p} too short to leave a {d} m junction gap")
    return (p[0] + d * (q[0] - p[0]) / length, p[1] + d * (q[1] - p[1]) / length)


def closed_loop(
    name: str,
    segments: Sequence[Segment],
    *,
    direction: int,
    edge_prefix: str,
    num_lanes: int,
    speed: float,
    lane_width: float = DEFAULT_LANE_WIDTH,
    node_prefix: str = "n",
) -> NetSpec:
    """A closed circuit starting at the origin heading east (+x).

    ``segments`` may leave two straights open (``Straight(None)``), solved by
    :func:`solve_closure`. Nodes (``{node_prefix}0``, ...) sit at the start and at the node
    fractions of the segments; edge k (``{edge_prefix}k``) runs from node k to node k + 1.
    Raises ValueError (closure impossible) or AssertionError (the loop does not close).
    """
    start = Pose(0.0, 0.0, 0.0)
    solved = (
        solve_closure(segments, start)
        if any(isinstance(s, Straight) and s.length is None for s in segments)
        else list(segments)
    )
    tr = trace(solved, start)
    check_loop(tr, start, direction)
    n_edges = len(tr.node_indices)
    nodes, edges = split_edges(
        tr,
        closed=True,
        edge_ids=[f"{edge_prefix}{k}" for k in range(n_edges)],
        node_ids=[f"{node_prefix}{k}" for k in range(n_edges)],
        num_lanes=num_lanes,
        speed=speed,
    )
    return NetSpec(name, tuple(nodes), tuple(edges), lane_width=lane_width)


# ---------------------------------------------------------------------------------------------
# Writing and building
# ---------------------------------------------------------------------------------------------
def source_header(origin: str) -> str:
    """The comment line put at the top of every source file (after the XML declaration)."""
    return f"<!-- {origin} -->\n"


def _fmt(v: float) -> str:
    """Format a coordinate [m] with mm resolution; never writes "-0.000"."""
    text = COORD_FMT.format(v)
    return "0.000" if text == "-0.000" else text


def _fmt_shape(shape: Sequence[tuple[float, float]]) -> str:
    """SUMO shape attribute: "x,y x,y ..."."""
    return " ".join(f"{_fmt(x)},{_fmt(y)}" for x, y in shape)


def nodes_xml(spec: NetSpec, header: str) -> str:
    """The ``.nod.xml`` text of a network; ``header`` from :func:`source_header`."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>\n', header, "<nodes>\n"]
    for n in spec.nodes:
        typ = f' type="{n.type}"' if n.type else ""
        lines.append(f'    <node id="{n.id}" x="{_fmt(n.x)}" y="{_fmt(n.y)}"{typ}/>\n')
    lines.append("</nodes>\n")
    return "".join(lines)


def edges_xml(spec: NetSpec, header: str) -> str:
    """The ``.edg.xml`` text of a network (centreline shapes, ``spreadType="center"``)."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>\n', header, "<edges>\n"]
    for e in spec.edges:
        lines.append(
            f'    <edge id="{e.id}" from="{e.from_node}" to="{e.to_node}" '
            f'priority="{e.priority}" numLanes="{e.num_lanes}" speed="{e.speed:.2f}" '
            f'width="{spec.lane_width:.2f}" spreadType="{e.spread_type}" '
            f'shape="{_fmt_shape(e.shape)}"/>\n'
        )
    lines.append("</edges>\n")
    return "".join(lines)


def connections_xml(spec: NetSpec, header: str) -> str:
    """The ``.con.xml`` text of a network with explicit connections."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>\n', header, "<connections>\n"]
    for c in spec.connections:
        lines.append(
            f'    <connection from="{c.from_edge}" to="{c.to_edge}" '
            f'fromLane="{c.from_lane}" toLane="{c.to_lane}"/>\n'
        )
    lines.append("</connections>\n")
    return "".join(lines)


def write_sources(spec: NetSpec, out_dir: Path, header: str) -> list[Path]:
    """Write ``NAME.nod.xml``, ``NAME.edg.xml`` (and ``NAME.con.xml`` where the network has
    explicit connections) of ``spec`` into ``out_dir``; return their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    texts = {
        f"{spec.name}.nod.xml": nodes_xml(spec, header),
        f"{spec.name}.edg.xml": edges_xml(spec, header),
    }
    if spec.connections:
        texts[f"{spec.name}.con.xml"] = connections_xml(spec, header)
    paths = []
    for filename, text in texts.items():
        path = out_dir / filename
        path.write_text(text, encoding="utf-8", newline="\n")
        paths.append(path)
    return paths


def run_netconvert(
    name: str,
    out_dir: Path,
    *,
    lane_width: float = DEFAULT_LANE_WIDTH,
    extra: Sequence[str] = (),
    log: Callable[[str], None] | None = print,
) -> Path:
    """Build ``out_dir/NAME.net.xml`` from the sources written by :func:`write_sources`.

    netconvert runs inside ``out_dir`` with relative file names, so the configuration echoed
    in the output header holds no absolute paths, and the build time is removed from that
    header: the output is byte-for-byte reproducible. ``lane_width`` must be the network's
    (:attr:`NetSpec.lane_width`), ``extra`` its :attr:`NetSpec.netconvert_extra`; netconvert's
    messages (warnings), if any, go to ``log``.

    Raises:
        subprocess.CalledProcessError: netconvert failed (its output is logged first).
    """
    args = [
        str(netconvert_binary()),
        "--node-files",
        f"{name}.nod.xml",
        "--edge-files",
        f"{name}.edg.xml",
    ]
    if (out_dir / f"{name}.con.xml").is_file():
        args += ["--connection-files", f"{name}.con.xml"]
    args += [*netconvert_options(lane_width), *extra, "--output-file", f"{name}.net.xml"]
    result = subprocess.run(args, cwd=out_dir, capture_output=True, text=True, check=False)
    output = (result.stdout + result.stderr).strip()
    if output and log is not None:
        log(f"[netconvert {name}] {output}")
    result.check_returncode()
    net = out_dir / f"{name}.net.xml"
    _strip_timestamp(net)
    return net


_TIMESTAMP = re.compile(r"<!-- generated on \S+ by ")


def _strip_timestamp(net: Path) -> None:
    """Drop the build time from netconvert's header comment, so rebuilds are byte-identical.

    netconvert (1.28) always writes ``<!-- generated on <ISO time> by Eclipse SUMO netconvert``
    and has no option to omit it; only that comment changes, the network itself does not.
    """
    text = net.read_text(encoding="utf-8")
    net.write_text(_TIMESTAMP.sub("<!-- generated by ", text, count=1), encoding="utf-8")
