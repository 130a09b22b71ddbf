"""Where a recording's bytes go: its .rrd file, complete only with rerun's footer, and a live viewer's sinks."""

from __future__ import annotations

from pathlib import Path

import rerun as rr

from crawler.record.live import LiveView

# A complete .rrd file ends with rerun's footer: this magic and a 4-byte version (rerun 0.41's RRF2 format).
# A file that does not was cut short (a full disk) after rerun's writer thread stopped, which rerun only logs.
RRD_FOOTER_MAGIC = b"RRF2FOOT"
FLUSH_SECONDS = 300  # the most `close` waits for rerun's writer: a full disk makes an unbounded flush wait forever


def ends_with_footer(path: Path) -> bool:
    """Whether the .rrd file at `path` ends with rerun's footer (False if it cannot be read)."""
    try:
        with open(path, "rb") as handle:
            handle.seek(max(0, path.stat().st_size - 12))
            return handle.read(12)[:8] == RRD_FOOTER_MAGIC
    except OSError:
        return False


def live_sinks(live: LiveView) -> list[rr.GrpcSink | rr.GrpcServerSink]:
    """The sinks of a live view: a spawned native viewer's, or a gRPC server the web viewer connects to."""
    if live.kind == "spawn":
        rr.spawn(port=live.grpc_port, connect=False, hide_welcome_screen=True)
        return [rr.GrpcSink(live.grpc_url)]
    return [rr.GrpcServerSink(bind_ip="127.0.0.1", port=live.grpc_port)]
