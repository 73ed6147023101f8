"""``mmbvel track``: velocity and dead-reckoned trajectory from a frame folder, a video or a camera."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path

from ..units import SPEED_UNITS
from ._common import learnt_share_line, positive_float, progress, recording_input, rounded_turn_warning
from ._sensor import add_sensor_options, apply_sensor
from ._serve import add_serve_options
from ._track_report import (MAX_FRAME_WARNINGS, STANDSTILL_MPS, Messages, Stats, count_and_warn, stationary_note,
                            stroke_lines, summary)

_HELP = """\
Estimate the velocity of every frame of INPUT with one estimator, smooth it
with a Kalman filter, and dead-reckon the path with the heading from a gyro
(paper Sec. V-E-4). INPUT is a folder of frames (PNG, JPEG, TIFF, sorted by
name; frame k at t = k/fps), a video file (its own timestamps), a camera
index (0, 1, ...), or a ROS 2 bag (a directory with metadata.yaml, or a
.mcap / .db3 file: the frames of --image-topic, timed by their header
stamps; --imu-topic for the yaw rate). A recording folder as `mmbvel batch`
reads one (frames/, a video or a bag, with gyro.csv and sensor.toml beside
it) is tracked with the files beside its input as --gyro and --config,
unless they are given. Writes, flushed row by row so an interrupted run
keeps what it did:

  DIR/velocity.csv    t,u,v,sigma_u,sigma_v,valid,slip_deg,distance_m,quality,
                      reason,nis: the CG's forward (u) and leftward (v)
                      velocity in the unit of --vc, the side-slip angle
                      atan2(v, u) in degrees, the distance so far (m), the
                      frame's estimate's quality (0-1), why a row is not
                      valid, the filter's normalised innovation squared
                      of the frame (chi-square, 2 dof, where it is right),
                      and the pose's sigma_x, sigma_y (m), cov_xy (m^2)
                      and sigma_heading (rad), grown from the frames'
                      sigmas, the gyro's noise and bias (measured by
                      --stationary-start, else a MEMS gyro's 0.002 rad/s)
                      and the sensor file's calibration sigmas;
                      empty numbers and valid=false for a frame that could
                      not be read, repeated the one before (a stuck
                      camera), held no usable blur, or that the filter's
                      gate rejected as an outlier (a warning names each
                      one); a valid row after dropped frames or with a
                      repeated timestamp says so in its reason
  DIR/trajectory.tum  t x y z qx qy qz qw (metres, z = 0, yaw quaternion)

Sensor: --config SENSOR.toml (see `mmbvel sensor`) gives vc and its unit,
the stroke, the exposure, the frame rate and the mount, with the
calibration `mmbvel calibrate` measured; a flag given here overrides it.

Mount: by default image +x points to the vehicle's rear and image +y to its
right, so the estimator's (u, v) is already (forward, left).
--mount-rotation turns the image axes counter-clockwise seen from above
(+90: image +x points right, and image (1, 0) becomes body (0, 1));
--mount-mirror flips the image y axis first. The estimator gives u >= 0
only: a blurred frame cannot tell forward from backward, so reversing
cannot be seen. --camera-offset is the camera's position from the CG in
metres (forward, left); with the gyro's yaw rate w it removes the lever
arm: u_cg = u_cam + w y_c, v_cg = v_cam - w x_c.

