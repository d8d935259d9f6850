"""Study scripts run end to end on tiny settings (through runpy, as a user would run them)."""

import json
import runpy
import sys
from pathlib import Path

import pytest

import rodocp
from rodocp.collect import CollectionSettings, collect

STUDIES = Path(__file__).parent.parent / "studies"


def run_study(name: str, argv: list[str], monkeypatch) -> None:
    monkeypatch.setattr(sys, "argv", [name, *argv])
    try:
        runpy.run_path(str(STUDIES / name), run_name="__main__")
    except SystemExit as exit_:
        assert exit_.code == 0


PAPER = ["--dynamics", "paper"]


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    """Tiny 1-segment training and held-out sets of the paper's dynamics, named as the
    studies expect (<N>seg.zarr, <N>seg_test.zarr): 24 × 100 steps and 6 × 60 steps."""
    path = tmp_path_factory.mktemp("data")
    robot = rodocp.load_robot("tendon_1seg", dynamics="paper")
    collect(robot, path / "1seg.zarr", CollectionSettings(trajectories=24, steps=100, seed=0),
            progress=False)
    collect(robot, path / "1seg_test.zarr",
            CollectionSettings(trajectories=6, steps=60, seed=1), progress=False)
    return path


def test_koopman_accuracy_study_on_the_shared_models(data_dir, tmp_path, monkeypatch):
    run_study("koopman_accuracy.py", ["--data", str(data_dir), *PAPER, "--segments", "1",
                                      "--horizon", "40", "--results", str(tmp_path)],
              monkeypatch)
    out = json.loads((tmp_path / "koopman_accuracy_tendon_1seg.json").read_text())
    assert out["dynamics"] == "paper" and out["train_trajectories"] == 24
    v = out["variants"]
    assert len(v) == 4 and all(len(x["mse_mean"]) == 40 for x in v.values())
    for inp in ("u", "Δu"):  # on one segment the projection is the identity (base frame fixed)
        a, b = v[f"{inp}, projected"]["mse_mean"], v[f"{inp}, not projected"]["mse_mean"]
        assert a == pytest.approx(b, rel=1e-6)
        assert a[0] < 1e-6 and a[0] < a[9] < a[-1]  # errors grow with the horizon
    assert "fitted on 24 × 100-step trajectories (seed 0), paper dynamics" in (
        v["Δu, projected"]["model"])
    run_study("koopman_accuracy.py", ["--table", *PAPER, "--results", str(tmp_path)],
              monkeypatch)
    table = json.loads((tmp_path / "koopman_accuracy_table.json").read_text())
    assert set(table["mse_at_horizon"]["tendon_1seg"]["Δu, projected"]) == {"1", "10", "40"}


def test_steady_state_error_study_runs(data_dir, tmp_path, monkeypatch):
    run_study("steady_state_error.py", ["--data", str(data_dir), *PAPER, "--segments", "1",
                                        "--steps", "20", "--results", str(tmp_path)],
              monkeypatch)
    out = json.loads((tmp_path / "steady_state_error_tendon_1seg.json").read_text())
    assert len(out["variants"]) == 4
    for v in out["variants"].values():  # a least-squares model on rest data: tiny drift
        assert len(v["deviation_norm"]) == 20 and 0 <= v["deviation_norm"][-1] < 0.1


