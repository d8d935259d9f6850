"""Scenarios (issue #28): true robots with seeded parameter errors, noisy sensors, and the
closed loop's errors in millimetres."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import rodocp
from rodocp.cli import main
from rodocp.collect import CollectionSettings, collect
from rodocp.control import TargetTensions, random_target, run_closed_loop
from rodocp.control.scenario import SCENARIOS, NoisySensor, Scenario, scenario
from rodocp.dataset import TrajectoryDataset
from rodocp.rod.parameters import topology


def test_true_robots_are_seeded_parameter_variants_of_the_nominal_one():
    nominal = rodocp.load_robot("tendon_3seg", dynamics="paper")
    assert scenario("ideal").true_robot(nominal) is nominal
    truths = [scenario("mismatch", seed).true_robot(nominal) for seed in range(3)]
    assert truths[0] == scenario("mismatch", 0).true_robot(nominal)  # seeded
    assert len({t.spec_hash() for t in truths}) == 3
    for true in truths:
        assert topology(true) == topology(nominal)  # no compile of its own
        for seg, nom in zip(true.segments, nominal.segments, strict=True):
            E, E0 = seg.material.youngs_modulus, nom.material.youngs_modulus
            assert 0.9 * E0 <= E <= 1.1 * E0 and E != E0
            b, b0 = seg.material.bending_damping, nom.material.bending_damping
            assert 0.5 * b0 <= b <= 2.0 * b0
            assert abs(seg.length / nom.length - 1) <= 0.01
            for t, t0 in zip(seg.tendons, nom.tendons, strict=True):
                assert abs(t.offset - t0.offset) <= 1e-3
    heavy = Scenario("payload", payload_g=20.0).true_robot(nominal)
    assert heavy.tip_force == pytest.approx((0.0, 0.0, -0.02 * 9.81))
    with pytest.raises(ValueError, match="unknown scenario 'hardware'"):
        scenario("hardware")


def test_the_noisy_sensor_has_its_sigma_and_keeps_frames_rotations():
    shape = rodocp.solve_statics(rodocp.load_robot("tendon_2seg"), [2, 0, 0, 0, 3, 0])
    exact = NoisySensor(10, 0.0, np.random.default_rng(0)).measure(shape)
    sensor = SCENARIOS["noisy"].sensor(10)
    errors = np.array([sensor.measure(shape).points - exact.points for _ in range(200)])
    assert np.std(errors) == pytest.approx(0.5e-3, rel=0.05)
    assert abs(np.mean(errors)) < 0.05e-3
    # the noise turns the frames: RᵀR stays what it was (to round-off)
    R, R0 = sensor.measure(shape).base_rotations, exact.base_rotations
    np.testing.assert_allclose(np.einsum("sji,sjk->sik", R, R),
                               np.einsum("sji,sjk->sik", R0, R0), rtol=0, atol=1e-12)
    assert np.max(np.abs(R[1:] - R0[1:])) > 1e-3  # and it does turn them
    # but not the mount: the first segment's base frame is known exactly
    reading = sensor.measure(shape)
    np.testing.assert_array_equal(reading.base_rotations[0], exact.base_rotations[0])
    np.testing.assert_array_equal(reading.base_positions[0], exact.base_positions[0])


def test_the_closed_loop_records_the_true_error_not_the_noisy_measurement():
    robot = rodocp.load_robot("tendon_1seg", dynamics="paper")
    target = random_target(robot, 3)
    runs = [run_closed_loop(robot, TargetTensions(robot.num_tendons), target, 40,
                            sensor=sensor)
            for sensor in (None, SCENARIOS["realistic"].sensor(10))]
    # open loop ignores what it measures: the same true trajectory either way
    np.testing.assert_array_equal(runs[0].mse, runs[1].mse)
    rms = runs[0].rms_mm
    assert runs[0].final_rms_mm() == pytest.approx(np.mean(rms[-20:]))
    settled = runs[0].settle_steps(2.0)
    assert settled is not None and np.all(rms[settled:] <= 2.0) and rms[settled - 1] > 2.0
    assert runs[0].summary()["settle_steps"] == settled


def test_collected_data_carry_the_sensor_noise_and_exact_inputs(tmp_path):
    robot = rodocp.load_robot("tendon_1seg", dynamics="paper")
    clean, noisy = (CollectionSettings(trajectories=2, steps=10, points_per_segment=4,
                                       noise_mm=sigma) for sigma in (0.0, 0.5))
    sets = []
    for name, settings in (("clean", clean), ("noisy", noisy)):
        collect(robot, tmp_path / f"{name}.zarr", settings, workers=1)
        sets.append(TrajectoryDataset(tmp_path / f"{name}.zarr", robot))
    np.testing.assert_array_equal(sets[0].array("tensions"), sets[1].array("tensions"))
    noise = sets[1].array("points") - sets[0].array("points")
    assert 0.3e-3 < np.std(noise) < 0.7e-3
    assert "noise_mm" not in sets[0].settings and sets[1].settings["noise_mm"] == 0.5


def test_control_cli_rejects_a_nominal_model_for_a_true_robot(tmp_path, capsys):
    data, model = tmp_path / "nominal.zarr", tmp_path / "nominal.npz"
    assert main(["collect", "tendon_1seg", "--dynamics", "paper", "--trajectories", "4",
                 "--steps", "30", "--out", str(data)]) == 0
    assert main(["fit", str(data), "--alpha", "0", "--out", str(model)]) == 0
    capsys.readouterr()
    code = main(["control", "tendon_1seg", "--dynamics", "paper", "--koopman", str(model),
                 "--scenario", "mismatch", "--steps", "5"])
    assert code == 2
    assert "collect its data with the same --scenario" in capsys.readouterr().err


def test_control_cli_integral_action_in_the_noisy_scenario(tmp_path, capsys):
    data, model = tmp_path / "noisy.zarr", tmp_path / "noisy.npz"
    assert main(["collect", "tendon_1seg", "--dynamics", "paper", "--trajectories", "4",
                 "--steps", "30", "--out", str(data), "--scenario", "noisy"]) == 0
    assert main(["fit", str(data), "--alpha", "0", "--out", str(model)]) == 0
    capsys.readouterr()
    # target 1: this 4-trajectory model's 5 steps reduce its error 1.3× (target 0's rise to
    # 0.976×, which the command reports as a failed run)
    assert main(["control", "tendon_1seg", "--dynamics", "paper", "--koopman", str(model),
                 "--scenario", "noisy", "--integral", "--steps", "5", "--target-seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "koopman: linear MPC" in out and "integral action (gain 0.03)" in out


def test_a_custom_routed_tendon_gets_the_true_robots_geometry_error():
    """Issue #45: true robots perturbed the offset, which a custom routing ignores."""
    import casadi as ca

    import rodocp
    from rodocp.control.scenario import scenario

    def routing(s):
        return ca.vertcat(0.02 + 0.01 * s, 0, 0)

    nominal = rodocp.load_robot("tendon_1seg")
    seg = nominal.segments[0]
    custom = replace(nominal, segments=(replace(seg, tendons=(
        rodocp.Tendon(offset=0.02, routing=routing), *seg.tendons[1:])),))
    plant = scenario("realistic", 0).true_robot(custom)
    t0, t1 = custom.segments[0].tendons[0], plant.segments[0].tendons[0]
    s = ca.SX.sym("s")
    f = ca.Function("r", [s], [ca.reshape(ca.SX(t1.routing(s)), 3, 1)])
    factor = t1.offset / t0.offset
    assert factor != 1.0
    assert np.allclose(np.asarray(f(0.5)).ravel(), [factor * 0.025, 0.0, 0.0], rtol=1e-12)
    assert plant.spec_hash() != custom.spec_hash()
    # the same draw as a straight tendon's offset
    straight = scenario("realistic", 0).true_robot(nominal).segments[0].tendons[0]
    assert t1.offset - t0.offset == pytest.approx(straight.offset - seg.tendons[0].offset)
