"""Render modulated-motion-blur frames by exact time integration of the image model.

The frame is the time average over the exposure of the ground pattern
displaced by p(t) = (x_t, y_t) (paper eqs. 1-4; the project's image model):

    x_t = u t,   y_t = v t + m(t) + roll(t)

For a pure translation the average is a convolution of the ground with the
point spread function, the path p(t) itself. The path is sampled at steps of
at most ``max_step_px`` pixels (0.1 px by default, at most 0.5)
and splatted bilinearly onto a kernel, which is exactly the average of
bilinearly interpolated shifted copies of the ground; the convolution is then
one FFT. Yaw during the exposure makes the blur vary across the frame, so then
each time step is warped and summed (slower, same step bound); the ground then
moves in the image with the steady field of a camera fixed to a turning
vehicle, whose value is (u, v) at the centre of the swept view (the ground
point the image centre sees at the stroke's mean displacement).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..units import SPEED_UNITS, mps_per_unit

__all__ = [
    "SPEED_UNITS",
    "SensorConfig",
    "MotionState",
    "modulation_displacement",
    "stroke_centre",
    "psf_path",
    "psf_kernel",
    "render_frame",
    "exposure_for_half_stroke",
]


_PROFILES = ("triangle", "cam")


@dataclass(frozen=True)
class SensorConfig:
    """The camera and its modulation: everything that is fixed for a sensor.

    Parameters
    ----------
    vc : float
        Modulation (stroke) speed, in ``speed_unit``.
    exposure : float
        Exposure time T in seconds; one up-and-back stroke per exposure.
    scale : float
        Pixels per metre of ground at the image.
    shape : (int, int)
        Frame size (rows H, columns W); the paper's 192 x 256 by default.
    speed_unit : str
        ``"km/h"``, ``"m/s"`` or ``"mph"``: the unit of vc, u and v.
    profile : str
        ``"triangle"`` (ideal, instant turn) or ``"cam"`` (a smooth turn,
        paper Fig. 11: the stroke velocity ramps from +vc to -vc with a
        half-cosine over ``turn_fraction`` of the exposure).
    turn_fraction : float
        Share of the exposure spent turning, for ``"cam"`` (0 to 0.5).
    phase : float
        Offset of the stroke against the exposure, in periods (0 = the
        exposure starts at the bottom of the stroke). A non-zero phase makes
        the two segments unequal.
    noise_sigma : float
        Standard deviation of additive Gaussian sensor noise in 8-bit grey
        levels (scaled by 257 for 16-bit output).
    bit_depth : int or None
        8 or 16 for integer output (rounded, clipped); None for float64
        output in 8-bit grey levels without quantisation.
    camera_height : float
        Height of the lens above the ground in metres; turns roll angles
        into lateral image shifts.
    texture_px_per_m : float or None
        Resolution of the ground texture; None means the texture has one
        pixel per frame pixel (``scale``).
    max_step_px : float
        Largest displacement between two time samples of the path.
    """

    vc: float = 25.0
    exposure: float = 0.01
    scale: float = 1000.0
    shape: tuple[int, int] = (192, 256)
    speed_unit: str = "km/h"
    profile: str = "triangle"
    turn_fraction: float = 0.0
    phase: float = 0.0
    noise_sigma: float = 0.0
    bit_depth: int | None = 8
    camera_height: float = 0.3
    texture_px_per_m: float | None = None
    max_step_px: float = 0.1

    def __post_init__(self):
        mps_per_unit(self.speed_unit)  # a clear ValueError for an unknown unit
        if not (self.vc > 0 and math.isfinite(self.vc)):
            raise ValueError(f"vc must be a positive number, got {self.vc!r}")
        if not self.exposure > 0:
            raise ValueError(f"exposure must be positive, got {self.exposure!r}")
        if not self.scale > 0:
            raise ValueError(f"scale must be positive, got {self.scale!r}")
        if self.profile not in _PROFILES:
            raise ValueError(f"profile must be one of {_PROFILES}, not {self.profile!r}")
        if not 0.0 <= self.turn_fraction <= 0.5:
            raise ValueError(f"turn_fraction must lie in [0, 0.5], got {self.turn_fraction!r}")
        if len(self.shape) != 2 or min(self.shape) < 1:
            raise ValueError(f"shape must be (rows, columns), got {self.shape!r}")
        if self.bit_depth not in (8, 16, None):
            raise ValueError(f"bit_depth must be 8, 16 or None, got {self.bit_depth!r}")
        if self.noise_sigma < 0:
            raise ValueError(f"noise_sigma must be >= 0, got {self.noise_sigma!r}")
        if not 0 < self.max_step_px <= 0.5:
            raise ValueError(f"max_step_px must lie in (0, 0.5], got {self.max_step_px!r}")

    @property
    def px_per_unit_time(self) -> float:
        """Pixels of image displacement per (speed unit * second)."""
        return SPEED_UNITS[self.speed_unit] * self.scale

    @property
    def half_stroke_px(self) -> float:
        """Stroke amplitude in pixels for the ideal triangle: vc T / 2."""
        return self.vc * self.exposure / 2.0 * self.px_per_unit_time

    def with_half_stroke(self, half_stroke_px: float) -> "SensorConfig":
        """A copy whose exposure gives the requested half-stroke in pixels."""
        return replace(self, exposure=exposure_for_half_stroke(half_stroke_px, self))


@dataclass(frozen=True)
class MotionState:
    """The motion during one exposure.

    Parameters
    ----------
    u, v : float
        Ground speed relative to the sensor along +x and +y, in the sensor's
        speed unit (u >= 0 by the model, though negative u renders too); with
        an acceleration, the speed at the middle of the exposure.
    yaw_rate : float
        Rotation rate of the pattern in the image, rad/s; positive turns +x
        toward +y (clockwise on screen, y pointing down). The turn is steady,
        a vehicle turning at a constant rate seen by a camera fixed to it:
        (u, v) is the ground's velocity at the centre of the swept view, the
        vehicle-fixed point that the image centre sees when the stroke is at
        its mean displacement (:func:`stroke_centre`), at every instant of
        the exposure; at a point offset by q from it the velocity is
        ``(u - yaw_rate q_y, v + yaw_rate q_x)``. So the image centre, swept
        across that field by the stroke, sees u change by ``yaw_rate``
        times the stroke's offset from its centre, and (u, v) on average
        over the exposure.
    roll_amplitude_deg, roll_frequency_hz, roll_phase : float
        Roll vibration (paper Sec. IV): the view shifts along y by
        ``camera_height * tan(A sin(2 pi f t + phase))``.
    origin : (float, float)
        Ground position (x, y, in frame pixels) of the frame's top-left
        pixel at t = 0.
    accel_u, accel_v : float
        Rate of change of u and v during the exposure, speed unit per second
        (a vehicle braking or speeding up): the ground then moves by
        ``u t + accel_u t (t - T) / 2`` along x, and likewise along y.
    """

    u: float = 0.0
    v: float = 0.0
    yaw_rate: float = 0.0
    roll_amplitude_deg: float = 0.0
    roll_frequency_hz: float = 0.0
    roll_phase: float = 0.0
    origin: tuple[float, float] = field(default=(0.0, 0.0))
    accel_u: float = 0.0
    accel_v: float = 0.0


def exposure_for_half_stroke(half_stroke_px: float, sensor: SensorConfig) -> float:
    """Exposure time (s) at which the ideal stroke's amplitude vc T / 2 is ``half_stroke_px``."""
    if not half_stroke_px > 0:
        raise ValueError(f"half_stroke_px must be positive, got {half_stroke_px!r}")
    return 2.0 * half_stroke_px / (sensor.vc * sensor.px_per_unit_time)


