"""A small Kalman filter on the velocity (u, v): pure predict/update functions and a stateful wrapper.

The state is ``x = [u, v]`` with a constant-velocity random walk between
frames, ``x_k = x_{k-1} + w``, ``w ~ N(0, Q)``; each valid frame measures
the state directly, ``z = x + n``, ``n ~ N(0, R)`` with R from the
estimator's own sigmas (paper eqs. 13-20). The process noise comes from the
same vehicle-dynamics reasoning as the paper's boundary constraints (Sec.
III-B, eqs. 28-29): a speed cannot change by much more than a fraction of g
times the frame interval.

Names follow filterpy: x, P, F, Q, H, R, with ``kf_predict`` / ``kf_update``
pure functions and :class:`VelocityFilter` calling them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..units import mps_per_unit

__all__ = ["CHI2_2DOF_999", "FilterStep", "VelocityFilter", "kf_predict", "kf_update"]

#: chi-square quantile for 2 degrees of freedom at 99.9 %: -2 ln(0.001)
CHI2_2DOF_999 = -2.0 * math.log(1e-3)  # 13.8155...

_G = 9.8  # m/s^2, as in the paper's eq. 28


def kf_predict(x, P, Q, F=None):
    """Kalman prediction step.

    Parameters
    ----------
    x : array_like, shape (n,)
        State mean.
    P : array_like, shape (n, n)
        State covariance.
    Q : array_like, shape (n, n)
        Process-noise covariance added over the step.
    F : array_like, shape (n, n), optional
        State transition; the identity (a random walk) when omitted.

    Returns
    -------
    x, P : ndarray
        ``x = F x``, ``P = F P F^T + Q``.

    Examples
    --------
    >>> import numpy as np
    >>> x, P = kf_predict(np.array([10.0, 0.0]), np.eye(2), 0.25 * np.eye(2))
    >>> x.tolist(), np.diag(P).tolist()
    ([10.0, 0.0], [1.25, 1.25])
    """
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    Q = np.asarray(Q, dtype=float)
    if F is None:
        return x.copy(), P + Q
    F = np.asarray(F, dtype=float)
    return F @ x, F @ P @ F.T + Q


def kf_update(x, P, z, R, H=None):
    """Kalman measurement update.

    Parameters
    ----------
    x : array_like, shape (n,)
        Predicted state mean.
    P : array_like, shape (n, n)
        Predicted state covariance.
    z : array_like, shape (m,)
        Measurement.
    R : array_like, shape (m, m)
        Measurement-noise covariance.
    H : array_like, shape (m, n), optional
        Measurement matrix; the identity (the state is measured directly)
        when omitted.

    Returns
    -------
    x : ndarray, shape (n,)
        Updated mean ``x + K y``.
    P : ndarray, shape (n, n)
        Updated covariance, in Joseph form ``(I - K H) P (I - K H)^T + K R K^T``
        so that it stays symmetric and positive definite.
    y : ndarray, shape (m,)
        Innovation ``z - H x``.
    nis : float
        Normalised innovation squared ``y^T S^-1 y`` with ``S = H P H^T + R``;
        chi-square distributed with m degrees of freedom when the model
        holds, hence usable as a gate.

    Examples
    --------
    >>> import numpy as np
    >>> x, P, y, nis = kf_update([10.0, 0.0], np.diag([4.0, 1.0]), [12.0, 1.0], np.diag([4.0, 1.0]))
    >>> x.tolist(), np.diag(P).tolist(), y.tolist(), nis
    ([11.0, 0.5], [2.0, 0.5], [2.0, 1.0], 1.0)
    """
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    z = np.asarray(z, dtype=float)
    R = np.asarray(R, dtype=float)
    if H is None:  # the state measured directly: H = I, and its products are the matrices themselves
        y = z - x
        S = P + R
        K = np.linalg.solve(S, P).T
        I_KH = np.eye(x.size) - K
    else:
        H = np.asarray(H, dtype=float)
        y = z - H @ x
        S = H @ P @ H.T + R
        # K = P H^T S^-1, solved rather than inverted (S is symmetric)
        K = np.linalg.solve(S, H @ P).T
        I_KH = np.eye(x.size) - K @ H
    nis = float(y @ np.linalg.solve(S, y))
    P_new = I_KH @ P @ I_KH.T + K @ R @ K.T
    return x + K @ y, 0.5 * (P_new + P_new.T), y, nis


@dataclass(frozen=True)
class FilterStep:
    """What one :meth:`VelocityFilter.step` did.

    Attributes
    ----------
    status : str
        ``"empty"`` (no measurement yet, nothing known), ``"initialised"``
        (first measurement taken as the state), ``"updated"`` (measurement
        fused), ``"reset"`` (re-initialised from the measurement after a
        long time without updates), ``"rejected"`` (measurement outside the
        innovation gate; state only predicted), ``"predicted"`` (no
        measurement; state only predicted).
    nis : float or None
        Normalised innovation squared of the measurement, when one was tested.
    """

    status: str
    nis: float | None = None

    @property
    def accepted(self) -> bool:
        """True when the measurement entered the state."""
        return self.status in ("initialised", "updated", "reset")


class VelocityFilter:
    """Constant-velocity random-walk Kalman filter on (u, v) with an innovation gate.

    Parameters
    ----------
    accel_sigma : float
        Standard deviation of the acceleration, in g, that drives the random
        walk: the velocity may change by ``accel_sigma * g * dt`` (one sigma)
        over a step of dt seconds. The paper bounds the longitudinal change
        by +0.3 g / -1.3 g per frame (eqs. 28-29); 0.5 g is a symmetric
        middle that admits hard braking within 3 sigma.
    speed_unit : str
        Unit of u and v (``"km/h"``, ``"m/s"``, ``"mph"``), to turn the
        acceleration into speed steps.
    gate : float or None
        Innovation gate on the NIS (chi-square, 2 degrees of freedom);
        13.8 keeps 99.9 % of good measurements. None disables the gate.
    reset_after : float
        Seconds without an accepted measurement after which the next
        measurement re-initialises the filter instead of being gated; this
        also releases a filter stuck on a wrong state.

    Attributes
    ----------
    x : ndarray, shape (2,) or None
        State mean [u, v]; None until the first measurement.
    P : ndarray, shape (2, 2) or None
        State covariance.
    Q : ndarray, shape (2, 2)
        Process noise of the last prediction.
    R : ndarray, shape (2, 2) or None
        Covariance of the last measurement.
    t : float or None
        Time of the state.

    Examples
    --------
    >>> import numpy as np
    >>> f = VelocityFilter(speed_unit="m/s")
    >>> f.step(0.0, [10.0, 0.1], np.diag([0.04, 0.01])).status
    'initialised'
    >>> f.step(1 / 30, [10.1, 0.0], np.diag([0.04, 0.01])).status
    'updated'
    >>> f.step(2 / 30, [30.0, 0.0], np.diag([0.04, 0.01])).status
    'rejected'
    """

    def __init__(self, *, accel_sigma: float = 0.5, speed_unit: str = "m/s", gate: float | None = CHI2_2DOF_999,
                 reset_after: float = 1.0):
        if not (accel_sigma > 0 and math.isfinite(accel_sigma)):
            raise ValueError(f"accel_sigma must be a positive number of g, got {accel_sigma!r}")
        if gate is not None and not gate > 0:
            raise ValueError(f"gate must be positive (or None), got {gate!r}")
        if not reset_after > 0:
            raise ValueError(f"reset_after must be positive seconds, got {reset_after!r}")
        self.accel_sigma = float(accel_sigma)
        self.speed_unit = speed_unit
        self.gate = gate
        self.reset_after = float(reset_after)
        # speed change (one sigma) per second of random walk, in the speed unit
        self._rate = self.accel_sigma * _G / mps_per_unit(speed_unit)
        self.x = None
        self.P = None
        self.Q = np.zeros((2, 2))
        self.R = None
        self.t = None
        self.t_update = None  # time of the last accepted measurement

    @property
    def initialised(self) -> bool:
        """True once a measurement has set the state."""
        return self.x is not None

    def process_noise(self, dt: float) -> np.ndarray:
        """Q for a step of dt seconds: ``(accel_sigma g dt)^2 I`` in the speed unit squared."""
        q = self._rate * dt
        return np.diag([q * q, q * q])

    def reset(self) -> None:
        """Forget the state; the next measurement initialises it."""
        self.x = self.P = self.R = self.t = self.t_update = None

    def predict(self, t: float) -> None:
        """Propagate the state to time t (no-op before the first measurement or for t <= the state's time)."""
        if self.x is None:
            return
        dt = t - self.t
        if dt > 0:
            self.Q = self.process_noise(dt)
            self.x, self.P = kf_predict(self.x, self.P, self.Q)
            self.t = t

    def step(self, t: float, z=None, R=None) -> FilterStep:
        """Predict to time t, then fuse the measurement z (covariance R) if it passes the gate.

        The state is kept at the time of its last accepted measurement; a
        step predicts from there in one go, so a stretch of frames without
        an accepted measurement (unreadable, repeated, rejected) widens the
        gate by the speed change the whole stretch allows.

        Parameters
        ----------
        t : float
            Time of the measurement, seconds; non-decreasing from call to call.
        z : array_like, shape (2,), optional
            Measured [u, v]; None predicts only.
        R : array_like, shape (2, 2), optional
            Its covariance (required with z).

        Returns
        -------
        FilterStep
        """
        if z is None:
            # the state stays at the last update's time: over a stretch without measurements the covariance
            # grows in one step at the next one, (accel_sigma g dt)^2 for the whole stretch, as far as the
            # vehicle can have changed its speed, not by the sum of the frames' steps
            return FilterStep("empty" if self.x is None else "predicted")
        if R is None:
            raise ValueError("a measurement needs its covariance R")
        z = np.asarray(z, dtype=float)
        R = np.asarray(R, dtype=float)
        if self.x is None or t - self.t_update > self.reset_after:
            status = "initialised" if self.x is None else "reset"
            self.x, self.P, self.R = z.copy(), R.copy(), R
            self.t = self.t_update = t
            return FilterStep(status)
        dt = max(t - self.t, 0.0)
        Q = self.process_noise(dt)
        x, P = kf_predict(self.x, self.P, Q)
        x, P, _, nis = kf_update(x, P, z, R)
        if self.gate is not None and nis > self.gate:
            return FilterStep("rejected", nis)  # the state stays at its time; the next step predicts from there
        self.Q = Q
        self.x, self.P, self.R = x, P, R
        self.t = self.t_update = t
        return FilterStep("updated", nis)

    @property
    def sigmas(self):
        """One-sigma uncertainties (sigma_u, sigma_v) of the state, or None."""
        if self.P is None:
            return None
        return math.sqrt(self.P[0, 0]), math.sqrt(self.P[1, 1])
