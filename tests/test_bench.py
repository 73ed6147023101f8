"""The benchmarks run end to end on tiny samples (no timing asserts: CI machines are noisy)."""

import json

import numpy as np
import pytest

from mmbvel.bench.accuracy import check_targets, format_report, make_cases, run_accuracy, summarize
from mmbvel.bench.speed import format_speed, make_frames, run_speed, time_interleaved
from mmbvel.cli.main import main
from mmbvel.estimator import METHODS, Estimator
from mmbvel.estimator._fft import available_backends, make_rfft2
from mmbvel.tracking import estimator_process_available


def test_accuracy_benchmark_small_sample():
    """Two textures, three speeds: every method runs, the report has both tables and the targets."""
    cases = make_cases(textures=["skimage_gravel", "procedural"], n_speeds=3, seed=1)
    assert len(cases) == 6 and all(3 <= c.u <= 100 for c in cases)
    records = run_accuracy(cases, frames_per_case=2)
    per_method, per_band = summarize(records)
    assert {k[1] for k in per_method if len(k) == 2} == set(METHODS)
    assert per_method[("ideal", "ridge")]["valid"] == 1.0
    assert per_method[("ideal", "ridge")]["eu_pct"] < 3.0
    text = format_report(records)
    assert "Table II" in text and "Table IV" in text and "Targets" in text
    assert all(isinstance(ok, bool) for _, _, ok in check_targets(per_method))
    # the sigmas' table: coverage at 1, 2 and 3 sigma grows, and the median |e| / sigma is there
    assert "Sigmas: share of valid frames" in text
    s = per_method[("ideal", "spectral-fit")]
    assert 0 <= s["cover1_u"] <= s["cover_u"] <= s["cover3_u"] <= 1 and s["ratio_u"] > 0
    assert 0 <= s["cover1_v"] <= s["cover_v"] <= s["cover3_v"] <= 1 and s["ratio_v"] > 0


@pytest.mark.parametrize("scenario", ["mechanism", "markings", "crawl", "roll"])
def test_accuracy_scenarios_run(scenario):
    """Each scenario renders and scores; markings put a feature in view, crawl includes standstill."""
    cases = make_cases(scenario=scenario, textures=["skimage_gravel"], n_speeds=2, seed=3)
    assert all(c.scenario == scenario for c in cases)
    if scenario == "crawl":
        assert cases[0].u == 0.0 and all(c.u <= 3.0 for c in cases)
    if scenario == "markings":
        assert all(c.feature for c in cases)
    records = run_accuracy(cases, methods=("ridge",), frames_per_case=1)
    per_method, _ = summarize(records)
    assert (scenario, "ridge") in per_method


def test_speed_benchmark_structure():
    """The speed report names both references, every method with ratios, memory and the size sweep."""
    rep = run_speed(methods=("combined", "ridge"), repeats=12, stream_frames=20, sizes=((128, 96), (256, 192)), size_repeats=4)
    assert set(rep["references"]) == {"phaseCorrelate (frame pair)", "rfft2 (one frame)"}
    for m in ("combined", "ridge"):
        s = rep["methods"][m]
        assert s["median_ms"] > 0 and s["x_phaseCorrelate"] > 0 and s["fps"] > 0
    assert len(rep["memory"]["rss_samples_mb"]) == 10
    assert [r["size"] for r in rep["sizes"]] == ["128x96", "256x192"]
    json.dumps(rep)
    assert "phaseCorrelate" in format_speed(rep)