def modulation_displacement(t, sensor: SensorConfig):
    """The stroke m(t) in speed-unit seconds (multiply by px_per_unit_time for pixels).

    The triangle is ``vc t`` up to T/2 and ``vc (T - t)`` after (image model),
    shifted by ``phase`` periods; the cam profile replaces the instant turns
    by half-cosine velocity ramps lasting ``turn_fraction * T``. m(0) = 0.
    """
    t = np.asarray(t, dtype=float)
    T = sensor.exposure
    tau = t / T + sensor.phase
    if sensor.profile == "triangle" or sensor.turn_fraction == 0.0:
        m = sensor.vc * T * _triangle(tau)
        m0 = sensor.vc * T * _triangle(np.asarray(sensor.phase))
        return m - m0
    # Cam: integrate the smoothed velocity exactly on a fine periodic grid.
    return _cam_displacement(tau, sensor) - _cam_displacement(np.asarray(sensor.phase), sensor)


def stroke_centre(sensor: SensorConfig) -> float:
    """The stroke's mean displacement over the exposure, in speed-unit seconds (as :func:`modulation_displacement`).

    The view swept by the stroke is centred there: for the triangle at phase 0 it is vc T / 4, half the
    half-stroke. A frame shows the ground's velocity at the point the image centre sees at this
    displacement, the centre of the swept view (:class:`MotionState`).

    Examples
    --------
    >>> s = SensorConfig(vc=25.0, exposure=0.01)
    >>> round(stroke_centre(s) / (s.vc * s.exposure), 6)
    0.25
    """
    n = 4096
    return float(np.mean(modulation_displacement((np.arange(n) + 0.5) * sensor.exposure / n, sensor)))


