"""The paper, reproduced: every table and figure of Lee, Kim & Kim (2017) recomputed here, beside the published value.

Each ``experiment_*`` function runs one of the paper's results on simulated
stand-ins (the paper's are road experiments) and returns plain data: dicts
of numbers and arrays, seeded, so a run is reproducible. :func:`run_paper`
runs them all; :func:`format_markdown` writes the report's text and
:func:`plot_figures` its figures (matplotlib is imported there only).

The paper's numbers are quoted in the ``PAPER_*`` constants below, each with
its table; they are printed next to the results and never used as results.
"""

from __future__ import annotations

import math
import platform
import time
from dataclasses import dataclass, field, replace

import numpy as np

from .. import physics
from ..estimator import DEFAULT_METHOD, METHODS, Estimator

__all__ = [
    "PAPER_VC_KMH",
    "PAPER_TABLE_I",
    "PAPER_TABLE_II",
    "PAPER_TABLE_III",
    "PAPER_TABLE_IV",
    "PAPER_TABLE_V",
    "PAPER_TABLE_VI",
    "PaperSettings",
    "PaperReport",
    "settings_for",
    "experiment_fig8",
    "experiment_table1",
    "experiment_accuracy",
    "experiment_table3",
    "experiment_table5",
    "experiment_fig13",
    "experiment_table6",
    "experiment_optimal_vc",
    "run_paper",
    "format_markdown",
    "plot_figures",
    "environment_info",
    "SECTIONS",
]

# --------------------------------------------------------------------------- the paper's numbers, quoted
#: Sec. V-A: "In the experiment, we fixed the modulation speed to 25 km/h."
PAPER_VC_KMH = 25.0

#: Table I, calculation time on a 256 x 192 frame: (CPU, method, operating system, average time in ms).
PAPER_TABLE_I = (
    ("Qualcomm MSM8974 Snapdragon 800", "MMB", "Android 5.0", 22.5),
    ("Qualcomm MSM8996 Snapdragon 820", "MMB", "Android 6.0", 13.4),
    ("Samsung Exynos5422", "MMB", "Ubuntu 15.04", 15.2),
    ("Intel i7-6700HQ", "MMB", "Windows 7 64 bit", 6.3),
    ("Intel i7-6700HQ", "Libviso2", "Windows 7 64 bit", 32.3),
)

#: Table II, comparison of the regression techniques: method -> (average error, standard deviation of
#: error), km/h. Keys are this project's method names for the paper's "Regression", "Boundary
#: constraints", "Weighted regression" and "Combination".
PAPER_TABLE_II = {
    "regression": (1.61, 1.38),
    "constrained": (1.38, 1.05),
    "weighted": (0.98, 0.90),
    "combined": (0.94, 0.88),
}
PAPER_TABLE_II_NAMES = {"regression": "Regression", "constrained": "Boundary constraints",
                        "weighted": "Weighted regression", "combined": "Combination"}

#: Table III, environmental effects: environment -> (u_true km/h, |e_m1|, |e_m2|, |e_alpha|, |e_beta| in
#: degrees, |e_u|, |e_v| in km/h); v_true taken as zero (coasting without steering).
PAPER_TABLE_III = {
    "snowy": (20.0, 2.01, 0.56, 0.81, 0.67, 0.58, 0.96),
    "rainy": (68.0, 2.24, 1.30, 0.59, 0.58, 2.00, 4.73),
    "white ground paintings": (41.0, 1.50, 1.60, 0.80, 0.24, 1.20, 0.18),
    "doubled centerline": (22.0, 2.25, 2.51, 0.27, 1.23, 0.21, 0.78),
}

#: Table IV, longitudinal velocity error by speed range (km/h): (average error km/h, standard deviation
#: km/h, average percentage error %).
PAPER_TABLE_IV = {
    (0, 20): (0.35, 0.33, 1.72),
    (20, 40): (0.73, 0.23, 2.01),
    (40, 60): (0.97, 0.36, 2.15),
    (60, 80): (1.42, 0.50, 2.03),
    (80, 100): (2.13, 0.95, 2.35),
}

#: Table V, lateral velocity error with the camera rotated by theta_offset (deg): (average velocity error
#: km/h, its standard deviation km/h, average side-slip angle error deg, its standard deviation deg).
PAPER_TABLE_V = {
    0: (0.35, 0.31, 0.46, 0.39),
    5: (0.46, 0.32, 0.60, 0.35),
    10: (0.69, 0.51, 0.46, 0.38),
    15: (0.83, 0.73, 0.28, 0.21),
}

#: Table VI, dead reckoning on the urban drive of 2.95 km: method -> (average error, RMSE, maximum error), m.
PAPER_TABLE_VI = {
    "MMB": (3.24, 3.91, 8.0),
    "MVO": (24.22, 31.59, 82.0),
    "SVO": (4.88, 5.61, 12.0),
    "Encoder": (5.88, 7.35, 18.0),
}
PAPER_TABLE_VI_DISTANCE_M = 2950.0

#: Sec. IV / Fig. 13: roll vibration from 0.3 to 2.7 deg and 600 to 11 400 r/min at u = 30 km/h, no side-slip.
PAPER_FIG13 = {"amplitude_deg": (0.3, 2.7), "frequency_rpm": (600.0, 11400.0), "u_kmh": 30.0}

_KMH = 1.0 / 3.6
_FPS = 30.0
_HALF_STROKE = 40.0  # px at vc = 25 km/h: the accuracy benchmark's middle stroke
_NOISE = 2.0


# --------------------------------------------------------------------------- settings
@dataclass(frozen=True)
class PaperSettings:
    """Sample sizes of every experiment (see :func:`settings_for`)."""

    quick: bool = False
    seed: int = 2017
    textures: tuple = ()
    accuracy_speeds: int = 20
    accuracy_frames: int = 3
    speed_repeats: int = 2000
    speed_stream: int = 2000
    env_cases: int = 14
    env_frames: int = 4
    rotation_cases: int = 14
    rotation_frames: int = 4
    roll_grid: int = 5
    roll_frames: int = 6
    optvc_speeds: tuple = (10.0, 30.0, 50.0, 70.0, 90.0)
    optvc_cases: int = 14
    optvc_frames: int = 8
    fig8_samples: int = 20000
    drives: tuple = (("circle1", None), ("circle5", None), ("urban", None))
    drive_standstill: float = 5.0


#: Length of each drive of Table VI, s: the circle of 20 m at 20 km/h once and five times, the urban loop twice.
_DRIVE_SECONDS = {"circle1": 22.62, "circle5": 5 * 22.62, "urban": 2 * 150.0}

_QUICK_TEXTURES = ("polyhaven_asphalt_02", "polyhaven_asphalt_floor", "skimage_gravel", "procedural")


def settings_for(*, quick: bool = False, seed: int = 2017, scale: float = 1.0) -> PaperSettings:
    """The sample sizes of a full or ``quick`` run, optionally shrunk by ``scale`` (0 < scale <= 1, for tests).

    The full run uses every bundled road photo plus a procedural asphalt;
    the quick run four of them and fewer speeds and frames, and drives the
    second circle for two laps and the urban loop for 60 s. ``scale``
    shrinks the counts and the drives further (at least one of each).
    """
    from ..sim import list_textures

    if not 0 < scale <= 1:
        raise ValueError(f"scale must lie in (0, 1], got {scale!r}")
    if quick:
        s = PaperSettings(quick=True, seed=seed, textures=_QUICK_TEXTURES, accuracy_speeds=10, accuracy_frames=2,
                          speed_repeats=200, speed_stream=100, env_cases=6, env_frames=3, rotation_cases=6,
                          rotation_frames=3, roll_grid=5, roll_frames=2, optvc_cases=4, optvc_frames=5,
                          fig8_samples=4000, drives=(("circle1", None), ("circle5", 2 * 22.62), ("urban", 60.0)),
                          drive_standstill=3.0)
    else:
        s = PaperSettings(quick=False, seed=seed, textures=tuple(list_textures()) + ("procedural",))
    if scale < 1:
        def n(x, lo=1):
            return max(lo, int(round(x * scale)))

        drives = tuple((name, max(1.0, (d or _DRIVE_SECONDS[name]) * scale)) for name, d in s.drives)
        s = replace(s, textures=s.textures[: n(len(s.textures), 2)], accuracy_speeds=n(s.accuracy_speeds, 5),
                    accuracy_frames=n(s.accuracy_frames, 2), speed_repeats=n(s.speed_repeats, 20),
                    speed_stream=n(s.speed_stream, 20), env_cases=n(s.env_cases, 2), env_frames=n(s.env_frames, 2),
                    rotation_cases=n(s.rotation_cases, 2), rotation_frames=n(s.rotation_frames, 2),
                    roll_grid=max(2, min(s.roll_grid, n(s.roll_grid, 2))), roll_frames=1,
                    optvc_cases=1, optvc_frames=n(s.optvc_frames, 3), fig8_samples=n(s.fig8_samples, 500),
                    drives=tuple(drives), drive_standstill=min(s.drive_standstill, 1.0))
    return s


