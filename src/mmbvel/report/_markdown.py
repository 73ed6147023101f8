"""The report's markdown: the header, one formatter per section and the closing list of shortfalls.

Each ``format_*`` function takes a section's typed result and the
:class:`~mmbvel.report.PaperReport` (for its settings and environment) and
returns the section's lines: a heading, how it was measured, and a table
"paper | this implementation | how it was measured". Each ``shortfalls_*``
function lists where a section's comparable numbers are worse than the
paper's. :mod:`._sections` puts them together.
"""

from __future__ import annotations

import math

import numpy as np

from ..estimator import DEFAULT_METHOD, METHODS
from ._quoted import (
    PAPER_TABLE_I,
    PAPER_TABLE_II,
    PAPER_TABLE_II_NAMES,
    PAPER_TABLE_III,
    PAPER_TABLE_IV,
    PAPER_TABLE_V,
    PAPER_TABLE_VI,
    PAPER_VC_KMH,
)
from ._settings import CIRCLE_LAP_S

__all__ = [
    "format_header",
    "format_fig8",
    "format_table1",
    "format_accuracy",
    "format_table3",
    "format_table5",
    "format_fig13",
    "format_table6",
    "format_optimal_vc",
    "format_shortfalls",
    "shortfalls_accuracy",
    "shortfalls_table3",
    "shortfalls_table5",
    "shortfalls_table6",
]

_STANDIN = ("*Simulated stand-in:* the paper measured this on a road with its hardware; the numbers here come "
            "from frames rendered by `mmbvel.sim` (exact time integration of the image model over bundled road "
            "photos, 256 x 192 px, sensor noise sigma 2, 8 bit) and estimated by this implementation.")

#: The head of most sections' tables.
_HEAD = ["quantity", "paper", "this implementation", "how it was measured"]


