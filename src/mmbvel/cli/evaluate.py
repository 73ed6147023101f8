"""``mmbvel evaluate``: a track's velocity and position errors against a drive's truth, beside the baselines."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ._common import jsonable, positive_float

_HELP = """\
Compare what `mmbvel track` wrote (TRACK_DIR/velocity.csv, trajectory.tum)
with the ground truth of a drive (DRIVE_DIR/truth.csv) and with two
dead-reckoning baselines that use the same gyro (DRIVE_DIR/gyro.csv):

  encoder            wheel speed (DRIVE_DIR/encoder.csv) forward, no lateral
                     velocity: the paper's "Encoder" row of Table VI
  phase correlation  cv2.phaseCorrelate of consecutive frames of
                     DRIVE_DIR/frames_unmodulated/ (short exposure, no
                     modulation), when they exist; needs fps and scale (px/m)
                     in DRIVE_DIR/drive.json. A pair is invalid when its
                     response or its peak-to-sidelobe ratio is low (the
                     frames share no ground); a shift of more than half the
                     field of view that still overlaps wraps around unseen:
                     the report counts those pairs from the truth

Prints per-frame velocity errors (like the paper's Tables IV and V),
position errors (mean / RMSE / max in m and the largest error as % of the
distance so far, like Table VI, with the paper's numbers quoted for
context), how honest velocity.csv's sigmas are (the share of frames with
|error| within 1, 2 and 3 sigma, 68 / 95 / 99.7 % for a Gaussian, and the
median |error| / sigma, 0.67; the filter's mean normalised innovation
squared from the nis column, 2 where its model holds; how often the path's
error lies inside the 2-sigma ellipse of the pose sigmas, 86.5 % for a
Gaussian), and the targets:
mean |u error| <= 0.7 % of u, mean |v error| <= 0.07 m/s, >= 98 % valid
frames, position error < 0.2 % of the distance travelled at every moment
after the first 10 m, and a maximum position error at most half the
encoder's. Writes DIR/evaluation.json and, with matplotlib, speed.png,
lateral_speed.png, paths.png, error_over_distance.png and
sigma_calibration.png (observed against expected coverage).

