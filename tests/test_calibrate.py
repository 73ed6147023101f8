"""The cam's turn share from frames at a known speed (mmbvel calibrate-stroke)."""

import json

import numpy as np
import pytest

from mmbvel.cli.main import main
from mmbvel.estimator import calibrate_turn_share


def _cam_frames(textures, n, turn, u=50.0, seed=4):
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        sensor = SensorConfig(vc=25.0, noise_sigma=3.0, profile="cam", turn_fraction=turn,
                              phase=float(rng.uniform(0, 1))).with_half_stroke(40.0)
        out.append(render_frame(textures["polyhaven_asphalt_02"], sensor,
                                MotionState(u=u, v=float(rng.uniform(-3, 3)), origin=tuple(rng.uniform(0, 900, 2))),
                                rng=rng))
    return out


@pytest.fixture(scope="module")
def cam_frames(textures):
    return _cam_frames(textures, 12, 0.12)


def test_the_turn_share_is_where_the_error_of_u_crosses_zero(cam_frames):
    cal = calibrate_turn_share(cam_frames, 25.0, 50.0, shares=(0.0, 0.1, 0.2))
    assert cal.error is None
    assert abs(cal.turn_share - 0.12) < 0.03 and 0 < cal.sigma < 0.03, cal
    # too small a share reads u fast, too large a one slow
    assert cal.bias[0] > 0 > cal.bias[-1]
    assert cal.valid == (12, 12, 12) and cal.n_frames == 12


def test_no_crossing_says_which_way(cam_frames):
    cal = calibrate_turn_share(cam_frames, 25.0, 50.0, shares=(0.0, 0.03))
    assert cal.turn_share is None and cal.sigma is None
    assert "above" in cal.error


@pytest.mark.parametrize("kw, msg", [
    ({"frames": 5}, "at least 10 frames"),
    ({"u": 2.0}, "exceed 0.1 vc"),
    ({"shares": (0.2, 0.1)}, "increasing"),
    ({"shares": (0.1, 0.5)}, "[0, 0.45)"),
    ({"u": [50.0] * 3}, "one per frame"),
])
def test_bad_calibration_input_is_refused_with_a_reason(cam_frames, kw, msg):
    frames = cam_frames[: kw.pop("frames", 12)]
    args = {"u": 50.0, "shares": (0.0, 0.1)}
    args.update(kw)
    with pytest.raises(ValueError, match=msg.replace("[", r"\[").replace(")", r"\)")):
        calibrate_turn_share(frames, 25.0, args["u"], shares=args["shares"])


def test_the_cli_prints_the_share_and_refuses_bad_arguments(cam_frames, tmp_path, capsys):
    import cv2

    paths = []
    for k, f in enumerate(cam_frames[:10]):
        paths.append(str(tmp_path / f"f{k}.png"))
        cv2.imwrite(paths[-1], f)
    assert main(["calibrate-stroke", *paths, "--vc", "25", "--u", "50", "--shares", "0.05,0.2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert 0.05 < out["turn_share"] < 0.2 and len(out["table"]) == 2
    assert main(["calibrate-stroke", *paths[:4], "--vc", "25", "--u", "50"]) == 2
    assert "at least 10 readable frames" in capsys.readouterr().err
    assert main(["calibrate-stroke", *paths, str(tmp_path / "missing.png"), "--vc", "25", "--u", "50",
                 "--shares", "0.05,0.2"]) == 1  # a share, but a frame was left out
    err = capsys.readouterr().err
    assert "missing.png" in err and "left out" in err
    with pytest.raises(SystemExit) as exc:
        main(["calibrate-stroke", *paths, "--vc", "25", "--u", "50", "--shares", "0.2,0.1"])
    assert exc.value.code == 2


def test_a_locked_cams_share_is_calibrated_with_the_locked_model(textures, tmp_path, capsys):
    """--locked: a cam locked to the exposure (phase 0) is calibrated with the locked model, printed as --stroke SHARE."""
    import cv2

    from mmbvel.sim import MotionState, SensorConfig, render_frame

    rng = np.random.default_rng(9)
    sensor = SensorConfig(vc=25.0, noise_sigma=3.0, profile="cam", turn_fraction=0.12, phase=0.0).with_half_stroke(40.0)
    frames = [render_frame(textures["polyhaven_asphalt_floor"], sensor,
                           MotionState(u=50.0, v=float(rng.uniform(-3, 3)), origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
              for _ in range(12)]
    cal = calibrate_turn_share(frames, 25.0, 50.0, shares=(0.0, 0.1, 0.2), locked=True)
    assert abs(cal.turn_share - 0.12) < 0.03 and 0 < cal.sigma < 0.03, cal
    assert cal.bias[0] > 0 > cal.bias[-1]
    paths = []
    for j, f in enumerate(frames):
        paths.append(str(tmp_path / f"locked_{j:02d}.png"))
        cv2.imwrite(paths[-1], f)
    assert main(["calibrate-stroke", *paths, "--vc", "25", "--u", "50", "--shares", "0,0.1,0.2", "--locked", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["locked"] is True and out["stroke"] == f"{out['turn_share']:.3f}"
    assert abs(out["turn_share"] - 0.12) < 0.03
