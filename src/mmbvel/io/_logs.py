"""Time-series files of a drive: ground truth, gyro, wheel encoder, velocity stream, TUM trajectory.

Formats (all CSV with a header line, SI units unless said otherwise):

``truth.csv``     ``t,u,v,yaw_rate,x,y,heading``: s, forward and leftward
                  velocity of the vehicle's centre of gravity in the body
                  frame (m/s), yaw rate (rad/s, counter-clockwise positive),
                  position of the centre of gravity (m) and heading (rad,
                  counter-clockwise from the world x axis).
``gyro.csv``      ``t,yaw_rate``: s, rad/s counter-clockwise positive.
``encoder.csv``   ``t,speed``: s, wheel speed (m/s), no lateral component.
``velocity.csv``  ``t,u,v,sigma_u,sigma_v,valid,slip_deg,distance_m,quality,reason,nis,sigma_x,sigma_y,cov_xy,sigma_heading``:
                  the tracker's output in the unit of vc, the side-slip
                  angle atan2(v, u) in degrees, the distance dead-reckoned
                  so far (m), the frame's estimate's quality (0-1), why
                  the row is not valid (or what was odd about a valid one:
                  frames dropped before it) and the filter's normalised
                  innovation squared of the frame's measurement (chi-square
                  with 2 degrees of freedom where the filter's model and
                  sigmas hold) and the dead-reckoned pose's uncertainty
                  (trajectory.tum's x, y in m, their covariance in m^2,
                  the heading's sigma in rad); empty u/v/sigma/slip cells
                  on invalid rows, an empty quality where the frame had no
                  estimate, an empty nis where the filter tested no
                  measurement. Written a line at a time, each handed to the
                  operating system in one write: a run killed mid-line
                  leaves at most a last line without its newline, which
                  :func:`read_velocity` does not read.
``trajectory.tum``  ``t x y z qx qy qz qw`` (TUM RGB-D format, space
                  separated, no header), z = 0, a yaw-only quaternion.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "LogFormatError",
    "TimeSeries",
    "read_csv_series",
    "write_csv_series",
    "read_gyro",
    "read_truth",
    "read_encoder",
    "VelocityWriter",
    "TumWriter",
    "TrackLogWriter",
    "read_velocity",
    "read_reference",
    "read_tum",
    "tum_heading",
    "yaw_quaternion",
]

TRUTH_COLUMNS = ("t", "u", "v", "yaw_rate", "x", "y", "heading")
GYRO_COLUMNS = ("t", "yaw_rate")
ENCODER_COLUMNS = ("t", "speed")
VELOCITY_COLUMNS = ("t", "u", "v", "sigma_u", "sigma_v", "valid")
#: the columns velocity.csv holds after VELOCITY_COLUMNS (older files may lack them)
VELOCITY_EXTRA_COLUMNS = ("slip_deg", "distance_m", "quality", "reason", "nis", "sigma_x", "sigma_y", "cov_xy",
                          "sigma_heading")
#: velocity.csv's columns of text (kept as strings, empty where there is nothing to say)
VELOCITY_TEXT_COLUMNS = ("reason",)


class LogFormatError(ValueError):
    """A log file that is missing, has the wrong columns, or holds non-numbers; the message says where."""


@dataclass(frozen=True)
class TimeSeries:
    """Columns of a log as float arrays, by name (``series["t"]``)."""

    columns: dict
    path: str = ""

    def __getitem__(self, name):
        return self.columns[name]

    def __len__(self):
        return len(next(iter(self.columns.values()))) if self.columns else 0

    @property
    def names(self):
        return tuple(self.columns)


def read_csv_series(path, required, *, allow_empty_cells=(), text_columns=(),
                    skip_unterminated_last_line: bool = False) -> TimeSeries:
    """Read a CSV with a header into float arrays, checking the required columns.

    Empty cells in ``allow_empty_cells`` columns become NaN; anywhere else
    they are an error, as is any text that is not a number. Columns in
    ``text_columns`` are kept as arrays of strings. Times must increase.
    With ``skip_unterminated_last_line``, a last line without its newline
    (a file whose writer was killed mid-line) is not read.

    Raises
    ------
    LogFormatError
        With the file, line and column of the first problem.
    """
    p = Path(path)
    if not p.exists():
        raise LogFormatError(f"no such file: {str(p)!r}")
    with open(p, newline="") as fh:
        text = fh.read()
    if skip_unterminated_last_line:
        text = _complete_lines(text)
    reader = csv.reader(text.splitlines())
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise LogFormatError(f"{p}: empty file (expected a header {','.join(required)})") from None
    missing = [c for c in required if c not in header]
    if missing:
        raise LogFormatError(f"{p}: missing column(s) {', '.join(missing)}; the header is {','.join(header)}")
    idx = {c: header.index(c) for c in header}
    data = {c: [] for c in header}
    for lineno, row in enumerate(reader, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) < len(header):
            raise LogFormatError(f"{p}:{lineno}: {len(row)} fields, the header has {len(header)}")
        for c in header:
            cell = row[idx[c]].strip()
            if c in text_columns:
                data[c].append(cell)
                continue
            if cell == "" and c in allow_empty_cells:
                data[c].append(math.nan)
                continue
            if cell.lower() in ("true", "false"):
                data[c].append(1.0 if cell.lower() == "true" else 0.0)
                continue
            try:
                data[c].append(float(cell))
            except ValueError:
                raise LogFormatError(f"{p}:{lineno}: column {c!r} is not a number: {cell!r}") from None
    cols = {c: np.asarray(v, dtype=object if c in text_columns else float) for c, v in data.items()}
    t = cols.get("t")
    if t is not None and t.size > 1 and np.any(np.diff(t) <= 0):
        k = int(np.nonzero(np.diff(t) <= 0)[0][0])
        raise LogFormatError(f"{p}: times must increase; line {k + 3} has t = {t[k + 1]} after {t[k]}")
    return TimeSeries(cols, str(p))


def write_csv_series(path, columns: dict, *, fmt: str = "%.9g") -> None:
    """Write equal-length columns to a CSV with a header (NaN becomes an empty cell)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    arrs = [np.asarray(columns[n]) for n in names]
    with open(p, "w", newline="") as fh:
        fh.write(",".join(names) + "\n")
        for row in zip(*arrs):
            fh.write(",".join(_cell(x, fmt) for x in row) + "\n")


