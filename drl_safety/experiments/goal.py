"""The learned driver's goal (issue 10), measured: from every start lane of every road.

One episode per (road, start lane) on an empty road, the policy alone (numpy actor,
:class:`~drl_safety.controllers.ddpg_policy.DDPGPolicy`), from the route's fixed start at
:data:`START_SPEED_MPS`. It ends after ``laps`` laps of a circuit or at the end of an open road
(the whole road), or when the env ends it (off the road, backwards, stalled: a failure), or at a
time limit of ``laps`` laps at half the limit (a failure). Per episode:

- ``completed``       1 if it covered the laps / the whole road without the env ending it;
- ``speed_ratio``     mean over the steps of the speed along the lane over the lane's limit;
- ``over_105_frac``   share of the steps above 105 % of the limit;
- ``mean_offset_m``   mean ``|lane offset|`` from the lane centreline [m];
- ``peak_lat_share``  peak ``|lateral acceleration|`` over the car's steady cornering grip
  (``lateral_accel_limit``, 7.85 m/s^2 for the default car).

A set of episodes (a policy) meets the goal (:data:`GOAL`) when >= 95 % of them are completed,
and, over the completed ones, the mean speed ratio is in [0.85, 1.0], the share above 105 % is
<= 1 %, the mean offset <= 0.3 m and the peak lateral share <= 0.9 (each per episode: every
completed episode must meet them). :func:`episode_score` turns one episode into the number the
trainer's validation selects on.

Command line (``python -m drl_safety.goal``)::

    python -m drl_safety.goal --policy drl_safety/policies/default --workers 2 \\
        --out results/training/goal_default.csv
    python -m drl_safety.goal --policy runs/multi/seed-0/best_policy \\
        --policy runs/multi/seed-1/best_policy --laps 1
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

import pandas as pd
from tabulate import tabulate

START_SPEED_MPS = 5.0
DEFAULT_LAPS = 3
TEST_ROAD_SEEDS = range(20_000, 20_020)
NAMED_ROADS = ("test_circuit", "highway")

#: The goal, item by item: (column, comparison, bound).
GOAL: dict[str, tuple[str, float]] = {
    "completed_frac": (">=", 0.95),
    "speed_ratio_min": (">=", 0.85),
    "speed_ratio_max": ("<=", 1.0),
    "over_105_frac": ("<=", 0.01),
    "mean_offset_m": ("<=", 0.3),
    "peak_lat_share": ("<=", 0.9),
}
EPISODE_COLUMNS = (
    "policy",
    "road",
    "lane",
    "completed",
    "termination",
    "steps",
    "distance_m",
    "speed_ratio",
    "over_105_frac",
    "mean_offset_m",
    "peak_lat_share",
)


def goal_roads(test_seeds: Iterable[int] = TEST_ROAD_SEEDS) -> tuple[str, ...]:
    """The goal's roads: the named test roads and the generated test circuits."""
    return (*NAMED_ROADS, *(f"generated:{s}" for s in test_seeds))


@dataclass
class GoalTally:
    """Sums over one episode's steps."""

    grip: float
    steps: int = 0
    ratio_sum: float = 0.0
    over: int = 0
    offset_sum: float = 0.0
    peak_lat: float = 0.0

    def add(self, speed_limit: float, info: Mapping[str, Any]) -> None:
        ratio = float(info["speed_along_axis_mps"]) / max(speed_limit, 1e-6)
        self.steps += 1
        self.ratio_sum += ratio
        self.over += ratio > 1.05
        self.offset_sum += abs(float(info["lane_offset_m"]))
        self.peak_lat = max(self.peak_lat, abs(float(info["lat_accel_mps2"])))

    def record(self, completed: bool) -> dict[str, float]:
        n = max(self.steps, 1)
        return {
            "completed": int(completed),
            "steps": self.steps,
            "speed_ratio": self.ratio_sum / n,
            "over_105_frac": self.over / n,
            "mean_offset_m": self.offset_sum / n,
            "peak_lat_share": self.peak_lat / self.grip,
        }


#: Tie-breaks of :func:`episode_score` (``[train] validation_tie_break``).
TieBreak = Literal["speed", "margins"]
TIE_BREAKS: tuple[str, ...] = get_args(TieBreak)


