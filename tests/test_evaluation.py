"""Evaluation against ground truth: error statistics, dead reckoning, the baselines and `mmbvel evaluate`."""

import json
import math

import numpy as np
import pytest

from mmbvel.cli.main import main
from mmbvel.evaluation import (
    GAUSSIAN_MEDIAN_RATIO,
    align_start,
    beyond_range,
    camera_to_cg,
    dead_reckon,
    encoder_baseline,
    heading_from_gyro,
    nis_consistency,
    phase_correlation_velocities,
    position_errors,
    sigma_coverage,
    velocity_errors,
)
from mmbvel.io import TumWriter, VelocityWriter, write_csv_series, write_frame
from mmbvel.sim import load_texture


def _arc(t, u=10.0, v=0.3, r=0.1):
    """truth.csv columns of a steady drift on a circle, the pose in closed form."""
    t = np.asarray(t, dtype=float)
    psi = r * t
    if r:
        x = (u * np.sin(psi) + v * (np.cos(psi) - 1.0)) / r
        y = (u * (1.0 - np.cos(psi)) + v * np.sin(psi)) / r
    else:
        x, y = u * t, v * t
    n = t.size
    return {"t": t, "u": np.full(n, u), "v": np.full(n, v), "yaw_rate": np.full(n, r), "x": x, "y": y, "heading": psi}


@pytest.fixture(scope="module")
def asphalt():
    return load_texture("polyhaven_asphalt_02")


# ----------------------------------------------------------------------------- velocity errors


def test_perfect_track_has_no_velocity_error():
    truth = _arc(np.arange(0.0, 6.0, 0.01), u=12.0, v=-0.4)
    t = np.arange(0.0, 5.9, 1 / 30)
    r = velocity_errors(t, np.full(t.size, 12.0), np.full(t.size, -0.4), np.ones(t.size, bool), truth)
    assert r["n"] == r["n_valid"] == r["n_compared"] == t.size
    assert r["valid_fraction"] == 1.0
    for key in ("mean_abs", "std_abs", "bias", "rmse", "max_abs"):
        assert r["u"][key] == pytest.approx(0.0, abs=1e-12)
        assert r["v"][key] == pytest.approx(0.0, abs=1e-12)
    assert r["u"]["mean_percent"] == pytest.approx(0.0, abs=1e-10)
    assert r["slip_deg"]["mean_abs"] == pytest.approx(0.0, abs=1e-10)


def test_constant_offset_is_the_error_and_invalid_frames_are_counted():
    t = np.arange(0.0, 10.0, 0.05)
    u_true = np.linspace(2.0, 30.0, t.size)  # 7 to 108 km/h: every band of Table IV and the open one
    truth = {"t": t, "u": u_true, "v": np.zeros(t.size)}
    valid = np.ones(t.size, bool)
    valid[::10] = False
    u = np.where(valid, u_true + 0.1, np.nan)
    v = np.where(valid, -0.05, np.nan)
    r = velocity_errors(t, u, v, valid, truth)
    assert r["valid_fraction"] == pytest.approx(0.9)
    assert r["u"]["mean_abs"] == pytest.approx(0.1) and r["u"]["bias"] == pytest.approx(0.1)
    assert r["u"]["std"] == pytest.approx(0.0, abs=1e-9)
    assert r["v"]["mean_abs"] == pytest.approx(0.05) and r["v"]["bias"] == pytest.approx(-0.05)
    ok = valid
    assert r["u"]["mean_percent"] == pytest.approx(np.mean(10.0 / u_true[ok]))
    beta = np.degrees(np.abs(np.arctan2(-0.05, u_true[ok] + 0.1)))
    assert r["slip_deg"]["mean_abs"] == pytest.approx(beta.mean())
    bands = {(b["lo_kmh"], b["hi_kmh"]): b for b in r["bands"]}
    assert set(bands) == {(0, 20), (20, 40), (40, 60), (60, 80), (80, 100), (100, math.inf)}
    assert sum(b["n"] for b in r["bands"]) == ok.sum()
    for b in r["bands"]:
        assert b["mean_abs"] == pytest.approx(0.1)


