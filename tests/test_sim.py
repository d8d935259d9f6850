"""Dynamics against known solutions: statics agreement, beam frequency and damping, order."""

import math

import numpy as np
import pytest

import rodocp
from rodocp.data import RampHoldSchedule
from rodocp.sim import BDFAlpha, SimulationError, Simulator


def paper_segment(bending_damping=5e-4, nodes=100):
    mat = rodocp.Material(bending_damping=bending_damping)
    seg = rodocp.Segment(length=1.0, nodes=nodes, material=mat,
                         tendons=(rodocp.Tendon(offset=0.04),))
    return rodocp.Robot(segments=(seg,), name=f"seg_b{bending_damping:g}_n{nodes}")


def test_public_api_names():
    assert rodocp.Simulator is Simulator and rodocp.SimulationError is SimulationError


def test_bdf_alpha_coefficients():
    b = BDFAlpha(0.01, 0.0)  # α = 0 is BDF2
    assert (b.c0, b.c1, b.c2, b.d1) == pytest.approx((150.0, -200.0, 50.0, 0.0))
    b = BDFAlpha(0.01, -0.2)
    assert b.c0 + b.c1 + b.c2 == pytest.approx(0.0, abs=1e-9)  # constants have zero rate


def test_held_tension_converges_to_statics():
    # ζ ≈ 0.7: settles in ~1.5 s; 20 nodes, the topology of the other tests here (compiled once)
    robot = paper_segment(bending_damping=0.025, nodes=20)
    sim = Simulator(robot, dt=0.01)
    sim.reset()
    for _ in range(250):
        shape = sim.step([3.0])
    static = rodocp.solve_statics(robot, [3.0])
    assert np.linalg.norm(shape.tip_position - static.tip_position) < 1e-4
    assert np.abs(shape.linear_velocity).max() < 1e-3


def test_reset_to_tension_is_stationary():
    robot = rodocp.load_robot("tendon_2seg")
    tau = [1.0, 0.0, 3.0, 0.0, 2.0, 0.5]
    sim = Simulator(robot)
    start = sim.reset(tau)
    for _ in range(5):
        shape = sim.step(tau)
    np.testing.assert_allclose(shape.positions, start.positions, atol=1e-9)
    np.testing.assert_allclose(start.positions, rodocp.solve_statics(robot, tau).positions,
                               atol=1e-9)


def _release(robot, dt, steps):
    sim = Simulator(robot, dt=dt)
    sim.reset([0.1])  # small initial bend (~0.03 rad), then release
    return np.array([sim.step([0.0]).tip_position[0] for _ in range(steps)])


def _zero_crossings(t, x):
    i = np.where(np.diff(np.sign(x)) != 0)[0]
    return t[i] - x[i] * (t[i + 1] - t[i]) / (x[i + 1] - x[i]), i


def test_first_bending_frequency_and_kelvin_voigt_damping():
    dt = 0.005
    mat = rodocp.Material()
    f1 = 1.8751**2 / (2 * math.pi) * math.sqrt(mat.bending_stiffness / (mat.density * mat.area))
    assert f1 == pytest.approx(1.399, abs=1e-3)
    # 20 nodes, the topology of the other tests here (the first mode's frequency is within
    # 1e-4 of the 100-node rod's: fourth order in space)
    x = _release(paper_segment(bending_damping=2e-5, nodes=20), dt, 600)
    t = dt * np.arange(1, x.size + 1)
    tc, _ = _zero_crossings(t, x)
    f = 1.0 / (2 * np.mean(np.diff(tc)))
    assert abs(f / f1 - 1) < 0.01
    # damping ratio of the paper's Kelvin–Voigt damping: ζ = b ω1 / (2 EI)
    b = 5e-4
    x = _release(paper_segment(bending_damping=b, nodes=20), dt, 600)
    _, idx = _zero_crossings(t, x)
    peaks = np.array([np.abs(x[a:c]).max() for a, c in zip(idx[:-1], idx[1:], strict=True)])
    zeta = -np.polyfit(np.arange(peaks.size), np.log(peaks), 1)[0] / math.pi
    zeta_kv = b * 2 * math.pi * f1 / (2 * mat.bending_stiffness)
    assert abs(zeta / zeta_kv - 1) < 0.10, (zeta, zeta_kv)


