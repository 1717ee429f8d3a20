"""Tests of the builtin road networks (sumo_net/) and of drl_safety.world.road_networks.

Expected numbers come from the turtle designs in sumo_net/build.py (radii, turning directions,
edge ids) and from hand geometry for the fixtures (straight lanes at y = -3.2, 0, 3.2; circle
lanes at radii 100 -/+ 1.6 m).
"""

from __future__ import annotations

import importlib.util
import itertools
import math
import os
import stat
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
import sumolib
from road_helpers import follow_loop

from drl_safety.errors import NetworkError
from drl_safety.world import road_builder
from drl_safety.world.road_networks import BUILTIN_NETS, NET_DIR, netconvert_binary, resolve_net

LANE_WIDTH = 3.2  # [m]

TRAIN_EDGES = [f"tr{k}" for k in range(6)]
TEST_EDGES = [f"ts{k}" for k in range(6)]
HIGHWAY_MAIN = ["h0", "h1", "h2", "hm", "h3", "h4"]
CIRCLE_EDGES = ["c0", "c1", "c2", "c3"]


@pytest.fixture(scope="module")
def nets() -> dict[str, sumolib.net.Net]:
    """Every builtin network, read once with its internal (junction) lanes."""
    return {
        name: sumolib.net.readNet(str(resolve_net(name)), withInternal=True)
        for name in BUILTIN_NETS
    }


