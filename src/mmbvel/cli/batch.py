"""``mmbvel batch``: ``mmbvel track`` on every recording under a folder, as independent tasks on Dask distributed."""

from __future__ import annotations

import argparse
import contextlib
import functools
import io
import os
import sys
import threading
import time
from pathlib import Path

from ._common import positive_int, progress
from .track import add_tracking_options

_HELP = """\
Track every recording under ROOT, each as `mmbvel track` tracks it, as
independent tasks on Dask distributed: a local cluster of --workers
single-threaded processes (default: one per core), or the cluster whose
scheduler is at --scheduler ADDRESS.

ROOT/NAME/ is one recording: a frames/ folder, a video file or a ROS 2 bag
(a directory with metadata.yaml, a .mcap or .db3 file), with beside it

  gyro.csv     the yaw rate, tracked as --gyro (else the heading stays 0)
  sensor.toml  the sensor file, tracked as --config (else --config given
               here, if any)
  truth.csv    a ground truth: the summary then holds the errors

The sensor, estimator and filter flags given here apply to every recording
and override its sensor.toml, as in `mmbvel track`; --image-topic and
--imu-topic apply to the bags (with --imu-topic a bag's gyro.csv is not
read). Each task decodes its frames in its own thread (track --no-prefetch).
Writes:

  OUT/NAME/        what `mmbvel track` writes for the recording, byte for
                   byte (velocity.csv, trajectory.tum)
  OUT/logs/NAME.txt  what its track printed (notes, warnings, summary)
  OUT/summary.csv  one row per recording: name, input, status (ok, frames
                   lost, failed), message, frames, valid_share, distance_m,
                   mean_speed (in speed_unit, the unit of the recording's
                   vc), speed_unit; with a truth.csv the figures `mmbvel
                   evaluate` prints for the track: u_error_mps,
                   u_error_percent, v_error_mps (mean |error| per valid
                   frame), path_error_mean_m, path_error_max_m,
                   path_error_max_percent (after 10 m); seconds and
                   cpu_seconds (the task's wall and its process's CPU time)

A recording that fails (an input that cannot be read, a bad sensor.toml)
is reported and the others go on. Dask is an optional extra: pip install
'mmbvel[cluster]'. A cluster given by --scheduler must see ROOT and OUT at
the same paths and have mmbvel installed; start its workers with one
thread each (dask worker ADDRESS --nthreads 1) and OMP_NUM_THREADS=1.

Exit status: 0 every recording tracked, 1 some failed or lost frames, 2 bad
arguments (ROOT missing or without recordings, OUT not empty without
--overwrite, Dask not installed), 130 interrupted.
"""

#: the local workers' environment, set before they start: one thread each for the numerical libraries; and glibc's
#: malloc keeping the memory a track frees. A track allocates and frees arrays of 0.1-1 MB every frame; given back to
#: the system each time (Dask's own MALLOC_TRIM_THRESHOLD_ of 64 KiB does that), every frame page-faults them in
#: again: 2000 faults a frame at 256 x 192, the kernel's time 0.7 x the task's own. Kept (up to 256 MiB a worker),
#: the faults go: the batch benchmark's four tasks take 13 s of CPU instead of 34.
_WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
               "OPENCV_FOR_THREADS_NUM": "1", "MALLOC_MMAP_THRESHOLD_": str(32 * 2**20),
               "MALLOC_TRIM_THRESHOLD_": str(256 * 2**20)}
_LOGS = "logs"
_INSTALL = "mmbvel batch runs on Dask distributed, which is not installed: pip install 'mmbvel[cluster]'"


def add_parser(sub):
    p = sub.add_parser("batch", help="track every recording under a folder, in parallel on Dask distributed",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("root", metavar="ROOT", help="folder with one sub-folder per recording")
    p.add_argument("-o", "--out", required=True, metavar="OUT", help="output folder: OUT/NAME/, OUT/summary.csv")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int("--workers"), metavar="N",
                       help="worker processes of the local cluster, one thread each (default: one per core)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on an existing Dask cluster, its scheduler at ADDRESS (e.g. tcp://10.0.0.5:8786)")
    p.add_argument("--overwrite", action="store_true", help="write into an OUT that is not empty, replacing the "
                                                            "files of the recordings tracked")
    add_tracking_options(p, gyro=False, prefetch=False)
    p.set_defaults(run=run)
    return p


