"""Where a study's cells run: `local`, a pool of spawned worker processes on this machine, or `ray`, plain Ray
tasks on a local Ray or an existing cluster. Both call the same pure `run_cell`, so a cell's result does not
depend on the backend; both retry a cell whose worker died, stop every worker on Ctrl-C or SIGTERM, and leave
no process behind when the study itself is killed (`orphans`).

Plain tasks, not Ray Tune: a cell is one function call with no trial state to checkpoint, schedule or stop
early, so Tune's trial machinery would only add start-up time and a results folder of its own beside ours.
"""

from __future__ import annotations

import importlib.util
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, MutableSequence, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, Protocol, cast

from crawler import stopping
from crawler.errors import CrawlerError
from crawler.studies.orphans import RayWatchdog, die_with_parent
from crawler.studies.ray_address import check_speaks_ray, found_cluster, joined_address

if TYPE_CHECKING:
    from ray import ObjectRef

BACKENDS = ("local", "ray")
MAX_ATTEMPTS = 3  # a cell whose worker dies is run again, up to this many times in all


@dataclass(frozen=True)
class Backend:
    """How to run cells.

    Args:
        name: "local" (a process pool) or "ray".
        jobs: parallel workers: local processes, or the CPUs of a Ray started here (ignored with `address`).
        address: an existing Ray cluster to join ("auto", or "ray://host:10001"); None starts a local Ray.
    """

    name: str = "local"
    jobs: int = 1
    address: str | None = None

    def check(self) -> None:
        if self.name not in BACKENDS:
            raise CrawlerError(f"backend must be one of {', '.join(BACKENDS)}, got {self.name!r}")
        if not isinstance(self.jobs, int) or self.jobs < 1:
            raise CrawlerError(f"jobs must be a positive integer, got {self.jobs!r}")
        if self.address is not None and self.name != "ray":
            raise CrawlerError("--address joins a Ray cluster: it needs --backend ray")
        if self.name == "ray" and importlib.util.find_spec("ray") is None:  # found, not imported: that takes seconds
            raise CrawlerError('the ray backend needs Ray: pip install "crawler[ray]"')
        if self.name == "ray":
            address = joined_address(self.address)
            via = "from RAY_ADDRESS" if address != self.address else None
            if address == "auto":
                address, via = found_cluster(), "found by --address auto"
            if address is not None:
                check_speaks_ray(address, via)


Task = Callable[..., Any]


@dataclass(frozen=True)
class TaskTimes:
    """Where one task's time went, for `crawler bench --sweep`: instants on `time.monotonic`, which is one clock
    for every process of a machine (so not comparable across the nodes of a Ray cluster)."""

    worker: int  # pid of the process that ran the task
    began: float  # the task started, in the worker
    ended: float  # the task returned, in the worker
    cpu: float  # CPU seconds of the worker (all its threads) during the task
    received: float  # its result arrived in this process
    kept: float  # `on_result` returned (a study's row is written)


Outcome = tuple[Any, tuple[int, float, float, float]]  # a task's result, and (worker, began, ended, cpu)


def _timed(task: Task, values: tuple[object, ...]) -> Outcome:
    began, cpu = time.monotonic(), time.process_time()
    result = task(*values)
    return result, (os.getpid(), began, time.monotonic(), time.process_time() - cpu)


def run_tasks(
    task: Task,
    arguments: Sequence[tuple[object, ...]],
    backend: Backend,
    on_result: Callable[[int, Any], None],
    on_retry: Callable[[int], None] | None = None,
    on_times: Callable[[int, TaskTimes], None] | None = None,
) -> None:
    """Call `task(*arguments[i])` for every i on `backend`; `on_result(i, result)` runs here as each finishes,
    `on_retry(cells)` when a dead worker sends that many unfinished cells round again (local pool), and
    `on_times(i, times)` after `on_result`, with where the task's time went."""
    backend.check()
    if not arguments:
        return

    def deliver(index: int, outcome: Outcome) -> None:
        received = time.monotonic()
        result, (worker, began, ended, cpu) = outcome
        on_result(index, result)
        if on_times is not None:
            on_times(index, TaskTimes(worker, began, ended, cpu, received, time.monotonic()))

    if backend.name == "ray":
        _run_ray(task, arguments, backend, deliver)
    elif backend.jobs == 1:
        for index, values in enumerate(arguments):
            deliver(index, _timed(task, values))
    else:
        _run_pool(task, arguments, backend.jobs, deliver, on_retry)


