"""A brute-force renderer for the tests, written apart from ``mmbvel.sim``: a vehicle's pose integrated in the
world, every pixel's ground point sampled at every time step.

The camera point P moves over a fixed ground at -(u, v) in its own axes (the image axes) and turns at -w, so
that the ground turns at +w in the image; the view is swept along the image's y axis by the stroke, centred on P
(the view at the stroke's mean displacement). Pixel q at time t sees the ground at
``P(t) + R(psi(t)) (q - c - (0, m(t) - mean m))`` with the pose integrated by RK4; the frame is the mean over
equal time steps, each sample bilinearly interpolated by scipy (not OpenCV, which the simulator uses).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def _stroke_px(t, T, half_stroke_px):
    """The triangle stroke at phase 0, px: up at 2 h / T to h at T / 2, back to 0 at T."""
    f = np.mod(t / T, 1.0)
    return 2.0 * half_stroke_px * np.where(f <= 0.5, f, 1.0 - f)


def _pose(t, u, v, w, a_u=0.0, a_v=0.0, t_mid=0.0, steps_per_sample=8):
    """P(t) (px) and psi(t) at times t (increasing, from 0) by RK4 on P' = R(psi) (-u(t), -v(t)), psi' = -w, with
    u(t) = u + a_u (t - t_mid) and v(t) likewise."""

    def rate(tau, psi):
        c, s = np.cos(psi), np.sin(psi)
        ut, vt = u + a_u * (tau - t_mid), v + a_v * (tau - t_mid)
        return np.array([-(c * ut - s * vt), -(s * ut + c * vt)])

    P, psi, now = np.zeros(2), 0.0, 0.0
    out_p, out_psi = [], []
    for target in t:
        h = (target - now) / steps_per_sample
        for _ in range(steps_per_sample):
            k1 = rate(now, psi)
            k2 = rate(now + h / 2, psi - w * h / 2)
            k4 = rate(now + h, psi - w * h)
            P = P + h / 6 * (k1 + 4 * k2 + k4)  # the rate does not depend on P: k2 == k3
            psi -= w * h
            now += h
        now = target
        out_p.append(P.copy())
        out_psi.append(psi)
    return np.array(out_p), np.array(out_psi)


def trapezoid_cam_px(t, T, half_stroke_px, turn_share):
    """A cam whose stroke speed changes linearly through each turn (a trapezoid of speed, not the simulator's
    half-cosine), turning over ``turn_share`` of the period T, locked to the exposure: px from 0 at t = 0.

    Between the turns it runs at the triangle's speed, 2 h / T (as the simulator's cam runs at vc).
    """
    f = np.mod(t / T, 1.0)
    w = turn_share
    grid = np.linspace(0.0, 1.0, 20001)
    # the speed: +1 between the turns of the way up, -1 on the way back, linear through each turn
    speed = np.interp(grid, [0.0, w / 2, 0.5 - w / 2, 0.5 + w / 2, 1.0 - w / 2, 1.0], [0.0, 1.0, 1.0, -1.0, -1.0, 0.0])
    disp = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(grid))])
    return 2.0 * half_stroke_px * np.interp(f, grid, disp)


def half_cosine_cam(phase: float, share: float):
    """A cam stroke written apart from the simulator's: speed +-1 with half-cosine turns over ``share`` of the
    period, the exposure starting ``phase`` periods into it; px from 0 at t = 0 (for :func:`brute_force_frame`)."""
    n = 40000
    grid = (np.arange(n) + 0.5) / n
    speed = np.where(grid < 0.5, 1.0, -1.0)
    top = grid - 0.5
    speed = np.where(np.abs(top) < share / 2, -np.sin(np.pi * top / share), speed)
    for bottom in (grid, grid - 1.0):
        speed = np.where(np.abs(bottom) < share / 2, np.sin(np.pi * bottom / share), speed)
    disp = np.concatenate([[0.0], np.cumsum(speed) / n])
    knots = np.linspace(0.0, 1.0, n + 1)

    def stroke(t, T, half_stroke_px):
        tau = t / T + phase
        return 2.0 * half_stroke_px * (np.interp(tau % 1.0, knots, disp) - np.interp(phase % 1.0, knots, disp))

    return stroke


def brute_force_frame(texture, *, u_px, v_px, w, exposure, half_stroke_px, shape, origin, n=1500, accel_u_px=0.0,
                      accel_v_px=0.0, stroke=None):
    """The mean over n time steps of the ground seen through a swept camera on a turning vehicle.

    Parameters
    ----------
    texture : ndarray
        Ground grey levels, one pixel per frame pixel, tiled.
    u_px, v_px : float
        The ground's velocity at the centre of the swept view, px/s (image axes).
    w : float
        The ground's turn rate in the image, rad/s (+x toward +y).
    exposure, half_stroke_px : float
        T (s) and the triangle's amplitude (px).
    shape : (int, int)
        Frame rows and columns.
    origin : (float, float)
        Texture column and row of the camera point at t = 0.
    n : int
        Time steps.
    accel_u_px, accel_v_px : float
        Rates of change of u and v during the exposure, px/s^2; (u, v) is then the velocity at mid-exposure.
    stroke : callable, optional
        ``stroke(t, T, half_stroke_px)``, the stroke's displacement in px (default: the triangle); the view is
        centred on its mean over the exposure.
    """
    H, W = shape
    T = exposure
    t = (np.arange(n) + 0.5) * T / n
    P, psi = _pose(t, u_px, v_px, w, accel_u_px, accel_v_px, T / 2)
    m = (stroke or _stroke_px)(t, T, half_stroke_px)
    m_centre = half_stroke_px / 2.0 if stroke is None else float(np.mean(m))  # the triangle's mean: h / 2
    qy, qx = np.mgrid[0:H, 0:W].astype(float)
    qx -= (W - 1) / 2
    qy -= (H - 1) / 2
    tex = np.asarray(texture, dtype=float)
    acc = np.zeros((H, W))
    for (px, py), p, mi in zip(P, psi, m):
        c, s = np.cos(p), np.sin(p)
        ax, ay = qx, qy - (mi - m_centre)
        X = origin[0] + px + c * ax - s * ay
        Y = origin[1] + py + s * ax + c * ay
        acc += ndimage.map_coordinates(tex, [Y, X], order=1, mode="grid-wrap")
    return acc / n
