"""The NMPC's terminal cost: the rod model linearized at an equilibrium, and the held-input
tail's cost-to-go built from it."""

import numpy as np
import pytest

from rodocp.control import RealTimeNMPC, target_from_shape
from rodocp.control.nmpc import NonlinearMPC
from rodocp.control.terminal import LinearizedStep, TerminalCost
from rodocp.robot import load_robot
from rodocp.rod.statics import solve_statics


@pytest.fixture(scope="module")
def rti():
    robot = load_robot("tendon_2seg")  # the demo's NMPC model (5 nodes): compiled code shared
    controller = RealTimeNMPC(robot, nodes_per_segment=5, dt=0.05, horizon=4, blocks=(1, 3),
                              r=3.0, terminal_seconds=0.5)
    near = target_from_shape(solve_statics(controller.model_robot,
                                           np.array([2.5, 2.0, 2.2, 1.8, 2.4, 2.0])), 10)
    controller._cost.terminal = controller.terminal = controller._terminal_cost(
        controller._target_linearization(near))
    return controller


def test_the_linearized_step_s_static_gain_is_the_statics_jacobian(rti):
    # K = C (I − A)⁻¹ B + D, from the step's tangents, against central differences of the
    # model's static equilibria: the whole linearization (A, B, C, D) enters K
    pred, lin = rti.prediction, rti.terminal.linearization
    h = 1e-5
    K_fd = np.empty_like(rti.terminal.static_gain)
    for j in range(pred.m):
        e = np.zeros(pred.m)
        e[j] = h
        pred.sim.reset(lin.tensions + e)
        plus = pred.points()
        pred.sim.reset(lin.tensions - e)
        K_fd[:, j] = (plus - pred.points()) / (2 * h)
    K = rti.terminal.static_gain
    np.testing.assert_allclose(K, K_fd, atol=1e-7 * np.abs(K_fd).max())
    assert np.abs(K).max() > 1e-3  # the points do move with the tensions (m per N)
    assert np.max(np.abs(np.linalg.eigvals(lin.A))) < 1.0  # the anchored rod is stable


def test_the_linearized_step_follows_the_nonlinear_step(rti):
    # ten steps of a small tension change from the equilibrium: the linear and the model's
    # points agree to first order
    pred, lin = rti.prediction, rti.terminal.linearization
    du = np.zeros(pred.m)
    du[1] = 1e-3
    pred.sim.reset(lin.tensions)
    z = np.zeros(lin.A.shape[0])
    for _ in range(10):
        y = lin.C @ z + lin.D @ du
        z = lin.A @ z + lin.B @ du
        pred.sim.advance(lin.tensions + du)
    moved = pred.points() - lin.points
    np.testing.assert_allclose(moved, y, atol=1e-3 * np.abs(y).max())


def small_system(seed: int = 0, nz: int = 6, m: int = 2, ny: int = 9) -> LinearizedStep:
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(nz, nz)))
    A = Q @ np.diag(rng.uniform(0.3, 0.95, nz)) @ Q.T
    return LinearizedStep(A, rng.normal(size=(nz, m)), rng.normal(size=(ny, nz)),
                          rng.normal(size=(ny, m)), rng.normal(size=nz), rng.uniform(0, 3, m),
                          rng.normal(size=ny))


@pytest.mark.parametrize("stride", [1, 3])
def test_the_terminal_cost_is_the_held_input_tail_summed(stride):
    lin = small_system()
    rng = np.random.default_rng(1)
    W = rng.uniform(0.5, 2.0, lin.C.shape[0])
    cost = TerminalCost.from_linearization(lin, W, steps=7, stride=stride)
    zH, uH = lin.state + rng.normal(size=lin.A.shape[0]), lin.tensions + rng.normal(size=2)
    offset = rng.normal(size=lin.C.shape[0])

    def tail(w):  # the linear model stepped with the held input, every stride-th error
        dz, du = w[:lin.A.shape[0]], w[lin.A.shape[0]:]
        total = 0.0
        for k in range(7 * stride):
            e = lin.points + lin.C @ dz + lin.D @ du + offset
            if k % stride == 0:
                total += 0.5 * stride * e @ (W * e)
            dz = lin.A @ dz + lin.B @ du
        return total

    w = cost.deviation(zH, uH)
    value, grad = cost.terms(w, offset)
    # the tail from w, with the steady state's share: the closed form only with δz_eq exact
    assert value == pytest.approx(tail(w), rel=1e-10)
    fd = np.array([(tail(w + 1e-6 * e) - tail(w - 1e-6 * e)) / 2e-6 for e in np.eye(w.size)])
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


def test_the_tracking_cost_s_gradient_with_the_terminal_cost_matches_finite_differences(rti):
    pred, cost = rti.prediction, rti._cost
    u_prev = np.full(pred.m, 2.0)
    pred.sim.reset(u_prev)
    state = pred.sim.save_state()
    rng = np.random.default_rng(2)
    offset = rng.normal(0.0, 0.01, pred.ny)
    V = np.tile(u_prev, len(rti.blocks)) + rng.normal(0.0, 0.1, pred.nv)
    cost.start(state, offset)
    value, grad, _ = cost.terms(V)
    terminal = cost.terminal
    cost.terminal = None
    without, _, _ = cost.terms(V + 1e-12)  # the cache keys on V: a fresh rollout
    cost.terminal = terminal
    assert value - without > 0.05 * value  # the terminal cost is a real part of it
    h = 1e-5
    for j in rng.choice(pred.nv, 4, replace=False):
        e = np.zeros(pred.nv)
        e[j] = h
        cost.start(state, offset)
        fd = (cost.terms(V + e)[0] - cost.terms(V - e)[0]) / (2 * h)
        assert grad[j] == pytest.approx(fd, rel=1e-4, abs=1e-6 * np.abs(grad).max())


def test_the_terminal_cost_s_settings_are_checked():
    robot = load_robot("tendon_1seg")
    with pytest.raises(ValueError, match="terminal_seconds"):
        NonlinearMPC(robot, nodes_per_segment=5, terminal_seconds=-1.0)
    with pytest.raises(ValueError, match="shorter than one tail step"):
        NonlinearMPC(robot, nodes_per_segment=5, terminal_seconds=0.005)
    with pytest.raises(ValueError, match="terminal_stride"):
        NonlinearMPC(robot, nodes_per_segment=5, terminal_seconds=1.0, terminal_stride=0)


def test_a_state_correction_is_added_to_the_model_s_bdf_alpha_state(rti):
    # the estimator's correction (rodocp.control.estimate): z + dz, read back the same way,
    # and carried by the next step (the points move with it)
    pred = rti.prediction
    pred.sim.reset(np.full(pred.m, 2.0))
    before = pred.state_vector(pred.sim.save_state())
    dz = np.random.default_rng(3).normal(0.0, 1e-4, before.size)
    pred.add_to_state(dz)
    np.testing.assert_allclose(pred.state_vector(pred.sim.save_state()), before + dz,
                               rtol=0, atol=1e-15)
    pred.sim.step(np.full(pred.m, 2.0))
    corrected = pred.points()
    pred.sim.reset(np.full(pred.m, 2.0))
    pred.sim.step(np.full(pred.m, 2.0))
    assert np.abs(corrected - pred.points()).max() > 1e-7
