"""Worker pools: run a picklable task function on long-lived worker processes, locally or on Ray.

A pool owns ``workers`` worker processes that live as long as the pool and run tasks one after
another, each task in the process of its worker (libsumo allows one simulation per process, so
a task that simulates starts and closes its own simulation). Tasks are fed to workers as they
free up, in the order the task iterable yields them; the iterable is read lazily, one task
whenever a worker is free, so a scheduler may choose the next task from what it has learnt so
far (:func:`drl_safety.experiments.batch.run_batch` does: longest expected episode first).

Both pools keep the same guarantees:

- a task that raises, or whose worker process dies (a SUMO segfault, a killed process, a lost
  Ray node), gives one ``crashed`` :class:`Outcome`; a task running longer than ``timeout_s``
  gives one ``timeout`` outcome and its worker is killed; in every case the worker is replaced
  and the pool goes on;
- each task gives exactly one outcome (none is retried, none is lost);
- when the consumer stops early (an exception, Ctrl-C, closing the generator) no task keeps
  running; a local worker whose parent process is gone (killed with SIGTERM or SIGKILL, so it
  could not close the pool) exits within about a second instead of finishing its task into
  the run's folder.

``LocalPool`` uses ``multiprocessing`` (spawn); ``RayPool`` uses one Ray actor per worker
(``num_cpus=1`` each, no restarts, no retries) on a local Ray instance or on an existing cluster
(``address``). Typical use, for any module-level (picklable) ``fn(task) -> value``::

    with make_pool("ray", 4, train_one_seed, timeout_s=None, ray_address="10.0.0.1:6379") as pool:
        for task, outcome in pool.run(tasks):
            if outcome.status == "ok":
                use(task, outcome.value)

``fn`` and the tasks are pickled (Ray: cloudpickle) to the workers, where ``fn``'s module must
be importable; the values come back pickled the same way.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import multiprocessing.connection as mpc
import os
import pickle
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar

T = TypeVar("T")
R = TypeVar("R")

#: How long a worker may take to exit when asked to [s] before it is killed.
_JOIN_S = 5.0

#: Thread-pool variables a local worker starts with (``threads``, 1 by default: one worker per
#: core; a variable already set in the environment is left as it is).
_THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
)


@dataclass(frozen=True)
class Outcome(Generic[R]):
    """What became of a task: status (``ok``, ``crashed`` or ``timeout``), the task function's
    return value (None unless ok), error text (empty if ok), wall-clock time [s] in the
    worker."""

    status: str
    value: R | None
    error: str
    wall_s: float


class Pool(Protocol[T, R]):
    """Runs tasks and yields each one's outcome as it finishes (in any order)."""

    def run(self, tasks: Iterable[T]) -> Iterator[tuple[T, Outcome[R]]]:
        """Run ``tasks``; yield (task, outcome) pairs as they complete."""
        ...

    def wait_ready(self) -> None:
        """Block until every worker has started."""
        ...

    def close(self) -> None:
        """Stop all workers."""
        ...

    def __enter__(self) -> Pool[T, R]: ...

    def __exit__(self, *exc: object) -> None: ...


def error_text(exc: BaseException) -> str:
    """One-line description of an exception: its type, message and innermost location."""
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}".replace("\n", " ")


def _check_timeout(timeout_s: float | None) -> None:
    if timeout_s is not None and not timeout_s > 0:
        raise ValueError(f"timeout_s must be > 0 or None, got {timeout_s}")


@contextlib.contextmanager
def _thread_env(threads: int | None) -> Iterator[None]:
    """Set the BLAS/OpenMP thread-pool variables (those not set already) to ``threads`` while
    worker processes start: a spawned child imports numpy (through the parent's ``__main__``)
    before any code of ours runs in it, so they must be in its environment from the start."""
    added = [] if threads is None else [v for v in _THREAD_VARS if v not in os.environ]
    for var in added:
        os.environ[var] = str(threads)
    try:
        yield
    finally:
        for var in added:
            os.environ.pop(var, None)