def test_shape_control_study_reduces_the_error_and_resumes(data_dir, tmp_path, monkeypatch):
    argv = ["--data", str(data_dir), *PAPER, "--segments", "1", "--targets", "2", "--steps",
            "100", "--workers", "1", "--results", str(tmp_path), "--controllers",
            "projected, Q = 20 I;projected, weighted Q;not projected, weighted Q;"
            "open loop: target tensions"]
    run_study("shape_control.py", argv, monkeypatch)
    out = json.loads((tmp_path / "shape_control.json").read_text())
    assert out["dynamics"] == "paper"
    assert "paper dynamics" in out["models"]["koopman_1seg_delta_on_ls"]
    rows = out["table"]["tendon_1seg"]
    assert all(r["runs"] == 2 and len(r["mse_mean"]) == 101 for r in rows.values())
    # measured on these 24 trajectories: 235× / 1.1e4× (Q = 20 I), 7.7e4× / 7.5e3× (weighted)
    assert rows["projected, Q = 20 I"]["median_reduction"] >= 100
    assert rows["projected, weighted Q"]["median_reduction"] >= 1000
    # the quasi-static rod lands on the target when it gets the target's tensions
    assert rows["open loop: target tensions"]["median_reduction"] > 1e10
    log = data_dir / "shape_control_runs.jsonl"
    lines = log.read_text().splitlines()
    (timed,) = out["run_times"]  # the wall time of the runs, with the command that did them
    assert timed["runs"] == 8 and timed["seconds"] > 0 and timed["command"].endswith(
        "open loop: target tensions")
    run_study("shape_control.py", argv, monkeypatch)  # nothing left to do: resumes, adds none
    assert log.read_text().splitlines() == lines
    assert json.loads((tmp_path / "shape_control.json").read_text())["run_times"] == [timed]
    assert (tmp_path / "shape_control.png").stat().st_size > 1000


def test_study_runs_on_a_local_dask_cluster_give_the_pool_results(data_dir, tmp_path,
                                                                  monkeypatch):
    def runs(folder, extra):
        argv = ["--data", str(folder), *PAPER, "--segments", "1", "--targets", "2", "--steps",
                "8", "--results", str(tmp_path / folder.name), "--controllers",
                "projected, Q = 20 I;open loop: target tensions", *extra]
        run_study("shape_control.py", argv, monkeypatch)
        log = [json.loads(line)
               for line in (folder / "shape_control_runs.jsonl").read_text().splitlines()]
        return {(r["controller"], r["seed"]): r["mse"] for r in log}

    folders = []
    for name in ("pool", "dask"):  # same data and cached models, separate run logs
        folder = tmp_path / name
        (folder / "models").mkdir(parents=True)
        for f in ("1seg.zarr", "1seg_test.zarr"):
            (folder / f).symlink_to(data_dir / f)
        for f in (data_dir / "models").glob("koopman_1seg_delta_on_ls.*"):
            (folder / "models" / f.name).symlink_to(f)
        folders.append(folder)
    pool = runs(folders[0], ["--workers", "1"])
    dask = runs(folders[1], ["--workers", "2", "--scheduler", "local"])
    assert pool.keys() == dask.keys() and len(pool) == 4
    assert all(pool[k] == dask[k] for k in pool)  # bit-identical


def test_mpc_tuning_picks_the_best_setting_and_shape_control_uses_it(data_dir, tmp_path,
                                                                     monkeypatch):
    argv = ["--data", str(data_dir), *PAPER, "--segments", "1", "--r", "3,300", "--horizons", "10",
            "--targets", "2", "--steps", "8", "--workers", "1", "--results", str(tmp_path)]
    run_study("mpc_tuning.py", argv, monkeypatch)
    out = json.loads((tmp_path / "mpc_tuning.json").read_text())
    assert out["seeds"] == [1000, 1001]
    grid = out["grid"]["tendon_1seg"]["projected, Q = 20 I"]
    assert sorted(row["r"] for row in grid) == [3.0, 300.0]
    assert all(row["runs"] == 2 and row["horizon"] == 10 for row in grid)
    best = out["best"]["tendon_1seg"]["projected, Q = 20 I"]
    assert best["median_reduction"] == max(row["median_reduction"] for row in grid)
    assert (tmp_path / "mpc_tuning.png").stat().st_size > 1000

    tuned = "projected, Q = 20 I, tuned R"
    run_study("shape_control.py", ["--data", str(data_dir), *PAPER, "--segments", "1",
                                   "--targets", "1",
                                   "--steps", "5", "--workers", "1", "--results", str(tmp_path),
                                   "--controllers", f"{tuned};open loop: target tensions",
                                   "--tuning", str(tmp_path / "mpc_tuning.json")], monkeypatch)
    out = json.loads((tmp_path / "shape_control.json").read_text())
    assert out["tuned_settings"]["tendon_1seg"][tuned] == {
        "r": best["r"], "horizon": 10, "blocks": "auto", "u_max": 8.0}
    rows = out["table"]["tendon_1seg"]
    assert rows[tuned]["runs"] == 1 and rows["open loop: target tensions"]["runs"] >= 1


