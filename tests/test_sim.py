"""Tests of mmbvel.sim: the renderer (exact time integration of the image model) and the textures."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mmbvel import sim
from mmbvel.sim import MotionState, SensorConfig, psf_path, render_frame

SMALL = (64, 96)


def _point_texture(row=20, col=30, value=255.0, shape=(256, 256)):
    """A dark texture with one bright pixel (large enough that the tiling never repeats it in a frame)."""
    tex = np.zeros(shape)
    tex[row, col] = value
    return tex


@pytest.fixture(scope="module")
def asphalt():
    """A real bundled road photograph."""
    return sim.load_texture("polyhaven_asphalt_02")


@pytest.fixture(scope="module")
def procedural():
    """A small seeded procedural asphalt."""
    return sim.procedural_asphalt((256, 256), seed=7)


# --------------------------------------------------------------------------- point source = PSF


# metric units so that 1 m/s * 1 s = scale pixels; T = 0.02 s, scale 1000 px/m
POINT_SENSOR = SensorConfig(
    vc=2.0, exposure=0.02, scale=1000.0, shape=SMALL, speed_unit="m/s", bit_depth=None, noise_sigma=0.0
)
POINT_MOTION = MotionState(u=2.0, v=0.5)  # 40 px along x, peak stroke (vc + v) T / 2 = 25 px


def test_point_source_support_and_energy():
    """A point source renders as the PSF: support u*T*scale wide in x and the stroke high in y, sum conserved."""
    sr, sc, val = 20, 30, 255.0
    frame = render_frame(_point_texture(sr, sc, val), POINT_SENSOR, POINT_MOTION)
    assert frame.dtype == np.float64 and frame.shape == SMALL
    assert frame.sum() == pytest.approx(val, rel=1e-9)
    assert frame.min() > -1e-9  # no ringing from the FFT convolution

    rows, cols = np.nonzero(frame > 1e-9 * val)
    T, k = POINT_SENSOR.exposure, POINT_SENSOR.px_per_unit_time
    x_span = POINT_MOTION.u * T * k  # 40 px
    y_peak = (POINT_SENSOR.vc + POINT_MOTION.v) * T / 2 * k  # 25 px, top of the upstroke
    assert cols.min() == sc and rows.min() == sr  # the path starts at the source (x_0 = y_0 = 0)
    assert x_span - 1 <= cols.max() - cols.min() <= x_span + 1
    assert y_peak - 1 <= rows.max() - rows.min() <= y_peak + 1


def test_point_source_centroid_matches_psf_path():
    """The brightness-weighted centroid of a point source's frame is the mean of psf_path shifted by the source."""
    sr, sc = 20, 30
    frame = render_frame(_point_texture(sr, sc), POINT_SENSOR, POINT_MOTION)
    _, px, py = psf_path(POINT_SENSOR, POINT_MOTION)
    R, C = np.mgrid[: frame.shape[0], : frame.shape[1]]
    cx = (frame * C).sum() / frame.sum()
    cy = (frame * R).sum() / frame.sum()
    assert cx == pytest.approx(sc + px.mean(), abs=1e-6)
    assert cy == pytest.approx(sr + py.mean(), abs=1e-6)
    # and the path's mean is that of the ideal V: x = uT/2; y = T/4 (vc+v) ... averaged = (vc/4 + v/2) T
    T, k = POINT_SENSOR.exposure, POINT_SENSOR.px_per_unit_time
    assert px.mean() == pytest.approx(POINT_MOTION.u * T / 2 * k, rel=1e-6)
    assert py.mean() == pytest.approx((POINT_SENSOR.vc / 4 + POINT_MOTION.v / 2) * T * k, rel=1e-3)


