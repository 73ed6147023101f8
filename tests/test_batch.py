"""``mmbvel batch`` on a real local Dask cluster: OUT/NAME/ byte for byte as ``mmbvel track``, the summary, failures."""

import csv
import shutil
import sys

import cv2
import pytest

from mmbvel.cli.main import main
from mmbvel.recordings import find_recordings

distributed = pytest.importorskip("distributed")

_FAST = ["--size", "128x96"]
_FLAGS = ["--accel-sigma", "0.8"]  # a filter flag for every recording: it must reach each track


def _drive(folder, scenario, seed, duration="1.5"):
    assert main(["simulate-drive", "--scenario", scenario, "--duration", duration, "--seed", str(seed), *_FAST,
                 "-o", str(folder)]) == 0


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    """Three recordings: a frames folder (gyro, sensor, truth), a video (sensor, truth), a bag (its IMU, no sensor)."""
    from mmbvel.io import read_frame, read_gyro, write_frames_bag

    base = tmp_path_factory.mktemp("batch")
    root = base / "root"
    _drive(root / "a_frames", "urban", 1)
    _drive(root / "b_video", "straight", 2)  # no gyro: a straight road
    _drive(base / "drive_c", "urban", 3)
    b = root / "b_video"
    files = sorted((b / "frames").iterdir())
    first = read_frame(files[0])
    writer = cv2.VideoWriter(str(b / "drive.avi"), cv2.VideoWriter_fourcc(*"FFV1"), 30.0,
                             (first.shape[1], first.shape[0]), isColor=False)
    assert writer.isOpened()
    for p in files:
        writer.write(read_frame(p))
    writer.release()
    shutil.rmtree(b / "frames")
    (b / "gyro.csv").unlink()
    c = base / "drive_c"
    gyro = read_gyro(c / "gyro.csv")
    write_frames_bag(root / "c_bag" / "bag", ((k / 30.0, read_frame(p)) for k, p in
                                              enumerate(sorted((c / "frames").iterdir()))),
                     {"t": gyro["t"], "yaw_rate": gyro["yaw_rate"]})
    (root / "notes").mkdir()  # no input: passed over
    return base


@pytest.fixture(scope="module")
def batch_run(root):
    """`mmbvel batch` on the three with 2 local workers: (exit status, OUT)."""
    out = root / "out"
    status = main(["batch", str(root / "root"), "-o", str(out), "--workers", "2", "--config",
                   str(root / "root" / "a_frames" / "sensor.toml"), "--imu-topic", "/imu", *_FLAGS])
    return status, out


def _summary(path):
    with open(path, newline="") as fh:
        return {r["name"]: r for r in csv.DictReader(fh)}


def test_batch_finds_the_recordings(root):
    """A frames folder, a video and a bag directory; a sub-folder without an input is passed over."""
    recs, skipped = find_recordings(root / "root")
    assert [(r.name, r.kind, r.input.name) for r in recs] == [
        ("a_frames", "folder", "frames"), ("b_video", "video", "drive.avi"), ("c_bag", "rosbag", "bag")]
    assert [(r.gyro is not None, r.sensor is not None, r.truth is not None) for r in recs] == [
        (True, True, True), (False, True, True), (False, False, False)]
    assert skipped == ["notes"]


def test_batch_writes_what_track_writes_byte_for_byte(root, batch_run, tmp_path):
    """Each OUT/NAME/ holds exactly the files `mmbvel track` writes for it, with the same bytes."""
    status, out = batch_run
    assert status == 0
    r = root / "root"
    direct = {
        "a_frames": [str(r / "a_frames" / "frames"), "--config", str(r / "a_frames" / "sensor.toml"),
                     "--gyro", str(r / "a_frames" / "gyro.csv")],
        "b_video": [str(r / "b_video" / "drive.avi"), "--config", str(r / "b_video" / "sensor.toml")],
        "c_bag": [str(r / "c_bag" / "bag"), "--config", str(r / "a_frames" / "sensor.toml"), "--imu-topic", "/imu"],
    }
    for name, argv in direct.items():
        mine = tmp_path / name
        assert main(["track", *argv, "-o", str(mine), *_FLAGS]) == 0
        written = sorted(p.name for p in (out / name).iterdir())
        assert written == sorted(p.name for p in mine.iterdir()) == ["trajectory.tum", "velocity.csv"]
        for fname in written:
            assert (out / name / fname).read_bytes() == (mine / fname).read_bytes(), (name, fname)
    assert sorted(p.name for p in out.iterdir()) == ["a_frames", "b_video", "c_bag", "logs", "summary.csv"]


def test_batch_summary_holds_the_figures(batch_run):
    """summary.csv: a row per recording, the frames counted, errors where a truth.csv lies beside the input."""
    from mmbvel.recordings import SUMMARY_COLUMNS

    _, out = batch_run
    with open(out / "summary.csv", newline="") as fh:
        assert tuple(next(csv.reader(fh))) == SUMMARY_COLUMNS
    rows = _summary(out / "summary.csv")
    assert list(rows) == ["a_frames", "b_video", "c_bag"]
    for name, row in rows.items():
        assert row["status"] == "ok" and int(row["frames"]) == 45 and row["speed_unit"] == "m/s"
        assert 0.9 <= float(row["valid_share"]) <= 1.0
        assert 1.0 < float(row["mean_speed"]) < 20.0 and float(row["distance_m"]) > 1.0
    for name in ("a_frames", "b_video"):
        row = rows[name]
        assert float(row["u_error_percent"]) < 3.0 and float(row["v_error_mps"]) < 0.2
        assert 0.0 <= float(row["path_error_mean_m"]) <= float(row["path_error_max_m"]) < 1.0
    assert all(rows["c_bag"][k] == "" for k in ("u_error_mps", "u_error_percent", "v_error_mps", "path_error_max_m"))
    log = (out / "logs" / "a_frames.txt").read_text()
    assert "mmbvel track: 45 frames" in log and "sensor file" in log