Units: m, s, rad, m/s; world X, Y, heading counter-clockwise from +X; body u
forward, v left. velocity.csv is in the unit of vc: m/s unless --speed-unit
says otherwise. The trajectory is moved rigidly so that its first pose is the
truth's at that time (dead reckoning cannot know the start); --no-align
compares it as written. Exit status: 0 done (1 with --strict when a target
is missed), 2 for missing or malformed input.
"""

_PAPER_TABLE_VI = {  # Lee, Kim & Kim 2017, Table VI: urban drive of 2.95 km, metres
    "distance_m": 2950.0,
    "MMB": {"mean": 3.24, "rmse": 3.91, "max": 8.0},
    "MVO": {"mean": 24.22, "rmse": 31.59, "max": 82.0},
    "SVO": {"mean": 4.88, "rmse": 5.61, "max": 12.0},
    "Encoder": {"mean": 5.88, "rmse": 7.35, "max": 18.0},
}
_PAPER_TABLE_IV = {  # band (km/h) -> average error km/h, std km/h, average % error
    (0, 20): (0.35, 0.33, 1.72), (20, 40): (0.73, 0.23, 2.01), (40, 60): (0.97, 0.36, 2.15),
    (60, 80): (1.42, 0.50, 2.03), (80, 100): (2.13, 0.95, 2.35),
}

TARGETS = {
    "u_percent": 0.7,  # mean |u error|, % of u
    "v_abs": 0.07,  # mean |v error|, m/s
    "valid": 0.98,  # fraction of valid frames
    "distance_percent": 0.2,  # position error, % of the distance so far (after min_distance)
    "encoder_ratio": 0.5,  # MMB max position error / encoder max position error
}

_FRAME_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".pgm", ".bmp")


def add_parser(sub):
    p = sub.add_parser(
        "evaluate",
        help="errors of a track against a drive's truth, beside the encoder and phase-correlation baselines",
        description=_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("drive_dir", metavar="DRIVE_DIR", help="truth.csv, gyro.csv, encoder.csv [, drive.json, frames_unmodulated/]")
    p.add_argument("track_dir", metavar="TRACK_DIR", help="velocity.csv and trajectory.tum from `mmbvel track`")
    p.add_argument("--out", metavar="DIR", help="where evaluation.json and the plots go (default: TRACK_DIR)")
    p.add_argument("--speed-unit", default=None, choices=("m/s", "km/h", "mph"),
                   help="unit of velocity.csv, i.e. of the tracker's vc (default: the sensor file's, else m/s)")
    p.add_argument("--config", metavar="SENSOR.toml",
                   help="the sensor file the drive was tracked with: its speed unit is velocity.csv's")
    p.add_argument("--no-plots", action="store_true", help="write evaluation.json only")
    p.add_argument("--no-align", action="store_true", help="compare trajectory.tum as written, without moving its start onto the truth")
    p.add_argument("--velocity-at", default="cg", choices=("cg", "camera"),
                   help="the point velocity.csv describes: cg (default, like truth.csv) or camera "
                        "(moved to the CG with drive.json's camera offset and the gyro)")
    p.add_argument("--min-response", type=positive_float("--min-response"), default=0.1,
                   help="phase-correlation pairs with a lower response are invalid (default 0.1)")
    p.add_argument("--min-peak-ratio", type=float, default=15.0,
                   help="... or a lower peak-to-sidelobe ratio (default 15; 0: response only)")
    p.add_argument("--min-distance", type=positive_float("--min-distance"), default=10.0,
                   help="the error-over-distance check starts after this many metres (default 10)")
    p.add_argument("--no-phase-correlation", action="store_true", help="skip the phase-correlation baseline")
    p.add_argument("--strict", action="store_true", help="exit 1 when a target is missed")
    p.add_argument("--stationary-start", metavar="S", type=float, default=0.0,
                   help="remove the gyro's mean over the first S seconds (standing still) before the baselines "
                        "dead-reckon, as `mmbvel track --stationary-start S` does")
    p.set_defaults(run=run)
    return p


# ----------------------------------------------------------------------------- reading


def _usage(msg):
    from .main import UsageError

    return UsageError(msg)


def _read_inputs(args):
    """Every input, read and checked; missing or malformed files raise UsageError."""
    from ..io import LogFormatError, read_encoder, read_gyro, read_truth, read_tum, read_velocity

    drive, track = Path(args.drive_dir), Path(args.track_dir)
    for name, d in (("DRIVE_DIR", drive), ("TRACK_DIR", track)):
        if not d.is_dir():
            raise _usage(f"{name} {str(d)!r} is not a folder")
    needed = [drive / "truth.csv", drive / "gyro.csv", drive / "encoder.csv", track / "velocity.csv", track / "trajectory.tum"]
    missing = [str(p) for p in needed if not p.is_file()]
    if missing:
        raise _usage(f"missing input file(s): {', '.join(missing)}")
    try:
        data = {
            "truth": read_truth(drive / "truth.csv"),
            "gyro": read_gyro(drive / "gyro.csv"),
            "encoder": read_encoder(drive / "encoder.csv"),
            "velocity": read_velocity(track / "velocity.csv"),
            "tum": read_tum(track / "trajectory.tum"),
        }
    except LogFormatError as exc:
        raise _usage(str(exc)) from None
    for key, fname in (("truth", "truth.csv"), ("gyro", "gyro.csv"), ("encoder", "encoder.csv"), ("velocity", "velocity.csv")):
        if len(data[key]) == 0:
            raise _usage(f"{drive / fname if key != 'velocity' else track / fname}: no data rows")
    if data["tum"].shape[0] == 0:
        raise _usage(f"{track / 'trajectory.tum'}: no poses")
    if args.stationary_start > 0:
        # the baselines get the same gyro bias estimate as `mmbvel track --stationary-start`
        from ..io import TimeSeries
        from ..kinematics import unbiased_yaw_rate

        g = data["gyro"]
        try:
            rate, _ = unbiased_yaw_rate(g["t"], g["yaw_rate"], args.stationary_start)
        except ValueError:
            raise _usage(f"--stationary-start {args.stationary_start:g} s: fewer than 2 gyro samples in that time") from None
        cols = dict(g.columns)
        cols["yaw_rate"] = rate
        data["gyro"] = TimeSeries(cols, g.path)
    cfg = {}
    cfg_path = drive / "drive.json"
    if cfg_path.is_file():
        try:
            cfg = json.loads(cfg_path.read_text())
        except (OSError, ValueError) as exc:
            raise _usage(f"{cfg_path}: not readable JSON ({exc})") from None
        if not isinstance(cfg, dict):
            raise _usage(f"{cfg_path}: expected a JSON object of settings")
    data["config"] = cfg
    data["config_path"] = str(cfg_path) if cfg_path.is_file() else None
    frames_dir = drive / "frames_unmodulated"
    data["frame_files"] = (
        sorted(p for p in frames_dir.iterdir() if p.suffix.lower() in _FRAME_EXTENSIONS) if frames_dir.is_dir() else []
    )
    return data


def _setting(cfg: dict, *names):
    """A drive.json setting by any of its names, at the top level or one level down."""
    for n in names:
        if n in cfg:
            return cfg[n]
    for val in cfg.values():
        if isinstance(val, dict):
            for n in names:
                if n in val:
                    return val[n]
    return None


def _number_setting(cfg, *names):
    x = _setting(cfg, *names)
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _camera_offset(cfg):
    """(x forward, y left) of the camera from the CG in m, or None when drive.json does not say."""
    off = _setting(cfg, "camera_offset", "camera_offset_m", "camera_position", "camera_xy")
    try:
        if isinstance(off, dict):
            return float(off.get("x", 0.0)), float(off.get("y", 0.0))
        if isinstance(off, (list, tuple)) and len(off) >= 2:
            return float(off[0]), float(off[1])
        if off is not None:
            return float(off), 0.0
    except (TypeError, ValueError):
        raise _usage(f"drive.json: camera offset {off!r} is not (x, y) in metres") from None
    x = _number_setting(cfg, "camera_offset_x", "camera_x")
    y = _number_setting(cfg, "camera_offset_y", "camera_y")
    if x is None and y is None:
        return None
    return x or 0.0, y or 0.0


# ----------------------------------------------------------------------------- the evaluation


def _gyro_rate(gyro, t):
    import numpy as np

    return np.interp(t, gyro["t"], gyro["yaw_rate"])


def _start_pose(truth, t0) -> dict:
    """x0, y0, heading0: the truth's pose at t0 (clamped to its span), where every dead reckoning starts."""
    import numpy as np

    from ..evaluation import truth_at

    _, p = truth_at(truth, [float(np.clip(t0, truth["t"][0], truth["t"][-1]))], ("x", "y", "heading"))
    return {"x0": float(p["x"][0]), "y0": float(p["y"][0]), "heading0": float(p["heading"][0])}


