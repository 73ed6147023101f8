"""mmbvel calibrate: a sensor as built (vc off, camera turned, a cam) calibrated on a drive with a reference."""

import json
import math

import numpy as np
import pytest

from mmbvel.calibration import fit_scale_rotation, velocity_errors
from mmbvel.cli.main import main
from mmbvel.io import SensorFile, read_sensor_file, write_csv_series, write_sensor_file
from mmbvel.sim import motion_from_columns

VC = 25.0 / 3.6
TRUE_SCALE, TRUE_ROTATION, TRUE_SHARE = 1.04, 2.0, 0.1
OFFSET = 0.08


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """A 6 s drive (speed sweeps 6-18 m/s, mild weaving) of a sensor whose stroke runs 4 % fast, turned 2 deg, with
    a locked cam of share 0.1; its reference (100 Hz, 0.02 m/s noise, clock 0.08 s late) and the nominal file."""
    root = tmp_path_factory.mktemp("caldrive")
    t = np.arange(0.0, 6.01, 0.01)
    u = 12.0 + 6.0 * np.sin(2 * np.pi * t / 6.0)
    v = 0.25 * np.sin(2 * np.pi * t / 3.0)
    w = 0.03 * np.sin(2 * np.pi * t / 4.0)
    write_csv_series(root / "motion.csv", {"t": t, "u": u, "v": v, "yaw_rate": w})
    assert main(["simulate-drive", "--motion", str(root / "motion.csv"), "-o", str(root / "d"), "--vc",
                 f"{VC * TRUE_SCALE:.9g}", "--profile", "cam", "--turn-fraction", str(TRUE_SHARE), "--mount-rotation",
                 str(TRUE_ROTATION), "--size", "128x96", "--half-stroke", "20", "--seed", "5", "--noise", "2"]) == 0
    rng = np.random.default_rng(7)
    motion = motion_from_columns({"t": t, "u": u, "v": v, "yaw_rate": w})
    tr = np.arange(0.0, 6.0, 0.01)
    mu, mv, _ = motion.at(tr)
    write_csv_series(root / "ref.csv", {"t": tr + OFFSET, "vx": mu + rng.normal(0, 0.02, tr.size),
                                        "vy": mv + rng.normal(0, 0.02, tr.size)})
    true = read_sensor_file(root / "d" / "sensor.toml")
    write_sensor_file(root / "nominal.toml", SensorFile(vc=VC, exposure=true.exposure, fps=30.0))
    return root


def test_the_calibration_finds_vc_the_rotation_and_the_cam(drive, capsys):
    out = drive / "calibrated.toml"
    assert main(["calibrate", str(drive / "d" / "frames"), "--reference", str(drive / "ref.csv"), "--config",
                 str(drive / "nominal.toml"), "--out", str(out), "--share-frames", "60"]) == 0
    captured = capsys.readouterr()
    assert "the stroke's turns show" in captured.err  # a triangle sensor file whose frames show a cam
    assert "before" in captured.out and "after" in captured.out and f"wrote {out}" in captured.out
    s = read_sensor_file(out)
    cal = s.calibration
    assert s.stroke == "locked-cam" and s.vc == VC and s.exposure is not None
    assert cal.vc_scale.value == pytest.approx(TRUE_SCALE, rel=0.004)
    assert cal.rotation_deg.value == pytest.approx(TRUE_ROTATION, abs=0.1)
    assert cal.turn_share.value == pytest.approx(TRUE_SHARE, abs=0.03)
    assert cal.clock_offset_s.value == pytest.approx(OFFSET, abs=0.02)
    for c in (cal.vc_scale, cal.rotation_deg, cal.turn_share):
        assert 0 < c.sigma < 0.05 and c.drive == str(drive / "d" / "frames") and len(c.date) == 10
    # tracking with it reads the body velocity: u within a per cent, v within 0.1 m/s of the truth
    assert main(["track", str(drive / "d" / "frames"), "--config", str(out), "-o", str(drive / "t")]) == 0
    capsys.readouterr()
    from mmbvel.io import read_truth, read_velocity

    vel, truth = read_velocity(drive / "t" / "velocity.csv"), read_truth(drive / "d" / "truth.csv")
    ok = vel["valid"] > 0
    assert ok.mean() > 0.9
    assert np.mean(np.abs(vel["u"][ok] / truth["u"][ok] - 1)) < 0.01
    assert np.mean(np.abs(vel["v"][ok] - truth["v"][ok])) < 0.1


