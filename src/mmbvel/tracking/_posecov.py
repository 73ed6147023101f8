"""The dead-reckoned pose's uncertainty: its covariance grown from the velocity's, the gyro's and the sensor's.

The pose (x, y, psi) integrates the body velocity turned by the heading
(eq. 4) and the gyro's yaw rate (eq. 2). Its error is carried as a linear
error state ``e = [dx, dy, dpsi, db, ds, dtheta]``:

- ``db``: the gyro's remaining bias (rad/s), which turns the heading
  steadily: ``dpsi' = db + n_r``;
- ``ds``: a scale error of the speed (vc's, the estimator's bias on the
  sensor), the same for u and v;
- ``dtheta``: the mount's rotation error, which turns the velocity in the
  body frame;
- the frames' own errors, white from frame to frame (each frame is
  estimated afresh), and the yaw rate's noise.

With the world velocity ``w = R(psi) (u, v)`` and ``J (u, v) = (-v, u)``,
``d[dx, dy]/dt = (dpsi + dtheta) R(psi) J (u, v) + ds R(psi) (u, v) + R(psi) n_v``:
:meth:`PoseCovariance.step` propagates ``P`` with the transition
``I + A dt + A^2 dt^2 / 2`` of that linear system over each step. A frame
without a measured velocity (the filter's prediction, held through a gap)
carries the filter's velocity error unchanged over the gap, so its part of
the position's variance grows as the gap's length squared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kinematics import body_to_world, body_to_world_covariance

__all__ = ["GYRO_BIAS_DRIFT", "MODEL_SCALE_SIGMA", "PoseNoise", "PoseCovariance"]

#: a MEMS gyro's in-run bias drift (rad/s, about 6 deg/h), left after a stationary start measured its bias
GYRO_BIAS_DRIFT = 3e-5
#: the estimator's own scale error on a sensor that matches its model, added to a calibrated vc's
MODEL_SCALE_SIGMA = 0.001


@dataclass(frozen=True)
class PoseNoise:
    """What the pose's covariance is grown from, besides the frames' own sigmas.

    Attributes
    ----------
    gyro_noise : float
        One gyro sample's noise, rad/s. Default 0.0012 (a MEMS gyro).
    gyro_rate : float
        The gyro's sample rate, Hz. Default 100. The heading's variance
        grows by ``gyro_noise^2 / gyro_rate`` a second (angle random walk).
    gyro_bias_sigma : float
        The sigma of the gyro's bias that is left in the yaw rate, rad/s.
        Default 0.002 (a MEMS gyro's turn-on bias); a stationary start that
        measured the bias leaves much less (``track --stationary-start``:
        the noise over the samples it averaged, plus 1e-4 of drift).
    scale_sigma : float
        The speed's scale error, a fraction. Default 0.003 (the estimator's
        bias on a sensor that matches its model, and a calibrated vc's).
    mount_sigma_deg : float
        The mount's rotation error, degrees. Default 0.1 (a calibrated
        mount; an uncalibrated one is off by as much as it was fitted).
    """

    gyro_noise: float = 0.0012
    gyro_rate: float = 100.0
    gyro_bias_sigma: float = 0.002
    scale_sigma: float = 0.003
    mount_sigma_deg: float = 0.1

    @classmethod
    def measured(cls, t_gyro=None, yaw_rate=None, *, start: float = 0.0, stationary: float = 0.0,
                 vc_scale_sigma: float | None = None, mount_sigma_deg: float | None = None) -> "PoseNoise":
        """The noise a run's own logs tell: the gyro's rate, and over a stationary start its noise and bias.

        Parameters
        ----------
        t_gyro, yaw_rate : array_like, optional
            The gyro log (s, rad/s) on the frames' clock; without one the
            defaults stand.
        start, stationary : float
            The first frame's time and the seconds the vehicle stands still
            from it: the samples then give the gyro's noise (their scatter)
            and its bias's sigma (that noise over the root of their count,
            with :data:`GYRO_BIAS_DRIFT` added); at least 10 samples.
        vc_scale_sigma : float, optional
            A calibrated vc's relative sigma: the scale sigma is it with the
            estimator's own :data:`MODEL_SCALE_SIGMA`.
        mount_sigma_deg : float, optional
            A calibrated mount rotation's sigma, degrees.

        Examples
        --------
        >>> import numpy as np
        >>> t = np.arange(0.0, 20.0, 0.01)
        >>> rate = 0.002 + np.random.default_rng(0).normal(0.0, 0.001, t.size)
        >>> n = PoseNoise.measured(t, rate, stationary=10.0, vc_scale_sigma=0.001)
        >>> round(n.gyro_rate), round(n.gyro_noise, 4), round(n.gyro_bias_sigma, 6), round(n.scale_sigma, 5)
        (100, 0.001, 4.3e-05, 0.00141)
        """
        kw = {}
        if t_gyro is not None and yaw_rate is not None and len(t_gyro) >= 2:
            t = np.asarray(t_gyro, dtype=float)
            r = np.asarray(yaw_rate, dtype=float)
            kw["gyro_rate"] = float(1.0 / np.median(np.diff(t)))
            still = (t >= start) & (t <= start + stationary)
            if stationary > 0 and still.sum() >= 10:
                noise = float(np.std(r[still]))
                kw["gyro_noise"] = noise
                kw["gyro_bias_sigma"] = float(math.hypot(noise / math.sqrt(still.sum()), GYRO_BIAS_DRIFT))
        if vc_scale_sigma is not None:
            kw["scale_sigma"] = float(math.hypot(vc_scale_sigma, MODEL_SCALE_SIGMA))
        if mount_sigma_deg is not None:
            kw["mount_sigma_deg"] = float(mount_sigma_deg)
        return cls(**kw)

    def __post_init__(self):
        for name in ("gyro_noise", "gyro_bias_sigma", "scale_sigma", "mount_sigma_deg"):
            x = getattr(self, name)
            if not (x >= 0 and math.isfinite(x)):
                raise ValueError(f"PoseNoise.{name} must be a finite number >= 0, got {x!r}")
        if not (self.gyro_rate > 0 and math.isfinite(self.gyro_rate)):
            raise ValueError(f"PoseNoise.gyro_rate must be positive, got {self.gyro_rate!r}")


class PoseCovariance:
    """The covariance of the dead-reckoned pose, a step at a time (see the module notes).

    Parameters
    ----------
    noise : PoseNoise, optional

    Attributes
    ----------
    P : ndarray, shape (6, 6)
        The error state's covariance (x, y in m; psi rad; bias rad/s; scale;
        mount rad); zero for the pose at the start (it is the reference).

    Examples
    --------
    >>> pc = PoseCovariance(PoseNoise(gyro_bias_sigma=0.0, mount_sigma_deg=0.0, gyro_noise=0.0))
    >>> for k in range(100):
    ...     pc.step(0.1, 0.0, 10.0, 0.0, (0.0, 0.0, 0.0))
    >>> round(pc.sigmas[0], 6)  # 100 m travelled, a 0.3 % scale sigma: 0.3 m along the track
    0.3
    """

    def __init__(self, noise: PoseNoise | None = None):
        self.noise = noise if noise is not None else PoseNoise()
        n = self.noise
        self.P = np.zeros((6, 6))
        self.P[3, 3] = n.gyro_bias_sigma**2
        self.P[4, 4] = n.scale_sigma**2
        self.P[5, 5] = math.radians(n.mount_sigma_deg) ** 2
        self._rate_var = n.gyro_noise**2 / n.gyro_rate  # rad^2/s of heading
        self._gap = 0  # frames since the velocity was last measured

    def step(self, dt: float, heading: float, u: float, v: float, velocity_cov, *, measured: bool = True,
             yaw_rate_sigma: float | None = None) -> None:
        """Grow the covariance over a step of ``dt`` seconds.

        Parameters
        ----------
        dt : float
            The step, s (0: nothing changes).
        heading : float
            The heading over the step, rad.
        u, v : float
            The body velocity integrated over the step, m/s.
        velocity_cov : (float, float, float)
            Its error's variances and covariance ``(var_u, var_v, cov_uv)``,
            m^2/s^2: a measured frame's own (white from frame to frame), or
            the filter's when ``measured`` is False.
        measured : bool
            Whether the step's velocity was measured by its frame; else its
            error is the same as the steps' before it since the last
            measurement (a gap), and its part grows as the gap squared.
        yaw_rate_sigma : float, optional
            The yaw rate's uncertainty over the step, rad/s, when a gyro gap
            was bridged (:func:`~mmbvel.tracking.bridged_yaw_rate_sigma`).
        """
        if not dt > 0:
            return
        wx, wy = body_to_world(u, v, heading)  # R(psi) (u, v)
        jx, jy = -wy, wx  # R(psi) J (u, v)
        A = np.zeros((6, 6))
        A[0, 2] = A[0, 5] = jx
        A[1, 2] = A[1, 5] = jy
        A[0, 4], A[1, 4] = wx, wy
        A[2, 3] = 1.0
        F = np.eye(6) + A * dt + (A @ A) * (0.5 * dt * dt)
        P = F @ self.P @ F.T
        sxx, syy, sxy = body_to_world_covariance(*velocity_cov, heading)  # the velocity's error in the world frame
        self._gap = 0 if measured else self._gap + 1
        k = 2 * self._gap - 1 if self._gap else 1  # gap^2 - (gap - 1)^2: a held error grows as the gap squared
        d2 = dt * dt * k
        P[0, 0] += sxx * d2
        P[1, 1] += syy * d2
        P[0, 1] += sxy * d2
        P[1, 0] += sxy * d2
        rate_var = self._rate_var * dt
        if yaw_rate_sigma is not None:
            rate_var += (float(yaw_rate_sigma) * dt) ** 2
        P[2, 2] += rate_var
        self.P = P

    @property
    def sigmas(self) -> tuple[float, float, float]:
        """``(sigma_x, sigma_y, sigma_heading)``: m, m, rad."""
        P = self.P
        return math.sqrt(max(P[0, 0], 0.0)), math.sqrt(max(P[1, 1], 0.0)), math.sqrt(max(P[2, 2], 0.0))

    @property
    def cov_xy(self) -> float:
        """The covariance of x and y, m^2."""
        return float(self.P[0, 1])
