"""Error statistics against ground truth: per-frame velocity (paper Tables IV, V) and position (Table VI).

Everything is in SI units: speeds in m/s, positions in m, angles in the
result dictionaries in degrees where the key says so. ``truth`` is any
mapping with the columns of ``truth.csv`` (``t,u,v,yaw_rate,x,y,heading``),
such as :func:`mmbvel.io.read_truth`'s result; it is interpolated linearly
at the times being evaluated, and times outside its span are left out.
"""

from __future__ import annotations

import math

import numpy as np

from ..kinematics import body_to_world_covariance

__all__ = ["SPEED_BANDS_KMH", "COVERAGE_LEVELS", "GAUSSIAN_ELLIPSE_2SIGMA", "GAUSSIAN_MEDIAN_RATIO", "velocity_errors",
           "position_errors", "align_start", "truth_at", "sigma_coverage", "nis_consistency", "pose_coverage"]

#: speed bands of the paper's Table IV, km/h; faster frames form one open band
SPEED_BANDS_KMH = ((0.0, 20.0), (20.0, 40.0), (40.0, 60.0), (60.0, 80.0), (80.0, 100.0))

_KMH = 1.0 / 3.6


def _col(series, name):
    try:
        return np.asarray(series[name], dtype=float)
    except (KeyError, IndexError):
        raise ValueError(f"truth has no column {name!r}") from None


def truth_at(truth, t, names=("u", "v")) -> tuple[np.ndarray, dict]:
    """The truth columns ``names`` interpolated at the times ``t`` that lie within the truth's span.

    Parameters
    ----------
    truth : mapping
        Columns ``t`` and ``names``.
    t : array_like
        Query times (s).
    names : sequence of str
        Columns to interpolate. ``heading`` is unwrapped before
        interpolation.

    Returns
    -------
    inside : ndarray of bool
        Which of ``t`` lie within the truth's time span.
    values : dict
        ``name -> ndarray`` at ``t[inside]``.
    """
    tt = _col(truth, "t")
    t = np.asarray(t, dtype=float)
    if tt.size == 0:
        raise ValueError("truth is empty")
    inside = (t >= tt[0]) & (t <= tt[-1])
    out = {}
    for name in names:
        col = _col(truth, name)
        if name == "heading":
            col = np.unwrap(col)
        out[name] = np.interp(t[inside], tt, col)
    return inside, out


def _abs_stats(e) -> dict:
    """mean_abs, std_abs (of |e|), bias, std (of e), rmse, max_abs; NaN when there is nothing."""
    e = np.asarray(e, dtype=float)
    if e.size == 0:
        nan = math.nan
        return {"n": 0, "mean_abs": nan, "std_abs": nan, "bias": nan, "std": nan, "rmse": nan, "max_abs": nan}
    a = np.abs(e)
    return {
        "n": int(e.size),
        "mean_abs": float(a.mean()),
        "std_abs": float(a.std()),
        "bias": float(e.mean()),
        "std": float(e.std()),
        "rmse": float(np.sqrt(np.mean(e**2))),
        "max_abs": float(a.max()),
    }


