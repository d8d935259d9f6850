"""Nonlinear MPC on the rod dynamics: exact sensitivities, prediction = plant, closed loop."""

import numpy as np
import pytest

from rodocp.control import Measurement, random_target, run_closed_loop, target_from_shape
from rodocp.control.nmpc import NonlinearMPC, coarse_robot
from rodocp.robot import load_robot
from rodocp.rod.statics import solve_statics
from rodocp.sim import SimulationError, Simulator


def test_sensitivities_match_finite_differences():
    robot = load_robot("tendon_2seg")  # the demo's NMPC model: its compiled code is shared
    ctrl = NonlinearMPC(robot, nodes_per_segment=5, dt=0.05, horizon=4, blocks=(1, 3))
    pred = ctrl.prediction
    pred.sim.reset(np.full(6, 0.5))
    state = pred.sim.save_state()
    V = np.random.default_rng(3).uniform(0.5, 3.0, pred.nv)
    _, S = pred.rollout(state, V)
    S_fd = np.empty_like(S)
    eps = 1e-5
    for j in range(pred.nv):
        dv = np.zeros(pred.nv)
        dv[j] = eps
        yp, _ = pred.rollout(state, V + dv, sensitivities=False)
        ym, _ = pred.rollout(state, V - dv, sensitivities=False)
        S_fd[:, j] = (yp - ym) / (2 * eps)
    np.testing.assert_allclose(S, S_fd, atol=1e-6 * np.abs(S).max())


def test_tracking_cost_derivatives_reach_casadi_as_gradient_and_gauss_newton_hessian():
    import casadi as ca

    robot = load_robot("tendon_2seg")  # shares the compiled code of the test above
    ctrl = NonlinearMPC(robot, nodes_per_segment=5, dt=0.05, horizon=4, blocks=(1, 3))
    pred, cost = ctrl.prediction, ctrl._cost
    pred.sim.reset(np.full(6, 0.5))
    rng = np.random.default_rng(5)
    cost.start(pred.sim.save_state(), rng.normal(0.0, 0.05, pred.ny))
    V = rng.uniform(0.5, 3.0, pred.nv)
    v = ca.MX.sym("v", pred.nv)
    f, g, H = (ca.Function(n, [v], [e])(V).full() for n, e in (
        ("f", cost(v)), ("g", ca.gradient(cost(v), v)), ("H", ca.hessian(cost(v), v)[0])))
    eps = 1e-5
    g_fd = [(cost.terms(V + eps * e)[0] - cost.terms(V - eps * e)[0]) / (2 * eps)
            for e in np.eye(pred.nv)]
    np.testing.assert_allclose(g.ravel(), g_fd, rtol=1e-5, atol=1e-7 * np.abs(g).max())
    _, S = pred.rollout(pred.sim.save_state(), V)
    np.testing.assert_allclose(H, S.T @ (cost.weights[:, None] * S), rtol=1e-12)
    assert f.item() == cost.terms(V)[0] > 0


def test_prediction_equal_to_plant_matches_the_rollout_of_its_inputs():
    # the 5-node model of the closed-loop tests: its compiled code is shared with them
    plant = coarse_robot(load_robot("tendon_1seg"), 5)
    ctrl = NonlinearMPC(plant, nodes_per_segment=5, dt=0.01, plant_dt=0.01, horizon=6, r=1.0)
    start = np.array([2.0, 2.0, 2.0])  # away from the bounds: no constraint active
    target = target_from_shape(solve_statics(plant, [3.0, 1.5, 2.5]), 10)
    sim = Simulator(plant, dt=0.01)
    meas = Measurement.from_shape(sim.reset(start), 10)
    ctrl.reset(meas, target, tensions=start)
    step = ctrl.control(meas)
    assert step.success
    V = ctrl.last_plan
    assert 0.05 < V.min() and V.max() < ctrl.u_max - 0.05
    predicted = ctrl.predicted_points(V)
    for k, u in enumerate(ctrl.planned_tensions(V)):
        points = sim.step(u).subsample(10)
        np.testing.assert_allclose(predicted[k], points, atol=1e-6)
    assert np.max(np.abs(predicted[-1] - predicted[0])) > 1e-3  # the rod really moved


