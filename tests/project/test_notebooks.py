"""Every notebook in notebooks/ runs top to bottom (nbclient, a real Jupyter kernel)."""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).resolve().parents[2] / "notebooks").glob("*.ipynb"))


def test_notebooks_are_indexed():
    readme = (NOTEBOOKS[0].parent / "README.md").read_text()
    assert len(NOTEBOOKS) >= 5
    for nb in NOTEBOOKS:
        assert nb.name in readme, f"{nb.name} is not listed in notebooks/README.md"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes(path, tmp_path):
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    # an investigation shows what it found: at least one inline figure
    figures = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
               if "image/png" in o.get("data", {})]
    assert figures, f"{path.name} draws no figure"
    # and they only use the public API
    src = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    assert "forcealloc.formulations" not in src and "from forcealloc." not in src
