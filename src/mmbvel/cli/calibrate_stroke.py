"""``mmbvel calibrate-stroke``: a cam's turn share from frames at a known speed."""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys

from ._common import positive_float, progress
from ._sensor import add_sensor_options, apply_sensor

_HELP = """\
Measure a cam's turn share (the part of each stroke period its rounded turns
last) from frames taken at a known longitudinal speed --u: a rolling road,
or a cruise at a speed measured otherwise. Every frame is estimated with the
cam's model at each of a few turn shares (about 60 ms a frame and share);
too small a share reads u fast and too large a one slow, and the share
printed is where the mean error crosses zero, with its standard error.
Then run the sensor with --stroke cam:SHARE. With --locked (a stroke locked
to the exposure: every frame starts at the bottom of the stroke) the locked
cam's model is calibrated instead (about 15 ms a frame and share), for
--stroke SHARE.

Instead of one --u, --speed-log CSV gives a reference speed per frame from
a log with a header: a column t (seconds, frame k at k / --fps, in the
order given) and a column u or speed (a wheel encoder's, a GNSS speed, the
simulator's truth.csv), in the unit of --vc; it is interpolated at each
frame's time. Frames slower than 0.1 vc are left out.

Give at least 10 frames, more for precision: about 30 pin the share to
0.01-0.02, 100 to under 0.01. The frames may differ in lateral speed and
in the stroke's phase; --u must exceed 0.1 vc.

`mmbvel calibrate` measures the share with vc's scale and the mount's
rotation from a drive with a reference velocity, and writes them into the
sensor file; this command is the share alone, at a known speed.

Exit status: 0 with a share, 1 when none was found (the table says why) or
a frame could not be read, 2 for bad arguments.
"""


