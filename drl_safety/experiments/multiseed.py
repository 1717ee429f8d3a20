"""Independent training seeds, in processes or as Ray tasks (``python -m drl_safety.train --seeds
0-4 --workers 2 [--backend ray]``).

Each seed is one ordinary run of :func:`drl_safety.experiments.training.train` in
``--out/seed-<s>/`` (its own checkpoint, logs, Fig 5 plots and ``best_policy/``), resumed where a
checkpoint is already there, so rerunning the same command after a stop continues every seed.
After training, each seed's best validation policy is measured against the goal on the test
roads (:mod:`drl_safety.experiments.goal`, ``--test-laps`` laps; 0: skipped), in the same worker.

Writes into ``--out``: ``summary.csv`` and ``summary.md`` (per seed: steps, wall-clock, steps/s,
the best validation score and its step, the test results against the goal), ``return_spread.png``
and ``avg_q_spread.png`` (the paper's Figure 5 over all seeds: every seed's smoothed curve, the
median and the min-max band, drawn only where every seed has a value), ``validation_spread.png``
(mean validation score per evaluation, the same way). ``--export`` copies the policy of the
seed with the best validation score (validation roads only: the test results play no part in
the choice).
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tabulate import tabulate

from drl_safety.errors import ConfigError
from drl_safety.io import atomic_path, atomic_write_text, write_frame_atomic

#: Flags of the multi-seed command that a single seed's recorded command does not have.
_MULTI_FLAGS = {
    "--seeds": 1,
    "--workers": 1,
    "--backend": 1,
    "--test-laps": 1,
    "--test-seeds": 1,
    "--export": 1,
}
_PER_SEED_FLAGS = {"--out": 1, "--resume": 0, "--progress": 0, "--no-progress": 0}


def _strip(argv: Sequence[str], flags: Mapping[str, int]) -> list[str]:
    """``argv`` without ``flags`` (name -> number of values; ``--flag=value`` too)."""
    out: list[str] = []
    skip = 0
    for arg in argv:
        if skip:
            skip -= 1
            continue
        name = arg.split("=", 1)[0]
        if name in flags:
            skip = 0 if "=" in arg else flags[name]
            continue
        out.append(arg)
    return out


def seed_options(opts: Any, seed: int) -> Any:
    """The RunOptions of one seed's run (resumed if its checkpoint exists)."""
    from drl_safety.experiments.training import CHECKPOINT_FILE

    out = opts.out / f"seed-{seed}"
    argv = [
        *_strip(opts.argv, {**_MULTI_FLAGS, **_PER_SEED_FLAGS}),
        "--seed",
        str(seed),
        "--out",
        str(out),
        "--no-progress",
    ]
    return dataclasses.replace(
        opts,
        seed=seed,
        out=out,
        resume=(out / CHECKPOINT_FILE).exists(),
        seeds=None,
        export=None,
        progress=False,
        argv=tuple(argv),
    )


def _policy_meta(folder: Path) -> dict[str, Any]:
    spec = json.loads((folder / "policy.json").read_text(encoding="utf-8"))
    return dict(spec.get("training", {}))


