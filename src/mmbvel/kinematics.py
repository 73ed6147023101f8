"""Planar vehicle kinematics: heading from a yaw rate, dead reckoning, the camera's lever arm, the gyro's bias.

Every layer that turns a body-frame velocity and a yaw rate into a pose uses
this module: the drive simulator (its truth and the camera's view), the
tracker (frame by frame), the evaluation's baselines and the commands. Pure
numpy on floats or arrays; no files, no units other than the caller's.

Frames (seen from above, z up)
------------------------------
- body: x forward, y left, at the vehicle's centre of gravity (CG);
  velocity (u, v), yaw rate w counter-clockwise positive.
- world: X, Y fixed to the ground, heading psi counter-clockwise from +X.

Equations
---------
The trapezoid rule over one step of a sampled quantity a(t)::

    S_k = S_{k-1} + (a_{k-1} + a_k) (t_k - t_{k-1}) / 2                 (1)

The heading is (1) applied to the yaw rate, from psi_0 at the first time::

    psi_k = psi_{k-1} + (w_{k-1} + w_k) (t_k - t_{k-1}) / 2             (2)

Between two gyro samples the rate is linear; its exact integral from
sample i (time t_i, heading Psi_i by (2) at the samples) to tau is::

    psi(tau) = Psi_i + w_i s + (w_{i+1} - w_i) s^2 / (2 (t_{i+1} - t_i)),   s = tau - t_i   (3)

The body velocity turned into the world::

    (X', Y') = (u cos psi - v sin psi,  u sin psi + v cos psi)           (4)

and the position is (1) applied to it (dead reckoning)::

    X_k = X_{k-1} + (X'_{k-1} + X'_k) (t_k - t_{k-1}) / 2,   same for Y   (5)

A rigid body turning at w: the camera at r = (x_c, y_c) from the CG moves
with the CG's velocity plus ``w x r`` (the lever arm)::

    w x r = (-w y_c, w x_c)                                              (6)
    (u_cam, v_cam) = (u_cg, v_cg) + w x r                                (7)
    (u_cg, v_cg) = (u_cam, v_cam) - w x r                                (8)

and sits at ``P_cam = P_cg + R(psi) r`` in the world (9). A gyro that stands
still for the first S seconds reads its bias::

    b = mean{ w_j : 0 <= t_j <= S }                                      (10)

Gaps
----
The gyro: across a gap between two samples the yaw rate is linear (the best
guess without a model of the manoeuvre), outside the log it is held at the
first or last sample; a missing rate is never taken as zero, which would
straighten a turn. :func:`integrate_heading`, :func:`heading_from_gyro` and
:class:`mmbvel.tracking.GyroInterpolator` all bridge a gap so.

The velocity: an unknown body velocity (an invalid frame) is bridged, never
taken as zero, with what is known when the pose is needed. A stream
(:class:`mmbvel.tracking.DeadReckoner`, which gives each pose as its frame
comes) holds the last known body velocity, which turns with the heading, and
does not move before the first known one. A record integrated after the fact
(:func:`dead_reckon`) interpolates linearly between the known velocities on
each side of the gap (:func:`interpolate_gaps`) and holds the first and last
known ones at its ends. The two agree wherever the velocity does not change
across the gap.

References
----------
Lee, Kim and Kim (2017), Sec. V-E-4, Figs. 25-27: the MMB velocity vector
integrated with the yaw rate of a MEMS gyro.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Trajectory",
    "body_to_world",
    "body_to_world_covariance",
    "camera_position",
    "camera_velocity",
    "cg_velocity",
    "cumulative_trapezoid",
    "dead_reckon",
    "heading_from_gyro",
    "integrate_heading",
    "integrate_motion",
    "integrate_path",
    "interpolate_gaps",
    "lever_arm_velocity",
    "stationary_gyro_bias",
    "unbiased_yaw_rate",
    "trapezoid_step",
]


# --------------------------------------------------------------------------- the trapezoid rule
def trapezoid_step(a0, a1, dt):
    """The trapezoid rule over one step, eq. (1): ``(a0 + a1) dt / 2``.

    Parameters
    ----------
    a0, a1 : float or ndarray
        The quantity at the start and the end of the step.
    dt : float or ndarray
        The step's length.

    Returns
    -------
    float or ndarray

    Examples
    --------
    >>> trapezoid_step(1.0, 3.0, 0.5)
    1.0
    """
    return 0.5 * (a0 + a1) * dt


def cumulative_trapezoid(values, t) -> np.ndarray:
    """The running integral of sampled values by the trapezoid rule, eq. (1), 0 at the first sample.

    Parameters
    ----------
    values, t : array_like
        The samples and their times (or any other abscissa, such as arc
        length), one-dimensional, the same length (at least one).

    Returns
    -------
    ndarray
        ``S_k``, one per sample, ``S_0 = 0``.

    Examples
    --------
    >>> cumulative_trapezoid([0.0, 1.0, 2.0], [0.0, 1.0, 2.0]).tolist()
    [0.0, 0.5, 2.0]
    """
    a = np.asarray(values, dtype=float)
    t = np.asarray(t, dtype=float)
    return np.concatenate(([0.0], np.cumsum(trapezoid_step(a[:-1], a[1:], np.diff(t)))))


# --------------------------------------------------------------------------- heading
def integrate_heading(t, yaw_rate, t_query=None, *, heading0: float = 0.0) -> np.ndarray:
    """Heading by the trapezoid rule, eq. (2), on the rate at the query times.

    Parameters
    ----------
    t, yaw_rate : array_like
        The gyro log: increasing times (s) and yaw rates (rad/s,
        counter-clockwise positive).
    t_query : array_like, optional
        Increasing times (the frames') at which the heading is wanted; the
        log's own times by default.
    heading0 : float
        Heading at ``t_query[0]``, radians.

    Returns
    -------
    ndarray
        Heading in radians at each query time (not wrapped).

    Notes
    -----
    The yaw rate is interpolated linearly to the query times (held at the
    end values outside the log), then (2) runs over the query times:
    exactly what :class:`mmbvel.tracking.DeadReckoner` does frame by frame,
    which knows the rate at its frames only. Gaps in the log are bridged
    by the interpolation; :class:`mmbvel.tracking.GyroInterpolator` finds
    and flags them. :func:`heading_from_gyro` integrates the whole log
    instead.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 10.0, 1001)
    >>> psi = integrate_heading(t, np.full_like(t, 0.1), [0.0, 5.0, 10.0])
    >>> np.round(psi, 9).tolist()
    [0.0, 0.5, 1.0]
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(yaw_rate, dtype=float)
    tq = t if t_query is None else np.asarray(t_query, dtype=float)
    if t.ndim != 1 or t.shape != r.shape or t.size < 1:
        raise ValueError("t and yaw_rate must be 1-D arrays of the same non-zero length")
    if tq.ndim != 1 or tq.size == 0:
        return np.zeros(tq.shape) + heading0
    if np.any(np.diff(tq) < 0):
        raise ValueError("t_query must not decrease")
    rq = r if t_query is None else np.interp(tq, t, r)
    return heading0 + cumulative_trapezoid(rq, tq)