def add_parser(sub):
    p = sub.add_parser("calibrate-stroke", help="a cam's turn share from frames at a known speed (for --stroke cam:SHARE)",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    for name, kw in (
        ("frames", {"nargs": "+", "metavar": "FRAME", "help": "image files from the sensor"}),
        ("--u", {"type": positive_float("--u"), "help": "the true longitudinal speed, in the unit of --vc"}),
        ("--speed-log", {"metavar": "CSV", "help": "a reference speed per frame instead: a log with columns t and u "
                                                   "(or speed), frame k at t = k / --fps"}),
        ("--fps", {"type": positive_float("--fps"), "default": 30.0, "help": "frame rate for --speed-log (default 30)"}),
        ("--shares", {"type": _shares, "default": None,
                      "help": "turn shares to try, comma-separated and increasing (default 0,0.05,...,0.3)"}),
        ("--locked", {"action": "store_true",
                      "help": "the stroke is locked to the exposure: calibrate the locked cam's model (--stroke SHARE)"}),
        ("--json", {"action": "store_true", "help": "print the result as one JSON object"}),
    ):
        p.add_argument(name, **kw)
    add_sensor_options(p, flags=("vc", "speed_unit"), vc_help="modulation (stroke) speed, > 0; sets the unit of --u")
    p.set_defaults(run=run)
    return p


def _shares(text: str):
    try:
        out = tuple(float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shares must be comma-separated numbers, got {text!r}") from None
    if len(out) < 2 or any(not 0.0 <= x < 0.45 for x in out) or any(b <= a for a, b in itertools.pairwise(out)):
        raise argparse.ArgumentTypeError(f"--shares must be at least two increasing turn shares in [0, 0.45), got {text!r}")
    return out


def run(args) -> int:
    from ..estimator import DEFAULT_SHARES, calibrate_turn_share
    from ..io import FrameReadError, read_frame
    from .main import UsageError

    apply_sensor(args)
    if (args.u is None) == (args.speed_log is None):
        raise UsageError("give the true speed either as --u or as --speed-log, one of them")
    if args.u is not None and not args.u > 0.1 * args.vc:
        raise UsageError(f"--u must exceed 0.1 vc ({0.1 * args.vc:g}): at a crawl the V tells the turn share nothing")
    speeds = None if args.speed_log is None else _speeds_at_frames(args.speed_log, len(args.frames), args.fps)
    frames, u_true, status = [], [], 0
    slow = 0
    for k, path in enumerate(args.frames):
        u = args.u if speeds is None else float(speeds[k])
        if speeds is not None and not u > 0.1 * args.vc:
            slow += 1
            continue
        try:
            frames.append(read_frame(path))
            u_true.append(u)
        except FrameReadError as exc:
            print(f"mmbvel calibrate-stroke: warning: {path}: {exc} (left out)", file=sys.stderr)
            status = 1
    if slow:
        print(f"mmbvel calibrate-stroke: note: {slow} frames slower than 0.1 vc ({0.1 * args.vc:g}) by the speed log "
              "left out: at a crawl the V tells the turn share nothing", file=sys.stderr)
    if len(frames) < 10:
        raise UsageError(f"need at least 10 readable frames to calibrate a turn share, got {len(frames)}")
    shares = args.shares or DEFAULT_SHARES
    cal = calibrate_turn_share(frames, args.vc, u_true, shares=shares, locked=args.locked,
                               progress=lambda it: progress(it, desc="turn shares", total=len(shares)))
    stroke = None
    if cal.turn_share is not None:
        stroke = f"{cal.turn_share:.3f}" if args.locked else f"cam:{cal.turn_share:.3f}"
    if args.json:
        out = {"turn_share": cal.turn_share, "sigma": cal.sigma, "n_frames": cal.n_frames, "error": cal.error,
               "locked": args.locked, "stroke": stroke,
               "table": [{"share": s, "bias_pct": _pct(b), "bias_sigma_pct": _pct(e), "valid": n}
                          for s, b, e, n in zip(cal.shares, cal.bias, cal.bias_sigma, cal.valid)]}
        print(json.dumps(out, allow_nan=False))
    else:
        model = "the locked cam's model" if args.locked else "the cam's model"
        at = f"u = {args.u:g}" if args.u is not None else f"u = {min(u_true):.4g}-{max(u_true):.4g} ({args.speed_log})"
        print(f"mmbvel calibrate-stroke: {cal.n_frames} frames at {at}, vc = {args.vc:g}, {model}")
        print("turn share   valid   mean u error %   +-")
        for s, b, e, n in zip(cal.shares, cal.bias, cal.bias_sigma, cal.valid):
            print(f"{s:10.3f} {n:7d} {_fmt(b):>16} {_fmt(e, sign=''):>5}")
        if cal.turn_share is not None:
            print(f"turn share {cal.turn_share:.3f} +- {cal.sigma:.3f}: run with --stroke {stroke}")
        else:
            print(f"no turn share: {cal.error}")
    return status if cal.turn_share is not None else 1


def _speeds_at_frames(path, n: int, fps: float):
    """The log's speed (column u, else speed) interpolated at frame k's time k / fps, for k < n."""
    import numpy as np

    from ..io import LogFormatError, read_csv_series
    from .main import UsageError

    try:
        log = read_csv_series(path, ("t",))
    except LogFormatError as exc:
        raise UsageError(f"bad speed log: {exc}") from None
    column = "u" if "u" in log.names else "speed" if "speed" in log.names else None
    if column is None:
        raise UsageError(f"bad speed log: {path}: needs a column u or speed; the header is {','.join(log.names)}")
    t, u = log["t"], log[column]
    if len(t) < 2:
        raise UsageError(f"bad speed log: {path}: fewer than two rows")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u))):
        raise UsageError(f"bad speed log: {path}: not every t and {column} is a finite number")
    times = np.arange(n) / fps
    if times[0] < t[0] - 1e-9 or times[-1] > t[-1] + 1e-9:
        raise UsageError(f"bad speed log: {path} spans t = {t[0]:g}-{t[-1]:g} s, the {n} frames at {fps:g} frames/s "
                         f"t = 0-{times[-1]:g} s (frame k is at k / --fps)")
    return np.interp(times, t, u)


def _pct(x):
    return round(100.0 * x, 4) if math.isfinite(x) else None


def _fmt(x, sign: str = "+") -> str:
    return f"{100.0 * x:{sign}.2f}" if math.isfinite(x) else "-"
