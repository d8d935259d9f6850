"""The real-time iteration on a learned strain model whose state is measured.

A lightly damped rod rings for seconds, and a model run open loop beside the plant (the state
estimate of :class:`~rodocp.control.NonlinearMPC`: the model driven by the applied inputs, plus
an output offset) drifts out of phase with it. The state of a
:class:`~rodocp.learned.model.StrainModel` is made of the latest strains and inputs, and the strains
are measured: every measured frame is fitted by the kinematics (a few warm-started
Gauss–Newton steps). :class:`StrainRTI` keeps the real-time iteration's split:

* **preparation**, before the measurement: the model advanced from the last measured state
  with the input applied since, the rollout along the shifted plan, the points' sensitivities
  to the block tensions and to the initial state, and the condensed QP;
* **feedback**, once the measurement arrives: its strains, hence the measured state x; the
  QP's gradient moves by the first-order effect of x − x_predicted (exact for the strains,
  which are linear in the state), plus the output offset of the points the strains do not
  explain; one QP.
"""

from __future__ import annotations

import numpy as np

from rodocp.control.estimate.measured_strains import MeasuredStrains
from rodocp.control.rti import Prepared, RealTimeNMPC
from rodocp.control.targets import Measurement, Target
from rodocp.learned.model import StrainModel

__all__ = ["StrainRTI"]