def test_speed_report_checks_the_targets_and_times_independent_frames():
    """With the default method, the report times it on a stream and on unrelated frames, and states the targets."""
    from mmbvel.bench.speed import check_speed

    rep = run_speed(methods=("combined", "spectral-fit"), repeats=10, stream_frames=20, sizes=((256, 192), (512, 384)),
                    size_repeats=3)
    assert "spectral-fit (independent frames)" in rep["methods"]
    checks = check_speed(rep)
    assert [t.split(" ")[0] for t, _ in checks] == ["combined", "spectral-fit", "spectral-fit", "drive:", "drive:",
                                                    "drive:", "drive:", "memory", "cost", "track's", "tracking",
                                                    "tracking"]
    # a rendered drive's frames too: the stream, a frame with no history, the one-shot call, combined
    drive = rep["drive"]
    names = drive["keys"]
    assert set(names) == {"stream", "alone", "one-shot", "combined"} and drive["frames"] == 48
    for key, name in names.items():
        st = drive["methods"][name]
        assert st["mean_ms"] > 0 and st["x_phaseCorrelate"] == pytest.approx(
            st["mean_ms"] / drive["references"]["phaseCorrelate (frame pair)"]["mean_ms"])
    one = drive["methods"][names["one-shot"]]
    assert checks[5][1] == (one["x_no_history"] <= 1.15) and "a rendered drive (48 frames" in format_speed(rep)
    # track's loop against the bare estimator on the same frames, in the same run
    track = rep["track"]
    assert track["frames"] == 150 and len(track["pair_ratios"]) == 7 and track["bare"] > 0 and track["track"] > 0
    assert 0 < track["ratio"] == pytest.approx(np.median(track["pair_ratios"])) and track["main_ms"] > 0
    assert len(track["one_process_ratios"]) == 7 and track["one_process_ratio"] > 0
    assert track["parallel"] == estimator_process_available() and (track["start_s"] is not None) == track["parallel"]
    assert checks[9][1] == (track["ratio"] >= 0.85) and "of the bare estimator's rate" in format_speed(rep)
    # track's loop with a ROS 2 bag and a CAN log beside it, against the bare loop, in the same run
    outs = rep["outputs"]
    assert outs["frames"] == 150 and outs["bare"] > 0 and len(outs["pair_ratios"]) == 7
    assert 0 < outs["ratio"] == pytest.approx(np.median(outs["pair_ratios"]))
    assert "with a ROS 2 bag and a CAN log written" in format_speed(rep)
    # and with --serve and a viewer reading its event stream
    serve = rep["serve"]
    assert serve["frames"] == 150 and len(serve["pair_ratios"]) == 7 and serve["with --serve and a viewer"] > 0
    assert "with --serve" in checks[-1][0] and checks[-1][1] == (serve["ratio"] >= 0.95)
    assert "with --serve and a viewer reading its events" in format_speed(rep)
    # each verdict is the comparison its text states
    s = rep["methods"]["spectral-fit"]
    assert checks[1][1] == (s["median_ms"] <= 2.0) and checks[2][1] == (s["x_phaseCorrelate"] <= 4.0)
    text = format_speed(rep)
    assert "Targets" in text and ("[PASS]" in text or "[FAIL]" in text)


def test_time_interleaved_counts_calls():
    """Every function is called at least `repeats` times and the times are positive."""
    calls = {"a": 0, "b": 0}

    def fa(i):
        calls["a"] += 1

    def fb(i):
        calls["b"] += 1

    t = time_interleaved({"a": fa, "b": fb}, [0, 1, 2], repeats=30, block=7, warmup=2)
    assert t["a"].shape == (30,) and t["b"].shape == (30,)
    assert calls["a"] >= 32 and calls["b"] >= 32 and np.all(t["a"] >= 0)


def test_speed_frames_cycle_without_jumps():
    """The timing drive changes speed gently, so the constrained methods keep their constraint."""
    frames = make_frames(3)
    est = Estimator(25.0, "combined")
    us = [est.estimate(f).u for f in frames + frames]
    assert np.all(np.abs(np.diff(us)) < 2.0)


@pytest.mark.parametrize("backend", available_backends())
def test_fft_backends_agree(backend):
    """Every available FFT backend gives the scipy result, and an unknown one is a clear ValueError."""
    x = np.random.default_rng(2).standard_normal((48, 64)).astype(np.float32)
    ref = np.fft.rfft2(x)
    got = make_rfft2(x.shape, backend)(x.copy())
    np.testing.assert_allclose(got, ref, rtol=1e-3, atol=1e-3)
    with pytest.raises(ValueError, match="unknown FFT backend"):
        make_rfft2(x.shape, "fftw3000")


