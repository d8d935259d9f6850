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


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    """A tiny 1-segment training set named as the control studies expect (<N>seg.zarr)."""
    path = tmp_path_factory.mktemp("data")
    collect(rodocp.load_robot("tendon_1seg"), path / "1seg.zarr",
            CollectionSettings(trajectories=6, steps=60, seed=0), progress=False)
    return path


def test_koopman_accuracy_study_runs(tmp_path, monkeypatch):
    robot = rodocp.load_robot("tendon_1seg")
    for name, seed, n in (("train", 0, 5), ("test", 1, 2)):
        collect(robot, tmp_path / f"{name}.zarr", CollectionSettings(
            trajectories=n, steps=40, seed=seed, points_per_segment=5), progress=False)
    argv = ["koopman_accuracy.py", "--robot", "tendon_1seg", "--train",
            str(tmp_path / "train.zarr"), "--test", str(tmp_path / "test.zarr"),
            "--horizon", "30", "--results", str(tmp_path / "results")]
    monkeypatch.setattr(sys, "argv", argv)
    try:
        runpy.run_path(str(STUDIES / "koopman_accuracy.py"), run_name="__main__")
    except SystemExit as exit_:
        assert exit_.code == 0
    out = json.loads((tmp_path / "results" / "koopman_accuracy_tendon_1seg.json").read_text())
    assert len(out["variants"]) == 4
    for v in out["variants"].values():
        assert len(v["mse_mean"]) == 30 and v["mse_mean"][0] < 1e-2
    assert (tmp_path / "results" / "koopman_accuracy_tendon_1seg.png").stat().st_size > 1000


def test_steady_state_error_study_runs(data_dir, tmp_path, monkeypatch):
    run_study("steady_state_error.py", ["--robot", "tendon_1seg", "--train",
              str(data_dir / "1seg.zarr"), "--steps", "20", "--results", str(tmp_path)],
              monkeypatch)
    out = json.loads((tmp_path / "steady_state_error_tendon_1seg.json").read_text())
    assert len(out["variants"]) == 4
    assert all(len(v["deviation_norm"]) == 20 for v in out["variants"].values())


def test_shape_control_study_runs_and_resumes(data_dir, tmp_path, monkeypatch):
    argv = ["--data", str(data_dir), "--segments", "1", "--targets", "1", "--steps", "5",
            "--workers", "1", "--results", str(tmp_path)]
    run_study("shape_control.py", argv, monkeypatch)
    out = json.loads((tmp_path / "shape_control.json").read_text())
    rows = out["table"]["tendon_1seg"]
    assert set(rows) == {"not projected, weighted Q", "projected, Q = 20 I",
                         "projected, weighted Q"}
    assert all(r["runs"] == 1 and len(r["mse_mean"]) == 6 for r in rows.values())
    log = data_dir / "shape_control_runs.jsonl"
    lines = log.read_text().splitlines()
    run_study("shape_control.py", argv, monkeypatch)  # nothing left to do: resumes, adds none
    assert log.read_text().splitlines() == lines
    assert (tmp_path / "shape_control.png").stat().st_size > 1000


def test_mpc_tuning_picks_the_best_setting_and_shape_control_uses_it(data_dir, tmp_path,
                                                                     monkeypatch):
    argv = ["--data", str(data_dir), "--segments", "1", "--r", "3,300", "--horizons", "10",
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
    run_study("shape_control.py", ["--data", str(data_dir), "--segments", "1", "--targets", "1",
                                   "--steps", "5", "--workers", "1", "--results", str(tmp_path),
                                   "--controllers", f"{tuned};open loop: target tensions",
                                   "--tuning", str(tmp_path / "mpc_tuning.json")], monkeypatch)
    out = json.loads((tmp_path / "shape_control.json").read_text())
    assert out["tuned_settings"]["tendon_1seg"][tuned] == {
        "r": best["r"], "horizon": 10, "blocks": "auto", "u_max": 8.0}
    rows = out["table"]["tendon_1seg"]
    assert rows[tuned]["runs"] == 1 and rows["open loop: target tensions"]["runs"] == 1


def test_data_size_study_fits_on_the_first_trajectories(data_dir, tmp_path, monkeypatch):
    argv = ["--data", str(data_dir), "--dataset", "1seg.zarr", "--segments", "1",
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
    argv = ["--data", str(data_dir), "--segments", "1", "--targets", "1", "--steps", "5",
            "--workers", "1", "--results", str(tmp_path)]
    run_study("offset_free.py", argv, monkeypatch)  # runs what the shared log lacks
    out = json.loads((tmp_path / "offset_free.json").read_text())
    entry = out["table"]["tendon_1seg"]
    assert entry["seeds"] == [0] and entry["best_paper_controller"] in entry["rows"]
    assert len(entry["rows"]) == 5
    for key in ("final_ratio_best_over_offset-free", "final_ratio_best_over_pregain"):
        assert entry[key] > 0
    assert (tmp_path / "offset_free.png").stat().st_size > 1000


def test_koopman_vs_nmpc_study_runs_on_common_seeds(data_dir, tmp_path, monkeypatch):
    argv = ["--data", str(data_dir), "--segments", "1", "--targets", "1", "--steps", "10",
            "--workers", "1", "--results", str(tmp_path),
            "--controllers", "Koopman MPC;NMPC, 5 nodes/segment"]
    run_study("koopman_vs_nmpc.py", argv, monkeypatch)
    out = json.loads((tmp_path / "koopman_vs_nmpc.json").read_text())
    rows = out["table"]["tendon_1seg"]
    assert set(rows) == {"Koopman MPC", "NMPC, 5 nodes/segment"}
    assert all(r["runs"] == 1 for r in rows.values())
    assert rows["Koopman MPC"]["final_mse_ratio_to_koopman"] == 1.0
    assert rows["NMPC, 5 nodes/segment"]["solve_ms_median"] > 0
    assert (tmp_path / "koopman_vs_nmpc.png").stat().st_size > 1000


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