@functools.lru_cache(maxsize=1)
def _tracking_defaults() -> dict:
    """The options batch shares with track, by their argparse names, and their defaults."""
    p = argparse.ArgumentParser(add_help=False)
    add_tracking_options(p, gyro=False, prefetch=False)
    return vars(p.parse_args([]))


def run(args) -> int:
    from .main import UsageError

    options = {k: getattr(args, k) for k in _tracking_defaults()}
    if options["config"]:  # the workers may not share this process's working folder
        options["config"] = str(Path(options["config"]).absolute())
    recordings, out = _check_arguments(args)
    try:
        import distributed
    except ImportError:
        raise UsageError(_INSTALL) from None
    (out / _LOGS).mkdir(parents=True, exist_ok=True)
    runnable = [r for r in recordings if r.error is None]
    rows = {r.name: _failed_row(r, r.error) for r in recordings if r.error is not None}
    interrupted = False
    if runnable:
        with _cluster(distributed, args, len(runnable)) as (client, where, started):
            print(f"mmbvel batch: {len(runnable)} recordings on {where} (started in {started:.2f} s)",
                  file=sys.stderr, flush=True)
            t0 = time.perf_counter()
            interrupted = _run_all(distributed, client, runnable, out, options, args.overwrite, rows)
            elapsed = time.perf_counter() - t0
    ordered = [rows[r.name] for r in recordings if r.name in rows]
    from ..recordings import write_summary

    write_summary(out / "summary.csv", ordered)
    print(_format_rows(ordered))
    if runnable:
        print(f"mmbvel batch: {len(ordered)} recordings in {elapsed:.2f} s on {where} "
              f"(start-up {started:.2f} s before them)")
    print(f"mmbvel batch: wrote {out / 'summary.csv'}, the tracks in {out}/NAME/, what each printed in "
          f"{out / _LOGS}/NAME.txt")
    if interrupted:
        print("mmbvel batch: interrupted; the recordings finished are kept", file=sys.stderr)
        return 130
    return 0 if all(row["status"] == "ok" for row in ordered) else 1


def _check_arguments(args):
    """The recordings under ROOT and the output folder, after the checks that need no cluster."""
    from ..recordings import find_recordings
    from .main import UsageError

    root, out = Path(args.root).absolute(), Path(args.out).absolute()
    if not root.is_dir():
        raise UsageError(f"ROOT {str(root)!r} is not a folder" if root.exists() else f"no such folder: {str(root)!r}")
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a file, not a folder")
    if out.is_dir() and any(out.iterdir()) and not args.overwrite:
        raise UsageError(f"--out {str(out)!r} is not empty; pass --overwrite to write into it")
    recordings, skipped = find_recordings(root, exclude=[out])
    if not recordings:
        hint = ""
        if (root / "frames").is_dir() or (root / "metadata.yaml").is_file():
            hint = " (ROOT looks like one recording itself: give the folder above it, or use mmbvel track)"
        elif skipped:
            names = ", ".join(skipped[:5]) + (", ..." if len(skipped) > 5 else "")
            hint = f" ({len(skipped)} sub-folders hold none: {names})"
        raise UsageError(f"no recordings under {str(root)!r}: a recording is a sub-folder holding frames/, a video "
                         f"or a ROS 2 bag{hint}")
    if any(r.name == _LOGS for r in recordings):
        raise UsageError(f"a recording named {_LOGS!r} would clash with OUT/{_LOGS}/; rename it")
    for name in skipped:
        print(f"mmbvel batch: note: {root / name} holds no frames/, video or bag; passed over", file=sys.stderr)
    return recordings, out


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def _cluster(distributed, args, n_tasks: int):
    """A Client on a local cluster (or on --scheduler's), its workers warmed up: (client, description, seconds)."""
    import logging

    from .main import UsageError

    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        if args.scheduler:
            try:
                client = stack.enter_context(distributed.Client(args.scheduler, timeout=10))
            except (OSError, TimeoutError, ValueError) as exc:
                raise UsageError(f"--scheduler {args.scheduler}: cannot connect: {exc}") from None
            n = len(client.scheduler_info().get("workers", {}))
            where = f"the cluster at {args.scheduler} ({n} workers)"
        else:
            import dask

            n = min(args.workers or _cores(), n_tasks)
            environ = {**dask.config.get("distributed.nanny.pre-spawn-environ"), **_WORKER_ENV}
            saved = {k: os.environ.get(k) for k in environ}
            try:
                with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
                    cluster = stack.enter_context(distributed.LocalCluster(
                        n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                        silence_logs=logging.ERROR))
            finally:  # the nannies set it in this process too, to spawn the workers with it
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k, None)
                    else:
                        os.environ[k] = v
            client = stack.enter_context(distributed.Client(cluster))
            where = f"a local cluster of {n} worker{'s' if n > 1 else ''}"
        client.run(_warm_worker, not args.scheduler)
        yield client, where, time.perf_counter() - t0