def _call(fn: Callable[[T], R], task: T) -> tuple[str, R | None, str, float]:
    """Run one task: (status, value, error, wall_s)."""
    t0 = time.perf_counter()
    try:
        value = fn(task)
    except Exception as exc:  # a failed task may leave SUMO unusable: the worker is replaced
        return "crashed", None, error_text(exc), time.perf_counter() - t0
    return "ok", value, "", time.perf_counter() - t0


class _Tasks(Generic[T]):
    """The task iterable, read one task at a time when a worker is free."""

    def __init__(self, tasks: Iterable[T]) -> None:
        self._it = iter(tasks)
        self.done = False

    def take(self) -> tuple[bool, T | None]:
        """(True, next task), or (False, None) once the tasks are exhausted."""
        if not self.done:
            try:
                return True, next(self._it)
            except StopIteration:
                self.done = True
        return False, None


# ---------------------------------------------------------------------------------- local
#: How often [s] a local worker checks that its parent process is still there.
PARENT_CHECK_S = 0.5


def _exit_with_parent(parent: int) -> None:
    """Exit this process as soon as its parent ``parent`` is gone (the process is re-parented
    then). A pool killed without closing (SIGTERM, SIGKILL) would otherwise leave its workers
    running their tasks, writing into folders a restarted run may be using."""
    while os.getppid() == parent:
        time.sleep(PARENT_CHECK_S)
    os._exit(1)


def _worker_main(conn: mpc.Connection, fn_bytes: bytes, parent: int) -> None:
    """A worker process: load the task function, say it is ready, then run tasks from ``conn``
    until told to stop (None) or a task raises; exit at once if the parent ``parent`` dies."""
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()
    fn = pickle.loads(fn_bytes)
    conn.send(("ready", None, "", 0.0))
    while True:
        message = conn.recv()
        if message is None:
            return
        result = _call(fn, message[0])
        conn.send(result)
        if result[0] != "ok":
            return


class _Worker:
    """A worker process and the task it is running (``busy``)."""

    def __init__(self, ctx: Any, fn_bytes: bytes, threads: int | None) -> None:
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(
            target=_worker_main, args=(child, fn_bytes, os.getpid()), daemon=True
        )
        with _thread_env(threads):
            self.process.start()
        child.close()
        self.ready = False
        self.busy = False
        self.task: Any = None
        self.started = 0.0

    def check_ready(self) -> None:
        """Note the worker's ready message if it arrived; raise if it died while starting."""
        if self.conn.poll():
            try:
                self.ready = self.conn.recv()[0] == "ready"
            except (EOFError, OSError):
                self.ready = False
        if not self.ready and not self.process.is_alive():
            raise RuntimeError(
                f"a pool worker process failed to start (exit code {self.process.exitcode})"
            )

    def submit(self, task: Any) -> None:
        """Send a task."""
        self.conn.send((task,))
        self.busy, self.task = True, task
        self.started = time.perf_counter()

    def stop(self) -> None:
        """Ask the process to exit; kill it if it does not."""
        if self.process.is_alive() and not self.busy:
            with contextlib.suppress(OSError, ValueError):
                self.conn.send(None)
            self.process.join(_JOIN_S)
        self.kill()

    def kill(self) -> None:
        """Kill the process (if alive) and release its resources."""
        if self.process.is_alive():
            self.process.kill()
        self.process.join(_JOIN_S)
        self.conn.close()


