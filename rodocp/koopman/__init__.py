"""Koopman identification: lifting (projection, delays, input choice), LS/LASSO fits, models."""

from rodocp.koopman.fit import fit_koopman, lasso_rows, least_squares_rows
from rodocp.koopman.lifting import Lifting
from rodocp.koopman.model import KoopmanModel

__all__ = ["KoopmanModel", "Lifting", "fit_koopman", "lasso_rows", "least_squares_rows"]