def _evaluate(args, data, notes):
    import numpy as np

    from ..evaluation import (align_start, camera_to_cg, encoder_baseline, nis_consistency, position_errors,
                              velocity_errors)
    from ..io import tum_heading
    from ..sim import SPEED_UNITS

    truth, gyro, enc, vel, tum, cfg = (data[k] for k in ("truth", "gyro", "encoder", "velocity", "tum", "config"))
    offset = _camera_offset(cfg)
    res = {"inputs": {"drive_dir": str(args.drive_dir), "track_dir": str(args.track_dir), "speed_unit": args.speed_unit,
                      "velocity_at": args.velocity_at, "aligned_start": not args.no_align,
                      "camera_offset_m": list(offset) if offset else None, "drive_json": data["config_path"]}}
    curves = {"speed": {}, "lateral": {}, "paths": {}, "distance": {}}

    # --- MMB velocity
    k = SPEED_UNITS[args.speed_unit]
    t_v = vel["t"]
    u_v, v_v = vel["u"] * k, vel["v"] * k
    if args.velocity_at == "camera":
        if offset is None:
            raise _usage("--velocity-at camera needs the camera offset in drive.json (camera_offset: [x, y] in m)")
        u_v, v_v = camera_to_cg(u_v, v_v, _gyro_rate(gyro, t_v), offset)
    _unit_hint(u_v, vel["valid"], t_v, truth, args.speed_unit, SPEED_UNITS, notes)
    res["velocity"] = {"MMB": velocity_errors(t_v, u_v, v_v, vel["valid"], truth, sigma_u=vel["sigma_u"] * k,
                                              sigma_v=vel["sigma_v"] * k)}
    res["filter"] = nis_consistency(vel["nis"]) if "nis" in vel.columns else {"n": 0, "verdict": "no nis column"}
    cover = res["velocity"]["MMB"]["coverage"]
    curves["sigma_ratio"] = {axis: cover[axis]["series"]["ratio"] for axis in ("u", "v") if cover[axis]["n"]}
    ok = (vel["valid"] != 0) & np.isfinite(u_v) & np.isfinite(v_v)
    curves["speed"]["MMB"] = (t_v, np.where(ok, u_v, np.nan))
    curves["lateral"]["MMB"] = (t_v, np.where(ok, v_v, np.nan))
    if res["velocity"]["MMB"]["n_valid"] == 0:
        notes.append("velocity.csv has no valid row")
    elif res["velocity"]["MMB"]["n_compared"] == 0:
        notes.append("no valid velocity.csv row lies within truth.csv's time span")

    # --- MMB position
    t_p, x_p, y_p = tum[:, 0], tum[:, 1], tum[:, 2]
    h_p = tum_heading(tum)
    h_written = h_p
    if not args.no_align:
        x_p, y_p, h_p = align_start(t_p, x_p, y_p, h_p, truth)
    res["position"] = {"MMB": position_errors(t_p, x_p, y_p, truth, min_distance=args.min_distance)}
    res["pose_sigma"] = _pose_sigma(t_p, x_p, y_p, float(h_p[0] - h_written[0]) if h_p.size else 0.0, vel, truth)
    if res["position"]["MMB"]["n"] == 0:
        notes.append("no trajectory.tum pose lies within truth.csv's time span")
    curves["paths"]["MMB"] = (x_p, y_p)

    # --- wheel encoder: speed forward, v = 0, same gyro, from the truth's pose
    try:
        tr = encoder_baseline(enc, gyro, **_start_pose(truth, enc["t"][0]))
    except ValueError as exc:
        raise _usage(f"encoder baseline: {exc}") from None
    res["velocity"]["encoder"] = velocity_errors(enc["t"], enc["speed"], np.zeros(len(enc)), np.ones(len(enc)), truth)
    res["position"]["encoder"] = position_errors(tr.t, tr.x, tr.y, truth, min_distance=args.min_distance)
    curves["speed"]["encoder"] = (enc["t"], enc["speed"])
    curves["lateral"]["encoder"] = (enc["t"], np.zeros(len(enc)))
    curves["paths"]["encoder"] = (tr.x, tr.y)

    # --- phase correlation of the unmodulated frames
    res["phase_correlation"] = _phase_baseline(args, data, offset, notes, curves, res)
    for name, pos in res["position"].items():
        curves["distance"][name] = (pos["series"]["distance"], pos["series"]["error"])
    res["targets"] = _targets(res, args.min_distance)
    res["paper"] = {"table_vi": _PAPER_TABLE_VI,
                    "table_iv": {f"{lo}-{hi}": dict(zip(("mean_kmh", "std_kmh", "percent"), v)) for (lo, hi), v in _PAPER_TABLE_IV.items()},
                    "table_v": {"mean_v_error_kmh_max": 0.83, "slip_error_deg_max": 0.6}}
    return res, curves