# --------------------------------------------------------------------------- cells and tables
def _f(x, d=2):
    """A number with ``d`` decimals; an en dash for None or NaN.

    Examples
    --------
    >>> _f(1.23456), _f(2, 0), _f(None), _f(float("nan"))
    ('1.23', '2', '–', '–')
    """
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
    """A markdown table's lines.

    Examples
    --------
    >>> print("\\n".join(_table(["a", "|e|"], [[1, 2]])))
    | a | \\|e\\| |
    |---|---|
    | 1 | 2 |
    """
    lines = ["| " + " | ".join(_cell(h) for h in head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(_cell(c) for c in r) + " |" for r in rows]
    return lines


# --------------------------------------------------------------------------- header
def format_header(rep, notes=()) -> list:
    """The report's title, what it is, and the run's facts: command, seed, versions, machine, wall time."""
    s = rep.settings
    env = rep.environment
    lines = [
        "# The paper, reproduced", "",
        "Lee, Kim and Kim (2017), *Measuring Vehicle Velocity in Real Time Using Modulated Motion Blur of Camera "
        "Image Data*, IEEE Trans. Veh. Technol. 66(5): every table and figure with a number in it, recomputed by "
        "`mmbvel` and set beside the published value. The paper's numbers are quoted from its tables (constants "
        "in `mmbvel.report`); everything in the \"this implementation\" columns was measured in this run.", "",
        f"- command: `mmbvel paper{' --quick' if s.quick else ''} --seed {s.seed}` "
        f"({'quick: small samples' if s.quick else 'full run'})",
        f"- seed: {s.seed} (every random draw of every experiment derives from it)",
        f"- mmbvel {env.get('mmbvel')}, Python {env.get('python')}, numpy {env.get('numpy')}, scipy "
        f"{env.get('scipy')}, OpenCV {env.get('opencv')}, matplotlib {env.get('matplotlib')}, tqdm {env.get('tqdm')}",
        f"- machine: {env.get('platform')}; CPU {env.get('cpu')} ({env.get('cores')} cores); timings single-threaded",
        f"- wall time: {rep.wall_time_s:.0f} s (" + ", ".join(f"{k} {v:.0f} s" for k, v in rep.timings.items()) + ")",
        f"- textures: {', '.join(s.textures)}",
        f"- modulation speed vc = {PAPER_VC_KMH:g} km/h (the paper's) unless a section says otherwise; default "
        f"estimator `{DEFAULT_METHOD}`; frames at 30 frames/s", "",
    ]
    lines += [f"- note: {n}" for n in notes]
    if notes:
        lines.append("")
    return lines


# --------------------------------------------------------------------------- Fig. 8
def format_fig8(r, rep) -> list:
    """Fig. 8: the optimal vc per speed, the three ratios at vc = 25 km/h, the flatness of sigma_v/sigma_beta."""
    lines = ["## Fig. 8 – error propagation ratios and the optimal modulation speed (eqs. 19-22)", "",
             "Analytic: |F_theta| of eq. 19 (`mmbvel.physics.error_propagation_ratios`). Monte Carlo: alpha or beta "
             f"perturbed by sigma = {r.sigma:g} rad ({r.samples} draws), u and v recomputed by eqs. 11-12, "
             "ratio of the spreads; vc scanned over "
             f"{r.vc_scan[0]:g}-{r.vc_scan[1]:g} km/h in steps of {r.vc_scan[2]:g}. Pure computation, "
             "no simulated frames.", ""]
    rows = []
    for row in r.rows:
        rows.append([f"vc minimising sigma_u/sigma_alpha at u = {row.u:g} km/h",
                     f"vc_opt = u = {row.vc_opt_eq22:g} (eq. 22)",
                     f"{row.vc_opt_analytic:g} (analytic), {row.vc_opt_mc:g} (Monte Carlo)", "scan of vc"])
    for row in r.rows:
        a, m = row.at_vc25_analytic, row.at_vc25_mc
        rows.append([f"ratios at u = {row.u:g}, v = {r.v_b:g} km/h, vc = 25 (km/h per rad)",
                     "Fig. 8 (a)-(c) (curves only)",
                     f"{_f(a[0], 1)} / {_f(a[1], 1)} / {_f(a[2], 1)} (analytic); {_f(m[0], 1)} / {_f(m[1], 1)} / "
                     f"{_f(m[2], 1)} (MC)", "sigma_u/sigma_alpha / sigma_v/sigma_alpha / sigma_v/sigma_beta"])
    spread = max(row.sv_sb_spread for row in r.rows)
    rows.append(["change of sigma_v/sigma_beta over vc", "\"no remarkable effect\" (Fig. 8c)",
                 f"at most {_f(spread, 3)} km/h per rad over the vc scan (v = 0: it is u / cos^2 beta)",
                 "analytic, every u of the table"])
    return lines + _table(_HEAD, rows) + [""]


# --------------------------------------------------------------------------- Table I
def format_table1(r, rep) -> list:
    """Table I: the paper's timings, then each method's and each reference's median time per frame."""
    lines = ["## Table I – calculation time per frame", "",
             f"`mmbvel.bench.speed.run_speed`: median of {r.repeats} single-threaded calls per method on "
             f"{r.frame_shape[1]} x {r.frame_shape[0]} frames, interleaved in blocks so that the machine's "
             f"drift hits all alike; on {rep.environment.get('cpu')}. The paper's libviso2 (stereo visual odometry) "
             "is not run here; `cv2.phaseCorrelate` of a frame pair (what a ground optical-flow sensor does) stands "
             "in as the optical-flow reference.", ""]
    rows = [[f"{meth} on {cpu} ({os_})", f"{ms:g} ms", "", "paper, Table I"] for cpu, meth, os_, ms in PAPER_TABLE_I]
    for m, st in r.methods.items():
        paper = "6.3 ms (i7, edge + DFT + weighted regression)" if m == "weighted" else ""
        rows.append([f"method `{m}`", paper, f"{_f(st['median_ms'], 3)} ms (p99 {_f(st['p99_ms'], 3)})",
                     "median per frame"])
    for name, st in r.references.items():
        paper = "Libviso2 32.3 ms (i7)" if name.startswith("phase") else ""
        rows.append([name, paper, f"{_f(st['median_ms'], 3)} ms", "median per call"])
    return lines + _table(["what", "paper", "this implementation", "how it was measured"], rows) + [""]


# --------------------------------------------------------------------------- Tables II and IV
def _format_table2(r, rep) -> list:
    """Table II: mean / std of |e_u| per method on the two stand-ins."""
    lines = ["## Table II – comparison of the regression techniques", "", _STANDIN, "",
             f"`mmbvel.bench.accuracy` (`make_cases` / `run_accuracy` / `summarize`): {r.ideal.cases} cases "
             f"x {rep.settings.accuracy_frames} consecutive frames per scenario over the textures, u evenly over "
             "3-100 km/h, v within +-5 km/h, half-strokes 20-60 px; *ideal* = triangle stroke, noise 2; *cam* = the "
             "bench's `mechanism` scenario (cam turn rounded over 5-20 % of the exposure, random stroke phase, noise "
             "2-6), the closer stand-in for the paper's cam. Errors |e_u| in km/h: mean / standard deviation.", ""]
    rows = []
    for m in METHODS:
        p = PAPER_TABLE_II.get(m)
        ideal = r.ideal.per_method.get(m)
        cam = r.mechanism.per_method.get(m)
        name = f"{PAPER_TABLE_II_NAMES[m]} (`{m}`)" if m in PAPER_TABLE_II_NAMES else f"`{m}` (this project)"
        rows.append([name, f"{p[0]:.2f} / {p[1]:.2f}" if p else "–",
                     f"{_f(ideal['eu_mean'], 3)} / {_f(ideal['eu_std'], 3)} (ideal); "
                     f"{_f(cam['eu_mean'], 3)} / {_f(cam['eu_std'], 3)} (cam)",
                     f"valid {_f(100 * ideal['valid'], 1)} % / {_f(100 * cam['valid'], 1)} %; "
                     f"{ideal['n']} + {cam['n']} frames"])
    return lines + _table(["method", "paper mean / std (km/h)", "this implementation mean / std (km/h)",
                           "how it was measured"], rows) + [""]


def _format_table4(r, rep) -> list:
    """Table IV: |e_u| per speed band, the weighted regression and the default method, cam and ideal."""
    lines = ["## Table IV – longitudinal velocity error by speed band", "", _STANDIN, "",
             "The frames of Table II, split by the true u. The paper's figures after Table II use the weighted "
             "regression; both it and this project's default are shown. Each cell: mean |e_u| km/h / std km/h / "
             "mean percentage error.", ""]
    rows = []
    for (lo, hi), p in PAPER_TABLE_IV.items():
        cells = []
        for sc, lab in (("mechanism", "cam"), ("ideal", "ideal")):
            for m in ("weighted", DEFAULT_METHOD):
                st = r.scenario(sc).per_band.get((m, lo, hi))
                if st:
                    cells.append(f"`{m}` {lab}: {_f(st['eu_mean'])} / {_f(st['eu_std'])} / {_f(st['eu_pct'])} %")
        n = r.mechanism.per_band.get((DEFAULT_METHOD, lo, hi), {}).get("n", 0)
        rows.append([f"{lo}-{hi} km/h", f"{p[0]:.2f} / {p[1]:.2f} / {p[2]:.2f} %", "<br>".join(cells),
                     f"{n} frames per method and scenario"])
    return lines + _table(["speed band", "paper", "this implementation", "how it was measured"], rows) + [""]


def format_accuracy(r, rep) -> list:
    """Tables II and IV, both from the accuracy benchmark's frames."""
    return _format_table2(r, rep) + _format_table4(r, rep)


# --------------------------------------------------------------------------- Table III
def format_table3(r, rep) -> list:
    """Table III: the paper's row per environment, then each method in the simulated weather and on clear ground."""
    s = rep.settings
    lines = ["## Table III – environmental effects", "", _STANDIN, "",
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
    for env, p in PAPER_TABLE_III.items():
        rows.append([f"{env} (u = {p[0]:g})", "paper", *(f"{x:.2f}" for x in p[1:]), ""])
        pair = r.environments[env]
        for m in (DEFAULT_METHOD, "weighted"):
            for cond, run in (("weather", pair.weather), ("clear", pair.clear)):
                d = run.methods[m]
                rows.append(["", f"`{m}`, {'simulated ' + env if cond == 'weather' else 'clear ground'}",
                             *(_f(x) for x in (d.e_m1, d.e_m2, d.e_alpha, d.e_beta, d.e_u, d.e_v)),
                             f"{_f(100 * d.valid, 0)} % valid of {run.frames}"])
    return lines + _table(["environment", "source", "|e_m1|", "|e_m2|", "|e_alpha|", "|e_beta|", "|e_u|", "|e_v|",
                           "how it was measured"], rows) + [""]


# --------------------------------------------------------------------------- Table V
def _mean_std(st, unit) -> str:
    return f"{_f(st.mean)} / {_f(st.std)} {unit}"


def format_table5(r, rep) -> list:
    """Table V: per camera angle, |e_v| and |e_beta| in the image axes and in the body axes."""
    s = rep.settings
    lines = ["## Table V – lateral velocity with the camera rotated", "", _STANDIN, "",
             f"The camera is mounted rotated by theta about its optical axis; the vehicle drives at 20-60 km/h with "
             f"a side-slip of up to +-2 deg. {s.rotation_cases} sequences x {s.rotation_frames} frames per angle "
             "(the same drives for every angle). *image axes* = the error of the estimated lateral velocity and "
             "slip angle in the camera's axes (the paper's measure: its truth is v_wheel sin theta); *body axes* = "
             "after rotating the estimate back with `mmbvel.tracking.Mount(rotation_deg=theta)`. Each cell: "
             "mean / std of |e_v| (km/h) and of the side-slip error |e_beta| (deg).", ""]
    rows = []
    for theta, p in PAPER_TABLE_V.items():
        run = r.angles[theta]
        cells = []
        for m in (DEFAULT_METHOD, "weighted"):
            q = run.methods[m]
            cells.append(f"`{m}` image: {_mean_std(q.img_v, 'km/h')}, {_mean_std(q.img_slip, 'deg')}; body: "
                         f"{_mean_std(q.body_v, 'km/h')}, {_mean_std(q.body_slip, 'deg')}")
        rows.append([f"{theta} deg", f"{p[0]:.2f} / {p[1]:.2f} km/h, {p[2]:.2f} / {p[3]:.2f} deg",
                     "<br>".join(cells), f"{run.frames} frames, valid "
                     f"{_f(100 * run.methods[DEFAULT_METHOD].valid, 0)} %"])
    return lines + _table(["theta_offset", "paper |e_v|, |e_beta| (mean / std)", "this implementation",
                           "how it was measured"], rows) + [""]


# --------------------------------------------------------------------------- Fig. 13
def format_fig13(r, rep) -> list:
    """Fig. 13: |e_u| and |e_v| at the smallest and largest roll, and the corner cell of Fig. 14."""
    amps, freqs = r.amplitudes_deg, r.frequencies_rpm
    lines = ["## Fig. 13 – roll vibration", "", _STANDIN, "",
             f"Roll within the exposure: the view shifts by h tan(A sin(2 pi f t + phase)), h = "
             f"{r.camera_height_m:g} m; u = 30 km/h, v = 0 (the paper's case); a {amps.size} x {freqs.size} grid "
             f"of amplitudes {amps[0]:g}-{amps[-1]:g} deg and frequencies {freqs[0]:g}-{freqs[-1]:g} r/min, "
             f"{r.frames_per_cell} frame(s) per cell with a random phase. The paper gives the figure only; its "
             "text is quoted.", ""]
    rows = []
    for m in (DEFAULT_METHOD, "weighted"):
        eu, ev = r.e_u[m], r.e_v[m]
        rows.append([f"`{m}`: mean |e_u| at the smallest / largest amplitude",
                     "\"the longitudinal velocity errors are increased when the amplitude is increased\"",
                     f"{_f(np.nanmean(eu[0]))} / {_f(np.nanmean(eu[-1]))} km/h", "mean over the frequencies"])
        rows.append([f"`{m}`: mean |e_v| at the smallest / largest amplitude",
                     "\"the lateral velocity errors are less influenced\"",
                     f"{_f(np.nanmean(ev[0]))} / {_f(np.nanmean(ev[-1]))} km/h", "mean over the frequencies"])
        rows.append([f"`{m}`: 2.7 deg at 11 400 r/min (Fig. 14)", "\"well estimates the inclinations\"",
                     f"|e_u| {_f(eu[-1, -1])}, |e_v| {_f(ev[-1, -1])} km/h, valid {_f(100 * r.valid[m][-1, -1], 0)} %",
                     "the grid's corner cell"])
    return lines + _table(_HEAD, rows) + [""]


# --------------------------------------------------------------------------- Table VI
def _drive_row(name, d) -> list:
    """One drive's row of Table VI: what was driven, the paper's number, the errors here, how."""
    full = d.duration_setting_s is None
    if name.startswith("circle"):
        laps = d.duration_s - d.standstill_s
        label = (f"circle of 20 m, {'1 lap' if name == 'circle1' else '5 laps'}" if full
                 else f"circle of 20 m, cut to {laps / CIRCLE_LAP_S:.1f} laps")
    else:
        label = "urban loop, twice" if full else "urban loop, cut short"
    what = (f"{label}: {d.distance_m:.0f} m in {d.duration_s:.0f} s (with a {d.standstill_s:g} s "
            "standstill and the start from rest)")
    if name == "urban":
        p, pe = PAPER_TABLE_VI["MMB"], PAPER_TABLE_VI["Encoder"]
        paper = f"MMB {p[0]:.2f} / {p[1]:.2f} / {p[2]:g}; Encoder {pe[0]:.2f} / {pe[1]:.2f} / {pe[2]:g} (2.95 km)"
    else:
        paper = ("Fig. %s(f): MMB's radius error the smallest of MMB, encoder, MVO (no number given)"
                 % ("25" if name == "circle1" else "26"))
    m, e = d.mmb, d.encoder
    ours = f"MMB {_f(m.mean)} / {_f(m.rmse)} / {_f(m.max)}; Encoder {_f(e.mean)} / {_f(e.rmse)} / {_f(e.max)}"
    if d.radius_error_m is not None:
        ours += f"; radius error MMB {_f(d.radius_error_m.mmb, 3)}, encoder {_f(d.radius_error_m.encoder, 3)} m"
    vel = d.velocity
    how = (f"{d.frames} frames, {_f(100 * vel.valid_fraction, 1)} % valid; per-frame |e_u| "
           f"{_f(vel.u_mean_abs_kmh, 3)} km/h ({_f(vel.u_mean_percent, 2)} %), |e_v| "
           f"{_f(vel.v_mean_abs_kmh, 3)} km/h")
    return [what, paper, ours, how]


def format_table6(r, rep) -> list:
    """Table VI and Figs. 25-27: each drive's position errors, MMB + gyro and encoder + gyro; SVO, MVO quoted."""
    from ..sim import GYRO_BIAS, GYRO_NOISE

    lines = ["## Table VI and Figs. 25-27 – dead reckoning", "", _STANDIN, "",
             "Drives rendered by `mmbvel.sim.DriveSimulator` (`circle1`, `circle5`: radius 20 m at 20 km/h with "
             "the bicycle model's side-slip; `urban`: the built-in city loop of 1.56 km, driven twice for a "
             "length like the paper's 2.95 km) over `polyhaven_asphalt_02`, vc = 25 km/h, after a standstill "
             "whose gyro mean is removed as the bias. Tracked frame by frame by `mmbvel.tracking.Tracker` "
             "(default estimator, Kalman filter, zero-velocity updates at rest, each frame corrected for the "
             "change of speed during its exposure as `track --exposure` does) with the simulated MEMS gyro "
             f"(bias {GYRO_BIAS} rad/s, noise {GYRO_NOISE} rad/s per sample at 100 Hz); "
             "the encoder baseline is the wheel speed (slip -1 to 4 %, "
             "noise 0.05 m/s) with the same gyro and no lateral velocity; errors by `mmbvel.evaluation` "
             "(`align_start`, `position_errors`), like `mmbvel simulate-drive | track --exposure | evaluate`. The "
             "paper's MVO and SVO rows are quoted; they are not run here.", ""]
    rows = [_drive_row(name, d) for name, d in r.drives.items()]
    for meth in ("SVO", "MVO"):
        p = PAPER_TABLE_VI[meth]
        rows.append([f"{meth} [33] on the urban route", f"{p[0]:.2f} / {p[1]:.2f} / {p[2]:g}", "not run",
                     "quoted from Table VI"])
    return lines + _table(["drive", "paper mean / RMSE / max (m)", "this implementation mean / RMSE / max (m)",
                           "how it was measured"], rows) + [""]


# --------------------------------------------------------------------------- eq. 22
def format_optimal_vc(r, rep) -> list:
    """Eq. 22 tried: |e_u| and |e_v| per speed with vc fixed at 25 km/h and adapted to u."""
    s = rep.settings
    lines = ["## Eq. 22 – the optimal modulation speed, tried", "", _STANDIN, "",
             "The paper derives vc_opt = u (eq. 22) and says the rainy errors of Table III \"can be reduced by "
             "driving with the optimum modulation speed\", but ran every experiment at vc = 25 km/h. Here: "
             f"{s.optvc_cases} sequence(s) of {s.optvc_frames} frames per speed, accelerating at 0.1 g, v = 1 km/h, "
             f"the camera's exposure fixed ({1000 * r.exposure_s:.1f} ms: a {r.half_stroke_at_25:g} px "
             "half-stroke at 25 km/h, so the stroke grows with vc); *adapted* = after every frame "
             f"`Estimator.set_modulation_speed(clip(u_est, {r.vc_range[0]:g}, {r.vc_range[1]:g}))` and the "
             f"next frame rendered with that vc. Method `{r.method}`; the first frame of each sequence is left "
             "out. Mean |e_u| / mean |e_v| in km/h.", ""]
    rows = []
    for u0, d in r.speeds.items():
        fx, ad = d.fixed, d.adaptive
        rows.append([f"u = {u0:g} km/h", "proposed, not tried (eq. 22: vc_opt = u)",
                     f"fixed vc 25: {_f(fx.e_u.mean, 3)} / {_f(fx.e_v.mean, 3)}; adapted (mean vc "
                     f"{_f(ad.vc_mean, 1)}): {_f(ad.e_u.mean, 3)} / {_f(ad.e_v.mean, 3)}",
                     f"{fx.e_u.n} + {ad.e_u.n} frames; valid {_f(100 * fx.valid, 0)} % / "
                     f"{_f(100 * ad.valid, 0)} %"])
    return lines + _table(["speed", "paper", "this implementation", "how it was measured"], rows) + [""]


# --------------------------------------------------------------------------- where the paper does better
def shortfalls_accuracy(r) -> list:
    """Table II methods and Table IV bands where the cam stand-in's |e_u| exceeds the paper's."""
    found = []
    for m, (pm, _) in PAPER_TABLE_II.items():
        st = r.mechanism.per_method.get(m)
        if st and st["eu_mean"] > pm:
            found.append(f"Table II, `{m}` on the cam stand-in: mean |e_u| {st['eu_mean']:.2f} km/h against "
                         f"{pm:.2f} (valid {100 * st['valid']:.0f} %)")
    for (lo, hi), p in PAPER_TABLE_IV.items():
        st = r.mechanism.per_band.get((DEFAULT_METHOD, lo, hi))
        if st and st["eu_pct"] > p[2]:
            found.append(f"Table IV {lo}-{hi} km/h, `{DEFAULT_METHOD}` on the cam stand-in: {st['eu_pct']:.2f} % "
                         f"against {p[2]:.2f} %")
    return found


def shortfalls_table3(r) -> list:
    """Environments where |e_u| or |e_v| in the simulated weather exceeds the paper's."""
    found = []
    for env, p in PAPER_TABLE_III.items():
        for m in (DEFAULT_METHOD, "weighted"):
            d = r.environments[env].weather.methods[m]
            if d.e_u > p[5] or d.e_v > p[6]:
                found.append(f"Table III {env}, `{m}`: |e_u| {d.e_u:.2f}, |e_v| {d.e_v:.2f} km/h against "
                             f"{p[5]:.2f}, {p[6]:.2f}")
    return found


def shortfalls_table5(r) -> list:
    """Camera angles where the default method's image-axis |e_v| or |e_beta| exceeds the paper's."""
    found = []
    for theta, p in PAPER_TABLE_V.items():
        q = r.angles[theta].methods[DEFAULT_METHOD]
        if q.img_v.mean > p[0] or q.img_slip.mean > p[2]:
            found.append(f"Table V {theta} deg: |e_v| {q.img_v.mean:.2f} km/h, |e_beta| "
                         f"{q.img_slip.mean:.2f} deg against {p[0]:.2f}, {p[2]:.2f}")
    return found


def shortfalls_table6(r) -> list:
    """The urban drive: MMB's maximum error above the paper's, or its mean error not below the encoder's."""
    found = []
    d = r.drives.get("urban")
    if d:
        if d.mmb.max > PAPER_TABLE_VI["MMB"][2]:
            found.append(f"Table VI urban: MMB max error {d.mmb.max:.2f} m against {PAPER_TABLE_VI['MMB'][2]:g}")
        if d.mmb.mean >= d.encoder.mean:
            found.append(f"Table VI urban: MMB mean error {d.mmb.mean:.2f} m is not below the encoder's "
                         f"{d.encoder.mean:.2f} m here (the paper: 3.24 against 5.88); both share the gyro, "
                         "whose heading drift dominates over this distance")
    return found


def format_shortfalls(found) -> list:
    """The closing section: the list of comparable numbers where this implementation is worse than the paper."""
    out = ["## Where this implementation does worse than the paper", "",
           "Computed from the tables above (the comparable numbers only; the stand-ins differ from the paper's "
           "roads, so read these as pointers, not verdicts):", ""]
    out += [f"- {x}" for x in found] if found else ["- nowhere among the comparable numbers"]
    return out + [""]
