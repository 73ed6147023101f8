"""Tests of simulated drives (mmbvel.sim: motion, scenarios, sensors, DriveSimulator; ``mmbvel simulate-drive``): poses, conventions, sensors, files."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
from scipy import ndimage

import mmbvel
from mmbvel.cli.main import main
from mmbvel.io import read_encoder, read_gyro, read_sensor_file, read_truth
from mmbvel.sim import (
    GRAVITY,
    SCENARIOS,
    SLIP_RANGE,
    DriveMotion,
    DriveSimulator,
    SensorConfig,
    camera_velocity,
    encoder_samples,
    encoder_slip,
    ground_patch,
    gyro_samples,
    integrate_pose,
    load_motion,
    load_texture,
    modulation_displacement,
    motion_from_columns,
    scenario_motion,
)

VC = 25.0 / 3.6  # m/s
SMALL = (64, 96)


def _constant(u, v, w, duration=10.0):
    t = np.array([0.0, duration])
    one = np.ones(2)
    return DriveMotion(t, u * one, v * one, w * one, "constant")


def _sensor(**kw):
    half = kw.pop("half_stroke", 40.0)
    kw.setdefault("noise_sigma", 2.0)
    return SensorConfig(vc=VC, speed_unit="m/s", max_step_px=0.25, **kw).with_half_stroke(half)


@pytest.fixture(scope="module")
def asphalt():
    return load_texture("polyhaven_asphalt_02")


# --------------------------------------------------------------------------- poses
def test_constant_circle_closes_after_one_lap():
    """A constant-speed circle with side-slip: back at the start after 2 pi / w, heading 2 pi."""
    speed, radius, beta = 20 / 3.6, 20.0, 0.066
    w = speed / radius
    motion = _constant(speed * math.cos(beta), speed * math.sin(beta), w, duration=100.0)
    lap = 2 * math.pi / w
    x, y, psi = integrate_pose(motion, [lap / 4, lap / 2, lap], step=1 / 300)
    assert abs(x[2]) < 1e-4 and abs(y[2]) < 1e-4
    assert psi[2] == pytest.approx(2 * math.pi, abs=1e-12)
    # half a lap away is the diameter, perpendicular to the velocity direction beta off the heading
    assert math.hypot(x[1], y[1]) == pytest.approx(2 * radius, rel=1e-6)
    assert math.atan2(y[1], x[1]) == pytest.approx(math.pi / 2 + beta, abs=1e-6)
    # a counter-clockwise turn: the quarter-lap point lies on the left (+y)
    assert y[0] > 0


def test_pose_starts_at_zero_and_integrates_backwards():
    motion = _constant(10.0, 0.0, 0.0)
    x, y, psi = integrate_pose(motion, [-0.5, 0.0, 2.0])
    np.testing.assert_allclose(x, [-5.0, 0.0, 20.0], atol=1e-12)
    np.testing.assert_allclose(y, 0.0, atol=1e-12)
    np.testing.assert_allclose(psi, 0.0, atol=1e-12)


def test_camera_velocity_is_rigid_body():
    """(u - w y_c, v + w x_c): a camera ahead of the CG slides left in a left turn."""
    assert camera_velocity(5.0, 0.2, 0.5, (1.0, 0.0)) == pytest.approx((5.0, 0.7))
    assert camera_velocity(5.0, 0.2, 0.5, (0.0, 0.4)) == pytest.approx((4.8, 0.2))


# --------------------------------------------------------------------------- scenarios and logs
@pytest.mark.parametrize("name", SCENARIOS)
def test_scenarios_are_realistic(name):
    m = scenario_motion(name)
    speed = np.hypot(m.u, m.v)
    accel = np.gradient(m.u, m.t)
    x, y, psi = integrate_pose(m, [m.duration])
    distance = np.trapezoid(speed, m.t)
    assert np.all(np.abs(accel) <= 0.3 * GRAVITY + 1e-6)
    if name == "straight":
        assert speed.min() == pytest.approx(20 / 3.6) and speed.max() == pytest.approx(90 / 3.6)
        assert np.all(m.v == 0) and np.all(m.yaw_rate == 0)
    elif name.startswith("circle"):
        laps = int(name[-1])
        assert speed == pytest.approx(20 / 3.6)
        assert np.all(m.v > 0.2)  # kinematic side-slip points into the turn at low speed
        assert abs(x[0]) < 1e-3 and abs(y[0]) < 1e-3 and psi[0] == pytest.approx(2 * math.pi * laps)
        assert distance == pytest.approx(2 * math.pi * 20.0 * laps, rel=1e-6)
    else:
        assert 1000 < distance < 3000
        assert 20 / 3.6 <= speed.min() and speed.max() <= 50 / 3.6 + 1e-9
        assert np.abs(m.v).max() > 0.3 and m.v.min() < 0 < m.v.max()  # left and right turns slip
        assert math.hypot(x[0], y[0]) < 0.5 and psi[0] == pytest.approx(2 * math.pi, abs=1e-3)


def test_duration_shortens_a_scenario():
    m = scenario_motion("circle5", duration=3.0)
    assert m.duration == pytest.approx(3.0)
    with pytest.raises(ValueError, match="longer than the motion"):
        scenario_motion("circle1", duration=100.0)
    with pytest.raises(ValueError, match="unknown scenario"):
        scenario_motion("mountain")


def test_motion_columns_generic_and_comma2k19():
    g = motion_from_columns({"t": [1.0, 2.0], "u": [5.0, 6.0], "v": [0.1, 0.2], "yaw_rate": [0.0, 0.1]})
    assert list(g.t) == [0.0, 1.0] and list(g.v) == [0.1, 0.2]
    c = motion_from_columns({"t_s": [0.0, 0.05], "u_fwd_mps": [8.0, 8.1], "v_right_mps": [0.1, 0.2],
                             "yaw_rate_ccw_radps": [0.01, 0.02], "steering_deg": [0, 0]})
    assert list(c.v) == [-0.1, -0.2]  # right -> left
    with pytest.raises(ValueError, match="expected columns"):
        motion_from_columns({"time": [0, 1], "speed": [1, 2]})
    with pytest.raises(ValueError, match="times must increase"):
        motion_from_columns({"t": [0.0, 0.0], "u": [1, 1], "v": [0, 0], "yaw_rate": [0, 0]})


def test_bundled_highway_log():
    m = load_motion("highway")
    assert m.duration == pytest.approx(59.9492)
    assert m.u[0] == pytest.approx(7.9269) and m.v[0] == pytest.approx(-0.0854)
    assert m.yaw_rate[2] == pytest.approx(-0.00135)


def test_gyro_bias_and_noise_statistics():
    m = scenario_motion("circle5")
    bias, noise = 0.002, 0.005
    t, w = gyro_samples(m, rate=100.0, bias=bias, noise=noise, rng=7)
    assert t.size == math.ceil(m.duration * 100) and t[1] == pytest.approx(0.01)
    err = w - m.at(t)[2]
    assert err.mean() == pytest.approx(bias, abs=4 * noise / math.sqrt(t.size))
    assert err.std() == pytest.approx(noise, rel=0.03)
    # seeded: the same numbers again, other numbers for another seed
    assert np.array_equal(w, gyro_samples(m, rate=100.0, bias=bias, noise=noise, rng=7)[1])
    assert not np.array_equal(w, gyro_samples(m, rate=100.0, bias=bias, noise=noise, rng=8)[1])


def test_encoder_has_no_lateral_component_and_bounded_slip():
    """Wheel speed follows u (1 + slip), not |V|, even with a large lateral velocity."""
    m = _constant(5.0, 2.0, 0.0, duration=60.0)
    times = np.arange(1800) / 30.0
    clean, slip = encoder_samples(m, times, noise=0.0, rng=1)
    np.testing.assert_allclose(clean, 5.0 * (1 + slip), rtol=1e-12)
    noisy, slip2 = encoder_samples(m, times, noise=0.05, rng=1)
    np.testing.assert_array_equal(slip, slip2)
    resid = noisy - 5.0 * (1 + slip)
    assert resid.std() == pytest.approx(0.05, rel=0.08)
    assert abs(resid.mean()) < 4 * 0.05 / math.sqrt(times.size)
    assert SLIP_RANGE[0] <= slip.min() and slip.max() <= SLIP_RANGE[1]
    assert 0.01 <= slip.min() and slip.max() <= 0.02  # cruising: 1.5 +- 0.5 %
    assert np.abs(np.diff(slip, 2)).max() < 1e-4  # smooth: a slow drift, not noise


def test_encoder_slip_grows_when_speeding_up():
    """Traction slip: 4 % per g on top of the drift, positive when driving, negative when braking."""
    m = scenario_motion("straight")
    t = np.arange(int(m.duration * 30)) / 30.0
    a = m.forward_acceleration(t)
    assert a.max() > 0.2 * GRAVITY and a.min() < -0.2 * GRAVITY
    slip = encoder_slip(t, a, rng=2)
    np.testing.assert_allclose(slip - encoder_slip(t, np.zeros_like(t), rng=2), 0.04 * a / GRAVITY, atol=1e-15)
    assert SLIP_RANGE[0] <= slip.min() and slip.max() <= SLIP_RANGE[1]


# --------------------------------------------------------------------------- frames: the mount convention end to end
def test_straight_drive_frames_estimate_the_camera_point_velocity(asphalt):
    """Forward travel shows as u_img = forward speed, no lateral speed (image +x = rear)."""
    sensor = _sensor()
    sim = DriveSimulator(scenario_motion("straight", duration=1.0), asphalt, sensor, seed=4)
    truth = sim.truth()
    us, vs = [], []
    for k in (0, 5, 10, 15, 20, 25):
        r = mmbvel.estimate(sim.render(k).frame, vc=VC)
        assert r.valid
        us.append(r.u / truth["u_cam"][k] - 1)
        vs.append(r.v - truth["v_cam"][k])
        assert abs(us[-1]) < 0.03 and abs(vs[-1]) < 0.2
    assert abs(np.mean(us)) < 0.02 and abs(np.mean(vs)) < 0.1


def test_leftward_velocity_gives_positive_v(asphalt):
    """v = +0.5 m/s to the left: the estimator's v is positive (image +y = vehicle right)."""
    sim = DriveSimulator(_constant(8.0, 0.5, 0.0), asphalt, _sensor(), seed=5)
    est = [mmbvel.estimate(sim.render(k).frame, vc=VC) for k in (0, 7, 14)]
    assert all(r.valid and r.v > 0 for r in est)
    assert np.mean([r.v for r in est]) == pytest.approx(0.5, abs=0.1)
    assert np.mean([r.u for r in est]) == pytest.approx(8.0, rel=0.02)