def velocity_errors(t_est, u_est, v_est, valid, truth, *, min_speed: float = 0.5, bands_kmh=SPEED_BANDS_KMH,
                    sigma_u=None, sigma_v=None) -> dict:
    """Per-frame velocity errors of an estimate stream against the truth.

    Parameters
    ----------
    t_est : array_like
        Frame times (s).
    u_est, v_est : array_like
        Estimated forward and leftward velocity (m/s); NaN where invalid.
    valid : array_like of bool
        The estimator's validity flags; a frame counts as valid when its flag
        is true and both speeds are finite.
    truth : mapping
        ``truth.csv`` columns (at least ``t``, ``u``, ``v``).
    min_speed : float, optional
        Frames with ``|u_true|`` below this (m/s) are left out of the
        percentage and side-slip statistics, which are undefined at rest.
    bands_kmh : sequence of (float, float), optional
        Speed bands (km/h) of ``|u_true|`` for the per-band statistics
        (paper Table IV); frames faster than the last band form an open band.
    sigma_u, sigma_v : array_like, optional
        The stream's reported sigmas (m/s, one per frame): with them the
        result has ``coverage``.

    Returns
    -------
    dict
        ``n`` frames, ``n_valid``, ``valid_fraction``, ``n_compared`` (valid
        and within the truth's span); ``u`` and ``v``: statistics of
        ``est - true`` (``mean_abs``, ``std_abs``, ``bias``, ``std``,
        ``rmse``, ``max_abs``, m/s), ``u`` also ``mean_percent`` (mean of
        ``100 |e_u| / |u_true|`` per frame) and ``percent_of_mean``
        (``100 mean|e_u| / mean|u_true|``); ``slip_deg``: the same statistics
        of the side-slip angle error ``atan2(v, u)`` in degrees (Table V);
        ``bands``: a list of per-band dicts (``lo_kmh``, ``hi_kmh``, ``n``,
        ``mean_abs``, ``std_abs``, ``mean_percent``, in m/s and %);
        ``series``: ``t``, ``u_true``, ``v_true``, ``e_u``, ``e_v`` arrays of
        the compared frames; with the sigmas, ``coverage``: ``{"u": ...,
        "v": ...}`` of :func:`sigma_coverage` over the compared frames.

    Examples
    --------
    >>> truth = {"t": [0.0, 1.0], "u": [10.0, 10.0], "v": [0.0, 0.0]}
    >>> r = velocity_errors([0.0, 0.5, 1.0], [10.1, 10.1, 10.1], [0.0, 0.0, 0.0], [1, 1, 1], truth)
    >>> round(r["u"]["mean_abs"], 6), round(r["u"]["mean_percent"], 6)
    (0.1, 1.0)
    """
    t, u, v, ok = _estimate_stream(t_est, u_est, v_est, valid)
    n = t.size
    inside, tv = truth_at(truth, t, ("u", "v"))
    use = ok & inside
    ut = tv["u"][use[inside]]
    vt = tv["v"][use[inside]]
    eu = u[use] - ut
    ev = v[use] - vt

    res = {"n": int(n), "n_valid": int(ok.sum()), "valid_fraction": float(ok.mean()) if n else math.nan,
           "n_compared": int(use.sum()), "min_speed": float(min_speed)}
    moving = np.abs(ut) >= min_speed
    res["u"] = _forward_stats(eu, ut, moving)
    res["v"] = _abs_stats(ev)
    res["slip_deg"] = _slip_stats(u[use][moving], v[use][moving], ut[moving], vt[moving])
    res["bands"] = _band_stats(eu, ut, moving, bands_kmh)
    res["series"] = {"t": t[use], "u_true": ut, "v_true": vt, "e_u": eu, "e_v": ev}
    if sigma_u is not None and sigma_v is not None:
        su, sv = (np.asarray(x, dtype=float) for x in (sigma_u, sigma_v))
        if su.shape != t.shape or sv.shape != t.shape:
            raise ValueError(f"sigma_u and sigma_v must have the frames' length {t.size}, got {su.shape}, {sv.shape}")
        res["coverage"] = {"u": sigma_coverage(eu, su[use]), "v": sigma_coverage(ev, sv[use])}
    return res


def _estimate_stream(t_est, u_est, v_est, valid):
    """The estimate stream as float arrays, and which frames count as valid (flag set, both speeds finite).

    Raises
    ------
    ValueError
        When the four are not 1-D of one length.
    """
    t = np.asarray(t_est, dtype=float)
    n = t.size
    u = np.asarray(u_est, dtype=float)
    v = np.asarray(v_est, dtype=float)
    ok = np.asarray(valid, dtype=float)
    if u.shape != (n,) or v.shape != (n,) or ok.shape != (n,):
        raise ValueError(f"t_est, u_est, v_est and valid must be 1-D of one length, got {t.shape}, {u.shape}, {v.shape}, {ok.shape}")
    ok = (np.nan_to_num(ok) != 0) & np.isfinite(u) & np.isfinite(v)
    return t, u, v, ok


