"""Tests of the weather effects (mmbvel.sim._weather) and of the paper report (mmbvel.report, `mmbvel paper`)."""

from __future__ import annotations

import numpy as np
import pytest

from mmbvel.estimator import Estimator
from mmbvel.sim import (
    PAINTINGS,
    MotionState,
    SensorConfig,
    add_air_particles,
    add_ground_painting,
    add_snow,
    add_splashes,
    add_wet_sheen,
    falling_particles,
    load_texture,
    render_frame,
    render_weather_frame,
)

CLEAN = SensorConfig(vc=25.0, noise_sigma=0.0, bit_depth=None).with_half_stroke(40)


@pytest.fixture(scope="module")
def asphalt():
    return load_texture("polyhaven_asphalt_02")


# --------------------------------------------------------------------------- air: does not move with the ground
def test_rain_streaks_are_in_the_air_not_on_the_ground():
    """On a flat ground, frames at different ground offsets are identical with the same drops, and differ from no drops."""
    flat = np.full((512, 512), 90.0)
    drops = falling_particles(CLEAN.shape, "rain", seed=3)
    a = render_weather_frame(flat, CLEAN, MotionState(u=60.0, origin=(10.0, 20.0)), particles=drops)
    b = render_weather_frame(flat, CLEAN, MotionState(u=60.0, v=3.0, origin=(211.5, 97.25)), particles=drops)
    np.testing.assert_allclose(a, b, atol=1e-9)
    clean = render_frame(flat, CLEAN, MotionState(u=60.0))
    changed = np.abs(a - clean) > 0.5
    assert 0.01 < changed.mean() < 0.6  # streaks cover some of the frame, not all of it
    assert a.max() > 95.0  # drops are brighter than this ground
    # another seed puts the drops elsewhere
    c = render_weather_frame(flat, CLEAN, MotionState(u=60.0), particles=falling_particles(CLEAN.shape, "rain", seed=4))
    assert np.abs(c - a).max() > 1.0


def test_air_particles_streak_over_the_exposure_and_follow_the_stroke():
    """One opaque flake's time-averaged coverage spans its own travel plus the stroke, and sums to its area."""
    from mmbvel.sim import AirParticles

    one = AirParticles(x=np.array([100.0]), y=np.array([40.0]), dx=np.array([20.0]), dy=np.array([0.0]),
                       radius=np.array([2.0]), opacity=np.array([1.0]), brightness=np.array([255.0]))
    dark = np.zeros(CLEAN.shape)
    f = add_air_particles(dark, one, CLEAN)
    rows, cols = np.nonzero(f > 1e-6)
    assert 100 - 3 <= cols.min() and cols.max() <= 120 + 3  # 20 px of own travel
    assert rows.max() - rows.min() >= CLEAN.half_stroke_px  # swept by the stroke (its amplitude, up and back)
    assert f.sum() / 255.0 == pytest.approx(np.pi * 2.0**2, rel=0.15)  # coverage-weighted area of the flake
    unmod = add_air_particles(dark, AirParticles(**{**one.__dict__, "modulated": False}), CLEAN)
    r2, _ = np.nonzero(unmod > 1e-6)
    assert r2.max() - r2.min() <= 7  # no stroke: only the flake's height


# --------------------------------------------------------------------------- ground: moves with the ground
def test_snow_moves_with_the_ground(asphalt):
    """A snowy ground shifted by 7 px renders as the same frame shifted by 7 columns (no air particles)."""
    snowy = add_snow(asphalt, seed=5)
    assert snowy.mean() > asphalt.mean() + 10  # brighter: flakes and compacted patches
    a = render_weather_frame(snowy, CLEAN, MotionState(u=0.0, origin=(300.0, 200.0)))
    b = render_weather_frame(snowy, CLEAN, MotionState(u=0.0, origin=(307.0, 200.0)))
    np.testing.assert_allclose(b[:, :-7], a[:, 7:], atol=1e-9)
    assert np.abs(b - a).max() > 20  # and it is not a flat ground


def test_snow_tiles_like_the_texture(asphalt):
    """Flakes cut by the texture's edge continue on the opposite edge (the ground is tiled)."""
    snowy = add_snow(asphalt, patch_fraction=0.0, flake_coverage=0.3, seed=1)
    jump_seam = np.abs(snowy[:, 0] - snowy[:, -1]).mean()
    jump_inside = np.abs(snowy[:, 500] - snowy[:, 501]).mean()
    assert jump_seam < 2.0 * jump_inside


