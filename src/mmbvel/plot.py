"""Figures for looking at what the estimator did: a frame with its spectrum and PSF, a speed trace.

matplotlib is an optional dependency (``pip install 'mmbvel[plot]'``); it is
imported inside each function, and the figures are drawn on an Agg canvas of
their own, so importing this module is cheap and no global pyplot state or
backend setting is touched.

Axes follow the project's image model: x (columns) to the right, y (rows)
downward, and in the spectrum omega_x to the right and omega_y downward, so
that a blur segment and its ridge look perpendicular on screen.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from . import physics
from .estimator import _spectrum as S

__all__ = ["plot_frame_spectrum", "plot_speeds"]

_MISSING = "plots need matplotlib: pip install 'mmbvel[plot]'"

# up-stroke (m1, gamma1) and return stroke (m2, gamma2)
_STROKE_COLOURS = ("#2ee62e", "#00c8ff")  # green, cyan: visible on magma and on white


def _new_figure(figsize):
    """A Figure on its own Agg canvas (no pyplot, no global backend change)."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise ImportError(_MISSING) from None
    fig = Figure(figsize=figsize, dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path


def _full_plane(P: np.ndarray, width: int) -> np.ndarray:
    """Mirror the estimator's half-plane spectrum to the full (omega_x, omega_y) plane.

    ``P`` is :func:`mmbvel.estimator._spectrum.power_spectrum` of an H x W
    frame: rows fftshifted (row ``H // 2`` is omega_y = 0), column j is
    omega_x = j / W; ``width`` is W, which the half plane alone does not fix.
    In the result, column c is omega_x = (c - W // 2) / W and row r is
    omega_y = (r - H // 2) / H; columns with omega_x < 0 use the symmetry of
    a real image's spectrum, ``P(-wx, -wy) = P(wx, wy)``.
    """
    h = P.shape[0]
    w = int(width)
    c = np.arange(w) - w // 2  # omega_x in bins
    neg_rows = (2 * (h // 2) - np.arange(h)) % h  # the row of -omega_y
    full = np.empty((h, w), dtype=P.dtype)
    pos = c >= 0
    full[:, pos] = P[:, c[pos]]
    full[:, ~pos] = P[neg_rows][:, -c[~pos]]
    return full


def _ridge_segment(gamma: float, r: float = 0.75):
    """End points of the line omega_y = gamma omega_x through the origin, long enough to cross the plane."""
    th = math.atan(gamma) if math.isfinite(gamma) else math.copysign(math.pi / 2, gamma)
    dx, dy = r * math.cos(th), r * math.sin(th)
    return (-dx, dx), (-dy, dy)


def _psf_vertices(u: float, v: float, vc: float, half_stroke_px: float):
    """The blur path p(t) of the image model, in pixels, for an ideal triangle stroke.

    In the half exposure T/2 the stroke moves ``h = vc T / 2`` (the
    half-stroke) and the ground ``u T / 2 = h u / vc`` along x, so both
    segments are ``h u / vc`` long in x with rises ``m1 dx`` and ``m2 dx``
    (m1 = (vc + v)/u, m2 = (v - vc)/u: paper eq. 6).
    """
    dx = half_stroke_px * u / vc
    dy1 = half_stroke_px * (vc + v) / vc  # = m1 * dx
    dy2 = half_stroke_px * (v - vc) / vc  # = m2 * dx
    return np.array([0.0, dx, 2 * dx]), np.array([0.0, dy1, dy1 + dy2])


def _fmt(x, digits=2):
    return "-" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def plot_frame_spectrum(
    frame,
    result,
    vc: float,
    path,
    *,
    true_uv=None,
    half_stroke_px: float = 40.0,
    unit: str = "km/h",
) -> Path:
    """Draw a frame, its power spectrum with the fitted ridge lines, and the blur path V.

    Three panels: the frame in grey; the log power spectrum as the estimator
    computes it (edge filter, Hann window, ``|FFT|^2``), mirrored to the full
    plane, with the ridge lines ``omega_y = gamma1 omega_x`` and
    ``omega_y = gamma2 omega_x`` of the estimate drawn over it; and the
    point spread function, the V-shaped blur path of slopes m1 and m2.
    The true lines and path are drawn dashed when ``true_uv`` is given.

    Parameters
    ----------
    frame : array_like
        Grey (H x W) or colour (H x W x 3, BGR) frame.
    result : EstimateResult
        The estimate of this frame. When it is not valid, its error text is
        shown in place of the fitted lines.
    vc : float
        Modulation speed, in the unit of u and v.
    path : str or path-like
        Where to write the PNG; parent folders are created.
    true_uv : (float, float), optional
        The true (u, v), for the dashed reference lines.
    half_stroke_px : float, optional
        The stroke amplitude vc T / 2 in pixels. The slopes fix only the
        shape of the V; this sets its drawn size.
    unit : str, optional
        The unit of vc, u and v, for the title.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ImportError
        If matplotlib is not installed.

    Notes
    -----
    A blur segment of slope m (dy/dx) puts a ridge through the origin of the
    spectrum along ``omega_y = gamma omega_x`` with ``gamma = -1/m``
    (paper eqs. 23-25); the estimator fits these two lines (eqs. 36-37) and
    turns their slopes into (u, v) (eqs. 7-8). omega_y is drawn downward,
    like y in the frame, so each ridge is visibly perpendicular to its
    segment.

    Examples
    --------
    >>> import mmbvel
    >>> from mmbvel.sim import load_texture, render_frame, SensorConfig
    >>> from mmbvel.plot import plot_frame_spectrum
    >>> sensor = SensorConfig(vc=25.0).with_half_stroke(40)
    >>> frame = render_frame(load_texture("polyhaven_asphalt_02"), sensor, u=40.0, v=2.0)
    >>> r = mmbvel.estimate(frame, vc=25.0)
    >>> plot_frame_spectrum(frame, r, 25.0, "spectrum.png", true_uv=(40.0, 2.0))  # doctest: +SKIP
    PosixPath('spectrum.png')
    """
    fig = _new_figure((15.0, 4.9))
    vc = float(vc)
    gray = S.to_gray_float(frame)
    valid = bool(getattr(result, "valid", False))
    ax_f, ax_s, ax_p = fig.subplots(1, 3, width_ratios=[1.25, 1.0, 1.0])
    _draw_frame(ax_f, gray)
    _draw_spectrum(fig, ax_s, gray, result if valid else None, vc, true_uv, getattr(result, "error", None))
    _draw_blur_path(ax_p, result if valid else None, vc, true_uv, half_stroke_px)
    fig.suptitle(_spectrum_title(result if valid else None, vc, true_uv, unit))
    return _save(fig, path)


def _log_spectrum(gray: np.ndarray):
    """The estimator's power spectrum of ``gray`` on the full plane, in log10, and its colour limits.

    Parameters
    ----------
    gray : ndarray
        The H x W grey frame.

    Returns
    -------
    logp : ndarray
        ``log10`` of the power (H x W, floored at 1e-12), laid out as
        :func:`_full_plane` gives it.
    lo, hi : float
        The 2nd and 99.8th percentiles of ``logp``: the colour scale.
    """
    P = S.power_spectrum(S.edge_filter(gray) * S.hann_window(gray.shape))
    full = _full_plane(P, gray.shape[1])
    logp = np.log10(np.maximum(full.astype(np.float64), 1e-12))
    lo, hi = np.percentile(logp, [2.0, 99.8])
    return logp, lo, hi


def _draw_frame(ax, gray: np.ndarray) -> None:
    """Draw the grey frame on ``ax``, its grey levels stretched over their 0.5-99.5 % range.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The frame's panel.
    gray : ndarray
        The H x W grey frame (0-255).
    """
    h, w = gray.shape
    # stretch the grey levels: a road frame spans a few dozen of the 256
    g_lo, g_hi = (float(q) for q in np.percentile(gray, [0.5, 99.5]))
    if g_hi > g_lo:
        ax.imshow(gray, cmap="gray", vmin=g_lo, vmax=g_hi, interpolation="nearest")
        ax.set_title(f"frame ({h} x {w} px, grey {g_lo:.0f}-{g_hi:.0f} stretched)")
    else:
        ax.imshow(gray, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
        ax.set_title(f"frame ({h} x {w} px)")
    ax.set_xlabel("x (px)")
    ax.set_ylabel("y (px, down)")


def _draw_spectrum(fig, ax, gray: np.ndarray, result, vc: float, true_uv, error) -> None:
    """Draw the log power spectrum of ``gray`` on ``ax`` with the fitted and true ridge lines.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure, for the colour bar.
    ax : matplotlib.axes.Axes
        The spectrum's panel.
    gray : ndarray
        The H x W grey frame.
    result : EstimateResult or None
        The valid estimate, whose ridge slopes gamma1 and gamma2 are drawn;
        None when there is none, and ``error`` is written in their place.
    vc : float
        Modulation speed, in the unit of u and v.
    true_uv : (float, float) or None
        The true (u, v), whose ridge lines are drawn dashed.
    error : str or None
        Why there is no valid estimate.
    """
    h, w = gray.shape
    logp, lo, hi = _log_spectrum(gray)
    # column c is omega_x = (c - W//2)/W, row r is omega_y = (r - H//2)/H
    dwx, dwy = 1.0 / w, 1.0 / h
    x0, x1 = (-(w // 2) - 0.5) * dwx, (w - 1 - w // 2 + 0.5) * dwx
    y0, y1 = (-(h // 2) - 0.5) * dwy, (h - 1 - h // 2 + 0.5) * dwy
    im = ax.imshow(
        logp, cmap="magma", vmin=lo, vmax=hi, extent=(x0, x1, y1, y0), origin="upper",
        interpolation="nearest", aspect="equal",
    )
    fig.colorbar(im, ax=ax, shrink=0.8, label="log10 power")
    ax.set_title("power spectrum (edge filtered, windowed)")
    ax.set_xlabel("omega_x (cycles/px)")
    ax.set_ylabel("omega_y (cycles/px, down)")

    if result is not None:
        for i, (g, name) in enumerate(((result.gamma1, "gamma1"), (result.gamma2, "gamma2"))):
            xs, ys = _ridge_segment(g)
            ax.plot(xs, ys, color=_STROKE_COLOURS[i], lw=1.6, alpha=0.85, label=f"fit {name} = {_fmt(g, 3)}")
    if true_uv is not None:
        g_true = physics.ridge_slopes_from_velocity(true_uv[0], true_uv[1], vc)
        for i, g in enumerate(g_true):
            xs, ys = _ridge_segment(g)
            ax.plot(xs, ys, color="white", lw=1.1, ls=(0, (4, 4)), label="true" if i == 0 else None)
    if result is None:
        ax.text(
            0.5, 0.5, "\n".join(textwrap.wrap(f"not valid: {error or 'no estimate'}", 34)), transform=ax.transAxes,
            ha="center", va="center", fontsize=9, color="black",
            bbox=dict(boxstyle="round", facecolor="white", alpha=0.85),
        )
    ax.set_xlim(x0, x1)
    ax.set_ylim(y1, y0)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8, facecolor="0.75")


def _draw_blur_path(ax, result, vc: float, true_uv, half_stroke_px: float) -> None:
    """Draw the blur path V (the PSF) of the estimate and of the truth on ``ax``, in pixels.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The PSF's panel.
    result : EstimateResult or None
        The valid estimate, whose two strokes are drawn; None for none.
    vc : float
        Modulation speed, in the unit of u and v.
    true_uv : (float, float) or None
        The true (u, v), whose path is drawn dashed.
    half_stroke_px : float
        The stroke amplitude vc T / 2 in pixels: the drawn size of the V.
    """
    drawn = False
    if result is not None:
        px, py = _psf_vertices(result.u, result.v, vc, half_stroke_px)
        for i in range(2):
            m = result.m1 if i == 0 else result.m2
            ax.plot(px[i:i + 2], py[i:i + 2], color=_STROKE_COLOURS[i], lw=3.0, solid_capstyle="round",
                    label=f"fit m{i + 1} = {_fmt(m, 3)}")
        drawn = True
    if true_uv is not None:
        u_t, v_t = float(true_uv[0]), float(true_uv[1])
        px, py = _psf_vertices(u_t, v_t, vc, half_stroke_px)
        m_true = physics.slopes_from_velocity(u_t, v_t, vc)
        ax.plot(px, py, color="black", lw=1.3, ls=(0, (4, 3)),
                label=f"true m1, m2 = {_fmt(m_true[0], 3)}, {_fmt(m_true[1], 3)}")
        drawn = True
    ax.plot([0.0], [0.0], "o", color="black", ms=4)
    if result is None:
        ax.text(0.5, 0.92, "no estimate", transform=ax.transAxes, ha="center", va="top", fontsize=9)
    ax.set_aspect("equal", adjustable="datalim")
    ax.invert_yaxis()
    ax.grid(True, lw=0.5, alpha=0.5)
    ax.set_title(f"blur path (PSF), half-stroke {half_stroke_px:g} px")
    ax.set_xlabel("x (px)")
    ax.set_ylabel("y (px, down)")
    if drawn:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=8)


def _spectrum_title(result, vc: float, true_uv, unit: str) -> str:
    """The figure's title: the estimate with its sigmas (or that there is none), and the truth when known.

    Parameters
    ----------
    result : EstimateResult or None
        The valid estimate; None for none.
    vc : float
        Modulation speed.
    true_uv : (float, float) or None
        The true (u, v).
    unit : str
        The unit of vc, u and v.

    Returns
    -------
    str
    """
    if result is not None:
        title = (
            f"u = {_fmt(result.u)} ± {_fmt(result.sigma_u)} {unit},  "
            f"v = {_fmt(result.v)} ± {_fmt(result.sigma_v)} {unit}  (vc = {vc:g} {unit}, {result.method})"
        )
    else:
        title = f"no valid estimate (vc = {vc:g} {unit})"
    if true_uv is not None:
        title += f"   true u = {float(true_uv[0]):.2f}, v = {float(true_uv[1]):.2f}"
    return title


def _as_float_array(name, x, n=None):
    a = np.array([np.nan if e is None else e for e in np.atleast_1d(np.asarray(x, dtype=object))], dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional")
    if n is not None and a.size != n:
        raise ValueError(f"{name} has {a.size} values, t has {n}")
    return a


def plot_speeds(t, u_true, v_true, u_est, v_est, sigma_u, sigma_v, path, *, unit: str = "km/h") -> Path:
    """Plot true and estimated u and v over time, the estimates with +-2 sigma error bars.

    Parameters
    ----------
    t : array_like
        Frame times in seconds.
    u_true, v_true : array_like
        The true speeds (None or nan where unknown).
    u_est, v_est : array_like
        The estimates; None or nan for invalid frames, which are left out
        and marked with a red cross at the bottom of each panel.
    sigma_u, sigma_v : array_like
        One-sigma uncertainties of the estimates (None or nan: no bar).
    path : str or path-like
        Where to write the PNG; parent folders are created.
    unit : str, optional
        Unit of the speeds, for the axis labels.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    ValueError
        If the arrays differ in length.

    Examples
    --------
    >>> from mmbvel.plot import plot_speeds
    >>> t = [0.0, 0.1, 0.2]
    >>> plot_speeds(t, [10, 11, 12], [0, 1, 0], [10.2, None, 12.1], [0.1, None, -0.2],
    ...             [0.1, None, 0.1], [0.05, None, 0.05], "speeds.png")  # doctest: +SKIP
    PosixPath('speeds.png')
    """
    t = _as_float_array("t", t)
    n = t.size
    series = {
        name: _as_float_array(name, x, n)
        for name, x in (("u_true", u_true), ("v_true", v_true), ("u_est", u_est), ("v_est", v_est),
                        ("sigma_u", sigma_u), ("sigma_v", sigma_v))
    }
    fig = _new_figure((9.0, 6.4))
    axes = fig.subplots(2, 1, sharex=True)
    ok = np.isfinite(series["u_est"]) & np.isfinite(series["v_est"])
    bad = ~ok
    for ax, q in zip(axes, ("u", "v")):
        truth, est, sig = series[f"{q}_true"], series[f"{q}_est"], series[f"sigma_{q}"]
        ax.plot(t, truth, color="black", lw=1.4, label=f"true {q}")
        yerr = 2.0 * np.abs(np.where(np.isfinite(sig), sig, 0.0))
        if ok.any():
            ax.errorbar(
                t[ok], est[ok], yerr=yerr[ok], fmt="o", ms=3.5, color="tab:blue", ecolor="tab:blue",
                elinewidth=1.0, capsize=2.0, label=f"estimated {q} ± 2σ",
            )
        if bad.any():
            ax.plot(t[bad], np.full(bad.sum(), 0.03), "x", color="tab:red", ms=7, mew=1.8,
                    transform=ax.get_xaxis_transform(), clip_on=False,
                    label=f"invalid frame ({int(bad.sum())})")
        ax.set_ylabel(f"{q} ({unit})")
        ax.grid(True, lw=0.5, alpha=0.5)
        ax.legend(loc="best", fontsize=8)
    axes[0].set_title("longitudinal speed u (along +x)")
    axes[1].set_title("lateral speed v (along +y, down the image)")
    axes[1].set_xlabel("t (s)")
    if n:
        eu = np.abs(series["u_est"] - series["u_true"])[ok]
        ev = np.abs(series["v_est"] - series["v_true"])[ok]
        if eu.size:
            fig.suptitle(
                f"{int(ok.sum())}/{n} frames valid, mean |u error| {np.nanmean(eu):.2f} {unit}, "
                f"mean |v error| {np.nanmean(ev):.2f} {unit}"
            )
        else:
            fig.suptitle(f"0/{n} frames valid")
    return _save(fig, path)