def test_a_stale_flag_with_no_number_is_not_valid():
    truth = {"t": [0.0, 1.0], "u": [5.0, 5.0], "v": [0.0, 0.0]}
    r = velocity_errors([0.0, 0.5, 1.0], [5.0, np.nan, 5.0], [0.0, 0.0, 0.0], [True, True, True], truth)
    assert r["n_valid"] == 2 and r["valid_fraction"] == pytest.approx(2 / 3)


def test_velocity_errors_reject_ragged_input():
    with pytest.raises(ValueError, match="one length"):
        velocity_errors([0.0, 1.0], [1.0], [0.0, 0.0], [1, 1], {"t": [0, 1], "u": [1, 1], "v": [0, 0]})


# ----------------------------------------------------------------------------- position errors


def test_position_errors_on_a_circle():
    """A path 0.2 m outside a circle of 20 m: a constant error, the distance is the arc length."""
    R, w = 20.0, 0.25
    t = np.linspace(0.0, 2 * np.pi / w, 2001)
    truth = {"t": t, "x": R * np.cos(w * t), "y": R * np.sin(w * t)}
    x, y = (R + 0.2) * np.cos(w * t), (R + 0.2) * np.sin(w * t)
    r = position_errors(t, x, y, truth)
    assert r["mean"] == pytest.approx(0.2) and r["rmse"] == pytest.approx(0.2) and r["max"] == pytest.approx(0.2)
    assert r["distance"] == pytest.approx(2 * np.pi * R, rel=1e-5)
    assert r["max_ratio"] == pytest.approx(0.2 / 10.0, rel=1e-2)  # at the first sample past 10 m
    assert r["max_percent"] == pytest.approx(100 * r["max_ratio"])
    s = r["series"]
    assert np.isnan(s["ratio"][0]) and s["distance"][0] == 0.0
    assert s["ratio"][-1] == pytest.approx(0.2 / (2 * np.pi * R), rel=1e-4)


def test_position_errors_of_a_growing_drift_and_a_short_run():
    t = np.linspace(0.0, 10.0, 101)
    truth = {"t": t, "x": 5.0 * t, "y": np.zeros_like(t)}
    r = position_errors(t, 5.0 * t, 0.01 * 5.0 * t, truth)  # 1 % of the distance, sideways
    assert r["max_percent"] == pytest.approx(1.0)
    assert r["final"] == pytest.approx(0.5) and r["t_max"] == 10.0
    short = position_errors(t[:5], 5.0 * t[:5], np.zeros(5), truth)  # 2 m: no ratio after 10 m
    assert short["max"] == 0.0 and math.isnan(short["max_ratio"])
    outside = position_errors(t + 20.0, 5.0 * t, 0.0 * t, truth)
    assert outside["n"] == 0 and math.isnan(outside["mean"])


def test_align_start_moves_the_first_pose_onto_the_truth():
    truth = _arc(np.linspace(0.0, 5.0, 501))
    t = truth["t"][::10]
    # the same path seen from a start at (5, -3) heading 1 rad
    c, s = math.cos(1.0), math.sin(1.0)
    x = 5.0 + c * truth["x"][::10] - s * truth["y"][::10]
    y = -3.0 + s * truth["x"][::10] + c * truth["y"][::10]
    xa, ya, ha = align_start(t, x, y, truth["heading"][::10] + 1.0, truth)
    np.testing.assert_allclose(xa, truth["x"][::10], atol=1e-9)
    np.testing.assert_allclose(ya, truth["y"][::10], atol=1e-9)
    np.testing.assert_allclose(ha, truth["heading"][::10], atol=1e-12)


# ----------------------------------------------------------------------------- dead reckoning


def test_dead_reckoning_of_constant_speed_and_yaw_rate_closes_a_circle():
    U, w = 5.0, 2 * np.pi / 10.0
    t = np.arange(0.0, 10.0 + 1e-9, 0.01)
    tg = np.arange(0.0, 10.5, 0.005)
    tr = dead_reckon(t, np.full(t.size, U), np.zeros(t.size), tg, np.full(tg.size, w), x0=1.0, y0=2.0, heading0=0.5)
    assert tr.heading[-1] == pytest.approx(0.5 + 2 * np.pi)
    assert math.hypot(tr.x[-1] - 1.0, tr.y[-1] - 2.0) < 1e-4
    # every point is U / w from the circle's centre, to the left of the start heading
    cx, cy = 1.0 - U / w * math.sin(0.5), 2.0 + U / w * math.cos(0.5)
    np.testing.assert_allclose(np.hypot(tr.x - cx, tr.y - cy), U / w, rtol=1e-4)


