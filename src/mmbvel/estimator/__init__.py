"""The estimator: velocity from the ridge lines of a frame's power spectrum (paper Sec. III)."""

from ._calibrate import DEFAULT_SHARES, TurnShareCalibration, calibrate_turn_share
from ._estimator import DEFAULT_METHOD, METHODS, Estimator, estimate
from ._result import EstimateResult, TurnCheck

__all__ = [
    "DEFAULT_METHOD",
    "DEFAULT_SHARES",
    "METHODS",
    "EstimateResult",
    "Estimator",
    "TurnCheck",
    "TurnShareCalibration",
    "calibrate_turn_share",
    "estimate",
]
