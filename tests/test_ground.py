"""A ground that does not repeat: the photo laid in shifted cells, blended at the edges without seams."""

import json

import numpy as np
import pytest

from mmbvel.sim import DriveSimulator, SensorConfig, VariedGround, load_texture, scenario_motion
from mmbvel.sim._drive import ground_patch

IDENTITY = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]


def _white(seed=0, n=256):
    return np.random.default_rng(seed).normal(100.0, 20.0, (n, n)).astype(np.float32)


def test_inside_a_cell_the_ground_is_the_photo_shifted():
    tex = load_texture("polyhaven_asphalt_02").astype(np.float32)
    g = VariedGround(tex, seed=4)
    # a patch in the middle of cell (2, -1), far from its edges (blend 128 px of 1024)
    x0, y0 = 2 * 1024 + 300, -1024 + 400
    out = g.patch([[1.0, 0.0, x0], [0.0, 1.0, y0]], (200, 150))
    ox, oy = g.offset(2, -1)
    rows = (np.arange(150) + y0 + int(oy)) % 1024
    cols = (np.arange(200) + x0 + int(ox)) % 1024
    np.testing.assert_allclose(out, tex[np.ix_(rows, cols)], atol=2e-3)


def test_the_blend_keeps_the_grounds_mean_and_variance():
    tex = _white()
    g = VariedGround(tex, seed=1, blend=0.25)
    out = g.patch(IDENTITY, (4 * 256, 4 * 256)).astype(np.float64)
    n = 256
    u = (np.arange(4 * n) / n) % 1.0
    near = (np.minimum(u, 1.0 - u) < 0.05)  # within 5 % of a cell's edge: two (or four) cells mixed
    zone = out[np.ix_(near, near)]
    inside = out[np.ix_(~near, ~near)]
    assert zone.mean() == pytest.approx(tex.mean(), abs=1.0)
    assert zone.std() == pytest.approx(tex.std(), rel=0.05)
    assert inside.std() == pytest.approx(tex.std(), rel=0.05)


def test_no_seams_at_the_cells_edges():
    """On a smooth ground neighbouring pixels differ across a cell's edge as elsewhere; the two cells' copies
    switched at the edge, unblended, leave a jump there five times the usual step."""
    from scipy.ndimage import gaussian_filter

    smooth = gaussian_filter(np.random.default_rng(0).normal(size=(256, 256)), 4.0, mode="wrap")
    tex = (100.0 + 20.0 * smooth / smooth.std()).astype(np.float32)  # seamless when tiled
    g = VariedGround(tex, seed=2)
    A = [[1.0, 0.0, 256 - 100], [0.0, 1.0, 50.0]]  # the edge between cells 0 and 1 lies between columns 99 and 100
    out = g.patch(A, (200, 100)).astype(np.float64)

    def ratio(img):
        step = np.abs(np.diff(img, axis=1))
        return step[:, 99].mean() / step.mean()

    copies = []
    for cell in (0, 1):
        ox, oy = g.offset(cell, 0)
        rows = (np.arange(100) + 50 + int(oy)) % 256
        cols = (np.arange(200) + 156 + int(ox)) % 256
        copies.append(tex[np.ix_(rows, cols)].astype(np.float64))
    switched = np.hstack([copies[0][:, :100], copies[1][:, 100:]])
    assert ratio(out) < 1.5
    assert ratio(switched) > 3.0
    # and each cell's own copy a blend's width (32 px) and a weights' sample step (8) from the edge
    np.testing.assert_allclose(out[:, :100 - 40], copies[0][:, :100 - 40], atol=2e-3)
    np.testing.assert_allclose(out[:, 100 + 40:], copies[1][:, 100 + 40:], atol=2e-3)


def test_the_ground_does_not_repeat_where_the_tiling_does():
    tex = load_texture("polyhaven_asphalt_02").astype(np.float32)
    g = VariedGround(tex, seed=3)
    one = g.patch([[1.0, 0.0, 300.0], [0.0, 1.0, 300.0]], (256, 192)).ravel()
    two = g.patch([[1.0, 0.0, 300.0 + 1024], [0.0, 1.0, 300.0]], (256, 192)).ravel()
    tiled = [ground_patch(tex, (x, 0.3), 0.0, scale=1000.0, shape=(192, 256), margin=0) for x in (0.3, 1.324)]
    assert np.corrcoef(one, two)[0, 1] < 0.2
    assert np.corrcoef(tiled[0].ravel(), tiled[1].ravel())[0, 1] > 0.99


def test_a_drive_over_a_varied_ground():
    sensor = SensorConfig(vc=6.944, speed_unit="m/s", noise_sigma=2.0).with_half_stroke(40)
    motion = scenario_motion("straight", duration=0.3)
    tex = load_texture("polyhaven_asphalt_02")
    varied = DriveSimulator(motion, tex, sensor, seed=5, ground="varied")
    tiled = DriveSimulator(motion, tex, sensor, seed=5)
    a, b = next(varied.frames()).frame, next(tiled.frames()).frame
    assert a.shape == b.shape == (192, 256) and not np.array_equal(a, b)
    assert abs(float(a.mean()) - float(b.mean())) < 15.0
    settings = varied.settings()
    assert settings["ground"] == "varied" and "shifted at random" in settings["texture_mapping"]
    json.dumps(settings)
    assert tiled.settings()["ground"] == "tiled"
    with pytest.raises(ValueError, match="unknown ground 'mosaic'; choose one of: tiled, varied"):
        DriveSimulator(motion, tex, sensor, ground="mosaic")


def test_bad_grounds_say_why():
    with pytest.raises(ValueError, match="2-D grey image"):
        VariedGround(np.zeros((4, 4, 3)))
    with pytest.raises(ValueError, match=r"blend must be in \(0, 0.5\]"):
        VariedGround(_white(), blend=0.7)
    with pytest.raises(ValueError, match="under 16 px: too sharp"):
        VariedGround(_white(n=64), blend=0.125)


def test_simulate_drive_over_a_varied_ground(tmp_path, capsys):
    from mmbvel.cli._common import GROUND_CHOICES
    from mmbvel.cli.main import main
    from mmbvel.sim import GROUNDS

    assert GROUND_CHOICES == GROUNDS  # the command line's choices are the simulator's

    out = tmp_path / "drive"
    fast = ["--size", "64x48", "--half-stroke", "12"]
    assert main(["simulate-drive", "--scenario", "straight", "--duration", "0.1", "--out", str(out), "--ground",
                 "varied", *fast]) == 0
    settings = json.loads((out / "drive.json").read_text())
    assert settings["ground"] == "varied" and len(list((out / "frames").glob("*.png"))) == settings["n_frames"] == 3
    capsys.readouterr()
    with pytest.raises(SystemExit) as exc:
        main(["simulate-drive", "--scenario", "straight", "--out", str(tmp_path / "x"), "--ground", "mosaic"])
    assert exc.value.code == 2 and "invalid choice: 'mosaic'" in capsys.readouterr().err
