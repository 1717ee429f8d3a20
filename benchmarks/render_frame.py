"""Time of one headless video frame (drl_safety.env.render.render_frame) on a signalised grid.

Builds a 6 x 6 grid city with netgenerate (150 m blocks, 2 lanes, traffic lights guessed: 32),
drives the ego 30 steps along a row, then times ``render_frame`` (median of 5 runs of 20
frames) and, for scale, one env step.

    PYTHONPATH=$PWD python benchmarks/render_frame.py
"""

from __future__ import annotations

import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from drl_safety.env.driving_env import SumoDrivingEnv
from drl_safety.env.render import render_frame
from drl_safety.world.sim import sumo_binary

ROUTE = ["A2B2", "B2C2", "C2D2", "D2E2", "E2F2"]


def build_grid(folder: Path) -> Path:
    """The grid net (netgenerate from the same SUMO installation as the sumo binary)."""
    net = folder / "grid.net.xml"
    netgenerate = Path(sumo_binary()).with_name("netgenerate")
    grid = ["--grid", "--grid.number", "6", "--grid.length", "150", "--default.lanenumber", "2"]
    options = ["--tls.guess", "true", "--no-turnarounds", "true", "-o", str(net)]
    subprocess.run([str(netgenerate), *grid, *options], check=True, capture_output=True)
    return net


def per_call(fn, n: int, runs: int = 5) -> float:
    """Median seconds per call of ``fn`` over ``runs`` runs of ``n`` calls."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        times.append((time.perf_counter() - t0) / n)
    return statistics.median(times)


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        env = SumoDrivingEnv(str(build_grid(Path(tmp))), ego_route=ROUTE, ego_speed=8.0)
        env.reset(seed=0)
        action = np.array([0.0, 0.3], np.float32)
        for _ in range(30):
            env.step(action)
        frame = per_call(lambda: render_frame(env), 20)
        step = per_call(lambda: env.step(action), 20)
        env.close()
    print(f"render_frame: {1e3 * frame:.2f} ms per frame (median of 5 x 20)")
    print(f"env.step:     {1e3 * step:.2f} ms per step; frame / step = {frame / step:.1f}")


if __name__ == "__main__":
    main()
