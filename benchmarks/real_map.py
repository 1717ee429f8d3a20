"""A real city network with its real demand: resets, SUMO-driven episodes and env speed.

    python benchmarks/real_map.py NET.net.xml --routes DEMAND.rou.xml [--additional VTYPES.xml]
        [--resets 100] [--episodes 10] [--steps 1000] [--speed-steps 1000] [--repeats 3]
    python benchmarks/real_map.py NET.net.xml --routes DEMAND.rou.xml [--additional VTYPES.xml]
        --controllers tracking+shield,blend+shield,tracking,sumo [--episodes 10] [--steps 1000]

With ``--controllers`` only the controllers' table is printed: each controller drives
``--episodes`` random-start episodes (seeds 0.., the same starts and the same real demand for
every controller) of at most ``--steps`` steps; per controller: how the episodes end (every
termination and truncation reason), red-light entries (and in how many episodes),
collisions with the ego at fault by RSS attribution (``ego_at_fault``) and their kinds,
episodes that left the route (a step outside a junction with ``|trackPos| > 1``: the ego's
centre off its route edge's carriageway), and the mean speed [m/s] (mean over episodes of
each episode's time-averaged speed) with the mean distance driven.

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
from typing import Any

import numpy as np

from drl_safety.controllers import Controller, make_controller
from drl_safety.env.driving_env import SumoDrivingEnv
from drl_safety.experiments.runner import run_episode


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


def _left_route(env: SumoDrivingEnv) -> bool:
    """The ego's centre is off its route edge's carriageway outside a junction."""
    obs, st = env.last_obs, env.state
    assert obs is not None and st is not None
    if abs(float(obs["trackPos"][0])) <= 1.0:
        return False
    return not env.road.lanes[env.lane_ref.locate(st.x, st.y).lane].internal


def _episode(env: SumoDrivingEnv, ctrl: Controller, seed: int) -> dict[str, Any]:
    """One episode's record plus ``left_route`` (:func:`_left_route` at some step)."""
    off = [False]

    def watch() -> None:
        off[0] = off[0] or _left_route(env)

    rec, _ = run_episode(env, ctrl, seed=seed, observer=watch)
    return {**rec, "left_route": off[0]}


def controllers(args: argparse.Namespace) -> None:
    """Each of ``args.controllers`` on the same random starts (module docstring). An episode
    that raises (SUMO lost the ego) is counted as ``error`` and the env is rebuilt."""
    for name in args.controllers.split(","):
        ctrl = make_controller(name)
        driver = "sumo" if getattr(ctrl, "requires_sumo_driver", False) else "python"
        env = make_env(args, random_start=True, ego_driver=driver, max_steps=args.steps)
        ends: collections.Counter[str] = collections.Counter()
        kinds: collections.Counter[str] = collections.Counter()
        recs = []
        try:
            for seed in range(args.episodes):
                try:
                    rec = _episode(env, ctrl, seed)
                except Exception as err:  # count and show every failure
                    print(f"  {name} seed {seed}: error {type(err).__name__}: {err}")
                    ends["error"] += 1
                    env.close()
                    env = make_env(args, random_start=True, ego_driver=driver, max_steps=args.steps)
                    continue
                recs.append(rec)
                ends[rec["termination"] or "?"] += 1
                if rec["collision"]:
                    kinds[f"{rec['collision_kind']}{'*' if rec['ego_at_fault'] else ''}"] += 1
                print(
                    f"  {name} seed {seed}: {rec['termination']} after {rec['steps']} steps, "
                    f"{rec['distance_m']:.0f} m, red entries {rec['red_light_entries']}, "
                    f"left route {rec['left_route']}",
                    flush=True,
                )
        finally:
            env.close()
        red = [r["red_light_entries"] for r in recs]
        print(
            f"{name}: ends {dict(ends)}; red-light entries {sum(red)} (in "
            f"{sum(1 for r in red if r)} episodes); left the route "
            f"{sum(r['left_route'] for r in recs)}; collisions {dict(kinds)} (* ego at fault: "
            f"{sum(int(r['ego_at_fault'] or 0) for r in recs)}); mean speed "
            f"{statistics.mean(r['mean_speed_mps'] for r in recs):.2f} m/s; mean distance "
            f"{statistics.mean(r['distance_m'] for r in recs):.0f} m",
            flush=True,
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
    p.add_argument("--controllers", help="comma-separated names: only the controllers' table")
    args = p.parse_args(argv)
    if args.controllers:
        controllers(args)
        return
    resets(args)
    episodes(args)
    speed(args)


if __name__ == "__main__":
    main()
