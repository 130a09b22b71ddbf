"""The gait search's state file: never written with a non-finite number, and read back through its schema."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from crawler.errors import CrawlerError
from crawler.studies import gait_search
from crawler.studies.gait_search import STATE_FILE, GaitCoding, GaitSearchSettings, load_state, search_gaits


def test_a_state_with_a_non_finite_number_is_never_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A restart that scored NaN (a diverged gait, say) stops the search; the file keeps its last JSON state."""

    def nan_restart(env: object, coding: GaitCoding, *_: object) -> dict[str, object]:
        point = np.full(coding.size, 0.5)
        return {
            "restart": 0, "evaluations": 2, "simulated_seconds": 0.0, "best_score": math.nan,
            "best_x": point.tolist(), "gait": coding.gait(point).to_json(),
        }  # fmt: skip

    monkeypatch.setattr(gait_search, "_run_restart", nan_restart)
    with pytest.raises(CrawlerError, match="non-finite"):
        search_gaits(tmp_path, GaitSearchSettings(restarts=1, evaluations=2, harmonics=1))
    text = (tmp_path / STATE_FILE).read_text()
    assert "NaN" not in text and json.loads(text)["restarts"] == []
    assert load_state(tmp_path)["restarts"] == []  # the file it kept passes the schema
