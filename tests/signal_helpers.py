"""A purpose-built signalised crossing for the traffic-light tests (imported by name).

:func:`build_signal_net` writes a four-arm crossing (node ``c`` of ``type="traffic_light"``)
with plain XML, runs netconvert from ``sumo.SUMO_HOME`` and writes a SUMO additional file with
a fixed signal programme for the ego's approach (edge ``w_in``, then ``e_out``): red for
``red_s``, green for ``green_s``, amber for ``amber_s``, then red again; the crossing approach
(``n_in``) gets the complement. The link indices come from the net (sumolib), not guessed.
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import sumolib

from drl_safety.world.road_networks import netconvert_binary

EGO_ROUTE = ("w_in", "e_out")
ARM_M = 300.0
#: Along row 2 of :func:`build_grid`'s 6 x 6 grid: four signalised crossings.
GRID_ROUTE = ("A2B2", "B2C2", "C2D2", "D2E2", "E2F2")


@dataclass(frozen=True)
class SignalNet:
    net: Path
    programme: Path  # additional file with the tlLogic (pass as sumo_args ["-a", programme])
    stop_line_x: float  # x of the ego approach's stop line [m] (netconvert shifts the net)
    red_s: float
    green_s: float
    amber_s: float
    start_x: float  # x of the ego approach's start [m]


def build_signal_net(
    out_dir: Path, *, red_s: float = 35.0, green_s: float = 30.0, amber_s: float = 3.0
) -> SignalNet:
    """Build the crossing and its programme in ``out_dir`` (see the module docstring)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    a = ARM_M
    (out_dir / "x.nod.xml").write_text(
        "<nodes>\n"
        f'  <node id="w" x="{-a}" y="0"/>\n  <node id="e" x="{a}" y="0"/>\n'
        f'  <node id="n" x="0" y="{a}"/>\n  <node id="s" x="0" y="{-a}"/>\n'
        '  <node id="c" x="0" y="0" type="traffic_light"/>\n'
        "</nodes>\n"
    )
    edge = '  <edge id="{}" from="{}" to="{}" numLanes="1" speed="13.89"/>\n'
    (out_dir / "x.edg.xml").write_text(
        "<edges>\n"
        + edge.format("w_in", "w", "c")
        + edge.format("e_out", "c", "e")
        + edge.format("n_in", "n", "c")
        + edge.format("s_out", "c", "s")
        + "</edges>\n"
    )
    net = out_dir / "x.net.xml"
    subprocess.run(
        [
            str(netconvert_binary()),
            "--node-files",
            "x.nod.xml",
            "--edge-files",
            "x.edg.xml",
            "--no-turnarounds",
            "true",
            "--output-file",
            net.name,
        ],
        cwd=out_dir,
        check=True,
        capture_output=True,
    )
    sumo_net = sumolib.net.readNet(str(net))
    tls = sumo_net.getTLS("c")
    ego_links = {i for lane_in, _, i in tls.getConnections() if lane_in.getEdge().getID() == "w_in"}
    n_links = max(i for _, _, i in tls.getConnections()) + 1

    def state(ego: str, other: str) -> str:
        return "".join(ego if i in ego_links else other for i in range(n_links))

    phases = [
        (red_s - amber_s, state("r", "G")),
        (amber_s, state("r", "y")),
        (green_s, state("G", "r")),
        (amber_s, state("y", "r")),
        (1000.0, state("r", "G")),
    ]
    programme = out_dir / "x.tll.xml"
    programme.write_text(
        '<additional>\n  <tlLogic id="c" type="static" programID="test" offset="0">\n'
        + "".join(f'    <phase duration="{d}" state="{s}"/>\n' for d, s in phases)
        + "  </tlLogic>\n</additional>\n"
    )
    w_in = sumo_net.getEdge("w_in").getLane(0).getShape()
    return SignalNet(net, programme, float(w_in[-1][0]), red_s, green_s, amber_s, float(w_in[0][0]))


def crossing_env(make: Callable[..., Any], net: SignalNet, **kwargs: Any) -> Any:
    """An env (built by ``make``, e.g. the ``env_factory`` fixture) driving the ego along
    EGO_ROUTE on ``net`` with its programme; ``kwargs`` override ego_speed 10, max_steps 700."""
    options = {"ego_speed": 10.0, "max_steps": 700} | kwargs
    return make(
        str(net.net), ego_route=list(EGO_ROUTE), sumo_args=("-a", str(net.programme)), **options
    )


def build_grid(out_dir: Path) -> Path:
    """A 6 x 6 grid city by netgenerate (150 m blocks, 2 lanes each way, traffic lights guessed
    by netconvert's rules: 32, with SUMO's default programmes)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    net = out_dir / "grid.net.xml"
    netgenerate = netconvert_binary().with_name("netgenerate")
    grid = ["--grid", "--grid.number", "6", "--grid.length", "150", "--default.lanenumber", "2"]
    options = ["--tls.guess", "true", "--no-turnarounds", "true", "-o", str(net)]
    subprocess.run([str(netgenerate), *grid, *options], check=True, capture_output=True)
    return net