def _forward_stats(eu, ut, moving) -> dict:
    """The statistics of the forward error ``eu``, with ``mean_percent`` and ``percent_of_mean``.

    Parameters
    ----------
    eu, ut : ndarray
        The error ``u_est - u_true`` and ``u_true`` of the compared frames (m/s).
    moving : ndarray of bool
        The frames fast enough for a percentage.

    Returns
    -------
    dict
        :func:`_abs_stats` of ``eu``, then ``mean_percent`` (mean of
        ``100 |e_u| / |u_true|`` over the moving frames) and
        ``percent_of_mean`` (``100 mean|e_u| / mean|u_true|``).
    """
    out = _abs_stats(eu)
    pct = 100.0 * np.abs(eu[moving]) / np.abs(ut[moving])
    out["mean_percent"] = float(pct.mean()) if pct.size else math.nan
    mean_u = float(np.mean(np.abs(ut))) if ut.size else math.nan
    out["percent_of_mean"] = 100.0 * out["mean_abs"] / mean_u if mean_u > 0 else math.nan
    return out


def _slip_stats(u, v, u_true, v_true) -> dict:
    """:func:`_abs_stats` of the side-slip angle error ``atan2(v, u)``, in degrees (paper Table V)."""
    beta_est = np.arctan2(v, u)
    beta_true = np.arctan2(v_true, u_true)
    e_beta = np.angle(np.exp(1j * (beta_est - beta_true)))  # wrapped to (-pi, pi]
    return _abs_stats(np.degrees(e_beta))


def _band_stats(eu, ut, moving, bands_kmh) -> list:
    """The forward error's statistics in each speed band of ``|u_true|`` (paper Table IV).

    Parameters
    ----------
    eu, ut : ndarray
        The error ``u_est - u_true`` and ``u_true`` of the compared frames (m/s).
    moving : ndarray of bool
        The frames fast enough for a percentage.
    bands_kmh : sequence of (float, float)
        The closed bands, km/h; frames faster than the last form an open
        band, listed only when it holds any.

    Returns
    -------
    list of dict
        ``lo_kmh``, ``hi_kmh``, ``n``, ``mean_abs``, ``std_abs``, ``bias``
        and ``mean_percent`` of each band.
    """
    edges = [(lo * _KMH, hi * _KMH, lo, hi) for lo, hi in bands_kmh]
    if edges:
        edges.append((edges[-1][1], math.inf, edges[-1][3], math.inf))
    bands = []
    speed = np.abs(ut)
    for k, (lo, hi, lo_kmh, hi_kmh) in enumerate(edges):
        # the last closed band includes its upper edge (100 km/h); the open band starts above it
        upper = speed <= hi if k == len(edges) - 2 else speed < hi
        sel = (speed > lo if math.isinf(hi) else speed >= lo) & upper
        if math.isinf(hi) and not sel.any():
            continue
        st = _abs_stats(eu[sel])
        p = 100.0 * np.abs(eu[sel & moving]) / speed[sel & moving]
        bands.append({"lo_kmh": lo_kmh, "hi_kmh": hi_kmh, "n": st["n"], "mean_abs": st["mean_abs"],
                      "std_abs": st["std_abs"], "bias": st["bias"],
                      "mean_percent": float(p.mean()) if p.size else math.nan})
    return bands


