"""Tests of mmbvel.physics: the MMB relations of the paper, Sec. II (eqs. 6-22)."""

from __future__ import annotations

import numpy as np
import pytest

from mmbvel import physics as ph

SEEDS = [0, 1, 2, 3, 4]


def _random_motion(seed, n=8):
    """Random (u, v, vc) with u > 0, |v| < vc (a proper V: m1 > 0 > m2)."""
    rng = np.random.default_rng(seed)
    vc = rng.uniform(10.0, 40.0, n)
    u = rng.uniform(5.0, 120.0, n)
    v = rng.uniform(-0.8, 0.8, n) * vc
    return u, v, vc


def _random_angles(seed, n=8):
    """Random (alpha, beta) arrays in the physical range and one scalar vc."""
    rng = np.random.default_rng(seed)
    alpha = rng.uniform(0.15, 1.3, n)
    # alpha + |beta| < pi/2 keeps m1 > 0 > m2 (|v| < vc), the principal branch of eqs. 9-10
    beta = rng.uniform(-1.0, 1.0, n) * np.minimum(0.35, np.pi / 2 - alpha - 0.05)
    vc = float(rng.uniform(10.0, 40.0))
    return alpha, beta, vc


def _central_jacobian(f, x1, x2, h=1e-6):
    """Central finite-difference Jacobian of f(x1, x2) -> (y1, y2), shape (..., 2, 2)."""
    cols = []
    for d1, d2 in ((h, 0.0), (0.0, h)):
        p = np.array(f(x1 + d1, x2 + d2))
        m = np.array(f(x1 - d1, x2 - d2))
        cols.append((p - m) / (2 * h))  # shape (2, ...): rows are outputs
    J = np.stack(cols, axis=-1)  # (2, ..., 2): output, ..., input
    return np.moveaxis(J, 0, -2)


# --------------------------------------------------------------------------- round trips


def test_known_values_eq6_to_eq8():
    """Eqs. 6-8 on a hand-computed case: u=50, v=5, vc=25 gives m1=0.6, m2=-0.4 and back."""
    m1, m2 = ph.slopes_from_velocity(50.0, 5.0, 25.0)
    assert m1 == pytest.approx(0.6)
    assert m2 == pytest.approx(-0.4)
    u, v = ph.velocity_from_slopes(0.6, -0.4, 25.0)
    assert u == pytest.approx(50.0)
    assert v == pytest.approx(5.0)


