"""The mechanical strain model (rodocp.learned.mechanics): its fit recovers a model from the
model's own trajectories, its rollout's sensitivities, and the real-time iteration on it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import rodocp
from rodocp.collect import CollectionSettings, collect
from rodocp.control.closed_loop import run_closed_loop
from rodocp.control.targets import random_target
from rodocp.dataset import TrajectoryDataset
from rodocp.learned import StrainKinematics, StrainRTI
from rodocp.learned.mechanics import MechanicalStrainModel


@pytest.fixture(autouse=True)
def _virtual_machine(monkeypatch):
    # the CasADi VM evaluates the kinematics and the kinetic gradient (compiling them takes
    # 15-30 s per layout, for the same functions)
    monkeypatch.setenv("RODOCP_NO_COMPILE", "1")


def _known_model(rng) -> MechanicalStrainModel:
    kin = StrainKinematics(1, 10)
    nz = kin.nz
    return MechanicalStrainModel(kin, np.array([1.0]), np.diag(rng.uniform(0.5, 2.0, nz)),
                                 np.diag(rng.uniform(20.0, 60.0, nz)),
                                 rng.normal(0.0, 3.0, (nz, 3)), np.zeros(nz),
                                 np.array([0.0, 0.0, -9.81]), 0.01)


def _trajectories(model, rng, N: int, T: int):
    """Points and tensions of the model's own trajectories from rest, inputs held 40 steps."""
    m = model.num_inputs
    points, tensions = np.zeros((N, T + 1, 10, 3)), np.zeros((N, T + 1, m))
    for i in range(N):
        u = np.zeros(m)
        z0 = zm = model.steady_strain(u)
        points[i, 0] = model.points(z0).reshape(10, 3)
        for k in range(T):
            if k % 40 == 0:
                u = rng.uniform(0.0, 2.0, m)
            tensions[i, k + 1] = u
            z1, _ = model.step(z0, zm, u)
            zm, z0 = z0, z1
            points[i, k + 1] = model.points(z1).reshape(10, 3)
    return points, tensions


def test_the_fit_recovers_a_mechanical_model_from_its_own_trajectories():
    rng = np.random.default_rng(0)
    true = _known_model(rng)
    points, tensions = _trajectories(true, rng, 10, 150)
    fit = MechanicalStrainModel.fit_arrays(points, tensions, dt=0.01, num_segments=1,
                                           points_per_segment=10, gravity=true.gravity,
                                           smoothing=0, validation_trajectories=2)
    p = fit.provenance
    # the regression is the step's own equation: only the strains' fit from the points is
    # left (measured: 1.7 % of the terms, 0.01 mm open loop; the continuous form of the
    # equation had left 30 % and 0.9 mm)
    assert p["equation_rms"] < 0.05 * p["equation_target_rms"], p
    assert p["validation"]["h50_rms_mm"] < 0.1, p["validation"]
    np.testing.assert_allclose(fit.lengths, [1.0], atol=1e-6)


def test_the_equation_residuals_tell_the_models_own_dynamics_from_anothers():
    """On the model's own trajectories its step equation holds at every step; on those of a
    rod twice as stiff it leaves a residual of the order of the inertial term."""
    rng = np.random.default_rng(2)
    true = _known_model(rng)
    points, tensions = _trajectories(true, rng, 4, 120)
    fit = MechanicalStrainModel.fit_arrays(points, tensions, dt=0.01, num_segments=1,
                                           points_per_segment=10, gravity=true.gravity,
                                           smoothing=0)
    residual, inertial = fit.equation_residuals(points, tensions)
    assert residual.shape == inertial.shape == (4, 119, fit.kinematics.nz)
    own = np.sqrt(np.mean(residual ** 2)) / np.sqrt(np.mean(inertial ** 2))
    stiffer = MechanicalStrainModel(true.kinematics, true.lengths, true.D, 2 * true.K, true.B,
                                    true.b, true.gravity, true.dt)
    residual, inertial = fit.equation_residuals(*_trajectories(stiffer, rng, 4, 120))
    other = np.sqrt(np.mean(residual ** 2)) / np.sqrt(np.mean(inertial ** 2))
    assert own < 0.05 and other > 0.3, (own, other)


def test_the_rollouts_input_sensitivity_is_exact_at_the_first_step():
    rng = np.random.default_rng(1)
    model = _known_model(rng)
    pred = model.prediction(0.02, [0, 0, 1, 1, 1, 2])
    z = model.steady_strain(np.array([0.5, 0.2, 0.0]))
    state = {"x": np.concatenate([z + 0.01, z])}
    V = rng.uniform(0.0, 2.0, pred.nv)
    Y, S = pred.rollout(state, V)
    assert Y.shape == (6 * pred.ny,) and S.shape == (6 * pred.ny, pred.nv)
    h, fd = 1e-6, np.zeros_like(S)
    for j in range(pred.nv):
        e = np.zeros(pred.nv)
        e[j] = h
        fd[:, j] = (pred.rollout(state, V + e, sensitivities=False)[0]
                    - pred.rollout(state, V - e, sensitivities=False)[0]) / (2 * h)
    # the first prediction step: the inertia of its model steps' starts only moves with the
    # input through the first model step, so two model steps are exact to first order in h
    first = slice(0, pred.ny)
    np.testing.assert_allclose(S[first], fd[first], atol=2e-2 * np.abs(fd[first]).max())
    # later: the inertia frozen over each step, a first-order approximation
    assert np.abs(S - fd).max() < 0.3 * np.abs(fd).max()
    assert pred.state_sensitivity().shape == (6 * pred.ny, 2 * model.kinematics.nz)


