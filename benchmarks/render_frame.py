"""Time of one headless video frame (drl_safety.env.render.render_frame) on a signalised grid.

Builds the tests' 6 x 6 grid city (tests/signal_helpers.py: netgenerate, 32 traffic lights),
drives the ego 30 steps along a row, then times ``render_frame`` (median of 5 runs of 20
frames) and, for scale, one env step.

    PYTHONPATH=$PWD python benchmarks/render_frame.py
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from drl_safety.env.driving_env import SumoDrivingEnv
from drl_safety.env.render import render_frame

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from signal_helpers import GRID_ROUTE, build_grid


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
        env = SumoDrivingEnv(str(build_grid(Path(tmp))), ego_route=list(GRID_ROUTE), ego_speed=8.0)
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
