"""What SUMO's gradual lane changes (``lane_change_duration_s``, SUMO's ``--lanechange.duration``)
cost per episode: the same scenario and seeds with one-step changes (0) and with the default 3 s,
side by side, alternating, for one controller.

Usage: python benchmarks/lane_change_duration.py [--scenario scenarios/stop_and_go.toml]
       [--controller sumo] [--seeds 3] [--rounds 3]

Each round runs every seed once with 0 and once with 3 s (in alternating order, so that a
change in the machine's load hits both); printed: the median wall time per episode of each,
their ratio, and the steps, which must agree (the same episode length on both sides: the
ratio compares the same work, not a shorter episode).
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time
from pathlib import Path

from drl_safety.controllers import make_controller
from drl_safety.experiments.runner import make_env_for, run_episode
from drl_safety.experiments.scenario import Scenario, load_scenario

ROOT = Path(__file__).resolve().parent.parent


def episode_s(scenario: Scenario, controller: str, seed: int) -> tuple[float, int]:
    """Wall time [s] of one episode (env built and closed inside) and its step count."""
    t0 = time.perf_counter()
    ctl = make_controller(controller)
    env = make_env_for(scenario.for_seed(seed), ctl)
    try:
        record, _ = run_episode(env, ctl, seed=seed)
    finally:
        env.close()
    return time.perf_counter() - t0, int(record["steps"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default=str(ROOT / "scenarios" / "stop_and_go.toml"))
    parser.add_argument("--controller", default="sumo")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    base = load_scenario(Path(args.scenario))
    variants = {
        "one step (0 s)": dataclasses.replace(base, lane_change_duration_s=0.0),
        "gradual (3 s)": dataclasses.replace(base, lane_change_duration_s=3.0),
    }
    times: dict[str, list[float]] = {k: [] for k in variants}
    steps: dict[str, list[int]] = {k: [] for k in variants}
    for r in range(args.rounds):
        for seed in range(args.seeds):
            order = list(variants) if (r + seed) % 2 == 0 else list(reversed(variants))
            for name in order:
                wall, n = episode_s(variants[name], args.controller, seed)
                times[name].append(wall)
                steps[name].append(n)
    print(f"{base.name}, {args.controller}, seeds 0-{args.seeds - 1}, {args.rounds} rounds")
    for name in variants:
        print(
            f"  {name:15s} median {statistics.median(times[name]):6.2f} s per episode, "
            f"{sum(steps[name]) // args.rounds} steps per round"
        )
    one, gradual = (statistics.median(times[k]) for k in variants)
    print(f"  ratio gradual / one step: {gradual / one:.2f}")


if __name__ == "__main__":
    main()
