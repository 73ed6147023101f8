"""An unlocked cam: the half-stroke's ripple on a split segment, and a stream's learning of the phase's drift."""

from dataclasses import replace

import numpy as np
import pytest

import mmbvel
from mmbvel.estimator import PhaseConfig, default_config
from mmbvel.estimator._cam import canonical_phase
from mmbvel.estimator._phase import PhaseDrift, fit_phase_drift, fold_phase

from brute_force import brute_force_frame, half_cosine_cam


def test_an_unlocked_cams_half_stroke_is_found_on_brute_force_frames(textures):
    """An exposure that starts mid-segment (phase 0.25) splits that segment in two, and the likelihood ripples
    in H: the phase search's start, 40 % steps apart, stops on a side peak. The scan along the fitted V's ray
    finds the sensor's H; shown on frames of the brute-force renderer (a cam written apart from the model)."""
    tex = textures["polyhaven_asphalt_02"]
    rng = np.random.default_rng(4)
    vc_px = 2 * 40.0 / 0.01  # a half-stroke of 40 px at T = 0.01 s
    d = default_config()
    configs = {"scan": d, "none": replace(d, cam=replace(d.cam, h_scan=0.0, phase_polish=0.0))}
    h_err = {k: [] for k in configs}
    u_err = {k: [] for k in configs}
    for _ in range(5):
        u, v = rng.uniform(0.8, 2.0) * vc_px, rng.uniform(-0.05, 0.05) * vc_px
        frame = brute_force_frame(tex, u_px=u, v_px=v, w=0.0, exposure=0.01, half_stroke_px=40.0, shape=(192, 256),
                                  origin=(rng.uniform(0, 1000), rng.uniform(0, 1000)), n=800,
                                  stroke=half_cosine_cam(0.25, 0.15))
        frame = np.clip(np.round(frame + 3.0 * rng.standard_normal(frame.shape)), 0, 255).astype(np.uint8)
        for name, cfg in configs.items():
            est = mmbvel.Estimator(25.0, stroke="cam", turn_share=0.15, config=cfg)
            r = est.estimate(frame)
            assert r.valid, r.error
            h_err[name].append(abs(est.stream.half_stroke / 40.0 - 1.0))
            u_err[name].append(abs(r.u / (25.0 * u / vc_px) - 1.0))
    assert np.median(h_err["scan"]) < 0.02 < 0.08 < np.median(h_err["none"])
    assert np.mean(u_err["scan"]) < np.mean(u_err["none"])


def test_the_drift_is_fitted_through_the_fold_and_past_wrong_picks():
    """Canonical picks of phi_0 + delta k with a pick's scatter and a few wrong ones: the drift's prediction
    follows the truth (and (0.5 - phi_0, -delta), which folds the same, is the same drift)."""
    rng = np.random.default_rng(7)
    k = np.arange(30)
    for phi0, delta in ((0.3, 0.137), (0.2, -0.137), (0.9, 0.31)):
        picks = fold_phase(phi0 + delta * k) + rng.normal(0.0, 0.04, k.size)
        picks[[3, 11, 20]] = rng.uniform(0.25, 0.75, 3)  # wrong picks
        picks = np.clip(picks, 0.25, 0.75)
        p0, d, inliers, rms = fit_phase_drift(k, picks)
        truth = fold_phase(phi0 + delta * np.arange(30, 60))
        assert np.max(np.abs(fold_phase(p0 + d * np.arange(30, 60)) - truth)) < 0.05
        assert inliers.sum() >= 25 and rms < 0.06