def test_nmpc_closed_loop_reduces_the_error_100x():
    robot = load_robot("tendon_1seg")
    ctrl = NonlinearMPC(robot, nodes_per_segment=5, dt=0.05, horizon=10)
    res = run_closed_loop(robot, ctrl, random_target(robot, 0), 200)
    assert res.error is None and res.failed_solves == 0
    assert res.reduction >= 100, res.summary()
    assert np.all((res.tensions >= 0) & (res.tensions <= 8.0))
    held = sum(s == "hold" for s in res.statuses)
    assert held == 200 - 200 // 5  # re-plans every 0.05 s
    moves = np.abs(np.diff(res.tensions[::5], axis=0))
    assert moves.max() <= ctrl.du_max + 1e-6  # the move bounds hold


def test_a_failed_model_step_restarts_the_model_instead_of_stalling(monkeypatch):
    robot = load_robot("tendon_1seg")
    ctrl = NonlinearMPC(robot, nodes_per_segment=5, dt=0.05, horizon=4, blocks=(1, 3))
    target = random_target(robot, 0)
    sim = Simulator(robot)
    meas = Measurement.from_shape(sim.reset(), 10)
    ctrl.reset(meas, target)
    assert ctrl.control(meas).success
    model = ctrl.prediction.sim
    real_step = model.step

    def failing_step(tensions):  # fails once: the model's own step, not the rollouts
        monkeypatch.setattr(model, "step", real_step)
        raise SimulationError("forced")

    for _ in range(4):  # hold steps do not touch the model
        assert ctrl.control(meas).status == "hold"
    applied = ctrl.u_prev.copy()
    monkeypatch.setattr(model, "step", failing_step)
    step = ctrl.control(meas)  # the re-plan: the model cannot follow the applied input
    assert ctrl.model_resets == 1 and step.success and step.status != "hold"
    # restarted at rest in the static equilibrium of the applied input, and planned from it
    assert model.time == 0.0
    np.testing.assert_allclose(model.shape.tensions, applied)


def test_a_model_without_equilibrium_after_a_failed_step_stays_where_it_was(monkeypatch):
    # seen in the studies: the model's step failed at tensions where its statics did not
    # converge either, and the StaticsError stopped the run (and the study with it)
    from rodocp.rod.statics import StaticsError

    robot = load_robot("tendon_1seg")
    ctrl = NonlinearMPC(robot, nodes_per_segment=5, dt=0.05, horizon=4, blocks=(1, 3))
    sim = Simulator(robot)
    meas = Measurement.from_shape(sim.reset(), 10)
    ctrl.reset(meas, random_target(robot, 0))
    assert ctrl.control(meas).success
    model = ctrl.prediction.sim
    for _ in range(4):
        ctrl.control(meas)
    before = model.save_state()

    def fail(*args, **kwargs):
        raise SimulationError("forced")

    def no_equilibrium(*args, **kwargs):
        raise StaticsError("forced")

    monkeypatch.setattr(model, "step", fail)
    monkeypatch.setattr(model, "reset", no_equilibrium)
    step = ctrl.control(meas)
    assert (ctrl.model_resets, ctrl.model_stalls) == (1, 1) and step.status != "hold"
    np.testing.assert_array_equal(model.save_state()["x"], before["x"])


@pytest.mark.slow
def test_nmpc_on_two_segments_reduces_the_error_100x():
    # the default settings (0.02 s steps, 0.5 s horizon, |Δu| <= 1 N per step), coarse model
    robot = load_robot("tendon_2seg")
    ctrl = NonlinearMPC(robot, nodes_per_segment=5)
    res = run_closed_loop(robot, ctrl, random_target(robot, 1000), 200)
    assert res.error is None and res.failed_solves == 0 and ctrl.model_resets == 0
    assert res.reduction >= 100, res.summary()
