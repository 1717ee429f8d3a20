"""Batch evaluation: scenarios x controllers x seeds, one episode at a time per worker process.

``python -m drl_safety.batch SCENARIO_OR_FOLDER... --controllers apf+tracking,blend --seeds 20
--workers 2 --out results/NAME.csv`` validates every scenario (and builds every controller once)
before any simulation, then runs the missing (scenario, controller, seed) episodes.

Robustness: libsumo allows one simulation per process and a SUMO crash takes its process down,
so episodes run on the long-lived worker processes of a pool (:mod:`drl_safety.experiments.pools`:
``multiprocessing`` spawn workers locally, one Ray actor per worker with ``--backend ray``) that
each run episodes one after another, a fresh simulation per episode, and are replaced when they
die, raise or exceed ``--timeout-s``. Such an episode becomes a row with status ``crashed`` or
``timeout`` and the error; the batch goes on.

Scheduling (:class:`Schedule`): the longest expected episodes start first (from the scenario's
duration and the wall time of earlier rows of the same scenario and controller), so that the
workers finish together; the final file is in job order all the same.

Output: one row per (scenario, controller, seed) with the columns :data:`COLUMNS`. Every
finished episode appends its row to the CSV with one ``write`` + ``fsync``
(:class:`drl_safety.io.AppendCsv`, O(row) per row), so a kill at any instant leaves each row
complete or absent; a torn last record is dropped when the file is next opened, and rerunning
the same command runs only the missing keys (no duplicates). When every job is done the file is
rewritten once, atomically, in job order. Same seed, same row (except ``wall_s``).

Videos: ``--video-dir D --video-rows 'scenario=city,seed=3;controller=tracking+shield'``
records the episodes of the selected rows headless (:class:`drl_safety.env.render.EpisodeRecorder`)
to ``D/<scenario>__<controller>__<seed>.gif`` (``--video-format mp4``). A selection is
``;``-separated selectors, each ``,``-separated ``key=value`` pairs over ``scenario``,
``controller`` and ``seed`` that must all hold (``all``: every row); a row is selected when any
selector holds. A selected row already in ``--out`` whose video is missing runs again (same
seed, same row), so videos can be made from a finished batch.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import math
import os
import subprocess
import sys
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from tqdm import tqdm

from drl_safety import __version__
from drl_safety.controllers import CONTROLLER_NAMES, controller_weights
from drl_safety.errors import ConfigError, DrlSafetyError
from drl_safety.experiments import pools
from drl_safety.experiments.metrics import METRIC_FIELDS
from drl_safety.experiments.pools import Outcome, Pool
from drl_safety.experiments.runner import make_controller_for, make_env_for, run_episode
from drl_safety.experiments.scenario import Scenario, load_scenarios
from drl_safety.io import AppendCsv, format_value, write_frame_atomic
from drl_safety.paths import REPO_ROOT

__all__ = [
    "COLUMNS",
    "DEFAULT_TIMEOUT_S",
    "Job",
    "LocalPool",
    "Outcome",
    "Pool",
    "RayPool",
    "ResultsFile",
    "Schedule",
    "make_jobs",
    "make_pool",
    "run_batch",
    "run_job",
]

#: Columns of the results CSV, in order.
COLUMNS: tuple[str, ...] = (
    "scenario",
    "controller",
    "seed",
    "alpha",
    "beta",
    "gamma",
    "status",
    *METRIC_FIELDS,
    "wall_s",
    "error",
    "sumo_version",
    "code_version",
)

#: Default per-episode wall-clock limit [s].
DEFAULT_TIMEOUT_S = 600.0

Key = tuple[str, str, int]


@dataclass(frozen=True)
class Job:
    """One episode to run.

    controller: the label in the CSV; controller_name: the registry name it is built from (they
    differ for sweep variants such as ``blend[0.50,0.25,0.25]``, whose weights are in the
    scenario's ``controller`` config). trace_path: where to write the per-step trace, or None.
    """

    scenario: Scenario
    controller: str
    controller_name: str
    seed: int
    policy_path: Path | None = None
    trace_path: Path | None = None
    video_path: Path | None = None

    @property
    def key(self) -> Key:
        """(scenario name, controller label, seed): the row's identity."""
        return (self.scenario.name, self.controller, self.seed)


#: Runs one job in a worker and returns its metrics record (keys METRIC_FIELDS).
EpisodeFn = Callable[[Job], dict[str, Any]]


def run_job(job: Job) -> dict[str, Any]:
    """Run one job's episode in this process (the default :data:`EpisodeFn`).

    Builds the controller and env from the scenario as drawn for the job's seed (randomised
    scenarios, :meth:`Scenario.for_seed`), runs the episode, closes the env and writes the trace
    (atomically) if the job asks for one.
    """
    scenario = job.scenario.for_seed(job.seed)
    controller = make_controller_for(scenario, job.controller_name, job.policy_path)
    env = make_env_for(scenario, controller)
    recorder = None
    if job.video_path is not None:
        from drl_safety.env.render import EpisodeRecorder

        recorder = EpisodeRecorder(caption=f"{job.controller} {scenario.name} seed {job.seed}")
    try:
        record, trace = run_episode(
            env,
            controller,
            seed=job.seed,
            trace=job.trace_path is not None,
            observer=None if recorder is None else partial(recorder.capture, env),
        )
    finally:
        env.close()
    if trace is not None and job.trace_path is not None:
        write_frame_atomic(trace, job.trace_path)
    if recorder is not None and job.video_path is not None:
        recorder.save(job.video_path, fps=1.0 / scenario.step_length_s)
    return record


# ---------------------------------------------------------------------------------- files
class ResultsFile:
    """The results CSV, append-only (:class:`drl_safety.io.AppendCsv`): rows by key.

    Opening loads the complete rows (a torn last record, left by a kill mid-write, is dropped;
    if a key occurs twice the last row wins) but creates nothing: the file appears with the first
    :meth:`add`. :meth:`add` appends one row (O(row), fsynced). :meth:`finish` rewrites the file
    once, atomically, in job order, if it is not already in that order (or holds duplicates).
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.rows: dict[Key, dict[str, str]] = {}
        self._file: AppendCsv | None = None
        if self.path.exists():
            self._open()
            assert self._file is not None
            for number, row in enumerate(self._file.rows, start=2):
                key = self._key(row, number)
                self.rows.pop(key, None)  # a key twice: the last row wins, at its position
                self.rows[key] = row

    def _open(self) -> None:
        self._file = AppendCsv(
            self.path,
            COLUMNS,
            kind="results file of this version",
            hint="; choose another --out",
        )

    def _key(self, row: Mapping[str, str], number: int) -> Key:
        try:
            return (row["scenario"], row["controller"], int(row["seed"]))
        except (TypeError, ValueError):
            raise ConfigError(
                str(self.path), f"record {number}.seed", row.get("seed"), "not an integer"
            ) from None

    def add(self, row: Mapping[str, Any]) -> None:
        """Append a row (a row of a key already present replaces it: the last one wins)."""
        if self._file is None:
            self._open()
            assert self._file is not None
        key_text = {c: format_value(row.get(c)) for c in ("scenario", "controller", "seed")}
        key = self._key(key_text, len(self._file.rows) + 2)  # checked before anything is written
        text = self._file.append(row)
        self.rows.pop(key, None)
        self.rows[key] = text

    def ordered(self, order: Mapping[Key, int]) -> list[dict[str, str]]:
        """The rows sorted by ``order`` (job index), rows of other keys after them in the order
        of the file (one row per key)."""
        ranked = sorted(
            enumerate(self.rows.items()), key=lambda ir: (order.get(ir[1][0], len(order)), ir[0])
        )
        return [row for _, (_, row) in ranked]

    def finish(self, order: Mapping[Key, int]) -> None:
        """Rewrite the file atomically in :meth:`ordered` order unless it is already so."""
        if self._file is None:
            return
        rows = self.ordered(order)
        if rows != self._file.rows:
            self._file.rewrite(rows)
            self.rows = {self._key(r, i): r for i, r in enumerate(rows, start=2)}

    def close(self) -> None:
        """Close the file."""
        if self._file is not None:
            self._file.close()

    def __enter__(self) -> ResultsFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


#: The paths whose changes can change a results row (``code_version``'s "-dirty"): the code,
#: the shipped policies, the scenarios, the networks and the dependencies; not the README, the
#: results, the tests or the benchmarks.
RESULT_PATHS = ("drl_safety", "scenarios", "sumo_net", "pyproject.toml")


def code_version(root: Path = REPO_ROOT) -> str:
    """Package version, plus ``git describe --tags --always`` of the checkout if available and
    "-dirty" where a tracked file under :data:`RESULT_PATHS` has uncommitted changes (an edit
    of the README while a batch runs leaves its rows' version clean)."""
    try:
        described = subprocess.run(
            ["git", "-C", str(root), "describe", "--tags", "--always"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        changed = subprocess.run(
            [
                "git",
                "-C",
                str(root),
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                *RESULT_PATHS,
            ],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return __version__
    if not described:
        return __version__
    return f"{__version__}+{described}" + ("-dirty" if changed else "")


def sumo_version() -> str:
    """SUMO's version (from libsumo, via drl_safety.world.sim)."""
    from drl_safety.world.sim import sumo_version as version

    return version()


# ---------------------------------------------------------------------------------- pools
class LocalPool(pools.LocalPool[Job, dict[str, Any]]):
    """:class:`drl_safety.experiments.pools.LocalPool` running episodes (``episode_fn``, by
    default :func:`run_job`) with the batch's default timeout."""

    def __init__(
        self,
        workers: int,
        episode_fn: EpisodeFn = run_job,
        timeout_s: float | None = DEFAULT_TIMEOUT_S,
    ) -> None:
        super().__init__(workers, episode_fn, timeout_s)


class RayPool(pools.RayPool[Job, dict[str, Any]]):
    """:class:`drl_safety.experiments.pools.RayPool` (one long-lived Ray actor per worker)
    running episodes (``episode_fn``, by default :func:`run_job`) with the batch's default
    timeout; ``address``: an existing Ray cluster, None for a local instance."""

    def __init__(
        self,
        workers: int,
        episode_fn: EpisodeFn = run_job,
        timeout_s: float | None = DEFAULT_TIMEOUT_S,
        address: str | None = None,
    ) -> None:
        super().__init__(workers, episode_fn, timeout_s, address)


# ---------------------------------------------------------------------------------- schedule
class Schedule:
    """The jobs to run, longest expected episode first, re-estimated as rows come in.

    Iterating yields the next job to start (pools read one whenever a worker frees up), always
    one of the (scenario, controller) pairs with the longest expected wall time; within a pair
    the jobs keep their order. The expected wall time of a pair is the mean ``wall_s`` of its
    ``ok`` rows so far (those already in the file and those of this run, :meth:`observe`), else
    the mean of its scenario's rows, else the scenario's ``duration_s`` times the mean ratio of
    wall time to scenario duration over every row seen (1 before any).
    """

    def __init__(self, jobs: Sequence[Job], rows: Iterable[Mapping[str, str]] = ()) -> None:
        self._queues: dict[tuple[str, str], deque[Job]] = {}
        self._duration: dict[str, float] = {}
        for job in jobs:
            self._queues.setdefault((job.scenario.name, job.controller), deque()).append(job)
            self._duration[job.scenario.name] = job.scenario.duration_s
        self._pair: dict[tuple[str, str], list[float]] = {}
        self._scenario: dict[str, list[float]] = {}
        for row in rows:
            if row.get("status") != "ok":
                continue
            try:
                wall = float(row["wall_s"])
            except (KeyError, TypeError, ValueError):
                continue
            if math.isfinite(wall):
                self._add(row["scenario"], row["controller"], wall)

    def _add(self, scenario: str, controller: str, wall_s: float) -> None:
        for total in (
            self._pair.setdefault((scenario, controller), [0.0, 0.0]),
            self._scenario.setdefault(scenario, [0.0, 0.0]),
        ):
            total[0] += wall_s
            total[1] += 1

    def observe(self, job: Job, outcome: Outcome) -> None:
        """Learn from a finished job (only ``ok`` outcomes count)."""
        if outcome.status == "ok":
            self._add(job.scenario.name, job.controller, outcome.wall_s)

    def expected_s(self, scenario: str, controller: str) -> float:
        """Expected wall time [s] of an episode of (scenario, controller), see the class."""
        for total in (self._pair.get((scenario, controller)), self._scenario.get(scenario)):
            if total is not None:
                return total[0] / total[1]
        known = [(t, self._duration[s]) for s, t in self._scenario.items() if s in self._duration]
        per_s = [t[0] / t[1] / duration for t, duration in known if duration > 0]
        rate = sum(per_s) / len(per_s) if per_s else 1.0
        return self._duration.get(scenario, 0.0) * rate

    def __len__(self) -> int:
        return sum(len(q) for q in self._queues.values())

    def __iter__(self) -> Iterator[Job]:
        return self

    def __next__(self) -> Job:
        if not self._queues:
            raise StopIteration
        pair = max(self._queues, key=lambda p: self.expected_s(*p))  # first of equals wins
        queue = self._queues[pair]
        job = queue.popleft()
        if not queue:
            del self._queues[pair]
        return job


# ---------------------------------------------------------------------------------- batch
def make_jobs(
    scenarios: Sequence[Scenario],
    controllers: Sequence[str],
    seeds: Sequence[int] | None = None,
    *,
    policy_path: Path | None = None,
    traces_dir: Path | None = None,
    videos: VideoSpec | None = None,
) -> list[Job]:
    """Scenarios x controllers x seeds (``seeds`` None: each scenario's own seeds); ``videos``:
    which of them to record, and where (ConfigError for a selector that selects none)."""
    jobs: list[Job] = []
    for scenario in scenarios:
        for name in controllers:
            for seed in scenario.seeds if seeds is None else seeds:
                trace = video = None
                if traces_dir is not None:
                    trace = traces_dir / trace_name(scenario.name, name, seed)
                if videos is not None and videos.selects(scenario.name, name, seed):
                    video = videos.folder / trace_name(scenario.name, name, seed, videos.suffix)
                jobs.append(Job(scenario, name, name, seed, policy_path, trace, video))
    if videos is not None:
        videos.check_used(jobs)
    return jobs


def select_rows(jobs: Sequence[Job], path: Path) -> list[Job]:
    """The jobs whose (scenario, controller, seed) is a row of the CSV ``path`` (``--only-rows``:
    e.g. the collision rows of an earlier run, to rerun them after a change). Every listed row
    must be one of ``jobs``; ConfigError naming the file otherwise, before anything runs."""
    if not path.is_file():
        raise ConfigError("batch", "--only-rows", str(path), "file not found")
    need = ("scenario", "controller", "seed")
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames is None or not set(need) <= set(reader.fieldnames):
            raise ConfigError("batch", "--only-rows", str(path), f"needs the columns {need}")
        wanted: set[tuple[str, str, int]] = set()
        for n, row in enumerate(reader, start=2):
            try:
                wanted.add((row["scenario"], row["controller"], int(row["seed"])))
            except ValueError:
                raise ConfigError(
                    "batch", "--only-rows", str(path), f"line {n}: seed {row['seed']!r}"
                ) from None
    by_key = {job.key: job for job in jobs}
    missing = sorted(wanted - by_key.keys())
    if missing:
        raise ConfigError(
            "batch",
            "--only-rows",
            str(path),
            f"{len(missing)} rows are no job of this batch (its scenarios x controllers x "
            f"seeds), e.g. {missing[0]}",
        )
    return [job for job in jobs if job.key in wanted]


#: Keys a ``--video-rows`` selector may name.
VIDEO_KEYS = ("scenario", "controller", "seed")


@dataclass(frozen=True)
class VideoSpec:
    """Which rows to record (``--video-rows``, module docstring), into ``folder``, as
    ``suffix`` (``.gif`` or ``.mp4``)."""

    folder: Path
    selectors: tuple[tuple[tuple[str, str], ...], ...]  # () selector: every row
    suffix: str = ".gif"

    @classmethod
    def parse(cls, folder: Path, text: str, video_format: str = "gif") -> VideoSpec:
        """From ``--video-dir``, ``--video-rows`` and ``--video-format``; ConfigError naming the
        bad part."""
        from drl_safety.env.render import check_video_path

        suffix = f".{video_format.lower()}"
        try:
            check_video_path(Path(f"video{suffix}"))
        except ValueError as err:
            raise ConfigError("batch", "--video-format", video_format, str(err)) from None
        if text.strip() == "all":
            return cls(Path(folder), ((),), suffix)
        selectors = []
        for part in (p.strip() for p in text.split(";")):
            pairs = []
            for item in (i.strip() for i in part.split(",")):
                key, eq, value = item.partition("=")
                if not eq or key.strip() not in VIDEO_KEYS or not value.strip():
                    raise ConfigError(
                        "batch",
                        "--video-rows",
                        item,
                        f"need key=value with a key of {VIDEO_KEYS}, or 'all'",
                    )
                pairs.append((key.strip(), value.strip()))
            selectors.append(tuple(pairs))
        return cls(Path(folder), tuple(selectors), suffix)

    def selects(self, scenario: str, controller: str, seed: int) -> bool:
        """Whether the row (scenario, controller label, seed) is selected."""
        row = {"scenario": scenario, "controller": controller, "seed": str(seed)}
        return any(all(row[k] == v for k, v in sel) for sel in self.selectors)

    def check_used(self, jobs: Sequence[Job]) -> None:
        """ConfigError for a selector that selects no job (a typo would record nothing)."""
        for sel in self.selectors:
            if not any(all(_job_value(j, k) == v for k, v in sel) for j in jobs):
                text = ",".join(f"{k}={v}" for k, v in sel)
                raise ConfigError("batch", "--video-rows", text, "selects no episode of this batch")


def _job_value(job: Job, key: str) -> str:
    """A job's scenario name, controller label or seed as text."""
    return {"scenario": job.scenario.name, "controller": job.controller, "seed": str(job.seed)}[key]


def trace_name(scenario: str, controller: str, seed: int, suffix: str = ".csv") -> str:
    """File name of a trace: ``<scenario>__<controller>__<seed>.csv`` (unsafe characters -> _);
    of a video with ``suffix`` ``.gif`` or ``.mp4``."""
    safe = "".join(c if c.isalnum() or c in "+-_.[],=" else "_" for c in controller)
    return f"{scenario}__{safe}__{seed}{suffix}"


def job_weights(job: Job) -> tuple[float, float, float]:
    """(alpha, beta, gamma) of a job's controller (built once in this process to find out)."""
    controller = make_controller_for(job.scenario, job.controller_name, job.policy_path)
    alpha, beta, gamma = controller_weights(controller)
    return float(alpha), float(beta), float(gamma)


def result_row(
    job: Job,
    outcome: Outcome,
    weights: tuple[float, float, float],
    constant: Mapping[str, str],
) -> dict[str, Any]:
    """The results row of a finished job (metrics NaN unless ok; termination = status then)."""
    alpha, beta, gamma = weights
    return {
        "scenario": job.scenario.name,
        "controller": job.controller,
        "seed": job.seed,
        "alpha": alpha,
        "beta": beta,
        "gamma": gamma,
        "status": outcome.status,
        **{k: math.nan for k in METRIC_FIELDS},
        "termination": outcome.status if outcome.value is None else None,
        **(outcome.value or {}),
        "wall_s": round(outcome.wall_s, 3),
        "error": outcome.error,
        **constant,
    }


def run_batch(
    jobs: Sequence[Job],
    out: Path,
    pool: Pool[Job, dict[str, Any]],
    *,
    progress: bool = True,
    longest_first: bool = True,
) -> list[dict[str, Any]]:
    """Run the jobs whose key is not yet in ``out`` on ``pool``; append rows as they finish.

    Every controller is built once per (scenario, controller) here first, so a bad controller
    (e.g. a missing policy file) fails before any simulation; that also gives the weights
    columns, so crashed rows carry them too. The jobs start longest expected first
    (:class:`Schedule`, which learns from the rows already in ``out`` and from each finished
    one; ``longest_first=False``: in job order). Each row is appended as it finishes (O(row));
    once every job is done the file is rewritten once in job order (rows of other jobs after
    them). Returns the new rows, in the order they finished.
    """
    keys = [job.key for job in jobs]
    if len(set(keys)) != len(keys):
        raise ValueError("duplicate (scenario, controller, seed) jobs")
    with ResultsFile(out) as results:
        todo = [
            job
            for job in jobs
            if job.key not in results.rows
            or (job.video_path is not None and not job.video_path.exists())
        ]
        weights: dict[tuple[str, str], tuple[float, float, float]] = {}
        for job in todo:
            pair = (job.scenario.name, job.controller)
            if pair not in weights:
                weights[pair] = job_weights(job)
        constant = {"sumo_version": sumo_version(), "code_version": code_version()}
        new_rows: list[dict[str, Any]] = []
        crashed = 0
        schedule = Schedule(todo, results.rows.values())
        bar = tqdm(
            total=len(todo), unit="ep", desc="episodes", disable=not progress, file=sys.stderr
        )
        try:
            for job, outcome in pool.run(schedule if longest_first else todo) if todo else ():
                schedule.observe(job, outcome)
                pair = (job.scenario.name, job.controller)
                row = result_row(job, outcome, weights[pair], constant)
                results.add(row)
                new_rows.append(row)
                crashed += outcome.status != "ok"
                bar.set_postfix(failed=crashed, refresh=False)
                bar.update()
        finally:
            bar.close()
        results.finish({key: i for i, key in enumerate(keys)})
    return new_rows


def make_pool(
    backend: str,
    workers: int,
    *,
    timeout_s: float | None,
    ray_address: str | None = None,
    episode_fn: EpisodeFn = run_job,
) -> LocalPool | RayPool:
    """A pool running ``episode_fn`` (:func:`run_job`) on ``workers`` long-lived workers of the
    given backend (``"local"`` or ``"ray"``; ``ray_address`` only with ``"ray"``)."""
    if backend == "local":
        if ray_address is not None:
            raise ConfigError("batch", "--ray-address", ray_address, "needs --backend ray")
        return LocalPool(workers, episode_fn, timeout_s)
    if backend == "ray":
        if importlib.util.find_spec("ray") is None:
            raise ConfigError("batch", "--backend", backend, 'needs Ray: pip install -e ".[ray]"')
        return RayPool(workers, episode_fn, timeout_s, ray_address)
    raise ConfigError("batch", "--backend", backend, "must be 'local' or 'ray'")


def parse_controllers(text: str) -> list[str]:
    """The ``--controllers`` list: comma-separated registry names."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ConfigError("batch", "--controllers", text, "give at least one controller")
    for name in names:
        if name not in CONTROLLER_NAMES:
            raise ConfigError(
                "batch", "--controllers", name, f"unknown controller; one of {CONTROLLER_NAMES}"
            )
    if len(set(names)) != len(names):
        raise ConfigError("batch", "--controllers", text, "a controller is listed twice")
    return names


def build_parser() -> argparse.ArgumentParser:
    """Command-line parser of ``python -m drl_safety.batch``."""
    p = argparse.ArgumentParser(
        prog="python -m drl_safety.batch",
        description="Run scenarios x controllers x seeds; resumable CSV of one row per episode.",
    )
    p.add_argument("scenarios", nargs="+", type=Path, help="scenario TOML files or folders")
    p.add_argument(
        "--controllers",
        default="apf+tracking,blend",
        help=f"comma-separated controllers ({', '.join(CONTROLLER_NAMES)})",
    )
    p.add_argument(
        "--seeds",
        type=int,
        default=None,
        help="seeds 0..N-1 for every scenario (default: each scenario's seeds)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="worker processes (default: the number of CPUs)",
    )
    p.add_argument("--out", type=Path, required=True, help="results CSV (resumed if it exists)")
    p.add_argument(
        "--timeout-s",
        type=float,
        default=DEFAULT_TIMEOUT_S,
        help="wall-clock limit per episode [s]",
    )
    p.add_argument(
        "--traces",
        type=Path,
        default=None,
        help="folder for per-step traces <scenario>__<controller>__<seed>.csv",
    )
    p.add_argument(
        "--policy",
        type=Path,
        default=None,
        help="DDPG policy folder for ddpg/blend/adaptive (default: the shipped one)",
    )
    p.add_argument(
        "--video-dir",
        type=Path,
        default=None,
        help="folder for videos <scenario>__<controller>__<seed>.gif of the --video-rows",
    )
    p.add_argument(
        "--video-rows",
        default=None,
        help="rows to record: 'scenario=S,seed=3;controller=C' (';' = or, ',' = and) or 'all'",
    )
    p.add_argument("--video-format", choices=("gif", "mp4"), default="gif")
    p.add_argument(
        "--only-rows",
        type=Path,
        default=None,
        help="run only the (scenario, controller, seed) rows listed in this CSV (e.g. the "
        "collision rows of an earlier run)",
    )
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--ray-address", default=None, help="address of a running Ray cluster")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def video_spec(args: argparse.Namespace) -> VideoSpec | None:
    """The ``--video-*`` options (both or neither of --video-dir and --video-rows)."""
    if (args.video_dir is None) != (args.video_rows is None):
        given = "--video-dir" if args.video_rows is None else "--video-rows"
        raise ConfigError(
            "batch", given, args.video_dir or args.video_rows, "needs --video-dir and --video-rows"
        )
    if args.video_dir is None:
        return None
    return VideoSpec.parse(args.video_dir, args.video_rows, args.video_format)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code (0 even if some episodes crashed)."""
    args = build_parser().parse_args(argv)
    try:
        controllers = parse_controllers(args.controllers)
        if args.seeds is not None and args.seeds < 1:
            raise ConfigError("batch", "--seeds", args.seeds, "must be >= 1")
        if args.workers < 1:
            raise ConfigError("batch", "--workers", args.workers, "must be >= 1")
        scenarios = load_scenarios(args.scenarios)
        seeds = None if args.seeds is None else list(range(args.seeds))
        jobs = make_jobs(
            scenarios,
            controllers,
            seeds,
            policy_path=args.policy,
            traces_dir=args.traces,
            videos=video_spec(args),
        )
        if args.only_rows is not None:
            jobs = select_rows(jobs, args.only_rows)
        with make_pool(
            args.backend, args.workers, timeout_s=args.timeout_s, ray_address=args.ray_address
        ) as pool:
            rows = run_batch(jobs, args.out, pool, progress=not args.no_progress)
    except DrlSafetyError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    failed = sum(r["status"] != "ok" for r in rows)
    print(
        f"{len(rows)} episodes run ({failed} failed), {len(jobs) - len(rows)} already in {args.out}"
    )
    return 0
