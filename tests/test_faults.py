"""The faults a real camera and gyro have: found, flagged and never read as a velocity."""

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mmbvel import Estimator
from mmbvel.bench.faults import FAULT_CLASSES, drive_motion, run_faults
from mmbvel.cli.main import main
from mmbvel.io import read_tum, read_velocity
from mmbvel.sim import DriveSimulator, SensorConfig, load_texture
from mmbvel.tracking import (
    OcclusionCheck,
    RepeatedFrameCheck,
    TimestampCheck,
    Tracker,
    clean_gyro,
    noise_sigma,
    track_frames,
)

VC = 25.0 / 3.6
SRC = Path(__file__).resolve().parents[1] / "src"


@pytest.fixture(scope="module")
def drive():
    """1.6 s of the faults bench's weave (speeding up at about 3.5 m/s^2), its frames and truth."""
    sensor = SensorConfig(vc=VC, speed_unit="m/s", noise_sigma=2.0).with_half_stroke(40)
    sim = DriveSimulator(drive_motion(1.7), load_texture("polyhaven_asphalt_floor"), sensor, seed=5)
    return [f.frame for f in sim.frames()][:48], sim.truth()


def _tracker():
    return Tracker(Estimator(VC, speed_unit="m/s", frame_interval=1 / 30))


def test_repeated_frame_check_finds_identical_and_near_identical_frames_not_new_exposures():
    rng = np.random.default_rng(0)
    base = 120 + 10 * np.sin(np.arange(256) / 9.0)[None, :] * np.ones((192, 1))
    a, b = (np.clip(np.rint(base + rng.normal(0, 2.0, base.shape)), 0, 255).astype(np.uint8) for _ in range(2))
    check = RepeatedFrameCheck()
    assert [check(a), check(b)] == [False, False]  # two exposures of a still scene: their noise differs
    assert check(b.copy())  # the same buffer again
    requantised = np.clip(b + rng.integers(-1, 2, b.shape) * (rng.random(b.shape) < 0.1), 0, 255).astype(np.uint8)
    assert check(requantised)  # a re-encoding's rounding is within the noise
    darker = (requantised * 0.5).astype(np.uint8)
    assert not check(darker)  # a new exposure, half as bright
    assert noise_sigma(a) == pytest.approx(2.0, rel=0.15)


def test_a_stuck_camera_gives_no_velocity_and_the_filter_takes_the_true_speed_back(drive):
    frames, truth = drive
    stuck = list(range(8, 39))  # 31 frames, just over a second, while the vehicle speeds up 3.5 m/s
    stream = [(k / 30, frames[7] if k in stuck else f, None) for k, f in enumerate(frames)]
    out = [f.row for f in track_frames(_tracker(), stream)]
    assert all(not out[k].valid and out[k].reason == "repeated frame" and out[k].status == "repeated" for k in stuck)
    assert all(r.valid for k, r in enumerate(out) if k not in stuck)
    after = stuck[-1] + 1
    assert truth["u"][after] - truth["u"][7] > 3.0
    for k in range(after, len(out)):
        assert out[k].u == pytest.approx(truth["u"][k], rel=0.02)


def test_a_sharp_cover_on_the_lens_is_not_valid_a_static_patch_reads_right(drive):
    frames, truth = drive
    h, w = frames[0].shape
    yy, xx = np.mgrid[:h, :w]
    disk = (xx - 80) ** 2 + (yy - 70) ** 2 < 0.2 * h * w / math.pi
    covered, static = [], []
    for k, f in enumerate(frames[:12]):
        c = f.copy()
        c[disk] = 20
        covered.append((k / 30, c, None))
        s = f.copy()
        s[disk] = frames[0][disk]
        static.append((k / 30, s, None))
    rows = [f.row for f in track_frames(_tracker(), covered)]
    assert not any(r.valid for r in rows) and all("lens partly covered" in r.reason for r in rows)
    rows = [f.row for f in track_frames(_tracker(), static)]
    assert all(r.valid and r.u == pytest.approx(truth["u"][k], rel=0.03) for k, r in enumerate(rows))
    assert OcclusionCheck()(frames[3]) is None