def _unit_hint(u, valid, t, truth, unit, units, notes):
    """A note when velocity.csv looks like it is in another unit than --speed-unit."""
    import numpy as np

    from ..evaluation import truth_at

    inside, tv = truth_at(truth, t, ("u",))
    ok = (valid[inside] != 0) & np.isfinite(u[inside]) & (np.abs(tv["u"]) > 1.0)
    if ok.sum() < 3:
        return
    r = float(np.median(u[inside][ok] / tv["u"][ok]))
    if abs(r - 1.0) < 0.2:
        return
    for other, f in units.items():
        if other != unit and abs(r * f / units[unit] - 1.0) < 0.05:
            notes.append(f"velocity.csv is {r:.2f} x the truth: is it in {other}? (pass --speed-unit {other})")
            return


def _phase_baseline(args, data, offset, notes, curves, res) -> dict:
    """Phase correlation of frames_unmodulated/: its status and counts; fills res and curves."""
    import numpy as np

    from ..evaluation import (
        beyond_range,
        camera_to_cg,
        dead_reckon,
        phase_correlation_velocities,
        position_errors,
        truth_at,
        velocity_errors,
    )
    from ..io import FrameReadError, read_frame
    from ..kinematics import camera_velocity
    from ._common import progress

    files = data["frame_files"]
    if args.no_phase_correlation:
        return {"status": "skipped (--no-phase-correlation)"}
    if not files:
        return {"status": "no frames_unmodulated/ in DRIVE_DIR"}
    cfg = data["config"]
    fps = _number_setting(cfg, "fps", "frame_rate")
    scale = _number_setting(cfg, "scale", "scale_px_per_m", "px_per_m")
    if not (fps and fps > 0 and scale and scale > 0):
        notes.append("phase correlation skipped: drive.json gives no positive fps and scale (px/m)")
        return {"status": "skipped: drive.json lacks fps or scale"}
    if len(files) < 2:
        return {"status": "fewer than two unmodulated frames"}
    times, source = _frame_times(cfg, len(files), data, fps)

    def frames():
        for p in progress(files, desc="phase correlation", total=len(files)):
            yield read_frame(p)

    try:
        pc = phase_correlation_velocities(frames(), fps, scale, min_response=args.min_response,
                                          min_peak_ratio=args.min_peak_ratio, t=times)
    except FrameReadError as exc:
        raise _usage(str(exc)) from None
    except ValueError as exc:
        raise _usage(f"frames_unmodulated: {exc}") from None
    u, v = pc.u, pc.v
    if offset is not None:
        u, v = camera_to_cg(u, v, _gyro_rate(data["gyro"], pc.t), offset)
    else:
        notes.append("drive.json gives no camera offset: phase-correlation velocities taken as the CG's")
    # the shift the truth implies at the camera (the inverse of camera_to_cg), to mark the pairs beyond range
    inside, tv = truth_at(data["truth"], pc.t, ("u", "v", "yaw_rate"))
    u_cam, v_cam = tv["u"], tv["v"]
    if offset is not None:
        u_cam, v_cam = camera_velocity(u_cam, v_cam, tv["yaw_rate"], offset)
    beyond = np.zeros(len(pc), dtype=bool)
    beyond[inside] = beyond_range(u_cam, v_cam, fps, scale, pc.shape)
    out = {
        "status": "done", "frames": len(files), "pairs": len(pc), "fps": fps, "scale_px_per_m": scale,
        "frame_shape": list(pc.shape), "frame_times": source, "min_response": args.min_response, "min_peak_ratio": args.min_peak_ratio,
        "valid_pairs": int(pc.valid.sum()),
        "median_response": float(np.median(pc.response)) if len(pc) else math.nan,
        "median_peak_ratio": float(np.median(pc.peak_ratio)) if len(pc) else math.nan,
        "beyond_range": int(beyond.sum()),
        "beyond_range_flagged": int((beyond & ~pc.valid).sum()),
        "beyond_range_unflagged": int((beyond & pc.valid).sum()),
    }
    if out["beyond_range_unflagged"]:
        notes.append(f"phase correlation: {out['beyond_range_unflagged']} pair(s) moved more than half the field of "
                     "view yet kept a high response: their shift wrapped around and their velocity is wrong")
    res["velocity"]["phase correlation"] = velocity_errors(pc.t, u, v, pc.valid, data["truth"])
    curves["speed"]["phase correlation"] = (pc.t, u)
    curves["lateral"]["phase correlation"] = (pc.t, v)
    if pc.valid.any():
        tr = dead_reckon(pc.t, u, v, data["gyro"]["t"], data["gyro"]["yaw_rate"], **_start_pose(data["truth"], pc.t[0]))
        res["position"]["phase correlation"] = position_errors(tr.t, tr.x, tr.y, data["truth"], min_distance=args.min_distance)
        curves["paths"]["phase correlation"] = (tr.x, tr.y)
    else:
        notes.append("phase correlation: no valid pair (every shift beyond range?), no path")
    return out


