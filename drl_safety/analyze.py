"""``python -m drl_safety.analyze results/NAME.csv [--out DIR] [--sweep SCENARIO...]``.

Summarises a batch results CSV per scenario x controller (collision and off-road rates with 95%
Wilson intervals, speed, distance, min TTC / min gap median and 10th percentile, lane offset),
writes ``summary.csv`` and ``summary.md``, prints the table and draws ``collision_rate.png``
(grouped bars with CIs) and ``speed_safety.png`` (mean speed vs collision rate per controller).

``--sweep SCENARIO...`` first runs the blend at every (alpha, beta, gamma) of a simplex grid
(``--step``, default 0.25) on those scenarios through the batch machinery, into the same CSV
(resumable like any batch), then adds ``sweep.csv`` and ``pareto.png`` (collision rate against
mean speed per weight triple, pooled over scenarios, with the Pareto front). The Pareto outputs
appear whenever the CSV holds sweep rows.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from drl_safety.errors import ConfigError, DrlSafetyError
from drl_safety.experiments import analysis
from drl_safety.experiments.batch import DEFAULT_TIMEOUT_S, make_pool, run_batch
from drl_safety.experiments.scenario import load_scenarios
from drl_safety.io import atomic_write_text, write_frame_atomic

#: The references the others are compared with: SUMO's driver in its own car and in ours.
DEFAULT_BASELINES = ("sumo", "sumo-ego-accel")


def build_parser() -> argparse.ArgumentParser:
    """Command-line parser."""
    p = argparse.ArgumentParser(
        prog="python -m drl_safety.analyze", description="Summarise and plot batch results."
    )
    p.add_argument("results", type=Path, help="results CSV of drl_safety.experiments.batch")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: next to the CSV, named after it)",
    )
    p.add_argument(
        "--sweep",
        nargs="+",
        type=Path,
        default=None,
        metavar="SCENARIO",
        help="run a blend-weight sweep on these scenario files/folders first",
    )
    p.add_argument("--step", type=float, default=0.25, help="sweep grid step on the simplex")
    p.add_argument("--seeds", type=int, default=5, help="sweep: seeds 0..N-1 per point")
    p.add_argument("--workers", type=int, default=2, help="sweep: worker processes")
    p.add_argument(
        "--timeout-s",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        help="sweep: wall-clock limit per episode [s]",
    )
    p.add_argument("--policy", type=Path, default=None, help="sweep: DDPG policy folder")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument(
        "--baseline",
        action="append",
        default=None,
        help="controller the others are compared with per scenario (against_NAME.md/.csv;"
        " skipped when the results have none of its episodes); repeat for several "
        f"(default: {', '.join(DEFAULT_BASELINES)})",
    )
    p.add_argument("--no-progress", action="store_true")
    return p


def run_sweep(args: argparse.Namespace) -> None:
    """Run (or resume) the weight sweep into ``args.results``."""
    try:
        analysis.simplex_grid(args.step)
    except ValueError as err:
        raise ConfigError("analyze", "--step", args.step, str(err)) from None
    if args.seeds < 1:
        raise ConfigError("analyze", "--seeds", args.seeds, "must be >= 1")
    scenarios = load_scenarios(args.sweep)
    jobs = analysis.sweep_jobs(
        scenarios, args.step, list(range(args.seeds)), policy_path=args.policy
    )
    with make_pool(args.backend, args.workers, timeout_s=args.timeout_s) as pool:
        run_batch(jobs, args.results, pool, progress=not args.no_progress)


def analyze(
    results_csv: Path, out: Path, baselines: Sequence[str] = DEFAULT_BASELINES
) -> list[Path]:
    """Write the summary files and plots of ``results_csv`` into ``out``; return their paths."""
    results = analysis.load_results(results_csv)
    summary = analysis.summarize(results)
    table = analysis.summary_table(summary)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "summary.csv", out / "summary.md"]
    write_frame_atomic(summary, written[0])
    atomic_write_text(written[1], f"# Summary of {results_csv.name}\n\n{table}\n")
    print(table)
    written.append(analysis.plot_collision_rates(summary, out / "collision_rate.png"))
    pooled = analysis.pooled_by_controller(results)
    written.append(analysis.plot_speed_safety(pooled, out / "speed_safety.png"))
    for baseline in baselines:
        written += write_baseline(results, out, baseline)
    sweep = pooled[pooled["controller"].str.startswith(analysis.SWEEP_PREFIX)]
    if not sweep.empty:
        sweep = sweep.assign(
            pareto=analysis.pareto_mask(
                sweep["collision_rate"].to_numpy(), sweep["mean_speed_mps"].to_numpy()
            )
        )
        written.append(out / "sweep.csv")
        write_frame_atomic(sweep, written[-1])
        written.append(analysis.plot_pareto(sweep, out / "pareto.png"))
    return written


def write_baseline(results: pd.DataFrame, out: Path, baseline: str) -> list[Path]:
    """``against_BASELINE.csv`` (every controller) and ``.md`` (the safety layers)."""
    if not (results["controller"] == baseline).any():
        return []
    comparison = analysis.against_baseline(results, baseline)
    # the safety layers: the controllers whose intervention rate is measured
    layered = list(comparison.dropna(subset=["shield_active_frac"])["controller"].unique())
    paths = [out / f"against_{baseline}.csv", out / f"against_{baseline}.md"]
    write_frame_atomic(comparison, paths[0])
    legend = (
        f"Per scenario: collisions ({baseline}'s) / at fault / mean distance as a share of"
        f" {baseline}'s / intervention rate / freezing episodes (standing > "
        f"{analysis.FREEZE_S:g} s with the lane ahead free where {baseline} on the same seed"
        " did not)."
    )
    table = analysis.baseline_table(comparison, layered or list(comparison["controller"].unique()))
    atomic_write_text(paths[1], f"# Against `{baseline}`\n\n{legend}\n\n{table}\n")
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    args = build_parser().parse_args(argv)
    out = args.out if args.out is not None else args.results.with_suffix("")
    try:
        if args.sweep is not None:
            run_sweep(args)
        if not args.results.is_file():
            raise ConfigError(str(args.results), "<file>", str(args.results), "no such file")
        written = analyze(args.results, out, args.baseline or DEFAULT_BASELINES)
    except DrlSafetyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
