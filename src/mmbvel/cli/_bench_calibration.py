"""``mmbvel bench calibration``: sensors as built, calibrated on one drive and tracked on another, end to end.

Each case is a sensor whose stroke runs a few per cent off its nominal vc,
whose camera sits turned on its bracket and whose cam rounds its turns
(locked to the exposure, or drifting against it). The bench renders a 20 s
calibration drive (speed sweeps, mild weaving) with a reference of the
camera point's velocity (100 Hz, 0.02 m/s noise, its clock 0.08 s off),
writes the nominal sensor file the user starts from, runs ``mmbvel calibrate``
on it, renders a second drive of the same sensor (a slalom with speed
changes) and tracks it three ways: with the nominal file, with the
calibrated one, and with the true sensor's file (a perfect calibration).
The commands run in-process exactly as a user types them.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["CalibrationCase", "CASES", "run_case", "format_calibration"]


@dataclass(frozen=True)
class CalibrationCase:
    """One sensor as built.

    Attributes
    ----------
    name : str
    vc_error : float
        The true vc over the nominal, minus 1 (0.04: the stroke runs 4 % fast).
    rotation_deg : float
        How far the camera is turned on its bracket, degrees CCW.
    turn_share : float
        The cam's turn share.
    locked : bool
        The stroke is locked to the exposure (phase 0 in every frame); else
        its phase drifts by 0.137 periods a frame.
    seed : int
    """

    name: str
    vc_error: float
    rotation_deg: float
    turn_share: float
    locked: bool
    seed: int


CASES = (
    CalibrationCase("locked-a", 0.04, 2.0, 0.10, True, 11),
    CalibrationCase("unlocked-a", -0.03, -0.5, 0.05, False, 12),
    CalibrationCase("locked-b", 0.06, 3.0, 0.20, True, 13),
    CalibrationCase("unlocked-b", 0.02, -1.5, 0.15, False, 14),
)

#: nominal modulation speed of every case, m/s (25 km/h)
VC_NOMINAL = 25.0 / 3.6
#: the reference's clock minus the frames', s
REFERENCE_OFFSET = 0.08
REFERENCE_NOISE = 0.02
TARGETS = {"vc_pct": 0.1, "rotation_deg": 0.05, "share": 0.01, "u_pct": 0.3, "v_mps": 0.03, "path_pct": 0.2,
           "seconds": 120.0}


def drive_motion(kind: str, duration: float, seed: int):
    """The calibration drive (speed sweeps 6-22 m/s, mild weaving) or the evaluation drive (a slalom, 8-20 m/s)."""
    from ..sim import motion_from_columns

    rng = np.random.default_rng([seed, 7])
    t = np.arange(0.0, duration + 0.01, 0.01)
    ph = rng.uniform(0, 2 * np.pi, 3)
    if kind == "calibration":
        u = 14.0 + 8.0 * np.sin(2 * np.pi * t / 14.0 + ph[0])
        w = 0.04 * np.sin(2 * np.pi * t / 6.0 + ph[1])
        v = 0.25 * np.sin(2 * np.pi * t / 4.5 + ph[2])
    else:
        u = 14.0 + 6.0 * np.sin(2 * np.pi * t / 11.0 + ph[0])
        w = 0.18 * np.sin(2 * np.pi * t / 5.0 + ph[1])
        v = -0.02 * u * w  # a little side-slip that follows the turn
    return motion_from_columns({"t": t, "u": u, "v": v, "yaw_rate": w}, source=f"{kind} drive")


def _quiet(argv) -> tuple[int, str]:
    """Run ``mmbvel ARGV`` in-process; its exit status and stdout (stderr swallowed)."""
    from .main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main([str(a) for a in argv])
    if status not in (0, 1):
        raise RuntimeError(f"mmbvel {' '.join(map(str, argv))} exited {status}: {err.getvalue().strip()[-500:]}")
    return status, out.getvalue()


def _render(case: CalibrationCase, kind: str, folder: Path, duration: float, size: str) -> dict:
    """Render one drive of the case's sensor into ``folder`` (frames/, truth, gyro, sensor.toml); its truth."""
    from ..io import read_truth, write_csv_series

    motion = drive_motion(kind, duration, case.seed + (0 if kind == "calibration" else 100))
    t = motion.t
    write_csv_series(folder / "motion.csv", {"t": t, "u": motion.u, "v": motion.v, "yaw_rate": motion.yaw_rate})
    vc_true = VC_NOMINAL * (1.0 + case.vc_error)
    args = ["simulate-drive", "--motion", folder / "motion.csv", "-o", folder, "--overwrite", "--vc", f"{vc_true:.9g}",
            "--profile", "cam", "--turn-fraction", case.turn_share, "--mount-rotation", case.rotation_deg,
            "--seed", case.seed + (0 if kind == "calibration" else 100), "--size", size, "--gyro-bias", "0",
            "--yaw-threshold", "2", "--noise", "3"]
    if not case.locked:
        args += ["--phase-drift", "0.137"]
    _quiet(args)
    truth = read_truth(folder / "truth.csv")
    return {k: np.asarray(truth[k]) for k in truth.names}


def _reference(folder: Path, drive: Path, seed: int) -> Path:
    """The camera point's velocity at 100 Hz on a clock REFERENCE_OFFSET late, with REFERENCE_NOISE (t,vx,vy)."""
    from ..io import write_csv_series
    from ..sim import load_motion

    motion = load_motion(str(drive / "motion.csv"))
    rng = np.random.default_rng([seed, 9])
    t = np.arange(0.0, motion.duration, 0.01)
    u, v, _ = motion.at(t)  # the camera sits at the CG in the bench's drives
    path = folder / "reference.csv"
    write_csv_series(path, {"t": t + REFERENCE_OFFSET, "vx": u + rng.normal(0, REFERENCE_NOISE, t.size),
                            "vy": v + rng.normal(0, REFERENCE_NOISE, t.size)})
    return path