def run_seed(opts: Any) -> dict[str, Any]:
    """Train one seed (a picklable RunOptions), then measure its best policy on the test roads.

    Returns its summary row. Module level, for the pools' workers.
    """
    from drl_safety.experiments import goal
    from drl_safety.experiments.training import BEST_POLICY_DIR, EVAL_FILE, train

    status = train(opts)
    final = _policy_meta(opts.out / "policy") if (opts.out / "policy").is_dir() else {}
    best_dir = opts.out / BEST_POLICY_DIR
    best = _policy_meta(best_dir) if best_dir.is_dir() else {}
    wall = float(final.get("wall_s", np.nan))
    steps = int(final.get("env_steps", 0))
    row: dict[str, Any] = {
        "seed": opts.seed,
        "status": status,
        "env_steps": steps,
        "wall_s": round(wall, 1),
        "steps_per_s": round(steps / wall, 1) if wall > 0 else np.nan,
        "best_step": best.get("env_steps"),
        "validation_score": best.get("validation_score", best.get("eval_distance_m")),
    }
    evals = opts.out / EVAL_FILE
    if evals.is_file() and best:
        rows = pd.read_csv(evals)
        if "completed" in rows:
            at = rows[rows["step"].astype(float) == float(best["env_steps"])]
            row["validation_completed"] = f"{int(at['completed'].astype(float).sum())}/{len(at)}"
    if opts.test_laps > 0 and best_dir.is_dir():
        t0 = time.perf_counter()
        frame = _test_goal(opts, best_dir)
        s = goal.summarise(frame)
        row.update(
            test_laps=opts.test_laps,
            test_roads=len(frame["road"].unique()),
            test_completed=f"{int(frame['completed'].sum())}/{len(frame)}",
            test_speed_ratio=round(s["speed_ratio_mean"], 3),
            test_worst_offset_m=round(s["mean_offset_m"], 3),
            test_peak_lat_share=round(s["peak_lat_share"], 3),
            test_worst_over_105=round(s["over_105_frac"], 4),
            test_meets=s["meets"],
            test_fails=s["fails"],
            test_eval_s=round(time.perf_counter() - t0, 1),
        )
    return row


def _test_goal(opts: Any, best_dir: Path) -> pd.DataFrame:
    """The seed's goal evaluation on the test roads: ``test_goal.csv`` when it is newer than
    the best policy and of the same roads and laps, else measured (and written)."""
    from drl_safety.experiments import goal

    path = opts.out / "test_goal.csv"
    roads = goal.goal_roads(opts.test_seeds)
    if path.is_file() and path.stat().st_mtime > (best_dir / "policy.json").stat().st_mtime:
        frame = pd.read_csv(path)
        if list(frame["road"].unique()) == list(roads) and (frame["laps"] == opts.test_laps).all():
            return frame
    frame = goal.evaluate_policies([best_dir], roads, laps=opts.test_laps)
    frame["laps"] = opts.test_laps
    write_frame_atomic(frame, path)
    return frame


def train_seeds(opts: Any) -> int:
    """Run every seed of ``opts.seeds`` on ``opts.workers`` workers; write the summary, the
    spread plots and (``--export``) the best validation policy. Returns 0 if all seeds ran."""
    from drl_safety.experiments.pools import make_pool

    if opts.resume:
        raise ConfigError("--seeds", "--resume", True, "each seed resumes by itself; drop --resume")
    opts.out.mkdir(parents=True, exist_ok=True)
    # seeds still to train first, so that a rerun does not leave a worker idle behind them
    tasks = sorted((seed_options(opts, s) for s in opts.seeds), key=lambda t: t.resume)
    rows: list[dict[str, Any]] = []
    failed = 0
    with make_pool(opts.backend, opts.workers, run_seed) as pool:
        for task, outcome in pool.run(tasks):
            if outcome.status != "ok" or outcome.value is None:
                failed += 1
                rows.append({"seed": task.seed, "status": outcome.status, "error": outcome.error})
                print(f"seed {task.seed}: {outcome.status}: {outcome.error}", flush=True)
                continue
            rows.append(outcome.value)
            print(f"seed {task.seed}: done in {outcome.wall_s:.0f} s: {outcome.value}", flush=True)
    table = pd.DataFrame(rows).sort_values("seed").reset_index(drop=True)
    write_summary(table, opts.out)
    plot_spread([opts.out / f"seed-{s}" for s in opts.seeds], opts.out)
    if opts.export is not None:
        export_best(table, opts.out, opts.export)
    return 1 if failed else 0


def write_summary(table: pd.DataFrame, out: Path) -> None:
    """summary.csv and summary.md (a GitHub table), atomically; printed too."""
    write_frame_atomic(table, out / "summary.csv")
    text = tabulate(table, headers="keys", tablefmt="github", showindex=False, floatfmt=".3g")
    atomic_write_text(out / "summary.md", text + "\n")
    print(text, flush=True)


