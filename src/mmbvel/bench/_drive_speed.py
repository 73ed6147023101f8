"""``mmbvel bench speed`` on a rendered drive's frames: cam turns and fast, flat V's.

The bench's own frames (:func:`~mmbvel.bench.speed.make_frames`) are an
ideal stroke at twice vc. A sensor as built has a cam's rounded turns and
meets speeds several times its vc, where the V is flat and its ridges lie
close together; this part times the estimator on such a drive, in the
ways a user meets it: one Estimator over the frames in order (a stream), a
frame with no history (``Estimator.reset()`` before each), the one-shot
:func:`mmbvel.estimate`, and the paper's ``combined`` method, each against
``cv2.phaseCorrelate`` of the drive's frame pairs timed in the same
interleaved blocks.
"""

from __future__ import annotations

import numpy as np

from ..estimator import DEFAULT_METHOD, Estimator, estimate

__all__ = ["DRIVE", "drive_frames", "drive_latencies"]

#: the drive: u from 20 to 35 m/s against vc = 10 m/s, a locked cam of turn share 0.1, noise 3, 256 x 192
DRIVE = dict(vc=10.0, u=(20.0, 35.0), turn_share=0.1, noise=3.0, texture="polyhaven_asphalt_pit_lane", fps=30.0)


def drive_frames(n: int = 48, shape=(192, 256), *, seed: int = 2017) -> list:
    """``n`` frames (30 frames/s) of a drive speeding up from 20 to 35 m/s with a gentle weave, as :data:`DRIVE` says.

    Rendered by :class:`~mmbvel.sim.DriveSimulator` (a cam's turns, the
    speed's change during each exposure), 8-bit.
    """
    from ..sim import DriveSimulator, SensorConfig, load_texture, motion_from_columns

    d = DRIVE
    t = np.arange(0.0, n / d["fps"] + 0.5, 0.01)
    span = t[-1]
    u0, u1 = d["u"]
    motion = motion_from_columns({"t": t, "u": u0 + (u1 - u0) * t / span, "v": 0.3 * np.sin(2 * np.pi * t / 1.5),
                                  "yaw_rate": 0.02 * np.sin(2 * np.pi * t / 2.0)}, source="bench speed drive")
    sensor = SensorConfig(vc=d["vc"], speed_unit="m/s", shape=tuple(shape), profile="cam",
                          turn_fraction=d["turn_share"], noise_sigma=d["noise"]).with_half_stroke(40.0 * shape[1] / 256)
    sim = DriveSimulator(motion, load_texture(d["texture"], seed=seed), sensor, fps=d["fps"], seed=seed)
    return [f.frame for f in sim.frames(0, n)]


def drive_latencies(frames, repeats: int) -> dict:
    """The drive's timings: the references and the four ways of estimating, with their ratios.

    Parameters
    ----------
    frames : list of ndarray
        From :func:`drive_frames`.
    repeats : int
        Timed calls per function (in blocks of the drive's frames, as
        :func:`~mmbvel.bench.speed.time_interleaved` times them).

    Returns
    -------
    dict
        ``references`` (name -> stats) and ``methods`` (name -> stats with
        ``x_phaseCorrelate``, the ratio of means; for the one-shot call
        also ``x_no_history``, the median of its frames' ratios to the same
        frames with no history).
    """
    from .speed import _reference_fns as reference_fns
    from .speed import _stats as stats
    from .speed import time_interleaved

    vc = DRIVE["vc"]
    fns = reference_fns(frames)
    ref_names = list(fns)
    stream = Estimator(vc, DEFAULT_METHOD, speed_unit="m/s")
    alone = Estimator(vc, DEFAULT_METHOD, speed_unit="m/s")
    combined = Estimator(vc, "combined", speed_unit="m/s")
    names = {
        "stream": f"{DEFAULT_METHOD}, one Estimator over the frames in order",
        "alone": f"{DEFAULT_METHOD}, a frame with no history (reset before each)",
        "one-shot": "mmbvel.estimate(frame, vc), the one-shot function",
        "combined": "combined (the paper's best), in order",
    }
    fns[names["stream"]] = lambda i: stream.estimate(frames[i])
    fns[names["alone"]] = lambda i: (alone.reset(), alone.estimate(frames[i]))
    fns[names["one-shot"]] = lambda i: estimate(frames[i], vc, speed_unit="m/s")
    fns[names["combined"]] = lambda i: combined.estimate(frames[i])
    # blocks of the drive's length: the stream sees its frames in order, as a camera gives them
    times = time_interleaved(fns, frames, repeats=repeats, block=len(frames), warmup=len(frames))
    refs = {k: stats(times[k]) for k in ref_names}
    pc = refs["phaseCorrelate (frame pair)"]["median_ms"]
    out = {}
    for key, name in names.items():
        st = stats(times[name])
        # the mean's ratio: on a stream the frames that take the full path are the cost
        st["x_phaseCorrelate"] = st["mean_ms"] / refs["phaseCorrelate (frame pair)"]["mean_ms"]
        out[name] = st
    # the one-shot call against a frame with no history: the same frames in the same order, the same work but
    # the set-up; the median of the frames' paired ratios (a slow spell of a shared machine hits one call, not both)
    pairs = times[names["one-shot"]] / times[names["alone"]]
    out[names["one-shot"]]["x_no_history"] = float(np.median(pairs))
    return {"references": refs, "methods": out, "keys": names, "phase_median_ms": pc,
            "frames": len(frames), "drive": dict(DRIVE)}


def drive_checks(rep: dict) -> list:
    """``(text, ok)`` of the drive's targets."""
    d = rep["methods"]
    k = rep["keys"]
    x = {key: d[name]["x_phaseCorrelate"] for key, name in k.items()}
    return [
        (f"drive: {DEFAULT_METHOD} on a stream {x['stream']:.2f} x phaseCorrelate <= 1.5 x", x["stream"] <= 1.5),
        (f"drive: a frame with no history {x['alone']:.2f} x phaseCorrelate <= 3 x", x["alone"] <= 3.0),
        (f"drive: mmbvel.estimate() {d[k['one-shot']]['x_no_history']:.2f} x a frame with no history <= 1.15 x",
         d[k["one-shot"]]["x_no_history"] <= 1.15),
        (f"drive: combined {x['combined']:.2f} x phaseCorrelate <= 0.8 x", x["combined"] <= 0.8),
    ]


def format_drive(rep: dict) -> list:
    """The drive's table, as lines."""
    d = rep["drive"]
    lines = [f"a rendered drive ({rep['frames']} frames, u {d['u'][0]:g}-{d['u'][1]:g} m/s against vc = {d['vc']:g} "
             f"m/s, a cam of turn share {d['turn_share']:g}, noise {d['noise']:g}, {d['texture']}); ratios of means:",
             f"{'':<62} {'mean ms':>8} {'p99 ms':>8} {'x phaseCorr':>11}"]
    for name, s in rep["references"].items():
        lines.append(f"{name:<62} {s['mean_ms']:>8.3f} {s['p99_ms']:>8.3f}")
    for name, s in rep["methods"].items():
        lines.append(f"{name:<62} {s['mean_ms']:>8.3f} {s['p99_ms']:>8.3f} {s['x_phaseCorrelate']:>11.2f}")
    return lines
