"""The tracking layer: a velocity filter, the camera mount, gyro heading and dead reckoning over a frame stream.

Pure maths (numpy, and OpenCV's integer arithmetic for the fault checks of
8-bit frames; no files): :class:`Tracker` turns frames and yaw rates into
:class:`TrackRow` s, :func:`track_frames` runs it over a stream,
:func:`run_track` hands each frame to the outputs a caller gives; ``mmbvel
track`` does the reading and writing. The kinematics (heading, dead
reckoning, lever arm, gyro bias) are :mod:`mmbvel.kinematics`'s, re-exported
here. The paper integrates the MMB velocity with a MEMS gyro in Sec.
V-E-4; the filter's process noise follows its vehicle-dynamics bounds (Sec.
III-B, eqs. 28-29).
"""

from ..kinematics import (
    Trajectory,
    body_to_world,
    camera_position,
    camera_velocity,
    cg_velocity,
    cumulative_trapezoid,
    dead_reckon,
    heading_from_gyro,
    integrate_heading,
    integrate_motion,
    integrate_path,
    interpolate_gaps,
    lever_arm_velocity,
    stationary_gyro_bias,
    unbiased_yaw_rate,
    trapezoid_step,
)
from ._deadreckon import DeadReckoner, Mount
from ._faults import (
    GYRO_RATE_LIMIT,
    FrameInspection,
    GyroCleaning,
    OcclusionCheck,
    RepeatedFrameCheck,
    TimestampCheck,
    TimingFault,
    bridged_yaw_rate_sigma,
    clean_gyro,
    frame_change,
    inspect_frame,
    noise_sigma,
    sharp_edge_counts,
)
from ._gyro import GyroGap, GyroInterpolator, find_gyro_gaps
from ._kalman import (CHI2_2DOF_999, FILTER_MODELS, FilterStep, VelocityFilter, kf_predict, kf_update,
                      singer_transition, velocity_update)
from ._posecov import PoseCovariance, PoseNoise
from ._remote import EstimatorProcess, EstimatorProcessError, estimator_process_available
from ._standstill import StandstillDetector
from ._stream import TrackedFrame, inspect_ahead, run_track, track_frames
from ._tracker import Estimated, ExposureCorrector, Tracker, TrackRow

__all__ = [
    "CHI2_2DOF_999",
    "GYRO_RATE_LIMIT",
    "FrameInspection",
    "GyroCleaning",
    "OcclusionCheck",
    "RepeatedFrameCheck",
    "TimestampCheck",
    "TimingFault",
    "bridged_yaw_rate_sigma",
    "clean_gyro",
    "frame_change",
    "inspect_frame",
    "noise_sigma",
    "sharp_edge_counts",
    "DeadReckoner",
    "Estimated",
    "EstimatorProcess",
    "EstimatorProcessError",
    "ExposureCorrector",
    "FilterStep",
    "GyroGap",
    "GyroInterpolator",
    "Mount",
    "TrackRow",
    "TrackedFrame",
    "Tracker",
    "Trajectory",
    "VelocityFilter",
    "PoseCovariance",
    "PoseNoise",
    "StandstillDetector",
    "FILTER_MODELS",
    "singer_transition",
    "velocity_update",
    "body_to_world",
    "camera_position",
    "camera_velocity",
    "cg_velocity",
    "cumulative_trapezoid",
    "dead_reckon",
    "estimator_process_available",
    "find_gyro_gaps",
    "heading_from_gyro",
    "inspect_ahead",
    "integrate_heading",
    "integrate_motion",
    "integrate_path",
    "interpolate_gaps",
    "kf_predict",
    "kf_update",
    "lever_arm_velocity",
    "run_track",
    "stationary_gyro_bias",
    "track_frames",
    "unbiased_yaw_rate",
    "trapezoid_step",
]
