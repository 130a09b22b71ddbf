"""J. Processes a study starts never outlive it: a kill -9 of a sweep leaves no pool worker (nor, where the sweep
started a local Ray, any Ray process), and a Ray address that does not speak Ray's protocol is refused in one
line within 5 s."""

from __future__ import annotations

import contextlib
import http.server
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from polling import cpu_seconds, descendants, wait_for

from crawler.studies.ray_address import ADDRESS_TIMEOUT
from hostile.commands import QUICK, TIMEOUT, assert_one_line_error, crawler, kill_group, start

ANSWER_SECONDS = 5  # an address that is not Ray's is refused within this, start-up included


def _alive(pid: int) -> bool:
    """Not gone and not a zombie (a zombie has ended; only its exit status waits for its new parent)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _sweep(tmp_path: Path, *extra: object) -> list[object]:
    """A sweep of two cells that each train for minutes, on the classic robot (its yardstick takes a second, the
    physics robot's tens of seconds on a loaded machine)."""
    return [
        "sweep", "--robot", "classic", "--grid", "agent=qlearning", "--seeds", "2", "--decisions", "10000000",
        "--eval-interval", "10000", "--output-dir", tmp_path / "sweep", *extra,
    ]  # fmt: skip


def _kill_parent_and_wait(process: subprocess.Popen, seconds: float) -> list[str]:
    """kill -9 the command; the processes below it that are still alive `seconds` later (then killed, so that a
    failing case leaves nothing behind either)."""
    below = descendants(process.pid)
    os.kill(process.pid, signal.SIGKILL)
    process.wait(TIMEOUT)
    deadline = time.monotonic() + seconds
    while any(_alive(pid) for pid in below) and time.monotonic() < deadline:
        time.sleep(0.05)
    survivors = [f"{pid}: {command[:120]}" for pid, command in below.items() if _alive(pid)]
    for pid in below:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGKILL)
    return survivors


@pytest.mark.slow  # 5-12 s: the sweep's imports and yardstick, then two workers' imports, on 2 loaded cores
def test_j_kill_9_of_a_sweep_leaves_no_pool_worker(tmp_path: Path) -> None:
    process = start(*_sweep(tmp_path, "--jobs", "2"), cwd=tmp_path)
    try:
        # The workers are spawned after the yardstick: wait until two of them are past their imports, in a cell.
        def two_workers_busy() -> bool:
            return sum(cpu_seconds(pid) >= 0.8 for pid in descendants(process.pid)) >= 2

        wait_for(two_workers_busy, TIMEOUT, "two pool workers in their cells", process)
        survivors = _kill_parent_and_wait(process, 5)
    finally:
        kill_group(process)
    assert not survivors, f"left running after kill -9 of the sweep: {survivors}"


def test_j_a_worker_whose_parent_is_gone_ends_by_the_fallback_watch(tmp_path: Path) -> None:
    """Where the kernel has no parent-death signal, a thread polls the parent: an orphan ends within a second."""
    grandchild = (
        "import sys, threading, time; from crawler.studies.orphans import _end_when_orphaned; "
        "threading.Thread(target=_end_when_orphaned, args=(int(sys.argv[1]),), daemon=True).start(); "
        "print('watching', flush=True); time.sleep(60)"
    )
    child = (
        f"import os, subprocess, sys, time; p = subprocess.Popen([sys.executable, '-c', {grandchild!r}, "
        "str(os.getpid())]); print(p.pid, flush=True); time.sleep(60)"
    )
    parent = subprocess.Popen([sys.executable, "-c", child], stdout=subprocess.PIPE, text=True, cwd=tmp_path)
    orphan = 0
    try:
        orphan = int(parent.stdout.readline())  # type: ignore[union-attr]
        assert parent.stdout.readline().strip() == "watching"  # type: ignore[union-attr]
        parent.kill()
        parent.wait(TIMEOUT)
        wait_for(lambda: not _alive(orphan), 5, "the orphaned worker's end")
    finally:
        parent.kill()
        if orphan:
            with contextlib.suppress(ProcessLookupError):
                os.kill(orphan, signal.SIGKILL)


# --- Ray ---


@contextlib.contextmanager
def _server(silent: bool = False) -> Iterator[str]:
    """HOST:PORT of an HTTP/1 server on loopback, or (`silent`) of a socket that accepts and says nothing."""
    if not silent:
        http_server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
        http_server.RequestHandlerClass.log_message = lambda *args: None  # type: ignore[method-assign]
        threading.Thread(target=http_server.serve_forever, daemon=True).start()
        try:
            yield f"127.0.0.1:{http_server.server_address[1]}"
        finally:
            http_server.shutdown()
            http_server.server_close()
        return
    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen()
        yield f"127.0.0.1:{silent.getsockname()[1]}"


def _free_port() -> str:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return f"127.0.0.1:{probe.getsockname()[1]}"


def _timed_refusal(address: str, tmp_path: Path, env_extra: dict[str, str] | None = None) -> tuple[str, float]:
    began = time.monotonic()
    result = crawler(
        *_sweep(tmp_path, "--backend", "ray", "--address", address), cwd=tmp_path, timeout=QUICK, env_extra=env_extra
    )
    seconds = time.monotonic() - began
    line = assert_one_line_error(result, 2)
    assert not (tmp_path / "sweep").exists(), "the refused sweep made its folder"
    return line, seconds


