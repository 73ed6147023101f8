"""The MMB physics of the paper, Sec. II: slopes, velocities, angles and error propagation.

Every function here is pure numpy and follows the paper's symbols; equation
numbers refer to Lee, Kim and Kim (2017), "Measuring Vehicle Velocity in Real
Time Using Modulated Motion Blur of Camera Image Data", IEEE Trans. Veh.
Technol. 66(5).

Conventions (see the project's image model): u >= 0 is the longitudinal speed
of the ground relative to the sensor along +x (image columns), v the lateral
speed along +y (image rows, downward), vc > 0 the modulation (stroke) speed.
All three share one unit. The blur segments have slopes dy/dx

    m1 = (vc + v) / u,     m2 = (v - vc) / u                       (6)

and in the frequency domain each segment becomes a ridge line through the
origin, ``omega_y = gamma * omega_x`` with ``gamma = -1 / m`` (the ridge is
perpendicular to its segment). Working with gamma keeps standstill (u = 0,
vertical segments, m = +-inf) finite: gamma1 = gamma2 = 0 there.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "slopes_from_velocity",
    "velocity_from_slopes",
    "ridge_slopes_from_velocity",
    "velocity_from_ridge_slopes",
    "jacobian_velocity_wrt_ridge_slopes",
    "angles_from_slopes",
    "slopes_from_angles",
    "velocity_from_angles",
    "velocity_from_angles_approx",
    "jacobian_angles_wrt_slopes",
    "jacobian_velocity_wrt_angles",
    "jacobian_velocity_wrt_angles_exact",
    "slope_covariance",
    "angle_covariance",
    "velocity_covariance",
    "error_propagation_ratios",
    "modulation_cost",
    "optimal_modulation_speed",
    "velocity_while_v_changes",
    "velocity_while_speeding_up",
]


def slopes_from_velocity(u, v, vc):
    """Blur-segment slopes m1, m2 from the velocity (paper eq. 6).

    Parameters
    ----------
    u, v : float or array_like
        Longitudinal (>= 0) and lateral ground speed.
    vc : float or array_like
        Modulation speed (> 0), same unit as u and v.

    Returns
    -------
    m1, m2 : ndarray
        ``m1 = (vc + v) / u`` (upstroke) and ``m2 = (v - vc) / u`` (return
        stroke). Infinite at u = 0.

    Examples
    --------
    >>> slopes_from_velocity(50.0, 0.0, 25.0)
    (0.5, -0.5)
    """
    u = np.asarray(u, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        m1 = (vc + np.asarray(v, dtype=float)) / u
        m2 = (np.asarray(v, dtype=float) - vc) / u
    return _scalar(m1), _scalar(m2)


def velocity_from_slopes(m1, m2, vc):
    """Velocity (u, v) from the two blur slopes (paper eqs. 7 and 8).

    ``u = 2 vc / (m1 - m2)``, ``v = vc (m1 + m2) / (m1 - m2)``.

    Examples
    --------
    >>> velocity_from_slopes(0.5, -0.5, 25.0)
    (50.0, 0.0)
    """
    m1 = np.asarray(m1, dtype=float)
    m2 = np.asarray(m2, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = 2.0 * vc / (m1 - m2)  # eq. 7
        v = vc * (m1 + m2) / (m1 - m2)  # eq. 8
    return _scalar(u), _scalar(v)


def ridge_slopes_from_velocity(u, v, vc):
    """Frequency-domain ridge slopes gamma1, gamma2 (``omega_y = gamma omega_x``).

    ``gamma_i = -1 / m_i``, so ``gamma1 = -u / (vc + v)`` and
    ``gamma2 = u / (vc - v)``. These are the quantities the regression of
    paper eqs. 36-37 estimates.
    """
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    g1 = -u / (vc + v)
    g2 = u / (vc - v)
    return _scalar(g1), _scalar(g2)


def velocity_from_ridge_slopes(gamma1, gamma2, vc):
    """Velocity from the ridge slopes; eqs. 7-8 rewritten with ``m = -1/gamma``.

    ``u = 2 vc g1 g2 / (g1 - g2)`` and ``v = -vc (g1 + g2) / (g1 - g2)`` with
    g1 <= 0 <= g2. At standstill (g1 = g2 = 0) u is 0 and v is undefined
    (returned as nan).
    """
    g1 = np.asarray(gamma1, dtype=float)
    g2 = np.asarray(gamma2, dtype=float)
    d = g1 - g2
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(d != 0, 2.0 * vc * g1 * g2 / np.where(d != 0, d, 1.0), 0.0)
        # m1 + m2 = -(1/g1 + 1/g2) = -(g1 + g2)/(g1 g2); m1 - m2 = (g1 - g2)/(g1 g2)
        v = np.where(d != 0, -vc * (g1 + g2) / np.where(d != 0, d, 1.0), np.nan)
    return _scalar(u), _scalar(v)


def jacobian_velocity_wrt_ridge_slopes(gamma1, gamma2, vc):
    """Jacobian d(u, v) / d(gamma1, gamma2) of :func:`velocity_from_ridge_slopes`.

    Returns
    -------
    J : ndarray, shape (..., 2, 2)
        ``[[du/dg1, du/dg2], [dv/dg1, dv/dg2]]``.
    """
    g1 = np.asarray(gamma1, dtype=float)
    g2 = np.asarray(gamma2, dtype=float)
    d = g1 - g2
    with np.errstate(divide="ignore", invalid="ignore"):
        du1 = -2.0 * vc * g2**2 / d**2
        du2 = 2.0 * vc * g1**2 / d**2
        dv1 = 2.0 * vc * g2 / d**2
        dv2 = -2.0 * vc * g1 / d**2
    J = np.stack([np.stack([du1, du2], -1), np.stack([dv1, dv2], -1)], -2)
    return J


def angles_from_slopes(m1, m2):
    """The angles alpha and beta of the V (paper eqs. 9 and 10).

    ``alpha = (atan m1 - atan m2) / 2`` is the half opening angle of the V,
    ``beta = (atan m1 + atan m2) / 2`` its bisector (the side-slip angle when
    the mount is aligned). Infinite slopes (standstill) give alpha = pi/2.
    """
    a1 = np.arctan(np.asarray(m1, dtype=float))
    a2 = np.arctan(np.asarray(m2, dtype=float))
    return _scalar((a1 - a2) / 2.0), _scalar((a1 + a2) / 2.0)


def slopes_from_angles(alpha, beta):
    """Inverse of :func:`angles_from_slopes`: ``m1 = tan(beta + alpha)``, ``m2 = tan(beta - alpha)``."""
    alpha = np.asarray(alpha, dtype=float)
    beta = np.asarray(beta, dtype=float)
    return _scalar(np.tan(beta + alpha)), _scalar(np.tan(beta - alpha))


def velocity_from_angles(alpha, beta, vc):
    """Exact velocity from the angles: eqs. 7-8 with m = tan(beta +- alpha).

    ``u = vc (cos 2alpha + cos 2beta) / sin 2alpha`` and
    ``v = vc sin 2beta / sin 2alpha``; for beta -> 0 these reduce to the
    paper's eqs. 11-12 (:func:`velocity_from_angles_approx`).
    """
    alpha = np.asarray(alpha, dtype=float)
    beta = np.asarray(beta, dtype=float)
    s = np.sin(2 * alpha)
    u = vc * (np.cos(2 * alpha) + np.cos(2 * beta)) / s
    v = vc * np.sin(2 * beta) / s
    return _scalar(u), _scalar(v)


def velocity_from_angles_approx(alpha, beta, vc):
    """The paper's small-slip velocity, eqs. 11-12: ``u = vc / tan alpha``, ``v = vc tan beta / tan alpha``."""
    alpha = np.asarray(alpha, dtype=float)
    beta = np.asarray(beta, dtype=float)
    u = vc / np.tan(alpha)  # eq. 11
    v = vc * np.tan(beta) / np.tan(alpha)  # eq. 12
    return _scalar(u), _scalar(v)


