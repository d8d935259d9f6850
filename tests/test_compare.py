"""``rodocp compare`` (issue #36): Koopman MPC against nonlinear MPC on a robot the package does
not ship, in the realistic scenario, end to end; its report, rollouts, resume and failures.

The robot is a nitinol rod with the topology of ``tendon_1seg`` (so it reuses its compiled
code); the settings are tiny (6 trajectories per true robot, 2 targets of 30 steps), so the
figures say nothing about the controllers, only that the numbers in the report are the runs'.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from conftest import run, verify_rrd

from rodocp.compare import controllers as ctl
from rodocp.compare.summary import summarize_runs
from rodocp.compare.world import world, world_key

TINY = ["--scenario", "realistic", "--targets", "2", "--steps", "30", "--trajectories", "6",
        "--workers", "1"]


def report_table(path) -> dict[str, list[str]]:
    """The report's table: cells by controller (first column)."""
    rows = {}
    for line in path.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("| ") and not line.startswith("| controller") and len(cells) == 7:
            rows[cells[0].split(" (")[0].removesuffix(" ✗")] = cells
    return rows


def test_compare_on_a_new_robot_reports_its_runs(robot_toml, tmp_path, capsys):
    out = tmp_path / "cmp"
    code, text, err = run(["compare", robot_toml, "--out", out, *TINY,
                           "--controllers", "koopman,nmpc,oracle"], capsys)
    assert code == 0, err
    results = json.loads((out / "results.json").read_text())
    assert results["robot"] == "nitinol_1seg" and results["scenario"]["name"] == "realistic"
    assert results["command"].startswith("rodocp compare") and results["commit"]
    assert set(results["models"]) == {"true robot 0 (nitinol_1seg_true0)",
                                      "true robot 1 (nitinol_1seg_true1)"}
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert len(runs) == 6 and all(r["commit"] for r in runs)
    table = report_table(out / "report.md")
    for short in ("koopman", "nmpc", "oracle"):
        name = ctl.ALIASES[short]
        row = results["table"][name]
        finals = [r["final_rms_mm"] for r in sorted(runs, key=lambda r: r["seed"])
                  if r["controller"] == name]
        # the table is the runs' median (p90), in mm
        assert row["final_rms_mm"] == finals
        assert row["final_rms_mm_median"] == pytest.approx(np.median(finals), rel=1e-12)
        assert table[short][1] == (f"{row['final_rms_mm_median']:.3g} "
                                   f"({row['final_rms_mm_p90']:.3g})")
        assert table[short][4] == f"{results['failures'][name]['failed']} / 2"
    assert table["nmpc"][6] == str(results["table"][ctl.RTI_MULTI]["cut_short_solves"])
    assert (out / "error_over_time.png").stat().st_size > 10_000
    rollouts = [out / p for p in results["rollouts"].values()]
    assert len(rollouts) == 3
    verify_rrd(*rollouts)
    assert "report:" in text and "koopman (data-driven)" in text


def test_an_interrupted_comparison_resumes_to_the_uninterrupted_results(robot_toml, tmp_path,
                                                                        capsys, monkeypatch):
    from rodocp.compare import comparison

    argv = [*TINY, "--controllers", "koopman,oracle"]
    code, _, err = run(["compare", robot_toml, "--out", tmp_path / "whole", *argv], capsys)
    assert code == 0, err
    whole = json.loads((tmp_path / "whole" / "results.json").read_text())

    calls = []
    real = comparison._run_item

    def stopped_after_two(item):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(item)
        return real(item)

    monkeypatch.setattr(comparison, "_run_item", stopped_after_two)
    part = tmp_path / "part"
    code, text, _ = run(["compare", robot_toml, "--out", part, *argv], capsys)
    assert code == 130 and "2 finished runs are kept" in text
    assert len((part / "runs.jsonl").read_text().splitlines()) == 2
    monkeypatch.setattr(comparison, "_run_item", real)
    code, _, err = run(["compare", robot_toml, "--out", part, *argv], capsys)
    assert code == 2 and "--resume" in err  # a log is never overwritten silently
    code, text, err = run(["compare", robot_toml, "--out", part, *argv, "--resume"], capsys)
    assert code == 0, err
    assert "2 closed loops of 30 steps to go (2 in the log;" in text
    resumed = json.loads((part / "results.json").read_text())
    for name in whole["table"]:
        for key in ("seeds", "final_rms_mm", "rms_mm_median", "settle_steps_median"):
            assert resumed["table"][name][key] == whole["table"][name][key]
    code, _, err = run(["compare", robot_toml, "--out", part, *TINY[:-4], "--steps", "20",
                        "--workers", "1", "--resume"], capsys)
    assert code == 2 and "other settings" in err and "steps: 30 before, 20 now" in err