# --- local: a process pool that survives a dead worker ---
_started: MutableSequence[int] | None = None  # in a worker: the pool's shared flags, one per cell, set when it starts


def _start_worker(started: MutableSequence[int], parent: int) -> None:
    global _started
    _started = started
    # Stop signals are the parent's to handle (it cancels the queue and kills the workers), not each worker's.
    for stop_signal in (signal.SIGINT, signal.SIGTERM):
        signal.signal(stop_signal, signal.SIG_IGN)
    # A parent killed outright cannot kill its workers: they would finish their cell, then wait for it forever.
    die_with_parent(parent)


def _run_marked(index: int, task: Task, values: tuple[object, ...]) -> Outcome:
    assert _started is not None  # set by _start_worker in every worker of the pool
    _started[index] = 1  # so that a dead worker charges the cells it had begun, and only those
    return _timed(task, values)


def _run_pool(
    task: Task,
    arguments: Sequence[tuple[object, ...]],
    jobs: int,
    on_result: Callable[[int, Outcome], None],
    on_retry: Callable[[int], None] | None,
) -> None:
    """A dead worker breaks the whole pool: every cell not finished by then is queued again on a new pool
    (an attempt is charged to each cell that had started), so each cell's result arrives exactly once."""
    attempts = [0] * len(arguments)
    waiting = list(range(len(arguments)))
    idle_rounds = 0  # pools in a row whose workers died before any cell started
    while waiting:
        charged = sum(attempts)
        waiting = _pool_round(task, arguments, jobs, waiting, attempts, on_result)
        if not waiting:
            return
        idle_rounds = idle_rounds + 1 if sum(attempts) == charged else 0
        if idle_rounds >= MAX_ATTEMPTS:
            raise CrawlerError(
                "the worker processes die before any cell starts (a script that runs a study must start it under "
                'if __name__ == "__main__":, since the workers are spawned); the finished cells are kept'
            )
        if on_retry is not None:
            on_retry(len(waiting))


def _pool_round(
    task: Task,
    arguments: Sequence[tuple[object, ...]],
    jobs: int,
    waiting: list[int],
    attempts: list[int],
    on_result: Callable[[int, Outcome], None],
) -> list[int]:
    """Run `waiting` on one pool; the cells to run again if a worker died, else []."""
    # Spawned workers: a forked MuJoCo/BLAS state is not safe.
    context = multiprocessing.get_context("spawn")
    started = context.Array("b", len(arguments), lock=False)
    pool = ProcessPoolExecutor(
        min(jobs, len(waiting)), mp_context=context, initializer=_start_worker, initargs=(started, os.getpid())
    )
    futures: dict[Future[Outcome], int] = {}
    try:
        futures = {pool.submit(_run_marked, index, task, arguments[index]): index for index in waiting}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
            for future in done:
                try:
                    result = future.result()
                except BrokenProcessPool:
                    continue  # collected below, with every other cell the broken pool did not finish
                on_result(futures.pop(future), result)
    except BaseException:
        # A failed cell or a stop: do not train the cells still queued, nor finish the running ones.
        _kill_workers(pool)
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True, cancel_futures=True)
    again = sorted(futures.values())  # a worker died: these did not finish
    for index in again:
        attempts[index] += started[index]
        if attempts[index] >= MAX_ATTEMPTS:
            raise CrawlerError(
                f"cell {index + 1} was running when a worker died, {attempts[index]} times (killed, or out of "
                "memory); the cells finished so far are kept: rerun the same command to go on"
            )
    return again


def _kill_workers(pool: ProcessPoolExecutor) -> None:
    workers = list((getattr(pool, "_processes", None) or {}).values())  # no public way to stop them
    for worker in workers:
        if worker.is_alive():
            worker.kill()


