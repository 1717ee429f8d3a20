"""Helpers shared by the road-network tests (imported by name: pytest puts tests/ on the path)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import sumolib

from drl_safety.world.road_networks import netconvert_binary


def follow_loop(net: sumolib.net.Net, start: str) -> list[str]:
    """Edge ids met by following each edge's only outgoing (normal) edge until back at start."""
    seen = [start]
    edge = net.getEdge(start)
    for _ in range(100):
        outgoing = [e for e in edge.getOutgoing() if e.getFunction() != "internal"]
        assert len(outgoing) == 1, f"{edge.getID()} has outgoing edges {outgoing}"
        edge = outgoing[0]
        if edge.getID() == start:
            return seen
        seen.append(edge.getID())
    raise AssertionError(f"loop from {start} does not close: {seen}")


def build_city(out_dir: Path) -> Path:
    """A small OpenStreetMap-like town built with netconvert: a 3 x 3 grid of two-way streets
    100 m apart (ids ``k#0`` one way and ``-k#0`` the other, as OSM's), its middle row bent so
    lanes meet at angles, two car lanes per direction on the horizontal streets and one on the
    vertical ones, guessed sidewalks (lane 0 of every street) with walking areas at the
    junction corners, traffic lights at the
    four-way junctions, and turnarounds at every junction (netconvert's default)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    pos = {
        (i, j): (100.0 * i, 100.0 * j + (12.0 if j == 1 and i == 1 else 0.0))
        for i in range(3)
        for j in range(3)
    }
    nodes = "".join(f'<node id="n{i}{j}" x="{x}" y="{y}"/>' for (i, j), (x, y) in pos.items())
    edges = []
    k = 1
    for i, j in sorted(pos):
        for di, dj in ((1, 0), (0, 1)):
            if (i + di, j + dj) not in pos:
                continue
            lanes = 2 if dj == 0 else 1
            a, b = f"n{i}{j}", f"n{i + di}{j + dj}"
            edges.append(f'<edge id="{k}#0" from="{a}" to="{b}" numLanes="{lanes}" speed="13.89"/>')
            edges.append(
                f'<edge id="-{k}#0" from="{b}" to="{a}" numLanes="{lanes}" speed="13.89"/>'
            )
            k += 1
    (out_dir / "city.nod.xml").write_text(f"<nodes>{nodes}</nodes>")
    (out_dir / "city.edg.xml").write_text(f"<edges>{''.join(edges)}</edges>")
    net = out_dir / "city.net.xml"
    subprocess.run(
        [
            str(netconvert_binary()),
            "--node-files", "city.nod.xml",
            "--edge-files", "city.edg.xml",
            "--sidewalks.guess", "true",
            "--walkingareas", "true",
            "--tls.guess", "true",
            "--output-file", net.name,
        ],
        cwd=out_dir, check=True, capture_output=True,
    )  # fmt: skip
    return net


def build_crossing(out_dir: Path) -> Path:
    """A four-way crossing of one-lane two-way streets 100 m long (``in`` from the west,
    ``east``, ``south``, ``north`` away from it, ``-x`` the other way) with guessed sidewalks
    and netconvert's default corner radius: the right turn ``in`` -> ``south`` is a junction
    path of radius 5.1 m (as tight as those of the Bologna town centres), tighter than the
    default car can turn (7 m at full lock); the left turn ``in`` -> ``north`` 8 m."""
    out_dir.mkdir(parents=True, exist_ok=True)
    nodes = {"w": (-100, 0), "c": (0, 0), "e": (100, 0), "s": (0, -100), "n": (0, 100)}
    (out_dir / "x.nod.xml").write_text(
        "<nodes>"
        + "".join(f'<node id="{k}" x="{x}" y="{y}"/>' for k, (x, y) in nodes.items())
        + "</nodes>"
    )
    arms = {"in": ("w", "c"), "east": ("c", "e"), "south": ("c", "s"), "north": ("c", "n")}
    edges = "".join(
        f'<edge id="{k}" from="{a}" to="{b}" numLanes="1" speed="13.89"/>'
        f'<edge id="-{k}" from="{b}" to="{a}" numLanes="1" speed="13.89"/>'
        for k, (a, b) in arms.items()
    )
    (out_dir / "x.edg.xml").write_text(f"<edges>{edges}</edges>")
    net = out_dir / "crossing.net.xml"
    subprocess.run(
        [
            str(netconvert_binary()),
            "--node-files", "x.nod.xml",
            "--edge-files", "x.edg.xml",
            "--sidewalks.guess", "true",
            "--walkingareas", "true",
            "--output-file", net.name,
        ],
        cwd=out_dir, check=True, capture_output=True,
    )  # fmt: skip
    return net


def write_trips(
    path: Path, net: Path, *, begin_s: float, count: int, seed: int = 0, spacing_s: float = 2.0
) -> Path:
    """A route file of ``count`` car trips between random edges of ``net`` (SUMO routes them),
    departing every ``spacing_s`` seconds from ``begin_s`` on."""
    import random

    rng = random.Random(seed)
    road_edges = sorted(
        e.getID()
        for e in sumolib.net.readNet(str(net)).getEdges()
        if any(ln.allows("passenger") for ln in e.getLanes())
    )
    trips = []
    for k in range(count):
        a, b = rng.sample(road_edges, 2)
        trips.append(
            f'<trip id="t{k}" depart="{begin_s + spacing_s * k:.1f}" from="{a}" to="{b}" '
            f'departLane="best"/>'
        )
    path.write_text(f"<routes>{''.join(trips)}</routes>")
    return path