def _shift(a, b):
    """(dx, dy) such that b(x + dx, y + dy) ~ a(x, y), by FFT cross-correlation."""
    a = a - a.mean()
    b = b - b.mean()
    c = np.fft.ifft2(np.conj(np.fft.fft2(a)) * np.fft.fft2(b)).real
    dy, dx = np.unravel_index(np.argmax(c), c.shape)
    h, w = a.shape
    return (dx if dx <= w // 2 else dx - w), (dy if dy <= h // 2 else dy - h)


def test_baseline_frames_move_with_the_ground(asphalt):
    """Unmodulated frames: forward and leftward travel move the ground toward image +x and +y."""
    u, v, fps = 1.5, 0.3, 30.0
    sim = DriveSimulator(_constant(u, v, 0.0), asphalt, _sensor(noise_sigma=0.0), fps=fps, seed=6,
                         baseline_exposure=0.001)
    f0, f1 = sim.render(3).baseline, sim.render(4).baseline
    assert f0.shape == (192, 256) and f0.dtype == np.uint8
    dx, dy = _shift(f0.astype(float), f1.astype(float))
    assert (dx, dy) == (round(u / fps * 1000), round(v / fps * 1000))  # (50, 10) px


def _reference_frame(sim, k, mount_deg=0.0, *, yaw_sign=1.0, n=1500):
    """Brute force from the stated convention: average the ground at P_cam + R(psi + a) (-(q - (0, m - m_c))) / scale
    over the exposure, the camera point being the centre of the swept view (the stroke's mean displacement m_c) and a
    the camera's turn on its bracket."""
    s = sim.sensor
    H, W = s.shape
    T = s.exposure
    tau = (np.arange(n) + 0.5) / n * T
    m = sim.motion
    motion = DriveMotion(m.t, m.u, m.v, yaw_sign * m.yaw_rate)
    x, y, psi = integrate_pose(motion, sim.times[k] - T / 2 + tau, step=1e-4)
    stroke = modulation_displacement(tau, s) * s.px_per_unit_time
    stroke -= stroke.mean()  # tau covers the exposure evenly: the mean is the stroke's centre
    qy, qx = np.mgrid[0:H, 0:W].astype(float)
    qx -= (W - 1) / 2
    qy -= (H - 1) / 2
    (c0, r0), sc = sim.texture_origin, s.scale
    xc, yc = sim.camera_offset
    tex = sim.texture.astype(float)
    acc = np.zeros((H, W))
    a = math.radians(mount_deg)
    for xi, yi, p, mi in zip(x, y, psi, stroke):
        c, sn = math.cos(p), math.sin(p)
        px, py = xi + c * xc - sn * yc, yi + sn * xc + c * yc
        cv, sv = math.cos(p + a), math.sin(p + a)
        ax, ay = qx, qy - mi
        X = px - (cv * ax - sv * ay) / sc
        Y = py - (sv * ax + cv * ay) / sc
        acc += ndimage.map_coordinates(tex, [r0 - Y * sc, c0 + X * sc], order=1, mode="grid-wrap")
    return acc / n


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.3, -0.1)])
def test_turn_renders_with_the_right_sign(asphalt, offset):
    """A pure yaw (w > 0, counter-clockwise) matches the brute-force view; the opposite turn does not.

    This pins MotionState.yaw_rate = -w: the ground turns by -w against the body, and the image axes
    (rear, right) keep the body's handedness. With an offset camera the turn also moves the camera point.
    """
    smooth = cv2.GaussianBlur(asphalt, (0, 0), 1.5)  # takes the resampling differences out of the comparison
    sensor = _sensor(noise_sigma=0.0, bit_depth=None, shape=SMALL, half_stroke=20.0)
    sim = DriveSimulator(_constant(0.0, 0.0, 15.0), smooth, sensor, seed=3, yaw_threshold_px=0.0, camera_offset=offset)
    frame = sim.render(2)
    assert frame.yaw_rendered and sim.rotation_px(2) > 4
    right = np.std(frame.frame - _reference_frame(sim, 2))
    wrong = np.std(frame.frame - _reference_frame(sim, 2, yaw_sign=-1.0))
    assert right < 0.1 * wrong
    assert right < 0.15 * frame.frame.std()


