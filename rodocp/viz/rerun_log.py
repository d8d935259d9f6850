"""Logging shapes and rollouts to Rerun ``.rrd`` files (open with ``rerun FILE.rrd``).

Entities: ``robot/backbone`` (line strip per step), ``robot/disks`` (segment boundary disks),
``robot/tendons`` (tendon paths), ``reference`` (static), and scalar series under ``plots/``.
Timelines: ``step`` (sequence) and ``sim_time`` (seconds).

Every file carries a blueprint (:func:`rollout_blueprint`), the layout the viewer opens with:
a large 3D view of the robot, its tendons and the target, and beside it the shape error in mm,
all tensions in one plot and the solve times (a closed loop), or the simulator's effort (a
simulation).
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import rerun as rr

from rodocp.robot import Robot
from rodocp.rod.model import active_tendons
from rodocp.shape import Shape

__all__ = ["RolloutLogger", "read_backbones", "tendon_paths", "rollout_blueprint", "KINDS"]

KINDS = ("closed loop", "simulation", "shape")
"""What a file holds, which decides its blueprint's plots."""
TIMINGS = ("plots/solve_time", "plots/preparation_time", "plots/feedback_time")
EFFORT = ("plots/newton_iterations", "plots/jacobian_evaluations", "plots/retried",
          "plots/substeps", "plots/step_time_ms")


def tendon_paths(robot: Robot, shape: Shape) -> list[np.ndarray]:
    """World-frame polylines of every tendon, (one (n, 3) array per tendon)."""
    paths: dict[int, list[np.ndarray]] = {}
    for k in range(robot.num_segments):
        a, b = shape.segment_index[k], shape.segment_index[k + 1]
        s_local = shape.s[a:b + 1] - shape.s[a]
        for t in active_tendons(robot, k):
            sym = ca.SX.sym("s")
            f = ca.Function("r", [sym], [t.tendon.position(sym + t.lead)])
            r = np.asarray(f.map(s_local.size)(s_local[None, :])).T
            pts = shape.positions[a:b + 1] + np.einsum("nij,nj->ni", shape.rotations[a:b + 1], r)
            paths.setdefault(t.index, []).append(pts)
    return [np.concatenate(v) for _, v in sorted(paths.items())]


def _disk(center: np.ndarray, R: np.ndarray, radius: float, n: int = 24) -> np.ndarray:
    ang = np.linspace(0, 2 * np.pi, n + 1)
    ring = np.stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros_like(ang)], axis=1)
    return center + ring @ R.T


def rollout_blueprint(robot: Robot, kind: str = "closed loop"):
    """The viewer's layout of a file of ``kind`` (:data:`KINDS`): the 3D view takes three
    fifths of the width, the plots share the rest, one above the other.

    Raises
    ------
    ValueError
        For an unknown kind.
    """
    import rerun.blueprint as rrb

    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    plots = []
    if kind == "closed loop":
        plots.append(rrb.TimeSeriesView(origin="plots/shape_error_mm",
                                        name="shape error (RMS) [mm]"))
    if robot.num_tendons and kind != "shape":
        plots.append(rrb.TimeSeriesView(origin="plots/tension", name="tensions [N]"))
    if kind == "closed loop":
        plots.append(rrb.TimeSeriesView(origin="plots", contents=list(TIMINGS),
                                        name="solve time [s]"))
    elif kind == "simulation":
        plots.append(rrb.TimeSeriesView(origin="plots", contents=list(EFFORT),
                                        name="simulator effort per step"))
    view = rrb.Spatial3DView(origin="world", name=f"{robot.name}: robot, tendons, target")
    layout = rrb.Horizontal(view, rrb.Vertical(*plots), column_shares=[3, 2]) if plots else view
    return rrb.Blueprint(layout, collapse_panels=True)


class RolloutLogger:
    """Write a rollout (or a single shape) of one robot to an ``.rrd`` file.

    Parameters
    ----------
    robot
        The robot being logged (used for tendon paths and disk sizes).
    path
        Output ``.rrd`` file (parent folders are created).
    application_id
        Rerun application id.
    kind
        What the file holds (:data:`KINDS`): decides the plots of its blueprint.
    """

    def __init__(self, robot: Robot, path: str | Path, application_id: str = "rodocp",
                 kind: str = "closed loop"):
        self.robot = robot
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(application_id)
        self.rec.save(str(self.path), default_blueprint=rollout_blueprint(robot, kind))
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._disk_radius = max(max((t.offset for t in s.tendons), default=0.01)
                                for s in robot.segments) * 1.25

    def log_reference(self, points: np.ndarray, label: str = "reference") -> None:
        """Log a reference shape (static: it holds for the whole rollout)."""
        self.rec.log("world/reference", rr.LineStrips3D([np.asarray(points)],
                     colors=[(230, 60, 60)], labels=[label]), static=True)

    def log_shape(self, shape: Shape, step: int = 0, **scalars: float | np.ndarray) -> None:
        """Log one backbone (with tendons and disks) and any scalar series at ``step``."""
        rec = self.rec
        rec.set_time("step", sequence=step)
        rec.set_time("sim_time", duration=float(shape.time))
        rec.log("world/robot/backbone", rr.LineStrips3D([shape.positions],
                colors=[(40, 120, 220)], radii=[0.004]))
        idx = shape.segment_index[1:]
        disks = [_disk(shape.positions[i], shape.rotations[i], self._disk_radius) for i in idx]
        rec.log("world/robot/disks", rr.LineStrips3D(disks, colors=[(90, 90, 90)]))
        if self.robot.num_tendons:
            rec.log("world/robot/tendons", rr.LineStrips3D(tendon_paths(self.robot, shape),
                    colors=[(240, 160, 30)], radii=[0.0015]))
            for j, tau in enumerate(shape.tensions):
                rec.log(f"plots/tension/{j}", rr.Scalars(float(tau)))
        for name, value in scalars.items():
            values = np.atleast_1d(np.asarray(value, dtype=float))
            if values.size == 1:
                rec.log(f"plots/{name}", rr.Scalars(float(values[0])))
            else:
                for j, v in enumerate(values):
                    rec.log(f"plots/{name}/{j}", rr.Scalars(float(v)))

    def close(self) -> Path:
        """Flush and close the file; returns its path."""
        self.rec.flush()
        self.rec.disconnect()
        return self.path

    def __enter__(self) -> RolloutLogger:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_backbones(path: str | Path) -> dict[int, np.ndarray]:
    """Read the backbone line strips of an ``.rrd`` back, keyed by ``step`` (for checks)."""
    from rerun.chunk import RrdReader

    out: dict[int, np.ndarray] = {}
    for chunk in RrdReader(str(path)).stream():
        if str(chunk.entity_path) != "/world/robot/backbone":
            continue
        batch = chunk.to_record_batch()
        steps = batch.column("step").to_pylist()
        strips = batch.column("LineStrips3D:strips").to_pylist()
        for step, strip in zip(steps, strips, strict=True):
            out[int(step)] = np.asarray(strip[0])
    return out