def position_errors(t_traj, x, y, truth, *, min_distance: float = 10.0) -> dict:
    """Position errors of a trajectory against the truth, and their growth with distance travelled.

    Parameters
    ----------
    t_traj : array_like
        Trajectory times (s).
    x, y : array_like
        Trajectory positions (m, world frame).
    truth : mapping
        ``truth.csv`` columns (at least ``t``, ``x``, ``y``), interpolated at
        ``t_traj``; samples outside its span are left out.
    min_distance : float, optional
        The error-over-distance maximum is taken only after this much
        distance (m), where the ratio stops being dominated by the start.

    Returns
    -------
    dict
        ``n``; ``mean``, ``rmse``, ``max``, ``final`` error (m) and
        ``t_max`` (s, when the maximum occurred); ``distance``: the truth's
        path length over the trajectory's span (m); ``max_ratio``: the
        maximum of error / distance-so-far after ``min_distance`` (NaN when
        the run is shorter) and ``max_percent`` = 100 ``max_ratio``;
        ``series``: ``t``, ``distance`` (so far), ``error`` and ``ratio``
        (error / distance, NaN at zero distance) arrays.

    Notes
    -----
    The paper's Table VI reports the mean, RMSE and maximum of this error
    over a 2.95 km urban drive.

    Examples
    --------
    >>> truth = {"t": [0.0, 10.0], "x": [0.0, 100.0], "y": [0.0, 0.0]}
    >>> r = position_errors([0.0, 5.0, 10.0], [0.0, 50.0, 100.0], [0.0, 0.5, 1.0], truth)
    >>> round(r["max"], 6), round(r["distance"], 6), round(r["max_percent"], 6)
    (1.0, 100.0, 1.0)
    """
    t = np.asarray(t_traj, dtype=float)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != t.shape or y.shape != t.shape or t.ndim != 1:
        raise ValueError(f"t_traj, x and y must be 1-D of one length, got {t.shape}, {x.shape}, {y.shape}")
    inside, tv = truth_at(truth, t, ("x", "y"))
    ok = inside & np.isfinite(x) & np.isfinite(y)
    xt, yt = tv["x"][ok[inside]], tv["y"][ok[inside]]
    tk = t[ok]
    err = np.hypot(x[ok] - xt, y[ok] - yt)
    # distance so far along the truth's own (denser) path
    tt, xs, ys = _col(truth, "t"), _col(truth, "x"), _col(truth, "y")
    s_truth = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(xs), np.diff(ys)))))
    s = np.interp(tk, tt, s_truth)
    if s.size:
        s = s - s[0]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(s > 0, err / np.where(s > 0, s, 1.0), math.nan)
    nan = math.nan
    res = {"n": int(err.size), "min_distance": float(min_distance)}
    if err.size:
        k = int(np.argmax(err))
        res.update(mean=float(err.mean()), rmse=float(np.sqrt(np.mean(err**2))), max=float(err[k]),
                   final=float(err[-1]), t_max=float(tk[k]), distance=float(s[-1]))
    else:
        res.update(mean=nan, rmse=nan, max=nan, final=nan, t_max=nan, distance=0.0)
    far = s >= min_distance
    res["max_ratio"] = float(np.max(ratio[far])) if far.any() else nan
    res["max_percent"] = 100.0 * res["max_ratio"]
    res["series"] = {"t": tk, "distance": s, "error": err, "ratio": ratio}
    return res


def align_start(t, x, y, heading, truth) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Move a trajectory rigidly so that its first pose is the truth's pose at that time.

    Dead reckoning knows only increments; this removes the arbitrary start
    pose (a tracker that starts at the origin) without touching the drift.

    Parameters
    ----------
    t, x, y, heading : array_like
        The trajectory (s, m, m, rad).
    truth : mapping
        ``truth.csv`` columns (``t``, ``x``, ``y``, ``heading``); the truth is
        clamped to its ends if ``t[0]`` lies outside it.

    Returns
    -------
    (ndarray, ndarray, ndarray)
        ``(x, y, heading)`` after the rotation and translation.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    heading = np.asarray(heading, dtype=float)
    if t.size == 0:
        return x, y, heading
    tt = _col(truth, "t")
    t0 = float(np.clip(t[0], tt[0], tt[-1]))
    X0 = float(np.interp(t0, tt, _col(truth, "x")))
    Y0 = float(np.interp(t0, tt, _col(truth, "y")))
    H0 = float(np.interp(t0, tt, np.unwrap(_col(truth, "heading"))))
    d = H0 - heading[0]
    c, s = math.cos(d), math.sin(d)
    dx, dy = x - x[0], y - y[0]
    return X0 + c * dx - s * dy, Y0 + s * dx + c * dy, heading + d