@pytest.mark.parametrize("v", [0.5, -0.7])
def test_point_source_segment_slopes(v):
    """The two blur segments of a rendered point source have slopes m1 = (vc+v)/u and m2 = (v-vc)/u."""
    sr, sc = 30, 30
    motion = MotionState(u=2.0, v=v)
    frame = render_frame(_point_texture(sr, sc), POINT_SENSOR, motion)
    # x grows monotonically with t, so every column holds one point of the path: take each column's centroid
    R = np.arange(frame.shape[0])[:, None]
    w = frame.sum(axis=0)
    cols = np.nonzero(w > 1e-9)[0]
    yc = (frame * R).sum(axis=0)[cols] / w[cols]
    xs = cols - sc
    half = POINT_MOTION.u * POINT_SENSOR.exposure / 2 * POINT_SENSOR.px_per_unit_time  # turn at x = 20 px
    first = (xs >= 2) & (xs <= half - 2)
    second = (xs >= half + 2) & (xs <= 2 * half - 2)
    m1_fit = np.polyfit(xs[first], yc[first], 1)[0]
    m2_fit = np.polyfit(xs[second], yc[second], 1)[0]
    vc, u = POINT_SENSOR.vc, motion.u
    assert m1_fit == pytest.approx((vc + v) / u, abs=0.01)
    assert m2_fit == pytest.approx((v - vc) / u, abs=0.01)


# --------------------------------------------------------------------------- the path


@pytest.mark.parametrize("u, v", [(0.5, 0.0), (20.0, 3.0), (200.0, -20.0)])
@pytest.mark.parametrize("max_step", [None, 0.5, 0.03])
def test_psf_path_step_bound(u, v, max_step):
    """psf_path's largest step is <= sensor.max_step_px (default <= 0.5 px) for slow and fast motion."""
    kw = {} if max_step is None else {"max_step_px": max_step}
    sensor = SensorConfig(**kw)
    if max_step is None:
        assert sensor.max_step_px <= 0.5
    t, x, y = psf_path(sensor, MotionState(u=u, v=v))
    step = np.hypot(np.diff(x), np.diff(y)).max()
    assert step <= sensor.max_step_px
    assert np.all(np.diff(t) > 0) and 0 < t[0] and t[-1] < sensor.exposure
    # x_t = u t in pixels
    np.testing.assert_allclose(x, u * t * sensor.px_per_unit_time, rtol=1e-12)


def test_psf_path_triangle_matches_image_model():
    """The triangle path is y = v t + vc t before T/2 and v t + vc (T - t) after (image model), in pixels."""
    sensor = SensorConfig()
    motion = MotionState(u=40.0, v=3.0)
    t, x, y = psf_path(sensor, motion)
    T, k, vc = sensor.exposure, sensor.px_per_unit_time, sensor.vc
    m = np.where(t <= T / 2, vc * t, vc * (T - t))
    np.testing.assert_allclose(y, (motion.v * t + m) * k, rtol=1e-9, atol=1e-9)


def test_cam_profile_rounds_the_turn():
    """profile='cam' shrinks the path's y range a little versus the triangle and keeps dy/dt continuous."""
    motion = MotionState(u=40.0, v=2.0)
    tri = SensorConfig()
    cam = SensorConfig(profile="cam", turn_fraction=0.2)
    n = 2000
    t, _, y_tri = psf_path(tri, motion, n=n)
    _, _, y_cam = psf_path(cam, motion, n=n)
    r_tri = np.ptp(y_tri)
    r_cam = np.ptp(y_cam)
    assert 0.7 * r_tri < r_cam < 0.97 * r_tri
    # the ideal cam loses (1 - 2/pi) * turn_fraction * vc T of its stroke at the rounded turns
    k, T = tri.px_per_unit_time, tri.exposure
    expected_peak = ((0.5 - 0.2 * (1 - 2 / np.pi)) * tri.vc + motion.v / 2) * T * k
    assert y_cam.max() == pytest.approx(expected_peak, rel=0.01)

    dt = t[1] - t[0]
    vy_tri = np.diff(y_tri) / dt
    vy_cam = np.diff(y_cam) / dt
    jump = 2 * tri.vc * k  # the triangle's instant reversal
    # velocity change over two steps (the turn may fall inside one step and split the jump)
    assert np.abs(vy_tri[2:] - vy_tri[:-2]).max() > 0.9 * jump
    assert np.abs(vy_cam[2:] - vy_cam[:-2]).max() < 0.04 * jump
    # the straight parts still run at +-vc (plus v)
    assert vy_cam.max() == pytest.approx((tri.vc + motion.v) * k, rel=1e-3)
    assert vy_cam.min() == pytest.approx((motion.v - tri.vc) * k, rel=1e-3)


