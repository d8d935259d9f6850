"""The README: its results table is the one generated from the committed results, and its
example runs as written."""

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))

import results_table  # noqa: E402


def test_readme_results_table_is_generated_from_the_results_files():
    text = (ROOT / "README.md").read_text()
    assert results_table.readme_table(text) == results_table.table(), (
        "README.md's results table is stale: run python tools/results_table.py --write")
    quality = results_table.readme_table(text, results_table.QUALITY_BEGIN,
                                         results_table.QUALITY_END)
    assert quality == results_table.quality_table(), (
        "README.md's control-quality table is stale: run python tools/results_table.py --write")
    # the realistic rows lead: the control-quality table comes before the paper's claims
    assert text.index(results_table.QUALITY_BEGIN) < text.index(results_table.BEGIN)
    control = results_table.CONTROL_DOC.read_text()
    assert results_table.readme_table(control, results_table.SCENARIO_BEGIN,
                                      results_table.SCENARIO_END) == (
        results_table.scenario_table()), (
        "docs/control.md's scenario table is stale: run python tools/results_table.py --write")
    compare = results_table.COMPARE_DOC.read_text()
    assert results_table.readme_table(compare, results_table.COMPARE_BEGIN,
                                      results_table.COMPARE_END) == (
        results_table.compare_example_table()), (
        "docs/compare.md's table is stale: run python tools/results_table.py --write")


def test_control_quality_cells_never_show_a_figure_below_the_floor():
    row = {"final_rms_mm_median": 0.2, "final_rms_mm_p90": 3.4, "runs": 3, "failed_runs": 1}
    assert results_table.quality_cell(row, 0.5, 50) == "≤ 0.5 (3.4) [3 targets], 1 failed"
    assert results_table.quality_cell(dict(row, runs=50, failed_runs=0), 1e-3, 50) == "0.2 (3.4)"
    assert results_table.quality_cell(dict(row, runs=1, failed_runs=0), 1e-3, 50) == (
        "0.2 (3.4) [1 target]")


def test_readme_is_a_short_front_page():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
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