@pytest.fixture(scope="module")
def start_up_seconds(tmp_path_factory: pytest.TempPathFactory) -> float:
    """How long the command takes to refuse an address it need not contact (a malformed one): its start-up, on
    this machine under its current load."""
    line, seconds = _timed_refusal("head", tmp_path_factory.mktemp("malformed"))
    assert "--address takes auto, HOST:PORT or ray://HOST:PORT" in line, line
    return seconds


def _ray_sweep_refusing(
    address: str, tmp_path: Path, start_up_seconds: float, env_extra: dict[str, str] | None = None
) -> str:
    """Refused in one line, within 5 s; on a loaded machine, within the address check's 2 s (and 2 s to spare)
    beyond twice what the command's start-up alone takes now (a start-up varies with the load by that much):
    far below the 22 s to 150 s Ray itself took to give up."""
    line, seconds = _timed_refusal(address, tmp_path, env_extra)
    allowed = max(ANSWER_SECONDS, 2 * start_up_seconds + ADDRESS_TIMEOUT + 2)
    assert seconds <= allowed, f"refused after {seconds:.1f} s (at most {allowed:.1f}): {line}"
    return line


@pytest.mark.needs("ray")
def test_j_ray_address_where_an_http_server_answers_exit2(tmp_path: Path, start_up_seconds: float) -> None:
    with _server() as address:
        line = _ray_sweep_refusing(address, tmp_path, start_up_seconds)
    assert f"{address} is not a Ray cluster: it answers" in line, line


@pytest.mark.needs("ray")
def test_j_ray_address_that_accepts_and_says_nothing_exit2(tmp_path: Path, start_up_seconds: float) -> None:
    with _server(silent=True) as address:
        line = _ray_sweep_refusing(address, tmp_path, start_up_seconds)
    assert f"{address} is not a Ray cluster" in line and "says nothing" in line, line


@pytest.mark.needs("ray")
def test_j_ray_address_where_nothing_listens_exit2(tmp_path: Path, start_up_seconds: float) -> None:
    address = _free_port()
    line = _ray_sweep_refusing(address, tmp_path, start_up_seconds)
    assert f"no Ray cluster answers at {address}" in line, line


@pytest.mark.needs("ray")
def test_j_ray_address_from_the_environment_is_checked_too_exit2(tmp_path: Path, start_up_seconds: float) -> None:
    """RAY_ADDRESS overrides --address inside ray.init: the address checked is the one Ray would join."""
    with _server() as address:
        line = _ray_sweep_refusing("auto", tmp_path, start_up_seconds, env_extra={"RAY_ADDRESS": address})
    assert f"{address} (from RAY_ADDRESS) is not a Ray cluster" in line, line


@contextlib.contextmanager
def _swallowing_server() -> Iterator[str]:
    """HOST:PORT of a server that answers gRPC's hello (an HTTP/2 SETTINGS frame) and then swallows every byte:
    packets that vanish past the handshake. `ray.init` waited on it for minutes."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()

    def swallow(connection: socket.socket) -> None:
        with contextlib.suppress(OSError), connection:
            connection.recv(64)
            connection.sendall(bytes([0, 0, 0, 4, 0, 0, 0, 0, 0]))
            while connection.recv(65536):
                pass

    def serve() -> None:
        with contextlib.suppress(OSError):  # the listener closed: the case is over
            while True:
                threading.Thread(target=swallow, args=(listener.accept()[0],), daemon=True).start()

    threading.Thread(target=serve, daemon=True).start()
    try:
        yield f"127.0.0.1:{listener.getsockname()[1]}"
    finally:
        listener.close()


SWALLOWED_SECONDS = 10  # the handshake check (2 s), Ray's import and a GCS request's deadline (3 s), start-up


@pytest.mark.needs("ray")
def test_j_ray_address_that_swallows_requests_is_refused_within_10_s(tmp_path: Path) -> None:
    with _swallowing_server() as address:
        line, seconds = _timed_refusal(address, tmp_path)
    assert f"{address} is not a Ray cluster" in line and "answers no GCS request" in line, line
    assert seconds <= SWALLOWED_SECONDS, f"refused after {seconds:.1f} s: {line}"


@pytest.mark.slow  # a local Ray takes about 5 s to start, and its workers as long again
@pytest.mark.needs("ray")
def test_j_kill_9_of_a_ray_sweep_leaves_no_ray_process(tmp_path: Path) -> None:
    process = start(*_sweep(tmp_path, "--backend", "ray", "--jobs", "2"), cwd=tmp_path)
    try:

        def two_ray_workers_busy() -> bool:
            below = descendants(process.pid)
            return sum("ray::" in command and cpu_seconds(pid) >= 0.5 for pid, command in below.items()) >= 2

        wait_for(two_ray_workers_busy, 90, "two Ray workers in their cells", process)
        survivors = _kill_parent_and_wait(process, 10)
    finally:
        kill_group(process)
    assert not survivors, f"left running after kill -9 of the Ray sweep: {survivors}"