def _runs(mask):
    """Lengths of the runs of equal values in a boolean array, in order, with their values."""
    edges = np.nonzero(np.diff(mask.astype(int)))[0] + 1
    bounds = np.concatenate([[0], edges, [mask.size]])
    return [(bool(mask[a]), b - a) for a, b in zip(bounds[:-1], bounds[1:])]


def test_phase_gives_unequal_segments():
    """A non-zero phase splits the V into unequal straight runs whose slopes stay m1 and m2.

    With one full stroke period per exposure (the model), the total time spent going up still
    equals the time going down; what changes is the length of the contiguous segments.
    """
    sensor = SensorConfig(phase=0.1, vc=2.0, speed_unit="m/s", exposure=0.01, scale=1000.0)
    motion = MotionState(u=2.0, v=0.5)
    n = 1000
    t, x, y = psf_path(sensor, motion, n=n)
    k = sensor.px_per_unit_time
    assert abs(y[0]) < 0.05 and abs(x[0]) < 0.05  # m(0) = 0 whatever the phase
    vy = np.diff(y) / np.diff(t) / k
    up = vy > 0
    runs = _runs(up)
    # up for 0.4 T (f = 0.1 .. 0.5), down 0.5 T, up again 0.1 T
    assert [r[0] for r in runs] == [True, False, True]
    lengths = np.array([r[1] for r in runs]) / (n - 1)
    np.testing.assert_allclose(lengths, [0.4, 0.5, 0.1], atol=0.01)
    longest_up = max(r[1] for r in runs if r[0])
    longest_down = max(r[1] for r in runs if not r[0])
    assert longest_up < 0.85 * longest_down
    # straight-segment velocities are vc + v and v - vc; slopes dy/dx are m1 and m2
    straight = np.abs(np.diff(vy, prepend=vy[0])) < 1e-6
    np.testing.assert_allclose(np.unique(np.round(vy[straight & up], 9)), [sensor.vc + motion.v])
    np.testing.assert_allclose(np.unique(np.round(vy[straight & ~up], 9)), [motion.v - sensor.vc])
    dydx = np.diff(y) / np.diff(x)
    np.testing.assert_allclose(dydx[straight & up], (sensor.vc + motion.v) / motion.u, rtol=1e-6)
    np.testing.assert_allclose(dydx[straight & ~up], (motion.v - sensor.vc) / motion.u, rtol=1e-6)
    # phase 0 is the plain V: one up run then one down run of equal length
    _, _, y0 = psf_path(SensorConfig(vc=2.0, speed_unit="m/s", exposure=0.01, scale=1000.0), motion, n=n)
    runs0 = _runs(np.diff(y0) > 0)
    assert [r[0] for r in runs0] == [True, False]
    assert abs(runs0[0][1] - runs0[1][1]) <= 1


def test_roll_vibration_bounds_y_deviation():
    """Roll adds at most camera_height * tan(A) * scale pixels to y, leaves x alone, and reaches that bound."""
    sensor = SensorConfig(camera_height=0.3, scale=1000.0, exposure=0.01)
    amp = 0.5
    motion = MotionState(u=40.0, v=1.0)
    rolled = MotionState(u=40.0, v=1.0, roll_amplitude_deg=amp, roll_frequency_hz=100.0)  # one cycle
    n = 4000
    _, x0, y0 = psf_path(sensor, motion, n=n)
    _, x1, y1 = psf_path(sensor, rolled, n=n)
    np.testing.assert_array_equal(x1, x0)
    bound = sensor.camera_height * np.tan(np.deg2rad(amp)) * sensor.scale  # 2.6 px
    dev = np.abs(y1 - y0)
    assert dev.max() <= bound * (1 + 1e-9)
    assert dev.max() >= 0.99 * bound
    # a smaller amplitude gives proportionally less
    _, _, y2 = psf_path(sensor, MotionState(u=40.0, v=1.0, roll_amplitude_deg=amp / 5, roll_frequency_hz=100.0), n=n)
    assert np.abs(y2 - y0).max() == pytest.approx(dev.max() / 5, rel=0.01)


