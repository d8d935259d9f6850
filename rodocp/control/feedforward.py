"""Open-loop baseline: apply the target's own static tensions from the first step.

No feedback and no model: the robot is released towards the target's equilibrium and moves
with its own dynamics. For a target made by known tensions this is what a perfect static map
gives, so its error over time shows how fast the rod itself settles (the paper's robots are
lightly damped and, with several segments, slow).
"""

from __future__ import annotations

import numpy as np

from rodocp.control.linear_mpc import ControlStep
from rodocp.control.targets import Measurement, Target

__all__ = ["TargetTensions"]


class TargetTensions:
    """Controller that holds the target's tensions (a step at the first call).

    Parameters
    ----------
    num_inputs
        Number of tendons m.
    tensions
        Hold these instead of the target's own (e.g. a nominal model's inverse statics of the
        target: the open loop of a robot that differs from its model).
    """

    def __init__(self, num_inputs: int, tensions: np.ndarray | None = None):
        if int(num_inputs) < 1:
            raise ValueError(f"num_inputs must be >= 1, got {num_inputs!r}")
        self.num_inputs = int(num_inputs)
        self.fixed = None if tensions is None else np.asarray(tensions, dtype=float).copy()
        if self.fixed is not None and self.fixed.shape != (self.num_inputs,):
            raise ValueError(f"tensions has shape {self.fixed.shape}, expected "
                             f"({self.num_inputs},)")
        self._tensions: np.ndarray | None = None

    def reset(self, measurement: Measurement, target: Target,
              tensions: np.ndarray | None = None) -> None:
        """Start a run towards ``target``, whose tensions must be known (unless fixed)."""
        if self.fixed is not None:
            self._tensions = self.fixed.copy()
            return
        if target.tensions is None:
            raise ValueError("TargetTensions needs a target made by known tensions "
                             "(for a drawn curve, use inverse_statics first)")
        u = np.asarray(target.tensions, dtype=float)
        if u.shape != (self.num_inputs,):
            raise ValueError(f"target has {u.size} tensions, the controller {self.num_inputs}")
        self._tensions = u.copy()

    def control(self, measurement: Measurement) -> ControlStep:
        """The target's tensions."""
        if self._tensions is None:
            raise RuntimeError("call reset(measurement, target) before control()")
        return ControlStep(self._tensions.copy(), 0.0, True, "open loop")
