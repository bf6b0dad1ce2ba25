"""Fitting the model's parameters to a recorded run (docs/fit.md): `fit` and what it returns."""

from .record import FitInputError
from .result import FitError, FitResult
from .solve import fit

__all__ = ["FitError", "FitInputError", "FitResult", "fit"]