def test_dead_reckoning_bridges_invalid_frames_and_checks_input():
    t = np.arange(0.0, 2.0, 0.1)
    u = np.full(t.size, 3.0)
    u[5:8] = np.nan
    tr = dead_reckon(t, u, np.zeros(t.size), [0.0, 2.0], [0.0, 0.0])
    assert tr.x[-1] == pytest.approx(3.0 * t[-1]) and np.all(tr.y == 0.0)
    with pytest.raises(ValueError, match="no finite velocity"):
        dead_reckon(t, np.full(t.size, np.nan), np.zeros(t.size), [0.0], [0.0])
    with pytest.raises(ValueError, match="increase"):
        dead_reckon(t[::-1], u, np.zeros(t.size), [0.0], [0.0])


def test_heading_integrates_a_ramp_of_yaw_rate_exactly():
    tg = np.linspace(0.0, 4.0, 9)
    t = np.array([1.0, 1.3, 2.0, 3.7, 5.0])  # 5 s is past the log: the last rate is held
    h = heading_from_gyro(t, tg, 0.5 * tg)  # rate 0.5 t: heading 0.25 t^2
    expect = 0.25 * t**2
    expect[-1] = 0.25 * 16.0 + 2.0 * 1.0
    np.testing.assert_allclose(h, expect - expect[0], atol=1e-12)


def test_encoder_baseline_misses_the_side_slip():
    truth = _arc(np.arange(0.0, 6.0, 0.01), u=10.0, v=0.5, r=0.0)
    enc = {"t": truth["t"], "speed": truth["u"]}
    gyro = {"t": truth["t"], "yaw_rate": truth["yaw_rate"]}
    tr = encoder_baseline(enc, gyro)
    np.testing.assert_allclose(tr.x, truth["x"], atol=1e-9)
    assert np.all(tr.y == 0.0) and np.all(tr.v == 0.0)
    r = position_errors(tr.t, tr.x, tr.y, truth)
    assert r["final"] == pytest.approx(0.5 * truth["t"][-1])


def test_camera_to_cg_of_a_turning_body():
    # camera 1.5 m ahead, 0.2 m left of the CG; turning left at 0.4 rad/s with the CG at (10, 0.3)
    u_cam, v_cam = 10.0 - 0.4 * 0.2, 0.3 + 0.4 * 1.5
    u, v = camera_to_cg(u_cam, v_cam, 0.4, (1.5, 0.2))
    assert float(u) == pytest.approx(10.0) and float(v) == pytest.approx(0.3)


# ----------------------------------------------------------------------------- phase correlation


def test_phase_correlation_recovers_an_np_roll_shift_with_its_sign(asphalt):
    a = asphalt[200:392, 300:556]
    b = np.roll(a, (-4, 7), axis=(0, 1))  # ground 7 px toward the rear (+x), 4 px to the left (-y)
    fps, scale = 30.0, 60.0
    r = phase_correlation_velocities([a, b], fps, scale)
    assert len(r) == 1 and bool(r.valid[0]) and r.response[0] > 0.5
    assert r.shift_x[0] == pytest.approx(7.0, abs=0.05) and r.shift_y[0] == pytest.approx(-4.0, abs=0.05)
    assert r.u[0] == pytest.approx(7.0 * fps / scale, abs=0.05 * fps / scale)  # forward
    assert r.v[0] == pytest.approx(-4.0 * fps / scale, abs=0.05 * fps / scale)  # to the right
    assert r.t[0] == pytest.approx(0.5 / fps)