@pytest.mark.parametrize("backend", available_backends())
@pytest.mark.parametrize("shape", [(48, 64), (47, 64), (48, 63), (33, 41)])
def test_power_spectra_of_every_backend_agree(backend, shape):
    """|rfft2|^2 into the estimator's buffer, for even and odd sides (opencv: unpacked from cv2.dft's CCS layout)."""
    from mmbvel.estimator._fft import make_power2

    x = np.random.default_rng(3).standard_normal(shape).astype(np.float32) * 40
    ref = np.abs(np.fft.rfft2(x.astype(np.float64))) ** 2
    out = np.full((shape[0], shape[1] // 2 + 1), np.nan, np.float32)
    got = make_power2(shape, backend)(x.copy(), out)
    assert got is out
    np.testing.assert_allclose(got, ref, rtol=1e-4, atol=1e-5 * ref.max())


def test_bench_cli_rejects_bad_arguments(capsys):
    """Unknown texture names and too few repeats are usage errors (exit 2)."""
    assert main(["bench", "accuracy", "--textures", "moon_dust"]) == 2
    assert main(["bench", "speed", "--repeats", "3"]) == 2
    err = capsys.readouterr().err
    assert "moon_dust" in err and "--repeats" in err


def test_accuracy_benchmark_with_the_cam_stroke_model(capsys):
    """--stroke cam: spectral-fit fits the turn and phase on mechanism frames and reads them closer than the triangle."""
    cases = make_cases(scenario="mechanism", textures=["polyhaven_asphalt_02"], n_speeds=4, seed=5)
    err = {}
    for stroke in ("triangle", "cam"):
        per_method, _ = summarize(run_accuracy(cases, methods=("spectral-fit",), frames_per_case=1, stroke=stroke))
        s = per_method[("mechanism", "spectral-fit")]
        assert s["valid"] >= 0.75
        err[stroke] = s["eu_pct"]
    assert err["cam"] < err["triangle"]
    assert main(["bench", "accuracy", "--scenario", "mechanism", "--textures", "skimage_gravel", "--speeds", "2",
                 "--frames", "1", "--methods", "spectral-fit", "--stroke", "cam"]) == 0
    out = capsys.readouterr().out
    assert "stroke model cam" in out
    # the cam's turn share known (calibrated): closer still
    per_method, _ = summarize(run_accuracy(cases, methods=("spectral-fit",), frames_per_case=1, stroke="cam",
                                           calibrated_turn=True))
    assert per_method[("mechanism", "spectral-fit")]["eu_pct"] < err["triangle"]
    assert main(["bench", "accuracy", "--calibrated-turn"]) == 2  # needs --stroke cam
    assert "--calibrated-turn needs --stroke cam" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["bench", "accuracy", "--stroke", "oval"])
    assert exc.value.code == 2 and "--stroke must be" in capsys.readouterr().err


def test_turn_benchmark_pairs_the_turns_and_regresses_u_on_the_bend():
    """Each case renders at +w and -w; the summary pairs them and regresses u's error on w u T / (4 vc): frames that
    lean by 0.9 of it fail the target, frames that do not lean pass; a real (tiny) run gives a finite slope."""
    from mmbvel.bench.turn import format_turn, make_turn_cases, run_turn, summarize_turn

    cases = make_turn_cases(3, seed=5)
    assert len(cases) == 3 and all(5.0 <= c.u <= 60.0 and 0 < c.lateral_accel <= 15.0 for c in cases)
    records = run_turn(cases, frames_per_case=1)
    assert len(records) == 6 and sorted(r["sign"] for r in records) == [-1.0, -1.0, -1.0, 1.0, 1.0, 1.0]
    summary = summarize_turn(records)
    assert summary["pairs"] == sum(1 for c in cases if all(r["valid"] for r in records if r["seed"] == c.seed))
    assert np.isfinite(summary["slope_G"][0]) and summary["eu_pct"] < 3.0
    assert "target |slope| <= 0.2" in format_turn(summary)

    rng = np.random.default_rng(3)
    synthetic = []
    for i in range(200):
        G = rng.uniform(0.0005, 0.01)
        for sign in (1.0, -1.0):
            synthetic.append({"seed": i, "frame": 0, "valid": True, "u_true": 20.0, "v_true": 0.0, "G": sign * G,
                              "lever": 0.0, "lateral_accel": 5.0 * sign, "v": 0.0, "sign": sign})
    for lean, passed in ((0.9, False), (0.0, True)):
        for r in synthetic:
            r["u"] = 20.0 * (1.0 + lean * r["G"] + rng.normal(0.0, 0.001))
        s = summarize_turn(synthetic)
        assert s["slope_G"][0] == pytest.approx(lean, abs=0.05) and s["passed"] is passed and s["resolved"]


def test_the_accuracy_report_counts_the_frames_valid_but_wrong():
    """A frame is wrong past 5 % of u, or 1 km/h below 20 km/h; the share is of all frames, and the table shows it."""
    from mmbvel.bench.accuracy import is_wrong

    assert is_wrong(10.0 + 1.01, 10.0) and not is_wrong(10.0 + 0.99, 10.0)
    assert is_wrong(60.0 * 1.051, 60.0) and not is_wrong(60.0 * 1.049, 60.0)
    row = dict(scenario="ideal", method="ridge", u_true=50.0, v_true=0.0, sigma_u=1.0, sigma_v=1.0, v=0.0)
    records = [dict(row, valid=True, u=50.5), dict(row, valid=True, u=56.0),
               dict(row, valid=False, u=None, v=None, sigma_u=None, sigma_v=None), dict(row, valid=True, u=49.0)]
    per_method, _ = summarize(records)
    assert per_method[("ideal", "ridge")]["wrong"] == pytest.approx(0.25)
    assert "wrong%" in format_report(records)


def test_the_learning_benchmark_tracks_a_cam_both_ways_and_judges_the_targets(capsys):
    """One short drive of an unlocked cam, tracked with the share learnt and with the true stroke; then the table's
    verdicts on made-up figures either side of each target."""
    from mmbvel.bench.learn import LearnCase, format_learn, run_case

    r = run_case(LearnCase("unlocked", 0.12, 0.137, "straight", seed=3), duration=12.0)
    # the stream finds the cam unlocked and learns its drift; the true stroke reads u as well or a little better
    assert r["unlocked"] is True and abs(r["drift"] - 0.137) < 0.003 and r["in_use_10s"]
    assert abs(r["share_10s"] - 0.12) < 0.03 and r["valid_last_half"] > 0.9
    assert r["u_pct_true_stroke"] < 0.6 and r["u_pct"] < 2.0 * r["u_pct_true_stroke"] + 0.1
    assert r["cpu_ms"] > 0 and r["cpu_ms_true_stroke"] > 0
    good = dict(r, share_10s=0.125, u_pct=0.15, cost_pct=10.0)
    assert "verdict: PASS" in format_learn([good])
    for bad in (dict(good, share_10s=0.135), dict(good, in_use_10s=False), dict(good, u_pct=0.25),
                dict(good, cost_pct=30.0)):
        assert "verdict: FAIL" in format_learn([bad])
    assert main(["bench", "learn", "--duration", "5"]) == 2
    assert "at least 12 s" in capsys.readouterr().err
    # a case's drives make one row of their means and range; the targets count drives
    second = dict(good, case=dict(good["case"], seed=1003), share_10s=0.135, u_pct=0.25)
    text = format_learn([good, second])
    assert text.count("unlocked ") == 1 and "2 drives: err +0.005 .. +0.015" in text
    assert "1 of 2 drives" in text and "verdict: FAIL" in text
    assert main(["bench", "learn", "--seeds", "0"]) == 2
    assert "--seeds must be at least 1" in capsys.readouterr().err
