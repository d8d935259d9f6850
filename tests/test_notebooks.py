"""The tutorials in notebooks/ execute without errors, and the committed copies (which the
docs render with their outputs) are fresh: the cells of tools/make_notebooks.py, with the
outputs a fresh run gives."""

import sys
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
sys.path.insert(0, str(ROOT / "tools"))

import make_notebooks  # noqa: E402


def output_kinds(nb) -> list[list[str]]:
    """Per code cell, the kinds of its outputs: printed text, images, other rich output."""
    kinds = []
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        cell_kinds = []
        for out in cell.get("outputs", []):
            if out["output_type"] == "stream":
                if out["name"] == "stdout":  # stderr carries progress and compile messages,
                    cell_kinds.append("stdout")  # which depend on the terminal and the cache
            elif out["output_type"] in ("display_data", "execute_result"):
                cell_kinds.append("image" if "image/png" in out["data"] else "text")
            else:
                cell_kinds.append(out["output_type"])
        kinds.append(sorted(set(cell_kinds)))
    return kinds


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_executes_and_the_committed_copy_is_fresh(path, tmp_path):
    committed = nbformat.read(path, as_version=4)
    source = make_notebooks.notebook(make_notebooks.NOTEBOOKS[path.stem])
    assert [c.source for c in committed.cells] == [c.source for c in source.cells], (
        f"{path.name} differs from tools/make_notebooks.py: run python tools/make_notebooks.py")
    fresh = make_notebooks.execute(source, tmp_path)
    errors = [o for c in fresh.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    assert "error" not in str(output_kinds(committed))
    assert output_kinds(committed) == output_kinds(fresh), (
        f"{path.name}'s stored outputs are stale: run python tools/make_notebooks.py")
    assert any("image" in kinds for kinds in output_kinds(committed))


def test_there_are_tutorials():
    assert sorted(p.stem for p in NOTEBOOKS) == sorted(make_notebooks.NOTEBOOKS)
