"""Statics against known solutions: arcs, Euler elastica, convergence order, span, robustness."""

import math

import casadi as ca
import numpy as np
import pytest

import rodocp
from rodocp.rod.statics import StaticsSolver, statics_solver


def one_segment(nodes=100, **kw):
    seg = rodocp.Segment(length=1.0, nodes=nodes, tendons=(rodocp.Tendon(offset=0.04),))
    return rodocp.Robot(segments=(seg,), name=f"one_{nodes}", **kw)


@pytest.mark.parametrize("angle_deg", [1, 10, 45, 90, 120, 150])
def test_single_tendon_gives_constant_curvature_arc(angle_deg):
    robot = rodocp.load_robot("tendon_1seg")
    EI = robot.segments[0].material.bending_stiffness
    kappa = math.radians(angle_deg)  # L = 1 m
    tau = kappa * EI / 0.04
    shape = rodocp.solve_statics(robot, [tau, 0, 0])
    exact = np.array([(1 - math.cos(kappa)) / kappa, 0.0, math.sin(kappa) / kappa])
    displacement = np.linalg.norm(exact - [0, 0, 1])
    assert np.linalg.norm(shape.tip_position - exact) <= 1e-4 * displacement
    np.testing.assert_allclose(shape.curvature[:, 1], kappa, rtol=1e-8)
    # arcs at every node, not only at the tip
    s = shape.s
    arc = np.stack([(1 - np.cos(kappa * s)) / kappa, 0 * s, np.sin(kappa * s) / kappa], 1)
    assert np.abs(shape.positions - arc).max() < 1e-8


def test_pulling_tendon_at_120_degrees_bends_toward_it():
    shape = rodocp.solve_statics(rodocp.load_robot("tendon_1seg"), [0, 2.0, 0])
    direction = shape.tip_position[:2] / np.linalg.norm(shape.tip_position[:2])
    np.testing.assert_allclose(direction, [math.cos(2 * math.pi / 3), math.sin(2 * math.pi / 3)],
                               atol=1e-9)


def elastica_robot(nodes):
    EI = rodocp.Material().bending_stiffness
    return rodocp.Robot(segments=(rodocp.Segment(length=1.0, nodes=nodes),),
                        name=f"elastica_{nodes}", tip_force=(EI, 0.0, 0.0))  # P L^2 / EI = 1


def test_euler_elastica_tip_load():
    shape = rodocp.solve_statics(elastica_robot(100), [])
    assert abs(shape.tip_position[0] - 0.3017) < 1e-3
    assert abs((1 - shape.tip_position[2]) - 0.0564) < 1e-3
    # the internal force equals the tip load everywhere (no distributed loads)
    np.testing.assert_allclose(shape.force, np.tile([rodocp.Material().bending_stiffness, 0, 0],
                                                    (shape.num_nodes, 1)), atol=1e-9)


def test_spatial_convergence_order_is_four():
    ref = rodocp.solve_statics(elastica_robot(320), []).tip_position
    errors = [np.linalg.norm(rodocp.solve_statics(elastica_robot(n), []).tip_position - ref)
              for n in (5, 10, 20)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.8), orders


def test_tension_in_segment_j_leaves_proximal_segments_straight():
    robot = rodocp.load_robot("tendon_3seg")
    tau = np.zeros(9)
    tau[6:9] = [5.0, 1.0, 0.0]
    shape = rodocp.solve_statics(robot, tau)
    proximal = shape.segment_index[2]
    np.testing.assert_allclose(shape.positions[:proximal + 1, :2], 0.0, atol=1e-9)
    assert np.linalg.norm(shape.tip_position[:2]) > 0.1


def test_base_routed_tendon_bends_proximal_segment():
    robot = rodocp.load_robot("base_routed_2seg")
    shape = rodocp.solve_statics(robot, [0, 0, 2.0, 0])  # distal tendon at 90°
    mid = shape.segment_index[1]
    assert shape.positions[mid, 1] > 0.01  # proximal segment bends toward +y too


def test_helical_routing_twists_out_of_plane_and_matches_expression():
    robot = rodocp.load_robot("helical_2seg")
    shape = rodocp.solve_statics(robot, [0, 0, 3.0, 0])
    assert abs(shape.tip_position[1]) > 1e-3  # a straight tendon at 0° would stay in x-z
    seg = robot.segments[1]
    t0 = seg.tendons[0]

    def helix(s):
        th = 2 * math.pi * t0.turns_per_meter * s
        return t0.offset * ca.vertcat(ca.cos(th), ca.sin(th), 0)

    custom = robot.segments[1].__class__(
        length=seg.length, nodes=seg.nodes, material=seg.material,
        tendons=(rodocp.Tendon(offset=t0.offset, routing=helix), seg.tendons[1]))
    robot2 = rodocp.Robot(segments=(robot.segments[0], custom), name="helical_expr")
    shape2 = rodocp.solve_statics(robot2, [0, 0, 3.0, 0])
    np.testing.assert_allclose(shape2.positions, shape.positions, atol=1e-10)


