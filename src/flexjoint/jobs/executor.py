"""Executing batch jobs: one row per run, batches of runs per task, local or Dask.

A :class:`Job` is a base configuration and its run specs. :func:`execute`
splits the runs that are not finished yet into batches, sends each batch to
an executor as one task (a worker process builds and simulates every run of
its batch, so process start and JIT loading are paid once per worker, not per
run), and appends each finished batch to the :class:`~.store.ResultStore` as
one Parquet part, atomically. A run that raises is an ``"error"`` row with
its message; a run that diverges is a ``"diverged"`` row; the job goes on.

Executors:

* :class:`LocalExecutor` - embedded, no set-up: in-process for one worker,
  else a :class:`concurrent.futures.ProcessPoolExecutor` (``spawn`` start
  method) with ``workers`` processes; each worker watches its parent and
  exits within :data:`PARENT_POLL_S` seconds when the parent is gone (killed
  with SIGKILL, say), so no worker outlives the command. With
  ``threads=True`` the tasks go on ``workers`` threads of this process
  instead: the compiled engine releases the GIL, so the runs go on at the
  same time with one process, one import and one compilation (the Python
  around each run, a small part of it (docs/scale.md), takes turns; single-link MuJoCo runs take
  turns whole, :data:`flexjoint.plants.mujoco_state.MUJOCO_LOCK`).
  :func:`make_executor` (the ``sweep``, ``montecarlo``, ``tune`` and ``compare``
  commands) uses threads unless given ``workers``; ``LocalExecutor()``
  itself uses processes unless given ``threads=True``;
* :class:`DaskExecutor` - a running ``dask.distributed`` scheduler
  (``distributed.Client(address)``, short connect timeout); the workers
  need flexjoint installed.

A run's row does not depend on the executor, the number of workers or the
batching: every run is computed alone from its spec.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tqdm import tqdm

from ..config import apply_overrides, config_from_dict, dumps_config
from ..errors import ConfigError
from ..io import write_text_atomic
from ..metrics import METRIC_NAMES
from ..sim.batch import BatchRunner
from .design import Column, RunSpec, replay_command
from .store import ResultStore, base_hash, result_schema, spec_hash

__all__ = [
    "Job",
    "JobReport",
    "run_one",
    "run_batch",
    "BatchStopped",
    "each_until_stopped",
    "LocalExecutor",
    "DaskExecutor",
    "make_executor",
    "execute",
    "default_workers",
    "PARENT_POLL_S",
]

#: how often a pool worker checks that its parent process is alive, s
PARENT_POLL_S = 0.5

#: name prefix of a thread executor's threads (the command ends at once on Ctrl-C while they run)
RUN_THREAD_PREFIX = "flexjoint-run"

#: per thread of a thread executor: ``stop``, the executor's event set when it is closed
_THREAD_STATE = threading.local()


def _thread_init(stop: threading.Event) -> None:
    """Thread-executor initializer: batches on this thread stop between runs once ``stop`` is set."""
    _THREAD_STATE.stop = stop


@dataclass(frozen=True)
class Job:
    """A batch of runs of one base configuration.

    Parameters
    ----------
    kind : str
        ``"sweep"`` or ``"montecarlo"``.
    base : dict
        Complete nested base config (:func:`~flexjoint.config.config_to_dict`).
    source : dict
        How the base was given, for the replay command: ``{"preset": name}``
        or ``{"config": path}``, and ``"set"``: the job's ``--set`` list.
    specs : tuple of RunSpec
        The runs, with distinct ``run_id``.
    columns : tuple of Column
        Varied parameters stored as columns.
    info : dict
        Extra description stored in ``job.json`` (design, distributions, ...).
    """

    kind: str
    base: dict[str, Any]
    source: dict[str, Any]
    specs: tuple[RunSpec, ...]
    columns: tuple[Column, ...] = ()
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        ids = [s.run_id for s in self.specs]
        if len(set(ids)) != len(ids):
            raise ConfigError("run_id", "run ids of a job must be distinct")

    def meta(self) -> dict[str, Any]:
        """The ``job.json`` content: identity (hashes) and description."""
        return {
            "format": "flexjoint-job-1",
            "kind": self.kind,
            "n_runs": len(self.specs),
            "base_hash": base_hash(self.base),
            "spec_hash": spec_hash(self.specs),
            "source": self.source,
            "columns": [c.name for c in self.columns],
            "info": self.info,
        }


@dataclass
class JobReport:
    """What one :func:`execute` call did.

    Attributes
    ----------
    n_runs : int
        Runs in the job.
    done_before : int
        Runs already finished when the call started (``--resume``).
    ran : int
        Runs finished by this call.
    ok, diverged, error : int
        Status counts over all finished rows of the job.
    lost : int
        Runs of batches whose task failed as a whole (worker lost); they stay
        unfinished and a ``--resume`` runs them.
    complete : bool
        Every run of the job has its row.
    wall_s : float
        Wall time of the call, s.
    """

    n_runs: int
    done_before: int
    ran: int = 0
    ok: int = 0
    diverged: int = 0
    error: int = 0
    lost: int = 0
    complete: bool = False
    wall_s: float = 0.0
    messages: list[str] = field(default_factory=list)


# ---------------------------------------------------------------------------
# the work of one task
# ---------------------------------------------------------------------------
def run_one(
    base: dict[str, Any],
    spec: RunSpec,
    columns: Sequence[Column] = (),
    source: dict[str, Any] | None = None,
    runner: BatchRunner | None = None,
) -> dict[str, Any]:
    """Build and simulate one run; return its row (never raises for a bad run).

    Parameters
    ----------
    base : dict
        Complete nested base config.
    spec : RunSpec
        The run's id, seed and overrides.
    columns : sequence of Column
        Parameter columns to fill from the overrides.
    source : dict, optional
        The job's source, for the ``replay`` column (empty when ``None``).
    runner : BatchRunner, optional
        Runs the scenario (:mod:`flexjoint.sim.batch`: status and metrics as
        ``simulate``, its recording buffer reused); a fresh one when ``None``.
    """
    t0 = time.perf_counter()
    row: dict[str, Any] = {
        "run_id": spec.run_id,
        "seed": spec.seed,
        "status": "error",
        "t_end": None,
        **{m: None for m in METRIC_NAMES},
    }
    for c in columns:
        try:
            row[c.name] = c.value(spec.overrides)
        except (TypeError, ValueError, IndexError):
            row[c.name] = None
    row["diverged_signal"] = None
    row["error"] = None
    try:
        cfg = config_from_dict(apply_overrides(base, spec.overrides))
        res = (runner or BatchRunner()).run(cfg)
        row["status"] = res.status
        row["t_end"] = res.t_end
        for m in METRIC_NAMES:
            row[m] = res.metrics[m]
        row["diverged_signal"] = res.diverged_signal
    except Exception as exc:  # a crashing run is a row, the job goes on
        row["status"] = "error"
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - t0
    row["overrides"] = json.dumps(spec.overrides)
    row["replay"] = replay_command(source, spec.overrides) if source else None
    return row


class BatchStopped(Exception):
    """A batch left between two runs because its thread executor is shutting down (Ctrl-C)."""


def run_batch(
    base: dict[str, Any],
    specs: Sequence[RunSpec],
    columns: Sequence[Column] = (),
    source: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """Rows of a batch of runs, computed one after the other in this process (one :class:`BatchRunner`).

    On a thread of a :class:`LocalExecutor` that is being closed after an
    interruption, it stops between two runs (:class:`BatchStopped`; the
    batch is not written and ``--resume`` reruns it).
    """
    runner = BatchRunner()
    return each_until_stopped(lambda s: run_one(base, s, columns, source, runner), specs)


def each_until_stopped(fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
    """``[fn(x) for x in items]``, one after the other: a batch task's loop.

    Before each item it raises :class:`BatchStopped` when this is a thread of
    a :class:`LocalExecutor` that is being closed (Ctrl-C); the items
    themselves are compiled runs, which cannot be interrupted. Elsewhere
    (in-process, a worker process, Dask) it never stops.
    """
    out = []
    for x in items:
        stop = getattr(_THREAD_STATE, "stop", None)
        if stop is not None and stop.is_set():
            raise BatchStopped("the executor was closed")
        out.append(fn(x))
    return out


# ---------------------------------------------------------------------------
# executors
# ---------------------------------------------------------------------------
def default_workers() -> int:
    """Number of CPU cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def _watch_parent(parent: int) -> None:
    """Pool-worker initializer: exit as soon as the parent process ``parent`` is gone.

    A worker whose parent was killed (SIGKILL, out of memory) is adopted by
    another process; ``os.getppid()`` then changes, and the worker exits at
    once instead of finishing its batch for nobody.
    """

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="flexjoint-parent-watch", daemon=True).start()