def _warm_worker(single_thread: bool) -> None:
    """Import what a task needs and build track's parser before the first task; ``single_thread``: OpenCV on one
    thread too."""
    import importlib

    import cv2

    for name in ("mmbvel.cli.track", "mmbvel.estimator", "mmbvel.tracking", "mmbvel.io", "mmbvel.recordings",
                 "mmbvel.evaluation", "numpy.fft"):
        importlib.import_module(name)
    _parser()  # every command's module: 0.1 s
    if single_thread:
        cv2.setNumThreads(1)


def _run_all(distributed, client, recordings, out: Path, options: dict, overwrite: bool, rows: dict) -> bool:
    """Submit a task per recording, the largest first, and collect their rows as they finish; whether interrupted."""
    futures = {client.submit(track_recording, r, str(out / r.name), options, overwrite, pure=False,
                             priority=r.size): r for r in recordings}
    bar = progress(distributed.as_completed(futures), desc="recordings", total=len(futures))
    done = 0
    try:
        for future in bar:
            rec = futures[future]
            try:
                row = future.result()
            except Exception as exc:  # the worker died, or the task could not be sent
                row = _failed_row(rec, f"the task failed: {type(exc).__name__}: {exc}")
            log = row.pop("log", "")
            (out / _LOGS / f"{rec.name}.txt").write_text(log)
            rows[rec.name] = row
            done += 1
            _say(bar, f"mmbvel batch: [{done}/{len(futures)}] {_describe(row)}")
    except KeyboardInterrupt:
        for future in futures:
            future.cancel()
        return True
    finally:
        if hasattr(bar, "close"):
            bar.close()
    return False


def _say(bar, text: str) -> None:
    write = getattr(bar, "write", None)
    if write is not None:
        write(text, file=sys.stderr)
    else:
        print(text, file=sys.stderr, flush=True)


def _describe(row: dict) -> str:
    """A finished recording in one line."""
    if row["status"] == "failed":
        return f"{row['name']}: failed: {row['message']}"
    text = f"{row['name']}: {row['status']}, {row['frames']} frames, {100 * row['valid_share']:.1f} % valid"
    return text + (f"; {row['message']}" if row["message"] else "")


def _failed_row(recording, message: str) -> dict:
    return {"name": recording.name, "input": str(recording.input or recording.folder), "status": "failed",
            "message": message}


def _format_rows(rows) -> str:
    """The summary as a table for the terminal."""
    def f(x, fmt):
        return "-" if x is None or x != x else format(x, fmt)

    lines = [f"{'recording':<20} {'status':<12} {'frames':>6} {'valid %':>7} {'distance m':>10} {'mean speed':>14} "
             f"{'|u err| %':>9} {'|v err| m/s':>11} {'path max m':>10}"]
    for r in rows:
        if r["status"] == "failed":
            lines.append(f"{r['name']:<20} {'failed':<12} {r['message']}")
            continue
        speed = "-" if r["mean_speed"] != r["mean_speed"] else f"{r['mean_speed']:.3f} {r['speed_unit']}"
        lines.append(f"{r['name']:<20} {r['status']:<12} {r['frames']:>6} {f(100 * r['valid_share'], '.1f'):>7} "
                     f"{f(r['distance_m'], '.2f'):>10} {speed:>14} {f(r['u_error_percent'], '.3f'):>9} "
                     f"{f(r['v_error_mps'], '.4f'):>11} {f(r['path_error_max_m'], '.3f'):>10}")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- the task, in a worker


class _ThreadStreams(io.TextIOBase):
    """A process's sys.stdout or sys.stderr that sends each thread's writes to the buffer it pushed, else on."""

    def __init__(self, fallback):
        super().__init__()
        self._fallback = fallback
        self._local = threading.local()

    def push(self, buffer) -> None:
        self._local.buffer = buffer

    def pop(self) -> None:
        self._local.buffer = None

    def write(self, text: str) -> int:
        buffer = getattr(self._local, "buffer", None)
        return (buffer if buffer is not None else self._fallback).write(text)

    def flush(self) -> None:
        if getattr(self._local, "buffer", None) is None:
            self._fallback.flush()

    def isatty(self) -> bool:
        return False


