"""Trajectory datasets on disk: a Zarr store with one chunk per trajectory, and its reader.

Layout (N trajectories, S + 1 recorded states each, the first being the reset state):

===================  ==========================  ============================================
array                shape                       content
===================  ==========================  ============================================
``points``           (N, S+1, P, 3)              subsampled backbone points, world frame
``base_positions``   (N, S+1, n_seg, 3)          position of every segment's base
``base_rotations``   (N, S+1, n_seg, 3, 3)       orientation of every segment's base
``tip_position``     (N, S+1, 3)                 tip position
``tip_rotation``     (N, S+1, 3, 3)              tip orientation
``tensions``         (N, S+1, m)                 tensions applied over the step into state k
``time``             (N, S+1)                    simulation time
``iterations``       (N, S+1)                    Newton iterations of the step into state k
``targets``          (N, n_targets, m)           the ramp-and-hold targets drawn
``positions``        (N, S+1, n_nodes, 3)        full-resolution backbone (optional)
``status``           (N,)                        0 missing, 1 complete, −1 failed
===================  ==========================  ============================================

The group attributes hold the robot description and hash, the collection settings and seed,
the rodocp version, and the error message of every failed trajectory. ``status`` is written
last, so a trajectory is either complete or absent.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import zarr

from rodocp.robot import Robot

__all__ = ["DatasetError", "TrajectoryDataset", "RECORDED"]

RECORDED = ("points", "base_positions", "base_rotations", "tip_position", "tip_rotation",
            "tensions", "time", "iterations", "targets")
FORMAT_VERSION = 1


class DatasetError(RuntimeError):
    """A dataset is missing, corrupt, or does not belong to the robot it is used for."""


def open_store(path: str | Path, mode: str = "r") -> zarr.Group:
    """Open a dataset's Zarr group, turning low-level failures into a clear DatasetError."""
    path = Path(path)
    if mode == "r" and not path.exists():
        raise DatasetError(f"dataset not found: {path}")
    try:
        group = zarr.open_group(str(path), mode=mode)
    except Exception as err:  # zarr raises many types for broken stores
        raise DatasetError(f"{path} is not a readable rodocp dataset (Zarr): {err}") from None
    if mode == "r" and group.attrs.get("format") != "rodocp-trajectories":
        raise DatasetError(f"{path} is a Zarr store but not a rodocp trajectory dataset")
    return group


class TrajectoryDataset:
    """Read-only view of a collected dataset.

    Parameters
    ----------
    path
        The ``.zarr`` store written by :func:`rodocp.collect.collect`.
    robot
        If given, the dataset must have been collected for this robot (same spec hash).

    Raises
    ------
    DatasetError
        If the store is missing or corrupt, or was collected for another robot.
    """

    def __init__(self, path: str | Path, robot: Robot | None = None):
        self.path = Path(path)
        self.group = open_store(self.path, "r")
        attrs = dict(self.group.attrs)
        self.attrs: dict[str, Any] = attrs
        try:
            self.robot_hash: str = attrs["robot_hash"]
            self.settings: dict[str, Any] = attrs["settings"]
            self.status = np.asarray(self.group["status"][:])
        except KeyError as err:
            raise DatasetError(f"{self.path}: missing {err} (corrupt dataset)") from None
        if robot is not None:
            self.check_robot(robot)

    def check_robot(self, robot: Robot) -> None:
        """Raise DatasetError unless the dataset was collected for ``robot``."""
        if robot.spec_hash() != self.robot_hash:
            stored = Robot.dynamics_of(self.attrs["robot"])
            hint = ""
            if stored != robot.dynamics:
                hint = (f" (it holds the {stored} dynamics, the robot "
                        f"has the {robot.dynamics} dynamics: see --dynamics)")
            raise DatasetError(
                f"{self.path} was collected for robot {self.attrs['robot']['name']!r} "
                f"(hash {self.robot_hash[:12]}), not for {robot.name!r} "
                f"(hash {robot.spec_hash()[:12]}){hint}; refusing to mix data of different "
                "robots")

    @property
    def complete(self) -> np.ndarray:
        """Indices of the complete trajectories."""
        return np.flatnonzero(self.status == 1)

    @property
    def failures(self) -> dict[int, str]:
        """Error message of every failed trajectory."""
        return {int(k): v for k, v in self.attrs.get("failures", {}).items()}

    def __len__(self) -> int:
        return int(self.complete.size)

    def array(self, name: str) -> np.ndarray:
        """One recorded quantity for all complete trajectories, (n_complete, ...)."""
        if name not in self.group:
            raise KeyError(f"{self.path} has no array {name!r}; it has {sorted(self.group)}")
        idx = self.complete
        arr = self.group[name]
        if idx.size == arr.shape[0]:
            return np.asarray(arr[:])
        return np.stack([np.asarray(arr[int(i)]) for i in idx]) if idx.size else np.empty(
            (0,) + arr.shape[1:])

    def trajectory(self, index: int) -> dict[str, np.ndarray]:
        """All recorded arrays of trajectory ``index`` (must be complete)."""
        if not 0 <= index < self.status.size or self.status[index] != 1:
            raise KeyError(f"trajectory {index} of {self.path} is not complete")
        return {name: np.asarray(self.group[name][index]) for name in self.group
                if name != "status"}
