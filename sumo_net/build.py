"""Generate the builtin SUMO road networks: plain-XML sources, then ``.net.xml`` via netconvert.

Usage (from the repository root)::

    python sumo_net/build.py            # rebuild every network
    python sumo_net/build.py NAME...    # rebuild only the named networks

For each network NAME this writes ``NAME.nod.xml`` and ``NAME.edg.xml`` (plus ``NAME.con.xml``
where lane connections are explicit) next to this file and runs netconvert to produce
``NAME.net.xml``. Generation is deterministic: the same sources come out byte for byte on every
run (``tests/test_road_networks.py`` checks this against the committed files).

This file holds only the builtin network definitions and the command line; the turtle
(straights and arcs, loop closure), the plain-XML writers and the netconvert call live in
:mod:`drl_safety.world.road_builder`, which the procedural road generator
(:mod:`drl_safety.world.road_generator`) uses as well. Every builtin network has lanes of
``LANE_WIDTH`` = 3.2 m.

See ``sumo_net/README.md`` for the networks, their edge ids and default ego routes.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from drl_safety.world import road_builder
from drl_safety.world.road_builder import (
    DEFAULT_LANE_WIDTH,
    Arc,
    ConnectionSpec,
    EdgeSpec,
    NetSpec,
    NodeSpec,
    Pose,
    Segment,
    Straight,
    check_loop,
    closed_loop,
    run_netconvert,
    source_header,
    split_edges,
    trace,
)
from drl_safety.world.road_networks import BUILTIN_NETS

HERE: Path = Path(__file__).resolve().parent
LANE_WIDTH: float = DEFAULT_LANE_WIDTH  # [m] every lane of every builtin network


# ---------------------------------------------------------------------------------------------
# The networks
# ---------------------------------------------------------------------------------------------
TRAIN_SEGMENTS: tuple[Segment, ...] = (
    Straight(300.0),  # start/finish straight, part 1 (heading east)
    Arc(150.0, 90.0),  # T1 left
    Straight(200.0, nodes=(0.5,)),
    Arc(200.0, -30.0),  # T2 right  } S-bend (chicane)
    Arc(200.0, 30.0),  # T3 left    }
    Arc(600.0, 40.0),  # T4 long left sweeper
    Straight(250.0, nodes=(0.5,)),
    Arc(100.0, 50.0),  # T5 left
    Straight(300.0, nodes=(0.5,)),  # back straight (heading west)
    Arc(120.0, 90.0),  # T6 left
    Straight(None, nodes=(0.5,)),  # solved: west side (heading south)
    Arc(250.0, -60.0),  # T7 right
    Arc(80.0, 150.0),  # T8 hairpin left
    Straight(None, nodes=(0.5,)),  # solved: start/finish straight, part 2
)
"""train_circuit turtle, counter-clockwise overall (+360 deg)."""

TEST_SEGMENTS: tuple[Segment, ...] = (
    Straight(300.0, nodes=(0.5,)),  # start straight, part 1 (heading east)
    Arc(75.0, -120.0),  # U1 tight right
    Straight(250.0, nodes=(0.5,)),
    Arc(500.0, 30.0),  # U2 gentle left
    Arc(150.0, -90.0),  # U3 right
    Straight(None, nodes=(0.5,)),  # solved: bottom straight (heading west)
    Arc(120.0, 45.0),  # U4 left   } S-bend
    Arc(100.0, -135.0),  # U5 right }
    Straight(None, nodes=(0.5,)),  # solved: west side (heading north)
    Arc(100.0, -90.0),  # U6 right
    Straight(350.0, nodes=(0.5,)),  # start straight, part 2
)
"""test_circuit turtle, clockwise overall (-360 deg)."""


def train_circuit() -> NetSpec:
    """Training loop: ~3.7 km, 3 lanes, 25 m/s, CCW, radii 80-600 m, two right-handers."""
    return closed_loop(
        "train_circuit",
        TRAIN_SEGMENTS,
        direction=1,
        edge_prefix="tr",
        num_lanes=3,
        speed=CIRCUIT_SPEED,
    )


def test_circuit() -> NetSpec:
    """Evaluation loop (never trained on): ~2.8 km, 3 lanes, 25 m/s, clockwise, radii 75-500 m."""
    return closed_loop(
        "test_circuit",
        TEST_SEGMENTS,
        direction=-1,
        edge_prefix="ts",
        num_lanes=3,
        speed=CIRCUIT_SPEED,
    )


HIGHWAY_SEGMENTS: tuple[Segment, ...] = (
    Straight(400.0),
    Arc(1000.0, 20.0),  # gentle left
    Straight(300.0, nodes=(0.5,)),
    Arc(800.0, -20.0),  # gentle right
    Straight(600.0, nodes=(0.5, 1.0)),  # h2 = second half; node M1 = start of the merge
    Straight(250.0, nodes=(1.0,)),  # hm: 4-lane acceleration section; node M2 = lane drop
    Straight(300.0),
    Arc(1200.0, -15.0),  # gentle right
    Straight(300.0, nodes=(0.5,)),
    Arc(700.0, 15.0),  # gentle left
    Straight(500.0),
)
"""highway main carriageway turtle from (0, 0) heading east; merge straight is hm."""

HIGHWAY_EDGES: tuple[str, ...] = ("h0", "h1", "h2", "hm", "h3", "h4")
"""Main route of the highway, in driving order."""

RAMP_SEGMENTS: tuple[Segment, ...] = (
    Straight(213.0),  # heading 10 deg left of the main road
    Arc(500.0, -10.0),  # turns right to run parallel to the main road
)
"""on-ramp turtle; it ends alongside the main road, at the centre of merge-lane 0."""

HIGHWAY_SPEED: float = 33.33  # [m/s] main carriageway
# [m/s] circuits: 80 km/h, which the tightest curve (R 75 m) admits within the car's grip
CIRCUIT_SPEED = 22.22
RAMP_SPEED: float = 22.22  # [m/s] on-ramp


def _offset_straight(
    shape: tuple[tuple[float, float], ...], right: float
) -> tuple[tuple[float, float], ...]:
    """Shift a straight two-point shape ``right`` metres to its right."""
    if len(shape) != 2:
        raise ValueError(f"expected a straight two-point shape, got {len(shape)} points")
    (x0, y0), (x1, y1) = shape
    length = math.hypot(x1 - x0, y1 - y0)
    nx, ny = (y1 - y0) / length, -(x1 - x0) / length  # right-hand normal
    return ((x0 + right * nx, y0 + right * ny), (x1 + right * nx, y1 + right * ny))


def highway() -> NetSpec:
    """Open 3-lane highway (~3.8 km, 33.33 m/s) with an on-ramp and a lane-drop merge."""
    start = Pose(0.0, 0.0, 0.0)
    tr = trace(HIGHWAY_SEGMENTS, start)
    nodes, edges = split_edges(
        tr,
        closed=False,
        edge_ids=HIGHWAY_EDGES,
        node_ids=["hs", "n1", "n2", "m1", "m2", "n3", "he"],
        num_lanes=3,
        speed=HIGHWAY_SPEED,
        priority=2,
    )
    by_id = {e.id: e for e in edges}
    merge = by_id["hm"]
    # The 4-lane section is centred half a lane to the right of the main carriageway, so its
    # lanes 1-3 line up with main lanes 0-2 and lane 0 is added on the right.
    by_id["hm"] = EdgeSpec(
        "hm",
        merge.from_node,
        merge.to_node,
        _offset_straight(merge.shape, LANE_WIDTH / 2.0),
        4,
        HIGHWAY_SPEED,
        2,
    )
    m1 = next(n for n in nodes if n.id == "m1")
    main_heading = math.atan2(merge.shape[1][1] - m1.y, merge.shape[1][0] - m1.x)
    # Ramp end = centre of merge lane 0 at m1 (2 lanes = 6.4 m right of the main centreline).
    right = 2.0 * LANE_WIDTH
    end = (m1.x + right * math.sin(main_heading), m1.y - right * math.cos(main_heading))
    ramp_turn = sum(math.radians(s.angle_deg) for s in RAMP_SEGMENTS if isinstance(s, Arc))
    probe = trace(RAMP_SEGMENTS, Pose(0.0, 0.0, main_heading - ramp_turn))
    ramp_start = Pose(end[0] - probe.end.x, end[1] - probe.end.y, main_heading - ramp_turn)
    ramp = trace(RAMP_SEGMENTS, ramp_start)
    ramp_shape = (*ramp.points[:-1], end)  # last point: exactly the lane-0 centre at m1
    nodes.append(NodeSpec("rs", ramp_start.x, ramp_start.y))
    ramp_edge = EdgeSpec("r0", "rs", "m1", ramp_shape, 1, RAMP_SPEED, 1)
    nodes = [NodeSpec(n.id, n.x, n.y, "priority" if n.id in ("m1", "m2") else "") for n in nodes]
    connections = (
        *(ConnectionSpec("h2", "hm", i, i + 1) for i in range(3)),
        ConnectionSpec("r0", "hm", 0, 0),
        ConnectionSpec("hm", "h3", 0, 0),
        *(ConnectionSpec("hm", "h3", i + 1, i) for i in range(3)),
    )
    all_edges = (*(by_id[e] for e in HIGHWAY_EDGES), ramp_edge)
    return NetSpec("highway", tuple(nodes), all_edges, connections)


def straight_1lane() -> NetSpec:
    """Fixture: one 1000 m edge "s0" along +x from (0, 0), 1 lane, 13.89 m/s."""
    return _straight("straight_1lane", num_lanes=1, speed=13.89)


def straight_3lane() -> NetSpec:
    """Fixture: one 1000 m edge "s0" along +x from (0, 0), 3 lanes, 25 m/s."""
    return _straight("straight_3lane", num_lanes=3, speed=25.0)


def _straight(name: str, *, num_lanes: int, speed: float) -> NetSpec:
    """A single straight edge "s0" from node "a" (0, 0) to node "b" (1000, 0)."""
    nodes = (NodeSpec("a", 0.0, 0.0), NodeSpec("b", 1000.0, 0.0))
    edge = EdgeSpec("s0", "a", "b", ((0.0, 0.0), (1000.0, 0.0)), num_lanes, speed)
    return NetSpec(name, nodes, (edge,))


def circle() -> NetSpec:
    """Fixture: CCW circle, centre (0, 0), radius 100 m, 2 lanes, 13.89 m/s, edges c0..c3.

    Edge ck runs from polar angle 90k deg to 90(k+1) deg, sampled every 1 deg.
    """
    r = 100.0
    # Start at (100, 0) heading north: polar angle 0, CCW.
    segments = [Arc(r, 90.0, pieces=90, nodes=(1.0,)) for _ in range(3)]
    segments.append(Arc(r, 90.0, pieces=90))
    start = Pose(r, 0.0, math.pi / 2.0)
    tr = trace(segments, start)
    check_loop(tr, start, 1)
    nodes, edges = split_edges(
        tr,
        closed=True,
        edge_ids=[f"c{k}" for k in range(4)],
        node_ids=[f"q{k}" for k in range(4)],
        num_lanes=2,
        speed=13.89,
        junction_length=0.0,  # nodes sit on the arc: keep every shape point on the circle
    )
    # Node positions on the axes, exactly (not 6.1e-15 off).
    exact = [(r, 0.0), (0.0, r), (-r, 0.0), (0.0, -r)]
    nodes = [NodeSpec(n.id, x, y) for n, (x, y) in zip(nodes, exact, strict=True)]
    return NetSpec("circle", tuple(nodes), tuple(edges))


TOWN_OPTIONS: tuple[str, ...] = (
    "--sidewalks.guess",
    "true",
    "--walkingareas",
    "true",
    "--tls.guess",
    "true",
)
"""netconvert's OpenStreetMap-like guesses for the town: sidewalks, walking areas, lights."""