class LocalExecutor:
    """Embedded executor: in-process for one worker, else a process pool or threads.

    Parameters
    ----------
    workers : int or None
        Tasks at once (>= 1); ``None`` uses every core.
    threads : bool
        Run the tasks on ``workers`` threads of this process instead of
        worker processes (the compiled engine releases the GIL). After a
        Ctrl-C (``close(kill=True)``) each thread stops after its current run
        (compiled code cannot be interrupted; a batch task runs its
        items through :func:`each_until_stopped`); unfinished batches are not
        written. The ``flexjoint`` command does not wait for those runs: once
        it has unwound it ends the process (:func:`flexjoint.cli.console_main`).
    """

    def __init__(self, workers: int | None = None, *, threads: bool = False) -> None:
        if workers is None:
            workers = default_workers()
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError("--workers" if not threads else "--threads",
                              f"must be an integer >= 1 (got {workers!r})")
        self.workers = workers
        self.threads = bool(threads)
        self._pool = None
        self._stop: threading.Event | None = None

    @property
    def slots(self) -> int:
        """How many tasks run at once."""
        return self.workers

    def describe(self) -> str:
        """One line for logs."""
        if self.workers == 1:
            return "in-process"
        if self.threads:
            return f"{self.workers} threads in this process"
        return f"{self.workers} local worker processes"

    def run(self, fn: Callable, tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        """Run ``fn(*args)`` per task; yield ``(index, result or exception)`` as they finish."""
        if self.workers == 1:
            for i, args in enumerate(tasks):
                try:
                    out = fn(*args)
                except Exception as exc:
                    out = exc
                yield i, out
            return
        if self._pool is None:
            if self.threads:
                self._stop = threading.Event()
                self._pool = ThreadPoolExecutor(max_workers=self.workers,
                                                thread_name_prefix=RUN_THREAD_PREFIX,
                                                initializer=_thread_init, initargs=(self._stop,))
            else:
                self._pool = ProcessPoolExecutor(
                    max_workers=self.workers, mp_context=get_context("spawn"),
                    initializer=_watch_parent, initargs=(os.getpid(),),
                )
        futures = {self._pool.submit(fn, *args): i for i, args in enumerate(tasks)}
        try:
            for fut in as_completed(futures):
                exc = fut.exception()
                yield futures[fut], (exc if exc is not None else fut.result())
        finally:
            for fut in futures:
                fut.cancel()

    def close(self, *, kill: bool = False) -> None:
        """Shut the pool down; with ``kill`` (after Ctrl-C) stop running batches at once."""
        if self._pool is None:
            return
        if kill:  # unfinished batches are not written; --resume reruns them
            for proc in list(getattr(self._pool, "_processes", {}).values()):  # none for threads
                proc.terminate()
            if self._stop is not None:  # threads cannot be killed: they stop after their current run
                self._stop.set()
        self._pool.shutdown(wait=not kill, cancel_futures=True)
        self._pool = None

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        self.close(kill=exc_type is not None)


def _probe_scheduler(address: str, timeout: float) -> None:
    """Ask ``address`` for its identity; raise unless a dask scheduler answers within ``timeout``.

    ``distributed.Client`` waits forever on a server that accepts the
    connection but never answers, and a failed Client leaves a
    ``Client.__del__`` traceback at exit; this probe is bounded by
    ``asyncio.wait_for`` and leaves nothing behind.
    """
    # distributed is an optional dependency (the 'cluster' extra)
    from distributed.comm import connect

    async def probe() -> Any:
        comm = await connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()

    # a loop of our own: asyncio.run would wait for a name lookup still running after the timeout
    loop = asyncio.new_event_loop()
    try:
        reply = loop.run_until_complete(asyncio.wait_for(probe(), timeout))
    except TimeoutError:
        raise OSError("no answer") from None
    finally:
        loop.close()
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise OSError(f"the server is not a dask scheduler (it answered {str(reply)[:60]!r})")


class DaskExecutor:
    """Executor on a running ``dask.distributed`` cluster.

    Parameters
    ----------
    address : str
        Scheduler address, e.g. ``tcp://host:8786``.
    timeout : float
        Connect timeout, s: without an answer in this time the executor is
        refused with one line (no traceback, nothing left running).

    Raises
    ------
    ConfigError
        ``distributed`` is not installed, or no scheduler answers in time.
    """

    def __init__(self, address: str, timeout: float = 5.0) -> None:
        try:
            # distributed is an optional dependency (the 'cluster' extra)
            from distributed import Client
        except ImportError:
            raise ConfigError(
                "--scheduler", "needs dask.distributed (pip install 'flexjoint[cluster]')"
            ) from None
        self.address = address
        t0 = time.monotonic()
        try:
            _probe_scheduler(address, timeout)
            left = max(0.5, timeout - (time.monotonic() - t0))
            self.client = Client(address, timeout=left, set_as_default=False)
        except Exception as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ConfigError(
                "--scheduler",
                f"cannot reach a dask scheduler at {address!r} within {timeout:g} s ({msg})",
            ) from None

    @property
    def slots(self) -> int:
        """Worker threads of the cluster (at least 1)."""
        try:
            return max(1, sum(self.client.nthreads().values()))
        except Exception:
            return 1

    def describe(self) -> str:
        """One line for logs."""
        return f"dask scheduler {self.address} ({self.slots} worker threads)"

    def run(self, fn: Callable, tasks: Sequence[tuple]) -> Iterator[tuple[int, Any]]:
        """Submit one task per batch; yield ``(index, result or exception)`` as they finish."""
        # distributed is an optional dependency (the 'cluster' extra)
        from distributed import as_completed

        futures = [self.client.submit(fn, *args, pure=False) for args in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for fut in as_completed(futures, loop=self.client.loop):
                exc = fut.exception() if fut.status == "error" else None
                yield index[fut.key], (exc if exc is not None else fut.result())
        finally:
            for fut in futures:
                fut.release()

    def close(self) -> None:
        """Disconnect from the scheduler (the cluster keeps running)."""
        self.client.close()

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_executor(
    workers: int | None = None, scheduler: str | None = None, *, connect_timeout: float = 5.0,
    threads: int | None = None,
) -> LocalExecutor | DaskExecutor:
    """A :class:`DaskExecutor` when ``scheduler`` is given, else a :class:`LocalExecutor`:
    ``threads`` threads of this process when given, ``workers`` processes when given, else one
    thread per core (docs/scale.md: faster than processes on every job measured with a warm
    cache). ``threads`` with ``workers`` or ``scheduler`` is an error naming ``--threads``."""
    if scheduler:
        if threads is not None:
            raise ConfigError("--threads", "runs on this machine; it cannot be combined with --scheduler")
        return DaskExecutor(scheduler, timeout=connect_timeout)
    if threads is not None:
        if workers is not None:
            raise ConfigError("--threads", "and --workers are two ways to run at once; give one")
        return LocalExecutor(threads, threads=True)
    if workers is None:  # the default: one thread per core (measured faster than processes)
        return LocalExecutor(default_workers(), threads=True)
    return LocalExecutor(workers)


def auto_batch_size(n_todo: int, slots: int) -> int:
    """Runs per task: about four tasks per worker, between 1 and 50 runs."""
    return max(1, min(50, math.ceil(n_todo / (4 * max(1, slots)))))


def chunks(items: Sequence[Any], size: int) -> list[list[Any]]:
    """``items`` in consecutive lists of ``size``."""
    return [list(items[i : i + size]) for i in range(0, len(items), size)]


# ---------------------------------------------------------------------------
# the job loop
# ---------------------------------------------------------------------------
def execute(
    job: Job,
    out: str | Path,
    executor: LocalExecutor | DaskExecutor,
    *,
    resume: bool = False,
    max_runs: int | None = None,
    batch_size: int | None = None,
    progress: bool = True,
) -> JobReport:
    """Run the unfinished runs of ``job``, appending rows to ``out/results.parquet``.

    Parameters
    ----------
    job : Job
        What to run.
    out : str or Path
        Output folder (see :mod:`flexjoint.jobs.store`).
    executor : LocalExecutor or DaskExecutor
        Where the batches run.
    resume : bool
        Continue a job already in ``out``: finished runs are not redone.
    max_runs : int, optional
        Run at most this many unfinished runs, then stop (resume later).
    batch_size : int, optional
        Runs per task (default :func:`auto_batch_size`).
    progress : bool
        Show a tqdm progress bar on stderr (runs done, failures, ETA).
    """
    t0 = time.perf_counter()
    if max_runs is not None and (isinstance(max_runs, bool) or max_runs < 1):
        raise ConfigError("--max-runs", f"must be an integer >= 1 (got {max_runs!r})")
    if batch_size is not None and (isinstance(batch_size, bool) or batch_size < 1):
        raise ConfigError("--batch-size", f"must be an integer >= 1 (got {batch_size!r})")
    store = ResultStore(out)
    schema = result_schema(job.columns)
    store.lock()  # one writer per folder: a second one is refused here, at once
    try:
        try:
            done = store.open(job.meta(), resume=resume, schema=schema,
                              run_ids={s.run_id for s in job.specs})
        except BaseException:
            store.unlock(failed=True)
            raise
        return _execute_locked(job, store, schema, done, executor, max_runs, batch_size,
                               progress, t0)
    finally:
        store.unlock()


def _execute_locked(
    job: Job,
    store: ResultStore,
    schema: Any,
    done: set[int],
    executor: LocalExecutor | DaskExecutor,
    max_runs: int | None,
    batch_size: int | None,
    progress: bool,
    t0: float,
) -> JobReport:
    """The job loop of :func:`execute`, with the folder locked and checked."""
    base_toml = store.out / "base.toml"
    if not base_toml.exists():
        write_text_atomic(base_toml, dumps_config(config_from_dict(job.base)))
    report = JobReport(n_runs=len(job.specs), done_before=len(done))
    if store.quarantined:
        report.messages.append(store.quarantine_message())
    todo = [s for s in job.specs if s.run_id not in done]
    if max_runs is not None:
        todo = todo[:max_runs]
    size = batch_size or auto_batch_size(len(todo), executor.slots)
    batches = chunks(todo, size)
    prior = store.load() if done else None
    if prior is not None and len(prior):
        for status, count in prior["status"].value_counts().items():
            setattr(report, str(status), getattr(report, str(status), 0) + int(count))
    bar = tqdm(
        total=report.n_runs,
        initial=len(done),
        unit="run",
        desc=job.kind,
        disable=not progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    bar.set_postfix(failed=report.diverged + report.error)
    tasks = [(job.base, b, job.columns, job.source) for b in batches]
    try:
        for i, result in executor.run(run_batch, tasks):
            if isinstance(result, BaseException):
                report.lost += len(batches[i])
                text = "".join(traceback.format_exception_only(type(result), result)).strip()
                report.messages.append(f"batch of {len(batches[i])} runs lost: {text}")
                continue
            store.append(result, schema)
            report.ran += len(result)
            for row in result:
                setattr(report, row["status"], getattr(report, row["status"]) + 1)
            bar.update(len(result))
            bar.set_postfix(failed=report.diverged + report.error)
    finally:
        bar.close()
    report.complete = len(store.done_ids()) == report.n_runs
    if report.complete:
        store.write_csv()
    report.wall_s = time.perf_counter() - t0
    return report
