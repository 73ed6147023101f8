"""The estimator: velocity from the ridge lines of a frame's power spectrum (paper Sec. III)."""

from ._estimator import DEFAULT_METHOD, METHODS, Estimator, estimate
from ._result import EstimateResult

__all__ = ["DEFAULT_METHOD", "METHODS", "Estimator", "EstimateResult", "estimate"]
