"""The tracking layer and ``mmbvel track``: filter maths, mount, gyro heading, dead reckoning, frame sources, CLI."""

import math
import threading

import cv2
import numpy as np
import pytest

from mmbvel import EstimateResult, Estimator
from mmbvel.cli.main import main
from mmbvel.io import FrameSourceError, Prefetcher, open_source, read_tum, read_velocity
from mmbvel.sim import MotionState, SensorConfig, load_texture, render_frame
from mmbvel.tracking import (
    CHI2_2DOF_999,
    DeadReckoner,
    GyroInterpolator,
    Mount,
    Tracker,
    FILTER_MODELS,
    bridged_yaw_rate_sigma,
    VelocityFilter,
    find_gyro_gaps,
    integrate_heading,
    kf_predict,
    kf_update,
    singer_transition,
    velocity_update,
    track_frames,
)

VC = 6.944  # m/s (25 km/h)
FPS = 30.0
U_TRUE, V_TRUE = 10.0, 0.3  # m/s
N_FRAMES = 24
BAD_FRAME = 12


# ------------------------------------------------------------------ Kalman filter
def test_kf_update_matches_a_hand_computed_example():
    """Diagonal and correlated 2-D updates against values worked out by hand."""
    x, P, y, nis = kf_update([10.0, 0.0], np.diag([4.0, 1.0]), [12.0, 1.0], np.diag([4.0, 1.0]))
    # K = P (P + R)^-1 = diag(1/2, 1/2)
    np.testing.assert_allclose(x, [11.0, 0.5])
    np.testing.assert_allclose(P, np.diag([2.0, 0.5]))
    np.testing.assert_allclose(y, [2.0, 1.0])
    assert nis == pytest.approx(2.0**2 / 8.0 + 1.0**2 / 2.0)

    # P = [[2, 1], [1, 2]], R = I: S^-1 = [[3, -1], [-1, 3]] / 8, K = [[5, 1], [1, 5]] / 8
    x, P, y, nis = kf_update([0.0, 0.0], [[2.0, 1.0], [1.0, 2.0]], [1.0, 0.0], np.eye(2))
    np.testing.assert_allclose(x, [5 / 8, 1 / 8])
    np.testing.assert_allclose(P, np.array([[5.0, 1.0], [1.0, 5.0]]) / 8)
    assert nis == pytest.approx(3 / 8)


def test_kf_predict_adds_process_noise():
    x, P = kf_predict([10.0, 1.0], np.eye(2), np.diag([0.5, 0.25]))
    np.testing.assert_allclose(x, [10.0, 1.0])
    np.testing.assert_allclose(P, np.diag([1.5, 1.25]))
    x, P = kf_predict([1.0, 2.0], np.eye(2), np.zeros((2, 2)), F=[[1.0, 1.0], [0.0, 1.0]])
    np.testing.assert_allclose(x, [3.0, 2.0])
    np.testing.assert_allclose(P, [[2.0, 1.0], [1.0, 1.0]])


@pytest.mark.parametrize("model", FILTER_MODELS)
def test_filter_reduces_the_error_of_noisy_constant_velocity(model):
    """Noisy measurements of a constant (u, v): the filtered error is far below the raw one, and its sigma is honest."""
    rng = np.random.default_rng(7)
    f = VelocityFilter(accel_sigma=0.2, speed_unit="m/s", model=model)
    sig = np.array([0.5, 0.3])
    R = np.diag(sig**2)
    truth = np.array([10.0, 0.5])
    raw_err, filt_err, z_scores = [], [], []
    for k in range(300):
        z = truth + rng.normal(0.0, sig)
        step = f.step(k / FPS, z, R)
        assert step.accepted
        if k >= 30:
            raw_err.append(z - truth)
            filt_err.append(np.array(f.velocity) - truth)
            z_scores.append((np.array(f.velocity) - truth) / np.array(f.sigmas))
    rms_raw = np.sqrt(np.mean(np.square(raw_err), axis=0))
    rms_filt = np.sqrt(np.mean(np.square(filt_err), axis=0))
    assert np.all(rms_filt < 0.5 * rms_raw)
    # the filtered sigma neither hides nor exaggerates the error (a moving model on a constant: conservative)
    rms_z = np.sqrt(np.mean(np.square(z_scores), axis=0))
    assert np.all((rms_z > 0.3) & (rms_z < 1.5))


@pytest.mark.parametrize("model", FILTER_MODELS)
def test_gate_rejects_an_outlier_and_keeps_the_state(model):
    f = VelocityFilter(speed_unit="m/s", model=model)
    R = np.diag([0.05**2, 0.03**2])
    for k in range(30):
        assert f.step(k / FPS, [10.0, 0.2], R).accepted
    before = f.x.copy()
    step = f.step(30 / FPS, [14.0, 0.2], R)
    assert step.status == "rejected" and step.nis > CHI2_2DOF_999
    np.testing.assert_allclose(f.x, before)
    assert f.step(31 / FPS, [10.02, 0.21], R).status == "updated"


def test_filter_gate_widens_over_a_stretch_without_measurements():
    """The covariance grows over a gap in one step, (0.5 g dt)^2: a speed change the gap allows is accepted."""
    f = VelocityFilter(speed_unit="m/s", reset_after=1.0, model="random-walk")
    R = np.diag([0.05**2, 0.03**2])
    for k in range(30):
        f.step(k / FPS, [10.0, 0.0], R)
    for k in range(30, 50):
        assert f.step(k / FPS, None).status == "predicted"
    # 0.67 s later, 2.6 m/s slower (0.4 g): 0.8 sigma of the gap's 3.3 m/s
    step = f.step(50 / FPS, [7.4, 0.0], R)
    assert step.status == "updated" and step.nis < 1.0
    assert f.x[0] == pytest.approx(7.4, abs=0.01)


def test_filter_resets_after_a_long_run_without_updates():
    """More than reset_after seconds without an accepted measurement: the next one restarts the filter (no gate)."""
    f = VelocityFilter(speed_unit="m/s", reset_after=1.0, model="random-walk")
    R = np.diag([0.05**2, 0.03**2])
    for k in range(30):
        f.step(k / FPS, [10.0, 0.0], R)
    for k in range(30, 55):
        assert f.step(k / FPS, None).status == "predicted"
    # 0.87 s after the last update: gated (30 m/s is 20 m/s away, 4.7 sigmas of 0.5 g over 0.87 s)
    assert f.step(55 / FPS, [30.0, 1.0], R).status == "rejected"
    for k in range(56, 61):
        assert f.step(k / FPS, None).status == "predicted"
    step = f.step(61 / FPS, [30.0, 1.0], R)  # 1.07 s: reset
    assert step.status == "reset"
    np.testing.assert_allclose(f.x, [30.0, 1.0])
    np.testing.assert_allclose(f.P, R)


