"""Wilson intervals, summaries, plots, the weight sweep grid and the analyze CLI."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from drl_safety import analyze
from drl_safety.experiments import analysis
from drl_safety.experiments.batch import COLUMNS, ResultsFile
from drl_safety.experiments.scenario import load_scenario

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [
        # hand-computed: z = 1.959964, z^2 = 3.841459
        (0, 10, 0.0, 3.841459 / 13.841459),  # hi = z^2 / (n + z^2) = 0.277532
        (10, 10, 10 / 13.841459, 1.0),  # lo = n / (n + z^2) = 0.722468
        (5, 10, 0.236593, 0.763407),  # (0.5 + z^2/20 -+ z sqrt(0.025 + z^2/400)) / 1.3841459
        (1, 20, 0.008880, 0.236131),
    ],
)
def test_wilson_interval_matches_hand_computed_values(k: int, n: int, lo: float, hi: float) -> None:
    got = analysis.wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=2e-6)


def test_wilson_interval_edge_cases() -> None:
    assert all(math.isnan(v) for v in analysis.wilson_interval(0, 0))
    lo, hi = analysis.wilson_interval(50, 100, z=1.0)
    assert lo < 0.5 < hi and hi - lo == pytest.approx(2 * 0.5 / math.sqrt(101), rel=1e-9)
    for bad in ((3, 2), (-1, 5)):
        with pytest.raises(ValueError, match="successes"):
            analysis.wilson_interval(*bad)


def results_frame() -> pd.DataFrame:
    """Two scenarios x two controllers: hand-made rows, one crashed."""
    rows = []
    for scenario in ("a", "b"):
        for controller, weights, collide in (("x", (1.0, 0.0, 0.0), 2), ("y", (0.4, 0.3, 0.3), 0)):
            for seed in range(4):
                rows.append(
                    {
                        "scenario": scenario,
                        "controller": controller,
                        "seed": seed,
                        "alpha": weights[0],
                        "beta": weights[1],
                        "gamma": weights[2],
                        "status": "ok",
                        "termination": "time_limit",
                        "steps": 10,
                        "sim_time_s": 1.0,
                        "distance_m": 10.0 + seed,
                        "mean_speed_mps": 10.0 + seed,
                        "collision": int(seed < collide),
                        "off_road": int(seed == 3),
                        "laps": 0,
                        "min_ttc_s": [math.inf, 1.0, 2.0, 3.0][seed],
                        "min_gap_m": [5.0, 1.0, 2.0, 3.0][seed],
                        "mean_abs_lane_offset_m": 0.1,
                        "max_lat_accel_mps2": 1.0,
                        "max_decel_mps2": 2.0,
                        "apf_active_frac": 0.5,
                        "wall_s": 0.1,
                        "error": "",
                        "sumo_version": "1.28.0",
                        "code_version": "t",
                    }
                )
    rows[0] |= {"status": "crashed", "termination": "crashed", "collision": math.nan}
    return pd.DataFrame(rows, columns=COLUMNS)


def test_summary_counts_rates_and_quantiles() -> None:
    summary = analysis.summarize(results_frame())
    assert list(summary.columns) == list(analysis.SUMMARY_COLUMNS)
    by_key = summary.set_index(["scenario", "controller"])
    ax = by_key.loc[("a", "x"), :]
    assert (ax["episodes"], ax["failed"]) == (3, 1)
    assert ax["collision_rate"] == pytest.approx(1 / 3)  # seeds 1, 2, 3: only seed 1 collides
    assert (ax["collision_ci_lo"], ax["collision_ci_hi"]) == pytest.approx(
        analysis.wilson_interval(1, 3)
    )
    assert ax["off_road_rate"] == pytest.approx(1 / 3)
    assert ax["mean_speed_mps"] == pytest.approx(12.0)
    assert ax["min_ttc_median_s"] == 2.0 and ax["min_ttc_p10_s"] == 1.0
    by = by_key.loc[("b", "x"), :]
    assert by["collision_rate"] == 0.5
    assert by["min_ttc_median_s"] == 2.0  # inverted CDF of {inf, 1, 2, 3}: a sample value
    assert math.isinf(
        analysis.summarize(results_frame()[:1].assign(status="ok"))["min_ttc_median_s"].iloc[0]
    )


def test_summary_table_is_markdown_with_cis() -> None:
    table = analysis.summary_table(analysis.summarize(results_frame()))
    assert table.splitlines()[0].startswith("| scenario")
    assert "33.3 [6.1, 79.2]" in table  # 1 of 3 with its Wilson interval, in percent


def test_pooled_by_controller() -> None:
    pooled = analysis.pooled_by_controller(results_frame()).set_index("controller")
    assert pooled.loc["x", "episodes"] == 7
    assert pooled.loc["x", "collision_rate"] == pytest.approx(3 / 7)
    speeds = np.array([11, 12, 13, 10, 11, 12, 13], dtype=float)
    assert pooled.loc["x", "speed_ci_half_mps"] == pytest.approx(
        analysis.Z95 * speeds.std(ddof=1) / math.sqrt(7)
    )


def test_plots_are_pngs(tmp_path: Path) -> None:
    df = results_frame()
    summary = analysis.summarize(df)
    pooled = analysis.pooled_by_controller(df)
    for path in (
        analysis.plot_collision_rates(summary, tmp_path / "c.png"),
        analysis.plot_speed_safety(pooled, tmp_path / "s.png"),
        analysis.plot_pareto(pooled, tmp_path / "p.png"),
    ):
        assert path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 10_000


def test_simplex_grid() -> None:
    grid = analysis.simplex_grid(0.25)
    assert len(grid) == 15 and len(set(grid)) == 15
    assert all(abs(sum(w) - 1.0) < 1e-12 and min(w) >= 0.0 for w in grid)
    assert (0.5, 0.25, 0.25) in grid and (1.0, 0.0, 0.0) in grid
    assert len(analysis.simplex_grid(1.0)) == 3
    with pytest.raises(ValueError, match="integer"):
        analysis.simplex_grid(0.3)


def test_pareto_mask() -> None:
    collision = np.array([0.1, 0.2, 0.1, 0.0, 0.3])
    speed = np.array([20.0, 25.0, 18.0, 10.0, 24.0])
    assert analysis.pareto_mask(collision, speed).tolist() == [True, True, False, True, False]


def test_sweep_jobs_carry_their_weights(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text('name = "s"\nnet = "straight_3lane"\nduration_s = 2.0\n')
    jobs = analysis.sweep_jobs([load_scenario(path)], 0.5, [0, 1])
    assert len(jobs) == 6 * 2
    job = next(j for j in jobs if j.controller == "blend[0.50,0.00,0.50]")
    assert job.controller_name == "blend"
    blend = job.scenario.controller.blend
    assert (blend.alpha, blend.beta, blend.gamma) == (0.5, 0.0, 0.5)


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A DDPG policy trained for 100 steps: enough to drive the blend's learning part."""
    from drl_safety import train

    root = tmp_path_factory.mktemp("policy")
    code = train.main(
        [
            "--steps",
            "100",
            "--out",
            str(root / "run"),
            "--export",
            str(root / "policy"),
            "--no-progress",
            "--eval-every",
            "0",
        ]
    )
    assert code == 0
    return root / "policy"