def _cell(x, fmt):
    if isinstance(x, (bool, np.bool_)):
        return "true" if x else "false"
    x = float(x)
    return "" if not math.isfinite(x) else fmt % x


def read_gyro(path) -> TimeSeries:
    """A gyro log, ``t,yaw_rate`` (s, rad/s counter-clockwise positive)."""
    return read_csv_series(path, GYRO_COLUMNS)


def read_truth(path) -> TimeSeries:
    """A ground-truth log, ``t,u,v,yaw_rate,x,y,heading``."""
    return read_csv_series(path, TRUTH_COLUMNS)


def read_encoder(path) -> TimeSeries:
    """A wheel-encoder log, ``t,speed``."""
    return read_csv_series(path, ENCODER_COLUMNS)


def read_velocity(path) -> TimeSeries:
    """A tracker velocity log, ``t,u,v,sigma_u,sigma_v,valid`` and the columns after them (empty cells are NaN).

    The ``reason`` column is strings. A last line without its newline (the
    row a killed run was writing) is not read.
    """
    return read_csv_series(path, VELOCITY_COLUMNS,
                           allow_empty_cells=("u", "v", "sigma_u", "sigma_v") + VELOCITY_EXTRA_COLUMNS,
                           text_columns=VELOCITY_TEXT_COLUMNS, skip_unterminated_last_line=True)


def read_reference(path) -> TimeSeries:
    """A reference velocity log for a calibration, ``t,vx`` or ``t,vx,vy`` (s; m/s forward and leftward at the sensor).

    Raises
    ------
    LogFormatError
        For a file that cannot be read, a header without t and vx, fewer
        than two rows, a cell that is not a finite number, or times that do
        not increase (the file and line).
    """
    log = read_csv_series(path, ())
    if "t" not in log.names or "vx" not in log.names:
        raise LogFormatError(f"{path}: a reference needs the header t,vx or t,vx,vy (s, m/s); the header is "
                             f"{','.join(log.names) or '(empty)'}")
    if len(log) < 2:
        raise LogFormatError(f"{path}: fewer than two rows")
    for name in ("t", "vx", "vy"):
        if name in log.names:
            bad = ~np.isfinite(log[name])
            if bad.any():
                raise LogFormatError(f"{path}: row {int(np.nonzero(bad)[0][0]) + 1} of column {name} is not a finite "
                                     "number")
    return log


