"""``mmbvel calibrate``: a sensor's true vc, its mount's rotation and its cam's turn share from a drive with a reference."""

from __future__ import annotations

import argparse
import datetime
import json
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

from ._common import finite_float, positive_float, progress, recording_input
from ._sensor import add_sensor_options, apply_sensor

_HELP = """\
Calibrate a sensor as built on a drive with a reference velocity: the true
vc (a scale on the nominal one: a stroke runs a few per cent off its
drawing), the mount's rotation about the vertical (a camera sits turned on
its bracket), and a cam's turn share, each with its standard error; then
write them into the sensor file --out, the input file's other settings
kept. Track with it: mmbvel track INPUT --config SENSOR.toml.

INPUT and the sensor options are track's (a folder of frames, a video, a
ROS 2 bag, or a recording folder with its gyro.csv and sensor.toml; --vc,
--fps, --config, ...). REF.csv has the header t,vx or
t,vx,vy: seconds on the frames' clock (a bag's: its images' stamps), the forward and leftward velocity at the sensor in m/s
(a GNSS/INS, a rolling road), at any rate; --speed S instead for a run at
one known forward speed S (m/s) without side-slip. A constant clock offset
between the frames and the reference is found (within +-0.5 s, when the
speed changes enough to show it), or given with --reference-offset.

How: every velocity the estimator reads scales with vc, and a turned camera
turns it, so the read velocity and the reference differ by one factor
s exp(i delta) (weighted least squares). The turn share biases u alike at
every speed (a reference cannot tell it from s), so it comes from the frames
themselves: the share whose V model explains the frames' spectra best, on
up to --share-frames frames (stroke "cam" or "locked-cam"; a "triangle"
sensor is tried as a locked cam and becomes one when its turns show).

What to drive: 20 s or more at 5-30 m/s, with speed changes (for the clock
offset) and a lateral reference (vy) if you have one. Without vy the
rotation is taken from v's bias assuming no side-slip at the sensor: drive
straight. A calibration whose sigmas are too wide to help (vc's over
0.5 %, the rotation's over 0.25 deg, the share's over 0.03) is not written
unless --force.

Exit status: 0 written, 1 not written (the sigmas too wide; see why), 2 bad
arguments or input (a reference that cannot be read, has the wrong header,
runs backwards or does not cover the frames; too few valid frames).
"""

#: sigmas beyond which a calibration does not help (see the help)
LIMITS = {"vc_scale": 0.005, "rotation_deg": 0.25, "turn_share": 0.03}
#: the fit's model errors, added to its sigmas in quadrature: on `mmbvel bench calibration`'s four sensors the
#: rotation came out 0.009-0.036 deg off, all the same way, and the clock offset 0.5-3 ms, where the least-squares
#: sigmas said 0.004-0.010 deg and 0.4-1.2 ms (the estimator's small biases, which the fit does not see)
ROTATION_MODEL_SIGMA = 0.02
OFFSET_MODEL_SIGMA = 0.002


