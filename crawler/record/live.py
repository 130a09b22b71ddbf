"""Where a recording also streams while it is written (a live viewer), and a free port for it. No rerun here:
the CLI checks its viewer flags without loading rerun."""

from __future__ import annotations

import socket
from dataclasses import dataclass
from urllib.parse import quote


def free_port() -> int:
    """A port on 127.0.0.1 that nothing listens on now (for a viewer's data stream)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@dataclass(frozen=True)
class LiveView:
    """Where a recording also streams while it is written: the native viewer (`kind` "spawn") or the web viewer
    served on localhost (`kind` "web", its page on `web_port`); `grpc_port` is the stream's own port."""

    kind: str
    grpc_port: int
    web_port: int | None = None

    @property
    def grpc_url(self) -> str:
        return f"rerun+http://127.0.0.1:{self.grpc_port}/proxy"

    @property
    def page_url(self) -> str:
        """The address a browser opens (web only): the viewer's page, told where the stream is."""
        return f"http://127.0.0.1:{self.web_port}/?url={quote(self.grpc_url, safe='')}"
