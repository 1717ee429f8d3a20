"""Analysis of batch results: summary tables with confidence intervals, plots, weight sweeps.

Rates (collision, off-road) come with 95% Wilson score intervals; the min-TTC and min-gap
distributions are summarised by their median and 10th percentile, taken as empirical quantiles
(``inverted_cdf``: always one of the observed values, so an episode without any opponent, whose
minimum is inf, is counted rather than turned into NaN by interpolation). Only rows with status
``ok`` enter the statistics; the others are counted in ``failed``. Plots are PNGs drawn with
matplotlib's Agg renderer.
"""

from __future__ import annotations

import dataclasses
import io
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from tabulate import tabulate

from drl_safety.controllers import BlendConfig
from drl_safety.experiments.batch import Job, trace_name
from drl_safety.experiments.scenario import Scenario
from drl_safety.io import atomic_path, complete_prefix

#: Two-sided 95% standard normal quantile.
Z95 = 1.959963984540054

#: Controller label prefix of weight-sweep variants of the blend.
SWEEP_PREFIX = "blend["

#: Columns of :func:`summarize`, in order.
SUMMARY_COLUMNS: tuple[str, ...] = (
    "scenario",
    "controller",
    "alpha",
    "beta",
    "gamma",
    "episodes",
    "failed",
    "collision_rate",
    "collision_ci_lo",
    "collision_ci_hi",
    "at_fault_rate",
    "at_fault_ci_lo",
    "at_fault_ci_hi",
    "not_at_fault_rate",
    "not_at_fault_ci_lo",
    "not_at_fault_ci_hi",
    "off_road_rate",
    "off_road_ci_lo",
    "off_road_ci_hi",
    "mean_speed_mps",
    "mean_distance_m",
    "min_ttc_median_s",
    "min_ttc_p10_s",
    "min_gap_median_m",
    "min_gap_p10_m",
    "mean_abs_lane_offset_m",
    "apf_active_frac",
    "shield_active_frac",
    "standstill_s",
    "red_light_entries",
    "red_light_rate",
    "red_light_ci_lo",
    "red_light_ci_hi",
)


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``successes / n`` (default 95%).

    (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n), clipped to [0, 1];
    (nan, nan) when n == 0.
    """
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got successes={successes}, n={n}")
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    z2 = z * z
    centre = p + z2 / (2 * n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    denom = 1 + z2 / n
    lo = 0.0 if successes == 0 else max(0.0, (centre - half) / denom)
    hi = 1.0 if successes == n else min(1.0, (centre + half) / denom)
    return lo, hi


def _quantile(values: pd.Series, q: float) -> float:
    """Empirical quantile (inverted CDF; inf values allowed), nan for no values."""
    x = values.to_numpy(dtype=float)
    if x.size == 0:
        return math.nan
    return float(np.quantile(x, q, method="inverted_cdf"))


def load_results(path: str | Path) -> pd.DataFrame:
    """Read a batch results CSV (see drl_safety.experiments.batch.COLUMNS), read-only.

    Safe while a batch appends to it or after one was killed: a torn last record is ignored,
    and a key present twice keeps its last row (as the batch itself reads the file).
    """
    data = complete_prefix(Path(path).read_bytes())
    frame = pd.read_csv(io.BytesIO(data), dtype={"error": str, "termination": str})
    keys = ["scenario", "controller", "seed"]
    if set(keys) <= set(frame.columns) and frame.duplicated(keys).any():
        frame = frame.drop_duplicates(keys, keep="last").reset_index(drop=True)
    return frame


def fault_flags(ok: pd.DataFrame) -> tuple[pd.Series, pd.Series]:
    """(at fault, not at fault) per episode: a collision with ``ego_at_fault`` 1 or unknown
    (an unattributed collision counts against the ego), and one with ``ego_at_fault`` 0."""
    collided = ok["collision"].astype(bool)
    if "ego_at_fault" not in ok:
        return collided, collided & False
    fault = pd.to_numeric(ok["ego_at_fault"], errors="coerce")
    not_at_fault = collided & (fault == 0)
    return collided & ~not_at_fault, not_at_fault


def _mean(ok: pd.DataFrame, column: str) -> float:
    """Mean of a column over the episodes that have it (NaN if the file has no such column)."""
    return float(pd.to_numeric(ok[column], errors="coerce").mean()) if column in ok else math.nan


def _red_light_columns(ok: pd.DataFrame) -> dict[str, float]:
    """Red-light entries in all (sum) and the rate of episodes with one (Wilson CI); NaN for a
    file without the column (written before signals were counted)."""
    if "red_light_entries" not in ok:
        return {"red_light_entries": math.nan} | dict.fromkeys(
            ("red_light_rate", "red_light_ci_lo", "red_light_ci_hi"), math.nan
        )
    entries = pd.to_numeric(ok["red_light_entries"], errors="coerce").fillna(0)
    return {"red_light_entries": float(entries.sum()), **_rate_columns("red_light", entries > 0)}


def _rate_columns(name: str, flags: pd.Series) -> dict[str, float]:
    """Rate and Wilson CI of a 0/1 column."""
    k, n = int(flags.sum()), int(flags.size)
    lo, hi = wilson_interval(k, n)
    return {
        f"{name}_rate": k / n if n else math.nan,
        f"{name}_ci_lo": lo,
        f"{name}_ci_hi": hi,
    }


def summarize(
    results: pd.DataFrame, by: Sequence[str] = ("scenario", "controller")
) -> pd.DataFrame:
    """One row per group (default scenario x controller) with :data:`SUMMARY_COLUMNS`."""
    rows = []
    for key, group in results.groupby(list(by), sort=False):
        ok = group[group["status"] == "ok"]
        at_fault, not_at_fault = fault_flags(ok)
        keys = dict(zip(by, key if isinstance(key, tuple) else (key,), strict=True))
        rows.append(
            {
                **keys,
                "alpha": group["alpha"].iloc[0],
                "beta": group["beta"].iloc[0],
                "gamma": group["gamma"].iloc[0],
                "episodes": len(ok),
                "failed": len(group) - len(ok),
                **_rate_columns("collision", ok["collision"]),
                **_rate_columns("at_fault", at_fault),
                **_rate_columns("not_at_fault", not_at_fault),
                **_rate_columns("off_road", ok["off_road"]),
                "mean_speed_mps": ok["mean_speed_mps"].mean(),
                "mean_distance_m": ok["distance_m"].mean(),
                "min_ttc_median_s": _quantile(ok["min_ttc_s"], 0.5),
                "min_ttc_p10_s": _quantile(ok["min_ttc_s"], 0.1),
                "min_gap_median_m": _quantile(ok["min_gap_m"], 0.5),
                "min_gap_p10_m": _quantile(ok["min_gap_m"], 0.1),
                "mean_abs_lane_offset_m": ok["mean_abs_lane_offset_m"].mean(),
                "apf_active_frac": _mean(ok, "apf_active_frac"),
                "shield_active_frac": _mean(ok, "shield_active_frac"),
                "standstill_s": _mean(ok, "standstill_s"),
                **_red_light_columns(ok),
            }
        )
    columns = [c for c in SUMMARY_COLUMNS if c not in ("scenario", "controller")]
    return pd.DataFrame(rows, columns=[*by, *columns])


def summary_table(summary: pd.DataFrame) -> str:
    """The summary as a GitHub Markdown table: rates as percentages with their CIs."""
    table = pd.DataFrame(
        {
            "scenario": summary["scenario"],
            "controller": summary["controller"],
            "n": summary["episodes"],
            "failed": summary["failed"],
            "collision % [95% CI]": _pct_column(summary, "collision"),
            "at fault % [95% CI]": _pct_column(summary, "at_fault"),
            "not at fault % [95% CI]": _pct_column(summary, "not_at_fault"),
            "off-road % [95% CI]": _pct_column(summary, "off_road"),
            "speed m/s": summary["mean_speed_mps"].round(2),
            "distance m": summary["mean_distance_m"].round(1),
            "TTC med / p10 s": [
                f"{a:.2f} / {b:.2f}"
                for a, b in zip(summary["min_ttc_median_s"], summary["min_ttc_p10_s"], strict=True)
            ],
            "gap med / p10 m": [
                f"{a:.2f} / {b:.2f}"
                for a, b in zip(summary["min_gap_median_m"], summary["min_gap_p10_m"], strict=True)
            ],
            "lane offset m": summary["mean_abs_lane_offset_m"].round(3),
            "APF active": summary["apf_active_frac"].round(2),
            "shield active": summary["shield_active_frac"].round(2),
            "standstill s": summary["standstill_s"].round(1),
            "red-light entries (episodes %)": [
                "-" if math.isnan(n) else f"{n:.0f} ({100 * r:.1f})"
                for n, r in zip(
                    summary["red_light_entries"], summary["red_light_rate"], strict=True
                )
            ],
        }
    )
    return tabulate(table, headers="keys", tablefmt="github", showindex=False)


def _pct_column(summary: pd.DataFrame, name: str) -> list[str]:
    """The ``name`` rate of every summary row as ``12.5 [5.1, 27.3]``."""
    cols = [f"{name}_rate", f"{name}_ci_lo", f"{name}_ci_hi"]
    return [_pct(r, lo, hi) for r, lo, hi in summary[cols].itertuples(index=False)]


def _pct(rate: float, lo: float, hi: float) -> str:
    """``12.5 [5.1, 27.3]`` (percent), or ``-`` without episodes."""
    if math.isnan(rate):
        return "-"
    return f"{100 * rate:.1f} [{100 * lo:.1f}, {100 * hi:.1f}]"


def _save(fig: Figure, path: Path) -> Path:
    """Save a figure as PNG (matplotlib's Agg renderer; no pyplot, no GUI backend)."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight", format="png")
    return path


def plot_collision_rates(summary: pd.DataFrame, path: Path) -> Path:
    """Grouped bars: collision rate per scenario (groups) and controller (bars), Wilson CIs."""
    scenarios = list(dict.fromkeys(summary["scenario"]))
    controllers = list(dict.fromkeys(summary["controller"]))
    width = 0.8 / max(len(controllers), 1)
    fig = Figure(figsize=(max(6.0, 0.9 * len(scenarios) + 2.0), 4.5))
    ax = fig.subplots()
    x = np.arange(len(scenarios))
    for j, name in enumerate(controllers):
        part = summary[summary["controller"] == name].set_index("scenario").reindex(scenarios)
        rate = part["collision_rate"].to_numpy(float)
        err = np.clip(
            np.vstack([rate - part["collision_ci_lo"], part["collision_ci_hi"] - rate]), 0.0, None
        )
        ax.bar(
            x + (j - (len(controllers) - 1) / 2) * width,
            rate,
            width,
            yerr=err,
            capsize=2,
            color=_colour(j),
            label=name,
        )
    ax.set_xticks(x, scenarios, rotation=35, ha="right")
    ax.set_ylim(0.0, 1.05)
    ax.set_ylabel("collision rate (95% Wilson CI)")
    ax.set_title("Collision rate by scenario and controller")
    ax.legend(title="controller", fontsize="small", loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def pooled_by_controller(results: pd.DataFrame) -> pd.DataFrame:
    """Per controller over all scenarios: collision rate (Wilson CI), mean speed (95% CI)."""
    rows = []
    for name, group in results.groupby("controller", sort=False):
        ok = group[group["status"] == "ok"]
        at_fault, not_at_fault = fault_flags(ok)
        speed = ok["mean_speed_mps"].to_numpy(float)
        half = Z95 * speed.std(ddof=1) / math.sqrt(speed.size) if speed.size > 1 else math.nan
        rows.append(
            {
                "controller": name,
                "alpha": group["alpha"].iloc[0],
                "beta": group["beta"].iloc[0],
                "gamma": group["gamma"].iloc[0],
                "episodes": len(ok),
                **_rate_columns("collision", ok["collision"]),
                **_rate_columns("at_fault", at_fault),
                **_rate_columns("not_at_fault", not_at_fault),
                **_rate_columns("off_road", ok["off_road"]),
                "shield_active_frac": _mean(ok, "shield_active_frac"),
                **_rate_columns(
                    "failure", (ok["collision"].astype(bool) | ok["off_road"].astype(bool))
                ),
                "mean_speed_mps": float(speed.mean()) if speed.size else math.nan,
                "speed_ci_half_mps": half,
            }
        )
    return pd.DataFrame(rows)


#: Point markers of the controllers, cycled (with 20 colours: no two controllers look alike).
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _colour(i: int) -> tuple[float, float, float, float]:
    """The ``i``-th of matplotlib's 20 tab colours, dark shades first."""
    from matplotlib import colormaps

    return tuple(colormaps["tab20"]((2 * i) % 20 + (2 * i) // 20 % 2))  # type: ignore[return-value]


RATE_PANELS = (
    ("at_fault", "at-fault collision rate"),
    ("failure", "collision or off-road rate"),
)


def plot_speed_safety(pooled: pd.DataFrame, path: Path) -> Path:
    """Mean speed vs the at-fault collision rate (RSS responsibility, ``ego_at_fault``), and vs
    the failure (any collision or off-road) rate, per controller (pooled over scenarios), with
    95% CIs."""
    fig = Figure(figsize=(13.0, 4.8))
    axes = fig.subplots(1, 2)
    speed = pooled["mean_speed_mps"].to_numpy(float)
    half = pooled["speed_ci_half_mps"].to_numpy(float)
    for ax, (key, label) in zip(axes, RATE_PANELS, strict=True):
        rate, lo, hi = (pooled[f"{key}_{c}"].to_numpy(float) for c in ("rate", "ci_lo", "ci_hi"))
        for i, name in enumerate(pooled["controller"]):
            ax.errorbar(
                speed[i],
                rate[i],
                xerr=half[i],
                yerr=[[max(rate[i] - lo[i], 0.0)], [max(hi[i] - rate[i], 0.0)]],
                fmt=MARKERS[i % len(MARKERS)],
                color=_colour(i),
                capsize=3,
                label=str(name),
            )
        ax.set_xlabel("mean speed [m/s] (95% CI of the mean)")
        ax.set_ylabel(f"{label} (95% Wilson CI)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[1].legend(
        title="controller", fontsize="small", loc="upper left", bbox_to_anchor=(1.02, 1.0)
    )
    fig.suptitle("Speed-safety trade-off (all scenarios pooled)")
    return _save(fig, path)


# ---------------------------------------------------------------------------------- sweep
def simplex_grid(step: float) -> list[tuple[float, float, float]]:
    """All (alpha, beta, gamma) with alpha + beta + gamma = 1 on a grid of ``step``.

    ``1 / step`` must be an integer (within 1e-9), e.g. 0.25 gives 15 points.
    """
    if not 0.0 < step <= 1.0:
        raise ValueError(f"step must be in (0, 1], got {step}")
    n = round(1.0 / step)
    if abs(n * step - 1.0) > 1e-9:
        raise ValueError(f"1 / step must be an integer, got step = {step}")
    return [(i / n, j / n, (n - i - j) / n) for i in range(n + 1) for j in range(n + 1 - i)]


def sweep_label(weights: tuple[float, float, float]) -> str:
    """Controller label of a sweep point, e.g. ``blend[0.50,0.25,0.25]``."""
    return SWEEP_PREFIX + ",".join(f"{w:.2f}" for w in weights) + "]"


def sweep_variant(scenario: Scenario, weights: tuple[float, float, float]) -> Scenario:
    """The scenario with its blend weights replaced by ``weights`` (alpha, beta, gamma)."""
    alpha, beta, gamma = weights
    blend = BlendConfig(alpha=alpha, beta=beta, gamma=gamma)
    controller = dataclasses.replace(scenario.controller, blend=blend)
    return dataclasses.replace(scenario, controller=controller)


def sweep_jobs(
    scenarios: Sequence[Scenario],
    step: float,
    seeds: Sequence[int],
    *,
    policy_path: Path | None = None,
    traces_dir: Path | None = None,
) -> list[Job]:
    """Batch jobs of the blend at every weight triple of :func:`simplex_grid`."""
    jobs = []
    for scenario in scenarios:
        for weights in simplex_grid(step):
            label = sweep_label(weights)
            variant = sweep_variant(scenario, weights)
            for seed in seeds:
                trace = (
                    None
                    if traces_dir is None
                    else traces_dir / trace_name(scenario.name, label, seed)
                )
                jobs.append(Job(variant, label, "blend", seed, policy_path, trace))
    return jobs


def pareto_mask(collision_rate: np.ndarray, speed: np.ndarray) -> np.ndarray:
    """True for points no other point dominates (collision rate <= and speed >=, one strict)."""
    c = np.asarray(collision_rate, float)
    v = np.asarray(speed, float)
    better_eq = (c[None, :] <= c[:, None]) & (v[None, :] >= v[:, None])
    strict = (c[None, :] < c[:, None]) | (v[None, :] > v[:, None])
    return ~np.any(better_eq & strict, axis=1)


def plot_pareto(pooled: pd.DataFrame, path: Path) -> Path:
    """Sweep points against mean speed with their Pareto fronts and weight labels: at-fault
    collision rate (left) and collision-or-off-road rate (right; weights that leave the road are not
    safe just because they do not collide)."""
    fig = Figure(figsize=(12.0, 5.0))
    axes = fig.subplots(1, 2)
    speed = pooled["mean_speed_mps"].to_numpy(float)
    weights = pooled[["alpha", "beta", "gamma"]].to_numpy(float)
    for ax, (key, label) in zip(axes, RATE_PANELS, strict=True):
        rate = pooled[f"{key}_rate"].to_numpy(float)
        mask = pareto_mask(rate, speed)
        ax.scatter(speed, rate, c="0.6", label="weights")
        order = np.argsort(speed[mask])
        ax.plot(speed[mask][order], rate[mask][order], "o-", c="C3", label="Pareto front")
        for (alpha, beta, gamma), x, y in zip(weights, speed, rate, strict=True):
            ax.annotate(
                f"{alpha:.2f}/{beta:.2f}/{gamma:.2f}",
                (x, y),
                fontsize=6,
                textcoords="offset points",
                xytext=(3, 3),
            )
        ax.set_xlabel("mean speed [m/s]")
        ax.set_ylabel(label)
        ax.set_ylim(-0.02, 1.02)
        ax.legend(fontsize="small")
        ax.grid(alpha=0.3)
    fig.suptitle("Blend weight sweep (labels: alpha/beta/gamma)")
    return _save(fig, path)


#: Standing still longer than this [s] with the lane ahead free counts as a freezing episode.
FREEZE_S = 10.0


def against_baseline(results: pd.DataFrame, baseline: str = "sumo") -> pd.DataFrame:
    """Every other controller against ``baseline`` per scenario (issue 9's measures).

    One row per scenario x controller: collisions and at-fault collisions (counts, and the
    at-fault rate's upper 95 % bound), the baseline's collisions, mean distance as a share of
    the baseline's, the intervention rate (``shield_active_frac``) and freezing episodes: seeds
    where the controller stood still with the lane ahead free for more than :data:`FREEZE_S`
    while the baseline, on the same seed, did not. Crashed episodes are left out on both sides.
    """
    ok = results[results["status"] == "ok"]
    base = ok[ok["controller"] == baseline]
    if base.empty:
        raise ValueError(f"no finished episodes of the baseline {baseline!r} in the results")
    rows = []
    for (scenario, controller), group in ok.groupby(["scenario", "controller"], sort=False):
        ref = base[base["scenario"] == scenario]
        if controller == baseline or ref.empty:
            continue
        at_fault, _ = fault_flags(group)
        stand = _by_seed(group, "standstill_s")
        ref_stand = _by_seed(ref, "standstill_s")
        seeds = stand.index.intersection(ref_stand.index)
        frozen = (stand[seeds] > FREEZE_S) & ~(ref_stand[seeds] > FREEZE_S)
        rows.append(
            {
                "scenario": scenario,
                "controller": controller,
                "episodes": len(group),
                "collisions": int(group["collision"].astype(bool).sum()),
                "baseline_collisions": int(ref["collision"].astype(bool).sum()),
                "at_fault": int(at_fault.sum()),
                "at_fault_ci_hi": wilson_interval(int(at_fault.sum()), len(group))[1],
                "distance_share": group["distance_m"].mean() / ref["distance_m"].mean(),
                "shield_active_frac": _mean(group, "shield_active_frac"),
                "freezing_episodes": int(frozen.sum()),
            }
        )
    return pd.DataFrame(rows)


def _by_seed(episodes: pd.DataFrame, column: str) -> pd.Series:
    """A numeric column indexed by seed (all NaN where the file has no such column)."""
    if column not in episodes:
        return pd.Series(math.nan, index=episodes["seed"].to_numpy())
    return pd.Series(
        pd.to_numeric(episodes[column], errors="coerce").to_numpy(),
        index=episodes["seed"].to_numpy(),
    )


def baseline_table(comparison: pd.DataFrame, controllers: Sequence[str]) -> str:
    """Markdown: per scenario, each of ``controllers`` as collisions (baseline's) / at fault /
    distance share / intervention rate / freezing episodes."""
    cells: dict[str, dict[str, str]] = {}
    for row in comparison[comparison["controller"].isin(controllers)].itertuples():
        share = float(row.shield_active_frac)  # type: ignore[arg-type]
        active = "-" if math.isnan(share) else f"{share:.2f}"
        cells.setdefault(str(row.scenario), {})[str(row.controller)] = (
            f"{row.collisions} ({row.baseline_collisions}) / {row.at_fault} / "
            f"{row.distance_share:.2f} / {active} / {row.freezing_episodes}"
        )
    header = ["scenario", *(f"`{c}`" for c in controllers)]
    body = [[f"`{s}`", *(by.get(c, "") for c in controllers)] for s, by in sorted(cells.items())]
    return tabulate(body, headers=header, tablefmt="github")
