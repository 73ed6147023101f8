"""The compiled inner loop of the fit against the numpy path: the same model, information, levels and estimates."""

import numpy as np
import pytest

from mmbvel.estimator import Estimator
from mmbvel.estimator import _compiled as C
from mmbvel.estimator import _model as M
from mmbvel.estimator._score import turn_score
from mmbvel.sim import MotionState, SensorConfig, load_texture, render_frame

pytestmark = pytest.mark.skipif(not M.compiled_kernel(), reason="the compiled kernel was not built")


@pytest.fixture
def numpy_path(monkeypatch):
    """Run the block with the numpy path (the kernel hidden)."""

    def use(flag: bool):
        monkeypatch.setattr(C, "KERNEL", None if flag else KERNEL)

    return use


KERNEL = C.KERNEL


def _problem(seed=0, n=1500, blur=True):
    rng = np.random.default_rng(seed)
    kx = rng.uniform(0.005, 0.45, n).astype(np.float32)
    ky = rng.uniform(-0.45, 0.45, n).astype(np.float32)
    group = np.sort(rng.integers(0, 8, n))
    p = rng.exponential(1.0, n).astype(np.float32)
    off = M._four_point(0.0019, 0.0025) if blur else None
    return M._Problem(p, kx, ky, group, 8, off, None, 8.0)


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a, float) - b)) / np.max(np.abs(b)))


@pytest.mark.parametrize("blur", [True, False])
@pytest.mark.parametrize("theta", [(30.0, 3.0, 40.0), (120.0, -25.0, 60.0), (0.5, 0.1, 20.0)])
def test_model_power_and_gradient_match_the_numpy_path(numpy_path, blur, theta):
    pr = _problem(blur=blur)
    w = np.ones_like(pr.p)
    numpy_path(False)
    fast = pr.evaluate(np.array(theta), w, None, True)
    fast_g = pr.evaluate(np.array(theta), w, None, False)
    numpy_path(True)
    slow = pr.evaluate(np.array(theta), w, None, True)
    # G, b, M: float32 on both paths; the gradient's sinc slope (cos - sinc) / (pi a) cancels near a = 0,
    # so in float32 both paths hold it to ~1e-4 of its largest value (checked against float64 below)
    for a, b, tol in zip(fast[1:5], slow[1:5], (2e-5, 5e-4, 2e-5, 2e-5)):
        assert _rel(a, b) < tol
    assert _rel(fast_g[1], slow[1]) < 2e-5
    assert fast[0] == pytest.approx(slow[0], rel=1e-6)


@pytest.mark.parametrize("theta", [(30.0, 3.0, 40.0), (120.0, -25.0, 60.0)])
def test_model_power_and_gradient_against_float64(theta):
    """The kernel against psf_power's float64 path with the ideal V's two pieces."""
    pr = _problem(seed=1, blur=False)
    f, s = M.stroke_pieces(0.0, 0.0)
    G64, dG64 = M.psf_power(pr.kx.astype(float), pr.ky.astype(float), *theta, f, s, jacobian=True)
    G = np.empty(pr.n, np.float32)
    dG = np.empty((3, pr.n), np.float32)
    KERNEL.v_power(pr.kx, pr.ky, [(0.0, 0.0)], *theta, G, dG)
    assert _rel(G, G64) < 5e-6 and _rel(dG, dG64) < 3e-4


@pytest.mark.parametrize("blur", [True, False])
@pytest.mark.parametrize("phase,share,n_turn", [(0.0, 0.1, 6), (0.3, 0.15, 3), (0.0, 0.0, 3)])
def test_a_cams_model_power_and_gradient_match_the_numpy_path(numpy_path, blur, phase, share, n_turn):
    pr = _problem(seed=2, blur=blur)
    pieces = M.stroke_pieces(phase, share, n_turn=n_turn)
    th = np.array([45.0, -6.0, 38.0])
    numpy_path(False)
    fast = pr.power(th, pieces, True)
    fast_g = pr.power(th, pieces, False)
    numpy_path(True)
    slow = pr.power(th, pieces, True)
    assert _rel(fast[0], slow[0]) < 1e-5 and _rel(fast_g[0], slow[0]) < 1e-5 and fast_g[1] is None
    assert _rel(fast[1], slow[1]) < 5e-4
    if not blur:  # and against psf_power's float64 path
        G64, dG64 = M.psf_power(pr.kx.astype(float), pr.ky.astype(float), *th, *pieces, jacobian=True)
        assert _rel(fast[0], G64) < 1e-5 and _rel(fast[1], dG64) < 3e-4