def test_a_controller_that_fails_everywhere_fails_the_command(robot_toml, tmp_path, capsys,
                                                              monkeypatch):
    """A controller that pulls the robot away from every target: diagnosed, exit status 1."""
    from rodocp.control import TargetTensions

    wrong = "wrong tensions"

    def make(settings, nominal, plant, target, model):  # 8 N on the tendon needed least
        u = np.zeros(nominal.num_tendons)
        u[np.argmin(target.tensions)] = 8.0
        return TargetTensions(nominal.num_tendons, u)

    monkeypatch.setitem(ctl.CONTROLLERS, wrong, ctl.ControllerEntry(
        "wrong", wrong, ctl.HoldSettings(), make, needs_target=True))
    monkeypatch.setitem(ctl.ALIASES, "wrong", wrong)
    code, text, err = run(["compare", robot_toml, "--out", tmp_path / "cmp", *TINY,
                           "--controllers", "wrong,oracle"], capsys)
    assert code == 1
    assert "FAILED on every target: wrong tensions: the shape ended farther from the target" in err
    report = (tmp_path / "cmp" / "report.md").read_text()
    assert "## Controllers that failed on every target" in report
    table = report_table(tmp_path / "cmp" / "report.md")
    assert table["wrong"][4] == "2 / 2" and table["wrong"][1] == "failed (failed)"
    assert "| wrong ✗ |" in report


@pytest.mark.parametrize(("argv", "message"), [
    (["--controllers", "koopman,mpc"], "unknown controller 'mpc'"),
    (["--controllers", "nmpc,nmpc"], "listed twice"),
    (["--targets", "0"], "--targets must be an integer >= 1"),
    (["--trajectories", "2"], "--trajectories must be an integer >= 4"),
    (["--workers", "0"], "--workers must be >= 1"),
])
def test_compare_rejects_bad_options_before_any_work(robot_toml, tmp_path, capsys, argv,
                                                     message):
    code, _, err = run(["compare", robot_toml, "--out", tmp_path / "cmp", *argv], capsys)
    assert code == 2 and message in err
    assert not (tmp_path / "cmp").exists()


def test_the_world_cycles_true_robots_and_the_rows_cap_at_the_floor():
    worlds = [world("realistic", s) for s in range(5)]
    assert [w.seed for w in worlds] == [0, 1, 2, 0, 1]
    assert world_key(worlds[1]) == "true1_m1_p0g_noise0.5mm"
    # without parameter errors every target runs on the one nominal robot
    assert {world_key(world("noisy", s)) for s in range(3)} == {"nominal_noise0.5mm"}
    assert world("mismatch", 4, mismatch=2.0, payload_g=20).payload_g == 20.0
    run = {"error": None, "final_rms_mm": 0.1, "settle_steps": None, "solves_seconds": [0.01],
           "initial_mse": 1e-2, "final_mse": 1e-12, "failed_solves": 0, "rms_mm": [1.0, 0.1],
           "seed": 0}
    row = summarize_runs([run, dict(run, seed=1, settle_steps=3, final_rms_mm=0.3),
                          dict(run, seed=2)], noise_mm=0.5)
    assert row["settle_steps_median"] is None and row["settled_fraction"] == pytest.approx(1 / 3)
    # the reduction is capped at the sensor's floor σ²: 1e-2 m² / (0.5 mm)²
    assert row["median_reduction_capped"] == pytest.approx(1e-2 / 0.25e-6)


def test_two_robots_never_share_a_cache_entry(robot_toml):
    """Data and models are keyed by the true robot's spec hash, not its name."""
    from dataclasses import replace

    import rodocp
    from rodocp.compare.data import data_path

    robot = rodocp.load_robot(robot_toml)
    other = replace(robot, segments=(replace(robot.segments[0], length=0.61),))
    w = world("realistic", 0)
    paths = {data_path("D", w.true_robot(r), w, 6) for r in (robot, other)}
    assert len(paths) == 2 and all(re.search(r"_[0-9a-f]{12}_c[0-9a-f]{10}\.zarr$", str(p))
                                   for p in paths)


def test_compare_runs_its_closed_loops_on_a_dask_cluster(robot_toml, tmp_path, capsys):
    out = tmp_path / "cmp"
    code, _, err = run(["compare", robot_toml, "--out", out, "--scenario", "mismatch",
                        "--targets", "2", "--steps", "10", "--controllers", "open-loop,oracle",
                        "--scheduler", "local", "--workers", "2"], capsys)
    assert code == 0, err
    runs = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    assert sorted((r["controller"], r["seed"]) for r in runs) == [
        (ctl.OPEN_LOOP, 0), (ctl.OPEN_LOOP, 1), (ctl.ORACLE, 0), (ctl.ORACLE, 1)]
    assert {r["true_robot"] for r in runs} == {0, 1}


