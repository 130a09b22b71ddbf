"""A study's results as one append-only CSV table: a row per finished cell with its full configuration, seed,
metrics, learning curve and software versions, so the table alone rebuilds every report and a rerun of the
same study skips the cells it holds. Only the parent process appends, one whole row at a time.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import platform
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from crawler.atomic import append_text, write_text_atomically
from crawler.envs import EnvConfig
from crawler.errors import CrawlerError
from crawler.runs import RunConfig
from crawler.runs.folder import software_versions
from crawler.studies.cells import SeedResult

TABLE_FILE = "results.csv"
COLUMNS = [
    "cell_id",  # hash of the configuration, seed, threshold and yardstick: what makes two rows the same cell
    "label",
    "agent",
    "seed",
    "decisions",
    "yardstick_m_per_decision",
    "threshold_fraction",
    "decisions_to_stable",
    "reached",
    "decisions_to_forward",
    "final_speed_m_per_decision",
    "final_fraction_of_optimal",
    "final_gait_m_per_decision",
    "cumulative_regret_m",
    "decisions_per_second",
    "divergences",
    "hyperparameters",  # JSON, as given (the agent's defaults fill the rest)
    "env",  # JSON: EnvConfig
    "run",  # JSON: the other RunConfig fields (evaluation settings)
    "final_gait",  # JSON
    "curve",  # JSON: decisions, greedy speeds, cumulative regret and reward at each evaluation
    "versions",  # JSON
    "worker",  # host:pid that trained the cell
]


def cell_id(config: RunConfig, threshold: float, yardstick: float) -> str:
    """The cell's identity: every field of its run, and the threshold and yardstick it is measured against (a
    yardstick the oracle has since improved makes new cells). Fields at their defaults are left out, so a field
    added later (at its default) keeps the ids of a table's cells; a changed default reuses the old rows."""
    identity = {"run": _changed_fields(config), "threshold": float(threshold), "yardstick": float(yardstick)}
    text = json.dumps(identity, sort_keys=True, default=list)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _changed_fields(instance: Any) -> dict[str, Any]:
    """The fields not at their defaults, under their file keys (`schema.dump`'s), so a renamed field keeps ids."""
    changed = {}
    for item in dataclasses.fields(instance):
        key = item.metadata.get("key", item.name)
        value = getattr(instance, item.name)
        if dataclasses.is_dataclass(value):
            changed[key] = _changed_fields(value)
            continue
        if item.default is not dataclasses.MISSING:
            default = item.default
        elif item.default_factory is not dataclasses.MISSING:
            default = item.default_factory()
        else:
            default = dataclasses.MISSING  # a required field: always part of the identity
        if value != default:
            changed[key] = value
    return changed


def table_row(result: SeedResult, threshold: float, worker: str = "") -> list[str]:
    """The table's row of a finished cell (the result must carry the config it ran)."""
    config = result.config
    if config is None:
        raise CrawlerError("a result without its run configuration cannot enter a table")
    run = {k: v for k, v in dataclasses.asdict(config).items() if k not in ("hyperparameters", "env_config")}
    curve = {
        "decisions": result.curve_decisions.tolist(),
        "speeds": result.curve_speeds.tolist(),
        "regret": result.curve_regret.tolist(),
        "reward": result.curve_reward.tolist(),
    }
    return [
        cell_id(config, threshold, result.yardstick),
        result.label,
        result.agent,
        str(result.seed),
        str(result.decisions),
        repr(result.yardstick),
        repr(threshold),
        "" if result.decisions_to_stable is None else str(result.decisions_to_stable),
        str(int(result.reached)),
        "" if result.decisions_to_forward is None else str(result.decisions_to_forward),
        repr(result.final_speed),
        repr(result.final_fraction),
        repr(result.final_gait_speed),
        repr(result.cumulative_regret),
        repr(result.decisions_per_second),
        str(result.divergences),
        _json(config.hyperparameters),
        _json(dataclasses.asdict(config.env_config)),
        _json(run),
        _json(result.final_gait),
        _json(curve),
        _json(software_versions()),
        worker,
    ]


def _json(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=True)


