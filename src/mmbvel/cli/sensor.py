"""``mmbvel sensor``: write a sensor file's template, or check one and say what it means."""

from __future__ import annotations

import argparse
import sys

_HELP = """\
The sensor file (TOML) holds what a built sensor is: its modulation speed vc
and unit, the stroke model (triangle, a cam, a cam locked to the exposure,
and the cam's turn share), the exposure and frame rate; its mount (rotation
about the vertical, mirror, the camera's offset from the vehicle's reference
point); what a calibration drive measured (each value with its sigma, the
drive and the date); and the ids the ROS 2 and CAN outputs use. Every
command that takes sensor settings reads it with --config FILE; a flag given
on the command line overrides it.

  mmbvel sensor init [-o FILE]   write a commented template (default sensor.toml)
  mmbvel sensor show FILE        check a file and print what it means

Exit status: 0, or 2 for a file that cannot be read or holds a wrong
setting (the message names the key and its line).
"""


def add_parser(sub):
    p = sub.add_parser("sensor", help="the sensor file: write a template (init) or check one (show)",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    actions = p.add_subparsers(dest="action", metavar="ACTION")
    init = actions.add_parser("init", help="write a commented template sensor file")
    init.add_argument("-o", "--out", default="sensor.toml", metavar="FILE", help="where to write it (default sensor.toml)")
    init.add_argument("--overwrite", action="store_true", help="replace an existing file")
    init.set_defaults(run=_init)
    show = actions.add_parser("show", help="check a sensor file and print what it means")
    show.add_argument("file", metavar="FILE", help="the sensor file")
    show.set_defaults(run=_show)
    p.set_defaults(run=lambda args: _no_action(p))
    return p


def _no_action(p) -> int:
    p.print_help(sys.stderr)
    return 2


def _init(args) -> int:
    from pathlib import Path

    from ..io import sensor_template, write_text_atomic
    from .main import UsageError

    out = Path(args.out)
    if out.is_dir():
        raise UsageError(f"-o {str(out)!r} is a folder; name the file, e.g. {out / 'sensor.toml'}")
    try:
        write_text_atomic(out, sensor_template(), overwrite=args.overwrite)
    except FileExistsError as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"cannot write {out}: {exc}") from None
    print(f"wrote {out}: edit it, check it with `mmbvel sensor show {out}`, use it with --config {out}")
    return 0


def _show(args) -> int:
    from ..io import SensorFileError, read_sensor_file
    from ._sensor import describe_sensor
    from .main import UsageError

    try:
        s = read_sensor_file(args.file)
    except SensorFileError as exc:
        raise UsageError(str(exc)) from None
    print(f"{args.file}: a valid sensor file")
    print("\n".join(f"  {line}" for line in describe_sensor(s).splitlines()))
    return 0
