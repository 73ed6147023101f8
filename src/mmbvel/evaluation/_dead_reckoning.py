"""Dead reckoning: body-frame velocity and a yaw-rate gyro integrated into a planar path; the encoder baseline.

Conventions: world X, Y in metres, heading counter-clockwise from +X; body
frame x forward, y left; u forward and v leftward velocity (m/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Trajectory", "heading_from_gyro", "dead_reckon", "encoder_baseline", "camera_to_cg"]


@dataclass(frozen=True)
class Trajectory:
    """A planar path with the body-frame velocity that made it.

    Attributes
    ----------
    t : ndarray
        Times (s).
    x, y : ndarray
        World position (m).
    heading : ndarray
        Heading (rad, counter-clockwise from +X, not wrapped).
    u, v : ndarray
        The forward and leftward velocity used at each time (m/s), gaps
        filled as described in :func:`dead_reckon`.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    u: np.ndarray
    v: np.ndarray


def _as_1d(name, a, n=None):
    a = np.asarray(a, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional")
    if n is not None and a.size != n:
        raise ValueError(f"{name} has {a.size} values, t has {n}")
    return a


def heading_from_gyro(t, t_gyro, yaw_rate_gyro, heading0: float = 0.0) -> np.ndarray:
    """Heading at times ``t`` from a yaw-rate log, starting at ``heading0`` at ``t[0]``.

    The rate is taken as linear between gyro samples (the trapezoid rule at
    the gyro's own rate, integrated exactly up to each query time) and as
    constant before the first and after the last sample.

    Parameters
    ----------
    t : array_like
        Query times (s), increasing.
    t_gyro, yaw_rate_gyro : array_like
        Gyro times (s, increasing) and yaw rates (rad/s, counter-clockwise
        positive).
    heading0 : float, optional
        Heading at ``t[0]`` (rad).

    Returns
    -------
    ndarray
        Heading at each ``t`` (rad, not wrapped).

    Examples
    --------
    >>> import numpy as np
    >>> heading_from_gyro([0.0, 1.0, 2.0], [0.0, 2.0], [0.0, 2.0])
    array([0. , 0.5, 2. ])
    """
    t = _as_1d("t", t)
    tg = _as_1d("t_gyro", t_gyro)
    rg = _as_1d("yaw_rate_gyro", yaw_rate_gyro, tg.size)
    if tg.size == 0:
        raise ValueError("the gyro log is empty")
    if t.size == 0:
        return np.empty(0)
    if tg.size > 1 and np.any(np.diff(tg) <= 0):
        raise ValueError("gyro times must increase")
    ok = np.isfinite(rg)
    if not ok.any():
        raise ValueError("the gyro log has no finite yaw rate")
    tg, rg = tg[ok], rg[ok]
    # cumulative trapezoid integral at the gyro samples
    H = np.concatenate(([0.0], np.cumsum(0.5 * (rg[1:] + rg[:-1]) * np.diff(tg))))

    def integral(tau):
        tau = np.asarray(tau, dtype=float)
        out = np.empty_like(tau)
        before = tau <= tg[0]
        after = tau >= tg[-1]
        inside = ~(before | after)
        out[before] = rg[0] * (tau[before] - tg[0])
        out[after] = H[-1] + rg[-1] * (tau[after] - tg[-1])
        if inside.any():
            ti = tau[inside]
            i = np.clip(np.searchsorted(tg, ti, side="right") - 1, 0, tg.size - 2)
            s = ti - tg[i]
            dt = tg[i + 1] - tg[i]
            # exact integral of the rate interpolated linearly within [tg_i, tg_i+1]
            out[inside] = H[i] + rg[i] * s + 0.5 * (rg[i + 1] - rg[i]) / dt * s**2
        return out

    Ht = integral(t)
    return float(heading0) + Ht - Ht[0]


def _fill_gaps(t, a):
    """Non-finite samples replaced by linear interpolation between finite ones (held at the ends)."""
    ok = np.isfinite(a)
    if ok.all():
        return a
    if not ok.any():
        raise ValueError("no finite velocity sample to integrate")
    return np.interp(t, t[ok], a[ok])


def dead_reckon(t, u, v, t_gyro, yaw_rate_gyro, x0: float = 0.0, y0: float = 0.0, heading0: float = 0.0) -> Trajectory:
    """Integrate body-frame velocity and a gyro's yaw rate into a world path.

    The heading comes from the gyro (:func:`heading_from_gyro`, trapezoid
    rule), the velocity is rotated into the world at each sample and the
    world velocity is integrated with the trapezoid rule: the same chain as
    the tracker's odometry.

    Parameters
    ----------
    t : array_like
        Sample times (s), increasing.
    u, v : array_like
        Forward and leftward velocity at ``t`` (m/s). NaN samples (invalid
        frames) are bridged by linear interpolation between the neighbouring
        valid ones and held at the ends.
    t_gyro, yaw_rate_gyro : array_like
        The gyro log (s, rad/s counter-clockwise positive).
    x0, y0, heading0 : float, optional
        The pose at ``t[0]`` (m, m, rad).

    Returns
    -------
    Trajectory
        Position and heading at every ``t``, with the gap-filled velocity.

    Raises
    ------
    ValueError
        If the arrays differ in length, the times do not increase, or no
        velocity sample is finite.

    Notes
    -----
    With heading psi_k, the world velocity is
    ``(X', Y') = (u cos psi - v sin psi, u sin psi + v cos psi)`` and
    ``X_k = X_{k-1} + (X'_{k-1} + X'_k) (t_k - t_{k-1}) / 2``.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 2 * np.pi, 2001)
    >>> tr = dead_reckon(t, np.ones_like(t), np.zeros_like(t), t, np.ones_like(t))
    >>> bool(abs(tr.x[-1]) < 1e-4 and abs(tr.y[-1]) < 1e-4)
    True
    """
    t = _as_1d("t", t)
    n = t.size
    u = _as_1d("u", u, n)
    v = _as_1d("v", v, n)
    if n == 0:
        e = np.empty(0)
        return Trajectory(e, e, e, e, e, e)
    if n > 1 and np.any(np.diff(t) <= 0):
        raise ValueError("times must increase")
    u = _fill_gaps(t, u)
    v = _fill_gaps(t, v)
    psi = heading_from_gyro(t, t_gyro, yaw_rate_gyro, heading0)
    c, s = np.cos(psi), np.sin(psi)
    vx = u * c - v * s
    vy = u * s + v * c
    dt = np.diff(t)
    x = float(x0) + np.concatenate(([0.0], np.cumsum(0.5 * (vx[1:] + vx[:-1]) * dt)))
    y = float(y0) + np.concatenate(([0.0], np.cumsum(0.5 * (vy[1:] + vy[:-1]) * dt)))
    return Trajectory(t, x, y, psi, u, v)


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
        The path at the encoder's times.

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
    for a yaw rate r_z, so ``u_cg = u_cam + r_z ry`` and ``v_cg = v_cam - r_z rx``.
    """
    from ..tracking import Mount  # the tracker's lever-arm term, so both use one formula

    u, v = Mount(offset=(float(offset[0]), float(offset[1]))).apply(
        np.asarray(u_cam, dtype=float), np.asarray(v_cam, dtype=float), np.asarray(yaw_rate, dtype=float))
    return np.asarray(u, dtype=float), np.asarray(v, dtype=float)
