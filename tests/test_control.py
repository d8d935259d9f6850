"""Linear MPC: LQR equivalence, bounds, solver cross-check, and a closed loop on the rod."""

import numpy as np
import pytest

import rodocp
from rodocp.collect import CollectionSettings, collect
from rodocp.control import (
    LinearMPC,
    Measurement,
    Target,
    q_weights,
    run_closed_loop,
    target_from_shape,
)
from rodocp.dataset import TrajectoryDataset
from rodocp.koopman import KoopmanModel, Lifting


def random_model(rng, inputs: int = 3, kind: str = "delta") -> KoopmanModel:
    """A random stable linear system dressed as a Koopman model (n = 6, L = 12)."""
    lifting = Lifting(num_segments=1, points_per_segment=2, projection=False, delays=1,
                      input=kind)
    L = lifting.lifted_dim
    A = rng.normal(size=(L, L))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    return KoopmanModel(lifting, A, rng.normal(size=(L, inputs)))


def finite_horizon_lqr_first_gain(A, B, W, R, H):
    """K_0 of min Σ_{k=0}^{H−1} z_{k+1}ᵀ W z_{k+1} + v_kᵀ R v_k (backward Riccati recursion)."""
    P = np.zeros_like(A)
    for _ in range(H):
        S = W + P
        K = np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A)
        P = A.T @ S @ A - A.T @ S @ B @ K
    return K


@pytest.mark.parametrize("solver", ["osqp", "qpoases"])
def test_unconstrained_first_move_equals_finite_horizon_lqr(rng, solver):
    model = random_model(rng)
    H, r = 8, 0.7
    mpc = LinearMPC(model, horizon=H, blocks=None, q="identity", r=r, u_max=1e5, solver=solver,
                    tol=1e-11)
    z0 = rng.normal(size=model.lifting.lifted_dim)
    u_prev = np.full(3, 1e3)  # far from both bounds: no constraint is active
    D, ok, _ = mpc.solve(z0, u_prev, np.zeros(6))
    assert ok
    W = np.zeros((12, 12))
    W[:6, :6] = np.diag(q_weights("identity", 2))
    K0 = finite_horizon_lqr_first_gain(model.A, model.B, W, r * np.eye(3), H)
    np.testing.assert_allclose(D[:3], -K0 @ z0, atol=1e-6)


def test_bounds_hold_and_osqp_matches_qpoases(rng):
    model = random_model(rng)
    z0 = 5 * rng.normal(size=12)
    reference = rng.normal(size=6)
    solutions = []
    for solver in ("osqp", "qpoases"):
        mpc = LinearMPC(model, horizon=6, blocks=None, q="weighted", r=0.01, u_max=0.5, du_max=0.2,
                        solver=solver, tol=1e-9)
        D, ok, _ = mpc.solve(z0, np.full(3, 0.25), reference)
        assert ok
        u = mpc.planned_tensions(np.full(3, 0.25), D)
        assert np.all(u >= -1e-6) and np.all(u <= 0.5 + 1e-6)
        assert np.all(np.abs(D) <= 0.2 + 1e-6)
        solutions.append(D)
    assert np.max(np.abs(solutions[0] - solutions[1])) < 1e-4
    assert np.any(np.isclose(np.abs(solutions[0]), 0.2, atol=1e-4))  # the Δu bound is active


def test_constraint_matrix_keeps_its_sparsity(rng):
    # u at block end j depends on the moves of blocks i <= j only, each through a diagonal
    # block: J (J + 1) / 2 · m non-zeros (a dense matrix made every OSQP set-up ~3× slower)
    mpc = LinearMPC(random_model(rng), horizon=7, blocks=(2, 2, 3), u_max=50.0)
    assert mpc.constraint_nonzeros == 6 * 3


def test_move_blocking_prediction_matches_model(rng):
    for kind in ("delta", "u"):
        model = random_model(rng, kind=kind)
        mpc = LinearMPC(model, horizon=7, blocks=(2, 2, 3), q="identity", r=1.0, u_max=50.0)
        z0, u_prev = rng.normal(size=12), np.full(3, 2.0)
        D = rng.normal(size=9)
        u = mpc.planned_tensions(u_prev, D)
        assert np.allclose(np.diff(u[:2], axis=0), D[:3])  # Δu constant within a block
        hist = z0.reshape(2, 6)
        expected = model.predict(hist, u, previous_tension=u_prev, world=False)
        np.testing.assert_allclose(mpc.predicted_points(z0, u_prev, D), expected, atol=1e-9)


def test_q_presets_and_bad_settings(rng):
    assert np.allclose(q_weights("identity", 3), 20.0)
    assert np.allclose(q_weights("weighted", 3), 20 * np.array([3, 3, 3, 2, 2, 2, 1, 1, 1.0]))
    model = random_model(rng)
    with pytest.raises(ValueError, match="Q preset"):
        LinearMPC(model, q="diagonal")
    with pytest.raises(ValueError, match="blocks"):
        LinearMPC(model, horizon=5, blocks=(2, 2))
    with pytest.raises(ValueError, match="u_max"):
        LinearMPC(model, u_max=-1.0)
    mpc = LinearMPC(model)
    with pytest.raises(RuntimeError, match="reset"):
        mpc.control(Measurement(np.zeros((2, 3)), np.zeros((1, 3)), np.eye(3)[None]))