# --- ray: plain tasks, retried by Ray when their worker dies ---
def _run_ray(
    task: Task, arguments: Sequence[tuple[object, ...]], backend: Backend, on_result: Callable[[int, Outcome], None]
) -> None:
    # Lazy: ray (1 s) loads only for the ray backend
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started_here = not ray.is_initialized()
    watchdog = None  # stops the Ray started here should this process be killed outright
    if started_here:
        options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "logging_level": "ERROR"}
        if joined_address(backend.address) is None:
            options["num_cpus"] = backend.jobs
            watchdog = RayWatchdog(_ray_temp_dir())
        # ray.init installs its own SIGTERM handler (sys.exit(15)); leaving `stops_deferred` puts ours back, so a
        # stop exits 143. A stop during start-up is raised once Ray is up (and then shut down).
        try:
            with stopping.stops_deferred():
                context = ray.init(address=backend.address, **options)
            if watchdog is not None:
                # A Ray started here: ray.init's context is a RayContext, which ray types as its BaseContext.
                watchdog.watch(cast("_StartedRay", context).address_info["session_dir"])
        except SystemExit:  # Ray's own SIGTERM handler, while it starts: stop what it started, then as ours
            ray.shutdown()
            _close(watchdog)
            raise stopping.Stopped(signal.SIGTERM) from None
        except (ConnectionError, RuntimeError, ValueError) as exc:
            _close(watchdog)
            where = backend.address or "a local Ray"
            raise CrawlerError(f"could not start or join {where}: {str(exc).splitlines()[0]}") from None
    pending: list[Any] = []
    try:
        stopping.raise_if_stopped()
        remote = ray.remote(num_cpus=1, max_retries=MAX_ATTEMPTS - 1, retry_exceptions=False)(_timed)
        references = {remote.remote(task, values): index for index, values in enumerate(arguments)}
        pending = list(references)
        # Ray runs Python signal handlers inside its C++ wait, where an exception of ours breaks it: a stop only
        # sets a flag there, read between short waits.
        with stopping.stops_deferred():
            while pending:
                done, pending = ray.wait(pending, num_returns=1, timeout=0.5)
                stopping.raise_if_stopped()
                for reference in done:
                    on_result(references[reference], _ray_result(ray, reference, references[reference]))
    except BaseException:
        for reference in pending:
            ray.cancel(reference, force=True)
        raise
    finally:
        if started_here:
            ray.shutdown()
            _close(watchdog)


def _ray_temp_dir() -> Path:
    """Where a local Ray keeps its sessions ($RAY_TMPDIR/ray, $TMPDIR/ray on Linux, else /tmp/ray), as Ray
    computes it."""
    try:
        # Lazy: ray (1 s) loads only for the ray backend
        from ray._common.utils import get_default_ray_temp_dir
    except ImportError:  # moved: the watchdog still stops the session it is told of
        return Path("/tmp/ray")
    return Path(get_default_ray_temp_dir())


class _StartedRay(Protocol):
    """What `ray.init` returns for a Ray it starts (a RayContext): where the Ray keeps its session."""

    address_info: dict[str, str]


def _close(watchdog: RayWatchdog | None) -> None:
    if watchdog is not None:
        watchdog.close()


def _ray_result(ray: ModuleType, reference: ObjectRef[Outcome], index: int) -> Outcome:
    try:
        return ray.get(reference)
    except ray.exceptions.RayTaskError as exc:  # the cell itself failed: its own error (a CrawlerError, …)
        raise exc.as_instanceof_cause() from None
    except ray.exceptions.WorkerCrashedError:
        raise CrawlerError(
            f"cell {index + 1}'s Ray worker died {MAX_ATTEMPTS} times; the cells finished so far are kept: rerun "
            "the same command to go on"
        ) from None
    except ray.exceptions.RayError as exc:  # out of memory, a lost node or object, …
        raise CrawlerError(
            f"cell {index + 1} failed on Ray ({type(exc).__name__}: {str(exc).splitlines()[0][:200]}); the cells "
            "finished so far are kept: rerun the same command to go on"
        ) from None