@pytest.mark.sumo
def test_sweep_runs_the_blend_grid_through_the_batch(tmp_path: Path, tiny_policy: Path) -> None:
    scenario = tmp_path / "tiny.toml"
    scenario.write_text(
        'name = "tiny"\nnet = "straight_3lane"\nego_route = ["s0"]\nduration_s = 2.0\n'
        "[ego]\nlane = 1\nspeed_mps = 12.0\nstart_pos_m = 50.0\n"
        '[[events]]\ntype = "slow_vehicle"\nahead_m = 20.0\nspeed_mps = 8.0\n'
    )
    csv_path, out = tmp_path / "sweep.csv", tmp_path / "out"
    args = [
        str(csv_path),
        "--sweep",
        str(scenario),
        "--step",
        "0.5",
        "--seeds",
        "2",
        "--workers",
        "2",
        "--policy",
        str(tiny_policy),
        "--no-progress",
        "--out",
        str(out),
    ]
    assert analyze.main(args) == 0
    rows = analysis.load_results(csv_path)
    assert len(rows) == 12 and (rows["status"] == "ok").all()
    assert (rows["alpha"] + rows["beta"] + rows["gamma"]).round(12).eq(1.0).all()
    sweep = pd.read_csv(out / "sweep.csv")
    assert len(sweep) == 6 and sweep["pareto"].any()
    assert (out / "pareto.png").read_bytes()[:8] == PNG_MAGIC
    assert analyze.main(args) == 0  # resumed: nothing left to run
    assert len(analysis.load_results(csv_path)) == 12


