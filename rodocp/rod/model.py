"""The Kirchhoff rod (inextensible, unshearable) with general tendon loads, as CasADi functions.

One source of the physics for statics and dynamics. The state along arclength is

    y = [p (3, world), R (9, column-major), n (3, world internal force),
         m (3, body internal moment)]            (statics, 18 entries)
    y = [..., q (3, body linear velocity), ω (3, body angular velocity)]   (dynamics, 24)

Two dynamics share this source (``Robot.translational_inertia``). The full physics has the
linear-momentum balance n_s = −f + ρA R (q_t + ω×q) (plus air drag). The paper's model drops
that inertia: the force balance is static at every instant, while the moment balance keeps the
rotary inertia ρJ, the shear coupling e3 × n (which the statics needs) and the Kelvin–Voigt
damping, so the shape follows the tensions with the lag B/(EI). The velocities q, ω are still
integrated in arclength (ω feeds the rotary inertia; q is then only an output).

Time derivatives enter only through the BDF-α form  x_t = c0·x + x_h  for the quantities
``AUX = [q, ω, u, u_s]`` (u the body curvature, u_s its arclength derivative). Statics is the
same system with c0 = 0 and zero history, without the velocity states.

The distributed tendon loads follow Rucker & Webster (T-RO 2011). They depend on the curvature
derivative u_s, so at every evaluation the 3×3 linear system (Φ + H) u_s = rhs is solved
(Φ = K_bt + c0·B_bt); the coupling terms are kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rodocp.robot import Robot, Tendon
from rodocp.rod.parameters import (
    SEGMENT_QUANTITIES,
    TENDON_QUANTITIES,
    parameter_vector,
    routing_kind,
    segment_parameters,
)

STATIC_STATE = 18
DYNAMIC_STATE = 24
AUX = 12
E3 = ca.DM([0.0, 0.0, 1.0])


def hat(v: ca.SX) -> ca.SX:
    """Skew-symmetric matrix of a 3-vector: hat(a) @ b = a × b."""
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]),
        ca.horzcat(v[2], 0, -v[0]),
        ca.horzcat(-v[1], v[0], 0),
    )


@dataclass(frozen=True)
class ActiveTendon:
    """A tendon as seen from one segment: its tension index and where its arclength starts."""

    tendon: Tendon
    index: int
    """Index into the robot's tension vector."""
    start: float
    """Global arclength at which the tendon's own arclength (its routing argument) is zero."""
    lead: float = 0.0
    """Tendon arclength at the base of the segment that sees it (segment start − start)."""


def active_tendons(robot: Robot, k: int) -> list[ActiveTendon]:
    """Tendons that run through segment ``k`` (they load it with distributed forces)."""
    starts = robot.segment_starts
    out, index = [], 0
    for j, seg in enumerate(robot.segments):
        for t in seg.tendons:
            if (t.span == "segment" and j == k) or (t.span == "base" and j >= k):
                start = 0.0 if t.span == "base" else float(starts[j])
                out.append(ActiveTendon(t, index, start, float(starts[k]) - start))
            index += 1
    return out


def routing_position(tendon: Tendon, s: ca.SX, geometry: ca.SX) -> ca.SX:
    """Body-frame tendon position r at the tendon's own arclength ``s``, given its geometry
    (x0, y0, turns per metre: :data:`~rodocp.rod.parameters.TENDON_QUANTITIES`) as numbers or
    symbols; a custom routing is its own expression."""
    if callable(tendon.routing):
        return ca.reshape(ca.SX(tendon.routing(s)), 3, 1)
    x0, y0 = geometry[0], geometry[1]
    if tendon.routing == "helical":  # r(0) turned by 2π · turns_per_meter · s about e3
        phi = 2.0 * np.pi * geometry[2] * s
        c, sn = ca.cos(phi), ca.sin(phi)
        return ca.vertcat(c * x0 - sn * y0, sn * x0 + c * y0, 0)
    return ca.vertcat(x0, y0, 0)


