"""The estimator recovers rendered velocities, reports honest validity, and rejects bad frames."""

import json
import math

import numpy as np
import pytest

import mmbvel
from mmbvel import physics
from mmbvel.estimator import METHODS, Estimator, EstimateResult, estimate

CASES = [
    ("polyhaven_asphalt_02", 8.0, 2.0, 30.0),
    ("polyhaven_asphalt_floor", 25.0, -3.0, 45.0),
    ("skimage_gravel", 50.0, 4.0, 30.0),
    ("polyhaven_aerial_asphalt_01", 90.0, -2.0, 55.0),
]


@pytest.mark.parametrize("name,u,v,hs", CASES)
def test_default_method_recovers_velocity(render, name, u, v, hs):
    """Render a known (u, v) with noise sigma 2 and recover it within the paper's error level."""
    frame = render(name, u, v, half_stroke=hs, seed=int(u))
    r = estimate(frame, vc=25.0)
    assert r.valid, r.error
    assert r.method == mmbvel.DEFAULT_METHOD
    assert abs(r.u - u) <= max(0.025 * u, 0.5)
    assert abs(r.v - v) <= 0.83
    # the reported sigma is positive and not absurdly small compared with the error
    assert r.sigma_u > 0 and r.sigma_v > 0
    assert abs(r.u - u) < 6 * r.sigma_u + 0.02 * u


@pytest.mark.parametrize("method", METHODS)
def test_every_method_recovers_a_clean_case(render, method):
    """Each of the paper's four regressions and the default recover a medium-speed frame."""
    frame = render("polyhaven_asphalt_floor", 40.0, 2.0, half_stroke=40.0, seed=3)
    r = Estimator(25.0, method).estimate(frame)
    assert r.valid, r.error
    assert r.method == method
    assert abs(r.u - 40.0) < 2.0
    assert abs(r.v - 2.0) < 1.0


def test_unit_follows_vc(render):
    """u and v come out in the unit of vc: the same frame with vc in m/s gives m/s."""
    frame = render("skimage_gravel", 36.0, 3.6, seed=1)
    kmh = estimate(frame, vc=25.0)
    mps = estimate(frame, vc=25.0 / 3.6)
    assert mps.u == pytest.approx(kmh.u / 3.6, rel=1e-6)
    assert mps.v == pytest.approx(kmh.v / 3.6, rel=1e-6, abs=1e-9)


def test_slopes_and_angles_are_consistent(render):
    """m1, m2, alpha, beta, gamma in the result obey eqs. 6-10 and give back u, v."""
    frame = render("polyhaven_asphalt_02", 30.0, -2.0, seed=4)
    r = estimate(frame, vc=25.0)
    assert r.m1 == pytest.approx(-1.0 / r.gamma1)
    assert r.m2 == pytest.approx(-1.0 / r.gamma2)
    u, v = physics.velocity_from_slopes(r.m1, r.m2, 25.0)
    assert (u, v) == (pytest.approx(r.u), pytest.approx(r.v))
    a, b = physics.angles_from_slopes(r.m1, r.m2)
    assert (a, b) == (pytest.approx(r.alpha), pytest.approx(r.beta))
    assert r.slip_angle == pytest.approx(math.atan2(r.v, r.u))


def test_sigma_matches_paper_covariance_chain():
    """Propagating through the ridge slopes equals the paper's chain C_M -> C_theta -> C_U (eqs. 13-18)."""
    g1, g2, s1, s2, vc = -1.3, 1.7, 0.02, 0.03, 25.0
    J = physics.jacobian_velocity_wrt_ridge_slopes(g1, g2, vc)
    C_gamma = J @ np.diag([s1**2, s2**2]) @ J.T
    m1, m2 = -1 / g1, -1 / g2
    C_paper = physics.velocity_covariance(m1, m2, s1 / g1**2, s2 / g2**2, vc)
    np.testing.assert_allclose(C_gamma, C_paper, rtol=1e-9)


def test_result_is_frozen_and_json_ready(render):
    """The result cannot be modified and serialises to JSON with no NaN."""
    r = estimate(render("skimage_gravel", 20.0, 1.0, seed=5), vc=25.0)
    with pytest.raises(AttributeError):
        r.u = 1.0
    d = r.to_dict()
    json.dumps(d, allow_nan=False)
    assert set(["u", "v", "sigma_u", "sigma_v", "valid", "error", "m1", "m2", "alpha", "beta"]) <= set(d)


def test_function_and_class_agree(render):
    """mmbvel.estimate equals a fresh Estimator's first estimate."""
    frame = render("polyhaven_asphalt_floor", 60.0, 1.0, seed=6)
    a = estimate(frame, vc=25.0, method="combined")
    b = Estimator(25.0, "combined").estimate(frame)
    assert a == b


def test_bit_depth_and_colour_give_the_same_answer(render):
    """A 16-bit or a colour copy of a frame is read as the same grey image."""
    frame = render("polyhaven_asphalt_02", 35.0, 2.0, seed=7)
    r8 = estimate(frame, vc=25.0)
    r16 = estimate(frame.astype(np.uint16) * 257, vc=25.0)
    rgb = estimate(np.repeat(frame[:, :, None], 3, axis=2), vc=25.0)
    assert r16.u == pytest.approx(r8.u, rel=1e-4)
    assert rgb.u == pytest.approx(r8.u, rel=1e-3)


def test_sequence_state_and_reset(render):
    """The constrained method carries the previous estimate; reset() forgets it."""
    est = Estimator(25.0, "constrained")
    assert est.previous is None
    r1 = est.estimate(render("skimage_gravel", 45.0, 0.0, seed=8))
    assert est.previous == r1
    r2 = est.estimate(render("skimage_gravel", 45.0, 0.0, seed=9))
    assert r2.valid and abs(r2.u - 45.0) < 2.0
    est.reset()
    assert est.previous is None


def test_standstill_reports_small_u_and_large_sigma_v(render):
    """u = 0: both segments vertical; u is near 0 and v is flagged as poorly known."""
    r = estimate(render("polyhaven_asphalt_02", 0.0, 0.0, seed=10), vc=25.0)
    assert r.valid, r.error
    assert r.u < 1.5
    assert r.sigma_v > 1.0
    assert r.sigma_u >= 0.3 * r.u


@pytest.mark.parametrize(
    "kind,needle",
    [
        ("blank", "blank"),
        ("saturated", "saturated"),
        ("black", "black"),
        ("noise", "ridge"),
        ("small", "too small"),
        ("nan", "non-finite"),
    ],
)
def test_bad_frames_are_invalid_with_a_reason(kind, needle):
    """Blank, saturated, pure-noise, tiny and NaN frames give valid=False, no numbers, a clear error."""
    rng = np.random.default_rng(11)
    frame = {
        "blank": np.full((192, 256), 90, np.uint8),
        "saturated": np.full((192, 256), 255, np.uint8),
        "black": np.zeros((192, 256), np.uint8),
        "noise": rng.integers(0, 256, (192, 256)).astype(np.uint8),
        "small": rng.integers(0, 256, (16, 20)).astype(np.uint8),
        "nan": np.where(rng.random((192, 256)) < 0.01, np.nan, 100.0),
    }[kind]
    for method in METHODS:
        r = estimate(frame, vc=25.0, method=method)
        assert not r.valid
        assert r.u is None and r.v is None and r.sigma_u is None
        assert needle in r.error


def test_no_modulation_is_invalid(textures):
    """A plain motion blur (one slope only, vc ~ 0 in the scene) must not produce a number."""
    from mmbvel.sim import SensorConfig, render_frame

    sensor = SensorConfig(vc=1e-3, exposure=0.012, noise_sigma=2.0)
    for v in (0.0, 4.0, -3.0):
        frame = render_frame(textures["polyhaven_asphalt_02"], sensor, u=40.0, v=v, rng=12)
        for method in METHODS:
            r = estimate(frame, vc=25.0, method=method)
            assert not r.valid, (v, method, r)
            assert r.u is None