class StrainRTI(RealTimeNMPC):
    """:class:`~rodocp.control.RealTimeNMPC` on a learned strain model, with the model's state
    measured at every plant step.

    Parameters
    ----------
    model
        The learned model; its time step must be the plant's.
    ik_iterations
        Gauss–Newton steps of the strain fit of each measured frame (from the last frame's).
    strain_disturbance_gain
        Gain β of the offset-free estimate of a constant disturbance w of the strain update:
        w ← w + β Δw, with Δw what explains the last re-plan's prediction error of the strains
        (0: no estimate).
    solver
        The feedback QP's solver (:data:`~rodocp.control.rti.QP_SOLVERS`). Default DAQP: the
        exact solution in about 0.2 ms on two segments, where OSQP takes 4–5 ms.
    state_gain
        At every re-plan the model's state becomes its prediction plus this share of the
        measured state's difference from it (1: the measured state itself).
    **kwargs
        As :class:`~rodocp.control.RealTimeNMPC` (no robot: the model is the prediction).

    Attributes
    ----------
    prediction_errors : dict of int to list of float
        Along the closed loop's own trajectory: for h prediction steps (5, 12 and 25, the last
        the horizon), the RMS error in m between the points the model predicted at each
        re-plan for the plan it applied (with the output offset) and those measured h steps
        later (sensor noise included); :meth:`prediction_errors_mm` sums them up.
    """

    def __init__(self, model: StrainModel, *, ik_iterations: int = 3,
                 strain_disturbance_gain: float = 0.05, solver: str = "daqp",
                 state_gain: float = 1.0, **kwargs):
        if not 0 <= strain_disturbance_gain <= 1:
            raise ValueError(f"strain_disturbance_gain must be in [0, 1], got "
                             f"{strain_disturbance_gain!r}")
        if not 0 < state_gain <= 1:
            raise ValueError(f"state_gain must be in (0, 1], got {state_gain!r}")
        self.state_gain = float(state_gain)
        if kwargs.get("iterations", 1) != 1:
            raise ValueError("the strain RTI solves one QP per re-plan: iterations must be 1")
        plant_dt = kwargs.get("plant_dt", 0.01)
        if abs(model.dt - plant_dt) > 1e-12:
            raise ValueError(f"the model's step ({model.dt}) must be the plant's ({plant_dt}): "
                             f"its state holds the strains of consecutive frames")
        super().__init__(None, model=model, solver=solver, **kwargs)
        self.strain_model, self.ik_iterations = model, int(ik_iterations)
        self.strains = MeasuredStrains(model, ik_iterations)
        """The model's measured state (:class:`~rodocp.control.estimate.MeasuredStrains`)."""
        self.strain_disturbance_gain = float(strain_disturbance_gain)
        sim = self.prediction.sim
        self._explain = np.linalg.pinv(sim.C @ sim.E)  # strain error ↦ Δw

    def reset(self, measurement: Measurement, target: Target,
              tensions: np.ndarray | None = None) -> None:
        """Start a run with the plant at rest: its past strains and inputs are the current."""
        super().reset(measurement, target, tensions)
        self.prediction_errors: dict[int, list[float]] = {h: [] for h in self.CHECKED_STEPS
                                                          if h <= self.horizon}
        self._pending: list[tuple[int, int, np.ndarray]] = []  # (due step, h, points)
        self.strains.start(measurement, self.u_prev)
        self.prediction.sim.x = self.strains.state()
        self.prediction.sim.disturbance = np.zeros(self.strain_model.kinematics.nz)

    @property
    def observe_seconds(self) -> list[float]:
        """Wall time of every frame's strain fit (the re-plans' fits are in their feedback
        time)."""
        return self.strains.seconds

    @property
    def refits(self) -> int:
        """Frames whose strains were fitted again from the straight rod."""
        return self.strains.refits

    @property
    def _z(self) -> np.ndarray | None:
        return self.strains.z

    CHECKED_STEPS = (5, 12, 25)
    """Prediction steps at which the closed loop's prediction errors are recorded."""

    def prediction_errors_mm(self) -> dict[str, float]:
        """Median over the run's re-plans of the prediction error h steps ahead, mm, keyed by
        the look-ahead in seconds."""
        return {f"{h * self.dt:.2f} s": 1e3 * float(np.median(e))
                for h, e in self.prediction_errors.items() if e}

    def _check_predictions(self, measurement: Measurement) -> None:
        """Compare the predictions due at this plant step with the measurement."""
        step, y = self._calls, np.asarray(measurement.points, float).ravel()
        due = [p for p in self._pending if p[0] == step]
        self._pending = [p for p in self._pending if p[0] > step]
        for _, h, predicted in due:
            e = (y - predicted).reshape(-1, 3)
            self.prediction_errors[h].append(float(np.sqrt(np.mean(np.sum(e ** 2, axis=1)))))

    def _record_prediction(self, V: np.ndarray) -> None:
        """The model's points along the applied plan from the measured state (a rollout
        after the re-plan's timing, for :attr:`prediction_errors`)."""
        Y, _ = self.prediction.rollout(self.prediction.sim.save_state(), V, sensitivities=False)
        Y = Y.reshape(self.horizon, -1) + self.disturbance
        now = self._calls - 1
        for h in self.prediction_errors:
            self._pending.append((now + h * self.substeps, h, Y[h - 1]))

    def prepare(self, state: dict, u_prev: np.ndarray, V0: np.ndarray) -> Prepared | None:
        """The RTI's preparation, and the gradient's part per unit state error."""
        prepared = super().prepare(state, u_prev, V0)
        self._WSL_Sx = (None if prepared is None
                        else self._stored_WSL.T @ self.prediction.state_sensitivity())
        return prepared

    def _measured(self, measurement: Measurement) -> None:
        """Every plant step: the input just applied joins the state's lags, the predictions
        due now are checked, and between re-plans the frame's strains are fitted."""
        if self.reference is None:
            raise RuntimeError("call reset(measurement, target) before control()")
        if self._calls > 0:
            self.strains.applied(self.u_prev)  # the input of the step just taken
        self._check_predictions(measurement)
        if self._calls % self.substeps:
            self.strains.observe(measurement)

    def _correct(self, measurement: Measurement, predicted: dict) -> np.ndarray:
        """The measured state, the strain disturbance and the output offset of the points the
        strains do not explain; the gradient moves by the first-order effect of the measured
        state's difference from the prediction."""
        model = self.prediction.sim
        self.strains.observe(measurement)
        # the measured state, or with a gain below 1 its blend with the model's prediction: a
        # second-order model takes its velocity from two noisy frames
        model.x = predicted["x"] + self.state_gain * (self.strains.state() - predicted["x"])
        dx = model.x - predicted["x"]
        if self.strain_disturbance_gain and self._calls > 1:
            model.disturbance = model.disturbance + self.strain_disturbance_gain * (
                self._explain @ (model.C @ dx))
        self._update_disturbance(measurement)  # the points the strains do not explain
        return self._WSL_Sx @ dx if self._WSL_Sx is not None else None

    def _replanned(self, V: np.ndarray, ok: bool) -> None:
        if ok:
            self._record_prediction(V)
