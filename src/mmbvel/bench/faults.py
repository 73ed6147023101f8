"""Faults benchmark: the faults a real camera and gyro have, injected into a rendered drive.

One drive (10 s at 30 fps, 256 x 192, a weave at 8-17 m/s on a bundled road
photo) is rendered once. Each fault class is injected into a copy of its
frame stream or its gyro log, and the stream runs through
:func:`mmbvel.tracking.track_frames` with a fresh :class:`~mmbvel.tracking.Tracker`,
the gyro prepared as ``mmbvel track`` prepares it (:func:`~mmbvel.tracking.clean_gyro`,
then :class:`~mmbvel.tracking.GyroInterpolator`). The truncated video is a
real file: the drive written losslessly (FFV1) and cut at 60 % of its
bytes, read back through :func:`mmbvel.io.open_source`.

Scored per class against the truth: the rows kept, the faults flagged
(rows not valid, timing faults, frames on a bridged gyro gap), the frames
wrong but valid (|u error| over 5 % of u, or over 1 km/h below 20 km/h;
the target is 0), the mean |u error| of the valid rows and the largest
position error of the dead-reckoned path.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..estimator import Estimator
from ..sim import DriveSimulator, SensorConfig, load_texture, motion_from_columns
from ..tracking import Tracker, clean_gyro, track_frames

__all__ = ["FAULT_CLASSES", "FaultResult", "format_faults", "render_drive", "run_faults"]

FAULT_CLASSES = ("none", "repeated frames", "truncated video", "dropped frames", "repeated timestamps",
                 "exposure x2", "exposure x0.5", "dark frames", "saturated frames", "lens covered 20 %",
                 "lens static 20 %", "gyro stop", "gyro NaN", "gyro spikes")
VC = 25.0 / 3.6  # m/s
FPS = 30.0
TEXTURE = "polyhaven_asphalt_floor"


@dataclass(frozen=True)
class FaultResult:
    """One fault class's score.

    Attributes
    ----------
    name : str
    frames : int
        Frames of the drive.
    injected : int
        Frames (or gyro samples) the fault touched.
    rows : int
        Rows the tracker wrote.
    flagged : int
        Rows flagged: not valid, a timing fault, or on a bridged gyro gap.
    valid : int
    wrong_valid : int
        Valid rows whose u is off by more than 5 % (1 km/h below 20 km/h).
    mean_u_pct : float
        Mean |u error| of the valid rows, % of the true u.
    path_error : float
        Largest distance between the dead-reckoned and the true path, m.
    distance : float
        The drive's true length, m.
    """

    name: str
    frames: int
    injected: int
    rows: int
    flagged: int
    valid: int
    wrong_valid: int
    mean_u_pct: float
    path_error: float
    distance: float


def drive_motion(duration: float):
    """A weave at 8-17 m/s: u 12.5 + 4.5 sin(2 pi t / 8), yaw rate 0.12 sin(2 pi t / 5), a little side-slip."""
    t = np.arange(0.0, duration + 0.01, 0.01)
    u = 12.5 + 4.5 * np.sin(2 * np.pi * t / 8.0)
    w = 0.12 * np.sin(2 * np.pi * t / 5.0)
    return motion_from_columns({"t": t, "u": u, "v": -0.02 * u * w, "yaw_rate": w}, source="faults drive")


def render_drive(duration: float = 10.0, *, seed: int = 2017) -> dict:
    """The drive's frames (uint8, 192 x 256), times, truth and a 100 Hz gyro log (noise, no bias)."""
    sensor = SensorConfig(vc=VC, speed_unit="m/s", noise_sigma=2.0).with_half_stroke(40)
    sim = DriveSimulator(drive_motion(duration), load_texture(TEXTURE), sensor, fps=FPS, seed=seed)
    frames = [f.frame for f in sim.frames()]
    return {"frames": frames, "t": np.asarray(sim.times, dtype=float), "truth": sim.truth(),
            "gyro": sim.gyro(bias=0.0), "distance": sim.distance}


def _window(n: int, length: int) -> range:
    """The frames a fault touches: ``length`` frames from 40 % of the drive."""
    k0 = int(0.4 * n)
    return range(k0, min(n, k0 + length))


