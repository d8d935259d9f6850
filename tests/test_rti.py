"""Real-time iteration NMPC: one Gauss–Newton step of the NMPC problem per re-plan."""

import json
from pathlib import Path

import numpy as np
import pytest

from rodocp.control import (
    Measurement,
    RealTimeNMPC,
    random_target,
    run_closed_loop,
    target_from_shape,
)
from rodocp.control.nmpc import coarse_robot
from rodocp.control.rti import QP_SOLVERS
from rodocp.robot import load_robot
from rodocp.rod.statics import solve_statics
from rodocp.sim import Simulator
from tests.test_control import finite_horizon_lqr_first_gain


def small_rti(**kwargs):
    robot = load_robot("tendon_2seg")  # the demo's NMPC model (5 nodes): compiled code shared
    return robot, RealTimeNMPC(robot, nodes_per_segment=5, dt=0.05, horizon=4, blocks=(1, 3),
                               **kwargs)


def test_move_penalty_matrix_is_the_nmpc_problem_s_input_move_term():
    _, rti = small_rti(r=7.0)
    rng = np.random.default_rng(0)
    u_prev, dV = rng.uniform(0, 4, rti.num_inputs), rng.normal(0, 0.3, rti.prediction.nv)
    V = np.tile(u_prev, len(rti.blocks)) + rti.L @ dV
    U = rti.planned_tensions(V)
    moves = np.diff(np.vstack([u_prev, U]), axis=0)
    # the NMPC's objective term: r / substeps · Σ |Δu_k|²
    assert 0.5 * dV @ rti.R_moves @ dV == pytest.approx(7.0 / rti.substeps * np.sum(moves**2),
                                                         rel=1e-12)


@pytest.mark.parametrize("terminal", [False, True], ids=["no terminal cost", "terminal cost"])
def test_one_rti_step_is_one_gauss_newton_step_of_the_nmpc_problem(terminal):
    robot, rti = small_rti(solver="qpoases", r=3.0, terminal_seconds=0.5 if terminal else 0.0)
    pred, cost = rti.prediction, rti._cost
    if terminal:  # linearized at the equilibrium of a nearby target
        near = target_from_shape(solve_statics(rti.model_robot, np.full(robot.num_tendons, 2.2)),
                                 10)
        rti._cost.terminal = rti.terminal = rti._terminal_cost(rti._target_linearization(near))
    u_prev = np.full(robot.num_tendons, 2.0)
    pred.sim.reset(u_prev)
    state = pred.sim.save_state()
    rng = np.random.default_rng(1)
    offset = rng.normal(0.0, 0.01, pred.ny)  # d − r: a small error, no bound becomes active
    dV0 = rng.normal(0.0, 0.05, pred.nv)  # the shifted plan, away from holding the input
    V0 = np.tile(u_prev, len(rti.blocks)) + rti.L @ dV0
    prepared = rti.prepare(state, u_prev, V0)
    Hqp, g = rti.qp_data(prepared, offset)
    # the IPOPT problem's gradient and Gauss–Newton Hessian at V0 (its own callbacks)
    cost.start(state, offset)
    _, grad_V, hess_V = cost.terms(V0)
    grad = rti.L.T @ grad_V + rti.R_moves @ dV0
    hess = rti.L.T @ hess_V @ rti.L + rti.R_moves
    np.testing.assert_allclose(Hqp, hess, rtol=1e-12, atol=1e-12 * np.abs(hess).max())
    np.testing.assert_allclose(Hqp @ dV0 + g, grad, rtol=1e-9, atol=1e-9 * np.abs(grad).max())
    gauss_newton = dV0 - np.linalg.solve(hess, grad)
    rti._qp_warm = None
    V, ok, _ = rti.feedback(Hqp, g, u_prev)
    assert ok
    dV = np.linalg.solve(rti.L, V - np.tile(u_prev, len(rti.blocks)))
    assert np.all(np.abs(dV) < rti.du_max - 1e-3) and 0.05 < V.min() < V.max() < 7.95
    np.testing.assert_allclose(dV, gauss_newton, atol=1e-8 * np.abs(gauss_newton).max())