@pytest.mark.parametrize("seed", SEEDS)
def test_slopes_velocity_round_trip(seed):
    """velocity_from_slopes inverts slopes_from_velocity (eqs. 6 -> 7-8) and m1 > 0 > m2."""
    u, v, vc = _random_motion(seed)
    m1, m2 = ph.slopes_from_velocity(u, v, vc)
    np.testing.assert_allclose(m1, (vc + v) / u, rtol=1e-12)
    np.testing.assert_allclose(m2, (v - vc) / u, rtol=1e-12)
    assert np.all(m1 > 0) and np.all(m2 < 0)
    u2, v2 = ph.velocity_from_slopes(m1, m2, vc)
    np.testing.assert_allclose(u2, u, rtol=1e-12)
    np.testing.assert_allclose(v2, v, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("seed", SEEDS)
def test_ridge_slopes_round_trip(seed):
    """Ridge slopes are gamma = -1/m, and velocity_from_ridge_slopes inverts ridge_slopes_from_velocity."""
    u, v, vc = _random_motion(seed)
    g1, g2 = ph.ridge_slopes_from_velocity(u, v, vc)
    m1, m2 = ph.slopes_from_velocity(u, v, vc)
    np.testing.assert_allclose(g1, -1.0 / m1, rtol=1e-12)
    np.testing.assert_allclose(g2, -1.0 / m2, rtol=1e-12)
    assert np.all(g1 < 0) and np.all(g2 > 0)
    u2, v2 = ph.velocity_from_ridge_slopes(g1, g2, vc)
    np.testing.assert_allclose(u2, u, rtol=1e-12)
    np.testing.assert_allclose(v2, v, rtol=1e-10, atol=1e-10)


def test_ridge_slopes_sign_of_v():
    """Positive v (ground moving down the image) is recovered as positive from the ridge slopes."""
    g1, g2 = ph.ridge_slopes_from_velocity(50.0, 5.0, 25.0)
    u, v = ph.velocity_from_ridge_slopes(g1, g2, 25.0)
    assert u == pytest.approx(50.0)
    assert v == pytest.approx(5.0)
    assert v > 0


@pytest.mark.parametrize("seed", SEEDS)
def test_angles_slopes_round_trip(seed):
    """slopes_from_angles inverts angles_from_slopes (eqs. 9-10) both ways."""
    u, v, vc = _random_motion(seed)
    m1, m2 = ph.slopes_from_velocity(u, v, vc)
    alpha, beta = ph.angles_from_slopes(m1, m2)
    np.testing.assert_allclose(alpha, (np.arctan(m1) - np.arctan(m2)) / 2, rtol=1e-12)
    np.testing.assert_allclose(beta, (np.arctan(m1) + np.arctan(m2)) / 2, rtol=1e-12, atol=1e-15)
    b1, b2 = ph.slopes_from_angles(alpha, beta)
    np.testing.assert_allclose(b1, m1, rtol=1e-12)
    np.testing.assert_allclose(b2, m2, rtol=1e-12)

    a, b, _ = _random_angles(seed)
    a2, b2_ = ph.angles_from_slopes(*ph.slopes_from_angles(a, b))
    np.testing.assert_allclose(a2, a, rtol=1e-12)
    np.testing.assert_allclose(b2_, b, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("seed", SEEDS)
def test_velocity_from_angles_matches_slopes(seed):
    """velocity_from_angles (exact) equals velocity_from_slopes for the same V."""
    u, v, vc = _random_motion(seed)
    m1, m2 = ph.slopes_from_velocity(u, v, vc)
    alpha, beta = ph.angles_from_slopes(m1, m2)
    ua, va = ph.velocity_from_angles(alpha, beta, vc)
    us, vs = ph.velocity_from_slopes(m1, m2, vc)
    np.testing.assert_allclose(ua, us, rtol=1e-10)
    np.testing.assert_allclose(va, vs, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ua, u, rtol=1e-10)


def test_approx_velocity_equals_exact_at_zero_slip():
    """Eqs. 11-12 (small-slip) equal the exact eqs. 7-8 at beta = 0 and differ at beta != 0."""
    alpha = np.linspace(0.1, 1.4, 9)
    vc = 25.0
    ue, ve = ph.velocity_from_angles(alpha, 0.0, vc)
    ua, va = ph.velocity_from_angles_approx(alpha, 0.0, vc)
    np.testing.assert_allclose(ua, ue, rtol=1e-12)
    np.testing.assert_allclose(ua, vc / np.tan(alpha), rtol=1e-12)
    np.testing.assert_allclose(va, 0.0, atol=1e-12)
    np.testing.assert_allclose(ve, 0.0, atol=1e-12)

    beta = 0.2
    ue, ve = ph.velocity_from_angles(alpha, beta, vc)
    ua, va = ph.velocity_from_angles_approx(alpha, beta, vc)
    assert np.all(np.abs(ua - ue) > 1e-3 * np.abs(ue))
    assert np.all(np.abs(va - ve) > 1e-3 * np.abs(ve))


# --------------------------------------------------------------------------- Jacobians


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_angles_wrt_slopes_fd(seed):
    """F_M of eq. 16 equals the central-difference Jacobian of angles_from_slopes."""
    u, v, vc = _random_motion(seed)
    m1, m2 = ph.slopes_from_velocity(u, v, vc)
    J = ph.jacobian_angles_wrt_slopes(m1, m2)
    assert J.shape == (m1.size, 2, 2)
    fd = _central_jacobian(ph.angles_from_slopes, m1, m2)
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_velocity_wrt_angles_eq19_fd(seed):
    """F_theta of eq. 19 equals the central-difference Jacobian of the small-slip eqs. 11-12."""
    alpha, beta, vc = _random_angles(seed)
    J = ph.jacobian_velocity_wrt_angles(alpha, beta, vc)
    fd = _central_jacobian(lambda a, b: ph.velocity_from_angles_approx(a, b, vc), alpha, beta)
    scale = np.abs(J).max()
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-9 * scale)
    np.testing.assert_array_equal(J[..., 0, 1], 0.0)  # u of eq. 11 does not depend on beta


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_velocity_wrt_angles_exact_fd(seed):
    """The exact d(u, v)/d(alpha, beta) equals the central-difference Jacobian of velocity_from_angles."""
    alpha, beta, vc = _random_angles(seed)
    J = ph.jacobian_velocity_wrt_angles_exact(alpha, beta, vc)
    fd = _central_jacobian(lambda a, b: ph.velocity_from_angles(a, b, vc), alpha, beta)
    scale = np.abs(J).max()
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-9 * scale)


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_velocity_wrt_ridge_slopes_fd(seed):
    """d(u, v)/d(gamma1, gamma2) equals the central-difference Jacobian of velocity_from_ridge_slopes."""
    u, v, vc = _random_motion(seed)
    g1, g2 = ph.ridge_slopes_from_velocity(u, v, vc)
    J = ph.jacobian_velocity_wrt_ridge_slopes(g1, g2, vc)
    fd = _central_jacobian(lambda a, b: ph.velocity_from_ridge_slopes(a, b, vc), g1, g2)
    scale = np.abs(J).max()
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-9 * scale)