# --------------------------------------------------------------------------- configuration and output


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"vc": 0.0}, "vc must be a positive"),
        ({"vc": -5.0}, "vc must be a positive"),
        ({"profile": "sine"}, "profile must be one of"),
        ({"bit_depth": 12}, "bit_depth must be 8, 16 or None"),
        ({"turn_fraction": 0.6}, r"turn_fraction must lie in \[0, 0.5\]"),
        ({"turn_fraction": -0.1}, "turn_fraction must lie in"),
        ({"speed_unit": "knots"}, "speed_unit must be one of"),
        ({"max_step_px": 0.8}, "max_step_px must lie in"),
    ],
)
def test_sensor_config_validation(kwargs, match):
    """SensorConfig rejects bad parameters with a ValueError naming the parameter."""
    with pytest.raises(ValueError, match=match):
        SensorConfig(**kwargs)


def test_sensor_config_valid_edges():
    """The edges of the valid ranges are accepted."""
    SensorConfig(profile="cam", turn_fraction=0.5, bit_depth=None, max_step_px=0.5)
    SensorConfig(turn_fraction=0.0, bit_depth=16)


def test_noise_needs_rng(procedural):
    """render_frame with noise_sigma > 0 and no rng raises ValueError."""
    with pytest.raises(ValueError, match="rng"):
        render_frame(procedural, SensorConfig(shape=SMALL, noise_sigma=2.0), u=30.0)


def test_noise_reproducible_by_seed(procedural):
    """The same seed gives identical noisy frames, a different seed different ones, a Generator works too."""
    sensor = SensorConfig(shape=SMALL, noise_sigma=2.0)
    a = render_frame(procedural, sensor, u=30.0, v=1.0, rng=5)
    b = render_frame(procedural, sensor, u=30.0, v=1.0, rng=5)
    c = render_frame(procedural, sensor, u=30.0, v=1.0, rng=6)
    g = render_frame(procedural, sensor, u=30.0, v=1.0, rng=np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, g)
    assert np.mean(a != c) > 0.3
    clean = render_frame(procedural, SensorConfig(shape=SMALL, bit_depth=None), u=30.0, v=1.0)
    noise = a.astype(float) - clean
    assert noise.std() == pytest.approx(np.sqrt(2.0**2 + 1 / 12), rel=0.15)  # Gaussian plus rounding


def test_bit_depths(procedural):
    """8-bit and 16-bit frames are uint8/uint16 and the 16-bit one is about 257 x the 8-bit one."""
    motion = MotionState(u=30.0, v=-2.0)
    f8 = render_frame(procedural, SensorConfig(shape=SMALL, bit_depth=8), motion)
    f16 = render_frame(procedural, SensorConfig(shape=SMALL, bit_depth=16), motion)
    ff = render_frame(procedural, SensorConfig(shape=SMALL, bit_depth=None), motion)
    assert f8.dtype == np.uint8 and f16.dtype == np.uint16 and ff.dtype == np.float64
    assert f8.shape == f16.shape == ff.shape == SMALL
    assert np.abs(f16.astype(float) - 257.0 * f8).max() <= 129.0
    np.testing.assert_allclose(f16 / 257.0, ff, atol=0.5 / 257 + 1e-9)
    np.testing.assert_array_equal(f8, np.rint(ff).astype(np.uint8))
    assert f16.max() > 255  # really uses the 16-bit range


def test_with_half_stroke():
    """with_half_stroke(h) returns a sensor whose half_stroke_px is h, keeping vc and scale."""
    base = SensorConfig()
    for h in (3.0, 17.5, 60.0):
        s = base.with_half_stroke(h)
        assert s.half_stroke_px == pytest.approx(h, rel=1e-12)
        assert s.vc == base.vc and s.scale == base.scale
        # and the rendered stroke really has that amplitude (u = 0: pure stroke)
        _, _, y = psf_path(s, MotionState(u=0.0, v=0.0))
        assert y.max() == pytest.approx(h, abs=s.max_step_px)