def test_fisher_information_and_levels_match_the_numpy_path(numpy_path):
    pr = _problem(seed=3)
    th = np.array([40.0, 5.0, 45.0])
    numpy_path(True)
    _, G, dG, b, Mm, pc = pr.evaluate(th, np.ones_like(pr.p), None, True)
    w = 1.0 / (Mm * Mm)
    r = (pc - Mm) * w
    S0, g0 = M._scoring(dG, G, b, w, r, pr.starts)
    step = pr.evaluate(th, w, Mm, True)  # the clipped samples from the last model, as a second step has them
    numpy_path(False)
    S1, g1 = M._scoring(dG, G, b, w, r, pr.starts)
    fast = pr.evaluate(th, w, Mm, True)
    assert _rel(S1, S0) < 1e-5 and _rel(g1, g0) < 1e-5
    for a, b_ in zip(fast[1:], step[1:]):
        assert _rel(a, b_) < 2e-5
    assert fast[0] == pytest.approx(step[0], rel=1e-6)
    # more rows than (U, V, H), as the score tests give
    dG4 = np.vstack([dG, dG[2:3] * 0.5 + dG[0:1]])
    S4, g4 = M._scoring(dG4, G, b, w, r, pr.starts)
    numpy_path(True)
    S4n, g4n = M._scoring(dG4, G, b, w, r, pr.starts)
    assert S4.shape == (4, 4) and _rel(S4, S4n) < 1e-5 and _rel(g4, g4n) < 1e-5


def test_estimates_match_the_numpy_path(numpy_path):
    rng = np.random.default_rng(5)
    tex = load_texture("polyhaven_asphalt_04")
    sensor = SensorConfig(vc=25.0, noise_sigma=2.0)
    frames = [render_frame(tex, sensor, MotionState(u=u, v=v, origin=(31.0 * u, 7.0 * u)), rng=rng)
              for u, v in ((12.0, 1.0), (35.0, -2.0), (60.0, 3.0), (85.0, -4.0))]
    out = {}
    for numpy in (False, True):
        numpy_path(numpy)
        e = Estimator(25.0)
        out[numpy] = [(r.u, r.v, r.sigma_u, r.sigma_v) for r in ((e.reset(), e.estimate(f))[1] for f in frames)]
    for fast, slow in zip(out[False], out[True]):
        assert fast[:2] == pytest.approx(slow[:2], rel=1e-4, abs=1e-4)
        assert fast[2:] == pytest.approx(slow[2:], rel=1e-3)


def test_bad_buffers_are_refused():
    kx = np.zeros(10, np.float32)
    with pytest.raises(ValueError, match="float32"):
        KERNEL.v_power(kx, np.zeros(10), [(0.0, 0.0)], 1.0, 0.0, 2.0, np.empty(10, np.float32), None)
    with pytest.raises(ValueError, match="at least one"):
        KERNEL.v_power(kx, kx, [], 1.0, 0.0, 2.0, np.empty(10, np.float32), None)
    with pytest.raises(ValueError, match="float32"):
        KERNEL.v_power(kx, kx, [(0.0, 0.0)], 1.0, 0.0, 2.0, np.empty(9, np.float32), None)
    with pytest.raises(ValueError, match="as many s as f"):
        KERNEL.pieces_power(kx, kx, [(0.0, 0.0)], 1.0, 0.0, 2.0, [0.5, 0.5], [1.0], np.empty(10, np.float32), None)


