"""``mmbvel simulate``: render modulated-motion-blur frames of a known velocity."""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from ._common import finite_float, positive_float
from ._sensor import apply_sensor_to_render

_HELP = """\
Render one frame (or --frames N consecutive frames) of a ground texture seen
by an MMB camera moving at (u, v), by exact time integration of the image
model I(x,y) = 1/T int L0(x - x_t, y - y_t) dt with x_t = u t,
y_t = v t + m(t), m the up-and-back stroke at speed vc.

u, v and vc share --speed-unit (km/h by default). u is the ground's speed
along +x (columns), v along +y (rows, downward). The stroke length is set by
--half-stroke in pixels (vc*T/2*scale) or by --exposure in seconds.

Examples:
  mmbvel simulate --u 40 --v 2 --vc 25 -o frame.png
  mmbvel simulate --u 60 --vc 25 --profile cam --turn-fraction 0.1 --noise 2 -o f.png
  mmbvel simulate --u 30 --vc 25 --frames 10 --fps 30 -o frames/
  mmbvel simulate --u 20 --vc 25 --accel-u 10 --frames 30 --exposure 0.0115 -o faster/   # speeding up at 10 km/h a second
"""


def add_parser(sub):
    p = sub.add_parser("simulate", help="render MMB frames of a known velocity", description=_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-o", "--out", required=True, help="output PNG/TIFF file, or a folder with --frames")
    p.add_argument("--u", type=finite_float("--u"), required=True, help="longitudinal ground speed (>= 0)")
    p.add_argument("--v", type=finite_float("--v"), default=0.0, help="lateral ground speed, + moves the pattern down the image (default 0)")
    p.add_argument("--config", metavar="SENSOR.toml", help="a sensor file: its (calibrated) vc and unit, stroke, "
                   "exposure and frame rate (the flags given override it)")
    p.add_argument("--vc", type=positive_float("--vc"), default=None, help="modulation speed (default: the sensor file's, else 25)")
    p.add_argument("--speed-unit", default=None, choices=("km/h", "m/s", "mph"),
                   help="unit of u, v, vc (default: the sensor file's, else km/h)")
    p.add_argument("--texture", default="polyhaven_asphalt_02", help="bundled texture name, 'procedural', or an image file (default polyhaven_asphalt_02)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--half-stroke", type=positive_float("--half-stroke"), help="stroke amplitude vc*T/2 in pixels (default 40)")
    g.add_argument("--exposure", type=positive_float("--exposure"), help="exposure time in seconds")
    p.add_argument("--scale", type=positive_float("--scale"), default=1000.0, help="pixels per metre of ground (default 1000)")
    p.add_argument("--size", default="256x192", help="frame size WxH (default 256x192)")
    p.add_argument("--profile", default=None, choices=("triangle", "cam"),
                   help="stroke profile (default: a sensor file's cam, else triangle)")
    p.add_argument("--turn-fraction", type=finite_float("--turn-fraction"), default=None,
                   help="share of the exposure the cam takes to turn (0-0.5; default: the sensor file's, else 0)")
    p.add_argument("--phase", type=finite_float("--phase"), default=0.0, help="stroke phase against the exposure, in periods")
    p.add_argument("--yaw-rate", type=finite_float("--yaw-rate"), default=0.0, help="a steady turn during the exposure, rad/s (+x toward +y): the ground still passes the image centre at (u, v)")
    p.add_argument("--accel-u", type=finite_float("--accel-u"), default=0.0, metavar="A",
                   help="du/dt, speed unit per second: u changes during each exposure and from frame to frame "
                        "(--u is the first frame's speed at mid-exposure)")
    p.add_argument("--accel-v", type=finite_float("--accel-v"), default=0.0, metavar="A", help="dv/dt, likewise")
    p.add_argument("--roll-amplitude", type=finite_float("--roll-amplitude"), default=0.0, help="roll vibration amplitude, degrees")
    p.add_argument("--roll-frequency", type=finite_float("--roll-frequency"), default=0.0, help="roll vibration frequency, Hz")
    p.add_argument("--camera-height", type=positive_float("--camera-height"), default=0.3, help="lens height above ground, m (default 0.3)")
    p.add_argument("--noise", type=finite_float("--noise"), default=0.0, help="sensor noise sigma in 8-bit grey levels")
    p.add_argument("--bit-depth", type=int, default=8, choices=(8, 16), help="output bit depth (default 8)")
    p.add_argument("--seed", type=int, default=0, help="random seed (noise, start position)")
    p.add_argument("--frames", type=int, default=1, help="number of consecutive frames (writes a folder and truth.csv)")
    p.add_argument("--fps", type=positive_float("--fps"), default=None,
                   help="frame rate for --frames (default: the sensor file's, else 30)")
    p.set_defaults(run=run)
    return p


def run(args) -> int:
    import numpy as np

    from ..io import write_frame
    from ..sim import SPEED_UNITS, MotionState, SensorConfig, load_texture, render_frame
    from .main import UsageError

    apply_sensor_to_render(args, vc_default=25.0, speed_unit_default="km/h")
    try:
        w, h = (int(s) for s in args.size.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size must look like 256x192, got {args.size!r}") from None
    if args.frames < 1:
        raise UsageError("--frames must be at least 1")
    if args.u < 0:
        print("mmbvel simulate: note: u < 0 renders the same V as |u| (a blurred frame cannot tell the direction)", file=sys.stderr)
    try:
        texture = load_texture(args.texture, seed=args.seed)
        sensor = SensorConfig(
            vc=args.vc, speed_unit=args.speed_unit, scale=args.scale, shape=(h, w), profile=args.profile,
            turn_fraction=args.turn_fraction, phase=args.phase, noise_sigma=args.noise,
            bit_depth=args.bit_depth, camera_height=args.camera_height,
        )
        if args.exposure:
            from dataclasses import replace

            sensor = replace(sensor, exposure=args.exposure)
        else:
            sensor = sensor.with_half_stroke(args.half_stroke or 40.0)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    rng = np.random.default_rng(args.seed)
    ox, oy = rng.uniform(0, texture.shape[1]), rng.uniform(0, texture.shape[0])
    out = Path(args.out)
    k = SPEED_UNITS[args.speed_unit] * args.scale / args.fps  # px of ground travel per frame per unit speed
    au, av = args.accel_u, args.accel_v
    if args.frames == 1 and out.suffix:
        motion = MotionState(u=args.u, v=args.v, yaw_rate=args.yaw_rate, roll_amplitude_deg=args.roll_amplitude,
                             roll_frequency_hz=args.roll_frequency, origin=(ox, oy), accel_u=au, accel_v=av)
        write_frame(out, render_frame(texture, sensor, motion, rng=rng))
        print(f"wrote {out} (u={args.u:g}, v={args.v:g}, vc={args.vc:g} {args.speed_unit}, half-stroke {sensor.half_stroke_px:.1f} px, exposure {sensor.exposure * 1e3:.2f} ms)")
        return 0
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for i in range(args.frames):
        t = i / args.fps
        u, v = args.u + au * t, args.v + av * t
        # the ground travels u t + au t^2 / 2 (in frames: i u + au i^2 / (2 fps)) from the first frame
        dx = i * args.u + 0.5 * au * i * t
        dy = i * args.v + 0.5 * av * i * t
        motion = MotionState(u=u, v=v, yaw_rate=args.yaw_rate, roll_amplitude_deg=args.roll_amplitude,
                             roll_frequency_hz=args.roll_frequency, roll_phase=float(rng.uniform(0, 2 * np.pi)),
                             origin=(ox - dx * k, oy - dy * k), accel_u=au, accel_v=av)
        name = f"frame_{i:05d}.png"
        write_frame(out / name, render_frame(texture, sensor, motion, rng=rng))
        rows.append((name, t, u, v))
    with open(out / "truth.csv", "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["file", "t", "u", "v"])
        wr.writerows(rows)
    print(f"wrote {args.frames} frames and truth.csv to {out}/ (half-stroke {sensor.half_stroke_px:.1f} px)")
    return 0
