"""A saved strain model of either kind, loaded by what its file holds."""

from __future__ import annotations

from pathlib import Path

from rodocp.learned.mechanics import MechanicalStrainModel
from rodocp.learned.model import StrainModel, saved_kind

__all__ = ["load_strain_model"]


def load_strain_model(path: str | Path) -> StrainModel | MechanicalStrainModel:
    """The strain model saved in ``path``: a :class:`~rodocp.learned.model.StrainModel` or a
    :class:`~rodocp.learned.mechanics.MechanicalStrainModel`
    (:func:`~rodocp.learned.model.saved_kind`)."""
    if saved_kind(path) == "strain":
        return StrainModel.load(path)
    return MechanicalStrainModel.load(path)