def test_filter_process_noise_follows_the_acceleration_sigma_and_unit():
    f = VelocityFilter(accel_sigma=0.5, speed_unit="km/h", model="random-walk")
    q = 0.5 * 9.8 / FPS * 3.6  # km/h per frame
    np.testing.assert_allclose(f.process_noise(1 / FPS), np.diag([q * q, q * q]))
    with pytest.raises(ValueError, match="speed_unit"):
        VelocityFilter(speed_unit="knots")
    with pytest.raises(ValueError, match="accel_sigma"):
        VelocityFilter(accel_sigma=0.0)


def test_velocity_update_is_kf_update_with_the_velocity_measured():
    """The filter's fast update equals the general one with H = [I 0], for a 2- and a 4-state."""
    rng = np.random.default_rng(5)
    for n in (2, 4):
        A = rng.normal(size=(n, n))
        P = A @ A.T + np.eye(n)
        B = rng.normal(size=(2, 2))
        R = B @ B.T + 0.1 * np.eye(2)
        x, z = rng.normal(size=n), rng.normal(size=2)
        xf, Pf, nis_f = velocity_update(x, P, z, R)
        xg, Pg, _, nis_g = kf_update(x, P, z, R, np.eye(2, n))
        np.testing.assert_allclose(xf, xg, atol=1e-12)
        np.testing.assert_allclose(Pf, Pg, atol=1e-12)
        assert nis_f == pytest.approx(nis_g, rel=1e-12)


def test_singer_transition_is_the_integral_of_its_model():
    """F and Q of one axis against the ODE's transition and a numerical integral of its noise, short and long steps."""
    tau = 2.0
    for dt in (1e-4, 1 / 30, 0.5, 5.0):
        F, Q = singer_transition(dt, tau)
        np.testing.assert_allclose(F, [[1.0, tau * (1 - math.exp(-dt / tau))], [0.0, math.exp(-dt / tau)]])
        s = np.linspace(0.0, dt, 40001)
        col = np.stack([tau * (1 - np.exp(-s / tau)), np.exp(-s / tau)])
        integral = (2 / tau) * np.trapezoid(col[:, None, :] * col[None, :, :], s, axis=2)
        np.testing.assert_allclose(Q, integral, rtol=1e-7)
    # a long step forgets the acceleration: its variance tends to the stationary 1
    assert singer_transition(100.0, tau)[1][1, 1] == pytest.approx(1.0)


def test_accel_filter_follows_a_steady_acceleration_without_lag_and_averages_the_noise():
    """u rising at 0.2 g with 1 % noise a frame: the accel model's error is a fraction of the raw one, centred on 0.

    A random walk of the same noise level lags the ramp (its mean error is negative).
    """
    rng = np.random.default_rng(11)
    a = 0.2 * 9.8
    errs = {}
    for model in FILTER_MODELS:
        f = VelocityFilter(speed_unit="m/s", model=model)
        e = []
        for k in range(240):
            t = k / FPS
            truth = 10.0 + a * t
            sig = 0.01 * truth
            f.step(t, [truth + rng.normal(0, sig), rng.normal(0, 0.05)], np.diag([sig**2, 0.05**2]))
            if k >= 60:
                e.append(f.velocity[0] - truth)
        errs[model] = np.array(e)
    raw_rms = 0.01 * (10.0 + a * 6.0)
    acc, rw = errs["accel"], errs["random-walk"]
    assert np.sqrt(np.mean(acc**2)) < 0.5 * raw_rms
    assert abs(acc.mean()) < 0.02
    assert np.sqrt(np.mean(acc**2)) < 0.8 * np.sqrt(np.mean(rw**2))


def test_accel_filter_takes_a_hard_braking_as_a_manoeuvre():
    """Cruise, then 1 g of braking at once: the accel model's gate does not reject the frames that follow.

    It frees the acceleration (a manoeuvre) and follows the braking within a few frames.
    """
    rng = np.random.default_rng(12)
    f = VelocityFilter(speed_unit="m/s")
    R = np.diag([0.05**2, 0.03**2])
    u = 20.0
    for k in range(90):
        t = k / FPS
        if k >= 45:
            u -= 9.8 / FPS
        step = f.step(t, [u + rng.normal(0, 0.05), rng.normal(0, 0.03)], R)
        assert step.accepted, (k, step)
    assert f.manoeuvres >= 1
    assert f.velocity[0] == pytest.approx(u, abs=0.1)
    assert f.x[2] == pytest.approx(-9.8, abs=1.5)
    # the lateral axis stayed still: only the axis whose innovation stood out was freed
    assert abs(f.x[3]) < 0.5


def test_accel_filter_keeps_an_outlier_out_and_checks_its_arguments():
    f = VelocityFilter(speed_unit="m/s")
    R = np.diag([0.05**2, 0.03**2])
    for k in range(30):
        f.step(k / FPS, [10.0, 0.2], R)
    # 4 m/s in one frame is 120 m/s^2, far beyond a manoeuvre's 1.3 g
    assert f.step(30 / FPS, [14.0, 0.2], R).status == "rejected"
    assert f.manoeuvres == 0
    with pytest.raises(ValueError, match="model"):
        VelocityFilter(model="constant")
    with pytest.raises(ValueError, match="accel_time"):
        VelocityFilter(accel_time=0.0)
    with pytest.raises(ValueError, match="manoeuvre_accel"):
        VelocityFilter(manoeuvre_accel=-1.0)


# ------------------------------------------------------------------ mount
def test_mount_default_is_the_identity():
    assert Mount().apply(10.0, 0.5) == (10.0, 0.5)
    np.testing.assert_allclose(Mount().covariance(0.2, 0.1), np.diag([0.04, 0.01]))