def jacobian_angles_wrt_slopes(m1, m2):
    """F_M = d(alpha, beta) / d(m1, m2), paper eq. 16.

    Returns
    -------
    F_M : ndarray, shape (..., 2, 2)
    """
    a = 1.0 / (1.0 + np.asarray(m1, dtype=float) ** 2)
    b = 1.0 / (1.0 + np.asarray(m2, dtype=float) ** 2)
    return 0.5 * np.stack([np.stack([a, -b], -1), np.stack([a, b], -1)], -2)


def jacobian_velocity_wrt_angles(alpha, beta, vc):
    """F_theta = d(u, v) / d(alpha, beta) of the paper's eqs. 11-12 (eq. 19).

    ``vc * [[-1/sin^2 a, 0], [-tan b / sin^2 a, 1 / (cos^2 b tan a)]]``. It is
    the Jacobian of the small-slip model; :func:`jacobian_velocity_wrt_angles_exact`
    differentiates the exact eqs. 7-8.
    """
    alpha = np.asarray(alpha, dtype=float)
    beta = np.asarray(beta, dtype=float)
    vc = np.asarray(vc, dtype=float)
    s2 = np.sin(alpha) ** 2
    row_u = np.stack([-vc / s2, np.zeros_like(alpha + beta + vc)], -1)
    row_v = np.stack([-vc * np.tan(beta) / s2, vc / (np.cos(beta) ** 2 * np.tan(alpha))], -1)
    return np.stack(np.broadcast_arrays(row_u, row_v), -2)


