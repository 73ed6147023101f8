"""The sensor options every command shares: a sensor file (``--config``) with the command-line flags over it.

Each command declares the sensor flags it takes with :func:`add_sensor_options`
(their defaults None, so that a flag not given leaves the file's value), and
calls :func:`apply_sensor` first: it reads the file, lays the flags given
over it, checks the result, and writes the values to run with back into the
arguments (``args.vc``, ``args.stroke``, ...), the calibration applied. A
flag overrides the file's value with its calibration: ``--vc 7`` runs at vc
= 7 whatever ``calibration.vc_scale`` says.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

from ._common import STROKE_HELP, finite_float, positive_float, stroke_arg

#: the flags :func:`add_sensor_options` knows, by name
SENSOR_FLAGS = ("vc", "speed_unit", "stroke", "exposure", "fps", "mount")

CONFIG_HELP = ("the sensor file (TOML; `mmbvel sensor init` writes a template): vc, its unit, the stroke, exposure, "
               "frame rate, the mount and the calibration; a flag given on the command line overrides it")


def add_sensor_options(p, *, flags=SENSOR_FLAGS, speed_unit_default: str = "m/s", fps_help: str | None = None,
                       vc_help: str = "modulation (stroke) speed, > 0; sets the unit of u and v",
                       learn: bool = False) -> None:
    """Add ``--config`` and the sensor flags named in ``flags`` to the parser ``p``, all defaulting to None.

    ``learn``: also ``--no-learn-stroke`` (a stream's learning of its cam's
    turn share, on by default; see :func:`apply_sensor`).
    """
    p.add_argument("--config", metavar="SENSOR.toml", help=CONFIG_HELP)
    if "vc" in flags:
        p.add_argument("--vc", type=positive_float("--vc"), default=None,
                       help=f"{vc_help} (required unless the sensor file gives it)")
    if "speed_unit" in flags:
        p.add_argument("--speed-unit", default=None, choices=("m/s", "km/h", "mph"),
                       help=f"unit of --vc and of u, v (default: the sensor file's, else {speed_unit_default})")
    if "stroke" in flags:
        p.add_argument("--stroke", type=stroke_arg, default=None, help=STROKE_HELP)
    if learn:
        p.add_argument("--no-learn-stroke", action="store_true",
                       help="do not learn the cam from the frames: its turn share, whether it is locked to the "
                            "exposure and an unlocked one's phase drift (learnt by default, starting from the "
                            "triangle, unless --stroke or the sensor file's stroke names a cam)")
    if "exposure" in flags:
        p.add_argument("--exposure", type=positive_float("--exposure"), default=None, metavar="S",
                       help="the camera's exposure time in seconds: corrects each frame for the change of speed during "
                            "its exposure (v leans by vc a T / (4 u) while u changes; u and v by (dv/dt) T / (4 vc) "
                            "while v changes); a steady turn needs no correction")
    if "fps" in flags:
        p.add_argument("--fps", type=positive_float("--fps"), default=None,
                       help=fps_help or "frame rate (default: the sensor file's, else 30)")
    if "mount" in flags:
        p.add_argument("--mount-rotation", type=finite_float("--mount-rotation"), default=None, metavar="DEG",
                       help="image axes rotated from the default mount, degrees CCW seen from above (default: the "
                            "sensor file's with its calibration, else 0)")
        p.add_argument("--mount-mirror", action=argparse.BooleanOptionalAction, default=None,
                       help="the image y axis is flipped (default: the sensor file's, else not)")
        p.add_argument("--camera-offset", nargs=2, type=finite_float("--camera-offset"), default=None,
                       metavar=("X", "Y"), help="camera position from the CG, metres forward and left (default: the "
                                                "sensor file's, else 0 0)")


def _stroke_kind(kw) -> tuple[str, float | None]:
    """The sensor file's (stroke, turn_share) of a --stroke value (:func:`stroke_arg`'s keywords)."""
    if kw["stroke"] == "triangle":
        return "triangle", None
    if kw["stroke"] == "cam":
        return "cam", kw["turn_share"]
    return "locked-cam", float(kw["stroke"])


def merged_sensor(args, *, speed_unit_default: str = "m/s"):
    """The sensor file of ``--config`` (or the defaults) with the flags given in ``args`` laid over it.

    Returns
    -------
    SensorFile
        Its ``effective_*`` values are what the command runs with.

    Raises
    ------
    UsageError
        For a sensor file that cannot be read or is wrong, or flags that
        contradict it (the message names the key or the flag).
    """
    from ..io import SensorFile, SensorFileError, read_sensor_file
    from ..units import SPEED_UNITS
    from .main import UsageError

    try:
        base = read_sensor_file(args.config) if getattr(args, "config", None) else SensorFile(
            speed_unit=speed_unit_default)
    except SensorFileError as exc:
        raise UsageError(f"bad sensor file: {exc}") from None
    cal = base.calibration
    changes = {}
    unit = getattr(args, "speed_unit", None)
    if unit is not None and unit != base.speed_unit:
        # the file's vc in the unit asked for
        changes["speed_unit"] = unit
        if base.vc is not None:
            changes["vc"] = base.vc * SPEED_UNITS[base.speed_unit] / SPEED_UNITS[unit]
    if getattr(args, "vc", None) is not None:
        changes["vc"] = args.vc
        cal = replace(cal, vc_scale=None)
    if getattr(args, "stroke", None) is not None:
        changes["stroke"], changes["turn_share"] = _stroke_kind(args.stroke)
        cal = replace(cal, turn_share=None)
    for flag, key in (("exposure", "exposure"), ("fps", "fps"), ("mount_mirror", "mirror")):
        if getattr(args, flag, None) is not None:
            changes[key] = getattr(args, flag)
    if getattr(args, "mount_rotation", None) is not None:
        changes["rotation_deg"] = args.mount_rotation
        cal = replace(cal, rotation_deg=None)
    if getattr(args, "camera_offset", None) is not None:
        changes["camera_offset"] = tuple(args.camera_offset)
    try:
        return replace(base, calibration=cal, **changes)
    except SensorFileError as exc:
        raise UsageError(f"the flags and the sensor file {base.path or ''} disagree: {exc}") from None


def apply_sensor(args, *, need_vc: bool = True, speed_unit_default: str = "m/s", fps_default: float | None = 30.0):
    """Merge ``--config`` and the flags (:func:`merged_sensor`) and write the values to run with into ``args``.

    Sets ``args.vc`` (the calibrated vc), ``args.speed_unit``, ``args.stroke``
    (:func:`stroke_arg`'s keywords; where the command has
    ``--no-learn-stroke`` and no stroke is given, ``None``: the Estimator's
    default), ``args.learn_stroke`` (there: neither it nor ``--stroke``
    given, and the file's stroke the triangle), ``args.exposure``, ``args.fps`` (the
    file's, else ``fps_default``), and, where the command has them,
    ``args.mount_rotation`` (with the calibration's), ``args.mount_mirror``
    and ``args.camera_offset``; ``args.sensor`` keeps the merged file.

    Raises
    ------
    UsageError
        As :func:`merged_sensor`; and when vc is needed but neither the
        file nor ``--vc`` gives it.
    """
    from .main import UsageError

    stroke_flag = getattr(args, "stroke", None)
    s = merged_sensor(args, speed_unit_default=speed_unit_default)
    if need_vc and s.effective_vc is None:
        where = f"the sensor file {args.config} has no sensor.vc" if getattr(args, "config", None) else "no --config"
        raise UsageError(f"give the modulation speed: --vc VC, or a sensor file with sensor.vc (--config FILE); {where}")
    args.sensor = s
    args.vc = s.effective_vc
    args.speed_unit = s.speed_unit
    if hasattr(args, "stroke"):
        args.stroke = s.stroke_options()
    if hasattr(args, "no_learn_stroke"):
        # learnt from the stream unless a stroke is given: a flag, or a file's cam (its "triangle" is the default's)
        given = stroke_flag is not None or s.stroke != "triangle"
        args.learn_stroke = not args.no_learn_stroke and not given
        if not given:
            args.stroke = {"stroke": None, "turn_share": None}  # the default: single frames may fall back to a cam
    if hasattr(args, "exposure"):
        args.exposure = s.exposure
    if hasattr(args, "fps"):
        args.fps = s.fps if s.fps is not None else fps_default
    if hasattr(args, "mount_rotation"):
        args.mount_rotation = s.effective_rotation_deg
        args.mount_mirror = s.mirror
        args.camera_offset = s.camera_offset
    return s


def apply_sensor_to_render(args, *, vc_default: float, speed_unit_default: str = "m/s"):
    """For the simulator: the sensor file's settings where no flag gave them; returns the merged file.

    Sets ``args.vc`` (the calibrated vc, else ``vc_default``), ``args.speed_unit``,
    ``args.exposure`` (the file's, unless ``--half-stroke`` is given),
    ``args.fps`` (else 30), ``args.profile`` and ``args.turn_fraction`` (a
    cam's with its share, else the triangle), and where the command has them
    ``args.mount_rotation`` and ``args.camera_offset``.
    """
    stroke_flag = getattr(args, "stroke", None)
    s = merged_sensor(args, speed_unit_default=speed_unit_default)
    args.vc = s.effective_vc if s.effective_vc is not None else vc_default
    args.speed_unit = s.speed_unit
    args.exposure = s.exposure if args.half_stroke is None else None
    args.fps = s.fps if s.fps is not None else 30.0
    share = s.effective_turn_share
    if args.profile is None:
        args.profile = "cam" if s.stroke != "triangle" and share else "triangle"
    if args.turn_fraction is None:
        args.turn_fraction = share if args.profile == "cam" and share is not None else 0.0
    if hasattr(args, "mount_rotation"):
        args.mount_rotation = s.effective_rotation_deg
        args.camera_offset = s.camera_offset
    return s


def describe_sensor(s) -> str:
    """What a sensor file means, line by line, units included (``mmbvel sensor show``)."""
    from ..units import SPEED_UNITS

    unit = s.speed_unit
    cal = s.calibration
    lines = []
    if s.vc is None:
        lines.append("vc: not given (pass --vc)")
    else:
        vc = s.effective_vc
        text = f"vc = {vc:.6g} {unit}" + (f" ({vc * SPEED_UNITS[unit]:.6g} m/s)" if unit != "m/s" else "")
        if cal.vc_scale is not None:
            text += (f": nominal {s.vc:.6g} {unit} x calibrated scale {cal.vc_scale.value:.6f} "
                     f"+- {cal.vc_scale.sigma:.6f}")
        lines.append(text + f"; u and v come out in {unit}")
    share = s.effective_turn_share
    kinds = {"triangle": "the ideal triangle (turns at once)",
             "cam": "a cam not locked to the exposure (its phase fitted frame by frame)",
             "locked-cam": "a cam locked to the exposure (every frame starts at the bottom of the stroke)"}
    text = f"stroke: {kinds[s.stroke]}"
    if s.stroke != "triangle":
        if share is None:
            text += "; turn share not known: fitted frame by frame (slower, less precise; calibrate it)"
        else:
            src = (f"calibrated, +- {cal.turn_share.sigma:.3f}" if cal.turn_share is not None else "as designed")
            text += f"; turn share {share:.3f} ({src})"
    lines.append(text)
    lines.append(f"exposure: {s.exposure:.6g} s" if s.exposure is not None else
                 "exposure: not given (the frames are not corrected for the change of speed during it)")
    lines.append(f"frame rate: {s.fps:g} frames/s" if s.fps is not None else
                 "frame rate: not given (a folder's frames at 30 frames/s, a video's own rate)")
    rot = f"mount: image axes turned {s.effective_rotation_deg:+.4f} deg CCW from the default (image +x to the rear, +y to the right)"
    if cal.rotation_deg is not None:
        rot += f": {s.rotation_deg:+g} deg + calibrated {cal.rotation_deg.value:+.4f} +- {cal.rotation_deg.sigma:.4f} deg"
    lines.append(rot + ("; image y flipped" if s.mirror else ""))
    lines.append(f"camera offset: {s.camera_offset[0]:+.4g} m forward, {s.camera_offset[1]:+.4g} m left of the vehicle's "
                 "reference point")
    c = cal.clock_offset_s
    if c is not None:
        lines.append(f"calibration reference clock: {c.value:+.4f} +- {c.sigma:.4f} s after the frames' clock (a record)")
    when = sorted({(c.drive, c.date) for c in (cal.vc_scale, cal.rotation_deg, cal.turn_share, cal.clock_offset_s)
                   if c is not None and (c.drive or c.date)}, key=str)
    for drive, date in when:
        lines.append(f"calibrated on {drive or 'a drive'}" + (f", {date}" if date else ""))
    if not any((cal.vc_scale, cal.rotation_deg, cal.turn_share)):
        lines.append("calibration: none (`mmbvel calibrate` measures vc's scale, the rotation and the turn share)")
    o = s.outputs
    ids = "29-bit" if o.can_extended_id else "11-bit"
    lines.append(f"outputs: ROS frames {o.frame_id!r} (velocity) and {o.odom_frame_id!r} (pose); CAN ids "
                 f"{o.can_velocity_id:#x} (velocity) and {o.can_status_id:#x} (status), {ids}")
    return "\n".join(lines)