def test_mount_rotation_mirror_and_offset():
    u, v = Mount(rotation_deg=90.0).apply(1.0, 0.0)
    assert (u, v) == pytest.approx((0.0, 1.0), abs=1e-12)  # counter-clockwise from above
    u, v = Mount(rotation_deg=90.0).apply(0.0, 1.0)
    assert (u, v) == pytest.approx((-1.0, 0.0), abs=1e-12)
    assert Mount(mirror=True).apply(10.0, 0.5) == pytest.approx((10.0, -0.5))
    # rotation covariance: the sigmas swap at 90 degrees
    np.testing.assert_allclose(Mount(rotation_deg=90.0).covariance(1.0, 2.0), np.diag([4.0, 1.0]), atol=1e-12)
    # lever arm: camera 2 m ahead of and 0.5 m left of the CG, turning left at 0.1 rad/s
    m = Mount(offset=(2.0, 0.5))
    assert m.apply(10.0, 0.0, 0.1) == pytest.approx((10.0 + 0.1 * 0.5, 0.0 - 0.1 * 2.0))
    mk = Mount(offset=(2.0, 0.5), speed_unit="km/h")
    assert mk.apply(36.0, 0.0, 0.1) == pytest.approx((36.0 + 0.05 * 3.6, -0.2 * 3.6))
    with pytest.raises(ValueError, match="offset"):
        Mount(offset=(1.0, math.nan))


# ------------------------------------------------------------------ heading and dead reckoning
def test_integrate_heading_on_a_constant_yaw_rate():
    t = np.arange(0.0, 10.0 + 1e-9, 0.01)
    tq = np.arange(0.0, 9.0, 1 / FPS) + 0.004  # frames between gyro samples
    psi = integrate_heading(t, np.full_like(t, 0.3), tq)
    np.testing.assert_allclose(psi, 0.3 * (tq - tq[0]), atol=1e-12)
    # the same as the frame-by-frame dead reckoner
    dr = DeadReckoner()
    rates = np.interp(tq, t, np.sin(t))
    heads = [dr.step(tk, 1.0, 0.0, r)[2] for tk, r in zip(tq, rates)]
    np.testing.assert_allclose(heads, integrate_heading(t, np.sin(t), tq), atol=1e-12)


def test_dead_reckoner_closes_a_circle():
    """10 m/s forward with 0.5 m/s side slip at 0.5 rad/s: one lap returns to the start."""
    rate, u, v = 0.5, 10.0, 0.5
    lap = 2 * math.pi / rate
    n = 400
    dr = DeadReckoner()
    for k in range(n + 1):
        x, y, heading = dr.step(k * lap / n, u, v, rate)
    radius = math.hypot(u, v) / rate
    assert math.hypot(x, y) < 1e-3 * radius
    assert heading == pytest.approx(2 * math.pi)
    assert dr.distance == pytest.approx(2 * math.pi * radius, rel=1e-3)


def test_dead_reckoner_units_and_unknown_velocity():
    dr = DeadReckoner(speed_unit="km/h")
    assert dr.step(0.0, None, None) == (0.0, 0.0, 0.0)  # nothing known: nothing invented
    assert dr.step(1.0, 36.0, 0.0)[0] == 0.0
    assert dr.step(2.0, 36.0, 0.0)[0] == pytest.approx(10.0)
    assert dr.step(3.0, None, None)[0] == pytest.approx(20.0)  # held through an unknown step


# ------------------------------------------------------------------ gyro gaps
def test_gyro_gap_is_bridged_and_flagged():
    t = np.round(np.arange(0.0, 2.0 + 1e-9, 0.01), 10)
    keep = (t < 0.8) | (t > 1.2)
    t, rate = t[keep], 0.2 * t[keep]  # a linear ramp: interpolation across the gap is exact
    assert find_gyro_gaps(t) == [(pytest.approx(0.79), pytest.approx(1.21))]
    g = GyroInterpolator(t, rate)
    r, gap = g(1.0)
    assert r == pytest.approx(0.2) and gap is not None and gap.kind == "gap"
    assert "bridged" in gap.describe()
    r, gap = g(0.5)
    assert r == pytest.approx(0.1) and gap is None
    r, gap = g(2.5)
    assert r == pytest.approx(0.4) and gap.kind == "after"
    r, gap = g(-0.1)
    assert r == pytest.approx(0.0) and gap.kind == "before"
    with pytest.raises(ValueError, match="not finite"):
        GyroInterpolator([0.0, 0.1, 0.2], [0.0, math.nan, 0.0])
    with pytest.raises(ValueError, match="two samples"):
        GyroInterpolator([0.0], [0.0])


# ------------------------------------------------------------------ the tracker with a scripted estimator
class _Scripted:
    """Stands in for mmbvel.Estimator: returns the given results in turn."""

    vc, speed_unit = VC, "m/s"

    def __init__(self, results):
        self.results = list(results)
        self.resets = 0

    def estimate(self, frame):
        return self.results.pop(0)

    def reset(self):
        self.resets += 1


def _tracker(estimator, **kwargs):
    """A Tracker for a scripted estimator: its placeholder frames are all alike, so no frame checks."""
    return Tracker(estimator, fault_checks=False, **kwargs)


def _ok(u, v=0.0, s=0.05):
    return EstimateResult(u=u, v=v, sigma_u=s, sigma_v=s, valid=True)


def test_tracker_rows_gate_reset_and_prediction():
    script = [_ok(10.0)] * 10 + [_ok(30.0)] + [EstimateResult.invalid("blank frame")] * 40 + [_ok(12.0)]
    est = _Scripted(script)
    tr = _tracker(est)
    rows = [tr.process(k / FPS, np.zeros((4, 4))) for k in range(len(script))]
    assert [r.status for r in rows[:2]] == ["initialised", "updated"]
    out = rows[10]
    assert not out.valid and out.u is None and "outlier rejected by the filter" in out.reason and out.raw_u == 30.0
    assert rows[11].reason == "blank frame" and rows[11].status == "invalid"
    # the filter predicts through: the position keeps growing at 10 m/s
    assert rows[50].x == pytest.approx(50 / FPS * 10.0, rel=1e-3)
    assert est.resets == 1  # the estimator forgot its stale previous frame once
    assert rows[51].status == "reset" and rows[51].u == pytest.approx(12.0)
    unread = tr.process(52 / FPS, None, error="truncated PNG file")
    assert not unread.valid and unread.status == "unreadable" and unread.reason == "truncated PNG file"


