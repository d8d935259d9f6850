"""Calibration: the nominal robot's physical parameters fitted to a data set of the robot.

On hardware nobody knows a robot's parameters; they know its data. Every physical parameter
is a run-time input of the compiled rod code (:mod:`rodocp.rod.parameters`), so a candidate
robot costs no compilation: :func:`calibrate` fits, by nonlinear least squares, the
parameters that make the simulated points follow the measured ones over the first ``steps``
steps of each training trajectory (which start at rest), with the recorded tensions:

* per segment: Young's modulus, bending damping and length (log-scaled: a relative change);
* per tendon: its offset from the backbone (additive, in mm);
* optionally the tip force (``"tip_force"``: its three components, additive, in N), an
  unmodelled payload.

The least squares are SciPy's trust-region reflective method. Its Jacobian is the simulated
points' exact sensitivity to the parameters, propagated along every window by the compiled
code (:mod:`rodocp.rod.sensitivity`: one pass per iteration), or forward differences (one
simulation of the windows per parameter and iteration; ``jacobian="differences"``, what
every calibration before the sensitivities used). Each parameter comes
with its standard error from the Gauss–Newton covariance σ² (JᵀJ)⁻¹ at the solution (σ² the
residual variance), as ``scipy.optimize.curve_fit`` gives it; a parameter whose standard
error is above :data:`UNIDENTIFIABLE` of its value (an offset: above
:data:`OFFSET_UNIDENTIFIABLE_MM`), or that lies in a direction the data do not see at all
(:data:`SLOPPY`), is reported as not identifiable from these data. On the paper's
quasi-static rod the curvature is τ r / (E I): Young's modulus and the offsets trade off
there, and the offsets come out unidentifiable. The held-out trajectories give the fit's error
on data it did not see, against the nominal robot's.

The windows are independent: ``workers`` processes simulate them (and their sensitivities) in
parallel, to the same bits as one. A ``checkpoint`` file keeps the best parameters found so
far, so that a calibration stopped by a crash or a lost machine resumes from them.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np

from rodocp.robot import Robot

__all__ = ["PARAMETERS", "DEFAULT_PARAMETERS", "JACOBIANS", "UNIDENTIFIABLE",
           "OFFSET_UNIDENTIFIABLE_MM",
           "TIP_FORCE_UNIDENTIFIABLE_N", "SLOPPY", "CalibrationSettings", "Calibration",
           "calibrate"]

PARAMETERS = ("youngs_modulus", "bending_damping", "length", "offset", "tip_force")
"""What can be calibrated: the first three per segment, the offset per tendon, the tip force's
three components."""
DEFAULT_PARAMETERS = PARAMETERS[:4]
"""What is calibrated unless told otherwise: all but the tip force."""
UNIDENTIFIABLE = 0.05
"""A parameter whose standard error exceeds this fraction of its value is not identifiable
from the data; an offset, whose standard error exceeds :data:`OFFSET_UNIDENTIFIABLE_MM`."""
OFFSET_UNIDENTIFIABLE_MM = 0.2
"""The standard error above which a tendon offset is not identifiable, mm."""
TIP_FORCE_UNIDENTIFIABLE_N = 0.01
"""The standard error above which a tip-force component is not identifiable, N (1 g)."""
JACOBIANS = ("sensitivity", "differences")
"""The least squares' Jacobians (:attr:`CalibrationSettings.jacobian`)."""
_FAILED_STEP_M = 1.0
"""Residual of a point after the simulation stopped (a candidate the rod cannot follow)."""


