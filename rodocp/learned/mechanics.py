"""A mechanical model in strain coordinates: configuration-dependent inertia and gravity from
the kinematics, stiffness, damping and actuation learned by linear least squares.

The linear strain model (:class:`~rodocp.learned.model.StrainModel`) has no
configuration-dependent inertia: a rod that curls by 180° swings like a straight one.
:class:`MechanicalStrainModel` is the second-order model of operator inference (Sharma et al.,
arXiv 2407.08840) in the strains z of :class:`~rodocp.learned.kinematics.StrainKinematics`:

    d/dt (M(z) ż) − ∂T/∂z + g(z) + D ż + K z = B u + b,     T = ½ żᵀ M(z) ż,

* M(z) = Σ_i J_iᵀ J_i / n and g(z) = −Σ_i J_iᵀ γ / n come from the kinematics (J_i the
  Jacobian of measured point i in z; γ the gravity vector): the rod's mass lumped equally at
  its n measured points, a unit mass in all, so that gravity keeps its true ratio to inertia.
  ∂T/∂z, the centrifugal and Coriolis forces, is compiled CasADi AD of the kinematics (on the
  2-segment robot's noise-free data the equation's residual is 43 % of its terms without
  them, 7 % with them);
* D, K, B and the constant b (the learned residual: what the lumped model leaves of a constant
  load) enter linearly: one ridge least squares of the step's own discrete equation on the
  measured trajectories' strains (smoothed in time by a Savitzky–Golay filter: the sensor's
  noise over h² would swamp the differences);
* a step is implicit Euler in the velocity with the inertia of the step's start:
  (M_k + h D + h² K) v_{k+1} = p_k + h (∂T/∂z|_k − g_k − K z_k + B u_k + b),
  z_{k+1} = z_k + h v_{k+1}, with the momentum p_k = M(z_{k−1}) v_k, v_k = (z_k − z_{k−1})/h:
  one linear solve of nz unknowns on numbers, no symbolic inverse.

The model's state is (z_k, z_{k−1}): the two last measured strains, so that
:class:`~rodocp.learned.controller.StrainRTI` measures it as it measures the linear model's.
The step's sensitivities hold the inertia, ∂T/∂z and g's Jacobian frozen over the step (exact
in the inputs for the step's inertia, first order in the configuration's change of it).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rodocp.learned.kinematics import StrainKinematics
from rodocp.learned.model import FittedOnData, ridge_least_squares, strain_coordinates
from rodocp.rod.newton import dense_lu, dense_solve
from rodocp.sim import SimulationError

__all__ = ["MechanicalStrainModel", "StepFailed"]


class StepFailed(SimulationError):
    """A step of the model was singular or left the finite numbers (a
    :class:`~rodocp.sim.SimulationError`, as the rod's failed steps)."""


@dataclass
class MechanicalStrainModel(FittedOnData):
    """Second-order strain dynamics with Lagrangian inertia (module docstring).

    Attributes
    ----------
    kinematics
        The map from strains to points.
    lengths
        Fitted segment lengths, m.
    D, K, B, b
        Learned damping (nz, nz), stiffness (nz, nz), actuation (nz, m) and constant (nz,),
        per unit mass.
    gravity
        The gravity vector, m/s² (the robot's: it is physics, not learned).
    dt
        The data's (and the model's) time step, s.
    """

    kinematics: StrainKinematics
    lengths: np.ndarray
    D: np.ndarray
    K: np.ndarray
    B: np.ndarray
    b: np.ndarray
    gravity: np.ndarray
    dt: float
    provenance: dict[str, Any] = field(default_factory=dict)
    what = "mechanical strain model"

    def __post_init__(self) -> None:
        self.lengths = np.asarray(self.lengths, float)
        self.gravity = np.asarray(self.gravity, float)
        self._hessian = self._kinetic = self._jacobian = None
        self.last_inertia: np.ndarray | None = None
        """M(z₀) of the last :meth:`step`."""

    @property
    def num_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def delays(self) -> tuple[int, int]:
        """(2, 1): the state holds the two last strains and no past input."""
        return 2, 1

    # -- the configuration's terms --------------------------------------------------------------
    def inertia(self, z: np.ndarray, gravity: bool = True
                ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """M(z) (nz, nz), g(z) (nz,) and ∂g/∂z (nz, nz) at strains z (unit mass; module
        docstring); without ``gravity`` only M."""
        kin = self.kinematics
        if self._jacobian is None:
            from rodocp._buffered import BufferedFunction

            self._jacobian = BufferedFunction(kin.points_jacobian, self.lengths)
        J = self._jacobian(z)[1]
        n = kin.ny // 3
        M = J.T @ J / n
        if not gravity:
            return M, None, None
        g = -J.T @ np.tile(self.gravity, n) / n
        return M, g, self._gravity_jacobian(z)

    def _gravity_jacobian(self, z: np.ndarray) -> np.ndarray:
        """∂g/∂z: the potential's Hessian (zero without gravity; a CasADi function built on
        first use)."""
        nz = self.kinematics.nz
        if not np.any(self.gravity):
            return np.zeros((nz, nz))
        if self._hessian is None:
            import casadi as ca

            kin = self.kinematics
            zs, L, gamma = ca.SX.sym("z", nz), ca.SX.sym("L", kin.num_segments), ca.SX.sym(
                "g", 3)
            Y = kin._expression(zs, L)
            potential = -ca.dot(ca.repmat(gamma, kin.ny // 3, 1), Y) / (kin.ny // 3)
            H, _ = ca.hessian(potential, zs)
            self._hessian = ca.Function("potential_hessian", [zs, L, gamma], [H])
        return np.asarray(self._hessian(z, self.lengths, self.gravity), float)

    def _kinetic_gradient(self, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        """∂T/∂z at (z, v) (compiled once per layout)."""
        if self._kinetic is None:
            self._kinetic = _kinetic_gradient_function(self.kinematics)
        return self._kinetic(z, v, self.lengths)[0].ravel()

    def step(self, z0: np.ndarray, zm1: np.ndarray, u: np.ndarray, w: np.ndarray | None = None,
             *, previous_inertia: np.ndarray | None = None
             ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """z₁ of one step from the state (z₀, z₋₁) with input u (and a constant ``w`` added to
        the strain update), and its sensitivities (∂z₁/∂z₀, ∂z₁/∂z₋₁, ∂z₁/∂u) with the
        step's inertia frozen (module docstring). ``previous_inertia``: M(z₋₁) if known (the
        last step's ``last_inertia``, along a rollout). Raises :class:`StepFailed` on a
        non-finite or singular step."""
        h = self.dt
        M0, g0, G0 = self.inertia(z0)
        self.last_inertia = M0
        Mm = (self.inertia(zm1, gravity=False)[0] if previous_inertia is None
              else previous_inertia)
        v0 = (z0 - zm1) / h
        A = M0 + h * self.D + h ** 2 * self.K
        rhs = Mm @ v0 + h * (self._kinetic_gradient(z0, v0) - g0 - self.K @ z0
                             + self.B @ u + self.b)
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(rhs))):
            raise StepFailed("the mechanical strain step left the finite numbers")
        try:  # LAPACK directly: scipy's wrappers cost a third of a rollout (2 segments)
            lu = dense_lu(A)
        except np.linalg.LinAlgError as err:
            raise StepFailed(f"the mechanical strain step is singular: {err}") from None
        v1 = dense_solve(*lu, rhs)
        z1 = z0 + h * v1
        if w is not None:
            z1 = z1 + w
        if not np.all(np.isfinite(z1)):
            raise StepFailed("the mechanical strain step left the finite numbers")
        nz = z0.size
        dv = dense_solve(*lu, np.hstack([Mm / h - h * (self.K + G0), -Mm / h, h * self.B]))
        return z1, (np.eye(nz) + h * dv[:, :nz], h * dv[:, nz:2 * nz], h * dv[:, 2 * nz:])

    def steady_strain(self, u: np.ndarray, z0: np.ndarray | None = None) -> np.ndarray:
        """The strains at rest under the constant input ``u``: K z + g(z) = B u + b, by
        Newton."""
        z = np.zeros(self.kinematics.nz) if z0 is None else np.asarray(z0, float).copy()
        u = np.asarray(u, float)
        for _ in range(50):
            _, g, G = self.inertia(z)
            dz = np.linalg.solve(self.K + G, self.K @ z + g - self.B @ u - self.b)
            z = z - dz
            if not np.all(np.isfinite(z)):
                break
            if np.max(np.abs(dz)) < 1e-12 * max(1.0, np.max(np.abs(z))):
                return z
        raise StepFailed("no equilibrium of the mechanical strain model found")

    def points(self, z: np.ndarray) -> np.ndarray:
        """Points of strains z (nz,) or (N, nz), flattened."""
        return self.kinematics.evaluate(z, self.lengths)

    def simulate(self, z0: np.ndarray, zm1: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Strains after each input of ``U`` (T, m) from the state (z₀, z₋₁): (T, nz)."""
        out = []
        for u in np.asarray(U, float):
            z1, _ = self.step(np.asarray(z0, float), np.asarray(zm1, float), u)
            out.append(z1)
            z0, zm1 = z1, z0
        return np.asarray(out)

    def prediction(self, dt: float, block_of_step: list[int], *, points_per_segment: int = 10):
        """The model as the prediction of the NMPC and the real-time iteration
        (:class:`~rodocp.learned.mechanics_prediction.MechanicalPrediction`)."""
        from rodocp.learned.mechanics_prediction import MechanicalPrediction

        return MechanicalPrediction(self, dt, block_of_step,
                                    points_per_segment=points_per_segment)

    # -- fitting --------------------------------------------------------------------------------
    @classmethod
    def fit(cls, dataset, *, gravity, validation_fraction: float = 0.1,
            **settings) -> MechanicalStrainModel:
        """Learn the model from a :class:`~rodocp.dataset.TrajectoryDataset`'s measured points
        and tensions (``gravity``: the robot's vector, m/s²), its trailing
        ``validation_fraction`` of trajectories held out; ``settings`` as
        :meth:`fit_arrays`'s."""
        points = dataset.array("points")
        held = int(round(validation_fraction * len(points))) if len(points) > 1 else 0
        model = cls.fit_arrays(points, dataset.array("tensions"),
                               **cls.dataset_arguments(dataset), gravity=gravity,
                               validation_trajectories=held, **settings)
        model.record_dataset(dataset)
        return model

    def describe(self) -> str:
        """One line on how the model was made."""
        p = self.provenance
        val = p.get("validation") or {}
        return (f"mechanical strain model, {p.get('modes')} Legendre modes/direction/segment, "
                f"{p.get('structure')} damping and stiffness, {p.get('trajectories')} "
                f"trajectories of {p.get('robot')!r}; equation residual "
                f"{p.get('equation_rms', 0) / max(p.get('equation_target_rms', 1), 1e-12):.2g}"
                f" of its terms; held-out open-loop RMS " + ", ".join(
                    f"{k[1:-7]} steps {v:.3g} mm" for k, v in val.items()))

    @classmethod
    def fit_arrays(cls, points: np.ndarray, tensions: np.ndarray, *, dt: float,
                   num_segments: int, points_per_segment: int, gravity, modes: int = 3,
                   substeps: int = 2, ridge: float = 1e-6, smoothing: int = 9,
                   validation_trajectories: int = 0, progress: bool = False,
                   structure: str = "diagonal") -> MechanicalStrainModel:
        """Learn D, K, B and b from measured points (N, T+1, P·S, 3) and the tensions that led
        to them (N, T+1, m; ``tensions[:, k]`` drove step k − 1 → k).

        ``structure``: ``"diagonal"``, each strain coefficient's own damping and stiffness
        (as the rod's Kelvin–Voigt bending in an orthogonal Legendre basis: 2 · nz numbers),
        the damping kept ≥ 0 (a negative one, which the fit finds where the implicit step's
        own numerical damping exceeds the rod's, made the closed loops of a model fitted on
        noisy data diverge), or ``"full"`` matrices. ``smoothing``: the Savitzky–Golay
        window (frames, cubic) of the strains before the differences (0: none).
        The strains, lengths and kinematics are the linear strain model's
        (:meth:`~rodocp.learned.model.StrainModel.fit_arrays`)."""
        t0 = time.perf_counter()
        points = np.asarray(points, float)
        kin, lengths, Z_all, residual = strain_coordinates(
            points, num_segments, points_per_segment, modes=modes, substeps=substeps,
            progress=progress)
        N = len(points)
        if not 0 <= validation_trajectories < N:
            raise ValueError(f"cannot hold out {validation_trajectories} of {N} trajectories")
        train = slice(0, N - validation_trajectories)
        Z = Z_all[train]
        U_all = np.asarray(tensions, float)[:, 1:]  # U[:, k] drives step k → k + 1
        U = U_all[train]
        m = U.shape[2]
        model = cls(kin, lengths, np.zeros((kin.nz, kin.nz)), np.zeros((kin.nz, kin.nz)),
                    np.zeros((kin.nz, m)), np.zeros(kin.nz), np.asarray(gravity, float),
                    float(dt))
        X, target = model._regression(Z, U, smoothing)
        nz = kin.nz
        if structure == "full":
            theta = ridge_least_squares(X, target, ridge)  # target ≈ θ [v, z, u, 1]
        else:  # each strain's own damping and stiffness: one regression per row
            theta = np.zeros((nz, X.shape[1]))
            for a in range(nz):
                cols = np.r_[a, nz + a, 2 * nz:X.shape[1]]
                row = ridge_least_squares(X[:, cols], target[:, a:a + 1], ridge)[0]
                if row[0] < 0:  # no negative damping: refitted without it (D_aa = 0)
                    cols = cols[1:]
                    row = ridge_least_squares(X[:, cols], target[:, a:a + 1], ridge)[0]
                theta[a, cols] = row
        model.D, model.K = theta[:, :nz], theta[:, nz:2 * nz]
        model.B, model.b = -theta[:, 2 * nz:2 * nz + m], -theta[:, -1]
        model.provenance = {
            "trajectories": int(N), "validation_trajectories": int(validation_trajectories),
            "modes": modes, "substeps": substeps, "ridge": ridge, "smoothing": smoothing,
            "structure": structure,
            "lengths": lengths.tolist(), "gravity": model.gravity.tolist(),
            "equation_rms": float(np.sqrt(np.mean((X @ theta.T - target) ** 2))),
            "equation_target_rms": float(np.sqrt(np.mean(target ** 2))),
            "strain_fit_rms_mm_median": 1e3 * float(np.median(residual))}
        if validation_trajectories:
            model.provenance["validation"] = model.open_loop_errors(
                points[train.stop:], Z_all[train.stop:], U_all[train.stop:])
        model.provenance["fit_seconds"] = time.perf_counter() - t0
        return model

    def open_loop_errors(self, points: np.ndarray, Z: np.ndarray, U: np.ndarray,
                         horizons: tuple[int, ...] = (10, 25, 50), stride: int = 10) -> dict:
        """Open-loop RMS point error after each horizon (data steps) from the measured state
        every ``stride`` steps of held-out trajectories: {"h<steps>_rms_mm": median}, as
        :meth:`~rodocp.learned.model.StrainModel.open_loop_errors`; a step that fails counts
        as infinite."""
        errs: dict[int, list[float]] = {h: [] for h in horizons}
        H = max(horizons)
        for Yi, Zi, Ui in zip(points, Z, U, strict=True):
            Yi = Yi.reshape(len(Yi), -1)
            for k in range(1, len(Ui) - H, stride):
                try:
                    Zp = self.simulate(Zi[k], Zi[k - 1], Ui[k:k + H])
                except StepFailed:
                    for h in horizons:
                        errs[h].append(np.inf)
                    continue
                for h in horizons:
                    e = self.points(Zp[h - 1]) - Yi[k + h]
                    errs[h].append(float(np.sqrt(np.mean(e.reshape(-1, 3) ** 2) * 3)))
        return {f"h{h}_rms_mm": 1e3 * float(np.median(e)) for h, e in errs.items() if e}

    def equation_residuals(self, points: np.ndarray, tensions: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray]:
        """The fitted step equation on trajectories of measured points (N, T+1, P·S, 3) and
        their tensions (N, T+1, m), at every step k → k + 1 with k ≥ 1: its residual and its
        inertial term (the regression's target), each (N, T − 1, nz), in the model's own
        smoothing. Where the residual is large against the inertial term, the model's class
        does not hold the data's dynamics there."""
        from rodocp.learned.model import dataset_strains

        Z, _ = dataset_strains(self.kinematics, np.asarray(points, float), self.lengths)
        U = np.asarray(tensions, float)[:, 1:]
        X, target = self._regression(Z, U, self.provenance.get("smoothing", 9))
        theta = np.hstack([self.D, self.K, -self.B, -self.b[:, None]])
        shape = (len(Z), Z.shape[1] - 2, self.kinematics.nz)
        return (X @ theta.T - target).reshape(shape), target.reshape(shape)

    def _regression(self, Z: np.ndarray, U: np.ndarray, smoothing: int
                    ) -> tuple[np.ndarray, np.ndarray]:
        """The step's own equation at every step k → k + 1 with k ≥ 1 (module docstring):
        rows [v_{k+1}, z_{k+1}, u_k, 1] and targets
        −((M_k v_{k+1} − M_{k−1} v_k)/h − ∂T/∂z|_k + g_k) ≈ rows · [D, K, −B, −b]ᵀ, on the
        strains smoothed by a cubic Savitzky–Golay filter of ``smoothing`` frames (0: as
        measured). Discrete like the step, so that the step's own trajectories are fitted
        exactly: at h = 0.01 s the stiff strain modes are far from the continuous limit."""
        from scipy.signal import savgol_filter

        N, T1, nz = Z.shape
        h = self.dt
        if smoothing:
            Z = savgol_filter(Z, smoothing, 3, axis=1, mode="interp")
        kin = self.kinematics
        n = kin.ny // 3
        zf = Z.reshape(-1, nz)
        L = np.repeat(self.lengths[:, None], len(zf), axis=1)
        _, J = kin.mapped("points_jacobian", len(zf))(zf.T, L)
        J = np.asarray(J, float).reshape(kin.ny, len(zf), nz).transpose(1, 0, 2)
        JtJ = np.einsum("fia,fib->fab", J, J).reshape(N, T1, nz, nz) / n
        g = (-np.einsum("fia,i->fa", J, np.tile(self.gravity, n)) / n).reshape(N, T1, nz)
        V = np.diff(Z, axis=1) / h  # V[:, k] = v_{k+1}
        v1, v0 = V[:, 1:], V[:, :-1]
        p1 = np.einsum("ntab,ntb->nta", JtJ[:, 1:-1], v1)
        p0 = np.einsum("ntab,ntb->nta", JtJ[:, :-2], v0)
        zk = Z[:, 1:-1].reshape(-1, nz)
        if self._kinetic is None:
            self._kinetic = _kinetic_gradient_function(self.kinematics)
        Lk = np.repeat(self.lengths[:, None], len(zk), axis=1)
        dT = np.asarray(self._kinetic.function.map(len(zk))(zk.T, v0.reshape(-1, nz).T, Lk),
                        float).T
        inertial = ((p1 - p0) / h).reshape(-1, nz) - dT + g[:, 1:-1].reshape(-1, nz)
        rows = np.hstack([v1.reshape(-1, nz), Z[:, 2:].reshape(-1, nz),
                          U[:, 1:].reshape(-1, U.shape[2]), np.ones((len(zk), 1))])
        return rows, -inertial

    # -- files ------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write ``path`` (.npz) and ``path.json`` (layout, provenance)."""
        path = Path(path)
        np.savez(path, D=self.D, K=self.K, B=self.B, b=self.b, lengths=self.lengths,
                 gravity=self.gravity)
        self.write_layout(path)
        return path

    def _fit_settings(self) -> dict:
        p = self.provenance
        return {"gravity": self.gravity, "smoothing": p.get("smoothing", 9),
                "structure": p.get("structure", "diagonal")}

    @classmethod
    def load(cls, path: str | Path) -> MechanicalStrainModel:
        """Read a model written by :meth:`save`."""
        path = Path(path)
        meta, kin = cls.layout_and_kinematics(path)
        a = np.load(path)
        return cls(kin, a["lengths"], a["D"], a["K"], a["B"], a["b"], a["gravity"], meta["dt"],
                   meta.get("provenance", {}))


def _kinetic_gradient_function(kin: StrainKinematics):
    """(z, v, lengths) ↦ ∂T/∂z with T = ½ |J(z) v|² / n, compiled once per layout."""
    from rodocp._buffered import BufferedFunction
    from rodocp.compile import compiled_functions

    def build():
        import casadi as ca

        z, v = ca.SX.sym("z", kin.nz), ca.SX.sym("v", kin.nz)
        lengths = ca.SX.sym("lengths", kin.num_segments)
        Jv = ca.jtimes(kin._expression(z, lengths), z, v)
        kinetic = 0.5 * ca.dot(Jv, Jv) / (kin.ny // 3)
        return {"kinetic_gradient": ca.Function("kinetic_gradient", [z, v, lengths],
                                                [ca.gradient(kinetic, z)],
                                                ["z", "v", "lengths"], ["dT_dz"])}

    key = {"kind": "kinetic_gradient", "num_segments": kin.num_segments,
           "points_per_segment": kin.points_per_segment, "modes": kin.modes,
           "substeps": kin.substeps}
    funcs, _ = compiled_functions(key, build, label=f"kinetic_gradient_{kin.num_segments}seg")
    return BufferedFunction(funcs["kinetic_gradient"])