def jacobian_velocity_wrt_angles_exact(alpha, beta, vc):
    """d(u, v) / d(alpha, beta) of :func:`velocity_from_angles` (exact eqs. 7-8)."""
    alpha = np.asarray(alpha, dtype=float)
    beta = np.asarray(beta, dtype=float)
    s, c = np.sin(2 * alpha), np.cos(2 * alpha)
    sb, cb = np.sin(2 * beta), np.cos(2 * beta)
    du_da = vc * (-2 * s * s - 2 * c * (c + cb)) / s**2
    du_db = vc * (-2 * sb) / s
    dv_da = vc * (-2 * sb * c) / s**2
    dv_db = vc * 2 * cb / s
    return np.stack([np.stack([du_da, du_db], -1), np.stack([dv_da, dv_db], -1)], -2)


def slope_covariance(sigma_m1, sigma_m2):
    """C_M, the slopes' covariance (paper eq. 13); diagonal, the two strokes being independent."""
    s1 = np.asarray(sigma_m1, dtype=float)
    s2 = np.asarray(sigma_m2, dtype=float)
    z = np.zeros_like(s1 + s2)
    return np.stack([np.stack([s1**2 + z, z], -1), np.stack([z, s2**2 + z], -1)], -2)


def angle_covariance(m1, m2, C_M):
    """C_theta = F_M C_M F_M^T (paper eqs. 14-16)."""
    F = jacobian_angles_wrt_slopes(m1, m2)
    return F @ C_M @ np.swapaxes(F, -1, -2)


def velocity_covariance(m1, m2, sigma_m1, sigma_m2, vc, *, exact=True):
    """C_U from the slopes' uncertainty (paper eqs. 13-18).

    Parameters
    ----------
    m1, m2 : float
        Blur slopes.
    sigma_m1, sigma_m2 : float
        Their standard deviations.
    vc : float
        Modulation speed.
    exact : bool, optional
        Use the Jacobian of the exact eqs. 7-8 (default) or the paper's
        small-slip eq. 19.

    Returns
    -------
    C_U : ndarray, shape (..., 2, 2)
        Covariance of (u, v); ``sqrt(diag)`` is (sigma_u, sigma_v).
    """
    C_M = slope_covariance(sigma_m1, sigma_m2)  # eq. 13
    C_theta = angle_covariance(m1, m2, C_M)  # eq. 15
    alpha, beta = angles_from_slopes(m1, m2)
    if exact:
        F_theta = jacobian_velocity_wrt_angles_exact(alpha, beta, vc)
    else:
        F_theta = jacobian_velocity_wrt_angles(alpha, beta, vc)  # eq. 19
    return F_theta @ C_theta @ np.swapaxes(F_theta, -1, -2)  # eq. 18


def error_propagation_ratios(u, v, vc):
    """The error propagation ratios of paper Fig. 8.

    Returns
    -------
    (sigma_u / sigma_alpha, sigma_v / sigma_alpha, sigma_v / sigma_beta) : tuple of ndarray
        Absolute entries of F_theta (eqs. 19-20), in speed units per radian,
        evaluated at the angles of (u, v, vc).
    """
    m1, m2 = slopes_from_velocity(u, v, vc)
    alpha, beta = angles_from_slopes(m1, m2)
    F = jacobian_velocity_wrt_angles(alpha, beta, vc)
    return _scalar(np.abs(F[..., 0, 0])), _scalar(np.abs(F[..., 1, 0])), _scalar(np.abs(F[..., 1, 1]))


def modulation_cost(vc, u, beta=0.0):
    """The cost of paper eq. 21, ``(1 + tan^2 beta) (vc + u^2 / vc)^2``.

    It is the sum of the squared error propagation ratios' dominant terms;
    it is smallest at ``vc = |u|`` (eq. 22).
    """
    vc = np.asarray(vc, dtype=float)
    return _scalar((1.0 + np.tan(beta) ** 2) * (vc + np.asarray(u, dtype=float) ** 2 / vc) ** 2)