@dataclass(frozen=True)
class CalibrationSettings:
    """What :func:`calibrate` fits and on which data."""

    parameters: tuple[str, ...] = DEFAULT_PARAMETERS
    """Which of :data:`PARAMETERS` to fit."""
    trajectories: int = 20
    """Training trajectories (the first of the data set's)."""
    held_out: int = 5
    """Held-out trajectories (the data set's last), for the fit's error on unseen data."""
    steps: int = 100
    """Steps of each trajectory fitted, from rest."""
    max_evaluations: int = 30
    """Cap on the least squares' evaluations of the residual (each: one simulation of every
    window; the Jacobian's are counted apart)."""
    jacobian: str = "sensitivity"
    """How the least squares get their Jacobian: ``"sensitivity"`` (exact, from the compiled
    code's forward sensitivities along each window: one pass) or ``"differences"`` (forward
    differences, one simulation of the windows per parameter). Measured in one run
    (``benchmarks/calibration.py``, 6 windows of 100 steps, realistic true robot 0): the
    sensitivity Jacobian 1.2× faster on 1 segment (6 parameters) and 1.9× on 3 (18), the
    fitted parameters equal to 4e-8; each direction through the step's history costs about
    as much as a simulated step, so that the gain grows only with the Newton iterations that
    a perturbed simulation needs."""

    def record(self) -> dict:
        """JSON-able, for keys and reports: every field, the Jacobian only when it is not the
        forward differences that every calibration before the choice used (so that their keys
        still name what made them)."""
        out = asdict(self)
        if out["jacobian"] == "differences":
            del out["jacobian"]
        return out

    def __post_init__(self) -> None:
        unknown = [p for p in self.parameters if p not in PARAMETERS]
        if unknown or not self.parameters:
            raise ValueError(f"parameters must be some of {', '.join(PARAMETERS)}, got "
                             f"{list(self.parameters)}")
        if self.jacobian not in JACOBIANS:
            raise ValueError(f"jacobian must be one of {', '.join(JACOBIANS)}, got "
                             f"{self.jacobian!r}")
        for name, low in (("trajectories", 1), ("held_out", 0), ("steps", 1),
                          ("max_evaluations", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")


@dataclass
class Calibration:
    """The outcome of :func:`calibrate`."""

    robot: Robot
    """The calibrated robot (the nominal one with the fitted parameters)."""
    names: list[str]
    """The fitted parameters, e.g. ``"segment0.youngs_modulus"``, ``"tendon2.offset"``."""
    nominal: np.ndarray
    """Their nominal values (SI units)."""
    values: np.ndarray
    """Their fitted values."""
    std: np.ndarray
    """Their standard errors (inf where JᵀJ is singular)."""
    unidentifiable: dict[str, str]
    """Parameters the data cannot identify, with the reason."""
    train_rms_mm: tuple[float, float]
    """RMS point error over the training windows, mm: nominal robot, calibrated robot."""
    held_out_rms_mm: tuple[float, float] | None
    """The same over the held-out trajectories (None without any)."""
    status: str
    """The least squares' message."""
    evaluations: int
    seconds: float
    settings: CalibrationSettings = field(default_factory=CalibrationSettings)
    jacobian_evaluations: int = 0
    """The least squares' Jacobians (each, with ``jacobian="sensitivity"``: one pass of the
    sensitivities along every window)."""
    difference_fallbacks: int = 0
    """Windows whose Jacobian fell back to forward differences: a step needed the
    simulator's backward-Euler sub-steps, which the sensitivities do not follow."""
    resumed_after: int = 0
    """Evaluations of the residual made before the calibration resumed from its checkpoint
    (0: it ran in one go); ``evaluations`` counts them too."""

    def record(self) -> dict:
        """JSON-able: every parameter with its nominal and fitted value and standard error."""
        return {"robot": self.robot.name, "robot_hash": self.robot.spec_hash(),
                "parameters": {n: {"nominal": float(a), "fitted": float(b), "std": float(s)}
                               for n, a, b, s in zip(self.names, self.nominal, self.values,
                                                     self.std, strict=True)},
                "unidentifiable": self.unidentifiable,
                "train_rms_mm": {"nominal": self.train_rms_mm[0],
                                 "calibrated": self.train_rms_mm[1]},
                "held_out_rms_mm": None if self.held_out_rms_mm is None else {
                    "nominal": self.held_out_rms_mm[0],
                    "calibrated": self.held_out_rms_mm[1]},
                "status": self.status, "evaluations": self.evaluations,
                "jacobian_evaluations": self.jacobian_evaluations,
                "difference_fallbacks": self.difference_fallbacks,
                "resumed_after": self.resumed_after,
                "seconds": round(self.seconds, 1), "settings": self.settings.record()}


def _names(robot: Robot, parameters) -> list[tuple[str, int, str]]:
    """(name, index, kind) of every fitted parameter: kind ``"segment"``, ``"tendon"`` or
    ``"tip"``."""
    out = []
    for p in PARAMETERS:
        if p not in parameters:
            continue
        if p == "tip_force":
            out += [(f"tip_force.{axis}", i, "tip") for i, axis in enumerate("xyz")]
        elif p == "offset":
            out += [(f"tendon{j}.offset", j, "tendon") for j in range(robot.num_tendons)]
        else:
            out += [(f"segment{k}.{p}", k, "segment") for k in range(robot.num_segments)]
    return out


def _values(robot: Robot, names) -> np.ndarray:
    tendons = [t for s in robot.segments for t in s.tendons]
    out = []
    for name, i, kind in names:
        what = name.split(".")[1]
        if kind == "tendon":
            out.append(tendons[i].offset)
        elif kind == "tip":
            out.append(robot.tip_force[i])
        elif what == "length":
            out.append(robot.segments[i].length)
        else:
            out.append(getattr(robot.segments[i].material, what))
    return np.array(out, float)


def _robot(nominal: Robot, names, x: np.ndarray) -> Robot:
    """The nominal robot with the parameters of ``x`` (log factors; offsets in mm; tip force
    in N)."""
    segments = [list(s.tendons) for s in nominal.segments]
    tip = list(nominal.tip_force)
    seg_changes: list[dict] = [{} for _ in nominal.segments]
    mat_changes: list[dict] = [{} for _ in nominal.segments]
    owner = [(k, j) for k, s in enumerate(nominal.segments) for j in range(len(s.tendons))]
    base = _values(nominal, names)
    for (name, i, kind), value, xi in zip(names, base, x, strict=True):
        what = name.split(".")[1]
        if kind == "tendon":
            k, j = owner[i]
            segments[k][j] = replace(segments[k][j], offset=max(1e-5, value + 1e-3 * xi))
        elif kind == "tip":
            tip[i] = value + xi
        elif what == "length":
            seg_changes[i]["length"] = value * np.exp(xi)
        else:
            mat_changes[i][what] = value * np.exp(xi)
    new = tuple(replace(s, tendons=tuple(segments[k]),
                        material=replace(s.material, **mat_changes[k]), **seg_changes[k])
                for k, s in enumerate(nominal.segments))
    return replace(nominal, segments=new, tip_force=tuple(float(f) for f in tip))


def _residual(robot: Robot, points: np.ndarray, tensions: np.ndarray, steps: int,
              points_per_segment: int, dt: float) -> np.ndarray:
    """Simulated minus measured points over the first ``steps`` steps of each trajectory
    (m, flat); a stopped simulation leaves :data:`_FAILED_STEP_M` at its remaining steps."""
    from rodocp.sim import SimulationError, Simulator

    sim = Simulator(robot, dt=dt)
    out = np.full((len(points), steps, points.shape[2], 3), _FAILED_STEP_M)
    for i in range(len(points)):
        sim.reset(tensions[i, 0])
        try:
            for k in range(1, steps + 1):
                out[i, k - 1] = sim.step(tensions[i, k]).subsample(points_per_segment) \
                    - points[i, k]
        except SimulationError:
            pass
    return out.ravel()


def _residual_at(nominal: Robot, names, windows: tuple, x: np.ndarray) -> np.ndarray:
    """:func:`_residual` of the nominal robot with the parameters ``x`` (``windows``: its
    arguments after the robot)."""
    return _residual(_robot(nominal, names, x), *windows)


_DIFF_STEP = 1e-4
"""Forward-difference step of ``jacobian="differences"``, relative (SciPy's ``diff_step``)."""


def _directions(robot: Robot, names, sensitivity) -> np.ndarray:
    """∂(parameter vector)/∂x at ``robot``'s parameters (:func:`_robot`'s scaling: log factors,
    offsets in mm, tip force in N), (len(params), len(names))."""
    D = np.zeros((len(sensitivity.params), len(names)))
    values = _values(robot, names)
    for col, ((name, i, kind), value) in enumerate(zip(names, values, strict=True)):
        if kind == "tip":
            D[sensitivity.index(f"tip_force_{'xyz'[i]}"), col] = 1.0
        elif kind == "tendon":
            D[sensitivity.index(name), col] = 1e-3 if value > 1e-5 else 0.0  # _robot's floor
        else:
            D[sensitivity.index(name), col] = value  # d(value e^x)/dx
    return D


def _jacobian(nominal: Robot, names, x: np.ndarray, points: np.ndarray, tensions: np.ndarray,
              steps: int, points_per_segment: int, dt: float) -> tuple[np.ndarray, int]:
    """∂:func:`_residual`/∂x from the compiled sensitivities, and how many windows fell back to
    forward differences (a step that needed the simulator's backward-Euler sub-steps)."""
    from rodocp.rod.sensitivity import ParameterSensitivity

    robot = _robot(nominal, names, x)
    sens = ParameterSensitivity(robot, dt, points_per_segment=points_per_segment)
    D = _directions(robot, names, sens)
    J = np.zeros((len(points), steps, sens.ny, len(names)))
    fallbacks = 0
    for i in range(len(points)):
        out = sens.trajectory(tensions[i, :steps + 1], D)
        if out.exact:
            J[i] = out.sensitivity  # zero after a failed step, where the residual is constant
            continue
        fallbacks += 1
        window = (points[i:i + 1], tensions[i:i + 1], steps, points_per_segment, dt)
        J[i] = _differences(partial(_residual_at, nominal, names, window),
                            x).reshape(steps, -1, len(names))
    return J.reshape(-1, len(names)), fallbacks


def _differences(residual, x: np.ndarray, r0: np.ndarray | None = None) -> np.ndarray:
    """∂ residual/∂x by forward differences of step :data:`_DIFF_STEP` · max(1, |x|) (SciPy's
    ``"2-point"`` with ``diff_step``), from ``residual(x) = r0`` if given."""
    r0 = residual(x) if r0 is None else r0
    J = np.zeros((r0.size, len(x)))
    for j in range(len(x)):
        h = _DIFF_STEP * max(1.0, abs(x[j]))
        xj = x.copy()
        xj[j] += h
        J[:, j] = (residual(xj) - r0) / h
    return J


SLOPPY = 1e-6
"""A direction of the parameters whose singular value of the Jacobian is below this fraction
of the largest changes the simulated points not at all: noise-free data cannot fix it either
(two parameters that enter only as a product or ratio)."""


def _unidentifiable(names, J: np.ndarray, std: np.ndarray, std_x: np.ndarray) -> dict:
    """The parameters the data cannot identify, with the reason: a standard error above
    :data:`UNIDENTIFIABLE`, or a large part in a sloppy direction (:data:`SLOPPY`)."""
    out = {}
    _, sv, Vt = np.linalg.svd(J, full_matrices=False)
    sloppy = [k for k, x in enumerate(sv) if x < SLOPPY * sv[0]]
    labels = [n for n, _, _ in names]
    for i, ((name, _, kind), s, sx) in enumerate(zip(names, std, std_x, strict=True)):
        limit = {"tendon": OFFSET_UNIDENTIFIABLE_MM, "tip": TIP_FORCE_UNIDENTIFIABLE_N}.get(
            kind, UNIDENTIFIABLE)
        partners = [labels[j] for k in sloppy if abs(Vt[k, i]) > 0.2
                    for j in np.flatnonzero(np.abs(Vt[k]) > 0.2) if j != i]
        if partners:
            out[name] = (f"it trades off against {', '.join(sorted(set(partners)))}: a "
                         f"combination the data hardly see")
        elif not np.isfinite(sx) or sx > limit:
            what = (f"{1e3 * s:.3g} mm" if kind == "tendon" else f"{s:.3g} N" if kind == "tip"
                    else f"{100 * sx:.3g} %")
            out[name] = f"standard error {what}: the data hardly change with it"
    return out


class _Windows:
    """The training windows' residual and Jacobian, split over ``workers`` processes (spawned
    once per calibration; each part is a contiguous block of windows, so that the pieces join
    in :func:`_residual`'s order)."""

    def __init__(self, nominal: Robot, names, points: np.ndarray, tensions: np.ndarray, args,
                 workers: int):
        self.nominal, self.names, self.points, self.tensions, self.args = \
            nominal, names, points, tensions, args
        bounds = np.linspace(0, len(points), min(workers, len(points)) + 1).round().astype(int)
        self.parts = [slice(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        self.pool = None
        if len(self.parts) > 1:
            import concurrent.futures as cf
            import multiprocessing

            # workers import rodocp, which limits BLAS to one thread (see rodocp/__init__.py)
            self.pool = cf.ProcessPoolExecutor(len(self.parts),
                                               mp_context=multiprocessing.get_context("spawn"))

    def _map(self, fn, *head):
        if self.pool is None:
            return [fn(*head, self.points, self.tensions, *self.args)]
        futures = [self.pool.submit(fn, *head, self.points[s], self.tensions[s], *self.args)
                   for s in self.parts]
        return [f.result() for f in futures]

    def residual(self, x: np.ndarray) -> np.ndarray:
        return np.concatenate(self._map(_residual, _robot(self.nominal, self.names, x)))

    def jacobian(self, x: np.ndarray) -> tuple[np.ndarray, int]:
        parts = self._map(_jacobian, self.nominal, self.names, x)
        return np.concatenate([J for J, _ in parts]), sum(n for _, n in parts)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)


class _Checkpoint:
    """The best parameters a calibration has found so far, in a JSON file, under a key of the
    nominal robot, the settings and the training data (never a path), so that a stopped
    calibration resumes from them and a file of another one is refused. The cap on the
    evaluations is not in the key: a calibration that ran out of them may resume with more."""

    def __init__(self, path: str | Path | None, nominal: Robot, settings: CalibrationSettings,
                 points: np.ndarray, tensions: np.ndarray):
        self.path = None if path is None else Path(path)
        digest = hashlib.sha256()
        what = {k: v for k, v in settings.record().items() if k != "max_evaluations"}
        digest.update(json.dumps([nominal.spec_hash(), what]).encode())
        for a in (points, tensions):
            digest.update(np.ascontiguousarray(a, float).tobytes())
        self.key = digest.hexdigest()[:16]
        self.state: dict | None = None
        if self.path is not None and self.path.is_file():
            try:
                state = json.loads(self.path.read_text())
            except (OSError, ValueError) as err:
                raise ValueError(f"checkpoint {self.path} cannot be read ({err}): remove "
                                 "it") from None
            if state.get("key") != self.key:
                raise ValueError(f"checkpoint {self.path} is of another calibration (another "
                                 "robot, settings or data): remove it or name another file")
            self.state = state

    def save(self, x: np.ndarray, cost: float, evaluations: int, jacobians: int,
             nominal_rms_mm: float, seconds: float) -> None:
        self.state = {"key": self.key, "x": [float(v) for v in x], "cost": float(cost),
                      "evaluations": evaluations, "jacobians": jacobians,
                      "nominal_rms_mm": nominal_rms_mm,
                      "seconds": round(seconds, 1)}
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(self.state, indent=1) + "\n")
        os.replace(tmp, self.path)  # a crash mid-write leaves the last whole checkpoint


def calibrate(nominal: Robot, dataset, settings: CalibrationSettings | None = None, *,
              progress: bool = False, workers: int = 1,
              checkpoint: str | Path | None = None) -> Calibration:
    """Fit ``nominal``'s physical parameters to ``dataset`` (module docstring).

    Parameters
    ----------
    nominal
        The robot as designed: the starting point, and everything not fitted.
    dataset
        A :class:`~rodocp.dataset.TrajectoryDataset` of the robot to calibrate (its points may
        carry sensor noise; its topology must be the nominal robot's).
    settings
        What to fit, on how much data (default :class:`CalibrationSettings`).
    progress
        Print a line per evaluation of the residual.
    workers
        Processes that simulate the training windows in parallel (the result is the same).
    checkpoint
        A JSON file that keeps the best parameters found so far after every evaluation. If it
        exists (from a calibration that was stopped), the calibration resumes from it, within
        what is left of ``settings.max_evaluations``.

    Returns
    -------
    Calibration

    Raises
    ------
    ValueError
        For a data set of another topology, too few trajectories or steps, fewer than one
        worker, or a checkpoint of another calibration.
    """
    from scipy.optimize import least_squares

    from rodocp.rod.parameters import topology

    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    settings = settings or CalibrationSettings()
    robot_record = dataset.attrs.get("robot", {})
    meta = dataset.settings
    held = robot_record.get("dynamics", {}).get("translational_inertia")
    if held is not None and held != nominal.translational_inertia:
        have = "the full physics" if held else "the paper's dynamics"
        raise ValueError(f"the data set holds {have}, {nominal.name} has the "
                         f"{nominal.dynamics} dynamics: see --dynamics")
    points, tensions = dataset.array("points"), dataset.array("tensions")
    need = settings.trajectories + settings.held_out
    if len(points) < need:
        raise ValueError(f"the data set has {len(points)} complete trajectories, the "
                         f"calibration needs {need} ({settings.trajectories} + "
                         f"{settings.held_out} held out)")
    if points.shape[1] - 1 < settings.steps:
        raise ValueError(f"the data set's trajectories have {points.shape[1] - 1} steps, the "
                         f"calibration fits {settings.steps}")
    if points.shape[2] != nominal.num_segments * meta["points_per_segment"] or \
            tensions.shape[2] != nominal.num_tendons:
        raise ValueError(f"the data set ({robot_record.get('name', '?')}: "
                         f"{points.shape[2]} points, {tensions.shape[2]} tendons) is not of "
                         f"{nominal.name}'s topology ({nominal.num_segments} segments, "
                         f"{nominal.num_tendons} tendons)")
    names = _names(nominal, settings.parameters)
    base = _values(nominal, names)
    train = slice(0, settings.trajectories)
    test = slice(len(points) - settings.held_out, len(points))
    args = (settings.steps, meta["points_per_segment"], meta["dt"])
    saved = _Checkpoint(checkpoint, nominal, settings, points[train], tensions[train])
    earlier = saved.state or {"evaluations": 0, "jacobians": 0, "seconds": 0.0}
    calls, jacobians, fallbacks = [earlier["evaluations"]], [earlier["jacobians"]], [0]
    last: dict = {}
    t0 = time.perf_counter()
    windows = _Windows(nominal, names, points[train], tensions[train], args, workers)

    def rms_mm(r):
        return float(1e3 * np.sqrt(np.mean(r ** 2)))

    def keep(x, r):
        """Remember ``x``'s residual; checkpoint ``x`` if it is the best so far."""
        last["x"], last["r"] = x.copy(), r
        cost = 0.5 * float(r @ r)
        if saved.state is None or cost < saved.state["cost"]:
            nominal_rms = rms_mm(r) if saved.state is None else saved.state["nominal_rms_mm"]
            saved.save(x, cost, calls[0], jacobians[0], nominal_rms,
                       earlier["seconds"] + time.perf_counter() - t0)

    def residual(x):
        calls[0] += 1
        r = windows.residual(x)
        if progress:
            print(f"calibrate {nominal.name}: evaluation {calls[0]}, RMS {rms_mm(r):.3g} mm",
                  flush=True)
        keep(x, r)
        return r

    def jacobian(x):
        jacobians[0] += 1
        if settings.jacobian == "differences":
            r0 = last["r"] if np.array_equal(last.get("x"), x) else windows.residual(x)
            return _differences(windows.residual, x, r0)
        J, n = windows.jacobian(x)
        fallbacks[0] += n
        return J

    try:
        if saved.state is None:
            x0 = np.zeros(len(names))
            keep(x0, windows.residual(x0))  # the nominal robot's error, for the report
        else:
            x0 = np.array(saved.state["x"], float)
            if progress:
                print(f"calibrate {nominal.name}: resumed from its checkpoint after "
                      f"{earlier['evaluations']} evaluations", flush=True)
        # tight tolerances: along a valley of two parameters that trade off (Young's modulus
        # and the offsets of the paper's quasi-static rod) the default ones stop short of the
        # minimum
        fit = least_squares(residual, x0, jac=jacobian, method="trf",
                            max_nfev=max(1, settings.max_evaluations - calls[0]),
                            ftol=1e-12, xtol=1e-12, gtol=1e-12)
    finally:
        windows.close()
    J, r = fit.jac, fit.fun
    dof = max(r.size - len(names), 1)
    sigma2 = 2.0 * fit.cost / dof
    JtJ = J.T @ J
    with np.errstate(divide="ignore", invalid="ignore"):
        cov = sigma2 * np.linalg.pinv(JtJ, rcond=1e-12)
    std_x = np.sqrt(np.clip(np.diag(cov), 0, None))
    robot = _robot(nominal, names, fit.x)
    values = _values(robot, names)
    scale = np.array([{"tendon": 1e-3, "tip": 1.0}.get(kind, v) for (_, _, kind), v in
                      zip(names, values, strict=True)])
    # d value / d x: the value (log factors), 1 mm (offsets) or 1 N (tip force)
    std = std_x * scale
    unidentifiable = _unidentifiable(names, J, std, std_x)
    held = None
    if settings.held_out:
        held = (rms_mm(_residual(nominal, points[test], tensions[test], *args)),
                rms_mm(_residual(robot, points[test], tensions[test], *args)))
    if topology(robot) != topology(nominal):  # parameters only: the compiled code is shared
        raise RuntimeError("the calibration changed the robot's topology")
    return Calibration(
        robot=replace(robot, name=f"{nominal.name}_calibrated"), names=[n for n, _, _ in names],
        nominal=base, values=values, std=std, unidentifiable=unidentifiable,
        train_rms_mm=(saved.state["nominal_rms_mm"], rms_mm(r)), held_out_rms_mm=held,
        status=str(fit.message),
        evaluations=calls[0], seconds=earlier["seconds"] + time.perf_counter() - t0,
        settings=settings, jacobian_evaluations=jacobians[0],
        difference_fallbacks=fallbacks[0], resumed_after=earlier["evaluations"])