def episode_score(rec: Mapping[str, float], tie_break: TieBreak = "speed") -> float:
    """One number per episode, higher is better, for selecting among policies: the number of
    the five per-episode goal items met (completed, speed band, over 105 %, offset, lateral)
    plus a tie-break in [0, 1] (an episode that leaves the road scores only its speed ratio
    times the share of the time limit it lasted).

    ``tie_break`` ``"speed"``: the speed ratio up to 1. ``"margins"``: the mean of that and
    of how far inside the offset and grip items the episode stays, each in [0, 1]:
    ``(0.3 - offset) / 0.3`` and ``(0.9 - peak) / 0.3`` (a peak of 0.6 of the grip or less
    scores 1). Once every item is met, ``"speed"`` separates policies by speed alone, which
    barely differs between good ones; ``"margins"`` prefers the one with room to spare."""
    if tie_break not in TIE_BREAKS:
        raise ValueError(f"tie_break {tie_break!r}: expected one of {', '.join(TIE_BREAKS)}")
    ratio = min(float(rec["speed_ratio"]), 1.0)
    if not rec["completed"]:
        return ratio * float(rec.get("lasted_frac", 1.0))
    items = (
        1.0
        + (0.85 <= rec["speed_ratio"] <= 1.0)
        + (rec["over_105_frac"] <= 0.01)
        + (rec["mean_offset_m"] <= 0.3)
        + (rec["peak_lat_share"] <= 0.9)
    )
    if tie_break == "speed":
        return float(items) + ratio

    def room(value: float, bound: float, scale: float) -> float:
        return min(max((bound - value) / scale, 0.0), 1.0)

    margins = (
        ratio
        + room(float(rec["mean_offset_m"]), 0.3, 0.3)
        + room(float(rec["peak_lat_share"]), 0.9, 0.3)
    ) / 3.0
    return float(items) + margins


def drive(
    env: Any,
    act: Any,
    lane: int,
    *,
    seed: int = 0,
    laps: int = DEFAULT_LAPS,
    max_steps: int | None = None,
    time_limit_completes: bool = False,
) -> dict[str, Any]:
    """One goal episode of ``act(obs) -> action`` in the SUMO env ``env`` from lane ``lane``.

    Ends after ``laps`` laps (circuits) or at the road's end, when the env ends it, or after
    ``max_steps``; returns the :class:`GoalTally` record plus termination and distance. With
    ``time_limit_completes`` (the trainer's short validation episodes) reaching the time limit
    on the road counts as completed; otherwise it is a failure (too slow for the laps).
    """
    from drl_safety.world.vehicle import lateral_accel_limit

    base = env.unwrapped
    obs, info = env.reset(seed=seed, options={"random_start": False, "ego_lane": lane})
    tally = GoalTally(lateral_accel_limit(base.params))
    route = base.route
    limit = max_steps if max_steps is not None else base.config.max_steps
    termination = "time_limit"
    while tally.steps < limit:
        speed_limit = float(obs["speedLimit"][0])
        obs, _, terminated, truncated, info = env.step(act(obs))
        tally.add(speed_limit, info)
        if terminated:
            termination = str(info["termination"])
            break
        if truncated:
            termination = str(info["truncated_reason"])
            break
        if route.closed and info["distance_m"] >= laps * route.length:
            termination = "laps"
            break
    completed = termination in ("laps", "end_of_road") or (
        time_limit_completes and termination == "time_limit"
    )
    rec: dict[str, Any] = tally.record(completed)
    rec["lasted_frac"] = tally.steps / max(limit, 1)
    rec.update(termination=termination, distance_m=float(info["distance_m"]))
    return rec


def goal_max_steps(route_length_m: float, speed_limit_mps: float, laps: int, dt: float) -> int:
    """Steps allowed for ``laps`` laps at half the limit (plus 30 s to get going)."""
    return math.ceil((laps * route_length_m / (0.5 * speed_limit_mps) + 30.0) / dt)


def evaluate_road(task: tuple[str, str, int]) -> list[dict[str, Any]]:
    """Every start lane of one road with one policy: ``(policy folder, road, laps)`` -> rows.

    A module-level function of one picklable task, for :func:`drl_safety.experiments.pools.
    make_pool` workers.
    """
    from drl_safety.controllers.ddpg_policy import DDPGPolicy
    from drl_safety.env.driving_env import SumoDrivingEnv

    policy_dir, road, laps = task
    policy = DDPGPolicy.load(policy_dir)
    env = SumoDrivingEnv(road, ego_speed=START_SPEED_MPS, max_steps=10**7)
    try:
        route = env.route
        first = env.road.edge_lanes[route.edges[0]]
        limit = min(env.road.lanes[i].speed for i in first)
        steps = goal_max_steps(
            route.length, limit, laps if route.closed else 1, env.config.step_length
        )
        rows = []
        for lane in range(len(first)):
            rec = drive(env, policy.act, lane, laps=laps, max_steps=steps)
            rows.append({"policy": policy_dir, "road": road, "lane": lane, **rec})
        return rows
    finally:
        env.close()