def test_data_size_study_fits_on_the_first_trajectories(data_dir, tmp_path, monkeypatch):
    argv = ["--data", str(data_dir), *PAPER, "--dataset", "1seg.zarr", "--segments", "1",
            "--sizes", "4,6", "--targets", "1", "--steps", "5", "--workers", "1",
            "--results", str(tmp_path)]
    run_study("data_size.py", argv, monkeypatch)
    rows = json.loads((tmp_path / "data_size.json").read_text())["table"]["tendon_1seg"]
    assert set(rows) == {"4", "6"}
    assert [rows[s]["model"]["trajectories"] + rows[s]["model"]["validation_trajectories"]
            for s in ("4", "6")] == [4, 6]
    assert all(r["runs"] == 1 and len(r["mse_median"]) == 6 for r in rows.values())
    assert (tmp_path / "data_size.png").stat().st_size > 1000


def test_offset_free_study_runs_after_shape_control(data_dir, tmp_path, monkeypatch):
    argv = ["--data", str(data_dir), *PAPER, "--segments", "1", "--targets", "2", "--steps",
            "100", "--workers", "1", "--results", str(tmp_path)]
    run_study("offset_free.py", argv, monkeypatch)  # runs what the shared log lacks
    out = json.loads((tmp_path / "offset_free.json").read_text())
    entry = out["table"]["tendon_1seg"]
    assert entry["seeds"] == [0, 1] and entry["best_paper_controller"] in entry["rows"]
    assert len(entry["rows"]) == 5
    rows = entry["rows"]
    best = rows[entry["best_paper_controller"]]["median_final_mse"]
    for fix in ("offset-free", "pregain"):
        name = f"projected, Q = 20 I, {fix}"
        assert entry[f"final_ratio_best_over_{fix}"] == pytest.approx(
            best / rows[name]["median_final_mse"])
        assert rows[name]["median_reduction"] >= 100  # both still reach the target
    assert rows["projected, Q = 20 I"]["simulation_errors"] == 0
    assert (tmp_path / "offset_free.png").stat().st_size > 1000


def test_koopman_vs_nmpc_study_runs_on_common_seeds(data_dir, tmp_path, monkeypatch):
    argv = ["--data", str(data_dir), *PAPER, "--segments", "1", "--targets", "1", "--steps",
            "10", "--workers", "1", "--results", str(tmp_path),
            "--controllers", "Koopman MPC;NMPC, 5 nodes/segment;NMPC, RTI, 5 nodes/segment"]
    run_study("koopman_vs_nmpc.py", argv, monkeypatch)
    out = json.loads((tmp_path / "koopman_vs_nmpc.json").read_text())
    rows = out["table"]["tendon_1seg"]
    assert set(rows) == {"Koopman MPC", "NMPC, 5 nodes/segment", "NMPC, RTI, 5 nodes/segment"}
    assert all(r["runs"] == 1 for r in rows.values())
    assert rows["Koopman MPC"]["final_mse_ratio_to_koopman"] == 1.0
    assert rows["NMPC, 5 nodes/segment"]["solve_ms_median"] > 0
    rti = rows["NMPC, RTI, 5 nodes/segment"]
    assert 0 < rti["feedback_ms_median"] < rti["preparation_ms_median"]
    assert "preparation_ms_median" not in rows["NMPC, 5 nodes/segment"]
    assert (tmp_path / "koopman_vs_nmpc.png").stat().st_size > 1000


def test_sample_trajectories_study(data_dir, tmp_path, monkeypatch):
    run_study("sample_trajectories.py", ["--data", str(data_dir), *PAPER, "--segments", "1",
                                         "--seeds", "0,1", "--steps", "100", "--results",
                                         str(tmp_path), "--rrd-dir", str(tmp_path / "rrd")],
              monkeypatch)
    out = json.loads((tmp_path / "sample_trajectories.json").read_text())
    assert [r["seed"] for r in out["runs"]] == [0, 1]
    for r in out["runs"]:
        assert r["reduction"] >= 100 and sorted(map(int, r["snapshots"])) == [0, 25, 50, 75, 100]
        # recorded without this machine's folder: the name, in --rrd-dir
        assert r["rrd"] == f"…/{Path(r['rrd']).name}"
        assert (tmp_path / "rrd" / Path(r["rrd"]).name).stat().st_size > 1000
    assert (tmp_path / "sample_trajectories.png").stat().st_size > 1000


