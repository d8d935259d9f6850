"""Targets from drawn curves: the reachable static shape closest to a polyline.

A curve is a polyline starting at the robot's base: 3 columns (x, y, z) in the world frame, or
2 columns (x, z) in the robot's x–z plane. Because the backbone is inextensible, the curve is
compared with the robot arclength by arclength: the measured point at arclength s_i is matched
with the curve's point at s_i. :func:`curve_target` then solves the inverse statics problem
(IPOPT, tensions in [0, u_max]) for the shape closest to those points.

The letter strokes "R" and "S" ship as ``letters/R.csv`` and ``letters/S.csv`` (4 m long, for
the 4-segment robot): :func:`letter` loads them.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from rodocp.control.quasi_static import inverse_statics
from rodocp.control.targets import Target, target_from_shape
from rodocp.robot import Robot
from rodocp.rod.statics import solve_statics

__all__ = ["CurveTarget", "load_curve", "letter", "resample_by_arclength", "curve_target",
           "LETTERS"]

LETTERS = ("R", "S")


def load_curve(path: str | Path) -> np.ndarray:
    """A polyline (K, 3) from a ``.csv`` (comma-separated, ``#`` comments) or ``.npy`` file of
    2 (x, z) or 3 (x, y, z) columns, in metres."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"curve file not found: {path}")
    try:
        pts = np.load(path) if path.suffix == ".npy" else np.loadtxt(path, delimiter=",", ndmin=2)
    except ValueError as err:
        raise ValueError(f"{path}: not a table of numbers ({err})") from None
    return as_curve(pts, str(path))


def as_curve(points: np.ndarray, name: str = "curve") -> np.ndarray:
    """Validate a polyline and lift planar (x, z) curves to 3D."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or pts.shape[0] < 2:
        raise ValueError(f"{name}: expected a polyline of K >= 2 rows and 2 (x, z) or 3 (x, y, z)"
                         f" columns, got shape {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{name}: contains NaN or infinite values")
    if pts.shape[1] == 2:
        pts = np.stack([pts[:, 0], np.zeros(len(pts)), pts[:, 1]], axis=1)
    return pts


def letter(name: str) -> np.ndarray:
    """The shipped stroke of letter ``name`` ("R" or "S"), (K, 3)."""
    if name not in LETTERS:
        raise ValueError(f"letter must be one of {LETTERS}, got {name!r}")
    with resources.as_file(resources.files("rodocp.models") / "letters" / f"{name}.csv") as p:
        return load_curve(p)


def resample_by_arclength(curve: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Points of the polyline at arclengths ``s`` from its start (beyond its end: extended
    along the last segment)."""
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-12])
    curve = curve[keep]
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    out = np.stack([np.interp(s, cum, curve[:, i]) for i in range(3)], axis=1)
    beyond = s > cum[-1]
    if np.any(beyond):
        d = (curve[-1] - curve[-2]) / (cum[-1] - cum[-2])
        out[beyond] = curve[-1] + np.outer(s[beyond] - cum[-1], d)
    return out


def measurement_arclengths(robot: Robot, points_per_segment: int) -> np.ndarray:
    """Arclengths of the measured points (each segment's base excluded, its tip included)."""
    s, start = [], 0.0
    for seg in robot.segments:
        s.append(start + seg.length * np.arange(1, points_per_segment + 1) / points_per_segment)
        start += seg.length
    return np.concatenate(s)


@dataclass(frozen=True)
class CurveTarget:
    """The reachable shape closest to a curve."""

    target: Target
    """The best reachable static shape, as a controller target."""
    curve_points: np.ndarray
    """The curve at the measurement arclengths, (P, 3)."""
    residual_rms: float
    """RMS distance between the best reachable shape and the curve points, m."""


def curve_target(robot: Robot, curve: np.ndarray, *, points_per_segment: int = 10,
                 u_max: float = 8.0, fit_length: bool = False) -> CurveTarget:
    """The static shape closest (arclength-matched) to ``curve``, its tensions and residual.

    Parameters
    ----------
    robot
        The robot.
    curve
        Polyline from the robot's base, (K, 3) or planar (K, 2) as (x, z).
    fit_length
        Scale the curve to the robot's length first.
    """
    curve = as_curve(curve)
    if np.linalg.norm(curve[0]) > 1e-6:
        raise ValueError(f"the curve must start at the robot's base (the origin), it starts at "
                         f"{np.round(curve[0], 6).tolist()}")
    if fit_length:
        curve = curve * (robot.length / np.sum(np.linalg.norm(np.diff(curve, axis=0), axis=1)))
    pts = resample_by_arclength(curve, measurement_arclengths(robot, points_per_segment))
    u, mse = inverse_statics(robot, pts, u_max=u_max, points_per_segment=points_per_segment)
    shape = solve_statics(robot, u)
    return CurveTarget(target_from_shape(shape, points_per_segment), pts, float(np.sqrt(mse)))