def _frame_times(cfg, n, data, fps):
    """Times of the unmodulated frames and where they came from."""
    import numpy as np

    ft = _setting(cfg, "frame_times")
    if isinstance(ft, list) and len(ft) == n:
        try:
            return np.asarray(ft, dtype=float), "drive.json frame_times"
        except (TypeError, ValueError):
            pass
    if len(data["velocity"]) == n:
        return np.asarray(data["velocity"]["t"], dtype=float), "velocity.csv t (one row per frame)"
    t0 = _number_setting(cfg, "t0", "start_time")
    if t0 is not None:
        return t0 + np.arange(n) / fps, "drive.json t0 + k / fps"
    return float(data["truth"]["t"][0]) + np.arange(n) / fps, "truth.csv's first t + k / fps"


def _targets(res, min_distance):
    vm = res["velocity"]["MMB"]
    pm = res["position"]["MMB"]
    pe = res["position"]["encoder"]

    def check(name, value, limit, op):
        ok = None if value is None or math.isnan(value) else (value <= limit if op == "<=" else value < limit if op == "<" else value >= limit)
        return {"name": name, "value": value, "limit": limit, "op": op, "passed": ok}

    # a perfect encoder (a straight drive without slip) cannot be halved: the ratio is then inf, a miss
    if pe["max"] > 1e-9:
        ratio = pm["max"] / pe["max"]
    else:
        ratio = math.nan if not pm["max"] > 1e-9 else math.inf
    return [
        check("mean |u error| (% of u)", vm["u"]["mean_percent"], TARGETS["u_percent"], "<="),
        check("mean |v error| (m/s)", vm["v"]["mean_abs"], TARGETS["v_abs"], "<="),
        check("valid frames (fraction)", vm["valid_fraction"], TARGETS["valid"], ">="),
        check(f"max position error (% of distance, after {min_distance:g} m)", pm["max_percent"], TARGETS["distance_percent"], "<"),
        check("max position error / encoder's", ratio, TARGETS["encoder_ratio"], "<="),
    ]


