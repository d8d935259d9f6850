"""rodocp: modeling and optimal control of tendon-driven continuum robots."""

import os as _os

import numpy as _np  # noqa: F401  (BLAS must be loaded for the thread limit below to apply)
import scipy.linalg as _linalg  # noqa: F401
from threadpoolctl import threadpool_limits as _threadpool_limits

# rodocp's dense matrices are small (Newton on 10²-sized systems): multi-threaded BLAS only
# contends. Measured on 2 busy cores, a 78 × 78 LU solve took 10 ms with OpenBLAS's default
# threads and 0.5 ms with one. RODOCP_BLAS_THREADS overrides (0: leave BLAS alone).
_threads = int(_os.environ.get("RODOCP_BLAS_THREADS", "1"))
if _threads > 0:
    _threadpool_limits(_threads, user_api="blas")

from rodocp.robot import (
    Material,
    Robot,
    RobotDefinitionError,
    Segment,
    Tendon,
    available_models,
    load_robot,
)
from rodocp.rod.statics import StaticsError, StaticsSolver, solve_statics
from rodocp.shape import Shape
from rodocp.sim import SimulationError, Simulator

__version__ = "0.1.0"

__all__ = [
    "Material",
    "Robot",
    "RobotDefinitionError",
    "Segment",
    "Shape",
    "SimulationError",
    "Simulator",
    "StaticsError",
    "StaticsSolver",
    "Tendon",
    "available_models",
    "load_robot",
    "solve_statics",
]