def test_wet_sheen_lowers_contrast_and_darkens(asphalt):
    plain = add_wet_sheen(asphalt, contrast=0.5, darken=0.8, puddle_fraction=0.0, glint_density=0.0, seed=0)
    assert plain.std() == pytest.approx(0.5 * asphalt.std(), rel=0.02)
    assert plain.mean() == pytest.approx(0.8 * asphalt.mean(), rel=0.02)
    wet = add_wet_sheen(asphalt, seed=0)
    assert wet.min() >= 0 and wet.max() <= 255
    assert (wet > asphalt.mean() + 60).mean() > 1e-4  # glints and the mirrored sky


def test_splashes_and_paintings_brighten_the_ground(asphalt):
    s = add_splashes(asphalt, seed=2)
    assert ((s - asphalt) > 30).mean() > 0.005
    for kind in PAINTINGS:
        p = add_ground_painting(asphalt, kind, seed=3)
        share = ((p > 180) & (asphalt < 150)).mean()
        assert 0.03 < share < 0.7, kind  # large painted areas, not the whole texture
    with pytest.raises(ValueError, match="unknown painting"):
        add_ground_painting(asphalt, "zebra")
    with pytest.raises(ValueError, match="rain"):
        falling_particles((10, 10), "hail")


def test_weather_frame_is_reproducible_and_falls_back_to_render_frame(asphalt):
    noisy = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(40)
    m = MotionState(u=40.0, origin=(100.0, 100.0))
    drops = falling_particles(noisy.shape, "rain", seed=1)
    a = render_weather_frame(asphalt, noisy, m, particles=drops, rng=7)
    b = render_weather_frame(asphalt, noisy, m, particles=drops, rng=7)
    assert a.dtype == np.uint8 and np.array_equal(a, b)
    np.testing.assert_array_equal(render_weather_frame(asphalt, noisy, m, rng=7), render_frame(asphalt, noisy, m, rng=7))


# --------------------------------------------------------------------------- the estimator through weather
@pytest.mark.parametrize("weather,u", [("snow", 20.0), ("rain", 68.0)])
def test_estimator_recovers_velocity_through_moderate_weather(asphalt, weather, u):
    sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(40)
    ground = add_snow(asphalt, seed=11) if weather == "snow" else add_splashes(add_wet_sheen(asphalt, seed=11), seed=12)
    est = Estimator(25.0)
    v = 1.5
    dx = u / 3.6 * sensor.scale / 30.0
    eu, ev = [], []
    for k in range(4):
        drops = falling_particles(sensor.shape, weather, seed=[3, k])
        frame = render_weather_frame(ground, sensor, MotionState(u=u, v=v, origin=(400.0 - k * dx, 380.0)),
                                     particles=drops, rng=[4, k])
        r = est.estimate(frame)
        assert r.valid, r.error
        eu.append(abs(r.u - u))
        ev.append(abs(r.v - v))
    assert np.mean(eu) < 0.03 * u
    assert np.mean(ev) < 1.0


# --------------------------------------------------------------------------- the paper's numbers, quoted
# Rows of the paper's tables, copied verbatim from its text (shared/paper/lee-kim-kim-2017-mmb-velocity.md,
# tab-separated), so the quoted constants are checked against the paper, not against themselves.
PAPER_ROWS = {
    "II": ["Regression\t1.61\t1.38", "Boundary constraints\t1.38\t1.05", "Weighted regression\t0.98\t0.90",
           "Combination\t0.94\t0.88"],
    "III": ["Snowy\t20\t2.01\t0.56\t0.81\t0.67\t0.58\t0.96", "Rainy\t68\t2.24\t1.30\t0.59\t0.58\t2.00\t4.73",
            "White ground paintings\t41\t1.50\t1.60\t0.80\t0.24\t1.20\t0.18",
            "Doubled centerline\t22\t2.25\t2.51\t0.27\t1.23\t0.21\t0.78"],
    "IV": ["0\u201320\t0.35\t0.33\t1.72", "20-40\t0.73\t0.23\t2.01", "40-60\t0.97\t0.36\t2.15", "60-80\t1.42\t0.50\t2.03",
           "80-100\t2.13\t0.95\t2.35"],
    "V": ["0\t0.35\t0.31\t0.46\t0.39", "5\t0.46\t0.32\t0.60\t0.35", "10\t0.69\t0.51\t0.46\t0.38",
          "15\t0.83\t0.73\t0.28\t0.21"],
    "VI": ["MMB\t3.24\t3.91\t8", "MVO [33]\t24.22\t31.59\t82", "SVO [33]\t4.88\t5.61\t12", "Encoder\t5.88\t7.35\t18"],
}
PAPER_FILE = "/work/shared/paper/lee-kim-kim-2017-mmb-velocity.md"


