"""The sensor file: reading, checking, writing, `mmbvel sensor`, and --config with the flags over it."""

import json
import math

import numpy as np
import pytest

from mmbvel.cli.main import main
from mmbvel.io import (
    Calibrated,
    Calibration,
    SensorFile,
    SensorFileError,
    format_sensor_file,
    read_sensor_file,
    read_velocity,
    sensor_template,
    write_sensor_file,
)

CALIBRATED = """\
[sensor]
vc = 25
speed_unit = "km/h"
stroke = "cam"
exposure = 0.0115
fps = 30

[mount]
rotation_deg = 90
mirror = true
camera_offset_m = [1.5, -0.2]

[calibration.vc_scale]
value = 1.04
sigma = 0.0004
drive = "drives/cal"
date = 2026-12-01

[calibration.rotation_deg]
value = -2.0
sigma = 0.01

[calibration.turn_share]
value = 0.12
sigma = 0.004

[outputs]
frame_id = "vehicle"
can_velocity_id = 0x1234567
can_status_id = 0x1234568
can_extended_id = true
"""


def _write(tmp_path, text, name="sensor.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_a_calibrated_file_reads_to_its_effective_values(tmp_path):
    s = read_sensor_file(_write(tmp_path, CALIBRATED))
    assert s.effective_vc == pytest.approx(26.0)
    assert s.effective_rotation_deg == pytest.approx(88.0)
    assert s.effective_turn_share == 0.12
    assert s.stroke_options() == {"stroke": "cam", "turn_share": 0.12}
    assert s.mirror and s.camera_offset == (1.5, -0.2)
    assert s.calibration.vc_scale == Calibrated(1.04, 0.0004, "drives/cal", "2026-12-01")
    assert s.outputs.can_velocity_id == 0x1234567 and s.outputs.can_extended_id


def test_what_is_written_reads_back_the_same(tmp_path):
    s = read_sensor_file(_write(tmp_path, CALIBRATED))
    out = tmp_path / "copy.toml"
    write_sensor_file(out, s)
    again = read_sensor_file(out)
    assert again == SensorFile(**{**s.__dict__, "path": str(out)})
    # no overwrite without asking, and no temporary file left behind
    with pytest.raises(FileExistsError, match="--overwrite"):
        write_sensor_file(out, s)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.toml", "sensor.toml"]
    # a locked cam spells its share as the estimator's stroke
    locked = SensorFile(vc=7.0, stroke="locked-cam", turn_share=0.1)
    assert locked.stroke_options() == {"stroke": 0.1, "turn_share": None}
    assert "locked-cam" in format_sensor_file(locked)


@pytest.mark.parametrize("text, message", [
    ("[sensor]\nvc = -3\n", r"sensor.toml:2: sensor.vc: must be a positive number"),
    ("[sensor]\nvc = 3\nvcc = 4\n", r"sensor.toml:3: sensor.vcc: unknown key \(known keys: vc,"),
    ("[sensor]\nvc = \"fast\"\n", r":2: sensor.vc: must be a number, got 'fast'"),
    ("[sensor]\nvc = 3\nstroke = \"triangle\"\nturn_share = 0.1\n", r":4: sensor.turn_share: a triangle stroke has no"),
    ("[sensor]\nvc = 3\nstroke = \"locked-cam\"\n", r"sensor.turn_share: a \"locked-cam\" stroke needs its turn share"),
    ("[sensor]\nvc = 3\nstroke = \"sine\"\n", r":3: sensor.stroke: must be one of 'triangle', 'cam', 'locked-cam'"),
    ("[sensor]\nvc = 3\nspeed_unit = \"knots\"\n", r":3: sensor.speed_unit: must be one of"),
    ("[snsor]\nvc = 3\n", r":1: snsor: unknown table or key"),
    ("[mount]\ncamera_offset_m = [1]\n", r":2: mount.camera_offset_m: must be two numbers"),
    ("[mount]\nmirror = 1\n", r":2: mount.mirror: must be true or false"),
    ("[calibration.vc_scale]\nvalue = 1.04\n", r"calibration.vc_scale.sigma: missing"),
    ("[calibration.vc_scale]\nvalue = 5\nsigma = 0.1\n", r":2: calibration.vc_scale.value: must be the true vc over"),
    ("[calibration]\nfoo = 1\n", r":2: calibration.foo: unknown key"),
    ("[outputs]\ncan_velocity_id = 0x900\n", r":2: outputs.can_velocity_id: must be an 11-bit CAN id"),
    ("[sensor\nvc = 3\n", r"not a valid TOML file: .*line 1"),
])
def test_a_wrong_file_names_the_key_and_its_line(tmp_path, text, message):
    with pytest.raises(SensorFileError, match=message):
        read_sensor_file(_write(tmp_path, text))


def test_sensor_init_writes_a_template_that_show_explains(tmp_path, capsys):
    out = tmp_path / "s" / "sensor.toml"
    assert main(["sensor", "init", "-o", str(out)]) == 0
    assert out.read_text() == sensor_template()
    assert read_sensor_file(out).effective_vc == 6.944
    assert main(["sensor", "init", "-o", str(out)]) == 2
    assert "already exists; pass --overwrite" in capsys.readouterr().err
    assert main(["sensor", "show", str(_write(tmp_path, CALIBRATED))]) == 0
    shown = capsys.readouterr().out
    assert "vc = 26 km/h (7.22222 m/s): nominal 25 km/h x calibrated scale 1.040000 +- 0.000400" in shown
    assert "turn share 0.120 (calibrated, +- 0.004)" in shown
    assert "+88.0000 deg" in shown and "image y flipped" in shown
    assert "calibrated on drives/cal, 2026-12-01" in shown
    assert main(["sensor", "show", str(_write(tmp_path, "[sensor]\nvc = 0\n", "bad.toml"))]) == 2
    assert "bad.toml:2: sensor.vc: must be a positive number, got 0.0" in capsys.readouterr().err


def test_estimate_takes_the_sensor_file_and_a_flag_overrides_it(tmp_path, capsys, render):
    frame = tmp_path / "f.png"
    from mmbvel.io import write_frame

    write_frame(frame, render("polyhaven_asphalt_02", 60.0, 2.0))
    config = _write(tmp_path, "[sensor]\nvc = 25\nspeed_unit = \"km/h\"\n\n[calibration.vc_scale]\nvalue = 1.1\n"
                              "sigma = 0.001\n")
    assert main(["estimate", str(frame), "--config", str(config)]) == 0
    scaled = json.loads(capsys.readouterr().out)
    assert main(["estimate", str(frame), "--vc", "25"]) == 0
    plain = json.loads(capsys.readouterr().out)
    # every velocity scales with vc: the calibrated scale scales u and v
    assert plain["u"] == pytest.approx(60.0, rel=0.01)
    assert scaled["u"] == pytest.approx(1.1 * plain["u"], rel=1e-3)
    # --vc overrides the file with its calibration
    assert main(["estimate", str(frame), "--config", str(config), "--vc", "25"]) == 0
    assert json.loads(capsys.readouterr().out)["u"] == pytest.approx(plain["u"], rel=1e-6)
    # --speed-unit converts the file's vc
    assert main(["estimate", str(frame), "--config", str(config), "--speed-unit", "m/s"]) == 0
    assert json.loads(capsys.readouterr().out)["u"] == pytest.approx(scaled["u"] / 3.6, rel=1e-3)


def test_no_vc_anywhere_is_a_clear_error(tmp_path, capsys):
    config = _write(tmp_path, "[sensor]\nspeed_unit = \"km/h\"\n")
    assert main(["estimate", str(tmp_path / "f.png"), "--config", str(config)]) == 2
    assert "give the modulation speed: --vc VC, or a sensor file with sensor.vc" in capsys.readouterr().err
    assert main(["track", str(tmp_path), "-o", str(tmp_path / "o")]) == 2
    assert "--vc VC" in capsys.readouterr().err
    assert main(["track", str(tmp_path), "-o", str(tmp_path / "o"), "--config", str(tmp_path / "none.toml")]) == 2
    assert "none.toml: no such file" in capsys.readouterr().err


def test_a_flag_that_contradicts_the_file_is_named(tmp_path, capsys):
    config = _write(tmp_path, "[sensor]\nvc = 7\nstroke = \"locked-cam\"\nturn_share = 0.1\n")
    # --stroke triangle drops the share: fine; and the file's share stays the file's without it
    from argparse import Namespace

    from mmbvel.cli._sensor import merged_sensor

    s = merged_sensor(Namespace(config=str(config), vc=None, speed_unit=None, stroke={"stroke": "triangle",
                                                                                      "turn_share": None}))
    assert s.stroke == "triangle" and s.effective_turn_share is None
    s = merged_sensor(Namespace(config=str(config), vc=8.0, speed_unit=None, stroke=None))
    assert s.effective_vc == 8.0 and s.stroke_options() == {"stroke": 0.1, "turn_share": None}


def test_track_with_a_drive_sensor_file_writes_the_new_columns(tmp_path, capsys):
    drive = tmp_path / "drive"
    assert main(["simulate-drive", "--scenario", "circle1", "--duration", "0.4", "--size", "128x96",
                 "--half-stroke", "20", "--out", str(drive)]) == 0
    capsys.readouterr()
    out = tmp_path / "track"
    assert main(["track", str(drive / "frames"), "--config", str(drive / "sensor.toml"), "--gyro",
                 str(drive / "gyro.csv"), "-o", str(out)]) == 0
    assert "note: sensor file" in capsys.readouterr().err
    header = (out / "velocity.csv").read_text().splitlines()[0]
    assert header == "t,u,v,sigma_u,sigma_v,valid,slip_deg,distance_m,quality,reason,nis,sigma_x,sigma_y,cov_xy,sigma_heading"
    vel = read_velocity(out / "velocity.csv")
    ok = vel["valid"] > 0
    assert ok.sum() >= 10
    np.testing.assert_allclose(vel["slip_deg"][ok], np.degrees(np.arctan2(vel["v"][ok], vel["u"][ok])), atol=1e-3)
    d = vel["distance_m"]
    assert np.all(np.diff(d) >= 0) and d[-1] == pytest.approx(0.4 * 20 / 3.6, rel=0.1)
    assert np.all((vel["quality"][ok] >= 0) & (vel["quality"][ok] <= 1))


def test_a_bad_calibration_value_names_its_table(tmp_path):
    with pytest.raises(SensorFileError, match="calibration.turn_share: needs a finite value"):
        SensorFile(vc=1.0, stroke="cam", calibration=Calibration(turn_share=Calibrated(0.1, math.nan)))
