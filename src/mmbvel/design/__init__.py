"""Sensor design: what a camera, a stroke and a road will measure, and the design that measures best.

:func:`predict` renders the design's frames on the user's texture and
returns, speed by speed, the default estimator's predicted sigmas of u, v
and the slip angle, the share of valid frames, and the Cramer-Rao bound of
the estimator's model beside them (:mod:`mmbvel.design._predict`). The
recommendations (:mod:`mmbvel.design._recommend`) search the stroke speed
vc, the half-stroke, the frame size and a voice coil's schedule vc(u) with
the bound, scaled by the estimator's measured efficiency, and check their
pick on rendered frames.
"""

from ._predict import (
    METHOD_TEXT,
    DesignPrediction,
    SensorDesign,
    SpeedPrediction,
    bound_table,
    efficiency,
    predict,
    resolve_texture,
    worst_relative,
)
from ._recommend import (
    MAX_V_ANGLE_DEG,
    HalfStrokeRow,
    Recommendation,
    SizeRow,
    VcSearch,
    half_stroke_tradeoff,
    recommend,
    search_vc,
    smallest_size,
)

__all__ = [
    "METHOD_TEXT",
    "DesignPrediction",
    "SensorDesign",
    "SpeedPrediction",
    "bound_table",
    "efficiency",
    "predict",
    "resolve_texture",
    "worst_relative",
    "MAX_V_ANGLE_DEG",
    "HalfStrokeRow",
    "Recommendation",
    "SizeRow",
    "VcSearch",
    "half_stroke_tradeoff",
    "recommend",
    "search_vc",
    "smallest_size",
]