class _FailingSolve(LinearMPC):
    def solve(self, z0, u_prev, reference, disturbance=None):
        return np.full(len(self.blocks) * self.num_inputs, np.nan), False, "solver failed"


@pytest.fixture(scope="module")
def one_segment_model(tmp_path_factory):
    robot = rodocp.load_robot("tendon_1seg")
    path = tmp_path_factory.mktemp("data") / "1seg.zarr"
    collect(robot, path, CollectionSettings(trajectories=40, steps=250, seed=5), workers=2,
            progress=False)
    lifting = Lifting(num_segments=1, points_per_segment=10, projection=True, delays=2,
                      input="delta")
    return robot, KoopmanModel.fit(TrajectoryDataset(path, robot), lifting, alpha=0.0,
                                   validation_fraction=0.0)


def test_closed_loop_on_one_segment_reduces_error_100x(one_segment_model, tmp_path):
    robot, model = one_segment_model
    mpc = LinearMPC(model, horizon=60, blocks=(5, 5, 10, 20, 20), q="weighted", r=300.0)
    target = target_from_shape(rodocp.solve_statics(robot, [3.0, 0.5, 0.0]), 10)
    res = run_closed_loop(robot, mpc, target, 150, rrd=tmp_path / "run.rrd")
    assert res.error is None and res.failed_solves == 0
    assert res.reduction >= 100, res.summary()
    assert np.all(res.tensions >= 0) and np.all(res.tensions <= 8.0 + 1e-9)
    assert res.mse.shape == (151,) and res.solve_seconds.shape == (150,)
    assert (tmp_path / "run.rrd").stat().st_size > 0


def test_failed_solve_holds_last_input_and_is_counted(one_segment_model):
    robot, model = one_segment_model
    mpc = _FailingSolve(model, horizon=5)
    target = target_from_shape(rodocp.solve_statics(robot, [1.0, 0.0, 0.0]), 10)
    res = run_closed_loop(robot, mpc, target, 3)
    assert res.failed_solves == 3 and np.all(res.tensions == 0)


def test_target_of_wrong_size_is_rejected(one_segment_model):
    robot, model = one_segment_model
    bad = Target(Measurement(np.zeros((5, 3)), np.zeros((1, 3)), np.eye(3)[None]))
    with pytest.raises(ValueError, match="points"):
        run_closed_loop(robot, LinearMPC(model), bad, 2)


def test_inverse_statics_recovers_tensions_and_flags_unreachable_curves():
    from rodocp.control.quasi_static import inverse_statics

    robot = rodocp.load_robot("tendon_1seg")
    tau = np.array([3.0, 0.5, 0.0])  # one zero per segment fixes the common mode
    target = target_from_shape(rodocp.solve_statics(robot, tau), 10)
    u, err = inverse_statics(robot, target.points)
    np.testing.assert_allclose(u, tau, atol=1e-3)
    assert err < 1e-9
    # a straight line tilted 30° from the base: the clamped base tangent makes it unreachable
    s = np.linspace(0.1, 1.0, 10)
    tilted = np.stack([0.5 * s, 0 * s, np.sqrt(0.75) * s], axis=1)
    _, err = inverse_statics(robot, tilted)
    assert err > 1e-4


def test_quasi_static_controller_closes_the_loop():
    from rodocp.control.quasi_static import QuasiStaticController

    robot = rodocp.load_robot("tendon_1seg")
    target = target_from_shape(rodocp.solve_statics(robot, [3.0, 0.5, 0.0]), 10)
    res = run_closed_loop(robot, QuasiStaticController(robot), target, 15)
    assert res.failed_solves == 0 and res.error is None
    assert res.mse[-1] < 0.1 * res.mse[0]
    assert np.all(res.tensions >= 0) and np.all(res.tensions <= 8.0)


def test_target_tensions_baseline_holds_the_target_tensions_open_loop():
    from rodocp.control import TargetTensions

    robot = rodocp.load_robot("tendon_1seg")
    u = np.array([3.0, 0.5, 0.0])
    target = target_from_shape(rodocp.solve_statics(robot, u), 10)
    res = run_closed_loop(robot, TargetTensions(robot.num_tendons), target, 60)
    assert np.array_equal(res.tensions, np.tile(u, (60, 1)))
    # released towards the target's equilibrium, the lightly damped rod overshoots it
    assert res.mse.min() < 0.1 * res.mse[0] and res.mse[-1] > 10 * res.mse.min()
    with pytest.raises(ValueError, match="known tensions"):
        TargetTensions(3).reset(target.measurement, Target(target.measurement))
    with pytest.raises(ValueError, match="3 tensions, the controller 6"):
        TargetTensions(6).reset(target.measurement, target)