def town() -> NetSpec:
    """A small OpenStreetMap-like town: a 3 x 3 grid of nodes ``nIJ`` 100 m apart, the middle
    one (``n11``) 12 m north so streets meet at angles; two-way streets (ids ``k#0`` one way
    and ``-k#0`` the other, as OpenStreetMap's), two car lanes per direction on the east-west
    streets and one on the north-south ones, 50 km/h; netconvert guesses sidewalks (lane 0 of
    every street), walking areas and traffic lights (``TOWN_OPTIONS``). The junction paths of
    its right turns are tighter than the default car turns (7 m at full lock)."""
    pos = {
        (i, j): (100.0 * i, 100.0 * j + (12.0 if (i, j) == (1, 1) else 0.0))
        for i in range(3)
        for j in range(3)
    }
    nodes = tuple(NodeSpec(f"n{i}{j}", x, y) for (i, j), (x, y) in pos.items())
    edges: list[EdgeSpec] = []
    k = 1
    for i, j in sorted(pos):
        for di, dj in ((1, 0), (0, 1)):
            if (i + di, j + dj) not in pos:
                continue
            a, b = (i, j), (i + di, j + dj)
            lanes = 2 if dj == 0 else 1
            for eid, u, v in ((f"{k}#0", a, b), (f"-{k}#0", b, a)):
                edges.append(
                    EdgeSpec(
                        eid,
                        f"n{u[0]}{u[1]}",
                        f"n{v[0]}{v[1]}",
                        (pos[u], pos[v]),
                        lanes,
                        13.89,
                        spread_type="right",
                    )
                )
            k += 1
    return NetSpec("town", nodes, tuple(edges), netconvert_extra=TOWN_OPTIONS)