def test_letters_study(data_dir, tmp_path, monkeypatch):
    run_study("letters.py", ["--data", str(data_dir), *PAPER, "--segments", "1", "--letters",
                             "S", "--steps", "60", "--controllers",
                             "Koopman MPC (projected, Q = 20 I);quasi-static (IPOPT)",
                             "--results", str(tmp_path), "--rrd-dir", str(tmp_path / "rrd")],
              monkeypatch)
    out = json.loads((tmp_path / "letters.json").read_text())
    entry = out["letters"]["S"]
    assert entry["reachable_rms_to_letter"] > 0
    runs = entry["runs"]
    assert all(len(r["rms_to_reachable"]) == 61 for r in runs.values())
    # measured: 332 mm at the start; Koopman MPC 58.6 mm, quasi-static 2.1 mm after 60 steps
    koopman = runs["Koopman MPC (projected, Q = 20 I)"]["rms_to_reachable"]
    quasi = runs["quasi-static (IPOPT)"]["rms_to_reachable"]
    assert koopman[-1] < 0.5 * koopman[0] and quasi[-1] < 0.02 * quasi[0]
    assert (tmp_path / "letters.png").stat().st_size > 1000
    # a later run of another controller adds its row and keeps the earlier ones
    run_study("letters.py", ["--data", str(data_dir), *PAPER, "--segments", "1", "--letters",
                             "S", "--steps", "20", "--controllers", "NMPC (5 nodes/segment)",
                             "--results", str(tmp_path), "--rrd-dir", str(tmp_path / "rrd")],
              monkeypatch)
    again = json.loads((tmp_path / "letters.json").read_text())
    assert set(again["letters"]["S"]["runs"]) == set(runs) | {"NMPC (5 nodes/segment)"}
    assert again["letters"]["S"]["runs"]["quasi-static (IPOPT)"] == runs["quasi-static (IPOPT)"]
    assert again["earlier_commands"] == [out["command"]]


def test_koopman_vs_nmpc_summary_keeps_full_rows_when_a_controller_has_fewer_runs(monkeypatch):
    monkeypatch.syspath_prepend(str(STUDIES))
    from koopman_vs_nmpc import summarize

    def run(controller, seed, final):
        return {"segments": 3, "controller": controller, "seed": seed, "mse": [1.0, final],
                "solves_seconds": [1e-3], "reduction": 1.0 / final, "time_to_10x": None,
                "time_to_100x": None, "failed_solves": 0, "cut_short": 0, "error": None,
                "real_time_factor": 1.0}

    runs = [run("Koopman MPC", s, 0.1 * (s + 1)) for s in range(4)]
    runs += [run("quasi-static", s, 0.5) for s in range(4)]
    runs += [run("NMPC, 5 nodes/segment", s, 0.01) for s in (1, 0)]
    rows = summarize(runs)["tendon_3seg"]
    assert rows["Koopman MPC"]["runs"] == rows["quasi-static"]["runs"] == 4
    nmpc = rows["NMPC, 5 nodes/segment"]
    assert nmpc["seeds"] == [0, 1] and not nmpc["on_all_common_seeds"]
    # against the Koopman MPC on seeds 0 and 1 (median final 0.15), not on all four (0.25)
    assert nmpc["final_mse_ratio_to_koopman"] == pytest.approx(0.01 / 0.15)
    assert rows["quasi-static"]["final_mse_ratio_to_koopman"] == pytest.approx(0.5 / 0.25)


