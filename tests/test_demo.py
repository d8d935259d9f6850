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
    printed = capsys.readouterr().out
    assert "rerun" in printed and "diagnosis: every closed loop controlled the robot" in printed
    assert results["failed_stages"] == {} and results["nmpc"]["model_stalls"] == 0


def test_a_failed_closed_loop_makes_the_demo_exit_non_zero_with_its_diagnosis(tmp_path, capsys,
                                                                               monkeypatch):
    # issue #35: the demo ended "total N s" and exit 0 whatever its closed loops did
    import rodocp.control.diagnosis as diagnosis

    monkeypatch.setattr(diagnosis, "diagnose", lambda controller, result: "forced failure")
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--trajectories", "4", "--targets", "1",
                 "--steps", "5", "--workers", "1", "--nmpc-nodes", "0"]) == 1
    assert "FAILED: linear MPC, target 0: forced failure" in capsys.readouterr().out
    results = json.loads((out / "results.json").read_text())  # the report is still written
    assert results["failed_stages"] == {"linear MPC, target 0": "forced failure"}
