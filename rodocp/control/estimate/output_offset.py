"""The output-offset estimate: the model runs open loop beside the plant, and the filtered
difference of the measured points and the model's is added to every predicted point."""

from __future__ import annotations

import numpy as np

__all__ = ["OutputOffset"]


class OutputOffset:
    """d ← d + β (y − y_model − d), d = y − y_model at the first measurement; no state
    correction.

    Parameters
    ----------
    gain
        β in (0, 1] (1: the latest difference).
    """

    needs_linearization = False

    def __init__(self, gain: float = 1.0):
        if not 0 < gain <= 1:
            raise ValueError(f"disturbance_gain must be in (0, 1], got {gain!r}")
        self.gain = float(gain)
        self.disturbance: np.ndarray | None = None

    def start(self, prediction, linearization=None) -> None:
        self.disturbance = None

    def correct(self, measured: np.ndarray, model_points: np.ndarray) -> None:
        offset = np.asarray(measured, float).ravel() - model_points
        if self.disturbance is None:
            self.disturbance = offset
        self.disturbance = self.disturbance + self.gain * (offset - self.disturbance)

    def apply(self, prediction) -> None:
        """Nothing to apply: the model's state is never corrected."""