@pytest.mark.parametrize("shape", [(192, 256), (97, 130)])
def test_the_samples_near_the_ridges_are_the_numpy_paths(shape):
    """The compiled selection takes the same samples in the same order, masked lines and crawls included."""
    from mmbvel.estimator import default_config
    from mmbvel.estimator._fit import SampleSelector
    from mmbvel.estimator._frontend import Band, _band_grids

    cfg = default_config()
    sel = SampleSelector(shape, cfg)
    band = Band(0.45, *_band_grids(shape, 0.03, 0.45, True), {})
    rng = np.random.default_rng(9)
    h, w = shape
    for k in range(40):
        t1, t2 = rng.uniform(-1.55, -0.05), rng.uniform(0.05, 1.55)
        strips = [(t1, rng.uniform(0.003, 0.08)), (t2, rng.uniform(0.003, 0.08))]
        masked = tuple(rng.uniform(-1.5, 1.5, k % 3))
        crawl = k % 5 == 0
        ax, ay = cfg.fit.axis_bins / w, -1.0 if crawl else cfg.fit.axis_bins / h
        fast = sel._compiled(band, strips, masked, ax, ay, 120)
        slow = sel._strips(band, strips, masked, ax, ay, 120)
        assert fast[0].size > 0
        for a, b in zip(fast, slow):
            assert a.dtype == b.dtype and np.array_equal(a, b)
    assert not sel._mark.any()  # the marks are cleared after each selection


def test_the_constraint_windows_ridge_points_match_the_numpy_path(monkeypatch):
    """ridge_lanes compiled: the same peaks and ridge points; directions to float32's log rounding."""
    from mmbvel.bench.speed import make_frames
    from mmbvel.estimator import _spectrum as S

    calls = []
    lanes = S.ridge_lanes

    def record(white, grid, windows, *, margin=5.0, slices=None):
        calls.append((white.copy(), grid, list(windows), margin, slices))
        return lanes(white, grid, windows, margin=margin, slices=slices)

    monkeypatch.setattr(S, "ridge_lanes", record)
    for method in ("combined", "constrained"):
        e = Estimator(25.0, method)
        for f in make_frames(6):
            e.estimate(f)
    monkeypatch.setattr(S, "ridge_lanes", lanes)
    assert len(calls) >= 10
    for white, grid, windows, margin, slices in calls:
        fast = lanes(white, grid, windows, margin=margin, slices=slices)
        monkeypatch.setattr(C, "KERNEL", None)
        slow = lanes(white, grid, windows, margin=margin, slices=slices)
        monkeypatch.setattr(C, "KERNEL", KERNEL)
        for a, b in zip(fast, slow):
            assert a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(fast[2], slow[2]) and np.array_equal(fast[4], slow[4])  # peaks, ridge points
        # the sub-bin offset divides by a second difference of float32 logs: an ulp there moves it by ~1e-4
        # of a direction step (here 5e-7 rad)
        np.testing.assert_allclose(fast[3], slow[3], rtol=0, atol=2e-6)
        np.testing.assert_allclose(fast[0], slow[0], rtol=0, atol=1e-6)
        np.testing.assert_allclose(fast[1], slow[1], rtol=0, atol=1e-6)


def test_the_windows_line_fits_match_the_numpy_path(numpy_path):
    """lane_fits compiled: each window's slope, its variance, counts, median peak and energy as numpy's sums give
    them (to float64's rounding), with unit weights and with the paper's; on the paper's methods' own frames, the
    same estimates as the whole numpy path's."""
    from mmbvel.bench.speed import make_frames
    from mmbvel.estimator import _windowed as W

    rng = np.random.default_rng(41)
    for _ in range(40):
        m, n = 2, int(rng.integers(20, 120))
        wx = rng.normal(0, 0.2, (m, n))
        wy = 0.7 * wx + rng.normal(0, 0.01, (m, n))
        pw = rng.uniform(0.2, 30, (m, n)).astype(np.float32)
        tp = rng.uniform(-3, 3, (m, n))
        keep = rng.random((m, n)) < rng.uniform(0.05, 0.9)
        for beta in (None, 0.3, -1.2):
            fast = W._compiled_line_fits(wx, wy, pw, tp, keep, beta, 3)
            spectrum = W.WindowedSpectrum.__new__(W.WindowedSpectrum)
            spectrum._white = spectrum._grid = spectrum._windows = spectrum._slices = None
            numpy_path(True)
            import mmbvel.estimator._spectrum as S
            lanes, S.ridge_lanes = S.ridge_lanes, lambda *a, **k: (wx, wy, pw, tp, keep)
            try:
                slow = spectrum.line_fits(5.0, beta, 3)
            finally:
                S.ridge_lanes = lanes
                numpy_path(False)
            assert (fast is None) == (slow is None)
            if fast is not None:
                for a, b in zip(fast, slow):
                    np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)
    frames = make_frames(8)
    for method in ("combined", "constrained", "weighted"):
        fast = [r.u for r in map(Estimator(25.0, method).estimate, frames)]
        numpy_path(True)
        slow = [r.u for r in map(Estimator(25.0, method).estimate, frames)]
        numpy_path(False)
        np.testing.assert_allclose(fast, slow, rtol=1e-6)  # (the whole numpy path: its float32 spectra's rounding)


