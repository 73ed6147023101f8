"""The tracking layer: a velocity filter, the camera mount, gyro heading and dead reckoning over a frame stream.

Pure maths (numpy only, no files): :class:`Tracker` turns frames and yaw
rates into :class:`TrackRow` s; ``mmbvel track`` does the reading and
writing. The paper integrates the MMB velocity with a MEMS gyro in Sec.
V-E-4; the filter's process noise follows its vehicle-dynamics bounds (Sec.
III-B, eqs. 28-29).
"""

from ._deadreckon import DeadReckoner, Mount, integrate_heading
from ._gyro import GyroGap, GyroInterpolator, find_gyro_gaps
from ._kalman import CHI2_2DOF_999, FilterStep, VelocityFilter, kf_predict, kf_update
from ._tracker import ExposureCorrector, Tracker, TrackRow

__all__ = [
    "CHI2_2DOF_999",
    "DeadReckoner",
    "ExposureCorrector",
    "FilterStep",
    "GyroGap",
    "GyroInterpolator",
    "Mount",
    "TrackRow",
    "Tracker",
    "VelocityFilter",
    "find_gyro_gaps",
    "integrate_heading",
    "kf_predict",
    "kf_update",
]