def test_koopman_vs_nmpc_keeps_the_rows_of_an_earlier_log(monkeypatch):
    monkeypatch.syspath_prepend(str(STUDIES))
    from koopman_vs_nmpc import keep_earlier_rows

    earlier = {"tendon_1seg": {
        "Koopman MPC": {"seeds": [0, 1], "median_final_mse": 2.0,
                        "median_last_50_steps_mse": 4.0, "solve_ms_median": 0.5},
        "quasi-static": {"seeds": [0, 1], "median_final_mse": 3.0}}}
    new = {"tendon_1seg": {"NMPC, RTI, 5 nodes/segment": {
        "seeds": [0, 1], "median_final_mse": 1e-3, "median_last_50_steps_mse": 2e-3,
        "solve_ms_median": 5.0}}}
    rows = keep_earlier_rows(new, earlier, "/elsewhere/log.jsonl")["tendon_1seg"]
    assert set(rows) == {"Koopman MPC", "quasi-static", "NMPC, RTI, 5 nodes/segment"}
    assert rows["Koopman MPC"]["from_earlier_log"] == "/elsewhere/log.jsonl"
    rti = rows["NMPC, RTI, 5 nodes/segment"]
    assert "from_earlier_log" not in rti
    assert rti["final_mse_ratio_to_koopman"] == pytest.approx(5e-4)
    assert rti["solve_time_ratio_to_koopman"] == pytest.approx(10.0)


def test_strain_model_structure_study_agrees_with_the_models_recorded_errors(tmp_path,
                                                                          monkeypatch):
    results = tmp_path / "results"
    argv = ["--data", str(tmp_path / "data"), *PAPER, "--segments", "1", "--trajectories",
            "6", "--regions", "2", "--closed-loop-targets", "1", "--steps", "20",
            "--results", str(results)]
    run_study("strain_model_structure.py", argv, monkeypatch)  # raises if they disagree
    out = json.loads((results / "strain_model_structure.json").read_text())
    row = out["table"]["tendon_1seg"]
    assert row["trajectories"] == 6 and row["held_out"] == 1
    errors = row["held_out_rms_mm"]
    assert set(errors) == {"linear ARX", "piecewise ARX, 2 regions",
                           "piecewise ARX, 2 regions, switching", "ARX + tension × strain"}
    for e in errors.values():
        assert list(e) == ["0.10 s", "0.25 s", "0.50 s"] and all(0 < v < 1e3 for v in e.values())
    assert errors["linear ARX"]["0.10 s"] == pytest.approx(
        row["model_validation"]["h10_rms_mm"], rel=1e-6)
    assert (results / "strain_model_structure.png").is_file()
    loops = row["closed_loop"]
    assert set(loops) == {"linear ARX", "piecewise ARX, 2 regions"}
    for loop in loops.values():
        assert loop["seeds"] == [100] and 0 < loop["final_rms_mm_median"] < 1e3
    assert loops["linear ARX"]["region_switches"] == [0]


def test_the_mechanical_equation_study_measures_the_fitted_models_own_residual(tmp_path,
                                                                            monkeypatch):
    monkeypatch.setenv("RODOCP_NO_COMPILE", "1")  # the kinematics in the CasADi VM
    results = tmp_path / "results"
    run_study("mechanical_equation.py", ["--data", str(tmp_path / "data"), *PAPER, "--segments",
                                         "1", "--trajectories", "6", "--held-out", "1",
                                         "--trajectory-steps", "80", "--early-steps", "30",
                                         "--results", str(results)], monkeypatch)
    out = json.loads((results / "mechanical_equation.json").read_text())
    (cell,) = out["cells"]
    whole = cell["whole"]
    # the residual of the trajectories it was fitted on is the fit's own
    assert whole["equation_share"] == pytest.approx(whole["fit_share"], rel=1e-6)
    assert 0 < whole["equation_share_early"] and 0 < whole["equation_share_late"]
    assert set(whole["held_out"]) == {"h10_rms_mm", "h25_rms_mm", "h50_rms_mm"}
    assert len(cell["frame_share_median"]) == len(cell["acceleration_median_m_s2"]) == 79
    assert cell["first_steps"]["steps"] == 30 and cell["first_steps"]["equation_share"] > 0
    assert (results / "mechanical_equation.png").is_file()
    monkeypatch.setattr(sys, "argv", ["mechanical_equation.py", "--early-steps", "90",
                                      "--trajectory-steps", "80"])
    with pytest.raises(SystemExit) as exit_:
        runpy.run_path(str(STUDIES / "mechanical_equation.py"), run_name="__main__")
    assert exit_.value.code == 2