def _routing(t: ActiveTendon, s: ca.SX, geometry: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """r, r_s, r_ss of a tendon's body-frame routing at its own arclength ``s``."""
    sym, geo = ca.SX.sym("sigma"), ca.SX.sym("geometry", 3)
    r = routing_position(t.tendon, sym, geo)
    r_s = ca.jacobian(r, sym)
    r_ss = ca.jacobian(r_s, sym)
    f = ca.Function("routing", [sym, geo], [r, r_s, r_ss])
    return f(s, geometry)


def unpack(y: ca.SX) -> dict[str, ca.SX]:
    """Named parts of a rod state vector."""
    parts = {"p": y[0:3], "R": ca.reshape(y[3:12], 3, 3), "n": y[12:15], "m": y[15:18]}
    if y.shape[0] == DYNAMIC_STATE:
        parts["q"], parts["w"] = y[18:21], y[21:24]
    return parts


class SegmentPhysics:
    """Symbolic pointwise physics of one segment: arclength ODE and tendon point loads.

    Arclength ``s`` is local to the segment and ``tau`` holds only the tensions of the tendons
    that run through it (:attr:`tendons`, in that order). The physical parameters are the
    segment's derived vector ``p`` (:func:`~rodocp.rod.parameters.segment_parameters`):
    symbols in the compiled code, so that segments of equal topology share one function
    whatever their materials and geometry; numbers (the robot's own, the default) for numeric
    helpers.
    """

    def __init__(self, robot: Robot, k: int, dynamic: bool, p: ca.SX | None = None):
        self.robot, self.k, self.dynamic = robot, k, dynamic
        self.tendons = active_tendons(robot, k)
        if p is None:
            p = segment_parameters(robot, k, parameter_vector(robot), self.tendons)
        self.p = p
        n = len(SEGMENT_QUANTITIES)
        self.K = ca.diag(p[1:4])
        self.B = p[4] * ca.DM.eye(3) if dynamic else ca.DM.zeros(3, 3)
        self.rho_a = p[5]
        self.rho_j = ca.diag(p[6:9])
        self.gravity = p[9:12]
        self.air_drag = p[12]
        m = len(TENDON_QUANTITIES)
        self.geometry = [p[n + m * j:n + m * j + 3] for j in range(len(self.tendons))]
        self.lead = [p[n + m * j + 3] for j in range(len(self.tendons))]
        self.nx = DYNAMIC_STATE if dynamic else STATIC_STATE

    @staticmethod
    def num_parameters(robot: Robot, k: int) -> int:
        """Length of segment ``k``'s derived parameter vector ``p``."""
        return len(SEGMENT_QUANTITIES) + len(TENDON_QUANTITIES) * len(active_tendons(robot, k))

    @property
    def tension_indices(self) -> list[int]:
        """Indices into the robot's tension vector of this segment's ``tau`` input."""
        return [t.index for t in self.tendons]

    def local_index(self, t: ActiveTendon) -> int:
        """Position of tendon ``t`` in this segment's ``tau`` input."""
        return self.tension_indices.index(t.index)

    def signature(self) -> str:
        """The topology of this segment's functions (equal ⇒ one compiled function serves)."""
        seg = self.robot.segments[self.k]
        own = set(range(self.robot.tension_slices()[self.k].start,
                        self.robot.tension_slices()[self.k].stop))
        kinds = [(routing_kind(t.tendon), t.tendon.span, t.index in own) for t in self.tendons]
        return repr((self.dynamic, seg.nodes, self.robot.translational_inertia,
                     self.robot.shear_coupling, kinds))

    # -- pointwise quantities ------------------------------------------------------------------
    def curvature(self, m: ca.SX, hist: ca.SX, c0: ca.SX) -> ca.SX:
        """Body curvature u from the body moment m = K u + B (c0 u + u_h)."""
        phi = self.K + c0 * self.B
        rhs = m - ca.mtimes(self.B, hist[6:9])
        return ca.vertcat(*[rhs[i] / phi[i, i] for i in range(3)])

    def rhs(self, y: ca.SX, s: ca.SX, tau: ca.SX, hist: ca.SX, c0: ca.SX):
        """dy/ds and the BDF-α quantities [q, ω, u, u_s] at one point."""
        x = unpack(y)
        R, n, m = x["R"], x["n"], x["m"]
        u = self.curvature(m, hist, c0)
        phi = self.K + c0 * self.B
        a_sum = ca.SX.zeros(3)
        b_sum = ca.SX.zeros(3)
        G = ca.SX.zeros(3, 3)
        H = ca.SX.zeros(3, 3)
        for j, t in enumerate(self.tendons):
            r, r_s, r_ss = _routing(t, s + self.lead[j], self.geometry[j])
            pb_s = ca.cross(u, r) + r_s + E3
            pb_hat = hat(pb_s)
            A_i = -tau[j] * ca.mtimes(pb_hat, pb_hat) / ca.norm_2(pb_s) ** 3
            a_i = ca.mtimes(A_i, ca.cross(u, pb_s) + ca.cross(u, r_s) + r_ss)
            r_hat = hat(r)
            a_sum += a_i
            b_sum += ca.cross(r, a_i)
            G -= ca.mtimes(A_i, r_hat)
            H -= ca.mtimes(r_hat, ca.mtimes(A_i, r_hat))
        nb = ca.mtimes(R.T, n)
        moment_rhs = -ca.cross(u, m) - b_sum
        if not self.dynamic or self.robot.shear_coupling:
            moment_rhs -= ca.cross(E3, nb)
        f_ext = self.rho_a * self.gravity
        if self.dynamic:
            q, w = x["q"], x["w"]
            q_t = c0 * q + hist[0:3]
            w_t = c0 * w + hist[3:6]
            u_t = c0 * u + hist[6:9]
            rjw = ca.mtimes(self.rho_j, w)
            moment_rhs += ca.mtimes(self.rho_j, w_t) + ca.cross(w, rjw)
            moment_rhs -= ca.mtimes(self.B, hist[9:12])
            if self.robot.translational_inertia:
                f_ext = f_ext - self.air_drag * ca.mtimes(R, q)
        u_s = ca.solve(phi + H, moment_rhs)
        m_s = ca.mtimes(phi, u_s)
        f_tendon = a_sum + ca.mtimes(G, u_s)
        n_s = -f_ext - ca.mtimes(R, f_tendon)
        p_s = ca.mtimes(R, E3)
        R_s = ca.mtimes(R, hat(u))
        parts = [p_s, ca.reshape(R_s, 9, 1), n_s, m_s]
        if self.dynamic:
            m_s += ca.mtimes(self.B, hist[9:12])
            parts[3] = m_s
            if self.robot.translational_inertia:
                n_s += self.rho_a * ca.mtimes(R, ca.cross(w, q) + q_t)
                parts[2] = n_s
            parts += [-ca.cross(u, q) + ca.cross(w, E3), u_t - ca.cross(u, w)]
            aux = ca.vertcat(q, w, u, u_s)
        else:
            aux = ca.vertcat(ca.SX.zeros(6), u, u_s)
        return ca.vertcat(*parts), aux

    def moment_curvature(self, s: ca.SX, tau: ca.SX) -> ca.SX:
        """Curvature K⁻¹ Σ τ (e3 × r) the tendons' moment alone would cause (initial guesses)."""
        m = ca.SX.zeros(3)
        for j, t in enumerate(self.tendons):
            r, _, _ = _routing(t, s + self.lead[j], self.geometry[j])
            m += tau[j] * ca.cross(E3, r)
        return ca.vertcat(*[m[i] / self.K[i, i] for i in range(3)])

    def point_load(self, y: ca.SX, s: ca.SX, tau: ca.SX, hist: ca.SX, c0: ca.SX,
                   tendons: list[ActiveTendon], sign: float) -> tuple[ca.SX, ca.SX]:
        """World force and body moment that ``tendons`` apply to a disk at state ``y``.

        ``sign = -1`` where tendons terminate (they pull the disk back along themselves),
        ``+1`` where they enter a segment from its own actuator (self-equilibrated span).
        """
        x = unpack(y)
        u = self.curvature(x["m"], hist, c0)
        force_b = ca.SX.zeros(3)
        moment_b = ca.SX.zeros(3)
        for t in tendons:
            j = self.local_index(t)
            r, r_s, _ = _routing(t, s + self.lead[j], self.geometry[j])
            pb_s = ca.cross(u, r) + r_s + E3
            f = sign * tau[j] * pb_s / ca.norm_2(pb_s)
            force_b += f
            moment_b += ca.cross(r, f)
        return ca.mtimes(x["R"], force_b), moment_b


def terminating_tendons(robot: Robot, k: int) -> list[ActiveTendon]:
    """Tendons of segment ``k``: they terminate at its tip disk."""
    own = range(robot.tension_slices()[k].start, robot.tension_slices()[k].stop)
    return [t for t in active_tendons(robot, k) if t.index in own]


def entering_tendons(robot: Robot, k: int) -> list[ActiveTendon]:
    """Tendons that enter segment ``k`` at its base disk from an actuator mounted there."""
    return [t for t in terminating_tendons(robot, k) if t.tendon.span == "segment"]


def initial_straight_state(s: float, dynamic: bool) -> np.ndarray:
    """State of the straight, unloaded rod at arclength ``s``."""
    y = np.zeros(DYNAMIC_STATE if dynamic else STATIC_STATE)
    y[2] = s
    y[3:12] = np.eye(3).ravel(order="F")
    return y
