"""``mmbvel view``: the live view's page for a finished ``track`` output folder."""

from __future__ import annotations

import argparse
import math
from collections import Counter
from pathlib import Path

from ..units import SPEED_UNITS
from ._serve import add_serve_options

_HELP = """\
Serve the page `mmbvel track --serve` shows, for a finished run: DIR is
track's output folder (its velocity.csv, and trajectory.tum for the path).
The page shows the last row's velocity, the plots of u, v and the slip
angle over the whole drive (or its last 30 or 60 s), the path and the
invalid rows by reason; a folder holds no frames, so there is no frame or
spectrum. velocity.csv does not record its speed unit: --speed-unit names
it (the unit of the run's vc; km/h by default).

The page is at http://127.0.0.1:8765/ by default (--serve [HOST:]PORT; a
host that is not a loopback address needs a token: --token, or a random one
printed with the address). Ctrl-C stops serving.
"""


def add_parser(sub):
    p = sub.add_parser("view", help="a browser view of a finished track output folder", description=_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dir", metavar="DIR", help="the output folder of `mmbvel track` (velocity.csv, trajectory.tum)")
    p.add_argument("--speed-unit", default="km/h", choices=tuple(SPEED_UNITS),
                   help="the unit of velocity.csv's u and v (the run's vc unit; default km/h)")
    add_serve_options(p, default="127.0.0.1:8765")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    from ..live import LiveState
    from ._serve import serve_until_stopped, start_server

    records, notes = read_run(args.dir)
    state = LiveState(info={"mode": "view", "input": str(args.dir), "speed_unit": args.speed_unit})
    for rec in records:
        state.add(rec)
    state.status = lambda: notes
    state.finish(f"{Path(args.dir) / 'velocity.csv'}: {len(records)} rows" + (
        f" over {records[-1][0] - records[0][0]:.3f} s" if len(records) > 1 else ""))
    server = start_server(args, state, "view", window=math.inf)
    serve_until_stopped(server, "view")
    return 0


def read_run(folder) -> tuple[list, list]:
    """The records of a track output folder (velocity.csv with trajectory.tum's poses) and the notes on them.

    Parameters
    ----------
    folder : str or Path
        The folder.

    Returns
    -------
    records : list
        One record a row (:data:`mmbvel.live.RECORD_FIELDS`); x, y and the
        heading are None without trajectory.tum (or past its end).
    notes : list of str
        The share of valid rows and the invalid rows counted by reason.

    Raises
    ------
    UsageError
        For a folder without a readable velocity.csv.
    """
    from ..io import LogFormatError, read_tum, read_velocity, tum_heading
    from .main import UsageError

    folder = Path(folder)
    if not (folder / "velocity.csv").is_file():
        raise UsageError(f"{str(folder)!r} has no velocity.csv (view takes the output folder of `mmbvel track`)")
    try:
        vel = read_velocity(folder / "velocity.csv")
        tum = read_tum(folder / "trajectory.tum") if (folder / "trajectory.tum").is_file() else None
    except LogFormatError as exc:
        raise UsageError(str(exc)) from None
    if len(vel) == 0:
        raise UsageError(f"{folder / 'velocity.csv'} has no rows")
    headings = None if tum is None else tum_heading(tum)
    records = [_record(vel, k, tum, headings) for k in range(len(vel))]
    valid = sum(r[5] for r in records)
    reasons = Counter(r[12].split(" (")[0] for r in records if not r[5])
    notes = [f"{valid} of {len(records)} rows valid ({100.0 * valid / len(records):.1f} %)"]
    notes += [f"{n} rows not valid: {why}" for why, n in reasons.most_common(10)]
    if tum is None:
        notes.append("no trajectory.tum: no path")
    elif len(tum) != len(records):
        notes.append(f"trajectory.tum has {len(tum)} poses for {len(records)} rows")
    return records, notes


def _record(vel, k: int, tum, headings) -> list:
    """Row ``k`` of velocity.csv, with the pose of line ``k`` of trajectory.tum (its ``headings``), as a record."""
    def num(name):
        if name not in vel.names:
            return None
        x = float(vel[name][k])
        return x if math.isfinite(x) else None

    valid = bool(vel["valid"][k])
    u, v = num("u"), num("v")
    slip = num("slip_deg")
    if slip is None and valid and u is not None and v is not None:
        slip = math.degrees(math.atan2(v, u))
    x = y = heading = None
    if tum is not None and k < len(tum):
        x, y = float(tum[k, 1]), float(tum[k, 2])
        heading = float(headings[k])
    reason = str(vel["reason"][k]) if "reason" in vel.names else ""
    return [float(vel["t"][k]), u if valid else None, v if valid else None, num("sigma_u") if valid else None,
            num("sigma_v") if valid else None, valid, slip if valid else None, num("distance_m"), num("quality"),
            x, y, heading, None if valid else (reason or "not valid")]
