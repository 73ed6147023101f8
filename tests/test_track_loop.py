"""track's loop: the fast paths give the numbers the general ones give, the logs are on disk row by row."""

import math

import numpy as np
import pytest

from mmbvel import Estimator
from mmbvel.bench.speed import make_frames
from mmbvel.io import (
    FrameReadError,
    Prefetcher,
    TrackLogWriter,
    TumWriter,
    VelocityWriter,
    read_frame,
    read_tum,
    read_velocity,
)
from mmbvel.tracking import (
    ExposureCorrector,
    OcclusionCheck,
    RepeatedFrameCheck,
    Tracker,
    TrackedFrame,
    TimingFault,
    frame_change,
    inspect_ahead,
    kf_update,
    noise_sigma,
    run_track,
    sharp_edge_counts,
    track_frames,
)
from mmbvel.tracking._tracker import _theil_sen_slopes


def _eight_bit_frames():
    rng = np.random.default_rng(11)
    frames = make_frames(4)
    frames += [rng.integers(0, 256, shape, dtype=np.uint8) for shape in ((3, 3), (4, 9), (57, 31))]
    frames += [np.zeros((10, 10), np.uint8), np.full((6, 7), 255, np.uint8), frames[0][::-1, ::3],
               np.where(rng.random((50, 60)) < 0.5, 0, 255).astype(np.uint8)]
    return frames


def test_the_fault_checks_of_an_8_bit_frame_give_the_numbers_of_its_float_copy():
    """OpenCV's integer paths for 8-bit frames against the float path on the same grey levels, exactly."""
    frames = _eight_bit_frames()
    for f in frames:
        g = f.astype(np.float32)
        assert noise_sigma(f) == noise_sigma(g)
        for step in (1, 2, 3):
            other = frames[0] if f.shape == frames[0].shape else f[::-1]
            assert frame_change(f, other, step=step) == frame_change(g, other.astype(np.float32), step=step)
        for threshold in (0.0, 1e-9, 0.25, 0.5, 2.5, 8.0, 16.0, 127.5, 127.6, 200.0, -1.0):
            for step in (1, 2):
                assert sharp_edge_counts(f, threshold, step=step) == sharp_edge_counts(g, threshold, step=step)


def test_the_checks_still_find_a_stuck_frame_and_a_covered_lens_in_8_bits():
    f = make_frames(2)[0]
    check = RepeatedFrameCheck()
    assert not check(f) and check(f.copy())
    covered = f.copy()
    covered[40:120, 60:160] = 5
    assert OcclusionCheck()(covered) is not None and OcclusionCheck()(f) is None


def test_theil_sen_slopes_are_numpys_medians_of_the_pairwise_slopes():
    rng = np.random.default_rng(4)
    for n in range(2, 14):
        t = np.sort(rng.random(n)) * 0.3 + 10.0
        u, v = rng.normal(40.0, 5.0, n), rng.normal(0.0, 2.0, n)
        i, j = np.triu_indices(n, 1)
        expected = tuple(float(np.median((c[j] - c[i]) / (t[j] - t[i]))) for c in (u, v))
        assert _theil_sen_slopes([(float(a), float(b), float(c)) for a, b, c in zip(t, u, v)]) == expected
    du, dv = _theil_sen_slopes([(0.0, 1.0, 0.0), (0.1, math.nan, 1.0), (0.2, 2.0, 2.0)])
    assert math.isnan(du) and dv == 10.0


def test_exposure_correction_leans_v_back_while_u_grows():
    c = ExposureCorrector(25.0, 0.0115, speed_unit="km/h")
    u, v = [c.correct(k / 30, 20.0 + 36.0 * k / 30, 0.0) for k in range(10)][-1]
    # 36 km/h per s (10 m/s^2): v leaned by vc a T / (4 u) at u = 30.8 km/h, taken back out
    assert v == pytest.approx(-25.0 * 36.0 * 0.0115 / (4 * 30.8), rel=0.01)


def test_kf_update_without_h_is_the_identitys():
    x, P, z, R = np.array([10.0, 0.5]), np.array([[4.0, 0.3], [0.3, 1.0]]), np.array([12.0, 1.0]), np.diag([4.0, 1.0])
    for a, b in zip(kf_update(x, P, z, R), kf_update(x, P, z, R, np.eye(2))):
        np.testing.assert_allclose(a, b, rtol=1e-15, atol=0)