def test_phase_correlation_of_a_real_translation_and_uint8_frames(asphalt):
    # the ground moves 9 px along +x and 3 px along +y per frame: each crop starts that much earlier
    crops = [asphalt[500 - 3 * k:596 - 3 * k, 600 - 9 * k:728 - 9 * k].astype(np.uint8) for k in range(6)]
    r = phase_correlation_velocities(iter(crops), 20.0, 50.0)
    np.testing.assert_allclose(r.shift_x, 9.0, atol=0.15)
    np.testing.assert_allclose(r.shift_y, 3.0, atol=0.15)
    np.testing.assert_allclose(r.u, 9.0 * 20.0 / 50.0, atol=0.06)
    assert np.all(r.valid)


def test_phase_correlation_flags_a_shift_beyond_the_field_of_view(asphalt):
    a = asphalt[100:196, 100:228]
    far = asphalt[100:196, 600:728]  # 500 px away: the frames share no ground
    r = phase_correlation_velocities([a, np.roll(a, 5, axis=1), far], 30.0, 30.0)
    assert list(r.valid) == [True, False]
    assert r.peak_ratio[0] > 50.0 and r.peak_ratio[1] < 8.0
    assert np.isnan(r.u[1]) and np.isnan(r.v[1])
    # the response alone is a weak test: here it stays just above 0.1
    loose = phase_correlation_velocities([a, np.roll(a, 5, axis=1), far], 30.0, 30.0, min_peak_ratio=0.0)
    assert 0.1 < loose.response[1] < 0.2 and loose.valid[1]
    strict = phase_correlation_velocities([a, far], 30.0, 30.0, min_response=0.5, min_peak_ratio=0.0)
    assert not strict.valid[0]
    # from the true speed: 500 px per frame at 30 px/m and 30 fps is 500 m/s, beyond 64 px
    assert list(beyond_range([5.0 * 30 / 30, 500.0], [0.0, 0.0], 30.0, 30.0, a.shape)) == [False, True]
    assert list(beyond_range([0.0], [1.7], 30.0, 30.0, a.shape)) == [False]
    assert list(beyond_range([0.0], [48.1], 30.0, 30.0, a.shape)) == [True]  # more than H/2 = 48 px sideways


def test_phase_correlation_checks_its_input(asphalt):
    a = asphalt[:64, :64]
    with pytest.raises(ValueError, match="frame 1"):
        phase_correlation_velocities([a, asphalt[:64, :80]], 30.0, 30.0)
    with pytest.raises(ValueError, match="2-D"):
        phase_correlation_velocities([np.zeros((4, 4, 3))], 30.0, 30.0)
    with pytest.raises(ValueError, match="scale"):
        phase_correlation_velocities([a, a], 30.0, 0.0)
    with pytest.raises(ValueError, match="t has"):
        phase_correlation_velocities([a, a], 30.0, 30.0, t=[0.0])


def test_sigma_coverage_of_gaussian_errors_and_of_too_small_sigmas():
    """Errors drawn with their sigma cover 68 / 95 / 99.7 %; sigmas half the truth cover less, and the median says 2x."""
    rng = np.random.default_rng(21)
    s = rng.uniform(0.5, 2.0, 20000)
    e = rng.normal(0.0, s)
    r = sigma_coverage(e, s)
    assert r["n"] == 20000
    for k, want in ((1.0, 0.683), (2.0, 0.954), (3.0, 0.997)):
        assert r["within"][k] == pytest.approx(want, abs=0.01)
        assert r["expected"][k] == pytest.approx(want, abs=0.001)
    assert r["median_ratio"] == pytest.approx(GAUSSIAN_MEDIAN_RATIO, abs=0.02)
    small = sigma_coverage(e, s / 2)
    assert small["within"][2.0] == pytest.approx(0.683, abs=0.01)
    assert small["median_ratio"] == pytest.approx(2 * GAUSSIAN_MEDIAN_RATIO, abs=0.04)
    # sigmas that are not positive and finite, and errors that are not finite, are left out, not counted as covered
    r = sigma_coverage([0.1, np.nan, 0.1, 5.0], [1.0, 1.0, 0.0, 1.0])
    assert r["n"] == 2 and r["within"][1.0] == 0.5
    with pytest.raises(ValueError, match="one length"):
        sigma_coverage([1.0, 2.0], [1.0])


