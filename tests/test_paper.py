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
