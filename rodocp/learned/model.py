"""A learned model of the rod in strain coordinates: linear strain dynamics, exact kinematics.

:class:`StrainModel` is a Wiener model learned from measured trajectories alone:

* every measured frame is mapped to its strains z (warm-started Gauss–Newton along each
  trajectory, :class:`~rodocp.learned.kinematics.StrainKinematics`; the segment lengths
  are fitted first);
* the strains follow a linear ARX model at the data's time step,
  z_{k+1} = Σ_{i<na} A_i z_{k−i} + Σ_{j<nb} B_j u_{k−j},
  fitted by ridge-regularized least squares (no constant: without tension the rod is
  straight), and written in state-space form x⁺ = A x + B u, z = C x with the delayed
  strains and inputs as state;
* the points are the exact kinematics of z.

The rod's dynamics are close to linear in its curvatures (the tendons' moments set them), and
the kinematics carry the large rotations that no linear model in the points can.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rodocp.learned.kinematics import StrainKinematics
from rodocp.progress import progress_bar

__all__ = ["FittedOnData", "StrainModel", "arx_coefficients", "arx_regression", "dataset_strains",
           "ridge_least_squares", "saved_kind", "strain_coordinates"]


def dataset_strains(kin: StrainKinematics, points: np.ndarray, lengths: np.ndarray,
                    progress: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Strains of every frame of trajectories of measured points (N, T, P·S, 3), fitted frame
    after frame (each from the previous one's strains, all trajectories at once); a frame that
    the warm start fits worse than the straight rod's start is fitted again from there.

    Returns z (N, T, nz) and the RMS point residual of every frame (N, T), m.
    """
    N, T = points.shape[:2]
    Y = points.reshape(N, T, -1)
    Z, rms = np.zeros((N, T, kin.nz)), np.zeros((N, T))
    z = None
    for t in progress_bar(range(T), total=T, desc="strains", unit="frame", progress=progress):
        z, r = kin.fit(Y[:, t], lengths, z, iterations=20 if t == 0 else 6)
        bad = r > 5 * np.median(r) + 1e-3
        if np.any(bad):
            z_cold, r_cold = kin.fit(Y[bad, t], lengths, None, iterations=60)
            better = r_cold < r[bad]
            idx = np.flatnonzero(bad)[better]
            z[idx], r[idx] = z_cold[better], r_cold[better]
        Z[:, t], rms[:, t] = z, r
    return Z, rms


