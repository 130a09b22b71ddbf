"""docs/quickstart.ipynb runs from top to bottom, so the notebook never goes stale."""

from __future__ import annotations

from pathlib import Path

import pytest

NOTEBOOK = Path(__file__).resolve().parent.parent / "docs" / "quickstart.ipynb"


@pytest.mark.slow
def test_the_quickstart_notebook_runs_and_shows_the_gait(tmp_path: Path) -> None:
    nbformat = pytest.importorskip("nbformat", reason="the notebook test needs the dev extra: pip install '.[dev]'")
    from nbclient import NotebookClient

    notebook = nbformat.read(NOTEBOOK, as_version=4)
    # ipykernel's own "python3" kernel is this Python (the test's environment, with the project installed).
    client = NotebookClient(
        notebook, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
    outputs = [output for cell in notebook.cells if cell.cell_type == "code" for output in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "mm per decision" in text and "greedy_speed_m_per_decision" in text, text
    kinds = {kind for o in outputs if o.output_type in ("display_data", "execute_result") for kind in o["data"]}
    assert "image/png" in kinds and "text/html" in kinds  # the learning curve and the embedded video