def test_time_step_refinement_shows_second_order():
    robot = paper_segment(nodes=20)
    T = 0.16

    def tip(dt):
        sim = Simulator(robot, dt=dt)
        sim.reset()
        n = int(round(T / dt))
        for k in range(n):
            t = (k + 1) * dt
            shape = sim.step([2.0 * (1 - math.cos(math.pi * t / T)) / 2])  # smooth ramp
        return shape.tip_position

    ref = tip(0.00125)
    errors = [np.linalg.norm(tip(dt) - ref) for dt in (0.02, 0.01, 0.005)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.6), (errors, orders)


# 3–5 segments compile three robots that no other default test needs (70–200 s each from an
# empty cache): they run with the slow tests; 1 and 2 segments check the same in the default
@pytest.mark.parametrize("n", [1, 2, *(pytest.param(n, marks=pytest.mark.slow) for n in (3, 4, 5))])
def test_ramp_and_hold_runs_on_paper_robots(n):
    robot = rodocp.load_robot(f"tendon_{n}seg")
    sim = Simulator(robot)
    schedule = RampHoldSchedule(robot.num_tendons, seed=100 + n)
    sim.reset()
    for k in range(schedule.num_steps):
        shape = sim.step(schedule.tension(k))
    assert sim.step_count == 250 and np.all(np.isfinite(shape.positions))


@pytest.mark.slow
@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_ramp_and_hold_many_seeds(n):
    robot = rodocp.load_robot(f"tendon_{n}seg")
    sim = Simulator(robot)
    for seed in range(20):
        schedule = RampHoldSchedule(robot.num_tendons, seed=seed)
        sim.reset()
        for k in range(schedule.num_steps):
            sim.step(schedule.tension(k))


def test_a_hard_ramp_trajectory_is_solved():
    # trajectory 257 of seed 0 on the 3-segment robot has a step where Newton from the
    # extrapolation failed before the compression start and the continuation from it existed
    from rodocp.collect import CollectionSettings
    robot3 = rodocp.load_robot("tendon_3seg")
    sim3 = Simulator(robot3)
    schedule = CollectionSettings().schedule(robot3.num_tendons, 257)
    sim3.reset()
    for k in range(160):
        sim3.step(schedule.tension(k))
    assert sim3.step_count == 160


def test_failed_step_raises_and_keeps_last_good_state():
    robot = paper_segment(nodes=20)
    sim = Simulator(robot, tol=1e-30, max_iter=3)  # an unreachable tolerance
    start = sim.reset()
    with pytest.raises(SimulationError, match=r"step 1 \(t = 0.0100 s\) did not converge"):
        sim.step([5.0])
    assert sim.time == 0.0 and sim.step_count == 0
    np.testing.assert_array_equal(sim.shape.positions, start.positions)


def test_simulator_input_errors():
    robot = paper_segment(nodes=20)
    with pytest.raises(ValueError, match="dt must be a finite number > 0"):
        Simulator(robot, dt=0.0)
    sim = Simulator(robot)
    with pytest.raises(RuntimeError, match=r"call Simulator.reset\(\)"):
        sim.step([1.0])
    sim.reset()
    with pytest.raises(ValueError, match="tendons can only pull"):
        sim.step([-1.0])


def test_the_retry_rescues_a_step_and_solves_the_same_bdf_step():
    robot = paper_segment(nodes=20)  # the topology of the other tests here
    reference = Simulator(robot, newton_steps=None)  # exact Newton: iterations are telling
    reference.reset()
    expected = reference.step([2.0])
    assert reference.last_stats.iterations > 3 and not reference.last_stats.retried
    # 3 Newton iterations are not enough for this jump from rest: the retry takes over
    sim = Simulator(robot, max_iter=3, newton_steps=None)
    sim.reset()
    shape = sim.step([2.0])
    assert sim.last_stats.retried and sim.last_stats.substeps == 0
    np.testing.assert_allclose(shape.positions, expected.positions, atol=1e-9)
    assert sim.step_residual() <= sim.newton.tol
    # without globalization the same step fails, and the state is kept
    strict = Simulator(robot, max_iter=3, newton_steps=None, globalize=False)
    strict.reset()
    with pytest.raises(SimulationError, match="did not converge"):
        strict.step([2.0])
    assert strict.step_count == 0


