"""A stream learns its cam's turn share from its own frames, fits with it once it is clear, and finds whether the
cam is locked to the exposure."""

import math
from dataclasses import replace

import numpy as np
import pytest

import mmbvel
from mmbvel.estimator import LearnConfig, LockedCam, UnlockedCam, default_config
from mmbvel.estimator._learn import LockTest, ShareLearner

from brute_force import brute_force_frame, half_cosine_cam, trapezoid_cam_px

VC = 10.0  # m/s


def _drive(texture, share, n, *, seed, noise=3.0, drift=0.0):
    """``n`` frames of a straight drive at 8-14 m/s (v about 0.3 m/s) from a cam locked to the exposure (with a
    ``drift``, periods a frame: a cam not locked to it, its phase moving on by that from frame to frame)."""
    from dataclasses import replace as with_

    from mmbvel.sim import MotionState, SensorConfig, render_frame

    rng = np.random.default_rng(seed)
    sensor = SensorConfig(vc=VC, speed_unit="m/s", scale=1000.0, shape=(192, 256), noise_sigma=noise,
                          profile="cam" if share else "triangle", turn_fraction=share).with_half_stroke(40.0)
    frames, us, x = [], [], 0.0
    for k in range(n):
        u = 11.0 + 3.0 * math.sin(k / 40.0)
        x += u * 1000.0 / 30.0
        frames.append(render_frame(texture, with_(sensor, phase=(0.3 + drift * k) % 1.0) if drift else sensor,
                                   MotionState(u=u, v=0.3, origin=(-x, 50.0 * k)), rng=rng))
        us.append(u)
    return frames, np.array(us)


def _errors(frames, us, *, min_valid=1.0, **options):
    """The estimator after the frames, and each frame's relative error of u (NaN where invalid: at most a share of
    ``1 - min_valid`` of the frames)."""
    est = mmbvel.Estimator(VC, speed_unit="m/s", **options)
    e = []
    for f, u in zip(frames, us):
        r = est.estimate(f)
        assert r.valid or min_valid < 1.0, r.error
        e.append((r.u - u) / u if r.valid else np.nan)
    assert np.isfinite(e).mean() >= min_valid
    return est, np.array(e)


@pytest.fixture(scope="module")
def cam_drive(textures):
    return _drive(textures["polyhaven_asphalt_02"], 0.12, 240, seed=3)


