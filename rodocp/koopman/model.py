"""The :class:`KoopmanModel`: z_{k+1} = A z_k + B v_k, x_k = C z_k, with its lifting."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from rodocp.koopman.fit import GramData, fit_koopman
from rodocp.koopman.lifting import Lifting, dataset_states
from rodocp.koopman.quality import SELECTION_HORIZON, multistep_validation, warn_about
from rodocp.progress import Progress, progress_bar
from rodocp.robot import Robot

__all__ = ["KoopmanModel", "dataset_states"]  # dataset_states: from lifting, kept here too


@dataclass
class KoopmanModel:
    """A fitted control-affine Koopman model and how it was made."""

    lifting: Lifting
    state_matrix_: np.ndarray
    """A, (L × L) with L the lifted dimension; delay rows are exact shifts."""
    input_matrix_: np.ndarray
    """B, (L × m)."""
    provenance: dict[str, Any] = field(default_factory=dict)
    """Dataset hash, robot, regularisation, fit errors, timing."""

    def __post_init__(self) -> None:
        L = self.lifting.lifted_dim
        A, B = np.asarray(self.state_matrix_), np.asarray(self.input_matrix_)
        if A.shape != (L, L):
            raise ValueError(f"state matrix A must be {L}×{L} for this lifting, got {A.shape}")
        if B.ndim != 2 or B.shape[0] != L:
            raise ValueError(f"input matrix B must have {L} rows, got shape {B.shape}")
        self.state_matrix_, self.input_matrix_ = A, B

    # -- matrices ------------------------------------------------------------------------------
    @property
    def A(self) -> np.ndarray:
        """State matrix."""
        return self.state_matrix_

    @property
    def B(self) -> np.ndarray:
        """Input matrix."""
        return self.input_matrix_

    @property
    def C(self) -> np.ndarray:
        """Output matrix selecting x_k from the lifted state."""
        n, L = self.lifting.state_dim, self.lifting.lifted_dim
        return np.eye(n, L)

    @property
    def num_inputs(self) -> int:
        return self.B.shape[1]

    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A."""
        return np.linalg.eigvals(self.A)

    def spectral_radius(self) -> float:
        """The spectral radius ``max |λ(A)|``."""
        return float(np.max(np.abs(self.eigenvalues())))

    def steady_state(self, v: np.ndarray) -> np.ndarray:
        """Fixed point x* of the model under a constant input ``v`` (needs 1 ∉ λ(A))."""
        L = self.lifting.lifted_dim
        z = np.linalg.solve(np.eye(L) - self.A, self.B @ np.asarray(v, float))
        return self.C @ z

    def to_statespace(self, dt: float = 0.01):
        """The model as a python-control discrete-time ``StateSpace``."""
        import control

        return control.ss(self.A, self.B, self.C, np.zeros((self.C.shape[0], self.num_inputs)),
                          dt)

    # -- prediction ----------------------------------------------------------------------------
    def predict(self, x_history: np.ndarray, tensions: np.ndarray,
                previous_tension: np.ndarray | None = None, *, world: bool = True) -> np.ndarray:
        """Open-loop prediction over len(tensions) steps.

        Parameters
        ----------
        x_history
            The last ``delays + 1`` states, newest first, (delays+1, n).
        tensions
            Tensions u_{k+1}, …, u_{k+H} applied over the predicted steps, (H, m).
        previous_tension
            u_k (needed by Δu models; default zero).
        world
            Return world-frame points (H, P, 3) instead of states (H, n).
        """
        u = np.atleast_2d(np.asarray(tensions, dtype=float))
        if u.shape[1] != self.num_inputs:
            raise ValueError(f"tensions must have {self.num_inputs} columns, got {u.shape[1]}")
        z = self.lifting.lift(x_history)
        v = self.lifting.inputs(u, previous_tension)
        out = np.empty((u.shape[0], self.lifting.state_dim))
        for k in range(u.shape[0]):
            z = self.A @ z + self.B @ v[k]
            out[k] = z[:self.lifting.state_dim]
        return self.lifting.world_points(out) if world else out

    # -- fitting -------------------------------------------------------------------------------
    @classmethod
    def from_coefficients(cls, lifting: Lifting, K: np.ndarray, provenance=None):
        """Assemble A and B from the fitted rows K = [A₁ B₁] (n × (L + m))."""
        n, L = lifting.state_dim, lifting.lifted_dim
        A = np.zeros((L, L))
        A[:n] = K[:, :L]
        for i in range(1, lifting.delays + 1):
            A[i * n:(i + 1) * n, (i - 1) * n:i * n] = np.eye(n)
        B = np.zeros((L, K.shape[1] - L))
        B[:n] = K[:, L:]
        return cls(lifting, A, B, dict(provenance or {}))

    @classmethod
    def fit(cls, dataset, lifting: Lifting, *, alpha: float | None = 0.0, ridge: float = 0.0,
            validation_fraction: float = 0.1, robot=None, progress: Progress = False,
            trajectories: int | None = None, alphas=None,
            horizon: int = SELECTION_HORIZON) -> KoopmanModel:
        """Fit to a TrajectoryDataset.

        Parameters
        ----------
        alpha
            LASSO weight (0: least squares). None: the candidate of ``alphas`` (default 1e-8,
            1e-6, 1e-4) whose model predicts the held-out trajectories (the last
            ``validation_fraction``) best ``horizon`` steps ahead, open loop.
        trajectories
            Use only the first that many complete trajectories (training and validation
            together), e.g. to study how much data a model needs.
        horizon
            Steps of the multi-step validation (:mod:`rodocp.koopman.quality`).

        The model's provenance records the one-step errors, the multi-step validation
        (``multistep_validation``), the spectral radius and ``warnings``
        (:func:`~rodocp.koopman.quality.fit_warnings`), which are also issued as
        :class:`~rodocp.koopman.quality.KoopmanFitWarning`.
        """
        t0 = time.perf_counter()
        if robot is not None:
            dataset.check_robot(robot)
        idx = dataset.complete
        if trajectories is not None:
            if not (isinstance(trajectories, int) and trajectories >= 1):
                raise ValueError(f"trajectories must be an integer >= 1, got {trajectories!r}")
            if trajectories > idx.size:
                raise ValueError(f"{dataset.path} holds {idx.size} complete trajectories, "
                                 f"{trajectories} requested")
            idx = idx[:trajectories]
        if idx.size == 0:
            raise ValueError(f"{dataset.path} holds no complete trajectories")
        n_val = int(round(validation_fraction * idx.size)) if idx.size > 1 else 0
        train_idx, val_idx = idx[:idx.size - n_val], idx[idx.size - n_val:]
        grams = []
        for part in (train_idx, val_idx):
            gram = GramData(lifting.lifted_dim + dataset.group["tensions"].shape[-1],
                            lifting.state_dim)
            part = progress_bar(part, desc="Gram matrices", unit="traj", progress=progress,
                                leave=False)
            for i in part:
                x, u = dataset_states(dataset, lifting, [i])
                theta, v, y = lifting.snapshot_pairs(x[0], u[0])
                gram.add(np.hstack([theta, v]), y)
            grams.append(gram)
        validation = grams[1] if n_val else None
        candidates, score = {}, None
        if alpha is None:
            if not n_val:
                raise ValueError("choosing alpha needs validation trajectories "
                                 "(validation_fraction > 0 and at least 2 trajectories)")
            grid = (1e-8, 1e-6, 1e-4) if alphas is None else tuple(float(a) for a in alphas)
            best = None
            for a in grid:
                fitted = fit_koopman(grams[0], alpha=a, ridge=ridge, progress=progress,
                                     validation=validation)
                trial = cls.from_coefficients(lifting, fitted[0])
                trial_score = multistep_validation(trial, dataset, val_idx, horizon)
                candidates[f"{a:.3g}"] = dict(trial_score,
                                              spectral_radius=trial.spectral_radius())
                if best is None or trial_score["rmse_m"] < best[1]["rmse_m"]:
                    best = (fitted, trial_score)
            (K, info), score = best  # the chosen candidate's fit and score, not recomputed
            info["candidates"] = candidates
        else:
            K, info = fit_koopman(grams[0], alpha=alpha, ridge=ridge, progress=progress,
                                  validation=validation)
        robot_desc = dataset.attrs["robot"]
        info.update(dataset=str(dataset.path), dataset_robot_hash=dataset.robot_hash,
                    robot=robot_desc["name"], dynamics=Robot.dynamics_of(robot_desc),
                    dataset_steps=int(dataset.settings["steps"]),
                    dataset_seed=int(dataset.settings["seed"]),
                    trajectories=int(train_idx.size),
                    validation_trajectories=int(val_idx.size), snapshots=grams[0].count,
                    regressors=int(K.shape[1]))
        model = cls.from_coefficients(lifting, K, info)
        if n_val:
            model.provenance["multistep_validation"] = score or multistep_validation(
                model, dataset, val_idx, horizon)
        model.provenance["spectral_radius"] = model.spectral_radius()
        model.provenance["warnings"] = warn_about(model)
        model.provenance["fit_seconds"] = time.perf_counter() - t0
        return model

    def check_robot(self, robot) -> None:
        """Raise ValueError unless this model was fitted on data of ``robot`` (same physics,
        including the rod dynamics); a model without a recorded data set passes."""
        fitted = self.provenance.get("dataset_robot_hash")
        if fitted is None or fitted == robot.spec_hash():
            return
        dyn = self.provenance.get("dynamics")
        hint = (f"; it was fitted on the {dyn} dynamics and the robot has the "
                f"{robot.dynamics} dynamics (--dynamics {dyn})"
                if dyn and dyn != robot.dynamics else "")
        raise ValueError(
            f"Koopman model fitted on data of robot {self.provenance.get('robot')!r} (hash "
            f"{fitted[:12]}), not of {robot.name!r} (hash {robot.spec_hash()[:12]}){hint}")

    def describe(self) -> str:
        """One line on how the model was made, from its own provenance."""
        lif, p = self.lifting, self.provenance
        inp = "Δu" if lif.input == "delta" else "u"
        alpha = p.get("alpha", 0.0)
        fit = "least squares" if not alpha else f"LASSO (α = {alpha:.3g})"
        text = (f"{inp} input, {'projected' if lif.projection else 'not projected'}, "
                f"{lif.delays} delays, {fit}, {lif.points_per_segment} points per segment")
        if "trajectories" in p:
            text += f", fitted on {p['trajectories']}"
            if "dataset_steps" in p:
                text += f" × {p['dataset_steps']}-step trajectories (seed {p['dataset_seed']})"
            else:
                text += " trajectories"
        if "dynamics" in p:
            text += f", {p['dynamics']} dynamics"
        return text

    # -- files ---------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write ``path`` (.npz: A, B) and ``path.json`` (lifting, provenance)."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"Koopman model files end in .npz, got {path}")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, A=self.A, B=self.B)
        tmp.replace(path)
        meta = {"format": "rodocp-koopman", "lifting": self.lifting.describe(),
                "provenance": self.provenance}
        path.with_suffix(".json").write_text(json.dumps(meta, indent=2, default=float))
        return path

    @classmethod
    def load(cls, path: str | Path) -> KoopmanModel:
        """Read a model written by :meth:`save`."""
        path = Path(path)
        meta_path = path.with_suffix(".json")
        if not path.is_file() or not meta_path.is_file():
            raise FileNotFoundError(f"Koopman model needs {path} and {meta_path}")
        meta = json.loads(meta_path.read_text())
        if meta.get("format") != "rodocp-koopman":
            raise ValueError(f"{meta_path} is not a rodocp Koopman model")
        with np.load(path) as data:
            A, B = data["A"], data["B"]
        return cls(Lifting(**meta["lifting"]), A, B, meta.get("provenance", {}))