def test_batch_figures_match_evaluate(root, batch_run):
    """The error columns are the figures `mmbvel evaluate` gives for the MMB track (its evaluation.json)."""
    import json

    _, out = batch_run
    row = _summary(out / "summary.csv")["a_frames"]
    assert main(["evaluate", str(root / "root" / "a_frames"), str(out / "a_frames"), "--no-plots",
                 "--out", str(root / "evaluation")]) == 0
    res = json.loads((root / "evaluation" / "evaluation.json").read_text())
    velocity, position = res["velocity"]["MMB"], res["position"]["MMB"]
    figures = {"u_error_mps": velocity["u"]["mean_abs"], "u_error_percent": velocity["u"]["mean_percent"],
               "v_error_mps": velocity["v"]["mean_abs"], "path_error_mean_m": position["mean"],
               "path_error_max_m": position["max"]}
    for column, figure in figures.items():
        assert float(row[column]) == pytest.approx(figure, rel=1e-5), column


def test_batch_reports_a_broken_recording_and_goes_on(root, tmp_path, capsys):
    """A corrupt sensor.toml and a folder of two inputs fail with their messages; the others finish; exit 1.

    Run on an existing cluster (--scheduler) of two worker processes.
    """
    broken = tmp_path / "root"
    shutil.copytree(root / "root" / "a_frames", broken / "good")
    shutil.copytree(root / "root" / "a_frames", broken / "bad_sensor")
    (broken / "bad_sensor" / "sensor.toml").write_text("[sensor\nvc = 7\n")
    shutil.copytree(root / "root" / "a_frames", broken / "two_inputs")
    shutil.copy(root / "root" / "b_video" / "drive.avi", broken / "two_inputs")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster:
        status = main(["batch", str(broken), "-o", str(tmp_path / "out"), "--scheduler", cluster.scheduler_address])
    err = capsys.readouterr().err
    assert status == 1
    rows = _summary(tmp_path / "out" / "summary.csv")
    assert rows["good"]["status"] == "ok" and int(rows["good"]["frames"]) == 45
    assert rows["bad_sensor"]["status"] == "failed" and "bad sensor file" in rows["bad_sensor"]["message"]
    assert rows["two_inputs"]["status"] == "failed" and "more than one input" in rows["two_inputs"]["message"]
    assert "bad_sensor: failed: bad sensor file" in err and "Traceback" not in err
    assert "bad sensor file" in (tmp_path / "out" / "logs" / "bad_sensor.txt").read_text()
    assert sorted(p.name for p in (tmp_path / "out" / "good").iterdir()) == ["trajectory.tum", "velocity.csv"]


def test_batch_without_recordings_says_so(root, tmp_path, capsys):
    """ROOT with no recording, ROOT that is one, ROOT missing: exit 2 and one clear line."""
    (tmp_path / "empty" / "notes").mkdir(parents=True)
    assert main(["batch", str(tmp_path / "empty"), "-o", str(tmp_path / "o1")]) == 2
    err = capsys.readouterr().err
    assert "no recordings under" in err and "frames/, a video or a ROS 2 bag" in err and "Traceback" not in err
    assert main(["batch", str(root / "root" / "a_frames"), "-o", str(tmp_path / "o2")]) == 2
    assert "looks like one recording" in capsys.readouterr().err
    assert main(["batch", str(tmp_path / "missing"), "-o", str(tmp_path / "o3")]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert not (tmp_path / "o1").exists()


def test_batch_refuses_an_output_folder_that_is_not_empty(root, tmp_path, capsys):
    """OUT with files in it needs --overwrite, as track's DIR does."""
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "keep.txt").write_text("mine")
    assert main(["batch", str(root / "root"), "-o", str(tmp_path / "out")]) == 2
    assert "pass --overwrite" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["keep.txt"]


def test_batch_without_dask_says_how_to_install_it(root, tmp_path, capsys, monkeypatch):
    """No distributed: exit 2, "pip install 'mmbvel[cluster]'", no traceback, nothing written."""
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` raises ImportError
    assert main(["batch", str(root / "root"), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "mmbvel[cluster]" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_batch_rejects_bad_arguments(root, tmp_path):
    """--workers must be a positive number, and it and --scheduler exclude each other."""
    for argv in (["--workers", "0"], ["--workers", "two"], ["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]):
        with pytest.raises(SystemExit) as exc:
            main(["batch", str(root / "root"), "-o", str(tmp_path / "out"), *argv])
        assert exc.value.code == 2


def test_track_recording_captures_its_output_per_thread(root, tmp_path):
    """Two tasks in two threads of one process: each log holds its own track's lines only."""
    import threading

    from mmbvel.cli.batch import _tracking_defaults, track_recording

    recs = {r.name: r for r in find_recordings(root / "root")[0]}
    results = {}

    def work(name):
        results[name] = track_recording(recs[name], str(tmp_path / name), dict(_tracking_defaults()))

    threads = [threading.Thread(target=work, args=(n,)) for n in ("a_frames", "b_video")]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for name, other in (("a_frames", "b_video"), ("b_video", "a_frames")):
        assert results[name]["status"] == "ok"
        assert str(tmp_path / name / "velocity.csv") in results[name]["log"]
        assert str(tmp_path / other) not in results[name]["log"]