def test_a_stream_learns_its_locked_cams_share(cam_drive):
    frames, us = cam_drive
    est, learnt = _errors(frames, us, learn_stroke=True)
    _, triangle = _errors(frames, us, stroke="triangle")
    _, known = _errors(frames, us, stroke=LockedCam(0.12))
    share = est.learnt_share
    # measured: 0.125 after 8 s on 44 scored frames (the sums carried across the learning's moves; restarted at
    # each, 0.135 on 60), sigma 0.012 (0.01 of it the model's): within 2 sigma
    assert share.in_use and abs(share.turn_share - 0.12) < 2.5 * share.sigma, share
    assert 0.004 < share.sigma < 0.02 and share.frames >= 40
    assert isinstance(est.stroke_model, LockedCam) and est.stroke_model.turn_share == pytest.approx(share.turn_share,
                                                                                                  abs=3 * share.sigma)
    last = slice(len(us) // 2, None)
    # the triangle reads this cam about 1 % fast; learnt, u reads as the known share does
    assert np.mean(triangle[last]) > 0.006
    assert np.mean(np.abs(learnt[last])) < 0.5 * np.mean(np.abs(triangle[last]))
    assert np.mean(np.abs(learnt[last])) < np.mean(np.abs(known[last])) + 0.0007
    # reset keeps what the stream learnt (it is the sensor's); the one-shot function learns nothing
    est.reset()
    assert est.learnt_share == share


def test_an_ideal_stroke_reads_as_well_as_without_learning(textures):
    frames, us = _drive(textures["polyhaven_asphalt_floor"], 0.0, 150, seed=4)
    est, learnt = _errors(frames, us, learn_stroke=True)
    _, plain = _errors(frames, us)
    last = slice(len(us) // 2, None)
    # a share near 0 changes the model as its square: whatever little is learnt, u stays as it was
    assert est.learnt_share.turn_share < 0.05, est.learnt_share
    assert np.mean(np.abs(learnt[last])) < np.mean(np.abs(plain[last])) + 0.0005


def test_a_cam_unlike_the_model_is_learnt_from_brute_force_frames(textures):
    """Frames of a cam whose speed turns linearly (not the half-cosine the model and the simulator assume)."""
    tex = textures["polyhaven_asphalt_02"]
    T, h, n = 0.008, 20.0, 36
    u_px = 0.9 * 2 * h / T  # u = 0.9 vc: the stroke runs at 2 h / T px/s
    cfg = default_config()
    cfg = replace(cfg, learn=replace(cfg.learn, every=1, min_frames=8))
    rng = np.random.default_rng(12)
    stroke = lambda t, T_, hh: trapezoid_cam_px(t, T_, hh, 0.15)  # noqa: E731
    frames = [brute_force_frame(tex, u_px=u_px, v_px=0.02 * u_px, w=0.0, exposure=T, half_stroke_px=h, shape=(96, 128),
                                origin=tuple(rng.uniform(0, 900, 2)), n=300, stroke=stroke) + rng.normal(0, 2.0, (96, 128))
              for _ in range(n)]
    u_true = 0.9 * VC
    results = {}
    for key, opts in (("triangle", {"stroke": "triangle"}), ("learn", {"learn_stroke": True, "config": cfg})):
        est = mmbvel.Estimator(VC, speed_unit="m/s", **opts)
        rs = [est.estimate(f) for f in frames]
        assert all(r.valid for r in rs), [r.error for r in rs if not r.valid][:3]
        results[key] = (est, np.array([r.u / u_true - 1.0 for r in rs]))
    est, learnt = results["learn"]
    triangle = results["triangle"][1]
    last = slice(n // 2, None)
    # the half-cosine turns that match these linear ones last longer: about 0.22 of the period for 0.15
    assert est.learnt_share.in_use and 0.1 < est.learnt_share.turn_share < 0.3, est.learnt_share
    assert np.mean(triangle[last]) > 0.005, triangle  # the turns read u fast under the triangle
    assert np.mean(np.abs(learnt[last])) < 0.6 * np.mean(np.abs(triangle[last])), (learnt, triangle)


def test_the_learner_steps_to_the_share_its_scores_point_to():
    rng = np.random.default_rng(0)
    cfg = LearnConfig(every=1, min_frames=10)
    learner = ShareLearner(cfg)
    # frames fitted at share 0.1 of a cam of 0.13: each score is info (0.13 - share fitted with), plus noise
    learner.at = 0.1
    moved = None
    for _ in range(40):
        info = float(rng.uniform(2e4, 4e4))
        moved = learner.add(info * (0.13 - learner.at) + float(rng.normal(0, math.sqrt(info))), info) or moved
    assert moved == pytest.approx(0.13, abs=0.003) and learner.at == moved and learner.in_use
    # from the triangle the model moves as the square of the share: a step d reads sqrt(step d)
    learner = ShareLearner(cfg)
    for _ in range(10):
        learner.add(3e4 * 0.08, 3e4)
    assert learner.at == pytest.approx(math.sqrt(0.05 * 0.08), rel=1e-6)
    # non-finite scores are skipped, never counted
    assert learner.add(math.nan, 1.0) is None and learner.add(1.0, -1.0) is None



def test_a_short_move_keeps_the_frames_evidence_a_long_one_starts_afresh():
    cfg = LearnConfig(every=1, min_frames=10, model_sigma=0.0)
    learner = ShareLearner(cfg, start=0.1)
    # a cam of 0.12, scores without noise: the 10th frame moves the learner there, the next 20 agree
    for _ in range(30):
        learner.add(3e4 * (0.12 - learner.at), 3e4)
    share = learner.learnt
    assert learner.at == pytest.approx(0.12) and share.turn_share == pytest.approx(0.12)
    # its sigma is all 30 frames' (sums restarted at the move would hold 20)
    assert share.frames == 30 and share.sigma == pytest.approx(1.0 / math.sqrt(30 * 3e4), rel=1e-9)
    # a move longer than the secant (LearnConfig.step) starts afresh: too few frames to step again
    learner = ShareLearner(cfg, start=0.1)
    for _ in range(10):
        learner.add(3e4 * 0.1, 3e4)
    assert learner.at == pytest.approx(0.2)
    assert all(learner.add(3e4 * (0.25 - learner.at), 3e4) is None for _ in range(9))
    assert learner.add(3e4 * (0.25 - learner.at), 3e4) == pytest.approx(0.25)


def test_learning_needs_a_locked_stroke_and_the_spectral_fit():
    with pytest.raises(ValueError, match="learn_stroke needs the spectral-fit method and a locked stroke"):
        mmbvel.Estimator(VC, stroke="cam", learn_stroke=True)
    with pytest.raises(ValueError, match="learn_stroke needs"):
        mmbvel.Estimator(VC, "combined", learn_stroke=True)
    with pytest.raises(ValueError, match="LearnConfig"):
        LearnConfig(step=0.5)
    assert mmbvel.Estimator(VC).learnt_share is None


def test_track_learns_the_share_says_so_and_saves_it(tmp_path, capsys):
    from mmbvel.cli.main import main
    from mmbvel.io import read_sensor_file

    drive = tmp_path / "d"
    assert main(["simulate-drive", "--scenario", "straight", "--duration", "5", "--profile", "cam", "--turn-fraction",
                 "0.12", "--noise", "3", "-o", str(drive)]) == 0
    capsys.readouterr()
    vc = str(read_sensor_file(drive / "sensor.toml").vc)
    base = ["track", str(drive / "frames"), "--vc", vc, "--speed-unit", "m/s"]
    saved = tmp_path / "learnt.toml"
    assert main(base + ["-o", str(tmp_path / "t1"), "--save-stroke", str(saved)]) == 0
    out, err = capsys.readouterr()
    assert "stroke learnt from the frames: turn share" in out and "(in use" in out
    assert "rounded turns (a cam; mean turn score" not in err  # the learnt share answers the stroke check
    s = read_sensor_file(saved)
    assert s.stroke == "locked-cam" and abs(s.effective_turn_share - 0.12) < 0.02 and s.calibration.turn_share.sigma > 0
    assert s.vc == pytest.approx(float(vc))
    # the saved file is the set-up of the next run: its share is given, so nothing is learnt
    assert main(["track", str(drive / "frames"), "--config", str(saved), "-o", str(tmp_path / "t2")]) == 0
    assert "stroke learnt" not in capsys.readouterr().out
    # an explicit stroke turns the learning off, and then there is nothing to save: said, exit 1, no file
    status = main(base + ["--stroke", "triangle", "-o", str(tmp_path / "t3"), "--save-stroke", str(tmp_path / "n.toml")])
    out, err = capsys.readouterr()
    assert status == 1 and "--save-stroke" in err and "not written" in err and not (tmp_path / "n.toml").exists()
    assert "stroke learnt" not in out
    # an existing file is refused before tracking, without --overwrite
    assert main(base + ["-o", str(tmp_path / "t4"), "--save-stroke", str(saved)]) == 2
    assert "--overwrite" in capsys.readouterr().err and not (tmp_path / "t4" / "velocity.csv").exists()
    # estimate --sequence learns too, and says what it learnt; frames seen alone do not
    frames = sorted(str(f) for f in (drive / "frames").iterdir())[:90]
    assert main(["estimate", *frames, "--vc", vc, "--speed-unit", "m/s", "--sequence"]) == 0
    assert "stroke learnt from the frames: turn share" in capsys.readouterr().err
    assert main(["estimate", *frames[:5], "--vc", vc, "--speed-unit", "m/s"]) == 0
    assert "stroke learnt" not in capsys.readouterr().err


def test_learning_from_a_locked_cam_starts_at_its_share():
    est = mmbvel.Estimator(VC, stroke=0.08, learn_stroke=True)
    assert est._learner.at == pytest.approx(0.08) and est._learner.in_use
    assert est.stroke_model == LockedCam(0.08)


def test_a_frame_seen_alone_falls_back_to_the_cams_model(textures):
    """Single frames with rounded turns (brute force, linear turns) read closer by default than as the triangle;
    ideal frames read exactly as the triangle does (their score test does not ask for the cam)."""
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    tex = textures["polyhaven_asphalt_02"]
    T, h = 0.008, 20.0
    u_px = 0.8 * 2 * h / T
    rng = np.random.default_rng(21)
    stroke = lambda t, T_, hh: trapezoid_cam_px(t, T_, hh, 0.2)  # noqa: E731
    default, triangle = [], []
    for _ in range(4):
        f = brute_force_frame(tex, u_px=u_px, v_px=-0.03 * u_px, w=0.0, exposure=T, half_stroke_px=h, shape=(96, 128),
                              origin=tuple(rng.uniform(0, 900, 2)), n=300, stroke=stroke) + rng.normal(0, 2.0, (96, 128))
        a, b = mmbvel.Estimator(VC).estimate(f), mmbvel.Estimator(VC, stroke="triangle").estimate(f)
        assert a.valid and b.valid, (a.error, b.error)
        default.append(a.u / (0.8 * VC) - 1.0)
        triangle.append(b.u / (0.8 * VC) - 1.0)
    assert np.mean(triangle) > 0.01, triangle  # the turns read u fast under the triangle
    # measured 3.1 % against 6.2 % (12 pieces a turn in the model; 6 pieces 3.0 %): linear turns are not its half-cosine
    assert np.mean(np.abs(default)) < 0.6 * np.mean(np.abs(triangle)), (default, triangle)
    sensor = SensorConfig(vc=VC, speed_unit="m/s", scale=1000.0, noise_sigma=2.0).with_half_stroke(40.0)
    for k in range(4):
        f = render_frame(tex, sensor, MotionState(u=6.0 + 2 * k, v=0.2, origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
        assert mmbvel.Estimator(VC).estimate(f) == mmbvel.Estimator(VC, stroke="triangle").estimate(f)
    # no fallback where the stroke is given, or where the stream learns its share
    assert mmbvel.Estimator(VC, stroke="triangle")._cam_stage is None
    assert mmbvel.Estimator(VC, learn_stroke=True)._learner is not None


def test_the_lock_test_weighs_what_the_phase_search_gains():
    t = LockTest(LearnConfig(lock_every=2, lock_frames=3, lock_gain=8.0))
    assert not t.due() and t.due() and not t.due() and t.due()  # every second fitted frame
    # a phase search that gains next to nothing: the cam is locked; a test whose search failed is not counted
    assert t.add(1, 0.5, 0.5) is None and t.add(2, math.nan, 0.4) is None and t.add(3, 2.0, None) is None
    assert t.add(4, -1.0, 0.5) is None and t.add(5, 2.5, 0.5) is False and t.gains == [0.5, -1.0, 2.5]
    assert not t.due()  # the verdict stands: no more tests
    t.restart()
    for k, gain in enumerate((30.0, -2.0)):
        assert t.add(k, gain, 0.3) is None
    assert t.add(2, 25.0, 0.7) is True and t.gains == [30.0, -2.0, 25.0]


def test_a_lock_test_in_doubt_goes_on_testing():
    """A mean gain near the threshold (within lock_doubt of it) is no verdict: more tests, up to lock_max_frames,
    where the mean decides; a mean that leaves the doubt decides at once."""
    cfg = LearnConfig(lock_frames=3, lock_max_frames=5, lock_gain=8.0)  # in doubt: a mean of 5.3-12
    t = LockTest(cfg)
    for k, gain in enumerate((10.0, 0.0, 12.0)):  # mean 7.3
        assert t.add(k, gain, 0.45) is None
    assert t.add(3, 20.0, 0.55) is None  # 10.5: still in doubt
    assert t.add(4, 0.0, 0.5) is True and len(t.gains) == 5  # the fifth test: 8.4 > 8
    t.restart()
    for k, gain in enumerate((10.0, 0.0, 12.0)):
        t.add(k, gain, 0.45)
    assert t.add(3, 40.0, 0.6) is True  # 15.5: out of doubt, unlocked
    t.restart()
    for k, gain in enumerate((10.0, 0.0, 8.0)):
        t.add(k, gain, 0.45)
    assert t.add(3, -4.0, 0.5) is False  # 3.5: out of doubt, locked
    for bad, match in (({"lock_max_frames": 2}, "lock_max_frames"), ({"lock_doubt": 0.5}, "lock_doubt")):
        with pytest.raises(ValueError, match=match):
            LearnConfig(lock_frames=3, **bad)


@pytest.mark.parametrize("drift", [0.0, 0.137])
def test_a_stream_tells_a_locked_cam_from_an_unlocked_one_on_brute_force_frames(textures, drift):
    """Frames of a half-cosine cam written apart from the model and the simulator, its phase fixed at 0 (locked)
    or moving on 0.137 periods a frame: the learnt cam is tested, and an unlocked one becomes an unlocked cam that
    learns its phase's drift."""
    tex = textures["polyhaven_asphalt_02"]
    T, h, n = 0.008, 20.0, 24
    cfg = default_config()
    cfg = replace(cfg, learn=replace(cfg.learn, every=1, min_frames=8, lock_every=1, lock_frames=4))
    rng = np.random.default_rng(21)
    est = mmbvel.Estimator(VC, speed_unit="m/s", learn_stroke=True, config=cfg)
    valid = 0
    for k in range(n):
        u_px = (0.9 + 0.3 * rng.uniform()) * 2 * h / T
        frame = brute_force_frame(tex, u_px=u_px, v_px=0.02 * u_px, w=0.0, exposure=T, half_stroke_px=h,
                                  shape=(96, 128), origin=tuple(rng.uniform(0, 900, 2)), n=300,
                                  stroke=half_cosine_cam(drift * k, 0.15))
        valid += est.estimate(np.clip(np.round(frame + rng.normal(0, 2.0, frame.shape)), 0, 255).astype(np.uint8)).valid
    assert valid >= 0.7 * n, valid  # (an unlocked cam's split segments make a rival direction now and then)
    learnt = est.learnt_share
    assert learnt.in_use, learnt
    if drift:
        assert learnt.unlocked is True and isinstance(est.stroke_model, UnlockedCam) and est.phase_drift is not None
        assert est.stroke_model.turn_share == pytest.approx(learnt.turn_share, abs=3 * learnt.sigma)
    else:
        assert learnt.unlocked is False and isinstance(est.stroke_model, LockedCam) and est.phase_drift is None
        # measured: mean gains 0.3-1.5 on locked cams, 20-50 on unlocked ones
        assert max(est._lock_test.gains) < cfg.learn.lock_gain


def test_a_stream_learns_an_unlocked_cams_share_and_its_phase_drift(textures):
    frames, us = _drive(textures["polyhaven_asphalt_02"], 0.12, 300, seed=5, drift=0.137)
    est, learnt = _errors(frames, us, learn_stroke=True, min_valid=0.95)
    cfg = default_config()
    _, as_locked = _errors(frames, us, learn_stroke=True, config=replace(cfg, learn=replace(cfg.learn, unlock=False)),
                           min_valid=0.95)
    _, known = _errors(frames, us, stroke=UnlockedCam(0.12), min_valid=0.95)
    share = est.learnt_share
    assert share.unlocked is True and share.in_use and isinstance(est.stroke_model, UnlockedCam)
    # measured: 0.128 +- 0.008 (a 0.1 cam on two 20 s drives read 0.118 and 0.114 if locked, 0.15 read 0.151)
    assert abs(share.turn_share - 0.12) < 0.02 and share.sigma < 0.015, share
    assert est.phase_drift.learnt and abs(abs(est.phase_drift.delta) - 0.137) < 0.003
    last = slice(200, None)  # (the share is learnt by frame 180 or so)
    # measured 0.35 % learnt, 0.52 % learnt as the locked cam that reads it best (unlock=False), 0.33 % known
    err = {k: np.nanmean(np.abs(e[last])) for k, e in (("learnt", learnt), ("as_locked", as_locked), ("known", known))}
    assert err["learnt"] < 0.75 * err["as_locked"] and err["learnt"] < err["known"] + 0.0007, err


def test_track_learns_an_unlocked_cam_says_so_and_saves_it(tmp_path, capsys):
    from mmbvel.cli.main import main
    from mmbvel.io import read_sensor_file

    drive = tmp_path / "d"
    assert main(["simulate-drive", "--scenario", "straight", "--duration", "5", "--profile", "cam", "--turn-fraction",
                 "0.12", "--phase-drift", "0.137", "--noise", "3", "-o", str(drive)]) == 0
    capsys.readouterr()
    vc = str(read_sensor_file(drive / "sensor.toml").vc)
    saved = tmp_path / "learnt.toml"
    assert main(["track", str(drive / "frames"), "--vc", vc, "--speed-unit", "m/s", "-o", str(tmp_path / "t"),
                 "--save-stroke", str(saved)]) == 0
    out, err = capsys.readouterr()
    assert "the stroke is not locked to the exposure" in out and "stroke phase: drifts 0.13" in out, out
    s = read_sensor_file(saved)
    assert s.stroke == "cam" and abs(s.effective_turn_share - 0.12) < 0.04 and s.calibration.turn_share.sigma > 0
    assert "an unlocked cam of turn share" in err


def test_an_unlocked_cams_share_falling_to_the_triangle_brings_the_lock_test_back():
    from mmbvel.estimator import TRIANGLE

    est = mmbvel.Estimator(VC, stroke=0.1, learn_stroke=True)
    est._go_unlocked()  # as after a verdict of "unlocked"
    assert est.stroke_model == UnlockedCam(0.1) and est.learnt_share.unlocked is True
    # the drift is learnt afresh, from the unlocked cam's own picks
    assert est.phase_drift is not None and len(est.phase_drift.picks) == 0
    est._use_learnt(0.0)
    assert est.stroke_model == TRIANGLE and est.phase_drift is None and est.learnt_share.unlocked is None
    est._use_learnt(0.12)  # a share learnt later is a locked cam's until tested again
    assert est.stroke_model == LockedCam(0.12) and est._lock_test.due() is False and est._lock_test.verdict is None
