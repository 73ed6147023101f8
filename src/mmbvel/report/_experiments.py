"""The paper's experiments, each recomputed on simulated stand-ins (the paper's are road experiments).

Each ``experiment_*`` function runs one of the paper's results and returns
its typed result (:mod:`._results`); every random draw derives from
``settings.seed``, so a run is reproducible. Fig. 8 is pure computation;
the others render frames with :mod:`mmbvel.sim` and estimate them with
:class:`mmbvel.estimator.Estimator`. Table VI tracks whole drives: the
tracking loop is :func:`track_drive`, the comparison with the truth
:func:`evaluate_drive`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from .. import physics
from ..estimator import DEFAULT_METHOD, METHODS, Estimator
from ._quoted import PAPER_FIG13, PAPER_TABLE_III, PAPER_TABLE_V, PAPER_VC_KMH
from ._results import (
    AccuracyResult,
    AngleErrors,
    DriveCurves,
    DriveResult,
    DriveTrack,
    EnvironmentPair,
    EnvironmentRun,
    Fig8Result,
    Fig8Row,
    Fig13Result,
    OptimalVcResult,
    PositionErrors,
    RadiusErrors,
    RatioCurves,
    RotationErrors,
    RotationRun,
    ScenarioAccuracy,
    Table1Result,
    Table3Result,
    Table5Result,
    Table6Result,
    VcComparison,
    VcRun,
    VelocitySummary,
    abs_stats,
)
from ._settings import PaperSettings

__all__ = [
    "ENVIRONMENTS",
    "Textures",
    "experiment_fig8",
    "experiment_table1",
    "experiment_accuracy",
    "experiment_table3",
    "experiment_table5",
    "experiment_fig13",
    "experiment_table6",
    "experiment_optimal_vc",
    "track_drive",
    "evaluate_drive",
    "environment_ground",
    "environment_air",
    "paper_sensor",
    "sequence_origins",
]

KMH = 1.0 / 3.6  # m/s per km/h
FPS = 30.0
HALF_STROKE = 40.0  # px at vc = 25 km/h: the accuracy benchmark's middle stroke
NOISE = 2.0

#: The methods the frame-level experiments (Tables III and V, Fig. 13) compare.
COMPARED_METHODS = (DEFAULT_METHOD, "weighted")

#: The environments of Table III, in the paper's order.
ENVIRONMENTS = ("snowy", "rainy", "white ground paintings", "doubled centerline")


# --------------------------------------------------------------------------- helpers
def _progress(progress, iterable, desc, total=None):
    return progress(iterable, desc=desc, total=total) if progress else iterable


class Textures:
    """Ground textures by name, loaded once; ``"procedural"`` is a seeded procedural asphalt."""

    def __init__(self):
        self._cache = {}

    def __call__(self, name):
        if name not in self._cache:
            from ..sim import load_texture, procedural_asphalt

            self._cache[name] = procedural_asphalt(seed=7) if name == "procedural" else load_texture(name)
        return self._cache[name]


def paper_sensor(vc=PAPER_VC_KMH, **kw):
    """The simulated camera at modulation speed ``vc`` (km/h): noise sigma 2, the half-stroke scaled with vc."""
    from ..sim import SensorConfig

    return SensorConfig(vc=vc, noise_sigma=NOISE, **kw).with_half_stroke(HALF_STROKE * vc / PAPER_VC_KMH)


def sequence_origins(rng, texture_shape, u, v, n, scale, *, around=None, spread=40.0):
    """Frame origins of n consecutive frames at 30 frames/s (km/h speeds, ``scale`` px/m).

    The first origin is drawn uniformly over the texture, or within
    ``spread`` px of ``around``; the others follow the motion.
    """
    th, tw = texture_shape
    if around is None:
        ox, oy = rng.uniform(0, tw), rng.uniform(0, th)
    else:
        ox, oy = around[0] + rng.uniform(-spread, spread), around[1] + rng.uniform(-spread, spread)
    dx = u * KMH * scale / FPS
    dy = v * KMH * scale / FPS
    return [(ox - k * dx, oy - k * dy) for k in range(n)]


# --------------------------------------------------------------------------- Fig. 8
def _fig8_row(u, v_b, vc_scan, sigma, n, rng) -> Fig8Row:
    """The optimal vc at speed ``u`` (analytic and Monte Carlo) and the three ratios at vc = 25 km/h."""
    an = np.asarray(physics.error_propagation_ratios(u, v_b * 0.0, vc_scan)[0])
    mc = []
    z = rng.standard_normal(n)  # common random numbers: one set of draws for the whole vc scan
    for vc in vc_scan:
        m1, m2 = physics.slopes_from_velocity(u, 0.0, vc)
        al, be = physics.angles_from_slopes(m1, m2)
        uu, _ = physics.velocity_from_angles_approx(al + sigma * z, be, vc)
        mc.append(np.std(uu) / sigma)
    mc = np.asarray(mc)
    # the three ratios at the paper's vc = 25 km/h, analytic and Monte Carlo (v = v_b for the v ratios)
    m1, m2 = physics.slopes_from_velocity(u, v_b, PAPER_VC_KMH)
    al, be = physics.angles_from_slopes(m1, m2)
    da = sigma * rng.standard_normal(n)
    db = sigma * rng.standard_normal(n)
    ua, va = physics.velocity_from_angles_approx(al + da, be, PAPER_VC_KMH)
    _, vb = physics.velocity_from_angles_approx(al, be + db, PAPER_VC_KMH)
    ratios_an = physics.error_propagation_ratios(u, v_b, PAPER_VC_KMH)
    return Fig8Row(
        u=u,
        vc_opt_analytic=float(vc_scan[int(np.argmin(an))]),
        vc_opt_mc=float(vc_scan[int(np.argmin(mc))]),
        vc_opt_eq22=float(physics.optimal_modulation_speed(u)),
        at_vc25_analytic=tuple(float(x) for x in ratios_an),
        at_vc25_mc=(float(np.std(ua) / sigma), float(np.std(va) / sigma), float(np.std(vb) / sigma)),
        sv_sb_spread=float(np.ptp(physics.error_propagation_ratios(u, 0.0, vc_scan)[2])),
    )


def experiment_fig8(settings: PaperSettings) -> Fig8Result:
    """Error-propagation ratios sigma_u/sigma_alpha, sigma_v/sigma_alpha, sigma_v/sigma_beta (paper Fig. 8, eqs. 19-22).

    Analytic: the absolute entries of F_theta (eq. 19) from
    :func:`mmbvel.physics.error_propagation_ratios`. Monte Carlo: alpha (or
    beta) perturbed by a small Gaussian, u and v recomputed by eqs. 11-12,
    and the ratio of the spreads; the vc that minimises sigma_u/sigma_alpha
    for each u is read off both.

    Parameters
    ----------
    settings : PaperSettings
        ``fig8_samples`` draws per Monte Carlo point.

    Returns
    -------
    Fig8Result

    Examples
    --------
    >>> from mmbvel.report import settings_for
    >>> r = experiment_fig8(replace(settings_for(quick=True), fig8_samples=500))
    >>> [row.vc_opt_eq22 for row in r.rows]
    [10.0, 20.0, 50.0, 80.0, 100.0]
    """
    rng = np.random.default_rng([settings.seed, 8])
    u_grid = np.linspace(2.0, 100.0, 50)
    vc_curves = (10.0, 25.0, 50.0, 75.0, 100.0)
    v_b = 5.0  # lateral speed of panel (b), km/h
    curves = {}
    for vc in vc_curves:
        a, _, c = physics.error_propagation_ratios(u_grid, 0.0 * u_grid, vc)
        _, b, _ = physics.error_propagation_ratios(u_grid, v_b + 0.0 * u_grid, vc)
        curves[vc] = RatioCurves(su_sa=np.asarray(a), sv_sa=np.asarray(b), sv_sb=np.asarray(c))
    sigma = 1e-4  # rad
    n = settings.fig8_samples
    vc_scan = np.linspace(5.0, 150.0, 146)
    rows = tuple(_fig8_row(u, v_b, vc_scan, sigma, n, rng) for u in (10.0, 20.0, 50.0, 80.0, 100.0))
    return Fig8Result(u_grid=u_grid, curves=curves, v_b=v_b, rows=rows, sigma=sigma, samples=n,
                      vc_scan=(float(vc_scan[0]), float(vc_scan[-1]), float(vc_scan[1] - vc_scan[0])))


# --------------------------------------------------------------------------- Table I
def experiment_table1(settings: PaperSettings, progress=None) -> Table1Result:
    """Time per frame of every method (paper Table I), single-threaded, with cv2.phaseCorrelate and rfft2 as references.

    Parameters
    ----------
    settings : PaperSettings
        ``speed_repeats`` timed calls per method, ``speed_stream`` frames of the memory stream.
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)``, a progress bar.

    Returns
    -------
    Table1Result
    """
    from ..bench.speed import run_speed

    rep = run_speed(methods=METHODS, repeats=settings.speed_repeats, stream_frames=settings.speed_stream,
                    sizes=((256, 192),), size_repeats=max(settings.speed_repeats // 10, 10),
                    progress=(lambda it: _progress(progress, it, "Table I memory stream", settings.speed_stream)))
    return Table1Result(methods=rep["methods"], references=rep["references"], repeats=rep["repeats"],
                        frame_shape=rep["frame_shape"], machine=rep["machine"])


# --------------------------------------------------------------------------- Tables II and IV
def experiment_accuracy(settings: PaperSettings, progress=None) -> AccuracyResult:
    """Errors per method (paper Table II) and per speed band (Table IV) from :mod:`mmbvel.bench.accuracy`.

    Two stand-ins: ``ideal`` (a triangle stroke, noise sigma 2) and
    ``mechanism`` (a cam: turn rounded over 5-20 % of the exposure, a random
    stroke phase, noise sigma 2-6), closer to the paper's hardware.

    Parameters
    ----------
    settings : PaperSettings
        ``textures``, ``accuracy_speeds`` and ``accuracy_frames``.
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)``, a progress bar.

    Returns
    -------
    AccuracyResult
    """
    from ..bench.accuracy import make_cases, run_accuracy, summarize

    out = {}
    for sc in ("ideal", "mechanism"):
        cases = make_cases(scenario=sc, textures=list(settings.textures), n_speeds=settings.accuracy_speeds,
                           seed=settings.seed)
        recs = run_accuracy(cases, vc=PAPER_VC_KMH, methods=METHODS, frames_per_case=settings.accuracy_frames,
                            progress=lambda it, sc=sc: _progress(progress, it, f"Tables II/IV ({sc})", len(cases)))
        per_method, per_band = summarize(recs)
        out[sc] = ScenarioAccuracy(
            cases=len(cases),
            frames=len(cases) * settings.accuracy_frames,
            per_method={m: per_method[(sc, m)] for m in METHODS if (sc, m) in per_method},
            per_band={(m, lo, int(round(hi))): s for (s_, m, lo, hi), s in per_band.items() if s_ == sc},
        )
    return AccuracyResult(**out)


# --------------------------------------------------------------------------- Table III
def environment_ground(env, texture, rng):
    """The ground of an environment of Table III (it moves with the ground) and where to look at it.

    Returns the ground texture and the point to start the frames near
    (None: anywhere); ``"clear"`` is the texture itself.
    """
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


def environment_air(env, shape, seed):
    """The particles in the air of an environment (flakes, drops), or None; they do not move with the ground."""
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


def _mean_angle_errors(rows) -> AngleErrors:
    """Mean of each |e| over the valid frames (``None``: an invalid frame) and the valid share."""
    ok = [r for r in rows if r is not None]
    means = {k: abs_stats([r[k] for r in ok]).mean for k in ("e_m1", "e_m2", "e_alpha", "e_beta", "e_u", "e_v")}
    return AngleErrors(**means, valid=len(ok) / len(rows) if rows else math.nan)


def _environment_run(env, control, settings, textures, sensor) -> EnvironmentRun:
    """The sequences of one environment of Table III, or (``control``) the same sequences on the clear ground."""
    from ..sim import MotionState, render_weather_frame

    u = PAPER_TABLE_III[env][0]
    rng = np.random.default_rng([settings.seed, 3, ENVIRONMENTS.index(env)])  # the control sees the same cases
    errs = {m: [] for m in COMPARED_METHODS}
    n_frames = 0
    for c in range(settings.env_cases):
        tex = textures(settings.textures[c % len(settings.textures)])
        ground, around = environment_ground(env, tex, rng)
        if control:
            ground = tex
        origins = sequence_origins(rng, tex.shape, u, 0.0, settings.env_frames, sensor.scale, around=around,
                                   spread=60.0)
        if env == "white ground paintings":  # start before the painting so the sequence drives over its edges
            shift = rng.uniform(0.3, 0.7) * u * KMH * sensor.scale / FPS * settings.env_frames
            origins = [(x + shift, y) for x, y in origins]
        ests = {m: Estimator(PAPER_VC_KMH, m) for m in COMPARED_METHODS}
        for k, origin in enumerate(origins):
            seed = [settings.seed, 3, ENVIRONMENTS.index(env), c, k]
            air = None if control else environment_air(env, sensor.shape, seed + [1])
            frame = render_weather_frame(ground, sensor, MotionState(u=u, v=0.0, origin=origin), particles=air,
                                         rng=np.random.default_rng(seed))
            n_frames += 1
            for m, est in ests.items():
                r = est.estimate(frame)
                errs[m].append(_angle_errors(r, u, 0.0, PAPER_VC_KMH) if r.valid else None)
    return EnvironmentRun(u=u, frames=n_frames, methods={m: _mean_angle_errors(rows) for m, rows in errs.items()})


def experiment_table3(settings: PaperSettings, progress=None, textures=None) -> Table3Result:
    """Inclination-angle and velocity errors in the paper's environments (Table III), each beside a clear ground.

    For each environment, ``env_cases`` short sequences (``env_frames``
    consecutive frames at 30 frames/s) over the textures at the paper's
    u_true with v = 0, vc = 25 km/h; the same cases on the clear ground
    as a control.

    Parameters
    ----------
    settings : PaperSettings
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)``, a progress bar.
    textures : Textures, optional
        A texture cache shared between experiments.

    Returns
    -------
    Table3Result
    """
    textures = textures or Textures()
    sensor = paper_sensor()
    runs = {}
    jobs = [(env, ctl) for env in ENVIRONMENTS for ctl in (False, True)]
    for env, control in _progress(progress, jobs, "Table III environments", len(jobs)):
        runs[env, control] = _environment_run(env, control, settings, textures, sensor)
    return Table3Result(environments={env: EnvironmentPair(weather=runs[env, False], clear=runs[env, True])
                                      for env in ENVIRONMENTS})


# --------------------------------------------------------------------------- Table V
_ROTATION_KEYS = ("img_v", "img_slip", "body_v", "body_slip", "u")


def _rotation_run(theta, settings, textures, sensor) -> RotationRun:
    """The drives of Table V seen by a camera rotated by ``theta`` deg: errors in the image and body axes."""
    from ..sim import MotionState, render_frame
    from ..tracking import Mount

    mount = Mount(rotation_deg=float(theta), speed_unit="km/h")
    M = mount.matrix
    rng = np.random.default_rng([settings.seed, 5])  # every angle sees the same drives
    rows = {m: {key: [] for key in _ROTATION_KEYS} for m in COMPARED_METHODS}
    for c in range(settings.rotation_cases):
        tex = textures(settings.textures[c % len(settings.textures)])
        speed = float(rng.uniform(20.0, 60.0))
        slip = math.radians(float(rng.uniform(-2.0, 2.0)))
        ub, vb = speed * math.cos(slip), speed * math.sin(slip)
        ui, vi = M.T @ np.array([ub, vb])  # body = M image, so image = M^T body
        origins = sequence_origins(rng, tex.shape, ui, vi, settings.rotation_frames, sensor.scale)
        ests = {m: Estimator(PAPER_VC_KMH, m) for m in COMPARED_METHODS}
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
    methods = {}
    for m, d in rows.items():
        valid = sum(x is not None for x in d["img_v"]) / max(len(d["img_v"]), 1)
        methods[m] = RotationErrors(**{k: abs_stats(vals) for k, vals in d.items()}, valid=valid)
    return RotationRun(frames=settings.rotation_cases * settings.rotation_frames, methods=methods)


def experiment_table5(settings: PaperSettings, progress=None, textures=None) -> Table5Result:
    """Lateral velocity and side-slip errors with the camera rotated about its optical axis (paper Table V).

    The vehicle drives with a small side-slip (|beta| <= 2 deg) at 20-60
    km/h; the camera is mounted rotated by theta, so the frame shows the body
    velocity rotated by -theta (image v = -U sin(theta) + ...). Reported: the
    errors in the image axes -- what the paper measured, its truth being
    v_wheel sin(theta) -- and in the body axes after rotating the estimate
    back with :class:`mmbvel.tracking.Mount`.

    Parameters
    ----------
    settings : PaperSettings
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)``, a progress bar.
    textures : Textures, optional
        A texture cache shared between experiments.

    Returns
    -------
    Table5Result
    """
    textures = textures or Textures()
    sensor = paper_sensor()
    angles = {}
    for theta in _progress(progress, tuple(PAPER_TABLE_V), "Table V camera rotation", len(PAPER_TABLE_V)):
        angles[theta] = _rotation_run(theta, settings, textures, sensor)
    return Table5Result(angles=angles)


# --------------------------------------------------------------------------- Fig. 13
def experiment_fig13(settings: PaperSettings, progress=None, textures=None) -> Fig13Result:
    """Velocity errors under roll vibration within the exposure (paper Fig. 13): u = 30 km/h, v = 0.

    A grid of amplitudes 0.3-2.7 deg by frequencies 600-11 400 r/min,
    ``roll_frames`` frames per cell over the textures, each with a random
    roll phase; the roll shifts the view by ``h tan(A sin(2 pi f t))``
    with the camera 0.3 m above the ground.

    Parameters
    ----------
    settings : PaperSettings
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)``, a progress bar.
    textures : Textures, optional
        A texture cache shared between experiments.

    Returns
    -------
    Fig13Result
    """
    from ..sim import MotionState, render_frame

    textures = textures or Textures()
    sensor = paper_sensor()
    amps = np.linspace(*PAPER_FIG13["amplitude_deg"], settings.roll_grid)
    freqs = np.linspace(*PAPER_FIG13["frequency_rpm"], settings.roll_grid)
    u = PAPER_FIG13["u_kmh"]
    methods = COMPARED_METHODS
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
            eu[m][i, j] = abs_stats(e_u[m]).mean
            ev[m][i, j] = abs_stats(e_v[m]).mean
            valid[m][i, j] = sum(x is not None for x in e_u[m]) / len(e_u[m])
    return Fig13Result(amplitudes_deg=amps, frequencies_rpm=freqs, u=u, e_u=eu, e_v=ev, valid=valid,
                       frames_per_cell=settings.roll_frames, camera_height_m=sensor.camera_height)


# --------------------------------------------------------------------------- Table VI, Figs. 25-27
def _repeat_motion(motion, times: int):
    """``motion`` driven ``times`` times in a row."""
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


def track_drive(sim, *, vc, exposure, standstill, progress=None, desc="") -> DriveTrack:
    """Track a simulated drive frame by frame, as ``mmbvel track --stationary-start --exposure`` does.

    The gyro's bias is its mean over the standstill of the first
    ``standstill`` s (:func:`mmbvel.kinematics.stationary_gyro_bias`),
    removed from every sample; the frames and the gyro's rate at their times
    go through :func:`mmbvel.tracking.track_frames`, the loop of ``mmbvel
    track`` (the default estimator, its Kalman filter, zero-velocity updates
    while stationary, each frame corrected for the change of speed during
    its exposure).

    Parameters
    ----------
    sim : mmbvel.sim.DriveSimulator
        The drive: its frames and its gyro.
    vc : float
        Modulation speed, m/s.
    exposure : float
        The camera's exposure, s.
    standstill : float
        Length of the standstill at the start, s; 0 for none (no bias is
        removed and no frame is a zero-velocity update, as ``mmbvel track``
        without ``--stationary-start``).
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)``, a progress bar.
    desc : str
        The progress bar's label.

    Returns
    -------
    DriveTrack
        The track's rows (SI units) and the gyro with its bias removed.
    """
    from ..kinematics import unbiased_yaw_rate
    from ..tracking import GyroInterpolator, Mount, Tracker, track_frames

    gyro = sim.gyro()
    rate, bias = unbiased_yaw_rate(gyro["t"], gyro["yaw_rate"], standstill)
    gyro = {"t": gyro["t"], "yaw_rate": rate}
    tracker = Tracker(Estimator(vc, speed_unit="m/s", frame_interval=1.0 / FPS), mount=Mount(speed_unit="m/s"),
                      exposure=exposure)
    n = len(sim)
    t = np.empty(n)
    x, y, h, u, v, ok = (np.empty(n) for _ in range(6))
    frames = _progress(progress, ((fr.index, fr.t, fr.frame, None) for fr in sim.frames()), desc, n)
    # the log is unbiased already: passed as an interpolator, track_frames uses it as it is
    for f in track_frames(tracker, frames, gyro=GyroInterpolator(gyro["t"], gyro["yaw_rate"]),
                          stationary_start=standstill):
        k, row = f.index, f.row
        t[k], x[k], y[k], h[k] = row.t, row.x, row.y, row.heading
        u[k] = row.u if row.valid else np.nan
        v[k] = row.v if row.valid else np.nan
        ok[k] = row.valid
    return DriveTrack(t=t, x=x, y=y, heading=h, u=u, v=v, valid=ok, gyro=gyro, gyro_bias=bias)


def _position_errors(pos) -> PositionErrors:
    return PositionErrors(**{k: pos[k] for k in ("mean", "rmse", "max", "final", "max_percent")})


def evaluate_drive(name, sim, track: DriveTrack, *, standstill, duration_setting) -> DriveResult:
    """Compare a tracked drive and the encoder baseline (wheel speed + the same gyro) with the truth.

    Parameters
    ----------
    name : str
        The drive's name (``circle1``, ``circle5``, ``urban``).
    sim : mmbvel.sim.DriveSimulator
        The drive: its truth and its encoder.
    track : DriveTrack
        From :func:`track_drive`.
    standstill : float
        Length of the standstill at the start, s.
    duration_setting : float or None
        The drive's length asked for (None: the whole drive).

    Returns
    -------
    DriveResult
    """
    from ..evaluation import align_start, encoder_baseline, position_errors, truth_at, velocity_errors

    t = track.t
    truth = sim.truth()
    xa, ya, _ = align_start(t, track.x, track.y, track.heading, truth)
    pos = position_errors(t, xa, ya, truth)
    vel = velocity_errors(t, track.u, track.v, track.valid, truth)
    enc = sim.encoder()
    _, p0 = truth_at(truth, [float(enc["t"][0])], ("x", "y", "heading"))
    tr = encoder_baseline(enc, track.gyro, x0=float(p0["x"][0]), y0=float(p0["y"][0]),
                          heading0=float(p0["heading"][0]))
    pos_enc = position_errors(tr.t, tr.x, tr.y, truth)
    radius = None
    if name.startswith("circle"):
        sel = t > standstill
        xt, yt = np.interp(t[sel], truth["t"], truth["x"]), np.interp(t[sel], truth["t"], truth["y"])
        radius = RadiusErrors(mmb=_circle_radius_error(xa[sel], ya[sel], xt, yt),
                              encoder=_circle_radius_error(np.interp(t[sel], tr.t, tr.x), np.interp(t[sel], tr.t, tr.y),
                                                           xt, yt))
    velocity = VelocitySummary(u_mean_abs_kmh=vel["u"]["mean_abs"] / KMH, u_mean_percent=vel["u"]["mean_percent"],
                               v_mean_abs_kmh=vel["v"]["mean_abs"] / KMH,
                               slip_mean_abs_deg=vel["slip_deg"]["mean_abs"], valid_fraction=vel["valid_fraction"])
    curves = DriveCurves(t=t, u=track.u, v=track.v, x=xa, y=ya, enc_x=tr.x, enc_y=tr.y,
                         enc_speed=np.asarray(enc["speed"]), truth_t=truth["t"], truth_u=truth["u"],
                         truth_v=truth["v"], truth_x=truth["x"], truth_y=truth["y"],
                         err_dist=pos["series"]["distance"], err=pos["series"]["error"],
                         enc_err_dist=pos_enc["series"]["distance"], enc_err=pos_enc["series"]["error"])
    return DriveResult(name=name, duration_s=sim.duration, distance_m=sim.distance, frames=len(t),
                       standstill_s=standstill, gyro_bias_removed=track.gyro_bias, duration_setting_s=duration_setting,
                       mmb=_position_errors(pos), encoder=_position_errors(pos_enc), velocity=velocity,
                       curves=curves, radius_error_m=radius)


def experiment_table6(settings: PaperSettings, progress=None) -> Table6Result:
    """Dead reckoning on the paper's drives, MMB + gyro against the wheel encoder + the same gyro (Table VI, Figs. 25-27).

    Each drive (circle of 20 m once and five times at 20 km/h; the urban
    loop) is rendered by :class:`mmbvel.sim.DriveSimulator` over a road
    photo, after a standstill (the gyro's bias is taken there, as ``mmbvel
    track --stationary-start`` does), tracked frame by frame by
    :func:`track_drive` with the simulated MEMS gyro
    (:data:`mmbvel.sim.GYRO_BIAS`, :data:`mmbvel.sim.GYRO_NOISE`), and
    compared with the truth by :func:`evaluate_drive`
    (:mod:`mmbvel.evaluation`), like ``mmbvel simulate-drive | track
    --exposure | evaluate``.

    Parameters
    ----------
    settings : PaperSettings
        ``drives`` and ``drive_standstill``.
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)``, a progress bar.

    Returns
    -------
    Table6Result
    """
    from ..sim import DriveSimulator, SensorConfig, load_texture

    texture = load_texture("polyhaven_asphalt_02")
    vc = PAPER_VC_KMH * KMH
    sensor = SensorConfig(vc=vc, speed_unit="m/s", noise_sigma=NOISE).with_half_stroke(HALF_STROKE)
    still = settings.drive_standstill
    drives = {}
    for d, (name, length) in enumerate(settings.drives):
        motion = _drive_motion(name, length).with_standstill(still)
        sim = DriveSimulator(motion, texture, sensor, fps=FPS, seed=settings.seed + d)
        track = track_drive(sim, vc=vc, exposure=sensor.exposure, standstill=still, progress=progress,
                            desc=f"Table VI {name}")
        drives[name] = evaluate_drive(name, sim, track, standstill=still, duration_setting=length)
    return Table6Result(drives=drives)


# --------------------------------------------------------------------------- eq. 22, vc adapted
def _vc_run(u0, adaptive, settings, textures, base, vc_range) -> VcRun:
    """The sequences starting at ``u0`` km/h with vc fixed at 25 km/h or (``adaptive``) following the estimate."""
    from ..sim import MotionState, render_frame

    du = 0.1 * 9.80665 / KMH / FPS  # km/h per frame at 0.1 g
    rng = np.random.default_rng([settings.seed, 22, int(u0)])  # both modes drive the same sequences
    eu, ev, vcs = [], [], []
    for c in range(settings.optvc_cases):
        tex = textures(settings.textures[c % len(settings.textures)])
        th, tw = tex.shape
        x, y = float(rng.uniform(0, tw)), float(rng.uniform(0, th))
        est = Estimator(PAPER_VC_KMH, DEFAULT_METHOD)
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
            x -= u * KMH * base.scale / FPS
            y -= 1.0 * KMH * base.scale / FPS
            if adaptive and r.valid:
                vc = float(np.clip(r.u, *vc_range))
                est.set_modulation_speed(vc)
    return VcRun(e_u=abs_stats(eu), e_v=abs_stats(ev), vc_mean=float(np.mean(vcs)),
                 valid=sum(e is not None for e in eu) / max(len(eu), 1))


def experiment_optimal_vc(settings: PaperSettings, progress=None, textures=None,
                          vc_range=(10.0, 100.0)) -> OptimalVcResult:
    """Errors with vc fixed at 25 km/h against vc adapted to the estimated u frame by frame (paper eq. 22).

    Short sequences at each speed (accelerating gently at 0.1 g, v = 1
    km/h). The exposure is the camera's and stays fixed (half-stroke 40 px at
    25 km/h), so the stroke grows with vc. Adapted: frame 0 at vc = 25 km/h;
    after each frame ``Estimator.set_modulation_speed(clip(u_est,
    *vc_range))`` and the next frame rendered with that vc (eq. 22:
    vc_opt = u). The first frame of each sequence is left out of both.

    Parameters
    ----------
    settings : PaperSettings
        ``optvc_speeds``, ``optvc_cases`` and ``optvc_frames``.
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)``, a progress bar.
    textures : Textures, optional
        A texture cache shared between experiments.
    vc_range : (float, float)
        The adapted vc's limits, km/h.

    Returns
    -------
    OptimalVcResult
    """
    textures = textures or Textures()
    base = paper_sensor()
    speeds = {}
    for u0 in _progress(progress, settings.optvc_speeds, "eq. 22 adaptive vc", len(settings.optvc_speeds)):
        speeds[u0] = VcComparison(fixed=_vc_run(u0, False, settings, textures, base, vc_range),
                                  adaptive=_vc_run(u0, True, settings, textures, base, vc_range))
    return OptimalVcResult(speeds=speeds, vc_range=vc_range, method=DEFAULT_METHOD, half_stroke_at_25=HALF_STROKE,
                           exposure_s=base.exposure)