def test_a_vehicle_turning_while_it_drives_is_rendered_as_a_steady_turn(asphalt):
    """Travel and turn together match the brute force from the world poses.

    The camera point moves at a constant velocity in the body axes, so the ground passes the image centre at
    (u_cam, v_cam) throughout the exposure. Translating the view at a constant velocity while turning it is off
    by w u T^2 / 8 px in the middle of the exposure (1.2 px here) and reads 3-4 times further from the reference.
    """
    smooth = cv2.GaussianBlur(asphalt, (0, 0), 1.5)
    sensor = _sensor(noise_sigma=0.0, bit_depth=None, shape=SMALL, half_stroke=40.0)
    sim = DriveSimulator(_constant(12.0, -0.8, -6.0), smooth, sensor, seed=3, yaw_threshold_px=0.0)
    frame = sim.render(2)
    assert frame.yaw_rendered
    assert np.std(frame.frame - _reference_frame(sim, 2, n=3000)) < 0.1 * frame.frame.std()


def test_a_vehicle_speeding_up_is_rendered_with_the_speed_changing_during_the_exposure(asphalt):
    """u ramps 2 -> 12 m/s in 0.2 s (50 m/s^2): the frame matches the brute force from the world poses.

    Holding the velocity at its mid-exposure value puts the path a T^2 / 8 (0.8 px here) off in the middle of
    the exposure, and reads 5-6 times further from the reference.
    """
    smooth = cv2.GaussianBlur(asphalt, (0, 0), 1.5)
    sensor = _sensor(noise_sigma=0.0, bit_depth=None, shape=SMALL, half_stroke=40.0)
    t, z = np.array([0.0, 0.2, 10.0]), np.zeros(3)
    sim = DriveSimulator(DriveMotion(t, np.array([2.0, 12.0, 12.0]), z + 0.3, z, "ramp"), smooth, sensor, seed=3)
    frame = sim.render(3)
    assert np.std(frame.frame - _reference_frame(sim, 3, n=3000)) < 0.06 * frame.frame.std()