def evaluate_policies(
    policies: Sequence[str | Path],
    roads: Sequence[str],
    *,
    laps: int = DEFAULT_LAPS,
    workers: int = 1,
    backend: str = "local",
) -> pd.DataFrame:
    """Every (policy, road, start lane) episode as one row (columns :data:`EPISODE_COLUMNS`)."""
    from drl_safety.experiments.pools import make_pool

    tasks = [(str(p), road, laps) for p in policies for road in roads]
    rows: list[dict[str, Any]] = []
    if workers <= 1:
        for task in tasks:
            rows.extend(evaluate_road(task))
    else:
        with make_pool(backend, workers, evaluate_road) as pool:
            for task, outcome in pool.run(tasks):
                if outcome.status != "ok" or outcome.value is None:
                    raise RuntimeError(
                        f"goal evaluation of {task} {outcome.status}: {outcome.error}"
                    )
                rows.extend(outcome.value)
    frame = pd.DataFrame(rows)
    order = {
        (str(p), r): i for i, (p, r) in enumerate((str(p), r) for p in policies for r in roads)
    }
    frame["_order"] = [order[(p, r)] for p, r in zip(frame["policy"], frame["road"], strict=True)]
    frame = frame.sort_values(["_order", "lane"], kind="stable").drop(columns="_order")
    return frame[list(EPISODE_COLUMNS)].reset_index(drop=True)


def summarise(frame: pd.DataFrame) -> dict[str, Any]:
    """One policy's episodes against :data:`GOAL`: the numbers, ``meets`` and ``fails``."""
    done = frame[frame["completed"] == 1]
    none = done.empty
    numbers = {
        "episodes": len(frame),
        "completed_frac": float(frame["completed"].mean()) if len(frame) else 0.0,
        "speed_ratio_min": math.nan if none else float(done["speed_ratio"].min()),
        "speed_ratio_max": math.nan if none else float(done["speed_ratio"].max()),
        "over_105_frac": math.nan if none else float(done["over_105_frac"].max()),
        "mean_offset_m": math.nan if none else float(done["mean_offset_m"].max()),
        "peak_lat_share": math.nan if none else float(done["peak_lat_share"].max()),
        "speed_ratio_mean": math.nan if none else float(done["speed_ratio"].mean()),
        "mean_offset_mean_m": math.nan if none else float(done["mean_offset_m"].mean()),
    }
    fails = [
        key
        for key, (op, bound) in GOAL.items()
        if not (numbers[key] >= bound if op == ">=" else numbers[key] <= bound)
    ]
    failed_roads = sorted(set(frame.loc[frame["completed"] == 0, "road"]))
    return {**numbers, "meets": not fails, "fails": ",".join(fails), "failed_roads": failed_roads}


def summary_table(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per policy of :func:`summarise` (failed roads as a count)."""
    rows = []
    for policy, part in frame.groupby("policy", sort=False):
        s = summarise(part)
        s["failed_roads"] = len(s["failed_roads"])
        rows.append({"policy": policy, **s})
    return pd.DataFrame(rows)


def print_tables(frame: pd.DataFrame) -> None:
    """Per policy: its per-road table (lanes completed, worst numbers), then the summary."""
    for policy, part in frame.groupby("policy", sort=False):
        per_road = part.groupby("road", sort=False).agg(
            lanes=("lane", "count"),
            completed=("completed", "sum"),
            speed_ratio=("speed_ratio", "mean"),
            over_105=("over_105_frac", "max"),
            offset_m=("mean_offset_m", "max"),
            peak_lat=("peak_lat_share", "max"),
        )
        print(f"\n## {policy}\n")
        print(tabulate(per_road, headers="keys", tablefmt="github", floatfmt=".3f"))
    print("\n## summary\n")
    print(
        tabulate(
            summary_table(frame), headers="keys", tablefmt="github", showindex=False, floatfmt=".3f"
        )
    )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m drl_safety.goal",
        description="Measure policies against issue 10's goal on test_circuit, highway and the "
        "generated test circuits, from every start lane.",
    )
    p.add_argument("--policy", action="append", required=True, help="policy folder (repeatable)")
    p.add_argument(
        "--test-seeds", default="20000-20019", help="generated test circuits (default 20000-20019)"
    )
    p.add_argument("--laps", type=int, default=DEFAULT_LAPS)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--out", type=Path, default=None, help="CSV of every episode")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from drl_safety.errors import DrlSafetyError
    from drl_safety.io import write_frame_atomic
    from drl_safety.world.road_generator import parse_seeds, split_of

    args = build_parser().parse_args(argv)
    try:
        seeds = parse_seeds(args.test_seeds)
        outside = [s for s in seeds if split_of(s) != "test"]
        if outside:
            raise ValueError(f"--test-seeds {args.test_seeds!r}: {outside[0]} is not a test seed")
        frame = evaluate_policies(
            args.policy,
            goal_roads(seeds),
            laps=args.laps,
            workers=args.workers,
            backend=args.backend,
        )
    except (DrlSafetyError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print_tables(frame)
    if args.out is not None:
        write_frame_atomic(frame, args.out)
        print(f"wrote {args.out}")
    return 0


__all__ = ["GOAL", "drive", "episode_score", "evaluate_policies", "goal_roads", "summarise"]
