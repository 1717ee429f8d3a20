"""Batch runs on real short SUMO episodes: CSV, resume, determinism, crashes, timeouts, Ray;
the pools on arbitrary task functions; the longest-first schedule."""

from __future__ import annotations

import csv
import dataclasses
import functools
import importlib.util
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from drl_safety.errors import ConfigError
from drl_safety.experiments import batch, pools
from drl_safety.experiments.batch import (
    COLUMNS,
    Job,
    LocalPool,
    ResultsFile,
    Schedule,
    make_jobs,
    run_batch,
    run_job,
)
from drl_safety.experiments.pools import Outcome
from drl_safety.experiments.scenario import load_scenario

SCENARIO = """
name = "tiny"
net = "straight_3lane"
ego_route = ["s0"]
duration_s = 3.0
seeds = 3

[ego]
lane = 1
speed_mps = 12.0
start_pos_m = 50.0

[traffic]
density_veh_per_km_lane = 0.0
count = 6
speed_factor_dev = 0.2

[[events]]
type = "slow_vehicle"
ahead_m = 45.0
speed_mps = 8.0
"""

CONTROLLERS = ["apf+tracking", "tracking"]


@pytest.fixture()
def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(SCENARIO)
    return path


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def without_wall(rows: list[dict[str, str]]) -> list[dict[str, str]]:
    """The rows without the columns that may differ between runs of the same episode: the wall
    time, and the code version (``git describe`` can fail while another git process holds the
    index lock, and then gives the bare package version)."""
    return [{k: v for k, v in r.items() if k not in ("wall_s", "code_version")} for r in rows]


# Episode functions for the failure tests: module level so that spawned workers can import them.
def exit_on_seed_1(job: Job) -> dict:
    """The worker process dies (as in a SUMO segfault) on seed 1; real episodes otherwise."""
    if job.seed == 1:
        os._exit(3)
    return run_job(job)


def raise_on_seed_1(job: Job) -> dict:
    """The episode raises on seed 1; real episodes otherwise."""
    if job.seed == 1:
        raise RuntimeError("boom")
    return run_job(job)


def hang_on_seed_1(job: Job) -> dict:
    """The episode hangs on seed 1; real episodes otherwise."""
    if job.seed == 1:
        time.sleep(120)
    return run_job(job)


def square_or_fail(x: int) -> int:
    """A task function for the generic pool tests: 1 kills its process, 2 raises, 3 hangs."""
    if x == 1:
        os._exit(3)
    if x == 2:
        raise ValueError("two")
    if x == 3:
        time.sleep(120)
    return x * x


def identity(x: int) -> int:
    return x


def check_pool_outcomes(results: list[tuple[int, Outcome]], n: int) -> None:
    """Every task exactly once; 1 crashed (process died), 2 crashed (raised), 3 timed out."""
    by_task = dict(results)
    assert sorted(t for t, _ in results) == list(range(n))
    assert by_task[1].status == "crashed" and "died" in by_task[1].error
    assert by_task[2].status == "crashed" and "ValueError: two" in by_task[2].error
    assert by_task[3].status == "timeout" and "exceeded" in by_task[3].error
    for task in (0, *range(4, n)):
        assert by_task[task] == Outcome("ok", task * task, "", by_task[task].wall_s)


def test_local_pool_runs_any_task_function_and_survives_its_failures() -> None:
    with pools.LocalPool(2, square_or_fail, timeout_s=2.0) as pool:
        pool.wait_ready()
        check_pool_outcomes(list(pool.run(range(7))), 7)
        assert [o.value for _, o in pool.run([5])] == [25]  # the same pool again


def mark_done(folder: Path, x: int) -> int:
    """A task function that leaves a file behind when it is done."""
    (folder / str(x)).touch()
    return x


def test_pools_read_the_tasks_one_at_a_time_as_workers_free_up(tmp_path: Path) -> None:
    taken: list[int] = []

    def tasks():
        for i in range(6):
            finished = len(list(tmp_path.iterdir()))
            assert len(taken) - finished < 2  # a task is taken only when one of 2 workers is free
            taken.append(i)
            yield i

    with pools.LocalPool(2, functools.partial(mark_done, tmp_path)) as pool:
        results = list(pool.run(tasks()))
    assert sorted(t for t, _ in results) == list(range(6))
    assert all(o.value == t for t, o in results)