def test_nis_consistency_tells_a_consistent_filter_from_overconfident_and_timid_ones():
    rng = np.random.default_rng(22)
    nis = rng.chisquare(2, 3000)
    assert nis_consistency(nis)["verdict"] == "consistent"
    assert nis_consistency(nis)["over_gate"] == pytest.approx(0.001, abs=0.002)
    assert nis_consistency(4.0 * nis)["verdict"] == "sigmas too small"
    assert nis_consistency(0.25 * nis)["verdict"] == "sigmas too wide"
    assert nis_consistency([np.nan])["verdict"] == "no measurements"


def test_velocity_errors_with_sigmas_gives_the_coverage_of_the_compared_frames():
    truth = {"t": [0.0, 1.0], "u": [10.0, 10.0], "v": [0.0, 0.0]}
    r = velocity_errors([0.0, 0.5, 1.0, 2.0], [10.1, 10.25, 10.1, 10.1], [0.0, 0.0, 0.0, 0.0], [1, 1, 1, 1], truth,
                        sigma_u=[0.1, 0.1, 0.1, 0.1], sigma_v=[0.1, 0.1, 0.1, 0.1])
    cu = r["coverage"]["u"]
    assert cu["n"] == 3  # the frame at 2 s lies outside the truth
    assert cu["within"][1.0] == pytest.approx(2 / 3) and cu["within"][3.0] == 1.0
    with pytest.raises(ValueError, match="sigma_u"):
        velocity_errors([0.0, 1.0], [10.0, 10.0], [0.0, 0.0], [1, 1], truth, sigma_u=[0.1], sigma_v=[0.1])


# ----------------------------------------------------------------------------- the command


def _write_drive(root, *, u=10.0, v=0.3, r=0.1, duration=6.0, fps=30.0, scale=30.0, start=(0.0, 0.0, 0.0),
                 frames=None, seed=0, pose_sigma=None):
    """A drive folder and a track folder with a noisy MMB stream; unmodulated frames when ``frames`` is a texture."""
    rng = np.random.default_rng(seed)
    drive, track = root / "drive", root / "track"
    truth = _arc(np.arange(0.0, duration + 1e-9, 0.01), u=u, v=v, r=r)
    write_csv_series(drive / "truth.csv", truth)
    write_csv_series(drive / "gyro.csv", {"t": truth["t"], "yaw_rate": truth["yaw_rate"]})
    write_csv_series(drive / "encoder.csv", {"t": truth["t"], "speed": truth["u"]})
    (drive / "drive.json").write_text(json.dumps({"fps": fps, "scale": scale, "exposure": 0.001, "vc": 5.0,
                                                  "camera_offset": [0.0, 0.0]}))
    tf = np.arange(0.0, duration - 1e-9, 1.0 / fps)
    ue = u + rng.normal(0.0, 0.02, tf.size)
    ve = v + rng.normal(0.0, 0.01, tf.size)
    valid = np.ones(tf.size, bool)
    valid[5] = False
    with VelocityWriter(track / "velocity.csv") as w:
        for k in range(tf.size):
            w.write(tf[k], ue[k], ve[k], 0.02, 0.01, bool(valid[k]), pose_sigma=pose_sigma)
    path = dead_reckon(tf, np.where(valid, ue, np.nan), np.where(valid, ve, np.nan), truth["t"], truth["yaw_rate"], *start)
    with TumWriter(track / "trajectory.tum") as w:
        for k in range(tf.size):
            w.write(tf[k], path.x[k], path.y[k], path.heading[k])
    if frames is not None:
        step = u * scale / fps  # px of ground per frame along image +x
        c0 = int(round(step * (tf.size - 1))) + 2
        for k in range(tf.size):
            c = c0 - int(round(step * k))
            write_frame(drive / "frames_unmodulated" / f"frame_{k:06d}.png", frames[300:396, c:c + 128].astype(np.uint8))
    return drive, track


