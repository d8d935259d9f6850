"""rodocp: modeling and optimal control of tendon-driven continuum robots."""

from rodocp import _blas  # noqa: F401  (first: limits BLAS threads)
from rodocp.robot import (
    DYNAMICS,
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
    "DYNAMICS",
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
