"""Tests of a drive's camera turned on its bracket (``DriveSimulator(mount_rotation_deg=)``, ``simulate-drive --mount-rotation``).

The tracker's mount takes the body velocity as R(a) (u_img, v_img); a drive rendered with the camera turned by a
shows R(-a) (u_cam, v_cam) in its frames, so ``Mount(rotation_deg=a)`` reads the body velocity back.
"""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from test_drive import SMALL, VC, _constant, _reference_frame, _sensor

from mmbvel.cli.main import main
from mmbvel.estimator import Estimator
from mmbvel.io import read_sensor_file, read_truth, read_velocity
from mmbvel.sim import (
    DriveMotion,
    DriveSimulator,
    load_texture,
    scenario_motion,
)
from mmbvel.tracking import Mount, Tracker, track_frames

TURN = 2.0  # deg, a camera a little off square on its bracket


@pytest.fixture(scope="module")
def asphalt():
    return load_texture("polyhaven_asphalt_02")


@pytest.fixture(scope="module")
def turned_straight(asphalt):
    """Half a second of the straight scenario (5.6 m/s) with the camera turned by TURN, its frames rendered once."""
    sim = DriveSimulator(scenario_motion("straight", duration=0.5), asphalt, _sensor(), seed=0,
                         mount_rotation_deg=TURN)
    return sim, [sim.render(k) for k in range(len(sim))]


# --------------------------------------------------------------------------- the default mount unchanged
@pytest.mark.parametrize("case", ["straight", "turn", "slow turn, offset, baseline"])
def test_zero_rotation_renders_the_default_mount_bit_for_bit(asphalt, case):
    """mount_rotation_deg=0 gives exactly the frames, motions and settings of a simulator built without it."""
    sensor = _sensor(shape=SMALL, half_stroke=20.0)
    kw = {"straight": dict(motion=scenario_motion("straight", duration=0.2)),
          "turn": dict(motion=_constant(6.0, -0.4, 4.0), yaw_threshold_px=0.0),
          "slow turn, offset, baseline": dict(motion=_constant(4.0, 0.8, 0.6), camera_offset=(1.0, 0.3),
                                              baseline_exposure=0.001)}[case]
    motion = kw.pop("motion")
    default = DriveSimulator(motion, asphalt, sensor, seed=7, **kw)
    zero = DriveSimulator(motion, asphalt, sensor, seed=7, mount_rotation_deg=0.0, **kw)
    for k in (0, 3, 5):
        a, b = default.render(k), zero.render(k)
        assert np.array_equal(a.frame, b.frame)
        assert a.motion == b.motion and a.yaw_rendered == b.yaw_rendered
        if a.baseline is not None:
            assert np.array_equal(a.baseline, b.baseline)
    assert default.settings() == zero.settings()
    assert zero.settings()["mount_rotation_deg"] == 0.0
    assert zero.settings()["mount"].startswith("image +x = vehicle rear, image +y = vehicle right")


# --------------------------------------------------------------------------- the geometry, pixel by pixel
@pytest.mark.parametrize("case", ["travel and turn, offset camera", "translation at the mid heading"])
def test_a_turned_camera_matches_the_brute_force_view(asphalt, case):
    """With the camera turned by 30 deg the frame is the ground seen through the turned image axes.

    The patch, the motion in the image axes and the view's offset from the camera point (along image +y, turned
    with the camera) all enter: the same drive seen through the unturned axes reads far further off.
    """
    smooth = cv2.GaussianBlur(asphalt, (0, 0), 1.5)  # takes the resampling differences out of the comparison
    sensor = _sensor(noise_sigma=0.0, bit_depth=None, shape=SMALL, half_stroke=20.0)
    if case.startswith("travel"):
        sim = DriveSimulator(_constant(6.0, -0.8, 5.0), smooth, sensor, seed=3, yaw_threshold_px=0.0,
                             camera_offset=(0.4, -0.2), mount_rotation_deg=30.0)
        k = 2
    else:
        sim = DriveSimulator(_constant(4.0, 0.8, 0.6), smooth, sensor, seed=9, camera_offset=(1.0, 0.3),
                             mount_rotation_deg=30.0)
        k = 40
    frame = sim.render(k)
    assert frame.yaw_rendered == case.startswith("travel")
    right = np.std(frame.frame - _reference_frame(sim, k, 30.0, n=3000))
    wrong = np.std(frame.frame - _reference_frame(sim, k, 0.0, n=3000))
    assert right < 0.06 * frame.frame.std()  # measured 0.026 and 0.020
    assert right < 0.1 * wrong  # measured 0.020 and 0.015


def test_the_motion_given_to_the_renderer_is_in_the_turned_image_axes(asphalt):
    """(u_img, v_img) = R(-a) (u_cam, v_cam), the accelerations likewise; the yaw rate is -w whatever the mount."""
    t, z = np.array([0.0, 1.0, 10.0]), np.zeros(3)
    motion = DriveMotion(t, np.array([2.0, 12.0, 12.0]), np.array([0.5, -1.5, -1.5]), z + 3.0, "ramp and turn")
    sim = DriveSimulator(motion, asphalt, _sensor(shape=SMALL), seed=1, yaw_threshold_px=0.0,
                         camera_offset=(0.5, 0.2), mount_rotation_deg=25.0)
    plain = DriveSimulator(motion, asphalt, _sensor(shape=SMALL), seed=1, yaw_threshold_px=0.0,
                           camera_offset=(0.5, 0.2))
    a = math.radians(25.0)
    c, s = math.cos(a), math.sin(a)
    for k in (3, 10):
        m, m0 = sim.render(k).motion, plain.render(k).motion
        assert (m.u, m.v) == pytest.approx((c * m0.u + s * m0.v, -s * m0.u + c * m0.v), abs=1e-12)
        assert (m.accel_u, m.accel_v) == pytest.approx((c * m0.accel_u + s * m0.accel_v,
                                                        -s * m0.accel_u + c * m0.accel_v), abs=1e-9)
        assert abs(m0.accel_u) > 1 and m.yaw_rate == m0.yaw_rate == -3.0
    # the truth stays in the body frame
    for key, value in plain.truth().items():
        np.testing.assert_array_equal(sim.truth()[key], value)