Filter: state (u, v) and its acceleration, an acceleration of --accel-sigma
g (0.15; v's rate of change --lateral-accel-sigma, 0.05) that lasts about
--accel-time seconds (2; a Singer model), and measurements with the
estimator's sigmas: it averages the frames' noise without lagging a steady
acceleration. A measurement whose normalised innovation exceeds --gate
(chi-square, 2 dof; 13.8 = 99.9 %) and whose u stands out is tried again as
a manoeuvre (the longitudinal acceleration freed by 1.3 g, the paper's
braking bound, eqs. 28-29), and rejected if it still fails. --filter-model random-walk: state (u, v) alone, velocity steps of
--accel-sigma g per second (0.5). After --reset-after seconds without an
accepted measurement the filter restarts from the next valid frame.

GYRO.csv has the header t,yaw_rate (s, rad/s, counter-clockwise positive)
on the frames' clock. It is interpolated to the frame times and integrated
with the trapezoid rule; a gap longer than 3 gyro periods, or a frame
outside the log, is bridged by interpolation (held at the end samples
outside) and flagged. Samples that are not finite (nan, inf), beyond
5 rad/s, or spikes off the median of their neighbours are dropped, with a
warning, and bridged the same way. Without --gyro the heading stays 0.

Faults: a frame identical to the one before, or within its own noise (a
camera stuck on its last buffer), is "repeated frame" and never reaches
the filter; a video that stops before its header's frame count keeps a
row for every frame it counts (unreadable); a gap between a video's or
bag's timestamps over 1.5 frame periods (dropped frames) and a repeated
timestamp are flagged and counted, and no velocity is made up for them.

Live view: --serve [HOST:]PORT serves a page (http://HOST:PORT/) that shows
the run as it is measured: the latest velocity, the plots of u, v and the
slip angle, the frame and its spectrum, the path and the warnings; when the
input ends it keeps showing the drive until Ctrl-C. HOST is 127.0.0.1 (this
machine) unless named; any other host needs a token (--token, or a random
one printed with the address). See `mmbvel view` for a finished DIR.

Exit status: 0 done, 1 done but frames were lost (unreadable, repeated,
dropped, or a video that stopped short), 2 bad arguments or input, 130
interrupted (Ctrl-C; the rows written are kept).
"""



def add_parser(sub):
    p = sub.add_parser("track", help="velocity stream and dead-reckoned trajectory from frames, a video or a camera",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("input", metavar="INPUT", help="folder of frames, video file, camera index, ROS 2 bag, or a "
                   "recording folder (frames/, a video or a bag, with gyro.csv and sensor.toml beside it)")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder for velocity.csv and trajectory.tum")
    add_tracking_options(p)
    p.add_argument("--rosbag-out", metavar="PATH", help="also write a ROS 2 bag: the twist (with covariance), the "
                   "odometry, the mount's static transform and diagnostics, stamped with the frames' times")
    p.add_argument("--rosbag-storage", default="mcap", choices=("mcap", "sqlite3"),
                   help="the bag's storage (default mcap)")
    p.add_argument("--can-log", metavar="FILE", help="also write a CAN log (.asc, .blf, .log, .csv, .trc by its "
                   "suffix): the messages of `mmbvel dbc`'s DBC, one set a frame")
    p.add_argument("--can", metavar="CHANNEL", help="also send the messages live on this CAN channel (e.g. can0)")
    p.add_argument("--can-interface", default="socketcan", metavar="NAME",
                   help="python-can's interface for --can: socketcan (default), virtual, pcan, kvaser, ...")
    p.add_argument("--can-bitrate", type=int, metavar="N", help="the bus's bit rate for --can (default: the bus's)")
    p.add_argument("--overwrite", action="store_true", help="replace existing velocity.csv / trajectory.tum in DIR")
    p.add_argument("--save-stroke", metavar="SENSOR.toml",
                   help="write the sensor file (--config's, with the flags) with the turn share learnt from the frames "
                        "as its calibration and the cam learnt (locked to the exposure or not) as its stroke (when "
                        "one was learnt); --overwrite replaces an existing file")
    add_serve_options(p)
    p.set_defaults(run=run)
    return p


#: The shortest input --estimator-process auto estimates in a process of its own: starting it (about 0.3 s)
#: costs what it saves on about a thousand frames.
ESTIMATOR_PROCESS_MIN_FRAMES = 1000


def add_tracking_options(p, *, gyro: bool = True, prefetch: bool = True) -> None:
    """Add the sensor, gyro, topic, estimator and filter options of ``mmbvel track`` to the parser ``p``.

    ``mmbvel batch`` shares them, so that both commands take the same flags
    with the same defaults and checks.

    Parameters
    ----------
    p : argparse.ArgumentParser
    gyro : bool
        Also ``--gyro`` (exclusive with ``--imu-topic``); without it only
        ``--imu-topic`` (a batch takes each recording's own gyro.csv).
    prefetch : bool
        Also ``--no-prefetch`` and ``--estimator-process`` (a batch's task
        decodes and estimates in its own thread: the cluster's workers are
        the parallelism).
    """
    from ..estimator import DEFAULT_METHOD, METHODS

    add_sensor_options(p, fps_help="frame rate: a folder's frames are k/fps apart (default: the sensor file's, else 30); "
                                   "a video's own rate by default", learn=True)
    group = p.add_mutually_exclusive_group() if gyro else p
    if gyro:
        group.add_argument("--gyro", metavar="GYRO.csv", help="yaw-rate log t,yaw_rate (s, rad/s CCW) for the heading")
    group.add_argument("--imu-topic", metavar="TOPIC",
                       help="a ROS 2 bag INPUT's sensor_msgs/msg/Imu topic: its angular_velocity.z is the yaw rate")
    p.add_argument("--image-topic", metavar="TOPIC",
                   help="a ROS 2 bag INPUT's image topic (sensor_msgs/msg/Image or CompressedImage; default: its only one)")
    p.add_argument("--stationary-start", metavar="S", type=float, default=0.0,
                   help="the vehicle stands still for the first S seconds: the gyro's bias is taken as its mean "
                        "yaw rate then and removed, and the velocity is held at zero (zero-velocity updates)")
    p.add_argument("--method", default=DEFAULT_METHOD, choices=METHODS, help=f"estimator (default: {DEFAULT_METHOD})")
    p.add_argument("--no-filter", action="store_true", help="write the raw per-frame estimates (no Kalman filter)")
    p.add_argument("--filter-model", choices=("accel", "random-walk"), default="accel",  # tracking.FILTER_MODELS
                   help="the filter's motion model: the velocity and its acceleration (accel, the default) or a "
                        "random walk of the velocity")
    p.add_argument("--accel-sigma", type=positive_float("--accel-sigma"), default=None, metavar="G",
                   help="filter process noise: the acceleration's sigma in g (default 0.15 with accel, 0.5 with "
                        "random-walk)")
    p.add_argument("--lateral-accel-sigma", type=positive_float("--lateral-accel-sigma"), default=None, metavar="G",
                   help="accel filter: the sigma of v's rate of change in g (default 0.05)")
    p.add_argument("--accel-time", type=positive_float("--accel-time"), default=2.0, metavar="S",
                   help="accel filter: how long an acceleration lasts, seconds (its correlation time; default 2)")
    p.add_argument("--gate", type=positive_float("--gate"), default=None, metavar="CHI2",
                   help="innovation gate on the NIS, chi-square 2 dof (default 13.8 = 99.9 %%)")
    p.add_argument("--reset-after", type=positive_float("--reset-after"), default=1.0, metavar="S",
                   help="restart the filter after this many seconds without an accepted frame (default 1)")
    if prefetch:
        p.add_argument("--no-prefetch", action="store_true",
                       help="decode and estimate the frames in one thread, one process (for comparison)")
        p.add_argument("--estimator-process", choices=("auto", "on", "off"), default="auto",
                       help="estimate in a process of its own while the main thread decodes, tracks and writes: "
                            "'auto' (default) with two cores or more and an input of at least "
                            f"{ESTIMATOR_PROCESS_MIN_FRAMES} frames (or of unknown length; starting it takes about "
                            "0.3 s); 'off' decodes ahead in a thread instead")


class _Stop:
    """First Ctrl-C: finish the current frame and stop cleanly; a second one interrupts at once."""

    def __init__(self):
        self.requested = False
        self._old = None

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


def run(args) -> int:
    from .main import UsageError

    if not args.serve:
        if args.token is not None:
            raise UsageError("--token is for --serve")
        return _run(args, None)
    from ..live import LiveState
    from ._serve import serve_until_stopped, start_server

    server = start_server(args, LiveState(info={"mode": "live", "input": str(args.input)}), "track")
    status = None
    try:
        status = _run(args, server.state)
        if status != 130:  # (Ctrl-C while tracking stops the view too)
            serve_until_stopped(server, "track")
    except KeyboardInterrupt:
        # the Ctrl-C that stops the view may come after the run ended but before the serving began (while the
        # estimator's process closes): the run's own status stands, and the server stops all the same
        done = server.state.exit_status
        if done is None or done == 130:
            raise
        status = done
    finally:
        server.stop()
    return status


def _run(args, live) -> int:
    """The command, with the live view's state ``live`` (None without --serve) fed a row a frame."""

    recording = recording_input(args)
    apply_sensor(args, fps_default=None)
    vel_path, tum_path = _output_paths(args)
    source, tracker = _tracker(args)
    try:
        return _track(args, live, recording, vel_path, tum_path, source, tracker)
    finally:
        _close_estimator(tracker)  # (done before the summary on a run that got so far)


def _track(args, live, recording, vel_path, tum_path, source, tracker) -> int:
    """:func:`_run` from the source and the tracker on: the gyro, the outputs, the loop and the summary."""
    from ..tracking import EstimatorProcess, EstimatorProcessError, PoseCovariance, run_track

    try:
        gyro, gyro_bias, cleaning = (_imu_gyro(args, source) if args.imu_topic
                                     else _gyro(args, start=getattr(source, "t0", 0.0)))
    except BaseException:
        source.close()
        raise
    can_bus = _can_output(args, "--can", (source,))  # before any file: a bus that cannot be opened leaves nothing
    try:
        logs = _writers(args, source, vel_path, tum_path)
    except BaseException:
        if can_bus is not None:
            can_bus.close()
        raise
    bag = _bag_writer(args, (source, logs, can_bus))
    can_log = _can_output(args, "--can-log", (source, logs, bag, can_bus))
    t_first = getattr(source, "t0", 0.0)  # the CAN timestamp counts from it (the DBC's 48-bit microseconds)
    mps = SPEED_UNITS[args.speed_unit]
    say = Messages(live=_live_info(live, args, source, tracker))
    if recording:
        say.note(recording)
    _notes(say, args, source, tracker, gyro, gyro_bias)
    _gyro_notes(say, cleaning)
    tracker.pose_covariance = PoseCovariance(_pose_noise(args, cleaning, t_first))
    stats = Stats(standstill=STANDSTILL_MPS / mps)
    status = 0
    interrupted = False
    # a second core estimates (the estimator's process): the main thread then decodes, else a thread does
    remote = isinstance(tracker.estimator, EstimatorProcess)
    prefetch = not (args.no_prefetch or remote)
    frames = _prefetcher(source, tracker) if prefetch else source
    bar = progress(frames, desc="track", total=source.total)
    say.bar = bar
    outputs = _outputs(logs, live, bag, (can_log, can_bus), tracker, mps=mps, t_first=t_first)
    t_wall = time.perf_counter()
    try:
        with _Stop() as stop:
            for step in run_track(tracker, bar, outputs, gyro=gyro, stationary_start=args.stationary_start):
                if count_and_warn(say, stats, step, source):
                    status = 1
                if stop.requested:
                    interrupted = True
                    break
    except KeyboardInterrupt:
        interrupted = True
    except EstimatorProcessError as exc:  # (a crash of the child, not a user's mistake: the rows so far are kept)
        say.warn(f"{exc}; tracking stopped, the rows written so far are kept (--estimator-process off estimates in this "
                 "process)")
        status = 1
    finally:
        elapsed = time.perf_counter() - t_wall
        if hasattr(bar, "close"):
            bar.close()
        if prefetch:
            frames.close()
        _close_estimator(tracker)
        source.close()
        logs.close()
        _stopped_note(say, source)
        for extra in (bag, can_log, can_bus):
            if extra is not None:
                extra.close()
    how = ("estimating in a process of its own, decoding in the main thread" if remote
           else "decoding ahead in a thread" if prefetch else "no prefetch")
    return _finish(args, say, stats, tracker, gyro, elapsed, interrupted, status, (vel_path, tum_path), how)


def _live_info(live, args, source, tracker):
    """The live view's state (None without --serve) told the run's unit, method, vc and frame rate, and its status."""
    if live is not None:
        live.info.update(speed_unit=args.speed_unit, method=args.method, vc=round(args.vc, 6), fps=source.fps)
        live.status = lambda: stroke_lines(tracker, live=True)  # read in the view's thread, once a second
    return live


def _output_paths(args):
    """velocity.csv and trajectory.tum in --out, after the checks of the arguments that need no file."""
    import numpy as np

    from ..io import CAN_LOG_SUFFIXES
    from .main import UsageError

    if not (args.stationary_start >= 0 and np.isfinite(args.stationary_start)):
        raise UsageError(f"--stationary-start must be >= 0 seconds, got {args.stationary_start!r}")
    if args.can_log and Path(args.can_log).suffix.lower() not in CAN_LOG_SUFFIXES:
        raise UsageError(f"--can-log {args.can_log}: a CAN log is {', '.join(CAN_LOG_SUFFIXES)}, by its suffix")
    out = Path(args.out)
    vel_path, tum_path = out / "velocity.csv", out / "trajectory.tum"
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a file, not a folder")
    if not args.overwrite:
        existing = [str(p) for p in (vel_path, tum_path) if p.exists()]
        existing += [str(p) for p in (args.rosbag_out, args.can_log, args.save_stroke) if p and Path(p).exists()]
        if existing:
            verb = "exists" if len(existing) == 1 else "exist"
            raise UsageError(f"{' and '.join(existing)} already {verb}; pass --overwrite to replace")
    return vel_path, tum_path


def _gyro(args, *, start: float = 0.0):
    """The --gyro log as a GyroInterpolator, its stationary bias removed, and that bias (None, 0.0 without one)."""
    from ..io import LogFormatError, read_gyro
    from ..kinematics import unbiased_yaw_rate
    from ..tracking import GYRO_RATE_LIMIT, clean_gyro
    from .main import UsageError

    if not args.gyro:
        return None, 0.0, None
    try:
        log = read_gyro(args.gyro)
        cleaning = clean_gyro(log["t"], log["yaw_rate"])
        if cleaning.t.size < 2:
            raise UsageError(f"bad gyro log: {args.gyro}: fewer than two usable samples ({cleaning.count} of "
                             f"{len(log)} not finite, beyond {GYRO_RATE_LIMIT:g} rad/s or spikes)")
        try:
            rate, gyro_bias = unbiased_yaw_rate(cleaning.t, cleaning.yaw_rate, args.stationary_start, start=start)
        except ValueError:
            raise UsageError(f"--stationary-start {args.stationary_start:g} s: the gyro log has fewer than 2 "
                             "samples in that time (it must be on the frames' clock, frame k at k/fps)") from None
        return cleaning.interpolator(rate), gyro_bias, cleaning
    except LogFormatError as exc:
        raise UsageError(f"bad gyro log: {exc}") from None
    except ValueError as exc:
        raise UsageError(f"bad gyro log: {args.gyro}: {exc}") from None


def _pose_noise(args, cleaning, t_first: float):
    """The pose covariance's noise of this run (:meth:`~mmbvel.tracking.PoseNoise.measured`): the gyro's log over
    the stationary start, the sensor file's calibration sigmas."""
    from ..tracking import PoseNoise

    cal = args.sensor.calibration if getattr(args, "sensor", None) is not None else None
    scale = cal.vc_scale if cal is not None else None
    rotation = cal.rotation_deg if cal is not None else None
    return PoseNoise.measured(None if cleaning is None else cleaning.t, None if cleaning is None else cleaning.yaw_rate,
                              start=t_first, stationary=args.stationary_start,
                              vc_scale_sigma=None if scale is None else scale.sigma / scale.value,
                              mount_sigma_deg=None if rotation is None else rotation.sigma)


def _gyro_notes(say, cleaning) -> None:
    """A warning for each run of gyro samples dropped as not finite, beyond the limit, or a spike."""
    if cleaning is None:
        return
    for first, last, why in cleaning.dropped[:MAX_FRAME_WARNINGS]:
        when = f"t = {first:.3f} s" if first == last else f"t = {first:.3f} to {last:.3f} s"
        if first != first:  # NaN: the time itself was not a number
            when = "a sample whose time is not a number"
        say.warn(f"gyro {when}: {why}; dropped, the yaw rate bridged by interpolation (the frames flagged)")
    if len(cleaning.dropped) > MAX_FRAME_WARNINGS:
        say.note(f"{len(cleaning.dropped) - MAX_FRAME_WARNINGS} further runs of dropped gyro samples")


def _stopped_note(say, source) -> None:
    """The warning of a video that stopped before its header's frame count."""
    k = getattr(source, "stopped_at", None)
    if k is not None:
        say.warn(f"{source.name} stopped after {k} of the {source.total} frames its header counts (truncated or "
                 f"corrupt): frames {k} to {source.total - 1} are kept as unreadable rows")


def _imu_gyro(args, source):
    """The yaw rate of the bag's --imu-topic on the frames' clock, as a GyroInterpolator, its stationary bias removed."""
    from ..io import FrameSourceError, read_imu_yaw_rate
    from ..kinematics import unbiased_yaw_rate
    from ..tracking import clean_gyro
    from .main import UsageError

    try:
        log = read_imu_yaw_rate(args.input, args.imu_topic)
        cleaning = clean_gyro(log["t"], log["yaw_rate"])
        rate, bias = unbiased_yaw_rate(cleaning.t, cleaning.yaw_rate, args.stationary_start, start=source.t0)
        return cleaning.interpolator(rate), bias, cleaning
    except FrameSourceError as exc:
        source.close()
        raise UsageError(str(exc)) from None
    except ValueError as exc:
        source.close()
        raise UsageError(f"--imu-topic {args.imu_topic}: {exc}") from None


def _tracker(args):
    """The frame source and the Tracker for it, from the arguments."""
    from ..estimator import DEFAULT_METHOD, Estimator
    from ..io import FrameSourceError, is_rosbag, open_source
    from ..tracking import CHI2_2DOF_999, Mount, Tracker, VelocityFilter
    from .main import UsageError

    if args.imu_topic and not is_rosbag(args.input):
        raise UsageError(f"--imu-topic is for a ROS 2 bag INPUT; {args.input!r} is not one (use --gyro GYRO.csv)")
    try:
        source = open_source(args.input, args.fps, image_topic=args.image_topic)
    except FrameSourceError as exc:
        raise UsageError(str(exc)) from None
    try:
        estimator = Estimator(args.vc, args.method, speed_unit=args.speed_unit, frame_interval=1.0 / source.fps,
                              learn_stroke=args.learn_stroke and args.method == DEFAULT_METHOD, **args.stroke)
        mount = Mount(rotation_deg=args.mount_rotation, mirror=args.mount_mirror,
                      offset=tuple(args.camera_offset), speed_unit=args.speed_unit)
        vfilter = None
        if not args.no_filter:
            vfilter = VelocityFilter(accel_sigma=args.accel_sigma, speed_unit=args.speed_unit,
                                     gate=args.gate or CHI2_2DOF_999, reset_after=args.reset_after,
                                     model=args.filter_model, accel_time=args.accel_time,
                                     lateral_accel_sigma=args.lateral_accel_sigma)
        tracker = Tracker(_estimator_process(args, estimator, source.total), mount=mount, velocity_filter=vfilter,
                          reset_after=args.reset_after, exposure=args.exposure)
    except ValueError as exc:
        source.close()
        raise UsageError(str(exc)) from None
    return source, tracker


def _estimator_process(args, estimator, total):
    """The estimator in a process of its own (an EstimatorProcess, starting while the run sets up) as
    --estimator-process says for an input of ``total`` frames (None: not known); else the estimator itself, also
    where the process cannot start (a warning says why)."""
    from ..tracking import EstimatorProcess, EstimatorProcessError, estimator_process_available

    mode = args.estimator_process
    if args.no_prefetch or mode == "off":
        return estimator
    if not estimator_process_available():
        if mode == "on":
            print("mmbvel track: warning: --estimator-process on: this process may run on one core only (or has no "
                  "Unix sockets); estimating in it", file=sys.stderr)
        return estimator
    if mode == "auto" and total is not None and total < ESTIMATOR_PROCESS_MIN_FRAMES:
        return estimator  # a short input: the process's start would cost more than it saves
    try:
        return EstimatorProcess(estimator)
    except EstimatorProcessError as exc:
        print(f"mmbvel track: warning: {exc}; estimating in this process", file=sys.stderr)
        return estimator


def _close_estimator(tracker) -> None:
    """End the estimator's process, if it has one, taking the stream's final state (idempotent)."""
    close = getattr(tracker.estimator, "close", None)
    if close is not None:
        close()


def _writers(args, source, vel_path, tum_path):
    """velocity.csv and trajectory.tum, as one TrackLogWriter."""
    from ..io import TrackLogWriter
    from .main import UsageError

    try:
        return TrackLogWriter(vel_path, tum_path, overwrite=args.overwrite)
    except (FileExistsError, OSError) as exc:
        source.close()
        raise UsageError(str(exc)) from None


def _outputs(logs, live, bag, can_outs, tracker, *, mps: float, t_first: float) -> list:
    """The outputs of :func:`mmbvel.tracking.run_track`, in the order each frame reaches them: the logs, the live
    view (None without --serve), the ROS 2 bag (None without --rosbag-out), the CAN log and bus (either None)."""
    outputs = [logs]
    if live is not None:
        estimator = tracker.estimator

        def view(step):  # references only: the view's thread does the rest
            row = step.row
            live.add(row, step.frame, estimator.previous if row.raw_u is not None else None)

        outputs.append(view)
    if bag is not None:
        outputs.append(lambda step: bag.write(step.row.t, step.row, mps=mps))  # the row holds its pose covariance
    for can_out in can_outs:
        if can_out is not None:
            outputs.append(lambda step, out=can_out: out.write(step.row.t - t_first, step.row, mps=mps))
    return outputs


def _bag_writer(args, opened):
    """The --rosbag-out writer (None without it), its frames and mount from the sensor settings.

    On failure every output already ``opened`` is closed.
    """
    from ..io import RosbagWriter
    from .main import UsageError

    if not args.rosbag_out:
        return None
    outputs = args.sensor.outputs
    try:
        return RosbagWriter(args.rosbag_out, storage=args.rosbag_storage, frame_id=outputs.frame_id,
                            odom_frame_id=outputs.odom_frame_id,
                            mount=(*args.camera_offset, args.mount_rotation), overwrite=args.overwrite)
    except (ImportError, FileExistsError, OSError, ValueError) as exc:
        for closing in opened:
            if closing is not None:
                closing.close()
        raise UsageError(f"--rosbag-out: {exc}") from None


def _can_output(args, flag: str, opened):
    """The --can-log writer or the --can bus (None without the flag), on the sensor file's CAN ids.

    On failure every output already ``opened`` is closed and the message names the flag.
    """
    from ..io import CanBusWriter, CanEncoder, CanLogWriter
    from .main import UsageError

    target = args.can_log if flag == "--can-log" else args.can
    if not target:
        return None
    o = args.sensor.outputs
    try:
        encoder = CanEncoder(velocity_id=o.can_velocity_id, status_id=o.can_status_id, extended=o.can_extended_id)
        if flag == "--can-log":
            return CanLogWriter(target, encoder, overwrite=args.overwrite)
        return CanBusWriter(target, encoder, interface=args.can_interface, bitrate=args.can_bitrate)
    except (ImportError, FileExistsError, OSError, ValueError) as exc:
        for closing in opened:
            if closing is not None:
                closing.close()
        raise UsageError(f"{flag}: {exc}") from None


def _prefetcher(source, tracker):
    """The source decoded ahead in a thread, which also makes the checks of each frame that need no other."""
    from ..io import Prefetcher
    from ..tracking import inspect_ahead

    return Prefetcher(source, maxsize=8, prepare=inspect_ahead(tracker))


def _notes(say, args, source, tracker, gyro, gyro_bias) -> None:
    """The notes and warnings on the inputs, before the first frame."""
    from ..tracking import ExposureCorrector
    from ._common import stroke_name

    for w in getattr(source, "warnings", ()):
        say.warn(w)
    if source.kind == "rosbag":
        say.note(f"ROS 2 bag {source.name}: {source.total} images on {source.topic} ({source.msgtype}) from stamp "
                 f"{source.t0:.6f} s, {source.fps:.4g} frames/s")
    if args.config:
        say.note(f"sensor file {args.config}: vc = {args.vc:.6g} {args.speed_unit}, stroke {stroke_name(args.stroke)}, "
                 f"mount rotation {args.mount_rotation:+.3f} deg" + (", mirrored" if args.mount_mirror else "")
                 + (f", exposure {args.exposure:g} s" if args.exposure else ""))

    if args.stationary_start > 0 and gyro is not None:
        say.note(f"stationary for the first {args.stationary_start:g} s: gyro bias {gyro_bias:+.6f} rad/s removed, "
                 "velocity held at zero then")
    if gyro is None:
        say.note("no --gyro (or --imu-topic): the heading stays 0 (a straight-line trajectory)")
        if any(args.camera_offset):
            say.note("--camera-offset has no effect without --gyro (no yaw rate for the lever arm)")
    if args.exposure is not None and tracker.exposure is None:
        say.note("--exposure is ignored with --stroke cam (an unlocked stroke's up-stroke is not the exposure's "
                 "first half)")
    elif args.exposure is None and ExposureCorrector.applies_to(tracker.estimator.stroke):
        say.note("no --exposure: the frames are not corrected for the change of speed during the exposure (v leans "
                 "by vc a T / (4 u) while u changes); give the camera's exposure time to correct them")
    if gyro is not None and source.total:
        lo, hi = gyro.span
        end = (source.total - 1) / source.fps
        if source.kind == "folder" and (hi < 0.0 or lo > end):
            say.warn(f"the gyro log (t = {lo:.3f} to {hi:.3f} s) does not overlap the frames (t = 0 to {end:.3f} s); "
                     "it must be on the frames' clock (frame k at k/fps)")


def _finish(args, say, stats, tracker, gyro, elapsed, interrupted, status, paths, how: str) -> int:
    """The closing notes and the summary (``how``: how the frames were processed); the exit status."""
    from .main import UsageError

    if say.suppressed:
        say.note(f"{say.suppressed} further frame warnings suppressed (see velocity.csv)")
    check = tracker.estimator.turn_check
    learnt = tracker.estimator.learnt_share
    if check.rounded and not (learnt is not None and learnt.in_use):
        say.warn(rounded_turn_warning(check, "track"))
    if args.save_stroke:
        status = max(status, _save_stroke(args, learnt, say))
    still = stationary_note(stats, gyro, args.stationary_start)
    if still:
        say.note(still)
    if interrupted:
        print("mmbvel track: interrupted; the rows written so far are kept", file=sys.stderr)
    text = summary(stats, tracker, args, gyro, elapsed, how, paths)
    empty = stats.frames == 0 and not interrupted
    code = 2 if empty else 130 if interrupted else status
    if say.live is not None:
        say.live.finish(text, code)
    if empty:
        raise UsageError(f"no frames could be taken from {args.input!r}")
    return code


def _save_stroke(args, learnt, say) -> int:
    """--save-stroke: the sensor file with the learnt turn share as its calibration; the exit status it adds."""
    import datetime
    from dataclasses import replace

    from ..io import Calibrated, write_sensor_file

    if learnt is None or not learnt.in_use:
        why = ("no turn share is learnt with --stroke, --no-learn-stroke or a cam in the sensor file"
               if learnt is None else learnt_share_line(learnt))
        say.warn(f"--save-stroke: {args.save_stroke} not written: {why}")
        return 1
    date = datetime.date.today().isoformat()
    cal = replace(args.sensor.calibration, turn_share=Calibrated(learnt.turn_share, learnt.sigma, str(args.input), date))
    kind = "cam" if learnt.unlocked else "locked-cam"
    s = replace(args.sensor, stroke=kind, turn_share=None, path=None, calibration=cal)
    try:
        write_sensor_file(args.save_stroke, s, overwrite=args.overwrite,
                          header=f"The turn share learnt by `mmbvel track` from {args.input}, {date}.")
    except (FileExistsError, OSError) as exc:
        say.warn(f"--save-stroke: {exc}")
        return 1
    say.note(f"wrote {args.save_stroke}: {'an unlocked' if learnt.unlocked else 'a locked'} cam of turn share "
             f"{learnt.turn_share:.3f} +- {learnt.sigma:.3f}")
    return 0