def _rows(n=40):
    """Tracked frames of a short rendered stream, one invalid and one with a timing fault among them."""
    frames = make_frames(n // 2)
    stream = [(k / 30, None if k == 5 else f, "unreadable" if k == 5 else None) for k, f in enumerate(frames)]
    steps = list(track_frames(Tracker(Estimator(25.0)), stream))
    steps[7] = TrackedFrame(steps[7].index, steps[7].row, True, None, TimingFault("dropped", 0.1, 2))
    return steps


def test_track_log_writer_writes_the_rows_velocity_and_tum_writers_write(tmp_path):
    steps = _rows()
    with TrackLogWriter(tmp_path / "a" / "velocity.csv", tmp_path / "a" / "trajectory.tum") as logs:
        for step in steps:
            logs(step)
    with VelocityWriter(tmp_path / "b.csv") as vel, TumWriter(tmp_path / "b.tum") as tum:
        for step in steps:
            row = step.row
            vel.write(row.t, row.u, row.v, row.sigma_u, row.sigma_v, row.valid, distance=row.distance,
                      quality=row.quality, reason=row.reason if not row.valid else
                      (step.timing.describe() if step.timing else None), nis=row.nis,
                      pose_sigma=(row.sigma_x, row.sigma_y, row.cov_xy, row.sigma_heading))
            tum.write(row.t, row.x, row.y, row.heading)
    assert (tmp_path / "a" / "velocity.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    assert (tmp_path / "a" / "trajectory.tum").read_bytes() == (tmp_path / "b.tum").read_bytes()
    vel = read_velocity(tmp_path / "b.csv")
    assert len(vel) == len(steps) and vel["reason"][5] == "unreadable" and "2 dropped frames" in vel["reason"][7]


def test_every_row_is_in_the_file_as_soon_as_it_is_written(tmp_path):
    """No row waits in a buffer of the process: what another reader sees is what a killed run leaves."""
    steps = _rows(20)
    logs = TrackLogWriter(tmp_path / "velocity.csv", tmp_path / "trajectory.tum")
    try:
        for k, step in enumerate(steps, start=1):
            logs.write(step)
            assert len(read_velocity(tmp_path / "velocity.csv")) == k
            assert len(read_tum(tmp_path / "trajectory.tum")) == k
            assert (tmp_path / "velocity.csv").read_bytes().endswith(b"\n")
    finally:
        logs.close()
    with pytest.raises(FileExistsError):
        TrackLogWriter(tmp_path / "velocity.csv", tmp_path / "other.tum")
    assert not (tmp_path / "other.tum").exists()


def test_run_track_hands_each_frame_to_every_output_in_order_before_yielding_it():
    frames = make_frames(3)
    stream = [(k / 30, f, None) for k, f in enumerate(frames)]
    seen = []
    out = []
    for step in run_track(Tracker(Estimator(25.0)), stream, [lambda s: seen.append(("a", s.index)),
                                                             lambda s: seen.append(("b", s.index))]):
        out.append(step)
        assert seen[-2:] == [("a", step.index), ("b", step.index)]
    expected = [f.row for f in track_frames(Tracker(Estimator(25.0)), stream)]
    assert [s.row for s in out] == expected


def test_read_frame_names_what_is_wrong_with_a_file(tmp_path):
    (tmp_path / "empty.png").write_bytes(b"")
    (tmp_path / "dir.png").mkdir()
    (tmp_path / "junk.png").write_bytes(b"not an image")
    for name, message in (("missing.png", "no such file"), ("empty.png", "empty file"),
                          ("dir.png", "is a directory"), ("junk.png", "not a readable image")):
        with pytest.raises(FrameReadError, match=message):
            read_frame(tmp_path / name)


def test_inspections_made_ahead_give_the_rows_made_without_them():
    """Each frame's checks made in the decoding thread (inspect_ahead) change no row, stuck and covered frames too."""
    frames = make_frames(8)
    covered = frames[3].copy()
    covered[40:120, 60:160] = 5
    stream = [(k, k / 30, f, None) for k, f in enumerate(frames[:3] + [covered, frames[4], frames[4]] + frames[6:])]
    stream.insert(7, (7, 7 / 30, None, "unreadable"))
    stream = [(k, k / 30, f, e) for k, (_, _, f, e) in enumerate(stream)]
    plain = [s.row for s in track_frames(Tracker(Estimator(25.0)), stream)]
    tracker = Tracker(Estimator(25.0))
    with Prefetcher(stream, maxsize=3, prepare=inspect_ahead(tracker)) as items:
        ahead = [s.row for s in track_frames(tracker, items)]
    assert ahead == plain
    assert [r.status for r in plain][3:6] == ["invalid", "updated", "repeated"] and not plain[7].valid


def test_prefetcher_prepares_each_item_in_its_thread_and_checks_prepare():
    import threading

    where = []
    with Prefetcher(range(4), prepare=lambda x: (where.append(threading.current_thread().name), 2 * x)[1]) as items:
        assert list(items) == [0, 2, 4, 6]
    assert set(where) == {"mmbvel-prefetch"}
    with pytest.raises(TypeError, match="prepare must be callable"):
        Prefetcher(range(3), prepare=3)


def test_track_writes_the_same_files_decoding_ahead_or_not(tmp_path):
    from mmbvel.cli.main import main
    from mmbvel.io import write_frame

    folder = tmp_path / "frames"
    for k, f in enumerate(make_frames(6)):
        write_frame(folder / f"f{k:03d}.png", f)
    outs = []
    for extra in ([], ["--no-prefetch"]):
        out = tmp_path / f"out{len(extra)}"
        assert main(["track", str(folder), "--vc", "25", "--speed-unit", "km/h", "--exposure", "0.01152",
                     "-o", str(out), *extra]) == 0
        outs.append(out)
    for name in ("velocity.csv", "trajectory.tum"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes()