def test_each_learned_controller_names_the_model_it_needs(tmp_path):
    from rodocp.compare.controllers import CONTROLLERS, resolve_controllers
    from rodocp.compare.data import MECHANICAL, STRAIN_KINDS, ensure_true_model

    names = resolve_controllers("strain-rti,strain-dagger,strain-mechanical")
    assert [CONTROLLERS[n].model for n in names] == [*STRAIN_KINDS, MECHANICAL]
    # every data-driven controller's model is a kind ensure_true_model makes
    assert {s.model for s in CONTROLLERS.values() if s.data_driven} == {
        "koopman", *STRAIN_KINDS, MECHANICAL, "calibrated"}
    with pytest.raises(ValueError, match="kind must be one of koopman, strain, "
                                         "strain-dagger, strain-mechanical, calibrated, got "
                                         "'neural'"):
        ensure_true_model(tmp_path, None, world("ideal", 0), 6, kind="neural")


def test_the_background_compile_ends_quietly_on_ctrl_c(monkeypatch, capsys):
    import signal

    from rodocp.compare import comparison

    def interrupted(*args):
        raise KeyboardInterrupt

    monkeypatch.setattr("rodocp.compare.controllers.make_controller", interrupted)
    before = signal.getsignal(signal.SIGINT)
    try:
        comparison._prepare(None, [ctl.RTI_MULTI])  # returns, no traceback
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
    assert capsys.readouterr().err == ""


def test_a_controller_that_raises_on_one_target_is_one_failed_run(robot_toml, tmp_path,
                                                                  capsys, monkeypatch):
    """Issue #45: one exception ended the whole comparison with a traceback and no report."""
    real = ctl.CONTROLLERS[ctl.ORACLE]

    def flaky(settings, nominal, plant, target, model):
        if np.allclose(target.tensions, ref_tensions[1]):
            raise RuntimeError("broken on this target")
        return real.factory(settings, nominal, plant, target, model)

    from rodocp.control import random_target

    ref_tensions = {s: random_target(world("realistic", s).true_robot(
        __import__("rodocp").load_robot(robot_toml)), s).tensions for s in (0, 1, 2)}
    monkeypatch.setitem(ctl.CONTROLLERS, ctl.ORACLE, ctl.ControllerEntry(
        real.short, real.name, real.settings, flaky, oracle=True))
    out = tmp_path / "cmp"
    code, text, err = run(["compare", robot_toml, "--out", out, *TINY[:2], "--targets", "3",
                           *TINY[4:], "--controllers", "oracle"], capsys)
    assert code == 0, err
    results = json.loads((out / "results.json").read_text())
    row = results["table"][ctl.ORACLE]
    assert row["runs"] == 3 and row["failed_runs"] == 1
    assert row["failures"] == [{"seed": 1, "reason": "controller: RuntimeError: broken on "
                                                     "this target"}]
    finished = sorted(x for x in row["final_rms_mm"] if x is not None)
    # the failed run is the worst: the median of the three is the larger finished one
    assert row["final_rms_mm_median"] == finished[1] and row["final_rms_mm_p90"] is None
    assert "oracle, target 1: controller: RuntimeError: broken" in (out / "report.md").read_text()


def test_failed_runs_rank_worst_in_the_median_and_the_p90():
    def rec(seed, final, error=None, diagnosis=None, controller=ctl.RTI_MULTI):
        return {"seed": seed, "controller": controller, "error": error, "diagnosis": diagnosis,
                "final_rms_mm": final, "initial_mse": 1e-2,
                "final_mse": None if final is None else (1e-3 * final) ** 2,
                "settle_steps": None, "solves_seconds": [1e-3], "failed_solves": 0,
                "rms_mm": [] if final is None else [100.0, final]}

    runs = [rec(0, 1.0), rec(1, 2.0), rec(2, None, error="SimulationError: x",
                                          diagnosis="the simulation stopped: x")]
    row = summarize_runs(runs, 0.5)
    assert row["failed_runs"] == 1 and row["final_rms_mm_median"] == 2.0
    assert row["final_rms_mm_p90"] is None  # the p90 is the failed run
    # two of three failed: the median is a failed run's
    row = summarize_runs([*runs[:1], rec(1, 50.0, diagnosis="did not"), runs[2]], 0.5)
    assert row["final_rms_mm_median"] is None and row["failed_runs"] == 2
    # ending above the open loop on the same target is failing
    row = summarize_runs(runs[:2], 0.5, open_loop_mm={0: 3.0, 1: 1.5})
    assert row["failed_runs"] == 1 and "farther than the open loop" in row["failures"][0][
        "reason"] and row["failures"][0]["seed"] == 1
    # the median curve counts the stopped run as worst after its stop
    assert summarize_runs(runs, 0.5)["rms_mm_median"] == [100.0, 2.0]