def test_dropped_frames_and_repeated_timestamps_are_flagged_and_nothing_is_made_up(drive):
    frames, truth = drive
    keep = [k for k in range(20) if k not in (6, 7, 8)]
    stream = [(k, k / 30 if k != 14 else 13 / 30, frames[k], None) for k in keep]
    out = list(track_frames(_tracker(), stream))
    assert len(out) == len(keep)
    faults = {f.index: f.timing for f in out if f.timing is not None}
    assert sorted(faults) == [9, 14]
    assert faults[9].kind == "dropped" and faults[9].missing == 3
    assert faults[14].kind == "repeated"
    assert all(f.row.valid and f.row.u == pytest.approx(truth["u"][f.index], rel=0.03) for f in out)
    check = TimestampCheck(0.1)
    got = [check(t) for t in (0.0, 0.1, 0.1, 0.3, 0.6)]
    assert got[:2] == [None, None] and got[2].kind == "repeated"
    assert got[3] is None  # the frame stamped 0.1 twice took its own period
    assert got[4].kind == "dropped" and got[4].missing == 2


def test_clean_gyro_drops_nan_out_of_range_and_spikes_and_keeps_a_real_turn():
    rng = np.random.default_rng(3)
    t = np.arange(0, 5, 0.01)
    r = 0.3 * np.sin(2 * np.pi * t / 4) + rng.normal(0, 0.003, t.size)
    r[100:120] = np.nan
    r[200] = 9.0
    r[300] = r[300] + 0.8
    c = clean_gyro(t, r)
    assert c.count == 22
    assert [why for _, _, why in c.dropped] == ["not finite", "beyond 5 rad/s", "a spike"]
    assert c.dropped[0][:2] == pytest.approx((1.0, 1.19))


def _write_frames(folder, frames):
    import cv2

    folder.mkdir()
    for k, f in enumerate(frames):
        cv2.imwrite(str(folder / f"f{k:03d}.png"), f)


def test_track_reports_a_stuck_camera_and_exits_1(drive, tmp_path, capsys):
    frames, _ = drive
    _write_frames(tmp_path / "frames", [frames[5] if 5 <= k < 15 else f for k, f in enumerate(frames[:20])])
    status = main(["track", str(tmp_path / "frames"), "--vc", str(VC), "--speed-unit", "m/s", "-o",
                   str(tmp_path / "out")])
    cap = capsys.readouterr()
    assert status == 1
    assert "frame 6 (f006.png) at t = 0.200 s: repeated frame (a camera stuck on its last buffer?)" in cap.err
    assert cap.err.count("repeated frame") == 1  # one warning for the run
    assert "faults: 9 repeated frames, 0 dropped frames (0 gaps), 0 repeated timestamps" in cap.out
    vel = read_velocity(tmp_path / "out" / "velocity.csv")
    assert list(vel["reason"][6:15]) == ["repeated frame"] * 9 and not vel["valid"][6:15].any()
    assert vel["valid"][15:].all() and list(vel["reason"][15:]) == [""] * 5


def test_track_keeps_rows_to_a_truncated_videos_count_and_says_where_it_stopped(drive, tmp_path, capsys):
    import cv2

    frames, _ = drive
    path = tmp_path / "drive.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 30, frames[0].shape[::-1], isColor=False)
    if not writer.isOpened():
        pytest.skip("this OpenCV cannot write FFV1")
    for f in frames[:30]:
        writer.write(f)
    writer.release()
    data = path.read_bytes()
    path.write_bytes(data[: int(0.6 * len(data))])
    status = main(["track", str(path), "--vc", str(VC), "--speed-unit", "m/s", "-o", str(tmp_path / "out")])
    cap = capsys.readouterr()
    assert status == 1
    vel = read_velocity(tmp_path / "out" / "velocity.csv")
    assert len(vel) == 30
    stop = int(vel["valid"].sum())
    assert 0 < stop < 30 and not vel["valid"][stop:].any()
    assert f"stopped after {stop} of the 30 frames its header counts (truncated or corrupt)" in cap.err
    assert "Traceback" not in cap.err


def test_track_bridges_a_gyro_log_with_nan_and_spikes_as_flagged_gaps(drive, tmp_path, capsys):
    frames, _ = drive
    _write_frames(tmp_path / "frames", frames[:20])
    t = np.arange(0, 0.8, 0.01)
    lines = ["t,yaw_rate"] + [f"{a:.2f},{'nan' if 30 <= k < 36 else (7.5 if k == 50 else 0.05)}"
                              for k, a in enumerate(t)]
    (tmp_path / "gyro.csv").write_text("\n".join(lines) + "\n")
    status = main(["track", str(tmp_path / "frames"), "--vc", str(VC), "--speed-unit", "m/s", "--gyro",
                   str(tmp_path / "gyro.csv"), "-o", str(tmp_path / "out"), "--rosbag-out", str(tmp_path / "bag")])
    cap = capsys.readouterr()
    assert status == 0
    assert "gyro t = 0.300 to 0.350 s: not finite; dropped" in cap.err
    assert "gyro t = 0.500 s: beyond 5 rad/s; dropped" in cap.err
    assert "frame 9 (f009.png) at t = 0.300 s is in a 0.070 s gap of the gyro log" in cap.err
    tum = read_tum(tmp_path / "out" / "trajectory.tum")
    assert tum[-1, 3] == 0.0 and np.isfinite(tum).all()