def read_tum(path) -> np.ndarray:
    """A TUM trajectory as an (n, 8) array ``t x y z qx qy qz qw`` (comment lines skipped).

    A last line without its newline (the line a killed run was writing) is not read.
    """
    p = Path(path)
    if not p.exists():
        raise LogFormatError(f"no such file: {str(p)!r}")
    rows = []
    with open(p) as fh:
        text = fh.read()
    text = _complete_lines(text)
    if text:
        for lineno, line in enumerate(text.splitlines(), start=1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = s.split()
            if len(parts) != 8:
                raise LogFormatError(f"{p}:{lineno}: a TUM line has 8 fields (t x y z qx qy qz qw), found {len(parts)}")
            try:
                rows.append([float(x) for x in parts])
            except ValueError:
                raise LogFormatError(f"{p}:{lineno}: not a number in {s!r}") from None
    return np.asarray(rows, dtype=float).reshape(-1, 8)


def _complete_lines(text: str) -> str:
    """``text`` without a last line that has no newline (the line a killed writer was in the middle of)."""
    return text if not text or text.endswith("\n") else text[:text.rfind("\n") + 1]


def yaw_quaternion(heading: float):
    """(qx, qy, qz, qw) of a rotation by ``heading`` about +z."""
    return 0.0, 0.0, math.sin(heading / 2), math.cos(heading / 2)


def tum_heading(tum: np.ndarray) -> np.ndarray:
    """The headings (rad) of a :func:`read_tum` trajectory's yaw quaternions: the inverse of :func:`yaw_quaternion`.

    Examples
    --------
    >>> import numpy as np
    >>> tum = np.array([[0.0, 0, 0, 0, *yaw_quaternion(0.5)]])
    >>> round(float(tum_heading(tum)[0]), 6)
    0.5
    """
    tum = np.asarray(tum, dtype=float)
    return 2.0 * np.arctan2(tum[:, 6], tum[:, 7])


class _LineWriter:
    """Write rows as they come, each handed to the operating system at once, so an interrupted run keeps every
    row it wrote.

    The file is unbuffered: a line is one ``write`` call of its whole bytes,
    which a killed process cannot leave in a buffer of its own (the
    operating system writes it out).
    """

    def __init__(self, path, header: str | None, *, overwrite: bool = False):
        p = Path(path)
        if p.exists() and not overwrite:
            raise FileExistsError(f"{str(p)!r} exists; pass overwrite=True (--overwrite) to replace it")
        p.parent.mkdir(parents=True, exist_ok=True)
        self.path = p
        self._fh = open(p, "wb", buffering=0)
        if header:
            self._write(header)

    def _write(self, line: str) -> None:
        data = (line + "\n").encode()
        while data:  # a regular file takes it all at once; a short write (a full disk's last bytes) goes on
            data = data[self._fh.write(data):]

    @property
    def closed(self) -> bool:
        """Whether the file is closed."""
        return self._fh.closed

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class VelocityWriter(_LineWriter):
    """``velocity.csv`` rows: t,u,v,sigma_u,sigma_v,valid,...,reason,nis and the pose's sigmas (see the module notes)."""

    def __init__(self, path, *, overwrite: bool = False):
        super().__init__(path, ",".join(VELOCITY_COLUMNS + VELOCITY_EXTRA_COLUMNS), overwrite=overwrite)

    def write(self, t, u, v, sigma_u, sigma_v, valid: bool, *, distance: float = math.nan,
              quality: float | None = None, reason: str | None = None, nis: float | None = None,
              pose_sigma=None) -> None:
        """One row; the slip angle is atan2(v, u) of a valid row, ``reason`` quoted as CSV quotes text.

        ``pose_sigma``: ``(sigma_x, sigma_y, cov_xy, sigma_heading)`` of the
        dead-reckoned pose, or None (empty cells).
        """
        nis_cell = "," + ("" if nis is None else _cell(nis, "%.4g"))
        if pose_sigma is None or any(p is None for p in pose_sigma):
            nis_cell += ",,,,"
        else:
            nis_cell += _POSE_CELLS % tuple(pose_sigma)
        if valid and quality is not None:
            numbers = (t, u, v, sigma_u, sigma_v, distance, quality)
            if all(type(x) is float and math.isfinite(x) for x in numbers):
                # a valid row of finite floats, as the cells below format it, in one formatting
                slip = math.degrees(math.atan2(v, u))
                line = _VALID_ROW % (t, u, v, sigma_u, sigma_v, slip, distance, quality)
                self._write(line + _text_cell(reason) + nis_cell)
                return
        cells = [_cell(t, "%.6f")]
        for x in (u, v, sigma_u, sigma_v):
            cells.append("" if (x is None or not valid) else _cell(x, "%.6g"))
        cells.append("true" if valid else "false")
        slip = math.degrees(math.atan2(v, u)) if valid and u is not None and v is not None else math.nan
        cells += [_cell(slip, "%.6g"), _cell(distance, "%.6f"), _cell(math.nan if quality is None else quality, "%.4g")]
        cells.append(_text_cell(reason))
        self._write(",".join(cells) + nis_cell)


_VALID_ROW = "%.6f,%.6g,%.6g,%.6g,%.6g,true,%.6g,%.6f,%.4g,"
_POSE_CELLS = ",%.4g,%.4g,%.4g,%.4g"


def _text_cell(text: str | None) -> str:
    """A CSV cell of text: quoted (inner quotes doubled) when it holds a comma, a quote or a line break."""
    if not text:
        return ""
    text = " ".join(str(text).splitlines())
    if any(ch in text for ch in ',"'):
        return '"' + text.replace('"', '""') + '"'
    return text


class TumWriter(_LineWriter):
    """``trajectory.tum`` lines: t x y z qx qy qz qw with z = 0 and a yaw quaternion."""

    def __init__(self, path, *, overwrite: bool = False):
        super().__init__(path, None, overwrite=overwrite)

    def write(self, t, x, y, heading) -> None:
        qx, qy, qz, qw = yaw_quaternion(heading)
        self._write(f"{t:.6f} {x:.6f} {y:.6f} 0.000000 {qx:.9f} {qy:.9f} {qz:.9f} {qw:.9f}")


class TrackLogWriter:
    """``velocity.csv`` and ``trajectory.tum`` of a tracked stream: a row of each per tracked frame.

    Parameters
    ----------
    velocity_path, trajectory_path : path
        The two files (:class:`VelocityWriter`, :class:`TumWriter`).
    overwrite : bool
        Replace existing files.

    Notes
    -----
    :meth:`write` takes a :class:`mmbvel.tracking.TrackedFrame` (any object
    with its ``row`` and ``timing``): the velocity row's reason is the row's
    own when it is not valid, else what was odd about its timing (frames
    dropped before it, a repeated stamp). The writer is also a callable of
    the step, an output of :func:`mmbvel.tracking.run_track`.
    """

    def __init__(self, velocity_path, trajectory_path, *, overwrite: bool = False):
        self.velocity = VelocityWriter(velocity_path, overwrite=overwrite)
        try:
            self.trajectory = TumWriter(trajectory_path, overwrite=overwrite)
        except BaseException:
            self.velocity.close()
            raise

    def write(self, step) -> None:
        """The velocity row and the pose of one tracked frame."""
        row = step.row
        reason = row.reason if not row.valid else (step.timing.describe() if step.timing is not None else None)
        self.velocity.write(row.t, row.u, row.v, row.sigma_u, row.sigma_v, row.valid, distance=row.distance,
                            quality=row.quality, reason=reason, nis=row.nis,
                            pose_sigma=(row.sigma_x, row.sigma_y, row.cov_xy, row.sigma_heading))
        self.trajectory.write(row.t, row.x, row.y, row.heading)

    __call__ = write

    def close(self) -> None:
        """Close both files."""
        self.velocity.close()
        self.trajectory.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