#: the sigma multiples :func:`sigma_coverage` counts within
COVERAGE_LEVELS = (1.0, 2.0, 3.0)
#: the median of |e| / sigma for a Gaussian error of that sigma
GAUSSIAN_MEDIAN_RATIO = 0.6744897501960817


def sigma_coverage(errors, sigmas, levels=COVERAGE_LEVELS) -> dict:
    """How honest a stream of sigmas is: the share of errors within k sigma, and the median |error| / sigma.

    Parameters
    ----------
    errors, sigmas : array_like
        Each estimate's error and its reported standard deviation (one
        length; pairs with a sigma that is not positive and finite, or an
        error that is not finite, are left out).
    levels : sequence of float
        The multiples k of sigma counted.

    Returns
    -------
    dict
        ``n`` pairs; ``within``: ``{k: share with |e| <= k sigma}``;
        ``expected``: what a Gaussian error of that sigma gives
        (``erf(k / sqrt 2)``: 68.3, 95.4, 99.7 %); ``median_ratio``: the
        median of ``|e| / sigma`` (0.674 expected); ``ratio`` (a "series"
        entry: the sorted ratios, for a calibration plot).

    Examples
    --------
    >>> r = sigma_coverage([0.1, -0.3, 0.5, 2.5], [1.0, 1.0, 1.0, 1.0])
    >>> r["n"], r["within"][1.0], r["within"][3.0], r["median_ratio"]
    (4, 0.75, 1.0, 0.4)
    """
    e = np.asarray(errors, dtype=float).ravel()
    s = np.asarray(sigmas, dtype=float).ravel()
    if e.shape != s.shape:
        raise ValueError(f"errors and sigmas must have one length, got {e.size} and {s.size}")
    keep = np.isfinite(e) & np.isfinite(s) & (s > 0)
    ratio = np.sort(np.abs(e[keep]) / s[keep])
    n = int(ratio.size)
    within = {float(k): (float(np.mean(ratio <= k)) if n else math.nan) for k in levels}
    expected = {float(k): math.erf(k / math.sqrt(2.0)) for k in levels}
    return {"n": n, "within": within, "expected": expected,
            "median_ratio": float(np.median(ratio)) if n else math.nan, "series": {"ratio": ratio}}


def nis_consistency(nis, dof: int = 2) -> dict:
    """Whether a filter's normalised innovations squared fit its model: their mean against the measured dimensions.

    Parameters
    ----------
    nis : array_like
        The NIS of each tested measurement (NaN entries are left out).
    dof : int
        Measured dimensions (2: u and v).

    Returns
    -------
    dict
        ``n``, ``mean``, ``median``, ``expected`` (``dof``), ``interval``
        (the 95 % range of the mean of ``n`` independent chi-square values,
        ``dof +- 1.96 sqrt(2 dof / n)``; consecutive frames' innovations
        are correlated, so a real stream scatters more), ``over_gate``
        (share above the 99.9 % quantile) and ``verdict``: ``"consistent"``
        (mean within a quarter of ``dof``, or inside the interval), ``"sigmas too
        small"`` (mean high: the measurements or the process noise claim too
        much) or ``"sigmas too wide"`` (mean low).

    Examples
    --------
    >>> nis_consistency([1.0, 3.0, 2.0, 2.0])["verdict"]
    'consistent'
    """
    x = np.asarray(nis, dtype=float).ravel()
    x = x[np.isfinite(x)]
    n = int(x.size)
    if n == 0:
        return {"n": 0, "mean": math.nan, "median": math.nan, "expected": float(dof), "interval": (math.nan, math.nan),
                "over_gate": math.nan, "verdict": "no measurements"}
    mean = float(x.mean())
    half = 1.96 * math.sqrt(2.0 * dof / n)
    gate = -2.0 * math.log(1e-3) if dof == 2 else math.nan
    if abs(mean - dof) <= max(half, 0.25 * dof):
        verdict = "consistent"
    else:
        verdict = "sigmas too small" if mean > dof else "sigmas too wide"
    return {"n": n, "mean": mean, "median": float(np.median(x)), "expected": float(dof),
            "interval": (dof - half, dof + half), "over_gate": float(np.mean(x > gate)) if dof == 2 else math.nan,
            "verdict": verdict}


