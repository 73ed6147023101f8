"""The tracker: estimator, mount, velocity filter and dead reckoning, one frame at a time.

Pure: it takes frames and yaw rates and returns rows; reading frames and
writing files is the caller's (``mmbvel track``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import physics
from ..units import mps_per_unit
from ._deadreckon import DeadReckoner, Mount
from ._faults import FrameInspection, OcclusionCheck, RepeatedFrameCheck, inspect_frame
from ._kalman import VelocityFilter
from ._posecov import PoseCovariance, PoseNoise
from ._standstill import StandstillDetector

__all__ = ["Estimated", "ExposureCorrector", "TrackRow", "Tracker"]

_ACCEL_WINDOW = 0.3  # s of the frames' own (u, v) that give du/dt and dv/dt for the speed-change correction
_ACCEL_MIN_FRAMES = 4
_ACCEL_MIN_U = 0.05  # x vc: slower, v is measured too poorly for the correction to matter
_ACCEL_MAX = 15.0  # m/s^2 (1.5 g): a steeper du/dt is a wrong frame, not the vehicle


@dataclass(frozen=True)
class TrackRow:
    """One frame's output of :class:`Tracker`.

    Attributes
    ----------
    t : float
        Frame time, seconds.
    u, v : float or None
        Forward and leftward velocity of the vehicle's CG (after the mount
        transform) in the unit of vc: filtered, or the raw estimate without
        a filter. None when ``valid`` is False.
    sigma_u, sigma_v : float or None
        Their one-sigma uncertainties (the filter's, or the estimator's
        rotated into the body frame).
    valid : bool
        False for an unreadable frame, a frame without usable modulated blur,
        or a measurement the filter's innovation gate rejected.
    reason : str or None
        Why the row is not valid.
    x, y, heading : float
        Dead-reckoned pose (m, m, rad, counter-clockwise from the start's
        forward direction), carried through invalid frames by the filter's
        prediction.
    yaw_rate : float
        Yaw rate used for this frame, rad/s: the one given less the gyro's bias learnt at standstills
        (:attr:`Tracker.gyro_bias`); at a standstill the heading is held whatever it is.
    raw_u, raw_v : float or None
        The frame's own estimate after the mount transform, when it had
        one (also on rows the gate rejected).
    status : str
        ``"unreadable"``, ``"repeated"`` (the same frame as the one before:
        a stuck camera), ``"invalid"`` (no estimate), ``"rejected"`` (gated),
        ``"initialised"``, ``"updated"``, ``"reset"`` (filter states) or
        ``"raw"`` (valid, no filter).
    nis : float or None
        Normalised innovation squared of the measurement, when gated.
    quality : float or None
        The frame's estimate's quality, 0-1 (None: no estimate).
    cov_uv : float or None
        The covariance of u and v (the filter's, or the mount's rotation of
        the estimator's sigmas), in the unit of vc squared; None when not
        valid.
    distance : float
        Distance dead-reckoned from the start to this frame, m.
    sigma_x, sigma_y, cov_xy, sigma_heading : float or None
        The pose's uncertainty (:class:`~mmbvel.tracking.PoseCovariance`):
        m, m, m^2, rad.
    """

    t: float
    u: float | None
    v: float | None
    sigma_u: float | None
    sigma_v: float | None
    valid: bool
    reason: str | None
    x: float
    y: float
    heading: float
    yaw_rate: float = 0.0
    raw_u: float | None = None
    raw_v: float | None = None
    status: str = ""
    nis: float | None = None
    quality: float | None = None
    distance: float = 0.0
    cov_uv: float | None = None
    sigma_x: float | None = None
    sigma_y: float | None = None
    cov_xy: float | None = None
    sigma_heading: float | None = None


class Estimated(NamedTuple):
    """A frame checked and estimated ahead of :meth:`Tracker.process`, by a caller that runs its estimator elsewhere.

    Attributes
    ----------
    checked : tuple of str or None
        :meth:`Tracker.check`'s verdict, ``(status, reason)`` of a frame
        that is not estimated; None for a frame that was.
    result : EstimateResult or None
        The estimator's result (None when not estimated, or it failed).
    failure : str or None
        ``"Type: message"`` of the exception the estimator raised.
    """

    checked: tuple[str, str] | None = None
    result: object = None
    failure: str | None = None


class ExposureCorrector:
    """Corrects a stream's per-frame estimates for the change of speed during each exposure.

    The image model holds the motion still for the exposure; a vehicle does
    not. While u changes at a, v leans by ``vc a T / (4 u)``
    (:func:`mmbvel.physics.velocity_while_speeding_up`); while v changes, u
    and v read too large by ``1 / (1 - (dv/dt) T / (4 vc))``
    (:func:`mmbvel.physics.velocity_while_v_changes`). du/dt and dv/dt are
    the Theil-Sen slopes of the last 0.3 s of the stream's own estimates (a
    wrong frame in the window does not make an acceleration; at most 1.5 g).
    A steady turn needs no correction (the frame reads the velocity at the
    centre of its swept view; see :func:`mmbvel.physics.velocity_while_v_changes`).
    For a stroke whose up-stroke is the exposure's first half (the triangle,
    or a cam locked to the exposure).

    Parameters
    ----------
    vc : float
        Modulation speed, in ``speed_unit``.
    exposure : float
        Exposure time T, s.
    speed_unit : str
        Unit of vc and of the estimates.

    Examples
    --------
    >>> c = ExposureCorrector(25.0, 0.0115, speed_unit="km/h")
    >>> rows = [c.correct(k / 30, 20.0 + 36.0 * k / 30, 0.0) for k in range(10)]  # 10 m/s^2
    >>> round(rows[-1][1], 3)  # v, km/h: the lean of the speed change taken out
    -0.084
    """

    def __init__(self, vc: float, exposure: float, *, speed_unit: str = "km/h"):
        if not (math.isfinite(exposure) and exposure > 0):
            raise ValueError(f"exposure must be a positive number of seconds, got {exposure!r}")
        self.vc = float(vc)
        self.exposure = float(exposure)
        self._a_max = _ACCEL_MAX / mps_per_unit(speed_unit)
        self._recent = []  # (t, u, v) of the last _ACCEL_WINDOW s of estimates

    @staticmethod
    def applies_to(stroke) -> bool:
        """Whether the correction holds for an Estimator's ``stroke``: not for ``"cam"``, an unlocked stroke,
        whose up-stroke is not the exposure's first half."""
        return stroke != "cam"

    def correct(self, t: float, u: float, v: float) -> tuple[float, float]:
        """The image velocity (u, v) of the frame at time t, corrected for the speed change during its exposure."""
        vc, T = self.vc, self.exposure
        t = float(t)
        recent = [r for r in self._recent if t - r[0] <= _ACCEL_WINDOW and r[0] < t]
        recent.append((t, float(u), float(v)))
        self._recent = recent
        du = dv = 0.0
        if len(recent) >= _ACCEL_MIN_FRAMES and recent[-1][0] - recent[0][0] >= 0.5 * _ACCEL_WINDOW:
            du, dv = (min(max(slope, -self._a_max), self._a_max) for slope in _theil_sen_slopes(recent))
        if u >= _ACCEL_MIN_U * vc and du != 0.0:
            u, v = physics.velocity_while_speeding_up(u, v, du, T, vc)
        if dv != 0.0:
            u, v = physics.velocity_while_v_changes(u, v, dv, T, vc)
        return float(u), float(v)