def test_control_quality_study_reports_mm_per_controller_and_resumes(tmp_path, monkeypatch):
    data, results = tmp_path / "data", tmp_path / "results"
    argv = ["--data", str(data), *PAPER, "--scenario", "mismatch", "--segments", "1",
            "--targets", "2", "--trajectories", "6", "--steps", "30", "--workers", "1",
            "--controllers", "Koopman MPC;open loop;oracle: true target tensions",
            "--results", str(results)]
    run_study("control_quality.py", argv, monkeypatch)
    out = json.loads((results / "control_quality_mismatch.json").read_text())
    assert out["scenario"]["name"] == "mismatch" and out["dynamics"] == "paper"
    assert out["scenario"]["mismatch"] == 1.0 and out["scenario"]["true_robot_seeds"] == [0, 1]
    assert out["protocol"]["data"] == {"trajectories": 6, "steps": 250}
    rows = out["table"]["tendon_1seg"]
    for row in rows.values():
        assert row["runs"] == 2 and len(row["final_rms_mm"]) == 2
    for name in ("open loop", "oracle: true target tensions"):
        assert rows[name]["failed_runs"] == 0
        assert rows[name]["final_rms_mm_median"] <= rows[name]["final_rms_mm_p90"]
    # a 30-step Koopman MPC on 6 trajectories ends farther than the open loop: failed, and
    # its median is a failed run's (issue #45)
    koopman = rows["Koopman MPC"]
    assert koopman["failed_runs"] == 2 and koopman["final_rms_mm_median"] is None
    assert all("farther than the open loop" in f["reason"] for f in koopman["failures"])
    assert rows["Koopman MPC"]["data_driven"] and not rows["open loop"]["data_driven"]
    oracle = rows["oracle: true target tensions"]
    assert oracle["oracle"] and not rows["open loop"]["oracle"]
    # the true robot's own tensions land on its own static shape; the nominal robot's do not
    assert oracle["final_rms_mm_median"] < 1e-3 < rows["open loop"]["final_rms_mm_median"]
    assert oracle["settle_steps_median"] is not None
    # each true robot's model was fitted on its own data, and says so
    assert sorted(out["models"]) == ["tendon_1seg, true0_m1_p0g_noise0mm",
                                     "tendon_1seg, true1_m1_p0g_noise0mm"]
    log = data / "control_quality_mismatch_paper_runs.jsonl"
    assert len(log.read_text().splitlines()) == 6
    run_study("control_quality.py", argv, monkeypatch)  # resumes: nothing left to run
    assert len(log.read_text().splitlines()) == 6


def test_mismatch_sweep_finds_the_open_loop_error_growing_with_the_mismatch(tmp_path,
                                                                            monkeypatch):
    results = tmp_path / "results"
    run_study("control_quality.py", [
        "--data", str(tmp_path / "data"), *PAPER, "--mismatch-sweep", "--segments", "1",
        "--targets", "1", "--steps", "60", "--workers", "1",
        "--controllers", "open loop;oracle: true target tensions", "--results", str(results)],
        monkeypatch)
    out = json.loads((results / "mismatch_sweep.json").read_text())
    assert len(out["cells"]) == 8 and out["dynamics"] == "paper"
    cells = out["table"]["tendon_1seg"]
    by_scale = {e["mismatch"]: e["final_rms_mm_median"] for e in cells["open loop"]
                if e["payload_g"] == 0}
    by_payload = {e["payload_g"]: e["final_rms_mm_median"] for e in cells["open loop"]
                  if e["mismatch"] == 0}
    assert list(by_scale) == [0.0, 0.5, 1.0, 2.0, 4.0] and list(by_payload) == [0.0, 5.0,
                                                                                  20.0, 50.0]
    # the nominal robot's inverse statics hold its own target; errors grow with the mismatch
    assert by_scale[0.0] < 0.1 < by_scale[0.5] < by_scale[1.0] < by_scale[2.0] < by_scale[4.0]
    # (each payload has its own target: the loaded robot's shape, so no order among them)
    assert min(by_payload[g] for g in (5.0, 20.0, 50.0)) > 1.0 > by_payload[0.0]
    # the oracle knows the true robot: it lands on its target in every cell
    assert max(e["final_rms_mm_median"] for e in cells["oracle: true target tensions"]) < 1e-3
    assert (results / "mismatch_sweep.png").stat().st_size > 1000