def test_tracker_without_filter_writes_raw_estimates():
    est = _Scripted([_ok(10.0, 0.1), EstimateResult.invalid("no blur"), _ok(11.0, -0.1)])
    tr = _tracker(est, velocity_filter=None, mount=Mount(rotation_deg=90.0))
    rows = [tr.process(k / FPS, np.zeros((4, 4))) for k in range(3)]
    assert (rows[0].u, rows[0].v) == pytest.approx((-0.1, 10.0))
    assert rows[0].status == "raw" and not rows[1].valid
    assert (rows[2].u, rows[2].v) == pytest.approx((0.1, 11.0))
    assert rows[2].y == pytest.approx(10.0 * 2 / FPS + 0.5 / FPS, rel=1e-6)


def test_tracker_leaves_a_steady_turn_alone_and_corrects_nothing_without_an_exposure_or_for_a_cam():
    """A frame's turn (its yaw rate) changes nothing in the image velocity: a steady turn does not lean the V,
    through the default mount or a mirror; without an exposure, or for an unlocked cam, nothing is corrected."""
    T, w, u = 0.0115, 0.8, 12.0
    for mount in (Mount(), Mount(mirror=True)):
        tr = _tracker(_Scripted([_ok(u, 0.5), _ok(u, 0.5)]), velocity_filter=None, exposure=T, mount=mount)
        turned, straight = tr.process(0.0, np.zeros((4, 4)), w), tr.process(1 / FPS, np.zeros((4, 4)), 0.0)
        ref = _tracker(_Scripted([_ok(u, 0.5)]), velocity_filter=None, mount=mount).process(0.0, np.zeros((4, 4)), w)
        assert (turned.raw_u, turned.raw_v) == pytest.approx((ref.raw_u, ref.raw_v), rel=1e-12)
        assert straight.raw_u == pytest.approx(u)
    cam = _Scripted([_ok(u)])
    cam.stroke = "cam"
    tr = _tracker(cam, velocity_filter=None, exposure=T)
    assert tr.exposure is None and tr.process(0.0, np.zeros((4, 4)), w).raw_u == pytest.approx(u)
    for bad in (0.0, -0.01, float("nan")):
        with pytest.raises(ValueError, match="exposure must be a positive number of seconds"):
            _tracker(_Scripted([]), exposure=bad)


def test_tracker_corrects_v_for_the_speed_change_during_the_exposure():
    """u ramps at 3 m/s^2: with the exposure, v loses vc a T / (4 u) once 0.3 s of frames give du/dt."""
    T, a = 0.0115, 3.0
    us = [5.0 + a * k / FPS for k in range(12)]
    script = [_ok(u, 0.2) for u in us]
    plain = _tracker(_Scripted(list(script)), velocity_filter=None)
    tr = _tracker(_Scripted(list(script)), velocity_filter=None, exposure=T)
    rows = [tr.process(k / FPS, np.zeros((4, 4)), 0.0) for k in range(12)]
    rows_plain = [plain.process(k / FPS, np.zeros((4, 4)), 0.0) for k in range(12)]
    assert rows[0].raw_v == pytest.approx(0.2)  # too few frames yet for du/dt
    for r, u in zip(rows[6:], us[6:]):
        assert r.raw_v == pytest.approx(0.2 - (VC - 0.04 / VC) * a * T / (4 * u), rel=1e-6)
        assert r.raw_u == pytest.approx(u * (1 + a * T / (4 * u) * 0.2 / VC), rel=1e-9)
    assert all(r.raw_v == pytest.approx(0.2) for r in rows_plain)
    # a wrong frame in the window (the filter gates it) does not make an acceleration for the frames after it
    script[8] = _ok(us[8] * 1.3, 0.2)
    tr = _tracker(_Scripted(script), velocity_filter=None, exposure=T)
    rows = [tr.process(k / FPS, np.zeros((4, 4)), 0.0) for k in range(12)]
    for r, u in zip(rows[9:], us[9:]):
        assert r.raw_v == pytest.approx(0.2 - VC * a * T / (4 * u), rel=0.02)


def test_tracker_corrects_u_for_a_lateral_speed_change():
    """v ramps at 2 m/s^2 with u steady: u and v read high by 1 / (1 - a_v T / (4 vc)), and lose it."""
    T, a_v, u = 0.0115, 2.0, 10.0
    vs = [0.1 + a_v * k / FPS for k in range(12)]
    tr = _tracker(_Scripted([_ok(u, v) for v in vs]), velocity_filter=None, exposure=T)
    rows = [tr.process(k / FPS, np.zeros((4, 4)), 0.0) for k in range(12)]
    G = a_v * T / (4 * VC)
    assert rows[0].raw_u == pytest.approx(u)
    for r, v in zip(rows[6:], vs[6:]):
        assert r.raw_u == pytest.approx(u * (1 - G), rel=1e-9)
        assert r.raw_v == pytest.approx(v * (1 - G), rel=1e-9)


# ------------------------------------------------------------------ the tracking loop
def _stream(n, unreadable=(8,)):
    """n frames at k / FPS (blank arrays for the scripted estimator), None for the unreadable ones."""
    return [(k / FPS, None, "truncated PNG file") if k in unreadable else (k / FPS, np.zeros((4, 4)), None)
            for k in range(n)]


def test_track_frames_is_the_tracker_frame_by_frame_with_the_gyro_and_a_stationary_start():
    S = 0.15  # frames 0-4 stand still
    frames = _stream(24)
    script = [_ok(0.01)] * 5 + [_ok(10.0, 0.2)] * 10 + [EstimateResult.invalid("blank")] * 3 + [_ok(10.5)] * 5
    t_g = np.round(np.arange(0.0, 1.0, 0.01), 10)
    t_g = t_g[(t_g < 0.3) | (t_g > 0.45)]  # a gap in the log
    r_g = 0.002 + 0.5 * np.clip(t_g - 0.2, 0.0, None)  # the bias alone while standing
    gyro = GyroInterpolator(t_g, r_g - np.mean(r_g[t_g <= S]))
    ref = _tracker(_Scripted(script))
    expect = []
    for t, frame, error in frames:
        rate, gap = gyro(t)
        expect.append(ref.process(t, frame, rate, error=error, stationary=t <= S,
                                  yaw_rate_sigma=None if gap is None else bridged_yaw_rate_sigma(gap, t)))
    out = list(track_frames(_tracker(_Scripted(script)), frames, gyro={"t": t_g, "yaw_rate": r_g}, stationary_start=S))
    assert [f.row for f in out] == expect
    assert [f.index for f in out] == list(range(24))
    assert [f.readable for f in out] == [k != 8 for k in range(24)]
    assert [k for k, f in enumerate(out) if f.gyro_gap is not None] == [9, 10, 11, 12, 13]  # in 0.29-0.46 s
    # standing: the frames' own 0.01 m/s is recorded, the filter is held at zero
    assert all(f.row.raw_u == 0.01 and abs(f.row.u) < 1e-9 for f in out[:5])
    # the caller's own interpolator gives the same rows (the bias is then the caller's)
    again = list(track_frames(_tracker(_Scripted(script)), frames, gyro=gyro, stationary_start=S))
    assert [f.row for f in again] == expect