def _triangle(tau):
    f = np.mod(tau, 1.0)
    return np.where(f <= 0.5, f, 1.0 - f)


def _cam_velocity(f, w):
    """Normalised stroke velocity (+1 up, -1 down) with half-sine turns lasting w periods."""
    s = np.where(f < 0.5, 1.0, -1.0)
    d = f - 0.5  # top turn: +1 -> -1
    s = np.where(np.abs(d) < w / 2, -np.sin(np.pi * d / w), s)
    for d in (f, f - 1.0):  # bottom turn (wraps at the period): -1 -> +1
        s = np.where(np.abs(d) < w / 2, np.sin(np.pi * d / w), s)
    return s


def _cam_displacement(tau, sensor: SensorConfig):
    w = sensor.turn_fraction
    T = sensor.exposure
    n = 4096
    f = (np.arange(n) + 0.5) / n
    vel = _cam_velocity(f, w)
    cum = np.concatenate([[0.0], np.cumsum(vel) / n])  # position at k/n periods
    tau = np.asarray(tau, dtype=float)
    k = np.floor(tau)
    frac = tau - k
    pos = np.interp(frac, np.arange(n + 1) / n, cum)
    # cum[-1] is 0 for a symmetric profile, so the wave is periodic
    return sensor.vc * T * (pos + k * cum[-1])


def _roll_displacement_px(t, sensor: SensorConfig, motion: MotionState):
    if motion.roll_amplitude_deg == 0.0:
        return np.zeros_like(t)
    a = np.deg2rad(motion.roll_amplitude_deg)
    ang = a * np.sin(2 * np.pi * motion.roll_frequency_hz * t + motion.roll_phase)
    a0 = a * np.sin(motion.roll_phase)
    return sensor.camera_height * (np.tan(ang) - np.tan(a0)) * sensor.scale


def psf_path(sensor: SensorConfig, motion: MotionState, *, n: int | None = None):
    """Sample the displacement path p(t) in pixels at the midpoints of n equal time steps.

    Returns
    -------
    t : ndarray, shape (n,)
        Sample times in seconds.
    x, y : ndarray, shape (n,)
        Displacement in pixels; consecutive samples are at most
        ``sensor.max_step_px`` apart (when n is None).
    """
    T = sensor.exposure
    if n is None:
        # bound the speed, then refine until the largest step is small enough
        n = 64
        while True:
            t = (np.arange(n) + 0.5) * T / n
            x, y = _path_at(t, sensor, motion)
            step = np.hypot(np.diff(x), np.diff(y)).max() if n > 1 else 0.0
            if step <= sensor.max_step_px or n >= 2**22:
                break
            n = int(n * max(2.0, 1.05 * step / sensor.max_step_px))
        return t, x, y
    t = (np.arange(n) + 0.5) * T / n
    x, y = _path_at(t, sensor, motion)
    return t, x, y


def _path_at(t, sensor, motion):
    k = sensor.px_per_unit_time
    w = motion.yaw_rate
    # the field is (u, v) at the centre of the swept view, so the image centre, swept m(t) - m_c from it, sees
    # (u + w (m - m_c), v); _travel's field is centred on the view at m = 0, whose velocity is then u - w m_c
    u0 = motion.u - w * stroke_centre(sensor) if w else motion.u
    x, y = _travel(t, u0, motion.v, w)
    if motion.accel_u or motion.accel_v:
        # the speed changes steadily, (u, v) at the middle of the exposure
        bend = 0.5 * t * (t - sensor.exposure)
        x, y = x + motion.accel_u * bend, y + motion.accel_v * bend
    return x * k, (y + modulation_displacement(t, sensor)) * k + _roll_displacement_px(t, sensor, motion)


