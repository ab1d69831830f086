"""The notebooks are executed, so that they never rot.

Each executed notebook is also written, with its outputs, to docs/gallery/NAME.ipynb (git-ignored),
where the documentation site's gallery renders it without executing it again (mkdocs.yml).
"""

from pathlib import Path

import jupytext
import nbclient
import nbformat
import pytest

# Notebooks and documentation pages: the slow tier (docs/developing.md).
pytestmark = pytest.mark.slow

ROOT = Path(__file__).parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.py"))
GALLERY = ROOT / "docs" / "gallery"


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
    # For the site's gallery; written whole and then renamed, so that a reader never sees half of it.
    GALLERY.mkdir(exist_ok=True)
    partial = GALLERY / f".{path.stem}.ipynb.partial"
    nbformat.write(notebook, partial)
    partial.replace(GALLERY / f"{path.stem}.ipynb")


def test_there_is_a_notebook():
    assert any(p.stem == "01_paper_figure" for p in NOTEBOOKS)
