"""The estimator protocol: what a model-predictive controller asks of its state estimator."""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = ["Estimator"]


class Estimator(Protocol):
    """What a model-predictive controller asks of its state estimator."""

    needs_linearization: bool
    """Whether :meth:`start` needs the model linearized at the target."""
    disturbance: np.ndarray | None
    """The output disturbance d (3P,), added to every predicted point; None before the first
    :meth:`correct`."""

    def start(self, prediction, linearization=None) -> None:
        """A new run: forget everything (``linearization``: a
        :class:`~rodocp.control.terminal.LinearizedStep` of the prediction model at the
        target, when :attr:`needs_linearization`)."""

    def correct(self, measured: np.ndarray, model_points: np.ndarray) -> None:
        """Update the estimate with the measured points and the model's, flattened (3P,)."""

    def apply(self, prediction) -> None:
        """Add the pending state correction to the prediction model's state (before its next
        step)."""
