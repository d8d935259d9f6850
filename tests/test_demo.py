"""`rodocp demo` (the README's main command): a preset of `rodocp compare` that runs end to end
and writes its report."""

import json

from rodocp.cli import main
from rodocp.compare import controllers as ctl

TINY = ["--trajectories", "4", "--targets", "1", "--steps", "10", "--workers", "1"]


def test_demo_writes_a_report(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), *TINY]) == 0
    report = (out / "report.md").read_text()
    assert "| koopman (data-driven) |" in report and "| nmpc |" in report
    results = json.loads((out / "results.json").read_text())
    # the demo's NMPC is the refresh-3 real-time iteration
    assert results["settings"]["controllers"] == [ctl.KOOPMAN, ctl.RTI_MULTI, ctl.OPEN_LOOP]
    assert results["robot"] == "tendon_2seg" and results["scenario"]["name"] == "ideal"
    assert results["table"][ctl.RTI_MULTI]["model_stalls"] == 0
    for name in ("error_over_time.png", "rollouts/koopman.rrd", "rollouts/nmpc.rrd"):
        assert (out / name).stat().st_size > 0
    assert "report:" in capsys.readouterr().out
    # a second demo in the folder reuses its runs; other settings start them afresh
    assert main(["demo", "--out", str(out), *TINY]) == 0
    assert "to go" not in capsys.readouterr().out
    assert main(["demo", "--out", str(out), *TINY[:-4], "--steps", "8", "--workers", "1",
                 "--controllers", "open-loop"]) == 0
    assert "starting its runs afresh" in capsys.readouterr().out


def test_the_demo_can_run_ipopt_as_its_nmpc(monkeypatch):
    import rodocp.cli.demo as demo

    seen = {}
    monkeypatch.setattr(demo, "run_comparison",
                        lambda robot, out, settings, args, name, **kw: seen.update(
                            names=settings.names) or 0)
    assert main(["demo", "--nmpc", "ipopt"]) == 0
    assert seen["names"] == (ctl.KOOPMAN, ctl.NMPC, ctl.OPEN_LOOP)


def test_a_controller_failing_everywhere_makes_the_demo_exit_non_zero(tmp_path, capsys,
                                                                      monkeypatch):
    # issue #35: the demo ended "total N s" and exit 0 whatever its closed loops did
    import rodocp.control.diagnosis as diagnosis

    monkeypatch.setattr(diagnosis, "diagnose", lambda controller, result: "forced failure")
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), *TINY, "--controllers", "open-loop"]) == 1
    assert "FAILED on every target: open loop: forced failure" in capsys.readouterr().err
    results = json.loads((out / "results.json").read_text())  # the report is still written
    assert results["failing_controllers"] == {ctl.OPEN_LOOP: "forced failure"}