def test_analyze_cli_writes_tables_and_plots(tmp_path: Path, capsys) -> None:
    csv_path = tmp_path / "res.csv"
    results = ResultsFile(csv_path)
    df = results_frame()
    df.loc[df["controller"] == "y", "controller"] = analysis.sweep_label((0.4, 0.3, 0.3))
    for row in df.to_dict("records"):
        results.add({str(k): v for k, v in row.items()})
    assert analyze.main([str(csv_path), "--out", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    assert "collision % [95% CI]" in printed
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert names == [
        "collision_rate.png",
        "pareto.png",
        "speed_safety.png",
        "summary.csv",
        "summary.md",
        "sweep.csv",
    ]
    summary = pd.read_csv(tmp_path / "out" / "summary.csv")
    assert len(summary) == 4
    assert analyze.main([str(tmp_path / "missing.csv")]) == 2


def test_load_results_reads_a_file_being_written(tmp_path: Path) -> None:
    """A torn last record (batch killed mid-write) is ignored, a key twice keeps its last row,
    and the file itself is not touched."""
    csv_path = tmp_path / "res.csv"
    with ResultsFile(csv_path) as results:
        for row in results_frame().to_dict("records"):
            results.add({str(k): v for k, v in row.items()})
        results.add({str(k): v for k, v in results_frame().iloc[1].items()} | {"steps": 99})
    data = csv_path.read_bytes() + b"b,y,9,0.4,0.3"  # torn
    csv_path.write_bytes(data)
    rows = analysis.load_results(csv_path)
    assert len(rows) == len(results_frame())
    again = rows.set_index(["scenario", "controller", "seed"]).loc[("a", "x", 1), :]
    assert again["steps"] == 99
    assert csv_path.read_bytes() == data


def test_at_fault_and_not_at_fault_rates_split_the_collisions() -> None:
    rows = pd.DataFrame(
        {
            "collision": [1, 1, 1, 0, 0],
            "ego_at_fault": [1.0, 0.0, float("nan"), float("nan"), float("nan")],
        }
    )
    at_fault, not_at_fault = analysis.fault_flags(rows)
    # an unattributed collision counts against the ego; no collision is neither
    assert at_fault.tolist() == [True, False, True, False, False]
    assert not_at_fault.tolist() == [False, True, False, False, False]


def test_against_baseline_counts_collisions_distance_and_freezing() -> None:
    """Hand-made: on scenario "a", x collides in seeds 0-1 (seed 0 at fault, seed 1 not),
    covers half the baseline's distance and stands 12 s in seed 2, where the baseline stood 0 s,
    and in seed 3, where the baseline stood 11 s too (not freezing: both stood)."""
    rows = []
    for controller in ("sumo", "x+shield"):
        for seed in range(4):
            layered = controller != "sumo"
            rows.append(
                {
                    "scenario": "a",
                    "controller": controller,
                    "seed": seed,
                    "status": "ok",
                    "collision": int(layered and seed < 2),
                    "ego_at_fault": {0: 1.0, 1: 0.0}.get(seed, math.nan) if layered else math.nan,
                    "distance_m": 50.0 if layered else 100.0,
                    "shield_active_frac": 0.25 if layered else math.nan,
                    "standstill_s": ([0.0, 0.0, 12.0, 12.0] if layered else [0, 0, 0, 11.0])[seed],
                }
            )
    comparison = analysis.against_baseline(pd.DataFrame(rows), "sumo")
    assert len(comparison) == 1
    row = comparison.iloc[0]
    assert row["controller"] == "x+shield" and row["episodes"] == 4
    assert (row["collisions"], row["baseline_collisions"], row["at_fault"]) == (2, 0, 1)
    assert row["at_fault_ci_hi"] == pytest.approx(analysis.wilson_interval(1, 4)[1])
    assert row["distance_share"] == pytest.approx(0.5)
    assert row["shield_active_frac"] == pytest.approx(0.25)
    assert row["freezing_episodes"] == 1
    table = analysis.baseline_table(comparison, ["x+shield"])
    assert "| `a` " in table and "2 (0) / 1 / 0.50 / 0.25 / 1" in table
    with pytest.raises(ValueError, match="baseline 'nobody'"):
        analysis.against_baseline(pd.DataFrame(rows), "nobody")