def add_parser(sub):
    from ..estimator import DEFAULT_METHOD, METHODS

    p = sub.add_parser("calibrate", help="vc's scale, the mount's rotation and the cam's turn share from a drive with "
                                         "a reference; writes the sensor file",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="INPUT", help="folder of frames, video file, ROS 2 bag or recording folder of the "
                   "calibration drive")
    ref = p.add_mutually_exclusive_group(required=True)
    ref.add_argument("--reference", metavar="REF.csv", help="reference velocity t,vx[,vy] (s; m/s at the sensor)")
    ref.add_argument("--speed", type=positive_float("--speed"), metavar="S",
                     help="instead: the drive ran at this one forward speed, m/s, straight")
    p.add_argument("--out", required=True, metavar="SENSOR.toml", help="the sensor file to write")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.add_argument("--force", action="store_true", help="write the calibration even when its sigmas are too wide")
    p.add_argument("--reference-offset", type=finite_float("--reference-offset"), default=None, metavar="S",
                   help="the reference's clock minus the frames', s (default: found)")
    p.add_argument("--share-frames", type=int, default=150, metavar="N",
                   help="frames the turn share is measured on (default 150; more: tighter, slower)")
    add_sensor_options(p, fps_help="frame rate: a folder's frames are k/fps apart (default: the sensor file's, "
                                   "else 30); a video's own rate by default")
    p.add_argument("--gyro", metavar="GYRO.csv", help="yaw-rate log t,yaw_rate (s, rad/s CCW): says how much the "
                                                      "drive turned (the reference is at the sensor: no lever arm)")
    p.add_argument("--image-topic", metavar="TOPIC", help="a ROS 2 bag INPUT's image topic (default: its only one)")
    p.add_argument("--method", default=DEFAULT_METHOD, choices=METHODS, help=f"estimator (default: {DEFAULT_METHOD})")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from .main import UsageError

    start = time.perf_counter()
    recording = recording_input(args)
    apply_sensor(args, fps_default=None)
    out = Path(args.out)
    if out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a folder; name the sensor file, e.g. {out / 'sensor.toml'}")
    if out.exists() and not args.overwrite:
        raise UsageError(f"{out} already exists; pass --overwrite to replace it")
    if args.share_frames < 10:
        raise UsageError(f"--share-frames must be at least 10, got {args.share_frames}")
    turning = _gyro_turning(args)
    say = _say(args)
    if recording:
        say("note", recording)
    # a sample of the drive with the sensor file's settings: the frames for the turn share and the "before" errors
    before = _stream_pass(args, args.stroke, sample=args.share_frames, desc="sampling")
    ref = _reference(args, before)
    fast = [f for f, u in zip(before["frames"], before["frame_u"]) if u > 0.15 * args.vc]
    share, stroke_kind = _turn_share(args, fast[:args.share_frames], say)
    stroke = args.stroke
    if share is not None:
        # the sensor file's spelling of the stroke found, its other settings as they were
        found = replace(args.sensor, stroke=stroke_kind, turn_share=share.turn_share,
                        calibration=replace(args.sensor.calibration, turn_share=None))
        stroke = found.stroke_options()
    after = before if before["every"] == 1 and stroke == args.stroke else _stream_pass(args, stroke, desc="every frame")
    result = _fit(args, after, ref, share, say, turning)
    result["before"] = _errors(before, ref, result["fit"], calibrated=False)
    result["after"] = _errors(after, ref, result["fit"], calibrated=True)
    result["seconds"] = time.perf_counter() - start
    written = _write(args, out, result, share, stroke_kind, say)
    _report(args, result, share, stroke_kind, written)
    return 0 if written else 1


def _say(args):
    def say(kind: str, text: str) -> None:
        print(f"mmbvel calibrate: {kind}: {text}", file=sys.stderr, flush=True)
    return say


def _gyro_turning(args):
    """The largest |yaw rate| of --gyro (rad/s), or None without one."""
    import numpy as np

    from ..io import LogFormatError, read_gyro
    from .main import UsageError

    if not args.gyro:
        return None
    try:
        log = read_gyro(args.gyro)
    except LogFormatError as exc:
        raise UsageError(f"bad gyro log: {exc}") from None
    rate = np.asarray(log["yaw_rate"], dtype=float)
    if not np.all(np.isfinite(rate)):
        raise UsageError(f"bad gyro log: {args.gyro}: not every yaw_rate is a finite number")
    return float(np.max(np.abs(rate - np.median(rate)))) if rate.size else 0.0


