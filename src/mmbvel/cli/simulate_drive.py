"""``mmbvel simulate-drive``: render a whole drive as MMB frames, with ground truth, gyro and wheel-encoder logs."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from ._common import GROUND_CHOICES, finite_float, positive_float, progress
from ._sensor import apply_sensor_to_render

_HELP = """\
Drive a vehicle over a large ground tiled from a real road photo and record
what an MMB camera under it sees, frame by frame, together with the ground
truth, a gyro and a wheel encoder (paper Sec. V-E-4, Figs. 25-26).

The motion is a built-in --scenario or a --motion log:
  straight  speed steps 20-90 km/h on a straight road (<= 0.3 g), 66 s
  circle1   a 20 m circle at 20 km/h, once (Fig. 25), 23 s
  circle5   the same circle five times (Fig. 26), 113 s
  urban     a 1.6 km loop of city blocks at 20-50 km/h with side-slip, 150 s
  --motion highway   the bundled comma2k19 highway log (60 s, MIT, comma.ai)
  --motion FILE.csv  columns t,u,v,yaw_rate (s, m/s forward, m/s left,
                     rad/s counter-clockwise) or the comma2k19 columns
Use --duration to keep only the first seconds.

Speed: a frame renders in 5-20 ms; a frame whose turn during the exposure
is rendered (|w| T r > --yaw-threshold, e.g. all of a circle) takes about
0.2 s.

Frames and signs: world X, Y (m), heading counter-clockwise from +X; body x
forward, y left. Image +x points to the vehicle's rear, image +y to its
right, so the estimator's (u, v) are the camera point's forward and leftward
speed. --mount-rotation DEG turns the camera on its bracket, counter-clockwise
seen from above (track it with the same --mount-rotation). Frame k is
stamped t = k/fps, the middle of its exposure. All speeds are in m/s (vc
too: 25 km/h = 6.944 m/s).

Written to --out DIR:
  frames/frame_000000.png ...   the MMB frames
  truth.csv      t,u,v,yaw_rate,x,y,heading (CG; + u_cam,v_cam of the camera point)
  gyro.csv       t,yaw_rate   at --gyro-rate, with bias and white noise
  encoder.csv    t,speed      at the frame rate: u (1 + slip) + noise, no lateral part
  frames_unmodulated/ ...       with --baseline-frames: a camera without stroke
  sensor.toml    the sensor rendered, as a sensor file (mmbvel track --config)
  drive.json     every setting

Examples:
  mmbvel simulate-drive --scenario circle1 --out drives/circle1
  mmbvel simulate-drive --motion highway --duration 10 --baseline-frames --out drives/hw
