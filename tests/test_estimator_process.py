"""The estimator in a process of its own: the same rows as in one process, its faults reported, nothing left running."""

import os
from collections import deque
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mmbvel import Estimator
from mmbvel.cli.main import main
from mmbvel.io import read_velocity, write_frame
from mmbvel.sim import DriveSimulator, SensorConfig, load_texture
from mmbvel.tracking import (
    Estimated,
    EstimatorProcess,
    EstimatorProcessError,
    Tracker,
    estimator_process_available,
    track_frames,
)

VC = 25.0 / 3.6
SRC = Path(__file__).resolve().parents[1] / "src"

pytestmark = pytest.mark.skipif(not estimator_process_available(), reason="needs two cores and Unix sockets")


@pytest.fixture(scope="module")
def frames():
    """2 s of a drive speeding up through a weave (60 frames at 30 frames/s, sensor noise 2)."""
    from mmbvel.bench.faults import drive_motion

    sensor = SensorConfig(vc=VC, speed_unit="m/s", noise_sigma=2.0).with_half_stroke(40)
    sim = DriveSimulator(drive_motion(2.1), load_texture("polyhaven_asphalt_floor"), sensor, seed=3)
    return [f.frame for f in sim.frames()][:60]


def _estimator():
    return Estimator(VC, speed_unit="m/s", frame_interval=1 / 30, learn_stroke=True)


def _stream(frames):
    """The frames with the faults that touch the estimator's calls: a stuck camera, an unreadable frame, a gap of
    1.5 s (the estimator reset after it, while frames are in flight), frames of another size, a 1-D array."""
    items = [(k / 30, f, None) for k, f in enumerate(frames)]
    for k in (20, 21, 22):
        items[k] = (items[k][0], frames[19], None)  # a camera stuck on its last buffer
    items[30] = (items[30][0], None, "unreadable: truncated PNG")
    items[33] = (items[33][0], frames[33][:, :100].copy(), None)  # a frame of another size: the stream starts again
    items[34] = (items[34][0], np.arange(50.0), None)  # not an image: the estimator says so
    items[35] = (items[35][0], frames[35][:, ::-1].copy(), None)  # a flipped frame: the V's other sign
    return items[:40] + [(t + 1.5, f, e) for t, f, e in items[40:]]


def _rows(estimator, items):
    tracker = Tracker(estimator, exposure=0.0115)
    try:
        return [step.row for step in track_frames(tracker, items)], tracker
    finally:
        if isinstance(estimator, EstimatorProcess):
            estimator.close()


def test_a_stream_estimated_in_a_process_of_its_own_gives_the_rows_of_one_process(frames):
    items = _stream(frames)
    alone, one = _rows(_estimator(), items)
    remote, two = _rows(EstimatorProcess(_estimator(), depth=3), items)
    assert [repr(r) for r in remote] == [repr(r) for r in alone]
    statuses = [r.status for r in alone]
    assert statuses[20:23] == ["repeated"] * 3 and statuses[30] == "unreadable" and statuses[40] == "reset"
    assert alone[34].reason.startswith("a frame must be a 2-D grey image") and sum(r.valid for r in alone) >= 50
    # the stream's state at the end: the learning, the stroke check, the last estimate
    assert repr(two.estimator.learnt_share) == repr(one.estimator.learnt_share)
    assert repr(two.estimator.turn_check) == repr(one.estimator.turn_check)
    assert repr(two.estimator.previous) == repr(one.estimator.previous)
    assert two.estimator.stroke == one.estimator.stroke and two.estimator.closed


def test_a_frame_at_a_time_and_many_in_flight_give_the_same_estimates(frames):
    local = _estimator()
    expected = [local.estimate(f) for f in frames[:12]]
    with EstimatorProcess(_estimator(), depth=1) as one_by_one:
        assert [repr(one_by_one.estimate(f)) for f in frames[:12]] == [repr(r) for r in expected]
    with EstimatorProcess(_estimator(), depth=12) as ahead:
        for f in frames[:12]:
            ahead.submit(f)
        assert ahead.in_flight == 12
        with pytest.raises(RuntimeError, match="12 frames in flight"):
            ahead.submit(frames[12])
        got = [ahead.collect() for _ in range(12)]
    assert [repr(r) for r, failure in got] == [repr(r) for r in expected] and all(f is None for _, f in got)


