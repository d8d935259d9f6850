"""Study scripts run end to end on tiny settings (through runpy, as a user would run them)."""

import json
import runpy
import sys
from pathlib import Path

import rodocp
from rodocp.collect import CollectionSettings, collect

STUDIES = Path(__file__).parent.parent / "studies"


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
