"""Checkpoint files: numpy arrays in one `.npz` (no pickle) with the JSON metadata as a 0-d string array,
written atomically. What goes in them is `TrainingRun`'s business; this module reads and writes the file.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from crawler.atomic import write_atomically
from crawler.errors import CrawlerError

CHECKPOINT_FORMAT = 1


def write_checkpoint(path: Path, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Write `meta` (JSON-able) and `arrays` to `path` atomically: a temporary sibling, then a rename."""
    document = {"meta": np.array(json.dumps({"format": CHECKPOINT_FORMAT, **meta})), **arrays}
    write_atomically(path, lambda handle: np.savez(handle, **document))


def read_checkpoint(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Load a checkpoint's arrays (no pickle) and its JSON metadata; a bad file is a `CrawlerError`."""
    if not path.is_file():
        raise CrawlerError(f"no checkpoint at {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
        meta = json.loads(str(arrays.pop("meta")))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise CrawlerError(f"checkpoint {path} is corrupt or not a crawler checkpoint ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise CrawlerError(f"checkpoint {path} has an unknown format; it was not written by this crawler")
    return arrays, meta
