"""A Kalman filter on the rod model's slowest modes, beside the output disturbance.

The output offset alone (:class:`~rodocp.control.estimate.OutputOffset`) leaves the model
running open loop beside the plant: a model that swings out of phase with a lightly damped rod
is corrected only by a constant offset over the horizon. Here the model's state is corrected
too, in the span of its slowest modes (the eigenvectors of the largest eigenvalues of the
step's linearization at the target, :class:`~rodocp.control.terminal.LinearizedStep`):

    ξ⁺ = A_r ξ,   d⁺ = d,   y − y_model = C_r ξ + d + noise,

with A_r the step restricted to the modes' real invariant subspace V, and C_r = C V A_r⁻¹
the points' response to the *current* mode amplitudes (C maps the state before a step to the
points after it). The steady-state Kalman gain of that system (process noise on the modes and
on d, measurement noise on the points; :func:`scipy.linalg.solve_discrete_are`) splits each
innovation into a state correction V δξ, added to the model's state before its next step, and
a change of d. The nonlinear model carries the corrected state forward: the filter's
prediction is the model itself.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse.linalg

__all__ = ["ModalKalman"]


class ModalKalman:
    """Steady-state Kalman filter on the model's slowest modes and an output disturbance.

    Parameters
    ----------
    modes
        Real mode coordinates kept (a complex pair counts two).
    mode_noise
        Process noise σ of every mode coordinate per prediction step, m (the modes are scaled
        to move the points by 1 m RMS per unit).
    disturbance_noise
        Process noise σ of the output disturbance per prediction step, m.
    measurement_noise
        σ of a measured coordinate, m.
    """

    needs_linearization = True

    def __init__(self, modes: int = 12, mode_noise: float = 5e-4,
                 disturbance_noise: float = 1e-4, measurement_noise: float = 5e-4):
        if isinstance(modes, bool) or int(modes) < 1:
            raise ValueError(f"modes must be an integer >= 1, got {modes!r}")
        for name, value in (("mode_noise", mode_noise), ("disturbance_noise", disturbance_noise),
                            ("measurement_noise", measurement_noise)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        self.modes = int(modes)
        self.mode_noise, self.disturbance_noise = float(mode_noise), float(disturbance_noise)
        self.measurement_noise = float(measurement_noise)
        self.disturbance: np.ndarray | None = None
        self.gain: np.ndarray | None = None
        self.basis: np.ndarray | None = None
        self.eigenvalues: np.ndarray | None = None
        self._pending: np.ndarray | None = None

    def start(self, prediction, linearization=None) -> None:
        """Build the gain from ``linearization`` (the model at the target)."""
        if linearization is None:
            raise ValueError("the modal Kalman filter needs the model linearized at the target")
        V, A_r, eigenvalues, group = slow_modes(linearization.A, self.modes)
        C_r = linearization.C @ V @ np.linalg.inv(A_r)
        # one scale per mode (a complex pair's two coordinates alike, so that its phase is
        # kept): 1 m RMS of the points per unit amplitude; a mode the points hardly show
        # (below 1 % of the most visible one's response) is left out, its correction would
        # be all state and no evidence
        response = np.sqrt(np.bincount(group, np.mean(C_r**2, axis=0)))
        visible = response[group] >= 1e-2 * response.max()
        scale = response[group][visible]
        V, C_r = V[:, visible] / scale, C_r[:, visible] / scale
        A_r = (A_r[np.ix_(visible, visible)] * scale[:, None]) / scale[None, :]
        self.basis, self.eigenvalues = V, eigenvalues[visible]
        k, ny = A_r.shape[0], C_r.shape[0]
        A = scipy.linalg.block_diag(A_r, np.eye(ny))
        C = np.hstack([C_r, np.eye(ny)])
        Q = np.diag(np.r_[np.full(k, self.mode_noise**2), np.full(ny, self.disturbance_noise**2)])
        R = self.measurement_noise**2 * np.eye(ny)
        P = scipy.linalg.solve_discrete_are(A.T, C.T, Q, R)
        self.gain = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
        self._k = k
        self.disturbance = None
        self._pending = None

    def correct(self, measured: np.ndarray, model_points: np.ndarray) -> None:
        offset = np.asarray(measured, float).ravel() - model_points
        if self.disturbance is None:  # as the output offset: the first difference is d
            self.disturbance = offset
            return
        dx = self.gain @ (offset - self.disturbance)
        self.disturbance = self.disturbance + dx[self._k:]
        correction = self.basis @ dx[:self._k]
        self._pending = correction if self._pending is None else self._pending + correction

    def apply(self, prediction) -> None:
        if self._pending is not None:
            prediction.add_to_state(self._pending)
            self._pending = None


def slow_modes(A: np.ndarray, count: int
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A real basis V (n, k) of the invariant subspace of A's ``count`` eigenvalues of largest
    modulus (a complex pair's real and imaginary parts; one more if ``count`` would split a
    pair), A restricted to it (k, k: A V = V A_r), those eigenvalues, and the mode each
    column belongs to (k,: a pair's two columns share one)."""
    n = A.shape[0]
    want = min(count + 1, n - 2)
    if want < n - 2:
        values, vectors = scipy.sparse.linalg.eigs(A, k=want, which="LM",
                                                   v0=np.ones(n) / np.sqrt(n))
    else:
        values, vectors = np.linalg.eig(A)
    order = np.argsort(-np.abs(values))
    columns, kept, group = [], [], []
    for i in order:
        if len(columns) >= count:
            break
        lam, v = values[i], vectors[:, i]
        if abs(lam.imag) <= 1e-12 * max(1.0, abs(lam)):
            columns.append(v.real)
            kept.append(lam.real)
            group.append(len(set(group)))
        elif lam.imag > 0:
            columns += [v.real, v.imag]
            kept += [lam, np.conj(lam)]
            group += [len(set(group))] * 2
    V = np.column_stack(columns)
    A_r = np.linalg.lstsq(V, A @ V, rcond=None)[0]
    return V, A_r, np.asarray(kept), np.asarray(group)