def _travel(t, u, v, w):
    """The ground's travel D(t) in speed-unit seconds: the point at the image centre at t = 0, moved by the
    steady motion whose velocity at the image centre is (u, v) at every instant while the ground turns at w.

    The ground moves in the image with the velocity field ``(u, v) + w J (q - c)`` (J turns +x toward +y), so
    ``D' = (u, v) + w J D``, D(0) = 0, and ``D(t) = int_0^t R(w s) ds (u, v)``. With w = 0 it is ``(u t, v t)``.
    (Translating by ``(u t, v t)`` while turning would instead keep the velocity at the centre turning with the
    ground: by w u T / 2 along y over the exposure.)
    """
    t = np.asarray(t, dtype=float)
    if w == 0.0:
        return u * t, v * t
    wt = w * t
    # sin(wt) / w and (1 - cos(wt)) / w, written to stay exact for small wt
    s = np.sin(wt) / w
    c = 2.0 * np.sin(0.5 * wt) ** 2 / w
    return s * u - c * v, c * u + s * v


def psf_kernel(x, y):
    """Splat path samples bilinearly onto an integer grid: the discrete PSF.

    Parameters
    ----------
    x, y : ndarray
        Path samples in pixels (equal time weights).

    Returns
    -------
    kernel : ndarray, shape (kh, kw)
        Sums to 1. ``kernel[j, i]`` is the weight of displacement
        ``(x0 + i, y0 + j)``.
    x0, y0 : int
        Displacement of the kernel's first column and row.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    x0 = int(math.floor(x.min()))
    y0 = int(math.floor(y.min()))
    kw = int(math.floor(x.max())) - x0 + 2
    kh = int(math.floor(y.max())) - y0 + 2
    xi = np.floor(x).astype(np.int64)
    yi = np.floor(y).astype(np.int64)
    fx = x - xi
    fy = y - yi
    xi -= x0
    yi -= y0
    kernel = np.zeros(kh * kw)
    w = 1.0 / x.size
    for dy, dx, wt in (
        (0, 0, (1 - fx) * (1 - fy)),
        (0, 1, fx * (1 - fy)),
        (1, 0, (1 - fx) * fy),
        (1, 1, fx * fy),
    ):
        kernel += np.bincount((yi + dy) * kw + xi + dx, weights=wt * w, minlength=kh * kw)
    return kernel.reshape(kh, kw), x0, y0


def _ground_patch(texture, x_start, y_start, width, height, zoom):
    """Ground values on the integer frame-pixel grid [x_start, x_start+width) x [y_start, ...).

    The texture tiles the plane (the bundled road photos are seamless); with
    zoom != 1 it is resampled bilinearly.
    """
    th, tw = texture.shape
    if zoom == 1.0 and float(x_start).is_integer() and float(y_start).is_integer():
        rows = (np.arange(height) + int(y_start)) % th
        cols = (np.arange(width) + int(x_start)) % tw
        return texture[np.ix_(rows, cols)]
    import cv2

    xs = (np.arange(width) + x_start) * zoom
    ys = (np.arange(height) + y_start) * zoom
    # wrap into the texture, keeping bilinear interpolation across the seam
    pad = np.pad(texture, ((0, 1), (0, 1)), mode="wrap").astype(np.float32)
    mx, my = np.meshgrid(np.mod(xs, tw).astype(np.float32), np.mod(ys, th).astype(np.float32))
    return cv2.remap(pad, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP).astype(float)


def render_frame(texture, sensor: SensorConfig | None = None, motion: MotionState | None = None, *, rng=None,
                 exact_yaw: bool = False, **motion_kw):
    """Render one modulated-motion-blur frame.

    Parameters
    ----------
    texture : ndarray, shape (h, w)
        Ground reflectance in 8-bit grey levels (0-255), tiled over the
        plane. See :func:`mmbvel.sim.load_texture`.
    sensor : SensorConfig, optional
        The camera; defaults to ``SensorConfig()``.
    motion : MotionState, optional
        The motion; keyword arguments (``u=..., v=...``) may be given
        instead or on top of it.
    rng : numpy.random.Generator or int, optional
        Source of sensor noise (seeded generator or seed). Required when
        ``sensor.noise_sigma > 0`` so every frame is reproducible.
    exact_yaw : bool
        With yaw: warp the ground at every path step (slow, the reference).
        By default the exposure is cut into a few sub-intervals over which
        the rotation moves the frame's corners by at most ``2 * max_step_px``;
        each is a rotated ground blurred by its stretch of the path (turned
        with the ground within the sub-interval), so a pixel is off its exact
        track by at most ``max_step_px``, by a rotation about the centre.

    Returns
    -------
    frame : ndarray, shape sensor.shape
        uint8 / uint16 for ``bit_depth`` 8 / 16, float64 grey levels for None.

    Notes
    -----
    Implements ``I(x, y) = 1/T int_0^T L0(x - x_t, y - y_t) dt`` (paper
    eqs. 1-4). The blur slopes are m1 = (vc + v)/u and m2 = (v - vc)/u
    (eq. 6).

    Examples
    --------
    >>> from mmbvel.sim import procedural_asphalt, render_frame, SensorConfig
    >>> tex = procedural_asphalt(seed=1)
    >>> frame = render_frame(tex, SensorConfig(vc=25.0), u=40.0, v=2.0)
    >>> frame.shape
    (192, 256)
    """
    sensor = sensor or SensorConfig()
    motion = motion or MotionState()
    if motion_kw:
        motion = replace(motion, **motion_kw)
    texture = np.asarray(texture, dtype=float)
    if texture.ndim != 2 or texture.size == 0:
        raise ValueError(f"texture must be a non-empty 2-D grey image, got shape {texture.shape}")
    H, W = sensor.shape
    zoom = 1.0 if sensor.texture_px_per_m is None else sensor.texture_px_per_m / sensor.scale
    ox, oy = motion.origin
    if motion.yaw_rate == 0.0:
        _, px, py = psf_path(sensor, motion)
        kernel, kx0, ky0 = psf_kernel(px, py)
        kh, kw = kernel.shape
        # I(x, y) = sum_k K[k] G(x - kx0 - i, y - ky0 - j): ground from x - (kx0 + kw - 1) on
        patch = _ground_patch(texture, ox - (kx0 + kw - 1), oy - (ky0 + kh - 1), W + kw - 1, H + kh - 1, zoom)
        from scipy.signal import fftconvolve

        img = fftconvolve(patch, kernel, mode="valid")
    elif exact_yaw:
        img = _render_with_yaw(texture, sensor, motion, zoom)
    else:
        img = _render_with_yaw_split(texture, sensor, motion, zoom)
    return _finish(img, sensor, rng)


def _render_with_yaw(texture, sensor, motion, zoom):
    import cv2

    H, W = sensor.shape
    T = sensor.exposure
    radius = math.hypot(H / 2, W / 2)
    # steps: translation plus rotation of the frame's corners
    _, px, py = psf_path(sensor, motion)
    # a corner moves by the translation step plus the rotation step: bound their sum
    n = int(math.ceil(px.size * 1.0 + abs(motion.yaw_rate) * T * radius / sensor.max_step_px)) + 1
    t, px, py = psf_path(sensor, motion, n=n)
    margin = int(math.ceil(max(np.abs(px).max(), np.abs(py).max()) + abs(motion.yaw_rate) * T * radius)) + 4
    ox, oy = motion.origin
    patch = _ground_patch(texture, ox - margin, oy - margin, W + 2 * margin + 1, H + 2 * margin + 1, zoom).astype(np.float32)
    cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
    gx, gy = np.meshgrid(np.arange(W, dtype=np.float64) - cx, np.arange(H, dtype=np.float64) - cy)
    acc = np.zeros((H, W), dtype=np.float64)
    for ti, dx, dy in zip(t, px, py):
        psi = motion.yaw_rate * ti
        c, s = math.cos(psi), math.sin(psi)
        # the pattern rotated by psi about the centre, then displaced by (dx, dy):
        # ground coordinate seen at image point q is R(-psi) (q - c - d) + c
        qx, qy = gx - dx, gy - dy
        mx = (c * qx + s * qy + cx + margin).astype(np.float32)
        my = (-s * qx + c * qy + cy + margin).astype(np.float32)
        acc += cv2.remap(patch, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return acc / t.size


def _render_with_yaw_split(texture, sensor, motion, zoom):
    """Yaw by sub-intervals: in each, the ground at the mid-interval rotation, blurred by that stretch of path.

    The exact frame is ``I(q) = mean_t G(R(-psi(t))(q - c - d(t)) + c)``: the
    ground moves in the image with the steady field ``V(q) = d' - w J d +
    w J (q - c)``. Within sub-interval k the rotation is held at its middle
    value psi_k and the ground is translated by a path e_k(t) that follows
    the field at the image centre, ``e_k' = d' - w J d`` with ``e_k = d`` at
    the middle: a rotated copy of the ground convolved with that PSF (the
    fast path's splat and FFT). What is left out is the field's rotation
    about the centre, ``w J (q - c)``, zero on average over the frame, which
    moves a corner by half the interval's turn times its distance; and a
    drift of the centre, ``w |V| tau^2 / 2`` at tau from the middle. Both stay
    within ``max_step_px``. (Translating by d itself, the travel of the
    point at the centre at t = 0, would move every trail with that point's
    bend, w u t along y: a uniform lateral acceleration that leans the V.)
    """
    import cv2
    from scipy.signal import fftconvolve

    H, W = sensor.shape
    T = sensor.exposure
    radius = math.hypot(H / 2, W / 2)
    t, px, py = psf_path(sensor, motion)
    w = motion.yaw_rate
    dt = T / t.size
    # the held rotation: half the interval's turn times the corner's distance; the centre's drift w |V| tau^2 / 2
    speed = float(np.hypot(np.diff(px), np.diff(py)).max()) / dt if t.size > 1 else 0.0
    k_sub = max(1, int(math.ceil(abs(w) * T * radius / (2 * sensor.max_step_px))),
                int(math.ceil(T / 2 * math.sqrt(abs(w) * speed / sensor.max_step_px))))
    edges = np.linspace(0.0, T, k_sub + 1)
    ox, oy = motion.origin
    cx, cy = (W - 1) / 2.0, (H - 1) / 2.0
    acc = np.zeros((H, W), dtype=np.float64)
    for k in range(k_sub):
        sel = (t >= edges[k]) & (t < edges[k + 1]) if k < k_sub - 1 else (t >= edges[k])
        if not np.any(sel):
            continue
        t_mid = 0.5 * (edges[k] + edges[k + 1])
        psi = w * t_mid
        # e_k = d - w J int_{t_mid}^t d ds, J (x, y) = (-y, x)
        sx, sy = np.cumsum(px[sel]) * dt, np.cumsum(py[sel]) * dt
        sx -= np.interp(t_mid, t[sel], sx)
        sy -= np.interp(t_mid, t[sel], sy)
        kernel, kx0, ky0 = psf_kernel(px[sel] + w * sy, py[sel] - w * sx)
        kh, kw = kernel.shape
        c, s = math.cos(psi), math.sin(psi)
        # the rotated ground H_k on the image grid from x0 = -(kx0 + kw - 1), y0 = -(ky0 + kh - 1)
        x0, y0 = -(kx0 + kw - 1), -(ky0 + kh - 1)
        gw, gh = W + kw - 1, H + kh - 1
        margin = int(math.ceil(abs(psi) * radius + max(kw, kh))) + 4
        ground = _ground_patch(texture, ox + x0 - margin, oy + y0 - margin, gw + 2 * margin + 1, gh + 2 * margin + 1,
                               zoom).astype(np.float32)
        X, Y = np.meshgrid(np.arange(gw, dtype=np.float64) + x0 - cx, np.arange(gh, dtype=np.float64) + y0 - cy)
        mx = (c * X + s * Y + cx - x0 + margin).astype(np.float32)
        my = (-s * X + c * Y + cy - y0 + margin).astype(np.float32)
        rotated = cv2.remap(ground, mx, my, interpolation=cv2.INTER_LANCZOS4, borderMode=cv2.BORDER_REFLECT)
        acc += fftconvolve(rotated, kernel, mode="valid") * (np.count_nonzero(sel) / t.size)
    return acc


def _finish(img, sensor, rng):
    if sensor.noise_sigma > 0:
        if rng is None:
            raise ValueError("noise_sigma > 0 needs rng (a seed or numpy Generator) so the frame is reproducible")
        rng = np.random.default_rng(rng)
        img = img + rng.normal(0.0, sensor.noise_sigma, img.shape)
    if sensor.bit_depth is None:
        return img
    if sensor.bit_depth == 8:
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return np.clip(np.rint(img * 257.0), 0, 65535).astype(np.uint16)
