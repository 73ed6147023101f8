"""Simulated drives: a vehicle's planar motion over a textured ground, as MMB frames plus gyro and wheel-encoder logs.

Everything here is pure computation on arrays (no file is written): the
motion of a drive (built-in scenarios or a motion log), its pose by
integration, the motion of the camera point during each exposure, the
synthetic gyro and encoder readings, and a generator of rendered frames.
The ``mmbvel simulate-drive`` command writes them to disk.

Conventions (one set for the whole drive)
-----------------------------------------
World frame X, Y in metres, heading psi counter-clockwise from +X. Body frame:
x forward, y left. A drive's motion is the body-frame velocity (u forward,
v left, m/s) of the vehicle's centre of gravity (CG) and its yaw rate w
(rad/s, counter-clockwise positive); the pose starts at x = y = psi = 0 at
t = 0.

The camera sits at ``camera_offset`` = (x_c, y_c) in the body frame (the CG
by default); its point moves with (u - w y_c, v + w x_c)
(:func:`mmbvel.kinematics.camera_velocity`). The default mount
points image +x to the vehicle's rear and image +y to its right, so the
estimator's (u_img, v_img) -- the ground's speed relative to the sensor along
image +x and +y -- are the camera point's forward and leftward velocity.
Image pixel q (from the frame centre, in pixels) sees the world point
``P_cam + R(psi) (-(q - (0, m - m_c))) / scale`` while the stroke is at m:
the camera point is the centre of the swept view, the point the image centre
sees at the stroke's mean displacement m_c (:func:`mmbvel.sim.stroke_centre`),
and it is that point's velocity that a frame reads. This mount keeps the body's handedness
(image +x -> +y turns like forward -> left), i.e. it is the mirror image of
what a lens looking down would record; on a road texture that makes no
difference. While the vehicle turns at w the ground turns relative to the
image by -w, so the renderer is given ``yaw_rate = -w``.

Frame k is stamped t_k = k / fps, the middle of its exposure, which runs
from t_k - T/2 to t_k + T/2; its velocity is the motion at t_k (the
exposure average to second order), changing during the exposure at the
motion's mean rate over it. Before t = 0 and after the end the
motion is held at its first and last values.

The ground is a seamless texture tiled over the plane, one texture pixel
per 1/scale metre: world (X, Y) is texture column ``c0 + X scale``, row
``r0 - Y scale`` (the photo laid face up, its top toward +Y; (c0, r0) a
seeded start point).

References
----------
Lee, Kim and Kim (2017), Sec. V-E-4 and Figs. 25-26 (localization on a
circle driven once and five times; urban drive, Fig. 27).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

import numpy as np

from ..kinematics import camera_position, camera_velocity, cumulative_trapezoid, integrate_motion
from ..units import SPEED_UNITS
from ._render import MotionState, SensorConfig, render_frame, stroke_centre

__all__ = [
    "GRAVITY",
    "SCENARIOS",
    "BUNDLED_MOTIONS",
    "VehicleModel",
    "DriveMotion",
    "DriveFrame",
    "DriveSimulator",
    "scenario_motion",
    "motion_from_columns",
    "load_motion",
    "bundled_motion_path",
    "integrate_pose",
    "camera_velocity",
    "gyro_samples",
    "encoder_slip",
    "encoder_samples",
    "ground_patch",
    "SLIP_RANGE",
]

#: Standard gravity, m/s^2.
GRAVITY = 9.80665

#: Names of the built-in scenarios of :func:`scenario_motion`.
SCENARIOS = ("straight", "circle1", "circle5", "urban")

#: Motion logs bundled in ``mmbvel/data/motion`` (see its ATTRIBUTION.md), by name.
BUNDLED_MOTIONS = {"highway": "comma2k19_example1_rav4_20Hz.csv"}

_MOTION_PKG = "mmbvel.data.motion"
_GENERIC_COLUMNS = ("t", "u", "v", "yaw_rate")
_COMMA_COLUMNS = ("t_s", "u_fwd_mps", "v_right_mps", "yaw_rate_ccw_radps")

# encoder slip model (documented in encoder_slip)
SLIP_MEAN = 0.015
SLIP_DRIFT = 0.005
SLIP_PER_G = 0.04
SLIP_ACCEL_CLIP_G = 0.5
SLIP_DRIFT_BAND_HZ = (0.01, 0.2)
#: Bounds that the encoder slip never leaves: [-1 %, 4 %].
SLIP_RANGE = (
    SLIP_MEAN - SLIP_DRIFT - SLIP_PER_G * SLIP_ACCEL_CLIP_G,
    SLIP_MEAN + SLIP_DRIFT + SLIP_PER_G * SLIP_ACCEL_CLIP_G,
)


# --------------------------------------------------------------------------- vehicle and motion
@dataclass(frozen=True)
class VehicleModel:
    """A linear single-track (bicycle) model, for the side-slip of the built-in scenarios.

    Parameters
    ----------
    mass : float
        Vehicle mass m, kg.
    cg_to_front, cg_to_rear : float
        Distances a and b from the CG to the front and rear axle, m.
    rear_cornering_stiffness : float
        Cornering stiffness C_r of the rear axle (both tyres), N/rad.

    Notes
    -----
    In steady cornering on a path of curvature kappa at speed U, the rear
    axle carries the lateral force m U^2 kappa a / L (L = a + b), so its slip
    angle is m a U^2 kappa / (C_r L); the rear axle's velocity (u, v - b w)
    then gives the CG side-slip angle (Gillespie, *Fundamentals of Vehicle
    Dynamics*, eq. 6-9)

        beta = atan(v / u) = kappa (b - m a U^2 / (C_r L))

    positive (velocity pointing inside the turn) at low speed, where it is
    purely kinematic (kappa b), and negative above the speed
    sqrt(b C_r L / (m a)) (about 15 m/s with the defaults).
    """

    mass: float = 1500.0
    cg_to_front: float = 1.2
    cg_to_rear: float = 1.5
    rear_cornering_stiffness: float = 120_000.0

    @property
    def wheelbase(self) -> float:
        """L = a + b, m."""
        return self.cg_to_front + self.cg_to_rear

    def side_slip(self, curvature, speed):
        """CG side-slip angle beta (rad) at path ``curvature`` (1/m, left positive) and ``speed`` (m/s)."""
        k = self.mass * self.cg_to_front / (self.rear_cornering_stiffness * self.wheelbase)
        return np.asarray(curvature, dtype=float) * (self.cg_to_rear - k * np.asarray(speed, dtype=float) ** 2)


@dataclass(frozen=True, eq=False)
class DriveMotion:
    """The motion of a drive: CG velocity in the body frame and yaw rate, sampled in time.

    Parameters
    ----------
    t : ndarray
        Sample times, s, increasing, starting at 0.
    u, v : ndarray
        Forward and leftward velocity of the CG in the body frame, m/s.
    yaw_rate : ndarray
        Yaw rate, rad/s, counter-clockwise positive.
    source : str
        Where it came from (a scenario name or a file), for the records.

    Notes
    -----
    Between samples the motion is linear; before the first and after the
    last sample it is held constant.
    """

    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    yaw_rate: np.ndarray
    source: str = ""

    def __post_init__(self):
        arrays = {}
        for name in ("t", "u", "v", "yaw_rate"):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.ndim != 1:
                raise ValueError(f"motion {name} must be one-dimensional, got shape {a.shape}")
            arrays[name] = a
        n = arrays["t"].size
        if n < 2:
            raise ValueError(f"a motion needs at least 2 samples, got {n}")
        for name, a in arrays.items():
            if a.size != n:
                raise ValueError(f"motion {name} has {a.size} samples, t has {n}")
            if not np.all(np.isfinite(a)):
                k = int(np.nonzero(~np.isfinite(a))[0][0])
                raise ValueError(f"motion {name} is not finite at sample {k}")
        if np.any(np.diff(arrays["t"]) <= 0):
            k = int(np.nonzero(np.diff(arrays["t"]) <= 0)[0][0])
            raise ValueError(f"motion times must increase; sample {k + 1} has t = {arrays['t'][k + 1]} after {arrays['t'][k]}")
        for name, a in arrays.items():
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def duration(self) -> float:
        """Time from the first to the last sample, s."""
        return float(self.t[-1] - self.t[0])

    def at(self, t):
        """(u, v, yaw_rate) at times ``t``, linearly interpolated (held constant outside)."""
        t = np.asarray(t, dtype=float)
        return (np.interp(t, self.t, self.u), np.interp(t, self.t, self.v), np.interp(t, self.t, self.yaw_rate))

    def forward_acceleration(self, t):
        """du/dt at times ``t`` (m/s^2), from the samples by central differences."""
        return np.interp(np.asarray(t, dtype=float), self.t, np.gradient(self.u, self.t))

    def with_standstill(self, seconds: float, *, accel_g: float = 0.2) -> "DriveMotion":
        """The same drive after ``seconds`` of standing still, then a start from rest.

        A stationary start lets the tracker estimate the gyro's bias and
        hold the velocity at zero (``mmbvel track --stationary-start``). From
        rest the vehicle accelerates at ``accel_g`` to the drive's first
        sample (speed, slip and yaw rate ramp together), then drives on.
        """
        if not seconds > 0:
            raise ValueError(f"standstill must be positive seconds, got {seconds!r}")
        ramp = max(abs(float(self.u[0])) / (accel_g * GRAVITY), 0.1)
        t0 = self.t - self.t[0] + seconds + ramp
        t = np.concatenate([[0.0, seconds], t0])
        z = np.zeros(2)
        return DriveMotion(t, np.concatenate([z, self.u]), np.concatenate([z, self.v]),
                           np.concatenate([z, self.yaw_rate]), f"{self.source} after {seconds:g} s standing")

    def truncated(self, duration: float) -> "DriveMotion":
        """The first ``duration`` seconds (a sample is interpolated at the cut)."""
        if not duration > 0:
            raise ValueError(f"duration must be positive, got {duration!r}")
        end = self.t[0] + duration
        if end > self.t[-1] + 1e-9:
            raise ValueError(f"duration {duration:g} s is longer than the motion ({self.duration:g} s)")
        keep = self.t < end - 1e-12
        t = np.append(self.t[keep], end)
        u, v, w = self.at(t)
        return DriveMotion(t, u, v, w, self.source)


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


# --------------------------------------------------------------------------- motion logs
def bundled_motion_path(name: str) -> Path:
    """Path of a bundled motion log by name (``"highway"``), see ``data/motion/ATTRIBUTION.md``."""
    if name not in BUNDLED_MOTIONS:
        raise ValueError(f"no bundled motion {name!r}; choose one of: {', '.join(BUNDLED_MOTIONS)}")
    return Path(str(resources.files(_MOTION_PKG).joinpath(BUNDLED_MOTIONS[name])))


def motion_from_columns(columns, *, source: str = "") -> DriveMotion:
    """A :class:`DriveMotion` from named columns, recognising two layouts.

    Parameters
    ----------
    columns : mapping of str to array
        Either ``t, u, v, yaw_rate`` (s, forward and leftward velocity in
        m/s, rad/s counter-clockwise), or the comma2k19 export ``t_s,
        u_fwd_mps, v_right_mps, yaw_rate_ccw_radps`` (v_right is negated).
        Other columns are ignored. Times are shifted to start at 0.
    source : str
        Name recorded in the result (and used in error messages).

    Raises
    ------
    ValueError
        When neither layout's columns are all there, or the values are not
        a usable motion (fewer than 2 rows, times not increasing, NaN).
    """
    names = set(columns)
    where = f"{source}: " if source else ""
    if set(_GENERIC_COLUMNS) <= names:
        t, u, v, w = (np.asarray(columns[c], dtype=float) for c in _GENERIC_COLUMNS)
    elif set(_COMMA_COLUMNS) <= names:
        t, u, v_right, w = (np.asarray(columns[c], dtype=float) for c in _COMMA_COLUMNS)
        v = -v_right
    else:
        raise ValueError(
            f"{where}expected columns {','.join(_GENERIC_COLUMNS)} (s, m/s, m/s, rad/s) or the comma2k19 "
            f"columns {','.join(_COMMA_COLUMNS)}; found {','.join(columns) or 'none'}"
        )
    if t.size < 2:
        raise ValueError(f"{where}a motion needs at least 2 rows, found {t.size}")
    try:
        return DriveMotion(t - t[0], u, v, w, source)
    except ValueError as exc:
        raise ValueError(f"{where}{exc}") from None


def load_motion(source) -> DriveMotion:
    """Read a motion log: a CSV file (see :func:`motion_from_columns`) or a bundled name (``"highway"``).

    Raises
    ------
    ValueError
        (``mmbvel.io.LogFormatError`` for file problems) with the file,
        line and column of the first problem.
    """
    from ..io import read_csv_series  # the shared CSV reader and its error messages

    s = str(source)
    if s in BUNDLED_MOTIONS:
        path, label = bundled_motion_path(s), s
    else:
        path, label = Path(s), s
        if path.is_dir():
            raise ValueError(f"{s!r} is a directory, not a motion CSV")
    series = read_csv_series(path, ())
    return motion_from_columns(series.columns, source=label if s in BUNDLED_MOTIONS else str(path))


# --------------------------------------------------------------------------- pose and sensors
def integrate_pose(motion: DriveMotion, times, *, step: float = 1.0 / 300.0):
    """Pose of the CG at ``times`` by integrating the body-frame velocity and yaw rate from t = 0.

    Parameters
    ----------
    motion : DriveMotion
    times : array_like
        Query times, s (any order, may be negative: then integrated back).
    step : float
        Largest integration step, s (ten times the frame rate is plenty).

    Returns
    -------
    x, y, heading : ndarray
        World position (m) and heading (rad, counter-clockwise from +X),
        with x = y = heading = 0 at t = 0.

    Notes
    -----
    :func:`mmbvel.kinematics.integrate_motion` on the motion, its own
    samples taken into the grid: a second-order (RK2, trapezoidal) scheme,
    heading by the trapezoid rule (exact for the piecewise-linear yaw rate),
    then the world velocity R(psi) (u, v) by the trapezoid rule, which is
    Heun's method with the corrected heading.
    """
    return integrate_motion(motion.at, times, step=step, knots=motion.t)


#: Default gyro bias, rad/s (0.11 deg/s: a MEMS part before calibration; a standstill removes it)
GYRO_BIAS = 0.002
#: Default gyro white noise per sample at 100 Hz, rad/s: an automotive-grade MEMS yaw-rate sensor
#: of about 0.01 deg/s/sqrt(Hz) noise density (0.01 * sqrt(50 Hz) = 0.07 deg/s). A consumer-grade
#: part is about 4 x noisier (0.005 rad/s); pass ``noise=`` (``--gyro-noise``) for one.
GYRO_NOISE = 0.0012


def gyro_samples(motion: DriveMotion, *, rate: float = 100.0, duration: float | None = None,
                 bias: float = GYRO_BIAS, noise: float = GYRO_NOISE, rng=None):
    """A MEMS yaw-rate gyro: the true yaw rate plus a constant bias and white noise.

    Parameters
    ----------
    motion : DriveMotion
    rate : float
        Sample rate, Hz; samples at t = j / rate for t < duration.
    duration : float, optional
        Length of the log, s; the motion's duration by default.
    bias : float
        Constant bias, rad/s.
    noise : float
        Standard deviation of the white noise per sample, rad/s.
    rng : numpy.random.Generator or int, optional
        Source of the noise (seeded).

    Returns
    -------
    t, yaw_rate : ndarray
    """
    if not rate > 0:
        raise ValueError(f"gyro rate must be positive, got {rate!r}")
    if noise < 0:
        raise ValueError(f"gyro noise must be >= 0, got {noise!r}")
    duration = motion.duration if duration is None else duration
    n = max(1, int(math.ceil(duration * rate - 1e-9)))
    t = np.arange(n) / rate
    measured = motion.at(t)[2] + bias
    if noise > 0:
        measured = measured + np.random.default_rng(rng).normal(0.0, noise, n)
    return t, measured


def encoder_slip(t, forward_acceleration, rng=None):
    """Longitudinal wheel slip seen by a wheel-speed encoder: smooth, random, about 1-3 %.

    Parameters
    ----------
    t : ndarray
        Sample times, s (increasing).
    forward_acceleration : ndarray
        du/dt of the vehicle at ``t``, m/s^2.
    rng : numpy.random.Generator or int, optional

    Returns
    -------
    slip : ndarray
        Relative excess of the wheel speed over the true speed.

    Notes
    -----
    ``slip = 0.015 + 0.005 tanh(z(t)) + 0.04 clip(a_x / g, -0.5, 0.5)``,
    three physical parts:

    - 1.5 %: the loaded tyre's effective rolling radius is smaller than the
      nominal radius that turns wheel rotation into speed (free rolling);
    - +-0.5 %: a slow, smooth random drift of that radius (tyre temperature
      and pressure, road surface); z is a sum of eight sinusoids of random
      phase and frequencies 0.01-0.2 Hz with unit variance, a function of
      the time only, not of the sampling;
    - 4 % per g of longitudinal acceleration: traction slip, positive when
      driving, negative when braking (the wheel turns slower than the road
      passes). With a normalised longitudinal tyre stiffness of 20 per unit
      slip, the driven axle (60 % of the weight) slips (a/g) / 12 while the
      free pair does not, 4.2 % per g averaged over the four wheels; braking
      on all wheels gives 5 % per g.

    Cruising gives 1.0-2.0 %, speeding up at 0.25 g up to 3 %, braking at
    0.3 g about 0.5 %. It never leaves :data:`SLIP_RANGE`, [-1 %, 4 %]
    (accelerations beyond 0.5 g count as 0.5 g).
    """
    t = np.asarray(t, dtype=float)
    rng = np.random.default_rng(rng)
    n = 8
    freq = rng.uniform(*SLIP_DRIFT_BAND_HZ, n)
    phase = rng.uniform(0.0, 2 * np.pi, n)
    amp = rng.rayleigh(1.0, n)
    amp *= math.sqrt(2.0) / math.sqrt(np.sum(amp**2))  # unit variance of the sum
    z = (amp[:, None] * np.sin(2 * np.pi * freq[:, None] * t[None, :] + phase[:, None])).sum(axis=0)
    a = np.clip(np.asarray(forward_acceleration, dtype=float) / GRAVITY, -SLIP_ACCEL_CLIP_G, SLIP_ACCEL_CLIP_G)
    return SLIP_MEAN + SLIP_DRIFT * np.tanh(z) + SLIP_PER_G * a


def encoder_samples(motion: DriveMotion, times, *, noise: float = 0.05, rng=None):
    """A wheel-speed encoder at ``times``: u_cg (1 + slip) + white noise, no lateral component.

    Returns
    -------
    speed, slip : ndarray
        The reading (m/s) and the slip that went into it (:func:`encoder_slip`).
    """
    if noise < 0:
        raise ValueError(f"encoder noise must be >= 0, got {noise!r}")
    times = np.asarray(times, dtype=float)
    rng = np.random.default_rng(rng)
    slip = encoder_slip(times, motion.forward_acceleration(times), rng)
    u = motion.at(times)[0]
    speed = u * (1 + slip)
    if noise > 0:
        speed = speed + rng.normal(0.0, noise, times.size)
    return speed, slip


# --------------------------------------------------------------------------- rendering
def ground_patch(texture, camera_xy, heading, *, scale: float, shape, margin: int, texture_origin=(0.0, 0.0)):
    """The ground under the camera as an image-aligned patch, for :func:`render_frame`.

    Parameters
    ----------
    texture : ndarray
        The ground texture (grey levels), tiled over the plane.
    camera_xy : (float, float)
        World position of the camera point, m.
    heading : float
        Vehicle heading, rad.
    scale : float
        Pixels per metre (texture and frame alike).
    shape : (int, int)
        Frame (rows, columns).
    margin : int
        Extra pixels on every side.
    texture_origin : (float, float)
        Texture (column, row) of the world origin.

    Returns
    -------
    patch : ndarray, float32, shape (rows + 2 margin, columns + 2 margin)
        Patch pixel (i, j) is frame pixel (i - margin, j - margin): it
        holds the ground at ``P_cam + R(heading) (-q) / scale`` with q the
        pixel's offset from the frame centre ((W-1)/2, (H-1)/2). Bilinear,
        wrapped across the texture's seams.
    """
    import cv2

    H, W = shape
    th, tw = np.shape(texture)
    c, s = math.cos(heading), math.sin(heading)
    ox = margin + (W - 1) / 2.0
    oy = margin + (H - 1) / 2.0
    X, Y = camera_xy
    c0, r0 = texture_origin
    # texture col = c0 + X_world s, row = r0 - Y_world s, with X_world = X - (c qx - s qy)/scale, ...
    a00, a01, a10, a11 = -c, s, s, c
    b0 = (c0 + X * scale - a00 * ox - a01 * oy) % tw
    b1 = (r0 - Y * scale - a10 * ox - a11 * oy) % th
    A = np.array([[a00, a01, b0], [a10, a11, b1]], dtype=np.float64)
    tex = np.asarray(texture, dtype=np.float32)
    return cv2.warpAffine(tex, A, (W + 2 * margin, H + 2 * margin), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_WRAP)


@dataclass(frozen=True)
class DriveFrame:
    """One rendered frame of a drive.

    Attributes
    ----------
    index : int
        Frame number k.
    t : float
        Time stamp t_k = k / fps, the middle of the exposure, s.
    frame : ndarray
        The modulated (MMB) frame.
    baseline : ndarray or None
        The unmodulated camera's frame at the same time, if asked for.
    yaw_rendered : bool
        Whether the rotation during the exposure was rendered (see
        :class:`DriveSimulator`).
    motion : MotionState or None
        The motion the renderer was given for the MMB frame (in the image
        axes, origin within its ground patch).
    """

    index: int
    t: float
    frame: np.ndarray
    baseline: np.ndarray | None = None
    yaw_rendered: bool = False
    motion: MotionState | None = None


@dataclass(frozen=True)
class _View:
    """What one camera needs to render frame k: start pose, heading, motion."""

    x: float
    y: float
    heading: float
    motion: MotionState
    margin: int


class DriveSimulator:
    """Render a drive: MMB frames at the frame rate over a tiled ground, with truth, gyro and encoder logs.

    Parameters
    ----------
    motion : DriveMotion
        The CG's motion (see the module notes for the frames and signs).
    texture : ndarray
        Ground texture, grey levels, one pixel per 1/scale metre, tiled.
    sensor : SensorConfig
        The MMB camera; its speed unit must be ``"m/s"`` and ``scale`` sets
        the ground resolution.
    fps : float
        Frame rate; frames at t_k = k / fps for t_k < duration.
    duration : float, optional
        Length of the drive (at most the motion's); the whole motion by
        default.
    camera_offset : (float, float)
        Camera point in the body frame (forward, left), m.
    seed : int
        Seeds the texture start point and all the noise (frame k's sensor
        noise depends on (seed, k) only).
    yaw_threshold_px : float
        The rotation during an exposure is rendered (the renderer's exact,
        slower per-step path) only when it moves the frame's corners by more
        than this, ``|w| T r > yaw_threshold_px`` with r the half-diagonal;
        below it the frame is rendered as a translation seen at the heading
        of the exposure's middle, off by at most half the threshold at the
        corners. 0 renders every rotation.
    baseline_exposure : float, optional
        When given, also render an unmodulated camera (no stroke) with this
        exposure (s) at the same times and poses, for an optical-flow
        baseline.
    integration_step : float, optional
        Pose integration step, s; 1 / (10 fps) by default.
    phase_drift : float
        Periods the stroke's phase moves by from one frame to the next (a
        stroke not locked to the frames: frame k's phase is
        ``sensor.phase + k * phase_drift``); 0 keeps it locked.

    Notes
    -----
    Each frame is ``render_frame(patch, sensor, MotionState(u_cam, v_cam,
    yaw_rate=-w, origin=...))`` on an image-aligned ground patch taken at
    the camera pose at the start of the exposure, so the blur of the stroke,
    the travel and the turn is integrated in time by the renderer. The
    renderer's turn is steady, as a vehicle's is: the ground moves past the
    camera point (the centre of the swept view) at (u_cam, v_cam) in the
    image axes at every instant of the exposure, and elsewhere in the frame
    by the turn's field on top. A turn too slow to render moves the corners
    by under the threshold: its frame is the translation alone, without the
    field's spread. That
    velocity is the motion's at t_k and changes during the exposure at its
    mean rate over the exposure (a vehicle braking or speeding up), so the
    stroke's two halves see the speeds of their own times.

    Examples
    --------
    >>> from mmbvel.sim import DriveSimulator, SensorConfig, scenario_motion, procedural_asphalt
    >>> sensor = SensorConfig(vc=6.944, speed_unit="m/s", noise_sigma=2.0).with_half_stroke(40)
    >>> sim = DriveSimulator(scenario_motion("straight", duration=0.1), procedural_asphalt(seed=1), sensor)
    >>> len(sim), next(sim.frames()).frame.shape
    (3, (192, 256))
    """

    def __init__(self, motion: DriveMotion, texture, sensor: SensorConfig, *, fps: float = 30.0,
                 duration: float | None = None, camera_offset=(0.0, 0.0), seed: int = 0,
                 yaw_threshold_px: float = 0.25, baseline_exposure: float | None = None,
                 integration_step: float | None = None, phase_drift: float = 0.0):
        if sensor.speed_unit != "m/s":
            raise ValueError(f"a drive's sensor works in m/s, got speed_unit {sensor.speed_unit!r}")
        if sensor.texture_px_per_m is not None and sensor.texture_px_per_m != sensor.scale:
            raise ValueError("a drive's texture has one pixel per frame pixel (texture_px_per_m None or = scale)")
        if not (fps > 0 and math.isfinite(fps)):
            raise ValueError(f"fps must be positive, got {fps!r}")
        if yaw_threshold_px < 0:
            raise ValueError(f"yaw_threshold_px must be >= 0, got {yaw_threshold_px!r}")
        if not math.isfinite(phase_drift):
            raise ValueError(f"phase_drift must be a finite number of periods a frame, got {phase_drift!r}")
        if baseline_exposure is not None and not baseline_exposure > 0:
            raise ValueError(f"baseline exposure must be positive, got {baseline_exposure!r}")
        texture = np.asarray(texture, dtype=float)
        if texture.ndim != 2 or min(texture.shape) < 2:
            raise ValueError(f"texture must be a 2-D grey image, got shape {texture.shape}")
        if duration is not None:
            motion = motion.truncated(duration)
        self.motion = motion
        self.texture = texture.astype(np.float32)
        self.sensor = sensor
        self.fps = float(fps)
        self.duration = motion.duration
        self.camera_offset = (float(camera_offset[0]), float(camera_offset[1]))
        self.seed = int(seed)
        self.yaw_threshold_px = float(yaw_threshold_px)
        self.baseline_exposure = baseline_exposure
        self.phase_drift = float(phase_drift)
        self.integration_step = integration_step or 1.0 / (10.0 * self.fps)
        # the unmodulated camera: a negligible stroke (the renderer has no stroke-off switch)
        self.baseline_sensor = None if baseline_exposure is None else replace(
            sensor, vc=1e-9, exposure=float(baseline_exposure), profile="triangle", turn_fraction=0.0, phase=0.0)
        rng = np.random.default_rng([self.seed, 0])
        th, tw = self.texture.shape
        self.texture_origin = (float(rng.uniform(0, tw)), float(rng.uniform(0, th)))
        n = max(1, int(math.ceil(self.duration * self.fps - 1e-9)))
        self.times = np.arange(n) / self.fps
        self.times.setflags(write=False)
        u, v, w = motion.at(self.times)
        self._u, self._v, self._w = u, v, w
        self._u_cam, self._v_cam = camera_velocity(u, v, w, self.camera_offset)
        exposures = [sensor.exposure] + ([baseline_exposure] if baseline_exposure else [])
        query = np.concatenate([self.times] + [self.times - T / 2 for T in exposures])
        x, y, psi = integrate_pose(motion, query, step=self.integration_step)
        n = self.times.size
        self._pose = (x[:n], y[:n], psi[:n])
        self._start_poses = [(x[(i + 1) * n:(i + 2) * n], y[(i + 1) * n:(i + 2) * n], psi[(i + 1) * n:(i + 2) * n])
                             for i in range(len(exposures))]

    def __len__(self) -> int:
        return self.times.size

    # ------------------------------------------------------------------ logs
    def truth(self) -> dict:
        """Ground truth at the frame times: t, u, v, yaw_rate, x, y, heading, u_cam, v_cam.

        u, v are the CG's forward and leftward velocity (m/s), x, y, heading
        its pose; u_cam, v_cam the camera point's velocity, which is what the
        frames show (equal to u, v with the camera at the CG).
        """
        x, y, psi = self._pose
        return {"t": self.times.copy(), "u": self._u.copy(), "v": self._v.copy(), "yaw_rate": self._w.copy(),
                "x": x.copy(), "y": y.copy(), "heading": psi.copy(), "u_cam": self._u_cam.copy(),
                "v_cam": self._v_cam.copy()}

    def gyro(self, *, rate: float = 100.0, bias: float = GYRO_BIAS, noise: float = GYRO_NOISE) -> dict:
        """Gyro log over the drive, ``{"t", "yaw_rate"}`` (see :func:`gyro_samples`); seeded by ``seed``."""
        t, w = gyro_samples(self.motion, rate=rate, duration=self.duration, bias=bias, noise=noise,
                            rng=np.random.default_rng([self.seed, 2]))
        return {"t": t, "yaw_rate": w}

    def encoder(self, *, noise: float = 0.05) -> dict:
        """Wheel-encoder log at the frame times, ``{"t", "speed", "slip"}`` (see :func:`encoder_samples`)."""
        speed, slip = encoder_samples(self.motion, self.times, noise=noise, rng=np.random.default_rng([self.seed, 3]))
        return {"t": self.times.copy(), "speed": speed, "slip": slip}

    @property
    def distance(self) -> float:
        """Distance driven by the CG over the drive, m."""
        t = np.linspace(0.0, self.duration, max(2, int(self.duration * 100) + 1))
        u, v, _ = self.motion.at(t)
        return float(np.trapezoid(np.hypot(u, v), t))

    # ------------------------------------------------------------------ frames
    def rotation_px(self, k: int, exposure: float | None = None) -> float:
        """How far the turn moves frame k's corners during the exposure, px: |w| T r."""
        H, W = self.sensor.shape
        T = self.sensor.exposure if exposure is None else exposure
        return abs(float(self._w[k])) * T * math.hypot(H, W) / 2

    def _view(self, k, sensor, poses):
        xs, ys, psis = poses
        w = float(self._w[k])
        rendered = self.rotation_px(k, sensor.exposure) > self.yaw_threshold_px and w != 0.0
        # the camera point is the centre of the swept view; the renderer's view at t = 0 (the stroke at 0) lies the
        # stroke's mean displacement from it, toward the vehicle's right (image +y)
        xc, yc = self.camera_offset[0], self.camera_offset[1] - stroke_centre(sensor) * SPEED_UNITS[sensor.speed_unit]
        heading_start = float(psis[k])
        cam = camera_position(float(xs[k]), float(ys[k]), heading_start, (xc, yc))
        # no rendered turn: the view at the middle of the exposure is the closest translation
        heading = heading_start if rendered else float(self._pose[2][k])
        # the renderer's turn is steady: (u, v) is the ground's velocity at the camera point throughout, changing
        # at the exposure's mean rate of change of the camera point's body-frame velocity
        u, v = float(self._u_cam[k]), float(self._v_cam[k])
        T = sensor.exposure
        ends = np.array([self.times[k] - T / 2, self.times[k] + T / 2])
        ue, ve = camera_velocity(*self.motion.at(ends), self.camera_offset)
        au, av = float(ue[1] - ue[0]) / T, float(ve[1] - ve[0]) / T
        H, W = sensor.shape
        k_px = sensor.px_per_unit_time
        reach = (abs(u) + abs(v) + sensor.vc) * sensor.exposure * k_px
        reach += abs(w) * sensor.exposure * math.hypot(H, W) / 2 if rendered else 0.0
        margin = int(math.ceil(reach)) + 8
        motion = MotionState(u=u, v=v, yaw_rate=-w if rendered else 0.0, origin=(float(margin), float(margin)),
                             accel_u=au, accel_v=av)
        return _View(cam[0], cam[1], heading, motion, margin), rendered

    def _render(self, k, sensor, poses, rng):
        view, rendered = self._view(k, sensor, poses)
        patch = ground_patch(self.texture, (view.x, view.y), view.heading, scale=sensor.scale, shape=sensor.shape,
                             margin=view.margin, texture_origin=self.texture_origin)
        return render_frame(patch, sensor, view.motion, rng=rng), rendered, view.motion

    def render(self, k: int) -> DriveFrame:
        """Render frame k (and its baseline frame if asked for)."""
        if not 0 <= k < len(self):
            raise IndexError(f"frame {k} out of range 0..{len(self) - 1}")
        sensor = self.sensor
        if self.phase_drift:
            sensor = replace(sensor, phase=(sensor.phase + k * self.phase_drift) % 1.0)
        frame, rendered, motion = self._render(k, sensor, self._start_poses[0], np.random.default_rng([self.seed, 1, k]))
        baseline = None
        if self.baseline_sensor is not None:
            baseline, _, _ = self._render(k, self.baseline_sensor, self._start_poses[1],
                                          np.random.default_rng([self.seed, 4, k]))
        return DriveFrame(k, float(self.times[k]), frame, baseline, rendered, motion)

    def frames(self, start: int = 0, stop: int | None = None):
        """Yield :class:`DriveFrame` for frames ``start`` to ``stop - 1`` (all by default)."""
        stop = len(self) if stop is None else min(stop, len(self))
        for k in range(start, stop):
            yield self.render(k)

    def settings(self) -> dict:
        """Every setting of the drive, JSON-ready (for ``drive.json``)."""
        s = self.sensor
        return {
            "motion_source": self.motion.source,
            "duration_s": self.duration,
            "n_frames": len(self),
            "fps": self.fps,
            "frame_time": "t_k = k / fps is the middle of frame k's exposure",
            "vc_mps": s.vc,
            "exposure_s": s.exposure,
            "half_stroke_px": s.half_stroke_px,
            "scale_px_per_m": s.scale,
            "frame_shape_rows_cols": list(s.shape),
            "profile": s.profile,
            "turn_fraction": s.turn_fraction,
            "phase": s.phase,
            "phase_drift_per_frame": self.phase_drift,
            "noise_sigma": s.noise_sigma,
            "bit_depth": s.bit_depth,
            "max_step_px": s.max_step_px,
            "camera_offset_m": list(self.camera_offset),
            "mount": "image +x = vehicle rear, image +y = vehicle right; (u_img, v_img) = camera point (forward, left) velocity",
            "texture_origin_px": list(self.texture_origin),
            "texture_mapping": "texture column = c0 + X*scale, row = r0 - Y*scale (tiled)",
            "yaw_threshold_px": self.yaw_threshold_px,
            "frames_with_rendered_turn": int(sum(self.rotation_px(k) > self.yaw_threshold_px and self._w[k] != 0
                                                 for k in range(len(self)))),
            "baseline_exposure_s": self.baseline_exposure,
            "integration_step_s": self.integration_step,
            "seed": self.seed,
            "units": {"t": "s", "u": "m/s", "v": "m/s", "yaw_rate": "rad/s (counter-clockwise)", "x": "m", "y": "m",
                      "heading": "rad (counter-clockwise from +X)", "speed": "m/s", "vc": "m/s"},
            "speed_unit": s.speed_unit,
        }

