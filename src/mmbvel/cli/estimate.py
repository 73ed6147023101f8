"""``mmbvel estimate``: velocity of each frame file, one JSON object per line."""

from __future__ import annotations

import json
import math
import sys

from ._common import learnt_share_line, phase_drift_line, rounded_turn_warning
from ._sensor import add_sensor_options, apply_sensor

_HELP = """\
Estimate u and v from each FRAME (PNG, JPEG, TIFF; colour is converted to
grey, 16-bit is read as such) and print one JSON object per frame, one per
line, in the order given:

  {"file": "f.png", "u": 20.1, "v": -0.4, "valid": true, "sigma_u": 0.2, "sigma_v": 0.1, ...}

u >= 0 is the ground's speed along +x (image columns, to the right), v along
+y (image rows, downward); both in the unit of --vc. When a frame holds no
usable modulated blur (no texture, no modulation, saturated, unreadable),
"valid" is false, u and v are null and "error" says why; the next frame is
processed all the same. Exit status: 0 when every frame was read, 1 when any
could not be read, 2 for bad arguments.

A FRAME may be a ROS 2 bag (a directory with metadata.yaml, or a .mcap /
.db3 file): each image of its --image-topic is a frame, "file" then reads
BAG#K and "t" is its header stamp in seconds.

Frames are independent unless --sequence is given, which lets the
constrained methods use the previous frame's estimate (paper eqs. 26-34).
With --sequence, --exposure S (the camera's exposure time) corrects each
frame for the change of speed during its exposure, from the sequence's own
estimates at --fps: while u changes at a, v leans by vc a T / (4 u); while v
changes, u and v by dv/dt T / (4 vc). The keys u and v are then the
corrected velocity, and "u_read" and "v_read" the frame's own.

--config SENSOR.toml (see `mmbvel sensor`) gives vc, its unit, the stroke
and the exposure, with their calibration; a flag given overrides it.

With the default stroke, every 30th frame gets a score test for rounded
turns (a cam); when their mean over 10 or more says so, a warning on
stderr says how to model the cam (stdout keeps one JSON object a frame).
"""


def add_parser(sub):
    from ..estimator import DEFAULT_METHOD, METHODS

    p = sub.add_parser(
        "estimate",
        help="estimate velocity from frame files (JSON lines)",
        description=_HELP,
        formatter_class=__import__("argparse").RawDescriptionHelpFormatter,
    )
    p.add_argument("frames", nargs="+", metavar="FRAME", help="image files")
    add_sensor_options(p, flags=("vc", "speed_unit", "stroke", "exposure", "fps"), speed_unit_default="km/h",
                       fps_help="frame rate for --sequence constraints (default: the sensor file's, else 30)",
                       learn=True)
    p.add_argument("--method", default=DEFAULT_METHOD, choices=METHODS, help=f"estimator (default: {DEFAULT_METHOD})")
    p.add_argument("--sequence", action="store_true", help="treat the frames as consecutive (constrained methods use the previous estimate)")
    p.add_argument("--image-topic", metavar="TOPIC", help="a ROS 2 bag FRAME's image topic (default: its only one)")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from ..estimator import DEFAULT_METHOD, Estimator
    from ..tracking import ExposureCorrector
    from .main import UsageError

    exposure_flag = args.exposure
    apply_sensor(args, speed_unit_default="km/h")
    if exposure_flag is None and not args.sequence:
        args.exposure = None  # a sensor file's exposure serves sequences; single frames have no speed change to see
    est = Estimator(args.vc, args.method, speed_unit=args.speed_unit, frame_interval=1.0 / args.fps,
                    learn_stroke=args.sequence and args.learn_stroke and args.method == DEFAULT_METHOD, **args.stroke)
    during = None
    if args.exposure is not None:
        if not args.sequence:
            raise UsageError("--exposure needs --sequence: the correction comes from the sequence's own speed changes")
        if not ExposureCorrector.applies_to(est.stroke):
            print("mmbvel estimate: note: --exposure is ignored with --stroke cam (an unlocked stroke's up-stroke is "
                  "not the exposure's first half)", file=sys.stderr)
        else:
            during = ExposureCorrector(args.vc, args.exposure, speed_unit=args.speed_unit)
    status = 0
    out = sys.stdout
    for k, (path, t, frame, error) in enumerate(_frames(args)):
        if frame is None:
            status = 1
            record = {"file": path, "u": None, "v": None, "valid": False, "sigma_u": None, "sigma_v": None, "error": error}
        else:
            if not args.sequence:
                est.reset()
            try:
                result = est.estimate(frame)
                record = {"file": path, **_clean(result.to_dict())}
                if during is not None and result.valid:
                    u, v = during.correct(k / args.fps if t is None else t, result.u, result.v)
                    record.update(u=round(u, 6), v=round(v, 6), u_read=record["u"], v_read=record["v"])
            except Exception as exc:  # an estimator bug must not stop the stream
                record = {"file": path, "u": None, "v": None, "valid": False, "sigma_u": None, "sigma_v": None,
                          "error": f"internal error: {type(exc).__name__}: {exc}"}
        if t is not None:
            record["t"] = round(t, 9)
        out.write(json.dumps(record, allow_nan=False) + "\n")
        out.flush()
    check = est.turn_check
    learnt = est.learnt_share
    if check.rounded and not (learnt is not None and learnt.in_use):
        print(f"mmbvel estimate: warning: {rounded_turn_warning(check, 'estimate')}", file=sys.stderr)
    if learnt is not None and learnt.frames:
        print(f"mmbvel estimate: note: {learnt_share_line(learnt)}", file=sys.stderr)
    if est.phase_drift is not None and args.sequence:
        print(f"mmbvel estimate: note: {phase_drift_line(est.phase_drift)}", file=sys.stderr)
    return status


def _frames(args):
    """``(label, t, frame or None, error)`` for every FRAME: an image file (t None), or each image of a ROS 2 bag."""
    from ..io import (
        FrameReadError,
        FrameSourceError,
        RosbagSource,
        is_rosbag,
        read_frame,
    )
    from .main import UsageError

    for path in args.frames:
        if is_rosbag(path):
            try:
                source = RosbagSource(path, args.image_topic)
            except FrameSourceError as exc:
                raise UsageError(str(exc)) from None
            with source:
                for w in source.warnings:
                    print(f"mmbvel estimate: warning: {w}", file=sys.stderr)
                for index, t, frame, error in source:
                    yield f"{path}#{index}", t, frame, error
            continue
        try:
            yield path, None, read_frame(path), None
        except FrameReadError as exc:
            yield path, None, None, str(exc)


def _clean(d: dict) -> dict:
    order = ["u", "v", "valid", "sigma_u", "sigma_v", "error"]
    res = {k: d.get(k) for k in order}
    for k, val in d.items():
        if k not in res:
            res[k] = val
    for k, val in res.items():
        if isinstance(val, float) and not math.isfinite(val):
            res[k] = None
        elif isinstance(val, float):
            res[k] = round(val, 6)
    return res