def test_gravity_sag_matches_small_deflection_beam():
    mat = rodocp.Material()
    L, w = 0.3, mat.density * mat.area * 9.81
    robot = rodocp.Robot(segments=(rodocp.Segment(length=L, nodes=60),), name="sag",
                         gravity=(-9.81, 0.0, 0.0))
    shape = rodocp.solve_statics(robot, [])
    expected = w * L**4 / (8 * mat.bending_stiffness)  # cantilever under uniform load
    assert expected < 0.02 * L  # small deflection regime
    assert shape.tip_position[0] == pytest.approx(-expected, rel=2e-2)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5])
def test_paper_robots_solve_random_tensions_cold(n):
    robot = rodocp.load_robot(f"tendon_{n}seg")
    solver = statics_solver(robot)
    rng = np.random.default_rng(n)
    for _ in range(100):
        tau = rng.uniform(0, 8, robot.num_tendons)
        shape = solver.solve(tau)
        assert solver.last_result.converged and np.all(np.isfinite(shape.positions))
        # global equilibrium: the base reaction balances the loads of segment 1's own tendons
        # (their entry loads act at the clamp): n(0) = -(sum of segment 1 tensions) e3
        np.testing.assert_allclose(shape.force[0], [0, 0, -tau[:3].sum()], atol=1e-7)


@pytest.mark.parametrize("n", [2, 5])
def test_straight_initial_guess_converges_by_continuation(n):
    robot = rodocp.load_robot(f"tendon_{n}seg")
    solver = statics_solver(robot)
    tau = np.random.default_rng(7).uniform(0, 8, robot.num_tendons)
    x = solver.solve_unknowns(tau, solver.problem.straight_guess())
    ref = solver.solve_unknowns(tau)
    np.testing.assert_allclose(x, ref, atol=1e-6)


def test_warm_start_reproduces_and_is_cheaper():
    robot = rodocp.load_robot("tendon_2seg")
    solver = statics_solver(robot)
    tau = np.array([1.0, 2.0, 0.5, 3.0, 0.0, 1.0])
    first = solver.solve(tau)
    warm = solver.solve(tau + 0.01, initial_guess=first)
    cold = solver.solve(tau + 0.01)
    np.testing.assert_allclose(warm.positions, cold.positions, atol=1e-9)
    with pytest.raises(ValueError, match="initial_guess has 101 nodes"):
        solver.solve(tau, initial_guess=rodocp.solve_statics(rodocp.load_robot("tendon_1seg"),
                                                             [0, 0, 0]))


def test_more_shooting_intervals_give_the_same_shape():
    robot = rodocp.load_robot("tendon_2seg")
    tau = [2.0, 0.0, 1.0, 0.0, 4.0, 1.0]
    a = statics_solver(robot).solve(tau)
    b = StaticsSolver(robot, intervals_per_segment=4).solve(tau)
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-9)


def test_compiled_cache_is_reused_and_vm_agrees(monkeypatch, tmp_path):
    monkeypatch.setenv("RODOCP_CACHE", str(tmp_path))
    robot = one_segment(nodes=20)
    first = StaticsSolver(robot)
    second = StaticsSolver(robot)
    assert first.compile_info["compiled"] and not first.compile_info["cached"]
    assert second.compile_info["cached"]
    monkeypatch.setenv("RODOCP_NO_COMPILE", "1")
    vm = StaticsSolver(robot)
    assert not vm.compile_info["compiled"]
    np.testing.assert_allclose(vm.solve([3.0]).positions, second.solve([3.0]).positions,
                               atol=1e-12)


def test_statics_rejects_bad_tensions():
    robot = rodocp.load_robot("tendon_1seg")
    with pytest.raises(ValueError, match="tendons can only pull"):
        rodocp.solve_statics(robot, [-1, 0, 0])


def test_a_continuation_that_stops_short_of_the_tensions_is_not_converged(monkeypatch):
    # issue #35: the loop's iteration budget could end it right after a stage at λ < 1
    # converged, and that stage was returned as the solution for the full tensions
    from rodocp.rod.newton import NewtonResult

    solver = statics_solver(one_segment(nodes=20))
    tau = np.array([3.0])

    def converges_short_of_tau(x0, t):  # every stage but the last; costly, as on a hard path
        return NewtonResult(x0, not np.allclose(t, tau), 0.0, 1000, 1)

    monkeypatch.setattr(solver, "_newton", converges_short_of_tau)
    assert not solver._continuation(tau).converged


def test_a_solve_does_not_depend_on_the_jacobian_an_earlier_solve_left():
    # 1-segment robot with a 50 g tip payload (compressive, above the Euler load): after the
    # solve at zero tension (as a simulator's reset does) Newton with the kept Jacobian did
    # not converge for these tensions, and neither did the continuation; a fresh one does
    robot = rodocp.load_robot("tendon_1seg", dynamics="paper").with_changes(
        tip_force=(0.0, 0.0, -0.05 * 9.81), name="payload50g")
    tau = np.array([2.9154674669587246, 4.090694362875492, 3.660608081418811])
    fresh = StaticsSolver(robot).solve(tau)
    solver = StaticsSolver(robot)
    solver.solve(np.zeros(3))
    np.testing.assert_allclose(solver.solve(tau).positions, fresh.positions, atol=1e-9)
