"""The notebooks are executed, so that they never rot."""

from pathlib import Path

import jupytext
import nbclient
import pytest

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.py"))


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_executes(path, tmp_path):
    notebook = jupytext.read(path)
    client = nbclient.NotebookClient(
        notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()  # raises CellExecutionError, with the cell and its traceback, if a cell fails
    assert any(
        o.get("output_type") in ("stream", "display_data")
        for c in notebook.cells
        for o in c.get("outputs", [])
    )


def test_there_is_a_notebook():
    assert any(p.stem == "01_paper_figure" for p in NOTEBOOKS)