class FittedOnData:
    """What the strain models share (:class:`StrainModel`,
    :class:`~rodocp.learned.mechanics.MechanicalStrainModel`): the data set they were fitted
    on, in their provenance, and the layout their files record beside the coefficients."""

    what = "strain model"
    """How ``check_robot``'s error names the model."""

    @staticmethod
    def dataset_arguments(dataset) -> dict:
        """A data set's time step, segments and points per segment, as ``fit_arrays`` takes
        them."""
        return {"dt": float(dataset.settings["dt"]),
                "num_segments": len(dataset.attrs["robot"]["segments"]),
                "points_per_segment": int(dataset.settings["points_per_segment"])}

    def record_dataset(self, dataset) -> None:
        """Add the data set (its file, robot and the robot's hash) to the provenance."""
        robot = dataset.attrs["robot"]
        self.provenance.update({
            "dataset": str(Path(dataset.path).name), "dataset_robot_hash": dataset.robot_hash,
            "robot": robot["name"], "dynamics": robot.get("dynamics", {})})

    def check_robot(self, robot) -> None:
        """Raise ValueError unless the model was fitted on data of ``robot``."""
        fitted = self.provenance.get("dataset_robot_hash")
        if fitted is not None and fitted != robot.spec_hash():
            raise ValueError(f"{self.what} fitted on data of robot "
                             f"{self.provenance.get('robot')!r} (hash {fitted[:12]}), not of "
                             f"{robot.name!r} (hash {robot.spec_hash()[:12]})")

    def write_layout(self, path: Path) -> None:
        """``path.json``: the kinematics' layout, the time step and the provenance."""
        kin = self.kinematics
        meta = {"num_segments": kin.num_segments, "points_per_segment": kin.points_per_segment,
                "modes": kin.modes, "substeps": kin.substeps, "dt": self.dt,
                "provenance": self.provenance}
        Path(f"{path}.json").write_text(json.dumps(meta, indent=1))

    def refit(self, points: np.ndarray, tensions: np.ndarray, *,
              validation_trajectories: int = 0):
        """A model of the same kind and settings (its provenance's) fitted on other arrays,
        e.g. more data (:func:`~rodocp.learned.recollect.refine_by_closed_loop`)."""
        kin = self.kinematics
        p = self.provenance
        common = {"dt": self.dt, "num_segments": kin.num_segments,
                  "points_per_segment": kin.points_per_segment,
                  "modes": p.get("modes", kin.modes), "substeps": p.get("substeps", 2),
                  "ridge": p.get("ridge", 1e-6),
                  "validation_trajectories": int(validation_trajectories)}
        return type(self).fit_arrays(points, tensions, **common, **self._fit_settings())

    def _fit_settings(self) -> dict:
        """``fit_arrays``'s settings of this kind beyond :meth:`refit`'s common ones."""
        raise NotImplementedError

    @staticmethod
    def read_layout(path: str | Path) -> dict:
        """A saved strain model's kind (:func:`saved_kind`), segments, inputs and points per
        segment, without building its kinematics (which compiles them once per layout)."""
        path = Path(path)
        meta = json.loads(Path(f"{path}.json").read_text())
        kind = saved_kind(path)
        with np.load(path) as arrays:
            m = int(arrays["B_u"].shape[2] if kind == "strain" else arrays["B"].shape[1])
        return {"kind": kind, "num_segments": int(meta["num_segments"]), "num_inputs": m,
                "points_per_segment": int(meta["points_per_segment"])}

    @staticmethod
    def layout_and_kinematics(path: Path) -> tuple[dict, StrainKinematics]:
        """What :meth:`write_layout` wrote, and the kinematics it names."""
        meta = json.loads(Path(f"{path}.json").read_text())
        kin = StrainKinematics(meta["num_segments"], meta["points_per_segment"],
                               modes=meta["modes"], substeps=meta["substeps"])
        return meta, kin


def saved_kind(path: str | Path) -> str:
    """Which strain model a saved ``.npz`` holds: ``"strain"`` (:class:`StrainModel`, the
    linear ARX dynamics) or ``"strain-mechanical"``
    (:class:`~rodocp.learned.mechanics.MechanicalStrainModel`); ValueError for anything else."""
    with np.load(path) as arrays:
        names = set(arrays.files)
    if {"A_z", "B_u"} <= names:
        return "strain"
    if {"D", "K", "B"} <= names:
        return "strain-mechanical"
    raise ValueError(f"{path} holds neither strain model (its arrays: {', '.join(sorted(names))})")