# ----------------------------------------------------------------------------- the report


def _f(x, digits=3):
    if x is None or not isinstance(x, (int, float)) or math.isnan(x):
        return "-"
    return f"{x:.{digits}f}" if math.isfinite(x) else str(x)


def _format(res, notes):
    lines = []
    vel = res["velocity"]
    lines.append("Velocity errors per frame (against truth.csv; m/s, slip in degrees)")
    lines.append(f"{'method':<18} {'frames':>7} {'valid %':>8} {'mean|e_u|':>10} {'std':>7} {'% of u':>7} "
                 f"{'bias u':>8} {'mean|e_v|':>10} {'std':>7} {'slip':>6}")
    for name, r in vel.items():
        lines.append(
            f"{name:<18} {r['n']:>7d} {_f(100 * r['valid_fraction'], 1):>8} {_f(r['u']['mean_abs']):>10} "
            f"{_f(r['u']['std_abs']):>7} {_f(r['u']['mean_percent'], 2):>7} {_f(r['u']['bias']):>8} "
            f"{_f(r['v']['mean_abs']):>10} {_f(r['v']['std_abs']):>7} {_f(r['slip_deg']['mean_abs'], 2):>6}"
        )
    lines.append("  (the encoder has no lateral velocity: its v error is the truth's |v|)")
    lines.append("")
    lines.append("MMB per speed band (like the paper's Table IV; km/h)        paper Table IV")
    lines.append(f"{'band km/h':<12} {'frames':>7} {'mean|e_u|':>10} {'std':>7} {'% of u':>7}     {'mean':>6} {'std':>6} {'%':>6}")
    for b in vel["MMB"]["bands"]:
        hi = b["hi_kmh"]
        label = f"{b['lo_kmh']:g}-{hi:g}" if math.isfinite(hi) else f">{b['lo_kmh']:g}"
        p = _PAPER_TABLE_IV.get((int(b["lo_kmh"]), int(hi)) if math.isfinite(hi) else None)
        paper = f"{p[0]:>6.2f} {p[1]:>6.2f} {p[2]:>6.2f}" if p else ""
        lines.append(f"{label:<12} {b['n']:>7d} {_f(b['mean_abs'] * 3.6, 2):>10} {_f(b['std_abs'] * 3.6, 2):>7} "
                     f"{_f(b['mean_percent'], 2):>7}     {paper}")
    lines.append("  paper Table V (lateral): mean |v error| <= 0.83 km/h (0.23 m/s), side-slip error <= 0.6 deg")
    lines.append("")
    lines += _sigma_lines(vel["MMB"].get("coverage"), res.get("filter"))
    pos = res["position"]
    lines.append("Position errors (m; MMB: trajectory.tum; baselines dead-reckoned with gyro.csv from the true start)")
    lines.append(f"{'method':<18} {'mean':>8} {'RMSE':>8} {'max':>8} {'final':>8} {'max % of dist':>14} {'distance m':>11}")
    for name, r in pos.items():
        lines.append(f"{name:<18} {_f(r['mean']):>8} {_f(r['rmse']):>8} {_f(r['max']):>8} {_f(r['final']):>8} "
                     f"{_f(r['max_percent'], 3):>14} {_f(r['distance'], 1):>11}")
    t6 = _PAPER_TABLE_VI
    lines.append(f"paper's Table VI (urban drive, {t6['distance_m'] / 1000:.2f} km; for context only):")
    for name in ("MMB", "Encoder", "MVO", "SVO"):
        r = t6[name]
        lines.append(f"  {name:<16} {r['mean']:>8.2f} {r['rmse']:>8.2f} {r['max']:>8.0f} {'':>8} "
                     f"{100 * r['max'] / t6['distance_m']:>14.3f}  (max / total distance)")
    ps = res.get("pose_sigma", {})
    if ps.get("n"):
        lines.append(f"MMB pose sigmas (velocity.csv's sigma_x, sigma_y, cov_xy): the position error inside its "
                     f"2-sigma ellipse {_f(100 * ps['inside_2sigma'], 1)} % of the time (86.5 % for a Gaussian), "
                     f"inside the 95 % ellipse {_f(100 * ps['inside_95'], 1)} %; median Mahalanobis distance "
                     f"{_f(ps['median_distance'], 2)} (1.18), median sigma {_f(ps['median_sigma'], 3)} m")
    elif ps:
        lines.append(f"MMB pose sigmas: {ps.get('status')}")
    pcr = res["phase_correlation"]
    if pcr.get("status") == "done":
        lines.append(
            f"phase correlation: {pcr['valid_pairs']}/{pcr['pairs']} pairs valid (response >= {pcr['min_response']:g}, "
            f"median {_f(pcr['median_response'], 2)}; peak/sidelobe >= {pcr['min_peak_ratio']:g}, median "
            f"{_f(pcr['median_peak_ratio'], 1)}); {pcr['beyond_range']} beyond half the field of view, "
            f"{pcr['beyond_range_flagged']} of them flagged; frame times from {pcr['frame_times']}"
        )
    else:
        lines.append(f"phase correlation: {pcr.get('status')}")
    lines.append("")
    lines.append("Targets")
    for tg in res["targets"]:
        state = "n/a " if tg["passed"] is None else ("PASS" if tg["passed"] else "FAIL")
        lines.append(f"  [{state}] {tg['name']}: {_f(tg['value'], 4)} {tg['op']} {tg['limit']:g}")
    for n in notes:
        lines.append(f"note: {n}")
    return "\n".join(lines)