POOL_OF_A_SLEEPER = """
import time
from drl_safety.experiments.pools import LocalPool

if __name__ == "__main__":
    with LocalPool(1, time.sleep) as pool:
        pool.wait_ready()
        print(pool._workers[0].process.pid, flush=True)
        for _ in pool.run([120.0]):
            pass
"""


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (Linux /proc)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs Linux /proc")
def test_a_local_worker_exits_when_its_parent_is_killed(tmp_path: Path) -> None:
    """SIGKILL the process that owns a pool while its worker runs a 120 s task: the worker
    exits within seconds instead of finishing its task (a run killed that way and restarted
    would otherwise have two processes writing into the same folder)."""
    script = tmp_path / "sleeper.py"
    script.write_text(POOL_OF_A_SLEEPER)
    parent = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, text=True, cwd=tmp_path
    )
    try:
        assert parent.stdout is not None
        worker = int(parent.stdout.readline())
        time.sleep(1.0)  # the task is running
        assert _running(worker)
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait(30)
    deadline = time.monotonic() + 10.0
    while _running(worker) and time.monotonic() < deadline:
        time.sleep(0.1)
    still = _running(worker)
    if still:
        os.kill(worker, signal.SIGKILL)
    assert not still, "the worker outlived its killed parent"


def test_make_pool_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="backend"):
        pools.make_pool("threads", 2, abs)
    with pytest.raises(ValueError, match="ray_address"):
        pools.make_pool("local", 2, abs, ray_address="auto")
    with pytest.raises(ValueError, match="workers"):
        pools.LocalPool(0, abs)
    with pytest.raises(ValueError, match="timeout_s"):
        pools.LocalPool(1, abs, timeout_s=0.0)


def scenario_variant(scenario_file: Path, name: str, duration_s: float):
    return dataclasses.replace(load_scenario(scenario_file), name=name, duration_s=duration_s)


def test_schedule_starts_the_longest_expected_episodes_first(scenario_file: Path) -> None:
    short, long = (scenario_variant(scenario_file, n, d) for n, d in (("a", 10.0), ("b", 30.0)))
    jobs = make_jobs([short, long], ["tracking", "apf"], [0, 1])
    # nothing known yet: by scenario duration, job order within a pair and among equals
    order = [j.key for j in Schedule(jobs)]
    assert order == [
        ("b", "tracking", 0), ("b", "tracking", 1), ("b", "apf", 0), ("b", "apf", 1),
        ("a", "tracking", 0), ("a", "tracking", 1), ("a", "apf", 0), ("a", "apf", 1),
    ]  # fmt: skip
    # earlier rows: a/tracking took 4 s (a crashed row does not count); a/apf has no row of its
    # own, so its scenario's mean counts; b has none: 30 s x (4 s / 10 s of a) = 12 s
    rows = [
        {"scenario": "a", "controller": "tracking", "status": "ok", "wall_s": "4.0"},
        {"scenario": "a", "controller": "tracking", "status": "crashed", "wall_s": "99"},
        {"scenario": "other", "controller": "apf", "status": "ok", "wall_s": "50"},
    ]
    schedule = Schedule(jobs, rows)
    assert schedule.expected_s("a", "tracking") == schedule.expected_s("a", "apf") == 4.0
    assert schedule.expected_s("b", "apf") == pytest.approx(12.0)
    first = next(schedule)
    assert first.key == ("b", "tracking", 0)
    # what this run learns counts at once: b turns out short
    schedule.observe(first, Outcome("ok", {}, "", 0.5))
    assert schedule.expected_s("b", "apf") == 0.5
    rest = [j.key for j in schedule]
    assert [k[:2] for k in rest] == [("a", "tracking")] * 2 + [("a", "apf")] * 2 + [
        ("b", "tracking"), ("b", "apf"), ("b", "apf"),
    ]  # fmt: skip
    assert len(rest) == 7 and len(schedule) == 0


