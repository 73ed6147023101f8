"""The built-in drives: a straight road with speed steps, a circle, an urban block loop.

Each is laid out for the CG and returned as a :class:`~mmbvel.sim.DriveMotion`
sampled in time; the side-slip comes from the bicycle model
(:class:`~mmbvel.sim.VehicleModel`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..kinematics import cumulative_trapezoid
from ._motion import GRAVITY, DriveMotion, VehicleModel

__all__ = ["SCENARIOS", "scenario_motion"]

#: Names of the built-in scenarios of :func:`scenario_motion`.
SCENARIOS = ("straight", "circle1", "circle5", "urban")


# --------------------------------------------------------------------------- scenarios
def scenario_motion(name: str, *, duration: float | None = None, vehicle: VehicleModel | None = None,
                    rate: float = 100.0) -> DriveMotion:
    """The motion of a built-in scenario.

    Parameters
    ----------
    name : str
        ``"straight"``: a straight road with speed steps 20 -> 50 -> 90 ->
        60 -> 20 -> 70 -> 30 km/h, each held 4 s, changed with half-cosine
        ramps peaking at 0.25 g (speeding up) or 0.3 g (braking); no yaw,
        no side-slip; 66 s, 0.92 km.
        ``"circle1"``, ``"circle5"``: a circle of radius 20 m driven
        counter-clockwise at a constant 20 km/h once or five times (paper
        Figs. 25-26, Sec. V-E-4): yaw rate 0.278 rad/s, steady side-slip
        beta = 3.8 deg (v = +0.37 m/s) from the bicycle model; 22.6 s a lap.
        ``"urban"``: a closed L-shaped loop of city blocks, 1.56 km in
        150 s (five left turns of radius 15 m, one right turn of radius
        12 m, all with 8 m clothoid entries and exits), straights at 30-50 km/h, turns at 21-22 km/h
        (lateral acceleration at most 0.3 g), speeding up at 1.5 m/s^2 and
        braking at 2 m/s^2; 30 km/h at the start and the end. Side-slip
        from the bicycle model throughout (see :class:`VehicleModel`).
    duration : float, optional
        Keep only the first ``duration`` seconds.
    vehicle : VehicleModel, optional
        The side-slip model; ``VehicleModel()`` by default.
    rate : float
        Sample rate of the returned motion, Hz.

    Returns
    -------
    DriveMotion

    Notes
    -----
    The circle and urban paths are laid out for the CG; the heading is the
    path direction minus the side-slip angle, so yaw rate = kappa U -
    d(beta)/dt, u = U cos(beta), v = U sin(beta).
    """
    vehicle = vehicle or VehicleModel()
    if name == "straight":
        motion = _straight_motion(rate)
    elif name in ("circle1", "circle5"):
        motion = _circle_motion(1 if name == "circle1" else 5, radius=20.0, speed=20.0 / 3.6, vehicle=vehicle, rate=rate)
    elif name == "urban":
        motion = _urban_motion(vehicle, rate)
    else:
        raise ValueError(f"unknown scenario {name!r}; choose one of: {', '.join(SCENARIOS)}")
    motion = replace(motion, source=name)
    return motion.truncated(duration) if duration is not None else motion


def _time_grid(duration, rate):
    n = int(math.ceil(duration * rate - 1e-9))
    return np.append(np.arange(n) / rate, duration)


def _straight_motion(rate):
    levels = np.array([20.0, 50.0, 90.0, 60.0, 20.0, 70.0, 30.0]) / 3.6
    hold = 4.0
    # piecewise: (start time, duration, u0, u1); half-cosine ramps u0 + (u1-u0)(1-cos(pi s))/2 peak at pi/2 * mean accel
    pieces = []
    t0 = 0.0
    for i, level in enumerate(levels):
        if i > 0:
            du = level - levels[i - 1]
            peak = (0.25 if du > 0 else 0.30) * GRAVITY
            tr = math.pi / 2 * abs(du) / peak
            pieces.append((t0, tr, levels[i - 1], level))
            t0 += tr
        pieces.append((t0, hold, level, level))
        t0 += hold
    t = _time_grid(t0, rate)
    u = np.empty_like(t)
    for start, dur, u0, u1 in pieces:
        sel = (t >= start) & (t <= start + dur)
        s = (t[sel] - start) / dur
        u[sel] = u0 + (u1 - u0) * (1 - np.cos(np.pi * s)) / 2
    zero = np.zeros_like(t)
    return DriveMotion(t, u, zero, zero.copy())


def _circle_motion(laps, *, radius, speed, vehicle, rate):
    beta = float(vehicle.side_slip(1.0 / radius, speed))
    w = speed / radius  # the CG runs round the circle at |V| = speed
    t = _time_grid(laps * 2 * math.pi / w, rate)
    ones = np.ones_like(t)
    return DriveMotion(t, speed * math.cos(beta) * ones, speed * math.sin(beta) * ones, w * ones)


def _turn(angle, radius, transition):
    """Curvature segments of a symmetric clothoid-arc-clothoid turn: (length, kappa_start, kappa_end)."""
    kappa = math.copysign(1.0 / radius, angle)
    arc = (abs(angle) - transition / radius) * radius
    if arc < 0:
        raise ValueError("turn transitions longer than the turn")
    return [(transition, 0.0, kappa), (arc, kappa, kappa), (transition, kappa, 0.0)]


def _curvature_profile(segments, ds):
    """Arc-length grid and curvature along it for (length, kappa0, kappa1) segments (linear in between)."""
    s_nodes = np.concatenate([[0.0], np.cumsum([seg[0] for seg in segments])])
    n = int(math.ceil(s_nodes[-1] / ds))
    s = np.linspace(0.0, s_nodes[-1], n + 1)
    kappa = np.zeros_like(s)
    for (length, k0, k1), a in zip(segments, s_nodes[:-1]):
        sel = (s >= a) & (s <= a + length)
        kappa[sel] = k0 + (k1 - k0) * (s[sel] - a) / length if length > 0 else k0
    return s, kappa


def _tangent_length(turn_segments, ds=0.01):
    """Distance from a symmetric turn's start to the intersection of its entry and exit tangents."""
    s, kappa = _curvature_profile(turn_segments, ds)
    theta = cumulative_trapezoid(kappa, s)  # the heading along the arc length
    x = np.trapezoid(np.cos(theta), s)
    y = np.trapezoid(np.sin(theta), s)
    th = theta[-1]
    return x - y / math.tan(th)