def _as_1d(name, a, n=None):
    a = np.asarray(a, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional")
    if n is not None and a.size != n:
        raise ValueError(f"{name} has {a.size} values, t has {n}")
    return a


def heading_from_gyro(t, t_gyro, yaw_rate_gyro, heading0: float = 0.0) -> np.ndarray:
    """Heading at times ``t`` from a yaw-rate log, starting at ``heading0`` at ``t[0]``, eqs. (2)-(3).

    The rate is taken as linear between gyro samples and as constant before
    the first and after the last sample, and integrated exactly up to each
    query time: eq. (2) at the gyro's own samples, eq. (3) within an
    interval. Non-finite samples are left out (a gap).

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

    Notes
    -----
    Unlike :func:`integrate_heading` this uses every gyro sample, not the
    rate at the query times only; the two differ where the rate bends
    between query times.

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
    H = cumulative_trapezoid(rg, tg)  # eq. (2) at the gyro samples
    Ht = np.empty_like(t)
    before = t <= tg[0]
    after = t >= tg[-1]
    inside = ~(before | after)
    Ht[before] = rg[0] * (t[before] - tg[0])  # the rate held outside the log
    Ht[after] = H[-1] + rg[-1] * (t[after] - tg[-1])
    if inside.any():
        ti = t[inside]
        i = np.clip(np.searchsorted(tg, ti, side="right") - 1, 0, tg.size - 2)
        s = ti - tg[i]
        dt = tg[i + 1] - tg[i]
        Ht[inside] = H[i] + rg[i] * s + 0.5 * (rg[i + 1] - rg[i]) / dt * s**2  # eq. (3)
    return float(heading0) + Ht - Ht[0]


# --------------------------------------------------------------------------- the path
def _cos_sin(heading):
    """cos and sin of a heading: floats for a float (the stream's), arrays for an array."""
    if np.ndim(heading) == 0:
        h = float(heading)
        return math.cos(h), math.sin(h)
    return np.cos(heading), np.sin(heading)


def body_to_world(u, v, heading):
    """World velocity of a body-frame velocity at a heading, eq. (4).

    Parameters
    ----------
    u, v : float or ndarray
        Forward and leftward velocity.
    heading : float or ndarray
        Heading, rad, counter-clockwise from +X.

    Returns
    -------
    vx, vy : float or ndarray
        Along world +X and +Y, in the unit of u and v.

    Examples
    --------
    >>> vx, vy = body_to_world(2.0, 0.0, math.pi / 2)
    >>> round(vx, 12), vy
    (0.0, 2.0)
    """
    c, s = _cos_sin(heading)
    return u * c - v * s, u * s + v * c


def body_to_world_covariance(var_u, var_v, cov_uv, heading):
    """The covariance of a body-frame velocity (or position error) in the world frame, ``R(psi) S R(psi)^T``.

    The rotation of :func:`body_to_world` applied to a 2 x 2 covariance
    ``S = [[var_u, cov_uv], [cov_uv, var_v]]``.

    Returns
    -------
    xx, yy, xy : float or ndarray
        The world-frame variances and covariance.

    Examples
    --------
    >>> xx, yy, xy = body_to_world_covariance(4.0, 1.0, 0.0, math.pi / 2)
    >>> round(xx, 12), round(yy, 12), round(xy, 12)
    (1.0, 4.0, 0.0)
    """
    c, s = _cos_sin(heading)
    xx = c * c * var_u - 2 * c * s * cov_uv + s * s * var_v
    yy = s * s * var_u + 2 * c * s * cov_uv + c * c * var_v
    xy = c * s * (var_u - var_v) + (c * c - s * s) * cov_uv
    return xx, yy, xy


def integrate_path(t, u, v, heading, *, x0: float = 0.0, y0: float = 0.0):
    """Dead reckoning of known body velocities at known headings, eqs. (4)-(5).

    Parameters
    ----------
    t : array_like
        Sample times (s), increasing.
    u, v : array_like
        Forward and leftward velocity at ``t`` (m/s), finite (bridge gaps
        first, see :func:`interpolate_gaps`).
    heading : array_like
        Heading at ``t`` (rad).
    x0, y0 : float
        Position at ``t[0]`` (m).

    Returns
    -------
    x, y : ndarray
        World position at every ``t``.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 1.0, 11)
    >>> x, y = integrate_path(t, np.full(11, 3.0), np.zeros(11), np.full(11, np.pi / 2), x0=1.0)
    >>> round(float(x[-1]), 9), round(float(y[-1]), 9)
    (1.0, 3.0)
    """
    t = np.asarray(t, dtype=float)
    vx, vy = body_to_world(np.asarray(u, dtype=float), np.asarray(v, dtype=float), np.asarray(heading, dtype=float))
    return float(x0) + cumulative_trapezoid(vx, t), float(y0) + cumulative_trapezoid(vy, t)


def interpolate_gaps(t, values) -> np.ndarray:
    """Non-finite samples replaced by linear interpolation between the finite ones, held at the ends.

    The after-the-fact gap policy of the module notes (a stream holds the
    last known value instead).

    Raises
    ------
    ValueError
        If no sample is finite.

    Examples
    --------
    >>> interpolate_gaps([0.0, 1.0, 2.0, 3.0], [float("nan"), 1.0, float("nan"), 3.0]).tolist()
    [1.0, 1.0, 2.0, 3.0]
    """
    t = np.asarray(t, dtype=float)
    a = np.asarray(values, dtype=float)
    ok = np.isfinite(a)
    if ok.all():
        return a
    if not ok.any():
        raise ValueError("no finite velocity sample to integrate")
    return np.interp(t, t[ok], a[ok])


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


def dead_reckon(t, u, v, t_gyro, yaw_rate_gyro, x0: float = 0.0, y0: float = 0.0, heading0: float = 0.0) -> Trajectory:
    """Integrate a record of body-frame velocity and a gyro log into a world path, eqs. (2)-(5).

    The heading comes from the whole gyro log (:func:`heading_from_gyro`),
    the velocity is turned into the world at each sample and integrated by
    the trapezoid rule (:func:`integrate_path`).

    Parameters
    ----------
    t : array_like
        Sample times (s), increasing.
    u, v : array_like
        Forward and leftward velocity at ``t`` (m/s). NaN samples (invalid
        frames) are bridged by linear interpolation between the neighbouring
        valid ones and held at the ends (:func:`interpolate_gaps`).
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
    u = interpolate_gaps(t, u)
    v = interpolate_gaps(t, v)
    psi = heading_from_gyro(t, t_gyro, yaw_rate_gyro, heading0)
    x, y = integrate_path(t, u, v, psi, x0=x0, y0=y0)
    return Trajectory(t, x, y, psi, u, v)


def integrate_motion(motion_at, times, *, step: float, knots=()):
    """Pose at ``times`` of a motion known at every time, integrated from the origin at t = 0, eqs. (2), (4), (5).

    Parameters
    ----------
    motion_at : callable
        ``motion_at(t) -> (u, v, yaw_rate)`` for an array of times (m/s,
        rad/s), e.g. :meth:`mmbvel.sim.DriveMotion.at`.
    times : array_like
        Query times, s (any order, may be negative: then integrated back).
    step : float
        Largest integration step, s.
    knots : array_like
        Times where the motion bends (its own samples), taken into the grid.

    Returns
    -------
    x, y, heading : ndarray
        World position and heading at ``times``, zero at t = 0.

    Notes
    -----
    A second-order (RK2, trapezoidal) scheme on a grid holding the uniform
    steps, the query times and the knots: heading by (2) (exact for a
    piecewise-linear yaw rate), then the world velocity (4) by (5), which
    is Heun's method with the corrected heading. Between grid points the
    pose is interpolated linearly.

    Examples
    --------
    >>> x, y, psi = integrate_motion(lambda t: (t * 0 + 1.0, t * 0, t * 0), [2.0], step=0.1)
    >>> round(float(x[0]), 12), float(y[0]), float(psi[0])
    (2.0, 0.0, 0.0)
    """
    times = np.asarray(times, dtype=float)
    if not step > 0:
        raise ValueError(f"step must be positive, got {step!r}")
    knots = np.asarray(knots, dtype=float)
    x = np.zeros_like(times)
    y = np.zeros_like(times)
    psi = np.zeros_like(times)
    for sign in (1.0, -1.0):
        sel = times * sign > 0
        if not np.any(sel):
            continue
        end = float(np.abs(times[sel]).max())
        n = math.ceil(end / step)
        grid = np.union1d(np.linspace(0.0, end, n + 1), np.abs(times[sel]))
        inner = knots[(knots * sign > 0) & (np.abs(knots) < end)]
        grid = np.union1d(grid, np.abs(inner)) * sign
        u, v, w = motion_at(grid)
        gpsi = cumulative_trapezoid(w, grid)
        gx, gy = integrate_path(grid, u, v, gpsi)
        key = np.abs(grid)
        q = np.abs(times[sel])
        x[sel] = np.interp(q, key, gx)
        y[sel] = np.interp(q, key, gy)
        psi[sel] = np.interp(q, key, gpsi)
    return x, y, psi


# --------------------------------------------------------------------------- the lever arm
def lever_arm_velocity(yaw_rate, offset):
    """Velocity of a body point relative to the CG on a turning body, ``w x r``, eq. (6).

    Parameters
    ----------
    yaw_rate : float or ndarray
        w, rad/s, counter-clockwise positive.
    offset : (float, float)
        The point from the CG in the body frame, m (forward, left).

    Returns
    -------
    du, dv : float or ndarray
        m/s, forward and left: ``(-w y_c, w x_c)``.

    Examples
    --------
    >>> lever_arm_velocity(0.5, (2.0, 0.4))
    (-0.2, 1.0)
    """
    xc, yc = offset
    return -(yaw_rate * yc), yaw_rate * xc


def camera_velocity(u, v, yaw_rate, camera_offset=(0.0, 0.0)):
    """Body-frame velocity of the camera point at ``camera_offset`` from the CG's, eq. (7).

    Parameters
    ----------
    u, v : float or array_like
        The CG's forward and leftward velocity, m/s.
    yaw_rate : float or array_like
        rad/s, counter-clockwise positive.
    camera_offset : (float, float)
        The camera from the CG, m (x_c forward, y_c left).

    Returns
    -------
    u_cam, v_cam : ndarray
        ``(u - w y_c, v + w x_c)``.

    Examples
    --------
    >>> u, v = camera_velocity(5.0, 0.2, 0.5, (1.0, 0.0))
    >>> float(u), float(v)
    (5.0, 0.7)
    """
    du, dv = lever_arm_velocity(np.asarray(yaw_rate, dtype=float), camera_offset)
    return np.asarray(u, dtype=float) + du, np.asarray(v, dtype=float) + dv


def cg_velocity(u_cam, v_cam, yaw_rate, offset, *, units_per_mps: float = 1.0):
    """Body-frame velocity of the CG from that of the camera point, eq. (8).

    Parameters
    ----------
    u_cam, v_cam : float or ndarray
        The camera point's forward and leftward velocity.
    yaw_rate : float or ndarray
        rad/s, counter-clockwise positive.
    offset : (float, float)
        The camera from the CG, m (x_c forward, y_c left).
    units_per_mps : float
        Units of the velocities in one m/s (the lever arm is in m/s); 1 for
        velocities in m/s.

    Returns
    -------
    u_cg, v_cg : float or ndarray
        ``(u_cam + w y_c, v_cam - w x_c)``, in the unit of the input.

    Examples
    --------
    >>> u, v = cg_velocity(9.9, 0.5, 0.5, (1.0, 0.2))  # the camera 1 m ahead, 0.2 m left
    >>> round(u, 12), round(v, 12)
    (10.0, 0.0)
    """
    du, dv = lever_arm_velocity(yaw_rate, offset)
    return u_cam - du * units_per_mps, v_cam - dv * units_per_mps


def camera_position(x, y, heading, offset):
    """World position of the camera point from the CG's pose, eq. (9): ``P_cg + R(psi) r``.

    Examples
    --------
    >>> px, py = camera_position(1.0, 2.0, math.pi / 2, (1.0, 0.0))
    >>> round(px, 12), round(py, 12)
    (1.0, 3.0)
    """
    xc, yc = offset
    c, s = _cos_sin(heading)
    return x + c * xc - s * yc, y + s * xc + c * yc


# --------------------------------------------------------------------------- the gyro's bias
def stationary_gyro_bias(t, yaw_rate, duration: float, *, min_samples: int = 2, start: float = 0.0) -> float:
    """The gyro's bias from a stationary start, eq. (10): its mean yaw rate for start <= t <= start + ``duration``.

    Parameters
    ----------
    t, yaw_rate : array_like
        The gyro log (s, rad/s), on the frames' clock.
    duration : float
        Seconds the vehicle stands still from t = ``start``.
    min_samples : int
        Fewest samples in that time for a bias.
    start : float
        The first frame's time (0 for a folder; a bag's first image stamp).

    Returns
    -------
    float
        The bias, rad/s: subtract it from the log.

    Raises
    ------
    ValueError
        With fewer than ``min_samples`` samples in the stationary time.

    Examples
    --------
    >>> stationary_gyro_bias([0.0, 0.5, 1.0, 1.5], [0.01, 0.03, 0.02, 0.5], 1.0)
    0.02
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(yaw_rate, dtype=float)
    still = (t >= start) & (t <= start + duration)
    if np.count_nonzero(still) < min_samples:
        raise ValueError(f"fewer than {min_samples} gyro samples in the first {duration:g} s")
    return float(np.mean(r[still]))


def unbiased_yaw_rate(t, yaw_rate, duration: float, *, start: float = 0.0) -> tuple[np.ndarray, float]:
    """The gyro log with its stationary-start bias removed, eq. (10), and that bias.

    Parameters
    ----------
    t, yaw_rate : array_like
        The gyro log (s, rad/s), on the frames' clock.
    duration : float
        Seconds the vehicle stands still from t = ``start``; 0 or less: no bias is removed.
    start : float
        The first frame's time (0 for a folder; a bag's first image stamp).

    Returns
    -------
    yaw_rate : ndarray
        ``yaw_rate - bias``.
    bias : float
        :func:`stationary_gyro_bias`, or 0.0 without a stationary start.

    Raises
    ------
    ValueError
        With fewer than 2 samples in the stationary time.

    Examples
    --------
    >>> rate, bias = unbiased_yaw_rate([0.0, 0.5, 1.0, 1.5], [0.01, 0.03, 0.02, 0.5], 1.0)
    >>> round(bias, 6), [round(float(r), 6) for r in rate]
    (0.02, [-0.01, 0.01, 0.0, 0.48])
    """
    rate = np.asarray(yaw_rate, dtype=float)
    if not duration > 0:
        return rate, 0.0
    bias = stationary_gyro_bias(t, rate, duration, start=start)
    return rate - bias, bias