@dataclass
class StrainModel(FittedOnData):
    """Linear strain dynamics with exact kinematics, learned from measured trajectories.

    Attributes
    ----------
    kinematics
        The map from strains to points.
    lengths
        Fitted segment lengths, m.
    A_z, B_u
        ARX coefficients: A_z (na, nz, nz) on z_k … z_{k−na+1}, B_u (nb, nz, m) on
        u_k … u_{k−nb+1}.
    dt
        The data's (and the model's) time step, s.
    provenance
        Data, settings and fit errors.
    """

    kinematics: StrainKinematics
    lengths: np.ndarray
    A_z: np.ndarray
    B_u: np.ndarray
    dt: float
    provenance: dict[str, Any] = field(default_factory=dict)

    # -- state space ------------------------------------------------------------------------------
    @property
    def num_inputs(self) -> int:
        return self.B_u.shape[2]

    @property
    def delays(self) -> tuple[int, int]:
        """(na, nb): strain and input lags."""
        return self.A_z.shape[0], self.B_u.shape[0]

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C) of x = [z_k … z_{k−na+1}, u_{k−1} … u_{k−nb+1}]."""
        na, nb = self.delays
        nz, m = self.kinematics.nz, self.num_inputs
        nx = na * nz + (nb - 1) * m
        A, B = np.zeros((nx, nx)), np.zeros((nx, m))
        A[:nz, :na * nz] = np.hstack(list(self.A_z))
        for j in range(1, nb):
            A[:nz, na * nz + (j - 1) * m:na * nz + j * m] = self.B_u[j]
        B[:nz] = self.B_u[0]
        A[nz:na * nz, :(na - 1) * nz] = np.eye((na - 1) * nz)  # strain delays shift
        if nb > 1:
            B[na * nz:na * nz + m] = np.eye(m)  # u_k becomes u_{k−1}
            A[na * nz + m:, na * nz:na * nz + (nb - 2) * m] = np.eye((nb - 2) * m)
        C = np.eye(nz, nx)
        return A, B, C

    def prediction(self, dt: float, block_of_step: list[int], *, points_per_segment: int = 10):
        """The model as the prediction of :class:`~rodocp.control.nmpc.NonlinearMPC` and
        :class:`~rodocp.control.rti.RealTimeNMPC`
        (:class:`~rodocp.learned.prediction.LearnedPrediction`)."""
        from rodocp.learned.prediction import LearnedPrediction

        return LearnedPrediction(self, dt, block_of_step, points_per_segment=points_per_segment)

    def steady_state(self, u: np.ndarray) -> np.ndarray:
        """The state at rest under the constant input ``u``."""
        A, B, _ = self.state_space()
        return np.linalg.solve(np.eye(A.shape[0]) - A, B @ np.asarray(u, float))

    def spectral_radius(self) -> float:
        """The spectral radius max abs(eig(A)) of the state matrix."""
        return float(np.max(np.abs(np.linalg.eigvals(self.state_space()[0]))))

    def points(self, z: np.ndarray) -> np.ndarray:
        """Points of strains z (nz,) or (N, nz), flattened."""
        return self.kinematics.evaluate(z, self.lengths)

    def simulate(self, x0: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Strains after each input of ``U`` (T, m) from the state ``x0``: (T, nz)."""
        A, B, C = self.state_space()
        x, out = np.asarray(x0, float).copy(), []
        for u in np.asarray(U, float):
            x = A @ x + B @ u
            out.append(C @ x)
        return np.asarray(out)

    def initial_state(self, Z: np.ndarray, U: np.ndarray, k: int) -> np.ndarray:
        """The state at step k of a trajectory of strains Z (T, nz) and inputs U (U[j] drives
        step j → j + 1)."""
        na, nb = self.delays
        if k < max(na - 1, nb - 1):
            raise ValueError(f"the state needs {max(na, nb) - 1} past steps, k = {k}")
        zs = [Z[k - i] for i in range(na)]
        us = [U[k - j] for j in range(1, nb)]
        return np.concatenate(zs + us) if us else np.concatenate(zs)

    # -- fitting ----------------------------------------------------------------------------------
    @classmethod
    def fit(cls, dataset, *, modes: int = 3, delays: tuple[int, int] = (8, 8),
            ridge: float = 1e-6, validation_fraction: float = 0.2, progress: bool = False,
            substeps: int = 2) -> StrainModel:
        """Learn the model from a :class:`~rodocp.dataset.TrajectoryDataset`'s measured points
        and tensions alone.

        Parameters
        ----------
        dataset
            Trajectories of the (true) robot.
        modes
            Legendre coefficients per curvature direction and segment.
        delays
            (na, nb): strain and input lags of the ARX model.
        ridge
            Ridge weight, relative to the regressors' mean square.
        validation_fraction
            Trailing share of the trajectories held out for the recorded validation errors.
        """
        model = cls.fit_arrays(
            dataset.array("points"), dataset.array("tensions"),
            **cls.dataset_arguments(dataset), modes=modes, delays=delays, ridge=ridge,
            validation_fraction=validation_fraction, progress=progress, substeps=substeps)
        model.record_dataset(dataset)
        return model

    @classmethod
    def fit_arrays(cls, points: np.ndarray, tensions: np.ndarray, *, dt: float,
                   num_segments: int, points_per_segment: int, modes: int = 3,
                   delays: tuple[int, int] = (8, 8), ridge: float = 1e-6,
                   validation_fraction: float = 0.2, progress: bool = False,
                   substeps: int = 2, validation_trajectories: int | None = None
                   ) -> StrainModel:
        """:meth:`fit` on arrays: measured points (N, T+1, P·S, 3) and the tensions that led
        to them (N, T+1, m; ``tensions[:, k]`` drove step k − 1 → k), at time step ``dt``.
        ``validation_trajectories`` holds out that many trailing trajectories instead of
        ``validation_fraction`` of them."""
        t0 = time.perf_counter()
        S, P = int(num_segments), int(points_per_segment)
        points, tensions = np.asarray(points, float), np.asarray(tensions, float)
        kin, lengths, Z, residual = strain_coordinates(points, S, P, modes=modes,
                                                       substeps=substeps, progress=progress)
        N = points.shape[0]
        n_val = (int(validation_trajectories) if validation_trajectories is not None
                 else int(round(validation_fraction * N)) if N > 1 else 0)
        if not 0 <= n_val < N:
            raise ValueError(f"cannot hold out {n_val} of {N} trajectories")
        train = np.arange(N - n_val)
        U = tensions[:, 1:]  # U[:, k] drives step k → k + 1
        na, nb = delays
        A_z, B_u = _fit_arx(Z[train], U[train], na, nb, ridge)
        model = cls(kin, lengths, A_z, B_u, dt)
        model.provenance = {
            "trajectories": int(N), "validation_trajectories": n_val, "modes": modes,
            "delays": [na, nb], "ridge": ridge, "substeps": substeps,
            "strain_fit_rms_mm_median": 1e3 * float(np.median(residual)),
            "strain_fit_rms_mm_max": 1e3 * float(np.max(residual)),
            "lengths": lengths.tolist(), "spectral_radius": model.spectral_radius()}
        if n_val:
            model.provenance["validation"] = model.open_loop_errors(
                points[N - n_val:], Z[N - n_val:], U[N - n_val:])
        model.provenance["fit_seconds"] = time.perf_counter() - t0
        return model

    def open_loop_errors(self, points: np.ndarray, Z: np.ndarray, U: np.ndarray,
                         horizons: tuple[int, ...] = (10, 25, 50), stride: int = 10) -> dict:
        """Open-loop RMS point error after each horizon (data steps), from states along
        held-out trajectories every ``stride`` steps: {"h<steps>_rms_mm": median}; also the
        whole-trajectory simulation's RMS."""
        na, nb = self.delays
        k0 = max(na, nb) - 1
        out: dict[str, float] = {}
        Hmax = max(horizons)
        errs = {h: [] for h in horizons}
        sims = []
        for Yi, Zi, Ui in zip(points, Z, U, strict=True):
            Yi = Yi.reshape(len(Yi), -1)
            for k in range(k0, len(Ui) - Hmax, stride):
                Zp = self.simulate(self.initial_state(Zi, Ui, k), Ui[k:k + Hmax])
                for h in horizons:
                    e = self.points(Zp[h - 1]) - Yi[k + h]
                    errs[h].append(np.sqrt(np.mean(e.reshape(-1, 3) ** 2) * 3))
            Zs = self.simulate(self.initial_state(Zi, Ui, k0), Ui[k0:])
            e = self.points(Zs) - Yi[k0 + 1:]
            sims.append(np.sqrt(np.mean(e ** 2) * 3))
        for h in horizons:
            out[f"h{h}_rms_mm"] = 1e3 * float(np.median(errs[h]))
        out["simulation_rms_mm"] = 1e3 * float(np.median(sims))
        return out

    def describe(self) -> str:
        """One line on how the model was made."""
        p = self.provenance
        val = p.get("validation", {})
        return (f"{p.get('modes')} Legendre modes/direction/segment, delays "
                f"{p.get('delays')}, {p.get('trajectories')} trajectories of "
                f"{p.get('robot')!r}; strain fit {p.get('strain_fit_rms_mm_median', 0):.2g} mm; "
                f"held-out open-loop RMS " + ", ".join(
                    f"{k[1:-7]} steps {v:.3g} mm" for k, v in val.items()
                    if k.startswith("h")))

    # -- files ------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write ``path`` (.npz: coefficients, lengths) and ``path.json`` (settings,
        provenance)."""
        path = Path(path)
        np.savez(path, A_z=self.A_z, B_u=self.B_u, lengths=self.lengths)
        self.write_layout(path)
        return path

    def _fit_settings(self) -> dict:
        return {"delays": tuple(self.delays)}

    @classmethod
    def load(cls, path: str | Path) -> StrainModel:
        """Read a model written by :meth:`save`."""
        path = Path(path)
        meta, kin = cls.layout_and_kinematics(path)
        arrays = np.load(path)
        return cls(kin, arrays["lengths"], arrays["A_z"], arrays["B_u"], meta["dt"],
                   meta.get("provenance", {}))


def strain_coordinates(points: np.ndarray, num_segments: int, points_per_segment: int, *,
                       modes: int = 3, substeps: int = 2, progress: bool = False
                       ) -> tuple[StrainKinematics, np.ndarray, np.ndarray, np.ndarray]:
    """The kinematics, the segment lengths and every frame's strains of measured trajectories
    (N, T, P·S, 3): the lengths from the strains at the chords' lengths along a few
    trajectories' starts, then :func:`dataset_strains`. Returns (kinematics, lengths,
    Z (N, T, nz), the frames' RMS point residuals (N, T))."""
    S, P = int(num_segments), int(points_per_segment)
    kin = StrainKinematics(S, P, modes=modes, substeps=substeps)
    guess = _chord_lengths(points[:, 0], P, S)
    few = points[:min(len(points), 8), :60]
    Z0, _ = dataset_strains(kin, few, guess)
    lengths = kin.fit_lengths(few[:, 10::10].reshape(-1, P * S * 3), guess,
                              Z0[:, 10::10].reshape(-1, kin.nz))
    Z, residual = dataset_strains(kin, points, lengths, progress)
    return kin, lengths, Z, residual