def _pose_sigma(t_p, x_p, y_p, rotation, vel, truth) -> dict:
    """:func:`~mmbvel.evaluation.pose_coverage` of the trajectory against velocity.csv's pose sigmas (same rows)."""
    import numpy as np

    from ..evaluation import pose_coverage, truth_at

    names = ("sigma_x", "sigma_y", "cov_xy")
    if not all(k in vel.columns for k in names) or len(vel) != t_p.size or not np.allclose(vel["t"], t_p, atol=1e-5):
        return {"n": 0, "status": "velocity.csv has no pose sigmas for trajectory.tum's rows (an older track)"}
    inside, tv = truth_at(truth, t_p, ("x", "y"))
    ex = np.full(t_p.size, np.nan)
    ey = np.full(t_p.size, np.nan)
    ex[inside], ey[inside] = x_p[inside] - tv["x"], y_p[inside] - tv["y"]
    res = pose_coverage(ex, ey, vel["sigma_x"], vel["sigma_y"], vel["cov_xy"], rotation=rotation)
    res["status"] = "done" if res["n"] else "velocity.csv's pose sigmas are empty (an older track)"
    return res


def _sigma_lines(coverage, nis) -> list[str]:
    """The sigmas' honesty: velocity.csv's errors within 1, 2, 3 sigma and the median |e| / sigma; the filter's NIS."""
    lines = []
    if coverage:
        lines.append("MMB sigmas (velocity.csv's sigma_u, sigma_v): share of frames with |error| <= k sigma")
        lines.append(f"{'':<4} {'frames':>7} {'1 sigma':>8} {'2 sigma':>8} {'3 sigma':>8} {'median |e|/sigma':>17}")
        for axis in ("u", "v"):
            c = coverage[axis]
            cells = " ".join(f"{_f(100 * c['within'][k], 1):>8}" for k in (1.0, 2.0, 3.0))
            lines.append(f"{axis:<4} {c['n']:>7d} {cells} {_f(c['median_ratio'], 2):>17}")
        lines.append("  (a Gaussian error of that sigma: 68.3, 95.4, 99.7 %, median 0.67)")
    if nis and nis.get("n"):
        lo, hi = nis["interval"]
        lines.append(f"filter: mean NIS {_f(nis['mean'], 2)} over {nis['n']} measurements (2 expected for u and v; "
                     f"{_f(lo, 2)}-{_f(hi, 2)} for independent ones), {_f(100 * nis['over_gate'], 2)} % over the "
                     f"99.9 % gate: {nis['verdict']}")
    elif nis:
        lines.append(f"filter: {nis['verdict']} (velocity.csv of an older track, or --no-filter)")
    if lines:
        lines.append("")
    return lines