def _theil_sen_slopes(samples) -> tuple[float, float]:
    """The medians of the slopes of u and of v over all pairs i < j of ``(t, u, v)`` samples (NaN if one is NaN).

    In Python floats: a window holds about ten frames, whose 45 pairs
    numpy's fixed costs would make five times dearer; the same operations
    in the same precision give the same numbers as ``np.median``.
    """
    n = len(samples)
    su, sv = [], []
    for i in range(n - 1):
        ti, ui, vi = samples[i]
        for j in range(i + 1, n):
            tj, uj, vj = samples[j]
            dt = tj - ti
            su.append((uj - ui) / dt)
            sv.append((vj - vi) / dt)
    return _median(su), _median(sv)


def _median(values: list) -> float:
    """``np.median`` of a list of floats: the middle one, or the mean of the middle two (NaN if one is NaN)."""
    if any(x != x for x in values):
        return math.nan
    values.sort()
    m = len(values)
    return values[m // 2] if m % 2 else (values[m // 2 - 1] + values[m // 2]) / 2


#: a yaw rate given at a standstill beyond this (rad/s) is not taken for the gyro's bias: the vehicle may be
#: creeping round a corner (a MEMS gyro's bias is a few thousandths)
STILL_YAW_MAX = 0.02


class Tracker:
    """Velocity and dead-reckoned path from a stream of modulated-motion-blur frames.

    Parameters
    ----------
    estimator : mmbvel.Estimator
        One estimator for the whole stream, so the constrained methods carry
        the previous frame's estimate (paper eqs. 26-34); its ``speed_unit``
        is the unit of everything here, its ``frame_interval`` should be the
        stream's.
    mount : Mount, optional
        Camera mount; the default mount in the estimator's speed unit.
    velocity_filter : VelocityFilter, "auto" or None
        ``"auto"`` (default) builds a :class:`VelocityFilter` with its
        defaults in the estimator's unit; None writes the raw per-frame
        estimates (and dead-reckons on them, holding the last valid one
        through invalid frames).
    reset_after : float, optional
        Seconds without a valid row after which the estimator forgets its
        previous estimate (its boundary constraints would centre on a stale
        speed); the filter's ``reset_after`` by default, else 1 s.
    exposure : float, optional
        The camera's exposure time T (s). With it, each frame is corrected for
        the change of speed during its exposure (:class:`ExposureCorrector`:
        while u changes at a, v leans by ``vc a T / (4 u)``; while v changes,
        u and v read high by ``(dv/dt) T / (4 vc)``), with du/dt and dv/dt
        fitted to the last 0.3 s of the frames' own (u, v). Only for a stroke
        whose up-stroke is the exposure's first half (the triangle, or a cam
        locked to the exposure); ignored for ``stroke="cam"``.
    pose_noise : PoseNoise, optional
        What the pose's covariance grows from besides the frames' sigmas
        (the gyro's noise and remaining bias, the speed's scale error, the
        mount's): :class:`~mmbvel.tracking.PoseNoise`'s defaults.
    fault_checks : bool
        Check each frame before estimating it (default True): a frame
        identical to the one before, or within the sensor's noise
        (:class:`~mmbvel.tracking.RepeatedFrameCheck`: a camera stuck on its
        last buffer), is not valid with the reason ``"repeated frame"`` and
        never reaches the filter; a frame with a sharp outline across both
        axes (:class:`~mmbvel.tracking.OcclusionCheck`: a lens partly
        covered) is not valid.
    standstill : bool
        Tell a standstill from the frames themselves (default True):
        :class:`~mmbvel.tracking.StandstillDetector` on each frame's own u
        and sigma_u. While it holds, the frame is a zero-velocity update as
        in a stationary start (the filter given (0, 0), the row's status
        ``"stationary"``), and the heading is held: a vehicle standing still
        does not turn, and the gyro's bias would turn the path. The yaw
        rates given at the standstills it tells are the gyro's bias, and
        their mean (of those under ``STILL_YAW_MAX`` rad/s) is taken from
        every yaw rate after them (:attr:`gyro_bias`; a stationary start's
        bias is its caller's to remove, as ``track`` does). Without it a standstill reads as a slow crawl
        (u >= 0 folds the frames' noise onto u) and the path creeps on.

    Examples
    --------
    >>> import mmbvel
    >>> from mmbvel.sim import SensorConfig, MotionState, render_frame, load_texture
    >>> tex = load_texture("polyhaven_asphalt_floor")
    >>> sensor = SensorConfig(vc=6.944, speed_unit="m/s").with_half_stroke(40)
    >>> tracker = Tracker(mmbvel.Estimator(6.944, speed_unit="m/s"))
    >>> for k in range(3):
    ...     frame = render_frame(tex, sensor, MotionState(u=10.0, origin=(-k * 10.0 * 1000 / 30, 0.0)))
    ...     row = tracker.process(k / 30, frame)
    >>> row.valid, round(row.u), round(row.x, 1)
    (True, 10, 0.7)
    """

    def __init__(self, estimator, *, mount: Mount | None = None, velocity_filter="auto", reset_after: float | None = None,
                 exposure: float | None = None, fault_checks: bool = True, pose_noise: PoseNoise | None = None,
                 standstill: bool = True):
        unit = estimator.speed_unit
        self.estimator = estimator
        self.mount = mount if mount is not None else Mount(speed_unit=unit)
        if self.mount.speed_unit != unit:
            raise ValueError(f"the mount's speed_unit {self.mount.speed_unit!r} differs from the estimator's {unit!r}")
        if isinstance(velocity_filter, str):
            if velocity_filter != "auto":
                raise ValueError(f"velocity_filter must be 'auto', a VelocityFilter or None, not {velocity_filter!r}")
            velocity_filter = VelocityFilter(speed_unit=unit)
        if velocity_filter is not None and velocity_filter.speed_unit != unit:
            raise ValueError(f"the filter's speed_unit {velocity_filter.speed_unit!r} differs from the estimator's {unit!r}")
        self.filter = velocity_filter
        if reset_after is None:
            reset_after = velocity_filter.reset_after if velocity_filter is not None else 1.0
        self.reset_after = float(reset_after)
        self.dead_reckoner = DeadReckoner(speed_unit=unit)
        self.pose_covariance = PoseCovariance(pose_noise)
        self._mps = mps_per_unit(unit)
        self._held_cov = (0.0, 0.0, 0.0)  # the last measured velocity's covariance (m^2/s^2), held without a filter
        self._during = None
        if exposure is not None:
            during = ExposureCorrector(estimator.vc, exposure, speed_unit=unit)
            if ExposureCorrector.applies_to(getattr(estimator, "stroke", "triangle")):
                self._during = during
        self.exposure = None if self._during is None else self._during.exposure
        # a zero sigma from a degenerate fit would make the filter trust one frame forever
        self._sigma_floor = 1e-3 * estimator.vc
        self._sigma_unknown = 2.0 * estimator.vc  # the estimator's own "unknown" for sigma_v
        self.standstill = StandstillDetector(estimator.vc) if standstill else None
        self._still_yaw = [0.0, 0]  # the sum and count of the yaw rates given at standstills
        self._last_valid_t = None
        self._estimator_stale = False
        self._raw_held = None
        self._quality = None
        self._repeated = RepeatedFrameCheck() if fault_checks else None
        self._occluded = OcclusionCheck() if fault_checks else None

    def inspect(self, frame) -> FrameInspection | None:
        """The fault checks of ``frame`` that need no other frame, for :meth:`process`'s ``inspection``.

        Its noise sigma and the occlusion check: they touch every pixel,
        hold no state, and run in OpenCV without the GIL, so a thread that
        decodes frames ahead can make them too (:func:`inspect_ahead`).
        None without fault checks or for a frame that is not 2-D.

        Examples
        --------
        >>> import numpy as np, mmbvel
        >>> frame = (100 + np.random.default_rng(0).normal(0, 2.0, (64, 64))).astype(np.uint8)
        >>> found = Tracker(mmbvel.Estimator(25.0)).inspect(frame)
        >>> round(found.sigma), found.occlusion
        (2, None)
        """
        if self._occluded is None or frame is None or np.ndim(frame) != 2:
            return None
        return inspect_frame(frame, self._occluded)

    def check(self, frame, inspection: FrameInspection | None = None) -> tuple[str, str] | None:
        """The checks of a frame before it is estimated, in stream order: ``(status, reason)`` of one that is not.

        A frame the same as the one before (``"repeated"``) or a lens partly
        covered (``"invalid"``); None for a frame to estimate (and for every
        frame without fault checks). It remembers the frame for the next
        call's repeat check: :meth:`process` calls it, unless given the
        frame :class:`Estimated` by a caller that called it.
        """
        if self._repeated is None or np.ndim(frame) != 2:
            return None
        if inspection is None:
            inspection = self.inspect(frame)
        if self._repeated(frame, sigma=inspection.sigma, sample=inspection.sample):
            return "repeated", "repeated frame"
        if inspection.occlusion:
            return "invalid", inspection.occlusion
        return None

    def reset_due(self, t: float) -> bool:
        """Whether :meth:`process` at time t resets the estimator first: no valid row for over ``reset_after`` s."""
        return (self._last_valid_t is not None and not self._estimator_stale
                and float(t) - self._last_valid_t > self.reset_after)

    def reset_certainly_not_due(self, t: float, pending) -> bool:
        """Whether :meth:`reset_due` at t will be False whatever the rows of the frames still ``pending`` turn out.

        For a caller that estimates frames ahead of :meth:`process`.

        Parameters
        ----------
        t : float
            The next frame's time, s.
        pending : sequence of (float, bool)
            The time of each frame handed out but not yet processed, in
            order, and whether its estimator was reset before it.
        """
        t = float(t)
        if not pending:
            return not self.reset_due(t)
        if t - pending[0][0] > self.reset_after:  # a valid row among them may still leave t too far
            return False
        # with none of them valid, the state stays this one (or stale, after a reset among them)
        return (self._last_valid_t is None or self._estimator_stale or t - self._last_valid_t <= self.reset_after
                or any(reset for _, reset in pending))

    def process(self, t: float, frame=None, yaw_rate: float = 0.0, *, error: str | None = None,
                stationary: bool = False, inspection: FrameInspection | None = None,
                yaw_rate_sigma: float | None = None, estimated: Estimated | None = None) -> TrackRow:
        """Track one frame.

        Parameters
        ----------
        t : float
            Frame time in seconds, increasing from call to call.
        frame : array_like or None
            The frame; None when it could not be read.
        yaw_rate : float
            Yaw rate at t (rad/s, counter-clockwise positive), for the
            lever-arm term and the heading; 0 without a gyro.
        error : str, optional
            Why the frame is None (reported as the row's reason).
        stationary : bool
            The vehicle is known to stand still (a zero-velocity update):
            the frame is still estimated for the record (raw_u, raw_v), but
            the filter is given (0, 0) with a tight noise instead (without a
            filter the row reads (0, 0)), and the heading is held, as a
            stationary start lets an IMU do.
        inspection : FrameInspection, optional
            The frame's :meth:`inspect`, made ahead; made here without it.
        yaw_rate_sigma : float, optional
            The yaw rate's uncertainty (rad/s) where a gyro gap was bridged,
            for the pose's covariance.
        estimated : Estimated, optional
            The frame checked (:meth:`check`) and estimated ahead by a caller
            that runs the estimator elsewhere (:func:`track_frames` with an
            :class:`EstimatorProcess`). The caller also reset the estimator
            before it where :meth:`reset_due` said; this call then only
            notes the reset.

        Returns
        -------
        TrackRow
        """
        t = float(t)
        given = float(yaw_rate)
        yaw_rate = given - self.gyro_bias
        if self.reset_due(t):
            if estimated is None:
                self.estimator.reset()
            self._estimator_stale = True
            if self.standstill is not None:
                self.standstill.reset()

        z, R, raw_u, raw_v, status, reason = self._measure(t, frame, yaw_rate, error, inspection, estimated)
        if not stationary and self.standstill is not None and z is not None and raw_u is not None:
            stationary = self.standstill.update(raw_u, math.sqrt(max(float(R[0, 0]), 0.0)))
            if stationary and abs(yaw_rate) < STILL_YAW_MAX:
                # (not on a stationary start's frames: their yaw rates come with its bias removed, from all the
                # gyro's samples then, which these few would only add their noise to)
                self._still_yaw[0] += given
                self._still_yaw[1] += 1
        if stationary:
            z = np.zeros(2)
            R = np.eye(2) * self._sigma_floor**2
            status, reason = "stationary", None
        if self.filter is None:
            u, v, su, sv, dr_u, dr_v, status, nis = self._raw_step(z, R, raw_u, raw_v, status, stationary)
            cov_uv = float(R[0, 1]) if u is not None else None
        else:
            u, v, su, sv, dr_u, dr_v, status, reason, nis = self._filter_step(t, z, R, raw_u, raw_v, status, reason)
            if stationary and u is not None:  # a zero-velocity update the filter took: the row says so
                status = "stationary"
            cov_uv = float(self.filter.P[0, 1]) if u is not None else None
        valid = u is not None
        if valid:
            self._last_valid_t = t
            self._estimator_stale = False
        t_before = self.dead_reckoner.t
        # standing still, the vehicle does not turn: the heading held (the gyro's bias would turn it)
        x, y, heading = self.dead_reckoner.step(t, dr_u, dr_v, 0.0 if stationary else yaw_rate)
        sx, sy, cxy, sh = self._pose_step(t - t_before if t_before is not None else 0.0, heading, valid, R,
                                          yaw_rate_sigma)
        return TrackRow(t=t, u=u, v=v, sigma_u=su, sigma_v=sv, valid=valid, reason=None if valid else reason,
                        x=x, y=y, heading=heading, yaw_rate=yaw_rate, raw_u=raw_u, raw_v=raw_v, status=status, nis=nis,
                        quality=self._quality, distance=self.dead_reckoner.distance, cov_uv=cov_uv,
                        sigma_x=sx, sigma_y=sy, cov_xy=cxy, sigma_heading=sh)

    @property
    def gyro_bias(self) -> float:
        """The gyro's bias learnt at the standstills so far (rad/s; 0 before one, or without ``standstill``)."""
        s, n = self._still_yaw
        return s / n if n else 0.0

    def _pose_step(self, dt: float, heading: float, measured: bool, R, yaw_rate_sigma):
        """Grow the pose's covariance over the step the dead reckoning took: its sigmas and the x-y covariance.

        A measured frame's velocity error is its measurement's (white from
        frame to frame); an unmeasured one's is the filter's (or, without a
        filter, the last measurement's), held over the gap.
        """
        pc = self.pose_covariance
        body = self.dead_reckoner.body_velocity
        if body is not None and dt > 0:
            k = self._mps * self._mps
            if measured and R is not None:
                cov = (float(R[0, 0]) * k, float(R[1, 1]) * k, float(R[0, 1]) * k)
                self._held_cov = cov
            elif self.filter is not None and self.filter.initialised:
                P = self.filter.P
                cov = (float(P[0, 0]) * k, float(P[1, 1]) * k, float(P[0, 1]) * k)
            else:
                cov = self._held_cov
            pc.step(dt, heading, body[0], body[1], cov, measured=measured and R is not None,
                    yaw_rate_sigma=yaw_rate_sigma)
        elif dt > 0:  # nothing moves yet; the heading still integrates the gyro
            pc.step(dt, heading, 0.0, 0.0, (0.0, 0.0, 0.0), yaw_rate_sigma=yaw_rate_sigma)
        sx, sy, sh = pc.sigmas
        return sx, sy, pc.cov_xy, sh

    def _measure(self, t: float, frame, yaw_rate: float, error: str | None, inspection=None, estimated=None):
        """Estimate the frame and turn it into a body-frame measurement.

        Parameters
        ----------
        t : float
            Frame time, s.
        frame : array_like or None
            The frame; None when it could not be read.
        yaw_rate : float
            Yaw rate at t, rad/s, for the mount's lever-arm term.
        error : str or None
            Why the frame is None.
        inspection : FrameInspection or None
            The frame's :meth:`inspect`, if made ahead.
        estimated : Estimated or None
            The frame checked and estimated ahead.

        Returns
        -------
        z : ndarray or None
            The measured (u, v) of the CG, after the exposure correction and
            the mount transform; None without a valid estimate.
        R : ndarray or None
            Its 2 x 2 covariance, the sigmas floored (:meth:`_sigma`).
        raw_u, raw_v : float or None
            ``z``'s components, for the row.
        status : str
            ``"unreadable"``, ``"repeated"``, ``"invalid"`` or ``"measured"``.
        reason : str or None
            Why there is no measurement.
        """
        z = R = None
        raw_u = raw_v = None
        self._quality = None
        if frame is None:
            return z, R, raw_u, raw_v, "unreadable", error or "no frame"
        if estimated is None:
            checked, est, failure = self.check(frame, inspection), None, None
            if checked is None:
                try:
                    est = self.estimator.estimate(frame)
                except Exception as exc:  # an estimator bug must not stop the stream
                    failure = f"{type(exc).__name__}: {exc}"
        else:
            checked, est, failure = estimated
        if checked is not None:
            return z, R, raw_u, raw_v, checked[0], checked[1]
        if failure is not None:
            return z, R, raw_u, raw_v, "invalid", f"internal error: {failure}"
        if not est.valid:
            return z, R, raw_u, raw_v, "invalid", est.error or "no estimate"
        self._quality = float(est.quality)
        u_img, v_img = est.u, est.v
        if self._during is not None and ExposureCorrector.applies_to(getattr(self.estimator, "stroke", "triangle")):
            # (a stream that finds its cam not locked to the exposure stops correcting from then on)
            u_img, v_img = self._during.correct(t, u_img, v_img)
        raw_u, raw_v = self.mount.apply(u_img, v_img, yaw_rate)
        z = np.array([raw_u, raw_v])
        R = self.mount.covariance(self._sigma(est.sigma_u), self._sigma(est.sigma_v))
        return z, R, raw_u, raw_v, "measured", None

    def _raw_step(self, z, R, raw_u, raw_v, status: str, stationary: bool = False):
        """Without a filter: the row's velocity is the measurement, and the last one is held for dead reckoning;
        standing still (``stationary``), zero.

        Returns
        -------
        tuple
            ``(u, v, sigma_u, sigma_v, dr_u, dr_v, status, nis)``: the row's
            velocity and sigmas (None without a measurement), the velocity to
            dead-reckon on, the status (``"raw"`` with a measurement) and
            ``nis`` (None: nothing is gated).
        """
        u = v = su = sv = None
        if z is not None:
            status = "stationary" if stationary else "raw"
            u, v = (0.0, 0.0) if stationary else (raw_u, raw_v)
            su, sv = math.sqrt(R[0, 0]), math.sqrt(R[1, 1])
            self._raw_held = (u, v)
        dr_u, dr_v = self._raw_held if self._raw_held is not None else (None, None)
        return u, v, su, sv, dr_u, dr_v, status, None

    def _filter_step(self, t: float, z, R, raw_u, raw_v, status: str, reason: str | None):
        """One step of the velocity filter: predict to t, and update with the measurement when there is one.

        Returns
        -------
        tuple
            ``(u, v, sigma_u, sigma_v, dr_u, dr_v, status, reason, nis)``:
            the filtered velocity and sigmas when the measurement was
            accepted (None otherwise), the filter's state to dead-reckon on
            (None before it is initialised), the filter's status with a
            measurement, the reason of a rejection, and the measurement's NIS.
        """
        u = v = su = sv = None
        step = self.filter.step(t, z, R)
        if z is not None:
            status = step.status
            if step.accepted:
                u, v = self.filter.velocity
                su, sv = self.filter.sigmas
            else:
                reason = (f"outlier rejected by the filter (NIS {step.nis:.1f} > gate {self.filter.gate:.1f}; "
                          f"estimate u={raw_u:.4g}, v={raw_v:.4g})")
        if self.filter.initialised:
            dr_u, dr_v = self.filter.velocity
        else:
            dr_u = dr_v = None
        return u, v, su, sv, dr_u, dr_v, status, reason, step.nis

    def _sigma(self, s) -> float:
        if s is None or not math.isfinite(s):
            return self._sigma_unknown
        return max(float(s), self._sigma_floor)
