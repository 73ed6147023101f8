"""``mmbvel bench``: benchmarks kept apart from the tests (accuracy, speed, turn, calibration, learn, faults, design,
batch)."""

from __future__ import annotations

import argparse
import json
import sys

from ._common import GROUND_CHOICES, STROKE_HELP, positive_float, positive_int, progress, stroke_arg, stroke_name

_HELP = """\
mmbvel bench accuracy: render frames of known velocity from every bundled real
road photo and a procedural asphalt (vc = 25 km/h, u evenly over 3-100 km/h,
v within +-5 km/h, half-strokes 20-60 px, noise sigma 2), estimate them with
every method and print the errors per method (like paper Table II) and per
speed band (like Table IV), with the targets for the default method.

Scenarios (--scenario): ideal (triangle stroke, the default); mechanism (cam
turn rounded over 5-20 % of the exposure, random stroke phase, noise 2-6);
markings (painted lines, doubled centre line, zebra stripes, crack, manhole);
crawl (u 0-3 km/h); roll (paper Fig. 13: u = 30 km/h, roll 0.3-2.7 deg at
600-11 400 r/min). Columns: slip = side-slip angle error, cov = share of
frames with |error| <= 2 sigma, med s_u% = median sigma_u as % of u.
"""


def add_parser(sub):
    from ..bench.accuracy import SCENARIOS
    from ..estimator import METHODS

    p = sub.add_parser("bench", help="benchmarks (accuracy, speed, turn, calibration, learn, faults, design, batch)",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    bsub = p.add_subparsers(dest="bench", metavar="BENCH")
    a = bsub.add_parser("accuracy", help="velocity errors per method and speed band", description=_HELP,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("--quick", action="store_true", help="a small sample (a few textures, fewer speeds)")
    a.add_argument("--scenario", nargs="+", default=["ideal"], choices=SCENARIOS + ("all",),
                   help="ideal (default), mechanism, markings, crawl, roll, or all")
    a.add_argument("--speeds", type=int, default=20, help="speeds per texture, evenly over 3-100 km/h (default 20)")
    a.add_argument("--frames", type=int, default=3, help="consecutive frames per case (default 3)")
    a.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS, help="methods to compare (default all)")
    a.add_argument("--textures", nargs="+", help="texture names (default: all bundled plus procedural)")
    a.add_argument("--noise", type=float, default=2.0, help="noise sigma, 8-bit grey levels (default 2)")
    a.add_argument("--vc", type=positive_float("--vc"), default=25.0, help="modulation speed, km/h (default 25)")
    a.add_argument("--seed", type=int, default=2017, help="random seed (default 2017)")
    a.add_argument("--stroke", type=stroke_arg, default=None,
                   help=STROKE_HELP + "; by default the Estimator's default: the triangle, a frame whose score test "
                                      "asks for rounded turns fitted again as an unlocked cam")
    a.add_argument("--calibrated-turn", action="store_true",
                   help="with --stroke cam: spectral-fit knows each case's turn share, as for a cam whose turn "
                        "profile was measured (the phase is still fitted per frame)")
    a.add_argument("--json", metavar="FILE", help="also write the per-frame records and summaries as JSON")
    a.set_defaults(run=run_accuracy)
    sp = bsub.add_parser("speed", help="per-frame latency of every method against phaseCorrelate and rfft2",
                         description=_SPEED_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.add_argument("--quick", action="store_true", help="fewer repeats and a short memory stream")
    sp.add_argument("--repeats", type=int, default=2000, help="timed calls per method (default 2000)")
    sp.add_argument("--stream-frames", type=int, default=100_000, help="frames in the memory-growth stream (default 100000)")
    sp.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS, help="methods to time (default all)")
    sp.add_argument("--json", action="store_true", help="print the report as JSON instead of text")
    sp.set_defaults(run=run_speed)
    tp = bsub.add_parser("turn", help="does a steady turn lean u? (the regression on w u T / (4 vc))",
                         description=_TURN_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    tp.add_argument("--quick", action="store_true", help="a small sample (16 turns, 2 frames each)")
    tp.add_argument("--cases", type=int, default=120, help="steady turns, each rendered at +w and -w (default 120)")
    tp.add_argument("--frames", type=int, default=3, help="consecutive frames per turn (default 3)")
    tp.add_argument("--accel-max", type=positive_float("--accel-max"), default=15.0,
                    help="largest lateral acceleration w u, m/s^2 (default 15, 1.5 g)")
    tp.add_argument("--seed", type=int, default=2017, help="random seed (default 2017)")
    tp.add_argument("--json", metavar="FILE", help="also write the per-frame records and the summary as JSON")
    tp.set_defaults(run=run_turn)
    cp = bsub.add_parser("calibration", help="sensors as built: calibrated on one drive, tracked on another",
                         description=_CALIBRATION_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    cp.add_argument("--quick", action="store_true", help="two cases (one locked, one unlocked)")
    cp.add_argument("--duration", type=positive_float("--duration"), default=20.0, metavar="S",
                    help="length of each drive, s (default 20)")
    cp.add_argument("--workdir", metavar="DIR", help="keep the drives, sensor files and tracks here (default: a "
                                                     "temporary folder, removed)")
    cp.add_argument("--json", metavar="FILE", help="also write every figure as JSON")
    cp.set_defaults(run=run_calibration)
    lp = bsub.add_parser("learn", help="a stream learns its cam (locked or not) from its frames, no stroke given",
                         description=_LEARN_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    lp.add_argument("--quick", action="store_true", help="three cases (an ideal stroke, a locked and an unlocked cam)")
    lp.add_argument("--duration", type=positive_float("--duration"), default=20.0, metavar="S",
                    help="length of each drive, s (default 20; the share is read at 10 s)")
    lp.add_argument("--seeds", type=int, default=1, metavar="N",
                    help="drives of each sensor (other texture and noise seeds; default 1): the table gives each "
                         "case's mean and range, the targets count drives")
    lp.add_argument("--ground", choices=GROUND_CHOICES, default="tiled",
                    help="the drives' ground: the photo tiled (default; the ground repeats every 1.02 m) or laid in "
                         "cells each shifted at random (a ground that does not repeat, as a road's does not)")
    lp.add_argument("--json", metavar="FILE", help="also write every figure as JSON")
    lp.set_defaults(run=run_learn)
    fp = bsub.add_parser("faults", help="camera and gyro faults injected into a drive: flagged, never a wrong number",
                         description=_FAULTS_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    fp.add_argument("--quick", action="store_true", help="a 2 s drive with 0.4 s faults")
    fp.add_argument("--duration", type=positive_float("--duration"), default=10.0, metavar="S",
                    help="length of the drive, s (default 10)")
    fp.add_argument("--seed", type=int, default=2017, help="random seed (default 2017)")
    fp.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    fp.set_defaults(run=run_faults)
    _add_design(bsub)
    _add_batch(bsub)
    p.set_defaults(run=lambda args: (p.print_help(), 2)[1])
    return p


def _add_design(bsub) -> None:
    """``bench design``'s options."""
    dp = bsub.add_parser("design", help="does `mmbvel design` predict the estimator's RMS error?",
                         description=_DESIGN_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    dp.add_argument("--quick", action="store_true", help="one texture, four speeds, 24 reference frames")
    dp.add_argument("--textures", nargs="+", help="texture names (default: three bundled photos of different grain)")
    dp.add_argument("--reference-frames", type=int, default=48, help="frames a speed of the measurement (default 48)")
    dp.add_argument("--json", metavar="FILE", help="also write the records and the summary as JSON")
    dp.set_defaults(run=run_design)


def _add_batch(bsub) -> None:
    """``bench batch``'s options."""
    bp = bsub.add_parser("batch", help="mmbvel batch with 1 worker and with 2: the speed-up",
                         description=_BATCH_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    bp.add_argument("--quick", action="store_true",
                    help="4 recordings of 2 s at 128 x 96 (a smoke run, not the target)")
    bp.add_argument("--recordings", type=positive_int("--recordings"), default=4, help="recordings (default 4)")
    bp.add_argument("--duration", type=positive_float("--duration"), default=20.0, metavar="S",
                    help="length of each recording, s (default 20)")
    bp.add_argument("--size", default="256x192", metavar="WxH", help="frame size (default 256x192)")
    bp.add_argument("--workers", type=positive_int("--workers"), nargs="+", default=[1, 2], metavar="N",
                    help="worker counts to time (default 1 2; the speed-up is the first's time over the last's)")
    bp.add_argument("--repeats", type=positive_int("--repeats"), default=1,
                    help="runs per worker count, the fastest kept (default 1)")
    bp.add_argument("--seed", type=int, default=2017, help="the first recording's seed (default 2017)")
    bp.add_argument("--wait-idle", type=float, default=60.0, metavar="S",
                    help="before each run, wait up to S seconds for the machine to be idle (default 60; 0: never)")
    bp.add_argument("--workdir", metavar="DIR", help="keep the recordings and outputs here (default: a temporary "
                                                     "folder, removed)")
    bp.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    bp.set_defaults(run=run_batch)


_DESIGN_HELP = """\
mmbvel bench design: for each texture (default: three bundled photos) and u
= 10, 20, ..., 80 km/h (vc 25 km/h, half-stroke 40 px, 192 x 256, noise 2),
the prediction of `mmbvel design` (16 frames a speed, seed 0) against the
default estimator's RMS error measured on --reference-frames other frames a
speed (other seeds). Prints the factor max(pred/meas, meas/pred), median and
worst, for u and v; beside it the bound alone and the prediction frames' own
RMS. Targets: median <= 1.3, worst <= 2. About a minute on two cores.
"""


def run_design(args) -> int:
    from ..bench.design import DEFAULT_TEXTURES, format_design_report, run_design_bench, summarize_design
    from ..sim import list_textures
    from .main import UsageError

    textures = args.textures or list(DEFAULT_TEXTURES)
    known = set(list_textures()) | {"procedural"}
    bad = [t for t in textures if t not in known]
    if bad:
        raise UsageError(f"unknown texture(s) {', '.join(bad)}; choose from {', '.join(sorted(known))}")
    speeds, ref = tuple(range(10, 81, 10)), args.reference_frames
    if args.quick:
        textures, speeds, ref = textures[:1], (10, 30, 50, 80), min(ref, 24)
    if ref < 4:
        raise UsageError("--reference-frames must be at least 4")
    print(f"design benchmark: {len(textures)} textures x {len(speeds)} speeds, {ref} reference frames a speed ...",
          file=sys.stderr, flush=True)
    records = run_design_bench(textures=textures, speeds=speeds, reference_frames=ref,
                               progress=lambda it: progress(it, desc="textures", total=len(textures)))
    print(format_design_report(records, frames=16, reference_frames=ref))
    if args.json:
        _write_json(args.json, {"records": records, "summary": summarize_design(records)})
    return 0


_BATCH_HELP = """\
mmbvel bench batch: render 4 urban recordings (20 s at 30 fps, 256 x 192) and
run `mmbvel batch` on them with 1 worker and with 2, each a fresh command
with a fresh local cluster. Reports per worker count the tracking time
(first task submitted to last row back), the start-up (the cluster's
workers started and their imports done, excluded from the speed-up) and
the whole command's wall time; checks that every run wrote the same bytes.
Target: 2 workers on 2 cores track >= 1.7 x faster than 1. About 1 minute;
the figures need a machine nobody else is using (the report says how busy
it was). Needs Dask distributed (pip install 'mmbvel[cluster]').
"""


def run_batch(args) -> int:
    from ..bench.batch import format_batch_speed, run_batch_speed
    from .main import UsageError

    try:
        import distributed  # noqa: F401
    except ImportError:
        raise UsageError("the batch benchmark runs mmbvel batch on Dask distributed: "
                         "pip install 'mmbvel[cluster]'") from None
    recordings, duration, size = args.recordings, args.duration, args.size
    if args.quick:
        duration, size = min(duration, 2.0), "128x96"
    print(f"batch benchmark: {recordings} recordings of {duration:g} s at {size}, workers {args.workers}, "
          f"{args.repeats} run(s) each", flush=True)
    try:
        result = run_batch_speed(recordings=recordings, duration=duration, size=size, workers=tuple(args.workers),
                                 repeats=args.repeats, seed=args.seed, wait_idle=args.wait_idle,
                                 workdir=args.workdir,
                                 progress=lambda it: progress(it, desc="runs", total=len(it)))
    except RuntimeError as exc:
        raise UsageError(str(exc)) from None
    print(format_batch_speed(result))
    if args.json:
        _write_json(args.json, result)
    return 0


_SPEED_HELP = """\
mmbvel bench speed: single-threaded per-frame latency (median, p99) and frames
per second of every method on 256 x 192 frames, with two references timed in
the same run (cv2.phaseCorrelate of consecutive frames, a bare scipy rfft2 of
one frame) and the ratios; memory over a long stream; cost against frame size
from 128 x 96 to 1024 x 768, normalised by the FFT's n log n. Targets: combined
<= 0.8 x phaseCorrelate, the default method <= 2 ms and <= 4 x phaseCorrelate.
Timings are noisy on shared machines: compare ratios from one run.
"""


_TURN_HELP = """\
mmbvel bench turn: steady turns (u 5-60 m/s, lateral acceleration up to 1.5 g
either way, vc 6.9-25 m/s, half-strokes 20-60 px, every bundled road photo),
each rendered at +w and -w on the same ground with the same noise, tracked as
`mmbvel track --exposure S --gyro G` tracks them (no filter). Prints the
regression of the u error on w u T / (4 vc), the lean of one trail's bend
through the turn's field; target: |slope| <= 0.2 (the turn does not lean u).
"""


_CALIBRATION_HELP = """\
mmbvel bench calibration: sensors as built (a stroke 2-6 % off its nominal vc,
a camera turned 0.5-3 deg on its bracket, a cam share of 0.05-0.2, locked to
the exposure or not). Each is rendered on a 20 s calibration drive with a
reference (the camera point's velocity at 100 Hz, 0.02 m/s noise, its clock
0.08 s off), calibrated with `mmbvel calibrate` from the nominal sensor file,
then a second drive of the same sensor is tracked with the nominal, the
calibrated and the true sensor file. Targets: vc within 0.1 %, the rotation
within 0.05 deg, the share within 0.01, the calibration under 2 minutes;
tracked with the calibration, mean |u err| <= 0.3 %, mean |v err| <= 0.03 m/s,
the path's worst error <= 0.2 % of the distance. About 3 minutes a case.
"""


_LEARN_HELP = """\
mmbvel bench learn: sensors whose cam rounds its turns over 5-20 % of the
stroke period, locked to the exposure or drifting against it, and an ideal
stroke. A 20 s drive of each (256 x 192, noise 3, vc 25 km/h) is tracked as
`mmbvel track` tracks a folder with no stroke given (the stream learns the
share and whether the cam is locked) and with the true stroke given.
Targets: the share the frames are fitted with after 10 s within 0.01 of the
cam's, the mean |u error| of the filtered output over the last half <= 0.2 %,
and the learning's cost (CPU time against the true stroke given) <= 20 % on
average. About 2 minutes. A single drive's figures move with anything that
changes which samples a fit takes: --seeds N runs N drives of each sensor
(other texture and noise seeds) and gives each case's mean and range.
"""


_FAULTS_HELP = """\
mmbvel bench faults: one drive (10 s at 30 fps, 256 x 192, a weave at 8-17
m/s) with each fault a real camera or gyro has injected in turn: repeated
frames for 1 s (a stuck camera), a lossless video cut at 60 % of its bytes,
dropped frames (gaps of 1, 2 and 5), repeated timestamps, an exposure or
gain jump x2 and x0.5, dark frames, saturated frames, a lens covered on
20 % of the frame (a sharp disk of constant grey, or the same patch in
every frame), the gyro stopping half-way, a 0.5 s run of NaN, and spikes.
Per class: the rows kept, the rows flagged, the frames wrong but valid
(|u error| > 5 % of u, or > 1 km/h below 20 km/h; target 0), the mean |u
error| of the valid rows and the path's largest error; the first line is
the drive without a fault. About 2 minutes; --quick about 15 s.
"""


def run_faults(args) -> int:
    from ..bench.faults import format_faults
    from ..bench.faults import run_faults as run

    duration, seconds = (2.0, 0.4) if args.quick else (args.duration, 1.0)
    if duration < 2.0:
        from .main import UsageError

        raise UsageError("--duration must be at least 2 s")
    print(f"faults benchmark: a {duration:g} s drive at 30 fps, frame faults of {seconds:g} s, seed {args.seed}",
          flush=True)
    results = run(duration=duration, fault_seconds=seconds, seed=args.seed,
                  progress=lambda it: progress(it, desc="faults", total=len(it)))
    print(format_faults(results))
    if args.json:
        from dataclasses import asdict

        _write_json(args.json, [asdict(r) for r in results])
    return 0


def run_calibration(args) -> int:
    import contextlib
    import tempfile

    from ._bench_calibration import CASES, format_calibration, run_case

    cases = CASES[:2] if args.quick else CASES
    print(f"calibration benchmark: {len(cases)} sensors, {args.duration:g} s drives", flush=True)
    results = []
    folder = (contextlib.nullcontext(args.workdir) if args.workdir
              else tempfile.TemporaryDirectory(prefix="mmbvel-bench-cal-"))
    with folder as work:
        for case in progress(cases, desc="sensors", total=len(cases)):
            results.append(run_case(case, work, duration=args.duration))
    print(format_calibration(results))
    if args.json:
        _write_json(args.json, results)
    return 0


def run_learn(args) -> int:
    from ..bench.learn import CASES, case_drives, format_learn, run_case
    from .main import UsageError

    if args.duration < 12.0:
        raise UsageError("--duration must be at least 12 s (the share is read at 10 s)")
    if args.seeds < 1:
        raise UsageError(f"--seeds must be at least 1, got {args.seeds}")
    cases = [c for c in CASES if c.name in ("ideal", "locked-0.1", "unlocked-0.1")] if args.quick else list(CASES)
    drives = [d for c in cases for d in case_drives(c, args.seeds)]
    each = f", {args.seeds} drives each" if args.seeds > 1 else ""
    print(f"learning benchmark: {len(cases)} sensors{each}, {args.duration:g} s drives, no stroke given, ground "
          f"{args.ground}", flush=True)
    results = [run_case(d, duration=args.duration, ground=args.ground)
               for d in progress(drives, desc="drives", total=len(drives))]
    print(format_learn(results))
    if args.json:
        _write_json(args.json, results)
    return 0


def run_turn(args) -> int:
    from ..bench.turn import format_turn, make_turn_cases, run_turn, summarize_turn
    from .main import UsageError

    n_cases, frames = args.cases, args.frames
    if args.quick:
        n_cases, frames = min(n_cases, 16), min(frames, 2)
    if n_cases < 2 or frames < 1:
        raise UsageError("--cases must be >= 2 and --frames >= 1")
    cases = make_turn_cases(n_cases, accel_max=args.accel_max, seed=args.seed)
    print(f"turn benchmark: {len(cases)} steady turns x 2 (+w, -w) x {frames} frames, lateral acceleration up to "
          f"{args.accel_max:g} m/s^2, seed {args.seed}", flush=True)
    records = run_turn(cases, frames_per_case=frames, progress=lambda it: progress(it, desc="turns", total=len(cases)))
    summary = summarize_turn(records)
    print(format_turn(summary))
    if args.json:
        _write_json(args.json, {"records": records, "summary": summary})
    return 0


def run_speed(args) -> int:
    from ..bench.speed import format_speed, run_speed
    from .main import UsageError

    repeats, stream = args.repeats, args.stream_frames
    if args.quick:
        repeats, stream = min(repeats, 300), min(stream, 3000)
    if repeats < 10 or stream < 10:
        raise UsageError("--repeats and --stream-frames must be at least 10")
    if not args.json:
        print(f"speed benchmark: {repeats} timed calls per method, memory over {stream} frames ...", file=sys.stderr, flush=True)
    rep = run_speed(methods=tuple(args.methods), repeats=repeats, stream_frames=stream,
                    size_repeats=max(repeats // 10, 20),
                    progress=lambda it: progress(it, desc="memory stream", total=stream))
    if args.json:
        print(json.dumps(rep, indent=1))
    else:
        print(format_speed(rep))
    return 0


def run_accuracy(args) -> int:
    from ..bench.accuracy import (
        SCENARIOS,
        format_report,
        make_cases,
        run_accuracy,
        summarize,
    )
    from ..sim import list_textures
    from .main import UsageError

    textures = args.textures
    if textures:
        known = set(list_textures()) | {"procedural"}
        bad = [t for t in textures if t not in known]
        if bad:
            raise UsageError(f"unknown texture(s) {', '.join(bad)}; choose from {', '.join(sorted(known))}")
    n_speeds = args.speeds
    if args.quick:
        textures = textures or ["polyhaven_asphalt_02", "polyhaven_asphalt_floor", "skimage_gravel", "procedural"]
        n_speeds = min(n_speeds, 8)
    if n_speeds < 2 or args.frames < 1:
        raise UsageError("--speeds must be >= 2 and --frames >= 1")
    if args.calibrated_turn and (args.stroke is None or args.stroke["stroke"] != "cam"):
        raise UsageError("--calibrated-turn needs --stroke cam (the turn share of a cam whose stroke is not locked)")
    if args.stroke is None:
        args.stroke, model = {"stroke": None, "turn_share": None}, None
    else:
        model = stroke_name(args.stroke) + (" with each case's turn share (calibrated)" if args.calibrated_turn else "")
    scenarios = SCENARIOS if "all" in args.scenario else tuple(dict.fromkeys(args.scenario))
    cases = []
    for sc in scenarios:
        cases += make_cases(scenario=sc, textures=textures, n_speeds=n_speeds if sc != "roll" else max(n_speeds // 2, 2),
                            noise_sigma=args.noise, seed=args.seed)
    print(f"accuracy benchmark: {', '.join(scenarios)}: {len(cases)} cases x {args.frames} frames, vc = {args.vc:g} km/h, "
          f"noise sigma {args.noise:g} (mechanism: 2-6), seed {args.seed}, spectral-fit stroke model "
          f"{model or 'the default (the triangle, falling back to the cam)'}", flush=True)
    records = run_accuracy(cases, vc=args.vc, methods=tuple(args.methods), frames_per_case=args.frames,
                           progress=lambda it: progress(it, desc="cases", total=len(cases)),
                           stroke=args.stroke, calibrated_turn=args.calibrated_turn)
    print(format_report(records, stroke=model))
    if args.json:
        per_method, per_band = summarize(records)
        _write_json(args.json, {"records": records,
                                "per_method": [{"key": list(k), **v} for k, v in per_method.items()],
                                "per_band": [{"key": list(k), **v} for k, v in per_band.items()]})
    return 0


def _write_json(path, obj) -> None:
    """A benchmark's records as JSON (numpy numbers as floats), and a note on stderr."""
    with open(path, "w") as fh:
        json.dump(obj, fh, indent=1, default=float)
    print(f"wrote {path}", file=sys.stderr)