def _jsonable(x):
    return jsonable(x, skip=("series",))


def _plots(out, data, curves):
    from ..plot_drive import (plot_drive_lateral_speed, plot_drive_paths, plot_drive_speed, plot_error_over_distance,
                              plot_sigma_calibration)

    truth = data["truth"]
    written = [
        plot_drive_speed(truth["t"], truth["u"], curves["speed"], out / "speed.png"),
        plot_drive_lateral_speed(truth["t"], truth["v"], curves["lateral"], out / "lateral_speed.png"),
        plot_drive_paths(truth["x"], truth["y"], curves["paths"], out / "paths.png"),
        plot_error_over_distance(curves["distance"], out / "error_over_distance.png"),
    ]
    if curves.get("sigma_ratio"):
        written.append(plot_sigma_calibration(curves["sigma_ratio"], out / "sigma_calibration.png",
                                              title="MMB: are velocity.csv's sigmas honest?"))
    return written


def run(args) -> int:
    from ._sensor import merged_sensor

    args.speed_unit = merged_sensor(args).speed_unit
    data = _read_inputs(args)
    out = Path(args.out) if args.out else Path(args.track_dir)
    if out.exists() and not out.is_dir():
        raise _usage(f"--out {str(out)!r} is a file, not a folder")
    notes: list[str] = []
    res, curves = _evaluate(args, data, notes)
    res["notes"] = notes
    print(_format(res, notes))

    out.mkdir(parents=True, exist_ok=True)
    written = []
    if not args.no_plots:
        try:
            written = _plots(out, data, curves)
        except ImportError as exc:
            print(f"note: no plots: {exc}", file=sys.stderr)
    res["plots"] = [p.name for p in written]
    (out / "evaluation.json").write_text(json.dumps(_jsonable(res), indent=2, allow_nan=False) + "\n")
    print(f"wrote {out / 'evaluation.json'}" + (f" and {', '.join(p.name for p in written)}" if written else ""))
    if args.strict and any(t["passed"] is False for t in res["targets"]):
        return 1
    return 0