class LocalPool(Generic[T, R]):
    """Long-lived worker processes (spawn context) on this machine, replaced when they die, a
    task raises or times out.

    ``fn`` must be picklable (a module-level function or a ``functools.partial`` of one); it is
    loaded once per worker. ``threads``: BLAS/OpenMP threads per worker (``None``: leave the
    environment as it is). Use as a context manager; ``run`` may be called several times with
    the same workers. A task's timeout clock starts when a ready worker (imports done) receives
    it.
    """

    def __init__(
        self,
        workers: int,
        fn: Callable[[T], R],
        timeout_s: float | None = None,
        *,
        threads: int | None = 1,
    ) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        _check_timeout(timeout_s)
        self._ctx = mp.get_context("spawn")
        self._fn_bytes = pickle.dumps(fn)
        self._threads = threads
        self.timeout_s = timeout_s
        self._workers = [self._new() for _ in range(workers)]

    def _new(self) -> _Worker:
        return _Worker(self._ctx, self._fn_bytes, self._threads)

    def __enter__(self) -> LocalPool[T, R]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Stop every worker."""
        for w in self._workers:
            w.stop()
        self._workers = []

    def _replace(self, i: int) -> None:
        self._workers[i].kill()
        self._workers[i] = self._new()

    def wait_ready(self) -> None:
        """Block until every worker has started (imported the task function's module)."""
        while starting := [w for w in self._workers if not w.ready]:
            mpc.wait([h for w in starting for h in (w.conn, w.process.sentinel)])
            for w in starting:
                w.check_ready()

    def _collect(self, i: int, now: float) -> Outcome[R] | None:
        """The outcome of worker ``i``'s task if it finished, died or timed out, else None."""
        w = self._workers[i]
        elapsed = now - w.started
        if w.conn.poll():
            try:
                status, value, error, wall = w.conn.recv()
            except (EOFError, OSError):
                w.process.join(_JOIN_S)
                code = w.process.exitcode
                self._replace(i)
                return Outcome("crashed", None, f"worker process died (exit code {code})", elapsed)
            if status != "ok":
                self._replace(i)
            return Outcome(status, value, error, wall)
        if not w.process.is_alive():
            code = w.process.exitcode
            self._replace(i)
            return Outcome("crashed", None, f"worker process died (exit code {code})", elapsed)
        if self.timeout_s is not None and elapsed > self.timeout_s:
            self._replace(i)
            return Outcome("timeout", None, f"task exceeded {self.timeout_s:g} s", elapsed)
        return None

    def _refill(self, feed: _Tasks[T]) -> None:
        """Give a task to every ready idle worker (while there are tasks)."""
        for w in self._workers:
            if w.ready and not w.busy:
                more, task = feed.take()
                if not more:
                    return
                w.submit(task)

    def run(self, tasks: Iterable[T]) -> Iterator[tuple[T, Outcome[R]]]:
        """Run ``tasks`` on the workers; yield (task, outcome) as each finishes."""
        feed = _Tasks(tasks)
        try:
            while True:
                self._refill(feed)
                busy = [i for i, w in enumerate(self._workers) if w.busy]
                starting = [w for w in self._workers if not w.ready]
                if not busy and feed.done:
                    return
                wait_s = None
                if self.timeout_s is not None and busy:
                    now = time.perf_counter()
                    deadline = min(self._workers[i].started for i in busy) + self.timeout_s
                    wait_s = max(deadline - now, 0.0) + 0.01
                watched = [self._workers[i] for i in busy] + starting
                mpc.wait([h for w in watched for h in (w.conn, w.process.sentinel)], wait_s)
                for w in starting:
                    w.check_ready()
                now = time.perf_counter()
                finished = []
                for i in busy:
                    task = self._workers[i].task
                    outcome = self._collect(i, now)
                    if outcome is not None:
                        self._workers[i].busy = False
                        self._workers[i].task = None
                        finished.append((task, outcome))
                self._refill(feed)  # the freed workers go on before the consumer sees these
                yield from finished
        except BaseException:  # interrupted (or the consumer failed): leave no task running
            for w in self._workers:
                if w.busy:
                    w.busy = False
                    w.kill()
            self._workers = [w for w in self._workers if w.process.is_alive()]
            raise


# ---------------------------------------------------------------------------------- Ray
class RayWorker:
    """Body of the Ray actor: one long-lived process running tasks one after another (Ray sets
    its ``OMP_NUM_THREADS`` to the actor's ``num_cpus``, 1)."""

    def __init__(self, fn: Callable[[Any], Any]) -> None:
        self._fn = fn

    def ready(self) -> tuple[str, int]:
        """(node id, process id), once the actor is up."""
        import ray

        return ray.get_runtime_context().get_node_id(), os.getpid()

    def run(self, task: Any) -> tuple[str, Any, str, float]:
        """Run one task: (status, value, error, wall_s)."""
        return _call(self._fn, task)


@dataclass
class _Actor:
    """A Ray actor handle and what it is doing."""

    handle: Any
    ready_ref: Any
    ready: bool = False
    ref: Any = None  # the running task's result, None when idle
    task: Any = None
    started: float = 0.0
    born: float = 0.0


#: Default limit [s] for the pool to have no live worker at all before it gives up.
DEFAULT_START_TIMEOUT_S = 300.0


class RayPool(Generic[T, R]):
    """One long-lived Ray actor per worker (``num_cpus=1``, no restarts, no task retries),
    replaced when it dies (its process or its node), a task raises or times out.

    ``address``: an existing cluster (``"HOST:PORT"`` or ``"auto"``); None starts a local Ray
    instance with ``num_cpus=workers`` (unless Ray is already initialised in this process; the
    pool shuts down only an instance it started). Every node must be able to import ``fn``'s
    module (and this one). ``start_timeout_s``: if for that long no worker is up while tasks
    wait (no free CPU in the cluster, or workers fail to start), ``run`` raises RuntimeError.
    The outcome's ``wall_s`` is the task's time in the worker.
    """

    def __init__(
        self,
        workers: int,
        fn: Callable[[T], R],
        timeout_s: float | None = None,
        address: str | None = None,
        *,
        start_timeout_s: float = DEFAULT_START_TIMEOUT_S,
    ) -> None:
        import ray

        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        _check_timeout(timeout_s)
        self._ray = ray
        self._own = not ray.is_initialized()
        if self._own:
            os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
            ray.init(
                address=address,
                num_cpus=workers if address is None else None,
                include_dashboard=False,
                log_to_driver=False,
            )
        self.workers = workers
        self.timeout_s = timeout_s
        self.start_timeout_s = start_timeout_s
        self._start_failures = 0
        self._fn_ref = ray.put(fn)
        self._cls = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(RayWorker)
        self._actors = [self._new() for _ in range(workers)]

    def _new(self) -> _Actor:
        handle: Any = self._cls.remote(self._fn_ref)
        return _Actor(handle, handle.ready.remote(), born=time.perf_counter())

    def __enter__(self) -> RayPool[T, R]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _kill(self, actor: _Actor) -> None:
        with contextlib.suppress(Exception):
            self._ray.kill(actor.handle, no_restart=True)

    def close(self) -> None:
        """Kill every actor; shut Ray down if this pool started it."""
        for actor in self._actors:
            self._kill(actor)
        self._actors = []
        if self._own and self._ray.is_initialized():
            self._ray.shutdown()

    def _replace(self, i: int) -> None:
        self._kill(self._actors[i])
        self._actors[i] = self._new()

    def wait_ready(self) -> None:
        """Block until every actor has started (raise RuntimeError after ``start_timeout_s``)."""
        deadline = time.perf_counter() + self.start_timeout_s
        while starting := {a.ready_ref: i for i, a in enumerate(self._actors) if not a.ready}:
            left = deadline - time.perf_counter()
            if left <= 0:
                raise RuntimeError(f"Ray workers did not start in {self.start_timeout_s:g} s")
            done, _ = self._ray.wait(list(starting), num_returns=len(starting), timeout=left)
            for ref in done:
                self._check_ready(starting[ref])

    def _refill(self, feed: _Tasks[T]) -> None:
        """Give a task to every ready idle actor (while there are tasks)."""
        for actor in self._actors:
            if actor.ready and actor.ref is None:
                more, task = feed.take()
                if not more:
                    return
                actor.ref, actor.task = actor.handle.run.remote(task), task
                actor.started = time.perf_counter()

    def _died(self, err: BaseException) -> str:
        text = f"{type(err).__name__}: {err}".replace("\n", " ")
        return f"worker process died ({text[:500]})"

    def _collect(self, i: int, now: float) -> Outcome[R]:
        """The outcome of actor ``i``'s finished task (replacing the actor unless ok)."""
        actor = self._actors[i]
        try:
            status, value, error, wall = self._ray.get(actor.ref)
        except self._ray.exceptions.RayError as err:  # the actor's process or node died
            self._replace(i)
            return Outcome("crashed", None, self._died(err), now - actor.started)
        if status != "ok":
            self._replace(i)
        return Outcome(status, value, error, wall)

    def _check_ready(self, i: int) -> None:
        actor = self._actors[i]
        try:
            self._ray.get(actor.ready_ref)
        except self._ray.exceptions.RayError as err:  # died while starting (its node, an import)
            self._start_failures += 1
            if self._start_failures > 3 * self.workers:
                raise RuntimeError(f"Ray workers keep failing to start: {self._died(err)}") from err
            self._replace(i)
            return
        self._start_failures = 0
        actor.ready = True

    def run(self, tasks: Iterable[T]) -> Iterator[tuple[T, Outcome[R]]]:
        """Run ``tasks`` on the actors; yield (task, outcome) as each finishes.

        A task's timeout clock starts when it is sent to a ready actor.
        """
        feed = _Tasks(tasks)
        idle_since = time.perf_counter()
        try:
            while True:
                self._refill(feed)
                busy = [i for i, a in enumerate(self._actors) if a.ref is not None]
                if not busy and feed.done:
                    return
                now = time.perf_counter()
                if busy or any(a.ready for a in self._actors):
                    idle_since = now
                elif now - idle_since > self.start_timeout_s:
                    raise RuntimeError(
                        f"no Ray worker came up in {self.start_timeout_s:g} s: does the cluster "
                        "have a free CPU, and can its nodes import drl_safety?"
                    )
                wait_s = 1.0
                if self.timeout_s is not None and busy:
                    deadline = min(self._actors[i].started for i in busy) + self.timeout_s
                    wait_s = min(wait_s, max(deadline - now, 0.0) + 0.01)
                watched = {self._actors[i].ref: (i, True) for i in busy}
                watched |= {
                    a.ready_ref: (i, False) for i, a in enumerate(self._actors) if not a.ready
                }
                done, _ = self._ray.wait(list(watched), num_returns=1, timeout=wait_s)
                if done and len(watched) > 1:  # and whatever else finished meanwhile
                    done, _ = self._ray.wait(list(watched), num_returns=len(watched), timeout=0)
                now = time.perf_counter()
                finished = []
                for ref in done:
                    i, is_task = watched[ref]
                    if not is_task:
                        self._check_ready(i)
                        continue
                    task = self._actors[i].task
                    outcome = self._collect(i, now)  # (may replace the actor)
                    self._actors[i].ref = self._actors[i].task = None
                    finished.append((task, outcome))
                if self.timeout_s is not None:
                    for i, actor in enumerate(self._actors):
                        if actor.ref is not None and now - actor.started > self.timeout_s:
                            task, elapsed = actor.task, now - actor.started
                            self._replace(i)
                            error = f"task exceeded {self.timeout_s:g} s"
                            finished.append((task, Outcome("timeout", None, error, elapsed)))
                self._refill(feed)  # the freed actors go on before the consumer sees these
                yield from finished
        except BaseException:  # interrupted (or the consumer failed): leave no task running
            for i, actor in enumerate(self._actors):
                if actor.ref is not None:
                    self._replace(i)
            raise


def make_pool(
    backend: str,
    workers: int,
    fn: Callable[[T], R],
    *,
    timeout_s: float | None = None,
    ray_address: str | None = None,
    threads: int | None = 1,
) -> LocalPool[T, R] | RayPool[T, R]:
    """A pool running ``fn`` on ``workers`` long-lived workers of ``backend`` (``"local"`` or
    ``"ray"``; ``ray_address`` only with ``"ray"``; ``threads`` only with ``"local"``, Ray caps
    its workers' threads itself)."""
    if backend == "local":
        if ray_address is not None:
            raise ValueError("ray_address needs backend 'ray'")
        return LocalPool(workers, fn, timeout_s, threads=threads)
    if backend == "ray":
        return RayPool(workers, fn, timeout_s, ray_address)
    raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