@pytest.mark.parametrize("seed", SEEDS)
def test_jacobian_eq20_form(seed):
    """Eq. 20: |F_theta| = [[vc + u^2/vc, 0], [(vc + u^2/vc) tan b, u / cos^2 b]] with u = vc / tan a."""
    alpha, beta, vc = _random_angles(seed)
    F = ph.jacobian_velocity_wrt_angles(alpha, beta, vc)
    u, _ = ph.velocity_from_angles_approx(alpha, beta, vc)  # eq. 11
    k = vc + u**2 / vc
    np.testing.assert_allclose(np.abs(F[..., 0, 0]), k, rtol=1e-12)
    np.testing.assert_allclose(np.abs(F[..., 0, 1]), 0.0, atol=0.0)
    np.testing.assert_allclose(np.abs(F[..., 1, 0]), k * np.abs(np.tan(beta)), rtol=1e-12)
    np.testing.assert_allclose(np.abs(F[..., 1, 1]), u / np.cos(beta) ** 2, rtol=1e-12)
    # signs of eq. 19: du/dalpha < 0, dv/dbeta > 0
    assert np.all(F[..., 0, 0] < 0) and np.all(F[..., 1, 1] > 0)


# --------------------------------------------------------------------------- covariance


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_velocity_covariance_monte_carlo(seed):
    """velocity_covariance(exact=True) matches a seeded Monte Carlo of eqs. 7-8 within 5 %."""
    rng = np.random.default_rng(100 + seed)
    vc = rng.uniform(15.0, 35.0)
    u = rng.uniform(20.0, 90.0)
    v = rng.uniform(-0.5, 0.5) * vc
    m1, m2 = ph.slopes_from_velocity(u, v, vc)
    s1, s2 = 2e-3 * abs(m1), 3e-3 * abs(m2)
    C = ph.velocity_covariance(m1, m2, s1, s2, vc, exact=True)
    assert C.shape == (2, 2)

    n = 200_000
    mm1 = m1 + s1 * rng.standard_normal(n)
    mm2 = m2 + s2 * rng.standard_normal(n)
    uu, vv = ph.velocity_from_slopes(mm1, mm2, vc)
    C_mc = np.cov(np.stack([uu, vv]))

    np.testing.assert_allclose(np.diag(C), np.diag(C_mc), rtol=0.05)
    norm = np.sqrt(C_mc[0, 0] * C_mc[1, 1])
    assert abs(C[0, 1] - C_mc[0, 1]) < 0.05 * norm
    np.testing.assert_allclose(C[0, 1], C[1, 0], rtol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_velocity_covariance_small_slip_monte_carlo(seed):
    """velocity_covariance(exact=False) matches a Monte Carlo through eqs. 9-12 (the small-slip chain)."""
    rng = np.random.default_rng(200 + seed)
    vc, u, v = 25.0, rng.uniform(20.0, 80.0), rng.uniform(3.0, 10.0)
    m1, m2 = ph.slopes_from_velocity(u, v, vc)
    s1, s2 = 2e-3 * abs(m1), 2e-3 * abs(m2)
    C = ph.velocity_covariance(m1, m2, s1, s2, vc, exact=False)

    n = 200_000
    a, b = ph.angles_from_slopes(m1 + s1 * rng.standard_normal(n), m2 + s2 * rng.standard_normal(n))
    uu, vv = ph.velocity_from_angles_approx(a, b, vc)
    C_mc = np.cov(np.stack([uu, vv]))
    np.testing.assert_allclose(np.diag(C), np.diag(C_mc), rtol=0.05)
    # and it differs from the exact covariance at this non-zero slip
    C_exact = ph.velocity_covariance(m1, m2, s1, s2, vc, exact=True)
    assert abs(C[0, 0] - C_exact[0, 0]) > 0.01 * C_exact[0, 0]


@pytest.mark.parametrize("seed", SEEDS)
def test_velocity_covariance_equals_ridge_propagation(seed):
    """exact=True equals J_gamma C_gamma J_gamma^T with sigma_gamma = sigma_m gamma^2."""
    u, v, vc = _random_motion(seed, n=5)
    rng = np.random.default_rng(seed + 50)
    m1, m2 = ph.slopes_from_velocity(u, v, vc)
    s1 = rng.uniform(0.001, 0.05, u.size)
    s2 = rng.uniform(0.001, 0.05, u.size)
    C = ph.velocity_covariance(m1, m2, s1, s2, vc, exact=True)

    g1, g2 = ph.ridge_slopes_from_velocity(u, v, vc)
    J = ph.jacobian_velocity_wrt_ridge_slopes(g1, g2, vc)
    C_g = ph.slope_covariance(s1 * g1**2, s2 * g2**2)
    C_ridge = J @ C_g @ np.swapaxes(J, -1, -2)
    scale = np.abs(C).max()
    np.testing.assert_allclose(C, C_ridge, rtol=1e-8, atol=1e-12 * scale)


def test_slope_covariance_is_diagonal_eq13():
    """C_M of eq. 13 is diag(sigma_m1^2, sigma_m2^2)."""
    C = ph.slope_covariance(0.2, 0.3)
    np.testing.assert_allclose(C, [[0.04, 0.0], [0.0, 0.09]], rtol=1e-12)
    assert C[0, 1] == 0.0 and C[1, 0] == 0.0


# --------------------------------------------------------------------------- optimal modulation


@pytest.mark.parametrize("u", [8.0, 25.0, 60.0, 100.0])
@pytest.mark.parametrize("beta", [0.0, 0.2])
def test_modulation_cost_argmin_at_u(u, beta):
    """Eq. 21-22: modulation_cost over a grid of vc is smallest at vc = u."""
    step = 0.1
    vc = np.arange(1.0, 200.0 + step / 2, step)
    cost = ph.modulation_cost(vc, u, beta)
    assert abs(vc[np.argmin(cost)] - u) <= step / 2
    assert ph.modulation_cost(u, u, beta) == pytest.approx(4 * u**2 * (1 + np.tan(beta) ** 2))


@pytest.mark.parametrize("u", [8.0, 25.0, 60.0, 100.0])
def test_error_propagation_ratios_minimal_at_vc_equals_u(u):
    """The sum of squared error propagation ratios (Fig. 8) is minimal near vc = u at beta = 0."""
    step = 0.25
    vc = np.arange(1.0, 200.0 + step / 2, step)
    # one scalar vc at a time (array vc: see test_jacobian_velocity_wrt_angles_array_vc)
    r = np.array([ph.error_propagation_ratios(u, 0.0, c) for c in vc])
    total = (r**2).sum(axis=1)
    assert abs(vc[np.argmin(total)] - u) <= step
    # sigma_u / sigma_alpha is vc + u^2 / vc (eq. 20), at least 2u, reached at vc = u
    np.testing.assert_allclose(r[:, 0], vc + u**2 / vc, rtol=1e-9)
    assert r[:, 0].min() == pytest.approx(2 * u, rel=1e-3)
    np.testing.assert_allclose(r[:, 1], 0.0, atol=1e-9 * u)  # tan(beta) = 0
    np.testing.assert_allclose(r[:, 2], u, rtol=1e-9)  # u / cos^2(0)


def test_jacobian_velocity_wrt_angles_array_vc():
    """An array vc (one per point) gives the same Jacobian as evaluating each point with its scalar vc."""
    alpha = np.array([0.3, 0.6, 0.9])
    beta = np.array([0.05, -0.1, 0.2])
    vc = np.array([10.0, 25.0, 40.0])
    J = ph.jacobian_velocity_wrt_angles(alpha, beta, vc)
    for i in range(3):
        np.testing.assert_allclose(J[i], ph.jacobian_velocity_wrt_angles(alpha[i], beta[i], vc[i]), rtol=1e-12)
    # the exact Jacobian already broadcasts; the small-slip one must match its shape
    assert J.shape == ph.jacobian_velocity_wrt_angles_exact(alpha, beta, vc).shape


def test_error_propagation_ratios_vc_sweep():
    """error_propagation_ratios accepts an array of vc (the Fig. 8 sweep) and matches scalar calls."""
    vc = np.array([10.0, 25.0, 50.0])
    r = np.array(ph.error_propagation_ratios(25.0, 2.0, vc))
    expected = np.array([ph.error_propagation_ratios(25.0, 2.0, c) for c in vc]).T
    np.testing.assert_allclose(r, expected, rtol=1e-12)


def test_optimal_modulation_speed():
    """Eq. 22: vc_opt = |u|."""
    assert ph.optimal_modulation_speed(-30) == 30
    assert ph.optimal_modulation_speed(42.5) == 42.5
    np.testing.assert_array_equal(ph.optimal_modulation_speed([-3.0, 4.0]), [3.0, 4.0])


# --------------------------------------------------------------------------- standstill


def test_standstill():
    """At standstill the ridge slopes are 0, giving u == 0 and an undefined (nan) v."""
    u, v = ph.velocity_from_ridge_slopes(0.0, 0.0, 25.0)
    assert u == 0.0
    assert np.isnan(v)
    g1, g2 = ph.ridge_slopes_from_velocity(0.0, 0.0, 25.0)
    assert g1 == 0.0 and g2 == 0.0
    # vertical segments: alpha = pi/2
    alpha, beta = ph.angles_from_slopes(*ph.slopes_from_velocity(0.0, 0.0, 25.0))
    assert alpha == pytest.approx(np.pi / 2)
    assert beta == pytest.approx(0.0)


def _paired_turn_lean(render, n_pairs, rng, u_range=(4.0, 6.0), lateral_accel=12.0):
    """Mean over frame pairs at +w and -w (same ground, origin and noise) of (u(+w) - u(-w)) / (2 u), with the
    lean of the old convention (the view at m = 0 as the reference: w m_c / u) and w u T / (4 vc) for scale."""
    from mmbvel.estimator import Estimator

    leans, lever, bend = [], [], []
    for i in range(n_pairs):
        u = float(rng.uniform(*u_range))
        w = lateral_accel / u
        reads = []
        for sign in (1.0, -1.0):
            frame, (T, hs, scale) = render(u, sign * w, i)
            r = Estimator(VC_TURN, speed_unit="m/s").estimate(frame)
            assert r.valid
            reads.append(r.u)
        leans.append((reads[0] - reads[1]) / (2 * u))
        lever.append(w * (hs / 2) / (scale * u))
        bend.append(w * u * T / (4 * VC_TURN))
    return np.mean(leans), np.std(leans) / np.sqrt(n_pairs), np.mean(lever), np.mean(bend)


VC_TURN = 10.0


def test_a_steady_turn_does_not_lean_u_on_frames_of_a_brute_force_render():
    """Frames rendered apart from mmbvel.sim (a vehicle's pose integrated in the world, every pixel sampled at
    every step; tests/brute_force.py) at +w and -w: u reads the velocity at the centre of the swept view. The bend
    of one trail through the turn's field, w u T / (4 vc), does not show, nor does the lean that taking the view
    at the stroke's start as the reference would give (w m_c / u, 4 x larger here)."""
    from brute_force import brute_force_frame

    from mmbvel import sim

    tex = sim.load_texture("polyhaven_asphalt_02").astype(float)
    sensor = sim.SensorConfig(vc=VC_TURN, speed_unit="m/s", scale=625.0).with_half_stroke(40.0)
    rng = np.random.default_rng(26)

    def render(u, w, i):
        k = sensor.px_per_unit_time
        r = np.random.default_rng([26, i])
        origin = tuple(r.uniform(0, 1500, 2))
        f = brute_force_frame(tex, u_px=u * k, v_px=0.02 * u * k, w=w, exposure=sensor.exposure, half_stroke_px=40.0,
                              shape=(96, 128), origin=origin, n=400)
        f = np.clip(np.rint(f + r.normal(0.0, 2.0, f.shape)), 0, 255).astype(np.uint8)
        return f, (sensor.exposure, 40.0, 625.0)

    lean, se, lever, bend = _paired_turn_lean(render, 6, rng)
    assert lever > 3 * bend > 0.002
    assert abs(lean) < max(3 * se, 0.3 * bend)
    assert abs(lean) < 0.25 * lever


def test_a_steady_turn_does_not_lean_u_on_the_simulators_frames():
    """The simulator's turning frames read as the brute force's do: u at the centre of the swept view."""
    from mmbvel import sim

    tex = sim.load_texture("polyhaven_asphalt_04")
    sensor = sim.SensorConfig(vc=VC_TURN, speed_unit="m/s", scale=625.0, noise_sigma=2.0).with_half_stroke(40.0)
    rng = np.random.default_rng(27)

    def render(u, w, i):
        origin = tuple(np.random.default_rng([27, i]).uniform(0, 1500, 2))
        motion = sim.MotionState(u=u, v=0.02 * u, yaw_rate=w, origin=origin)
        return sim.render_frame(tex, sensor, motion, rng=i), (sensor.exposure, 40.0, 625.0)

    lean, se, lever, bend = _paired_turn_lean(render, 8, rng)
    assert abs(lean) < max(3 * se, 0.3 * bend)
    assert abs(lean) < 0.25 * lever


def test_a_change_of_u_or_v_during_the_exposure_leans_a_brute_force_render_as_the_corrections_model():
    """Frames rendered apart from mmbvel.sim with u changing at +-a, then v at +-a, during the exposure (same ground
    and noise): the part of v's error that changes sign with du/dt is about vc a T / (4 u), and of u's with dv/dt
    about u a T / (4 vc); velocity_while_speeding_up and velocity_while_v_changes leave under half of each."""
    from brute_force import brute_force_frame

    from mmbvel import sim
    from mmbvel.estimator import Estimator

    tex = sim.load_texture("polyhaven_asphalt_02").astype(float)
    sensor = sim.SensorConfig(vc=VC_TURN, speed_unit="m/s", scale=625.0).with_half_stroke(40.0)
    k, T, a = sensor.px_per_unit_time, sensor.exposure, 40.0
    leans = {"u": [], "v": []}
    for i in range(6):
        r = np.random.default_rng([28, i])
        origin, noise = tuple(r.uniform(0, 1500, 2)), r.normal(0.0, 2.0, (96, 128))
        u = float(r.uniform(6.0, 10.0))
        for which in ("u", "v"):
            reads = []
            for sign in (1.0, -1.0):
                acc = {f"accel_{which}_px": sign * a * k}
                f = brute_force_frame(tex, u_px=u * k, v_px=0.02 * u * k, w=0.0, exposure=T, half_stroke_px=40.0,
                                      shape=(96, 128), origin=origin, n=400, **acc)
                est = Estimator(VC_TURN, speed_unit="m/s").estimate(np.clip(np.rint(f + noise), 0, 255).astype(np.uint8))
                assert est.valid
                if which == "u":
                    corrected = ph.velocity_while_speeding_up(est.u, est.v, sign * a, T, VC_TURN)[1]
                    reads.append((est.v, corrected, VC_TURN * a * T / (4 * u)))
                else:
                    corrected = ph.velocity_while_v_changes(est.u, est.v, sign * a, T, VC_TURN)[0] / u
                    reads.append((est.u / u, corrected, a * T / (4 * VC_TURN)))
            (up, up_c, predicted), (down, down_c, _) = reads
            leans[which].append(((up - down) / 2, (up_c - down_c) / 2, predicted))
    for which in ("u", "v"):
        before, after, predicted = np.mean(leans[which], axis=0)
        assert before == pytest.approx(predicted, rel=0.35), which
        assert abs(after) < 0.5 * before, which


def test_a_turn_rendered_in_one_piece_does_not_lean_u():
    """A slow turn at the drive's step bound (0.25 px) is rendered as one rotated ground and one PSF: the PSF
    follows the field at the image centre, so the frames do not lean. (A PSF that turned with the ground instead
    read u 1.2 x w u T / (4 vc) low; the travel of the centre's point at t = 0, as far high.)"""
    from mmbvel import sim

    tex = sim.load_texture("polyhaven_asphalt_02")
    sensor = sim.SensorConfig(vc=VC_TURN, speed_unit="m/s", scale=625.0, noise_sigma=2.0,
                              max_step_px=0.25).with_half_stroke(26.0)

    def render(u, w, i):
        origin = tuple(np.random.default_rng([29, i]).uniform(0, 1500, 2))
        motion = sim.MotionState(u=u, v=0.02 * u, yaw_rate=w, origin=origin)
        return sim.render_frame(tex, sensor, motion, rng=i), (sensor.exposure, 26.0, 625.0)

    lean, se, _, bend = _paired_turn_lean(render, 8, np.random.default_rng(29), u_range=(28.0, 32.0),
                                          lateral_accel=10.0)
    assert bend > 0.0015
    assert abs(lean) < max(3 * se, 0.3 * bend)


def test_velocity_while_v_changes_inverts_the_lean_of_both_slopes():
    """Slopes read with the up-stroke at v - a T / 4 and the return at v + a T / 4 give back (u, v) exactly."""
    u, v, vc, a, T = 40.0, 1.5, 25.0, 30.0, 0.012
    d = a * T / 4
    m1, m2 = (vc + v - d) / u, (v + d - vc) / u
    u_read, v_read = ph.velocity_from_slopes(m1, m2, vc)
    assert u_read > u
    assert ph.velocity_while_v_changes(u_read, v_read, a, T, vc) == pytest.approx((u, v), rel=1e-12)
    assert ph.velocity_while_v_changes(u_read, v_read, 0.0, T, vc) == (u_read, v_read)


def test_a_speed_change_during_the_exposure_leans_v_and_the_correction_takes_it_out():
    """Frames with u growing and shrinking at 8 m/s^2 (same ground, origin and noise): the part of v's error that
    changes sign is about vc a T / (4 u), and velocity_while_speeding_up leaves under half of it; u barely moves."""
    from mmbvel import sim
    from mmbvel.estimator import Estimator

    rng = np.random.default_rng(2)
    tex = sim.load_texture("polyhaven_asphalt_floor")
    before, after, predicted, du = [], [], [], []
    for i in range(8):
        u, v, hs = float(rng.uniform(8, 30)), float(rng.uniform(-2, 2)), float(rng.uniform(30, 50))
        sensor = sim.SensorConfig(noise_sigma=2.0).with_half_stroke(hs)
        a = 8.0 * 3.6  # 8 m/s^2 in km/h per second
        origin = tuple(rng.uniform(0, 800, 2))
        reads = []
        for sign in (1.0, -1.0):
            motion = sim.MotionState(u=u, v=v, accel_u=sign * a, origin=origin)
            r = Estimator(25.0).estimate(sim.render_frame(tex, sensor, motion, rng=i))
            assert r.valid
            reads.append((r.u, r.v, ph.velocity_while_speeding_up(r.u, r.v, sign * a, sensor.exposure, 25.0)[1]))
        (u_up, v_up, v_up_c), (u_down, v_down, v_down_c) = reads
        before.append((v_up - v_down) / 2)
        after.append((v_up_c - v_down_c) / 2)
        predicted.append(25.0 * a * sensor.exposure / (4 * u))
        du.append((u_up - u_down) / (2 * u))
    assert np.mean(before) == pytest.approx(np.mean(predicted), rel=0.5)
    assert abs(np.mean(after)) < 0.5 * np.mean(before)
    assert abs(np.mean(du)) < 0.001


def test_velocity_while_speeding_up_inverts_the_two_halves_speeds():
    """Slopes read with the up-stroke at u - a T / 4 and the return at u + a T / 4 give back (u, v) to first order."""
    u, v, vc, a, T = 20.0, 1.2, 25.0, 30.0, 0.012
    m1, m2 = (vc + v) / (u - a * T / 4), (v - vc) / (u + a * T / 4)
    u_read, v_read = ph.velocity_from_slopes(m1, m2, vc)
    assert v_read - v == pytest.approx(vc * a * T / (4 * u), rel=0.1)
    u_c, v_c = ph.velocity_while_speeding_up(u_read, v_read, a, T, vc)
    assert abs(v_c - v) < 0.01 * abs(v_read - v) and abs(u_c - u) < 0.001
    assert ph.velocity_while_speeding_up(u_read, v_read, 0.0, T, vc) == (u_read, v_read)