# --------------------------------------------------------------------------- helpers
def _progress(progress, iterable, desc, total=None):
    return progress(iterable, desc=desc, total=total) if progress else iterable


class _Textures:
    """Ground textures by name, loaded once; ``"procedural"`` is a seeded procedural asphalt."""

    def __init__(self):
        self._cache = {}

    def __call__(self, name):
        if name not in self._cache:
            from ..sim import load_texture, procedural_asphalt

            self._cache[name] = procedural_asphalt(seed=7) if name == "procedural" else load_texture(name)
        return self._cache[name]


def _sensor(vc=PAPER_VC_KMH, **kw):
    from ..sim import SensorConfig

    return SensorConfig(vc=vc, noise_sigma=_NOISE, **kw).with_half_stroke(_HALF_STROKE * vc / PAPER_VC_KMH)


def _abs_stats(e) -> dict:
    e = np.abs(np.asarray([x for x in e if x is not None and math.isfinite(x)], dtype=float))
    if e.size == 0:
        return {"n": 0, "mean": math.nan, "std": math.nan, "max": math.nan}
    return {"n": int(e.size), "mean": float(e.mean()), "std": float(e.std()), "max": float(e.max())}


def _seq_origins(rng, texture_shape, u, v, n, scale, *, around=None, spread=40.0):
    """Frame origins of n consecutive frames at 30 frames/s (km/h speeds, ``scale`` px/m)."""
    th, tw = texture_shape
    if around is None:
        ox, oy = rng.uniform(0, tw), rng.uniform(0, th)
    else:
        ox, oy = around[0] + rng.uniform(-spread, spread), around[1] + rng.uniform(-spread, spread)
    dx = u * _KMH * scale / _FPS
    dy = v * _KMH * scale / _FPS
    return [(ox - k * dx, oy - k * dy) for k in range(n)]


# --------------------------------------------------------------------------- Fig. 8
def experiment_fig8(settings: PaperSettings) -> dict:
    """Error-propagation ratios sigma_u/sigma_alpha, sigma_v/sigma_alpha, sigma_v/sigma_beta (paper Fig. 8, eqs. 19-22).

    Analytic: the absolute entries of F_theta (eq. 19) from
    :func:`mmbvel.physics.error_propagation_ratios`. Monte Carlo: alpha (or
    beta) perturbed by a small Gaussian, u and v recomputed by eqs. 11-12,
    and the ratio of the spreads; the vc that minimises sigma_u/sigma_alpha
    for each u is read off both.
    """
    rng = np.random.default_rng([settings.seed, 8])
    u_grid = np.linspace(2.0, 100.0, 50)
    vc_curves = (10.0, 25.0, 50.0, 75.0, 100.0)
    v_b = 5.0  # lateral speed of panel (b), km/h
    curves = {}
    for vc in vc_curves:
        a, _, c = physics.error_propagation_ratios(u_grid, 0.0 * u_grid, vc)
        _, b, _ = physics.error_propagation_ratios(u_grid, v_b + 0.0 * u_grid, vc)
        curves[vc] = {"su_sa": np.asarray(a), "sv_sa": np.asarray(b), "sv_sb": np.asarray(c)}
    sigma = 1e-4  # rad
    n = settings.fig8_samples
    vc_scan = np.linspace(5.0, 150.0, 146)
    rows = []
    for u in (10.0, 20.0, 50.0, 80.0, 100.0):
        an = np.asarray(physics.error_propagation_ratios(u, v_b * 0.0, vc_scan)[0])
        mc = []
        z = rng.standard_normal(n)  # common random numbers: one set of draws for the whole vc scan
        for vc in vc_scan:
            m1, m2 = physics.slopes_from_velocity(u, 0.0, vc)
            al, be = physics.angles_from_slopes(m1, m2)
            uu, _ = physics.velocity_from_angles_approx(al + sigma * z, be, vc)
            mc.append(np.std(uu) / sigma)
        mc = np.asarray(mc)
        # the three ratios at the paper's vc = 25 km/h, analytic and Monte Carlo (v = 5 km/h for the v ratios)
        m1, m2 = physics.slopes_from_velocity(u, v_b, PAPER_VC_KMH)
        al, be = physics.angles_from_slopes(m1, m2)
        da = sigma * rng.standard_normal(n)
        db = sigma * rng.standard_normal(n)
        ua, va = physics.velocity_from_angles_approx(al + da, be, PAPER_VC_KMH)
        _, vb = physics.velocity_from_angles_approx(al, be + db, PAPER_VC_KMH)
        ratios_an = physics.error_propagation_ratios(u, v_b, PAPER_VC_KMH)
        rows.append({
            "u": u,
            "vc_opt_analytic": float(vc_scan[int(np.argmin(an))]),
            "vc_opt_mc": float(vc_scan[int(np.argmin(mc))]),
            "vc_opt_eq22": float(physics.optimal_modulation_speed(u)),
            "at_vc25_analytic": tuple(float(x) for x in ratios_an),
            "at_vc25_mc": (float(np.std(ua) / sigma), float(np.std(va) / sigma), float(np.std(vb) / sigma)),
            "sv_sb_spread": float(np.ptp(physics.error_propagation_ratios(u, 0.0, vc_scan)[2])),
        })
    return {"u_grid": u_grid, "curves": curves, "v_b": v_b, "rows": rows, "sigma": sigma, "samples": n,
            "vc_scan": (float(vc_scan[0]), float(vc_scan[-1]), float(vc_scan[1] - vc_scan[0]))}


