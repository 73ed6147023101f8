"""The drive's other sensors: a MEMS yaw-rate gyro and a wheel-speed encoder, as synthetic logs.

Both read the :class:`~mmbvel.sim.DriveMotion` (the CG's truth) with the
errors of real parts: the gyro a constant bias and white noise, the encoder
the wheel's slip (a smooth drift and traction slip) and white noise.
"""

from __future__ import annotations

import math

import numpy as np

from ._motion import GRAVITY, DriveMotion

__all__ = ["GYRO_BIAS", "GYRO_NOISE", "SLIP_RANGE", "gyro_samples", "encoder_slip", "encoder_samples"]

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