@pytest.mark.sumo
def test_batch_writes_one_row_per_key_and_resumes(scenario_file: Path, tmp_path: Path) -> None:
    scenario = load_scenario(scenario_file)
    jobs = make_jobs([scenario], CONTROLLERS)
    out = tmp_path / "r.csv"
    with LocalPool(2) as pool:
        rows = run_batch(jobs, out, pool, progress=False)
        assert len(rows) == 6
        first = read_rows(out)
        assert list(first[0]) == list(COLUMNS)
        assert [(r["controller"], r["seed"]) for r in first] == [
            (c, str(s)) for c in CONTROLLERS for s in range(3)
        ]
        assert all(r["status"] == "ok" and r["termination"] == "time_limit" for r in first)
        assert {r["steps"] for r in first} == {"30"}
        assert {
            (r["alpha"], r["beta"], r["gamma"]) for r in first if r["controller"] == "tracking"
        } == {("0.0", "0.0", "1.0")}
        assert all(r["sumo_version"] and r["code_version"] for r in first)

        # resume: nothing to do, then delete one row -> only that one runs again
        assert run_batch(jobs, out, pool, progress=False) == []
        kept = [r for r in first if not (r["controller"] == "tracking" and r["seed"] == "1")]
        pd.DataFrame(kept, columns=COLUMNS).to_csv(out, index=False)
        rerun = run_batch(jobs, out, pool, progress=False)
        assert [(r["controller"], r["seed"]) for r in rerun] == [("tracking", 1)]
    again = read_rows(out)
    assert without_wall(again) == without_wall(first)  # same order, no duplicates, same values


@pytest.mark.sumo
def test_same_seed_gives_the_same_rows(scenario_file: Path, tmp_path: Path) -> None:
    jobs = make_jobs([load_scenario(scenario_file)], ["tracking"], [0, 1])
    with LocalPool(1) as pool:
        run_batch(jobs, tmp_path / "a.csv", pool, progress=False)
    with LocalPool(2) as pool:
        run_batch(jobs, tmp_path / "b.csv", pool, progress=False)
    a, b = read_rows(tmp_path / "a.csv"), read_rows(tmp_path / "b.csv")
    assert without_wall(a) == without_wall(b)
    assert a[0]["min_gap_m"] != a[1]["min_gap_m"]  # the traffic differs between seeds


@pytest.mark.sumo
@pytest.mark.parametrize(
    ("episode_fn", "status", "error"),
    [
        (exit_on_seed_1, "crashed", "exit code 3"),
        (raise_on_seed_1, "crashed", "RuntimeError: boom"),
        (hang_on_seed_1, "timeout", "exceeded 3 s"),
    ],
)
def test_failed_episode_becomes_a_row_and_the_batch_goes_on(
    scenario_file: Path, tmp_path: Path, episode_fn, status: str, error: str
) -> None:
    jobs = make_jobs([load_scenario(scenario_file)], ["tracking"], [0, 1, 2, 3])
    out = tmp_path / "r.csv"
    with LocalPool(2, episode_fn, timeout_s=3.0) as pool:
        run_batch(jobs, out, pool, progress=False)
    rows = {int(r["seed"]): r for r in read_rows(out)}
    assert sorted(rows) == [0, 1, 2, 3]
    assert rows[1]["status"] == status and error in rows[1]["error"]
    assert rows[1]["termination"] == status and rows[1]["steps"] == "nan"
    assert rows[1]["gamma"] == "1.0"
    assert all(rows[s]["status"] == "ok" and rows[s]["error"] == "" for s in (0, 2, 3))


