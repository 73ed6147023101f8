"""``mmbvel track`` on a recording folder (frames/, a video or a bag, with gyro.csv and sensor.toml beside it)."""

import shutil

import numpy as np
import pytest

from mmbvel.cli.main import main


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A 1 s urban drive as simulate-drive writes it: frames/, gyro.csv, sensor.toml, truth.csv."""
    folder = tmp_path_factory.mktemp("rec") / "drive"
    assert main(["simulate-drive", "--scenario", "urban", "--duration", "1.0", "--seed", "4", "--size", "128x96",
                 "-o", str(folder)]) == 0
    return folder


def _files(out):
    return {name: (out / name).read_bytes() for name in ("velocity.csv", "trajectory.tum")}


def test_a_recording_is_tracked_with_the_gyro_and_sensor_file_beside_its_frames(recording, tmp_path, capsys):
    assert main(["track", str(recording), "-o", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert f"{recording} is a recording: taking its frames/ with gyro.csv as --gyro and sensor.toml as --config" in err
    assert "heading stays 0" not in err and "sensor file" in err
    assert main(["track", str(recording / "frames"), "--gyro", str(recording / "gyro.csv"),
                 "--config", str(recording / "sensor.toml"), "-o", str(tmp_path / "b")]) == 0
    assert "is a recording" not in capsys.readouterr().err
    assert _files(tmp_path / "a") == _files(tmp_path / "b")


def test_a_flag_given_wins_over_the_file_beside_the_recording(recording, tmp_path, capsys):
    still = tmp_path / "still.csv"
    t = np.arange(0.0, 1.5, 0.01)
    still.write_text("t,yaw_rate\n" + "".join(f"{x:.2f},0.0\n" for x in t))
    assert main(["track", str(recording), "--gyro", str(still), "-o", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "with sensor.toml as --config" in err and "as --gyro" not in err
    assert main(["track", str(recording / "frames"), "--gyro", str(still), "--config", str(recording / "sensor.toml"),
                 "-o", str(tmp_path / "b")]) == 0
    assert _files(tmp_path / "a") == _files(tmp_path / "b")
    assert main(["track", str(recording), "-o", str(tmp_path / "c")]) == 0
    assert _files(tmp_path / "a")["trajectory.tum"] != _files(tmp_path / "c")["trajectory.tum"]


def test_a_folder_with_two_inputs_is_refused_by_name(recording, tmp_path, capsys):
    both = tmp_path / "both"
    shutil.copytree(recording / "frames", both / "frames")
    (both / "drive.avi").write_bytes(b"")
    assert main(["track", str(both), "--vc", "25", "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "holds more than one input (drive.avi, frames/); keep one" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