def test_an_estimator_process_refuses_a_used_estimator_and_says_what_failed():
    used = _estimator()
    used.estimate(np.full((64, 64), 100, np.uint8))
    with pytest.raises(ValueError, match="fresh Estimator"):
        EstimatorProcess(used)
    with pytest.raises(ValueError, match="depth must be at least 1"):
        EstimatorProcess(_estimator(), depth=0)
    with EstimatorProcess(_estimator()) as est:
        with pytest.raises(RuntimeError, match="collect\\(\\) with no frame in flight"):
            est.collect()
        assert est.estimate(np.arange(50.0)).error.startswith("a frame must be a 2-D grey image")


class _Failing(Estimator):
    def estimate(self, frame):
        if frame.shape[1] == 100:
            raise ValueError("no such kernel")
        return super().estimate(frame)


def test_an_estimator_that_raises_gives_the_same_row_in_a_process_or_given_ahead(frames):
    """The child reports its estimator's exception as ``Type: message``; the row says what one process says."""
    items = [(k / 30, f if k != 5 else f[:, :100].copy(), None) for k, f in enumerate(frames[:8])]
    alone = [s.row for s in track_frames(Tracker(_Failing(VC, speed_unit="m/s", frame_interval=1 / 30)), items)]
    assert alone[5].reason == "internal error: ValueError: no such kernel" and alone[6].valid
    tracker = Tracker(_estimator())
    given = [tracker.process(t, f, estimated=Estimated(None, None, "ValueError: no such kernel") if k == 5 else None)
             for k, (t, f, _) in enumerate(items)]
    assert given[5].reason == alone[5].reason and given[5].status == alone[5].status == "invalid"


def test_a_child_that_dies_is_reported_not_waited_for(frames):
    est = EstimatorProcess(_estimator())
    est.estimate(frames[0])
    os.kill(est._child.pid, signal.SIGKILL)
    with pytest.raises(EstimatorProcessError, match="ended .*exit status -9"):
        est.submit(frames[1])
        est.collect()
    assert est.closed
    est.close()  # closing what has ended is no error


