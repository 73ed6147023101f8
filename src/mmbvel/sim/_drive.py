"""Simulated drives: a vehicle's planar motion over a textured ground, as MMB frames plus gyro and wheel-encoder logs.

Everything here is pure computation on arrays (no file is written): the
pose of a drive's motion (:mod:`mmbvel.sim._motion`, the scenarios of
:mod:`mmbvel.sim._scenarios`) by integration (:mod:`mmbvel.kinematics`), the
motion of the camera point during each exposure, the synthetic gyro and
encoder readings (:mod:`mmbvel.sim._sensors`), and a generator of rendered
frames (:class:`DriveSimulator`). The ``mmbvel simulate-drive`` command
writes them to disk.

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

A camera turned on its bracket by ``mount_rotation_deg`` = a
(counter-clockwise seen from above, as :class:`mmbvel.tracking.Mount` takes
it) has its image axes turned by a from the default: image direction d
points along body direction -R(a) d, so pixel q sees
``P_cam + R(psi + a) (-(q - (0, m - m_c))) / scale`` and the frames show
``(u_img, v_img) = R(-a) (u_cam, v_cam)``; the tracker's
``Mount(rotation_deg=a)`` turns them back. The turn's rate is the same in
any axes, so the renderer's yaw rate stays -w.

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

import numpy as np

from ..kinematics import camera_position, camera_velocity, integrate_motion
from ..units import SPEED_UNITS
from ._ground import GROUNDS, VariedGround
from ._motion import DriveMotion
from ._render import MotionState, SensorConfig, render_frame, stroke_centre
from ._sensors import GYRO_BIAS, GYRO_NOISE, encoder_samples, gyro_samples

__all__ = ["DriveFrame", "DriveSimulator", "ground_patch", "integrate_pose"]


# --------------------------------------------------------------------------- pose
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


# --------------------------------------------------------------------------- rendering
def ground_patch(texture, camera_xy, heading, *, scale: float, shape, margin: int, texture_origin=(0.0, 0.0),
                 ground: VariedGround | None = None):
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
    ground : VariedGround, optional
        The ground to sample, in place of ``texture`` tiled (``texture``
        is then not read): the photo laid in shifted cells.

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
    if ground is not None:  # the texture coordinates, not wrapped: the cell a pixel lies in matters
        b0 = c0 + X * scale - a00 * ox - a01 * oy
        b1 = r0 - Y * scale - a10 * ox - a11 * oy
        return ground.patch([[a00, a01, b0], [a10, a11, b1]], (W + 2 * margin, H + 2 * margin))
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
    mount_rotation_deg : float
        The camera turned on its bracket, degrees, counter-clockwise seen
        from above, as :class:`mmbvel.tracking.Mount` takes it: the frames
        show the camera point's velocity in the turned image axes,
        ``R(-a) (u_cam, v_cam)``. 0 (the default mount) has image +x to
        the vehicle's rear and image +y to its right. The truth stays in
        the body frame.
    ground : str
        ``"tiled"`` (the default): the texture tiled over the plane, so the
        ground repeats every texture's width; ``"varied"``: the texture laid
        in cells, each shifted at random and blended at the edges
        (:class:`~mmbvel.sim.VariedGround`), a ground that does not repeat,
        as a road's does not: a drive's frames then see independent
        patches of it.

    Notes
    -----
    Each frame is ``render_frame(patch, sensor, MotionState(u_cam, v_cam,
    yaw_rate=-w, origin=...))`` on an image-aligned ground patch taken at
    the camera pose at the start of the exposure, so the blur of the stroke,
    the travel and the turn is integrated in time by the renderer. The
    renderer's turn is steady, as a vehicle's is: the ground moves past the
    camera point (the centre of the swept view) at (u_cam, v_cam), in the
    image axes (turned by the mount), at every instant of the exposure, and
    elsewhere in the frame by the turn's field on top. A turn too slow to render moves the corners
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
                 integration_step: float | None = None, phase_drift: float = 0.0,
                 mount_rotation_deg: float = 0.0, ground: str = "tiled"):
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
        if not math.isfinite(mount_rotation_deg):
            raise ValueError(f"mount_rotation_deg must be a finite angle in degrees, got {mount_rotation_deg!r}")
        if ground not in GROUNDS:
            raise ValueError(f"unknown ground {ground!r}; choose one of: {', '.join(GROUNDS)}")
        if baseline_exposure is not None and not baseline_exposure > 0:
            raise ValueError(f"baseline exposure must be positive, got {baseline_exposure!r}")
        texture = np.asarray(texture, dtype=float)
        if texture.ndim != 2 or min(texture.shape) < 2:
            raise ValueError(f"texture must be a 2-D grey image, got shape {texture.shape}")
        if duration is not None:
            motion = motion.truncated(duration)
        self.motion = motion
        self.texture = texture.astype(np.float32)
        self.ground = ground
        self._ground = VariedGround(self.texture, seed=seed) if ground == "varied" else None
        self.sensor = sensor
        self.fps = float(fps)
        self.duration = motion.duration
        self.camera_offset = (float(camera_offset[0]), float(camera_offset[1]))
        self.seed = int(seed)
        self.yaw_threshold_px = float(yaw_threshold_px)
        self.baseline_exposure = baseline_exposure
        self.phase_drift = float(phase_drift)
        self.mount_rotation_deg = float(mount_rotation_deg)
        a = math.radians(self.mount_rotation_deg)
        self._mount_cs = (math.cos(a), math.sin(a))  # cos, sin of the mount rotation: exactly (1, 0) at 0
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

    def _to_image(self, u, v):
        """A body-frame (forward, left) vector in the mount's image axes, ``R(-a) (u, v)``."""
        c, s = self._mount_cs
        return c * u + s * v, c * v - s * u

    def _view(self, k, sensor, poses):
        xs, ys, psis = poses
        w = float(self._w[k])
        rendered = self.rotation_px(k, sensor.exposure) > self.yaw_threshold_px and w != 0.0
        # the camera point is the centre of the swept view; the renderer's view at t = 0 (the stroke at 0) lies the
        # stroke's mean displacement from it along image +y, which is body -R(a) (0, 1) (the vehicle's right at a = 0)
        c, s = self._mount_cs
        sc = stroke_centre(sensor) * SPEED_UNITS[sensor.speed_unit]
        xc, yc = self.camera_offset[0] + s * sc, self.camera_offset[1] - c * sc
        heading_start = float(psis[k])
        cam = camera_position(float(xs[k]), float(ys[k]), heading_start, (xc, yc))
        # no rendered turn: the view at the middle of the exposure is the closest translation; the image axes are
        # the body's turned by the mount
        heading = (heading_start if rendered else float(self._pose[2][k])) + math.radians(self.mount_rotation_deg)
        # the renderer's turn is steady: (u, v) is the ground's velocity at the camera point throughout, changing
        # at the exposure's mean rate of change of the camera point's body-frame velocity; both in the image axes
        u, v = self._to_image(float(self._u_cam[k]), float(self._v_cam[k]))
        T = sensor.exposure
        ends = np.array([self.times[k] - T / 2, self.times[k] + T / 2])
        ue, ve = camera_velocity(*self.motion.at(ends), self.camera_offset)
        au, av = self._to_image(float(ue[1] - ue[0]) / T, float(ve[1] - ve[0]) / T)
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
                             margin=view.margin, texture_origin=self.texture_origin, ground=self._ground)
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

    def _mount_description(self) -> str:
        """The mount in words, for ``drive.json``."""
        if self.mount_rotation_deg == 0.0:
            return "image +x = vehicle rear, image +y = vehicle right; (u_img, v_img) = camera point (forward, left) velocity"
        a = self.mount_rotation_deg
        return (f"camera turned {a:g} deg counter-clockwise (seen from above) from image +x = vehicle rear, image +y = "
                f"vehicle right; camera point (forward, left) velocity = R({a:g} deg) (u_img, v_img): track with "
                f"--mount-rotation {a:g}")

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
            "mount_rotation_deg": self.mount_rotation_deg,
            "mount": self._mount_description(),
            "texture_origin_px": list(self.texture_origin),
            "texture_mapping": "texture column = c0 + X*scale, row = r0 - Y*scale (tiled)" if self._ground is None else
                               "texture column = c0 + X*scale, row = r0 - Y*scale, in cells of the texture's size "
                               f"each shifted at random (seed {self.seed}), blended over {self._ground.blend:g} of a "
                               "cell at the edges",
            "ground": self.ground,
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
