"""mmbvel.kinematics: the trapezoid rule, heading, dead reckoning, the lever arm and the gyro bias, against hand values."""

import math

import numpy as np
import pytest

from mmbvel import kinematics as K
from mmbvel.tracking import DeadReckoner, Mount
from mmbvel.units import mps_per_unit


# ------------------------------------------------------------------ the trapezoid rule and the heading
def test_cumulative_trapezoid_on_hand_values():
    assert K.trapezoid_step(1.0, 3.0, 0.5) == 1.0
    np.testing.assert_array_equal(K.cumulative_trapezoid([0.0, 2.0, 2.0, 0.0], [0.0, 1.0, 3.0, 4.0]), [0.0, 1.0, 5.0, 6.0])
    np.testing.assert_array_equal(K.cumulative_trapezoid([7.0], [1.0]), [0.0])


def test_integrate_heading_at_the_log_or_at_query_times():
    t = np.array([0.0, 1.0, 2.0, 4.0])
    r = np.array([0.0, 0.2, 0.2, -0.1])
    np.testing.assert_allclose(K.integrate_heading(t, r), [0.0, 0.1, 0.3, 0.4], atol=1e-15)
    np.testing.assert_allclose(K.integrate_heading(t, r, heading0=1.0), [1.0, 1.1, 1.3, 1.4], atol=1e-15)
    # at other times the rate is interpolated to them first: 0.1 at 0.5 s, held at -0.1 after the log
    np.testing.assert_allclose(K.integrate_heading(t, r, [0.5, 1.0, 5.0]), [0.0, 0.075, 0.075 + 0.05 * 4.0], atol=1e-15)
    with pytest.raises(ValueError, match="must not decrease"):
        K.integrate_heading(t, r, [1.0, 0.5])
    with pytest.raises(ValueError, match="same non-zero length"):
        K.integrate_heading(t, r[:2])


def test_heading_from_gyro_is_the_trapezoid_at_the_samples_and_exact_between():
    tg = np.array([0.0, 1.0, 2.0, 4.0])
    rg = np.array([0.0, 0.2, 0.2, -0.1])
    np.testing.assert_allclose(K.heading_from_gyro(tg, tg, rg), K.integrate_heading(tg, rg), atol=1e-15)
    # from 0.5 s to 1.5 s: the ramp to 0.2 rad/s and the level after it give 0.075 + 0.1; the rate sampled at the two
    # query times alone (0.1 and 0.2 rad/s) gives 0.15
    assert K.heading_from_gyro([0.5, 1.5], tg, rg)[1] == pytest.approx(0.175, abs=1e-15)
    assert K.integrate_heading(tg, rg, [0.5, 1.5])[1] == pytest.approx(0.15, abs=1e-15)
    # a non-finite sample is a gap
    np.testing.assert_allclose(K.heading_from_gyro([0.0, 2.0], [0.0, 1.0, 2.0], [0.1, np.nan, 0.1]), [0.0, 0.2])
    with pytest.raises(ValueError, match="no finite"):
        K.heading_from_gyro([0.0], [0.0, 1.0], [np.nan, np.nan])


# ------------------------------------------------------------------ the path
def test_body_to_world_floats_and_arrays():
    vx, vy = K.body_to_world(2.0, 1.0, math.pi / 2)
    assert isinstance(vx, float) and (vx, vy) == pytest.approx((-1.0, 2.0))
    vx, vy = K.body_to_world(np.array([2.0, 2.0]), np.array([1.0, 1.0]), np.array([0.0, math.pi]))
    np.testing.assert_allclose(vx, [2.0, -2.0])
    np.testing.assert_allclose(vy, [1.0, -1.0], atol=1e-15)


