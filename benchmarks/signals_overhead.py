"""Cost of the traffic-light reading per env step, side by side in one process.

On the purpose-built signalised crossing of the tests (tests/signal_helpers.py), steps the env
with a constant action and times ``env.step``, alternating runs with the signal read on
(``vehicle.getNextTLS`` once per step) and off (``Sim.has_signals`` forced False, as on a net
without traffic lights); prints the medians and their ratio.

    PYTHONPATH=$PWD python benchmarks/signals_overhead.py [--runs 5] [--steps 400]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from signal_helpers import build_signal_net, crossing_env

from drl_safety.env.driving_env import SumoDrivingEnv


def time_steps(env: SumoDrivingEnv, steps: int, signals: bool) -> float:
    """Seconds per step over ``steps`` steps from a reset."""
    env.reset(seed=0)
    env.sim.has_signals = signals
    action = np.array([0.0, 0.2], np.float32)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(action)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--steps", type=int, default=400)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        net = build_signal_net(Path(tmp))
        env = crossing_env(SumoDrivingEnv, net, max_steps=10**6)
        on, off = [], []
        for _ in range(args.runs):
            on.append(time_steps(env, args.steps, True))
            off.append(time_steps(env, args.steps, False))
        env.close()
    m_on, m_off = statistics.median(on), statistics.median(off)
    print(f"signal read on : {1e6 * m_on:.1f} us/step (median of {args.runs})")
    print(f"signal read off: {1e6 * m_off:.1f} us/step")
    print(f"ratio on/off   : {m_on / m_off:.3f}")


if __name__ == "__main__":
    main()