@pytest.mark.parametrize("shape", [(192, 256), (97, 131), (2, 9)])
def test_the_jpeg_block_checks_sums_match_the_numpy_path(numpy_path, shape):
    """The neighbour differences' sums the block check averages, compiled and in numpy, and the blockiness of a
    JPEG of quality 30 (its 8 x 8 grid clear) and of the PNG of the same frame."""
    import cv2

    from mmbvel.estimator import _spectrum as S

    rng = np.random.default_rng(5)
    g = (100 + 30 * rng.standard_normal(shape)).astype(np.float32)
    fast = S.edge_sums(g)
    numpy_path(True)
    slow = S.edge_sums(g)
    numpy_path(False)
    for a, b in zip(fast, slow):
        assert a.shape == b.shape and a.dtype == np.float64
        np.testing.assert_allclose(a, b, rtol=1e-12)
    if min(shape) < 16:
        return
    tex = load_texture("polyhaven_asphalt_floor")
    frame = np.clip(tex[: shape[0], : shape[1]], 0, 255).astype(np.uint8)
    jpeg = cv2.imdecode(cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 30])[1], cv2.IMREAD_GRAYSCALE)
    b_png, b_jpeg = S.blockiness(frame), S.blockiness(jpeg)
    numpy_path(True)
    assert (S.blockiness(frame), S.blockiness(jpeg)) == pytest.approx((b_png, b_jpeg), rel=1e-12)
    numpy_path(False)
    assert b_png < 1.1 < 1.5 < b_jpeg  # (1.03 and 1.68 on this photo)


def test_the_block_checks_kernel_refuses_bad_buffers():
    g = np.zeros((8, 8), np.float32)
    with pytest.raises(ValueError, match="float32"):
        KERNEL.edge_sums(g.astype(np.float64), 8, 8, np.empty(7), np.empty(7))
    with pytest.raises(ValueError, match="cols"):
        KERNEL.edge_sums(g, 8, 8, np.empty(6), np.empty(7))
    with pytest.raises(ValueError, match="at least 2 x 2"):
        KERNEL.edge_sums(g[:1], 1, 8, np.empty(7), np.empty(0))