def test_yaw_path_matches_fast_path(asphalt):
    """A tiny yaw_rate (per-step warp) gives the same frame as yaw_rate = 0 (FFT path) on a real texture."""
    sensor = SensorConfig(shape=SMALL)
    motion = MotionState(u=40.0, v=2.0, origin=(100.0, 200.0))
    fast = render_frame(asphalt, sensor, motion)
    warp = render_frame(asphalt, sensor, motion, yaw_rate=1e-6)
    diff = np.abs(fast.astype(float) - warp.astype(float))
    assert diff.mean() < 0.5
    assert fast.std() > 1.0  # the comparison is not between two flat frames
    # a one-pixel shift of the ground is clearly detected by the same measure
    shifted = render_frame(asphalt, sensor, motion, origin=(101.0, 200.0))
    assert np.abs(fast.astype(float) - shifted).mean() > 2 * diff.mean() + 0.2


# --------------------------------------------------------------------------- textures


@pytest.mark.parametrize("seed", [0, 3])
def test_procedural_asphalt_is_seamless(seed):
    """procedural_asphalt tiles: the jump across the wrap seam is like that between interior neighbours."""
    tex = sim.procedural_asphalt((256, 256), seed=seed)
    for T in (tex, tex.T):
        inner = np.abs(np.diff(T, axis=1)).mean()
        seam = np.abs(T[:, 0] - T[:, -1]).mean()
        assert seam < 1.3 * inner
        # rolling the tile moves the seam inside without creating an edge
        rolled = np.roll(T, 100, axis=1)
        assert np.abs(rolled[:, 100] - rolled[:, 99]).mean() == pytest.approx(seam)
    # a cropped (non-periodic) tile fails the same check, so the check can fail
    crop = tex[:, :200]
    assert np.abs(crop[:, 0] - crop[:, -1]).mean() > 1.3 * np.abs(np.diff(crop, axis=1)).mean()


def test_procedural_asphalt_reproducible_and_moments():
    """procedural_asphalt is reproducible by seed and has about the requested mean and contrast."""
    a = sim.procedural_asphalt((128, 160), seed=11, mean=90.0, contrast=15.0)
    b = sim.procedural_asphalt((128, 160), seed=11, mean=90.0, contrast=15.0)
    c = sim.procedural_asphalt((128, 160), seed=12, mean=90.0, contrast=15.0)
    assert a.shape == (128, 160) and a.dtype == np.float64
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).mean() > 5.0
    assert a.mean() == pytest.approx(90.0, abs=0.5)
    assert a.std() == pytest.approx(15.0, rel=0.03)
    assert a.min() >= 0.0 and a.max() <= 255.0
    d = sim.procedural_asphalt((256, 256), seed=2)  # defaults: mean 100, contrast 18
    assert d.mean() == pytest.approx(100.0, abs=0.5)
    assert d.std() == pytest.approx(18.0, rel=0.03)


def test_procedural_asphalt_high_contrast_std():
    """At a high requested contrast the result's standard deviation is still within 5 % of it."""
    tex = sim.procedural_asphalt((256, 256), seed=0, mean=128.0, contrast=40.0)
    assert tex.std() == pytest.approx(40.0, rel=0.05)


def test_bundled_textures_load():
    """list_textures() is non-empty and every listed texture loads as a 2-D float array in 0..255."""
    names = sim.list_textures()
    assert len(names) > 0
    assert "polyhaven_asphalt_02" in names
    for name in names:
        tex = sim.load_texture(name)
        assert tex.ndim == 2, name
        assert tex.dtype == np.float64, name
        assert tex.min() >= 0.0 and tex.max() <= 255.0, name
        assert tex.std() > 1.0, name  # a real texture, not a blank image
        assert sim.texture_path(name).exists()


def test_unknown_texture_raises():
    """An unknown texture name raises ValueError listing the choices."""
    with pytest.raises(ValueError, match="no bundled texture"):
        sim.load_texture("no_such_road_surface")