def test_integrate_path_and_the_dead_reckoner_agree():
    """The function and the stream class: the same pose at every step for known velocities."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.02, 0.05, 200))
    u, v, w = 8.0 + rng.normal(0.0, 0.5, t.size), rng.normal(0.0, 0.2, t.size), rng.normal(0.2, 0.1, t.size)
    psi = K.integrate_heading(t, w)
    x, y = K.integrate_path(t, u, v, psi)
    dr = DeadReckoner()
    poses = np.array([dr.step(tk, uk, vk, wk) for tk, uk, vk, wk in zip(t, u, v, w)])
    np.testing.assert_allclose(poses[:, 2], psi, atol=1e-12)
    np.testing.assert_allclose(poses[:, 0], x, atol=1e-9)
    np.testing.assert_allclose(poses[:, 1], y, atol=1e-9)


def test_the_two_gap_policies():
    """After the fact a gap is interpolated, in a stream it is held; where the velocity is the same across it, they agree."""
    t = np.arange(6.0)
    u = np.array([1.0, 1.0, np.nan, np.nan, 4.0, 4.0])
    np.testing.assert_array_equal(K.interpolate_gaps(t, u), [1.0, 1.0, 2.0, 3.0, 4.0, 4.0])
    tr = K.dead_reckon(t, u, np.zeros(6), t, np.zeros(6))
    np.testing.assert_allclose(tr.x, [0.0, 1.0, 2.5, 5.0, 8.5, 12.5])
    dr = DeadReckoner()
    xs = [dr.step(tk, None if np.isnan(uk) else uk, 0.0)[0] for tk, uk in zip(t, u)]
    np.testing.assert_allclose(xs, [0.0, 1.0, 2.0, 3.0, 5.5, 9.5])
    with pytest.raises(ValueError, match="no finite velocity"):
        K.interpolate_gaps(t, np.full(6, np.nan))


def test_integrate_motion_of_a_circle():
    U, w = 5.0, 0.5
    x, y, psi = K.integrate_motion(lambda t: (t * 0 + U, t * 0, t * 0 + w), [math.pi / w, 2 * math.pi / w, -math.pi / w],
                                   step=1e-3)
    np.testing.assert_allclose(psi, [math.pi, 2 * math.pi, -math.pi], atol=1e-12)
    np.testing.assert_allclose(x, [0.0, 0.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(y, [2 * U / w, 0.0, 2 * U / w], atol=1e-5)
    with pytest.raises(ValueError, match="step"):
        K.integrate_motion(lambda t: (t, t, t), [1.0], step=0.0)


# ------------------------------------------------------------------ the lever arm and the gyro's bias
def test_lever_arm_both_ways_and_as_the_mount_does_it():
    w, off = 0.4, (1.5, 0.2)
    assert K.lever_arm_velocity(w, off) == pytest.approx((-0.08, 0.6))
    u_cam, v_cam = K.camera_velocity(10.0, 0.3, w, off)
    assert (float(u_cam), float(v_cam)) == pytest.approx((9.92, 0.9))
    assert K.cg_velocity(u_cam, v_cam, w, off) == pytest.approx((10.0, 0.3))
    # in km/h: the m/s of the lever arm times 3.6, the same as Mount
    k = 1.0 / mps_per_unit("km/h")
    assert K.cg_velocity(36.0, 0.0, w, off, units_per_mps=k) == Mount(offset=off, speed_unit="km/h").apply(36.0, 0.0, w)
    u, v = K.camera_velocity(np.array([10.0, 10.0]), np.zeros(2), np.array([0.0, 1.0]), (0.0, 0.5))
    np.testing.assert_allclose(u, [10.0, 9.5])


def test_camera_position_is_the_offset_turned_with_the_heading():
    assert K.camera_position(1.0, 2.0, 0.0, (1.5, 0.2)) == pytest.approx((2.5, 2.2))
    assert K.camera_position(1.0, 2.0, math.pi / 2, (1.5, 0.2)) == pytest.approx((0.8, 3.5))


def test_stationary_gyro_bias():
    t = np.arange(-0.5, 3.0, 0.01)
    r = np.select([t < 0.0, t <= 1.0], [0.3, 0.002], 0.5)  # samples before t = 0 are left out
    assert K.stationary_gyro_bias(t, r, 1.0) == pytest.approx(0.002)
    with pytest.raises(ValueError, match="fewer than 2 gyro samples"):
        K.stationary_gyro_bias(t, r, 0.005)


def test_unbiased_yaw_rate_removes_the_stationary_bias_and_nothing_without_a_stationary_start():
    t = np.arange(0.0, 3.0, 0.01)
    r = np.where(t <= 1.0, 0.002, 0.5)
    rate, bias = K.unbiased_yaw_rate(t, r, 1.0)
    assert bias == pytest.approx(0.002) and np.array_equal(rate, r - bias)
    rate, bias = K.unbiased_yaw_rate(t, r, 0.0)
    assert bias == 0.0 and np.array_equal(rate, r)
    with pytest.raises(ValueError, match="fewer than 2 gyro samples"):
        K.unbiased_yaw_rate(t, r, 0.005)
