"""Observables: the state x, the per-segment projection and its inverse, time delays, inputs.

The state x of one snapshot is built from the recorded backbone points (``points_per_segment``
per segment, each segment's base excluded and its tip included) and segment base frames:

* not projected: x = world points, (3 P,);
* projected (the paper's Eq. projection_explainer): every segment's points in its own base
  frame, p′ = R(s0)ᵀ (p − p(s0)), followed by the orientation of every segment's base relative
  to its parent's, R(s0_{j−1})ᵀ R(s0_j) for j ≥ 2 (9 entries each). These relative rotations are
  what the inverse needs: the base position of segment j is the (reconstructed) tip of segment
  j−1, and its orientation is the product of the relative rotations, so the world shape follows
  from x alone.

The lifted state stacks delays: θ_k = [x_k; x_{k−1}; …; x_{k−d}]. The input is u_k or
Δu_k = u_k − u_{k−1}. A (pure-shift) delay block needs no fitting.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

INPUTS = ("u", "delta")


@dataclass(frozen=True)
class Lifting:
    """Composable choice of observables (a lifting = delays ∘ projection ∘ input choice)."""

    num_segments: int
    """Segments of the robot."""
    points_per_segment: int = 10
    """Backbone points per segment in x."""
    projection: bool = True
    """Use the per-segment projection."""
    delays: int = 2
    """Number of delayed copies of x in the lifted state."""
    input: str = "delta"
    """``"u"`` (tensions) or ``"delta"`` (Δu_k = u_k − u_{k−1})."""

    def __post_init__(self) -> None:
        if self.input not in INPUTS:
            raise ValueError(f"input must be one of {INPUTS}, got {self.input!r}")
        for name in ("num_segments", "points_per_segment"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        if int(self.delays) < 0:
            raise ValueError(f"delays must be >= 0, got {self.delays!r}")

    # -- sizes ---------------------------------------------------------------------------------
    @property
    def num_points(self) -> int:
        """Backbone points P in x."""
        return self.num_segments * self.points_per_segment

    @property
    def state_dim(self) -> int:
        """Dimension n of x."""
        extra = 9 * (self.num_segments - 1) if self.projection else 0
        return 3 * self.num_points + extra

    @property
    def lifted_dim(self) -> int:
        """Dimension of the lifted state θ = (delays + 1) · n."""
        return (self.delays + 1) * self.state_dim

    def describe(self) -> dict:
        """JSON-able description."""
        return asdict(self)

    # -- x and its inverse -----------------------------------------------------------------------
    def state(self, points: np.ndarray, base_positions: np.ndarray,
              base_rotations: np.ndarray) -> np.ndarray:
        """x from world points (…, P, 3) and segment base frames (…, S, 3) / (…, S, 3, 3)."""
        points = np.asarray(points, dtype=float)
        if points.shape[-2:] != (self.num_points, 3):
            raise ValueError(f"points must have shape (..., {self.num_points}, 3), got "
                             f"{points.shape}")
        lead = points.shape[:-2]
        if not self.projection:
            return points.reshape(*lead, -1)
        S, M = self.num_segments, self.points_per_segment
        pts = points.reshape(*lead, S, M, 3)
        local = np.einsum("...sji,...smj->...smi", base_rotations,
                          pts - base_positions[..., :, None, :])
        rel = np.einsum("...sji,...sjk->...sik", base_rotations[..., :-1, :, :],
                        base_rotations[..., 1:, :, :])
        return np.concatenate([local.reshape(*lead, -1), rel.reshape(*lead, -1)], axis=-1)

    def world_points(self, x: np.ndarray) -> np.ndarray:
        """World-frame points (…, P, 3) from x (…, n); the inverse of :meth:`state`."""
        x = np.asarray(x, dtype=float)
        if x.shape[-1] != self.state_dim:
            raise ValueError(f"x must have {self.state_dim} entries, got {x.shape[-1]}")
        lead = x.shape[:-1]
        if not self.projection:
            return x.reshape(*lead, self.num_points, 3)
        S, M = self.num_segments, self.points_per_segment
        local = x[..., :3 * self.num_points].reshape(*lead, S, M, 3)
        rel = x[..., 3 * self.num_points:].reshape(*lead, S - 1, 3, 3)
        R = np.broadcast_to(np.eye(3), (*lead, 3, 3)).copy()
        p0 = np.zeros((*lead, 3))
        out = np.empty_like(local)
        for j in range(S):
            if j > 0:
                R = R @ rel[..., j - 1, :, :]
                p0 = out[..., j - 1, -1, :]  # the tip of the parent segment
            out[..., j, :, :] = p0[..., None, :] + np.einsum("...ij,...mj->...mi", R,
                                                             local[..., j, :, :])
        return out.reshape(*lead, self.num_points, 3)

    # -- sequences -----------------------------------------------------------------------------
    def lift(self, x_history: np.ndarray) -> np.ndarray:
        """θ_k from the last ``delays + 1`` states, newest first: (delays+1, n) → (lifted,)."""
        x_history = np.asarray(x_history, dtype=float)
        if x_history.shape != (self.delays + 1, self.state_dim):
            raise ValueError(f"history must have shape ({self.delays + 1}, {self.state_dim}) "
                             f"(newest first), got {x_history.shape}")
        return x_history.reshape(-1)

    def inputs(self, tensions: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
        """Model inputs v_k from tensions u_k (T, m); Δu uses ``previous`` (default u_{-1} = the
        first row's predecessor, zero)."""
        u = np.asarray(tensions, dtype=float)
        if self.input == "u":
            return u
        prev = np.zeros(u.shape[-1]) if previous is None else np.asarray(previous, float)
        return np.diff(np.concatenate([prev[None, :], u]), axis=0)

    def snapshot_pairs(self, x: np.ndarray, tensions: np.ndarray):
        """(Θ, V, X′) of one trajectory: x (S+1, n), tensions (S+1, m) with tensions[k] the
        input over the step into state k. Rows k = delays … S−1."""
        d = self.delays
        S1 = x.shape[0]
        theta = np.concatenate([x[d - i:S1 - 1 - i] for i in range(d + 1)], axis=1)
        v = self.inputs(tensions[1:], previous=tensions[0])[d:]
        return theta, v, x[d + 1:]


def dataset_states(dataset, lifting: Lifting, indices=None) -> tuple[np.ndarray, np.ndarray]:
    """States x (N, S+1, n) and tensions (N, S+1, m) of a TrajectoryDataset."""
    idx = dataset.complete if indices is None else np.asarray(indices)
    g = dataset.group
    xs, us = [], []
    for i in idx:
        x = lifting.state(g["points"][int(i)], g["base_positions"][int(i)],
                          g["base_rotations"][int(i)])
        xs.append(x)
        us.append(np.asarray(g["tensions"][int(i)]))
    return np.stack(xs), np.stack(us)