def test_a_turn_is_steady_the_ground_passes_the_centre_of_the_swept_view_at_u_v_throughout():
    """With yaw the path is the travel D(t) of the view at m = 0 under the turn's field, D' = R(w t) (u - w m_c, v),
    m_c the stroke's centre: the field is (u, v) at the centre of the swept view, so the image centre, swept across
    it, sees u + w (m - m_c) and (u, v) on average over the exposure."""
    sensor = SensorConfig(bit_depth=None).with_half_stroke(40.0)
    k, T = sensor.px_per_unit_time, sensor.exposure
    m_c = sim.stroke_centre(sensor)
    assert m_c == pytest.approx(sensor.vc * T / 4, rel=1e-6)
    u, v, w = 40.0, 1.5, -3.0
    t, x, y = psf_path(sensor, MotionState(u=u, v=v, yaw_rate=w), n=20001)
    _, _, y0 = psf_path(sensor, MotionState(), n=20001)  # the stroke alone
    dt = t[1] - t[0]
    vx, vy = np.gradient(x, dt), np.gradient(y - y0, dt)
    c, s = np.cos(w * t), np.sin(w * t)
    u0 = u - w * m_c
    inner = slice(100, -100)
    np.testing.assert_allclose(vx[inner], ((c * u0 - s * v) * k)[inner], rtol=0, atol=1e-6 * u * k)
    np.testing.assert_allclose(vy[inner], ((s * u0 + c * v) * k)[inner], rtol=0, atol=1e-6 * u * k)
    # the ground's velocity at the image centre, (u0, v) + w J (0, -m) in the turning view, averages (u, v)
    m = y0 / k
    assert np.mean(u0 + w * m) == pytest.approx(u, rel=1e-6)
    # a stroke with a phase has its centre elsewhere against m = 0: its own middle all the same
    shifted = replace(sensor, phase=0.3)
    m = sim.modulation_displacement(t, shifted)
    assert sim.stroke_centre(shifted) == pytest.approx((m.max() + m.min()) / 2, rel=1e-3)


def test_yaw_by_subintervals_matches_the_per_step_reference():
    """The default yaw rendering (rotated ground per sub-interval) agrees with warping at every step."""
    tex = sim.load_texture("polyhaven_asphalt_02")
    sensor = sim.SensorConfig(bit_depth=None, shape=(96, 128)).with_half_stroke(30)
    for yaw in (0.5, 4.0):
        motion = sim.MotionState(u=30.0, v=2.0, yaw_rate=yaw, origin=(300.5, 400.25))
        exact = sim.render_frame(tex, sensor, motion, exact_yaw=True)
        fast = sim.render_frame(tex, sensor, motion)
        still = sim.render_frame(tex, sensor, sim.MotionState(u=30.0, v=2.0, origin=(300.5, 400.25)))
        diff = np.abs(fast - exact).mean()
        assert diff < 0.1
        assert diff < 0.5 * np.abs(still - exact).mean()  # the yaw is really rendered


def test_yaw_by_subintervals_holds_for_a_trail_longer_than_the_frame():
    """240 px of travel on a 128 px frame: each sub-interval's PSF follows the field at the image centre, so the
    frame stays close to the per-step reference. A PSF following the travel of the point at the centre at t = 0
    put it 3.7 x further away."""
    import cv2

    tex = cv2.GaussianBlur(sim.load_texture("polyhaven_asphalt_02").astype(np.float32), (0, 0), 1.5)
    sensor = sim.SensorConfig(bit_depth=None, shape=(96, 128)).with_half_stroke(30)
    for yaw in (4.0, -4.0):
        motion = sim.MotionState(u=100.0, v=2.0, yaw_rate=yaw, origin=(300.5, 400.25))
        exact = sim.render_frame(tex, sensor, motion, exact_yaw=True)
        fast = sim.render_frame(tex, sensor, motion)
        still = sim.render_frame(tex, sensor, sim.MotionState(u=100.0, v=2.0, origin=(300.5, 400.25)))
        assert np.abs(fast - exact).mean() < 0.02 * np.abs(still - exact).mean()
