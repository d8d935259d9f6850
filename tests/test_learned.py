"""The learned strain model (rodocp.learned): kinematics, strain fit, identification,
sensitivities and the real-time iteration on it."""

from pathlib import Path

import numpy as np
import pytest

import rodocp
from rodocp.control.closed_loop import run_closed_loop
from rodocp.control.targets import random_target
from rodocp.learned import LearnedPrediction, StrainKinematics, StrainModel, StrainRTI

# fitted by StrainModel.fit(delays=(8, 8)) on 60 ramp-and-hold trajectories of tendon_1seg,
# full physics, exact sensors (`rodocp collect tendon_1seg --trajectories 60 --out d.zarr`);
# its JSON holds the provenance and the held-out errors
FIXTURE = Path(__file__).parent / "data" / "strain_model_tendon_1seg.npz"


@pytest.fixture(autouse=True)
def _virtual_machine(monkeypatch):
    # the CasADi VM evaluates the kinematics (compiling them takes 15-30 s on 1 segment, for
    # the same functions: compiled_functions' own tests check that C and VM agree)
    monkeypatch.setenv("RODOCP_NO_COMPILE", "1")


def _arc(kappa, s):
    """Points of a unit-speed arc of curvature kappa about body x, from the origin along +z."""
    return np.stack([np.zeros_like(s), -(1 - np.cos(kappa * s)) / kappa,
                     np.sin(kappa * s) / kappa], axis=1)


def test_kinematics_give_analytic_arcs_on_two_segments():
    kin = StrainKinematics(2, 10)
    z = np.zeros(kin.nz)
    z[0] = 2.0  # segment 1: κx = 2 (constant Legendre mode)
    z[kin.modes * 3] = 1.5  # segment 2: κy = 1.5
    Y = kin.evaluate(z, [0.8, 0.6]).reshape(-1, 3)
    s1, s2 = 0.8 * np.arange(1, 11) / 10, 0.6 * np.arange(1, 11) / 10
    np.testing.assert_allclose(Y[:10], _arc(2.0, s1), atol=1e-14)
    # the second arc bends about its base frame's y: the rotation of the first arc's tip
    a = 2.0 * 0.8
    R = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    local = np.stack([(1 - np.cos(1.5 * s2)) / 1.5, np.zeros_like(s2), np.sin(1.5 * s2) / 1.5],
                     axis=1)
    np.testing.assert_allclose(Y[10:], Y[9] + local @ R.T, atol=1e-14)


def test_kinematics_stay_exact_for_strongly_curled_segments():
    # 60 rad/m on a 1 m segment: 3 rad per constant-curvature step, where the series of the
    # arc step alone leave the rotations (a diverged 3-segment loop met this)
    kin = StrainKinematics(1, 10)
    for kappa in (0.5, 25.0, 60.0):
        z = np.zeros(kin.nz)
        z[0] = kappa
        Y = kin.evaluate(z, [1.0]).reshape(-1, 3)
        np.testing.assert_allclose(Y, _arc(kappa, np.arange(1, 11) / 10), atol=1e-12)
        _, J = kin.points_jacobian(z, [1.0])
        J = np.asarray(J)
        dz = np.zeros(kin.nz)
        dz[0] = 1e-6
        fd = (kin.evaluate(z + dz, [1.0]) - kin.evaluate(z - dz, [1.0])) / 2e-6
        np.testing.assert_allclose(J[:, 0], fd, atol=1e-7)
        assert np.abs(J).max() < 2.0  # a point moves at most its arclength per unit strain


def test_strain_fit_recovers_strains_and_lengths():
    kin = StrainKinematics(2, 10)
    rng = np.random.default_rng(3)
    Z = rng.normal(0.0, 0.5, (20, kin.nz))
    Y = kin.evaluate(Z, [1.0, 0.7])
    Zf, rms = kin.fit(Y, [1.0, 0.7], Z + rng.normal(0.0, 0.05, Z.shape))
    assert rms.max() < 1e-12
    np.testing.assert_allclose(Zf, Z, atol=1e-9)
    noisy = Y + rng.normal(0.0, 5e-4, Y.shape)  # 0.5 mm of sensor noise
    L = kin.fit_lengths(noisy, [0.95, 0.75], kin.fit(noisy, [0.95, 0.75], Z)[0])
    np.testing.assert_allclose(L, [1.0, 0.7], atol=1e-3)


