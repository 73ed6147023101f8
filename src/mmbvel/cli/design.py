"""``mmbvel design``: predict what a camera, a stroke and a road will measure, and recommend a better design."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from ._common import finite_float, jsonable, positive_float, progress

_HELP = """\
Predict, for each speed u, the sigma of u, v and the slip angle that the
default estimator (spectral-fit, each frame seen alone) reaches with a sensor
design on a road texture, the share of frames that come out valid, and the
Cramer-Rao bound of the estimator's model beside them.

How: the design's frames are rendered on the texture (--frames a speed,
random positions and noise from --seed). The bound is the inverse Fisher
information of the spectral-fit model at the true velocity on each frame.
Each frame is also estimated; the predicted sigma is the bound times the
estimator's efficiency (its RMS error over the bound, pooled over every
frame of the run). The measured RMS per speed is printed beside it. More
--frames give a tighter figure; `mmbvel bench design` checks the predictions
against independent frames.

Speeds, vc and sigmas share --speed-unit (km/h by default, or the sensor
file's). The stroke: --half-stroke PX (vc T / 2 in pixels), or --exposure S
with --scale PX/M (pixels per metre of ground). --size is HxW (rows x columns).

--recommend (slower, about a minute for ten speeds) also searches: the vc
that minimises the worst sigma_u / u over the speeds (the paper's eq. 22 says
vc = u for one speed), checked on rendered frames; the half-stroke / exposure
trade-off; a voice coil's schedule vc(u) and what it gains; and with
--target-u PCT the smallest frame size whose worst sigma_u / u meets it.

Examples:
  mmbvel design --texture polyhaven_asphalt_02 --size 192x256 --vc 25 --half-stroke 40 --noise 2 --u 10 20 40 80
  mmbvel design --texture road.png --vc 60 --half-stroke 30 --u-range 0 200 --recommend --target-u 0.3 --plot car.png
  mmbvel design --speed-unit m/s --vc 1 --exposure 0.02 --scale 4000 --u-range 0 2 --json
"""


def add_parser(sub):
    p = sub.add_parser("design", help="predict a sensor design's accuracy over speed, and recommend one",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", metavar="SENSOR.toml", help="a sensor file: its vc and unit, stroke (a cam's turn "
                   "share), exposure and frame rate; the flags given override it")
    p.add_argument("--texture", default="polyhaven_asphalt_02",
                   help="the road: an image file at the sensor's scale, a bundled texture's name, or 'procedural' "
                        "(default polyhaven_asphalt_02)")
    p.add_argument("--texture-px-per-m", type=positive_float("--texture-px-per-m"), default=None,
                   help="the photo's pixels per metre of ground, when not at the sensor's scale (--scale)")
    p.add_argument("--size", default="192x256", help="frame size HxW, rows x columns (default 192x256)")
    p.add_argument("--noise", type=finite_float("--noise"), default=2.0, help="sensor noise sigma, 8-bit grey levels (default 2)")
    p.add_argument("--bit-depth", type=int, default=8, choices=(8, 16), help="bit depth of the frames (default 8)")
    p.add_argument("--vc", type=positive_float("--vc"), default=None, help="stroke speed (default: the sensor file's, else 25)")
    p.add_argument("--speed-unit", default=None, choices=("km/h", "m/s", "mph"),
                   help="unit of vc, u, v and the sigmas (default: the sensor file's, else km/h)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--half-stroke", type=positive_float("--half-stroke"), metavar="PX",
                   help="stroke amplitude vc T / 2 in pixels (default 40, or the sensor file's exposure)")
    g.add_argument("--exposure", type=positive_float("--exposure"), metavar="S", help="exposure time, s (with --scale)")
    p.add_argument("--scale", type=positive_float("--scale"), default=1000.0, metavar="PX/M",
                   help="pixels per metre of ground (default 1000): turns the half-stroke into an exposure")
    p.add_argument("--fps", type=positive_float("--fps"), default=None,
                   help="frame rate: the exposure must fit in a frame period (default: the sensor file's, else not checked)")
    p.add_argument("--profile", default=None, choices=("triangle", "cam"),
                   help="stroke: triangle (a voice coil; default) or cam (rounded turns, locked to the exposure)")
    p.add_argument("--turn-fraction", type=finite_float("--turn-fraction"), default=None,
                   help="a cam's turn share of the period, 0-0.45 (default: the sensor file's, else 0.1 for a cam)")
    s = p.add_mutually_exclusive_group(required=True)
    s.add_argument("--u", type=finite_float("--u"), nargs="+", metavar="U", help="speeds to predict (>= 0)")
    s.add_argument("--u-range", type=finite_float("--u-range"), nargs=2, metavar=("LO", "HI"),
                   help="a speed range: --speeds evenly spaced speeds (a range from 0 starts at HI / N)")
    p.add_argument("--speeds", type=int, default=10, help="speeds in --u-range (default 10)")
    p.add_argument("--v", type=finite_float("--v"), default=0.0, help="lateral speed at every u (default 0)")
    p.add_argument("--frames", type=int, default=16, help="frames rendered a speed (default 16; more: tighter)")
    p.add_argument("--seed", type=int, default=0, help="seed of the positions on the texture and the noise (default 0)")
    p.add_argument("--recommend", action="store_true", help="also search vc, the half-stroke, a vc(u) schedule (slower)")
    p.add_argument("--target-u", metavar="PCT", default=None,
                   help="with --recommend: the worst sigma_u / u to meet, percent (e.g. 0.3 or 0.3%%): the smallest frame size that does")
    p.add_argument("--json", action="store_true", help="print one JSON object per speed instead of the table")
    p.add_argument("--plot", metavar="FILE.png", help="write sigma against u (and the recommendation's) as a PNG")
    p.set_defaults(run=run)
    return p


def _shape(text: str) -> tuple[int, int]:
    from .main import UsageError

    try:
        h, w = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size must be HxW (rows x columns), e.g. 192x256; got {text!r}") from None
    if h < 32 or w < 32 or h > 4096 or w > 4096:
        raise UsageError(f"--size must be between 32x32 and 4096x4096, got {text!r}")
    return h, w


def _speeds(args) -> list[float]:
    import numpy as np

    from .main import UsageError

    if args.u is not None:
        if any(u < 0 for u in args.u):
            raise UsageError("--u: speeds must be >= 0 (a blurred frame cannot tell the direction)")
        return [float(u) for u in args.u]
    lo, hi = args.u_range
    if not 0 <= lo < hi:
        raise UsageError(f"--u-range needs 0 <= LO < HI, got {lo:g} {hi:g}")
    if not 1 <= args.speeds <= 100:
        raise UsageError("--speeds must be 1-100")
    if lo == 0:
        lo = hi / args.speeds
    return [float(x) for x in np.linspace(lo, hi, args.speeds)] if args.speeds > 1 else [float(hi)]


def _target(text) -> float | None:
    from .main import UsageError

    if text is None:
        return None
    try:
        x = float(str(text).rstrip("%").strip())
    except ValueError:
        raise UsageError(f"--target-u must be a percentage such as 0.3 or 0.3%, got {text!r}") from None
    if not (x > 0 and math.isfinite(x)):
        raise UsageError(f"--target-u must be a positive percentage, got {text!r}")
    return x / 100.0


def _design(args):
    """The SensorDesign from the flags over the sensor file."""
    from ..design import SensorDesign
    from ._sensor import merged_sensor
    from .main import UsageError

    s = merged_sensor(args, speed_unit_default="km/h")
    vc = s.effective_vc if s.effective_vc is not None else 25.0
    share = s.effective_turn_share
    profile = args.profile or ("cam" if s.stroke != "triangle" else "triangle")
    turn = args.turn_fraction if args.turn_fraction is not None else (share if share is not None else
                                                                       (0.1 if profile == "cam" else 0.0))
    kw = dict(vc=vc, shape=_shape(args.size), noise_sigma=args.noise, bit_depth=args.bit_depth,
              speed_unit=s.speed_unit, profile=profile, turn_fraction=turn if profile == "cam" else 0.0,
              scale=args.scale, fps=s.fps, texture_px_per_m=args.texture_px_per_m)
    try:
        exposure = args.exposure if args.half_stroke is None else None
        if exposure is None and args.half_stroke is None:
            exposure = s.exposure  # the sensor file's, if any
        if exposure is not None:
            return SensorDesign.from_exposure(exposure, **kw)
        return SensorDesign(half_stroke=args.half_stroke or 40.0, **kw)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def run(args) -> int:
    from ..design import predict
    from .main import UsageError

    design = _design(args)
    speeds = _speeds(args)
    target = _target(args.target_u)
    if target is not None and not args.recommend:
        raise UsageError("--target-u needs --recommend (the frame-size search is one of its recommendations)")
    if args.frames < 2 or args.frames > 10_000:
        raise UsageError("--frames must be 2-10000")
    if args.plot:
        _check_matplotlib()
    from pathlib import Path

    from ..design import resolve_texture

    looks_like_file = "/" in args.texture or Path(args.texture).suffix.lower() in (".png", ".jpg", ".jpeg", ".tif", ".tiff")
    if looks_like_file and not Path(args.texture).exists():
        raise UsageError(f"--texture: no such file {args.texture!r} (or give a bundled texture's name)")
    try:
        texture, _ = resolve_texture(args.texture)
    except ValueError as exc:
        raise UsageError(f"--texture: {exc}") from None
    t0 = time.perf_counter()
    bar = (lambda it: progress(it, desc="speeds", total=len(speeds))) if len(speeds) * args.frames > 40 else None
    pred = predict(design, texture, speeds, v=args.v, frames=args.frames, seed=args.seed, progress=bar)
    pred = _named(pred, args.texture)
    rec = None
    if args.recommend:
        from ..design import recommend

        print("mmbvel design: searching vc, the half-stroke" + (", the frame size" if target else "") + " ...",
              file=sys.stderr, flush=True)
        rec = recommend(design, texture, speeds, prediction=pred, v=args.v, target_u=target, seed=args.seed,
                        progress=lambda it: progress(it, desc="vc candidates"))
    elapsed = time.perf_counter() - t0
    if args.json:
        _print_json(pred, rec)
        if rec is not None:
            print(_format_recommendation(rec, design), file=sys.stderr)
    else:
        print(_format_table(pred, elapsed))
        if rec is not None:
            print()
            print(_format_recommendation(rec, design))
    if args.plot:
        from ..plot_design import plot_design

        path = plot_design(args.plot, pred, recommendation=rec, unit=design.speed_unit)
        print(f"wrote {path}", file=sys.stderr)
    return 0


def _named(pred, name: str):
    from dataclasses import replace

    return replace(pred, texture=str(name))


def _check_matplotlib() -> None:
    import importlib.util

    from .main import UsageError

    if importlib.util.find_spec("matplotlib") is None:
        raise UsageError("--plot needs matplotlib: pip install 'mmbvel[plot]'")


def _print_json(pred, rec) -> None:
    extra = {}
    if rec is not None:
        s = rec.vc
        extra = {float(u): (float(vc), float(su)) for u, vc, su in zip(s.speeds, s.schedule, s.schedule_sigma_u)}
    d = pred.design
    for p in pred.points:
        obj = p.to_dict()
        obj.update(speed_unit=d.speed_unit, vc=d.vc, half_stroke=d.half_stroke, exposure=d.exposure,
                   size=list(d.shape), texture=pred.texture, seed=pred.seed,
                   efficiency_u=pred.efficiency_u, efficiency_v=pred.efficiency_v)
        if p.u in extra:
            obj["schedule_vc"], obj["schedule_sigma_u"] = extra[p.u]
        print(json.dumps(jsonable(obj)), flush=True)


def _pct(sigma: float, u: float) -> str:
    return f"{100 * sigma / u:6.3f}" if u > 0 else "     -"


def _format_table(pred, elapsed: float) -> str:
    d = pred.design
    unit = d.speed_unit
    stroke = "triangle" if d.profile == "triangle" else f"cam, turn share {d.turn_fraction:g} (locked)"
    lines = [f"texture {pred.texture}: frame {d.shape[0]} x {d.shape[1]} (rows x columns), noise {d.noise_sigma:g} "
             f"grey levels, {d.bit_depth or 'float'}-bit",
             f"stroke {stroke}: vc {d.vc:g} {unit}, half-stroke {d.half_stroke:.4g} px, exposure "
             f"{d.exposure * 1e3:.3g} ms at {d.scale:g} px/m" + (f", {d.fps:g} frames/s" if d.fps else ""),
             "",
             f"{'u':>8} {'v':>6} | {'sigma_u':>8} {'%':>6} {'sigma_v':>8} {'slip deg':>8} | {'CRB u':>8} "
             f"{'CRB v':>8} {'CRB slip':>8} | {'x bound':>7} {'valid':>6} | {'rms u':>8} {'rms v':>8}"]
    for p in pred.points:
        slip = f"{p.sigma_slip:8.4f}" if math.isfinite(p.sigma_slip) else f"{'-':>8}"
        cslip = f"{p.crb_slip:8.4f}" if math.isfinite(p.crb_slip) else f"{'-':>8}"
        lines.append(f"{p.u:8.4g} {p.v:6.3g} | {p.sigma_u:8.4f} {_pct(p.sigma_u, p.u)} {p.sigma_v:8.4f} {slip} | "
                     f"{p.crb_u:8.4f} {p.crb_v:8.4f} {cslip} | {p.ratio_u:7.2f} {100 * p.valid_share:5.0f}% | "
                     f"{p.rms_u:8.4f} {p.rms_v:8.4f}")
    lines += ["",
              f"sigmas in {unit} (slip angle in degrees), one sigma. sigma: predicted for the default estimator; CRB: "
              "the Cramer-Rao bound of its model; x bound: sigma_u / CRB u; valid: share of frames valid; rms: the "
              f"estimator's RMS error on this run's {pred.frames} frames a speed.",
              f"how: {pred.method}. Efficiency {pred.efficiency_u:.2f} (u), {pred.efficiency_v:.2f} (v); seed "
              f"{pred.seed}; prediction {pred.seconds:.1f} s" + (f", {elapsed:.1f} s in all." if elapsed > pred.seconds + 0.5 else ".")]
    return "\n".join(lines)


def _format_recommendation(rec, design) -> str:
    unit = design.speed_unit
    s = rec.vc
    lines = [f"Recommendations: the bound on {rec.frames} rendered frames a speed x the efficiency above (the same "
             "frames for every candidate); only the vc pick is checked by estimating rendered frames"]
    lines.append(f"  stroke speed: vc {s.best:.3g} {unit} gives the smallest worst sigma_u / u over "
                 f"{s.speeds.min():g}-{s.speeds.max():g} {unit}: {100 * s.best_worst:.3f} % (the design's vc "
                 f"{design.vc:g}: {100 * s.worst_at(design.vc):.3f} %; eq. 22 for one speed: vc = u)")
    if rec.check is not None:
        c = rec.check
        lines.append(f"    checked on {c.frames} rendered frames a speed at vc {c.design.vc:.3g}: worst sigma_u / u "
                     f"{100 * c.worst_relative_u():.3f} %, valid {100 * min(p.valid_share for p in c.points):.0f}-"
                     f"{100 * max(p.valid_share for p in c.points):.0f} %, exposure {c.design.exposure * 1e3:.3g} ms")
    lines.append(f"  voice coil, vc following u: worst sigma_u / u {100 * s.schedule_worst:.3f} % "
                 f"({s.gain:.2f} x better than the best fixed vc)")
    lines.append(f"    {'u':>8} {'vc(u)':>8} {'sigma_u %':>9}")
    for u, vc, su in zip(s.speeds, s.schedule, s.schedule_sigma_u):
        lines.append(f"    {u:8.4g} {vc:8.4g} {100 * su / u:9.3f}")
    lines.append(f"  half-stroke (vc {design.vc:g} {unit} kept; the exposure follows):")
    lines.append(f"    {'H px':>6} {'exposure ms':>11} {'x travel px':>11} {'worst s_u %':>11} {'worst s_v':>9}")
    for r in rec.half_strokes:
        lines.append(f"    {r.half_stroke:6.4g} {r.exposure * 1e3:11.3g} {r.blur_px:11.4g} {100 * r.worst_u:11.3f} "
                     f"{r.worst_v:9.4f}")
    if rec.target_u is not None:
        lines.append(f"  frame size for a worst sigma_u / u of {100 * rec.target_u:g} % (half-stroke kept in px):")
        for r in rec.sizes:
            lines.append(f"    {r.shape[0]:>5} x {r.shape[1]:<5} {100 * r.worst_u:8.3f} %")
        lines.append(f"    smallest: {rec.smallest[0]} x {rec.smallest[1]}" if rec.smallest else
                     "    none of the sizes tried meets it: a longer stroke, less noise, a finer texture or vc(u)")
    return "\n".join(lines)

