"""Where a study's cells run: `local`, a pool of spawned worker processes on this machine, or `ray`, plain Ray
tasks on a local Ray or an existing cluster. Both call the same pure `run_cell`, so a cell's result does not
depend on the backend; both retry a cell whose worker died, and stop every worker on Ctrl-C or SIGTERM.

Plain tasks, not Ray Tune: a cell is one function call with no trial state to checkpoint, schedule or stop
early, so Tune's trial machinery would only add start-up time and a results folder of its own beside ours.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import socket
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from crawler.errors import CrawlerError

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
        if self.name == "ray":
            try:
                import ray  # noqa: F401
            except ImportError:
                raise CrawlerError('the ray backend needs Ray: pip install "crawler[ray]"') from None
        if self.address not in (None, "auto"):
            _check_reachable(self.address)


def _check_reachable(address: str) -> None:
    """Fail fast on a cluster address nothing answers at: `ray.init` retries such an address for minutes."""
    host, colon, port = address.removeprefix("ray://").rpartition(":")
    if not colon or not port.isdigit():
        raise CrawlerError(f"--address takes auto, HOST:PORT or ray://HOST:PORT, got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=ADDRESS_TIMEOUT).close()
    except OSError as exc:
        raise CrawlerError(f"no Ray cluster answers at {address} ({exc.strerror or exc})") from None


ADDRESS_TIMEOUT = 5.0  # seconds to wait for a cluster's port to answer


Task = Callable[..., Any]


def run_tasks(
    task: Task,
    arguments: Sequence[tuple],
    backend: Backend,
    on_result: Callable[[int, Any], None],
    on_retry: Callable[[int], None] | None = None,
) -> None:
    """Call `task(*arguments[i])` for every i on `backend`; `on_result(i, result)` runs here as each finishes,
    `on_retry(cells)` when a dead worker sends that many unfinished cells round again (local pool)."""
    backend.check()
    if not arguments:
        return
    if backend.name == "ray":
        _run_ray(task, arguments, backend, on_result)
    elif backend.jobs == 1:
        for index, values in enumerate(arguments):
            on_result(index, task(*values))
    else:
        _run_pool(task, arguments, backend.jobs, on_result, on_retry)


# --- local: a process pool that survives a dead worker ---
def _start_worker() -> None:
    # Stop signals are the parent's to handle (it cancels the queue and kills the workers), not each worker's.
    for stop_signal in (signal.SIGINT, signal.SIGTERM):
        signal.signal(stop_signal, signal.SIG_IGN)


def _run_pool(
    task: Task,
    arguments: Sequence[tuple],
    jobs: int,
    on_result: Callable[[int, Any], None],
    on_retry: Callable[[int], None] | None,
) -> None:
    """A dead worker breaks the whole pool: every cell not finished by then is queued again on a new pool
    (counted as an attempt for the cells that were running), so each cell's result arrives exactly once."""
    attempts = [0] * len(arguments)
    waiting = list(range(len(arguments)))
    while waiting:
        waiting = _pool_round(task, arguments, jobs, waiting, attempts, on_result)
        if waiting and on_retry is not None:
            on_retry(len(waiting))


def _pool_round(
    task: Task,
    arguments: Sequence[tuple],
    jobs: int,
    waiting: list[int],
    attempts: list[int],
    on_result: Callable[[int, Any], None],
) -> list[int]:
    """Run `waiting` on one pool; the cells to run again if a worker died, else []."""
    # Spawned workers: a forked MuJoCo/BLAS state is not safe.
    context = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(min(jobs, len(waiting)), mp_context=context, initializer=_start_worker)
    futures: dict[Future, int] = {}
    started: set[int] = set()  # handed to a worker (polled each second): a dead pool charges only these
    try:
        futures = {pool.submit(task, *arguments[index]): index for index in waiting}
        pending = set(futures)
        while pending:
            started.update(futures[future] for future in pending if future.running())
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
        attempts[index] += index in started
        if attempts[index] >= MAX_ATTEMPTS:
            raise CrawlerError(
                f"cell {index + 1}'s worker died {attempts[index]} times (killed, or out of memory); the cells "
                "finished so far are kept: rerun the same command to go on"
            )
    return again


def _kill_workers(pool: ProcessPoolExecutor) -> None:
    workers = list((getattr(pool, "_processes", None) or {}).values())  # no public way to stop them
    for worker in workers:
        if worker.is_alive():
            worker.kill()


# --- ray: plain tasks, retried by Ray when their worker dies ---
def _run_ray(task: Task, arguments: Sequence[tuple], backend: Backend, on_result: Callable[[int, Any], None]) -> None:
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started_here = not ray.is_initialized()
    if started_here:
        options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "logging_level": "ERROR"}
        if backend.address is None:
            options["num_cpus"] = backend.jobs
        try:
            ray.init(address=backend.address, **options)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = backend.address or "a local Ray"
            raise CrawlerError(f"could not start or join {where}: {str(exc).splitlines()[0]}") from None
    remote = ray.remote(num_cpus=1, max_retries=MAX_ATTEMPTS - 1, retry_exceptions=False)(task)
    references = {remote.remote(*values): index for index, values in enumerate(arguments)}
    pending = list(references)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for reference in done:
                try:
                    result = ray.get(reference)
                except ray.exceptions.WorkerCrashedError:
                    raise CrawlerError(
                        f"cell {references[reference] + 1}'s Ray worker died {MAX_ATTEMPTS} times; the cells "
                        "finished so far are kept: rerun the same command to go on"
                    ) from None
                except ray.exceptions.RayTaskError as exc:
                    raise exc.as_instanceof_cause() from None
                on_result(references[reference], result)
    except BaseException:
        for reference in pending:
            ray.cancel(reference, force=True)
        raise
    finally:
        if started_here:
            ray.shutdown()
