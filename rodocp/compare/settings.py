"""The fixed settings of a comparison's data and learned models.

The data every true robot gives (:data:`DATA_TRAJECTORIES` ramp-and-hold trajectories of
:data:`DATA_STEPS` steps), the learned strain model's fit and its closed-loop re-collection.
The controllers' settings are in :mod:`rodocp.compare.controllers`.
"""

from __future__ import annotations

__all__ = ["DATA_TRAJECTORIES", "DATA_STEPS", "KOOPMAN_MODEL_SETTINGS", "STRAIN_MODEL_SETTINGS",
           "RECOLLECTION_SETTINGS", "CALIBRATION_SETTINGS", "MECHANICAL_MODEL_SETTINGS"]

DATA_TRAJECTORIES = 160
"""Ramp-and-hold trajectories collected from each true robot for its Koopman model (the
paper used 480)."""
DATA_STEPS = 250
"""Steps of 10 ms per trajectory."""

KOOPMAN_MODEL_SETTINGS = {"lifting": {"projection": True, "delays": 2, "input": "delta"},
                          "alpha": 0.0, "validation_fraction": 0.0}
"""The true robots' Koopman model (:class:`rodocp.koopman.model.KoopmanModel`): the paper's
projected Δu lifting with 2 delays at the comparison's points per segment, least squares
(no L1 term), fitted on all the data."""
RECOLLECTION_SETTINGS = {"iterations": 4, "loops": 30, "steps": DATA_STEPS}
"""The closed-loop re-collection of ``kind="strain-dagger"``: 4 rounds of 30 closed loops of
the data's length. Chosen on a prototype on the exact 2-segment robot (the median final RMS of 6
targets went from 137 mm to 26–29 mm in 4–5 rounds, then stayed); in the realistic scenario
(20 targets) it took the 2-segment median from 105 to 60 mm and the 1-segment one from 0.93 to
0.74 mm."""
STRAIN_MODEL_SETTINGS = {"modes": 3, "delays": (8, 8), "ridge": 1e-6}
"""The learned strain model (:class:`rodocp.learned.model.StrainModel`): 3 Legendre coefficients
per curvature direction and segment, 8 strain and 8 input lags at the data's 10 ms step. On
the 1-segment robot (60 trajectories, held-out) 8 lags cut the 10-step open-loop error from
5.9 mm (2 lags) to 2.6 mm, and the closed loop's residual oscillation with them."""

MECHANICAL_MODEL_SETTINGS = {"modes": 3, "smoothing": 9, "structure": "diagonal",
                             "ridge": 1e-6}
"""The mechanical strain model (:class:`rodocp.learned.mechanics.MechanicalStrainModel`): 3
Legendre modes, strains smoothed over 9 frames, each strain's own damping (≥ 0) and stiffness.
Chosen on the 2-segment robot's data and tuning targets (``studies/mechanical_strain.py``)."""


def _calibration_settings():
    from rodocp.calibrate import CalibrationSettings

    return CalibrationSettings(trajectories=20, held_out=5, steps=100)


CALIBRATION_SETTINGS = _calibration_settings()
"""The calibration of ``nmpc-calibrated`` (:func:`rodocp.calibrate.calibrate`): every
parameter, on the first 100 steps of 20 of the true robot's trajectories, 5 held out. On true
robot 0 of the 1-segment robot (full physics, 0.5 mm noise) it recovered Young's modulus to
0.002 %, the offsets to 0.003 mm."""