# --------------------------------------------------------------------------- what the estimator and tracker read
def test_the_estimator_reads_the_velocity_turned_by_the_mount(turned_straight):
    """Straight travel with the camera turned by +2 deg: v_img / u_img = -tan(2 deg), since body = R(a) img."""
    sim, frames = turned_straight
    est = Estimator(VC, speed_unit="m/s")
    reads = [est.estimate(f.frame) for f in frames]
    assert len(reads) == 15 and all(r.valid for r in reads)
    u, v = np.mean([r.u for r in reads]), np.mean([r.v for r in reads])
    angle = math.degrees(math.atan2(v, u))
    assert angle == pytest.approx(-TURN, abs=0.2)  # measured -1.957 deg (seed 0; -1.93 to -1.96 over seeds 0-3)
    assert math.hypot(u, v) == pytest.approx(np.mean(sim.truth()["u"]), rel=0.005)


def _track(frames, rotation_deg):
    tracker = Tracker(Estimator(VC, speed_unit="m/s"), mount=Mount(rotation_deg=rotation_deg))
    rows = [f.row for f in track_frames(tracker, [(f.t, f.frame, None) for f in frames])]
    assert all(r.valid for r in rows)
    return np.array([r.u for r in rows]), np.array([r.v for r in rows])


def test_the_tracker_with_the_mount_reads_the_body_velocity(turned_straight):
    """Tracked with Mount(rotation_deg=2) the drive reads v = 0 within 0.05 m/s; with the default mount it reads
    v off by -u sin(2 deg) (-0.19 m/s at 5.6 m/s)."""
    sim, frames = turned_straight
    truth = sim.truth()
    u, v = _track(frames, TURN)
    assert np.max(np.abs(v - truth["v"])) < 0.05  # measured 0.016 (mean +0.004)
    assert np.mean(u - truth["u"]) == pytest.approx(0.0, abs=0.03)
    u0, v0 = _track(frames, 0.0)
    expected = -truth["u"] * math.sin(math.radians(TURN))
    assert np.mean(v0 - truth["v"]) == pytest.approx(np.mean(expected), abs=0.03)  # measured -0.190 for -0.194
    assert np.all(v0 - truth["v"] < -0.1)


# --------------------------------------------------------------------------- settings and the command
def test_a_bad_rotation_is_refused(asphalt, tmp_path, capsys):
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="mount_rotation_deg must be a finite angle in degrees"):
            DriveSimulator(_constant(5.0, 0.0, 0.0), asphalt, _sensor(shape=SMALL), mount_rotation_deg=bad)
    with pytest.raises(SystemExit) as exc:
        main(["simulate-drive", "--scenario", "straight", "--out", str(tmp_path / "x"), "--mount-rotation", "nan"])
    assert exc.value.code == 2 and "--mount-rotation must be finite" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_the_command_records_the_mount_and_tracks_back_with_it(tmp_path, capsys):
    """simulate-drive --mount-rotation 2: drive.json and sensor.toml record it, the summary's track line reads the
    sensor file, and ``mmbvel track`` with it (or --mount-rotation 2) on the frames reads the body velocity."""
    out = tmp_path / "drive"
    assert main(["simulate-drive", "--scenario", "straight", "--duration", "0.3", "--out", str(out),
                 "--mount-rotation", "2"]) == 0
    summary = capsys.readouterr().out
    track_line = next(line for line in summary.splitlines() if line.startswith("track it with:"))
    assert f"--config {out}/sensor.toml" in track_line
    assert read_sensor_file(out / "sensor.toml").rotation_deg == 2.0
    settings = json.loads((out / "drive.json").read_text())
    assert settings["mount_rotation_deg"] == 2.0
    assert "turned 2 deg counter-clockwise" in settings["mount"] and "--mount-rotation 2" in settings["mount"]
    truth = read_truth(out / "truth.csv")
    reads = {}
    for rot, flags in (("2", ["--mount-rotation", "2"]), ("0", ["--mount-rotation", "0"]),
                       ("file", ["--config", str(out / "sensor.toml")])):
        assert main(["track", str(out / "frames"), "--vc", str(VC), "--fps", "30", "--out", str(tmp_path / rot),
                     *flags]) == 0
        velocity = read_velocity(tmp_path / rot / "velocity.csv")
        assert len(velocity) == len(truth) == 9
        reads[rot] = np.asarray(velocity["v"], dtype=float) - truth["v"]
    capsys.readouterr()
    assert np.max(np.abs(reads["2"])) < 0.05
    assert np.max(np.abs(reads["file"])) < 0.05
    assert np.mean(reads["0"]) == pytest.approx(-np.mean(truth["u"]) * math.sin(math.radians(2.0)), abs=0.03)
    # without the flag the track line has no mount
    assert main(["simulate-drive", "--scenario", "straight", "--duration", "0.1", "--out", str(tmp_path / "plain"),
                 "--size", "64x48", "--half-stroke", "12"]) == 0
    assert read_sensor_file(tmp_path / "plain" / "sensor.toml").rotation_deg == 0.0
    assert json.loads((tmp_path / "plain" / "drive.json").read_text())["mount_rotation_deg"] == 0.0
