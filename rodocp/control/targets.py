"""Target shapes and the motion-capture view of a shape (:class:`Measurement`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rodocp.random_streams import DISJOINT, Stream, generator
from rodocp.robot import Robot
from rodocp.shape import Shape

__all__ = ["Measurement", "Target", "random_target", "target_from_shape", "shape_mse"]


@dataclass(frozen=True)
class Measurement:
    """What a motion-capture system gives a controller: backbone points and segment frames."""

    points: np.ndarray
    """Subsampled backbone points, world frame, (P, 3)."""
    base_positions: np.ndarray
    """Position of every segment's base, (S, 3)."""
    base_rotations: np.ndarray
    """Orientation of every segment's base, (S, 3, 3)."""

    @classmethod
    def from_shape(cls, shape: Shape, points_per_segment: int) -> Measurement:
        """Measure ``shape`` at ``points_per_segment`` points per segment."""
        base_p, base_R = shape.segment_base_frames()
        return cls(shape.subsample(points_per_segment), base_p, base_R)


@dataclass(frozen=True)
class Target:
    """A reference shape (as measured) and, when known, the tensions that produce it."""

    measurement: Measurement
    tensions: np.ndarray | None = None
    """Tensions whose static shape is the target (None for drawn curves)."""
    shape: Shape | None = None
    """The full static shape, when the target came from statics."""
    seed: int | None = None

    @property
    def points(self) -> np.ndarray:
        """Target backbone points, world frame, (P, 3)."""
        return self.measurement.points


def target_from_shape(shape: Shape, points_per_segment: int, seed: int | None = None) -> Target:
    """A :class:`Target` from a static shape."""
    return Target(Measurement.from_shape(shape, points_per_segment), np.array(shape.tensions),
                  shape, seed)


def random_target(robot: Robot, seed: int, *, points_per_segment: int = 10,
                  u_max: float = 8.0, stream: Stream = Stream.TARGETS,
                  random_streams: str = DISJOINT) -> Target:
    """The static shape at tensions drawn U(0, ``u_max``) N from target ``seed`` of
    ``stream`` (:data:`~rodocp.random_streams.Stream.TARGETS`, or ``TUNING_TARGETS`` for the
    targets that controller settings are chosen on): its own stream, so that no target is a
    point of the training data (:mod:`rodocp.random_streams`; ``random_streams`` =
    ``"overlapping"`` only reproduces results made before issue #35)."""
    from rodocp.rod.statics import solve_statics

    rng = generator(stream, seed, layout=random_streams)
    tensions = rng.uniform(0.0, u_max, robot.num_tendons)
    return target_from_shape(solve_statics(robot, tensions), points_per_segment, seed)


def shape_mse(points: np.ndarray, reference: np.ndarray) -> float:
    """World-frame mean squared shape error: mean over points of ‖p − p_ref‖², m²."""
    return float(np.mean(np.sum((np.asarray(points) - np.asarray(reference)) ** 2, axis=-1)))