@pytest.mark.parametrize("shape", [(192, 256), (31, 47), (3, 3)])
def test_a_frames_inspection_in_one_pass_matches_the_opencv_path(numpy_path, shape):
    """The decoding thread's checks of an 8-bit frame (noise sigma, lens-covered verdict, the repeat check's sample)
    in one compiled pass and through OpenCV's filters: the same sigma, verdict and sample, on noise, an occluded
    frame, a flat one, and at extreme thresholds (every difference sharp; none)."""
    from mmbvel.tracking._faults import OcclusionCheck, inspect_frame

    rng = np.random.default_rng(11)
    h, w = shape
    noisy = np.clip(100 + rng.normal(0, 2.0, shape), 0, 255).astype(np.uint8)
    covered = noisy.copy()
    covered[h // 4: 3 * h // 4 + 1, w // 4: 3 * w // 4 + 1] = 5
    frames = [noisy, covered, np.full(shape, 77, np.uint8), rng.integers(0, 256, shape).astype(np.uint8)]
    checks = [OcclusionCheck(), OcclusionCheck(sigmas=1e-9, share=0.5), OcclusionCheck(sigmas=200.0, share=1e-4)]
    fast = [inspect_frame(f, c) for c in checks for f in frames]
    numpy_path(True)
    slow = [inspect_frame(f, c) for c in checks for f in frames]
    numpy_path(False)
    assert fast == slow
    for a, b, f in zip(fast, slow, frames * len(checks)):
        assert a.sample.flags.c_contiguous and np.array_equal(a.sample, f[::2, ::2])
        assert np.array_equal(b.sample, a.sample)
    if h > 16:
        assert fast[0].occlusion is None and fast[1].occlusion is not None  # (the checks tell the two apart)
        assert fast[0].sigma == pytest.approx(2.0, rel=0.15)


def test_the_inspection_kernel_refuses_bad_buffers():
    with pytest.raises(ValueError, match="uint8"):
        KERNEL.frame_checks(np.zeros((8, 8), np.float32), 8, 8, 8.0, 2)
    with pytest.raises(ValueError, match="at least 3 x 3"):
        KERNEL.frame_checks(np.zeros((2, 8), np.uint8), 2, 8, 8.0, 2)
    assert KERNEL.frame_checks(np.zeros((8, 8), np.uint8), 8, 8, float("inf"), 2) is None
    with pytest.raises(ValueError, match="sample"):
        KERNEL.frame_checks(np.zeros((7, 9), np.uint8), 7, 9, 8.0, 2, np.empty((3, 5), np.uint8))


@pytest.fixture
def python_loop(monkeypatch):
    """Run the block with fit_psf_power's loop driven from Python (each evaluation compiled), not fused."""

    def use(flag: bool):
        monkeypatch.setattr(M, "FUSED_FIT", not flag)

    return use


def _v_samples(seed, theta, pieces=None, blur=True, n=1800):
    """Samples of a V's power with exponential noise, a level and a background per group: a fit's input."""
    rng = np.random.default_rng(seed)
    U, V, H = theta
    kx = rng.uniform(0.005, 0.3, n)
    # strips about the two ridge lines (omega . (U, V +- H) = 0), as the fit's samples lie
    slope = np.where(rng.random(n) < 0.5, -U / (V + H), -U / (V - H))
    ky = (kx * slope + rng.uniform(-0.03, 0.03, n)).astype(np.float32)
    kx = kx.astype(np.float32)
    group = np.minimum((np.hypot(kx, ky) / 0.07).astype(int), 5)
    off = M._four_point(0.0019, 0.0025) if blur else None
    pr = M._Problem(np.ones(n, np.float32), kx, ky, np.zeros(n, int), 1, off, pieces, 8.0)  # (in their order)
    G = pr.power(np.array(theta, float), pieces, False)[0]
    p = ((3.0 * G + 0.5) * rng.exponential(1.0, n)).astype(np.float32)
    return p, kx, ky, group


_FIT_CASES = [
    dict(),
    dict(h_candidates=[30.0, 40.0, 56.0, 80.0]),
    dict(iterations=0),
    dict(iterations=1, covariance=False),
    dict(iterations=6, settle=0.05),
    dict(iterations=6, settle=0.05, settle_shape=True),
    dict(pieces=M.stroke_pieces(0.3, 0.15, n_turn=3), h_candidates=[36.0, 50.0]),
    dict(pieces=M.stroke_pieces(0.0, 0.1, n_turn=12), blur=None, iterations=3),
    dict(clip=0.0, iterations=3),
]


@pytest.mark.parametrize("case", range(len(_FIT_CASES)))
def test_the_fused_fit_loop_is_the_loop_driven_from_python(python_loop, case):
    """fit_psf_power in one compiled call: the same fit as its loop driven from Python, to 1e-9 (the two differ
    only in the 3 x 3 step's and the norms' rounding)."""
    opts = dict(_FIT_CASES[case])
    blur = opts.pop("blur", (0.0019, 0.0025))
    truth = (24.0, -3.0, 41.0)
    p, kx, ky, group = _v_samples(case, truth, opts.get("pieces"), blur is not None)
    start = (22.0, -2.0, 38.0)
    fits = {}
    for loop in (False, True):
        python_loop(loop)
        fits[loop] = M.fit_psf_power(p, kx, ky, group, 6, start, blur=blur, **opts)
    fast, slow = fits[False], fits[True]
    assert (fast.U, fast.V, fast.H) == pytest.approx((slow.U, slow.V, slow.H), rel=1e-9)
    assert fast.deviance == pytest.approx(slow.deviance, rel=1e-9) and fast.n == slow.n
    assert fast.converged == slow.converged
    for a, b in ((fast.last_step_z, slow.last_step_z), (fast.last_shape_z, slow.last_shape_z)):
        assert a == b or a == pytest.approx(b, rel=1e-6)
    np.testing.assert_allclose(fast.cov, slow.cov, rtol=1e-9)
    if opts.get("iterations", 2) > 0:  # the fit found the V
        assert abs(fast.U / fast.H - truth[0] / truth[2]) < 0.02


def test_the_fused_fit_loop_gives_the_estimates_of_the_loop_driven_from_python(python_loop):
    """A drive's frames (a cam, fast flat V's) estimated with no history and as a stream: the same to 1e-9."""
    from mmbvel.bench._drive_speed import drive_frames

    frames = drive_frames(12, shape=(96, 128))
    out = {}
    for loop in (False, True):
        python_loop(loop)
        for alone in (True, False):
            e = Estimator(10.0, speed_unit="m/s")
            rows = []
            for f in frames:
                if alone:
                    e.reset()
                r = e.estimate(f)
                rows.append((r.valid,) + tuple(np.nan if x is None else x for x in (r.u, r.v, r.sigma_u, r.sigma_v)))
            out[loop, alone] = rows
    for alone in (True, False):
        fast, slow = out[False, alone], out[True, alone]
        assert [r[0] for r in fast] == [r[0] for r in slow] and sum(r[0] for r in fast) >= 8
        np.testing.assert_allclose([r[1:] for r in fast], [r[1:] for r in slow], rtol=1e-9, equal_nan=True)


def test_the_fused_fit_loop_refuses_bad_buffers():
    kx = np.zeros(10, np.float32)
    st = np.zeros(1, np.int64)
    off = np.zeros((1, 2))
    args = (kx, kx, off, kx, st, None, None, 1.0, 0.0, 2.0, 2, float("nan"), False, 8.0, None)
    KERNEL.fit_steps(*args)  # well formed
    bad = {0: kx.astype(np.float64), 1: np.zeros(9, np.float32), 2: np.zeros((0, 2)), 4: st.astype(np.int32),
           5: np.array([0.5, 0.5])}
    for i, value in bad.items():
        a = list(args)
        a[i] = value
        with pytest.raises(ValueError):
            KERNEL.fit_steps(*a)
    with pytest.raises(ValueError, match="both"):
        KERNEL.fit_steps(*args[:6], np.ones(2), *args[7:])


@pytest.mark.parametrize("blur", [True, False])
def test_the_compiled_score_tests_are_the_numpy_driven_ones(python_loop, blur):
    """The score tests in one compiled call: the rounded-turn score and the turn share's score (a secant between
    two shares, one of them the ideal V) as the numpy-driven path computes them."""
    from mmbvel.estimator._learn import share_score

    pieces = M.stroke_pieces(0.0, 0.12, n_turn=6)
    p, kx, ky, group = _v_samples(11, (26.0, 2.0, 40.0), pieces, blur)
    b = (0.0019, 0.0025) if blur else None
    fit = M.fit_psf_power(p, kx, ky, group, 6, (25.0, 2.0, 39.0), blur=b, iterations=4)
    th = (fit.U, fit.V, fit.H)
    out = {}
    for loop in (False, True):
        python_loop(loop)
        out[loop] = (turn_score(p, kx, ky, group, 6, th, blur=b),
                     *share_score(p, kx, ky, group, 6, th, 0.1, blur=b),
                     *share_score(p, kx, ky, group, 6, th, 0.02, step=0.05, blur=b))
    assert np.isfinite(out[False]).all() and out[False][2] > 0 and out[False][4] > 0  # (the informations)
    np.testing.assert_allclose(out[False], out[True], rtol=1e-9)


@pytest.mark.parametrize("blur", [True, False])
def test_score_tests_at_several_phases_on_one_set_of_levels_are_each_phases_alone(python_loop, blur):
    """turn_scores: the rounded-turn test at several stroke phases (strokes of different piece counts) in one call,
    each z bit for bit the one turn_score gives at its phase, compiled or numpy-driven; and a cam's frame reads
    larger at its own phase than a quarter-period away."""
    from mmbvel.estimator._score import turn_scores

    pieces = M.stroke_pieces(0.3, 0.15, n_turn=6)
    p, kx, ky, group = _v_samples(12, (26.0, 2.0, 40.0), pieces, blur)
    b = (0.0019, 0.0025) if blur else None
    fit = M.fit_psf_power(p, kx, ky, group, 6, (25.0, 2.0, 39.0), blur=b, iterations=4)
    th = (fit.U, fit.V, fit.H)
    phases = (0.0, 0.3, 0.75)
    assert len({len(M.stroke_pieces(ph, 0.1)[0]) for ph in phases}) > 1
    out = {}
    for loop in (False, True):
        python_loop(loop)
        out[loop] = turn_scores(p, kx, ky, group, 6, th, phases, blur=b)
        assert out[loop] == [turn_score(p, kx, ky, group, 6, th, blur=b, phase=ph) for ph in phases]
    np.testing.assert_allclose(out[False], out[True], rtol=1e-9)
    assert out[False][1] > out[False][0] and out[False][1] > 3.0


def test_the_compiled_score_test_refuses_bad_buffers():
    kx = np.zeros(10, np.float32)
    st = np.zeros(1, np.int64)
    args = [kx, kx, np.zeros((1, 2)), kx, st, None, None, 1.0, 0.0, 2.0, 2, 8.0, np.ones(2), np.ones(2), None,
            None, 1.0, True]
    with pytest.raises(ValueError, match="both"):
        KERNEL.profiled_score(*args[:13], None, *args[14:])
    with pytest.raises(ValueError):
        KERNEL.profiled_score(*args[:13], np.ones(3), *args[14:])  # an s not as long as its f
    with pytest.raises(ValueError, match="scale"):
        KERNEL.profiled_score(*args[:16], 0.0, True)
    with pytest.raises(ValueError, match="counts"):
        KERNEL.profiled_score(*args, np.array([1, 2], np.int64))  # counts not summing to fa's length
    with pytest.raises(ValueError, match="counts"):
        KERNEL.profiled_score(*args, np.array([2, 0], np.int64))
    with pytest.raises(ValueError, match="counts"):
        KERNEL.profiled_score(*args[:12], None, None, *args[14:], np.array([1], np.int64))
    assert len(KERNEL.profiled_score(*args, np.array([1, 1], np.int64))) == 2


def test_a_fits_samples_are_grouped_as_the_numpy_path_groups_them(python_loop):
    """_Problem's set-up in one compiled pass: the same samples in the same order (a stable counting sort against
    numpy's stable argsort), the same starts and sizes; groups outside [0, n_groups) and other dtypes go to numpy."""
    rng = np.random.default_rng(17)
    for n, groups, empty in ((1, 1, ()), (500, 8, (3,)), (2000, 24, (0, 23)), (300, 4, ())):
        g = rng.integers(0, groups, n)
        for e in empty:
            g[g == e] = (e + 1) % groups
        p, kx, ky = (rng.normal(size=n).astype(np.float32) for _ in range(3))
        made = {}
        for loop in (False, True):
            python_loop(loop)
            made[loop] = M._Problem(p, kx, ky, g, groups, None, None, 8.0)
        fast, slow = made[False], made[True]
        for name in ("p", "base_kx", "base_ky", "starts", "sizes"):
            a, b = getattr(fast, name), getattr(slow, name)
            assert a.dtype == b.dtype and np.array_equal(a, b), name
        assert fast.n == slow.n == n
    starts, sizes = np.empty(4, np.int64), np.empty(4, np.int64)
    out = [np.empty(3, np.float32) for _ in range(3)]
    x = np.zeros(3, np.float32)
    assert KERNEL.group_samples(x, x, x, np.array([0, 4, 1]), 4, *out, starts, sizes) == -1
    with pytest.raises(ValueError):
        KERNEL.group_samples(x, x, x, np.array([0, 1, 1], np.int32), 4, *out, starts, sizes)
    with pytest.raises(ValueError):
        KERNEL.group_samples(x, x, x, np.array([0, 1, 1]), 4, *out, starts[:3], sizes)
    # a group out of range falls back to numpy, which counts it
    pr = M._Problem(x, x, x, np.array([0, 5, 5]), 4, None, None, 8.0)
    assert list(pr.sizes) == [1, 2] and list(pr.starts) == [0, 1]
