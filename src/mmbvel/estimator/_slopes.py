"""From the two ridge slopes to the velocity, its sigmas and the V's angles (paper eqs. 6-10, 13-18).

Scalar versions of :func:`mmbvel.physics.velocity_from_ridge_slopes` and
:func:`mmbvel.physics.jacobian_velocity_wrt_ridge_slopes`, cheap enough to
call once a frame (a test checks they agree).
"""

from __future__ import annotations

import math

__all__ = ["velocity_and_sigma", "ridge_slopes", "v_geometry", "angle_sigmas", "clip01"]


def velocity_and_sigma(g1: float, g2: float, s1: float, s2: float, vc: float):
    """u, v and their sigmas from the ridge slopes and their standard errors.

    Eqs. 7-8 with ``m = -1/gamma`` and the covariance propagation of eqs.
    13-18 done in one step through d(u, v)/d(gamma1, gamma2).
    """
    d = g1 - g2
    u = 2.0 * vc * g1 * g2 / d
    v = -vc * (g1 + g2) / d
    d2 = d * d
    du1, du2 = -2.0 * vc * g2 * g2 / d2, 2.0 * vc * g1 * g1 / d2
    dv1, dv2 = 2.0 * vc * g2 / d2, -2.0 * vc * g1 / d2
    return u, v, math.hypot(du1 * s1, du2 * s2), math.hypot(dv1 * s1, dv2 * s2)


def ridge_slopes(U: float, V: float, H: float) -> tuple[float, float]:
    """The ridge slopes gamma1, gamma2 of the V whose arms are (U, V + H) and (U, V - H): each ridge lies across its
    arm (the spectrum's line through the origin normal to it)."""
    return -abs(U) / (V + H), -abs(U) / (V - H)


def v_geometry(g1: float, g2: float) -> dict:
    """The V's slopes and angles from the ridge slopes: m = -1/gamma (eq. 6), alpha, beta (eqs. 9-10)."""
    m1 = -1.0 / g1 if g1 != 0 else math.inf
    m2 = -1.0 / g2 if g2 != 0 else -math.inf
    a1, a2 = math.atan(m1), math.atan(m2)
    return dict(m1=float(m1), m2=float(m2), alpha=0.5 * (a1 - a2), beta=0.5 * (a1 + a2),
                gamma1=float(g1), gamma2=float(g2))


def angle_sigmas(sigma_gamma, gammas):
    """sigma_alpha and sigma_beta from the ridge slopes' standard errors (alpha, beta are half-sums of the ridge angles)."""
    (s1, s2), (g1, g2) = sigma_gamma, gammas
    st1 = s1 / (1 + g1 * g1)  # d atan(gamma) = d gamma / (1 + gamma^2)
    st2 = s2 / (1 + g2 * g2)
    s = 0.5 * math.hypot(st1, st2)
    s = min(s, 0.2) if math.isfinite(s) else 0.2
    return s, s


def clip01(x: float) -> float:
    return 0.0 if x < 0.0 else 1.0 if x > 1.0 else float(x)