def test_a_runs_figures_do_not_depend_on_the_runs_before_it(robot_toml, tmp_path):
    """Issue #45: a reused controller carried state, so a resumed comparison's NMPC runs
    differed from an uninterrupted one's by 1e-12."""
    import rodocp
    from rodocp.compare.runs import run_target

    robot = rodocp.load_robot(robot_toml)

    def runs(order):
        out = {}
        for seed in order:
            r = run_target(tmp_path, robot, ctl.RTI_MULTI, seed, 12, world("ideal", seed))
            out[seed] = (r["rms_mm"], r["solves_seconds"] and r["final_rms_mm"])
        return out

    assert runs([0, 1]) == runs([1, 0])


def test_a_torn_last_line_is_skipped_with_a_warning_and_never_eats_the_next(tmp_path):
    from rodocp.compare.runs import RunLogWarning, read_run_log, run_logged

    log = tmp_path / "runs.jsonl"
    log.write_text(json.dumps({"robot": "r", "controller": "c", "seed": 0,
                               "random_streams": "disjoint"}) + "\n"
                   + '{"robot": "r", "controller": "c", "se')  # a full disk cut it
    with pytest.warns(RunLogWarning, match="line 2: a record cut short"):
        done = read_run_log(log, "disjoint")
    assert list(done) == [("r", "c", 0)]
    run_logged(lambda item: {"robot": "r", "controller": "c", "seed": item[0]}, [(1,)], log,
               done, workers=1, describe=str, provenance={"random_streams": "disjoint"})
    with pytest.warns(RunLogWarning):
        again = read_run_log(log, "disjoint")
    assert sorted(again) == [("r", "c", 0), ("r", "c", 1)]


def test_a_failed_fit_fails_its_controllers_runs_and_the_rest_run(robot_toml, tmp_path, capsys,
                                                                  monkeypatch):
    from rodocp.compare import comparison, runs

    def broken(*args, **kwargs):
        raise RuntimeError("no model today")

    monkeypatch.setattr(comparison, "ensure_true_model", broken)
    monkeypatch.setattr(runs, "ensure_true_model", broken)
    out = tmp_path / "cmp"
    code, text, err = run(["compare", robot_toml, "--out", out, *TINY,
                           "--controllers", "koopman,oracle"], capsys)
    assert code == 1  # the Koopman MPC failed on every target; the oracle ran
    results = json.loads((out / "results.json").read_text())
    assert results["table"][ctl.KOOPMAN]["failures"][0]["reason"] == (
        "model: RuntimeError: no model today")
    assert results["table"][ctl.ORACLE]["failed_runs"] == 0
    assert all(m["error"] == "RuntimeError: no model today" for m in results["models"].values())
    assert "could not be made: RuntimeError: no model today" in (out / "report.md").read_text()


def test_a_full_disk_ends_the_comparison_in_one_line(robot_toml, tmp_path, capsys, monkeypatch):
    from rodocp.compare import runs

    def full(fh, text):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(runs, "_append_line", full)
    code, _, err = run(["compare", robot_toml, "--out", tmp_path / "cmp", *TINY,
                        "--controllers", "oracle"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "could not append to the run log" in err and "No space left" in err


def test_an_ideal_comparison_speaks_of_one_robot_and_says_what_each_controller_is(
        robot_toml, tmp_path, capsys):
    out = tmp_path / "cmp"
    code, _, err = run(["compare", robot_toml, "--out", out, "--scenario", "ideal",
                        "--targets", "3", "--steps", "10", "--trajectories", "6",
                        "--workers", "1", "--controllers", "koopman,oracle"], capsys)
    results = json.loads((out / "results.json").read_text())
    assert results["scenario"]["true_robot_seeds"] == [0]
    assert list(results["models"]) == ["the nominal robot (nitinol_1seg)"]
    report = (out / "report.md").read_text()
    assert "scenario **ideal**" in report and "on the nominal robot itself" in report
    assert "## What each controller is" in report
    assert f"- **koopman** ({ctl.KOOPMAN}): linear MPC (OSQP) on the true robot's Koopman" in report
    # the learned controller's in-sample tuning is said wherever its settings are recorded
    described = results["protocol"]["controllers"][ctl.STRAIN_RTI]["description"]
    assert "chosen on evaluation targets 0–2" in described


def test_the_demo_has_no_resume_option(capsys):
    from rodocp.cli import main

    with pytest.raises(SystemExit) as stop:
        main(["demo", "--resume"])
    assert stop.value.code == 2 and "unrecognized arguments: --resume" in capsys.readouterr().err
