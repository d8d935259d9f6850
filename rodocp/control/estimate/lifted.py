"""Offset-free estimates of the Koopman MPC (:class:`~rodocp.control.LinearMPC`), whose state is
measured: the lifted state is built from the measured points, so what is estimated is what the
linear model gets wrong.

* :class:`InputDisturbanceObserver`: a constant input disturbance d, from the model's one-step
  prediction error (the classic offset-free MPC);
* :class:`IntegralAction`: the reference moved against the remaining shape error.

Each has ``start`` (a new run), ``correct(x)`` with the measured lifted state before the solve,
and ``predict(z0, v)`` with the solve's first input after it, as the rod model's estimators
(:mod:`rodocp.control.estimate`) have ``correct`` in the feedback and ``apply`` before the
model's next step.
"""

from __future__ import annotations

import numpy as np

__all__ = ["InputDisturbanceObserver", "IntegralAction"]


def _gain(name: str, gain: float) -> float:
    if not 0 < gain <= 1:
        raise ValueError(f"{name} must be a gain in (0, 1], got {gain!r}")
    return float(gain)


class InputDisturbanceObserver:
    """d ← d + β B⁺ (x − x̂), with x̂ = A z + B (v + d) the model's prediction of the measured
    state x from the last re-plan's lifted state z and input v; d enters the prediction as a
    constant input offset.

    Parameters
    ----------
    gain
        β in (0, 1].
    """

    def __init__(self, gain: float):
        self.gain = _gain("offset_free", gain)
        self.disturbance: np.ndarray | None = None
        self._one_step: np.ndarray | None = None

    def start(self, model, num_inputs: int) -> None:
        """A new run of a controller on the Koopman ``model``: d = 0, no prediction yet."""
        self._A, self._B = model.A[:model.lifting.state_dim], model.B[:model.lifting.state_dim]
        self._b_pinv = np.linalg.pinv(self._B)
        self.disturbance = np.zeros(num_inputs)
        self._one_step = None

    def correct(self, x: np.ndarray) -> None:
        """Update d with the measured state ``x`` (its unlifted part)."""
        if self._one_step is not None:
            self.disturbance = self.disturbance + self.gain * (
                self._b_pinv @ (x - self._one_step))

    def predict(self, z0: np.ndarray, v: np.ndarray) -> None:
        """The model's prediction of the next measured state for input ``v`` from ``z0``."""
        self._one_step = self._A @ z0 + self._B @ (v + self.disturbance)


class IntegralAction:
    """r ← r + β (r° − y): the reference r moved by the shape error y − r° left, so that the
    closed loop ends at the target r° despite a model error.

    Parameters
    ----------
    gain
        β in (0, 1].
    """

    def __init__(self, gain: float):
        self.gain = _gain("integral", gain)
        self.reference: np.ndarray | None = None
        self.target: np.ndarray | None = None

    def start(self, target: np.ndarray) -> None:
        """A new run towards the points ``target`` (3P,)."""
        self.target = np.asarray(target, float).copy()
        self.reference = self.target.copy()

    def correct(self, x: np.ndarray) -> None:
        """Move the reference by the measured state ``x``'s shape error."""
        self.reference = self.reference + self.gain * (self.target - x[:self.target.size])

    def predict(self, z0: np.ndarray, v: np.ndarray) -> None:
        """Nothing to predict: the reference moves on measurements alone."""
