"""Checkpoint files: numpy arrays in one uncompressed `.npz` (no pickle) with the JSON metadata as a 0-d string
array, written atomically. Reading checks every array's header (name, dtype, shape, and that the file really
holds that many bytes) before loading anything, so a damaged or hostile file is refused, not allocated.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from crawler.atomic import write_atomically
from crawler.errors import CrawlerError
from crawler.limits import memory_budget

CHECKPOINT_FORMAT = 1
MAX_META_BYTES = 64 << 20  # the JSON metadata: hyperparameters, counters, the RNG state; never near this


def write_checkpoint(path: Path, meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Write `meta` (JSON-able) and `arrays` to `path` atomically: a temporary sibling, then a rename."""
    document = {"meta": np.array(json.dumps({"format": CHECKPOINT_FORMAT, **meta})), **arrays}
    write_atomically(path, lambda handle: np.savez(handle, **document))


def read_checkpoint(path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Load a checkpoint's arrays (no pickle) and its JSON metadata; a bad file is a `CrawlerError`.

    What the arrays must hold (names, shapes against the run) is `TrainingRun`'s to check; here every member
    must be a plain numeric or string array whose header matches the bytes stored.
    """
    if not path.is_file():
        raise CrawlerError(f"no checkpoint at {path}")
    try:
        with zipfile.ZipFile(path) as archive:
            for member in archive.infolist():
                _check_member(archive, member, path)
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
        meta = json.loads(str(arrays.pop("meta")))
    except CrawlerError:
        raise
    except (OSError, ValueError, KeyError, EOFError, MemoryError, RecursionError, zipfile.BadZipFile) as exc:
        raise CrawlerError(f"checkpoint {path} is corrupt or not a crawler checkpoint ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != CHECKPOINT_FORMAT:
        raise CrawlerError(f"checkpoint {path} has an unknown format; it was not written by this crawler")
    return arrays, meta


def _check_member(archive: zipfile.ZipFile, member: zipfile.ZipInfo, path: Path) -> None:
    name = member.filename.removesuffix(".npy")
    if member.compress_type != zipfile.ZIP_STORED:
        raise CrawlerError(f"checkpoint {path}: {name} is compressed; the crawler writes plain arrays")
    with archive.open(member) as handle:
        version = np.lib.format.read_magic(handle)
        read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, _, dtype = read_header(handle)
        header_bytes = handle.tell()
    if dtype.hasobject or dtype.kind not in "biufU":
        raise CrawlerError(f"checkpoint {path}: {name} has dtype {dtype}, not a plain numeric array")
    nbytes = int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    limit = MAX_META_BYTES if name == "meta" else memory_budget()
    if nbytes > limit or nbytes != member.file_size - header_bytes:
        raise CrawlerError(
            f"checkpoint {path}: {name} claims shape {shape} ({nbytes:,} bytes) but the file holds "
            f"{member.file_size - header_bytes:,}; the checkpoint is corrupt"
        )
