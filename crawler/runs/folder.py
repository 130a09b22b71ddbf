"""A training run's folder: config.json, checkpoint.npz, metrics.csv and the rerun recording(s).

Folders are never silently overwritten: a new run needs a folder that does not exist or is empty.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crawler.atomic import write_text_atomically
from crawler.errors import CrawlerError
from crawler.runs.config import RunConfig
from crawler.runs.loop import TrainingRun


@dataclass(frozen=True)
class RunFolder:
    """The files of one run in `path`; `create` makes a new folder, `open` finds an existing one."""

    path: Path

    @property
    def config_file(self) -> Path:
        return self.path / "config.json"

    @property
    def checkpoint_file(self) -> Path:
        return self.path / "checkpoint.npz"

    @property
    def metrics_file(self) -> Path:
        return self.path / "metrics.csv"

    def recording_file(self, from_decision: int = 0) -> Path:
        """The recording of the segment that started at `from_decision` (resumed runs add segments)."""
        return self.path / ("recording.rrd" if from_decision == 0 else f"recording-from-{from_decision}.rrd")

    def recordings(self) -> list[Path]:
        return sorted(self.path.glob("recording*.rrd"), key=lambda p: (len(p.name), p.name))

    @staticmethod
    def default_path(logs: Path, agent: str, seed: int) -> Path:
        return logs / f"{agent}-seed{seed}-{time.strftime('%Y%m%d-%H%M%S')}"

    @classmethod
    def create(cls, path: Path) -> RunFolder:
        """Make a new, empty run folder, or fail with a clear message (exists, not writable)."""
        if path.exists() and (not path.is_dir() or any(path.iterdir())):
            raise CrawlerError(f"run folder {path} already exists and is not empty; pick another or use --resume")
        try:
            path.mkdir(parents=True, exist_ok=True)
            probe = path / ".write-test"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            raise CrawlerError(f"cannot write the run folder {path}: {exc.strerror or exc}") from None
        return cls(path)

    @classmethod
    def open(cls, path: Path) -> RunFolder:
        """An existing run folder, for --resume and replay."""
        folder = cls(path)
        if not path.is_dir():
            raise CrawlerError(f"no run folder at {path}")
        if not folder.config_file.is_file():
            raise CrawlerError(f"{path} is not a run folder: it has no config.json")
        return folder

    def write_config(self, config: RunConfig, extra: dict[str, Any] | None = None) -> None:
        document = {"run": config.to_json(), "versions": software_versions(), **(extra or {})}
        write_text_atomically(self.config_file, json.dumps(document, indent=2) + "\n")

    def update_config(self, config: RunConfig) -> None:
        """Rewrite the run part of config.json (a resumed run's new total), keeping everything else."""
        document = json.loads(self.config_file.read_text())
        document["run"] = config.to_json()
        write_text_atomically(self.config_file, json.dumps(document, indent=2) + "\n")

    def read_config(self) -> RunConfig:
        try:
            document = json.loads(self.config_file.read_text())
            return RunConfig.from_json(document["run"])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise CrawlerError(f"{self.config_file} is not a valid run configuration ({exc})") from None

    def load_run(self) -> TrainingRun:
        """The run as its checkpoint left it: config, agent, environment state, history (close it when done)."""
        return TrainingRun.from_checkpoint(self.checkpoint_file, self.read_config())


def load_run(path: str | Path) -> TrainingRun:
    """The finished (or stopped) run in the run folder `path`, e.g. `load_run(p).greedy_policy()`."""
    return RunFolder.open(Path(path)).load_run()


def software_versions() -> dict[str, str]:
    """Versions that matter for repeating a run."""
    import gymnasium
    import mujoco

    import crawler

    return {
        "crawler": crawler.__version__,
        "mujoco": mujoco.__version__,
        "gymnasium": gymnasium.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }
