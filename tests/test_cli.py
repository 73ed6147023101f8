"""The command-line contract of the image-model spec: JSON lines, errors, exit statuses."""

import json
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest

from mmbvel.cli.main import main


@pytest.fixture
def frames(tmp_path, render):
    """A good 8-bit frame, a 16-bit TIFF, a colour JPEG and a few bad files."""
    good = render("polyhaven_asphalt_floor", 40.0, 2.0, seed=1)
    paths = {}
    paths["good"] = tmp_path / "good.png"
    cv2.imwrite(str(paths["good"]), good)
    paths["tiff16"] = tmp_path / "deep.tif"
    cv2.imwrite(str(paths["tiff16"]), good.astype(np.uint16) * 257)
    paths["colour"] = tmp_path / "colour.jpg"
    cv2.imwrite(str(paths["colour"]), cv2.cvtColor(good, cv2.COLOR_GRAY2BGR), [cv2.IMWRITE_JPEG_QUALITY, 97])
    paths["blank"] = tmp_path / "blank.png"
    cv2.imwrite(str(paths["blank"]), np.full((192, 256), 77, np.uint8))
    paths["empty"] = tmp_path / "empty.png"
    paths["empty"].write_bytes(b"")
    paths["text"] = tmp_path / "notes.png"
    paths["text"].write_text("not an image")
    data = paths["good"].read_bytes()
    paths["truncated"] = tmp_path / "cut.png"
    paths["truncated"].write_bytes(data[: len(data) // 2])
    paths["missing"] = tmp_path / "missing.png"
    return paths


def _lines(capsys):
    out = capsys.readouterr()
    return [json.loads(line) for line in out.out.splitlines()], out.err


def test_estimate_prints_one_json_object_per_frame(frames, capsys):
    """Readable frames: exit 0, keys of the spec, values near the truth, 16-bit and colour read alike."""
    files = [str(frames[k]) for k in ("good", "tiff16", "colour", "blank")]
    status = main(["estimate", *files, "--vc", "25"])
    lines, _ = _lines(capsys)
    assert status == 0
    assert [d["file"] for d in lines] == files
    for d in lines:
        assert {"file", "u", "v", "valid", "sigma_u", "sigma_v"} <= set(d)
    for d in lines[:3]:
        assert d["valid"] is True
        assert d["u"] == pytest.approx(40.0, abs=1.5)
        assert d["v"] == pytest.approx(2.0, abs=0.8)
    blank = lines[3]
    assert blank["valid"] is False and blank["u"] is None and blank["v"] is None and "blank" in blank["error"]


def test_unreadable_files_are_reported_and_the_stream_goes_on(frames, capsys):
    """Empty, non-image, truncated, missing files: valid=false with an error; later frames still run; exit 1."""
    bad = [str(frames[k]) for k in ("empty", "text", "truncated", "missing")]
    status = main(["estimate", *bad, str(frames["good"]), "--vc", "25"])
    lines, err = _lines(capsys)
    assert status == 1
    assert len(lines) == 5
    for d, word in zip(lines[:4], ("empty", "not a readable image", "truncated", "no such file")):
        assert d["valid"] is False and d["u"] is None and word in d["error"]
    assert lines[4]["valid"] is True
    assert "Traceback" not in err


@pytest.mark.parametrize("vc", ["0", "-5", "abc", "nan", "inf"])
def test_bad_vc_exits_2(frames, capsys, vc):
    """vc <= 0 or not a number is a usage error: exit 2, a message, no traceback."""
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(frames["good"]), "--vc", vc])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--vc" in err and "Traceback" not in err


def test_missing_vc_and_bad_method_exit_2(frames, capsys):
    """Leaving out --vc or naming an unknown method is a usage error."""
    # without --vc (and no sensor file) the run stops with 2 and says how to give it
    assert main(["estimate", str(frames["good"])]) == 2
    assert "give the modulation speed: --vc VC" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["estimate", str(frames["good"]), "--vc", "25", "--method", "x"])
    assert exc.value.code == 2
    assert "Traceback" not in capsys.readouterr().err


