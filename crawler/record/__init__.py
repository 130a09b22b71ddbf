"""All rerun calls of the project, in this package (tests/test_layout.py holds it to that): training recordings
and gait replays (`recording`), their layouts (`layout`), the tables and their images (`tables`), and where a
recording streams live (`live`).

Names load on first use, so that the CLI can check its viewer flags (`LiveView`, `free_port`) without importing
rerun, 0.5 s of every command.
"""

from __future__ import annotations

import os

from crawler.lazy import lazy_face

# rerun's own log lines (one per failed write) would flood stderr; its errors reach us as exceptions, which
# become one line. A user who wants them sets RUST_LOG. Set here, before any module of the package imports rerun.
os.environ.setdefault("RUST_LOG", "off")

_FACE = {
    "LiveView": "live",
    "free_port": "live",
    "BACKGROUND_RGB": "layout",
    "MAX_Q_TITLE": "layout",
    "VISITS_TITLE": "layout",
    "replay_blueprint": "layout",
    "training_blueprint": "layout",
    "ACTION_ARROWS": "tables",
    "ACTION_CLASSES": "tables",
    "MIN_SHOWN_Q": "tables",
    "TableGrids": "tables",
    "grid_image": "tables",
    "table_grids": "tables",
    "APPLICATION_ID": "recording",
    "CONTACT_MARGIN": "recording",
    "DISTANCE_SERIES": "recording",
    "LIVE_PERIOD": "recording",
    "LIVE_SERIES_PERIOD": "recording",
    "PATH_POINTS": "recording",
    "PATH_ROWS_PER_SECOND": "recording",
    "POSES_IN_FULL": "recording",
    "POSE_PERIOD": "recording",
    "POSE_WINDOW": "recording",
    "Recording": "recording",
    "recorded_poses": "recording",
    "thinned": "recording",
}

__all__ = sorted(_FACE)

__getattr__ = lazy_face(__name__, _FACE)