def export_best(table: pd.DataFrame, out: Path, export: Path) -> int:
    """Copy the best validation policy (highest ``validation_score``) to ``export``."""
    if "validation_score" not in table:
        raise ConfigError("--export", "export", str(export), "no seed has a validation score")
    scores = pd.to_numeric(table["validation_score"], errors="coerce")
    if scores.isna().all():
        raise ConfigError("--export", "export", str(export), "no seed has a validation score")
    seed = int(table["seed"].to_numpy()[int(np.nanargmax(scores.to_numpy(dtype=float)))])
    shutil.copytree(out / f"seed-{seed}" / "best_policy", export, dirs_exist_ok=True)
    print(f"exported seed {seed}'s best validation policy to {export}", flush=True)
    return seed


def _binned(steps: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Mean of ``values`` per bin of ``grid`` (NaN for empty bins)."""
    idx = np.digitize(steps, grid) - 1
    out = np.full(len(grid) - 1, np.nan)
    for i in range(len(grid) - 1):
        sel = values[(idx == i) & np.isfinite(values)]
        if sel.size:
            out[i] = sel.mean()
    return out


def plot_spread(runs: Sequence[Path], out: Path, bins: int = 12) -> None:
    """return_spread.png, avg_q_spread.png, validation_spread.png over the seeds' runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    logs = {
        run.name: pd.read_csv(run / "episodes.csv")
        for run in runs
        if (run / "episodes.csv").is_file()
    }
    logs = {k: v for k, v in logs.items() if len(v)}
    if not logs:
        return
    top = max(float(v["step"].astype(float).max()) for v in logs.values())
    grid = np.linspace(0.0, top, bins + 1)
    centres = 0.5 * (grid[1:] + grid[:-1])
    for column, ylabel, name in (
        ("return", "episode return", "return_spread.png"),
        ("avg_q", "average Q", "avg_q_spread.png"),
    ):
        curves = {
            k: _binned(v["step"].astype(float).to_numpy(), v[column].astype(float).to_numpy(), grid)
            for k, v in logs.items()
        }
        _spread_figure(plt, centres, curves, ylabel, out / name)
    evals = {
        run.name: pd.read_csv(run / "eval.csv") for run in runs if (run / "eval.csv").is_file()
    }
    points: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for k, v in evals.items():
        if len(v) and "score" in v:
            mean = v.astype({"step": float, "score": float}).groupby("step")["score"].mean()
            points[k] = (mean.index.to_numpy(), mean.to_numpy())
    if points:
        steps = sorted({float(s) for x, _ in points.values() for s in x})
        aligned = {
            k: np.interp(steps, x, y, left=np.nan, right=np.nan) for k, (x, y) in points.items()
        }
        _spread_figure(
            plt, np.array(steps), aligned, "mean validation score", out / "validation_spread.png"
        )


def spread_stats(stack: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Min, median and max over the seeds (rows of ``stack``) at each point (column), NaN
    wherever a seed has no value: a median over the seeds that happen to have data there
    (before a seed's first evaluation, after a shorter run's last) would jump with the set of
    seeds, not with training."""
    stack = np.asarray(stack, dtype=float)
    complete = np.isfinite(stack).all(axis=0)
    lo, mid, hi = (np.full(stack.shape[1], np.nan) for _ in range(3))
    if complete.any():
        cols = stack[:, complete]
        lo[complete], mid[complete], hi[complete] = (
            cols.min(axis=0),
            np.median(cols, axis=0),
            cols.max(axis=0),
        )
    return lo, mid, hi


def _spread_figure(
    plt: Any, x: np.ndarray, curves: Mapping[str, np.ndarray], ylabel: str, path: Path
) -> None:
    stack = np.vstack(list(curves.values()))
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, y in curves.items():
        ax.plot(x, y, lw=0.8, alpha=0.6, label=name)
    lo, mid, hi = spread_stats(stack)
    ax.fill_between(x, lo, hi, color="grey", alpha=0.2, label="min-max over seeds")
    ax.plot(x, mid, color="black", lw=1.8, label="median")
    ax.set_xlabel("env steps")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


__all__ = [
    "plot_spread",
    "run_seed",
    "seed_options",
    "spread_stats",
    "train_seeds",
    "write_summary",
]
