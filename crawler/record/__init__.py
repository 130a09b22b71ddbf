"""All rerun calls of the project, in this package (tests/test_layout.py holds it to that): training recordings
and gait replays (`recording`), their layouts (`layout`), the tables and their images (`tables`), and where a
recording streams live (`live`).

Names load on first use, so that the CLI can check its viewer flags (`LiveView`, `free_port`) without importing
rerun, 0.5 s of every command.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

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
    "training_series": "layout",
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
    "POSES_IN_FULL": "thinning",
    "POSE_PERIOD": "thinning",
    "POSE_WINDOW": "thinning",
    "Recording": "recording",
    "recorded_poses": "thinning",
    "thinned": "thinning",
}

__all__ = sorted(_FACE)

__getattr__ = lazy_face(__name__, _FACE)

if TYPE_CHECKING:  # the names above as mypy reads them; at run time each loads on first use
    from crawler.record.layout import BACKGROUND_RGB as BACKGROUND_RGB
    from crawler.record.layout import MAX_Q_TITLE as MAX_Q_TITLE
    from crawler.record.layout import VISITS_TITLE as VISITS_TITLE
    from crawler.record.layout import replay_blueprint as replay_blueprint
    from crawler.record.layout import training_blueprint as training_blueprint
    from crawler.record.layout import training_series as training_series
    from crawler.record.live import LiveView as LiveView
    from crawler.record.live import free_port as free_port
    from crawler.record.recording import APPLICATION_ID as APPLICATION_ID
    from crawler.record.recording import CONTACT_MARGIN as CONTACT_MARGIN
    from crawler.record.recording import DISTANCE_SERIES as DISTANCE_SERIES
    from crawler.record.recording import LIVE_PERIOD as LIVE_PERIOD
    from crawler.record.recording import LIVE_SERIES_PERIOD as LIVE_SERIES_PERIOD
    from crawler.record.recording import PATH_POINTS as PATH_POINTS
    from crawler.record.recording import PATH_ROWS_PER_SECOND as PATH_ROWS_PER_SECOND
    from crawler.record.recording import Recording as Recording
    from crawler.record.tables import ACTION_ARROWS as ACTION_ARROWS
    from crawler.record.tables import ACTION_CLASSES as ACTION_CLASSES
    from crawler.record.tables import MIN_SHOWN_Q as MIN_SHOWN_Q
    from crawler.record.tables import TableGrids as TableGrids
    from crawler.record.tables import grid_image as grid_image
    from crawler.record.tables import table_grids as table_grids
    from crawler.record.thinning import POSE_PERIOD as POSE_PERIOD
    from crawler.record.thinning import POSE_WINDOW as POSE_WINDOW
    from crawler.record.thinning import POSES_IN_FULL as POSES_IN_FULL
    from crawler.record.thinning import recorded_poses as recorded_poses
    from crawler.record.thinning import thinned as thinned
