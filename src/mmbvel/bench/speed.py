"""Speed benchmark: per-frame latency of every method against references measured in the same run.

References: one ``cv2.phaseCorrelate`` of consecutive frames (what a ground
optical-flow sensor does per frame pair) and one bare real 2-D FFT of a frame
(the floor for any spectral method). Everything runs single-threaded.
"""

from __future__ import annotations

import gc
import math
import os
import platform
import threading
import time
import tracemalloc

import numpy as np

from ..estimator import DEFAULT_METHOD, METHODS, Estimator
from ._drive_speed import drive_checks, drive_frames, drive_latencies, format_drive
from ..sim import MotionState, SensorConfig, load_texture, render_frame

__all__ = ["single_thread", "make_frames", "time_calls", "time_interleaved", "run_speed", "format_speed", "machine_info"]

SIZES = ((128, 96), (256, 192), (512, 384), (1024, 768))


def single_thread() -> None:
    """Pin OpenCV, the FFT and the BLAS to one thread (scipy.fft already uses workers=1 here).

    The BLAS through threadpoolctl: a threaded matrix product waits for a
    busy second core (on a shared 2-core machine the default method's frame
    took ten times as long). The estimator's own fit runs on one BLAS
    thread anyway (:mod:`mmbvel.estimator._threads`); this pins the rest of
    the benchmark's work too.
    """
    import cv2
    from threadpoolctl import threadpool_limits

    cv2.setNumThreads(1)
    threadpool_limits(1)


def make_frames(n: int = 16, shape=(192, 256), *, seed: int = 0, texture: str = "polyhaven_asphalt_02", u0: float = 50.0):
    """2n 8-bit frames of a gentle drive around u0 km/h (vc = 25 km/h, noise 2) that cycles smoothly.

    Speed rises by 0.25 km/h a frame (0.2 g at 30 frames/s) for n frames
    and falls back for n, so cycling through the list never jumps and the
    constrained methods time their normal path.
    """
    rng = np.random.default_rng(seed)
    tex = load_texture(texture)
    sensor = _frames_sensor(shape)
    frames = []
    steps = list(range(n)) + list(range(n - 1, -1, -1))
    for j, k in enumerate(steps):
        u = u0 + 0.25 * k
        frames.append(render_frame(tex, sensor, MotionState(u=u, v=2.0, origin=(j * 31.0, j * 7.0)), rng=rng))
    return frames


def _frames_sensor(shape=(192, 256)) -> SensorConfig:
    """The sensor :func:`make_frames` renders with (its exposure is what track's timing corrects for)."""
    return SensorConfig(vc=25.0, noise_sigma=2.0, shape=shape).with_half_stroke(40.0 * shape[1] / 256)


def time_calls(fn, frames, *, repeats: int, warmup: int = 20) -> np.ndarray:
    """Per-call wall time (seconds) of ``fn(frame_index)`` over ``repeats`` calls after a warm-up."""
    n = len(frames)
    for i in range(warmup):
        fn(i % n)
    out = np.empty(repeats)
    clock = time.perf_counter
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for i in range(repeats):
            t0 = clock()
            fn(i % n)
            out[i] = clock() - t0
    finally:
        if gc_was:
            gc.enable()
    return out


def _stats(t: np.ndarray) -> dict:
    return dict(
        median_ms=float(np.median(t) * 1e3),
        p99_ms=float(np.percentile(t, 99) * 1e3),
        mean_ms=float(t.mean() * 1e3),
        fps=float(1.0 / t.mean()),
    )


def time_interleaved(fns: dict, frames, *, repeats: int, block: int = 25, warmup: int = 20) -> dict:
    """Per-call times of several functions, measured in alternating blocks.

    A shared machine's speed drifts; alternating short blocks of each
    function makes the drift hit all of them alike, so their ratios hold.
    """
    n = len(frames)
    for fn in fns.values():
        for i in range(warmup):
            fn(i % n)
    out = {k: [] for k in fns}
    clock = time.perf_counter
    gc_was = gc.isenabled()
    gc.disable()
    try:
        i = 0
        while min(len(v) for v in out.values()) < repeats:
            for k, fn in fns.items():
                times = out[k]
                for _ in range(block):
                    t0 = clock()
                    fn(i % n)
                    times.append(clock() - t0)
                    i += 1
    finally:
        if gc_was:
            gc.enable()
    return {k: np.array(v[:repeats]) for k, v in out.items()}