def _nominal_sensor(case: CalibrationCase, path: Path) -> None:
    """The sensor file a user starts from: the drawing's vc, no rotation; a cam known not locked, its share unknown."""
    from ..io import SensorFile, read_sensor_file, write_sensor_file

    true = read_sensor_file(path.parent / "cal" / "sensor.toml")
    write_sensor_file(path, SensorFile(vc=VC_NOMINAL, speed_unit="m/s", stroke="triangle" if case.locked else "cam",
                                       exposure=true.exposure, fps=true.fps), overwrite=True)


def _track_errors(drive: Path, config: Path, out: Path, truth: dict) -> dict:
    from ..evaluation import position_errors, velocity_errors
    from ..io import read_tum, read_velocity

    _quiet(["track", drive / "frames", "--config", config, "--gyro", drive / "gyro.csv", "-o", out, "--overwrite"])
    vel = read_velocity(out / "velocity.csv")
    tum = read_tum(out / "trajectory.tum")
    ve = velocity_errors(vel["t"], vel["u"], vel["v"], vel["valid"] > 0, truth)
    pe = position_errors(tum[:, 0], tum[:, 1], tum[:, 2], truth)
    return {"u_pct": ve["u"]["mean_percent"], "v_mps": ve["v"]["mean_abs"], "valid": ve["valid_fraction"],
            "path_max_m": pe["max"], "distance_m": pe["distance"], "path_pct": 100 * pe["max"] / pe["distance"],
            "path_worst_ratio_pct": pe["max_percent"]}


def run_case(case: CalibrationCase, workdir, *, duration: float = 20.0, size: str = "256x192") -> dict:
    """Render, calibrate and track one case in ``workdir``; the calibration's errors and the three tracks' errors."""
    root = Path(workdir) / case.name
    root.mkdir(parents=True, exist_ok=True)
    _render(case, "calibration", root / "cal", duration, size)
    truth = _render(case, "evaluation", root / "eval", duration, size)
    nominal = root / "nominal.toml"
    _nominal_sensor(case, nominal)
    ref = _reference(root, root / "cal", case.seed)
    start = time.perf_counter()
    _, out = _quiet(["calibrate", root / "cal" / "frames", "--reference", ref, "--config", nominal,
                          "--out", root / "calibrated.toml", "--overwrite", "--json"])
    seconds = time.perf_counter() - start
    cal = json.loads(out)
    res = {"case": case.__dict__, "calibrate_seconds": seconds, "written": cal["written"], "calibration": cal,
           "vc_err_pct": 100 * (cal["vc_scale"] - (1 + case.vc_error)) / (1 + case.vc_error),
           "rotation_err_deg": cal["rotation_deg"] - case.rotation_deg,
           "share_err": (cal["turn_share"] - case.turn_share) if cal["turn_share"] is not None else math.nan}
    res["nominal"] = _track_errors(root / "eval", nominal, root / "track_nominal", truth)
    if cal["written"]:
        res["calibrated"] = _track_errors(root / "eval", root / "calibrated.toml", root / "track_calibrated", truth)
    res["perfect"] = _track_errors(root / "eval", root / "eval" / "sensor.toml", root / "track_perfect", truth)
    return res


def format_calibration(results) -> str:
    """The bench's table: each case's calibration errors, then the three tracks, with the targets and a verdict."""
    T = TARGETS
    lines = ["case          vc err %   rot err deg   share err   calib s  | track     u %    v m/s   path %   worst %"]
    ok = True
    for r in results:
        c = r["case"]
        head = (f"{c['name']:<12} {r['vc_err_pct']:+8.3f} {r['rotation_err_deg']:+12.4f} {r['share_err']:+11.4f} "
                f"{r['calibrate_seconds']:8.0f}")
        ok &= (abs(r["vc_err_pct"]) <= T["vc_pct"] and abs(r["rotation_err_deg"]) <= T["rotation_deg"]
               and abs(r["share_err"]) <= T["share"] and r["calibrate_seconds"] <= T["seconds"] and r["written"])
        for k, name in enumerate(("nominal", "calibrated", "perfect")):
            e = r.get(name)
            if e is None:
                lines.append(f"{head if k == 0 else '':<53}  | {name:<9} (not written)")
                continue
            lines.append(f"{head if k == 0 else '':<53}  | {name:<9} {e['u_pct']:6.3f} {e['v_mps']:8.4f} "
                         f"{e['path_pct']:8.3f} {e['path_worst_ratio_pct']:9.3f}")
        cal = r.get("calibrated")
        if cal is not None:
            ok &= cal["u_pct"] <= T["u_pct"] and cal["v_mps"] <= T["v_mps"] and cal["path_pct"] <= T["path_pct"]
        else:
            ok = False
    lines.append(f"targets: vc within {T['vc_pct']} %, rotation within {T['rotation_deg']} deg, share within "
                 f"{T['share']}, calibration under {T['seconds']:.0f} s; tracked with the calibration: mean |u err| "
                 f"<= {T['u_pct']} %, mean |v err| <= {T['v_mps']} m/s, the path's worst error <= {T['path_pct']} % "
                 "of the distance (path %; worst % is the largest error over the distance so far, after 10 m)")
    lines.append(f"verdict: {'PASS' if ok else 'FAIL'}")
    return "\n".join(lines)
