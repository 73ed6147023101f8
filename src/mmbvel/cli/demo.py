"""``mmbvel demo``: simulate a short drive over a real road photo, estimate every frame, show the result.

The drive accelerates from about 10 to 90 km/h while the lateral speed
swings within +-4 km/h; each frame is a consecutive view of one ground (the
ground origin moves with the speed between frames). The command prints a
table and a summary, and writes one frame, its spectrum, the speed trace and
a CSV into the output folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

from .. import DEFAULT_METHOD, METHODS

_HELP = "simulate a short drive over a road photo and estimate its velocity frame by frame"

_DESCRIPTION = """\
Simulate a short drive over a bundled road photograph with a modulated-
motion-blur camera, estimate (u, v) from every frame with one Estimator, and
compare with the truth. The drive accelerates from about 10 to 90 km/h with a
lateral speed swinging within +-4 km/h; consecutive frames see consecutive
patches of one ground, and the speed changes during each exposure as well.
The estimates are corrected for that change (mmbvel.tracking.ExposureCorrector,
as `mmbvel track --exposure` does). Speeds are in km/h (the unit of --vc).

Prints a table (frame, t, true and estimated u and v with their sigmas,
valid) and a summary, and writes into --out: one mid-drive frame
(frame_NNN.png, lossless), spectrum.png (that frame, its power spectrum with
the fitted and true ridge lines, the blur path), speeds.png (u and v over
time) and velocity.csv. The plots need matplotlib (pip install
'mmbvel[plot]'); without it the table and the CSV are still produced.
"""

_U_START, _U_END = 10.0, 90.0  # km/h
_V_AMPLITUDE = 4.0  # km/h
_V_PERIODS = 1.5  # lateral swings over the drive
_HALF_STROKE_PX = 40.0
_KMH = 1.0 / 3.6  # m/s per km/h
_G = 9.8


def add_parser(sub) -> argparse.ArgumentParser:
    """Register ``demo`` on the subparsers of the ``mmbvel`` command."""
    from ..sim import list_textures

    p = sub.add_parser(
        "demo",
        help=_HELP,
        description=_DESCRIPTION,
        epilog="bundled textures: " + ", ".join(list_textures()) + ", procedural",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--texture", default="polyhaven_asphalt_02", metavar="NAME",
                   help="bundled road photo, 'procedural', or an image file (default: %(default)s)")
    p.add_argument("--frames", type=int, default=60, metavar="N", help="number of frames (default: %(default)s)")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate in frames/s (default: %(default)s)")
    p.add_argument("--vc", type=float, default=25.0, help="modulation speed in km/h (default: %(default)s)")
    p.add_argument("--noise", type=float, default=2.0, metavar="SIGMA",
                   help="sensor noise, standard deviation in 8-bit grey levels (default: %(default)s)")
    p.add_argument("--method", choices=METHODS, default=DEFAULT_METHOD,
                   help="estimator method (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="random seed: noise and start position (default: %(default)s)")
    p.add_argument("--out", type=Path, default=Path("mmbvel-demo"), metavar="DIR",
                   help="output folder, created if missing (default: ./%(default)s)")
    p.set_defaults(run=run)
    return p


def speed_profile(n_frames: int, fps: float, *, rates: bool = False):
    """Times (s) and the true (u, v) in km/h of the demo drive.

    u rises from 10 to 90 km/h along a half cosine (smooth start and end);
    v is a sinusoid of amplitude 4 km/h with 1.5 periods over the drive.
    With ``rates``, also du/dt and dv/dt (km/h per second), which the frames'
    exposures see.
    """
    import numpy as np

    k = np.arange(n_frames)
    t = k / fps
    x = k / (n_frames - 1) if n_frames > 1 else np.zeros(n_frames)
    u = _U_START + (_U_END - _U_START) * 0.5 * (1.0 - np.cos(np.pi * x))
    v = _V_AMPLITUDE * np.sin(2.0 * np.pi * _V_PERIODS * x)
    if not rates:
        return t, u, v
    dxdt = fps / (n_frames - 1) if n_frames > 1 else 0.0
    du = (_U_END - _U_START) * 0.5 * np.pi * np.sin(np.pi * x) * dxdt
    dv = _V_AMPLITUDE * 2.0 * np.pi * _V_PERIODS * np.cos(2.0 * np.pi * _V_PERIODS * x) * dxdt
    return t, u, v, du, dv


def _dynamics_limits(n_frames: int, fps: float):
    """Acceleration limits (in g) for the constrained methods that admit this drive.

    The demo squeezes 10 -> 90 km/h into a few seconds, far beyond the
    paper's 0.3 g; the constraints are told the drive's own peak
    accelerations (with a margin) so they do not reject the truth.
    """
    if n_frames < 2:
        return 0.3, 1.3
    span = (n_frames - 1) / fps
    a_u = (_U_END - _U_START) * 0.5 * math.pi / span * _KMH / _G
    a_v = _V_AMPLITUDE * 2.0 * math.pi * _V_PERIODS / span * _KMH / _G
    return max(0.3, 1.5 * a_u), max(1.3, 1.5 * a_v)


def _load_texture(name: str, seed: int):
    from ..sim import list_textures, load_texture
    from .main import UsageError

    if name != "procedural" and name not in list_textures() and not Path(name).is_file():
        raise UsageError(
            f"unknown texture {name!r}; choose one of {', '.join(list_textures())}, procedural, or an image file"
        )
    try:
        return load_texture(name, seed=seed)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _check_args(args) -> None:
    from .main import UsageError

    if args.frames < 1:
        raise UsageError(f"--frames must be at least 1, got {args.frames}")
    if not (args.fps > 0 and math.isfinite(args.fps)):
        raise UsageError(f"--fps must be a positive number, got {args.fps}")
    if not (args.vc > 0 and math.isfinite(args.vc)):
        raise UsageError(f"--vc must be a positive number, got {args.vc}")
    if not (args.noise >= 0 and math.isfinite(args.noise)):
        raise UsageError(f"--noise must be >= 0, got {args.noise}")


def _progress(iterable, total):
    """A tqdm bar on stderr when stderr is a terminal and tqdm is installed; else the iterable itself."""
    if not (hasattr(sys.stderr, "isatty") and sys.stderr.isatty()):
        return iterable
    try:
        from tqdm import tqdm
    except ImportError:
        return iterable
    return tqdm(iterable, total=total, file=sys.stderr, unit="frame", leave=False)


def _num(x, width=7, digits=2):
    return f"{'-':>{width}}" if x is None else f"{x:{width}.{digits}f}"


def _table(t, u, v, results):
    yield (f"{'frame':>5} {'t':>6} {'u_true':>7} {'u_est':>7} {'sigma_u':>7} "
           f"{'v_true':>7} {'v_est':>7} {'sigma_v':>7}  valid")
    for k, r in enumerate(results):
        mark = "yes" if r.valid else f"no: {r.error}"
        yield (f"{k:5d} {t[k]:6.3f} {_num(u[k])} {_num(r.u)} {_num(r.sigma_u)} "
               f"{_num(v[k])} {_num(r.v)} {_num(r.sigma_v)}  {mark}")


def _summary(u, v, results) -> str:
    import numpy as np

    ok = [k for k, r in enumerate(results) if r.valid]
    n = len(results)
    if not ok:
        return f"valid frames: 0/{n}; nothing to compare"
    eu = np.array([abs(results[k].u - u[k]) for k in ok])
    ev = np.array([abs(results[k].v - v[k]) for k in ok])
    pct = np.array([abs(results[k].u - u[k]) / u[k] for k in ok]) * 100.0
    return (
        f"mean |u error| {eu.mean():.2f} km/h ({pct.mean():.2f} %), max {eu.max():.2f} km/h; "
        f"mean |v error| {ev.mean():.2f} km/h, max {ev.max():.2f} km/h; "
        f"valid {len(ok)}/{n} ({100.0 * len(ok) / n:.0f} %)"
    )


def _write_csv(path: Path, t, u, v, results) -> None:
    import csv

    def cell(x):
        return "" if x is None else f"{x:.6g}"

    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "u_true", "v_true", "u", "v", "sigma_u", "sigma_v", "valid"])
        for k, r in enumerate(results):
            w.writerow([f"{t[k]:.6g}", f"{u[k]:.6g}", f"{v[k]:.6g}", cell(r.u), cell(r.v),
                        cell(r.sigma_u), cell(r.sigma_v), "true" if r.valid else "false"])


def _have_matplotlib() -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec("matplotlib") is not None
    except ValueError:  # a module object without a spec stands in for it
        return False


def run(args) -> int:
    """Run the demo drive; returns the exit status (0, or 2 for bad arguments via UsageError)."""
    from ..sim import SensorConfig

    _check_args(args)
    texture = _load_texture(args.texture, args.seed)
    out = _make_out(Path(args.out))
    n, fps, vc = args.frames, args.fps, args.vc
    t, u, v, du, dv = speed_profile(n, fps, rates=True)
    sensor = SensorConfig(vc=vc, noise_sigma=args.noise, speed_unit="km/h").with_half_stroke(_HALF_STROKE_PX)
    results, mid_frame, elapsed = _drive(args, texture, sensor, (t, u, v, du, dv))

    print(f"mmbvel demo: {n} frames at {fps:g} fps, texture {args.texture}, vc {vc:g} km/h, "
          f"half-stroke {_HALF_STROKE_PX:g} px, noise {args.noise:g}, method {args.method}, seed {args.seed}")
    print("speeds in km/h, t in s")
    for line in _table(t, u, v, results):
        print(line)
    print(_summary(u, v, results))
    print(f"rendered and estimated {n} frames in {elapsed:.2f} s")

    written = _write_outputs(out, (t, u, v), results, mid_frame, vc)
    print("wrote:")
    for p in written:
        print(f"  {p}")
    return 0


def _make_out(out: Path) -> Path:
    """Create the output folder (a UsageError when it cannot be) and return it."""
    from .main import UsageError

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create output folder {str(out)!r}: {exc.strerror}") from None
    return out


def _drive(args, texture, sensor, profile):
    """Render each frame of the drive over ``texture`` and estimate it with one Estimator.

    Parameters
    ----------
    args : argparse.Namespace
        The demo's arguments (frames, fps, vc, method, seed).
    texture : ndarray
        The ground.
    sensor : SensorConfig
        The camera, in km/h.
    profile : tuple of ndarray
        ``(t, u, v, du, dv)`` of :func:`speed_profile` with ``rates=True``.

    Returns
    -------
    results : list of EstimateResult
        One per frame, the valid ones corrected for the speed change during
        their exposure.
    mid_frame : ndarray
        The frame at the middle of the drive (index ``n // 2``).
    elapsed : float
        Seconds the rendering and estimation took.
    """
    import numpy as np

    from .. import Estimator
    from ..sim import MotionState, render_frame
    from ..tracking import ExposureCorrector

    t, u, v, du, dv = profile
    n, fps, vc = args.frames, args.fps, args.vc
    max_accel, max_lat = _dynamics_limits(n, fps)
    est = Estimator(vc, args.method, speed_unit="km/h", frame_interval=1.0 / fps,
                    max_accel=max_accel, max_lateral_accel=max_lat)
    # the speed changes during each exposure (up to 1.8 g here); the stream's own estimates undo its lean
    during = ExposureCorrector(vc, sensor.exposure, speed_unit="km/h")
    rng = np.random.default_rng(args.seed)
    th, tw = texture.shape
    ox, oy = float(rng.uniform(0, tw)), float(rng.uniform(0, th))
    step = sensor.scale * _KMH / fps  # pixels of ground per frame per km/h
    mid = n // 2
    mid_frame = None
    results = []

    t0 = time.perf_counter()
    for k in _progress(range(n), n):
        motion = MotionState(u=float(u[k]), v=float(v[k]), origin=(ox, oy), accel_u=float(du[k]),
                             accel_v=float(dv[k]))
        frame = render_frame(texture, sensor, motion, rng=rng)
        r = est.estimate(frame)
        if r.valid:
            uc, vc_ = during.correct(float(t[k]), r.u, r.v)
            r = dataclasses.replace(r, u=uc, v=vc_)
        results.append(r)
        if k == mid:
            mid_frame = frame
        # the ground moves by (u, v) relative to the sensor: the view's origin moves back
        ox -= float(u[k]) * step
        oy -= float(v[k]) * step
    return results, mid_frame, time.perf_counter() - t0


def _write_outputs(out: Path, truth, results, mid_frame, vc: float) -> list:
    """Write the mid-drive frame, velocity.csv and, with matplotlib, spectrum.png and speeds.png.

    Parameters
    ----------
    out : pathlib.Path
        The output folder.
    truth : tuple of ndarray
        ``(t, u, v)``: the frame times and the true speeds (km/h).
    results : list of EstimateResult
        One per frame.
    mid_frame : ndarray
        The frame at index ``len(results) // 2``.
    vc : float
        Modulation speed, km/h.

    Returns
    -------
    list of pathlib.Path
        The files written, in order.
    """
    from ..io import write_frame

    t, u, v = truth
    mid = len(results) // 2
    written = []
    frame_path = out / f"frame_{mid:03d}.png"
    write_frame(frame_path, mid_frame)
    written.append(frame_path)
    csv_path = out / "velocity.csv"
    _write_csv(csv_path, t, u, v, results)
    written.append(csv_path)

    if _have_matplotlib():
        from .. import plot

        written.append(plot.plot_frame_spectrum(
            mid_frame, results[mid], vc, out / "spectrum.png", true_uv=(float(u[mid]), float(v[mid])),
            half_stroke_px=_HALF_STROKE_PX, unit="km/h",
        ))
        written.append(plot.plot_speeds(
            t, u, v, [r.u for r in results], [r.v for r in results],
            [r.sigma_u for r in results], [r.sigma_v for r in results], out / "speeds.png", unit="km/h",
        ))
    else:
        print("mmbvel demo: plots skipped, matplotlib is not installed (pip install 'mmbvel[plot]')", file=sys.stderr)
    return written