def test_gauss_newton_step_solves_the_damped_normal_equations():
    kin = StrainKinematics(2, 10)
    rng = np.random.default_rng(5)
    z, lengths = rng.normal(0.0, 1.0, kin.nz), np.array([1.0, 0.7])
    y = kin.evaluate(rng.normal(0.0, 1.0, kin.nz), lengths)
    points, J = (np.asarray(a, float) for a in kin.points_jacobian(z, lengths))
    r = points.ravel() - y
    JtJ = J.T @ J
    A = JtJ + (1e-3 * np.trace(JtJ) / kin.nz + 1e-6) * np.eye(kin.nz)
    cost, step = kin.gauss_newton_step(z, lengths, y, 1e-3, 1e-6)
    assert float(cost) == pytest.approx(r @ r, rel=1e-12)
    np.testing.assert_allclose(np.asarray(step).ravel(), -np.linalg.solve(A, J.T @ r),
                               rtol=1e-9, atol=1e-12)
    # a frame fitted alone (the compiled steps) and among others (numpy's batched ones)
    noisy = y + rng.normal(0.0, 5e-4, y.shape)
    start = np.stack([z, z + 0.1])
    alone, alone_rms = kin.fit(noisy[None], lengths, start[:1], iterations=4)
    batched, batched_rms = kin.fit(np.stack([noisy, noisy]), lengths, start, iterations=4)
    np.testing.assert_allclose(alone[0], batched[0], rtol=1e-9, atol=1e-12)
    assert alone_rms[0] == pytest.approx(batched_rms[0], rel=1e-9)