# --------------------------------------------------------------------------- Table I
def experiment_table1(settings: PaperSettings, progress=None) -> dict:
    """Time per frame of every method (paper Table I), single-threaded, with cv2.phaseCorrelate and rfft2 as references."""
    from ..bench.speed import run_speed

    rep = run_speed(methods=METHODS, repeats=settings.speed_repeats, stream_frames=settings.speed_stream,
                    sizes=((256, 192),), size_repeats=max(settings.speed_repeats // 10, 10),
                    progress=(lambda it: _progress(progress, it, "Table I memory stream", settings.speed_stream)))
    return {"methods": rep["methods"], "references": rep["references"], "repeats": rep["repeats"],
            "frame_shape": rep["frame_shape"], "machine": rep["machine"]}


# --------------------------------------------------------------------------- Tables II and IV
def experiment_accuracy(settings: PaperSettings, progress=None) -> dict:
    """Errors per method (paper Table II) and per speed band (Table IV) from :mod:`mmbvel.bench.accuracy`.

    Two stand-ins: ``ideal`` (a triangle stroke, noise sigma 2) and
    ``mechanism`` (a cam: turn rounded over 5-20 % of the exposure, a random
    stroke phase, noise sigma 2-6), closer to the paper's hardware.
    """
    from ..bench.accuracy import make_cases, run_accuracy, summarize

    out = {}
    for sc in ("ideal", "mechanism"):
        cases = make_cases(scenario=sc, textures=list(settings.textures), n_speeds=settings.accuracy_speeds,
                           seed=settings.seed)
        recs = run_accuracy(cases, vc=PAPER_VC_KMH, methods=METHODS, frames_per_case=settings.accuracy_frames,
                            progress=lambda it, sc=sc: _progress(progress, it, f"Tables II/IV ({sc})", len(cases)))
        per_method, per_band = summarize(recs)
        out[sc] = {
            "cases": len(cases),
            "frames": len(cases) * settings.accuracy_frames,
            "per_method": {m: per_method[(sc, m)] for m in METHODS if (sc, m) in per_method},
            "per_band": {(m, lo, int(round(hi))): s for (s_, m, lo, hi), s in per_band.items() if s_ == sc},
        }
    return out


# --------------------------------------------------------------------------- Table III
ENVIRONMENTS = ("snowy", "rainy", "white ground paintings", "doubled centerline")


def _environment_ground(env, texture, rng):
    """The ground of an environment (it moves with the ground) and where to look at it."""
    from ..sim import PAINTINGS, add_ground_painting, add_snow, add_splashes, add_wet_sheen
    from ..sim._features import add_feature

    th, tw = texture.shape
    centre = (tw / 2 - 128, th / 2 - 96)
    seed = int(rng.integers(2**31))
    if env == "snowy":
        return add_snow(texture, seed=seed), None
    if env == "rainy":
        return add_splashes(add_wet_sheen(texture, seed=seed), seed=seed + 1), None
    if env == "white ground paintings":
        kind = PAINTINGS[int(rng.integers(len(PAINTINGS)))]
        return add_ground_painting(texture, kind, angle_deg=float(rng.uniform(-10, 10)), seed=seed), centre
    if env == "doubled centerline":
        return add_feature(texture, "double-line", seed=seed), centre
    if env == "clear":
        return texture, None
    raise ValueError(f"unknown environment {env!r}")


def _environment_air(env, shape, seed):
    from ..sim import falling_particles

    if env == "snowy":
        return falling_particles(shape, "snow", seed=seed)
    if env == "rainy":
        return falling_particles(shape, "rain", count=int(round(60 * shape[0] * shape[1] / (192 * 256))), seed=seed)
    return None


def _angle_errors(r, u, v, vc):
    """|e| of the inclination angles atan(m1), atan(m2), alpha, beta (deg) and of u, v (km/h) for one estimate."""
    m1, m2 = physics.slopes_from_velocity(u, v, vc)
    a_t, b_t = physics.angles_from_slopes(m1, m2)
    return {
        "e_m1": abs(math.degrees(math.atan(r.m1) - math.atan(m1))),
        "e_m2": abs(math.degrees(math.atan(r.m2) - math.atan(m2))),
        "e_alpha": abs(math.degrees(r.alpha - a_t)),
        "e_beta": abs(math.degrees(r.beta - b_t)),
        "e_u": abs(r.u - u),
        "e_v": abs(r.v - v),
    }


def experiment_table3(settings: PaperSettings, progress=None, textures=None) -> dict:
    """Inclination-angle and velocity errors in the paper's environments (Table III), each beside a clear ground.

    For each environment, ``env_cases`` short sequences (``env_frames``
    consecutive frames at 30 frames/s) over the textures at the paper's
    u_true with v = 0, vc = 25 km/h; the same cases on the clear ground
    as a control.
    """
    from ..sim import MotionState, render_weather_frame

    textures = textures or _Textures()
    sensor = _sensor()
    methods = (DEFAULT_METHOD, "weighted")
    out = {}
    jobs = [(env, ctl) for env in ENVIRONMENTS for ctl in (False, True)]
    for env, control in _progress(progress, jobs, "Table III environments", len(jobs)):
        u = PAPER_TABLE_III[env][0]
        rng = np.random.default_rng([settings.seed, 3, ENVIRONMENTS.index(env)])  # the control sees the same cases
        errs = {m: [] for m in methods}
        n_frames = 0
        for c in range(settings.env_cases):
            tex = textures(settings.textures[c % len(settings.textures)])
            ground, around = _environment_ground(env, tex, rng)
            if control:
                ground = tex
            origins = _seq_origins(rng, tex.shape, u, 0.0, settings.env_frames, sensor.scale, around=around,
                                   spread=60.0)
            if env == "white ground paintings":  # start before the painting so the sequence drives over its edges
                shift = rng.uniform(0.3, 0.7) * u * _KMH * sensor.scale / _FPS * settings.env_frames
                origins = [(x + shift, y) for x, y in origins]
            ests = {m: Estimator(PAPER_VC_KMH, m) for m in methods}
            for k, origin in enumerate(origins):
                seed = [settings.seed, 3, ENVIRONMENTS.index(env), c, k]
                air = None if control else _environment_air(env, sensor.shape, seed + [1])
                frame = render_weather_frame(ground, sensor, MotionState(u=u, v=0.0, origin=origin), particles=air,
                                             rng=np.random.default_rng(seed))
                n_frames += 1
                for m, est in ests.items():
                    r = est.estimate(frame)
                    errs[m].append(_angle_errors(r, u, 0.0, PAPER_VC_KMH) if r.valid else None)
        res = {}
        for m, rows in errs.items():
            ok = [r for r in rows if r is not None]
            res[m] = {k: _abs_stats([r[k] for r in ok])["mean"] for k in ("e_m1", "e_m2", "e_alpha", "e_beta", "e_u", "e_v")}
            res[m]["valid"] = len(ok) / len(rows) if rows else math.nan
        out.setdefault(env, {})["clear" if control else "weather"] = {"u": u, "frames": n_frames, "methods": res}
    return out


# --------------------------------------------------------------------------- Table V
def experiment_table5(settings: PaperSettings, progress=None, textures=None) -> dict:
    """Lateral velocity and side-slip errors with the camera rotated about its optical axis (paper Table V).

    The vehicle drives with a small side-slip (|beta| <= 2 deg) at 20-60
    km/h; the camera is mounted rotated by theta, so the frame shows the body
    velocity rotated by -theta (image v = -U sin(theta) + ...). Reported: the
    errors in the image axes -- what the paper measured, its truth being
    v_wheel sin(theta) -- and in the body axes after rotating the estimate
    back with :class:`mmbvel.tracking.Mount`.
    """
    from ..sim import MotionState, render_frame
    from ..tracking import Mount

    textures = textures or _Textures()
    sensor = _sensor()
    methods = (DEFAULT_METHOD, "weighted")
    out = {}
    for theta in _progress(progress, tuple(PAPER_TABLE_V), "Table V camera rotation", len(PAPER_TABLE_V)):
        mount = Mount(rotation_deg=float(theta), speed_unit="km/h")
        M = mount.matrix
        rng = np.random.default_rng([settings.seed, 5])  # every angle sees the same drives
        rows = {m: {"img_v": [], "img_slip": [], "body_v": [], "body_slip": [], "u": []} for m in methods}
        for c in range(settings.rotation_cases):
            tex = textures(settings.textures[c % len(settings.textures)])
            speed = float(rng.uniform(20.0, 60.0))
            slip = math.radians(float(rng.uniform(-2.0, 2.0)))
            ub, vb = speed * math.cos(slip), speed * math.sin(slip)
            ui, vi = M.T @ np.array([ub, vb])  # body = M image, so image = M^T body
            origins = _seq_origins(rng, tex.shape, ui, vi, settings.rotation_frames, sensor.scale)
            ests = {m: Estimator(PAPER_VC_KMH, m) for m in methods}
            for k, origin in enumerate(origins):
                frame = render_frame(tex, sensor, MotionState(u=float(ui), v=float(vi), origin=origin),
                                     rng=np.random.default_rng([settings.seed, 5, theta, c, k]))
                for m, est in ests.items():
                    r = est.estimate(frame)
                    if not r.valid:
                        for key in rows[m]:
                            rows[m][key].append(None)
                        continue
                    bu, bv = mount.apply(r.u, r.v)
                    rows[m]["img_v"].append(r.v - vi)
                    rows[m]["img_slip"].append(math.degrees(math.atan2(r.v, r.u) - math.atan2(vi, ui)))
                    rows[m]["body_v"].append(bv - vb)
                    rows[m]["body_slip"].append(math.degrees(math.atan2(bv, bu) - slip))
                    rows[m]["u"].append(r.u - ui)
        res = {}
        for m, d in rows.items():
            res[m] = {k: _abs_stats(vals) for k, vals in d.items()}
            res[m]["valid"] = sum(x is not None for x in d["img_v"]) / max(len(d["img_v"]), 1)
        out[theta] = {"frames": settings.rotation_cases * settings.rotation_frames, "methods": res}
    return out


# --------------------------------------------------------------------------- Fig. 13
def experiment_fig13(settings: PaperSettings, progress=None, textures=None) -> dict:
    """Velocity errors under roll vibration within the exposure (paper Fig. 13): u = 30 km/h, v = 0.

    A grid of amplitudes 0.3-2.7 deg by frequencies 600-11 400 r/min,
    ``roll_frames`` frames per cell over the textures, each with a random
    roll phase; the roll shifts the view by ``h tan(A sin(2 pi f t))``
    with the camera 0.3 m above the ground.
    """
    from ..sim import MotionState, render_frame

    textures = textures or _Textures()
    sensor = _sensor()
    amps = np.linspace(*PAPER_FIG13["amplitude_deg"], settings.roll_grid)
    freqs = np.linspace(*PAPER_FIG13["frequency_rpm"], settings.roll_grid)
    u = PAPER_FIG13["u_kmh"]
    methods = (DEFAULT_METHOD, "weighted")
    eu = {m: np.full((amps.size, freqs.size), np.nan) for m in methods}
    ev = {m: np.full((amps.size, freqs.size), np.nan) for m in methods}
    valid = {m: np.zeros((amps.size, freqs.size)) for m in methods}
    cells = [(i, j) for i in range(amps.size) for j in range(freqs.size)]
    rng = np.random.default_rng([settings.seed, 13])
    for i, j in _progress(progress, cells, "Fig. 13 roll vibration", len(cells)):
        e_u = {m: [] for m in methods}
        e_v = {m: [] for m in methods}
        for k in range(settings.roll_frames):
            tex = textures(settings.textures[(i * freqs.size + j + k) % len(settings.textures)])
            origin = tuple(rng.uniform(0, 1024, 2))
            motion = MotionState(u=u, v=0.0, origin=origin, roll_amplitude_deg=float(amps[i]),
                                 roll_frequency_hz=float(freqs[j]) / 60.0, roll_phase=float(rng.uniform(0, 2 * np.pi)))
            frame = render_frame(tex, sensor, motion, rng=np.random.default_rng([settings.seed, 13, i, j, k]))
            for m in methods:
                r = Estimator(PAPER_VC_KMH, m).estimate(frame)
                e_u[m].append(abs(r.u - u) if r.valid else None)
                e_v[m].append(abs(r.v) if r.valid else None)
        for m in methods:
            eu[m][i, j] = _abs_stats(e_u[m])["mean"]
            ev[m][i, j] = _abs_stats(e_v[m])["mean"]
            valid[m][i, j] = sum(x is not None for x in e_u[m]) / len(e_u[m])
    return {"amplitudes_deg": amps, "frequencies_rpm": freqs, "u": u, "e_u": eu, "e_v": ev, "valid": valid,
            "frames_per_cell": settings.roll_frames, "camera_height_m": sensor.camera_height}


# --------------------------------------------------------------------------- Table VI, Figs. 25-27
def _repeat_motion(motion, times: int):
    from ..sim import DriveMotion

    t, u, v, w = [motion.t], [motion.u], [motion.v], [motion.yaw_rate]
    for k in range(1, times):
        t.append(motion.t[1:] + k * motion.t[-1])
        u.append(motion.u[1:])
        v.append(motion.v[1:])
        w.append(motion.yaw_rate[1:])
    return DriveMotion(np.concatenate(t), np.concatenate(u), np.concatenate(v), np.concatenate(w),
                       f"{motion.source} x{times}")


def _circle_radius_error(x, y, xt, yt):
    """Mean |r_est - r_true| about the truth's centre (a least-squares circle fit to the true path), m."""
    A = np.column_stack([2 * xt, 2 * yt, np.ones_like(xt)])
    (cx, cy, _), *_ = np.linalg.lstsq(A, xt**2 + yt**2, rcond=None)
    return float(np.mean(np.abs(np.hypot(x - cx, y - cy) - np.hypot(xt - cx, yt - cy))))


def _drive_motion(name, duration):
    """The motion of a drive of Table VI: a built-in scenario (``urban`` driven twice), cut to ``duration`` s."""
    from ..sim import scenario_motion

    motion = _repeat_motion(scenario_motion("urban"), 2) if name == "urban" else scenario_motion(name)
    if duration is not None and duration < motion.duration:
        motion = motion.truncated(duration)
    return motion


def experiment_table6(settings: PaperSettings, progress=None) -> dict:
    """Dead reckoning on the paper's drives, MMB + gyro against the wheel encoder + the same gyro (Table VI, Figs. 25-27).

    Each drive (circle of 20 m once and five times at 20 km/h; the urban
    loop) is rendered by :class:`mmbvel.sim.DriveSimulator` over a road
    photo, after a standstill (the gyro's bias is taken there, as ``mmbvel
    track --stationary-start`` does), tracked frame by frame by
    :class:`mmbvel.tracking.Tracker` (the default estimator, its Kalman
    filter, each frame corrected for the change of speed during its exposure) with the simulated MEMS gyro
    (:data:`mmbvel.sim.GYRO_BIAS`, :data:`mmbvel.sim.GYRO_NOISE`), and compared with the truth by
    :mod:`mmbvel.evaluation`, like ``mmbvel simulate-drive | track --exposure | evaluate``.
    """
    from ..evaluation import align_start, encoder_baseline, position_errors, truth_at, velocity_errors
    from ..sim import DriveSimulator, SensorConfig, load_texture
    from ..tracking import GyroInterpolator, Mount, Tracker

    texture = load_texture("polyhaven_asphalt_02")
    vc = PAPER_VC_KMH * _KMH
    sensor = SensorConfig(vc=vc, speed_unit="m/s", noise_sigma=_NOISE).with_half_stroke(_HALF_STROKE)
    out = {}
    for d, (name, length) in enumerate(settings.drives):
        motion = _drive_motion(name, length).with_standstill(settings.drive_standstill)
        sim = DriveSimulator(motion, texture, sensor, fps=_FPS, seed=settings.seed + d)
        still = settings.drive_standstill
        gyro = sim.gyro()
        bias = float(np.mean(gyro["yaw_rate"][gyro["t"] <= still]))
        gyro = {"t": gyro["t"], "yaw_rate": gyro["yaw_rate"] - bias}
        rate_at = GyroInterpolator(gyro["t"], gyro["yaw_rate"])
        tracker = Tracker(Estimator(vc, speed_unit="m/s", frame_interval=1.0 / _FPS), mount=Mount(speed_unit="m/s"),
                          exposure=sensor.exposure)
        n = len(sim)
        t = np.empty(n)
        x, y, h, u, v, ok = (np.empty(n) for _ in range(6))
        for fr in _progress(progress, sim.frames(), f"Table VI {name}", n):
            w, _ = rate_at(fr.t)
            row = tracker.process(fr.t, fr.frame, w, stationary=fr.t <= still)
            k = fr.index
            t[k], x[k], y[k], h[k] = row.t, row.x, row.y, row.heading
            u[k] = row.u if row.valid else np.nan
            v[k] = row.v if row.valid else np.nan
            ok[k] = row.valid
        truth = sim.truth()
        xa, ya, _ = align_start(t, x, y, h, truth)
        pos = position_errors(t, xa, ya, truth)
        vel = velocity_errors(t, u, v, ok, truth)
        enc = sim.encoder()
        _, p0 = truth_at(truth, [float(enc["t"][0])], ("x", "y", "heading"))
        tr = encoder_baseline(enc, gyro, x0=float(p0["x"][0]), y0=float(p0["y"][0]), heading0=float(p0["heading"][0]))
        pos_enc = position_errors(tr.t, tr.x, tr.y, truth)
        res = {
            "name": name, "duration_s": sim.duration, "distance_m": sim.distance, "frames": n,
            "standstill_s": still, "gyro_bias_removed": bias,
            "duration_setting_s": length,
            "mmb": {k: pos[k] for k in ("mean", "rmse", "max", "final", "max_percent")},
            "encoder": {k: pos_enc[k] for k in ("mean", "rmse", "max", "final", "max_percent")},
            "velocity": {"u_mean_abs_kmh": vel["u"]["mean_abs"] / _KMH, "u_mean_percent": vel["u"]["mean_percent"],
                         "v_mean_abs_kmh": vel["v"]["mean_abs"] / _KMH, "slip_mean_abs_deg": vel["slip_deg"]["mean_abs"],
                         "valid_fraction": vel["valid_fraction"]},
            "curves": {"t": t, "u": u, "v": v, "x": xa, "y": ya, "enc_x": tr.x, "enc_y": tr.y,
                       "enc_speed": np.asarray(enc["speed"]), "truth_t": truth["t"], "truth_u": truth["u"],
                       "truth_v": truth["v"], "truth_x": truth["x"], "truth_y": truth["y"],
                       "err_dist": pos["series"]["distance"], "err": pos["series"]["error"],
                       "enc_err_dist": pos_enc["series"]["distance"], "enc_err": pos_enc["series"]["error"]},
        }
        if name.startswith("circle"):
            sel = t > still
            res["radius_error_m"] = {
                "mmb": _circle_radius_error(xa[sel], ya[sel], np.interp(t[sel], truth["t"], truth["x"]),
                                            np.interp(t[sel], truth["t"], truth["y"])),
                "encoder": _circle_radius_error(np.interp(t[sel], tr.t, tr.x), np.interp(t[sel], tr.t, tr.y),
                                                np.interp(t[sel], truth["t"], truth["x"]),
                                                np.interp(t[sel], truth["t"], truth["y"])),
            }
        out[name] = res
    return out


# --------------------------------------------------------------------------- eq. 22, vc adapted
def experiment_optimal_vc(settings: PaperSettings, progress=None, textures=None, vc_range=(10.0, 100.0)) -> dict:
    """Errors with vc fixed at 25 km/h against vc adapted to the estimated u frame by frame (paper eq. 22).

    Short sequences at each speed (accelerating gently at 0.1 g, v = 1
    km/h). The exposure is the camera's and stays fixed (half-stroke 40 px at
    25 km/h), so the stroke grows with vc. Adapted: frame 0 at vc = 25 km/h;
    after each frame ``Estimator.set_modulation_speed(clip(u_est,
    *vc_range))`` and the next frame rendered with that vc (eq. 22:
    vc_opt = u). The first frame of each sequence is left out of both.
    """
    from ..sim import MotionState, render_frame

    textures = textures or _Textures()
    base = _sensor()
    method = DEFAULT_METHOD
    du = 0.1 * 9.80665 / _KMH / _FPS  # km/h per frame at 0.1 g
    out = {}
    for u0 in _progress(progress, settings.optvc_speeds, "eq. 22 adaptive vc", len(settings.optvc_speeds)):
        res = {}
        for mode in ("fixed", "adaptive"):
            rng = np.random.default_rng([settings.seed, 22, int(u0)])  # both modes drive the same sequences
            eu, ev, vcs = [], [], []
            for c in range(settings.optvc_cases):
                tex = textures(settings.textures[c % len(settings.textures)])
                th, tw = tex.shape
                x, y = float(rng.uniform(0, tw)), float(rng.uniform(0, th))
                est = Estimator(PAPER_VC_KMH, method)
                vc = PAPER_VC_KMH
                for k in range(settings.optvc_frames):
                    u = u0 + k * du
                    sensor = replace(base, vc=vc)  # same exposure, the stroke scales with vc
                    frame = render_frame(tex, sensor, MotionState(u=u, v=1.0, origin=(x, y)),
                                         rng=np.random.default_rng([settings.seed, 22, int(u0), c, k]))
                    r = est.estimate(frame)
                    if k > 0:
                        eu.append(abs(r.u - u) if r.valid else None)
                        ev.append(abs(r.v - 1.0) if r.valid else None)
                        vcs.append(vc)
                    x -= u * _KMH * base.scale / _FPS
                    y -= 1.0 * _KMH * base.scale / _FPS
                    if mode == "adaptive" and r.valid:
                        vc = float(np.clip(r.u, *vc_range))
                        est.set_modulation_speed(vc)
            res[mode] = {"e_u": _abs_stats(eu), "e_v": _abs_stats(ev), "vc_mean": float(np.mean(vcs)),
                         "valid": sum(e is not None for e in eu) / max(len(eu), 1)}
        out[u0] = res
    return {"speeds": out, "vc_range": vc_range, "method": method, "half_stroke_at_25": _HALF_STROKE,
            "exposure_s": base.exposure}


# --------------------------------------------------------------------------- everything
@dataclass
class PaperReport:
    """Every experiment's results, the settings and the run's facts (seed, versions, machine, wall time)."""

    settings: PaperSettings
    results: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    environment: dict = field(default_factory=dict)
    wall_time_s: float = 0.0


def environment_info() -> dict:
    """Versions of the package and its libraries, and the machine."""
    from ..bench.speed import machine_info

    info = machine_info()
    for mod in ("matplotlib", "tqdm"):
        try:
            info[mod] = __import__(mod).__version__
        except ImportError:
            info[mod] = "not installed"
    info["machine"] = platform.machine()
    return info


SECTIONS = ("fig8", "table1", "accuracy", "table3", "table5", "fig13", "table6", "optimal_vc")


def run_paper(settings: PaperSettings, *, progress=None, sections=SECTIONS) -> PaperReport:
    """Run the experiments and collect them in a :class:`PaperReport`.

    Parameters
    ----------
    settings : PaperSettings
        From :func:`settings_for`.
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)`` wraps each experiment's
        loop (a progress bar).
    sections : sequence of str
        Which of :data:`SECTIONS` to run.
    """
    t0 = time.perf_counter()
    rep = PaperReport(settings=settings, environment=environment_info())
    tex = _Textures()
    runners = {
        "fig8": lambda: experiment_fig8(settings),
        "table1": lambda: experiment_table1(settings, progress),
        "accuracy": lambda: experiment_accuracy(settings, progress),
        "table3": lambda: experiment_table3(settings, progress, tex),
        "table5": lambda: experiment_table5(settings, progress, tex),
        "fig13": lambda: experiment_fig13(settings, progress, tex),
        "table6": lambda: experiment_table6(settings, progress),
        "optimal_vc": lambda: experiment_optimal_vc(settings, progress, tex),
    }
    for name in sections:
        if name not in runners:
            raise ValueError(f"unknown section {name!r}; choose from {', '.join(SECTIONS)}")
        t = time.perf_counter()
        rep.results[name] = runners[name]()
        rep.timings[name] = time.perf_counter() - t
    rep.wall_time_s = time.perf_counter() - t0
    return rep


# --------------------------------------------------------------------------- the markdown
def _f(x, d=2):
    if x is None:
        return "–"
    try:
        x = float(x)
    except (TypeError, ValueError):
        return str(x)
    if math.isnan(x):
        return "–"
    return f"{x:.{d}f}"


def _cell(c) -> str:
    return str(c).replace("|", "\\|")  # a bar inside a cell (|e_u|) must not end it


def _table(head, rows):
    lines = ["| " + " | ".join(_cell(h) for h in head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return lines


_STANDIN = ("*Simulated stand-in:* the paper measured this on a road with its hardware; the numbers here come "
            "from frames rendered by `mmbvel.sim` (exact time integration of the image model over bundled road "
            "photos, 256 x 192 px, sensor noise sigma 2, 8 bit) and estimated by this implementation.")


def format_markdown(rep: PaperReport, figures: dict | None = None, *, notes=()) -> str:
    """The report as markdown: one section per result of the paper, each a table paper | this implementation | how.

    Parameters
    ----------
    rep : PaperReport
    figures : dict, optional
        Section name -> list of image file names (relative to the report) to show.
    notes : sequence of str
        Extra lines for the header (e.g. that matplotlib is missing).
    """
    figures = figures or {}
    s = rep.settings
    env = rep.environment
    R = rep.results
    L = ["# The paper, reproduced", "",
         "Lee, Kim and Kim (2017), *Measuring Vehicle Velocity in Real Time Using Modulated Motion Blur of Camera "
         "Image Data*, IEEE Trans. Veh. Technol. 66(5): every table and figure with a number in it, recomputed by "
         "`mmbvel` and set beside the published value. The paper's numbers are quoted from its tables (constants "
         "in `mmbvel.report`); everything in the \"this implementation\" columns was measured in this run.", "",
         f"- command: `mmbvel paper{' --quick' if s.quick else ''} --seed {s.seed}` "
         f"({'quick: small samples' if s.quick else 'full run'})",
         f"- seed: {s.seed} (every random draw of every experiment derives from it)",
         f"- mmbvel {env.get('mmbvel')}, Python {env.get('python')}, numpy {env.get('numpy')}, scipy "
         f"{env.get('scipy')}, OpenCV {env.get('opencv')}, matplotlib {env.get('matplotlib')}, tqdm {env.get('tqdm')}",
         f"- machine: {env.get('platform')}; CPU {env.get('cpu')} ({env.get('cores')} cores); "
         "timings single-threaded",
         f"- wall time: {rep.wall_time_s:.0f} s (" + ", ".join(f"{k} {v:.0f} s" for k, v in rep.timings.items()) + ")",
         f"- textures: {', '.join(s.textures)}",
         f"- modulation speed vc = {PAPER_VC_KMH:g} km/h (the paper's) unless a section says otherwise; default "
         f"estimator `{DEFAULT_METHOD}`; frames at 30 frames/s", ""]
    L += [f"- note: {n}" for n in notes]
    if notes:
        L.append("")

    def figs(name):
        for f in figures.get(name, []):
            L.extend([f"![{name}]({f})", ""])

    # ---- Fig. 8
    if "fig8" in R:
        r = R["fig8"]
        L += ["## Fig. 8 – error propagation ratios and the optimal modulation speed (eqs. 19-22)", "",
              "Analytic: |F_theta| of eq. 19 (`mmbvel.physics.error_propagation_ratios`). Monte Carlo: alpha or beta "
              f"perturbed by sigma = {r['sigma']:g} rad ({r['samples']} draws), u and v recomputed by eqs. 11-12, "
              "ratio of the spreads; vc scanned over "
              f"{r['vc_scan'][0]:g}-{r['vc_scan'][1]:g} km/h in steps of {r['vc_scan'][2]:g}. Pure computation, "
              "no simulated frames.", ""]
        rows = []
        for row in r["rows"]:
            rows.append([f"vc minimising sigma_u/sigma_alpha at u = {row['u']:g} km/h",
                         f"vc_opt = u = {row['vc_opt_eq22']:g} (eq. 22)",
                         f"{row['vc_opt_analytic']:g} (analytic), {row['vc_opt_mc']:g} (Monte Carlo)", "scan of vc"])
        for row in r["rows"]:
            a, m = row["at_vc25_analytic"], row["at_vc25_mc"]
            rows.append([f"ratios at u = {row['u']:g}, v = {r['v_b']:g} km/h, vc = 25 (km/h per rad)",
                         "Fig. 8 (a)-(c) (curves only)",
                         f"{_f(a[0], 1)} / {_f(a[1], 1)} / {_f(a[2], 1)} (analytic); {_f(m[0], 1)} / {_f(m[1], 1)} / "
                         f"{_f(m[2], 1)} (MC)", "sigma_u/sigma_alpha / sigma_v/sigma_alpha / sigma_v/sigma_beta"])
        spread = max(row["sv_sb_spread"] for row in r["rows"])
        rows.append(["change of sigma_v/sigma_beta over vc", "\"no remarkable effect\" (Fig. 8c)",
                     f"at most {_f(spread, 3)} km/h per rad over the vc scan (v = 0: it is u / cos^2 beta)",
                     "analytic, every u of the table"])
        L += _table(["quantity", "paper", "this implementation", "how it was measured"], rows) + [""]
        figs("fig8")

    # ---- Table I
    if "table1" in R:
        r = R["table1"]
        L += ["## Table I – calculation time per frame", "",
              f"`mmbvel.bench.speed.run_speed`: median of {r['repeats']} single-threaded calls per method on "
              f"{r['frame_shape'][1]} x {r['frame_shape'][0]} frames, interleaved in blocks so that the machine's "
              f"drift hits all alike; on {env.get('cpu')}. The paper's libviso2 (stereo visual odometry) is not run "
              "here; `cv2.phaseCorrelate` of a frame pair (what a ground optical-flow sensor does) stands in as the "
              "optical-flow reference.", ""]
        rows = []
        for cpu, meth, os_, ms in PAPER_TABLE_I:
            rows.append([f"{meth} on {cpu} ({os_})", f"{ms:g} ms", "", "paper, Table I"])
        for m, st in r["methods"].items():
            paper = "6.3 ms (i7, edge + DFT + weighted regression)" if m == "weighted" else ""
            rows.append([f"method `{m}`", paper, f"{_f(st['median_ms'], 3)} ms (p99 {_f(st['p99_ms'], 3)})",
                         "median per frame"])
        for name, st in r["references"].items():
            paper = "Libviso2 32.3 ms (i7)" if name.startswith("phase") else ""
            rows.append([name, paper, f"{_f(st['median_ms'], 3)} ms", "median per call"])
        L += _table(["what", "paper", "this implementation", "how it was measured"], rows) + [""]

    # ---- Tables II and IV
    if "accuracy" in R:
        r = R["accuracy"]
        L += ["## Table II – comparison of the regression techniques", "", _STANDIN, "",
              f"`mmbvel.bench.accuracy` (`make_cases` / `run_accuracy` / `summarize`): {r['ideal']['cases']} cases "
              f"x {s.accuracy_frames} consecutive frames per scenario over the textures, u evenly over 3-100 km/h, "
              "v within +-5 km/h, half-strokes 20-60 px; *ideal* = triangle stroke, noise 2; *cam* = the bench's "
              "`mechanism` scenario (cam turn rounded over 5-20 % of the exposure, random stroke phase, noise 2-6), "
              "the closer stand-in for the paper's cam. Errors |e_u| in km/h: mean / standard deviation.", ""]
        rows = []
        for m in METHODS:
            p = PAPER_TABLE_II.get(m)
            ideal = r["ideal"]["per_method"].get(m)
            cam = r["mechanism"]["per_method"].get(m)
            name = f"{PAPER_TABLE_II_NAMES[m]} (`{m}`)" if m in PAPER_TABLE_II_NAMES else f"`{m}` (this project)"
            rows.append([name, f"{p[0]:.2f} / {p[1]:.2f}" if p else "–",
                         f"{_f(ideal['eu_mean'], 3)} / {_f(ideal['eu_std'], 3)} (ideal); "
                         f"{_f(cam['eu_mean'], 3)} / {_f(cam['eu_std'], 3)} (cam)",
                         f"valid {_f(100 * ideal['valid'], 1)} % / {_f(100 * cam['valid'], 1)} %; "
                         f"{ideal['n']} + {cam['n']} frames"])
        L += _table(["method", "paper mean / std (km/h)", "this implementation mean / std (km/h)",
                     "how it was measured"], rows) + [""]
        L += ["## Table IV – longitudinal velocity error by speed band", "", _STANDIN, "",
              "The frames of Table II, split by the true u. The paper's figures after Table II use the weighted "
              "regression; both it and this project's default are shown. Each cell: mean |e_u| km/h / std km/h / "
              "mean percentage error.", ""]
        rows = []
        for (lo, hi), p in PAPER_TABLE_IV.items():
            cells = []
            for sc, lab in (("mechanism", "cam"), ("ideal", "ideal")):
                for m in ("weighted", DEFAULT_METHOD):
                    st = r[sc]["per_band"].get((m, lo, hi))
                    if st:
                        cells.append(f"`{m}` {lab}: {_f(st['eu_mean'])} / {_f(st['eu_std'])} / {_f(st['eu_pct'])} %")
            n = r["mechanism"]["per_band"].get((DEFAULT_METHOD, lo, hi), {}).get("n", 0)
            rows.append([f"{lo}-{hi} km/h", f"{p[0]:.2f} / {p[1]:.2f} / {p[2]:.2f} %", "<br>".join(cells),
                         f"{n} frames per method and scenario"])
        L += _table(["speed band", "paper", "this implementation", "how it was measured"], rows) + [""]
        figs("accuracy")

    # ---- Table III
    if "table3" in R:
        r = R["table3"]
        L += ["## Table III – environmental effects", "", _STANDIN, "",
              "Environments simulated by `mmbvel.sim` (weather effects in `sim/_weather.py`): *snowy* = flakes and "
              "compacted patches on the ground plus flakes falling in the air; *rainy* = a wet sheen (lower contrast, "
              "darker, puddles mirroring the sky, glints), splash crowns on the ground and 60 drops per frame falling "
              "past the lens; *white ground paintings* = a large arrow, word or block painted on the ground, driven "
              "over; *doubled centerline* = two parallel painted lines along the driving direction. Ground effects "
              "move with the ground, drops and flakes in the air do not (they streak at their own speed and the "
              f"stroke sweeps them). {s.env_cases} sequences x {s.env_frames} frames per environment at the paper's "
              "u_true, v = 0, vc = 25 km/h; the *clear* row is the same sequences on the plain ground. Angle errors "
              "|e| in degrees (e_m = error of the inclination atan m), velocity errors in km/h.", ""]
        rows = []
        keys = ("e_m1", "e_m2", "e_alpha", "e_beta", "e_u", "e_v")
        for env, p in PAPER_TABLE_III.items():
            rows.append([f"{env} (u = {p[0]:g})", "paper", *(f"{x:.2f}" for x in p[1:]), ""])
            for m in (DEFAULT_METHOD, "weighted"):
                for cond in ("weather", "clear"):
                    d = r[env][cond]["methods"][m]
                    rows.append(["", f"`{m}`, {'simulated ' + env if cond == 'weather' else 'clear ground'}",
                                 *(_f(d[k]) for k in keys), f"{_f(100 * d['valid'], 0)} % valid of {r[env][cond]['frames']}"])
        L += _table(["environment", "source", "|e_m1|", "|e_m2|", "|e_alpha|", "|e_beta|", "|e_u|", "|e_v|",
                     "how it was measured"], rows) + [""]
        figs("table3")

    # ---- Table IV done above; Table V
    if "table5" in R:
        r = R["table5"]
        L += ["## Table V – lateral velocity with the camera rotated", "", _STANDIN, "",
              f"The camera is mounted rotated by theta about its optical axis; the vehicle drives at 20-60 km/h with "
              f"a side-slip of up to +-2 deg. {s.rotation_cases} sequences x {s.rotation_frames} frames per angle "
              "(the same drives for every angle). *image axes* = the error of the estimated lateral velocity and "
              "slip angle in the camera's axes (the paper's measure: its truth is v_wheel sin theta); *body axes* = "
              "after rotating the estimate back with `mmbvel.tracking.Mount(rotation_deg=theta)`. Each cell: "
              "mean / std of |e_v| (km/h) and of the side-slip error |e_beta| (deg).", ""]
        rows = []
        for theta, p in PAPER_TABLE_V.items():
            d = r[theta]["methods"]
            cells = []
            for m in (DEFAULT_METHOD, "weighted"):
                q = d[m]
                cells.append(f"`{m}` image: {_f(q['img_v']['mean'])} / {_f(q['img_v']['std'])} km/h, "
                             f"{_f(q['img_slip']['mean'])} / {_f(q['img_slip']['std'])} deg; body: "
                             f"{_f(q['body_v']['mean'])} / {_f(q['body_v']['std'])} km/h, "
                             f"{_f(q['body_slip']['mean'])} / {_f(q['body_slip']['std'])} deg")
            rows.append([f"{theta} deg", f"{p[0]:.2f} / {p[1]:.2f} km/h, {p[2]:.2f} / {p[3]:.2f} deg",
                         "<br>".join(cells), f"{r[theta]['frames']} frames, valid "
                         f"{_f(100 * d[DEFAULT_METHOD]['valid'], 0)} %"])
        L += _table(["theta_offset", "paper |e_v|, |e_beta| (mean / std)", "this implementation", "how it was measured"],
                    rows) + [""]

    # ---- Fig. 13
    if "fig13" in R:
        r = R["fig13"]
        amps, freqs = r["amplitudes_deg"], r["frequencies_rpm"]
        L += ["## Fig. 13 – roll vibration", "", _STANDIN, "",
              f"Roll within the exposure: the view shifts by h tan(A sin(2 pi f t + phase)), h = "
              f"{r['camera_height_m']:g} m; u = 30 km/h, v = 0 (the paper's case); a {amps.size} x {freqs.size} grid "
              f"of amplitudes {amps[0]:g}-{amps[-1]:g} deg and frequencies {freqs[0]:g}-{freqs[-1]:g} r/min, "
              f"{r['frames_per_cell']} frame(s) per cell with a random phase. The paper gives the figure only; its "
              "text is quoted.", ""]
        rows = []
        for m in (DEFAULT_METHOD, "weighted"):
            eu, ev = r["e_u"][m], r["e_v"][m]
            rows.append([f"`{m}`: mean |e_u| at the smallest / largest amplitude",
                         "\"the longitudinal velocity errors are increased when the amplitude is increased\"",
                         f"{_f(np.nanmean(eu[0]))} / {_f(np.nanmean(eu[-1]))} km/h", "mean over the frequencies"])
            rows.append([f"`{m}`: mean |e_v| at the smallest / largest amplitude",
                         "\"the lateral velocity errors are less influenced\"",
                         f"{_f(np.nanmean(ev[0]))} / {_f(np.nanmean(ev[-1]))} km/h", "mean over the frequencies"])
            rows.append([f"`{m}`: 2.7 deg at 11 400 r/min (Fig. 14)", "\"well estimates the inclinations\"",
                         f"|e_u| {_f(eu[-1, -1])}, |e_v| {_f(ev[-1, -1])} km/h, valid {_f(100 * r['valid'][m][-1, -1], 0)} %",
                         "the grid's corner cell"])
        L += _table(["quantity", "paper", "this implementation", "how it was measured"], rows) + [""]
        figs("fig13")

    # ---- Table VI
    if "table6" in R:
        from ..sim import GYRO_BIAS, GYRO_NOISE

        r = R["table6"]
        L += ["## Table VI and Figs. 25-27 – dead reckoning", "", _STANDIN, "",
              "Drives rendered by `mmbvel.sim.DriveSimulator` (`circle1`, `circle5`: radius 20 m at 20 km/h with "
              "the bicycle model's side-slip; `urban`: the built-in city loop of 1.56 km, driven twice for a "
              "length like the paper's 2.95 km) over `polyhaven_asphalt_02`, vc = 25 km/h, after a standstill "
              "whose gyro mean is removed as the bias. Tracked frame by frame by `mmbvel.tracking.Tracker` "
              "(default estimator, Kalman filter, zero-velocity updates at rest, each frame corrected for the "
              "change of speed during its exposure as `track --exposure` does) with the simulated MEMS gyro "
              f"(bias {GYRO_BIAS} rad/s, noise {GYRO_NOISE} rad/s per sample at 100 Hz); "
              "the encoder baseline is the wheel speed (slip -1 to 4 %, "
              "noise 0.05 m/s) with the same gyro and no lateral velocity; errors by `mmbvel.evaluation` "
              "(`align_start`, `position_errors`), like `mmbvel simulate-drive | track --exposure | evaluate`. The paper's "
              "MVO and SVO rows are quoted; they are not run here.", ""]
        rows = []
        for name, d in r.items():
            full = d["duration_setting_s"] is None
            if name.startswith("circle"):
                laps = d["duration_s"] - d["standstill_s"]
                label = (f"circle of 20 m, {'1 lap' if name == 'circle1' else '5 laps'}" if full
                         else f"circle of 20 m, cut to {laps / 22.62:.1f} laps")
            else:
                label = "urban loop, twice" if full else "urban loop, cut short"
            what = (f"{label}: {d['distance_m']:.0f} m in {d['duration_s']:.0f} s (with a {d['standstill_s']:g} s "
                    "standstill and the start from rest)")
            if name == "urban":
                p, pe = PAPER_TABLE_VI["MMB"], PAPER_TABLE_VI["Encoder"]
                pm = f"MMB {p[0]:.2f} / {p[1]:.2f} / {p[2]:g}; Encoder {pe[0]:.2f} / {pe[1]:.2f} / {pe[2]:g} (2.95 km)"
            else:
                pm = ("Fig. %s(f): MMB's radius error the smallest of MMB, encoder, MVO (no number given)"
                      % ("25" if name == "circle1" else "26"))
            m, e = d["mmb"], d["encoder"]
            ours = (f"MMB {_f(m['mean'])} / {_f(m['rmse'])} / {_f(m['max'])}; Encoder {_f(e['mean'])} / "
                    f"{_f(e['rmse'])} / {_f(e['max'])}")
            if "radius_error_m" in d:
                ours += (f"; radius error MMB {_f(d['radius_error_m']['mmb'], 3)}, encoder "
                         f"{_f(d['radius_error_m']['encoder'], 3)} m")
            vel = d["velocity"]
            how = (f"{d['frames']} frames, {_f(100 * vel['valid_fraction'], 1)} % valid; per-frame |e_u| "
                   f"{_f(vel['u_mean_abs_kmh'], 3)} km/h ({_f(vel['u_mean_percent'], 2)} %), |e_v| "
                   f"{_f(vel['v_mean_abs_kmh'], 3)} km/h")
            rows.append([what, pm, ours, how])
        for meth in ("SVO", "MVO"):
            p = PAPER_TABLE_VI[meth]
            rows.append([f"{meth} [33] on the urban route", f"{p[0]:.2f} / {p[1]:.2f} / {p[2]:g}", "not run",
                         "quoted from Table VI"])
        L += _table(["drive", "paper mean / RMSE / max (m)", "this implementation mean / RMSE / max (m)",
                     "how it was measured"], rows) + [""]
        figs("table6")

    # ---- eq. 22
    if "optimal_vc" in R:
        r = R["optimal_vc"]
        L += ["## Eq. 22 – the optimal modulation speed, tried", "", _STANDIN, "",
              "The paper derives vc_opt = u (eq. 22) and says the rainy errors of Table III \"can be reduced by "
              "driving with the optimum modulation speed\", but ran every experiment at vc = 25 km/h. Here: "
              f"{s.optvc_cases} sequence(s) of {s.optvc_frames} frames per speed, accelerating at 0.1 g, v = 1 km/h, "
              f"the camera's exposure fixed ({1000 * r['exposure_s']:.1f} ms: a {r['half_stroke_at_25']:g} px "
              "half-stroke at 25 km/h, so the stroke grows with vc); *adapted* = after every frame "
              f"`Estimator.set_modulation_speed(clip(u_est, {r['vc_range'][0]:g}, {r['vc_range'][1]:g}))` and the "
              f"next frame rendered with that vc. Method `{r['method']}`; the first frame of each sequence is left "
              "out. Mean |e_u| / mean |e_v| in km/h.", ""]
        rows = []
        for u0, d in r["speeds"].items():
            fx, ad = d["fixed"], d["adaptive"]
            rows.append([f"u = {u0:g} km/h", "proposed, not tried (eq. 22: vc_opt = u)",
                         f"fixed vc 25: {_f(fx['e_u']['mean'], 3)} / {_f(fx['e_v']['mean'], 3)}; adapted (mean vc "
                         f"{_f(ad['vc_mean'], 1)}): {_f(ad['e_u']['mean'], 3)} / {_f(ad['e_v']['mean'], 3)}",
                         f"{fx['e_u']['n']} + {ad['e_u']['n']} frames; valid {_f(100 * fx['valid'], 0)} % / "
                         f"{_f(100 * ad['valid'], 0)} %"])
        L += _table(["speed", "paper", "this implementation", "how it was measured"], rows) + [""]
        figs("optimal_vc")
    L += _worse_than_paper(R)
    return "\n".join(L) + "\n"


def _worse_than_paper(R) -> list:
    """A closing list of the comparable numbers where this implementation is worse than the paper (computed)."""
    found = []
    acc = R.get("accuracy")
    if acc:
        for m, (pm, _) in PAPER_TABLE_II.items():
            st = acc["mechanism"]["per_method"].get(m)
            if st and st["eu_mean"] > pm:
                found.append(f"Table II, `{m}` on the cam stand-in: mean |e_u| {st['eu_mean']:.2f} km/h against "
                             f"{pm:.2f} (valid {100 * st['valid']:.0f} %)")
        for (lo, hi), p in PAPER_TABLE_IV.items():
            st = acc["mechanism"]["per_band"].get((DEFAULT_METHOD, lo, hi))
            if st and st["eu_pct"] > p[2]:
                found.append(f"Table IV {lo}-{hi} km/h, `{DEFAULT_METHOD}` on the cam stand-in: {st['eu_pct']:.2f} % "
                             f"against {p[2]:.2f} %")
    t3 = R.get("table3")
    if t3:
        for env, p in PAPER_TABLE_III.items():
            for m in (DEFAULT_METHOD, "weighted"):
                d = t3[env]["weather"]["methods"][m]
                if d["e_u"] > p[5] or d["e_v"] > p[6]:
                    found.append(f"Table III {env}, `{m}`: |e_u| {d['e_u']:.2f}, |e_v| {d['e_v']:.2f} km/h against "
                                 f"{p[5]:.2f}, {p[6]:.2f}")
    t5 = R.get("table5")
    if t5:
        for theta, p in PAPER_TABLE_V.items():
            q = t5[theta]["methods"][DEFAULT_METHOD]
            if q["img_v"]["mean"] > p[0] or q["img_slip"]["mean"] > p[2]:
                found.append(f"Table V {theta} deg: |e_v| {q['img_v']['mean']:.2f} km/h, |e_beta| "
                             f"{q['img_slip']['mean']:.2f} deg against {p[0]:.2f}, {p[2]:.2f}")
    t6 = R.get("table6", {}).get("urban")
    if t6:
        if t6["mmb"]["max"] > PAPER_TABLE_VI["MMB"][2]:
            found.append(f"Table VI urban: MMB max error {t6['mmb']['max']:.2f} m against {PAPER_TABLE_VI['MMB'][2]:g}")
        if t6["mmb"]["mean"] >= t6["encoder"]["mean"]:
            found.append(f"Table VI urban: MMB mean error {t6['mmb']['mean']:.2f} m is not below the encoder's "
                         f"{t6['encoder']['mean']:.2f} m here (the paper: 3.24 against 5.88); both share the gyro, "
                         "whose heading drift dominates over this distance")
    out = ["## Where this implementation does worse than the paper", "",
           "Computed from the tables above (the comparable numbers only; the stand-ins differ from the paper's "
           "roads, so read these as pointers, not verdicts):", ""]
    out += [f"- {x}" for x in found] if found else ["- nowhere among the comparable numbers"]
    return out + [""]


# --------------------------------------------------------------------------- figures
def plot_figures(rep: PaperReport, out_dir) -> dict:
    """Draw the report's figures as PNG files in ``out_dir``; returns section -> list of file names.

    Raises ImportError when matplotlib is not installed.
    """
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    R = rep.results
    made = {}

    def save(fig, name, section):
        fig.tight_layout()
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        made.setdefault(section, []).append(name)

    if "fig8" in R:
        r = R["fig8"]
        fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
        titles = ("(a) |sigma_u / sigma_alpha|", f"(b) |sigma_v / sigma_alpha|, v = {r['v_b']:g} km/h",
                  "(c) |sigma_v / sigma_beta|")
        for ax, key, title in zip(axes, ("su_sa", "sv_sa", "sv_sb"), titles):
            for vc, c in r["curves"].items():
                ax.plot(r["u_grid"], c[key], label=f"vc = {vc:g}")
            ax.set_title(title)
            ax.set_xlabel("u (km/h)")
            ax.set_yscale("log")
        axes[0].set_ylabel("km/h per rad")
        axes[0].legend(fontsize=8)
        save(fig, "fig8_error_propagation.png", "fig8")
    if "accuracy" in R:
        r = R["accuracy"]
        from ..bench.accuracy import BANDS

        fig, ax = plt.subplots(figsize=(7, 3.8))
        mids = [(lo + min(hi, 100)) / 2 for lo, hi in BANDS]
        ax.plot(mids, [p[0] for p in PAPER_TABLE_IV.values()], "ks-", label="paper Table IV")
        for sc, ls in (("mechanism", "-"), ("ideal", "--")):
            for m in ("weighted", DEFAULT_METHOD):
                ys = [r[sc]["per_band"].get((m, lo, int(round(hi))), {}).get("eu_mean", np.nan) for lo, hi in BANDS]
                ax.plot(mids, ys, ls, marker="o", label=f"{m} ({'cam' if sc == 'mechanism' else sc})")
        ax.set_xlabel("speed band centre (km/h)")
        ax.set_ylabel("mean |e_u| (km/h)")
        ax.set_title("Table IV: longitudinal error by speed band")
        ax.legend(fontsize=8)
        save(fig, "table4_speed_bands.png", "accuracy")
    if "table3" in R:
        _plot_environment_frames(rep, out, save, plt)
    if "fig13" in R:
        r = R["fig13"]
        fig, axes = plt.subplots(1, 2, figsize=(11, 4))
        for ax, key, title in zip(axes, ("e_u", "e_v"), ("|e_u| (km/h)", "|e_v| (km/h)")):
            im = ax.imshow(r[key][DEFAULT_METHOD], origin="lower", aspect="auto", cmap="viridis",
                           extent=(r["frequencies_rpm"][0], r["frequencies_rpm"][-1], r["amplitudes_deg"][0],
                                   r["amplitudes_deg"][-1]))
            fig.colorbar(im, ax=ax)
            ax.set_xlabel("roll frequency (r/min)")
            ax.set_ylabel("roll amplitude (deg)")
            ax.set_title(f"Fig. 13: {title}, u = 30 km/h, {DEFAULT_METHOD}")
        save(fig, "fig13_roll_vibration.png", "fig13")
    if "table6" in R:
        for name, d in R["table6"].items():
            c = d["curves"]
            fig, axes = plt.subplots(1, 3, figsize=(14, 4))
            ax = axes[0]
            ax.plot(c["truth_t"], c["truth_u"] * 3.6, "k", lw=1, label="truth u")
            ax.plot(c["t"], c["u"] * 3.6, lw=0.8, label="MMB u")
            ax.plot(c["t"], c["enc_speed"] * 3.6, lw=0.6, alpha=0.7, label="encoder")
            ax.plot(c["truth_t"], c["truth_v"] * 3.6, "k--", lw=1, label="truth v")
            ax.plot(c["t"], c["v"] * 3.6, lw=0.8, label="MMB v")
            ax.set_xlabel("t (s)")
            ax.set_ylabel("km/h")
            ax.set_title(f"{name}: velocity")
            ax.legend(fontsize=7)
            ax = axes[1]
            ax.plot(c["truth_x"], c["truth_y"], "k", lw=1.5, label="truth")
            ax.plot(c["x"], c["y"], lw=1, label="MMB + gyro")
            ax.plot(c["enc_x"], c["enc_y"], lw=1, label="encoder + gyro")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("X (m)")
            ax.set_ylabel("Y (m)")
            ax.set_title(f"{name}: path ({d['distance_m']:.0f} m)")
            ax.legend(fontsize=7)
            ax = axes[2]
            ax.plot(c["err_dist"], c["err"], label="MMB + gyro")
            ax.plot(c["enc_err_dist"], c["enc_err"], label="encoder + gyro")
            ax.set_xlabel("distance travelled (m)")
            ax.set_ylabel("position error (m)")
            ax.set_title(f"{name}: position error")
            ax.legend(fontsize=7)
            fig_no = {"circle1": "fig25", "circle5": "fig26", "urban": "fig27"}.get(name, name)
            save(fig, f"{fig_no}_{name}.png", "table6")
    if "optimal_vc" in R:
        r = R["optimal_vc"]
        us = list(r["speeds"])
        fig, ax = plt.subplots(figsize=(7, 3.8))
        for mode, mk in (("fixed", "o-"), ("adaptive", "s-")):
            ax.plot(us, [r["speeds"][u][mode]["e_u"]["mean"] for u in us], mk, label=f"|e_u|, vc {mode}")
            ax.plot(us, [r["speeds"][u][mode]["e_v"]["mean"] for u in us], mk.replace("-", "--"),
                    label=f"|e_v|, vc {mode}")
        ax.set_xlabel("u (km/h)")
        ax.set_ylabel("mean error (km/h)")
        ax.set_title("eq. 22: vc fixed at 25 km/h vs adapted to u")
        ax.legend(fontsize=8)
        save(fig, "eq22_adaptive_vc.png", "optimal_vc")
    return made


def _plot_environment_frames(rep, out, save, plt):
    """One simulated frame of each environment (like the paper's Figs. 18-21 (a))."""
    from ..sim import MotionState, render_weather_frame

    tex = _Textures()(rep.settings.textures[0])
    sensor = _sensor()
    fig, axes = plt.subplots(1, len(ENVIRONMENTS), figsize=(4 * len(ENVIRONMENTS), 3.2))
    for ax, env in zip(axes, ENVIRONMENTS):
        rng = np.random.default_rng([rep.settings.seed, 18, ENVIRONMENTS.index(env)])
        ground, around = _environment_ground(env, tex, rng)
        u = PAPER_TABLE_III[env][0]
        origin = _seq_origins(rng, tex.shape, u, 0.0, 1, sensor.scale, around=around, spread=60.0)[0]
        frame = render_weather_frame(ground, sensor, MotionState(u=u, origin=origin),
                                     particles=_environment_air(env, sensor.shape, [rep.settings.seed, 18]), rng=1)
        ax.imshow(frame, cmap="gray", vmin=0, vmax=255)
        ax.set_title(f"{env}, u = {u:g} km/h", fontsize=9)
        ax.axis("off")
    save(fig, "table3_environments.png", "table3")
