"""mmbvel design: the JSON contract, predictions that track the estimator's measured error, recommendations, errors."""

import json
import math

import numpy as np
import pytest

from mmbvel import Estimator
from mmbvel.cli.main import main
from mmbvel.design import SensorDesign, predict, search_vc
from mmbvel.sim import MotionState, load_texture, render_frame

SMALL = ["--texture", "polyhaven_asphalt_02", "--size", "96x128", "--vc", "25", "--half-stroke", "20",
         "--noise", "2", "--frames", "3"]


def _json_lines(capsys):
    out = capsys.readouterr().out
    return [json.loads(line) for line in out.splitlines() if line.strip()]


def _measured_rms(design, texture, u, frames, seed):
    """The default estimator's RMS error of u and v on frames rendered independently of design.predict."""
    tex = load_texture(texture)
    rng = np.random.default_rng(seed)
    est = Estimator(design.vc)
    eu, ev = [], []
    for _ in range(frames):
        origin = tuple(rng.uniform(0, 1024, size=2))
        frame = render_frame(tex, design.sensor(), MotionState(u=u, origin=origin), rng=rng)
        est.reset()
        r = est.estimate(frame)
        assert r.valid
        eu.append(r.u - u)
        ev.append(r.v)
    return math.sqrt(np.mean(np.square(eu))), math.sqrt(np.mean(np.square(ev)))


def test_json_one_object_per_speed_with_the_contract_keys(capsys):
    assert main(["design", *SMALL, "--u", "20", "40", "--json"]) == 0
    rows = _json_lines(capsys)
    assert [r["u"] for r in rows] == [20.0, 40.0]
    for r in rows:
        assert {"u", "sigma_u", "sigma_v", "crb_u", "crb_v", "valid_share", "sigma_slip"} <= set(r)
        assert 0 < r["sigma_u"] < 0.05 * r["u"] and 0 < r["sigma_v"] < 1.0
        assert r["speed_unit"] == "km/h"


def test_sigmas_come_out_in_the_unit_of_vc(capsys):
    assert main(["design", *SMALL, "--u", "40", "--json"]) == 0
    kmh = _json_lines(capsys)[0]
    args = [a if a != "25" else str(25 / 3.6) for a in SMALL]
    assert main(["design", *args, "--speed-unit", "m/s", "--u", str(40 / 3.6), "--json"]) == 0
    ms = _json_lines(capsys)[0]
    assert ms["speed_unit"] == "m/s"
    # the same frames (same pixels, same seed): the sigmas differ by the unit alone
    assert ms["sigma_u"] * 3.6 == pytest.approx(kmh["sigma_u"], rel=0.02)
    assert ms["sigma_v"] * 3.6 == pytest.approx(kmh["sigma_v"], rel=0.02)


def test_prediction_tracks_the_rms_error_on_independent_frames():
    design = SensorDesign(vc=25.0, half_stroke=40.0, noise_sigma=2.0)
    speeds = [20.0, 60.0]
    p = predict(design, "polyhaven_asphalt_floor", speeds, frames=12, seed=0)
    for pt in p.points:
        rms_u, rms_v = _measured_rms(design, "polyhaven_asphalt_floor", pt.u, 32, seed=777)
        assert 1 / 1.5 < pt.sigma_u / rms_u < 1.5, (pt.u, pt.sigma_u, rms_u)
        assert 1 / 1.5 < pt.sigma_v / rms_v < 1.5, (pt.u, pt.sigma_v, rms_v)
        # the bound: below the estimator's error, but not far (the fit is nearly efficient)
        assert 0.5 * rms_u < pt.crb_u < 1.2 * rms_u
        assert pt.valid_share == 1.0


def test_the_bound_lies_below_the_predicted_sigma():
    p = predict(SensorDesign(shape=(96, 128), half_stroke=20.0), "skimage_gravel", [15.0, 45.0], frames=6, seed=3)
    for pt in p.points:
        assert pt.crb_u <= 1.1 * pt.sigma_u and pt.crb_v <= 1.1 * pt.sigma_v
        assert math.isfinite(pt.crb_slip) and pt.crb_slip > 0


def test_vc_search_moves_toward_eq22_for_one_speed():
    design = SensorDesign(vc=25.0, half_stroke=20.0, shape=(96, 128))
    s = search_vc(design, "polyhaven_asphalt_02", [60.0], frames=2, seed=0)
    # eq. 22: vc = u is best for one speed; the design's 25 km/h is far below it
    assert abs(math.log(s.best / 60.0)) < abs(math.log(25.0 / 60.0))
    assert s.best_worst < s.worst_at(25.0)


def test_recommend_prints_a_schedule_that_follows_u(capsys):
    assert main(["design", *SMALL, "--u", "10", "60", "--recommend"]) == 0
    out = capsys.readouterr().out
    assert "voice coil" in out and "stroke speed: vc" in out and "half-stroke" in out
    rows = [line.split() for line in out.splitlines() if line.startswith("          ") and len(line.split()) == 3]
    vcs = [float(r[1]) for r in rows]
    assert len(vcs) == 2 and vcs[1] > vcs[0]


@pytest.mark.parametrize("extra, message", [
    (["--texture", "no_such_road"], "no bundled texture"),
    (["--size", "wide"], "--size must be HxW"),
    (["--half-stroke", "60"], "too large for a frame of 96 rows"),
    (["--target-u", "0.3"], "--target-u needs --recommend"),
    (["--frames", "1"], "--frames must be"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, extra, message):
    args = list(SMALL)
    for flag, value in zip(extra[::2], extra[1::2]):
        if flag in args:
            args[args.index(flag) + 1] = value
        else:
            args += [flag, value]
    assert main(["design", *args, "--u", "20"]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_non_positive_vc_is_refused(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["design", "--vc", "0", "--u", "20"])
    assert exc.value.code == 2
    assert "--vc must be a positive number" in capsys.readouterr().err


def test_plot_writes_a_png(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "design.png"
    assert main(["design", *SMALL, "--frames", "2", "--u", "30", "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_design_from_exposure_matches_the_half_stroke():
    d = SensorDesign.from_exposure(0.01152, vc=25.0, scale=1000.0)
    assert d.half_stroke == pytest.approx(40.0, rel=1e-3)
    assert d.exposure == pytest.approx(0.01152)
    with pytest.raises(ValueError, match="longer than a frame period"):
        SensorDesign(vc=1.0, speed_unit="m/s", half_stroke=40.0, fps=30.0)