NETWORKS: dict[str, Callable[[], NetSpec]] = {
    "train_circuit": train_circuit,
    "test_circuit": test_circuit,
    "highway": highway,
    "straight_1lane": straight_1lane,
    "straight_3lane": straight_3lane,
    "circle": circle,
    "town": town,
}
assert tuple(NETWORKS) == BUILTIN_NETS, (
    "drl_safety.world.road_networks.BUILTIN_NETS out of sync with build.py"
)


# ---------------------------------------------------------------------------------------------
# Writing and building
# ---------------------------------------------------------------------------------------------
HEADER: str = source_header("Generated by sumo_net/build.py; edit that file, not this one.")
"""First comment line of every builtin source file."""


def write_sources(name: str, out_dir: Path) -> list[Path]:
    """Write the plain-XML sources of network ``name`` into ``out_dir``; return their paths."""
    return road_builder.write_sources(NETWORKS[name](), out_dir, HEADER)


def build(name: str, out_dir: Path = HERE) -> Path:
    """Write the sources of network ``name`` and build its ``.net.xml`` in ``out_dir``."""
    spec = NETWORKS[name]()
    road_builder.write_sources(spec, out_dir, HEADER)
    return run_netconvert(name, out_dir, lane_width=spec.lane_width, extra=spec.netconvert_extra)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: rebuild the named networks (default: all) in ``sumo_net/``."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="*", metavar="NAME", help=f"any of {', '.join(NETWORKS)}")
    args = parser.parse_args(argv)
    names = args.names or list(NETWORKS)
    unknown = [n for n in names if n not in NETWORKS]
    if unknown:
        parser.error(f"unknown network(s) {', '.join(unknown)}; known: {', '.join(NETWORKS)}")
    for name in names:
        path = build(name)
        print(f"built {path.relative_to(HERE.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