def test_wrong_arguments_raise_clear_errors():
    """vc <= 0, a bad method or unit are ValueErrors naming the problem."""
    with pytest.raises(ValueError, match="vc must be a positive"):
        Estimator(0.0)
    with pytest.raises(ValueError, match="vc must be a positive"):
        Estimator(float("nan"))
    with pytest.raises(ValueError, match="unknown method"):
        Estimator(25.0, "hough")
    with pytest.raises(ValueError, match="speed_unit"):
        Estimator(25.0, speed_unit="furlong/fortnight")
    r = estimate(np.zeros((4, 4, 4, 4)), vc=25.0)
    assert not r.valid and "2-D" in r.error


def test_invalid_result_constructor():
    """EstimateResult.invalid carries the reason and no numbers."""
    r = EstimateResult.invalid("because", "ridge")
    assert (r.valid, r.u, r.error, r.slip_angle) == (False, None, "because", None)


def test_inline_propagation_matches_physics():
    """The estimator's scalar u, v, sigma formulas equal physics.velocity_from_ridge_slopes and its Jacobian."""
    from mmbvel.estimator._slopes import velocity_and_sigma

    rng = np.random.default_rng(13)
    for _ in range(20):
        u, v, vc = rng.uniform(1, 120), rng.uniform(-8, 8), rng.uniform(10, 40)
        g1, g2 = physics.ridge_slopes_from_velocity(u, v, vc)
        s1, s2 = rng.uniform(1e-4, 0.05, 2)
        uu, vv, su, sv = velocity_and_sigma(g1, g2, s1, s2, vc)
        J = physics.jacobian_velocity_wrt_ridge_slopes(g1, g2, vc)
        C = J @ np.diag([s1**2, s2**2]) @ J.T
        assert (uu, vv) == (pytest.approx(u), pytest.approx(v))
        assert (su, sv) == (pytest.approx(math.sqrt(C[0, 0])), pytest.approx(math.sqrt(C[1, 1])))


def test_windowed_constraint_path_matches_full_spectrum(render):
    """Sampling only the constraint windows gives the same estimate as the full polar spectrum."""
    from mmbvel.estimator import _spectrum as S
    from mmbvel.estimator._windowed import FullSpectrum

    frames = [render("polyhaven_asphalt_floor", 50.0 + 0.2 * k, 1.0, seed=20 + k) for k in range(3)]
    est = Estimator(25.0, "combined")
    est.estimate(frames[0])
    est.estimate(frames[1])
    prev, prev_sg = est.previous, est.stream.sigma_gamma
    fast = est.estimate(frames[2])
    # the same frame through the full polar spectrum, with the same state and windows
    gray = S.to_gray_float(frames[2])
    est.front_end.apply_window(gray)
    P = est.front_end.power_spectrum(gray)
    band = est.front_end.band
    polar = S.polar_spectrum(P, band.grid)
    white = S.whiten_rings(polar, med=S.ring_medians(polar))
    stage = est.ridge_stage
    slow = stage.ridges(FullSpectrum(white, band), band, est.vc, prev, prev_sg,
                        windows=stage.constraint_windows(est.vc, prev, prev_sg)).result
    assert fast.valid and slow.valid
    assert fast.u == pytest.approx(slow.u, rel=1e-5) and fast.v == pytest.approx(slow.v, abs=1e-5)


def test_zebra_stripes_do_not_pass_for_a_crawl():
    """Painted stripes across the road put a strong line at theta = 0; the V beside it is still found."""
    from mmbvel.sim import MotionState, SensorConfig, load_texture, render_frame
    from mmbvel.sim._features import add_crosswalk

    # on this low-contrast asphalt the stripes' line outshone the V and the frame read as a crawl (u ~ 0.1)
    ground = add_crosswalk(load_texture("polyhaven_asphalt_05"), seed=1)
    sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(25)
    errors = []
    for k, u in enumerate((30.0, 60.0)):
        frame = render_frame(ground, sensor, MotionState(u=u, v=0.4, origin=(384.0 + 17 * k, 416.0)), rng=k)
        r = estimate(frame, vc=25.0)
        assert r.valid, r.error
        errors.append(abs(r.u - u) / u)
    assert max(errors) < 0.05


def test_set_modulation_speed_follows_the_sensor(render):
    """An Estimator whose vc is changed between frames measures frames rendered at the new vc."""
    est = Estimator(25.0)
    r1 = est.estimate(render("skimage_gravel", 40.0, 1.0, vc=25.0, seed=5))
    est.set_modulation_speed(40.0)
    r2 = est.estimate(render("skimage_gravel", 40.0, 1.0, vc=40.0, seed=6))
    assert r1.valid and r2.valid
    assert abs(r1.u - 40.0) < 1.0 and abs(r2.u - 40.0) < 1.0
    with pytest.raises(ValueError, match="positive"):
        est.set_modulation_speed(-1.0)


