"""A sensor's calibration against a reference velocity: the true vc (a scale on the nominal), the mount's rotation, the clock offset.

Every velocity the estimator reads scales with vc exactly (paper eqs. 7-8:
u = 2 vc / (m1 - m2), v = vc (m1 + m2) / (m1 - m2)), and a camera turned by
delta on its bracket turns the whole velocity by delta. So the body-frame
velocity m_k read with the nominal vc and the nominal mount and the true
velocity r_k at the sensor are related by one complex factor,

    r_k = z m_k,    z = s exp(i delta),

s the true vc over the nominal and delta the rotation the nominal mount
misses (counter-clockwise seen from above). :func:`fit_scale_rotation`
finds z by weighted least squares on the reference's velocity at the frames'
times, shifted by a clock offset tau that it finds by minimising the
residual (or is given). The cam's turn share, which biases u the same way
at every speed (so that a reference cannot tell it from s), comes from the
frames themselves (:func:`mmbvel.estimator.turn_share_from_frames`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["ScaleRotationFit", "fit_scale_rotation", "velocity_errors"]

#: clock offsets searched, s, when none is given
OFFSET_RANGE = 0.5
#: robust outlier gate on the residuals, in robust sigmas
_GATE = 4.0


@dataclass(frozen=True)
class ScaleRotationFit:
    """The result of :func:`fit_scale_rotation`.

    Attributes
    ----------
    scale, sigma_scale : float
        s = true vc / nominal vc, and its standard error.
    rotation_deg, sigma_rotation_deg : float
        delta, the rotation to add to the mount's, degrees CCW seen from
        above, and its standard error.
    offset, sigma_offset : float
        The clock offset tau (reference time = frame time + tau), s, and its
        standard error (nan when it was given, or when the drive's speed
        changes too little to find it).
    offset_found : bool
        tau was fitted (False: given, or not determinable and taken as 0 or
        the given value).
    residual_sigma : (float, float)
        Robust sigma of the residuals after the fit, forward and left, m/s.
    n_frames : int
        Frames in the fit (inside the reference's time span, outliers out).
    n_outliers : int
        Frames left out by the residual gate.
    """

    scale: float
    sigma_scale: float
    rotation_deg: float
    sigma_rotation_deg: float
    offset: float
    sigma_offset: float
    offset_found: bool
    residual_sigma: tuple
    n_frames: int
    n_outliers: int


def _interp(ref_t, ref, t):
    """The reference at times ``t`` (linear), nan outside its span."""
    out = np.interp(t, ref_t, ref)
    out[(t < ref_t[0]) | (t > ref_t[-1])] = np.nan
    return out


def _solve(m, r, w):
    """Weighted least squares for z = a + i b in r = z m; ``w`` the weights of the (x, y) components."""
    u, v = m[:, 0], m[:, 1]
    wx, wy = w
    # r_x = a u - b v, r_y = a v + b u
    A = np.array([[np.sum(wx * u * u + wy * v * v), np.sum(-wx * u * v + wy * v * u)],
                  [np.sum(-wx * u * v + wy * u * v), np.sum(wx * v * v + wy * u * u)]])
    y = np.array([np.sum(wx * u * r[:, 0] + wy * v * r[:, 1]), np.sum(-wx * v * r[:, 0] + wy * u * r[:, 1])])
    a, b = np.linalg.lstsq(A, y, rcond=None)[0]
    return complex(a, b), A


def _robust_sigma(x) -> float:
    x = np.asarray(x)
    return float(1.4826 * np.median(np.abs(x - np.median(x)))) if x.size else math.nan


class _Fit(NamedTuple):
    """One weighted least-squares fit at one clock offset."""

    z: complex  #: s exp(i delta)
    A: np.ndarray  #: the normal matrix of (Re z, Im z)
    sigmas: tuple  #: robust sigmas of the forward and leftward residuals
    use: np.ndarray  #: the frames in the fit
    inside: np.ndarray  #: the frames inside the reference's span
    cost: float  #: mean squared residual of the frames used
    residuals: np.ndarray  #: (n, 2) reference minus fitted, every frame


def _predict(z: complex, m):
    """z m for the rows (u, v) of m, as rows (forward, left)."""
    return np.column_stack([z.real * m[:, 0] - z.imag * m[:, 1], z.real * m[:, 1] + z.imag * m[:, 0]])


def _fit_at(t, m, ref_t, ref, tau, keep) -> _Fit | None:
    """The fit at offset ``tau`` on the frames ``keep`` (None with fewer than 10 inside the reference)."""
    r = np.column_stack([_interp(ref_t, ref[:, 0], t + tau), _interp(ref_t, ref[:, 1], t + tau)])
    inside = keep & np.all(np.isfinite(r), axis=1)
    if inside.sum() < 10:
        return None
    w = (np.ones(inside.sum()), np.ones(inside.sum()))
    use = inside.copy()
    for _ in range(3):
        if use.sum() < 10:
            return None
        z, A = _solve(m[use], r[use], w)
        e = r - _predict(z, m)
        sx, sy = _robust_sigma(e[use, 0]), _robust_sigma(e[use, 1])
        sx, sy = max(sx, 1e-6), max(sy, 1e-6)
        new = inside & (np.abs(e[:, 0]) <= _GATE * sx) & (np.abs(e[:, 1]) <= _GATE * sy)
        w = (np.full(new.sum(), 1.0 / sx**2), np.full(new.sum(), 1.0 / sy**2))
        if np.array_equal(new, use):
            break
        use = new
    z, A = _solve(m[use], r[use], w)
    e = r - _predict(z, m)
    # the offsets compare by the mean squared residual (the weights adapt to each offset's own residuals)
    cost = float(np.mean(e[use, 0] ** 2 + e[use, 1] ** 2))
    return _Fit(z, A, (sx, sy), use, inside, cost, e)


def _correlation_inflation(t, fit: _Fit):
    """How much the residuals' correlation from frame to frame widens the sigmas, forward and left.

    Consecutive frames share their errors in part (the same stretch of road,
    a slowly changing stroke phase), so the residuals hold fewer independent
    samples than frames: an AR(1) series of lag-one correlation rho widens a
    mean's standard error by sqrt((1 + rho) / (1 - rho)).
    """
    e = fit.residuals[fit.use][np.argsort(t[fit.use])]
    out = []
    for k in range(2):
        x = e[:, k] - e[:, k].mean()
        den = float(x @ x)
        rho = float(x[1:] @ x[:-1]) / den if den > 0 and x.size > 2 else 0.0
        rho = min(max(rho, 0.0), 0.98)
        out.append(math.sqrt((1 + rho) / (1 - rho)))
    return out[0], out[1]


def _offset_fit(t, m, ref_t, ref, keep, offset, offset_range):
    """The fit at the given offset, or at the one that leaves the least residual: ``(fit, tau, found, sigma_tau)``."""
    none = "fewer than 10 frames with an estimate inside the reference's time span"
    taus = np.array([float(offset)]) if offset is not None else np.arange(-offset_range, offset_range + 1e-9, 0.01)
    fits = [(f, tau) for f, tau in ((_fit_at(t, m, ref_t, ref, tau, keep), tau) for tau in taus) if f is not None]
    if not fits:
        raise ValueError(none)
    costs = np.array([f.cost for f, _ in fits])
    i = int(np.argmin(costs))
    tau, found = fits[i][1], offset is None
    if found and 0 < i < len(fits) - 1:
        # a parabola through the grid's best and its neighbours
        c0, c1, c2 = costs[i - 1:i + 2]
        curv = c0 - 2 * c1 + c2
        if curv > 0:
            tau = tau + 0.5 * (fits[i + 1][1] - fits[i][1]) * (c0 - c2) / curv
    fit = _fit_at(t, m, ref_t, ref, tau, keep) or fits[i][0]
    if not found:
        return fit, tau, False, math.nan
    # tau's standard error from the reference's slope at the frames used
    (sx, sy), use = fit.sigmas, fit.use
    jx = _interp(ref_t, np.gradient(ref[:, 0], ref_t), t[use] + tau)
    jy = _interp(ref_t, np.gradient(ref[:, 1], ref_t), t[use] + tau)
    info = np.nansum(jx**2 / sx**2 + jy**2 / sy**2)
    sigma_tau = 1.0 / math.sqrt(info) if info > 0 else math.inf
    if not math.isfinite(sigma_tau) or sigma_tau > 0.05 or abs(tau) > offset_range - 0.015:
        # the drive's speed hardly changes (or the best lies at the search's edge): no offset found, the fit at 0
        at_zero = _fit_at(t, m, ref_t, ref, 0.0, keep)
        if at_zero is None:
            raise ValueError(none)
        return at_zero, 0.0, False, math.nan
    return fit, tau, True, sigma_tau


def fit_scale_rotation(t, u, v, ref_t, ref_vx, ref_vy=None, *, offset: float | None = None,
                       offset_range: float = OFFSET_RANGE) -> ScaleRotationFit:
    """The vc scale, the mount's rotation and the clock offset that map the read velocity onto a reference.

    Parameters
    ----------
    t : array_like
        Frame times, s (the frames' clock).
    u, v : array_like
        The velocity read at the sensor with the nominal vc and mount, body
        frame (forward, left), m/s; frames without an estimate left out.
    ref_t, ref_vx, ref_vy : array_like
        The reference: times (s, increasing, the reference's clock) and the
        forward and leftward velocity at the sensor (m/s). Without
        ``ref_vy`` the lateral velocity is taken as 0 (a straight drive).
    offset : float, optional
        The clock offset tau (reference time = frame time + tau), s; found
        within +-``offset_range`` when not given.
    offset_range : float
        Half-width of the offset search, s.

    Returns
    -------
    ScaleRotationFit

    Raises
    ------
    ValueError
        With fewer than 10 frames inside the reference's span.

    Notes
    -----
    z = s exp(i delta) is the weighted least-squares solution of
    r_k = z m_k (module notes), the forward and leftward residuals each
    weighted by their robust variance, frames beyond 4 robust sigmas left
    out. The standard errors are the inverse normal matrix's, widened for
    the residuals' correlation from frame to frame (an AR(1) model). tau
    minimises the weighted residual on a grid (10 ms) refined by a
    parabola; its standard error is sigma / sqrt(sum |dr/dt|^2).

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(300) / 30.0
    >>> vx, vy = 10 + 5 * np.sin(t), 0.3 * np.cos(t)
    >>> z = 1.04 * np.exp(1j * np.radians(2.0))          # vc 4 % fast, camera turned 2 deg
    >>> read = (vx + 1j * vy) / z
    >>> fit = fit_scale_rotation(t, read.real, read.imag, t, vx, vy, offset=0.0)
    >>> round(fit.scale, 6), round(fit.rotation_deg, 4)
    (1.04, 2.0)
    """
    t = np.asarray(t, dtype=float)
    m = np.column_stack([np.asarray(u, dtype=float), np.asarray(v, dtype=float)])
    ref_t = np.asarray(ref_t, dtype=float)
    vx = np.asarray(ref_vx, dtype=float)
    vy = np.zeros_like(vx) if ref_vy is None else np.asarray(ref_vy, dtype=float)
    ref = np.column_stack([vx, vy])
    keep = np.all(np.isfinite(m), axis=1) & np.isfinite(t)
    fit, tau, found, sigma_tau = _offset_fit(t, m, ref_t, ref, keep, offset, offset_range)
    z, (sx, sy), use, inside = fit.z, fit.sigmas, fit.use, fit.inside
    cov = np.linalg.pinv(fit.A)
    s = abs(z)
    delta = math.atan2(z.imag, z.real)
    # |z| and arg z from (a, b): their gradients
    ga = np.array([z.real, z.imag]) / s
    gd = np.array([-z.imag, z.real]) / s**2
    fx, fy = _correlation_inflation(t, fit)
    return ScaleRotationFit(
        scale=float(s), sigma_scale=float(fx * math.sqrt(ga @ cov @ ga)),
        rotation_deg=math.degrees(delta), sigma_rotation_deg=math.degrees(fy * math.sqrt(gd @ cov @ gd)),
        offset=float(tau), sigma_offset=float(max(fx, fy) * sigma_tau) if found else math.nan, offset_found=found,
        residual_sigma=(float(sx), float(sy)), n_frames=int(use.sum()), n_outliers=int(inside.sum() - use.sum()))


def velocity_errors(t, u, v, ref_t, ref_vx, ref_vy=None, *, offset: float = 0.0, scale: float = 1.0,
                    rotation_deg: float = 0.0) -> dict:
    """Errors of the read velocity against the reference, after a scale and a rotation (for a before/after table).

    Returns
    -------
    dict
        ``n`` (frames inside the reference), ``u_bias_pct`` (mean relative
        error of u, %), ``u_abs_pct`` (mean |relative error|, %),
        ``v_bias`` and ``v_abs`` (mean and mean |error| of v, m/s; nan
        without ``ref_vy``).
    """
    t = np.asarray(t, dtype=float)
    z = scale * complex(math.cos(math.radians(rotation_deg)), math.sin(math.radians(rotation_deg)))
    w = z * (np.asarray(u, dtype=float) + 1j * np.asarray(v, dtype=float))
    ref_t = np.asarray(ref_t, dtype=float)
    rx = _interp(ref_t, np.asarray(ref_vx, dtype=float), t + offset)
    ok = np.isfinite(rx) & np.isfinite(w.real) & (np.abs(rx) > 0.5)
    out = {"n": int(ok.sum())}
    rel = (w.real[ok] - rx[ok]) / rx[ok]
    out["u_bias_pct"] = float(100 * rel.mean()) if ok.any() else math.nan
    out["u_abs_pct"] = float(100 * np.abs(rel).mean()) if ok.any() else math.nan
    if ref_vy is None:
        out["v_bias"] = out["v_abs"] = math.nan
    else:
        ry = _interp(ref_t, np.asarray(ref_vy, dtype=float), t + offset)
        ev = w.imag[ok] - ry[ok]
        out["v_bias"] = float(ev.mean()) if ok.any() else math.nan
        out["v_abs"] = float(np.abs(ev).mean()) if ok.any() else math.nan
    return out