def optimal_modulation_speed(u):
    """The optimal modulation speed, ``vc_opt = |u|`` (paper eq. 22)."""
    return _scalar(np.abs(np.asarray(u, dtype=float)))


def velocity_while_v_changes(u, v, accel_v, exposure, vc):
    """The velocity at the middle of the exposure from a frame taken while v changes (not in the paper).

    When the lateral speed grows at ``accel_v`` during the exposure, the
    up-stroke (the first half, eq. 6) sees ``v - accel_v T / 4`` and the return
    stroke ``v + accel_v T / 4``, so ``m1 - m2 = (2 vc - accel_v T / 2) / u``
    and eqs. 7-8 read u and v both too large by ``1 / (1 - G)``,
    ``G = accel_v T / (4 vc)``; this inverts that exactly:

        u = u_read (1 - G),    v = v_read (1 - G).

    A steady turn does not lean a frame this way. Each ground point's trail
    does move through the turn's field, its lateral speed growing by ``w u``,
    but the field itself is steady: at the centre of the swept view the
    ground's velocity is (u, v) at every instant, and the power spectrum that
    the estimators read is the field's, seen through the window, not one
    trail's. A turn adds only the spread of the field across the view.

    Parameters
    ----------
    u, v : float or array_like
        The frame's estimate, in the unit of vc.
    accel_v : float or array_like
        dv/dt during the exposure, unit of vc per second.
    exposure : float
        Exposure time T, s.
    vc : float
        Modulation speed (> 0).

    Returns
    -------
    u, v : float or ndarray

    Examples
    --------
    >>> u, v = velocity_while_v_changes(40.0, 1.0, 36.0, 0.0115, 25.0)  # 10 m/s^2 in km/h per s
    >>> round(u, 3), round(v, 4)
    (39.834, 0.9959)
    """
    if _floats(u, v, accel_v, exposure, vc):  # a stream's frame: the same operations without numpy's fixed costs
        f = 1.0 - accel_v * exposure / (4.0 * vc)
        return float(u * f), float(v * f)
    f = 1.0 - np.asarray(accel_v, dtype=float) * exposure / (4.0 * vc)
    return _scalar(np.asarray(u, dtype=float) * f), _scalar(np.asarray(v, dtype=float) * f)


def velocity_while_speeding_up(u, v, accel, exposure, vc):
    """The velocity at the middle of the exposure from a frame taken while u changes (not in the paper).

    When u grows at ``accel`` during the exposure, the up-stroke (the first
    half, eq. 6) sees the mean speed ``u - accel T / 4`` and the return stroke
    ``u + accel T / 4``; with ``d = accel T / (4 u)`` eqs. 7-8 then read

        u_read = u / (1 + d v / vc),    v_read = vc (v + vc d) / (vc + d v),

    so v leans by about ``vc accel T / (4 u)``: 0.01 m/s at 10 m/s and 0.3 g
    (T = 11.5 ms, vc = 25 km/h), ten times that at 1 m/s. This inverts them
    to first order in d. Measured on rendered frames (14 photos, u 5-60 km/h):
    the part of v's error that changes sign with the acceleration is 0.75 and
    0.84 times ``vc accel T / (4 u)`` at 3 and 8 m/s^2; u moves by under 0.02 %.

    Parameters
    ----------
    u, v : float or array_like
        The frame's estimate (u > 0), in the unit of vc.
    accel : float or array_like
        du/dt during the exposure, unit of vc per second.
    exposure : float
        Exposure time T, s.
    vc : float
        Modulation speed (> 0).

    Returns
    -------
    u, v : float or ndarray

    Examples
    --------
    >>> u, v = velocity_while_speeding_up(36.0, 0.0, 10.6, 0.0115, 25.0)  # 3 m/s^2 in km/h per s
    >>> round(v, 4)
    -0.0212
    """
    if _floats(u, v, accel, exposure, vc):  # a stream's frame: the same operations without numpy's fixed costs
        d = accel * exposure / (4.0 * u)
        return float(u * (1.0 + d * v / vc)), float(v - d * (vc - v * v / vc))
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    d = np.asarray(accel, dtype=float) * exposure / (4.0 * u)
    return _scalar(u * (1.0 + d * v / vc)), _scalar(v - d * (vc - v * v / vc))


def _floats(*values) -> bool:
    """Whether every value is a float (Python's or a numpy float64, which computes alike)."""
    return all(isinstance(x, float) for x in values)


def _scalar(a):
    a = np.asarray(a)
    return a.item() if a.ndim == 0 else a