def test_a_turn_too_slow_to_render_is_a_translation_and_reads_as_the_rendered_turn(asphalt):
    """Below the yaw threshold the frame is the translation at the camera point's velocity, nothing standing in for
    the turn; the same turn rendered reads the same u (a steady turn does not lean the V)."""
    w, u = 0.12, 12.0
    sensor = _sensor(noise_sigma=2.0, half_stroke=40.0)
    slow = DriveSimulator(_constant(u, 0.0, w), asphalt, sensor, seed=5)
    turned = DriveSimulator(_constant(u, 0.0, w), asphalt, sensor, seed=5, yaw_threshold_px=0.0)
    reads = {}
    for name, sim in (("slow", slow), ("turned", turned)):
        frames = [sim.render(k) for k in (20, 21, 22, 23)]
        reads[name] = [mmbvel.estimate(f.frame, vc=VC) for f in frames]
        assert all(r.valid for r in reads[name])
    a, b = slow.render(20), turned.render(20)
    assert not a.yaw_rendered and b.yaw_rendered
    assert a.motion.yaw_rate == 0.0 and a.motion.accel_v == pytest.approx(0.0, abs=1e-9)
    assert b.motion.yaw_rate == pytest.approx(-w) and b.motion.accel_v == pytest.approx(0.0, abs=1e-9)
    for r_slow, r_turned in zip(reads["slow"], reads["turned"]):
        assert r_slow.u == pytest.approx(r_turned.u, abs=3 * math.hypot(r_slow.sigma_u, r_turned.sigma_u))
    assert np.mean([r.u for r in reads["turned"]]) == pytest.approx(u, rel=0.01)


