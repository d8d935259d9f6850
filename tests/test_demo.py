"""`rodocp demo` (the README's main command): two presets of `rodocp compare`, on the paper's
dynamics and on the full physics, that run end to end and write one report with a verdict
line per part."""

import json

import pytest

from rodocp.cli import main
from rodocp.compare import controllers as ctl

TINY = ["--trajectories", "4", "--targets", "1", "--steps", "10", "--workers", "1"]


def test_demo_writes_a_report_of_both_dynamics(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), *TINY]) in (0, 1)
    text = capsys.readouterr().out
    report = (out / "report.md").read_text()
    for dynamics, title in (("paper", "## The paper's dynamics"), ("full", "## The full physics")):
        results = json.loads((out / dynamics / "results.json").read_text())
        # the demo's NMPC is the refresh-3 real-time iteration
        assert results["settings"]["controllers"] == [ctl.KOOPMAN, ctl.RTI_MULTI, ctl.OPEN_LOOP]
        assert results["robot"] == "tendon_1seg" and results["dynamics"] == dynamics
        assert results["scenario"]["name"] == "realistic"
        assert results["table"][ctl.RTI_MULTI]["model_stalls"] == 0
        assert title in report and f"({dynamics}/report.md)" in report
        for name in ("error_over_time.png", "rollouts/koopman.rrd", "rollouts/nmpc.rrd"):
            assert (out / dynamics / name).stat().st_size > 0
    assert report.count("**Verdict.** ") == 2 and text.count("verdict: ") == 2
    # a second demo in the folder reuses its runs; other settings start them afresh
    main(["demo", "--out", str(out), *TINY])
    assert "to go" not in capsys.readouterr().out
    main(["demo", "--out", str(out), *TINY[:-4], "--steps", "8", "--workers", "1",
          "--controllers", "open-loop"])
    assert "starting its runs afresh" in capsys.readouterr().out


def test_the_verdict_says_whether_the_koopman_mpc_controls_the_robot():
    from rodocp.cli.demo import verdict

    def row(median, failures=()):
        return {"final_rms_mm_median": median, "failed_runs": len(failures), "runs": 3,
                "failures": [{"seed": s, "reason": "ended at 9 mm, farther: the controller "
                                                  "did not control the robot"}
                             for s in failures]}

    works = {"table": {ctl.KOOPMAN: row(2.0), ctl.OPEN_LOOP: row(8.0), ctl.RTI_MULTI: row(0.1)}}
    assert verdict(works, "X") == ("X: the Koopman MPC controls the robot, as the paper says: "
                                   "2 mm median final RMS, 4× closer than the open loop's 8 mm; "
                                   "nmpc 0.1 mm.")
    fails = {"table": {ctl.KOOPMAN: row(None, (1, 2)), ctl.OPEN_LOOP: row(8.0)}}
    assert verdict(fails, "Y").startswith("Y: the Koopman MPC does not control the robot: 2 of "
                                          "its 3 runs failed (target 1: ended at 9 mm")


def test_the_demo_can_run_ipopt_as_its_nmpc(monkeypatch, tmp_path):
    import rodocp.cli.demo as demo

    seen = []

    def fake(robot, out, settings, args, name, **kw):
        seen.append(settings.names)
        raise SystemExit(0)  # nothing needs to run

    monkeypatch.setattr(demo, "run_comparison", fake)
    with pytest.raises(SystemExit):
        main(["demo", "--nmpc", "ipopt", "--out", str(tmp_path / "d")])
    assert seen == [(ctl.KOOPMAN, ctl.NMPC, ctl.OPEN_LOOP)]


def test_a_controller_failing_everywhere_makes_the_demo_exit_non_zero(tmp_path, capsys,
                                                                      monkeypatch):
    # issue #35: the demo ended "total N s" and exit 0 whatever its closed loops did
    import rodocp.control.diagnosis as diagnosis

    monkeypatch.setattr(diagnosis, "diagnose", lambda controller, result: "forced failure")
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), *TINY, "--controllers", "open-loop"]) == 1
    err = capsys.readouterr().err
    assert "FAILED on every target (paper dynamics): open loop" in err
    results = json.loads((out / "full" / "results.json").read_text())  # still written
    assert results["failing_controllers"] == {ctl.OPEN_LOOP: "forced failure"}


def test_the_demo_never_deletes_a_run_log_it_did_not_write(tmp_path, capsys):
    out = tmp_path / "mine"
    assert main(["compare", "tendon_1seg", "--dynamics", "paper", "--out", str(out / "paper"),
                 *TINY, "--controllers", "open-loop"]) == 0
    log = (out / "paper" / "runs.jsonl").read_text()
    assert main(["demo", "--out", str(out), *TINY[:-4], "--steps", "8", "--workers", "1"]) == 2
    assert "run by 'rodocp compare' with other settings" in capsys.readouterr().err
    assert (out / "paper" / "runs.jsonl").read_text() == log
