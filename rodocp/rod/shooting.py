"""Multiple-shooting discretization of the rod boundary-value problem.

Each segment is split into one or more shooting intervals integrated with classical RK4 in
arclength (4th order; exact arcs to ~1e-9 at 100 steps). The unknowns are the base internal
force and moment, and the full state at the start of every further interval. The residual
collects continuity (with the tendon point loads at segment boundaries) and the free-end
conditions.

For dynamics every RK4 stage point carries its own BDF-α history (columns of ``hist``), so a
stationary history reproduces the static equations exactly: dynamics and statics share one
discrete system.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rodocp.robot import Robot
from rodocp.rod.model import (
    AUX,
    DYNAMIC_STATE,
    STATIC_STATE,
    SegmentPhysics,
    entering_tendons,
    initial_straight_state,
    terminating_tendons,
)
from rodocp.rod.parameters import parameter_vector, segment_parameters


@dataclass(frozen=True)
class Interval:
    """One shooting interval: ``steps`` RK4 steps of size ``h`` from arclength ``s0``, which is
    node ``first`` of its segment (the compiled code takes h and s0 from the segment's length
    at run time; ``s0`` and ``h`` here are the robot's own, for numeric helpers)."""

    segment: int
    s0: float
    steps: int
    h: float
    first: int = 0


def make_intervals(robot: Robot, per_segment: int = 1) -> list[Interval]:
    """Split every segment into ``per_segment`` shooting intervals of near-equal node count."""
    if per_segment < 1:
        raise ValueError(f"intervals per segment must be >= 1, got {per_segment}")
    out = []
    for k, (seg, s_start) in enumerate(zip(robot.segments, robot.segment_starts, strict=True)):
        h = seg.length / seg.nodes
        counts = np.diff(np.linspace(0, seg.nodes, min(per_segment, seg.nodes) + 1).round())
        first = 0
        for c in counts.astype(int):
            out.append(Interval(k, float(s_start + first * h), int(c), h, first))
            first += int(c)
    return out


class ShootingProblem:
    """Symbolic multiple-shooting residual of the static or BDF-α dynamic rod BVP.

    Parameters
    ----------
    robot
        The robot.
    dynamic
        Build the BDF-α time-step problem (velocity states, histories, ``c0``) instead of statics.
    per_segment
        Shooting intervals per segment.
    newton_steps
        Also build ``newton_jacobian``: the Jacobian from RK4 sensitivities integrated with
        about this many steps per segment instead of the residual's one per node (None: not
        built). Newton's chord steps need only an approximate Jacobian; the residual, and so
        the solution, is unchanged.
    """

    def __init__(self, robot: Robot, *, dynamic: bool, per_segment: int = 1,
                 newton_steps: int | None = None):
        if newton_steps is not None and not (isinstance(newton_steps, int) and newton_steps >= 1):
            raise ValueError(f"newton_steps must be None or an integer >= 1, got {newton_steps!r}")
        self.robot, self.dynamic = robot, dynamic
        self.newton_steps = newton_steps
        self.nx = DYNAMIC_STATE if dynamic else STATIC_STATE
        self.intervals = make_intervals(robot, per_segment)
        self.physics = [SegmentPhysics(robot, k, dynamic) for k in range(robot.num_segments)]
        self.hist_columns = [4 * iv.steps + 1 for iv in self.intervals]
        self.num_hist = int(sum(self.hist_columns))
        self.num_unknowns = 6 + self.nx * (len(self.intervals) - 1)
        self.num_nodes_raw = sum(iv.steps + 1 for iv in self.intervals)
        self.num_params = len(parameter_vector(robot))

    # -- symbolic building blocks --------------------------------------------------------------
    def _sx_inputs(self, k: int):
        y = ca.SX.sym("y", self.nx)
        s = ca.SX.sym("s")
        tau = ca.SX.sym("tau", len(self.physics[k].tendons))
        hist = ca.SX.sym("hist", AUX)
        c0 = ca.SX.sym("c0")
        p = ca.SX.sym("p", SegmentPhysics.num_parameters(self.robot, k))
        return y, s, tau, hist, c0, p

    def _symbolic_physics(self, k: int, p: ca.SX) -> SegmentPhysics:
        return SegmentPhysics(self.robot, k, self.dynamic, p)

    def _rhs_functions(self, k: int) -> tuple[ca.Function, ca.Function]:
        """SX functions (y, s, tau, hist, c0, p) ↦ (f, aux) and ↦ (f, aux, ∂f/∂y)."""
        y, s, tau, hist, c0, p = self._sx_inputs(k)
        f, aux = self._symbolic_physics(k, p).rhs(y, s, tau, hist, c0)
        ins = [y, s, tau, hist, c0, p]
        return (ca.Function(f"rhs_seg{k}", ins, [f, aux]),
                ca.Function(f"rhs_jac_seg{k}", ins, [f, aux, ca.jacobian(f, y)]))

    def _rk4_step(self, k: int) -> ca.Function:
        """One RK4 step of segment ``k``: (y, s, tau, hist4, c0, p, h) ↦ (y_next, aux at the
        stages)."""
        rhs, _ = self._rhs_functions(k)
        y, s, tau, _, c0, p = self._sx_inputs(k)
        hist4, h = ca.SX.sym("hist4", AUX, 4), ca.SX.sym("h")
        k1, a1 = rhs(y, s, tau, hist4[:, 0], c0, p)
        k2, a2 = rhs(y + h / 2 * k1, s + h / 2, tau, hist4[:, 1], c0, p)
        k3, a3 = rhs(y + h / 2 * k2, s + h / 2, tau, hist4[:, 2], c0, p)
        k4, a4 = rhs(y + h * k3, s + h, tau, hist4[:, 3], c0, p)
        y_next = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function(f"rk4_seg{k}", [y, s, tau, hist4, c0, p, h],
                           [y_next, ca.horzcat(a1, a2, a3, a4)])

    def _rk4_sensitivity(self, k: int, directions: int) -> ca.Function:
        """The RK4 step carrying the derivative Φ (nx × ``directions``) of its state along.

        The sensitivity is the exact derivative of the discrete RK4 map (chain rule through
        the four stages), so Newton sees the true Jacobian of the discretized residual.
        """
        _, rhs_jac = self._rhs_functions(k)
        n_tau = len(self.physics[k].tendons)
        ym, phi = ca.MX.sym("y", self.nx), ca.MX.sym("phi", self.nx, directions)
        sm, taum = ca.MX.sym("s"), ca.MX.sym("tau", n_tau)
        hm, cm = ca.MX.sym("hist4", AUX, 4), ca.MX.sym("c0")
        pm = ca.MX.sym("p", SegmentPhysics.num_parameters(self.robot, k))
        h = ca.MX.sym("h")
        eye = ca.DM.eye(self.nx)
        k1, _, J1 = rhs_jac(ym, sm, taum, hm[:, 0], cm, pm)
        k2, _, J2 = rhs_jac(ym + h / 2 * k1, sm + h / 2, taum, hm[:, 1], cm, pm)
        D2 = ca.mtimes(J2, eye + h / 2 * J1)
        k3, _, J3 = rhs_jac(ym + h / 2 * k2, sm + h / 2, taum, hm[:, 2], cm, pm)
        D3 = ca.mtimes(J3, eye + h / 2 * D2)
        k4, _, J4 = rhs_jac(ym + h * k3, sm + h, taum, hm[:, 3], cm, pm)
        D4 = ca.mtimes(J4, eye + h * D3)
        A = eye + h / 6 * (J1 + 2 * D2 + 2 * D3 + D4)
        y_next = ym + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function(f"rk4_sens_seg{k}_{directions}", [ym, phi, sm, taum, hm, cm, pm, h],
                           [y_next, ca.mtimes(A, phi)]).expand()

    def _translation_invariant(self, k: int) -> bool:
        """Whether segment ``k``'s arclength ODE ignores the position p (then ∂y_end/∂p0 is
        [I; 0] and p needs no sensitivity directions)."""
        y, s, tau, hist, c0, p = self._sx_inputs(k)
        f, _ = self._symbolic_physics(k, p).rhs(y, s, tau, hist, c0)
        return not ca.depends_on(f, y[0:3])

    def _pointwise(self, k: int) -> tuple[ca.Function, ca.Function, ca.Function]:
        """(aux at a node, point load of terminating tendons, point load of entering ones)."""
        y, s, tau, hist, c0, p = self._sx_inputs(k)
        phys = self._symbolic_physics(k, p)
        ins = [y, s, tau, hist, c0, p]
        _, aux = phys.rhs(y, s, tau, hist, c0)
        f_aux = ca.Function(f"aux_seg{k}", ins, [aux])
        term = phys.point_load(y, s, tau, hist, c0, terminating_tendons(self.robot, k), -1.0)
        ent = phys.point_load(y, s, tau, hist, c0, entering_tendons(self.robot, k), +1.0)
        f_term = ca.Function(f"term_seg{k}", ins, list(term))
        f_ent = ca.Function(f"enter_seg{k}", ins, list(ent))
        return f_aux, f_term, f_ent

    def _base_state(self, nm: ca.MX) -> ca.MX:
        y = ca.MX(initial_straight_state(0.0, self.dynamic))
        return ca.vertcat(y[0:12], nm, y[18:])

    def _interval_start(self, x: ca.MX, i: int) -> ca.MX:
        if i == 0:
            return self._base_state(x[0:6])
        off = 6 + self.nx * (i - 1)
        return x[off:off + self.nx]

    def _boundary_residual(self, x, ends, tau_parts, hist_parts, c0, point, sym) -> ca.MX:
        """Continuity/jump and free-end conditions, given the interval end states ``ends``
        (``sym``: the parameters, see :meth:`parameter_symbols`)."""
        residuals = []
        seg_p, seg_h, P = sym
        for i, iv in enumerate(self.intervals):
            k = iv.segment
            y_end, h_end = ends[i], hist_parts[i][:, -1]
            s_end = seg_h[k] * (iv.first + iv.steps)
            tau_k = tau_parts[k]
            last = i == len(self.intervals) - 1
            f_term = m_term = 0
            if last or self.intervals[i + 1].segment != k:
                f_term, m_term = point[k][1](y_end, s_end, tau_k, h_end, c0, seg_p[k])
            if last:
                R_end = ca.reshape(y_end[3:12], 3, 3)
                f_tip = P[3:6] + f_term
                m_tip = ca.mtimes(R_end.T, P[6:9]) + m_term
                residuals += [y_end[12:15] - f_tip, y_end[15:18] - m_tip]
                continue
            nxt = self.intervals[i + 1]
            y_next = self._interval_start(x, i + 1)
            if nxt.segment == k:
                residuals.append(y_next - y_end)
                continue
            f_ent, m_ent = point[nxt.segment][2](y_next, 0.0, tau_parts[nxt.segment],
                                                 hist_parts[i + 1][:, 0], c0,
                                                 seg_p[nxt.segment])
            jump = ca.vertcat(ca.MX.zeros(12), f_term + f_ent, m_term + m_ent,
                              ca.MX.zeros(self.nx - STATIC_STATE))
            residuals.append(y_next - (y_end - jump))
        return ca.vertcat(*residuals)

    def _stride(self, iv: Interval) -> int:
        """Fine RK4 steps merged into one sensitivity step for ``newton_jacobian``: the
        largest divisor of the interval's steps leaving >= ``newton_steps`` per segment."""
        limit = max(1, self.robot.segments[iv.segment].nodes // self.newton_steps)
        return max(d for d in range(1, limit + 1) if iv.steps % d == 0)

    def _end_sensitivities(self, x, tau_parts, hist_parts, c0, sym, exact: bool) -> list:
        """Per interval: (y_end, Φ) with Φ = ∂y_end/∂y_start (nx × nx) by the RK4 sensitivity.

        Unless ``exact``, the sensitivities are integrated with longer RK4 steps (see
        :meth:`_stride`; stage histories taken from the fine grid): an approximate Jacobian
        for Newton's chord steps at a fraction of the cost. Only the directions the unknowns move
        are propagated: the base's n, m for the first interval, and no position directions
        where the ODE ignores p (then ∂y_end/∂p0 = [I; 0]).
        """
        nx = self.nx
        seg_p, seg_h, _ = sym
        cache: dict[tuple, ca.Function] = {}
        out = []
        for i, iv in enumerate(self.intervals):
            k = iv.segment
            free_p = self._translation_invariant(k)
            first_dir = 12 if i == 0 else (3 if free_p else 0)
            last_dir = 18 if i == 0 else nx
            n_dir = last_dir - first_dir
            step_len = 1 if exact else self._stride(iv)
            steps = iv.steps // step_len
            key = (self.physics[k].signature(), steps, n_dir)
            if key not in cache:
                sens = self._rk4_sensitivity(k, n_dir)
                cache[key] = sens.mapaccum("sens", steps, 2)
            h_iv = hist_parts[i]
            nodes = np.arange(steps) * step_len  # fine node index at each step's start
            if step_len == 1:
                cols = (4 * nodes[:, None] + np.arange(4)).ravel()
            else:
                # the midpoint: a fine node (even step_len) or a fine step's midpoint stage
                half = 4 * (nodes + step_len // 2) + step_len % 2
                cols = np.column_stack([4 * nodes, half, half, 4 * (nodes + step_len)])
                cols = cols.ravel()
            s_row = seg_h[k] * ca.DM(iv.first + nodes).T
            seed = ca.DM.eye(nx)[:, first_dir:last_dir]
            y_all, phi_all = cache[key](self._interval_start(x, i), seed, s_row,
                                        ca.repmat(tau_parts[k], 1, steps),
                                        h_iv[:, [int(c) for c in cols]],
                                        ca.repmat(c0, 1, steps),
                                        ca.repmat(seg_p[k], 1, steps),
                                        ca.repmat(seg_h[k] * step_len, 1, steps))
            blocks = [ca.MX(nx, first_dir), phi_all[:, -n_dir:], ca.MX(nx, nx - last_dir)]
            if i > 0 and free_p:
                blocks[0] = ca.MX(ca.DM.eye(nx)[:, 0:3])
            out.append((y_all[:, -1], ca.horzcat(*blocks)))
        return out

    def parameter_symbols(self, P: ca.MX) -> tuple[list, list, ca.MX]:
        """Per segment its derived parameters and its RK4 step h = length / nodes, and the
        robot's parameters ``P`` (:func:`~rodocp.rod.parameters.parameter_vector`)."""
        seg_p = [segment_parameters(self.robot, k, P, phys.tendons)
                 for k, phys in enumerate(self.physics)]
        seg_h = [p[0] / seg.nodes for p, seg in zip(seg_p, self.robot.segments, strict=True)]
        return seg_p, seg_h, P

    def build(self) -> dict[str, ca.Function]:
        """CasADi functions ``residual``, ``residual_jacobian`` and ``profile``, and with
        ``newton_steps`` also ``newton_jacobian`` (F and an approximate J, for Newton; not
        built when it would be the exact one).

        Inputs are ``(x, tau, params)`` for statics and ``(x, tau, hist, c0, params)`` for
        dynamics, where ``hist`` is (AUX × num_hist), ``c0`` the BDF-α coefficient and
        ``params`` the robot's :func:`~rodocp.rod.parameters.parameter_vector`: the functions
        serve every robot of this one's topology.
        """
        robot = self.robot
        x = ca.MX.sym("x", self.num_unknowns)
        P = ca.MX.sym("params", self.num_params)
        sym = self.parameter_symbols(P)
        seg_p, seg_h, _ = sym
        tau = ca.MX.sym("tau", robot.num_tendons)
        if self.dynamic:
            hist = ca.MX.sym("hist", AUX, self.num_hist)
            c0 = ca.MX.sym("c0")
        else:
            hist, c0 = ca.MX.zeros(AUX, self.num_hist), ca.MX(0.0)
        by_signature: dict[str, tuple] = {}
        steppers: dict[tuple, ca.Function] = {}
        for k, phys in enumerate(self.physics):
            by_signature.setdefault(phys.signature(), self._pointwise(k))
        point = [by_signature[phys.signature()] for phys in self.physics]
        tau_parts = [tau[p.tension_indices] if p.tension_indices else ca.MX(0, 1)
                     for p in self.physics]
        hist_parts, col = [], 0
        for cols in self.hist_columns:
            hist_parts.append(hist[:, col:col + cols])
            col += cols
        nodes, auxes, ends = [], [], []
        for i, iv in enumerate(self.intervals):
            k = iv.segment
            y0 = self._interval_start(x, i)
            key = (self.physics[k].signature(), iv.steps)
            if key not in steppers:
                steppers[key] = self._rk4_step(k).mapaccum(iv.steps)
            tau_k, h_iv = tau_parts[k], hist_parts[i]
            s_row = seg_h[k] * ca.DM(iv.first + np.arange(iv.steps)).T
            y_all, aux_all = steppers[key](y0, s_row, ca.repmat(tau_k, 1, iv.steps),
                                           h_iv[:, :4 * iv.steps], ca.repmat(c0, 1, iv.steps),
                                           ca.repmat(seg_p[k], 1, iv.steps),
                                           ca.repmat(seg_h[k], 1, iv.steps))
            y_end = y_all[:, -1]
            aux_end = point[k][0](y_end, seg_h[k] * (iv.first + iv.steps), tau_k,
                                  h_iv[:, -1], c0, seg_p[k])
            nodes.append(ca.horzcat(y0, y_all))
            auxes.append(ca.horzcat(aux_all, aux_end))
            ends.append(y_end)
        F = self._boundary_residual(x, ends, tau_parts, hist_parts, c0, point, sym)
        # Jacobian by the chain rule: F(x, Y_end(x)) with dY_end/dx = Φ · dY0/dx.
        end_syms = [ca.MX.sym(f"ye{i}", self.nx) for i in range(len(self.intervals))]
        F_sym = self._boundary_residual(x, end_syms, tau_parts, hist_parts, c0, point, sym)
        starts = ca.vertcat(*[self._interval_start(x, i) for i in range(len(self.intervals))])
        dstart_dx = ca.jacobian(starts, x)
        ins = [x, tau, hist, c0, P] if self.dynamic else [x, tau, P]
        names = ["x", "tau", "hist", "c0", "params"] if self.dynamic else ["x", "tau", "params"]
        partials = ca.Function("partials", ins + end_syms,
                               [F_sym, ca.jacobian(F_sym, x),
                                ca.jacobian(F_sym, ca.vertcat(*end_syms))])

        def jacobian(exact: bool) -> tuple[ca.MX, ca.MX]:
            sens = self._end_sensitivities(x, tau_parts, hist_parts, c0, sym, exact)
            F_s, dF_dx, dF_dend = partials(*ins, *[y for y, _ in sens])
            phis = ca.diagcat(*[phi for _, phi in sens])
            return F_s, dF_dx + ca.mtimes(ca.mtimes(dF_dend, phis), dstart_dx)

        out = {
            "residual": ca.Function("residual", ins, [F], names, ["F"]),
            "residual_jacobian": ca.Function("residual_jacobian", ins, [*jacobian(True)],
                                             names, ["F", "J"]),
            "profile": ca.Function("profile", ins,
                                   [ca.horzcat(*nodes), ca.horzcat(*auxes)],
                                   names, ["nodes", "aux"]),
        }
        if self.newton_steps is not None and any(self._stride(iv) > 1 for iv in self.intervals):
            # the exact residual with the approximate Jacobian
            out["newton_jacobian"] = ca.Function("newton_jacobian", ins,
                                                 [F, jacobian(False)[1]],
                                                 names, ["F", "J"])
        return out

    # -- numeric helpers -----------------------------------------------------------------------
    def unknowns_from_nodes(self, nodes: np.ndarray) -> np.ndarray:
        """Shooting unknowns from a raw node profile (nx × num_nodes_raw)."""
        out = [nodes[12:18, 0]]
        col = 0
        for i, iv in enumerate(self.intervals):
            if i > 0:
                out.append(nodes[:, col])
            col += iv.steps + 1
        return np.concatenate(out)

    def curvature_guess(self, tau: np.ndarray) -> np.ndarray:
        """Unknowns of the piecewise-constant-curvature shape the tendon moments alone would
        give (m = K u), with the tendons' compression n = −Σ τ R e3: a good Newton start far
        from straight."""
        funcs = {}
        for k, phys in enumerate(self.physics):
            s, t = ca.SX.sym("s"), ca.SX.sym("t", len(phys.tendons))
            funcs[k] = (ca.Function("u", [s, t], [phys.moment_curvature(s, t)]),
                        np.asarray(tau)[phys.tension_indices])
        p, R = np.zeros(3), np.eye(3)
        out = []
        seg_start = self.robot.segment_starts
        for iv in self.intervals:
            f, t = funcs[iv.segment]
            K = np.diag(self.physics[iv.segment].K.full())
            s0 = iv.s0 - seg_start[iv.segment]
            u0 = np.asarray(f(s0, t)).ravel()
            y = np.zeros(self.nx)
            y[0:3], y[3:12], y[15:18] = p, R.ravel(order="F"), K * u0
            y[12:15] = -float(np.sum(t)) * R[:, 2]
            out.append(y)
            s_mid = s0 + (np.arange(iv.steps) + 0.5) * iv.h
            u_mid = np.asarray(f.map(iv.steps)(s_mid[None, :], t)).T
            for u in u_mid:
                R_half = R @ _expm_hat(0.5 * iv.h * u)
                p = p + iv.h * R_half[:, 2]
                R = R @ _expm_hat(iv.h * u)
        return np.concatenate([out[0][12:18]] + out[1:])

    def _tension_maps(self) -> tuple[np.ndarray, np.ndarray]:
        """Per interval start: the body-frame Σ τ r (I × 3 × T) and Σ τ (I × T) as linear
        maps of all tensions, over the tendons active there."""
        if not hasattr(self, "_maps"):
            seg_start = self.robot.segment_starts
            T = self.robot.num_tendons
            offsets = np.zeros((len(self.intervals), 3, T))
            sums = np.zeros((len(self.intervals), T))
            for i, iv in enumerate(self.intervals):
                phys = self.physics[iv.segment]
                for t, j in zip(phys.tendons, phys.tension_indices, strict=True):
                    sym = ca.SX.sym("s")
                    f = ca.Function("r", [sym], [t.tendon.position(sym + t.lead)])
                    offsets[i, :, j] = np.asarray(f(iv.s0 - seg_start[iv.segment])).ravel()
                    sums[i, j] = 1.0
            self._maps = offsets, sums
        return self._maps

    def predict_for_tensions(self, x: np.ndarray, tau_old: np.ndarray,
                             tau_new: np.ndarray) -> np.ndarray:
        """Shift a solution for ``tau_old`` toward the one for ``tau_new``.

        A tendon's pull compresses the backbone (n ≈ −Σ τ R e3) and bends it (m ≈ Σ τ e3 × r).
        Newton linearized at the old compression overshoots badly on the slender rod (its
        compression is far above the Euler load of a dead load), so the compression and moment
        are moved with the tensions first; Newton then only corrects the small remainder.
        """
        x = np.array(x, dtype=float)
        dtau = np.asarray(tau_new, float) - np.asarray(tau_old, float)
        offsets, sums = self._tension_maps()
        r_sum = offsets @ dtau                                   # I × 3
        dm = np.column_stack([-r_sum[:, 1], r_sum[:, 0], np.zeros(len(r_sum))])  # e3 × Σ τ r
        d_sum = sums @ dtau
        x[2] -= d_sum[0]
        x[3:6] += dm[0]
        rest = x[6:].reshape(-1, self.nx)  # a view: interval starts 1, 2, …
        rest[:, 12:15] -= d_sum[1:, None] * rest[:, 9:12]  # R e3 is the third column of R
        rest[:, 15:18] += dm[1:]
        return x

    def compression_for_tensions(self, x: np.ndarray, tau_old: np.ndarray,
                                 tau_new: np.ndarray) -> np.ndarray:
        """:meth:`predict_for_tensions` for the compression alone (n ≈ −Σ τ R e3), with the
        pose and the moments kept: the start of a full-physics step after a jump in
        tensions, when inertia holds the shape but the inextensible backbone takes the
        tendons' new pull at once."""
        x = np.array(x, dtype=float)
        d_sum = self._tension_maps()[1] @ (np.asarray(tau_new, float) - np.asarray(tau_old, float))
        x[2] -= d_sum[0]
        rest = x[6:].reshape(-1, self.nx)
        rest[:, 12:15] -= d_sum[1:, None] * rest[:, 9:12]
        return x

    def aligned_start(self, x: np.ndarray, residual, max_gap: float = 1e-3
                      ) -> tuple[np.ndarray, np.ndarray | None]:
        """A Newton start from guess ``x``: :meth:`align_frames` applied when the intervals'
        poses jump by more than ``max_gap`` (e.g. a warm start from another shape), and F at
        the start when it is known without another evaluation (else None)."""
        F = residual(x)
        gaps = F[:self.nx * (len(self.intervals) - 1)].reshape(-1, self.nx)[:, 0:12]
        if gaps.size and not np.max(np.abs(gaps)) <= max_gap:  # also when not finite
            return self.align_frames(x, F), None
        return x, F

    def align_frames(self, x: np.ndarray, F: np.ndarray) -> np.ndarray:
        """Move every interval start rigidly onto the end of the interval before it.

        ``F`` is the residual at ``x``; its position/rotation rows give each interval's end
        pose. A warm start from another shape keeps the distal intervals' relative geometry but
        not their placement; aligning them (one residual evaluation, no integration) keeps
        Newton inside its basin. Exact in the absence of world-frame loads.
        """
        x = np.array(x, dtype=float)
        if not np.all(np.isfinite(F)):
            return x  # nothing to align to; Newton (and its fallbacks) will judge the guess
        nx = self.nx
        C_R, C_p, C_origin = np.eye(3), np.zeros(3), np.zeros(3)
        for i in range(1, len(self.intervals)):
            off = 6 + nx * (i - 1)
            f = F[nx * (i - 1):nx * i]
            p_start = x[off:off + 3].copy()
            R_start = x[off + 3:off + 12].reshape(3, 3, order="F").copy()
            p_end = p_start - f[0:3]
            R_end = R_start - f[3:12].reshape(3, 3, order="F")
            # this interval's end lies on the already-moved previous interval
            p_end = C_p + C_R @ (p_end - C_origin)
            R_end = C_R @ R_end
            U, _, Vt = np.linalg.svd(R_end @ R_start.T)
            T_R = U @ Vt
            x[off:off + 3] = p_end
            x[off + 3:off + 12] = (T_R @ R_start).ravel(order="F")
            x[off + 12:off + 15] = T_R @ x[off + 12:off + 15]
            C_R, C_p, C_origin = T_R, p_end, p_start
        return x

    def unknowns_from_shape(self, shape) -> np.ndarray:
        """Static shooting unknowns (p, R, n, m per interval start) of a :class:`Shape`."""
        if shape.num_nodes != self.robot.num_nodes:
            raise ValueError(f"initial_guess has {shape.num_nodes} nodes, robot "
                             f"{self.robot.name!r} has {self.robot.num_nodes}")
        moment_body = np.einsum("nji,nj->ni", shape.rotations, shape.moment)
        rot = shape.rotations.transpose(0, 2, 1).reshape(-1, 9)
        nodes = np.hstack([shape.positions, rot, shape.force, moment_body]).T
        raw = np.zeros((STATIC_STATE, self.num_nodes_raw))
        raw[:, self.shape_columns()] = nodes
        return self.unknowns_from_nodes(raw)

    def straight_guess(self) -> np.ndarray:
        """Unknowns of the straight, unloaded rod."""
        out = [np.zeros(6)]
        out += [initial_straight_state(iv.s0, self.dynamic) for iv in self.intervals[1:]]
        return np.concatenate(out)

    def shape_columns(self) -> np.ndarray:
        """Raw-node columns forming the Shape's nodes (distal side at interval boundaries)."""
        cols, col = [], 0
        for iv in self.intervals:
            cols.extend(range(col, col + iv.steps))
            col += iv.steps + 1
        cols.append(col - 1)
        return np.asarray(cols)

    def aux_node_columns(self) -> np.ndarray:
        """Columns of the ``aux`` output that belong to the Shape's nodes."""
        cols, col = [], 0
        for iv in self.intervals:
            cols.extend(range(col, col + 4 * iv.steps, 4))
            col += 4 * iv.steps + 1
        cols.append(col - 1)
        return np.asarray(cols)

    def node_arclength(self) -> np.ndarray:
        """Arclength of the Shape's nodes."""
        s = [iv.s0 + iv.h * np.arange(iv.steps) for iv in self.intervals]
        last = self.intervals[-1]
        return np.concatenate(s + [[last.s0 + last.h * last.steps]])


def _expm_hat(w: np.ndarray) -> np.ndarray:
    """Rotation matrix exp(hat(w)) (Rodrigues)."""
    th = float(np.linalg.norm(w))
    W = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    if th < 1e-12:
        return np.eye(3) + W
    return np.eye(3) + np.sin(th) / th * W + (1 - np.cos(th)) / th**2 * W @ W
