"""Figures for a whole drive: speeds over time, the paths on a map, position error over distance, the sigmas' calibration.

Like :mod:`mmbvel.plot`, matplotlib is optional (``pip install
'mmbvel[plot]'``), imported inside each function, and every figure is drawn
on an Agg canvas of its own: no pyplot state, no backend change.

Each function takes the truth and a mapping ``label -> (t, values)`` (or
``label -> (x, y)``) of the methods to draw, so any subset of MMB, the wheel
encoder and phase correlation can be shown; NaN values are left as gaps.
Units: SI (s, m, m/s); world X, Y with heading counter-clockwise from +X;
u forward, v leftward.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .plot import _new_figure, _save

__all__ = ["plot_drive_speed", "plot_drive_lateral_speed", "plot_drive_paths", "plot_error_over_distance",
           "plot_sigma_calibration"]

#: colours by method label; anything else takes the next matplotlib default
METHOD_COLOURS = {"truth": "black", "MMB": "tab:blue", "encoder": "tab:orange", "phase correlation": "tab:green"}


def _colour(label, k):
    return METHOD_COLOURS.get(label, f"C{(k + 4) % 10}")


def _pairs(series):
    out = {}
    for label, (a, b) in dict(series).items():
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        if a.shape != b.shape or a.ndim != 1:
            raise ValueError(f"{label!r}: the two arrays must be 1-D of one length, got {a.shape} and {b.shape}")
        out[label] = (a, b)
    return out


def _time_plot(t_truth, y_truth, series, path, *, ylabel, title, unit):
    t_truth = np.asarray(t_truth, dtype=float)
    y_truth = np.asarray(y_truth, dtype=float)
    series = _pairs(series)
    fig = _new_figure((9.5, 4.2))
    ax = fig.subplots()
    ax.plot(t_truth, y_truth, color="black", lw=1.6, label="truth", zorder=3)
    for k, (label, (t, y)) in enumerate(series.items()):
        style = dict(lw=1.0, alpha=0.9) if t.size > 400 else dict(lw=1.0, marker="o", ms=2.5, alpha=0.9)
        ax.plot(t, y, color=_colour(label, k), label=label, **style)
        bad = ~np.isfinite(y)
        if bad.any():
            ax.plot(t[bad], np.full(int(bad.sum()), 0.03), "x", color=_colour(label, k), ms=6, mew=1.5,
                    transform=ax.get_xaxis_transform(), clip_on=False, label=f"{label}: invalid ({int(bad.sum())})")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"{ylabel} ({unit})")
    ax.set_title(title)
    ax.grid(True, lw=0.5, alpha=0.5)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def plot_drive_speed(t_truth, u_truth, series, path, *, unit: str = "m/s") -> Path:
    """Forward speed u over time: the truth and each method.

    Parameters
    ----------
    t_truth, u_truth : array_like
        Truth times (s) and forward speed.
    series : mapping
        ``label -> (t, u)`` per method; NaN for invalid samples, which are
        left as gaps and marked with crosses at the bottom. The labels
        ``"MMB"``, ``"encoder"`` and ``"phase correlation"`` get fixed colours.
    path : str or path-like
        Where to write the PNG; parent folders are created.
    unit : str, optional
        Unit of the speeds, for the label.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ImportError
        If matplotlib is not installed.

    Examples
    --------
    >>> from mmbvel.plot_drive import plot_drive_speed
    >>> plot_drive_speed([0, 1, 2], [10, 11, 12], {"MMB": ([0, 1, 2], [10.1, 11.0, 11.9])},
    ...                  "speed.png")  # doctest: +SKIP
    PosixPath('speed.png')
    """
    return _time_plot(t_truth, u_truth, series, path, ylabel="forward speed u", unit=unit,
                      title="forward speed u (paper Fig. 25(a))")


def plot_drive_lateral_speed(t_truth, v_truth, series, path, *, unit: str = "m/s") -> Path:
    """Lateral speed v (positive to the left) over time: the truth and each method.

    Parameters are those of :func:`plot_drive_speed`, with v in place of u.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    """
    return _time_plot(t_truth, v_truth, series, path, ylabel="lateral speed v (left +)", unit=unit,
                      title="lateral speed v (paper Fig. 25(b))")


def plot_drive_paths(x_truth, y_truth, paths, path) -> Path:
    """The paths on a map (X east, Y north, equal axes), the start marked.

    Parameters
    ----------
    x_truth, y_truth : array_like
        The true path (m).
    paths : mapping
        ``label -> (x, y)`` per method (m).
    path : str or path-like
        Where to write the PNG.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    """
    xt = np.asarray(x_truth, dtype=float)
    yt = np.asarray(y_truth, dtype=float)
    paths = _pairs(paths)
    fig = _new_figure((7.5, 7.0))
    ax = fig.subplots()
    ax.plot(xt, yt, color="black", lw=2.0, label="truth", zorder=3)
    for k, (label, (x, y)) in enumerate(paths.items()):
        ax.plot(x, y, color=_colour(label, k), lw=1.2, label=label)
        fin = np.isfinite(x) & np.isfinite(y)
        if fin.any():
            ax.plot(x[fin][-1], y[fin][-1], "s", color=_colour(label, k), ms=5)
    if xt.size:
        ax.plot(xt[0], yt[0], "o", color="black", ms=7, label="start")
        ax.plot(xt[-1], yt[-1], "s", color="black", ms=6, label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_title("paths (paper Figs. 25(d), 27)")
    ax.grid(True, lw=0.5, alpha=0.5)
    ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def plot_error_over_distance(series, path, *, target_percent: float | None = 0.2, min_distance: float = 10.0) -> Path:
    """Position error against distance travelled, in metres and in % of the distance.

    Parameters
    ----------
    series : mapping
        ``label -> (distance, error)`` per method (m, m): the ``series`` of
        :func:`mmbvel.evaluation.position_errors`.
    path : str or path-like
        Where to write the PNG.
    target_percent : float or None, optional
        A target error as % of distance, drawn dashed on both panels.
    min_distance : float, optional
        The % panel starts here (m): the ratio is meaningless at the start.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    """
    series = _pairs(series)
    fig = _new_figure((9.5, 6.4))
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    s_max = 0.0
    for k, (label, (s, e)) in enumerate(series.items()):
        c = _colour(label, k)
        ax_m.plot(s, e, color=c, lw=1.2, label=label)
        far = s >= min_distance
        if far.any():
            ax_p.plot(s[far], 100.0 * e[far] / s[far], color=c, lw=1.2, label=label)
        if s.size:
            s_max = max(s_max, float(np.nanmax(s)))
    if target_percent is not None and s_max > 0:
        d = np.array([0.0, s_max])
        ax_m.plot(d, d * target_percent / 100.0, color="tab:red", ls="--", lw=1.0, label=f"{target_percent:g} % of distance")
        ax_p.axhline(target_percent, color="tab:red", ls="--", lw=1.0, label=f"target {target_percent:g} %")
    ax_m.set_ylabel("position error (m)")
    ax_m.set_title("position error over distance travelled")
    ax_p.set_ylabel("error (% of distance)")
    ax_p.set_xlabel(f"distance travelled (m; % panel from {min_distance:g} m)")
    for ax in (ax_m, ax_p):
        ax.grid(True, lw=0.5, alpha=0.5)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=8)
    return _save(fig, path)


def plot_sigma_calibration(ratios, path, *, title: str = "are the sigmas honest?") -> Path:
    """Observed against expected coverage: the share of errors within k sigma against a Gaussian's, for k in 0-3.5.

    Parameters
    ----------
    ratios : mapping
        ``label -> |error| / sigma`` per stream (for example ``"u"`` and
        ``"v"``: the ``series["ratio"]`` of
        :func:`mmbvel.evaluation.sigma_coverage`).
    path : str or path-like
        Where to write the PNG.
    title : str, optional

    Returns
    -------
    pathlib.Path
        ``path``.

    Notes
    -----
    On the diagonal the sigmas are honest; below it they are too small (the
    errors lie beyond their sigmas more often than a Gaussian's would), above
    it too wide. The marks are 1, 2 and 3 sigma.

    Raises
    ------
    ImportError
        If matplotlib is not installed.
    """
    from math import erf, sqrt

    k = np.linspace(0.0, 3.5, 141)
    expected = np.array([erf(x / sqrt(2.0)) for x in k])
    fig = _new_figure((5.6, 5.2))
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1], color="black", lw=1.0, ls="--", label="honest (Gaussian)")
    marks = [int(np.argmin(np.abs(k - m))) for m in (1.0, 2.0, 3.0)]
    for j, (label, r) in enumerate(dict(ratios).items()):
        r = np.sort(np.asarray(r, dtype=float))
        r = r[np.isfinite(r)]
        if not r.size:
            continue
        observed = np.searchsorted(r, k, side="right") / r.size
        c = f"C{j}"
        ax.plot(expected, observed, color=c, lw=1.4, label=f"{label} ({r.size} frames)")
        ax.plot(expected[marks], observed[marks], "o", color=c, ms=4)
    ax.set_xlabel("expected share within k sigma (Gaussian)")
    ax.set_ylabel("observed share within k sigma")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_title(title)
    ax.grid(True, lw=0.5, alpha=0.5)
    ax.legend(loc="upper left", fontsize=8)
    return _save(fig, path)