def test_evaluate_a_drifting_arc_with_plots(tmp_path, capsys):
    """The tracker started elsewhere (aligned away); MMB meets every target, the encoder misses the drift."""
    drive, track = _write_drive(tmp_path, start=(5.0, -3.0, 1.0))
    out = tmp_path / "out"
    assert main(["evaluate", str(drive), str(track), "--out", str(out), "--strict"]) == 0
    text = capsys.readouterr().out
    for needle in ("Velocity errors", "Position errors", "paper's Table VI", "3.24", "5.88", "24.22", "4.88",
                   "no frames_unmodulated", "Targets"):
        assert needle in text
    assert "FAIL" not in text and text.count("PASS") == 5
    res = json.loads((out / "evaluation.json").read_text())
    assert res["velocity"]["MMB"]["valid_fraction"] == pytest.approx(179 / 180)
    assert res["velocity"]["MMB"]["u"]["mean_percent"] < 0.7
    assert res["position"]["MMB"]["max"] < 0.05
    assert res["position"]["encoder"]["final"] == pytest.approx(0.3 * 6.0, rel=0.05)  # the unseen side slip
    assert res["position"]["MMB"]["distance"] == pytest.approx(10.0 * math.hypot(1, 0.03) * (6.0 - 1 / 30), rel=1e-3)
    assert all(t["passed"] for t in res["targets"])
    assert "series" not in res["position"]["MMB"]
    assert res["paper"]["table_vi"]["MMB"] == {"mean": 3.24, "rmse": 3.91, "max": 8.0}
    assert sorted(res["plots"]) == ["error_over_distance.png", "lateral_speed.png", "paths.png", "sigma_calibration.png",
                                    "speed.png"]
    # the stream's sigmas are its noise's (0.02, 0.01 m/s): honest, and said so
    cov = res["velocity"]["MMB"]["coverage"]
    for axis in ("u", "v"):
        assert cov[axis]["n"] == 179
        assert 0.9 <= cov[axis]["within"]["2.0"] <= 0.99
        assert 0.5 <= cov[axis]["median_ratio"] <= 0.85
    assert "MMB sigmas" in text and "filter: no measurements" in text
    for name in res["plots"]:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_evaluate_checks_the_pose_sigmas_against_the_path_error(tmp_path, capsys):
    """velocity.csv's pose sigmas: wide ones hold the path's few-cm error inside the 2-sigma ellipse, tight ones not."""
    for sigma, lo, hi in ((0.5, 99.0, 100.0), (0.001, 0.0, 20.0)):
        drive, track = _write_drive(tmp_path / str(sigma), start=(5.0, -3.0, 1.0), pose_sigma=(sigma, sigma, 0.0, 0.01))
        assert main(["evaluate", str(drive), str(track), "--no-plots"]) == 0
        text = capsys.readouterr().out
        assert "MMB pose sigmas" in text
        res = json.loads((track / "evaluation.json").read_text())
        assert res["pose_sigma"]["n"] == 180
        assert lo <= 100 * res["pose_sigma"]["inside_2sigma"] <= hi  # (the first poses' error is within 1 mm)
    # a track without them says so
    drive, track = _write_drive(tmp_path / "old")
    assert main(["evaluate", str(drive), str(track), "--no-plots"]) == 0
    assert "pose sigmas are empty" in capsys.readouterr().out


def test_evaluate_without_alignment_sees_the_start_offset(tmp_path, capsys):
    drive, track = _write_drive(tmp_path, start=(5.0, -3.0, 1.0))
    assert main(["evaluate", str(drive), str(track), "--no-align", "--no-plots"]) == 0
    res = json.loads((track / "evaluation.json").read_text())
    assert res["position"]["MMB"]["mean"] > 5.0
    assert "FAIL" in capsys.readouterr().out


