"""The README: its results table is the one generated from the committed results, and its
example runs as written."""

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

import results_table  # noqa: E402

STALE = "is stale: run python tools/results_table.py --write"


def test_readme_results_table_is_generated_from_the_results_files():
    text = (ROOT / "README.md").read_text()
    t = results_table
    assert t.readme_table(text, t.FRONT_BEGIN, t.FRONT_END) == t.front_table(), (
        f"README.md's front table {STALE}")
    assert t.readme_table(text, t.CLAIMS_BEGIN, t.CLAIMS_END) == t.claims_table(), (
        f"README.md's claims table {STALE}")
    # the realistic rows lead: "how close" comes before the paper's claims
    assert text.index(t.FRONT_BEGIN) < text.index(t.CLAIMS_BEGIN)
    reproducing = t.REPRODUCING_DOC.read_text()
    assert t.readme_table(reproducing) == t.table(), f"docs/reproducing.md's claims {STALE}"
    control = t.CONTROL_DOC.read_text()
    assert t.readme_table(control, t.QUALITY_BEGIN, t.QUALITY_END) == t.quality_table(), (
        f"docs/control.md's control-quality table {STALE}")
    assert t.readme_table(control, t.SCENARIO_BEGIN, t.SCENARIO_END) == t.scenario_table(), (
        f"docs/control.md's scenario table {STALE}")
    compare = results_table.COMPARE_DOC.read_text()
    assert results_table.readme_table(compare, results_table.COMPARE_BEGIN,
                                      results_table.COMPARE_END) == (
        results_table.compare_example_table()), (
        "docs/compare.md's table is stale: run python tools/results_table.py --write")
    learned = results_table.LEARNED_DOC.read_text()
    assert results_table.readme_table(learned, results_table.LEARNED_BEGIN,
                                      results_table.LEARNED_END) == (
        results_table.learned_table()), (
        "docs/learned.md's table is stale: run python tools/results_table.py --write")
    assert results_table.readme_table(learned, results_table.LEARNED_MODELS_BEGIN,
                                      results_table.LEARNED_MODELS_END) == (
        results_table.learned_models_table()), (
        "docs/learned.md's models table is stale: run python tools/results_table.py --write")


def test_control_quality_cells_never_show_a_figure_below_the_floor():
    row = {"final_rms_mm_median": 0.2, "final_rms_mm_p90": 3.4, "runs": 3, "failed_runs": 1}
    assert results_table.quality_cell(row, 0.5, 50) == "≤ 0.5 (3.4) [3 targets], 1 failed"
    assert results_table.quality_cell(dict(row, runs=50, failed_runs=0), 1e-3, 50) == "0.2 (3.4)"
    assert results_table.quality_cell(dict(row, runs=1, failed_runs=0), 1e-3, 50) == (
        "0.2 (3.4) [1 target]")


def test_readme_is_a_short_front_page():
    """Read in two minutes (issue #38): at most 120 lines, two tables of at most 7 columns, no
    cell longer than 80 characters, one figure."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 120
    rows = [line for line in text.splitlines() if line.startswith("|")]
    assert sum(1 for r in rows if set(r) <= set("|-")) == 2  # two tables
    for row in rows:
        cells = row.strip().strip("|").split("|")
        assert len(cells) <= 7, row
        assert all(len(c.strip()) <= results_table.MAX_CELL for c in cells), row
    assert len(re.findall(r"!\[", text)) == 1
    for link in re.findall(r"\]\(((?:docs|studies)/[^)]+)\)", text):
        assert (ROOT / link).is_file(), link


def test_readme_example_runs(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    example = text.split("## Example", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    namespace: dict = {}
    exec(compile(example, "README.md example", "exec"), namespace)  # noqa: S102
    assert namespace["result"].summary()["reduction"] > 100
    assert namespace["nmpc"].mse[-1] < namespace["nmpc"].mse[0]
    assert (tmp_path / "koopman.rrd").stat().st_size > 1000