def _numbers(row):
    return [float(x) for x in row.split("\t")[1:]]


def test_quoted_paper_values_equal_the_papers():
    from mmbvel import report

    names = ("regression", "constrained", "weighted", "combined")
    for name, row in zip(names, PAPER_ROWS["II"]):
        assert report.PAPER_TABLE_II[name] == tuple(_numbers(row))
    envs = ("snowy", "rainy", "white ground paintings", "doubled centerline")
    for env, row in zip(envs, PAPER_ROWS["III"]):
        assert report.PAPER_TABLE_III[env] == tuple(_numbers(row))
    for band, row in zip(((0, 20), (20, 40), (40, 60), (60, 80), (80, 100)), PAPER_ROWS["IV"]):
        assert report.PAPER_TABLE_IV[band] == tuple(_numbers(row))
    for theta, row in zip((0, 5, 10, 15), PAPER_ROWS["V"]):
        assert report.PAPER_TABLE_V[theta] == tuple(_numbers(row))
    for name, row in zip(("MMB", "MVO", "SVO", "Encoder"), PAPER_ROWS["VI"]):
        assert report.PAPER_TABLE_VI[name] == tuple(_numbers(row))
    assert [r[3] for r in report.PAPER_TABLE_I] == [22.5, 13.4, 15.2, 6.3, 32.3]
    assert report.PAPER_VC_KMH == 25.0


def test_the_copied_rows_are_in_the_paper():
    import os

    if not os.path.exists(PAPER_FILE):
        pytest.skip("the paper's text is not on this machine")
    from pathlib import Path

    text = Path(PAPER_FILE).read_text(encoding="utf-8")
    for rows in PAPER_ROWS.values():
        for row in rows:
            assert row in text, row


# --------------------------------------------------------------------------- `mmbvel paper`
SECTION_HEADINGS = ("## Fig. 8", "## Table I ", "## Table II ", "## Table III", "## Table IV", "## Table V ",
                    "## Fig. 13", "## Table VI", "## Eq. 22")


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    """A --quick run shrunk further by the hidden --scale knob (the real --quick takes about a minute and a half)."""
    from mmbvel.cli.main import main

    out = tmp_path_factory.mktemp("paper") / "report"
    assert main(["paper", "--out", str(out), "--quick", "--scale", "0.15", "--seed", "5"]) == 0
    return out


def test_quick_report_has_every_section_with_numbers(quick_report):
    import json
    import re

    md = (quick_report / "report.md").read_text()
    for h in SECTION_HEADINGS:
        assert h in md, h
    assert "nan" not in md.lower().replace("nanmean", "")
    assert md.count("*Simulated stand-in:*") >= 6
    assert "seed: 5" in md and "wall time:" in md and "numpy" in md and "CPU" in md
    # every section has a markdown table whose "this implementation" cells hold numbers
    assert "## Where this implementation does worse than the paper" in md
    for part in md.split("\n## ")[1:]:
        if part.startswith("Where this implementation"):
            continue  # the closing list, not a table
        rows = [r for r in part.splitlines() if r.startswith("| ") and not r.startswith("| quantity")]
        assert len(rows) >= 3, part[:40]
        assert any(re.search(r"\d\.\d", r) for r in rows[2:]), part[:40]
    # figures written and shown
    for png in re.findall(r"!\[[^]]*\]\(([^)]+)\)", md):
        assert (quick_report / png).stat().st_size > 1000
    data = json.loads((quick_report / "report.json").read_text())
    res = data["results"]
    for sc in ("ideal", "mechanism"):
        for m, st in res["accuracy"][sc]["per_method"].items():
            assert st["eu_mean"] is not None and st["eu_mean"] < 5.0, (sc, m)
    for env, d in res["table3"].items():
        assert d["weather"]["methods"]["spectral-fit"]["e_u"] is not None, env
    for theta, d in res["table5"].items():
        assert d["methods"]["spectral-fit"]["body_v"]["mean"] is not None, theta
    # Fig. 13: a cell without a number is one whose frames were all invalid (heavy roll: "false
    # rather than wrong"), never a silent gap; the mildest roll is measured throughout
    f13 = res["fig13"]
    for eu_row, ok_row in zip(f13["e_u"]["spectral-fit"], f13["valid"]["spectral-fit"]):
        for x, ok in zip(eu_row, ok_row):
            assert (x is not None) == (ok > 0), (x, ok)
    assert all(x is not None for x in f13["e_u"]["spectral-fit"][0])
    for name, d in res["table6"].items():
        assert d["mmb"]["max"] is not None and d["encoder"]["max"] is not None, name
    for u, d in res["optimal_vc"]["speeds"].items():
        assert d["adaptive"]["e_u"]["mean"] is not None, u
    assert data["settings"]["seed"] == 5