_streams_lock = threading.Lock()


@contextlib.contextmanager
def _captured():
    """What this thread prints to stdout and stderr, in order, into one StringIO (other threads untouched)."""
    with _streams_lock:
        for name in ("stdout", "stderr"):
            if not isinstance(getattr(sys, name), _ThreadStreams):
                setattr(sys, name, _ThreadStreams(getattr(sys, name)))
    buffer = io.StringIO()
    sys.stdout.push(buffer)
    sys.stderr.push(buffer)
    try:
        yield buffer
    finally:
        sys.stdout.pop()
        sys.stderr.pop()


@functools.lru_cache(maxsize=1)
def _parser():
    from .main import build_parser

    return build_parser()


def _track_args(recording, out_dir: str, options: dict, overwrite: bool):
    """The arguments of `mmbvel track INPUT -o OUT_DIR --no-prefetch [--config sensor.toml] [--gyro gyro.csv]`, with
    batch's flags."""
    # the workers are the parallelism: a thread decoding ahead beside each task takes a share of a core that another
    # worker has, and the GIL (5 % slower on the batch benchmark's 2 workers, no byte of the output changed)
    argv = ["track", str(recording.input), "-o", out_dir, "--no-prefetch"]
    if recording.sensor is not None:
        argv += ["--config", str(recording.sensor)]
    bag = recording.kind == "rosbag"
    if recording.gyro is not None and not (bag and options.get("imu_topic")):
        argv += ["--gyro", str(recording.gyro)]
    if overwrite:
        argv.append("--overwrite")
    args = _parser().parse_args(argv)
    defaults = _tracking_defaults()
    for name, value in options.items():
        if value == defaults[name] or (name in ("image_topic", "imu_topic") and not bag):
            continue
        if name == "config" and args.config is not None:
            continue  # the recording's own sensor.toml
        setattr(args, name, value)
    return args


def track_recording(recording, out_dir: str, options: dict, overwrite: bool = False) -> dict:
    """Run ``mmbvel track`` on one recording in this process: its summary row, with what the track printed.

    Parameters
    ----------
    recording : mmbvel.recordings.Recording
    out_dir : str
        OUT/NAME/, where track writes.
    options : dict
        The tracking options (the names of :func:`~mmbvel.cli.track.add_tracking_options`'s
        arguments) with their parsed values; those at their defaults are
        left as track parses them.
    overwrite : bool
        track's ``--overwrite``.

    Returns
    -------
    dict
        The keys of :data:`mmbvel.recordings.SUMMARY_COLUMNS`, and ``log``:
        everything the track printed (a failure's traceback too).
    """
    import traceback

    from ..recordings import summarize_track
    from .main import UsageError

    t0, cpu0 = time.perf_counter(), time.process_time()
    row = {"name": recording.name, "input": str(recording.input)}
    code, message, args = 2, "", None
    with _captured() as log:
        try:
            args = _track_args(recording, out_dir, options, overwrite)
            code = args.run(args)
        except UsageError as exc:
            print(f"mmbvel track: error: {exc}", file=sys.stderr)
            message = str(exc)
        except SystemExit:  # argparse said why, into the log
            message = "track refused the arguments (see the log)"
        except Exception as exc:
            traceback.print_exc()
            code, message = 3, f"{type(exc).__name__}: {exc}"
        if code in (0, 1):
            try:
                row.update(summarize_track(out_dir, speed_unit=args.speed_unit, truth=recording.truth))
            except (OSError, ValueError) as exc:  # LogFormatError is a ValueError
                print(f"mmbvel batch: the summary could not be made: {exc}", file=sys.stderr)
                code, message = 3, f"summary: {exc}"
    text = log.getvalue()
    warnings = sum("mmbvel track: warning:" in line for line in text.splitlines())
    if code in (0, 1):
        row["status"] = "ok" if code == 0 else "frames lost"
        message = f"{warnings} warning{'s' if warnings != 1 else ''} (see the log)" if warnings else ""
    else:
        row["status"] = "failed"
    row.update(message=message, seconds=time.perf_counter() - t0, cpu_seconds=time.process_time() - cpu0, log=text)
    return row
