"""Whether a Ray address is a Ray cluster, checked in seconds before `ray.init` is asked to join it: `ray.init`
retries an address where nothing answers, something else does (an HTTP server) or packets vanish for minutes,
printing its RPC warnings."""

from __future__ import annotations

import contextlib
import logging
import os
import socket
import sys
import time
from collections.abc import Iterator

from crawler.errors import CrawlerError


def joined_address(address: str | None) -> str | None:
    """The cluster `ray.init` will join: RAY_ADDRESS, where set, wins over `--address` (and over starting one)."""
    return os.environ.get("RAY_ADDRESS") or address


def found_cluster() -> str | None:
    """The cluster `--address auto` finds (the last `ray start` on this machine, or a running one), as Ray finds
    it; None where Ray's lookup has moved (then `ray.init` alone decides)."""
    try:
        # Lazy: ray (1 s) loads only for the ray backend
        from ray._private.services import canonicalize_bootstrap_address
    except ImportError:
        return None
    ray_logger = logging.getLogger("ray")  # its warning of several clusters found is not our one line
    level = ray_logger.level
    ray_logger.setLevel(logging.ERROR)
    try:
        return canonicalize_bootstrap_address("auto")
    except ConnectionError as exc:
        raise CrawlerError(f"--address auto: {str(exc).splitlines()[0]}") from None
    finally:
        ray_logger.setLevel(level)


ADDRESS_TIMEOUT = 2.0  # seconds for a cluster's port to connect and answer, in all (a Ray GCS answers in ms)
# HTTP/2's client connection preface and an empty SETTINGS frame (RFC 9113, 3.4 and 6.5): a gRPC server, as
# Ray's GCS and its client server are, answers with a SETTINGS frame of its own; an HTTP/1 server does not.
HTTP2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + bytes([0, 0, 0, 4, 0, 0, 0, 0, 0])
HTTP2_SETTINGS = 4  # the frame type, the fourth byte of a frame's 9-byte header
# Seconds a Ray GCS has to tell its cluster id (it does in milliseconds); Ray's own default is 30 s per try.
GCS_TIMEOUT = 3.0
GCS_TIMEOUT_VARIABLE = "RAY_py_gcs_connect_timeout_s"


def check_speaks_ray(address: str, via: str | None = None) -> None:
    """Fail fast, in one line, on an address where nothing answers or something that is not Ray does (an HTTP
    server): `ray.init` retries such an address for minutes, printing its RPC warnings. A cluster with TLS on
    (RAY_USE_TLS) speaks TLS first, so there only the connection is checked. `via` says where the address came
    from, when not from --address."""
    named = address if via is None else f"{address} ({via})"
    host, colon, port = address.removeprefix("ray://").rpartition(":")
    if not colon or not port.isdigit() or not host:
        raise CrawlerError(f"--address takes auto, HOST:PORT or ray://HOST:PORT, got {address!r}")
    deadline = time.monotonic() + ADDRESS_TIMEOUT
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=ADDRESS_TIMEOUT) as connection:
            if os.environ.get("RAY_USE_TLS", "0").lower() in ("1", "true"):
                return
            connection.settimeout(max(0.1, deadline - time.monotonic()))
            connection.sendall(HTTP2_PREFACE)
            answer = _receive(connection, 9, deadline)
    except OSError as exc:
        raise CrawlerError(f"no Ray cluster answers at {named} ({exc.strerror or exc})") from None
    if len(answer) < 9 or answer[3] != HTTP2_SETTINGS:
        said = f"it answers {answer[:12]!r}…" if answer else f"it says nothing within {ADDRESS_TIMEOUT:g} s"
        raise CrawlerError(
            f"{named} is not a Ray cluster: {said}, not gRPC (HTTP/2) as a Ray head's GCS port (6379 by default) "
            "and client port (ray://HOST:10001) do"
        )
    if not address.startswith("ray://"):  # a GCS port: it must answer a GCS request too, not only gRPC's hello
        _check_gcs_answers(address, named)


def _check_gcs_answers(address: str, named: str) -> None:
    """A `CrawlerError` unless the GCS at `address` tells its cluster id within `GCS_TIMEOUT`: an address that
    answers gRPC's SETTINGS and then swallows every request kept `ray.init` retrying for minutes."""
    previous = os.environ.get(GCS_TIMEOUT_VARIABLE)
    os.environ[GCS_TIMEOUT_VARIABLE] = f"{GCS_TIMEOUT:g}"  # the probe's deadline; Ray reads it on import
    try:
        with _quiet_stderr():  # Ray's C++ client logs its time-out on descriptor 2: not our one line
            # Lazy: ray (1 s) loads only for an address to join
            from ray._raylet import GcsClient  # type: ignore[attr-defined]  # not in its stub

            GcsClient(address=address).cluster_id  # noqa: B018 - the request is the check
    except Exception as exc:  # Ray's RpcError and its kin, whatever the version names them
        raise CrawlerError(
            f"{named} is not a Ray cluster: it accepts gRPC but answers no GCS request within {GCS_TIMEOUT:g} s "
            f"({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})"
        ) from None
    finally:
        if previous is None:
            os.environ.pop(GCS_TIMEOUT_VARIABLE, None)
        else:
            os.environ[GCS_TIMEOUT_VARIABLE] = previous


@contextlib.contextmanager
def _quiet_stderr() -> Iterator[None]:
    """Descriptor 2 to /dev/null for the block (what a C++ library writes there), then back."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _receive(connection: socket.socket, size: int, deadline: float) -> bytes:
    """Up to `size` bytes, fewer if the peer closes or stops sending before `deadline`."""
    answer = b""
    while len(answer) < size:
        connection.settimeout(max(0.01, deadline - time.monotonic()))
        try:
            chunk = connection.recv(size - len(answer))
        except (TimeoutError, ConnectionResetError):  # an HTTP/1 server may reset after its error reply
            break
        if not chunk:
            break
        answer += chunk
    return answer
