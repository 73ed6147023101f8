"""Evaluation against ground truth: velocity and position errors, dead reckoning, the baselines (pure maths).

No files and no plots here: :mod:`mmbvel.cli.evaluate` reads the logs and
:mod:`mmbvel.plot_drive` draws the figures. Units are SI (m, s, rad, m/s);
world X, Y with heading counter-clockwise from +X; body x forward, y left.
The dead reckoning is :mod:`mmbvel.kinematics`'s (:func:`dead_reckon`,
:func:`heading_from_gyro`, :class:`Trajectory` are re-exported from it).
"""

from ..kinematics import Trajectory, dead_reckon, heading_from_gyro
from ._dead_reckoning import camera_to_cg, encoder_baseline
from ._errors import (COVERAGE_LEVELS, GAUSSIAN_ELLIPSE_2SIGMA, GAUSSIAN_MEDIAN_RATIO, SPEED_BANDS_KMH, align_start,
                      nis_consistency, pose_coverage, position_errors, sigma_coverage, truth_at, velocity_errors)
from ._phase_correlation import PhaseCorrelationVelocities, beyond_range, phase_correlation_velocities

__all__ = [
    "COVERAGE_LEVELS",
    "GAUSSIAN_ELLIPSE_2SIGMA",
    "GAUSSIAN_MEDIAN_RATIO",
    "SPEED_BANDS_KMH",
    "PhaseCorrelationVelocities",
    "Trajectory",
    "align_start",
    "beyond_range",
    "camera_to_cg",
    "dead_reckon",
    "encoder_baseline",
    "heading_from_gyro",
    "nis_consistency",
    "phase_correlation_velocities",
    "pose_coverage",
    "position_errors",
    "sigma_coverage",
    "truth_at",
    "velocity_errors",
]