def test_help_explains_units_and_signs(capsys):
    """--help says which way u and v point and that they share vc's unit."""
    with pytest.raises(SystemExit) as exc:
        main(["estimate", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "unit of --vc" in text and "downward" in text


def test_simulate_then_estimate_round_trip(tmp_path, capsys):
    """mmbvel simulate writes a frame whose estimate is the velocity asked for."""
    out = tmp_path / "f.png"
    assert main(["simulate", "--u", "30", "--v", "-2", "--vc", "25", "--noise", "2", "--seed", "3", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["estimate", str(out), "--vc", "25"]) == 0
    (d,), _ = _lines(capsys)
    assert d["u"] == pytest.approx(30.0, abs=0.75) and d["v"] == pytest.approx(-2.0, abs=0.8)


def test_simulate_sequence_writes_truth(tmp_path, capsys):
    """--frames N writes N frames and a truth.csv; the estimate in --sequence mode tracks them."""
    out = tmp_path / "seq"
    assert main(["simulate", "--u", "50", "--vc", "25", "--frames", "3", "--noise", "2", "-o", str(out)]) == 0
    files = sorted(str(p) for p in out.glob("frame_*.png"))
    assert len(files) == 3 and (out / "truth.csv").read_text().count("\n") == 4
    capsys.readouterr()
    assert main(["estimate", *files, "--vc", "25", "--sequence", "--method", "combined"]) == 0
    lines, _ = _lines(capsys)
    assert all(abs(d["u"] - 50.0) < 2.0 for d in lines)


def test_simulate_accelerating_sequence_and_its_corrected_estimate(tmp_path, capsys):
    """--accel-u: u grows from frame to frame and during each exposure; truth.csv follows it, and the estimate
    with --sequence --exposure reads u near it and v with less lean than the frames' own reading."""
    out = tmp_path / "faster"
    a = 54.0  # km/h per second (15 m/s^2)
    assert main(["simulate", "--u", "12", "--vc", "25", "--accel-u", str(a), "--frames", "12", "--noise", "2",
                 "--exposure", "0.0115", "--texture", "polyhaven_asphalt_floor", "-o", str(out)]) == 0
    truth = (out / "truth.csv").read_text().splitlines()[1:]
    u_true = [float(row.split(",")[2]) for row in truth]
    assert u_true[0] == pytest.approx(12.0) and u_true[-1] == pytest.approx(12.0 + a * 11 / 30)
    files = sorted(str(p) for p in out.glob("frame_*.png"))
    capsys.readouterr()
    assert main(["estimate", *files, "--vc", "25", "--sequence", "--exposure", "0.0115"]) == 0
    lines, _ = _lines(capsys)
    assert all(abs(d["u"] - ut) < 0.02 * ut for d, ut in zip(lines, u_true))
    late = lines[6:]
    assert np.mean([d["v_read"] for d in late]) > 0.05  # the lean vc a T / (4 u): 0.12-0.17 km/h here
    assert abs(np.mean([d["v"] for d in late])) < 0.5 * np.mean([d["v_read"] for d in late])


def test_simulate_bad_arguments(tmp_path, capsys):
    """A bad texture or size is a one-line usage error with exit 2."""
    assert main(["simulate", "--u", "10", "--texture", "no_such_texture", "-o", str(tmp_path / "x.png")]) == 2
    assert main(["simulate", "--u", "10", "--size", "big", "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "no_such_texture" in err and "--size" in err and "Traceback" not in err


def _console_script():
    from pathlib import Path

    exe = Path(sys.executable).parent / "mmbvel"
    return str(exe) if exe.exists() else shutil.which("mmbvel")


@pytest.mark.skipif(_console_script() is None, reason="console script not installed")
def test_installed_console_script(frames):
    """The installed `mmbvel` command follows the contract in a real process."""
    exe = _console_script()
    proc = subprocess.run([exe, "estimate", str(frames["good"]), str(frames["missing"]), "--vc", "25"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    lines = [json.loads(s) for s in proc.stdout.splitlines()]
    assert lines[0]["valid"] is True and lines[1]["valid"] is False
    proc = subprocess.run([exe, "estimate", str(frames["good"]), "--vc", "-1"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_estimate_stroke_option(tmp_path, textures, capsys):
    """--stroke picks the cam model for a cam frame (closer than the triangle's); a bad value exits 2."""
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    rng = np.random.default_rng(31)
    sensor = SensorConfig(vc=25.0, noise_sigma=2.0, profile="cam", turn_fraction=0.15).with_half_stroke(40.0)
    frame = render_frame(textures["polyhaven_asphalt_02"], sensor, MotionState(u=50.0, v=1.0, origin=(300.0, 200.0)), rng=rng)
    path = tmp_path / "cam.png"
    cv2.imwrite(str(path), frame)
    got = {}
    for stroke in ("triangle", "0.15"):
        assert main(["estimate", str(path), "--vc", "25", "--stroke", stroke]) == 0
        (row,), _ = _lines(capsys)
        assert row["valid"], row
        got[stroke] = row["u"]
    assert abs(got["0.15"] - 50.0) < abs(got["triangle"] - 50.0)
    # a cam not locked to the exposure, with its turn share known
    assert main(["estimate", str(path), "--vc", "25", "--stroke", "cam:0.15"]) == 0
    (row,), _ = _lines(capsys)
    assert row["valid"] and abs(row["u"] - 50.0) < 3 * row["sigma_u"], row
    for bad in ("0.9", "cam:0.9", "cam:wide"):
        with pytest.raises(SystemExit) as exc:
            main(["estimate", str(path), "--vc", "25", "--stroke", bad])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "turn share" in err and "Traceback" not in err


def test_estimate_warns_of_rounded_turns_on_stderr(tmp_path, textures, capsys):
    """Independent cam frames (one check a frame here): stdout keeps one JSON object a frame, stderr warns."""
    from mmbvel.estimator import EstimatorConfig, TurnCheckConfig, config_context
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    every_frame = EstimatorConfig(turn_check=TurnCheckConfig(every=1))
    rng = np.random.default_rng(5)
    sensor = SensorConfig(vc=25.0, noise_sigma=2.0, profile="cam", turn_fraction=0.15).with_half_stroke(35.0)
    paths = []
    for j in range(12):
        frame = render_frame(textures["polyhaven_asphalt_floor"], sensor,
                             MotionState(u=float(rng.uniform(30, 90)), v=1.0, origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
        paths.append(str(tmp_path / f"cam_{j:02d}.png"))
        cv2.imwrite(paths[-1], frame)
    with config_context(every_frame):
        assert main(["estimate", *paths, "--vc", "25"]) == 0
    lines, err = _lines(capsys)
    assert [d["file"] for d in lines] == paths
    assert "rounded turns" in err and "calibrate-stroke" in err and "Traceback" not in err
    # the cam's own model: no check, no warning
    assert main(["estimate", *paths[:3], "--vc", "25", "--stroke", "cam:0.15"]) == 0
    _, err = _lines(capsys)
    assert "rounded turns" not in err


def test_estimate_sequence_with_exposure_corrects_the_speed_change(tmp_path, capsys):
    """u grows at 15 m/s^2 through the exposures: with --exposure, v loses most of its lean vc a T / (4 u)."""
    from mmbvel.sim import MotionState, SensorConfig, load_texture, render_frame

    tex = load_texture("polyhaven_asphalt_floor")
    sensor = SensorConfig(noise_sigma=2.0).with_half_stroke(40.0)
    fps, a = 30.0, 15.0 * 3.6  # km/h per second
    paths, ox, us = [], 300.0, []
    for k in range(12):
        u = 12.0 + a * k / fps
        frame = render_frame(tex, sensor, MotionState(u=u, v=0.0, accel_u=a, origin=(ox, 200.0)), rng=k)
        ox -= u * sensor.scale / 3.6 / fps
        paths.append(str(tmp_path / f"f{k:02d}.png"))
        cv2.imwrite(paths[-1], frame)
        us.append(u)
    main(["estimate", *paths, "--vc", "25", "--sequence", "--exposure", str(sensor.exposure)])
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert all(r["valid"] for r in rows)
    late = rows[6:]
    lean = np.mean([25.0 * a * sensor.exposure / (4 * u) for u in us[6:]])
    read = np.mean([r["v_read"] for r in late])
    corrected = np.mean([r["v"] for r in late])
    assert read > 0.5 * lean  # the lean is there
    assert abs(corrected) < 0.5 * abs(read)
    with pytest.raises(SystemExit) as exc:
        main(["estimate", paths[0], "--vc", "25", "--exposure", "0"])
    assert exc.value.code == 2
    assert main(["estimate", paths[0], "--vc", "25", "--exposure", "0.01"]) == 2
    assert "--exposure needs --sequence" in capsys.readouterr().err


@pytest.mark.parametrize("module", ["mmbvel", "mmbvel.cli.main"])
def test_python_dash_m_reports_a_usage_error_as_the_command_does(module):
    """`python -m mmbvel` and `python -m mmbvel.cli.main`: a user mistake is one line and exit 2, no traceback."""
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", module, "design", "--texture", "no_such_road", "--size", "192x256",
                           "--vc", "25", "--half-stroke", "40", "--noise", "2", "--u", "20"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "no bundled texture 'no_such_road'" in proc.stderr and "Traceback" not in proc.stderr