def test_curve_target_recovers_known_shape_and_flags_letters(tmp_path):
    from rodocp.control import curve_target, letter, load_curve

    robot = rodocp.load_robot("tendon_1seg")
    for tau, columns in (([3.0, 0.0, 0.0], [0, 2]), ([3.0, 0.5, 0.0], [0, 1, 2])):
        shape = rodocp.solve_statics(robot, tau)  # [3, 0, 0] bends in the x–z plane
        path = tmp_path / "curve.csv"
        np.savetxt(path, shape.positions[:, columns], delimiter=",")  # (x, z) or (x, y, z)
        ct = curve_target(robot, load_curve(path))
        np.testing.assert_allclose(ct.target.tensions, tau, atol=1e-3)
        assert ct.residual_rms < 1e-4
    r = letter("R")
    assert r.shape[1] == 3 and abs(np.sum(np.linalg.norm(np.diff(r, axis=0), axis=1)) - 4) < 1e-4
    far = curve_target(robot, r, fit_length=True)  # sharp corners: not reachable
    assert far.residual_rms > 0.05
    with pytest.raises(ValueError, match="start at the robot's base"):
        curve_target(robot, r + 1.0)


def _linear_plant_loop(model, mpc, offset, x_target, steps=300):
    """Closed loop on the linear plant x+ = A₁ z + B₁ (u + offset) (the model without offset)."""
    n = model.lifting.state_dim
    def measure(x):
        return Measurement(x.reshape(-1, 3), np.zeros((1, 3)), np.eye(3)[None])
    z = np.zeros(model.lifting.lifted_dim)
    mpc.reset(measure(z[:n]), Target(measure(x_target)))
    for _ in range(steps):
        u = mpc.control(measure(z[:n])).tensions
        x_next = model.A[:n] @ z + model.B[:n] @ (u + offset)
        z = np.concatenate([x_next, z[:-n]])
    return np.max(np.abs(z[:n] - x_target))


def test_offset_free_mpc_removes_a_constant_input_offset(rng):
    lifting = Lifting(num_segments=1, points_per_segment=2, projection=False, delays=1,
                      input="u")
    K = np.hstack([0.15 * rng.normal(size=(6, 12)), rng.normal(size=(6, 3))])
    model = KoopmanModel.from_coefficients(lifting, K)  # delay rows are exact shifts
    assert model.spectral_radius() < 1
    u_star = np.array([3.0, 2.0, 4.0])
    x_star = model.steady_state(u_star)  # the target: the model's steady state at u*
    offset = np.array([0.5, -0.3, 0.2])  # unknown to the controller
    settings = dict(horizon=20, blocks=None, q="identity", r=0.1, u_max=100.0)
    plain = _linear_plant_loop(model, LinearMPC(model, **settings), offset, x_star)
    free = _linear_plant_loop(model, LinearMPC(model, offset_free=0.5, **settings), offset,
                              x_star)
    assert plain > 1e-3
    assert free < 1e-6, (plain, free)


def test_input_target_weight_pulls_the_plan_to_the_input_target(rng):
    model = random_model(rng)
    mpc = LinearMPC(model, horizon=6, blocks=None, q=np.zeros(6), r=0.0, u_max=100.0,
                    input_target_weight=1.0, tol=1e-10)
    mpc.input_target = np.array([4.0, 1.0, 2.5])
    u_prev = np.full(3, 3.0)
    D, ok, _ = mpc.solve(rng.normal(size=12), u_prev, np.zeros(6))
    assert ok  # with only the input-target cost, the plan jumps to it and stays
    np.testing.assert_allclose(mpc.planned_tensions(u_prev, D), np.tile(mpc.input_target, (6, 1)),
                               atol=1e-5)
    with pytest.raises(ValueError, match="input_target_weight"):
        LinearMPC(model, input_target_weight=-1.0)


def test_integral_action_removes_the_steady_state_error_of_a_mismatched_model():
    # a model fitted on a true robot's noisy data (tests/data/control_quality_disjoint): with exact
    # measurements its own gain errors leave the paper's controller a steady offset; the
    # integral action drives the measured shape to the target
    from pathlib import Path

    from rodocp.control import random_target
    from rodocp.control.scenario import scenario

    # the fixture's true robot 0 (the disjoint random streams)
    world = scenario("realistic", 0)
    plant = world.true_robot(rodocp.load_robot("tendon_1seg", dynamics="paper"))
    model = KoopmanModel.load(Path(__file__).parent / "data" / "control_quality_disjoint" /
                              "true0_1seg.npz")
    target = random_target(plant, 6)
    sim = rodocp.Simulator(plant, dt=0.01)
    plain, integral = (run_closed_loop(plant, LinearMPC(model, integral=beta), target, 300,
                                       simulator=sim)
                       for beta in (None, 0.03))
    assert plain.final_rms_mm() > 0.2
    assert integral.final_rms_mm() < 0.05 * plain.final_rms_mm()
    with pytest.raises(ValueError, match="integral"):
        LinearMPC(model, integral=1.5)
