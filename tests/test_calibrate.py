"""Calibration (issue #47): the nominal robot's parameters fitted to the true robot's data
recover the true robot's, and the calibrated robot is a TOML file every command reads."""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

import rodocp
from rodocp.calibrate import JACOBIANS, CalibrationSettings, calibrate
from rodocp.cli import main
from rodocp.collect import CollectionSettings, collect
from rodocp.control.scenario import scenario
from rodocp.dataset import TrajectoryDataset
from rodocp.robot import robot_from_dict, robot_to_toml


def _true_data(tmp_path_factory, dynamics: str):
    """Noise-free data of a true robot of the mismatch scenario (its parameters are known)."""
    nominal = rodocp.load_robot("tendon_1seg", dynamics=dynamics)
    true = scenario("mismatch", 0).true_robot(nominal)
    path = tmp_path_factory.mktemp("cal") / f"true_{dynamics}.zarr"
    collect(true, path, CollectionSettings(trajectories=4, steps=60, seed=3), progress=False)
    return nominal, true, path


@pytest.fixture(scope="module")
def true_data(tmp_path_factory):
    return _true_data(tmp_path_factory, "paper")


@pytest.fixture(scope="module")
def inertial_data(tmp_path_factory):
    return _true_data(tmp_path_factory, "full")


@pytest.mark.parametrize("jacobian", JACOBIANS)
def test_the_calibration_recovers_the_true_robots_parameters(inertial_data, jacobian):
    nominal, true, path = inertial_data
    c = calibrate(nominal, TrajectoryDataset(path),
                  CalibrationSettings(trajectories=3, held_out=1, steps=60, jacobian=jacobian))
    assert c.jacobian_evaluations >= 1 and c.difference_fallbacks == 0
    seg = true.segments[0]
    expected = {"segment0.youngs_modulus": seg.material.youngs_modulus,
                "segment0.bending_damping": seg.material.bending_damping,
                "segment0.length": seg.length,
                **{f"tendon{j}.offset": t.offset for j, t in enumerate(seg.tendons)}}
    assert c.names == list(expected)
    np.testing.assert_allclose(c.values, list(expected.values()), rtol=1e-6)
    assert c.unidentifiable == {}
    assert c.train_rms_mm[1] < 1e-3 * c.train_rms_mm[0]
    assert c.held_out_rms_mm[1] < 1e-3 * c.held_out_rms_mm[0]  # on data it did not see
    assert c.robot.name == "tendon_1seg_calibrated" and c.robot.dynamics == "full"
    record = c.record()
    assert record["parameters"]["segment0.length"]["fitted"] == pytest.approx(
        true.segments[0].length, rel=1e-6)


def test_parallel_windows_calibrate_to_the_same_bits(inertial_data):
    nominal, _, path = inertial_data
    settings = CalibrationSettings(trajectories=3, held_out=1, steps=30, max_evaluations=4)
    one = calibrate(nominal, TrajectoryDataset(path), settings)
    two = calibrate(nominal, TrajectoryDataset(path), settings, workers=2)
    np.testing.assert_array_equal(two.values, one.values)
    np.testing.assert_array_equal(two.std, one.std)
    assert two.train_rms_mm == one.train_rms_mm and two.evaluations == one.evaluations


@pytest.mark.parametrize("jacobian", JACOBIANS)
def test_a_stopped_calibration_resumes_from_its_checkpoint(inertial_data, tmp_path,
                                                           monkeypatch, jacobian):
    import rodocp.calibrate as cal

    nominal, true, path = inertial_data
    settings = CalibrationSettings(trajectories=3, held_out=1, steps=60, jacobian=jacobian)
    whole = calibrate(nominal, TrajectoryDataset(path), settings)
    checkpoint = tmp_path / "progress.json"
    residual, calls = cal._Windows.residual, []
    # the nominal residual, then two iterations of the least squares (forward differences:
    # a simulation per parameter and Jacobian)
    crash_after = 4 if jacobian == "sensitivity" else 17

    def crashing(self, x):
        calls.append(1)
        if len(calls) > crash_after:
            raise KeyboardInterrupt
        return residual(self, x)

    monkeypatch.setattr(cal._Windows, "residual", crashing)
    with pytest.raises(KeyboardInterrupt):
        calibrate(nominal, TrajectoryDataset(path), settings, checkpoint=checkpoint)
    saved = json.loads(checkpoint.read_text())
    assert 1 <= saved["evaluations"] < whole.evaluations
    assert "/" not in json.dumps(saved)  # no path in it
    monkeypatch.setattr(cal._Windows, "residual", residual)
    resumed = calibrate(nominal, TrajectoryDataset(path), settings, checkpoint=checkpoint)
    assert resumed.resumed_after == saved["evaluations"]
    assert resumed.evaluations > resumed.resumed_after
    assert resumed.train_rms_mm[0] == whole.train_rms_mm[0]  # the nominal error, kept
    np.testing.assert_allclose(resumed.values, whole.values, rtol=1e-6)
    assert resumed.record()["resumed_after"] == saved["evaluations"]
    other = CalibrationSettings(trajectories=3, held_out=1, steps=50, jacobian=jacobian)
    with pytest.raises(ValueError, match="checkpoint .* is of another calibration"):
        calibrate(nominal, TrajectoryDataset(path), other, checkpoint=checkpoint)
    more = CalibrationSettings(trajectories=3, held_out=1, steps=60, jacobian=jacobian,
                               max_evaluations=40)  # more evaluations: the same calibration
    assert calibrate(nominal, TrajectoryDataset(path), more,
                     checkpoint=checkpoint).resumed_after >= saved["evaluations"]


