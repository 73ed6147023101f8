"""Tests of the ``mmbvel demo`` command and the plotting module."""

from __future__ import annotations

import csv
import sys

import cv2
import numpy as np
import pytest

import mmbvel
from mmbvel.cli.main import main
from mmbvel.estimator import EstimateResult
from mmbvel.sim import SensorConfig, load_texture, render_frame

pytest.importorskip("matplotlib")

from mmbvel import plot  # noqa: E402


def _read_png(path):
    assert path.is_file() and path.stat().st_size > 0, path
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    assert img is not None and img.size > 0, path
    return img


def test_demo_writes_outputs_and_recovers_speed(tmp_path, capsys):
    status = main(["demo", "--frames", "8", "--out", str(tmp_path)])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "mean |u error|" in captured.out
    frames = sorted(tmp_path.glob("frame_*.png"))
    assert [p.name for p in frames] == ["frame_004.png"]
    frame = _read_png(frames[0])
    assert frame.shape == (192, 256) and frame.dtype == np.uint8
    for name in ("spectrum.png", "speeds.png"):
        img = _read_png(tmp_path / name)
        assert img.ndim == 3 and min(img.shape[:2]) > 100
        assert str(tmp_path / name) in captured.out

    with open(tmp_path / "velocity.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8
    assert list(rows[0]) == ["t", "u_true", "v_true", "u", "v", "sigma_u", "sigma_v", "valid"]
    valid = [r for r in rows if r["valid"] == "true"]
    assert len(valid) >= 6
    for r in valid:
        u_true, u = float(r["u_true"]), float(r["u"])
        assert abs(u - u_true) <= 0.10 * u_true, r
        assert float(r["sigma_u"]) >= 0
    u_true = [float(r["u_true"]) for r in rows]
    assert u_true[0] == pytest.approx(10.0) and u_true[-1] == pytest.approx(90.0)
    assert max(abs(float(r["v_true"])) for r in rows) <= 4.0 + 1e-9


def test_demo_bad_texture_is_a_usage_error(tmp_path, capsys):
    status = main(["demo", "--frames", "2", "--texture", "no_such_road", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert status == 2
    assert "no_such_road" in err and "polyhaven_asphalt_02" in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "velocity.csv").exists()


def test_demo_without_matplotlib_still_writes_table_and_csv(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    status = main(["demo", "--frames", "3", "--texture", "procedural", "--out", str(tmp_path)])
    captured = capsys.readouterr()
    assert status == 0
    assert (tmp_path / "velocity.csv").is_file()
    assert not (tmp_path / "spectrum.png").exists()
    assert "pip install 'mmbvel[plot]'" in captured.err
    assert "sigma_u" in captured.out


@pytest.fixture(scope="module")
def frame_and_result():
    sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(40)
    frame = render_frame(load_texture("polyhaven_asphalt_04"), sensor, u=40.0, v=2.0, rng=3)
    return frame, mmbvel.estimate(frame, vc=25.0)


def test_plot_frame_spectrum_writes_png(tmp_path, frame_and_result):
    frame, result = frame_and_result
    assert result.valid
    out = plot.plot_frame_spectrum(frame, result, 25.0, tmp_path / "sub" / "s.png", true_uv=(40.0, 2.0))
    assert out == tmp_path / "sub" / "s.png"
    assert _read_png(out).ndim == 3


def test_plot_frame_spectrum_invalid_result(tmp_path):
    flat = np.full((192, 256), 120, dtype=np.uint8)
    result = mmbvel.estimate(flat, vc=25.0)
    assert not result.valid
    out = plot.plot_frame_spectrum(flat, result, 25.0, tmp_path / "bad.png")
    _read_png(out)
    out = plot.plot_frame_spectrum(
        flat, EstimateResult.invalid("no blur ridges in the spectrum"), 25.0, tmp_path / "bad2.png", true_uv=(30.0, -1.0)
    )
    _read_png(out)


def test_plot_speeds_with_invalid_frames(tmp_path):
    t = np.arange(6) / 30.0
    u_true = np.linspace(10.0, 20.0, 6)
    v_true = np.sin(t * 10.0)
    u_est = [10.1, None, 14.2, np.nan, 18.1, 19.9]
    v_est = [0.0, None, 0.9, np.nan, 0.4, -0.1]
    sig = [0.1, None, 0.2, np.nan, 0.1, 0.3]
    out = plot.plot_speeds(t, u_true, v_true, u_est, v_est, sig, sig, tmp_path / "speeds.png")
    assert _read_png(out).ndim == 3
    # nothing valid at all still draws
    none = [None] * 6
    _read_png(plot.plot_speeds(t, u_true, v_true, none, none, none, none, tmp_path / "none.png", unit="m/s"))


def test_plot_speeds_rejects_mismatched_lengths(tmp_path):
    with pytest.raises(ValueError, match="u_true"):
        plot.plot_speeds([0, 1], [1.0], [0, 0], [1, 1], [0, 0], [0, 0], [0, 0], tmp_path / "x.png")


def test_plots_need_matplotlib(tmp_path, monkeypatch, frame_and_result):
    frame, result = frame_and_result
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    monkeypatch.setitem(sys.modules, "matplotlib.backends.backend_agg", None)
    with pytest.raises(ImportError, match=r"pip install 'mmbvel\[plot\]'"):
        plot.plot_frame_spectrum(frame, result, 25.0, tmp_path / "x.png")
    with pytest.raises(ImportError, match="plots need matplotlib"):
        plot.plot_speeds([0], [1], [0], [1], [0], [0], [0], tmp_path / "y.png")