#: the share of a 2-D Gaussian error inside its 2-sigma ellipse (Mahalanobis distance 2): 1 - exp(-2)
GAUSSIAN_ELLIPSE_2SIGMA = 1.0 - math.exp(-2.0)


def pose_coverage(ex, ey, sigma_x, sigma_y, cov_xy=None, *, rotation: float = 0.0) -> dict:
    """How honest a path's covariance is: the share of poses whose position error lies inside its 2-sigma ellipse.

    Parameters
    ----------
    ex, ey : array_like
        The position error of each pose (m, world frame).
    sigma_x, sigma_y, cov_xy : array_like
        Its reported covariance (m, m, m^2; ``cov_xy`` None: 0), in the
        frame the trajectory was written in.
    rotation : float
        The rotation (rad) the trajectory was turned by before comparing
        (:func:`align_start`): the covariance turns with it.

    Returns
    -------
    dict
        ``n`` poses with a covariance; ``inside_2sigma`` (Mahalanobis
        distance <= 2; a Gaussian gives :data:`GAUSSIAN_ELLIPSE_2SIGMA`,
        86.5 %); ``inside_95`` (the 95 % ellipse, ``d^2 <= 5.99``);
        ``median_distance`` (1.18 for a Gaussian); ``median_sigma`` (the
        median of the larger axis's sigma, m).

    Examples
    --------
    >>> r = pose_coverage([0.1, 0.0, 3.0], [0.0, 0.1, 0.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0])
    >>> r["n"], round(r["inside_2sigma"], 3)
    (3, 0.667)
    """
    ex, ey, sx, sy = (np.asarray(a, dtype=float).ravel() for a in (ex, ey, sigma_x, sigma_y))
    cxy = np.zeros_like(sx) if cov_xy is None else np.asarray(cov_xy, dtype=float).ravel()
    if not (ex.shape == ey.shape == sx.shape == sy.shape == cxy.shape):
        raise ValueError("ex, ey, sigma_x, sigma_y and cov_xy must have one length")
    a2, d2, b2 = body_to_world_covariance(sx * sx, sy * sy, cxy, float(rotation))  # R S R^T for the rotation
    det = a2 * d2 - b2 * b2
    keep = np.isfinite(ex) & np.isfinite(ey) & np.isfinite(det) & (det > 0) & (a2 > 0)
    m2 = (d2 * ex * ex - 2 * b2 * ex * ey + a2 * ey * ey)[keep] / det[keep]
    n = int(keep.sum())
    if n == 0:
        return {"n": 0, "inside_2sigma": math.nan, "inside_95": math.nan, "median_distance": math.nan,
                "median_sigma": math.nan}
    big = np.sqrt(np.maximum(a2, d2))[keep]
    return {"n": n, "inside_2sigma": float(np.mean(m2 <= 4.0)), "inside_95": float(np.mean(m2 <= -2 * math.log(0.05))),
            "median_distance": float(np.median(np.sqrt(m2))), "median_sigma": float(np.median(big))}