def test_track_with_its_estimator_in_a_process_writes_what_one_process_writes(frames, tmp_path, capsys):
    folder = tmp_path / "frames"
    folder.mkdir()
    for k, f in enumerate(frames[:30]):
        write_frame(folder / f"frame_{k:04d}.png", f)
    outs = {}
    for name, extra in (("two", ["--estimator-process", "on"]), ("one", ["--no-prefetch"]), ("auto", [])):
        outs[name] = tmp_path / name
        assert main(["track", str(folder), "--vc", str(VC), "--speed-unit", "m/s", "--fps", "30",
                     "-o", str(outs[name]), *extra]) == 0
        text = capsys.readouterr().out
        assert ("estimating in a process of its own" in text) == (name == "two")  # auto: 30 frames are too few
    for file in ("velocity.csv", "trajectory.tum"):
        assert (outs["two"] / file).read_bytes() == (outs["one"] / file).read_bytes() == (outs["auto"] / file).read_bytes()


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(p) for p in path.read_text().split()] if path.exists() else []


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="reads /proc")
def test_a_killed_track_leaves_its_rows_and_no_estimator_process_behind(frames, tmp_path):
    import cv2

    video = tmp_path / "v.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, frames[0].shape[::-1], isColor=False)
    for k in range(600):
        writer.write(frames[k % len(frames)])
    writer.release()
    out = tmp_path / "out"
    code = "import sys; from mmbvel.cli.main import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen([sys.executable, "-c", code, "track", str(video), "--vc", str(VC), "--speed-unit",
                             "m/s", "-o", str(out), "--estimator-process", "on"],
                            env=dict(os.environ, PYTHONPATH=str(SRC)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        end = time.monotonic() + 120
        while time.monotonic() < end and proc.poll() is None:
            csv = out / "velocity.csv"
            if csv.exists() and csv.read_text().count("\n") > 40:
                break
            time.sleep(0.05)
        children = _children(proc.pid)
        assert children, "track started no estimator process"
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    end = time.monotonic() + 20
    while time.monotonic() < end and any(_running(c) for c in children):
        time.sleep(0.05)
    assert not any(_running(c) for c in children), "the estimator's process outlived a killed track"
    vel = read_velocity(out / "velocity.csv")
    assert len(vel) >= 40 and np.all(np.diff(vel["t"]) > 0) and np.isfinite(vel["u"][vel["valid"] == 1]).all()


def test_estimator_process_on_with_one_core_warns_and_tracks_in_one_process(frames, tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    for k, f in enumerate(frames[:10]):
        write_frame(folder / f"frame_{k:04d}.png", f)
    code = "import sys; from mmbvel.cli.main import main; sys.exit(main(sys.argv[1:]))"
    one_core = min(os.sched_getaffinity(0))
    done = subprocess.run([sys.executable, "-c", code, "track", str(folder), "--vc", str(VC), "--speed-unit", "m/s",
                           "--fps", "30", "-o", str(tmp_path / "out"), "--estimator-process", "on"],
                          env=dict(os.environ, PYTHONPATH=str(SRC)), capture_output=True, text=True,
                          preexec_fn=lambda: os.sched_setaffinity(0, {one_core}), timeout=300)
    assert done.returncode == 0, done.stderr
    assert "--estimator-process on: this process may run on one core only" in done.stderr
    assert "(decoding ahead in a thread)" in done.stdout and len((tmp_path / "out" / "velocity.csv").read_text()) > 0


class _Scripted:
    """An estimator that returns the given results in turn and notes where it was reset (after how many frames)."""

    vc, speed_unit, stroke, frame_interval, previous = VC, "m/s", "triangle", 1 / 30, None

    def __init__(self, results):
        self.results, self.n, self.resets = iter(results), 0, []

    def reset(self):
        self.resets.append(self.n)

    def estimate(self, frame):
        self.n += 1
        return next(self.results)


class _ScriptedProcess(EstimatorProcess):
    """:class:`EstimatorProcess`'s interface over a script, with no child: the pipeline's decisions alone."""

    def __init__(self, results, depth):
        self.depth, self.stroke, self.previous = depth, "triangle", None
        self.vc, self.speed_unit, self.frame_interval = VC, "m/s", 1 / 30
        self._queue, self._results, self._reset, self._closed = deque(), iter(results), False, False
        self._affinity, self.n, self.resets = None, 0, []

    @property
    def in_flight(self):
        return len(self._queue)

    def submit(self, frame):
        assert len(self._queue) < self.depth
        if self._reset:
            self.resets.append(self.n)
            self._reset = False
        self.n += 1
        self._queue.append(next(self._results))

    def collect(self):
        return self._queue.popleft(), None

    def close(self):
        self._closed = True


@pytest.mark.parametrize("seed", range(1, 13))
def test_the_pipeline_resets_the_estimator_where_one_process_does(seed, frames):
    """Random streams of valid, invalid and outlying estimates, gaps of up to 2 s, repeated and missing frames:
    the rows and every reset of the estimator (before which frame) are those of one process, at any depth."""
    from dataclasses import replace

    from mmbvel.estimator import EstimateResult

    rng = np.random.default_rng(seed)
    good = Estimator(VC, speed_unit="m/s").estimate(frames[0])
    n = 160
    t = np.cumsum(np.where(rng.random(n) < 0.06, rng.uniform(0.3, 2.0, n), 1 / 30))
    results, items = [], []
    for k in range(n):
        kind = rng.choice(["valid", "invalid", "outlier"], p=[0.7, 0.2, 0.1])
        if kind == "invalid":
            results.append(EstimateResult.invalid("no usable modulated blur", "spectral-fit"))
        else:
            u = good.u * (3.0 if kind == "outlier" else 1.0 + 0.01 * rng.standard_normal())
            results.append(replace(good, u=u))
        frame = frames[k % len(frames)] if rng.random() > 0.08 else (None if rng.random() < 0.5 else "repeat")
        if isinstance(frame, str):
            frame = items[-1][1] if items and items[-1][1] is not None else frames[0]
        items.append((float(t[k]), frame, None if frame is not None else "unreadable"))
    alone = _Scripted(results)
    expected = [s.row for s in track_frames(Tracker(alone), items)]
    for depth in (1, 3, 8):
        ahead = _ScriptedProcess(results, depth)
        got = [s.row for s in track_frames(Tracker(ahead), items)]
        assert [repr(r) for r in got] == [repr(r) for r in expected]
        assert ahead.resets + ([ahead.n] if ahead._reset else []) == alone.resets and ahead.n == alone.n
    assert alone.resets and sum(r.valid for r in expected) > n // 3  # the streams do reset, and track
