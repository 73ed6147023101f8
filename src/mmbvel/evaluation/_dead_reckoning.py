"""Dead-reckoning baselines: the wheel encoder with the gyro, and a camera point's velocity moved to the CG.

The integration itself is :func:`mmbvel.kinematics.dead_reckon` (re-exported
by :mod:`mmbvel.evaluation` with :class:`~mmbvel.kinematics.Trajectory` and
:func:`~mmbvel.kinematics.heading_from_gyro`). Conventions: world X, Y in
metres, heading counter-clockwise from +X; body frame x forward, y left; u
forward and v leftward velocity (m/s).
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics import Trajectory, cg_velocity, dead_reckon

__all__ = ["encoder_baseline", "camera_to_cg"]


def encoder_baseline(encoder, gyro, *, x0: float = 0.0, y0: float = 0.0, heading0: float = 0.0) -> Trajectory:
    """The wheel-encoder dead-reckoning baseline: wheel speed forward, no lateral velocity, the same gyro.

    Parameters
    ----------
    encoder : mapping
        ``encoder["t"]`` (s) and ``encoder["speed"]`` (m/s), e.g. from
        :func:`mmbvel.io.read_encoder`.
    gyro : mapping
        ``gyro["t"]`` (s) and ``gyro["yaw_rate"]`` (rad/s), e.g. from
        :func:`mmbvel.io.read_gyro`.
    x0, y0, heading0 : float, optional
        The pose at the first encoder time.

    Returns
    -------
    Trajectory
        The path at the encoder's times (:func:`mmbvel.kinematics.dead_reckon`).

    Notes
    -----
    What the paper's "Encoder" row of Table VI does: it cannot see side slip,
    so a drifting vehicle's path bends less than the truth.
    """
    t = np.asarray(encoder["t"], dtype=float)
    speed = np.asarray(encoder["speed"], dtype=float)
    return dead_reckon(t, speed, np.zeros_like(speed), gyro["t"], gyro["yaw_rate"], x0, y0, heading0)


def camera_to_cg(u_cam, v_cam, yaw_rate, offset) -> tuple[np.ndarray, np.ndarray]:
    """Velocity of the centre of gravity from the velocity of a body point (the camera) and the yaw rate.

    Parameters
    ----------
    u_cam, v_cam : array_like
        Forward and leftward velocity of the camera point (m/s).
    yaw_rate : array_like or float
        Yaw rate (rad/s, counter-clockwise positive).
    offset : (float, float)
        The camera's position relative to the centre of gravity in the body
        frame (m, x forward, y left).

    Returns
    -------
    (ndarray, ndarray)
        ``(u_cg, v_cg)``.

    Notes
    -----
    Rigid body: ``v_cam = v_cg + omega x r``, with ``omega x r = (-r_z ry, r_z rx)``
    for a yaw rate r_z, so ``u_cg = u_cam + r_z ry`` and ``v_cg = v_cam - r_z rx``
    (:func:`mmbvel.kinematics.cg_velocity`, eq. (8)).
    """
    offset = (float(offset[0]), float(offset[1]))
    if not all(math.isfinite(c) for c in offset):
        raise ValueError(f"offset must be two finite numbers (forward, left) in metres, got {offset!r}")
    u, v = cg_velocity(np.asarray(u_cam, dtype=float), np.asarray(v_cam, dtype=float),
                       np.asarray(yaw_rate, dtype=float), offset)
    return np.asarray(u, dtype=float), np.asarray(v, dtype=float)