@pytest.fixture(scope="module")
def build_module() -> ModuleType:
    """sumo_net/build.py imported as a module (it is a script, not part of the package)."""
    spec = importlib.util.spec_from_file_location("sumo_net_build", NET_DIR / "build.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up here
    spec.loader.exec_module(module)
    return module


# ---------------------------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------------------------
def _circumradius(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """Signed radius [m] of the circle through a, b, c: positive when a->b->c turns left."""
    cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    if cross == 0.0:
        return math.inf
    sides = np.linalg.norm(b - a) * np.linalg.norm(c - b) * np.linalg.norm(a - c)
    return float(sides / (2.0 * cross))


def curve_radii(
    shape: Sequence[tuple[float, float]], k: int, *, max_chord: float = 5.0, tol: float = 0.003
) -> list[float]:
    """Signed radii [m] of the constant-radius curves along a lane shape, in driving order.

    The radius at point i is the circumradius of points (i - k, i, i + k), used only where every
    chord in between is shorter than ``max_chord`` (inside an arc: arcs are sampled every ~2 m,
    straights are single long chords). A curve is a run of >= 5 such radii that agree within
    ``tol`` (relative); its median is reported. Spans across two arcs of different radius give
    changing values and form no run.
    """
    pts = np.asarray(shape, dtype=float)
    chords = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    curves: list[float] = []
    run: list[float] = []
    for i in range(k, len(pts) - k):
        r: float | None = None
        if np.all(chords[i - k : i + k] < max_chord):
            r = _circumradius(pts[i - k], pts[i], pts[i + k])
        if r is not None and run and abs(r - run[-1]) <= tol * abs(r):
            run.append(r)
            continue
        if len(run) >= 5:
            curves.append(float(np.median(run)))
        run = [] if r is None else [r]
    if len(run) >= 5:
        curves.append(float(np.median(run)))
    return curves


def middle_lane(edge: sumolib.net.edge.Edge) -> sumolib.net.lane.Lane:
    """The lane whose centre is the edge's centreline (odd lane counts), else lane 0."""
    return edge.getLanes()[(edge.getLaneNumber() - 1) // 2]


def lane_links(net: sumolib.net.Net, edge_id: str, to_edge: str) -> set[tuple[int, int]]:
    """(from lane index, to lane index) of every connection from ``edge_id`` to ``to_edge``."""
    links = set()
    for lane in net.getEdge(edge_id).getLanes():
        for conn in lane.getOutgoing():
            if conn.getTo().getID() == to_edge:
                links.add((lane.getIndex(), conn.getToLane().getIndex()))
    return links


def loop_polygon(net: sumolib.net.Net, edge_ids: Sequence[str]) -> np.ndarray:
    """Centreline points [m] of a loop, edge after edge (middle lane shapes)."""
    return np.concatenate([np.asarray(middle_lane(net.getEdge(e)).getShape()) for e in edge_ids])


def signed_area(poly: np.ndarray) -> float:
    """Shoelace area [m^2] of a closed polygon; positive when counter-clockwise."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


# ---------------------------------------------------------------------------------------------
# All networks
# ---------------------------------------------------------------------------------------------
EXPECTED_EDGES = {
    "train_circuit": set(TRAIN_EDGES),
    "test_circuit": set(TEST_EDGES),
    "highway": {*HIGHWAY_MAIN, "r0"},
    "straight_1lane": {"s0"},
    "straight_3lane": {"s0"},
    "circle": set(CIRCLE_EDGES),
    "town": {f"{sign}{k}#0" for k in range(1, 13) for sign in ("", "-")},
}


def test_every_builtin_net_loads_with_the_documented_edges(
    nets: dict[str, sumolib.net.Net],
) -> None:
    assert set(nets) == set(BUILTIN_NETS) == set(EXPECTED_EDGES)
    for name, net in nets.items():
        normal = {e.getID() for e in net.getEdges(withInternal=False)}
        assert normal == EXPECTED_EDGES[name], name
        for edge in net.getEdges(withInternal=False):
            for lane in edge.getLanes():
                if lane.allows("passenger"):  # the town's guessed sidewalks are 2 m
                    assert lane.getWidth() == pytest.approx(LANE_WIDTH), lane.getID()


def test_the_town_is_a_grid_of_two_way_streets_with_sidewalks_and_lights(
    nets: dict[str, sumolib.net.Net],
) -> None:
    """Every street both ways, lanes right of its centreline (the two directions side by side,
    not on top of each other), a sidewalk as lane 0, two car lanes east-west and one
    north-south, lights at the three junctions of the middle column, no turnarounds."""
    net = nets["town"]
    for edge in net.getEdges(withInternal=False):
        eid = edge.getID()
        twin = net.getEdge(eid[1:] if eid.startswith("-") else f"-{eid}")
        assert twin.getFromNode() == edge.getToNode()
        lanes = edge.getLanes()
        assert not lanes[0].allows("passenger") and lanes[0].allows("pedestrian")
        (x0, y0), (x1, y1) = edge.getFromNode().getCoord(), edge.getToNode().getCoord()
        horizontal = abs(x1 - x0) > abs(y1 - y0)
        assert len(lanes) - 1 == (2 if horizontal else 1), eid
        # the car lanes lie right of the direction of travel: offset from the twin's
        a = np.asarray(lanes[1].getShape()).mean(axis=0)
        b = np.asarray(twin.getLanes()[1].getShape()).mean(axis=0)
        assert np.hypot(*(a - b)) >= LANE_WIDTH - 1e-6, eid  # with "center": 0
        assert edge.getSpeed() == pytest.approx(13.89)
        for lane in lanes:
            for conn in lane.getOutgoing():
                assert conn.getTo() != twin, f"{eid} turns around"
    lights = sorted(n.getID() for n in net.getNodes() if n.getType() == "traffic_light")
    assert lights == ["n10", "n11", "n12"]


@pytest.mark.parametrize(
    ("name", "edges", "lanes", "speed"),
    [
        ("train_circuit", TRAIN_EDGES, 3, 22.22),
        ("test_circuit", TEST_EDGES, 3, 22.22),
        ("circle", CIRCLE_EDGES, 2, 13.89),
    ],
)
def test_loop_lane_counts_and_speeds(
    nets: dict[str, sumolib.net.Net], name: str, edges: list[str], lanes: int, speed: float
) -> None:
    for edge_id in edges:
        edge = nets[name].getEdge(edge_id)
        assert edge.getLaneNumber() == lanes
        assert edge.getSpeed() == pytest.approx(speed)


@pytest.mark.parametrize(
    ("name", "edges", "min_len", "max_len"),
    [
        ("train_circuit", TRAIN_EDGES, 3000.0, 5000.0),
        ("test_circuit", TEST_EDGES, 2500.0, 5000.0),
        # 360 chords of a 1-degree arc of radius 100 m: 360 * 200 * sin(0.5 deg) = 628.3106 m.
        ("circle", CIRCLE_EDGES, 628.30, 628.32),
    ],
)
def test_loops_close_and_have_the_right_length(
    nets: dict[str, sumolib.net.Net], name: str, edges: list[str], min_len: float, max_len: float
) -> None:
    net = nets[name]
    assert follow_loop(net, edges[0]) == edges  # edge k leads to edge k+1, the last to the first
    internal = [e for e in net.getEdges(withInternal=True) if e.getFunction() == "internal"]
    length = sum(net.getEdge(e).getLength() for e in edges) + sum(e.getLength() for e in internal)
    assert min_len <= length <= max_len
    # One straight-through junction per node, each at most 1 m long (build.JUNCTION_LENGTH).
    assert len(internal) == len(edges)
    assert all(0.1 < e.getLength() <= 1.001 for e in internal)


@pytest.mark.parametrize(
    ("name", "segments"), [("train_circuit", "TRAIN_SEGMENTS"), ("test_circuit", "TEST_SEGMENTS")]
)
def test_loop_length_matches_the_turtle_design(
    nets: dict[str, sumolib.net.Net], build_module: ModuleType, name: str, segments: str
) -> None:
    """Driving length = sum of the designed straights and arcs (chords lose < 1 cm)."""
    b = road_builder
    solved = b.solve_closure(getattr(build_module, segments), b.Pose(0.0, 0.0, 0.0))
    straights = [float(s.length) for s in solved if isinstance(s, b.Straight) and s.length]
    # Straights of 200-700 m; the first and last pieces form one straight through the start node.
    assert all(200.0 <= s <= 700.0 for s in straights)
    assert straights[0] + straights[-1] <= 700.0
    design = sum(float(s.length or 0.0) for s in solved)
    net = nets[name]
    driven = sum(e.getLength() for e in net.getEdges(withInternal=True))
    assert driven == pytest.approx(design, abs=0.05)


def test_loop_directions(nets: dict[str, sumolib.net.Net]) -> None:
    assert signed_area(loop_polygon(nets["train_circuit"], TRAIN_EDGES)) > 1e5  # CCW
    assert signed_area(loop_polygon(nets["test_circuit"], TEST_EDGES)) < -1e5  # clockwise
    # Inner lane (index 1, radius 98.4 m) of the CCW circle: ~pi * 98.4^2 = 30419 m^2.
    inner = np.concatenate(
        [np.asarray(nets["circle"].getLane(f"{e}_1").getShape()) for e in CIRCLE_EDGES]
    )
    assert signed_area(inner) == pytest.approx(math.pi * 98.4**2, rel=1e-3)


def test_loops_do_not_come_near_themselves(nets: dict[str, sumolib.net.Net]) -> None:
    """Parts of a circuit more than 300 m apart along the road are > 100 m apart in space."""
    for name, edges in (("train_circuit", TRAIN_EDGES), ("test_circuit", TEST_EDGES)):
        poly = loop_polygon(nets[name], edges)
        dense = [poly[0]]
        for a, b in itertools.pairwise(poly):
            n = max(1, math.ceil(float(np.linalg.norm(b - a)) / 5.0))
            dense.extend(a + (b - a) * t for t in np.arange(1, n + 1) / n)
        pts = np.asarray(dense)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        along = np.abs(s[:, None] - s[None, :])
        along = np.minimum(along, s[-1] - along)
        dist = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
        assert dist[along > 300.0].min() > 100.0, name


# ---------------------------------------------------------------------------------------------
# Curvature
# ---------------------------------------------------------------------------------------------
# Signed radii [m] of each edge's curves in driving order (positive = left), from build.py.
TRAIN_CURVES = {
    "tr0": [150.0],
    "tr1": [-200.0, 200.0, 600.0],  # S-bend (right, left) into the long left sweeper
    "tr2": [100.0],
    "tr3": [120.0],
    "tr4": [-250.0, 80.0],  # right-hander, then the hairpin
    "tr5": [],
}
TEST_CURVES = {
    "ts0": [],
    "ts1": [-75.0],
    "ts2": [500.0, -150.0],
    "ts3": [120.0, -100.0],  # S-bend (left, right)
    "ts4": [-100.0],
    "ts5": [],
}
HIGHWAY_CURVES = {
    "h0": [1000.0],
    "h1": [-800.0],
    "h2": [],
    "hm": [],
    "h3": [-1200.0],
    "h4": [700.0],
}


@pytest.mark.parametrize(
    ("name", "expected", "k"),
    [
        ("train_circuit", TRAIN_CURVES, 15),
        ("test_circuit", TEST_CURVES, 15),
        ("highway", HIGHWAY_CURVES, 40),
    ],
)
def test_curve_radii_and_directions(
    nets: dict[str, sumolib.net.Net], name: str, expected: dict[str, list[float]], k: int
) -> None:
    for edge_id, radii in expected.items():
        found = curve_radii(middle_lane(nets[name].getEdge(edge_id)).getShape(), k)
        assert found == pytest.approx(radii, rel=2e-3), edge_id


def test_train_circuit_curvature_range(nets: dict[str, sumolib.net.Net]) -> None:
    radii = [
        r
        for e in TRAIN_EDGES
        for r in curve_radii(middle_lane(nets["train_circuit"].getEdge(e)).getShape(), 15)
    ]
    assert sum(r < 0 for r in radii) >= 2  # at least two right-hand curves
    assert sum(r > 0 for r in radii) >= 2
    assert 70.0 <= min(abs(r) for r in radii) <= 100.0
    assert max(abs(r) for r in radii) == pytest.approx(600.0, rel=2e-3)


def test_test_circuit_curvature_range(nets: dict[str, sumolib.net.Net]) -> None:
    radii = [
        r
        for e in TEST_EDGES
        for r in curve_radii(middle_lane(nets["test_circuit"].getEdge(e)).getShape(), 15)
    ]
    assert any(r < 0 for r in radii) and any(r > 0 for r in radii)
    assert 70.0 <= min(abs(r) for r in radii) <= 100.0
    assert max(abs(r) for r in radii) <= 500.0 * 1.002


# ---------------------------------------------------------------------------------------------
# Highway
# ---------------------------------------------------------------------------------------------
def test_highway_main_route_lanes_speeds_and_length(nets: dict[str, sumolib.net.Net]) -> None:
    net = nets["highway"]
    for a, b in itertools.pairwise(HIGHWAY_MAIN):
        assert net.getEdge(b) in net.getEdge(a).getOutgoing(), f"{a} -> {b}"
    assert not net.getEdge("h4").getOutgoing()
    lanes = [net.getEdge(e).getLaneNumber() for e in HIGHWAY_MAIN]
    assert lanes == [3, 3, 3, 4, 3, 3]  # 4-lane acceleration section, then the lane drop
    for e in HIGHWAY_MAIN:
        assert net.getEdge(e).getSpeed() == pytest.approx(33.33)
    assert sum(net.getEdge(e).getLength() for e in HIGHWAY_MAIN) >= 3500.0
    assert net.getEdge("hm").getLength() == pytest.approx(250.0, abs=6.0)


def test_highway_on_ramp_joins_from_the_right_into_merge_lane_0(
    nets: dict[str, sumolib.net.Net],
) -> None:
    net = nets["highway"]
    ramp = net.getEdge("r0")
    assert ramp.getLaneNumber() == 1
    assert ramp.getSpeed() == pytest.approx(22.22)
    assert ramp.getLength() == pytest.approx(300.0, abs=5.0)
    assert [e.getID() for e in ramp.getOutgoing()] == ["hm"]
    assert lane_links(net, "r0", "hm") == {(0, 0)}
    assert ramp.getToNode().getID() == net.getEdge("h2").getToNode().getID()
    # Lane centres line up across the merge node: ramp -> hm_0, h2_i -> hm_{i+1} (within 1 cm).
    hm = [np.asarray(net.getLane(f"hm_{i}").getShape()[0]) for i in range(4)]
    ramp_end = np.asarray(ramp.getLane(0).getShape()[-1])
    assert abs(ramp_end[1] - hm[0][1]) < 0.01
    for i in range(3):
        assert abs(net.getLane(f"h2_{i}").getShape()[-1][1] - hm[i + 1][1]) < 0.01
    # The merge section runs along +x, so "right" is -y: the ramp lane is the lowest.
    assert hm[0][1] == pytest.approx(hm[1][1] - LANE_WIDTH, abs=1e-3)
    # The ramp is right of the main road all along: below main lane 0 at the same x.
    h2_y = net.getLane("h2_0").getShape()[-1][1]
    assert all(y < h2_y - LANE_WIDTH + 0.01 for _, y in ramp.getLane(0).getShape())


def test_highway_connections_shift_lanes_at_merge_and_drop(
    nets: dict[str, sumolib.net.Net],
) -> None:
    net = nets["highway"]
    assert lane_links(net, "h2", "hm") == {(0, 1), (1, 2), (2, 3)}
    assert lane_links(net, "hm", "h3") == {(0, 0), (1, 0), (2, 1), (3, 2)}
    assert lane_links(net, "h0", "h1") == {(0, 0), (1, 1), (2, 2)}


# ---------------------------------------------------------------------------------------------
# Fixtures with exact geometry
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("name", "lanes", "speed"), [("straight_1lane", 1, 13.89), ("straight_3lane", 3, 25.0)]
)
def test_straight_fixtures_exact_coordinates(
    nets: dict[str, sumolib.net.Net], name: str, lanes: int, speed: float
) -> None:
    edge = nets[name].getEdge("s0")
    assert edge.getLaneNumber() == lanes
    assert edge.getSpeed() == pytest.approx(speed)
    assert edge.getLength() == pytest.approx(1000.0)
    assert edge.getFromNode().getCoord() == pytest.approx((0.0, 0.0))
    assert edge.getToNode().getCoord() == pytest.approx((1000.0, 0.0))
    for lane in edge.getLanes():
        y = (lane.getIndex() - (lanes - 1) / 2.0) * LANE_WIDTH  # 1 lane: 0; 3 lanes: -3.2, 0, 3.2
        assert np.asarray(lane.getShape()) == pytest.approx(
            np.array([[0.0, y], [1000.0, y]]), abs=1e-3
        )


def test_circle_fixture_exact_coordinates(nets: dict[str, sumolib.net.Net]) -> None:
    net = nets["circle"]
    corners = [(100.0, 0.0), (0.0, 100.0), (-100.0, 0.0), (0.0, -100.0)]
    for k, edge_id in enumerate(CIRCLE_EDGES):
        edge = net.getEdge(edge_id)
        assert edge.getFromNode().getCoord() == pytest.approx(corners[k])
        assert edge.getToNode().getCoord() == pytest.approx(corners[(k + 1) % 4])
        for lane, radius in zip(edge.getLanes(), (101.6, 98.4), strict=True):  # lane 0 outside
            pts = np.asarray(lane.getShape())
            assert len(pts) >= 89  # sampled every 1 degree (a few cut at the junctions)
            assert np.hypot(pts[:, 0], pts[:, 1]) == pytest.approx(radius, abs=2e-3)
            # Counter-clockwise: polar angle grows along the lane, over (almost) a quarter turn.
            theta = np.unwrap(np.arctan2(pts[:, 1], pts[:, 0]))
            assert np.all(np.diff(theta) > 0.0)
            assert theta[-1] - theta[0] == pytest.approx(math.pi / 2.0, abs=0.01)
        assert curve_radii(edge.getLane(1).getShape(), 10) == pytest.approx([98.4], rel=1e-3)


# ---------------------------------------------------------------------------------------------
# resolve_net / netconvert_binary
# ---------------------------------------------------------------------------------------------
def test_resolve_builtin_names() -> None:
    for name in BUILTIN_NETS:
        path = resolve_net(name)
        assert path == NET_DIR / f"{name}.net.xml"
        assert path.is_file()
    assert NET_DIR == Path(__file__).resolve().parent.parent / "sumo_net"


def test_resolve_path_relative_to_cwd(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "sub").mkdir()
    for filename in ("mine.net.xml", "other.xml"):
        target = tmp_path / "sub" / filename
        target.write_bytes((NET_DIR / "straight_1lane.net.xml").read_bytes())
        monkeypatch.chdir(tmp_path)
        assert resolve_net(f"sub/{filename}") == target
        assert resolve_net(Path("sub") / filename) == target


@pytest.mark.parametrize("bad", ["no_such_net", "missing.net.xml", "sumo_net/build.py"])
def test_resolve_errors_name_value_and_builtins(
    bad: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "sumo_net").mkdir()
    (tmp_path / "sumo_net" / "build.py").write_text("# an existing file with the wrong suffix\n")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(NetworkError) as info:
        resolve_net(bad)
    message = str(info.value)
    assert repr(bad) in message
    assert all(name in message for name in BUILTIN_NETS)


def test_resolve_directory_named_like_a_net_is_an_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "dir.net.xml").mkdir()
    monkeypatch.chdir(tmp_path)
    with pytest.raises(NetworkError, match=r"dir\.net\.xml"):
        resolve_net("dir.net.xml")


def test_netconvert_binary_default_is_executable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("SUMO_HOME", raising=False)
    binary = netconvert_binary()
    assert binary.is_file() and os.access(binary, os.X_OK)
    assert binary.name.startswith("netconvert")


def test_netconvert_binary_honours_sumo_home(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    exe = tmp_path / "bin" / ("netconvert.exe" if sys.platform == "win32" else "netconvert")
    exe.parent.mkdir()
    exe.write_text("#!/bin/sh\n")
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    monkeypatch.setenv("SUMO_HOME", str(tmp_path))
    assert netconvert_binary() == exe


# ---------------------------------------------------------------------------------------------
# Generator (the turtle lives in drl_safety.world.road_builder, the networks in build.py)
# ---------------------------------------------------------------------------------------------
def test_arc_and_closure_solver_on_a_hand_computed_loop() -> None:
    b = road_builder
    quarter = b._arc_point(b.Pose(0.0, 0.0, 0.0), 10.0, math.pi / 2.0)
    assert (quarter.x, quarter.y, quarter.heading) == pytest.approx((10.0, 10.0, math.pi / 2.0))
    right = b._arc_point(b.Pose(0.0, 0.0, 0.0), 10.0, -math.pi / 2.0)
    assert (right.x, right.y, right.heading) == pytest.approx((10.0, -10.0, -math.pi / 2.0))
    # Rounded rectangle, corners of radius 10 m: bottom 50 m, right side 30 m -> the open
    # straights (top and left) must be 50 m and 30 m.
    corner = b.Arc(10.0, 90.0)
    loop: list[road_builder.Segment] = [
        b.Straight(50.0),
        corner,
        b.Straight(30.0),
        corner,
        b.Straight(None),
        corner,
        b.Straight(None),
        corner,
    ]
    solved = b.solve_closure(loop, b.Pose(0.0, 0.0, 0.0))
    assert [s.length for s in solved if isinstance(s, b.Straight)] == pytest.approx(
        [50.0, 30.0, 50.0, 30.0]
    )
    tr = b.trace(solved, b.Pose(0.0, 0.0, 0.0))
    b.check_loop(tr, b.Pose(0.0, 0.0, 0.0), 1)
    # Arc sampling: 90 deg of radius 10 m is 15.7 m of arc -> 8 chords of <= 2 m.
    assert corner.n_pieces() == 8
    assert len(tr.points) == 1 + 4 * (1 + 8)


def test_closure_solver_rejects_impossible_loops() -> None:
    b = road_builder
    corner = b.Arc(10.0, 90.0)
    start = b.Pose(0.0, 0.0, 0.0)
    parallel: list[road_builder.Segment] = [
        b.Straight(None),
        corner,
        b.Straight(30.0),
        corner,
        b.Straight(None),
        corner,
        b.Straight(30.0),
        corner,
    ]
    with pytest.raises(ValueError, match="parallel"):
        b.solve_closure(parallel, start)
    # Bottom = open + 80 m, top 50 m: closing needs the open bottom piece to be -30 m.
    negative: list[road_builder.Segment] = [
        b.Straight(None),
        b.Straight(80.0),
        corner,
        b.Straight(30.0),
        corner,
        b.Straight(50.0),
        corner,
        b.Straight(None),
        corner,
    ]
    with pytest.raises(ValueError, match="non-positive"):
        b.solve_closure(negative, start)


def test_generator_reproduces_committed_sources(build_module: ModuleType, tmp_path: Path) -> None:
    for name in BUILTIN_NETS:
        written = build_module.write_sources(name, tmp_path)
        committed = sorted(
            p.name for p in NET_DIR.glob(f"{name}.*.xml") if not p.name.endswith(".net.xml")
        )
        assert sorted(p.name for p in written) == committed
        for path in written:
            assert path.read_bytes() == (NET_DIR / path.name).read_bytes(), path.name


def test_netconvert_output_is_byte_reproducible(build_module: ModuleType, tmp_path: Path) -> None:
    """Rebuilding the small fixtures gives the committed .net.xml exactly (< 1 s)."""
    for name in ("straight_3lane", "circle"):
        net = build_module.build(name, tmp_path)
        assert net.read_bytes() == (NET_DIR / f"{name}.net.xml").read_bytes(), name


def test_lane_width_is_a_property_of_each_network(tmp_path: Path) -> None:
    """A NetSpec's lane width reaches the .edg.xml and netconvert (builtins keep 3.2 m)."""
    b = road_builder
    assert b.DEFAULT_LANE_WIDTH == LANE_WIDTH
    nodes = (b.NodeSpec("a", 0.0, 0.0), b.NodeSpec("b", 200.0, 0.0))
    edge = b.EdgeSpec("s0", "a", "b", ((0.0, 0.0), (200.0, 0.0)), 2, 20.0)
    spec = b.NetSpec("wide", nodes, (edge,), lane_width=3.65)
    header = b.source_header("test")
    assert 'width="3.65"' in b.edges_xml(spec, header)
    b.write_sources(spec, tmp_path, header)
    net_path = b.run_netconvert("wide", tmp_path, lane_width=spec.lane_width, log=None)
    net = sumolib.net.readNet(str(net_path))
    lanes = net.getEdge("s0").getLanes()
    assert [lane.getWidth() for lane in lanes] == pytest.approx([3.65, 3.65])
    assert [lane.getShape()[0][1] for lane in lanes] == pytest.approx([-1.825, 1.825])


def test_build_script_keeps_only_the_networks_and_the_cli(build_module: ModuleType) -> None:
    """The turtle, writers and netconvert call are the package's, imported by build.py."""
    assert build_module.Arc is road_builder.Arc
    assert build_module.run_netconvert is road_builder.run_netconvert
    for name in ("solve_closure", "nodes_xml", "edges_xml", "_strip_timestamp"):
        assert not hasattr(build_module, name), name
    assert build_module.LANE_WIDTH == LANE_WIDTH
