"""The estimator: velocity from the ridge lines of a frame's power spectrum (paper Sec. III)."""

from ._bound import fisher_bound
from ._calibrate import DEFAULT_SHARES, TurnShareCalibration, calibrate_turn_share
from ._config import (
    CamConfig,
    EstimatorConfig,
    FitConfig,
    FrontEndConfig,
    LearnConfig,
    PhaseConfig,
    RidgeConfig,
    StreamConfig,
    TurnCheckConfig,
    config_context,
    default_config,
)
from ._estimator import Estimator, estimate
from ._learn import LearntShare
from ._methods import DEFAULT_METHOD, METHOD_REGISTRY, METHODS, Method, MethodName
from ._result import EstimateResult, TurnCheck
from ._share_profile import (
    LOCKED_SHARES,
    UNLOCKED_SHARES,
    TurnShareProfile,
    turn_share_from_frames,
)
from ._stroke import (
    TRIANGLE,
    LockedCam,
    Stroke,
    StrokeName,
    Triangle,
    UnlockedCam,
    as_stroke,
)

__all__ = [
    "DEFAULT_METHOD",
    "DEFAULT_SHARES",
    "METHODS",
    "METHOD_REGISTRY",
    "CamConfig",
    "EstimateResult",
    "Estimator",
    "EstimatorConfig",
    "FitConfig",
    "FrontEndConfig",
    "LOCKED_SHARES",
    "LearnConfig",
    "LearntShare",
    "LockedCam",
    "Method",
    "MethodName",
    "PhaseConfig",
    "RidgeConfig",
    "StreamConfig",
    "Stroke",
    "StrokeName",
    "TRIANGLE",
    "Triangle",
    "TurnCheck",
    "TurnCheckConfig",
    "TurnShareCalibration",
    "TurnShareProfile",
    "UNLOCKED_SHARES",
    "UnlockedCam",
    "as_stroke",
    "calibrate_turn_share",
    "config_context",
    "default_config",
    "estimate",
    "fisher_bound",
    "turn_share_from_frames",
]
