"""The real-time iteration with its preparation on a second core (issue #29, item 2).

:class:`ParallelRTI` is a :class:`~rodocp.control.rti.RealTimeNMPC` whose preparation phase
(advance the prediction model with the input just applied, roll it out along the shifted plan,
take the sensitivities and condense the QP) runs in a worker process. As soon as the control
thread has chosen an input it sends it, with the shifted plan, to the worker, which prepares
the next re-plan while the input is applied and the plant steps. At the next re-plan the
control thread only collects the prepared QP, updates the output disturbance from the
measurement, and solves the QP: the feedback.

The worker does exactly what the serial RTI does between two feedbacks, in the same order and
on the same data, so the closed loop's inputs are the serial RTI's (tested to 1e-12). What
changes is the wall time: the control thread's time per re-plan is the feedback plus any wait
for a preparation that is not ready when the measurement arrives. Such a re-plan is counted in
``late`` (the control thread then waits for it: the results stay deterministic).
"""

from __future__ import annotations

import multiprocessing as mp
import time

import numpy as np

from rodocp.control.linear_mpc import ControlStep
from rodocp.control.rti import Prepared, RealTimeNMPC
from rodocp.control.targets import Measurement, Target

__all__ = ["ParallelRTI"]


def _serve(conn, robot, kwargs: dict) -> None:
    """The worker: a RealTimeNMPC whose preparation phase is all it runs."""
    rti = RealTimeNMPC(robot, **kwargs)
    conn.send("ready")
    while True:
        message = conn.recv()
        kind = message[0]
        if kind == "stop":
            return
        t0 = time.perf_counter()
        if kind == "reset":
            rti.reset(*message[1:])
        else:  # "next": the input chosen at the last re-plan, and the shifted plan
            rti.u_prev, rti._V0 = message[1], message[2]
            rti._advance_model()
        prepared = rti.prepare(rti.prediction.sim.save_state(), rti.u_prev, rti._V0)
        qp = None if prepared is None else (prepared.H, prepared.g0, prepared.G)
        conn.send((qp, rti.prediction.points(), time.perf_counter() - t0,
                   (rti.model_resets, rti.model_stalls),
                   rti.refreshed[-1] if rti.refreshed else True))


class ParallelRTI(RealTimeNMPC):
    """Real-time iteration NMPC with the preparation in a worker process.

    Takes the parameters of :class:`~rodocp.control.rti.RealTimeNMPC`. The worker starts with
    the controller and stops with :meth:`close` (or at exit).

    Attributes
    ----------
    late : int
        Re-plans whose preparation was not ready when the measurement arrived.
    wait_seconds : list of float
        How long the control thread waited for the preparation at each re-plan.
    """

    def __init__(self, robot, **kwargs):
        if kwargs.get("iterations", 1) != 1:
            raise ValueError("the parallel RTI solves one QP per re-plan: iterations must be 1")
        if kwargs.get("estimator", "offset") != "offset":
            raise ValueError("the parallel RTI's model runs in its worker: only the output "
                             "offset estimates there (estimator='offset')")
        super().__init__(robot, **kwargs)
        context = mp.get_context("spawn")
        self._conn, child = context.Pipe()
        self._worker = context.Process(target=_serve, args=(child, robot, kwargs), daemon=True)
        self._worker.start()
        child.close()
        if self._conn.recv() != "ready":  # its model is built (compiled code loaded)
            raise RuntimeError("the RTI's preparation worker did not start")
        self._pending = False
        self.late = 0
        self.wait_seconds: list[float] = []

    def close(self) -> None:
        """Stop the worker process."""
        if self._worker is not None and self._worker.is_alive():
            self._conn.send(("stop",))
            self._worker.join(timeout=10)
        self._worker = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 (interpreter shutdown)
            pass

    def reset(self, measurement: Measurement, target: Target,
              tensions: np.ndarray | None = None) -> None:
        """Start a run here and in the worker, which prepares the first re-plan at once."""
        super().reset(measurement, target, tensions)
        if self._worker is None:
            raise RuntimeError("the controller was closed")
        if self._pending:  # the last run's final preparation: not needed any more
            self._conn.recv()
        self._conn.send(("reset", measurement, target, tensions))
        self._pending = True
        self.late = 0
        self.wait_seconds = []

    def control(self, measurement: Measurement) -> ControlStep:
        """Feedback with the worker's preparation; then the worker prepares the next re-plan
        while the input is applied."""
        t0 = time.perf_counter()
        if self.reference is None:
            raise RuntimeError("call reset(measurement, target) before control()")
        k, self._calls = self._calls, self._calls + 1
        if k % self.substeps:
            return ControlStep(self.u_prev.copy(), time.perf_counter() - t0, True, "hold")
        if not self._conn.poll():
            self.late += 1
        qp, points, preparation, (self.model_resets, self.model_stalls), refreshed = \
            self._conn.recv()
        self._pending = False
        waited = time.perf_counter() - t0
        self._update_disturbance(measurement, points)
        if qp is None:
            V, ok, status = self.u_prev.copy(), False, "model failed"
        else:
            H, g0, G = qp
            prepared = Prepared(None, None, None, H, g0, G)
            Hqp, g = self.qp_data(prepared, self.disturbance - self.reference)
            V, ok, status = self.feedback(Hqp, g, self.u_prev)
        u = self._accept(V, ok)
        self._conn.send(("next", self.u_prev, self._V0))
        self._pending = True
        seconds = time.perf_counter() - t0
        self.preparation_seconds.append(preparation)
        self.feedback_seconds.append(seconds)
        self.wait_seconds.append(waited)
        self.refreshed.append(refreshed)
        self.solve_seconds.append(seconds)
        return ControlStep(u, seconds, ok, status, preparation_seconds=preparation,
                           feedback_seconds=seconds)
