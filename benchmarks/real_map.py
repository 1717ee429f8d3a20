"""A real city network with its real demand: resets, SUMO-driven episodes and env speed.

    python benchmarks/real_map.py NET.net.xml --routes DEMAND.rou.xml [--additional VTYPES.xml]
        [--resets 100] [--episodes 10] [--steps 1000] [--speed-steps 1000] [--repeats 3]

Printed: how many of ``--resets`` resets with ``random_start`` succeed (and on which lanes);
how ``--episodes`` SUMO-driven (``ego_driver="sumo"``, random starts) episodes of at most
``--steps`` steps end (every termination and truncation reason counted: the goal is only
``time_limit`` and ``end_of_road``); and env steps/s of SUMO-driven steps with the number of
vehicles in the simulation (median of ``--repeats`` runs of ``--speed-steps`` steps each, all
in this process, after 200 warm-up steps).

The networks used for the README figures come from DLR-TS/sumo-scenarios (no licence file:
not committed here), e.g. ``git clone --depth 1 https://github.com/DLR-TS/sumo-scenarios`` and
``bologna/acosta/acosta_buslanes.net.xml --routes bologna/acosta/acosta.rou.xml --additional
bologna/acosta/acosta_vtypes.add.xml``.
"""

from __future__ import annotations

import argparse
import collections
import statistics
import time
from collections.abc import Sequence

import numpy as np

from drl_safety.env.driving_env import SumoDrivingEnv


def make_env(args: argparse.Namespace, **kw: object) -> SumoDrivingEnv:
    extra = ("-a", ",".join(args.additional)) if args.additional else ()
    return SumoDrivingEnv(args.net, route_file=args.routes, sumo_args=extra, **kw)  # type: ignore[arg-type]


def resets(args: argparse.Namespace) -> None:
    env = make_env(args, random_start=True, max_steps=10)
    ok, lanes = 0, collections.Counter()
    try:
        for seed in range(args.resets):
            try:
                _, info = env.reset(seed=seed)
            except Exception as err:  # count and show every failure
                print(f"reset {seed} failed: {err}")
                continue
            ok += 1
            lanes[info["lane_index"]] += 1
    finally:
        env.close()
    print(f"random_start resets: {ok}/{args.resets} succeeded; SUMO lane indices {dict(lanes)}")


def episodes(args: argparse.Namespace) -> None:
    env = make_env(args, random_start=True, ego_driver="sumo", max_steps=args.steps)
    ends: collections.Counter[str] = collections.Counter()
    try:
        for seed in range(args.episodes):
            env.reset(seed=seed)
            done, info = False, {}
            while not done:
                *_, term, trunc, info = env.step(np.zeros(2))
                done = term or trunc
            why = info["termination"] or info["truncated_reason"]
            ends[why] += 1
            if info["termination"]:
                print(f"episode {seed}: {why} at step {info['step']} on {info['edge_id']}")
    finally:
        env.close()
    print(f"sumo-driven episodes ({args.steps} steps at most): {dict(ends)}")


def speed(args: argparse.Namespace) -> None:
    env = make_env(args, ego_driver="sumo", max_steps=10**9)
    rates, counts = [], []
    try:
        env.reset(seed=0)
        for _ in range(200):
            env.step(np.zeros(2))
        for _ in range(args.repeats):
            n_veh = []
            t0 = time.perf_counter()
            for k in range(args.speed_steps):
                env.step(np.zeros(2))
                if k % 50 == 0:
                    n_veh.append(len(env.sim.vehicle_ids()))
            rates.append(args.speed_steps / (time.perf_counter() - t0))
            counts.append(statistics.mean(n_veh))
    finally:
        env.close()
    print(
        f"env steps/s (sumo driver): median {statistics.median(rates):.0f} of "
        f"{[round(r) for r in rates]}, vehicles in the simulation {[round(c) for c in counts]}"
    )


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("net")
    p.add_argument("--routes", required=True)
    p.add_argument("--additional", action="append", default=[])
    p.add_argument("--resets", type=int, default=100)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--speed-steps", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args(argv)
    resets(args)
    episodes(args)
    speed(args)


if __name__ == "__main__":
    main()