def _scaled(frame, gain: float, offset: float = 0.0):
    return np.clip(np.rint(frame.astype(np.float32) * gain + offset), 0, 255).astype(np.uint8)


def _disk(shape, share: float):
    h, w = shape
    yy, xx = np.mgrid[:h, :w]
    r = math.sqrt(share * h * w / math.pi)
    return (xx - 0.3 * w) ** 2 + (yy - 0.35 * h) ** 2 < r * r


def _frame_fault(name: str, frames, window):
    """The stream (index, t, frame, error) with a frame-level fault in ``window``; the frames touched."""
    n = len(frames)
    ts = np.arange(n) / FPS
    out = [(k, float(ts[k]), frames[k], None) for k in range(n)]
    touched = 0 if name == "none" else len(window)
    if name == "repeated frames":
        for k in window:
            out[k] = (k, float(ts[k]), frames[window[0] - 1], None)
    elif name == "dropped frames":
        drop = set()
        for j, size in enumerate((1, 2, 5)):
            start = window[0] + j * max(len(window) // 3, size + 1)
            drop |= set(range(start, min(n - 1, start + size)))
        out = [item for item in out if item[0] not in drop]
        touched = len(drop)
    elif name == "repeated timestamps":
        stamps = list(window)[1::6]
        for k in stamps:
            out[k] = (k, float(ts[k - 1]), frames[k], None)
        touched = len(stamps)
    elif name != "none":
        disk = _disk(frames[0].shape, 0.2)
        for k in window:
            f = frames[k]
            if name == "exposure x2":
                f = _scaled(f, 2.0)
            elif name == "exposure x0.5":
                f = _scaled(f, 0.5)
            elif name == "dark frames":
                f = _scaled(f, 0.04)
            elif name == "saturated frames":
                f = _scaled(f, 4.0, -250.0)
            elif name == "lens covered 20 %":
                f = f.copy()
                f[disk] = 20
            elif name == "lens static 20 %":
                f = f.copy()
                f[disk] = frames[window[0]][disk]
            out[k] = (k, float(ts[k]), f, None)
    return out, touched


def _truncated_video(frames, workdir: Path):
    """The drive as a lossless video cut at 60 % of its bytes, opened as ``mmbvel track`` opens it."""
    import cv2

    from ..io import open_source

    h, w = frames[0].shape
    path = workdir / "drive.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), FPS, (w, h), isColor=False)
    if not writer.isOpened():
        raise RuntimeError("this OpenCV cannot write a lossless FFV1 video for the truncated-video case")
    for f in frames:
        writer.write(f)
    writer.release()
    data = path.read_bytes()
    cut = workdir / "drive-truncated.avi"
    cut.write_bytes(data[: int(0.6 * len(data))])
    source = open_source(str(cut))
    items = list(source)
    # the video's clock is its own; the drive's is k / FPS: the same times within a microsecond
    return [(k, k / FPS, f, e) for k, _, f, e in items], sum(f is None for _, _, f, _ in items)


def _gyro_fault(name: str, gyro: dict, duration: float):
    """The gyro log with a fault; the samples touched."""
    t = np.asarray(gyro["t"], dtype=float).copy()
    r = np.asarray(gyro["yaw_rate"], dtype=float).copy()
    if name == "gyro stop":
        keep = t <= 0.5 * duration
        return t[keep], r[keep], int((~keep).sum())
    if name == "gyro NaN":
        bad = (t >= 0.4 * duration) & (t < 0.4 * duration + 0.5)
        r[bad] = np.nan
        return t, r, int(bad.sum())
    if name == "gyro spikes":
        idx = np.linspace(0.2 * t.size, 0.8 * t.size, 6).astype(int)
        r[idx] = [8.0, -8.0, 1.5, -1.5, 9.0, 1.2]
        return t, r, idx.size
    return t, r, 0


def _gyro_interpolator(t, r):
    """The gyro as ``mmbvel track`` prepares it: faulty samples dropped, the rest interpolated, the drops flagged."""
    return clean_gyro(t, r).interpolator()


def _score(name, out, drive, injected) -> FaultResult:
    """Score a class's tracked frames against the truth."""
    truth = drive["truth"]
    n = len(drive["frames"])
    u_true = np.asarray(truth["u"])
    x0, y0, h0 = truth["x"][0], truth["y"][0], truth["heading"][0]
    c, s = math.cos(-h0), math.sin(-h0)
    tx = c * (truth["x"] - x0) - s * (truth["y"] - y0)
    ty = s * (truth["x"] - x0) + c * (truth["y"] - y0)
    t_truth = np.asarray(drive["t"])
    errs, wrong, flagged, path = [], 0, 0, 0.0
    for f in out:
        row, k = f.row, f.index  # the frame's content is frame k's; its pose is at its time stamp
        flagged += (not row.valid) or f.timing is not None or f.gyro_gap is not None
        path = max(path, math.hypot(row.x - np.interp(row.t, t_truth, tx), row.y - np.interp(row.t, t_truth, ty)))
        if row.valid:
            err = abs(row.u - u_true[k])
            tol = 1.0 / 3.6 if u_true[k] < 20.0 / 3.6 else 0.05 * u_true[k]
            wrong += err > tol
            errs.append(err / u_true[k])
    return FaultResult(name, n, injected, len(out), int(flagged), len(errs), int(wrong),
                       100.0 * float(np.mean(errs)) if errs else math.nan, path, float(drive["distance"]))


def run_faults(*, duration: float = 10.0, fault_seconds: float = 1.0, classes=FAULT_CLASSES, seed: int = 2017,
               progress=None) -> list[FaultResult]:
    """Render the drive, inject each fault class, track it and score it.

    Parameters
    ----------
    duration : float
        The drive's length, s.
    fault_seconds : float
        How long a frame fault lasts (repeated frames, exposure, dark,
        saturated, lens), s.
    classes : sequence of str
        Fault classes from :data:`FAULT_CLASSES`.
    seed : int
        Seeds the drive's texture placement and noise.
    progress : callable, optional
        Wraps the iteration over the classes (a progress bar).

    Returns
    -------
    list of FaultResult
    """
    unknown = [c for c in classes if c not in FAULT_CLASSES]
    if unknown:
        raise ValueError(f"unknown fault class(es) {', '.join(unknown)}; choose from {', '.join(FAULT_CLASSES)}")
    drive = render_drive(duration, seed=seed)
    frames = drive["frames"]
    window = _window(len(frames), max(1, int(round(fault_seconds * FPS))))
    results = []
    with tempfile.TemporaryDirectory(prefix="mmbvel-bench-faults-") as work:
        for name in (progress or (lambda it: it))(list(classes)):
            t_g, r_g, injected = _gyro_fault(name, drive["gyro"], duration)
            if name == "truncated video":
                stream, injected = _truncated_video(frames, Path(work))
            elif not name.startswith("gyro"):
                stream, injected = _frame_fault(name, frames, window)
            else:
                stream = [(k, k / FPS, f, None) for k, f in enumerate(frames)]
            tracker = Tracker(Estimator(VC, speed_unit="m/s", frame_interval=1.0 / FPS))
            out = list(track_frames(tracker, stream, gyro=_gyro_interpolator(t_g, r_g)))
            results.append(_score(name, out, drive, injected))
    return results


def format_faults(results) -> str:
    """The benchmark's table: one line per fault class."""
    head = (f"{'fault':22s} {'injected':>8s} {'rows':>9s} {'flagged':>7s} {'valid':>5s} {'wrong+valid':>11s} "
            f"{'mean|u err| %':>13s} {'path err m':>10s}")
    lines = [head, "-" * len(head)]
    for r in results:
        lines.append(f"{r.name:22s} {r.injected:8d} {r.rows:4d}/{r.frames:<4d} {r.flagged:7d} {r.valid:5d} "
                     f"{r.wrong_valid:11d} {r.mean_u_pct:13.3f} {r.path_error:10.3f}")
    if results:
        worst = max(r.wrong_valid for r in results)
        lines.append(f"wrong but valid: {worst} at worst (target 0); path errors over a {results[0].distance:.1f} m "
                     "drive; injected = frames (gyro: samples) the fault touched")
    return "\n".join(lines)
