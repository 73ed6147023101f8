"""The report's figures: one function per section, each yielding (file name, matplotlib figure) pairs.

The functions take the section's typed result, the run's
:class:`~mmbvel.report.PaperSettings` and ``matplotlib.pyplot``; the caller
(:func:`mmbvel.report.plot_figures`) imports matplotlib, saves each figure
as it comes and closes it. Nothing here imports matplotlib itself.
"""

from __future__ import annotations

import numpy as np

from ..estimator import DEFAULT_METHOD
from ._experiments import ENVIRONMENTS, Textures, environment_air, environment_ground, paper_sensor, sequence_origins
from ._quoted import PAPER_TABLE_III, PAPER_TABLE_IV

__all__ = ["plot_fig8", "plot_accuracy", "plot_table3", "plot_fig13", "plot_table6", "plot_optimal_vc"]


def plot_fig8(r, settings, plt):
    """Fig. 8 (a)-(c): the three error-propagation ratios against u, one curve per vc."""
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    titles = ("(a) |sigma_u / sigma_alpha|", f"(b) |sigma_v / sigma_alpha|, v = {r.v_b:g} km/h",
              "(c) |sigma_v / sigma_beta|")
    for ax, key, title in zip(axes, ("su_sa", "sv_sa", "sv_sb"), titles):
        for vc, c in r.curves.items():
            ax.plot(r.u_grid, getattr(c, key), label=f"vc = {vc:g}")
        ax.set_title(title)
        ax.set_xlabel("u (km/h)")
        ax.set_yscale("log")
    axes[0].set_ylabel("km/h per rad")
    axes[0].legend(fontsize=8)
    yield "fig8_error_propagation.png", fig


def plot_accuracy(r, settings, plt):
    """Table IV as a plot: mean |e_u| per speed band, the paper's beside each method and stand-in."""
    from ..bench.accuracy import BANDS

    fig, ax = plt.subplots(figsize=(7, 3.8))
    mids = [(lo + min(hi, 100)) / 2 for lo, hi in BANDS]
    ax.plot(mids, [p[0] for p in PAPER_TABLE_IV.values()], "ks-", label="paper Table IV")
    for sc, ls in (("mechanism", "-"), ("ideal", "--")):
        for m in ("weighted", DEFAULT_METHOD):
            per_band = r.scenario(sc).per_band
            ys = [per_band.get((m, lo, int(round(hi))), {}).get("eu_mean", np.nan) for lo, hi in BANDS]
            ax.plot(mids, ys, ls, marker="o", label=f"{m} ({'cam' if sc == 'mechanism' else sc})")
    ax.set_xlabel("speed band centre (km/h)")
    ax.set_ylabel("mean |e_u| (km/h)")
    ax.set_title("Table IV: longitudinal error by speed band")
    ax.legend(fontsize=8)
    yield "table4_speed_bands.png", fig


def plot_table3(r, settings, plt):
    """One simulated frame of each environment (like the paper's Figs. 18-21 (a)); re-rendered, not from ``r``."""
    from ..sim import MotionState, render_weather_frame

    tex = Textures()(settings.textures[0])
    sensor = paper_sensor()
    fig, axes = plt.subplots(1, len(ENVIRONMENTS), figsize=(4 * len(ENVIRONMENTS), 3.2))
    for ax, env in zip(axes, ENVIRONMENTS):
        rng = np.random.default_rng([settings.seed, 18, ENVIRONMENTS.index(env)])
        ground, around = environment_ground(env, tex, rng)
        u = PAPER_TABLE_III[env][0]
        origin = sequence_origins(rng, tex.shape, u, 0.0, 1, sensor.scale, around=around, spread=60.0)[0]
        frame = render_weather_frame(ground, sensor, MotionState(u=u, origin=origin),
                                     particles=environment_air(env, sensor.shape, [settings.seed, 18]), rng=1)
        ax.imshow(frame, cmap="gray", vmin=0, vmax=255)
        ax.set_title(f"{env}, u = {u:g} km/h", fontsize=9)
        ax.axis("off")
    yield "table3_environments.png", fig


