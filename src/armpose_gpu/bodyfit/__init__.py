"""Fitting the subject's body (shoulders, link lengths, radii, head) to a few frames (DESIGN.md ``fit_body``)."""

from .fitter import SCORED_PARAMETERS, BodyFitter, FitParameter, FitReport, fit_body
from .sequence import GUIDED_STEPS, guided_sequence

__all__ = [
    "fit_body",
    "BodyFitter",
    "FitReport",
    "FitParameter",
    "SCORED_PARAMETERS",
    "guided_sequence",
    "GUIDED_STEPS",
]