def test_translation_matches_brute_force(asphalt):
    """The image-aligned ground patch and the renderer's origin put every pixel where the convention says."""
    smooth = cv2.GaussianBlur(asphalt, (0, 0), 1.5)
    sensor = _sensor(noise_sigma=0.0, bit_depth=None, shape=SMALL, half_stroke=20.0)
    motion = _constant(4.0, 0.8, 0.6)  # a slow turn, below the yaw threshold: rendered at the mid heading
    sim = DriveSimulator(motion, smooth, sensor, seed=9, camera_offset=(1.0, 0.3))
    k = 40  # heading 0.8 rad by then
    frame = sim.render(k)
    assert not frame.yaw_rendered
    assert np.std(frame.frame - _reference_frame(sim, k)) < 0.05 * frame.frame.std()


def test_frames_are_reproducible_and_seeded(asphalt):
    sensor = _sensor(shape=SMALL)
    a = DriveSimulator(_constant(5.0, 0.0, 0.0), asphalt, sensor, seed=1)
    b = DriveSimulator(_constant(5.0, 0.0, 0.0), asphalt, sensor, seed=1)
    c = DriveSimulator(_constant(5.0, 0.0, 0.0), asphalt, sensor, seed=2)
    assert np.array_equal(a.render(3).frame, b.render(3).frame)
    assert not np.array_equal(a.render(3).frame, c.render(3).frame)
    with pytest.raises(ValueError, match="m/s"):
        DriveSimulator(_constant(5.0, 0.0, 0.0), asphalt, SensorConfig(speed_unit="km/h"))


