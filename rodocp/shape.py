"""The :class:`Shape` of a rod: backbone pose and internal loads at every node."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Shape:
    """Backbone state at every node (N = Σ nodes + 1), world frame unless noted.

    At a segment boundary the node holds the distal side's values (internal force and moment
    jump there by the tendon point loads).
    """

    s: np.ndarray
    """Arclength of every node, (N,)."""
    positions: np.ndarray
    """Backbone positions p(s), (N, 3)."""
    rotations: np.ndarray
    """Orientations R(s), body-to-world, (N, 3, 3)."""
    force: np.ndarray
    """Internal force n(s), world frame, (N, 3)."""
    moment: np.ndarray
    """Internal moment m(s), world frame, (N, 3)."""
    curvature: np.ndarray
    """Body-frame curvature u(s), (N, 3)."""
    tensions: np.ndarray
    """Tendon tensions that produced the shape, (num_tendons,)."""
    segment_index: np.ndarray
    """Node index of every segment's base, plus the tip node, (num_segments + 1,)."""
    linear_velocity: np.ndarray | None = None
    """Body-frame linear velocity q(s), (N, 3) (dynamics only)."""
    angular_velocity: np.ndarray | None = None
    """Body-frame angular velocity ω(s), (N, 3) (dynamics only)."""
    time: float = 0.0
    """Simulation time in s (0 for statics)."""

    @property
    def tip_position(self) -> np.ndarray:
        """Position of the free end, (3,)."""
        return self.positions[-1]

    @property
    def tip_rotation(self) -> np.ndarray:
        """Orientation of the free end, (3, 3)."""
        return self.rotations[-1]

    @property
    def num_nodes(self) -> int:
        """Number of nodes N."""
        return self.s.size

    def segment_base_frames(self) -> tuple[np.ndarray, np.ndarray]:
        """Position (S, 3) and orientation (S, 3, 3) at the base of every segment."""
        idx = self.segment_index[:-1]
        return self.positions[idx], self.rotations[idx]

    def subsample(self, per_segment: int) -> np.ndarray:
        """``per_segment`` equally spaced backbone points per segment, excluding each segment's
        base and including its tip, (S·per_segment, 3)."""
        return subsample_matrix(self.s, self.segment_index, per_segment) @ self.positions


def subsample_matrix(s: np.ndarray, segment_index: np.ndarray, per_segment: int) -> np.ndarray:
    """The linear map (S·per_segment, N) from node values to :meth:`Shape.subsample`'s points:
    linear interpolation in arclength at ``per_segment`` equally spaced points per segment."""
    W = np.zeros((len(segment_index[:-1]) * per_segment, s.size))
    row = 0
    for a, b in zip(segment_index[:-1], segment_index[1:], strict=True):
        for s_pt in np.linspace(s[a], s[b], per_segment + 1)[1:]:
            j = min(int(np.searchsorted(s[a:b + 1], s_pt, side="right")) - 1 + a, b - 1)
            w = (s_pt - s[j]) / (s[j + 1] - s[j])
            W[row, j], W[row, j + 1] = 1.0 - w, w
            row += 1
    return W


def shape_from_nodes(nodes: np.ndarray, curvature: np.ndarray, s: np.ndarray,
                     tensions: np.ndarray, segment_index: np.ndarray, time: float = 0.0) -> Shape:
    """Build a Shape from a state profile (nx × N: p, R, n, m_body[, q, ω]) and curvatures
    (3 × N)."""
    N = nodes.shape[1]
    positions = nodes[0:3].T.copy()
    rotations = nodes[3:12].T.reshape(N, 3, 3).transpose(0, 2, 1).copy()  # column-major R
    force = nodes[12:15].T.copy()
    moment_body = nodes[15:18].T
    moment = np.einsum("nij,nj->ni", rotations, moment_body)
    dynamic = nodes.shape[0] > 18
    return Shape(
        s=s, positions=positions, rotations=rotations, force=force, moment=moment,
        curvature=np.asarray(curvature).T.copy(),
        tensions=np.array(tensions, dtype=float), segment_index=segment_index,
        linear_velocity=nodes[18:21].T.copy() if dynamic else None,
        angular_velocity=nodes[21:24].T.copy() if dynamic else None,
        time=time,
    )