@pytest.mark.sumo
def test_cli_with_traces(scenario_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "cli.csv"
    traces = tmp_path / "traces"
    code = batch.main(
        [
            str(scenario_file),
            "--controllers",
            "apf+tracking",
            "--seeds",
            "2",
            "--workers",
            "2",
            "--out",
            str(out),
            "--traces",
            str(traces),
            "--no-progress",
        ]
    )
    assert code == 0
    assert len(read_rows(out)) == 2
    trace = pd.read_csv(traces / "tiny__apf+tracking__1.csv")
    assert len(trace) == 30
    assert {"t_s", "x_m", "speed_mps", "action_steer", "apf_accel", "tracking_steer"} <= set(
        trace.columns
    )
    assert not list(traces.glob(".*.tmp")) and not list(tmp_path.glob(".*.tmp"))


def test_cli_rejects_bad_input_before_running(scenario_file: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "x.csv"
    assert batch.main([str(scenario_file), "--controllers", "warp", "--out", str(out)]) == 2
    assert "warp" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENARIO.replace("duration_s = 3.0", "duration_s = -3.0"))
    assert batch.main([str(bad), "--controllers", "tracking", "--out", str(out)]) == 2
    assert "duration_s = -3.0" in capsys.readouterr().err
    assert not out.exists()


def results_row(seed: int, controller: str = "c", **values: object) -> dict[str, object]:
    return dict.fromkeys(COLUMNS, 1.5) | {"scenario": "s", "controller": controller, "seed": seed}


def test_results_file_appends_one_row_at_a_time(tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    with ResultsFile(out) as results:
        assert not out.exists()  # nothing is created before the first row
        results.add(results_row(0))
        before = out.read_bytes()
        results.add(results_row(1))
        after = out.read_bytes()
    assert after.startswith(before) and after.count(b"\n") == 3  # appended, not rewritten
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]  # and no temporary file
    assert sorted(ResultsFile(out).rows) == [("s", "c", 0), ("s", "c", 1)]


def test_results_file_drops_a_torn_row_and_the_last_duplicate_wins(tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    with ResultsFile(out) as results:
        for seed in (2, 0, 1):
            results.add(results_row(seed))
        results.add(results_row(0) | {"status": "crashed"})  # key 0 twice
    good = out.read_bytes()
    with out.open("ab") as fh:
        fh.write(good.splitlines(keepends=True)[1][:40])  # a row cut mid-write
    with ResultsFile(out) as results:
        assert out.read_bytes() == good  # the torn record is cut off on open
        assert results.rows[("s", "c", 0)]["status"] == "crashed"
        order = {("s", "c", seed): seed for seed in range(3)}
        results.finish(order)  # one rewrite: job order, one row per key
    rows = read_rows(out)
    assert [(r["seed"], r["status"]) for r in rows] == [
        ("0", "crashed"),
        ("1", "1.5"),
        ("2", "1.5"),
    ]


def test_results_file_finish_puts_other_jobs_rows_after_in_file_order(tmp_path: Path) -> None:
    out = tmp_path / "r.csv"
    with ResultsFile(out) as results:
        for seed, controller in ((5, "other"), (1, "c"), (4, "other"), (0, "c")):
            results.add(results_row(seed, controller))
        results.finish({("s", "c", 0): 0, ("s", "c", 1): 1})
        before = out.stat().st_mtime_ns, out.stat().st_ino
        results.finish({("s", "c", 0): 0, ("s", "c", 1): 1})  # already in order: no write
        assert (out.stat().st_mtime_ns, out.stat().st_ino) == before
    keys = [(r["controller"], r["seed"]) for r in read_rows(out)]
    assert keys == [("c", "0"), ("c", "1"), ("other", "5"), ("other", "4")]


def test_results_file_rejects_foreign_csv(tmp_path: Path) -> None:
    out = tmp_path / "other.csv"
    out.write_text("a,b\n1,2\n")
    with pytest.raises(ConfigError, match=r"not a results file of this version.*choose another"):
        ResultsFile(out)
    assert out.read_text() == "a,b\n1,2\n"


@pytest.mark.sumo
def test_killed_batch_resumes_to_the_rows_of_an_uninterrupted_run(
    scenario_file: Path, tmp_path: Path
) -> None:
    def command(out: Path) -> list[str]:
        return [
            sys.executable, "-m", "drl_safety.batch", str(scenario_file),
            "--controllers", ",".join(CONTROLLERS), "--seeds", "4", "--workers", "2",
            "--out", str(out), "--no-progress",
        ]  # fmt: skip

    whole, killed = tmp_path / "whole.csv", tmp_path / "killed.csv"
    subprocess.run(command(whole), check=True, capture_output=True, timeout=120)
    proc = subprocess.Popen(command(killed), start_new_session=True, stdout=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if killed.exists() and killed.read_bytes().count(b"\n") >= 3:  # 2 rows written
                break
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the batch and its workers, at once
        proc.wait(timeout=30)
    partial = read_rows(killed)
    assert 2 <= len(partial) < 8, "the batch was not killed mid-way"
    assert all(None not in r.values() and r["code_version"] for r in partial)
    with killed.open("ab") as fh:  # as if the kill had also cut a row mid-write
        fh.write(whole.read_bytes().splitlines(keepends=True)[-1][:50])
    subprocess.run(command(killed), check=True, capture_output=True, timeout=120)
    assert without_wall(read_rows(killed)) == without_wall(read_rows(whole))
    keys = [(r["scenario"], r["controller"], r["seed"]) for r in read_rows(killed)]
    assert len(keys) == len(set(keys)) == 8


@pytest.mark.sumo
@pytest.mark.ray
@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray is not installed")
def test_ray_pool_survives_failures_and_gives_the_rows_of_the_local_pool(
    scenario_file: Path, tmp_path: Path
) -> None:
    import ray

    # Ray's workers must import this module too (for exit_on_seed_1)
    path = os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")])
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": {"PYTHONPATH": path}},
    )
    try:
        with pools.RayPool(2, square_or_fail, timeout_s=3.0) as generic:  # long-lived actors
            generic.wait_ready()
            check_pool_outcomes(list(generic.run(range(7))), 7)
        jobs = make_jobs([load_scenario(scenario_file)], ["tracking"], [0, 1, 2])
        with batch.RayPool(2, exit_on_seed_1, timeout_s=60.0) as pool:
            run_batch(jobs, tmp_path / "ray.csv", pool, progress=False)
        with LocalPool(1) as pool:
            run_batch(jobs, tmp_path / "local.csv", pool, progress=False)
    finally:
        ray.shutdown()
    ray_rows = {r["seed"]: r for r in read_rows(tmp_path / "ray.csv")}
    local_rows = {r["seed"]: r for r in read_rows(tmp_path / "local.csv")}
    assert ray_rows["1"]["status"] == "crashed"
    for seed in ("0", "2"):
        assert without_wall([ray_rows[seed]]) == without_wall([local_rows[seed]])


def test_only_rows_reruns_the_listed_rows_alone(scenario_file: Path, tmp_path: Path) -> None:
    """--only-rows runs just the (scenario, controller, seed) rows listed in a CSV, and they
    equal the same rows of a full run; a listed row outside the batch, a file without the
    key columns and a missing file are errors before anything runs."""
    full = tmp_path / "full.csv"
    args = [str(scenario_file), "--controllers", "tracking", "--seeds", "3", "--workers", "1"]
    assert batch.main([*args, "--out", str(full), "--no-progress"]) == 0
    listed = tmp_path / "listed.csv"
    pd.DataFrame({"scenario": ["tiny"], "controller": ["tracking"], "seed": [2]}).to_csv(
        listed, index=False
    )
    only = tmp_path / "only.csv"
    assert batch.main([*args, "--out", str(only), "--only-rows", str(listed), "--no-progress"]) == 0
    rows = read_rows(only)
    assert [r["seed"] for r in rows] == ["2"]
    assert without_wall(rows) == without_wall([r for r in read_rows(full) if r["seed"] == "2"])
    outside = tmp_path / "outside.csv"
    pd.DataFrame({"scenario": ["tiny"], "controller": ["tracking"], "seed": [7]}).to_csv(
        outside, index=False
    )
    no_key = tmp_path / "no_key.csv"
    pd.DataFrame({"scenario": ["tiny"], "seed": [1]}).to_csv(no_key, index=False)
    for bad in (outside, no_key, tmp_path / "missing.csv"):
        out = tmp_path / f"x_{bad.stem}.csv"
        assert batch.main([*args, "--out", str(out), "--only-rows", str(bad)]) == 2
        assert not out.exists()


def test_code_version_is_dirty_only_for_changes_that_can_change_a_row(tmp_path: Path) -> None:
    """In a git checkout: clean after the commit; an edited README keeps it clean; an edited
    file under drl_safety/ or scenarios/ makes it "-dirty"; outside git, the bare version."""
    import subprocess

    def git(*args: str) -> None:
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    git("init", "-q")
    git("config", "user.email", "t@example.com")
    git("config", "user.name", "t")
    for rel in ("drl_safety/x.py", "scenarios/s.toml", "README.md"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("a\n")
    git("add", "-A")
    git("commit", "-qm", "c")
    clean = batch.code_version(tmp_path)
    assert "+" in clean and not clean.endswith("-dirty")
    (tmp_path / "README.md").write_text("b\n")
    assert batch.code_version(tmp_path) == clean
    for rel in ("drl_safety/x.py", "scenarios/s.toml"):
        (tmp_path / rel).write_text("b\n")
        assert batch.code_version(tmp_path) == clean + "-dirty"
        (tmp_path / rel).write_text("a\n")
    assert batch.code_version(tmp_path / "nowhere") == batch.__version__
