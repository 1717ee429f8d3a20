"""Purpose-built nets for the lane-choice tests (imported by name): netconvert from
``sumo.SUMO_HOME`` on plain XML.

- :func:`build_fork`: ``w_in`` (2 lanes, 400 m, 13.89 m/s) into a priority junction ``c``;
  its right lane (0) goes only straight on to ``e_out`` (2 lanes), its left lane (1) goes
  straight on too and is the only one that turns left into ``n_out`` (1 lane, 200 m).
- :func:`build_two_way`: a straight 400 m road, one lane each way (``a`` east, ``b`` west),
  the two carriageways side by side: the rangefinders see room for a lane on the ego's left.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

from drl_safety.world.road_networks import netconvert_binary


def _netconvert(out_dir: Path, nodes: str, edges: str, connections: str | None = None) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "x.nod.xml").write_text(f"<nodes>\n{nodes}</nodes>\n")
    (out_dir / "x.edg.xml").write_text(f"<edges>\n{edges}</edges>\n")
    args = ["--node-files", "x.nod.xml", "--edge-files", "x.edg.xml"]
    if connections is not None:
        (out_dir / "x.con.xml").write_text(f"<connections>\n{connections}</connections>\n")
        args += ["--connection-files", "x.con.xml"]
    net = out_dir / "x.net.xml"
    cmd = [str(netconvert_binary()), *args, "--no-turnarounds", "true", "-o", net.name]
    subprocess.run(cmd, cwd=out_dir, check=True, capture_output=True)
    return net


def build_fork(out_dir: Path, north: tuple[float, float] = (0.0, 200.0)) -> Path:
    """The fork (module docstring); ``n_out`` ends at ``north`` (the junction at the origin)."""
    nodes = (
        '  <node id="w" x="-400" y="0"/>\n  <node id="c" x="0" y="0" type="priority"/>\n'
        f'  <node id="e" x="200" y="0"/>\n  <node id="n" x="{north[0]}" y="{north[1]}"/>\n'
    )
    edge = '  <edge id="{}" from="{}" to="{}" numLanes="{}" speed="13.89"/>\n'
    edges = edge.format("w_in", "w", "c", 2) + edge.format("e_out", "c", "e", 2)
    edges += edge.format("n_out", "c", "n", 1)
    con = '  <connection from="w_in" to="{}" fromLane="{}" toLane="{}"/>\n'
    connections = con.format("e_out", 0, 0) + con.format("e_out", 1, 1) + con.format("n_out", 1, 0)
    return _netconvert(out_dir, nodes, edges, connections)


def build_two_way(out_dir: Path) -> Path:
    """The two-way road (module docstring)."""
    nodes = '  <node id="w" x="0" y="0"/>\n  <node id="e" x="400" y="0"/>\n'
    edges = (
        '  <edge id="a" from="w" to="e" numLanes="1" speed="13.89"/>\n'
        '  <edge id="b" from="e" to="w" numLanes="1" speed="13.89"/>\n'
    )
    return _netconvert(out_dir, nodes, edges)
