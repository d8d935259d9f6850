"""The Kelvin–Voigt relaxation start of a BDF-α step: where the step's own equations put the rod.

A step of the rod dynamics is a boundary-value problem in arclength whose Newton basin can be
far smaller than the distance the rod moves in one step. On the paper's dynamics (no
translational inertia) the shape follows the tensions with the Kelvin–Voigt lag B/(EI) ≈ 3 ms,
so after a jump in tensions the rod moves by up to a metre in one 10 ms step. The last
solution, or its extrapolation, is then outside Newton's basin (measured on the 3-segment
robot: pure Newton from the last solution diverged for a 5 % change of the tensions).

The step's moment law gives a start that needs no solve. With the BDF-α rate u_t = c0·u + u_h,
the body moment is m = K u + B u_t = (K + c0 B) u + B u_h, and for self-equilibrated tendon
loads the moment each cross-section carries is the tendons' own, m ≈ Σ τ e3 × r. Hence

    u(s) ≈ (K + c0 B)⁻¹ (Σ τ e3 × r(s) − B u_h(s))

at every stage point, from which the pose follows by integrating R_s = R û, p_s = R e3, and the
velocities by the exact transport identities of the arclength ODEs,

    (R ω)_s = R u_t,        (R q)_s = R (ω × e3),

so that the start is consistent along the whole rod (no pose gaps between the shooting
intervals). Newton converges from it in 3–5 iterations on steps to random tensions (3-segment
robot, paper's dynamics), where from the last solution it failed.

The start is a compiled CasADi function of (tensions, history, c0), generated with the step's
other functions: 0.13 ms per call on its buffers (3 segments), where the same arithmetic in
numpy cost 1–2 ms.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from rodocp.rod.model import SegmentPhysics, hat, routing_position
from rodocp.rod.shooting import ShootingProblem

__all__ = ["relaxation_start"]


def _rodrigues(w: ca.SX) -> ca.SX:
    """exp(hat(w)) (the series where |w| is tiny keeps the derivative finite at 0)."""
    th2 = ca.dot(w, w)
    th = ca.sqrt(th2 + 1e-300)
    a = ca.if_else(th2 > 1e-16, ca.sin(th) / th, 1.0 - th2 / 6.0)
    b = ca.if_else(th2 > 1e-16, (1.0 - ca.cos(th)) / th2, 0.5 - th2 / 24.0)
    W = hat(w)
    return ca.DM.eye(3) + a * W + b * ca.mtimes(W, W)


def _kinematics_step() -> ca.Function:
    """One RK4 step of the pose and of R ω, R q, given the curvature and its rate at the four
    stage points: (R, p, W = R ω, Q = R q; u (3 × 4), u_t (3 × 4), h) ↦ the same at s + h."""
    R9, p, W, Q = ca.SX.sym("R", 9), ca.SX.sym("p", 3), ca.SX.sym("W", 3), ca.SX.sym("Q", 3)
    u, u_t, h = ca.SX.sym("u", 3, 4), ca.SX.sym("u_t", 3, 4), ca.SX.sym("h")
    R = ca.reshape(R9, 3, 3)
    R_half = ca.mtimes(R, _rodrigues(0.5 * h * u[:, 1]))
    R_next = ca.mtimes(R, _rodrigues(h * u[:, 1]))
    stage_R = [R, R_half, R_half, R_next]
    Ru_t = [ca.mtimes(stage_R[k], u_t[:, k]) for k in range(4)]
    # (R ω)_s = R u_t with the RK4 stage weights; (R q)_s = (R ω) × (R e3) by Simpson
    W_next = W + h / 6.0 * (Ru_t[0] + 2.0 * Ru_t[1] + 2.0 * Ru_t[2] + Ru_t[3])
    W_half = W + 0.25 * h * (Ru_t[0] + Ru_t[1])
    g0, g_half = ca.cross(W, R[:, 2]), ca.cross(W_half, R_half[:, 2])
    g1 = ca.cross(W_next, R_next[:, 2])
    Q_next = Q + h / 6.0 * (g0 + 4.0 * g_half + g1)
    p_next = p + h * R_half[:, 2]
    return ca.Function("relaxation_step", [R9, p, W, Q, u, u_t, h],
                       [ca.reshape(R_next, 9, 1), p_next, W_next, Q_next])


def relaxation_start(problem: ShootingProblem) -> ca.Function:
    """The CasADi function (tau, hist, c0, params) ↦ x of the relaxation start (module
    docstring); ``params`` as for the step's other functions.

    Parameters
    ----------
    problem
        The dynamic shooting problem of the step (its interval layout and BDF-α history
        columns).
    """
    if not problem.dynamic:
        raise ValueError("the relaxation start is for dynamic steps (dynamic=True)")
    robot = problem.robot
    tau = ca.MX.sym("tau", robot.num_tendons)
    hist = ca.MX.sym("hist", 12, problem.num_hist)
    c0 = ca.MX.sym("c0")
    P = ca.MX.sym("params", problem.num_params)
    seg_p, seg_h, _ = problem.parameter_symbols(P)
    step = _kinematics_step()
    R, p = ca.MX(ca.DM.eye(3).reshape((9, 1))), ca.MX.zeros(3)
    W, Q = ca.MX.zeros(3), ca.MX.zeros(3)
    starts, col = [], 0
    for i, (iv, num_cols) in enumerate(zip(problem.intervals, problem.hist_columns,
                                           strict=True)):
        k = iv.segment
        phys = SegmentPhysics(robot, k, True, seg_p[k])
        stages = 4 * iv.steps
        s_local = seg_h[k] * ca.DM(iv.first + (
            np.arange(iv.steps)[:, None] + np.array([0.0, 0.5, 0.5, 1.0])).ravel()).T
        moment = ca.MX.zeros(3, stages)  # e3 × Σ τ r at every stage point (body frame)
        compression = ca.MX(0.0)
        for j, t in enumerate(phys.tendons):
            sym, geo = ca.SX.sym("s"), ca.SX.sym("geometry", 3)
            r_of_s = ca.Function("r", [sym, geo], [routing_position(t.tendon, sym, geo)])
            r = r_of_s.map(stages)(s_local + phys.lead[j], phys.geometry[j])  # (3, stages)
            e3_x_r = ca.vertcat(-r[1, :], r[0, :], ca.MX.zeros(1, stages))
            moment += tau[t.index] * e3_x_r
            compression += tau[t.index]
        K, B = phys.p[1:4], phys.p[4] * ca.DM.ones(3)
        u_h = hist[6:9, col:col + stages]
        col += num_cols
        phi = ca.repmat(K + c0 * B, 1, stages)
        u = (moment - ca.repmat(B, 1, stages) * u_h) / phi
        u_t = c0 * u + u_h
        Rm = ca.reshape(R, 3, 3)
        y = [p, R, -compression * Rm[:, 2], moment[:, 0],
             ca.mtimes(Rm.T, Q), ca.mtimes(Rm.T, W)]
        starts.append(ca.vertcat(*y[2:4]) if i == 0 else ca.vertcat(*y))
        chain = step.mapaccum("relaxation_chain", iv.steps, [0, 1, 2, 3], [0, 1, 2, 3])
        R_all, p_all, W_all, Q_all = chain(R, p, W, Q, u, u_t, seg_h[k])
        R, p, W, Q = R_all[:, -1], p_all[:, -1], W_all[:, -1], Q_all[:, -1]
    x = ca.vertcat(*starts)
    return ca.Function("relaxation_start", [tau, hist, c0, P], [x],
                       ["tau", "hist", "c0", "params"], ["x"])