def test_the_strain_rti_on_the_mechanical_model_controls_the_inertial_rod(tmp_path):
    robot = rodocp.load_robot("tendon_1seg")  # full physics, the 100-node plant
    path = tmp_path / "d.zarr"
    collect(robot, path, CollectionSettings(trajectories=8, steps=150, seed=2),
            progress=False)
    data = TrajectoryDataset(path)
    model = MechanicalStrainModel.fit_arrays(data.array("points"), data.array("tensions"),
                                             dt=0.01, num_segments=1, points_per_segment=10,
                                             gravity=robot.gravity)
    rti = StrainRTI(model, dt=0.02, horizon=15, du_max=1.0, r=30.0)
    res = run_closed_loop(robot, rti, random_target(robot, 0), 80)
    rms = np.sqrt(res.mse)
    assert rms[-1] < rms[0] / 20, (rms[0], rms[-1])
    assert rti.failed == 0 and rti.prediction.steps_failed == 0


def test_a_state_gain_outside_its_range_is_refused():
    model = _known_model(np.random.default_rng(2))
    with pytest.raises(ValueError, match="state_gain must be in"):
        StrainRTI(model, dt=0.02, state_gain=0.0)


def test_the_comparison_fits_and_caches_the_mechanical_model_of_a_true_robot(tmp_path):
    from rodocp.compare.controllers import CONTROLLERS, STRAIN_MECHANICAL
    from rodocp.compare.data import MECHANICAL, ensure_true_data, ensure_true_model
    from rodocp.compare.world import world

    plant = rodocp.load_robot("tendon_1seg")
    w = world("ideal", 0)
    ensure_true_data(tmp_path, plant, w, 6)
    model = ensure_true_model(tmp_path, plant, w, 6, kind=MECHANICAL)
    assert isinstance(model, MechanicalStrainModel)
    assert "mechanical strain model" in model.describe() and model.provenance["validation"]
    again = ensure_true_model(tmp_path, plant, w, 6, kind=MECHANICAL)  # from its file
    np.testing.assert_array_equal(again.K, model.K)
    with pytest.raises(ValueError, match="fitted on data of robot"):
        again.check_robot(rodocp.load_robot("tendon_2seg"))
    controller = CONTROLLERS[STRAIN_MECHANICAL].build(plant, plant, None, model)
    assert isinstance(controller, StrainRTI) and controller.strain_model is model


def test_fit_and_control_take_the_mechanical_model_from_the_command_line(tmp_path, capsys):
    """``rodocp fit --kind strain-mechanical`` writes the model that ``rodocp control
    --controller strain-mechanical`` runs (it read every strain model as the linear one, and
    no command fitted the mechanical one); either kind loads by what its file holds."""
    from conftest import run

    from rodocp.learned import StrainModel, load_strain_model, saved_kind

    robot = rodocp.load_robot("tendon_1seg")
    data = tmp_path / "d.zarr"
    collect(robot, data, CollectionSettings(trajectories=6, steps=150, seed=2),
            progress=False)
    out = tmp_path / "m.npz"
    code, text, err = run(["fit", data, "--kind", "strain-mechanical", "--out", out], capsys)
    assert code == 0, err
    assert "mechanical strain model" in text and "held-out open-loop RMS" in text
    assert saved_kind(out) == "strain-mechanical"
    assert isinstance(load_strain_model(out), MechanicalStrainModel)
    linear = Path(__file__).parent / "data" / "strain_model_tendon_1seg.npz"
    assert saved_kind(linear) == "strain" and isinstance(load_strain_model(linear), StrainModel)
    assert StrainModel.read_layout(out) == {"kind": "strain-mechanical", "num_segments": 1,
                                            "num_inputs": 3, "points_per_segment": 10}
    code, text, err = run(["control", "tendon_1seg", "--controller", "strain-mechanical",
                           "--strain-model", out, "--steps", "40"], capsys)
    assert code == 0, err
    assert "strain-mechanical: real-time iteration" in text and "0 failed solves" in text
    np.savez(tmp_path / "other.npz", x=np.zeros(1))
    with pytest.raises(ValueError, match="holds neither strain model"):
        saved_kind(tmp_path / "other.npz")


def test_closed_loop_recollection_refines_the_mechanical_model_too(tmp_path):
    """``refine_by_closed_loop`` refits a model of its own kind and settings
    (``FittedOnData.refit``), and the refit keeps the data set's provenance."""
    from rodocp.learned.recollect import refine_by_closed_loop

    robot = rodocp.load_robot("tendon_1seg")
    steps = 100
    collect(robot, tmp_path / "d.zarr", CollectionSettings(trajectories=5, steps=steps, seed=3),
            progress=False)
    data = TrajectoryDataset(tmp_path / "d.zarr", robot)
    points, tensions = data.array("points"), data.array("tensions")
    first = MechanicalStrainModel.fit(data, gravity=robot.gravity, smoothing=7)
    refined = refine_by_closed_loop(
        first, robot, points[:4], tensions[:4], validation=(points[4:], tensions[4:]),
        iterations=1, loops=2, steps=steps, seed=1,
        controller_settings={"dt": 0.02, "horizon": 15, "du_max": 1.0, "r": 30.0})
    assert isinstance(refined, MechanicalStrainModel)
    assert refined.provenance["smoothing"] == 7 and refined.provenance["trajectories"] == 7
    assert refined.provenance["dataset_robot_hash"] == robot.spec_hash()
    (only,) = refined.provenance["recollection"]["rounds"]
    assert only["failed_loops"] == 0 and only["trajectories"] == 6
    assert not np.allclose(refined.K, first.K)
    refined.check_robot(robot)