def plot_fig13(r, settings, plt):
    """Fig. 13: maps of |e_u| and |e_v| over roll amplitude and frequency, the default method."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, e, title in zip(axes, (r.e_u, r.e_v), ("|e_u| (km/h)", "|e_v| (km/h)")):
        im = ax.imshow(e[DEFAULT_METHOD], origin="lower", aspect="auto", cmap="viridis",
                       extent=(r.frequencies_rpm[0], r.frequencies_rpm[-1], r.amplitudes_deg[0],
                               r.amplitudes_deg[-1]))
        fig.colorbar(im, ax=ax)
        ax.set_xlabel("roll frequency (r/min)")
        ax.set_ylabel("roll amplitude (deg)")
        ax.set_title(f"Fig. 13: {title}, u = 30 km/h, {DEFAULT_METHOD}")
    yield "fig13_roll_vibration.png", fig


def _plot_drive(name, d, plt):
    """One drive of Figs. 25-27: velocity, path and position error against the distance travelled."""
    c = d.curves
    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    ax = axes[0]
    ax.plot(c.truth_t, c.truth_u * 3.6, "k", lw=1, label="truth u")
    ax.plot(c.t, c.u * 3.6, lw=0.8, label="MMB u")
    ax.plot(c.t, c.enc_speed * 3.6, lw=0.6, alpha=0.7, label="encoder")
    ax.plot(c.truth_t, c.truth_v * 3.6, "k--", lw=1, label="truth v")
    ax.plot(c.t, c.v * 3.6, lw=0.8, label="MMB v")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("km/h")
    ax.set_title(f"{name}: velocity")
    ax.legend(fontsize=7)
    ax = axes[1]
    ax.plot(c.truth_x, c.truth_y, "k", lw=1.5, label="truth")
    ax.plot(c.x, c.y, lw=1, label="MMB + gyro")
    ax.plot(c.enc_x, c.enc_y, lw=1, label="encoder + gyro")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("X (m)")
    ax.set_ylabel("Y (m)")
    ax.set_title(f"{name}: path ({d.distance_m:.0f} m)")
    ax.legend(fontsize=7)
    ax = axes[2]
    ax.plot(c.err_dist, c.err, label="MMB + gyro")
    ax.plot(c.enc_err_dist, c.enc_err, label="encoder + gyro")
    ax.set_xlabel("distance travelled (m)")
    ax.set_ylabel("position error (m)")
    ax.set_title(f"{name}: position error")
    ax.legend(fontsize=7)
    return fig


def plot_table6(r, settings, plt):
    """Figs. 25-27: one figure per drive."""
    for name, d in r.drives.items():
        fig_no = {"circle1": "fig25", "circle5": "fig26", "urban": "fig27"}.get(name, name)
        yield f"{fig_no}_{name}.png", _plot_drive(name, d, plt)


def plot_optimal_vc(r, settings, plt):
    """Eq. 22: mean |e_u| and |e_v| against u, vc fixed and adapted."""
    us = list(r.speeds)
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for mode, mk in (("fixed", "o-"), ("adaptive", "s-")):
        runs = [getattr(r.speeds[u], mode) for u in us]
        ax.plot(us, [run.e_u.mean for run in runs], mk, label=f"|e_u|, vc {mode}")
        ax.plot(us, [run.e_v.mean for run in runs], mk.replace("-", "--"), label=f"|e_v|, vc {mode}")
    ax.set_xlabel("u (km/h)")
    ax.set_ylabel("mean error (km/h)")
    ax.set_title("eq. 22: vc fixed at 25 km/h vs adapted to u")
    ax.legend(fontsize=8)
    yield "eq22_adaptive_vc.png", fig
