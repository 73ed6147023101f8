"""The model-based stage: |K|^2 of the stroke path, its gradient, and the Whittle fit."""

import math

import numpy as np
import pytest

from mmbvel.estimator import _model as M
from mmbvel.estimator._score import turn_score
from mmbvel.sim import MotionState, SensorConfig, modulation_displacement


def _freqs(n=300, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.0, 0.45, n), rng.uniform(-0.45, 0.45, n)


def _brute_force_power(kx, ky, U, V, H, phase, turn, profile):
    """|mean_t exp(-2 pi i omega . p(t))|^2 over a fine time grid of the simulator's own stroke."""
    sensor = SensorConfig(vc=1.0, exposure=1.0, profile=profile, turn_fraction=turn, phase=phase)
    t = (np.arange(20000) + 0.5) / 20000
    m = modulation_displacement(t, sensor)  # in vc T units: 0.5 at the top of a full stroke
    px = 2 * U * t
    py = 2 * V * t + 2 * H * m
    e = np.exp(-2j * np.pi * (np.outer(kx, px) + np.outer(ky, py)))
    return np.abs(e.mean(axis=1)) ** 2


@pytest.mark.parametrize("phase,turn", [(0.0, 0.0), (0.2, 0.0), (0.0, 0.12), (0.37, 0.18)])
def test_stroke_pieces_cover_the_exposure(phase, turn):
    f, s = M.stroke_pieces(phase, turn)
    assert f.sum() == pytest.approx(1.0)
    assert np.all(f > 0)
    assert np.all(np.abs(s) <= 1.0 + 1e-12)
    # one full period: the stroke comes back where it started
    assert np.dot(f, s) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("phase,turn,profile", [(0.0, 0.0, "triangle"), (0.3, 0.0, "triangle"),
                                                (0.0, 0.1, "cam"), (0.6, 0.2, "cam")])
def test_psf_power_matches_the_simulated_path(phase, turn, profile):
    """The closed form equals the power spectrum of the simulator's path sampled finely in time."""
    kx, ky = _freqs(200)
    U, V, H = 35.0, 4.0, 30.0
    want = _brute_force_power(kx, ky, U, V, H, phase, turn, profile)
    got = M.psf_power(kx, ky, U, V, H, *M.stroke_pieces(phase, turn, n_turn=12))
    # a cam turn cut into 12 linear pieces is close to the half-sine ramp, not equal to it
    tol = 1e-6 if turn == 0 else 3e-3
    assert np.max(np.abs(got - want)) < tol


def test_fast_v_power_equals_the_general_form():
    kx, ky = _freqs()
    kx[0] = ky[0] = 0.0  # the origin: sinc(0) = 1
    G, dG = M.psf_power(kx, ky, 60.0, 5.0, 40.0, *M.stroke_pieces(), jacobian=True)
    G32, dG32 = M.v_power(kx.astype(np.float32), ky.astype(np.float32), 60.0, 5.0, 40.0, jacobian=True)
    assert G[0] == pytest.approx(1.0)
    assert np.max(np.abs(G32 - G)) < 1e-5
    assert np.max(np.abs(dG32 - dG)) < 1e-4 * np.max(np.abs(dG))


@pytest.mark.parametrize("pieces", [M.stroke_pieces(), M.stroke_pieces(0.25), M.stroke_pieces(0.4, 0.15)])
def test_psf_power_jacobian_matches_finite_differences(pieces):
    kx, ky = _freqs(seed=1)
    theta = np.array([50.0, -3.0, 35.0])
    _, dG = M.psf_power(kx, ky, *theta, *pieces, jacobian=True)
    for k in range(3):
        h = 1e-5
        tp, tm = theta.copy(), theta.copy()
        tp[k] += h
        tm[k] -= h
        fd = (M.psf_power(kx, ky, *tp, *pieces) - M.psf_power(kx, ky, *tm, *pieces)) / (2 * h)
        assert np.max(np.abs(fd - dG[k])) < 1e-6 * max(1.0, np.max(np.abs(fd)))