def test_a_streams_drift_is_learnt_checked_and_learnt_again_when_the_cam_changes():
    """PhaseDrift: learnt after min_frames picks and kept by checks that agree; a frame dropped from the stream
    (the phase a step further on) is followed by the checks, and a cam whose rate changed makes them miss, the
    learning starting afresh to learn the new drift."""
    cfg = PhaseConfig()
    rng = np.random.default_rng(3)
    drift = PhaseDrift(cfg)
    phase = lambda k: 0.41 + 0.137 * k  # noqa: E731
    for k in range(1, cfg.min_frames + 1):
        assert drift.predict(k) is None and drift.check_due(k) == "search"
        drift.add(k, phase(k) + rng.normal(0.0, 0.03))
    assert drift.learnt and abs(drift.delta - 0.137) < 0.003
    for k in range(cfg.min_frames + 1, 200):
        if drift.check_due(k):
            drift.add(k, phase(k) + rng.normal(0.0, 0.03))
        assert drift.learnt
        assert abs(drift.predict(k) - canonical_phase(phase(k))) < 0.03
    # the camera dropped a frame: every phase from here is 0.137 further on, and the checks take the
    # prediction there
    for k in range(200, 300):
        if drift.check_due(k):
            drift.add(k, phase(k + 1) + rng.normal(0.0, 0.03))
    assert drift.learnt and abs(drift.predict(300) - canonical_phase(phase(301))) < 0.03
    # a cam that now runs at another rate: the checks miss, the learning starts afresh and learns it
    restarted = False
    for k in range(300, 500):
        if drift.check_due(k):
            drift.add(k, 0.3 * k + rng.normal(0.0, 0.03))
        restarted |= not drift.learnt
    assert restarted and drift.learnt and abs(drift.predict(500) - canonical_phase(150.0)) < 0.03
    with pytest.raises(ValueError, match="PhaseConfig"):
        PhaseConfig(lost=0.3)
    with pytest.raises(ValueError, match="check_step"):
        PhaseConfig(check_step=0.0)


def test_a_calibrated_cams_stream_learns_its_phase_and_skips_the_search(textures):
    """stroke='cam' with a known turn share: the first frames search their phase; then the stream knows the
    drift, and most frames are fitted from the last frame's V at the predicted phase (n_points (0, 0)), reading
    u within their sigmas. Without a share nothing is tracked (the triangle competes on every frame)."""
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    tex = textures["polyhaven_asphalt_02"]
    rng = np.random.default_rng(12)
    stream = mmbvel.Estimator(25.0, stroke="cam", turn_share=0.12)
    n_learn = stream.config.phase.min_frames
    tracked, errors, frames = [], [], []
    for j in range(n_learn + 16):
        # the stroke not locked to the frames: its phase drifts by 0.07 periods a frame
        sensor = SensorConfig(vc=25.0, noise_sigma=3.0, profile="cam", turn_fraction=0.12,
                              phase=(0.2 + 0.07 * j) % 1.0).with_half_stroke(38.0)
        u = 55.0 + 0.1 * j
        frame = render_frame(tex, sensor, MotionState(u=u, v=-1.5, origin=(41.0 * j, 3.0 * j)), rng=rng)
        frames.append(frame)
        r = stream.estimate(frame)
        assert r.valid, r.error
        tracked.append(r.n_points == (0, 0))
        assert abs(r.u - u) < 3 * r.sigma_u and abs(r.v + 1.5) < 3 * r.sigma_v
        errors.append(abs(r.u / u - 1.0))
    drift = stream.phase_drift
    assert drift.learnt and abs(drift.delta - 0.07) < 0.003
    assert not any(tracked[:n_learn]) and sum(tracked[n_learn:]) >= 10
    # (frames are counted from 1: the last is frame len(frames); one frame's pick scatters by about 0.05)
    assert abs(drift.predict(len(frames)) - canonical_phase(0.2 + 0.07 * (len(frames) - 1))) < 0.06
    assert np.mean(errors[n_learn:]) < 0.006
    unknown = mmbvel.Estimator(25.0, stroke="cam")
    assert unknown.phase_drift is None
    assert not any(unknown.estimate(f).n_points == (0, 0) for f in frames[:4])