def test_cam_stroke_model_removes_the_turn_bias(textures):
    """A cam's rounded turn reads u high with the triangle model; the cam model of that turn does not."""
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    sensor = SensorConfig(vc=25.0, noise_sigma=2.0, profile="cam", turn_fraction=0.15).with_half_stroke(40.0)
    bias = {"triangle": [], 0.15: []}
    for k in range(3):
        rng = np.random.default_rng(100 + k)
        frame = render_frame(textures["polyhaven_asphalt_02"], sensor,
                             MotionState(u=50.0, v=2.0, origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
        for stroke in bias:
            r = Estimator(25.0, stroke=stroke).estimate(frame)
            assert r.valid, r.error
            bias[stroke].append(r.u - 50.0)
    assert np.mean(bias["triangle"]) > 0.5  # +1.7 %: the turn's fan pulls both ridges outward
    assert abs(np.mean(bias[0.15])) < 0.3
    with pytest.raises(ValueError, match="turn fraction"):
        Estimator(25.0, stroke=0.6)
    with pytest.raises(ValueError, match="stroke"):
        Estimator(25.0, stroke="sine")


@pytest.mark.parametrize("method", ["constrained", "combined"])
def test_windowed_fast_path_matches_straightforward(render, method):
    """The constrained methods' fast path (8-bit frames, one remap, both windows in one pass) gives the
    u and v of the straightforward one (float frame, full polar spectrum, ridge_points and
    fit_ridge_line window by window) to float rounding."""
    from mmbvel.estimator import _spectrum as S
    from mmbvel.estimator._windowed import FullSpectrum

    frames = [render("skimage_gravel", 40.0 + 0.25 * k, 1.5, seed=40 + k) for k in range(6)]
    est = Estimator(25.0, method)
    est.estimate(frames[0])
    stage = est.ridge_stage
    for frame in frames[1:]:
        prev, prev_sg = est.previous, est.stream.sigma_gamma
        fast = est.estimate(frame)
        # the same frame the long way round, from the same state and windows
        gray = S.to_gray_float(frame.astype(np.float64))
        est.front_end.apply_window(gray)
        P = est.front_end.power_spectrum(gray)
        band = est.front_end.band
        polar = S.polar_spectrum(P, band.grid)
        white = S.whiten_rings(polar, med=S.ring_medians(polar))
        slow = stage.ridges(FullSpectrum(white, band), band, est.vc, prev, prev_sg,
                            windows=stage.constraint_windows(est.vc, prev, prev_sg)).result
        assert fast.valid and slow.valid
        assert fast.n_points == slow.n_points
        assert fast.u == pytest.approx(slow.u, rel=1e-6) and fast.v == pytest.approx(slow.v, rel=1e-6, abs=1e-9)
        assert fast.sigma_u == pytest.approx(slow.sigma_u, rel=1e-6)
        assert fast.quality == pytest.approx(slow.quality, rel=1e-6)


def test_ridge_points_windows_match_ridge_points(render):
    """Both windows' ridge points in one pass are ridge_points' on the full whitened spectrum."""
    import cv2

    from mmbvel.estimator import _spectrum as S

    frame = render("polyhaven_asphalt_02", 55.0, -2.0, seed=3)
    est = Estimator(25.0, "combined")
    est.estimate(frame)
    gray = S.to_gray_float(frame) * est.front_end.window
    P = est.front_end.power_spectrum(gray)
    grid = est.front_end.band.grid
    polar = S.polar_spectrum(P, grid)
    med = S.ring_medians(polar)
    white = S.whiten_rings(polar, med=med)
    # windows of different widths, one too narrow for any point
    windows = [(-1.2, -0.95), (1.0, 1.3), (0.2, 0.205)]
    slices, n = S.window_columns(grid, windows)
    cols = np.concatenate([np.r_[a:b, [b - 1] * (n - (b - a))] for a, b in slices]).astype(np.intp)
    samples = cv2.remap(P, np.ascontiguousarray(grid.map_x[:, cols]), np.ascontiguousarray(grid.map_y[:, cols]),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    sampled = (samples / med).reshape(grid.rho.size, len(windows), n)
    *arrays, counts = S.ridge_points_windows(sampled, grid, windows, margin=6.0)
    start = 0
    for (lo, hi), c in zip(windows, counts):
        ref = S.ridge_points(white, grid, lo, hi, margin=6.0)
        assert c == ref[0].size
        # the same points; their sub-bin directions to the rounding of float32 logs (the compiled lanes take C's
        # logf, whose last bit can differ from numpy's: the offset divides by a second difference of them)
        for got, want in zip(arrays, ref):
            np.testing.assert_allclose(got[start : start + c], want, rtol=1e-6, atol=0)
        start += c
    assert counts[0] >= 10 and counts[1] >= 10 and counts[2] == 0


def _profile(theta, *bumps):
    """An angular profile of 1 with a Gaussian bump (1 degree sigma) of height ``h`` at each ``(degrees, h)``."""
    return 1.0 + sum(h * np.exp(-0.5 * ((theta - math.radians(t0)) / math.radians(1.0)) ** 2) for t0, h in bumps)


def test_a_rival_direction_as_strong_as_a_ridge_makes_the_frame_ambiguous():
    """The ambiguity score is the strongest rival's height over the ridge's, on the ridge's side only."""
    from mmbvel.estimator._profile import ambiguity as _ambiguity

    theta = np.linspace(-np.pi / 2, np.pi / 2, 360, endpoint=False)
    ridges = (math.radians(-60.0), math.radians(55.0))
    clean = ((-60.0, 5.0), (55.0, 5.0))
    assert _ambiguity(_profile(theta, *clean), theta, ridges) < 0.05
    # a grid line on the up-stroke's side, 90 % of the ridge's height: ambiguous
    assert _ambiguity(_profile(theta, *clean, (-40.0, 4.5)), theta, ridges) == pytest.approx(0.9, abs=0.05)
    # zebra stripes (a line at theta = 0) are left to the seeds, not counted as a rival
    assert _ambiguity(_profile(theta, *clean, (0.0, 20.0)), theta, ridges) < 0.05


def test_rival_directions_are_the_strongest_rival_on_each_side_above_the_level():
    from mmbvel.estimator._profile import rival_directions

    theta = np.linspace(-np.pi / 2, np.pi / 2, 360, endpoint=False)
    ridges = (math.radians(-60.0), math.radians(55.0))
    profile = _profile(theta, (-60.0, 5.0), (55.0, 5.0), (-40.0, 4.5), (-20.0, 3.6), (30.0, 2.0))
    up, down = rival_directions(profile, theta, ridges, 0.65)
    assert math.degrees(up[0]) == pytest.approx(-40.0, abs=0.6)  # the stronger of the two rivals beside it
    assert 0.5 < math.degrees(up[1]) < 2.5  # its half-width at half height (1.18 deg for this bump, smoothed)
    assert down is None  # 40 % of the ridge's height: below the level
    assert rival_directions(profile, theta, ridges, 0.3)[1][0] == pytest.approx(math.radians(30.0), abs=0.01)


def test_cam_model_fits_an_unlocked_stroke(textures):
    """stroke='cam' fits the turn share and the stroke's phase: a cam out of phase with the exposure reads right."""
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    sensor = SensorConfig(vc=25.0, noise_sigma=2.0, profile="cam", turn_fraction=0.12, phase=0.3).with_half_stroke(40.0)
    errs = {"triangle": [], "cam": []}
    # eight frames: one unlocked frame reads up to 1 km/h either way (the phase's rival optima), so a mean of
    # three moves by 0.5 km/h with a grey level's rounding in the render
    for k in range(8):
        rng = np.random.default_rng(200 + k)
        frame = render_frame(textures["polyhaven_asphalt_floor"], sensor,
                             MotionState(u=60.0, v=-2.0, origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
        for stroke in errs:
            r = Estimator(25.0, stroke=stroke).estimate(frame)
            assert r.valid, r.error
            errs[stroke].append(r.u - 60.0)
    assert np.mean(errs["triangle"]) > 0.6  # the turn's fan: about +1.5 %
    assert abs(np.mean(errs["cam"])) < 0.5 * np.mean(errs["triangle"])


def test_a_known_turn_share_reads_an_unlocked_cam_closer(textures):
    """stroke='cam' with the cam's turn_share: only the phase is fitted, and u comes out closer than with both fitted."""
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    rng = np.random.default_rng(41)
    errs = {None: [], "known": []}
    # 24 frames: knowing the share gains about 15 % of the error on average, which eight frames leave to chance
    for k in range(24):
        turn, phase = rng.uniform(0.05, 0.2), rng.uniform(0, 1)
        sensor = SensorConfig(vc=25.0, noise_sigma=3.0, profile="cam", turn_fraction=turn, phase=phase).with_half_stroke(35.0)
        u = rng.uniform(30, 90)
        frame = render_frame(textures["polyhaven_asphalt_02"], sensor,
                             MotionState(u=u, v=1.0, origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
        for key, got in errs.items():
            r = Estimator(25.0, stroke="cam", turn_share=turn if key else None).estimate(frame)
            assert r.valid, r.error
            assert abs(r.u - u) < 3 * r.sigma_u
            got.append(abs(r.u - u) / u)
    assert np.mean(errs["known"]) < np.mean(errs[None])
    with pytest.raises(ValueError, match="needs stroke='cam'"):
        Estimator(25.0, turn_share=0.1)
    with pytest.raises(ValueError, match=r"turn_share \(a cam's turn fraction\) must be in \[0, 0.45\)"):
        Estimator(25.0, stroke="cam", turn_share=0.5)
    with pytest.raises(ValueError, match="turn_share must be a number"):
        Estimator(25.0, stroke="cam", turn_share="wide")


def test_a_stroke_phase_and_its_mirror_give_one_spectrum():
    """|K|^2 of phase phi equals that of 0.5 - phi (the path turned by 180 deg), which halves the phases to try."""
    from mmbvel.estimator import _model as M
    from mmbvel.estimator._cam import canonical_phase as _canonical_phase

    rng = np.random.default_rng(2)
    kx, ky = rng.uniform(0, 0.5, 500), rng.uniform(-0.5, 0.5, 500)
    for phase, turn in ((0.1, 0.0), (0.2, 0.12), (0.65, 0.05), (0.9, 0.2)):
        a = M.psf_power(kx, ky, 30.0, 3.0, 25.0, *M.stroke_pieces(phase, turn, n_turn=6))
        b = M.psf_power(kx, ky, 30.0, 3.0, 25.0, *M.stroke_pieces(0.5 - phase, turn, n_turn=6))
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9 * a.max())
        assert 0.25 <= _canonical_phase(phase) <= 0.75
        assert _canonical_phase(phase) == pytest.approx(_canonical_phase(0.5 - phase))
    # but not phi + 0.5
    c = M.psf_power(kx, ky, 30.0, 3.0, 25.0, *M.stroke_pieces(0.6, 0.1, n_turn=6))
    assert np.abs(c - M.psf_power(kx, ky, 30.0, 3.0, 25.0, *M.stroke_pieces(0.1, 0.1, n_turn=6))).max() > 0.1 * c.max()


def test_a_stream_starts_from_the_last_half_stroke_and_notices_a_new_sensor(textures):
    """spectral-fit on a stream reuses the last frame's H; a different sensor (H) gets the full search.

    Either way the answer is the one a fresh Estimator gives, to well within sigma.
    """
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    tex = textures["polyhaven_asphalt_floor"]
    frames = []
    for j, hs in enumerate((40.0, 40.0, 40.0, 25.0, 25.0, 55.0)):
        rng = np.random.default_rng(200 + j)
        sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(hs)
        u = 45.0 + 3.0 * j
        frames.append((u, hs, render_frame(tex, sensor, MotionState(u=u, v=1.5, origin=(40.0 * j, 9.0 * j)), rng=rng)))
    stream = Estimator(25.0)
    for u, hs, frame in frames:
        r = stream.estimate(frame)
        single = Estimator(25.0)
        fresh = single.estimate(frame)
        assert r.valid and fresh.valid, (r.error, fresh.error)
        assert abs(r.u - u) < max(3 * r.sigma_u, 0.01 * u)
        assert abs(r.u - fresh.u) < 0.5 * r.sigma_u
        # (the fitted H of long, narrow ridges runs 10-20 % off the true stroke; u hardly depends on it)
        assert stream.stream.half_stroke == pytest.approx(single.stream.half_stroke, rel=0.1)
    # a new vc at a fixed exposure scales the stroke's amplitude
    h = stream.stream.half_stroke
    stream.set_modulation_speed(50.0)
    assert stream.stream.half_stroke == pytest.approx(2 * h)
    stream.reset()
    assert stream.stream.half_stroke is None


def test_a_stream_reads_the_fine_fits_samples_again_while_its_ridges_stay_put(textures):
    """On a stream the fine fit takes the last frame's samples again while its strips move by under 10 % of
    their width, and picks new ones when the V moves; the answers agree with fitting fresh samples."""
    from mmbvel.estimator import EstimatorConfig, FitConfig
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    tex = textures["polyhaven_asphalt_02"]
    sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(40.0)
    rng = np.random.default_rng(17)
    speeds = (50.0, 50.0, 50.0, 50.0, 70.0, 70.0)
    frames = [render_frame(tex, sensor, MotionState(u=u, v=2.0, origin=(31.0 * j, 7.0 * j)), rng=rng)
              for j, u in enumerate(speeds)]
    stream = Estimator(25.0)
    kept, results = [], []
    for frame in frames:
        r = stream.estimate(frame)
        assert r.valid, r.error
        results.append(r)
        kept.append(stream.fit_stage.selector.cached_indices)  # the flat indices of the fine fit's samples
    assert not kept[0].flags.writeable  # shared between frames: nothing may write into them
    reused = [kept[j] is kept[j - 1] for j in range(1, len(kept))]
    assert sum(reused[:3]) >= 2  # the same speed: (mostly) the same samples
    assert not reused[3]  # 50 -> 70 km/h: the ridges moved, new samples
    # the same stream with fresh samples every frame gives the same answers, well within sigma
    fresh = Estimator(25.0, config=EstimatorConfig(fit=FitConfig(reuse=-1.0)))
    for frame, u, b in zip(frames, speeds, results):
        a = fresh.estimate(frame)
        assert a.valid, a.error
        assert abs(a.u - b.u) < 0.5 * a.sigma_u and abs(a.v - b.v) < 0.5 * a.sigma_v
        assert abs(b.u - u) < 3 * b.sigma_u
    assert fresh.fit_stage.selector.cached_indices is not kept[-1]


def test_a_stream_skips_the_ridge_stage_while_its_fit_settles_and_runs_it_every_8th_frame(textures):
    """On a smooth stream spectral-fit fits most frames from the last frame's V without the ridge stage
    (n_points (0, 0)), never more than StreamConfig.track_full_every - 1 in a row, and reads what a fresh
    Estimator reads, well within sigma; reset() and a stopped modulation send frames down the full path."""
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    tex = textures["polyhaven_asphalt_floor"]
    sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(40.0)
    rng = np.random.default_rng(23)
    speeds = [40.0 + 0.3 * j for j in range(20)]  # 0.3 km/h a frame: 0.25 g at 30 frames/s
    frames = [render_frame(tex, sensor, MotionState(u=u, v=1.5, origin=(37.0 * j, 5.0 * j)), rng=rng)
              for j, u in enumerate(speeds)]
    stream = Estimator(25.0)
    tracked, diffs, run, longest = [], [], 0, 0
    for frame, u in zip(frames, speeds):
        r = stream.estimate(frame)
        fresh = Estimator(25.0).estimate(frame)
        assert r.valid and fresh.valid, (r.error, fresh.error)
        skipped = r.n_points == (0, 0)
        tracked.append(skipped)
        run = run + 1 if skipped else 0
        longest = max(longest, run)
        assert abs(r.u - u) < 3 * r.sigma_u and abs(r.v - 1.5) < 3 * r.sigma_v
        # (the two fits start apart and stop once a step is under 1 sigma: on the benchmark's ideal
        # frames they differ by 0.2 sigma on average, by 0.9 at the 99th percentile)
        assert abs(r.u - fresh.u) < 1.2 * fresh.sigma_u and abs(r.v - fresh.v) < 1.2 * fresh.sigma_v
        diffs.append(abs(r.u - fresh.u) / fresh.sigma_u)
        assert 0.5 < r.sigma_u / fresh.sigma_u < 1.5
        assert 0.0 <= r.quality <= 1.0
    assert not tracked[0]  # a stream's first frame has nothing to start from
    assert sum(tracked) >= 10
    assert np.mean(diffs) < 0.4
    assert longest <= stream.config.stream.track_full_every - 1
    # reset() forgets the last frame: the next one takes the full path
    stream.reset()
    assert stream.estimate(frames[0]).n_points != (0, 0)
    # the modulation stops (a plain motion blur at the same exposure): no number, tracked or not
    plain = SensorConfig(vc=1e-3, exposure=sensor.exposure, noise_sigma=2.0)
    for j in range(4):
        r = stream.estimate(render_frame(tex, plain, MotionState(u=45.0, v=1.5, origin=(37.0 * j, 300.0)), rng=rng))
        assert not r.valid and r.error


def test_a_frame_seen_alone_is_fitted_close_to_its_optimum(textures):
    """Fisher scoring converges linearly here, so a fit without a previous frame takes two more steps: it
    lands nearer the fit run to convergence (8 steps) than two steps do, within a fraction of sigma."""
    from mmbvel.estimator import EstimatorConfig, FitConfig
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    rng = np.random.default_rng(31)
    frames = []
    for name in ("polyhaven_asphalt_02", "polyhaven_asphalt_floor", "skimage_gravel", "polyhaven_aerial_asphalt_01"):
        for _ in range(2):
            sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(float(rng.uniform(25, 55)))
            u, v = float(rng.uniform(25, 90)), float(rng.uniform(-4, 4))
            frames.append(render_frame(textures[name], sensor, MotionState(u=u, v=v, origin=tuple(rng.uniform(0, 900, 2))),
                                       rng=rng))

    def read(recentre, iterations):
        config = EstimatorConfig(fit=FitConfig(recentre=recentre, iterations=iterations))
        return [Estimator(25.0, config=config).estimate(f) for f in frames]

    default = read(FitConfig().recentre, FitConfig().iterations)
    two = read(False, 2)
    converged = read(False, 8)  # run to convergence on the first strips (the default's refit takes new ones)
    assert all(r.valid for r in default + two + converged)
    off_default = np.mean([abs(a.u - c.u) / c.sigma_u for a, c in zip(default, converged)])
    off_two = np.mean([abs(a.u - c.u) / c.sigma_u for a, c in zip(two, converged)])
    # (measured: 0.26 against 0.41 sigma; the refit's new strips keep it from landing on the same optimum)
    assert off_default < 0.35
    assert off_default < 0.8 * off_two


def test_a_stream_from_a_cam_is_told_from_an_ideal_stroke(textures):
    """turn_check flags a cam's rounded turns over a stream (one check a frame here), not an ideal stroke's;
    reset() keeps the checks (they describe the sensor), a new frame size starts afresh."""
    from mmbvel.estimator import EstimatorConfig, TurnCheckConfig
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    every_frame = EstimatorConfig(turn_check=TurnCheckConfig(every=1))
    tex = textures["polyhaven_asphalt_floor"]

    def stream(profile, turn, seed):
        rng = np.random.default_rng(seed)
        sensor = SensorConfig(vc=25.0, noise_sigma=2.0, profile=profile, turn_fraction=turn).with_half_stroke(35.0)
        est = Estimator(25.0, config=every_frame)
        for j in range(14):
            frame = render_frame(tex, sensor, MotionState(u=float(rng.uniform(30, 90)), v=float(rng.uniform(-4, 4)),
                                                          origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
            est.estimate(frame)
        return est

    cam = stream("cam", 0.15, 3)
    check = cam.turn_check
    assert check.checks >= 10 and check.rounded, check
    ideal = stream("triangle", 0.0, 3)
    check = ideal.turn_check
    assert check.checks >= 10 and not check.rounded and check.mean_z < 1.0, check
    cam.reset()
    assert cam.turn_check.checks >= 10
    small = SensorConfig(vc=25.0, noise_sigma=2.0, shape=(96, 128)).with_half_stroke(20.0)
    cam.estimate(render_frame(tex, small, MotionState(u=50.0, v=1.0), rng=np.random.default_rng(0)))
    assert cam.turn_check.checks == 1  # the earlier ones are gone; this frame is its own first check
    # the cam's own model does not check: it models the turn
    assert Estimator(25.0, stroke="cam", config=every_frame).turn_check.checks == 0


def _scratch(frame, angle_deg, contrast=-40.0, seed=0):
    """A sharp straight line across the frame (a scratch on the lens: it does not move with the ground)."""
    import cv2

    rng = np.random.default_rng(seed)
    out = frame.astype(np.float32)
    h, w = out.shape
    c = np.array([w / 2 + rng.uniform(-30, 30), h / 2 + rng.uniform(-20, 20)])
    d = np.array([math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))]) * 2 * w
    cv2.line(out, tuple(int(x) for x in c - d), tuple(int(x) for x in c + d), float(out.mean() + contrast), 2, cv2.LINE_AA)
    return np.clip(out, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("angle", [20.0, 50.0, 110.0, 140.0])
def test_a_scratched_lens_is_masked_and_the_v_beside_it_measured(render, angle):
    """A sharp line (not blurred: fixed on the lens) outshines the ridges; it is masked, not taken for one."""
    u = 45.0
    frame = _scratch(render("polyhaven_asphalt_02", u, 2.0, half_stroke=40.0, seed=int(angle)), angle, seed=int(angle))
    est = Estimator(25.0)
    r = est.estimate(frame)
    assert r.valid, r.error
    # the ridge stage's own outcome on the frame: the V beside a masked line
    spectrum = Estimator(25.0).front_end.spectrum(frame)
    assert len(est.ridge_stage.run(spectrum.P, spectrum.band, 25.0, None).lines) >= 1
    assert abs(r.u - u) < max(3 * r.sigma_u, 0.015 * u)
    assert abs(r.v - 2.0) < 0.8


def test_sharp_frames_and_plain_blurs_are_not_a_v(textures):
    """No modulation: a nearly sharp frame (short exposure) or a plain blur, with or without a scratch, is invalid.

    (A sharp texture's speckle used to read as a flat V at 150-200 km/h.)
    """
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    for k, (u, exposure) in enumerate(((10.0, 0.006), (10.0, 0.012), (80.0, 0.012))):
        sensor = SensorConfig(vc=1e-3, exposure=exposure, noise_sigma=2.0)
        for name in ("polyhaven_asphalt_02", "skimage_gravel"):
            rng = np.random.default_rng(40 + k)
            frame = render_frame(textures[name], sensor, MotionState(u=u, v=0.0, origin=(250.0, 310.0)), rng=rng)
            for f in (frame, _scratch(frame, 35.0 + 20 * k, seed=k)):
                r = Estimator(25.0).estimate(f)
                assert not r.valid, (name, u, exposure, r)
                assert r.error


def test_cam_sigma_includes_the_stroke_choice(textures, spy):
    """stroke='cam' picks a turn and phase among candidates; sigma_u carries the spread of their slopes."""
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    sensor = SensorConfig(vc=25.0, noise_sigma=4.0, profile="cam", turn_fraction=0.15, phase=0.2).with_half_stroke(35.0)
    rng = np.random.default_rng(8)  # (seed 7 reads as ambiguous on the periodic spectrum: 1 of 8 seeds is, as 1 was before)
    frame = render_frame(textures["polyhaven_asphalt_02"], sensor,
                         MotionState(u=50.0, v=1.0, origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
    est = Estimator(25.0, stroke="cam")
    spreads = spy(est.fit_stage, "fit_stroke", lambda out: out.variance)
    r = est.estimate(frame)
    assert r.valid, r.error
    var_u, var_v = spreads[0]
    assert var_u > 0 and var_v > 0 and math.isfinite(var_u)
    # sigma is at least the spread of the candidates (added in quadrature to the fit's own)
    assert r.sigma_u >= 25.0 * math.sqrt(var_u) * (1 - 1e-9)
    assert r.sigma_v >= 25.0 * math.sqrt(var_v) * (1 - 1e-9)
    # the spread is the frame's own: the next frame's sigma holds the spread of its own candidates
    r2 = est.estimate(render_frame(textures["polyhaven_asphalt_02"], sensor,
                                   MotionState(u=52.0, v=1.0, origin=tuple(rng.uniform(0, 900, 2))), rng=rng))
    assert r2.valid, r2.error
    assert len(spreads) == 2 and spreads[1] != spreads[0]
    assert r2.sigma_u >= 25.0 * math.sqrt(spreads[1][0]) * (1 - 1e-9)


@pytest.mark.parametrize("seed", [0, 1, 4])
def test_a_cam_model_searches_its_own_half_stroke(textures, seed):
    """The triangle fitted to a cam's frame takes it for a shorter stroke; the cam's model must not start there.

    (Started from the triangle's H, the cam's fit stopped short, at 15-25 px
    for this 40 px stroke, and u came out biased: -0.54 % on the mechanism
    scenario with each frame's true turn and phase.)
    """
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    rng = np.random.default_rng(seed)
    sensor = SensorConfig(vc=25.0, noise_sigma=3.0, profile="cam", turn_fraction=0.2, phase=0.25).with_half_stroke(40.0)
    frame = render_frame(textures["polyhaven_asphalt_02"], sensor,
                         MotionState(u=60.0, v=1.5, origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
    est = Estimator(25.0, stroke="cam", turn_share=0.2)
    starts = []
    orig = est.fit_stage.fit_stroke

    def spy(*a, **k):
        starts.append(a[1])  # the triangle's (U, V, H)
        return orig(*a, **k)

    est.fit_stage.fit_stroke = spy
    r = est.estimate(frame)
    assert r.valid, r.error
    assert starts[0][2] < 26.0  # the premise: the triangle's H is short
    h = est.stream.half_stroke
    assert abs(h / 40.0 - 1.0) < 0.25, h  # the cam's own fit's H
    assert abs(r.u - 60.0) < 2.0 * r.sigma_u and abs(r.u - 60.0) < 0.6, r


def test_a_known_turn_share_always_takes_a_cam_candidate(textures):
    """With the cam's share given the frame is a cam's: the triangle does not compete; without one it does."""
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    rng = np.random.default_rng(2)
    sensor = SensorConfig(vc=25.0, noise_sigma=3.0, profile="cam", turn_fraction=0.15, phase=0.3).with_half_stroke(35.0)
    frame = render_frame(textures["polyhaven_asphalt_02"], sensor,
                         MotionState(u=45.0, v=-1.0, origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
    est = Estimator(25.0, stroke="cam", turn_share=0.15)
    args = []
    orig = est.fit_stage.fit_stroke

    def spy(*a, **k):
        args.append(a)
        return orig(*a, **k)

    est.fit_stage.fit_stroke = spy
    assert est.estimate(frame).valid
    samples, uvh, _ = args[0]
    # a triangle that explained the frame beyond any candidate...
    best, tried = est.fit_stage.cam_candidates(samples, uvh, math.inf, 0.15)
    assert best[1] is not None and best[1][1] == 0.15 and len(tried) >= 5  # ...loses to the known cam
    best, tried = est.fit_stage.cam_candidates(samples, uvh, math.inf, None)
    assert best[1] is None and tried[0][0] == math.inf  # the share unknown: the triangle stands


@pytest.mark.parametrize("name, seed", [("polyhaven_asphalt_04", 2), ("polyhaven_asphalt_track", 6)])
def test_a_noisy_frame_with_too_few_ridge_points_is_seeded_from_the_angular_profile(name, seed):
    """Noise sigma 6: too few ridge points stand out, but the profile holds the ridge and the fit measures it.

    (Such frames were invalid: "the up-stroke ridge was not found".) The
    quality says the evidence is weak. Of 96 such frames (every photo,
    seeds 0-7), the ridge stage alone gave up on 33; 7 of them are seeded
    this way, all within 3 sigma; these are two of them.
    """
    from mmbvel.sim import MotionState, SensorConfig, load_texture, render_frame

    rng = np.random.default_rng(seed)
    u, v = rng.uniform(30, 80), rng.uniform(-3, 3)
    sensor = SensorConfig(vc=25.0, noise_sigma=6.0).with_half_stroke(35.0)
    frame = render_frame(load_texture(name), sensor,
                         MotionState(u=u, v=v, origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
    r = Estimator(25.0).estimate(frame)
    assert r.valid, r.error
    assert min(r.n_points) < 4  # the ridge stage alone would have given up
    assert abs(r.u - u) < 3 * r.sigma_u
    assert abs(r.v - v) < 3 * r.sigma_v
    assert r.quality < 0.1
    # the ridge stage's own verdict on the same frame
    assert not Estimator(25.0, "ridge").estimate(frame).valid


@pytest.mark.parametrize("name, u, exposure", [
    ("polyhaven_asphalt_floor", 40.0, 0.012),  # read as a V at 180 km/h: the plain blur explained it better
    ("polyhaven_brushed_concrete", 120.0, 0.008),  # at 149 km/h, likewise
    ("skimage_gravel", 20.0, 0.004),  # at 68 km/h with v = -24 (one arm along x: a ridge on the omega_y axis)
    ("polyhaven_aerial_asphalt_01", 5.0, 0.008),  # at 247 km/h, likewise
])
def test_plain_blurs_once_read_as_a_v_are_invalid(name, u, exposure):
    """No modulation (vc = 0): a plain blur, with and without a scratch, is not a V, however the speckle falls."""
    from mmbvel.sim import MotionState, SensorConfig, list_textures, load_texture, render_frame

    ti = list_textures().index(name)
    ui = (5.0, 20.0, 40.0, 80.0, 120.0).index(u)
    ei = (0.004, 0.008, 0.012).index(exposure)
    rng = np.random.default_rng([ti, ui, ei])
    sensor = SensorConfig(vc=1e-3, exposure=exposure, noise_sigma=2.0)
    frame = render_frame(load_texture(name), sensor, MotionState(u=u, v=0.0, origin=tuple(rng.uniform(100, 600, 2))),
                         rng=rng)
    for f in (frame, _scratch(frame, float(rng.uniform(0, 180)), seed=ti)):
        r = Estimator(25.0).estimate(f)
        assert not r.valid, (r.u, r.v)
        assert r.error


def test_heavy_jpeg_does_not_read_as_a_standstill():
    """Quality 30: the 8 x 8 block grid puts a line along omega_x; a crawl is never read from it, a V may be."""
    import cv2

    from mmbvel.estimator import _spectrum as S
    from mmbvel.sim import MotionState, SensorConfig, list_textures, load_texture, render_frame

    rng = np.random.default_rng(5)
    texs = list_textures()
    n_wrong = n_valid = 0
    for k in range(12):
        u, v = rng.uniform(3, 12), rng.uniform(-5, 5)
        sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(rng.uniform(20, 60))
        f = render_frame(load_texture(texs[k % len(texs)]), sensor,
                         MotionState(u=u, v=v, origin=tuple(rng.uniform(0, 1024, 2))), rng=rng)
        assert S.blockiness(f) < 1.1  # uncompressed
        g = cv2.imdecode(cv2.imencode(".jpg", f, [cv2.IMWRITE_JPEG_QUALITY, 30])[1], cv2.IMREAD_GRAYSCALE)
        assert S.blockiness(g) > 3.0
        r = Estimator(25.0).estimate(g)
        if r.valid:
            n_valid += 1
            n_wrong += abs(r.u - u) > 3 * r.sigma_u + 0.2
        else:
            assert r.error
    assert n_wrong == 0, (n_wrong, n_valid)


def _jpeg(frame, quality):
    import cv2

    return cv2.imdecode(cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, quality])[1], cv2.IMREAD_GRAYSCALE)


def test_a_compressed_frame_is_fitted_on_a_band_that_ends_lower():
    """Quality 60 on one frame of every photo: the band for its blockiness keeps more frames right than the full band."""
    from mmbvel.estimator import EstimatorConfig, FrontEndConfig
    from mmbvel.sim import (
        MotionState,
        SensorConfig,
        list_textures,
        load_texture,
        render_frame,
    )

    rng = np.random.default_rng(1)
    cases = []
    for name in list_textures():
        u, v = rng.uniform(20, 90), rng.uniform(-4, 4)
        sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(rng.uniform(25, 50))
        f = render_frame(load_texture(name), sensor, MotionState(u=u, v=v, origin=tuple(rng.uniform(0, 900, 2))), rng=rng)
        cases.append((u, _jpeg(f, 60)))

    def n_right(config=None):
        n = 0
        for u, g in cases:
            r = Estimator(25.0, config=config).estimate(g)
            n += r.valid and abs(r.u - u) <= 3 * r.sigma_u
        return n

    adapted = n_right()
    full = n_right(EstimatorConfig(front_end=FrontEndConfig(jpeg_bands=())))
    assert adapted >= 9 and adapted >= full + 3, (adapted, full)  # measured: 10 against 6


def test_the_band_follows_the_compression_and_a_stream_checks_it_now_and_then(textures):
    from mmbvel.estimator import FrontEndConfig
    from mmbvel.sim import MotionState, SensorConfig, render_frame

    rng = np.random.default_rng(3)
    sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(35.0)
    frame = render_frame(textures["polyhaven_asphalt_02"], sensor, MotionState(u=50.0, v=1.0, origin=(300.0, 200.0)), rng=rng)
    est = Estimator(25.0)
    assert est.estimate(frame).valid
    assert est.front_end.band.rho_max == est.rho_max  # uncompressed: the full band
    assert Estimator(25.0).estimate(_jpeg(frame, 85)).valid
    for quality, rho in ((85, 0.35), (50, 0.3)):
        e = Estimator(25.0)
        e.estimate(_jpeg(frame, quality))
        assert e.front_end.band.rho_max == rho, (quality, e.front_end.band.rho_max)
    # on a stream the compression is checked every FrontEndConfig.jpeg_check_every frames, and after a reset
    est.estimate(_jpeg(frame, 50))
    assert est.front_end.band.rho_max == est.rho_max
    for _ in range(FrontEndConfig().jpeg_check_every - 2):
        est.estimate(_jpeg(frame, 50))
    assert est.front_end.band.rho_max == est.rho_max
    est.estimate(_jpeg(frame, 50))
    assert est.front_end.band.rho_max == 0.3
    est.reset()
    est.estimate(frame)
    assert est.front_end.band.rho_max == est.rho_max


def test_a_frame_taken_in_a_steady_turn_is_read_at_the_velocity_of_its_centre():
    """The ground turns at -3 rad/s during the exposure and passes the image centre at (40, 1.5) km/h throughout.

    The default reads v there within the spread the turn's field across the frame adds (about 0.15 km/h here).
    Translating the view at (u, v) while turning it, as the renderer did before, puts the centre's mean velocity
    w u T / 2 = 0.69 km/h away along y, and the same frames then read v that far off.
    """
    from mmbvel import sim

    tex = sim.load_texture("polyhaven_asphalt_02")
    sensor = sim.SensorConfig(noise_sigma=2.0).with_half_stroke(40.0)
    u, v, w = 40.0, 1.5, -3.0
    assert abs(w) * u * sensor.exposure / 2 > 0.65
    errors = []
    for i, origin in enumerate([(300.5, 400.25), (820.0, 130.0), (90.0, 650.0)]):
        frame = sim.render_frame(tex, sensor, sim.MotionState(u=u, v=v, yaw_rate=w, origin=origin), rng=i)
        r = Estimator(vc=25.0).estimate(frame)
        assert r.valid
        errors.append(r.v - v)
    assert abs(np.mean(errors)) < 0.25, errors


def test_the_methods_are_registered_objects_behind_their_names():
    """METHODS stays a tuple of names (argparse choices, loops); METHOD_REGISTRY holds what each method does."""
    from mmbvel.estimator import METHOD_REGISTRY

    assert isinstance(METHODS, tuple) and all(isinstance(m, str) for m in METHODS)
    assert tuple(METHOD_REGISTRY) == METHODS
    assert METHOD_REGISTRY["combined"].constrained and METHOD_REGISTRY["combined"].weighted
    assert METHOD_REGISTRY["spectral-fit"].model_fit and METHOD_REGISTRY["spectral-fit"].seeded
    assert not any(METHOD_REGISTRY[m].seeded for m in ("regression", "constrained", "weighted", "combined"))
    assert Estimator(25.0, "ridge").fit_stage is None and Estimator(25.0).fit_stage is not None


def test_a_stroke_value_and_its_older_spelling_give_the_same_estimate(render):
    """LockedCam(s) is stroke=s, UnlockedCam(s) is stroke='cam', turn_share=s: the same result, the same attributes."""
    from mmbvel.estimator import TRIANGLE, LockedCam, UnlockedCam, as_stroke

    frame = render("polyhaven_asphalt_02", 45.0, 1.0, half_stroke=35.0, seed=2, profile="cam", turn_fraction=0.12)
    for old, value in ((dict(stroke=0.12), LockedCam(0.12)), (dict(stroke="cam", turn_share=0.12), UnlockedCam(0.12)),
                       (dict(stroke="triangle"), TRIANGLE)):
        a, b = Estimator(25.0, **old), Estimator(25.0, stroke=value)
        assert a.stroke_model == b.stroke_model == value
        assert (a.stroke, a.turn_share) == (b.stroke, b.turn_share)
        assert a.estimate(frame) == b.estimate(frame)
    # the default is the triangle, but this frame's rounded turns send it to the cam's model (CamConfig.fallback_z)
    default = Estimator(25.0)
    assert default.stroke_model == TRIANGLE
    assert abs(default.estimate(frame).u - 45.0) < abs(Estimator(25.0, stroke="triangle").estimate(frame).u - 45.0)
    assert Estimator(25.0, stroke=LockedCam(0.12)).stroke == 0.12 and Estimator(25.0, stroke=0.12).turn_share is None
    assert Estimator(25.0, stroke=UnlockedCam()).stroke == "cam"
    assert as_stroke("cam") == UnlockedCam(None)
    with pytest.raises(ValueError, match=r"turn_share \(a cam's turn fraction\)"):
        LockedCam(0.5)
    with pytest.raises(ValueError, match="carries its own share"):
        Estimator(25.0, stroke=UnlockedCam(0.1), turn_share=0.1)


def test_a_cam_a_quarter_period_off_falls_back_with_the_further_phases_score_tests(spy):
    """A cam whose exposure starts 0.28 of a period in: the phase-0 test for rounded turns misses it, and without
    CamConfig.fallback_phases the triangle reads u 12 % fast; their quarter-period test sends the frame to the cam's
    model (2 % fast). A painted lane line beside a triangle's V sets that test off too, but its cam takes the largest share
    tried, and the triangle's reading stands."""
    from dataclasses import replace

    from mmbvel.bench.accuracy import AccuracyCase, case_frames
    from mmbvel.estimator import EstimatorConfig

    # (cases of the accuracy bench's mechanism and markings scenarios)
    case = AccuracyCase(texture="polyhaven_asphalt_04", u=24.894196626586297, v=3.225403143760891,
                        half_stroke=30.100938824781693, noise_sigma=3.4121797136311174, seed=701723155, profile="cam",
                        turn_fraction=0.15919417487530985, phase=0.2800365242852004, scenario="mechanism")
    lane = AccuracyCase(texture="polyhaven_asphalt_track", u=52.137115750154, v=-3.606892996618326,
                        half_stroke=23.951732480170943, noise_sigma=2.0, seed=465194933, feature="lane",
                        scenario="markings")
    base = EstimatorConfig()
    assert base.cam.fallback_phases == (0.25, 0.75)
    phase_0 = replace(base, cam=replace(base.cam, fallback_phases=()))
    frame = next(iter(case_frames(case, frames=1)))
    plain = Estimator(25.0, config=phase_0).estimate(frame)
    fell_back = Estimator(25.0, config=base).estimate(frame)
    assert plain.valid and plain.u / case.u - 1.0 > 0.1
    assert fell_back.valid and abs(fell_back.u / case.u - 1.0) < 0.03
    frame = next(iter(case_frames(lane, frames=1)))
    est = Estimator(25.0, config=base)
    picks = spy(est._cam_stage, "fit", lambda outcome: outcome.pick)
    r = est.estimate(frame)
    assert picks and picks[0][1] == max(base.cam.turn_candidates)
    assert r == Estimator(25.0, config=phase_0).estimate(frame)
    assert abs(r.u / lane.u - 1.0) < 0.01


def test_a_frame_refused_beyond_the_vehicles_limits_is_not_fitted_again_as_a_cam():
    """A roll vibration (not modelled) bends a stream's second V beyond the vehicle's limits from the first: the
    frame is refused, and stays refused though its quarter-period test for rounded turns asks for a cam (whose V,
    fitted without the limits, read 35 km/h for 30, v 12 for 0)."""
    from mmbvel.bench.accuracy import AccuracyCase, case_frames

    # (a case of the accuracy bench's roll scenario)
    case = AccuracyCase(texture="polyhaven_brown_mud_rocks_01", u=30.0, v=0.0, half_stroke=34.432954791179846,
                        noise_sigma=2.0, seed=1695928855, roll_amplitude_deg=2.5822660857247772,
                        roll_frequency_hz=52.49963156104674, scenario="roll")
    est = Estimator(25.0)
    first, second = (est.estimate(f) for f in case_frames(case, frames=2))
    assert first.valid
    assert not second.valid and "beyond the vehicle's limits" in second.error


def test_a_stream_fallen_back_to_an_off_phase_cam_goes_on_with_its_stroke():
    """A cam locked a quarter-period off (0.28) with short turns: the first frame falls back to the cam's model; the
    next frames are fitted with the stroke it picked (CamConfig.track_off_phase), from its V (no ridge stage:
    n_points (0, 0)), where the triangle's full frames read u up to 2.6 % fast."""
    from dataclasses import replace

    from mmbvel.bench.accuracy import AccuracyCase, case_frames
    from mmbvel.estimator import EstimatorConfig

    # (a case of the accuracy bench's mechanism scenario)
    case = AccuracyCase(texture="polyhaven_asphalt_floor", u=88.2422, v=1.7595, half_stroke=39.0500, noise_sigma=2.4815,
                        seed=1069196023, profile="cam", turn_fraction=0.08721, phase=0.27528, scenario="mechanism")
    frames = list(case_frames(case, frames=3))
    base = EstimatorConfig()
    est = Estimator(25.0, config=base)
    alone = Estimator(25.0, config=replace(base, cam=replace(base.cam, track_off_phase=None)))
    going_on = [est.estimate(f) for f in frames]
    afresh = [alone.estimate(f) for f in frames]
    assert going_on[0] == afresh[0] and abs(going_on[0].u / case.u - 1.0) < 0.01
    for r in going_on[1:]:
        assert r.valid and r.n_points == (0, 0) and abs(r.u / case.u - 1.0) < 0.004
    assert afresh[1].valid and afresh[1].n_points != (0, 0)  # the triangle's full frame, and its track
    assert afresh[2].valid and afresh[2].u / case.u - 1.0 > 0.02


def test_a_roll_vibration_taken_for_a_cam_is_not_carried_on():
    """A roll of 1.4 deg at 171 Hz within the exposure (the paper's Fig. 13; not modelled) bends the V: a frame falls
    back to a cam and reads u at 15.5 km/h for 30. Its V barely stands out (quality under
    CamConfig.track_min_quality), so the next frame is not fitted from its pick and stays refused."""
    from dataclasses import replace

    from mmbvel.bench.accuracy import AccuracyCase, case_frames
    from mmbvel.estimator import EstimatorConfig

    # (a case of the accuracy bench's roll scenario)
    case = AccuracyCase(texture="polyhaven_aerial_asphalt_01", u=30.0, v=0.0, half_stroke=54.55773273368395,
                        noise_sigma=2.0, seed=902934794, roll_amplitude_deg=1.4135553523888,
                        roll_frequency_hz=170.7253742642332, scenario="roll")
    frames = list(case_frames(case, frames=3))
    base = EstimatorConfig()
    gated = list(map(Estimator(25.0, config=base).estimate, frames))
    ungated = Estimator(25.0, config=replace(base, cam=replace(base.cam, track_min_quality=0.0)))
    carried = [ungated.estimate(f) for f in frames]
    assert gated[1].valid and gated[1].quality < base.cam.track_min_quality and gated[1].u < 20.0
    assert not gated[2].valid and "ambiguous ridges" in gated[2].error
    assert carried[2].valid and carried[2].n_points == (0, 0) and carried[2].u < 20.0


def test_an_ambiguous_frame_alone_is_taken_as_a_cam_whose_turns_explain_its_rivals(spy):
    """A cam a quarter-period off fans its ridges into rival directions: seen alone, every candidate
    fits one V and the frame is refused; with CamConfig.rival_z its cam explains the rivals' samples far better than
    the triangle and is taken. A manhole cover's rivals explained by neither stay refused (its cam reads 8 % slow)."""
    from dataclasses import replace

    from mmbvel.bench.accuracy import AccuracyCase, case_frames
    from mmbvel.estimator import EstimatorConfig
    from mmbvel.estimator import _estimator as E

    gains = spy(E, "rivals_explained")
    base = EstimatorConfig()
    on = replace(base, cam=replace(base.cam, rival_z=1.0))
    cam = AccuracyCase(texture="procedural", u=18.7293, v=3.3858, half_stroke=27.0808, noise_sigma=2.5943,
                       seed=1375851476, profile="cam", turn_fraction=0.07241, phase=0.74466, scenario="mechanism")
    manhole = AccuracyCase(texture="polyhaven_asphalt_04", u=25.1548020236971, v=3.8470539738207634,
                           half_stroke=32.10293145850525, noise_sigma=2.0, seed=1680714601, feature="manhole",
                           scenario="markings")
    for case, taken in ((cam, True), (manhole, False)):
        frame = next(iter(case_frames(case, frames=1)))
        refused = Estimator(25.0, config=base).estimate(frame)
        assert not refused.valid and "ambiguous ridges" in refused.error
        gains.clear()
        r = Estimator(25.0, config=on).estimate(frame)
        assert len(gains) == 1
        if taken:
            assert gains[0] > 2 * on.cam.rival_gain
            assert r.valid and abs(r.u / case.u - 1.0) < 0.01
        else:
            assert gains[0] < on.cam.rival_gain
            assert r == refused


def test_the_configuration_is_typed_frozen_and_reaches_every_estimator(render):
    """Estimator(config=...) and estimate(config=...) take it; config_context sets the default of Estimators built in it."""
    import dataclasses

    from mmbvel.estimator import EstimatorConfig, FitConfig, TurnCheckConfig, config_context, default_config

    cfg = EstimatorConfig(fit=FitConfig(iterations=3))
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.fit.iterations = 4
    assert Estimator(25.0).config == EstimatorConfig() == default_config()
    assert Estimator(25.0, config=cfg).config is cfg
    with config_context(cfg):
        assert Estimator(25.0).config is cfg and default_config() is cfg
    assert Estimator(25.0).config == EstimatorConfig()
    frame = render("skimage_gravel", 40.0, 1.0, seed=3)
    assert estimate(frame, 25.0, config=cfg) == Estimator(25.0, config=cfg).estimate(frame)
    assert estimate(frame, 25.0, config=EstimatorConfig()) == estimate(frame, 25.0)
    with pytest.raises(TypeError, match="EstimatorConfig"):
        Estimator(25.0, config={"fit": {}})
    with pytest.raises(ValueError, match="every must be an integer >= 1"):
        TurnCheckConfig(every=0)