def _reference_fns(frames):
    import cv2
    from scipy import fft as sfft

    h, w = frames[0].shape
    win = cv2.createHanningWindow((w, h), cv2.CV_32F)
    n = len(frames)

    def phase(i):
        a = frames[i].astype(np.float32)
        b = frames[(i + 1) % n].astype(np.float32)
        cv2.phaseCorrelate(a, b, win)

    def rfft(i):
        sfft.rfft2(frames[i].astype(np.float32), workers=1)

    return {"phaseCorrelate (frame pair)": phase, "rfft2 (one frame)": rfft}


def _rss_mb() -> float:
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError):
        import resource

        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def machine_info() -> dict:
    """The machine and library versions, for the report."""
    import cv2
    import scipy

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    from .. import __version__
    from ..estimator._model import compiled_kernel
    from ..io._png import fast_png

    return {
        "fit_kernel": "compiled" if compiled_kernel() else "numpy (the compiled kernel was not built)",
        "png_decoder": "mmbvel's (grey PNG)" if fast_png() else "OpenCV's (mmbvel's was not built)",
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "opencv": cv2.__version__,
        "mmbvel": __version__,
        "platform": platform.platform(),
    }


def run_speed(
    *,
    methods=METHODS,
    repeats: int = 2000,
    stream_frames: int = 100_000,
    sizes=SIZES,
    size_repeats: int = 300,
    progress=None,
) -> dict:
    """Measure latency, references, memory over a long stream and cost against frame size.

    Returns
    -------
    dict
        ``machine``, ``methods`` (latency stats and ratios), ``references``,
        ``memory`` (RSS before/after a stream of ``stream_frames`` frames and
        the tracemalloc peak of one frame), ``sizes`` (time per frame against
        frame size, and normalised by n log n).
    """
    single_thread()
    frames = make_frames()
    report = {"machine": machine_info(), "frame_shape": list(frames[0].shape), "repeats": repeats}
    report["references"], report["methods"] = _latencies(frames, methods, repeats)
    if DEFAULT_METHOD in methods and "combined" in methods:
        drive = drive_frames()
        report["drive"] = drive_latencies(drive, max(4 * len(drive), repeats // 8))
    report["memory"] = _memory(frames, stream_frames, progress)
    report["sizes"] = _size_costs(sizes, size_repeats)
    report["track"] = _track_costs(frames)
    report["outputs"] = _output_costs(frames)
    report["serve"] = _serve_costs(frames)
    return report


def _track_costs(frames, *, n: int = 150, blocks: int = 7) -> dict:
    """``mmbvel track``'s loop on a folder of PNG frames against the bare estimator on the same frames decoded.

    The bare estimator is :func:`_track_estimator`'s (the one track builds
    with its defaults: the default method, the stream's frame interval,
    the cam's turn share learnt from the frames) calling ``estimate`` on
    each of the folder's frames, decoded beforehand and held in memory, in
    order. Track's loop is :func:`_track_loop`: the estimator in a process
    of its own where the machine has two cores
    (:class:`~mmbvel.tracking.EstimatorProcess`, as track runs it) and the
    folder decoded in the main thread, the fault checks, the exposure
    correction, the filter, a 100 Hz gyro log, velocity.csv and
    trajectory.tum; and the same loop all in one process
    (``one_process``: the estimator in the main thread, the folder decoded
    ahead in a thread, as track runs it on one core). All start fresh for
    each block, in interleaved triples of blocks; each ratio (over bare) is
    the median of the triples'. ``start_s`` is the median time the
    estimator's process took to start (once a run, left out of the loop's
    time, as the files' opening); ``main_ms`` the main thread's CPU time a
    frame of track's loop.
    """
    import tempfile
    from pathlib import Path

    from ..io import read_frame

    rates = {"bare": [], "track": [], "one process": []}
    cpu, starts = [], []
    with tempfile.TemporaryDirectory(prefix="mmbvel-speed-") as tmp:
        folder = _png_folder(Path(tmp) / "frames", frames, n)
        decoded = [read_frame(p) for p in sorted(folder.iterdir())]
        for b in range(3 * blocks):
            if b % 3 == 0:
                estimator = _track_estimator()
                t0 = time.perf_counter()
                for frame in decoded:
                    estimator.estimate(frame)
                rates["bare"].append(n / (time.perf_counter() - t0))
            elif b % 3 == 1:
                rates["track"].append(n / _track_loop(folder, Path(tmp) / f"out{b}", cpu=cpu, starts=starts))
            else:
                rates["one process"].append(n / _track_loop(folder, Path(tmp) / f"out{b}", parallel=False))
    out = _pair_rates(rates, "track", n)
    out["one_process_ratios"] = [float(r) for r in np.divide(rates["one process"], rates["bare"])]
    out["one_process_ratio"] = float(np.median(out["one_process_ratios"]))
    out["parallel"] = bool(starts)
    out["start_s"] = float(np.median(starts)) if starts else None
    out["main_ms"] = 1e3 * float(np.median(cpu)) / n
    return out


def _output_costs(frames, *, n: int = 150, blocks: int = 7) -> dict | None:
    """``mmbvel track``'s loop on a folder of PNG frames, bare and with a ROS 2 bag and a CAN log written beside it.

    The loop is track's (:func:`_track_loop`: the estimator in a process of
    its own where the machine has two cores), the Tracker (filter on),
    velocity.csv and trajectory.tum, in interleaved pairs of blocks, the ratio the median of the pairs'; the writers' opening and
    closing (a fixed cost a run) are left out.
    None when rosbags or the CAN libraries are not installed.
    """
    import tempfile
    from pathlib import Path

    try:
        from ..io import CanEncoder, CanLogWriter, RosbagWriter
        CanEncoder()
        import rosbags  # noqa: F401
    except ImportError:
        return None
    rates = {"bare": [], "with --rosbag-out and --can-log": []}
    with tempfile.TemporaryDirectory(prefix="mmbvel-speed-") as tmp:
        folder = _png_folder(Path(tmp) / "frames", frames, n)
        for b in range(2 * blocks):
            outputs = b % 2 == 1
            out = Path(tmp) / f"out{b}"
            extra = [RosbagWriter(out / "bag"), CanLogWriter(out / "can.blf", CanEncoder())] if outputs else []
            elapsed = _track_loop(folder, out, extra=extra)
            rates["with --rosbag-out and --can-log" if outputs else "bare"].append(n / elapsed)
    return _pair_rates(rates, "with --rosbag-out and --can-log", n)


def _serve_costs(frames, *, n: int = 150, blocks: int = 7) -> dict:
    """``mmbvel track``'s loop bare and with ``--serve`` and one viewer reading the event stream.

    As :func:`_output_costs`: interleaved pairs of blocks, the ratio the
    median of the pairs'. The viewer is a thread of this process reading
    the server-sent events as a browser does (the rows five times a second,
    the frame and its spectrum three times a second); starting the server
    and connecting the viewer (once a run) are left out of the time.
    """
    import tempfile
    import urllib.request
    from pathlib import Path

    from ..live import LiveServer, LiveState

    def read(stream):
        try:
            while stream.readline():
                pass
        except OSError:
            pass

    rates = {"bare": [], "with --serve and a viewer": []}
    with tempfile.TemporaryDirectory(prefix="mmbvel-speed-") as tmp:
        folder = _png_folder(Path(tmp) / "frames", frames, n)
        for b in range(2 * blocks):
            out = Path(tmp) / f"out{b}"
            if b % 2 == 0:
                rates["bare"].append(n / _track_loop(folder, out))
                continue
            state = LiveState()
            with LiveServer(state, port=0) as server:
                stream = urllib.request.urlopen(server.url + "api/events", timeout=30)
                viewer = threading.Thread(target=read, args=(stream,), daemon=True)
                viewer.start()
                while server.viewers < 1:
                    time.sleep(0.01)
                rates["with --serve and a viewer"].append(n / _track_loop(folder, out, live=state))
            viewer.join(timeout=5)
            stream.close()
    return _pair_rates(rates, "with --serve and a viewer", n)


def _png_folder(folder, frames, n: int):
    """``n`` PNG frames (cycling ``frames``) written into ``folder``; the folder."""
    from ..io import write_frame

    folder.mkdir(parents=True)
    for k in range(n):
        write_frame(folder / f"frame_{k:06d}.png", frames[k % len(frames)])
    return folder


def _track_estimator() -> Estimator:
    """The estimator ``mmbvel track --vc 25 --speed-unit km/h`` builds for a folder at 30 frames/s: the default
    method, the stream's frame interval, the cam's turn share learnt from the frames (no stroke given)."""
    return Estimator(25.0, DEFAULT_METHOD, speed_unit="km/h", frame_interval=1.0 / 30.0, learn_stroke=True)


def _track_loop(folder, out, *, extra=(), live=None, cpu=None, starts=None, parallel: bool = True) -> float:
    """The seconds of ``mmbvel track``'s loop over ``folder``, with the ``extra`` writers and the live view's
    ``live`` state fed as track feeds them; the main thread's CPU seconds appended to the list ``cpu``, and the
    estimator's process's start to ``starts``, if given.

    The loop is the command's (:func:`mmbvel.tracking.run_track`) with its
    defaults and a sensor file's exposure: :func:`_track_estimator`, in a
    process of its own (:class:`~mmbvel.tracking.EstimatorProcess`) where
    the machine has two cores and ``parallel``, the folder then decoded in
    the main thread (else ahead in a thread, which also makes the checks of
    each frame that need no other), the fault checks, the exposure
    correction (:func:`make_frames`' exposure), the filter, a 100 Hz gyro
    log (yaw rate 0) on the frames' clock, velocity.csv and trajectory.tum
    into ``out``. Opening and
    closing the files (a bag's cost about 0.1 s, once a run) and starting
    the estimator's process (about 0.4 s, its set-up for the frames' size
    built meanwhile, as the bare estimator's is by the blocks before) are
    left out.
    """
    from ..io import Prefetcher, TrackLogWriter, open_source, read_frame
    from ..tracking import (EstimatorProcess, GyroInterpolator, Tracker, estimator_process_available,
                            inspect_ahead, run_track)

    source = open_source(folder, 30.0)
    logs = TrackLogWriter(out / "velocity.csv", out / "trajectory.tum")
    estimator = _track_estimator()
    if parallel and estimator_process_available():
        first = min(folder.iterdir())
        estimator = EstimatorProcess(estimator, shape=read_frame(first).shape[:2])  # its set-up built as it starts
        started = estimator.wait_ready()
        if starts is not None:
            starts.append(started)
    tracker = Tracker(estimator, exposure=_frames_sensor().exposure)
    t_gyro = np.arange(0.0, source.total / source.fps + 1.0, 0.01)
    gyro = GyroInterpolator(t_gyro, np.zeros_like(t_gyro))
    outputs = [logs] + [(lambda step, w=w: w.write(step.row.t, step.row, mps=1 / 3.6)) for w in extra]
    if live is not None:
        def view(step):
            row = step.row
            live.add(row, step.frame, tracker.estimator.previous if row.raw_u is not None else None)

        outputs.append(view)
    try:
        t0, c0 = time.perf_counter(), time.thread_time()
        if isinstance(estimator, EstimatorProcess):  # the main thread decodes, as track's does then
            for _ in run_track(tracker, source, outputs, gyro=gyro):
                pass
        else:
            with Prefetcher(source, maxsize=8, prepare=inspect_ahead(tracker)) as items:
                for _ in run_track(tracker, items, outputs, gyro=gyro):
                    pass
        elapsed = time.perf_counter() - t0
        if cpu is not None:
            cpu.append(time.thread_time() - c0)
    finally:
        if isinstance(estimator, EstimatorProcess):
            estimator.close()
    for w in [logs, *extra]:
        w.close()
    return elapsed


def _pair_rates(rates: dict, with_name: str, n: int) -> dict:
    """The medians of ``rates`` (frames/s by name) and the median of the pairs' ratios ``with_name`` / bare."""
    med = {k: float(np.median(v)) for k, v in rates.items()}
    # the ratio of each block with outputs to the bare block before it, the median of those: a machine's
    # slow spells (it is shared) fall on both halves of a pair
    med["pair_ratios"] = [float(r) for r in np.divide(rates[with_name], rates["bare"])]
    med["ratio"] = float(np.median(med["pair_ratios"]))
    med["frames"] = n
    return med


def _latencies(frames, methods, repeats: int):
    """Latency statistics of the two references and of each method, timed interleaved on ``frames``.

    Parameters
    ----------
    frames : list of ndarray
        The frames of :func:`make_frames`.
    methods : sequence of str
        The estimator methods to time; with the default method, it is also
        timed on independent frames (reset before each).
    repeats : int
        Timed calls per function.

    Returns
    -------
    references : dict
        ``name -> stats`` of ``cv2.phaseCorrelate`` of a frame pair and a
        bare ``rfft2`` of one frame.
    methods : dict
        ``name -> stats`` of each method, with its ratios to the references
        (``x_phaseCorrelate``, ``x_rfft2``).
    """
    fns = _reference_fns(frames)
    ests = {m: Estimator(25.0, m) for m in methods}
    for m, est in ests.items():
        fns[m] = (lambda e: (lambda i: e.estimate(frames[i])))(est)
    cold = None
    if DEFAULT_METHOD in methods:
        # the default on unrelated frames: no previous frame to start from (reset before each)
        cold = f"{DEFAULT_METHOD} (independent frames)"
        fns[cold] = (lambda e: (lambda i: (e.reset(), e.estimate(frames[i]))))(Estimator(25.0, DEFAULT_METHOD))
    times = time_interleaved(fns, frames, repeats=repeats)
    refs = {k: _stats(times[k]) for k in ("phaseCorrelate (frame pair)", "rfft2 (one frame)")}
    pc = refs["phaseCorrelate (frame pair)"]["median_ms"]
    ff = refs["rfft2 (one frame)"]["median_ms"]
    res = {}
    for m in list(methods) + ([cold] if cold else []):
        st = _stats(times[m])
        st["x_phaseCorrelate"] = st["median_ms"] / pc
        st["x_rfft2"] = st["median_ms"] / ff
        res[m] = st
    return refs, res


def _memory(frames, stream_frames: int, progress) -> dict:
    """The default method's memory: one frame's allocation peak, then the RSS over a long stream.

    Parameters
    ----------
    frames : list of ndarray
        The frames, cycled through.
    stream_frames : int
        Frames in the stream; the RSS is sampled ten times along it.
    progress : callable or None
        Wraps the stream's range in a progress bar.

    Returns
    -------
    dict
        ``method``, ``frames``, ``rss_start_mb``, ``rss_samples_mb``,
        ``rss_growth_mb`` (last sample less the first) and
        ``peak_alloc_per_frame_kb`` (tracemalloc).
    """
    est = Estimator(25.0, DEFAULT_METHOD)
    est.estimate(frames[0])
    tracemalloc.start()
    est.estimate(frames[1])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    samples = []
    rss0 = _rss_mb()
    step = max(stream_frames // 10, 1)
    it = range(stream_frames)
    if progress:
        it = progress(it)
    for i in it:
        est.estimate(frames[i % len(frames)])
        if i % step == step - 1:
            samples.append(round(_rss_mb(), 2))
    return {
        "method": DEFAULT_METHOD,
        "frames": stream_frames,
        "rss_start_mb": round(rss0, 2),
        "rss_samples_mb": samples,
        "rss_growth_mb": round((samples[-1] if samples else rss0) - (samples[0] if samples else rss0), 2),
        "peak_alloc_per_frame_kb": round(peak / 1024, 1),
    }


def _size_costs(sizes, size_repeats: int) -> list:
    """Time per frame of ``rfft2``, the default method and ``combined`` against frame size.

    Parameters
    ----------
    sizes : sequence of (int, int)
        Frame sizes (width, height).
    size_repeats : int
        Timed calls per function and size.

    Returns
    -------
    list of dict
        One row per size: ``size``, ``pixels``, ``<name>_ms`` (median) and
        ``<name>_per_nlogn``: the time over n log n, relative to that at
        256 x 192 (or at the first size when 256 x 192 is not among them).
    """
    from scipy import fft as sfft

    rows = []
    for w, h in sizes:
        fr = make_frames(2, (h, w))
        row = {"size": f"{w}x{h}", "pixels": w * h}
        fns = {"rfft2": (lambda i, fr=fr: sfft.rfft2(fr[i].astype(np.float32), workers=1))}
        for m in sorted({DEFAULT_METHOD, "combined"}):
            fns[m] = (lambda e, fr=fr: (lambda i: e.estimate(fr[i])))(Estimator(25.0, m))
        t = time_interleaved(fns, fr, repeats=size_repeats, block=10)
        for k, v in t.items():
            row[f"{k}_ms"] = float(np.median(v) * 1e3)
        rows.append(row)
    base = next(r for r in rows if r["size"] == "256x192") if any(r["size"] == "256x192" for r in rows) else rows[0]
    nlogn0 = base["pixels"] * math.log(base["pixels"])
    for r in rows:
        scale = r["pixels"] * math.log(r["pixels"]) / nlogn0
        for k in list(r):
            if k.endswith("_ms"):
                r[k.replace("_ms", "_per_nlogn")] = round(r[k] / scale / base[k], 3)
    return rows


def check_speed(rep: dict) -> list:
    """The speed targets against a report of :func:`run_speed`: ``[(text, passed), ...]``."""
    out = []
    ms = rep["methods"]
    if "combined" in ms:
        x = ms["combined"]["x_phaseCorrelate"]
        out.append((f"combined {x:.2f} x phaseCorrelate <= 0.8 x", x <= 0.8))
    if DEFAULT_METHOD in ms:
        s = ms[DEFAULT_METHOD]
        out.append((f"{DEFAULT_METHOD} (default, on a stream) {s['median_ms']:.2f} ms <= 2 ms", s["median_ms"] <= 2.0))
        out.append((f"{DEFAULT_METHOD} (default, on a stream) {s['x_phaseCorrelate']:.2f} x phaseCorrelate <= 4 x",
                    s["x_phaseCorrelate"] <= 4.0))
    if "drive" in rep:
        out += drive_checks(rep["drive"])
    mem = rep["memory"]
    out.append((f"memory growth over {mem['frames']} frames {mem['rss_growth_mb']:+.2f} MB <= 1 MB",
                mem["rss_growth_mb"] <= 1.0))
    worst = max(r[k] for r in rep["sizes"] for k in r if k.endswith("_per_nlogn") and not k.startswith("rfft2")
                and r["pixels"] >= 256 * 192)
    out.append((f"cost per n log n from 256x192 up at most {worst:.2f} x that at 256x192 <= 1.2", worst <= 1.2))
    track = rep.get("track")
    if track:
        out.append((f"track's loop at {100 * track['ratio']:.0f} % of the bare estimator's rate >= 85 %",
                    track["ratio"] >= 0.85))
    outs = rep.get("outputs")
    if outs:
        out.append((f"tracking with --rosbag-out and --can-log at {100 * outs['ratio']:.0f} % of its bare frame rate "
                    ">= 90 %", outs["ratio"] >= 0.9))
    serve = rep.get("serve")
    if serve:
        out.append((f"tracking with --serve and a viewer at {100 * serve['ratio']:.0f} % of its bare frame rate "
                    ">= 95 %", serve["ratio"] >= 0.95))
    return out


def format_speed(rep: dict) -> str:
    """Plain-text report of :func:`run_speed`."""
    m = rep["machine"]
    lines = [
        f"machine: {m['cpu']} ({m['cores']} cores), {m['platform']}",
        f"python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, opencv {m['opencv']}, mmbvel {m['mmbvel']}",
        f"single-threaded; frames {rep['frame_shape'][1]} x {rep['frame_shape'][0]}; {rep['repeats']} timed calls each; "
        f"the fit's inner loop {m.get('fit_kernel', 'numpy')}; PNG frames decoded by "
        f"{m.get('png_decoder', 'OpenCV')}",
        "",
        f"{'':<42} {'median ms':>9} {'p99 ms':>8} {'frames/s':>9} {'x phaseCorr':>11} {'x rfft2':>8}",
    ]
    for name, s in rep["references"].items():
        lines.append(f"{name:<42} {s['median_ms']:>9.3f} {s['p99_ms']:>8.3f} {s['fps']:>9.0f}")
    for name, s in rep["methods"].items():
        lines.append(
            f"{'method ' + name:<42} {s['median_ms']:>9.3f} {s['p99_ms']:>8.3f} {s['fps']:>9.0f} {s['x_phaseCorrelate']:>11.2f} {s['x_rfft2']:>8.1f}"
        )
    if "drive" in rep:
        lines += [""] + format_drive(rep["drive"])
    mem = rep["memory"]
    lines += [
        "",
        f"memory ({mem['method']}, {mem['frames']} frames): RSS {mem['rss_start_mb']:.1f} MB at start, "
        f"samples {mem['rss_samples_mb']}, growth {mem['rss_growth_mb']:+.2f} MB; "
        f"peak allocation within one frame {mem['peak_alloc_per_frame_kb']:.0f} kB",
        "",
        "cost against frame size (median ms; in brackets: time / (n log n), relative to 256x192)",
    ]
    keys = [k for k in rep["sizes"][0] if k.endswith("_ms")]
    lines.append(f"{'size':>10} " + " ".join(f"{k[:-3]:>22}" for k in keys))
    for r in rep["sizes"]:
        cells = [f"{r[k]:>10.3f} ({r[k.replace('_ms', '_per_nlogn')]:>5.2f})".rjust(22) for k in keys]
        lines.append(f"{r['size']:>10} " + " ".join(cells))
    lines.append("")
    track = rep.get("track")
    if track:
        how = (f"the estimator in a process of its own, started in {track['start_s']:.2f} s"
               if track.get("parallel") else "one core: the estimator in the main thread")
        lines.append(f"track's loop on {track['frames']} PNG frames ({how}): {track['track']:.0f} frames/s, the "
                     f"bare estimator on them decoded {track['bare']:.0f} (medians; track's loop at "
                     f"{100 * track['ratio']:.0f} % of the bare estimator's rate, the median of interleaved "
                     f"triples' ratios; all in one process {100 * track['one_process_ratio']:.0f} %); the main "
                     f"thread's CPU {track['main_ms']:.2f} ms a frame")
    outs = rep.get("outputs")
    if outs:
        lines.append(f"track's loop on {outs['frames']} PNG frames: {outs['bare']:.0f} frames/s bare, "
                     f"{outs['with --rosbag-out and --can-log']:.0f} with a ROS 2 bag and a CAN log written "
                     f"(medians; {100 * outs['ratio']:.0f} % the median of interleaved pairs' ratios)")
    serve = rep.get("serve")
    if serve:
        lines.append(f"track's loop on {serve['frames']} PNG frames: {serve['bare']:.0f} frames/s bare, "
                     f"{serve['with --serve and a viewer']:.0f} with --serve and a viewer reading its events "
                     f"(medians; {100 * serve['ratio']:.0f} % the median of interleaved pairs' ratios)")
    lines += ["", "Targets:"]
    lines += [f"  [{'PASS' if ok else 'FAIL'}] {text}" for text, ok in check_speed(rep)]
    if f"{DEFAULT_METHOD} (independent frames)" in rep["methods"]:
        lines.append(f"  (independent frames have no previous half-stroke to start from: "
                     f"{rep['methods'][DEFAULT_METHOD + ' (independent frames)']['median_ms']:.2f} ms)")
    return "\n".join(lines)
