"""Shape control: targets, Koopman linear MPC and the closed-loop runner."""

from rodocp.control.closed_loop import ClosedLoopResult, Controller, run_closed_loop
from rodocp.control.curves import CurveTarget, curve_target, letter, load_curve
from rodocp.control.feedforward import TargetTensions
from rodocp.control.linear_mpc import ControlStep, LinearMPC, q_weights
from rodocp.control.nmpc import NonlinearMPC
from rodocp.control.quasi_static import QuasiStaticController, inverse_statics
from rodocp.control.rti import RealTimeNMPC
from rodocp.control.rti_parallel import ParallelRTI
from rodocp.control.targets import (
    Measurement,
    Target,
    random_target,
    shape_mse,
    target_from_shape,
)

__all__ = [
    "ClosedLoopResult", "ControlStep", "Controller", "CurveTarget", "LinearMPC", "Measurement",
    "NonlinearMPC", "ParallelRTI", "RealTimeNMPC", "curve_target", "letter", "load_curve",
    "QuasiStaticController", "Target", "TargetTensions", "inverse_statics", "q_weights",
    "random_target", "run_closed_loop", "shape_mse", "target_from_shape",
]