def _urban_motion(vehicle, rate, ds=0.05):
    # an L-shaped block loop laid on a grid (m), counter-clockwise, starting mid-way along the first edge
    start = np.array([100.0, 0.0])
    corners = np.array([[400.0, 0.0], [400.0, 250.0], [250.0, 250.0], [250.0, 400.0], [0.0, 400.0], [0.0, 0.0]])
    a_lat, a_acc, a_brake = 0.3 * GRAVITY, 1.5, 2.0
    transition = 8.0
    pts = np.vstack([start, corners, start])
    edges = np.diff(pts, axis=0)
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    headings = np.arctan2(edges[:, 1], edges[:, 0])
    turns = []
    for i in range(len(corners)):
        angle = (headings[i + 1] - headings[i] + math.pi) % (2 * math.pi) - math.pi
        radius = 15.0 if angle > 0 else 12.0
        segs = _turn(angle, radius, transition)
        turns.append((segs, _tangent_length(segs), radius))
    segments, target = [], []
    for i, length in enumerate(lengths):
        before = turns[i - 1][1] if i > 0 else 0.0
        after = turns[i][1] if i < len(turns) else 0.0
        segments.append((length - before - after, 0.0, 0.0))
        target.append((30.0 if length < 120 else 40.0 if length < 200 else 50.0) / 3.6)  # km/h by block length
        if i < len(turns):
            segs, _, radius = turns[i]
            v_turn = min(22.0 / 3.6, math.sqrt(a_lat * radius))
            segments.extend(segs)
            target.extend([v_turn] * 3)
    s, kappa = _curvature_profile(segments, ds)
    ends = np.cumsum([seg[0] for seg in segments])
    seg_index = np.minimum(np.searchsorted(ends, s, side="left"), len(segments) - 1)
    limit = np.asarray(target)[seg_index]
    # turns are taken at the turn speed from the start of their entry clothoid to the end of the exit one
    speed = limit.copy()
    speed[0] = 30.0 / 3.6
    for i in range(1, s.size):  # speeding up at a_acc at most
        speed[i] = min(speed[i], math.sqrt(speed[i - 1] ** 2 + 2 * a_acc * ds))
    speed[-1] = min(speed[-1], 30.0 / 3.6)
    for i in range(s.size - 2, -1, -1):  # braking at a_brake at most
        speed[i] = min(speed[i], math.sqrt(speed[i + 1] ** 2 + 2 * a_brake * ds))
    t_s = np.concatenate([[0.0], np.cumsum(2 * ds / (speed[1:] + speed[:-1]))])
    t = _time_grid(t_s[-1], rate)
    s_t = np.interp(t, t_s, s)
    U = np.interp(s_t, s, speed)
    k_t = np.interp(s_t, s, kappa)
    beta = vehicle.side_slip(k_t, U)
    w = k_t * U - np.gradient(beta, t)
    return DriveMotion(t, U * np.cos(beta), U * np.sin(beta), w)
