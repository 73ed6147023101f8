"""The figure of ``mmbvel design``: sigma against u for a design and its recommendation, the bound beside them.

Like :mod:`mmbvel.plot`, matplotlib is optional (``pip install
'mmbvel[plot]'``), imported inside the function, and the figure is drawn on
an Agg canvas of its own.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .plot import _new_figure, _save

__all__ = ["plot_design"]


def plot_design(path, prediction, *, recommendation=None, unit: str = "km/h") -> Path:
    """Write a PNG: sigma_u / u (%) and sigma_v against u, predicted (solid) and at the bound (dashed).

    Parameters
    ----------
    path : path-like
        The PNG to write.
    prediction : DesignPrediction
        The design's (:func:`mmbvel.design.predict`).
    recommendation : Recommendation, optional
        Adds the recommended fixed vc (its check on rendered frames) and a
        voice coil's schedule vc(u).
    unit : str
        The speed unit, for the labels.

    Returns
    -------
    Path
    """
    fig = _new_figure((9.0, 3.8))
    ax_u, ax_v = fig.subplots(1, 2)
    d = prediction.design
    u = prediction.u
    pos = u > 0
    label = f"design: vc {d.vc:.3g}, H {d.half_stroke:.3g} px"
    su = np.array([p.sigma_u for p in prediction.points])
    cu = np.array([p.crb_u for p in prediction.points])
    ax_u.plot(u[pos], 100 * su[pos] / u[pos], "o-", color="tab:blue", label=label)
    ax_u.plot(u[pos], 100 * cu[pos] / u[pos], "--", color="tab:blue", alpha=0.7, label="its Cramer-Rao bound")
    ax_v.plot(u, [p.sigma_v for p in prediction.points], "o-", color="tab:blue", label=label)
    ax_v.plot(u, [p.crb_v for p in prediction.points], "--", color="tab:blue", alpha=0.7, label="its bound")
    if recommendation is not None and recommendation.check is not None:
        c = recommendation.check
        uc = c.u
        lab = f"recommended vc {c.design.vc:.3g}"
        ax_u.plot(uc, 100 * c.sigma_u / uc, "s-", color="tab:orange", label=lab)
        ax_u.plot(uc, 100 * c.crb_u / uc, "--", color="tab:orange", alpha=0.7)
        ax_v.plot(uc, [p.sigma_v for p in c.points], "s-", color="tab:orange", label=lab)
        ax_v.plot(uc, [p.crb_v for p in c.points], "--", color="tab:orange", alpha=0.7)
        s = recommendation.vc
        ax_u.plot(s.speeds, 100 * s.schedule_sigma_u / s.speeds, "^:", color="tab:green",
                  label="voice coil, vc(u) scheduled")
        ax_v.plot(s.speeds, s.schedule_sigma_v, "^:", color="tab:green", label="vc(u) scheduled")
    ax_u.set_xlabel(f"u ({unit})")
    ax_u.set_ylabel("sigma_u / u (%)")
    ax_u.set_ylim(bottom=0)
    ax_v.set_ylim(bottom=0)
    ax_v.set_xlabel(f"u ({unit})")
    ax_v.set_ylabel(f"sigma_v ({unit})")
    for ax in (ax_u, ax_v):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{prediction.texture}: {d.shape[0]} x {d.shape[1]} px, noise {d.noise_sigma:g}", fontsize=9)
    return _save(fig, path)