def test_json_and_no_overwrite(drive, capsys):
    out = drive / "again.toml"
    out.write_text("# keep me\n")
    args = ["calibrate", str(drive / "d" / "frames"), "--reference", str(drive / "ref.csv"), "--config",
            str(drive / "nominal.toml"), "--out", str(out), "--share-frames", "30", "--stroke", "0.1", "--json"]
    assert main(args) == 2
    assert "already exists; pass --overwrite" in capsys.readouterr().err
    assert out.read_text() == "# keep me\n"
    assert main(args + ["--overwrite", "--reference-offset", str(OFFSET)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["written"] and not res["offset_found"] and res["clock_offset_s"] == OFFSET
    assert res["before"]["u_abs_pct"] > 2.0 and res["after"]["u_abs_pct"] < 0.6
    assert read_sensor_file(out).stroke == "locked-cam"


@pytest.mark.parametrize("text, message", [
    ("t,speed\n0,1\n1,1\n", "a reference needs the header t,vx or t,vx,vy"),
    ("t,vx\n0,1\n", "fewer than two rows"),
    ("t,vx\n0,10\n2,10\n1,10\n", "times must increase"),
    ("t,vx\n100,10\n200,10\n", "must cover the frames' times"),
    ("t,vx\n0,10\n1,x\n", "is not a number"),
])
def test_a_bad_reference_is_a_clear_error(drive, tmp_path, capsys, text, message):
    ref = tmp_path / "ref.csv"
    ref.write_text(text)
    out = tmp_path / "s.toml"
    assert main(["calibrate", str(drive / "d" / "frames"), "--reference", str(ref), "--config",
                 str(drive / "nominal.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()


def test_the_fit_recovers_a_scale_a_rotation_and_an_offset():
    rng = np.random.default_rng(3)
    t = np.arange(600) / 30.0
    vx, vy = 12 + 6 * np.sin(0.4 * t), 0.4 * np.sin(0.9 * t)
    tr = np.arange(0.0, 21.0, 0.01)
    ref_x = 12 + 6 * np.sin(0.4 * (tr - 0.12)) + rng.normal(0, 0.02, tr.size)
    ref_y = 0.4 * np.sin(0.9 * (tr - 0.12)) + rng.normal(0, 0.02, tr.size)
    z = 1.04 * np.exp(1j * math.radians(2.0))
    read = (vx + 1j * vy) / z + rng.normal(0, 0.03, t.size) + 1j * rng.normal(0, 0.03, t.size)
    fit = fit_scale_rotation(t, read.real, read.imag, tr, ref_x, ref_y)
    assert fit.offset_found and fit.offset == pytest.approx(0.12, abs=3 * fit.sigma_offset + 1e-3)
    assert fit.scale == pytest.approx(1.04, abs=3 * fit.sigma_scale)
    assert fit.rotation_deg == pytest.approx(2.0, abs=3 * fit.sigma_rotation_deg)
    assert 0 < fit.sigma_scale < 5e-4 and 0 < fit.sigma_rotation_deg < 0.02
    after = velocity_errors(t, read.real, read.imag, tr, ref_x, ref_y, offset=fit.offset, scale=fit.scale,
                            rotation_deg=fit.rotation_deg)
    assert abs(after["u_bias_pct"]) < 0.05 and after["v_abs"] < 0.05
    # a drive that holds its speed shows no offset: it is not fitted, and says so
    flat = fit_scale_rotation(t, np.full(t.size, 10 / 1.04), np.zeros(t.size), tr, np.full(tr.size, 10.0), None)
    assert not flat.offset_found and flat.offset == 0.0 and flat.scale == pytest.approx(1.04)
    with pytest.raises(ValueError, match="fewer than 10 frames"):
        fit_scale_rotation(t[:5], read.real[:5], read.imag[:5], tr, ref_x, ref_y)


def test_too_wide_a_calibration_is_refused():
    from types import SimpleNamespace

    from mmbvel.cli.calibrate import _wide

    fit = SimpleNamespace(sigma_rotation_deg=0.5)
    wide = _wide({"fit": fit, "sigma_scale": 0.01}, SimpleNamespace(sigma=0.05))
    assert len(wide) == 3 and "vc's scale +- 1.00 %" in wide[0] and "give vy" in wide[1]
    assert _wide({"fit": SimpleNamespace(sigma_rotation_deg=0.01), "sigma_scale": 1e-4}, None) == []


def test_a_run_at_one_known_speed(tmp_path, capsys):
    """--speed S: a straight run at a steady 10 m/s gives the scale and the rotation, and no clock offset."""
    t = np.array([0.0, 4.0])
    write_csv_series(tmp_path / "motion.csv", {"t": t, "u": [10.0, 10.0], "v": [0.0, 0.0], "yaw_rate": [0.0, 0.0]})
    assert main(["simulate-drive", "--motion", str(tmp_path / "motion.csv"), "-o", str(tmp_path / "d"), "--vc",
                 f"{VC * TRUE_SCALE:.9g}", "--mount-rotation", str(TRUE_ROTATION), "--size", "128x96",
                 "--half-stroke", "20", "--seed", "8"]) == 0
    capsys.readouterr()
    out = tmp_path / "s.toml"
    assert main(["calibrate", str(tmp_path / "d" / "frames"), "--speed", "10", "--vc", str(VC), "--out", str(out),
                 "--share-frames", "30", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["vc_scale"] == pytest.approx(TRUE_SCALE, rel=0.004)
    assert res["rotation_deg"] == pytest.approx(TRUE_ROTATION, abs=0.1)
    assert not res["offset_found"] and res["turn_share"] is None and res["stroke"] == "triangle"
    assert any("could not be found" in n for n in res["notes"])
    s = read_sensor_file(out)
    assert s.calibration.clock_offset_s is None and s.calibration.turn_share is None
    assert s.effective_vc == pytest.approx(VC * TRUE_SCALE, rel=0.004)


def test_a_bag_calibrates_on_its_stamps(drive, tmp_path, capsys):
    """The same drive as a ROS 2 bag stamped from 1000 s, with the reference on that clock, calibrates alike."""
    pytest.importorskip("rosbags")
    from mmbvel.io import read_csv_series, read_frame, write_frames_bag

    frames = sorted((drive / "d" / "frames").glob("*.png"))
    write_frames_bag(tmp_path / "bag", ((k / 30.0, read_frame(p)) for k, p in enumerate(frames)), t0=1000.0)
    ref = read_csv_series(drive / "ref.csv", ("t", "vx", "vy"))
    write_csv_series(tmp_path / "ref.csv", {"t": ref["t"] + 1000.0, "vx": ref["vx"], "vy": ref["vy"]})
    assert main(["calibrate", str(tmp_path / "bag"), "--reference", str(tmp_path / "ref.csv"), "--config",
                 str(drive / "nominal.toml"), "--out", str(tmp_path / "s.toml"), "--share-frames", "30",
                 "--stroke", "0.1", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["vc_scale"] == pytest.approx(TRUE_SCALE, rel=0.004)
    assert res["clock_offset_s"] == pytest.approx(OFFSET, abs=0.02)


def test_a_recording_folder_is_calibrated_with_its_gyro_and_sensor_file(drive, capsys):
    """``calibrate d/`` takes d/frames with d/gyro.csv and d/sensor.toml, as ``track d/`` does."""
    d = drive / "d"
    common = ["--reference", str(drive / "ref.csv"), "--share-frames", "20", "--force", "--json"]
    assert main(["calibrate", str(d), "--out", str(drive / "from_folder.toml"), *common]) == 0
    captured = capsys.readouterr()
    assert f"{d} is a recording: taking its frames/ with gyro.csv as --gyro and sensor.toml as --config" in captured.err
    folder = json.loads(captured.out)
    assert main(["calibrate", str(d / "frames"), "--gyro", str(d / "gyro.csv"), "--config", str(d / "sensor.toml"),
                 "--out", str(drive / "from_flags.toml"), *common]) == 0
    flags = json.loads(capsys.readouterr().out)
    for key in ("seconds", "out"):  # the run's time and the file it wrote differ, nothing else
        folder.pop(key), flags.pop(key)
    assert folder == flags
    assert (drive / "from_folder.toml").read_bytes() == (drive / "from_flags.toml").read_bytes()