def _oscillators(rng, S, m, N, T, dt):
    """Trajectories of points of a known linear strain system: damped oscillators per strain
    coordinate, driven through a random input matrix by random ramps."""
    kin = StrainKinematics(S, 10)
    w, zeta = 2 * np.pi * rng.uniform(1.0, 3.0, kin.nz), 0.05
    A1, A2 = np.diag(2 - (w * dt) ** 2 - 2 * zeta * w * dt), np.diag(-1 + 2 * zeta * w * dt)
    B0 = rng.normal(0.0, 1.0, (kin.nz, m)) * (w[:, None] * dt) ** 2 * 0.05
    Z = np.zeros((N, T + 1, kin.nz))
    knots = rng.uniform(0.0, 8.0, (N, T // 40 + 2, m))
    tk = np.arange(knots.shape[1]) * 40
    U = np.stack([[np.interp(np.arange(T + 1), tk, knots[i, :, j]) for j in range(m)]
                  for i in range(N)]).transpose(0, 2, 1)
    for k in range(T):
        prev = Z[:, k - 1] if k > 0 else Z[:, 0]
        Z[:, k + 1] = Z[:, k] @ A1.T + prev @ A2.T + U[:, k + 1] @ B0.T
    points = kin.evaluate(Z.reshape(-1, kin.nz), np.ones(S)).reshape(N, T + 1, -1, 3)
    return points, U, A1, A2, B0


def test_identification_recovers_a_known_strain_system():
    rng = np.random.default_rng(0)
    points, U, A1, A2, B0 = _oscillators(rng, 1, 3, 8, 160, 0.01)
    model = StrainModel.fit_arrays(points, U, dt=0.01, num_segments=1, points_per_segment=10,
                                   delays=(2, 1), ridge=1e-14, validation_fraction=0.25)
    np.testing.assert_allclose(model.lengths, [1.0], atol=1e-9)
    np.testing.assert_allclose(model.A_z[0], A1, atol=1e-6)
    np.testing.assert_allclose(model.A_z[1], A2, atol=1e-6)
    np.testing.assert_allclose(model.B_u[0], B0, atol=1e-6 * np.abs(B0).max())
    val = model.provenance["validation"]
    assert val["h50_rms_mm"] < 1e-3 and val["simulation_rms_mm"] < 1e-2, val


def test_save_and_load_round_trip(tmp_path):
    model = StrainModel.load(FIXTURE)
    path = model.save(tmp_path / "m.npz")
    again = StrainModel.load(path)
    np.testing.assert_array_equal(again.A_z, model.A_z)
    np.testing.assert_array_equal(again.B_u, model.B_u)
    assert again.provenance == model.provenance and again.delays == (8, 8)
    with pytest.raises(ValueError, match="fitted on data of robot 'tendon_1seg'"):
        again.check_robot(rodocp.load_robot("tendon_2seg"))


def test_prediction_sensitivities_are_the_finite_differences():
    model = StrainModel.load(FIXTURE)
    pred = LearnedPrediction(model, 0.02, [0, 0, 1, 1, 1, 2])
    rng = np.random.default_rng(1)
    pred.sim.reset(rng.uniform(0, 4, 3))
    pred.sim.step(rng.uniform(0, 4, 3))  # a state whose delayed strains and inputs differ
    pred.sim.disturbance = rng.normal(0.0, 1e-3, pred.sim.C.shape[0])
    state = pred.sim.save_state()
    V = rng.uniform(1.0, 6.0, pred.nv)
    Y, S = pred.rollout(state, V)
    Sx = pred.state_sensitivity()
    h = 1e-6
    for j in range(pred.nv):
        e = np.zeros(pred.nv)
        e[j] = h
        fd = (pred.rollout(state, V + e, sensitivities=False)[0]
              - pred.rollout(state, V - e, sensitivities=False)[0]) / (2 * h)
        np.testing.assert_allclose(S[:, j], fd, atol=1e-7 * np.abs(S).max())
    for j in range(0, state["x"].size, 7):
        dx = np.zeros_like(state["x"])
        dx[j] = h
        up = pred.rollout({"x": state["x"] + dx}, V, sensitivities=False)[0]
        down = pred.rollout({"x": state["x"] - dx}, V, sensitivities=False)[0]
        np.testing.assert_allclose(Sx[:, j], (up - down) / (2 * h), atol=1e-7 * np.abs(Sx).max())
    # the rollout (the ARX recursion) is the state-space model stepped by its sim
    pred.sim.restore_state(state)
    for k, b in enumerate(pred.block_of_step):
        pred.sim.step(V[3 * b:3 * b + 3])
        np.testing.assert_allclose(pred.points(), Y[k * pred.ny:(k + 1) * pred.ny], atol=1e-12)


def test_strain_rti_controls_the_inertial_one_segment_rod():
    robot = rodocp.load_robot("tendon_1seg")  # full physics, the 100-node plant
    rti = StrainRTI(StrainModel.load(FIXTURE), dt=0.02, horizon=25, du_max=1.0, r=30.0)
    target = random_target(robot, 0)
    res = run_closed_loop(robot, rti, target, 200)
    rms = np.sqrt(res.mse)
    # measured: 65.9 mm → 0.01 mm (the RTI on the rod model: 1.2e5× on this robot)
    assert rms[-1] < rms[0] / 1000, (rms[0], rms[-1])
    assert len(rti.preparation_seconds) == len(rti.feedback_seconds) == 100
    assert rti.failed == 0


def test_strain_rti_rejects_a_model_at_another_time_step():
    model = StrainModel.load(FIXTURE)
    with pytest.raises(ValueError, match="must be the plant's"):
        StrainRTI(model, plant_dt=0.005, dt=0.02)


def test_strain_rti_records_its_prediction_errors_along_the_closed_loop():
    robot = rodocp.load_robot("tendon_1seg")
    rti = StrainRTI(StrainModel.load(FIXTURE), dt=0.02, horizon=25, du_max=1.0, r=30.0)
    run_closed_loop(robot, rti, random_target(robot, 1), 80)
    # re-plans at steps 0, 2, …, 78: a prediction 5 steps (10 plant steps) ahead is checked
    # for the first 35 of them, 12 ahead for 28, 25 ahead for 15
    assert [len(rti.prediction_errors[h]) for h in (5, 12, 25)] == [35, 28, 15]
    errors = rti.prediction_errors_mm()
    assert list(errors) == ["0.10 s", "0.24 s", "0.50 s"]
    # the model's own points: the look-ahead costs accuracy, and 0.1 s ahead is within cm
    assert errors["0.10 s"] < errors["0.50 s"] and errors["0.10 s"] < 10.0, errors


def test_strain_rti_survives_a_lost_frame():
    from dataclasses import replace

    from rodocp.control.targets import Measurement

    robot = rodocp.load_robot("tendon_1seg")
    rti = StrainRTI(StrainModel.load(FIXTURE), dt=0.02, horizon=25)
    target = random_target(robot, 2)
    rest = Measurement.from_shape(rodocp.solve_statics(robot, [0.0, 0.0, 0.0]), 10)
    rti.reset(rest, target)
    rti.control(rest)
    # a frame far from the last one (the target's shape at once), then one of NaN points
    jump = replace(rest, points=target.points)
    step = rti.control(jump)
    assert np.all(np.isfinite(step.tensions))
    np.testing.assert_allclose(rti.strain_model.points(rti._z).reshape(-1, 3), target.points,
                               atol=1e-3)
    refits = rti.refits
    lost = replace(rest, points=np.full_like(rest.points, np.nan))
    for _ in range(2):  # a re-plan and a hold: the last frame's strains stand in
        step = rti.control(lost)
        assert np.all(np.isfinite(step.tensions))
    assert rti.refits == refits + 2
    np.testing.assert_allclose(rti.strain_model.points(rti._z).reshape(-1, 3), target.points,
                               atol=1e-3)


def test_closed_loop_recollection_trains_on_the_loops_it_measured(tmp_path):
    from rodocp.collect import CollectionSettings, collect
    from rodocp.dataset import TrajectoryDataset
    from rodocp.learned.recollect import refine_by_closed_loop

    robot = rodocp.load_robot("tendon_1seg")
    steps = 100
    collect(robot, tmp_path / "d.zarr", CollectionSettings(trajectories=4, steps=steps),
            progress=False)
    ds = TrajectoryDataset(tmp_path / "d.zarr")
    points, tensions = ds.array("points"), ds.array("tensions")
    train, held_out = (points[:3], tensions[:3]), (points[3:], tensions[3:])
    first = StrainModel.load(FIXTURE)  # the first round's controller
    settings = dict(validation=held_out, iterations=1, loops=2, steps=steps, seed=4,
                    controller_settings={"dt": 0.02, "horizon": 25}, store=tmp_path / "rounds")
    refined = refine_by_closed_loop(first, robot, *train, noise_mm=0.5, **settings)
    record = refined.provenance["recollection"]
    (only,) = record["rounds"]
    assert only["trajectories"] == 5 and only["failed_loops"] == 0
    # the loops reached their tuning targets (the fixture's loop: 65.9 → 0.01 mm in 200 steps)
    assert only["closed_loop_final_rms_mm_median"] < 5.0, only
    # the held-out trajectory stays held out, and the refit is on the loops too
    assert refined.provenance["validation_trajectories"] == 1
    assert refined.provenance["trajectories"] == 6
    alone = StrainModel.fit_arrays(np.concatenate([points[:3], points[3:]]),
                                   np.concatenate([tensions[:3], tensions[3:]]),
                                   dt=0.01, num_segments=1, points_per_segment=10,
                                   validation_trajectories=1)
    assert not np.allclose(alone.A_z, refined.A_z)
    # the stored round is read, not run again: the same model; not with other settings
    assert (tmp_path / "rounds" / "round_0.npz").is_file()
    again = refine_by_closed_loop(first, robot, *train, noise_mm=0.5, **settings)
    np.testing.assert_array_equal(again.A_z, refined.A_z)
    with pytest.raises(ValueError, match="made with other settings"):
        refine_by_closed_loop(first, robot, *train, noise_mm=0.0, **settings)
    with pytest.raises(ValueError, match="must be the training trajectories' length"):
        refine_by_closed_loop(first, robot, *train, steps=50)


def test_the_recording_sensor_keeps_what_the_controller_measured():
    from rodocp.control.scenario import NoisySensor
    from rodocp.control.targets import Measurement
    from rodocp.learned.recollect import RecordingSensor

    robot = rodocp.load_robot("tendon_1seg")
    exact = Measurement.from_shape(rodocp.solve_statics(robot, [1.0, 0.0, 0.0]), 10)
    sensor = RecordingSensor(NoisySensor(10, 5e-4, np.random.default_rng(0)))
    seen = [sensor.perturb(exact).points for _ in range(2)]
    np.testing.assert_array_equal(np.array(sensor.points), np.array(seen))
    assert 1e-4 < np.std(seen[0] - exact.points) < 1e-3  # noisy, as the controller saw it
