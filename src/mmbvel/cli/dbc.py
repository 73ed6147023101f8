"""``mmbvel dbc``: write mmbvel's CAN database (DBC) for the messages `track --can-log` sends."""

from __future__ import annotations

import argparse

_HELP = """\
Write the DBC of the CAN messages `mmbvel track --can-log` writes, one set a
frame: MMBVEL_Velocity (VelX, VelY in m/s, the body frame x forward and y
left; SlipAngle in degrees; Quality 0-255; a validity bit for each;
Standstill; a rolling Counter), MMBVEL_Status (Speed |V|, SigmaX, SigmaY,
Status, Counter, Distance) and MMBVEL_Time (Timestamp in microseconds,
Counter). The ids are the sensor file's outputs.can_velocity_id and
outputs.can_status_id (the time message the id after it), by default
0x6C0-0x6C2; outputs.can_extended_id for 29-bit ids.
"""


def add_parser(sub):
    p = sub.add_parser("dbc", help="write the DBC of the CAN messages track --can-log sends",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-o", "--out", default="mmbvel.dbc", metavar="FILE", help="where to write it (default mmbvel.dbc)")
    p.add_argument("--config", metavar="SENSOR.toml", help="the sensor file whose [outputs] ids to use")
    p.add_argument("--overwrite", action="store_true", help="replace an existing file")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from ..io import dbc_text, write_text_atomic
    from ._sensor import merged_sensor
    from .main import UsageError

    o = merged_sensor(args).outputs
    try:
        write_text_atomic(args.out, dbc_text(velocity_id=o.can_velocity_id, status_id=o.can_status_id,
                                             extended=o.can_extended_id), overwrite=args.overwrite)
    except FileExistsError as exc:
        raise UsageError(str(exc)) from None
    except OSError as exc:
        raise UsageError(f"cannot write {args.out}: {exc}") from None
    print(f"wrote {args.out}: ids {o.can_velocity_id:#x} (velocity), {o.can_status_id:#x} (status), "
          f"{o.can_status_id + 1:#x} (time), {'29' if o.can_extended_id else '11'}-bit")
    return 0