def test_the_paper_studies_count_a_failed_run_as_their_worst(monkeypatch):
    """Issue #45: koopman_vs_nmpc and shape_control had their own summaries, which left
    failed runs out of the medians."""
    monkeypatch.syspath_prepend(str(STUDIES))
    import koopman_vs_nmpc

    def rec(seed, final, error=None):
        return {"seed": seed, "controller": "x", "error": error, "diagnosis": None,
                "mse": [1e-2, final], "reduction": 1e-2 / final, "solves_seconds": [1e-3],
                "failed_solves": 0, "time_to_10x": None, "time_to_100x": None,
                "real_time_factor": 1.0}

    row = koopman_vs_nmpc.summarize_runs([rec(0, 1e-4), rec(1, 2e-4), rec(2, 1e-6, "stopped")])
    assert row["failed_runs"] == 1 and row["median_final_mse"] == 2e-4  # not 1e-4
    assert row["median_reduction"] == pytest.approx(50.0)


def test_the_calibration_study_compares_every_fitted_parameter_with_the_drawn_one(
        tmp_path, monkeypatch):
    results = tmp_path / "results"
    run_study("calibration.py", ["--data", str(tmp_path / "data"), "--dynamics", "full",
                                 "--segments", "1", "--true-robots", "1",
                                 "--data-trajectories", "3", "--trajectories", "2",
                                 "--held-out", "1", "--fit-steps", "30",
                                 "--results", str(results)], monkeypatch)
    out = json.loads((results / "calibration.json").read_text())
    cell = out["cells"][0]
    assert cell["robot"] == "tendon_1seg" and cell["true_robot"] == 1
    assert set(cell["parameters"]) == {"segment0.youngs_modulus", "segment0.bending_damping",
                                       "segment0.length", "tendon0.offset", "tendon1.offset",
                                       "tendon2.offset"}
    e = cell["parameters"]["segment0.youngs_modulus"]
    assert e["error"] == pytest.approx(100 * (e["fitted"] - e["true"]) / e["true"])
    assert (results / "calibration.png").is_file() and out["commands"]
    assert cell["workers"] == 1 and "resumed_after" not in cell
    assert not list(results.glob("logs/calibration_*.json"))  # the cell's checkpoint, removed


def test_the_terminal_cost_study_recomputes_its_committed_1_segment_run(monkeypatch):
    # the committed figure of the cheapest cell (1 segment, tuning target 0, the terminal
    # cost of 1 s) is what the code computes; and the summary's rule: a failed run is the worst
    monkeypatch.syspath_prepend(str(Path(__file__).parent.parent / "studies"))
    import nmpc_terminal

    committed = json.loads((Path(__file__).parent.parent / "studies" / "results"
                            / "nmpc_terminal.json").read_text())
    variant = "RTI, 0.5 s horizon, terminal cost 1 s"
    expected = committed["table"]["tendon_1seg"][variant]["final_rms_mm"]["0"]
    run = nmpc_terminal._run((1, variant, 0, committed["steps"]))
    assert run["error"] is None and run["terminal_build_seconds"] > 0
    assert run["final_rms_mm"] == pytest.approx(expected, rel=1e-3)

    def rec(seed, controller, final):
        return {"segments": 2, "controller": controller, "seed": seed, "final_rms_mm": final,
                "failed_replans": 0, "preparation_ms_median": 1.0}

    plain, other = "RTI, 0.5 s horizon", variant
    table = nmpc_terminal.summarize([rec(0, plain, 2.0), rec(1, plain, 4.0), rec(2, plain, 8.0),
                                     rec(0, other, 1.0), rec(1, other, None),
                                     rec(2, other, 4.0)])["tendon_2seg"]
    assert table[other]["failed_runs"] == 1 and table[other]["median_final_rms_mm"] == 4.0
    assert table[other]["p90_final_rms_mm"] is None  # lands on the failed run
    assert table[other]["median_ratio_to_plain_rti"] == pytest.approx(0.5)
