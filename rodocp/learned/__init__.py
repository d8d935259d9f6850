"""Data-driven models of the inertial rod beyond the linear Koopman model (issue #37).

:class:`StrainModel` learns linear dynamics of the backbone's curvatures from measured points
and predicts the points by exact kinematics; :class:`LearnedPrediction` makes it the prediction
model of :class:`~rodocp.control.NonlinearMPC` and :class:`~rodocp.control.RealTimeNMPC`.
"""

from rodocp.learned.controller import StrainRTI
from rodocp.learned.files import load_strain_model
from rodocp.learned.kinematics import StrainKinematics
from rodocp.learned.model import StrainModel, dataset_strains, saved_kind
from rodocp.learned.prediction import LearnedPrediction, LearnedSim

__all__ = ["LearnedPrediction", "LearnedSim", "StrainKinematics", "StrainModel", "StrainRTI",
           "dataset_strains", "load_strain_model", "saved_kind"]