def test_the_qp_solvers_agree_with_bounds_active():
    # a large output error: the feedback's QP pushes block moves onto |Δu| ≤ du_max and
    # block tensions onto 0 and u_max; every solver must find the same minimizer
    plans = {}
    for solver in QP_SOLVERS:
        robot, rti = small_rti(solver=solver, r=3.0)
        u_prev = np.full(robot.num_tendons, 0.5)
        u_prev[0] = 7.6
        rti.prediction.sim.reset(u_prev)
        prepared = rti.prepare(rti.prediction.sim.save_state(), u_prev,
                               np.tile(u_prev, len(rti.blocks)))
        offset = np.tile([0.3, -0.2, 0.0], rti.prediction.ny // 3)
        V, ok, status = rti.feedback(*rti.qp_data(prepared, offset), u_prev)
        assert ok, (solver, status)
        plans[solver] = V
    dV = np.linalg.solve(rti.L, plans["daqp"] - np.tile(u_prev, len(rti.blocks)))
    assert np.sum(np.abs(np.abs(dV) - rti.du_max) < 1e-9) >= 2  # moves at their bound
    assert np.any(plans["daqp"] < 1e-9) or np.any(plans["daqp"] > rti.u_max - 1e-9)
    np.testing.assert_allclose(plans["qpoases"], plans["daqp"], atol=1e-9)
    np.testing.assert_allclose(plans["osqp"], plans["daqp"], atol=1e-3)  # OSQP's eps 1e-6


def test_a_qp_that_cannot_be_solved_holds_the_input_and_says_why():
    robot, rti = small_rti(solver="osqp")
    u_prev = np.full(robot.num_tendons, 2.0)
    rti.prediction.sim.reset(u_prev)
    prepared = rti.prepare(rti.prediction.sim.save_state(), u_prev,
                           np.tile(u_prev, len(rti.blocks)))
    Hqp, g = rti.qp_data(prepared, np.full(rti.prediction.ny, 0.01))
    held = np.tile(u_prev, 1)
    bad = Hqp.copy()
    bad[0, 0] = np.nan  # a diverged model's sensitivities
    V, ok, status = rti.feedback(bad, g, u_prev)
    assert not ok and status == "QP data not finite" and np.array_equal(V, held)
    # a solver that raises (OSQP: "new KKT matrix is not quasidefinite" in
    # osqp_update_P_A, met on a diverged 3-segment learned model): held, then a fresh solver
    real = rti._qp

    class Raising:
        function = real.function

        def named(self, **_):
            raise RuntimeError("Error in Function::call for 'rti_qp'\n"
                               "Problem in osqp_update_P_A")

    rti._qp = Raising()
    V, ok, status = rti.feedback(Hqp, g, u_prev)
    assert not ok and status == "QP solver error: Problem in osqp_update_P_A"
    assert np.array_equal(V, held)
    V, ok, _ = rti.feedback(Hqp, g, u_prev)
    assert ok and not np.array_equal(V, held)


def test_an_unknown_qp_solver_is_refused():
    with pytest.raises(ValueError, match="solver must be one of"):
        small_rti(solver="quadprog")


def test_on_a_linear_plant_the_first_move_equals_the_finite_horizon_lqr_gain():
    # The condensed QP on the sensitivities of a linear plant y_{k+1} = C x_{k+1},
    # x_{k+1} = A x_k + B (u_k − u_ref) (S[k, j] = C A^{k-j} B) is that plant's finite-horizon
    # LQ problem in the moves: state (x, u_prev − u_ref), input Δu, the NMPC's weights n·q on
    # y and r/n on Δu (u_ref inside the bounds: none becomes active).
    H = 6
    robot = load_robot("tendon_2seg")
    rti = RealTimeNMPC(robot, nodes_per_segment=5, dt=0.05, horizon=H, blocks=None, r=2.0,
                       u_max=1e5, du_max=None, solver="qpoases")
    m, ny, n = rti.num_inputs, rti.prediction.ny, rti.substeps
    rng = np.random.default_rng(4)
    nx = 5
    A = rng.normal(size=(nx, nx))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    B, C = rng.normal(size=(nx, m)), rng.normal(size=(ny, nx)) / ny
    u_ref = np.full(m, 1e3)
    x0, u_prev = rng.normal(size=nx), u_ref + rng.normal(size=m)
    V0 = np.tile(u_prev, H) + rng.normal(size=H * m)  # linearization point: any plan
    S = np.zeros((H * ny, H * m))
    Y0 = np.zeros(H * ny)
    x = x0
    for k in range(H):
        x = A @ x + B @ (V0[k * m:(k + 1) * m] - u_ref)
        Y0[k * ny:(k + 1) * ny] = C @ x
        for j in range(k + 1):
            S[k * ny:(k + 1) * ny, j * m:(j + 1) * m] = C @ np.linalg.matrix_power(A, k - j) @ B
    Hqp, g = rti.qp_data(rti._condense(Y0, S, V0, u_prev), np.zeros(ny))
    V, ok, _ = rti.feedback(Hqp, g, u_prev)
    assert ok
    A_aug = np.block([[A, B], [np.zeros((m, nx)), np.eye(m)]])
    B_aug = np.vstack([B, np.eye(m)])
    C_aug = np.hstack([C, np.zeros((ny, m))])
    W = n * C_aug.T @ np.diag(rti.q) @ C_aug
    K0 = finite_horizon_lqr_first_gain(A_aug, B_aug, W, 2.0 / n * np.eye(m), H)
    np.testing.assert_allclose(V[:m] - u_prev, -K0 @ np.concatenate([x0, u_prev - u_ref]),
                               rtol=1e-7, atol=1e-9)


def test_rti_prediction_equal_to_plant_matches_the_rollout_of_its_inputs():
    # the 5-node model of the closed-loop tests: its compiled code is shared with them
    plant = coarse_robot(load_robot("tendon_1seg"), 5)
    rti = RealTimeNMPC(plant, nodes_per_segment=5, dt=0.01, plant_dt=0.01, horizon=6, r=1.0)
    start = np.array([2.0, 2.0, 2.0])
    target = target_from_shape(solve_statics(plant, [3.0, 1.5, 2.5]), 10)
    sim = Simulator(plant, dt=0.01)
    meas = Measurement.from_shape(sim.reset(start), 10)
    rti.reset(meas, target, tensions=start)
    step = rti.control(meas)
    assert step.success and step.preparation_seconds > 0 and step.feedback_seconds > 0
    V = rti.last_plan
    predicted = rti.predicted_points(V)
    for k, u in enumerate(rti.planned_tensions(V)):
        np.testing.assert_allclose(predicted[k], sim.step(u).subsample(10), atol=1e-6)
    assert np.max(np.abs(predicted[-1] - predicted[0])) > 1e-3  # the rod really moved


def test_rti_closed_loop_on_one_segment_reduces_the_error_100x_within_the_bounds():
    robot = load_robot("tendon_1seg")
    rti = RealTimeNMPC(robot, nodes_per_segment=5)
    res = run_closed_loop(robot, rti, random_target(robot, 0), 200)
    assert res.error is None and res.failed_solves == 0
    assert res.reduction >= 100, res.summary()
    assert np.all((res.tensions >= 0) & (res.tensions <= 8.0))
    moves = np.abs(np.diff(res.tensions[::2], axis=0))
    assert moves.max() <= rti.du_max + 1e-6
    s = res.summary()
    assert len(res.preparation_seconds) == len(res.feedback_seconds) == 100  # every 0.02 s
    assert s["feedback_ms_median"] < s["preparation_ms_median"]
    assert rti.rollouts == 100  # one rollout per re-plan: the model always followed the plan


@pytest.mark.slow
def test_rti_closed_loop_on_three_segments_reduces_the_error():
    # measured (target 1000 of the random streams before issue #35, full physics, 200
    # steps): 17× at the end, 29× at the lowest (target 1000 of today's streams: 10× and 22×).
    # The 3-segment loop is chaotic: one failed re-plan sends it onto another path (an
    # earlier version measured 477× on this target), hence the margin. Over the ideal
    # study's 20 targets the refresh-3 RTI's median is 83× (studies/results/learned):
    # issue #20's ≥ 100× is not met by one Gauss–Newton step per re-plan.
    robot = load_robot("tendon_3seg")
    rti = RealTimeNMPC(robot, nodes_per_segment=5)
    target = random_target(robot, 1000, random_streams="overlapping")
    res = run_closed_loop(robot, rti, target, 200)
    assert res.error is None and rti.model_resets == 0 and res.failed_solves == 0
    assert res.reduction >= 5, res.summary()
    assert res.summary()["min_mse"] <= res.initial_mse / 10


def test_newton_starts_from_the_previous_rollout_change_the_start_not_the_solution():
    robot, rti = small_rti()
    pred, sim = rti.prediction, rti.prediction.sim
    u_prev = np.full(robot.num_tendons, 1.0)
    sim.reset(u_prev)
    rng = np.random.default_rng(3)
    V0 = np.clip(np.tile(u_prev, len(rti.blocks)) + rng.normal(0, 0.5, pred.nv), 0, None)
    pred.rollout(sim.save_state(), V0)
    previous = pred.last_rollout
    assert len(previous.states) == pred.horizon
    sim.advance(V0[:robot.num_tendons])  # the model one step on, then the shifted plan
    V1 = np.concatenate([V0[robot.num_tendons:], V0[-robot.num_tendons:]])
    solve, counted = sim.newton.solve, []

    def counting_solve(*args, **kwargs):
        counted.append(solve(*args, **kwargs))
        return counted[-1]

    sim.newton.solve = counting_solve
    iterations, results = [], []
    for start in (None, previous):
        counted.clear()
        results.append(pred.rollout(sim.save_state(), V1, previous=start))
        iterations.append(sum(r.iterations for r in counted))
    sim.newton.solve = solve
    (Y_a, S_a), (Y_b, S_b) = results
    np.testing.assert_allclose(Y_b, Y_a, atol=1e-6)
    np.testing.assert_allclose(S_b, S_a, atol=1e-5 * np.abs(S_a).max())
    assert iterations[1] < iterations[0]


@pytest.mark.parametrize("tol", [0.0, -1e-8, float("nan")])
def test_model_tolerance_must_be_positive(tol):
    with pytest.raises(ValueError, match="model_tol"):
        RealTimeNMPC(load_robot("tendon_1seg"), model_tol=tol)


REFERENCE = Path(__file__).parent / "data" / "rti_reference.json"


def test_multi_level_rti_with_refresh_period_1_is_the_exact_rti():
    # the reference was made by the RTI before the multi-level option (tools/rti_reference.py),
    # on target 0 as that code drew it (the random streams before issue #35)
    ref = json.loads(REFERENCE.read_text())
    robot = load_robot("tendon_1seg")
    target = random_target(robot, 0, random_streams="overlapping")
    for rti in (RealTimeNMPC(robot, nodes_per_segment=5, refresh=1),
                RealTimeNMPC(robot, nodes_per_segment=5, refresh=4, refresh_threshold=1e-12)):
        res = run_closed_loop(robot, rti, target, len(ref["tensions"]))
        np.testing.assert_allclose(res.tensions, ref["tensions"], rtol=0, atol=1e-9)
        assert all(rti.refreshed)  # the tiny threshold refreshes at every moving re-plan


def test_residual_level_with_fresh_sensitivities_is_the_exact_qp():
    robot = load_robot("tendon_1seg")
    rti = RealTimeNMPC(robot, nodes_per_segment=5, refresh=3)
    target = random_target(robot, 2)
    sim = Simulator(robot, dt=0.01)
    meas = Measurement.from_shape(sim.reset(), 10)
    rti.reset(meas, target)
    state, u_prev = rti.prediction.sim.save_state(), np.zeros(robot.num_tendons)
    V0 = np.tile([1.0, 0.5, 2.0], len(rti.blocks))
    exact = rti.prepare(state, u_prev, V0)
    residual = rti.prepare(state, u_prev, V0)  # the second re-plan of the period: no S
    assert rti.refreshed == [True, False]
    # equal to the model steps' Newton tolerance (1e-8): the second rollout starts from the first
    np.testing.assert_allclose(residual.g0, exact.g0, rtol=1e-6)
    np.testing.assert_array_equal(residual.H, exact.H)
    # along another plan the points are new, the Hessian is the stored one
    moved = rti.prepare(state, u_prev, V0 + np.tile([0.3, 0.0, 0.0], len(rti.blocks)))
    assert rti.refreshed == [True, False, False]
    assert np.max(np.abs(moved.Y0 - exact.Y0)) > 1e-4 and moved.H is exact.H
    assert rti.prepare(state, u_prev, V0).S is not exact.S  # the period is over: refreshed


def test_multi_level_rti_refreshes_every_k_re_plans_and_still_converges():
    robot = load_robot("tendon_1seg")
    rti = RealTimeNMPC(robot, nodes_per_segment=5, refresh=4)
    res = run_closed_loop(robot, rti, random_target(robot, 0), 200)
    assert rti.refreshed[:8] == [True, False, False, False] * 2
    assert res.error is None and res.failed_solves == 0 and res.reduction >= 100


@pytest.mark.parametrize("kwargs", [{"refresh": 0}, {"refresh": 1.5},
                                    {"refresh_threshold": -1.0}])
def test_multi_level_settings_are_checked(kwargs):
    with pytest.raises(ValueError):
        RealTimeNMPC(load_robot("tendon_1seg"), nodes_per_segment=3, **kwargs)


def test_parallel_preparation_gives_the_serial_rti_s_inputs():
    from rodocp.control.rti_parallel import ParallelRTI

    robot = load_robot("tendon_1seg")
    target = random_target(robot, 0)
    serial = run_closed_loop(robot, RealTimeNMPC(robot, nodes_per_segment=5, refresh=3),
                             target, 40)
    rti = ParallelRTI(robot, nodes_per_segment=5, refresh=3)
    try:
        for _ in range(2):  # a second run on the same controller starts afresh
            res = run_closed_loop(robot, rti, target, 40)
            np.testing.assert_allclose(res.tensions, serial.tensions, rtol=0, atol=1e-12)
            assert len(rti.wait_seconds) == len(rti.preparation_seconds) == 20
            assert rti.refreshed[:6] == [True, False, False] * 2
            assert 0 <= rti.late <= 20
    finally:
        rti.close()
    assert rti._worker is None


def test_more_qps_per_replan_converge_towards_the_gauss_newton_fixed_point():
    # iterations = 3: each further QP is a Gauss–Newton step from the last plan; the step that
    # would follow the third is smaller than the first one (the SQP converges on this
    # problem), and the closed loop keeps one `refreshed` entry per re-plan
    robot, rti = small_rti(solver="qpoases", r=3.0, iterations=3)
    target = random_target(robot, 3)
    start = Measurement.from_shape(solve_statics(robot, np.zeros(robot.num_tendons)), 10)
    rti.reset(start, target)
    rti.control(start)
    assert len(rti.refreshed) == 1
    state, u_prev = rti.prediction.sim.save_state(), rti.u_prev.copy()
    offset = rti.disturbance - rti.reference
    zero = np.zeros(robot.num_tendons)

    def step_from(V):
        V_next, ok, _ = rti.feedback(*rti.qp_data(rti.prepare(state, zero, V, refresh=True),
                                                  offset), zero)
        assert ok
        return V_next

    rti._qp_warm = None
    V1 = step_from(np.tile(zero, len(rti.blocks)))  # one QP from holding the input
    V3 = rti.last_plan
    held = np.tile(zero, len(rti.blocks))
    assert np.abs(step_from(V3) - V3).max() < 0.5 * np.abs(V1 - held).max()
    assert np.allclose(u_prev, V3[:robot.num_tendons])
    with pytest.raises(ValueError, match="iterations"):
        small_rti(iterations=0)