def test_a_learnt_drift_is_checked_about_its_prediction_and_searched_when_the_phase_jumps(textures, monkeypatch):
    """Once the drift is learnt, full-path frames check the phase about the prediction (three phases and the
    parabola's vertex, on the frame's own fit) and search the whole period on every check_every-th; the
    prediction stays near the truth. A frame dropped from the stream moves the phase 0.07 on, and the
    prediction follows."""
    from mmbvel.estimator._fit import SpectralFit
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    tex = textures["polyhaven_asphalt_02"]
    rng = np.random.default_rng(21)
    stream = mmbvel.Estimator(25.0, stroke="cam", turn_share=0.12)
    local = []
    original = SpectralFit.local_phase

    def spy(self, samples, uvh, phase):
        pick = original(self, samples, uvh, phase)
        local.append(pick)
        return pick

    monkeypatch.setattr(SpectralFit, "local_phase", spy)
    n_learn = stream.config.phase.min_frames
    misses = []
    drop = n_learn + 56  # from this frame on the phase is one frame further on

    def true_phase(j):
        return (0.2 + 0.07 * (j + (j >= drop))) % 1.0

    for j in range(n_learn + 96):
        sensor = SensorConfig(vc=25.0, noise_sigma=3.0, profile="cam", turn_fraction=0.12,
                              phase=true_phase(j)).with_half_stroke(38.0)
        u = 55.0 + 0.1 * j
        frame = render_frame(tex, sensor, MotionState(u=u, v=-1.5, origin=(41.0 * j, 3.0 * j)), rng=rng)
        r = stream.estimate(frame)
        assert r.valid, r.error
        drift = stream.phase_drift
        if drift.learnt and j + 1 < len(range(n_learn + 96)) and not drop - 1 <= j < drop + 24:
            misses.append(abs(drift.predict(j + 2) - canonical_phase(true_phase(j + 1))))
        if j == drop - 1:
            checks_before = len(local)
            found_before = [p for p in local if p is not None]
    assert drift.learnt and abs(drift.delta - 0.07) < 0.003
    # the local checks ran (on most full-path frames after the learning), some found the phase within a step
    # of the prediction (the others searched: one pick scatters by about 0.05, a step is 1/32), and the
    # prediction held to the truth (on this stream's frames 0.014 from it in the median and 0.038 at most;
    # with every check a search of the whole period, 0.028 and 0.047)
    assert checks_before >= 3 and len(found_before) >= 1, local
    assert np.median(misses) < 0.025 and max(misses) < 0.06, (np.median(misses), max(misses))
    # the jump: the checks (a local one whose best lies a step away searches) took the prediction there
    assert abs(drift.predict(n_learn + 97) - canonical_phase(true_phase(n_learn + 96))) < 0.05


def test_track_and_estimate_say_the_drift_they_learnt(tmp_path, capsys):
    """The whole set-up of a calibrated unlocked cam: simulate-drive's sensor file (stroke "cam" with its share),
    then track says how the phase drifts; estimate --sequence too, and frames seen alone say nothing of it."""
    import re

    from mmbvel.cli.main import main
    from mmbvel.io import read_sensor_file

    drive = tmp_path / "d"
    assert main(["simulate-drive", "--scenario", "straight", "--duration", "2.5", "--profile", "cam", "--turn-fraction",
                 "0.12", "--phase-drift", "0.137", "--noise", "3", "-o", str(drive)]) == 0
    capsys.readouterr()
    assert main(["track", str(drive / "frames"), "--config", str(drive / "sensor.toml"), "-o", str(tmp_path / "t")]) == 0
    out = capsys.readouterr().out
    found = re.search(r"stroke phase: drifts ([0-9.]+) periods a frame", out)
    assert found and abs(float(found.group(1)) - 0.137) < 0.003, out
    frames = sorted(str(f) for f in (drive / "frames").iterdir())[:40]
    options = ["--vc", str(read_sensor_file(drive / "sensor.toml").vc), "--speed-unit", "m/s", "--stroke", "cam:0.12"]
    assert main(["estimate", *frames, *options, "--sequence"]) == 0
    assert "stroke phase: drifts 0.13" in capsys.readouterr().err
    assert main(["estimate", *frames[:3], *options]) == 0
    assert "stroke phase" not in capsys.readouterr().err
