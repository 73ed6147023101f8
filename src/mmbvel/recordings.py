"""Many recordings under one folder: finding them, and one summary row from what ``mmbvel track`` wrote for each.

A recording is a sub-folder ROOT/NAME/ holding one input, which is

- ``frames/``, a folder of frames;
- a video file (by its suffix, :data:`VIDEO_SUFFIXES`);
- a ROS 2 bag: a directory with metadata.yaml, or a .mcap / .db3 file (or
  NAME/ itself holds metadata.yaml);

with, beside it, an optional ``gyro.csv`` (the yaw rate), ``sensor.toml``
(the sensor file) and ``truth.csv`` (a ground truth to score against).
:func:`find_recordings` lists them (:func:`recording_at` reads one);
:func:`summarize_track` reads a track
output back and scores it with :mod:`mmbvel.evaluation`, the figures
``mmbvel evaluate`` prints for the MMB track; :func:`write_summary` writes
the rows as CSV. Nothing here runs the tracker.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

__all__ = ["SUMMARY_COLUMNS", "VIDEO_SUFFIXES", "Recording", "find_recordings", "recording_at", "summarize_track",
           "write_summary"]

#: file name endings taken as a recording's video (case-insensitive)
VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".m4v", ".webm", ".mpg", ".mpeg", ".wmv", ".ts", ".mts", ".nut")

#: the columns of summary.csv, in order
SUMMARY_COLUMNS = ("name", "input", "status", "message", "frames", "valid_share", "distance_m", "mean_speed",
                   "speed_unit", "u_error_mps", "u_error_percent", "v_error_mps", "path_error_mean_m",
                   "path_error_max_m", "path_error_max_percent", "seconds", "cpu_seconds")


@dataclass(frozen=True)
class Recording:
    """One recording under a batch's root folder.

    Attributes
    ----------
    name : str
        The sub-folder's name; its output goes to OUT/NAME/.
    folder : Path
        The sub-folder.
    input : Path or None
        The frames folder, video or bag; None when the sub-folder holds more
        than one (``error`` says which).
    kind : str
        ``"folder"``, ``"video"`` or ``"rosbag"`` (``""`` without an input).
    gyro, sensor, truth : Path or None
        gyro.csv, sensor.toml and truth.csv beside the input, when present.
    size : int
        Bytes of the input: a guess at its work, to start the largest first
        (0 when not measured: :func:`recording_at` with ``measure=False``).
    error : str or None
        Why the recording cannot be run.
    """

    name: str
    folder: Path
    input: Path | None
    kind: str = ""
    gyro: Path | None = None
    sensor: Path | None = None
    truth: Path | None = None
    size: int = 0
    error: str | None = None


def _natural_key(name: str):
    return [int(p) if p.isdigit() else p.lower() for p in re.split(r"(\d+)", name)]


def _inputs(folder: Path) -> list[tuple[Path, str]]:
    """The inputs a sub-folder holds, as (path, kind)."""
    from .io import is_rosbag

    if (folder / "metadata.yaml").is_file():
        return [(folder, "rosbag")]
    found = []
    for p in sorted(folder.iterdir(), key=lambda q: _natural_key(q.name)):
        if p.name.startswith("."):
            continue
        if p.name == "frames" and p.is_dir():
            found.append((p, "folder"))
        elif is_rosbag(p):
            found.append((p, "rosbag"))
        elif p.is_file() and p.suffix.lower() in VIDEO_SUFFIXES:
            found.append((p, "video"))
    return found


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def find_recordings(root, *, exclude=()) -> tuple[list[Recording], list[str]]:
    """The recordings in the sub-folders of ``root``, sorted by name (numbers compared as numbers).

    Parameters
    ----------
    root : str or Path
        The folder whose sub-folders are the recordings.
    exclude : sequence of paths, optional
        Sub-folders to pass over (a batch's output folder inside ``root``).

    Returns
    -------
    recordings : list of Recording
        A sub-folder holding more than one input comes with ``input=None``
        and its ``error`` set, so that it is reported, not dropped.
    skipped : list of str
        The names of the sub-folders that hold no input (hidden ones are not
        looked at).

    Raises
    ------
    NotADirectoryError
        ``root`` is not a folder.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     (Path(d) / "drive_2" / "frames").mkdir(parents=True)
    ...     (Path(d) / "drive_10" / "frames").mkdir(parents=True)
    ...     (Path(d) / "notes").mkdir()
    ...     recs, skipped = find_recordings(d)
    >>> [r.name for r in recs], [r.kind for r in recs], skipped
    (['drive_2', 'drive_10'], ['folder', 'folder'], ['notes'])
    """
    root = Path(root)
    if not root.is_dir():
        raise NotADirectoryError(f"{str(root)!r} is not a folder")
    excluded = {Path(p).resolve() for p in exclude}
    recordings, skipped = [], []
    for folder in sorted(root.iterdir(), key=lambda q: _natural_key(q.name)):
        if not folder.is_dir() or folder.name.startswith(".") or folder.resolve() in excluded:
            continue
        recording = recording_at(folder)
        if recording is None:
            skipped.append(folder.name)
        else:
            recordings.append(recording)
    return recordings, skipped


def recording_at(folder, *, measure: bool = True) -> Recording | None:
    """The recording ``folder`` holds (as :func:`find_recordings` reads each sub-folder), or None when it holds no input.

    A folder holding more than one input comes with ``input=None`` and its
    ``error`` set. ``measure``: sum the input's bytes into ``size`` (a
    frames folder's every file is looked at); without it ``size`` is 0.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     (Path(d) / "frames").mkdir()
    ...     (Path(d) / "gyro.csv").touch()
    ...     r = recording_at(d)
    ...     print(r.input.name, r.kind, r.gyro.name, r.sensor)
    frames folder gyro.csv None
    """
    folder = Path(folder)
    inputs = _inputs(folder)
    if not inputs:
        return None
    beside = {name: (folder / name if (folder / name).is_file() else None)
              for name in ("gyro.csv", "sensor.toml", "truth.csv")}
    common = dict(gyro=beside["gyro.csv"], sensor=beside["sensor.toml"], truth=beside["truth.csv"])
    if len(inputs) > 1:
        names = ", ".join(p.name + ("/" if p.is_dir() else "") for p, _ in inputs)
        return Recording(folder.name, folder, None, **common,
                         error=f"{folder} holds more than one input ({names}); keep one")
    path, kind = inputs[0]
    return Recording(folder.name, folder, path, kind, **common, size=_size(path) if measure else 0)


def summarize_track(out_dir, *, speed_unit: str = "m/s", truth=None, min_distance: float = 10.0) -> dict:
    """One summary row of a track output: frames, valid share, distance, mean speed, and the errors against a truth.

    Parameters
    ----------
    out_dir : str or Path
        The folder ``mmbvel track`` wrote velocity.csv and trajectory.tum to.
    speed_unit : str
        The unit of velocity.csv (the run's vc); ``mean_speed`` is in it.
    truth : str or Path, optional
        A truth.csv (``t,u,v,yaw_rate,x,y,heading``); with it the row holds
        the figures ``mmbvel evaluate`` prints for the track: the mean
        |u error| (m/s and % of u) and |v error| (m/s) per valid frame, and
        the path's mean and largest position error (m) and the largest as %
        of the distance so far after ``min_distance`` metres, the
        trajectory moved so that its first pose is the truth's.
    min_distance : float
        As ``mmbvel evaluate --min-distance``.

    Returns
    -------
    dict
        The keys of :data:`SUMMARY_COLUMNS` from ``frames`` on (the times
        aside); an error figure is None without a truth.

    Raises
    ------
    mmbvel.io.LogFormatError
        A file that cannot be read.
    """
    import numpy as np

    from .evaluation import align_start, position_errors, velocity_errors
    from .io import read_truth, read_tum, read_velocity, tum_heading
    from .units import SPEED_UNITS

    out_dir = Path(out_dir)
    vel = read_velocity(out_dir / "velocity.csv")
    mps = SPEED_UNITS[speed_unit]
    n = len(vel)
    valid = np.asarray(vel["valid"]) != 0
    t = np.asarray(vel["t"], dtype=float)
    dist = np.asarray(vel["distance_m"], dtype=float) if "distance_m" in vel.columns else np.full(n, math.nan)
    dist = dist[np.isfinite(dist)]
    distance = float(dist[-1]) if dist.size else math.nan
    duration = float(t[-1] - t[0]) if n > 1 else 0.0
    row = {"frames": n, "valid_share": float(valid.mean()) if n else math.nan, "distance_m": distance,
           "mean_speed": distance / duration / mps if duration > 0 else math.nan, "speed_unit": speed_unit,
           "u_error_mps": None, "u_error_percent": None, "v_error_mps": None, "path_error_mean_m": None,
           "path_error_max_m": None, "path_error_max_percent": None}
    if truth is None:
        return row
    truth = read_truth(truth)
    errors = velocity_errors(t, vel["u"] * mps, vel["v"] * mps, vel["valid"], truth)
    tum = read_tum(out_dir / "trajectory.tum")
    x, y, _ = align_start(tum[:, 0], tum[:, 1], tum[:, 2], tum_heading(tum), truth)
    path = position_errors(tum[:, 0], x, y, truth, min_distance=min_distance)
    row.update(u_error_mps=errors["u"]["mean_abs"], u_error_percent=errors["u"]["mean_percent"],
               v_error_mps=errors["v"]["mean_abs"], path_error_mean_m=path["mean"], path_error_max_m=path["max"],
               path_error_max_percent=path["max_percent"])
    return row


def _cell(x) -> str:
    if x is None:
        return ""
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, float):
        return f"{x:.6g}" if math.isfinite(x) else ""
    return str(x)


def write_summary(path, rows) -> None:
    """Write summary rows (dicts with the keys of :data:`SUMMARY_COLUMNS`) as CSV; a missing key is an empty cell.

    Numbers keep 6 significant digits; None and NaN are empty cells.

    Examples
    --------
    >>> import io, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     write_summary(Path(d) / "s.csv", [{"name": "a", "status": "ok", "frames": 60, "valid_share": 0.95}])
    ...     print((Path(d) / "s.csv").read_text().splitlines()[1])
    a,,ok,,60,0.95,,,,,,,,,,,
    """
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(SUMMARY_COLUMNS)
        for row in rows:
            w.writerow([_cell(row.get(c)) for c in SUMMARY_COLUMNS])