def _chord_lengths(points: np.ndarray, P: int, S: int) -> np.ndarray:
    """Segment lengths as the median sums of chords between measured points (a start)."""
    Y = np.concatenate([np.zeros((len(points), 1, 3)), points.reshape(len(points), P * S, 3)],
                       axis=1)
    chords = np.linalg.norm(np.diff(Y, axis=1), axis=2).reshape(len(points), S, P)
    return np.median(chords.sum(axis=2), axis=0)


def arx_regression(Z: np.ndarray, U: np.ndarray, na: int, nb: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The ARX regression of trajectories' strains Z (N, T+1, nz) and inputs U (N, T, m):
    rows (z_k … z_{k−na+1}, u_k … u_{k−nb+1}) and targets z_{k+1}, step by step (all
    trajectories' step k, then k + 1, …)."""
    k0 = max(na, nb) - 1
    rows, targets = [], []
    for k in range(k0, Z.shape[1] - 1):
        rows.append(np.concatenate([Z[:, k - i] for i in range(na)]
                                   + [U[:, k - j] for j in range(nb)], axis=1))
        targets.append(Z[:, k + 1])
    return np.concatenate(rows), np.concatenate(targets)


def ridge_least_squares(X: np.ndarray, Y: np.ndarray, ridge: float) -> np.ndarray:
    """K minimizing ‖X Kᵀ − Y‖² + ridge · mean(diag XᵀX) ‖K‖² (scale-free ridge)."""
    G = X.T @ X
    G += ridge * np.trace(G) / G.shape[0] * np.eye(G.shape[0])
    return np.linalg.solve(G, X.T @ Y).T


def arx_coefficients(K: np.ndarray, na: int, nb: int) -> tuple[np.ndarray, np.ndarray]:
    """(A_z (na, nz, nz), B_u (nb, nz, m)) of the gains K (nz, na·nz + nb·m) on the rows of
    :func:`arx_regression`."""
    nz = K.shape[0]
    m = (K.shape[1] - na * nz) // nb
    A_z = K[:, :na * nz].reshape(nz, na, nz).transpose(1, 0, 2)
    B_u = K[:, na * nz:].reshape(nz, nb, m).transpose(1, 0, 2)
    return A_z, B_u


def _fit_arx(Z: np.ndarray, U: np.ndarray, na: int, nb: int, ridge: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """Ridge least squares of z_{k+1} on (z_k … z_{k−na+1}, u_k … u_{k−nb+1})."""
    return arx_coefficients(ridge_least_squares(*arx_regression(Z, U, na, nb), ridge), na, nb)