def test_an_unlocked_stroke_drifts_in_phase_from_frame_to_frame(asphalt, tmp_path, capsys):
    """phase_drift: frame k is rendered with the stroke's phase moved by k * drift (mod 1), the rest unchanged."""
    from dataclasses import replace

    sensor = _sensor(shape=SMALL, half_stroke=15.0, profile="cam", turn_fraction=0.12, phase=0.3)
    drifting = DriveSimulator(_constant(5.0, 0.3, 0.0), asphalt, sensor, seed=4, phase_drift=0.45)
    assert np.array_equal(drifting.render(0).frame, DriveSimulator(_constant(5.0, 0.3, 0.0), asphalt, sensor,
                                                                   seed=4).render(0).frame)
    at = replace(sensor, phase=(0.3 + 3 * 0.45) % 1.0)
    locked = DriveSimulator(_constant(5.0, 0.3, 0.0), asphalt, at, seed=4)
    assert np.array_equal(drifting.render(3).frame, locked.render(3).frame)
    assert not np.array_equal(drifting.render(3).frame,
                              DriveSimulator(_constant(5.0, 0.3, 0.0), asphalt, sensor, seed=4).render(3).frame)
    assert drifting.settings()["phase_drift_per_frame"] == 0.45
    with pytest.raises(ValueError, match="phase_drift must be a finite number"):
        DriveSimulator(_constant(5.0, 0.0, 0.0), asphalt, sensor, phase_drift=float("nan"))
    out = tmp_path / "drive"
    assert main(["simulate-drive", "--scenario", "straight", "--duration", "0.1", "--out", str(out), "--profile", "cam",
                 "--turn-fraction", "0.1", "--phase-drift", "0.2", *_FAST]) == 0
    settings = json.loads((out / "drive.json").read_text())
    assert settings["phase_drift_per_frame"] == 0.2
    # the summary says how to track the drive: with the sensor file it wrote, which holds the exposure and the cam
    assert f"--config {out}/sensor.toml" in capsys.readouterr().out
    sensor_file = read_sensor_file(out / "sensor.toml")
    assert sensor_file.exposure == pytest.approx(settings["exposure_s"], rel=1e-12)
    assert (sensor_file.stroke, sensor_file.turn_share) == ("cam", 0.1)
    with pytest.raises(SystemExit) as exc:
        main(["simulate-drive", "--scenario", "straight", "--out", str(tmp_path / "x"), "--phase-drift", "inf"])
    assert exc.value.code == 2 and "--phase-drift must be finite" in capsys.readouterr().err


# --------------------------------------------------------------------------- the command
_FAST = ["--size", "64x48", "--half-stroke", "12"]


def test_cli_writes_the_layout(tmp_path, capsys):
    out = tmp_path / "drive"
    status = main(["simulate-drive", "--scenario", "circle1", "--duration", "0.2", "--out", str(out),
                   "--baseline-frames", "--seed", "3", *_FAST])
    assert status == 0
    summary = capsys.readouterr().out
    assert "6 frames" in summary and "m/s" in summary
    frames = sorted((out / "frames").iterdir())
    assert [f.name for f in frames] == [f"frame_{k:06d}.png" for k in range(6)]
    assert len(list((out / "frames_unmodulated").glob("frame_*.png"))) == 6
    img = cv2.imread(str(frames[0]), cv2.IMREAD_UNCHANGED)
    assert img.shape == (48, 64) and img.dtype == np.uint8

    truth = read_truth(out / "truth.csv")
    assert truth.names[:7] == ("t", "u", "v", "yaw_rate", "x", "y", "heading")
    assert len(truth) == 6
    np.testing.assert_allclose(truth["t"], np.arange(6) / 30.0, atol=1e-9)
    assert truth["x"][0] == 0 and truth["y"][0] == 0 and truth["heading"][0] == 0
    assert np.all(truth["v"] > 0) and np.all(truth["yaw_rate"] > 0)
    gyro = read_gyro(out / "gyro.csv")
    assert len(gyro) == 20 and gyro["t"][1] == pytest.approx(0.01)
    encoder = read_encoder(out / "encoder.csv")
    assert encoder.names == ("t", "speed") and len(encoder) == 6

    settings = json.loads((out / "drive.json").read_text())
    for key in ("vc_mps", "fps", "exposure_s", "scale_px_per_m", "half_stroke_px", "camera_offset_m", "texture",
                "seed", "units", "baseline_exposure_s"):
        assert key in settings
    assert settings["seed"] == 3 and settings["half_stroke_px"] == pytest.approx(12.0)


def test_cli_refuses_a_non_empty_out_without_overwrite(tmp_path, capsys):
    out = tmp_path / "drive"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    args = ["simulate-drive", "--scenario", "straight", "--duration", "0.1", "--out", str(out), *_FAST]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert not (out / "truth.csv").exists()
    assert main([*args, "--overwrite"]) == 0
    assert (out / "truth.csv").exists() and (out / "notes.txt").exists()


