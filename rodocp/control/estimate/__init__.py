"""State estimation for the model-predictive controllers on a simulated model (the rod's, or a
learned one): what the prediction starts from at every re-plan.

An estimator sits beside the controller (as do-mpc's ``estimator`` beside its ``controller``).
The controller runs its model alongside the plant on the inputs it applied; at every re-plan
the estimator

* ``correct(measured, model_points)``: compares the measured points with the model's and
  updates its output disturbance d (added to every predicted point) and, for a state
  estimator, a correction of the model's state;
* ``apply(prediction)``: adds that correction to the model's state before the model's next
  step (the preparation of the next re-plan: the QP being solved used the state before it).

:class:`OutputOffset` is the NMPC's estimate since the beginning: no state correction, d the
filtered difference. :class:`ModalKalman` also corrects the model's slowest modes, with the
steady-state Kalman gain of the model linearized at the target.

The Koopman MPC measures its (lifted) state, and estimates what its linear model gets wrong
(:mod:`rodocp.control.estimate.lifted`): :class:`InputDisturbanceObserver`, a constant input
disturbance, and :class:`IntegralAction`, the reference moved against the remaining error.
A learned strain model's state is measured too (:class:`MeasuredStrains`: every frame's
strains fitted by the kinematics).
"""

from rodocp.control.estimate.base import Estimator
from rodocp.control.estimate.lifted import InputDisturbanceObserver, IntegralAction
from rodocp.control.estimate.measured_strains import MeasuredStrains
from rodocp.control.estimate.modal_kalman import ModalKalman
from rodocp.control.estimate.output_offset import OutputOffset

__all__ = ["ESTIMATORS", "Estimator", "InputDisturbanceObserver", "IntegralAction",
           "MeasuredStrains", "ModalKalman", "OutputOffset", "make_estimator"]

ESTIMATORS = {"offset": OutputOffset, "modal-kalman": ModalKalman}
"""The estimators by name."""


def make_estimator(name: str, **options) -> Estimator:
    """The estimator called ``name`` (a key of :data:`ESTIMATORS`) with its options."""
    if name not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {', '.join(map(repr, ESTIMATORS))}, "
                         f"got {name!r}")
    return ESTIMATORS[name](**options)