def _synthetic_spectrum(theta, rng, shape=(192, 256), blur=True):
    """Samples near the two ridges of a known V, exponentially distributed about b |K|^2 + c."""
    h, w = shape
    ky, kx = np.meshgrid(np.fft.fftfreq(h), np.arange(w // 2 + 1) / w, indexing="ij")
    kx, ky = kx.ravel(), ky.ravel()
    rho = np.hypot(kx, ky)
    U, V, H = theta
    near = np.zeros(kx.size, bool)
    for d in ((U, V + H), (U, V - H)):
        q = np.abs(kx * d[0] + ky * d[1]) / math.hypot(*d)  # distance to the ridge line across d
        near |= q < 0.03
    sel = near & (rho > 0.03) & (rho < 0.45)
    kx, ky, rho = kx[sel], ky[sel], rho[sel]
    group = np.minimum((rho - 0.03) / 0.42 * 6, 5).astype(int)
    b = 40.0 * (0.1 / rho) ** 0.5  # the texture's level falls off with frequency
    Mtrue = b * M._blurred_power(*_cubature(kx, ky, shape), kx.size, theta, None, False) + 1.0
    p = Mtrue * rng.exponential(size=kx.size)
    return p, kx, ky, group


def _cubature(kx, ky, shape):
    bx, by = M.window_blur(shape)
    kx, ky = kx.astype(np.float32), ky.astype(np.float32)
    return (np.concatenate([kx + bx, kx - bx, kx, kx]).astype(np.float32),
            np.concatenate([ky, ky, ky + by, ky - by]).astype(np.float32))


def test_whittle_fit_recovers_a_known_v_with_honest_sigma():
    """Periodograms drawn about a known model: the fit is unbiased and its Fisher sigma is the spread."""
    theta = (30.0, 3.0, 25.0)  # u = 1.2 vc, v = 0.12 vc
    rng = np.random.default_rng(42)
    z_u, errs = [], []
    for _ in range(25):
        p, kx, ky, group = _synthetic_spectrum(theta, rng)
        # a ridge fit's slopes (2 % off) and a wrong stroke length
        start = (40.0 * 1.02 * theta[0] / theta[2], 40.0 * (theta[1] / theta[2] + 0.02), 40.0)
        fit = M.fit_psf_power(p, kx, ky, group, 6, start, blur=M.window_blur((192, 256)), clip=0.0,
                              iterations=4, h_candidates=(15.0, 25.0, 40.0, 65.0))
        ratio = fit.U / fit.H
        J = np.array([1 / fit.H, 0.0, -fit.U / fit.H**2])
        sigma = math.sqrt(J @ fit.cov @ J)
        errs.append(ratio - theta[0] / theta[2])
        z_u.append(errs[-1] / sigma)
        assert fit.deviance > 100
    errs, z_u = np.array(errs), np.array(z_u)
    assert abs(errs.mean()) < 3 * errs.std() / math.sqrt(errs.size)  # unbiased
    assert 0.6 < z_u.std() < 1.5  # the Fisher sigma describes the scatter
    assert np.abs(errs).mean() < 0.01 * theta[0] / theta[2]


def test_the_fit_does_not_depend_on_the_samples_order():
    """Samples already sorted by group (the estimator's fine fit) and the same samples shuffled fit alike."""
    theta = (30.0, 3.0, 25.0)
    rng = np.random.default_rng(7)
    p, kx, ky, group = _synthetic_spectrum(theta, rng)
    order = np.argsort(group, kind="stable")
    shuffled = rng.permutation(p.size)
    kw = {"blur": M.window_blur((192, 256)), "clip": 8.0, "iterations": 3}
    a = M.fit_psf_power(p[order], kx[order], ky[order], group[order], 6, (31.0, 3.5, 26.0), **kw)
    b = M.fit_psf_power(p[shuffled], kx[shuffled], ky[shuffled], group[shuffled], 6, (31.0, 3.5, 26.0), **kw)
    np.testing.assert_allclose([a.U, a.V, a.H], [b.U, b.V, b.H], rtol=1e-4)
    np.testing.assert_allclose(a.cov, b.cov, rtol=1e-3)
    assert a.deviance == pytest.approx(b.deviance, rel=1e-4) and a.n == b.n == p.size


def test_a_fit_that_settles_on_the_v_s_shape_stops_near_its_optimum_in_u():
    """U and H are strongly correlated: a step under 1 sigma in each may still move u = vc U / H by several of
    its sigmas. settle_shape measures the step in (U / H, V / H): last_shape_z is the last step's larger
    component over its sigma, and a fit that stops on it lands near the converged fit."""
    theta = (30.0, 3.0, 25.0)
    rng = np.random.default_rng(11)
    p, kx, ky, group = _synthetic_spectrum(theta, rng)
    kw = {"blur": M.window_blur((192, 256)), "clip": 8.0}
    best = M.fit_psf_power(p, kx, ky, group, 6, theta, iterations=12, **kw)

    def sigma(row):  # of U / H (row 0) or V / H (row 1)
        J = np.array([1 / best.H, 0.0, -best.U / best.H**2] if row == 0 else [0.0, 1 / best.H, -best.V / best.H**2])
        return math.sqrt(J @ best.cov @ J)

    assert math.sqrt(best.cov[0, 0]) / best.H > 3 * sigma(0)  # U's own sigma is far wider than u's
    start = (best.U * 0.99, best.V, best.H)  # u 1 % off
    shape = []
    for it in range(1, 5):
        f = M.fit_psf_power(p, kx, ky, group, 6, start, iterations=it, settle_shape=True, **kw)
        shape.append(np.array([(f.U / f.H - best.U / best.H) / sigma(0), (f.V / f.H - best.V / best.H) / sigma(1)]))
        if it == 1:
            # the first step moves u by several of its sigmas, but U, V and H by under 1 sigma each
            assert f.last_step_z < 1.0 and f.last_shape_z > 3.0
        else:
            assert f.last_shape_z == pytest.approx(np.abs(shape[-1] - shape[-2]).max(), rel=0.1, abs=0.01)
    fit = M.fit_psf_power(p, kx, ky, group, 6, start, iterations=4, settle=0.5, settle_shape=True, **kw)
    assert fit.last_shape_z < 0.5
    assert abs(fit.U / fit.H - best.U / best.H) < 0.1 * sigma(0)
    assert M.fit_psf_power(p, kx, ky, group, 6, start, iterations=2).last_shape_z == math.inf  # not asked for


def test_the_turn_score_is_standard_normal_for_an_ideal_v_and_large_for_rounded_turns():
    """Samples about the ideal V give the score test's z about N(0, 1); samples about a V whose turns are
    rounded over 15 % of the period (a cam) give z far above, while the V's own fit hardly shows it."""
    theta = (30.0, 3.0, 25.0)
    shape = (192, 256)
    blur = M.window_blur(shape)
    rng = np.random.default_rng(11)
    h, w = shape
    ky, kx = np.meshgrid(np.fft.fftfreq(h), np.arange(w // 2 + 1) / w, indexing="ij")
    kx, ky = kx.ravel(), ky.ravel()
    rho = np.hypot(kx, ky)
    near = np.zeros(kx.size, bool)
    for d in ((theta[0], theta[1] + theta[2]), (theta[0], theta[1] - theta[2])):
        near |= np.abs(kx * d[0] + ky * d[1]) / math.hypot(*d) < 0.03
    sel = near & (rho > 0.03) & (rho < 0.45) & (kx > 0.004)
    kx, ky, rho = kx[sel], ky[sel], rho[sel]
    group = np.minimum((rho - 0.03) / 0.42 * 6, 5).astype(int)
    b = 40.0 * (0.1 / rho) ** 0.5
    kx4, ky4 = _cubature(kx, ky, shape)
    means = {}
    for label, pieces in (("ideal", None), ("cam", M.stroke_pieces(0.0, 0.15, n_turn=6))):
        Mtrue = b * M._blurred_power(kx4, ky4, kx.size, theta, pieces, False) + 1.0
        zs = []
        for _ in range(16):
            p = Mtrue * rng.exponential(size=kx.size)
            fit = M.fit_psf_power(p, kx, ky, group, 6, theta, blur=blur, clip=8.0, iterations=4)
            zs.append(turn_score(p, kx, ky, group, 6, (fit.U, fit.V, fit.H), blur=blur))
        means[label] = (float(np.mean(zs)), float(np.std(zs)))
    assert abs(means["ideal"][0]) < 0.6 and 0.5 < means["ideal"][1] < 1.6
    assert means["cam"][0] > 2.0  # (2.8 here)


def test_whittle_fit_sees_no_v_in_flat_speckle():
    """Pure speckle with no ridges: the deviance (evidence for the V) stays small."""
    rng = np.random.default_rng(3)
    p, kx, ky, group = _synthetic_spectrum((30.0, 3.0, 25.0), rng)
    p = rng.exponential(size=p.size) * 5.0
    fit = M.fit_psf_power(p, kx, ky, group, 6, (30.0, 3.0, 25.0), blur=M.window_blur((192, 256)), iterations=3)
    assert fit.deviance < 50.0


@pytest.mark.parametrize("points", [3, 4])
@pytest.mark.parametrize("pieces", [None, M.stroke_pieces(0.3, 0.1)])
def test_blurred_power_gradient_matches_finite_differences(points, pieces):
    """The cubature-averaged model's gradient (the shifts taken out of the sums) is its derivative."""
    kx, ky = _freqs(seed=2)
    kx = kx + 0.01  # float64: the differences stay far above rounding
    off = M.window_cubature((192, 256), points)
    assert off.shape == (points, 2)
    # the rule has the Hann kernel's moments: mean 0, variance (1/sqrt(3) bins)^2 on each axis
    np.testing.assert_allclose(off.mean(axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose((off * [256, 192]).var(axis=0), [1 / 3, 1 / 3], rtol=1e-9)
    kx_all = np.concatenate([kx + d for d in off[:, 0]])
    ky_all = np.concatenate([ky + d for d in off[:, 1]])
    theta = np.array([50.0, -3.0, 35.0])
    G, dG = M._blurred_power(kx_all, ky_all, kx.size, theta, pieces, True, off)
    point = M._blurred_power(kx_all, ky_all, None, theta, pieces, False)
    np.testing.assert_allclose(G, point.reshape(points, -1).mean(axis=0), rtol=1e-5, atol=1e-7)
    # the ideal V's closed form is float32 throughout (its constants too): a wider step, a looser bound
    h, tol = (1e-2, 1e-3) if pieces is None else (1e-3, 1e-5)
    for k in range(3):
        tp, tm = theta.copy(), theta.copy()
        tp[k] += h
        tm[k] -= h
        fd = (M._blurred_power(kx_all, ky_all, kx.size, tp, pieces, False, off)
              - M._blurred_power(kx_all, ky_all, kx.size, tm, pieces, False, off)) / (2 * h)
        assert np.max(np.abs(fd - dG[k])) < tol * np.max(np.abs(fd))


def test_scoring_step_equals_the_full_gauss_newton_solve():
    """The levels profiled out by the Schur complement give the full system's step and covariance."""
    rng = np.random.default_rng(5)
    n, k = 400, 4
    sizes = np.array([90, 110, 120, 80])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    gidx = np.repeat(np.arange(k), sizes)
    G = rng.uniform(0.0, 1.0, n).astype(np.float32)
    dG = rng.normal(size=(3, n)).astype(np.float32)
    b = rng.uniform(1.0, 3.0, k)[gidx].astype(np.float32)
    w = rng.uniform(0.2, 1.0, n).astype(np.float32)
    r = rng.normal(size=n).astype(np.float32)
    S, g = M._scoring(dG, G, b, w, r, starts)
    # the full Jacobian of (U, V, H, b_1..b_k, c_1..c_k) and its Fisher information
    J = np.zeros((3 + 2 * k, n))
    J[:3] = dG * b
    J[3 + gidx, np.arange(n)] = G
    J[3 + k + gidx, np.arange(n)] = 1.0
    F = (J * w) @ J.T
    step = np.linalg.solve(F, J @ r)[:3]
    np.testing.assert_allclose(M._inv3(S) @ g, step, rtol=1e-4, atol=1e-8)
    np.testing.assert_allclose(M._inv3(S), np.linalg.inv(F)[:3, :3], rtol=1e-4)
    assert M._inv3(np.zeros((3, 3))) is None


def test_window_kernel_widths():
    """The main-lobe RMS width of |W|^2: Hann 1/sqrt(3) bins, no window (the periodic component's) 0.335 bins."""
    from mmbvel.estimator import _spectrum as S

    assert S.kernel_width_bins(np.hanning(256)) == pytest.approx(1 / math.sqrt(3), rel=2e-3)
    assert S.kernel_width_bins(np.ones(256)) == pytest.approx(0.335, abs=2e-3)
    assert S.kernel_width_bins(np.ones(192)) == pytest.approx(S.kernel_width_bins(np.ones(256)), rel=1e-3)
    # the 4-point rule has the widths given
    off = M.window_cubature((192, 256), 4, widths=(0.335, 0.335))
    np.testing.assert_allclose((off * [256, 192]).var(axis=0), [0.335**2, 0.335**2], rtol=1e-9)


def _periodic_component(x):
    """Moisan's periodic component, straight from its definition: solve laplacian(s) = jumps at the borders."""
    h, w = x.shape
    b = np.zeros_like(x, dtype=float)
    b[0, :] += x[-1, :] - x[0, :]
    b[-1, :] -= x[-1, :] - x[0, :]
    b[:, 0] += x[:, -1] - x[:, 0]
    b[:, -1] -= x[:, -1] - x[:, 0]
    q, r = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    lap = 2 * np.cos(2 * np.pi * q / h) + 2 * np.cos(2 * np.pi * r / w) - 4
    lap[0, 0] = 1.0
    s_hat = np.fft.fft2(b) / lap
    s_hat[0, 0] = 0.0
    return x - np.real(np.fft.ifft2(s_hat))


@pytest.mark.parametrize("shape", [(192, 256), (97, 130), (64, 63)])
@pytest.mark.parametrize("backend", ["opencv", "numpy", "scipy"])
def test_the_periodic_components_power_spectrum(shape, backend):
    """make_periodic_power equals |rfft2|^2 of the periodic component found by solving its Poisson equation."""
    from mmbvel.estimator import _spectrum as S

    rng = np.random.default_rng(shape[1])
    x = (100 + 30 * rng.standard_normal(shape) + np.linspace(0, 60, shape[1])[None, :]).astype(np.float32)
    p = _periodic_component(x.astype(float))
    # the periodic component's discrete Laplacian, taken periodically, is the frame's inside the borders
    lap = lambda a: np.roll(a, 1, 0) + np.roll(a, -1, 0) + np.roll(a, 1, 1) + np.roll(a, -1, 1) - 4 * a
    np.testing.assert_allclose(lap(p)[1:-1, 1:-1], lap(x.astype(float))[1:-1, 1:-1], atol=1e-6)
    want = np.abs(np.fft.rfft2(p)) ** 2
    want[0, 0] = 0.0
    out = np.empty(want.shape, np.float32)
    got = S.make_periodic_power(shape, backend)(x.copy(), out)
    assert got is out
    np.testing.assert_allclose(got, want, rtol=2e-4, atol=2e-6 * want.max())


def test_the_periodic_component_has_no_cross_from_the_borders():
    """A smooth frame with a ramp: the plain DFT's cross along both axes is gone, the texture's bins are not."""
    from scipy.ndimage import gaussian_filter

    from mmbvel.estimator import _spectrum as S

    rng = np.random.default_rng(3)
    x = (gaussian_filter(rng.standard_normal((192, 256)), 3) * 400 + np.linspace(0, 80, 256)[None, :]).astype(np.float32)
    x -= x.mean()
    raw = np.abs(np.fft.rfft2(x)) ** 2
    per = S.make_periodic_power(x.shape, "opencv")(x.copy(), np.empty(raw.shape, np.float32))
    # along omega_y = 0 at high omega_x the plain DFT holds the ramp's jump (~1/k^2), the periodic component none
    assert per[0, 60:].mean() < 1e-3 * raw[0, 60:].mean()
    # the texture itself, at low frequencies off the axes, is kept
    np.testing.assert_allclose(per[3:12, 3:12].sum(), raw[3:12, 3:12].sum(), rtol=0.1)


def test_spectral_fit_takes_the_frame_as_it_is():
    """spectral-fit takes no window and leaves the mean in the DC bin, which its spectrum sets to 0.

    A grey offset of 100 levels changes no other bin beyond float32 rounding.
    """
    from mmbvel import Estimator
    from mmbvel.estimator import _spectrum as S

    rng = np.random.default_rng(0)
    frame = (120 + 30 * rng.standard_normal((192, 256))).clip(0, 255).astype(np.uint8)
    est = Estimator(25.0)
    est.estimate(frame)
    x = frame.astype(np.float32)
    est.front_end.apply_window(x)
    np.testing.assert_array_equal(x, frame.astype(np.float32))
    g = S.make_periodic_power(x.shape, "opencv")
    P0 = g(x - np.float32(x.mean()), np.empty((192, 129), np.float32))
    P1 = g(x + np.float32(100.0), np.empty((192, 129), np.float32))
    assert P1[0, 0] == 0.0
    np.testing.assert_allclose(P1, P0, rtol=1e-3, atol=1e-6 * float(np.median(P0)))
    paper = Estimator(25.0, "combined")
    paper.estimate(frame)
    assert float(paper.front_end.window[0, 0]) == 0.0  # the paper's methods keep the Hann window


def test_plain_blur_evidence_tells_a_v_from_a_plain_blur():
    """Samples drawn about a V favour the V; samples about the same path with no stroke favour the plain blur."""
    rng = np.random.default_rng(5)
    theta = (80.0, 2.0, 20.0)  # a flat V: u = 4 vc
    p, kx, ky, group = _synthetic_spectrum(theta, rng)
    assert M.plain_blur_evidence(p, kx, ky, group, 6, theta) > 100
    plain = (80.0, 2.0, 2.0)
    Mplain = 40.0 * M._blurred_power(*_cubature(kx, ky, (192, 256)), kx.size, plain, None, False) + 1.0
    q = Mplain * rng.exponential(size=kx.size)
    assert M.plain_blur_evidence(q, kx, ky, group, 6, theta) < 0
