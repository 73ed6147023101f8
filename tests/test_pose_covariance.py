"""The dead-reckoned pose's covariance: closed forms, a Monte Carlo of the dead reckoning itself, gaps."""

import math

import numpy as np
import pytest

from mmbvel.evaluation import pose_coverage
from mmbvel.tracking import DeadReckoner, PoseCovariance, PoseNoise

FPS = 30.0


def _quiet(**kw):
    base = dict(gyro_noise=0.0, gyro_bias_sigma=0.0, scale_sigma=0.0, mount_sigma_deg=0.0)
    return PoseNoise(**{**base, **kw})


def test_a_gyro_bias_turns_the_heading_and_bends_the_path_as_its_closed_form():
    """Straight at u: a bias b gives psi = b t and a lateral error b u t^2 / 2."""
    pc = PoseCovariance(_quiet(gyro_bias_sigma=0.001))
    u, n = 10.0, 600
    for k in range(n):
        pc.step(1 / FPS, 0.0, u, 0.0, (0.0, 0.0, 0.0))
    T = n / FPS
    sx, sy, sh = pc.sigmas
    assert sh == pytest.approx(0.001 * T, rel=1e-9)
    assert sy == pytest.approx(0.001 * u * T * T / 2, rel=2e-3)
    assert sx == pytest.approx(0.0, abs=1e-9)


def test_the_frames_white_errors_grow_as_the_root_of_time_and_a_gap_as_its_length():
    pc = PoseCovariance(_quiet())
    for k in range(300):
        pc.step(1 / FPS, 0.0, 10.0, 0.0, (0.04, 0.01, 0.0))
    assert pc.sigmas[0] == pytest.approx(0.2 * math.sqrt(300) / FPS, rel=1e-9)
    before = pc.P[0, 0]
    for k in range(30):  # a second without a measurement: the filter's 0.05 m/s error held over it
        pc.step(1 / FPS, 0.0, 10.0, 0.0, (0.0025, 0.0025, 0.0), measured=False)
    assert pc.P[0, 0] - before == pytest.approx(0.05**2 * 1.0**2, rel=1e-9)


def test_the_covariance_matches_a_monte_carlo_of_the_dead_reckoning():
    """Random bias, scale, mount and frame noise through DeadReckoner on a curving drive: the spread of the end
    pose matches the propagated covariance (a model that shares none of its linearisation)."""
    rng = np.random.default_rng(31)
    noise = PoseNoise(gyro_noise=0.002, gyro_rate=FPS, gyro_bias_sigma=0.001, scale_sigma=0.004,
                      mount_sigma_deg=0.3)
    n = 450
    t = np.arange(n) / FPS
    u = 12.0 + 3.0 * np.sin(2 * np.pi * t / 9.0)
    v = 0.2 * np.sin(2 * np.pi * t / 4.0)
    r = 0.25 * np.sin(2 * np.pi * t / 7.0)
    su, sv = 0.03, 0.02

    def drive(bias, scale, mount, nu, nv, nr):
        dr = DeadReckoner()
        c, s = math.cos(mount), math.sin(mount)
        for k in range(n):
            uu, vv = (1 + scale) * (u[k] + nu[k]), (1 + scale) * (v[k] + nv[k])
            dr.step(t[k], c * uu - s * vv, s * uu + c * vv, r[k] + bias + nr[k])
        return dr.x, dr.y, dr.heading

    x0, y0, h0 = drive(0.0, 0.0, 0.0, np.zeros(n), np.zeros(n), np.zeros(n))
    ends = []
    for _ in range(600):
        ends.append(drive(rng.normal(0, noise.gyro_bias_sigma), rng.normal(0, noise.scale_sigma),
                          rng.normal(0, math.radians(noise.mount_sigma_deg)), rng.normal(0, su, n),
                          rng.normal(0, sv, n), rng.normal(0, noise.gyro_noise, n)))
    e = np.array(ends) - (x0, y0, h0)
    empirical = np.cov(e.T)
    pc = PoseCovariance(noise)
    ref = DeadReckoner()
    for k in range(n):
        ref.step(t[k], u[k], v[k], r[k])
        if k:
            pc.step(1 / FPS, ref.heading, u[k], v[k], (su * su, sv * sv, 0.0))
    P = pc.P[:3, :3]
    np.testing.assert_allclose(np.sqrt(np.diag(P)), np.sqrt(np.diag(empirical)), rtol=0.12)
    rho_p = P[0, 1] / math.sqrt(P[0, 0] * P[1, 1])
    rho_e = empirical[0, 1] / math.sqrt(empirical[0, 0] * empirical[1, 1])
    assert rho_p == pytest.approx(rho_e, abs=0.1)
    # and the end errors fall inside their 2-sigma ellipse as a Gaussian's do (86.5 %)
    cov = pose_coverage(e[:, 0], e[:, 1], np.full(len(e), math.sqrt(P[0, 0])), np.full(len(e), math.sqrt(P[1, 1])),
                        np.full(len(e), P[0, 1]))
    assert cov["inside_2sigma"] == pytest.approx(0.865, abs=0.05)


def test_pose_noise_checks_its_values():
    with pytest.raises(ValueError, match="scale_sigma"):
        PoseNoise(scale_sigma=-0.1)
    with pytest.raises(ValueError, match="gyro_rate"):
        PoseNoise(gyro_rate=0.0)


def test_pose_coverage_turns_the_covariance_with_the_alignment():
    """An error along x with a covariance long in y: outside; turned by 90 degrees, the same error is inside."""
    r = pose_coverage([3.0], [0.0], [1.0], [4.0])
    assert r["inside_2sigma"] == 0.0
    r = pose_coverage([3.0], [0.0], [1.0], [4.0], rotation=math.pi / 2)
    assert r["inside_2sigma"] == 1.0