def test_bench_faults_quick_flags_every_fault_and_no_frame_is_wrong_but_valid():
    results = run_faults(duration=2.0, fault_seconds=0.4)
    assert [r.name for r in results] == list(FAULT_CLASSES)
    by = {r.name: r for r in results}
    assert by["none"].flagged == 0 and by["none"].injected == 0
    for r in results:
        assert r.wrong_valid == 0, r
        assert r.frames == 60 and r.valid <= r.rows
        if r.name != "none" and r.name not in ("exposure x0.5", "dark frames", "lens static 20 %"):
            assert r.flagged > 0, r  # the three that read right are not flagged, and need not be
    assert by["dropped frames"].rows == 60 - by["dropped frames"].injected
    assert by["truncated video"].rows == 60 and by["truncated video"].flagged == by["truncated video"].injected
    assert by["repeated frames"].flagged == by["repeated frames"].injected == 12


def _track_command(input_path, out):
    code = "import sys; from mmbvel.cli.main import main; sys.exit(main(sys.argv[1:]))"
    return [sys.executable, "-c", code, "track", str(input_path), "--vc", str(VC), "--speed-unit", "m/s", "-o",
            str(out), "--rosbag-out", str(out / "bag"), "--can-log", str(out / "can.asc"), "--no-prefetch"]


def _rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def _looped_video(path, frames, n: int) -> None:
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, frames[0].shape[::-1], isColor=False)
    for k in range(n):
        writer.write(frames[k % len(frames)])
    writer.release()


def _wait_rows(path: Path, rows: int, proc, limit: float = 120.0) -> None:
    end = time.monotonic() + limit
    while time.monotonic() < end and proc.poll() is None:
        if path.exists() and path.read_text().count("\n") > rows:
            return
        time.sleep(0.05)
    raise AssertionError(f"{path} did not reach {rows} rows")


def test_a_killed_track_leaves_every_row_it_wrote_complete(drive, tmp_path):
    frames, _ = drive
    _looped_video(tmp_path / "v.avi", frames, 400)
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(SRC))
    proc = subprocess.Popen(_track_command(tmp_path / "v.avi", out), env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        _wait_rows(out / "velocity.csv", 25, proc)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    vel = read_velocity(out / "velocity.csv")
    tum = read_tum(out / "trajectory.tum")
    assert len(vel) >= 25 and len(tum) >= 25
    assert np.all(np.diff(vel["t"]) > 0) and np.isfinite(vel["t"]).all()
    assert np.isfinite(vel["u"][vel["valid"] == 1]).all()


@pytest.mark.skipif(not os.environ.get("MMBVEL_SOAK"), reason="soak test: set MMBVEL_SOAK=1 (about 5 minutes)")
def test_soak_100k_frames_memory_stays_flat_and_a_kill_keeps_the_rows(drive, tmp_path):
    frames, _ = drive
    n = int(os.environ.get("MMBVEL_SOAK_FRAMES", "100000"))
    _looped_video(tmp_path / "v.avi", frames, n)
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(SRC))
    proc = subprocess.Popen(_track_command(tmp_path / "v.avi", out), env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    kill_at = int(np.random.default_rng(7).uniform(0.9, 0.97) * n)
    try:
        _wait_rows(out / "velocity.csv", min(2000, n // 10), proc, limit=3600.0)
        base = _rss_kb(proc.pid)
        _wait_rows(out / "velocity.csv", kill_at, proc, limit=6 * 3600.0)
        grown = _rss_kb(proc.pid) - base
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    print(f"soak: {kill_at} frames, resident memory grew {grown / 1024:.1f} MB after the first {min(2000, n // 10)}")
    assert grown <= 20 * 1024
    vel = read_velocity(out / "velocity.csv")
    assert len(vel) >= kill_at and np.all(np.diff(vel["t"]) > 0)
    assert len(read_tum(out / "trajectory.tum")) >= kill_at