def test_cli_bad_motion_file(tmp_path, capsys):
    bad = tmp_path / "motion.csv"
    bad.write_text("time,speed\n0,1\n1,2\n")
    assert main(["simulate-drive", "--motion", str(bad), "--out", str(tmp_path / "d"), *_FAST]) == 2
    err = capsys.readouterr().err
    assert "expected columns t,u,v,yaw_rate" in err and str(bad) in err
    assert main(["simulate-drive", "--motion", str(tmp_path / "missing.csv"), "--out", str(tmp_path / "d")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_cli_highway_motion(tmp_path, capsys):
    out = tmp_path / "hw"
    assert main(["simulate-drive", "--motion", "highway", "--duration", "1", "--out", str(out), *_FAST]) == 0
    truth = read_truth(out / "truth.csv")
    assert len(truth) == 30
    assert truth["u"][0] == pytest.approx(7.9269) and truth["v"][0] == pytest.approx(-0.0854)
    assert json.loads((out / "drive.json").read_text())["motion_source"] == "highway"


def test_ground_patch_is_the_tiled_ground_across_seams(asphalt):
    """The rotated patch equals bilinear sampling of the tiled texture at the stated world points."""
    shape, margin, scale = (40, 60), 700, 1000.0  # a patch of 1440 x 1460 px: crosses the 1024 px seams
    heading, cam, origin = 2.1, (-3.7, 12.25), (100.5, 900.25)
    patch = ground_patch(asphalt, cam, heading, scale=scale, shape=shape, margin=margin, texture_origin=origin)
    j, i = np.mgrid[0:patch.shape[0]:7, 0:patch.shape[1]:7].astype(float)
    qx = i - margin - (shape[1] - 1) / 2
    qy = j - margin - (shape[0] - 1) / 2
    c, s = math.cos(heading), math.sin(heading)
    X = cam[0] - (c * qx - s * qy) / scale
    Y = cam[1] - (s * qx + c * qy) / scale
    ref = ndimage.map_coordinates(asphalt, [origin[1] - Y * scale, origin[0] + X * scale], order=1, mode="grid-wrap")
    assert np.abs(patch[::7, ::7] - ref).max() < 0.05


def test_with_standstill_starts_from_rest():
    """A standstill prefix holds everything at zero, then ramps to the drive's first sample at 0.2 g."""
    from mmbvel.sim import scenario_motion

    m = scenario_motion("straight", duration=5.0)
    s = m.with_standstill(3.0)
    u, v, w = s.at(np.array([0.0, 1.5, 3.0]))
    np.testing.assert_allclose([u, v, w], 0.0)
    ramp = m.u[0] / (0.2 * 9.80665)
    assert s.duration == pytest.approx(m.duration + 3.0 + ramp)
    assert s.at(3.0 + ramp)[0] == pytest.approx(m.u[0])
    assert np.max(np.abs(np.diff(s.u) / np.diff(s.t))) < 0.21 * 9.80665 + np.max(np.abs(np.gradient(m.u, m.t)))
    with pytest.raises(ValueError, match="positive"):
        m.with_standstill(0.0)


def test_the_start_from_rest_reads_a_small_v():
    """The urban drive's first frames of motion (u 0.2-1 m/s, vc 6.9 m/s): v stays near 0 within its sigma.

    Two drives' 13 frames each. At these crawls a frame can land on a rival optimum (one of the 26, at
    u 0.46 m/s, reads v 2.7 m/s off at 3.7 sigma): at most one does, and the rest read v within 0.5 m/s
    with sigmas that say so.
    """
    from mmbvel.sim import DriveSimulator, SensorConfig, load_texture, scenario_motion

    motion = scenario_motion("urban").with_standstill(10.0)
    sensor = SensorConfig(vc=25.0 / 3.6, speed_unit="m/s", scale=1000.0, shape=(192, 256), noise_sigma=2.0,
                          bit_depth=8, max_step_px=0.25).with_half_stroke(40.0)
    e_v, z = [], []
    for seed in (0, 1):
        sim = DriveSimulator(motion, load_texture("polyhaven_asphalt_02", seed=0), sensor, fps=30.0, seed=seed)
        truth = sim.truth()
        est = mmbvel.Estimator(25.0 / 3.6)
        for k in range(303, 316):
            r = est.estimate(sim.render(k).frame)
            assert r.valid, r.error
            e_v.append(abs(r.v - truth["v_cam"][k]))
            z.append(e_v[-1] / r.sigma_v)
    e_v, z = np.array(e_v), np.array(z)
    assert np.sum(e_v > 0.5) <= 1 and e_v.max() < 3.0, np.round(e_v, 2)
    # honest sigmas: the median |error| / sigma is about 0.2-0.3 here, and beyond 3 sigma is the one rival at most
    assert np.median(z) < 0.67 and np.sum(z > 3.0) <= 1, np.round(z, 2)