def test_what_the_data_cannot_separate_is_reported(true_data):
    """The paper's quasi-static rod bends by τ r / (E I): its data fix only the ratio of the
    tendon offsets to Young's modulus."""
    nominal, _, path = true_data
    c = calibrate(nominal, TrajectoryDataset(path),
                  CalibrationSettings(parameters=("youngs_modulus", "offset"), trajectories=3,
                                      held_out=1, steps=60))
    assert {"tendon0.offset", "tendon1.offset", "tendon2.offset"} <= set(c.unidentifiable)
    assert "standard error" in c.unidentifiable["tendon0.offset"]
    assert c.held_out_rms_mm[1] < 0.2 * c.held_out_rms_mm[0]  # the ratio is about right


def test_a_robot_round_trips_through_its_toml():
    robot = scenario("realistic", 2).true_robot(rodocp.load_robot("tendon_3seg"))
    again = robot_from_dict(tomllib.loads(robot_to_toml(robot)), "x.toml")
    assert again.spec_hash() == robot.spec_hash()


def test_the_calibrate_command_writes_a_toml_every_command_reads(true_data, tmp_path, capsys):
    nominal, true, path = true_data
    out, report = tmp_path / "fitted.toml", tmp_path / "fit.json"
    assert main(["calibrate", "tendon_1seg", str(path), "--dynamics", "paper", "--out", str(out),
                 "--parameters", "youngs_modulus,bending_damping", "--trajectories", "2",
                 "--held-out", "1", "--steps", "20", "--jacobian", "sensitivity",
                 "--report", str(report)]) == 0
    text = capsys.readouterr().out
    assert "segment0.youngs_modulus" in text and "calibrated robot:" in text
    fitted = rodocp.load_robot(str(out))
    record = json.loads(report.read_text())
    assert fitted.dynamics == "paper" and record["parameters"]
    assert record["settings"]["jacobian"] == "sensitivity" and record["jacobian_evaluations"]
    assert main(["statics", str(out)]) == 0


@pytest.mark.parametrize("argv, message", [
    (["--parameters", "stiffness"], "parameters must be some of"),
    (["--trajectories", "9"], "the calibration needs 10 (9 + 1 held out)"),
    (["--dynamics", "full"], "the data set holds the paper's dynamics, tendon_1seg has the "
                             "full dynamics"),
    (["--workers", "0"], "workers must be an integer >= 1"),
    (["--checkpoint", "progress.txt"], "--checkpoint: expected a file ending in .json"),
])
def test_bad_calibrations_are_one_line(true_data, tmp_path, capsys, argv, message):
    _, _, path = true_data
    assert main(["calibrate", "tendon_1seg", str(path), "--dynamics", "paper", "--out",
                 str(tmp_path / "x.toml"), "--trajectories", "2", "--held-out", "1",
                 *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_nmpc_calibrated_is_the_rti_on_the_robot_calibrated_on_the_true_robots_data(
        tmp_path, monkeypatch):
    """The comparison's ``nmpc-calibrated``: a data-driven controller whose model is the
    nominal robot calibrated on the true robot's data, cached as a TOML file."""
    from rodocp.calibrate import CalibrationSettings
    from rodocp.compare import controllers as ctl
    from rodocp.compare import data as cache
    from rodocp.compare import settings
    from rodocp.compare.runs import run_target
    from rodocp.compare.world import world

    monkeypatch.setattr(settings, "CALIBRATION_SETTINGS", CalibrationSettings(
        parameters=("youngs_modulus",), trajectories=3, held_out=1, steps=20))
    nominal = rodocp.load_robot("tendon_1seg", dynamics="paper")
    w = world("mismatch", 0)
    plant = w.true_robot(nominal)
    cache.ensure_true_data(tmp_path, plant, w, 4)
    fitted = cache.ensure_true_model(tmp_path, plant, w, 4, kind="calibrated", nominal=nominal)
    assert fitted.name == "tendon_1seg_calibrated" and fitted.dynamics == "paper"
    assert fitted.segments[0].material.youngs_modulus != nominal.segments[0].material.youngs_modulus
    again = cache.ensure_true_model(tmp_path, plant, w, 4, kind="calibrated", nominal=nominal)
    assert again.spec_hash() == fitted.spec_hash()  # from its cached TOML
    e = ctl.entry("nmpc-calibrated")
    assert e.data_driven and e.model == "calibrated"
    record = run_target(tmp_path, nominal, e.name, 0, 10, w, 4)
    assert record["error"] is None and record["final_rms_mm"] is not None


def test_an_unmodelled_tip_force_is_recovered_when_asked_for(tmp_path):
    # a payload the nominal robot does not know (the optional parameter): noise-free data of
    # the loaded robot give its force back, and the default parameters leave it out
    nominal = rodocp.load_robot("tendon_1seg", dynamics="full")
    loaded = nominal.with_changes(tip_force=(0.05, 0.0, -0.1))
    path = tmp_path / "loaded.zarr"
    collect(loaded, path, CollectionSettings(trajectories=3, steps=40, seed=5), progress=False)
    c = calibrate(nominal, TrajectoryDataset(path),
                  CalibrationSettings(parameters=("tip_force",), trajectories=2, held_out=1,
                                      steps=40))
    assert c.names == ["tip_force.x", "tip_force.y", "tip_force.z"]
    np.testing.assert_allclose(c.values, [0.05, 0.0, -0.1], atol=1e-6)
    assert c.robot.tip_force == pytest.approx((0.05, 0.0, -0.1), abs=1e-6)
    assert c.unidentifiable == {} and np.all(c.std < 1e-3)
    assert "tip_force" not in CalibrationSettings().parameters