def test_evaluate_with_the_phase_correlation_baseline(tmp_path, capsys, asphalt):
    drive, track = _write_drive(tmp_path, v=0.0, r=0.0, duration=3.0, frames=asphalt)
    assert main(["evaluate", str(drive), str(track), "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "phase correlation" in text and "89/89 pairs valid" in text
    res = json.loads((track / "evaluation.json").read_text())
    assert res["plots"] == [] and not (track / "speed.png").exists()
    pc = res["phase_correlation"]
    assert pc["status"] == "done" and pc["pairs"] == 89 and pc["beyond_range"] == 0
    assert pc["frame_times"].startswith("velocity.csv")
    assert res["velocity"]["phase correlation"]["u"]["mean_abs"] < 0.1
    assert res["position"]["phase correlation"]["max"] < 0.2
    # a straight drive without slip: the encoder is exact and cannot be halved
    ratio = res["targets"][-1]
    assert ratio["passed"] is False


def test_evaluate_counts_phase_correlation_pairs_beyond_range(tmp_path, capsys, asphalt):
    """110 m/s at 30 px/m and 30 fps moves the ground 110 px a frame, beyond half of the 128 px width."""
    drive, track = _write_drive(tmp_path, u=110.0, v=0.0, r=0.0, duration=0.25, frames=asphalt)
    assert main(["evaluate", str(drive), str(track), "--no-plots"]) == 0
    text = capsys.readouterr().out
    res = json.loads((track / "evaluation.json").read_text())
    pc = res["phase_correlation"]
    assert pc["pairs"] == 7 and pc["beyond_range"] == 7 and pc["beyond_range_flagged"] == 7 and pc["valid_pairs"] == 0
    assert "phase correlation" not in res["position"] and "no valid pair" in text


def test_evaluate_reads_other_speed_units_and_hints_at_a_wrong_one(tmp_path, capsys):
    drive, track = _write_drive(tmp_path)
    rows = (track / "velocity.csv").read_text().splitlines()
    scaled = [rows[0]]
    for line in rows[1:]:
        c = line.split(",")
        for i in (1, 2, 3, 4):
            if c[i]:
                c[i] = f"{float(c[i]) * 3.6:.6g}"
        scaled.append(",".join(c))
    (track / "velocity.csv").write_text("\n".join(scaled) + "\n")
    assert main(["evaluate", str(drive), str(track), "--no-plots"]) == 0
    assert "--speed-unit km/h" in capsys.readouterr().out
    assert main(["evaluate", str(drive), str(track), "--no-plots", "--speed-unit", "km/h", "--strict"]) == 0
    res = json.loads((track / "evaluation.json").read_text())
    assert res["velocity"]["MMB"]["u"]["mean_abs"] < 0.05 and res["notes"] == []


def test_evaluate_missing_input_exits_2(tmp_path, capsys):
    drive, track = _write_drive(tmp_path)
    assert main(["evaluate", str(tmp_path / "nowhere"), str(track)]) == 2
    assert "DRIVE_DIR" in capsys.readouterr().err
    (drive / "encoder.csv").unlink()
    (track / "trajectory.tum").unlink()
    assert main(["evaluate", str(drive), str(track)]) == 2
    err = capsys.readouterr().err
    assert "encoder.csv" in err and "trajectory.tum" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize(
    "fname, damage, expect",
    [
        ("truth.csv", lambda s: s.replace("\n0.01,", "\n0.01x,", 1), "not a number"),
        ("gyro.csv", lambda s: "t,rate\n0,0\n", "missing column"),
        ("velocity.csv", lambda s: s.replace("valid", "ok"), "missing column"),
        ("trajectory.tum", lambda s: s + "1 2 3\n", "8 fields"),
        ("drive.json", lambda s: s[:-3], "JSON"),
    ],
)
def test_evaluate_malformed_input_exits_2(tmp_path, capsys, fname, damage, expect):
    drive, track = _write_drive(tmp_path)
    p = (track if fname in ("velocity.csv", "trajectory.tum") else drive) / fname
    p.write_text(damage(p.read_text()))
    assert main(["evaluate", str(drive), str(track), "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert expect in err and fname in err and "Traceback" not in err
    assert not (track / "evaluation.json").exists()


def test_evaluate_unreadable_frame_exits_2(tmp_path, capsys, asphalt):
    drive, track = _write_drive(tmp_path, v=0.0, r=0.0, duration=1.0, frames=asphalt)
    (drive / "frames_unmodulated" / "frame_000003.png").write_bytes(b"")
    assert main(["evaluate", str(drive), str(track), "--no-plots"]) == 2
    assert "empty file" in capsys.readouterr().err


def test_evaluate_help_is_listed(capsys):
    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    text = capsys.readouterr().out
    assert "DRIVE_DIR" in text and "phase correlation" in text and "0.2 %" in text
