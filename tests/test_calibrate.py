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

    # the same from a speed log (frame k at k / fps), interpolated; two slow frames at its start are left out
    log = tmp_path / "speed.csv"
    log.write_text("t,speed\n0,1.0\n0.05,1.0\n0.1,50\n10,50\n")
    slow = [str(tmp_path / f"slow_{j}.png") for j in range(2)]
    for q in slow:
        cv2.imwrite(q, frames[0])
    assert main(["calibrate-stroke", *slow, *paths, "--vc", "25", "--speed-log", str(log), "--fps", "20",
                 "--shares", "0,0.1,0.2", "--locked", "--json"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["turn_share"] == pytest.approx(out["turn_share"], abs=1e-9)
    assert "2 frames slower than 0.1 vc" in cap.err
    # a log that ends before the frames, one without a speed column, and neither or both of --u and --speed-log
    short, bad = tmp_path / "short.csv", tmp_path / "bad.csv"
    short.write_text("t,u\n0,50\n0.2,50\n")
    bad.write_text("t,yaw_rate\n0,0\n1,0\n")
    for extra, msg in ((["--speed-log", str(short)], "spans t = 0-0.2 s"), (["--speed-log", str(bad)], "column u or speed"),
                       ([], "either as --u or as --speed-log"), (["--u", "50", "--speed-log", str(log)], "one of them")):
        assert main(["calibrate-stroke", *paths, "--vc", "25", *extra]) == 2
        err = capsys.readouterr().err
        assert msg in err and "Traceback" not in err, err