def test_a_step_whose_bdf_alpha_solves_all_fail_is_taken_by_sub_steps_at_the_applied_tensions():
    # issue #35: the tension continuation returned a stage converged at λ < 1, which the step
    # then stored under the full tensions. Here every solve of the BDF-α step at the applied
    # tensions fails (and only those): the step must end at the applied tensions, by sub-steps
    from rodocp.rod.newton import NewtonResult

    robot = paper_segment(nodes=20)
    sim = Simulator(robot, max_iter=3, newton_steps=None)
    applied = np.array([2.0])
    functions, solve = sim._newton_functions, sim._stage_newton.solve

    def tagged(tau, hist, c0, exact=False):
        residual, jacobian = functions(tau, hist, c0, exact)
        residual.full_step = bool(np.allclose(tau, applied) and c0 == sim.bdf.c0)
        return residual, jacobian

    def failing_at_the_full_step(x0, residual, jacobian, **kw):
        result = solve(x0, residual, jacobian, **kw)
        if getattr(residual, "full_step", False):
            return NewtonResult(result.x, False, 1.0, result.iterations,
                                result.jacobian_evaluations)
        return result

    sim._newton_functions, sim._stage_newton.solve = tagged, failing_at_the_full_step
    sim.reset()
    sim.step(applied)
    assert sim.last_stats.substeps > 0
    assert sim.step_residual(applied) <= sim.newton.tol
    assert sim.step_residual() == sim.step_residual(applied)


def test_step_residual_tells_a_step_from_one_at_other_tensions():
    sim = Simulator(paper_segment(nodes=20))
    sim.reset()
    with pytest.raises(RuntimeError, match="no step taken"):
        sim.step_residual()
    sim.step([1.0])
    assert sim.step_residual() <= sim.newton.tol
    assert sim.step_residual([1.1]) > 1e3 * sim.newton.tol


def test_newton_jacobian_approximates_the_exact_one_and_leaves_the_solution_unchanged():
    from rodocp.control.nmpc import coarse_robot
    from rodocp.rod.shooting import ShootingProblem

    robot = rodocp.load_robot("tendon_2seg")
    sim = Simulator(robot)  # Newton's Jacobian from 10 RK4 steps per segment instead of 100
    exact = Simulator(robot)
    exact._newton_jacobian = exact._residual_jacobian  # the same library's exact Jacobian
    assert "newton_jacobian" in sim.functions
    # with 10 nodes per segment there is nothing to coarsen: no second Jacobian is built
    coarse = ShootingProblem(coarse_robot(robot, 10), dynamic=True, per_segment=2,
                             newton_steps=10)
    assert "newton_jacobian" not in coarse.build()
    tips = []
    for s in (exact, sim):
        s.reset()
        tips.append([s.step([2.0 * min(k, 10) / 10, 0.5, 0.0, 1.0, 0.0, 0.3]).positions
                     for k in range(30)])
    np.testing.assert_allclose(tips[1], tips[0], atol=1e-8)
    st = sim.save_state()
    x, args = st["x"], (st["tau"], st["hist"], sim.bdf.c0)
    residual, exact_jacobian = sim._newton_functions(*args, exact=True)
    F, J = exact_jacobian(x)
    np.testing.assert_array_equal(J, sim.residual_jacobian(x, *args))
    # the exact Jacobian is the derivative of the residual (central differences)
    eps = 1e-6
    fd = np.column_stack([(residual(x + eps * e) - residual(x - eps * e)) / (2 * eps)
                          for e in np.eye(len(F))])
    np.testing.assert_allclose(fd, J, atol=1e-5 * np.abs(J).max())
    # the approximate one: not the same matrix, but chord steps with it contract by > 100×
    F_newton, J_approx = sim._newton_functions(*args)[1](x)
    np.testing.assert_allclose(F_newton, F, rtol=0, atol=1e-14 * np.abs(F).max())  # same F
    assert np.abs(J_approx - J).max() > 1e-6 * np.abs(J).max()
    contraction = np.abs(np.linalg.eigvals(np.eye(len(F)) - np.linalg.solve(J_approx, J))).max()
    assert contraction < 1e-2, contraction


def test_advance_is_step_without_the_shape_and_the_shape_is_built_on_demand():
    robot = rodocp.load_robot("tendon_1seg")
    a, b = Simulator(robot, dt=0.01), Simulator(robot, dt=0.01)
    a.reset(), b.reset()
    for u in ([1.0, 0.0, 0.5], [2.0, 0.3, 0.0]):
        shape = a.step(u)
        b.advance(u)
        np.testing.assert_array_equal(b.positions, shape.positions)
        np.testing.assert_array_equal(b.shape.positions, shape.positions)
        np.testing.assert_array_equal(b.shape.rotations, shape.rotations)
        assert b.shape.time == shape.time and b.step_count == a.step_count
    saved = b.save_state()
    b.advance([0.0, 0.0, 3.0])
    b.restore_state(saved)
    np.testing.assert_array_equal(b.shape.positions, a.shape.positions)