def test_track_frames_gyro_forms_indices_and_errors():
    script = [_ok(10.0)] * 3
    rows = [f.row for f in track_frames(_tracker(_Scripted(script), velocity_filter=None), _stream(3, ()),
                                        gyro=lambda t: 0.2)]
    assert [r.yaw_rate for r in rows] == [0.2] * 3 and rows[-1].heading == pytest.approx(0.4 / FPS)
    out = list(track_frames(_tracker(_Scripted(script)), [(100 + k, *f) for k, f in enumerate(_stream(3, ()))]))
    assert [f.index for f in out] == [100, 101, 102] and all(f.row.yaw_rate == 0.0 and f.gyro_gap is None for f in out)
    with pytest.raises(ValueError, match="fewer than 2 gyro samples"):  # raised by the call, before any frame
        track_frames(_tracker(_Scripted([])), iter(()), gyro={"t": [0.0, 1.0], "yaw_rate": [0.0, 0.0]},
                     stationary_start=0.5)
    with pytest.raises(TypeError, match="gyro must be"):
        track_frames(_tracker(_Scripted([])), [], gyro=0.1)


# ------------------------------------------------------------------ frame sources and the prefetcher
def test_prefetcher_yields_in_order_and_stops_its_thread():
    base = threading.active_count()
    with Prefetcher(iter(range(100)), maxsize=4) as items:
        assert list(items) == list(range(100))
    assert threading.active_count() == base
    # the consumer leaves early
    with Prefetcher(iter(range(10**9)), maxsize=4) as items:
        for i in items:
            if i == 5:
                break
    assert threading.active_count() == base
    # the consumer is interrupted
    with pytest.raises(KeyboardInterrupt):
        with Prefetcher(iter(range(10**9)), maxsize=4) as items:
            for i in items:
                if i == 3:
                    raise KeyboardInterrupt
    assert threading.active_count() == base


def test_prefetcher_reraises_the_producers_exception_and_closes_it():
    closed = []

    def produce():
        try:
            yield 1
            raise OSError("disk gone")
        finally:
            closed.append(True)

    base = threading.active_count()
    with pytest.raises(OSError, match="disk gone"):
        with Prefetcher(produce()) as items:
            list(items)
    assert closed == [True] and threading.active_count() == base


def test_folder_source_orders_by_name_and_reports_bad_files(tmp_path):
    for i in (10, 2, 1):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.full((8, 8), i, np.uint8))
    (tmp_path / "f3.png").write_bytes(b"not an image")
    (tmp_path / "notes.txt").write_text("ignored")
    src = open_source(tmp_path, fps=10.0)
    assert src.total == 4 and src.kind == "folder"
    items = list(src)
    assert [k for k, *_ in items] == [0, 1, 2, 3]
    assert [t for _, t, *_ in items] == pytest.approx([0.0, 0.1, 0.2, 0.3])
    assert [int(f[0, 0]) if f is not None else None for _, _, f, _ in items] == [1, 2, None, 10]
    assert "not a readable image" in items[2][3] and "f3.png" in src.label(2)


def test_folder_source_reads_pngs_as_read_frame_does_and_names_a_truncated_or_empty_one(tmp_path):
    """A frames folder's PNGs come in one OpenCV call each: the arrays read_frame gives (8 and 16 bit, colour made
    grey), and for a truncated or empty PNG read_frame's message; a JPEG beside them is read by read_frame."""
    from mmbvel.io import read_frame

    rng = np.random.default_rng(4)
    cv2.imwrite(str(tmp_path / "a1.png"), rng.integers(0, 256, (24, 32), dtype=np.uint8))
    cv2.imwrite(str(tmp_path / "a2.png"), rng.integers(0, 65536, (24, 32), dtype=np.uint16))
    cv2.imwrite(str(tmp_path / "a3.png"), rng.integers(0, 256, (24, 32, 3), dtype=np.uint8))
    cv2.imwrite(str(tmp_path / "a4.jpg"), rng.integers(0, 256, (24, 32), dtype=np.uint8))
    whole = (tmp_path / "a1.png").read_bytes()
    (tmp_path / "a5.png").write_bytes(whole[: len(whole) - 20])
    (tmp_path / "a6.png").write_bytes(b"")
    items = list(open_source(tmp_path, fps=10.0))
    for k in range(4):
        expected = read_frame(tmp_path / sorted(p.name for p in tmp_path.iterdir())[k])
        assert items[k][2].dtype == expected.dtype and np.array_equal(items[k][2], expected)
    assert items[1][2].dtype == np.uint16 and items[2][2].ndim == 2
    assert items[4][2] is None and items[4][3].startswith("truncated PNG file") and "a5.png" in items[4][3]
    assert items[5][2] is None and items[5][3].startswith("empty file")


def test_sources_refuse_missing_and_empty_inputs(tmp_path):
    with pytest.raises(FrameSourceError, match="no frames"):
        open_source(tmp_path)
    with pytest.raises(FrameSourceError, match="no such file"):
        open_source(tmp_path / "nothing")


def test_video_source_uses_the_video_timestamps(tmp_path):
    path = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"FFV1"), 25.0, (64, 48), isColor=False)
    if not w.isOpened():
        pytest.skip("this OpenCV build cannot write FFV1 video")
    for i in range(6):
        w.write(np.full((48, 64), 20 * i, np.uint8))
    w.release()
    src = open_source(str(path))
    assert src.kind == "video" and src.fps == pytest.approx(25.0)
    items = list(Prefetcher(src))
    assert [t for _, t, *_ in items] == pytest.approx([i / 25.0 for i in range(6)])
    assert all(f is not None and f.ndim == 2 for _, _, f, _ in items)
    assert [int(f.mean() + 0.5) for _, _, f, _ in items] == [20 * i for i in range(6)]