def _csv_text(rows: Iterable[list[str]], header: bool) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    if header:
        writer.writerow(COLUMNS)
    writer.writerows(rows)
    return buffer.getvalue()


class ResultsTable:
    """The append-only table of one study folder.

    Args:
        path: the CSV file; created with its header (and its folder) if missing. A partial last line (a crash
            mid-append) is cut off when the table is opened, since that cell's result never counted.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.worker = f"{platform.node()}:{os.getpid()}"
        if not self.path.exists():
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise CrawlerError(f"cannot write {self.path}: {exc.strerror or exc}") from None
            write_text_atomically(self.path, _csv_text([], header=True))
        self._cut_partial_line()
        self.results: dict[str, SeedResult] = self._read()

    def _cut_partial_line(self) -> None:
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with open(self.path, "r+b") as handle:
                handle.truncate(data.rfind(b"\n") + 1)

    def _read(self) -> dict[str, SeedResult]:
        try:
            with open(self.path, newline="") as handle:
                reader = csv.DictReader(handle)
                if reader.fieldnames != COLUMNS:
                    raise CrawlerError(
                        f"{self.path} is not a results table of this version (its columns differ); "
                        "pick another --output-dir"
                    )
                results: dict[str, SeedResult] = {}
                for number, row in enumerate(reader, start=2):
                    key, result = _result_of(row, f"{self.path}, line {number}")
                    results.setdefault(key, result)  # a cell counts once, whatever the file holds
                return results
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise CrawlerError(f"cannot read {self.path}: {exc}") from None

    def append(self, result: SeedResult, threshold: float) -> bool:
        """Add a finished cell (one fsynced write); False, and nothing written, if the table holds it already."""
        key = cell_id(result.config, threshold, result.yardstick)  # type: ignore[arg-type]
        if key in self.results:
            return False
        append_text(self.path, _csv_text([table_row(result, threshold, self.worker)], header=False))
        self.results[key] = result
        return True


def _result_of(row: dict[str, str], where: str) -> tuple[str, SeedResult]:
    try:
        run = json.loads(row["run"])
        config = RunConfig(
            **run, hyperparameters=json.loads(row["hyperparameters"]), env_config=EnvConfig(**json.loads(row["env"]))
        )
        curve = json.loads(row["curve"])
        result = SeedResult(
            agent=row["agent"],
            seed=int(row["seed"]),
            decisions=int(row["decisions"]),
            yardstick=float(row["yardstick_m_per_decision"]),
            decisions_to_stable=_optional_int(row["decisions_to_stable"]),
            reached=row["reached"] == "1",
            decisions_to_forward=_optional_int(row["decisions_to_forward"]),
            final_speed=float(row["final_speed_m_per_decision"]),
            final_fraction=float(row["final_fraction_of_optimal"]),
            cumulative_regret=float(row["cumulative_regret_m"]),
            decisions_per_second=float(row["decisions_per_second"]),
            divergences=int(row["divergences"]),
            final_gait=json.loads(row["final_gait"]),
            final_gait_speed=float(row["final_gait_m_per_decision"]),
            curve_decisions=np.array(curve["decisions"], dtype=int),
            curve_speeds=np.array(curve["speeds"], dtype=float),
            curve_regret=np.array(curve["regret"], dtype=float),
            curve_reward=np.array(curve["reward"], dtype=float),
            label=row["label"],
            config=config,
        )
        key = cell_id(config, float(row["threshold_fraction"]), result.yardstick)
    except (KeyError, TypeError, ValueError, json.JSONDecodeError) as exc:
        raise CrawlerError(f"{where}: a damaged row ({type(exc).__name__}: {exc}); mend or remove it") from None
    if key != row["cell_id"] or (result.agent, result.seed, result.decisions) != (
        config.agent,
        config.seed,
        config.decisions,
    ):
        raise CrawlerError(f"{where}: the row disagrees with its own configuration; mend or remove it")
    if not math.isfinite(result.yardstick):
        raise CrawlerError(f"{where}: the yardstick is not a number; mend or remove the row")
    return key, result


def _optional_int(text: str) -> int | None:
    return None if text == "" else int(text)