"""


def add_parser(sub):
    from ..sim import SCENARIOS

    p = sub.add_parser("simulate-drive", help="render a drive: MMB frames, truth, gyro and encoder logs",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--scenario", choices=SCENARIOS, help="a built-in drive")
    src.add_argument("--motion", metavar="CSV", help="a motion log (CSV), or 'highway' for the bundled one")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder (must be empty or new)")
    p.add_argument("--overwrite", action="store_true", help="write into a non-empty --out, replacing its drive files")
    p.add_argument("--rosbag", metavar="PATH", help="also write the frames and the gyro as a ROS 2 bag (MCAP): "
                   "/mmbvel/image_raw (mono8 Image) and /imu, stamped from 1.7e9 s (mmbvel track PATH --imu-topic /imu)")
    p.add_argument("--standstill", metavar="S", type=float, default=0.0,
                   help="stand still for S seconds first, then start from rest at 0.2 g (for the gyro bias; "
                        "mmbvel track --stationary-start S)")
    p.add_argument("--duration", metavar="S", type=positive_float("--duration"), help="keep only the first seconds of the motion")
    p.add_argument("--config", metavar="SENSOR.toml",
                   help="render the sensor of this file: its (calibrated) vc, stroke, exposure, frame rate, mount "
                        "rotation and camera offset; a flag given here overrides it")
    p.add_argument("--fps", metavar="HZ", type=positive_float("--fps"), default=None, help="frame rate (default 30)")
    p.add_argument("--vc", metavar="M/S", type=positive_float("--vc"), default=None,
                   help="modulation speed, m/s (default 6.944 = 25 km/h)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--half-stroke", type=positive_float("--half-stroke"), metavar="PX", help="stroke amplitude vc*T/2 in pixels (default 40)")
    g.add_argument("--exposure", type=positive_float("--exposure"), metavar="S", help="exposure time, s (instead of --half-stroke)")
    p.add_argument("--scale", metavar="PX/M", type=positive_float("--scale"), default=1000.0, help="pixels per metre of ground (default 1000)")
    p.add_argument("--size", metavar="WxH", default="256x192", help="frame size WxH (default 256x192)")
    p.add_argument("--noise", metavar="SIGMA", type=finite_float("--noise"), default=2.0, help="sensor noise sigma, 8-bit grey levels (default 2)")
    p.add_argument("--bit-depth", type=int, default=8, choices=(8, 16), help="frame bit depth (default 8)")
    p.add_argument("--profile", default=None, choices=("triangle", "cam"), help="stroke profile (default triangle)")
    p.add_argument("--turn-fraction", metavar="F", type=finite_float("--turn-fraction"), default=None,
                   help="share of the exposure the cam takes to turn (0-0.5; default 0)")
    p.add_argument("--phase", metavar="P", type=finite_float("--phase"), default=0.0, help="stroke phase against the exposure, periods")
    p.add_argument("--phase-drift", metavar="P", type=finite_float("--phase-drift"), default=0.0,
                   help="periods the stroke's phase moves by a frame: a stroke not locked to the frames (default 0)")
    p.add_argument("--texture", metavar="NAME", default="polyhaven_asphalt_02", help="bundled texture name, 'procedural', or an image file (default polyhaven_asphalt_02)")
    p.add_argument("--camera-offset", nargs=2, type=finite_float("--camera-offset"), default=None, metavar=("X", "Y"),
                   help="camera position from the CG in the body frame, m forward and left (default 0 0)")
    p.add_argument("--mount-rotation", metavar="DEG", type=finite_float("--mount-rotation"), default=None,
                   help="the camera turned on its bracket, degrees counter-clockwise seen from above, as "
                        "mmbvel track --mount-rotation takes it (default 0: image +x = vehicle rear)")
    p.add_argument("--ground", choices=GROUND_CHOICES, default="tiled",
                   help="the ground: the texture tiled over the plane (default; it repeats every texture's width, "
                        "1.02 m for a bundled photo) or laid in cells each shifted at random and blended at the "
                        "edges (a ground that does not repeat)")
    p.add_argument("--seed", metavar="N", type=int, default=0, help="seed of the texture start point and all noise (default 0)")
    p.add_argument("--gyro-rate", metavar="HZ", type=positive_float("--gyro-rate"), default=100.0, help="gyro sample rate, Hz (default 100)")
    p.add_argument("--gyro-bias", metavar="RAD/S", type=finite_float("--gyro-bias"), default=0.002, help="gyro bias, rad/s (default 0.002; removed by a --standstill)")
    p.add_argument("--gyro-noise", metavar="RAD/S", type=finite_float("--gyro-noise"), default=0.0012,
                   help="gyro white noise sigma per sample, rad/s (default 0.0012: an automotive-grade MEMS part, "
                        "about 0.01 deg/s/sqrt(Hz) at 100 Hz; a consumer-grade one is about 0.005)")
    p.add_argument("--encoder-noise", metavar="M/S", type=finite_float("--encoder-noise"), default=0.05, help="wheel-speed noise sigma, m/s (default 0.05)")
    p.add_argument("--baseline-frames", action="store_true", help="also render an unmodulated camera into frames_unmodulated/")
    p.add_argument("--baseline-exposure", type=positive_float("--baseline-exposure"), default=0.001, metavar="S",
                   help="exposure of the unmodulated camera, s (default 0.001)")
    p.add_argument("--yaw-threshold", type=finite_float("--yaw-threshold"), default=0.25, metavar="PX",
                   help="render the turn during an exposure when it moves the corners by more than PX (default 0.25; 0 = always)")
    p.add_argument("--max-step", type=positive_float("--max-step"), default=0.25, metavar="PX",
                   help="largest path step of the time integration, px (default 0.25; at most 0.5)")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    """Render the drive the arguments describe into --out; returns the exit status (0; UsageError for 2)."""
    out = Path(args.out)
    _check_out(out, args.overwrite)
    args.speed_unit = "m/s"  # a drive is rendered in m/s: the file's vc is taken in it
    base = apply_sensor_to_render(args, vc_default=25.0 / 3.6)
    shape = _frame_shape(args.size)
    sim, gyro, encoder = _simulator(args, _motion(args), shape)
    frames_dir = out / "frames"
    base_dir = out / "frames_unmodulated"
    if args.overwrite:
        # only this command's own files: stale frames of a longer earlier drive would mislead
        for d in (frames_dir, base_dir):
            if d.is_dir():
                for f in d.glob("frame_*.png"):
                    f.unlink()
    out.mkdir(parents=True, exist_ok=True)
    _write_logs(out, args, sim, gyro, encoder)
    _write_sensor(out / "sensor.toml", sim, base)
    elapsed = _render(sim, frames_dir, base_dir if args.baseline_frames else None)
    if args.rosbag:
        _write_bag(args.rosbag, frames_dir, sim, gyro, args.overwrite)
    _print_summary(out, sim, elapsed, args.standstill)
    return 0


def _check_out(out: Path, overwrite: bool) -> None:
    """Refuse an --out that is a file, or a non-empty folder without --overwrite."""
    from .main import UsageError

    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a file, not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise UsageError(f"--out {str(out)!r} is not empty; pass --overwrite to replace the drive in it")


def _motion(args):
    """The drive's motion: the scenario or log, cut to --duration, after a --standstill.

    Returns
    -------
    DriveMotion

    Raises
    ------
    UsageError
        For a bad --motion log, --duration or --standstill.
    """
    from ..sim import load_motion, scenario_motion
    from .main import UsageError

    try:
        motion = scenario_motion(args.scenario) if args.scenario else load_motion(args.motion)
    except ValueError as exc:  # LogFormatError too: it names the file and line
        raise UsageError(f"--motion: {exc}") from None
    if args.duration is not None:
        if args.duration > motion.duration + 1e-9:
            raise UsageError(f"--duration {args.duration:g} s is longer than the motion ({motion.duration:.3f} s)")
        motion = motion.truncated(args.duration)
    if args.standstill:
        if not (args.standstill > 0 and math.isfinite(args.standstill)):
            raise UsageError(f"--standstill must be a positive number of seconds, got {args.standstill!r}")
        motion = motion.with_standstill(args.standstill)
    return motion


def _frame_shape(size: str):
    """--size ``"WxH"`` as the frame shape (H, W); a UsageError for anything else."""
    from .main import UsageError

    try:
        w, h = (int(s) for s in size.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size must look like 256x192, got {size!r}") from None
    return h, w


def _simulator(args, motion, shape):
    """The drive simulator of the arguments, with its gyro and encoder logs.

    Parameters
    ----------
    args : argparse.Namespace
        The command's arguments.
    motion : DriveMotion
        From :func:`_motion`.
    shape : (int, int)
        The frame shape (H, W).

    Returns
    -------
    sim : DriveSimulator
    gyro : dict
        ``t``, ``yaw_rate``: the gyro log, with its bias and noise.
    encoder : dict
        ``t``, ``speed``, ``slip``: the wheel-encoder log.

    Raises
    ------
    UsageError
        For settings the sensor, the texture or the simulator refuse.
    """
    from dataclasses import replace

    from ..sim import DriveSimulator, SensorConfig, load_texture
    from .main import UsageError

    try:
        sensor = SensorConfig(vc=args.vc, speed_unit="m/s", scale=args.scale, shape=shape, profile=args.profile,
                              turn_fraction=args.turn_fraction, phase=args.phase, noise_sigma=args.noise,
                              bit_depth=args.bit_depth, max_step_px=args.max_step)
        sensor = replace(sensor, exposure=args.exposure) if args.exposure else sensor.with_half_stroke(args.half_stroke or 40.0)
        texture = load_texture(args.texture, seed=args.seed)
        sim = DriveSimulator(motion, texture, sensor, fps=args.fps, camera_offset=tuple(args.camera_offset),
                             seed=args.seed, yaw_threshold_px=args.yaw_threshold,
                             baseline_exposure=args.baseline_exposure if args.baseline_frames else None,
                             phase_drift=args.phase_drift, mount_rotation_deg=args.mount_rotation,
                             ground=args.ground)
        gyro = sim.gyro(rate=args.gyro_rate, bias=args.gyro_bias, noise=args.gyro_noise)
        encoder = sim.encoder(noise=args.encoder_noise)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return sim, gyro, encoder


def _write_logs(out: Path, args, sim, gyro, encoder) -> None:
    """Write truth.csv, gyro.csv, encoder.csv and drive.json (every setting) into ``out``."""
    from ..io import write_csv_series

    write_csv_series(out / "truth.csv", sim.truth())
    write_csv_series(out / "gyro.csv", gyro)
    write_csv_series(out / "encoder.csv", {"t": encoder["t"], "speed": encoder["speed"]})
    settings = sim.settings()
    settings.update({
        "command": "mmbvel simulate-drive",
        "scenario": args.scenario,
        "motion": args.motion,
        "texture": args.texture,
        "gyro": {"rate_hz": args.gyro_rate, "bias_radps": args.gyro_bias, "noise_radps": args.gyro_noise},
        "encoder": {"noise_mps": args.encoder_noise, "rate_hz": args.fps,
                    "slip_model": "0.015 + 0.005 tanh(z(t)) + 0.04 clip(du/dt / g, -0.5, 0.5), z a smooth unit random drift (0.01-0.2 Hz)",
                    "slip_min": float(encoder["slip"].min()), "slip_max": float(encoder["slip"].max())},
        "files": {"frames": "frames/frame_%06d.png", "truth": "truth.csv", "gyro": "gyro.csv", "encoder": "encoder.csv",
                  "baseline_frames": "frames_unmodulated/frame_%06d.png" if args.baseline_frames else None},
    })
    (out / "drive.json").write_text(json.dumps(settings, indent=2) + "\n")


def _render(sim, frames_dir: Path, base_dir: Path | None) -> float:
    """Render every frame into ``frames_dir`` (and the unmodulated ones into ``base_dir``); returns the seconds taken."""
    from ..io import write_frame

    start = time.perf_counter()
    frames_dir.mkdir(exist_ok=True)
    if base_dir is not None:
        base_dir.mkdir(exist_ok=True)
    for fr in progress(sim.frames(), desc="rendering", total=len(sim)):
        write_frame(frames_dir / f"frame_{fr.index:06d}.png", fr.frame)
        if fr.baseline is not None:
            write_frame(base_dir / f"frame_{fr.index:06d}.png", fr.baseline)
    return time.perf_counter() - start


def _print_summary(out: Path, sim, elapsed: float, standstill: float) -> None:
    """Print what was written (length, distance, speed range, rendering rate) and the command to track it."""
    import numpy as np

    truth = sim.truth()
    speed = np.hypot(truth["u"], truth["v"])
    print(f"wrote {len(sim)} frames to {out}/: {sim.duration:.1f} s, {sim.distance:.0f} m, speed "
          f"{speed.min():.2f}-{speed.max():.2f} m/s ({speed.min() * 3.6:.0f}-{speed.max() * 3.6:.0f} km/h), "
          f"{len(sim) / max(elapsed, 1e-9):.1f} frames/s")
    print(f"track it with: mmbvel track {out}/frames --config {out}/sensor.toml --gyro {out}/gyro.csv"
          + (f" --stationary-start {standstill:g}" if standstill else "") + f" -o {out}/track")
    sys.stdout.flush()


def rendered_sensor(sim, base=None):
    """The sensor file of the sensor a :class:`~mmbvel.sim.DriveSimulator` renders (its outputs from ``base``).

    A cam whose phase moves from frame to frame is ``"cam"``; one at phase 0
    in every frame ``"locked-cam"``; any other fixed phase is ``"cam"`` too
    (the locked model starts every frame at the bottom of the stroke).
    """
    from ..io import Outputs, SensorFile

    sensor = sim.sensor
    share = float(sensor.turn_fraction) if sensor.profile == "cam" else None
    if share is None:
        stroke = "triangle"
    else:
        stroke = "locked-cam" if sim.phase_drift == 0 and sensor.phase % 1.0 == 0 else "cam"
    return SensorFile(vc=float(sensor.vc), speed_unit="m/s", stroke=stroke, turn_share=share,
                      exposure=float(sensor.exposure), fps=float(sim.fps), rotation_deg=float(sim.mount_rotation_deg),
                      camera_offset=tuple(float(x) for x in sim.camera_offset),
                      outputs=base.outputs if base is not None else Outputs())


def _write_sensor(path, sim, base) -> None:
    from ..io import write_sensor_file

    write_sensor_file(path, rendered_sensor(sim, base), overwrite=True,
                      header="The sensor `mmbvel simulate-drive` rendered: its true vc, stroke, exposure and mount.")


#: the ROS clock of a simulated drive's t = 0 (a plausible epoch time, so that stamps look like a recording's)
BAG_T0 = 1_700_000_000.0


def _write_bag(path, frames_dir: Path, sim, gyro, overwrite: bool) -> None:
    """The rendered frames (read back from frames_dir) and the gyro as a ROS 2 bag at ``path``."""
    import shutil

    from ..io import read_frame, write_frames_bag
    from .main import UsageError

    p = Path(path)
    if p.exists():
        if not overwrite:
            raise UsageError(f"--rosbag {p} exists; pass --overwrite to replace it")
        shutil.rmtree(p) if p.is_dir() else p.unlink()
    try:
        frames = ((float(t), read_frame(frames_dir / f"frame_{k:06d}.png")) for k, t in enumerate(sim.times))
        n = write_frames_bag(p, frames, gyro, t0=BAG_T0)
    except ImportError:
        raise UsageError("--rosbag needs rosbags: pip install 'mmbvel[ros]'") from None
    print(f"wrote {p}: {n} images on /mmbvel/image_raw and {len(gyro['t'])} on /imu")
