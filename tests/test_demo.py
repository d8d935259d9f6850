"""`rodocp demo` (the README's main command) runs end to end and writes its report."""

import json

from rodocp.cli import main


def test_demo_writes_a_report(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--trajectories", "4", "--targets", "1",
                 "--steps", "10", "--workers", "1"]) == 0
    report = (out / "report.md").read_text()
    assert "| target seed |" in report and "![summary](summary.png)" in report
    results = json.loads((out / "results.json").read_text())
    assert results["closed_loop"][0]["initial_mse"] > 0
    assert results["nmpc"]["initial_mse"] > 0 and "| NMPC |" in report
    for name in ("summary.png", "target_0.png", "target_0.rrd", "koopman_projected.npz",
                 "nmpc_target_0.rrd"):
        assert (out / name).stat().st_size > 0
    assert "rerun" in capsys.readouterr().out