# ------------------------------------------------------------------ mmbvel track, end to end
@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """A straight drive at (10, 0.3) m/s seen by a vc = 6.944 m/s sensor, 24 PNG frames, frame 12 corrupt."""
    folder = tmp_path_factory.mktemp("drive")
    tex = load_texture("polyhaven_asphalt_floor")
    sensor = SensorConfig(vc=VC, speed_unit="m/s", noise_sigma=2.0).with_half_stroke(40)
    rng = np.random.default_rng(3)
    px = sensor.scale / FPS  # ground pixels per frame per m/s
    for i in range(N_FRAMES):
        origin = (300.0 - i * U_TRUE * px, 500.0 - i * V_TRUE * px)
        frame = render_frame(tex, sensor, MotionState(u=U_TRUE, v=V_TRUE, origin=origin), rng=rng)
        cv2.imwrite(str(folder / f"frame_{i:03d}.png"), frame)
    data = (folder / f"frame_{BAD_FRAME:03d}.png").read_bytes()
    (folder / f"frame_{BAD_FRAME:03d}.png").write_bytes(data[: len(data) // 3])
    return folder


def test_track_end_to_end(drive, tmp_path, capsys):
    out = tmp_path / "out"
    status = main(["track", str(drive), "--vc", str(VC), "--out", str(out)])
    cap = capsys.readouterr()
    assert status == 1  # every frame processed, one could not be read
    assert f"frame_{BAD_FRAME:03d}.png" in cap.err and "truncated" in cap.err and "Traceback" not in cap.err
    assert "heading stays 0" in cap.err
    assert f"{N_FRAMES} frames" in cap.out and "1 unreadable" in cap.out and "frames/s" in cap.out

    vel = read_velocity(out / "velocity.csv")
    assert len(vel) == N_FRAMES
    np.testing.assert_allclose(vel["t"], np.arange(N_FRAMES) / FPS, atol=1e-6)
    valid = vel["valid"] == 1
    assert not valid[BAD_FRAME] and valid.sum() == N_FRAMES - 1
    assert np.isnan(vel["u"][BAD_FRAME]) and np.isnan(vel["sigma_u"][BAD_FRAME])
    speed = math.hypot(U_TRUE, V_TRUE)
    np.testing.assert_allclose(vel["u"][valid], U_TRUE, rtol=0.02)
    np.testing.assert_allclose(vel["v"][valid], V_TRUE, atol=0.02 * speed)
    assert np.all(vel["sigma_u"][valid] > 0) and np.all(vel["sigma_u"][valid] < 0.02 * U_TRUE)

    tum = read_tum(out / "trajectory.tum")
    assert tum.shape == (N_FRAMES, 8)
    duration = (N_FRAMES - 1) / FPS
    assert tum[-1, 1] == pytest.approx(U_TRUE * duration, rel=0.02)
    assert tum[-1, 2] == pytest.approx(V_TRUE * duration, abs=0.02 * speed * duration)
    np.testing.assert_allclose(tum[:, 3:7], 0.0)
    np.testing.assert_allclose(tum[:, 7], 1.0)


def test_track_warns_of_a_cams_rounded_turns(drive, tmp_path, capsys):
    """A stream from a cam (turns rounded over 15 % of the period) gets the warning and the summary's verdict;
    the ideal stroke's drive gets neither warning nor verdict of rounding (one check a frame here)."""
    from mmbvel.estimator import EstimatorConfig, TurnCheckConfig, config_context

    every_frame = EstimatorConfig(turn_check=TurnCheckConfig(every=1))
    with config_context(every_frame):
        status = main(["track", str(drive), "--vc", str(VC), "--out", str(tmp_path / "ideal")])
    cap = capsys.readouterr()
    assert status == 1
    assert "stroke check" in cap.out and "no sign of rounded turns" in cap.out and "rounded turns (a cam)" not in cap.err

    folder = tmp_path / "cam"
    folder.mkdir()
    tex = load_texture("polyhaven_asphalt_floor")
    sensor = SensorConfig(vc=VC, speed_unit="m/s", noise_sigma=2.0, profile="cam", turn_fraction=0.15).with_half_stroke(35)
    rng = np.random.default_rng(8)
    px = sensor.scale / FPS
    for i in range(14):
        frame = render_frame(tex, sensor, MotionState(u=U_TRUE, v=V_TRUE, origin=(300.0 - i * U_TRUE * px, 500.0)), rng=rng)
        cv2.imwrite(str(folder / f"frame_{i:03d}.png"), frame)
    with config_context(every_frame):
        status = main(["track", str(folder), "--vc", str(VC), "--out", str(tmp_path / "out")])
    cap = capsys.readouterr()
    assert status == 0
    assert "rounded turns (a cam" in cap.err and "mmbvel calibrate-stroke" in cap.err and "--stroke cam:SHARE" in cap.err
    assert "stroke check" in cap.out and "see the warning" in cap.out


def test_track_with_gyro_mount_and_no_filter(drive, tmp_path, capsys):
    """A constant yaw rate with a gap in the log: heading integrated, the gap bridged, flagged and counted."""
    gyro = tmp_path / "gyro.csv"
    t = np.round(np.arange(0.0, 1.0, 0.01), 6)
    t = t[(t < 0.3) | (t > 0.5)]
    gyro.write_text("t,yaw_rate\n" + "".join(f"{x:.6f},0.2\n" for x in t))
    out = tmp_path / "out"
    status = main(["track", str(drive), "--vc", str(VC), "--out", str(out), "--gyro", str(gyro),
                   "--mount-rotation", "90", "--no-filter"])
    cap = capsys.readouterr()
    assert status == 1
    assert "gap of the gyro log" in cap.err and "1 gaps bridged" in cap.out
    vel = read_velocity(out / "velocity.csv")
    valid = vel["valid"] == 1
    # rotated mount: image (u, v) -> body (-v, u)
    np.testing.assert_allclose(vel["v"][valid], U_TRUE, rtol=0.02)
    np.testing.assert_allclose(vel["u"][valid], -V_TRUE, atol=0.02 * U_TRUE)
    tum = read_tum(out / "trajectory.tum")
    heading = 2 * np.arctan2(tum[:, 6], tum[:, 7])
    np.testing.assert_allclose(heading, 0.2 * tum[:, 0], atol=1e-6)


def test_track_exposure_is_a_positive_time_and_without_it_a_note_says_what_is_left_uncorrected(drive, tmp_path,
                                                                                              capsys):
    with pytest.raises(SystemExit) as exc:
        main(["track", str(drive), "--vc", str(VC), "--out", str(tmp_path / "a"), "--exposure", "0"])
    assert exc.value.code == 2 and "--exposure must be a positive number" in capsys.readouterr().err
    status = main(["track", str(drive), "--vc", str(VC), "--out", str(tmp_path / "b"), "--exposure", "0.0115"])
    cap = capsys.readouterr()
    assert status == 1  # the truncated frame
    assert "--exposure" not in cap.err  # without --gyro too: the speed change needs no yaw rate
    assert len(read_velocity(tmp_path / "b" / "velocity.csv")) == N_FRAMES
    main(["track", str(drive), "--vc", str(VC), "--out", str(tmp_path / "c")])
    assert "no --exposure: the frames are not corrected" in capsys.readouterr().err


def test_track_refuses_to_overwrite(drive, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "velocity.csv").write_text("keep me\n")
    assert main(["track", str(drive), "--vc", str(VC), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "velocity.csv" in err and "--overwrite" in err and len(err.strip().splitlines()) == 1
    assert (out / "velocity.csv").read_text() == "keep me\n" and not (out / "trajectory.tum").exists()
    assert main(["track", str(drive), "--vc", str(VC), "--out", str(out), "--overwrite"]) == 1
    assert len(read_velocity(out / "velocity.csv")) == N_FRAMES


# a nan sample is not refused: it becomes a flagged gap (tests/test_faults.py)
@pytest.mark.parametrize("body, line", [("0,0\n0.01,abc\n", 3), ("0,0\n0,0\n", 3)])
def test_track_bad_gyro_file_exits_2_naming_file_and_line(drive, tmp_path, capsys, body, line):
    gyro = tmp_path / "gyro.csv"
    gyro.write_text("t,yaw_rate\n" + body)
    out = tmp_path / "out"
    assert main(["track", str(drive), "--vc", str(VC), "--out", str(out), "--gyro", str(gyro)]) == 2
    err = capsys.readouterr().err
    assert f"{gyro}:{line}" in err or (f"{gyro}" in err and f"line {line}" in err)
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_track_missing_or_empty_input_exits_2(tmp_path, capsys):
    assert main(["track", str(tmp_path / "nope"), "--vc", str(VC), "--out", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["track", str(tmp_path / "empty"), "--vc", str(VC), "--out", str(tmp_path / "o")]) == 2
    assert "no frames" in capsys.readouterr().err


def test_track_ctrl_c_keeps_rows_and_prints_the_summary(drive, tmp_path, capsys, monkeypatch):
    calls = {"n": 0}
    original = Tracker.process

    def interrupt_at_six(self, *a, **kw):
        calls["n"] += 1
        if calls["n"] == 6:
            raise KeyboardInterrupt
        return original(self, *a, **kw)

    monkeypatch.setattr(Tracker, "process", interrupt_at_six)
    base = threading.active_count()
    out = tmp_path / "out"
    assert main(["track", str(drive), "--vc", str(VC), "--out", str(out)]) == 130
    cap = capsys.readouterr()
    assert "interrupted" in cap.err and "5 frames" in cap.out
    assert len(read_velocity(out / "velocity.csv")) == 5 and len(read_tum(out / "trajectory.tum")) == 5
    assert threading.active_count() == base


def test_track_stationary_start_removes_gyro_bias(drive, tmp_path, capsys):
    """--stationary-start S: the gyro's mean over the first S s is removed and the velocity held at zero then."""
    gyro = tmp_path / "gyro.csv"
    t = np.round(np.arange(0.0, 1.0, 0.01), 6)
    gyro.write_text("t,yaw_rate\n" + "".join(f"{x:.6f},0.05\n" for x in t))  # pure bias: no real turn
    out = tmp_path / "out"
    status = main(["track", str(drive), "--vc", str(VC), "--out", str(out), "--gyro", str(gyro),
                   "--stationary-start", "0.1"])
    cap = capsys.readouterr()
    assert status == 1 and "gyro bias +0.050000 rad/s removed" in cap.err
    vel = read_velocity(out / "velocity.csv")
    still = vel["t"] <= 0.1
    np.testing.assert_allclose(vel["u"][still], 0.0, atol=1e-9)
    tum = read_tum(out / "trajectory.tum")
    heading = 2 * np.arctan2(tum[:, 6], tum[:, 7])
    np.testing.assert_allclose(heading, 0.0, atol=1e-9)  # the bias is gone
    assert np.all(tum[still, 1] == 0.0)
    assert main(["track", str(drive), "--vc", str(VC), "--out", str(tmp_path / "o2"), "--gyro", str(gyro),
                 "--stationary-start", "-1"]) == 2


def test_track_names_a_stationary_start_it_was_not_given(tmp_path, capsys):
    """A run whose first 1.5 s stand still, tracked with a gyro but no --stationary-start: a note names the
    standstill, the --stationary-start that would take the gyro's bias from it and that bias; none with one given,
    nor without a gyro, nor on a run that starts moving."""
    folder = tmp_path / "frames"
    folder.mkdir()
    tex = load_texture("polyhaven_asphalt_floor")
    sensor = SensorConfig(vc=VC, speed_unit="m/s", noise_sigma=2.0).with_half_stroke(40)
    rng = np.random.default_rng(11)
    px = sensor.scale / FPS
    x = 300.0
    for i in range(60):
        u = 0.0 if i < 45 else 5.0  # 45 frames standing still, then moving off
        x -= u * px
        frame = render_frame(tex, sensor, MotionState(u=u, v=0.0, origin=(x, 500.0)), rng=rng)
        cv2.imwrite(str(folder / f"frame_{i:03d}.png"), frame)
    gyro = tmp_path / "gyro.csv"
    t = np.round(np.arange(0.0, 2.1, 0.01), 6)
    gyro.write_text("t,yaw_rate\n" + "".join(f"{x:.6f},0.01\n" for x in t))  # a bias, no turn
    base = ["track", str(folder), "--vc", str(VC), "--speed-unit", "m/s"]
    assert main(base + ["--out", str(tmp_path / "a"), "--gyro", str(gyro)]) == 0
    err = capsys.readouterr().err
    assert "the first 1.5 s read as standing still" in err and "--stationary-start 1.2 would hold" in err, err
    assert "+0.01000 rad/s" in err
    for extra in (["--gyro", str(gyro), "--stationary-start", "1.2"], []):
        assert main(base + ["--out", str(tmp_path / f"b{len(extra)}")] + extra) == 0
        assert "standing still" not in capsys.readouterr().err
    moving = tmp_path / "moving"
    moving.mkdir()
    for i in range(45, 60):
        (moving / f"frame_{i:03d}.png").write_bytes((folder / f"frame_{i:03d}.png").read_bytes())
    assert main(["track", str(moving), "--vc", str(VC), "--speed-unit", "m/s", "--out", str(tmp_path / "c"),
                 "--gyro", str(gyro)]) == 0
    assert "standing still" not in capsys.readouterr().err


def test_standstill_detector_needs_a_quiet_window_and_leaves_on_a_move():
    from mmbvel.tracking import StandstillDetector

    d = StandstillDetector(VC, frames=4)
    quiet = [0.09, 0.12, 0.07, 0.1]  # a standstill's folded noise: about 1.5 sigma
    assert [d.update(u, 0.06) for u in quiet] == [False, False, False, True]
    assert d.update(0.11, 0.06) is True and d.update(0.5, 0.06) is False  # moving off: over 4 sigma
    # back to quiet frames: a whole new window before a standstill again
    assert [d.update(u, 0.06) for u in quiet] == [False, False, False, True]
    # a crawl of 0.2 m/s reads over 3 sigma: never a standstill
    crawl = StandstillDetector(VC, frames=4)
    assert not any(crawl.update(u, 0.06) for u in (0.2, 0.18, 0.22, 0.21, 0.19, 0.2))
    # frames whose sigma is wide (1 m/s at 1 m/s) are no standstill: u must be under 3 % of vc too
    wide = StandstillDetector(VC, frames=4)
    assert not any(wide.update(1.0, 1.0) for _ in range(8))
    assert d.update(0.1, float("nan")) is True  # a frame with no sigma changes nothing
    with pytest.raises(ValueError):
        StandstillDetector(VC, ratio=3.0, leave=2.0)


def _stop_and_go(tmp_path, speeds, seed=5):
    """PNG frames of a straight drive at the given speed per frame (m/s), and their times."""
    folder = tmp_path / "frames"
    folder.mkdir()
    tex = load_texture("polyhaven_asphalt_floor")
    sensor = SensorConfig(vc=VC, speed_unit="m/s", noise_sigma=2.0).with_half_stroke(40)
    rng = np.random.default_rng(seed)
    px = sensor.scale / FPS
    x, frames = 300.0, []
    for u in speeds:
        x -= u * px
        frames.append(render_frame(tex, sensor, MotionState(u=u, v=0.0, origin=(x, 500.0)), rng=rng))
    return frames, np.arange(len(frames)) / FPS


def test_a_stop_is_held_at_zero_and_its_yaw_rates_are_the_gyros_bias(tmp_path):
    """Moving, a 2 s stop, moving again; the gyro reads only its bias (0.01 rad/s): during the stop the rows are
    zero-velocity updates and the heading is held; after it the bias learnt there comes off the yaw rate."""
    speeds = [5.0] * 30 + [0.0] * 60 + [5.0] * 30
    frames, t = _stop_and_go(tmp_path, speeds)
    rows = {}
    for standstill in (True, False):
        tracker = Tracker(Estimator(VC, speed_unit="m/s", frame_interval=1.0 / FPS), standstill=standstill)
        rows[standstill] = [tracker.process(tk, f, 0.01) for tk, f in zip(t, frames)]
        if standstill:
            bias = tracker.gyro_bias
    held, crept = rows[True], rows[False]
    stop = slice(30 + 20, 90)  # the stop, after the detector's window of quiet frames
    assert all(r.status == "stationary" and abs(r.u) < 1e-3 for r in held[stop])
    assert not any(r.status == "stationary" for r in held[:30] + held[95:])
    assert not any(r.status == "stationary" for r in crept)
    # what the stop adds to the distance: a crawl's creep without the detector, next to nothing with it
    gained = {k: r[89].distance - r[45].distance for k, r in rows.items()}
    assert gained[True] < 0.01 < 0.05 < gained[False], gained
    # the heading: held through the stop, and after it the bias learnt there is taken off (0.01 rad/s learnt)
    assert held[89].heading == held[55].heading
    assert abs(bias - 0.01) < 1e-9
    assert abs(held[-1].heading - held[95].heading) < 1e-9 < abs(crept[-1].heading - crept[95].heading)
    # without the filter (the raw estimates written) the stop is held at zero too
    raw = Tracker(Estimator(VC, speed_unit="m/s", frame_interval=1.0 / FPS), velocity_filter=None)
    rows = [raw.process(tk, f, 0.01) for tk, f in zip(t, frames)]
    assert all(r.status == "stationary" and r.u == 0.0 and r.v == 0.0 for r in rows[stop])
    assert all(r.status == "raw" and r.u > 4.0 for r in rows[:30])


def test_a_slow_crawl_is_not_taken_for_a_standstill(tmp_path):
    frames, t = _stop_and_go(tmp_path, [0.4] * 60, seed=8)
    tracker = Tracker(Estimator(VC, speed_unit="m/s", frame_interval=1.0 / FPS))
    rows = [tracker.process(tk, f) for tk, f in zip(t, frames)]
    assert sum(r.valid for r in rows) > 50 and not any(r.status == "stationary" for r in rows)
    assert abs(rows[-1].distance - 0.4 * t[-1]) < 0.1 * 0.4 * t[-1]


def test_track_filter_model_choices_are_the_filters():
    """`--filter-model` offers exactly the filter's models (the CLI spells them out to stay light at start-up)."""
    import argparse

    from mmbvel.cli.track import add_tracking_options

    p = argparse.ArgumentParser()
    add_tracking_options(p)
    action = next(a for a in p._actions if a.dest == "filter_model")
    assert tuple(action.choices) == FILTER_MODELS and action.default == FILTER_MODELS[0]