def test_report_json_keeps_its_layout(quick_report):
    """Results keyed by environment, angle and drive hold that mapping directly; only circles have a radius error."""
    import json

    res = json.loads((quick_report / "report.json").read_text())["results"]
    assert list(res["table3"]) == ["snowy", "rainy", "white ground paintings", "doubled centerline"]
    assert list(res["table3"]["snowy"]) == ["weather", "clear"]
    assert list(res["table5"]) == ["0", "5", "10", "15"]
    assert list(res["table5"]["0"]["methods"]["spectral-fit"]) == ["img_v", "img_slip", "body_v", "body_slip", "u",
                                                                   "valid"]
    assert list(res["table6"]) == ["circle1", "circle5", "urban"]
    for name, d in res["table6"].items():
        assert "curves" not in d, name  # the series drawn in the figures stay out of the JSON
        assert ("radius_error_m" in d) == name.startswith("circle"), name
    assert list(res["optimal_vc"]["speeds"]["10.0"]) == ["fixed", "adaptive"]
    assert "spectral-fit-0-20" in res["accuracy"]["mechanism"]["per_band"]


def test_sections_registry_runs_and_formats_typed_results():
    """The registry names the sections; a run holds frozen results, formatted and written only for those run."""
    from dataclasses import FrozenInstanceError

    from mmbvel import report

    assert report.SECTIONS == tuple(report.REGISTRY)
    assert all(section.name == name for name, section in report.REGISTRY.items())
    settings = report.settings_for(quick=True, scale=0.1)
    rep = report.run_paper(settings, sections=["fig8"])
    r = rep.results["fig8"]
    assert isinstance(r, report.Fig8Result) and [row.u for row in r.rows] == [10.0, 20.0, 50.0, 80.0, 100.0]
    with pytest.raises(FrozenInstanceError):
        r.sigma = 1.0
    d = rep.to_dict()
    assert list(d) == ["settings", "environment", "wall_time_s", "timings_s", "results"]
    assert list(d["results"]["fig8"]) == ["u_grid", "curves", "v_b", "rows", "sigma", "samples", "vc_scan"]
    assert list(d["results"]["fig8"]["rows"][0]) == ["u", "vc_opt_analytic", "vc_opt_mc", "vc_opt_eq22",
                                                     "at_vc25_analytic", "at_vc25_mc", "sv_sb_spread"]
    md = report.format_markdown(rep)
    assert "## Fig. 8" in md and "## Table I " not in md and "## Where this implementation" in md
    with pytest.raises(ValueError, match="unknown section"):
        report.run_paper(settings, sections=["table9"])


def test_adaptive_vc_follows_the_speed(quick_report):
    import json

    res = json.loads((quick_report / "report.json").read_text())["results"]["optimal_vc"]
    for u, d in res["speeds"].items():
        assert d["fixed"]["vc_mean"] == 25.0
        assert abs(d["adaptive"]["vc_mean"] - max(float(u), 10.0)) < 0.1 * float(u) + 1.0


def test_paper_refuses_to_overwrite_a_non_empty_folder(tmp_path, capsys):
    from mmbvel.cli.main import main

    (tmp_path / "old.txt").write_text("keep me")
    assert main(["paper", "--out", str(tmp_path), "--sections", "fig8"]) == 2
    err = capsys.readouterr().err
    assert "exists and is not empty; pass --force" in err and "Traceback" not in err
    assert (tmp_path / "old.txt").read_text() == "keep me"
    assert main(["paper", "--out", str(tmp_path / "old.txt")]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["paper", "--out", str(tmp_path / "new"), "--sections", "table9"]) == 2
    assert "unknown section" in capsys.readouterr().err
    assert main(["paper", "--out", str(tmp_path), "--sections", "fig8", "--force", "--no-figures"]) == 0
    assert "## Fig. 8" in (tmp_path / "report.md").read_text()


def test_paper_without_matplotlib_writes_the_report_and_says_so(tmp_path, monkeypatch):
    import mmbvel.report
    from mmbvel.cli.main import main

    def missing(*a, **k):
        raise ImportError("No module named 'matplotlib'")

    monkeypatch.setattr(mmbvel.report, "plot_figures", missing)
    assert main(["paper", "--out", str(tmp_path / "r"), "--sections", "fig8"]) == 0
    md = (tmp_path / "r" / "report.md").read_text()
    assert "no figures: matplotlib is not installed" in md and "![" not in md