def _stream_pass(args, stroke, *, sample: int | None = None, desc: str) -> dict:
    """The frames through an unfiltered Tracker with the nominal mount: the read velocity at the sensor (m/s).

    ``sample``: take about that many frames, every n-th of the input (n in
    the result's ``every``; every frame when the source does not say how
    many it has), and keep those that gave a velocity (for the turn share)
    with their u.
    """
    import numpy as np

    from ..estimator import Estimator
    from ..io import FrameSourceError, open_source
    from ..tracking import Mount, Tracker, track_frames
    from ..units import SPEED_UNITS
    from .main import UsageError

    try:
        source = open_source(args.input, args.fps, image_topic=args.image_topic)
    except FrameSourceError as exc:
        raise UsageError(str(exc)) from None
    keep = sample is not None
    every = max(1, (source.total or 0) // sample) if keep else 1
    try:
        est = Estimator(args.vc, args.method, speed_unit=args.speed_unit, frame_interval=every / source.fps, **stroke)
        mount = Mount(rotation_deg=args.mount_rotation, mirror=args.mount_mirror, speed_unit=args.speed_unit)
        tracker = Tracker(est, mount=mount, velocity_filter=None, exposure=args.exposure, standstill=False)
    except ValueError as exc:
        source.close()
        raise UsageError(str(exc)) from None
    k = SPEED_UNITS[args.speed_unit]
    t, u, v, frames, frame_u = [], [], [], [], []
    seen = unreadable = 0
    total = source.total
    last = {}

    def sampled():
        for item in source:
            if item[0] % every == 0:
                last["frame"] = item[2]  # the frame track_frames takes next
                yield item

    try:
        for step in track_frames(tracker, progress(sampled(), desc=desc, total=total and -(-total // every))):
            seen += 1
            unreadable += not step.readable
            row = step.row
            if row.status != "raw":
                continue
            t.append(row.t)
            u.append(row.u * k)
            v.append(row.v * k)
            if keep:
                frames.append(last["frame"])
                frame_u.append(row.u)
    finally:
        source.close()
    return {"t": np.asarray(t), "u": np.asarray(u), "v": np.asarray(v), "n_frames": seen, "unreadable": unreadable,
            "check": est.turn_check, "frames": frames, "frame_u": frame_u, "every": every}


def _reference(args, stream) -> dict:
    """The reference (t, vx, vy or None) as arrays, checked against the frames' times."""
    import numpy as np

    from ..io import LogFormatError, read_reference
    from .main import UsageError

    t = stream["t"]
    if t.size < 20:
        raise UsageError(f"only {t.size} frames of {args.input!r} gave a velocity: a calibration needs at least 20 "
                         "(are these a modulated camera's frames, and is vc right?)")
    if args.speed is not None:
        span = np.array([t[0] - 1.0, t[-1] + 1.0])
        return {"t": span, "vx": np.full(2, args.speed), "vy": np.zeros(2), "name": f"--speed {args.speed:g}",
                "has_vy": True, "assumed_vy": True}
    try:
        log = read_reference(args.reference)
    except LogFormatError as exc:
        raise UsageError(f"bad reference: {exc}") from None
    rt = np.asarray(log["t"], dtype=float)
    tau = args.reference_offset or 0.0
    lo, hi = t[0] + tau, t[-1] + tau
    covered = np.mean((t + tau >= rt[0]) & (t + tau <= rt[-1]))
    if covered < 0.9:
        raise UsageError(f"bad reference: {args.reference} spans t = {rt[0]:.3f}-{rt[-1]:.3f} s, the frames "
                         f"t = {lo:.3f}-{hi:.3f} s on its clock ({100 * covered:.0f} % inside): it must cover the "
                         "frames' times (seconds on the frames' clock, frame k at k/fps; --reference-offset for a "
                         "constant offset)")
    has_vy = "vy" in log.names
    return {"t": rt, "vx": np.asarray(log["vx"], dtype=float),
            "vy": np.asarray(log["vy"], dtype=float) if has_vy else None, "name": str(args.reference),
            "has_vy": has_vy, "assumed_vy": not has_vy}


def _turn_share(args, frames, say):
    """The turn share measured on the kept frames (None for a sensor modelled as a triangle whose turns do not show).

    Returns ``(profile, kind)``: the :class:`TurnShareProfile` (or None) and
    the sensor file's stroke kind to write.
    """
    from ..estimator import turn_share_from_frames
    from .main import UsageError

    kind = args.sensor.stroke
    locked = kind != "cam"
    if len(frames) < 10:
        raise UsageError(f"only {len(frames)} frames faster than 0.15 vc to measure the turn share on: drive faster "
                         "(5-30 m/s) for longer")
    profile = turn_share_from_frames(frames, args.vc, locked=locked,
                                     progress=lambda it: progress(it, desc="turn share", total=None))
    if profile.turn_share is None:
        say("warning", f"no turn share: {profile.error}")
        return None, kind
    if kind == "triangle":
        if profile.turn_share < max(0.02, 3.0 * profile.sigma):
            return None, kind  # the turns do not show: the triangle stands
        kind = "locked-cam"
        say("note", f"the stroke's turns show (turn share {profile.turn_share:.3f} +- {profile.sigma:.3f}): the "
                    "sensor file's stroke becomes \"locked-cam\" (give --stroke cam for a cam not locked to the "
                    "exposure)")
    return profile, kind


def _fit(args, stream, ref, share, say, turning) -> dict:
    """The scale and rotation fit, with the share's sigma carried into the scale's; the drive's diagnostics."""
    import numpy as np

    from ..calibration import fit_scale_rotation
    from .main import UsageError

    try:
        fit = fit_scale_rotation(stream["t"], stream["u"], stream["v"], ref["t"], ref["vx"], ref["vy"],
                                 offset=args.reference_offset)
    except ValueError as exc:
        raise UsageError(f"cannot calibrate: {exc}") from None
    fit = replace(fit, sigma_rotation_deg=math.hypot(fit.sigma_rotation_deg, ROTATION_MODEL_SIGMA),
                  sigma_offset=math.hypot(fit.sigma_offset, OFFSET_MODEL_SIGMA))
    sigma_scale = fit.sigma_scale
    if share is not None and share.u_slope is not None and math.isfinite(share.u_slope):
        # u moves by u_slope per unit of share: the share's error moves the scale the other way
        sigma_scale = math.hypot(sigma_scale, fit.scale * share.u_slope * share.sigma)
    notes = []
    if ref["assumed_vy"]:
        notes.append("the reference has no vy: the rotation comes from v's bias, taking no side-slip at the sensor "
                     "(true on a straight drive; give vy, e.g. from a GNSS/INS, for a drive with turns)")
        if turning is not None and turning > 0.05:
            notes.append(f"the gyro shows turns (up to {turning:.2f} rad/s): their side-slip biases a rotation taken "
                         "without vy; drive straight, or give vy")
    elif (turning is not None and turning < 0.05) or (ref["vy"] is not None and np.subtract(*np.percentile(ref["vy"], [95, 5])) < 0.1):
        notes.append("a straight drive: the rotation comes from v's bias alone (the lateral velocity hardly "
                     "changes); that holds while the reference's vy is right, and a drive with turns checks it")
    if not fit.offset_found and args.reference_offset is None:
        notes.append("the clock offset could not be found (the speed changes too little); taken as 0: give "
                     "--reference-offset, or drive with speed changes")
    u = np.hypot(stream["u"], stream["v"])
    if u.size and np.ptp(u) < 0.2 * np.median(u):
        notes.append(f"the speed varied only {np.min(u):.1f}-{np.max(u):.1f} m/s")
    for n in notes:
        say("note", n)
    return {"fit": fit, "sigma_scale": sigma_scale, "notes": notes, "frames": int(stream["n_frames"]),
            "valid": int(stream["t"].size)}


def _errors(stream, ref, fit, *, calibrated: bool) -> dict:
    from ..calibration import velocity_errors

    return velocity_errors(stream["t"], stream["u"], stream["v"], ref["t"], ref["vx"],
                           ref["vy"] if ref["has_vy"] else None, offset=fit.offset,
                           scale=fit.scale if calibrated else 1.0, rotation_deg=fit.rotation_deg if calibrated else 0.0)


def _wide(result, share) -> list[str]:
    fit = result["fit"]
    wide = []
    if not result["sigma_scale"] <= LIMITS["vc_scale"]:
        wide.append(f"vc's scale +- {100 * result['sigma_scale']:.2f} % (limit {100 * LIMITS['vc_scale']:.1f} %): "
                    "drive longer, at more speeds")
    if not fit.sigma_rotation_deg <= LIMITS["rotation_deg"]:
        wide.append(f"the rotation +- {fit.sigma_rotation_deg:.2f} deg (limit {LIMITS['rotation_deg']} deg): give vy "
                    "in the reference, or drive straight and longer")
    if share is not None and not share.sigma <= LIMITS["turn_share"]:
        wide.append(f"the turn share +- {share.sigma:.3f} (limit {LIMITS['turn_share']}): more frames faster than "
                    "0.15 vc (--share-frames)")
    return wide


def _write(args, out: Path, result, share, kind, say) -> bool:
    """Write the calibrated sensor file (atomically); False when the sigmas are too wide and not --force."""
    from ..io import Calibrated, write_sensor_file

    wide = _wide(result, share)
    result["too_wide"] = wide
    for w in wide:
        say("warning", f"too wide to help: {w}")
    if wide and not args.force:
        say("warning", f"{out} not written (--force writes it all the same)")
        return False
    s = args.sensor
    fit = result["fit"]
    cal = s.calibration
    drive, date = str(args.input), datetime.date.today().isoformat()
    old_scale = cal.vc_scale.value if cal.vc_scale is not None else 1.0
    old_rot = cal.rotation_deg.value if cal.rotation_deg is not None else 0.0
    values = {
        "vc_scale": Calibrated(old_scale * fit.scale, old_scale * result["sigma_scale"], drive, date),
        "rotation_deg": Calibrated(old_rot + fit.rotation_deg, fit.sigma_rotation_deg, drive, date),
        "turn_share": Calibrated(share.turn_share, share.sigma, drive, date) if share is not None else None,
        "clock_offset_s": Calibrated(fit.offset, fit.sigma_offset, drive, date) if fit.offset_found else None,
    }
    new = replace(s, stroke=kind, turn_share=None if kind == "triangle" else s.turn_share,
                  calibration=replace(cal, **values), path=None)
    write_sensor_file(out, new, overwrite=args.overwrite,
                      header=f"Calibrated by `mmbvel calibrate` on {drive} against {args.reference or 'a known speed'}"
                             f", {date}.")
    return True


def _report(args, result, share, kind, written: bool) -> None:
    fit = result["fit"]
    if args.json:
        from ._common import jsonable

        print(json.dumps(jsonable({
            "written": written, "out": str(args.out), "frames": result["frames"], "valid": result["valid"],
            "vc_scale": fit.scale, "sigma_vc_scale": result["sigma_scale"], "rotation_deg": fit.rotation_deg,
            "sigma_rotation_deg": fit.sigma_rotation_deg, "turn_share": share.turn_share if share else None,
            "sigma_turn_share": share.sigma if share else None, "stroke": kind, "clock_offset_s": fit.offset,
            "sigma_clock_offset_s": fit.sigma_offset, "offset_found": fit.offset_found,
            "residual_sigma": fit.residual_sigma, "outliers": fit.n_outliers, "before": result["before"],
            "after": result["after"], "notes": result["notes"], "too_wide": result["too_wide"],
            "seconds": result["seconds"]}), allow_nan=False))
        return
    vc0 = args.vc
    lines = [f"mmbvel calibrate: {result['valid']} of {result['frames']} frames with a velocity, {fit.n_frames} in "
             f"the fit ({fit.n_outliers} outliers), {result['seconds']:.0f} s",
             f"  vc            {vc0 * fit.scale:.6g} {args.speed_unit} = {vc0:.6g} x {fit.scale:.5f} "
             f"+- {result['sigma_scale']:.5f}",
             f"  rotation      {args.mount_rotation + fit.rotation_deg:+.4f} deg = {args.mount_rotation:+g} "
             f"{fit.rotation_deg:+.4f} +- {fit.sigma_rotation_deg:.4f} deg"]
    if share is not None:
        lines.append(f"  turn share    {share.turn_share:.4f} +- {share.sigma:.4f} ({kind}, on {share.n_frames} frames)")
    else:
        lines.append(f"  turn share    none ({kind})")
    lines.append(f"  clock offset  {fit.offset:+.4f} s" + (f" +- {fit.sigma_offset:.4f}" if fit.offset_found else
                                                           " (not fitted)"))
    lines.append("  against the reference     u bias %   mean |u err| %   v bias m/s   mean |v err| m/s")
    for name in ("before", "after"):
        e = result[name]
        lines.append(f"  {name:<24} {e['u_bias_pct']:+9.3f} {e['u_abs_pct']:16.3f} {_m(e['v_bias']):>12} "
                     f"{_m(e['v_abs'], '')  :>18}")
    lines.append(f"  wrote {args.out}: track with --config {args.out}" if written else f"  {args.out} not written")
    print("\n".join(lines), flush=True)


def _m(x, sign="+") -> str:
    return f"{x:{sign}.4f}" if math.isfinite(x) else "-"
