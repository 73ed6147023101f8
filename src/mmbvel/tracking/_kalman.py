"""A small Kalman filter on the velocity (u, v): pure predict/update functions and a stateful wrapper.

Each valid frame measures the velocity, ``z = (u, v) + n``, ``n ~ N(0, R)``
with R from the estimator's own sigmas (paper eqs. 13-20). Between frames
the default model (``"accel"``) carries the velocity and its acceleration,
each axis a Singer model (:func:`singer_transition`): an acceleration of a
fraction of g that lasts a second or two, so that the filter averages the
frames' noise without lagging a steady acceleration; a measurement the gate
refuses is tried again as a manoeuvre, the longitudinal acceleration freed
by the paper's braking bound (Sec. III-B, eqs. 28-29). The ``"random-walk"``
model keeps the velocity alone, ``x_k = x_{k-1} + w``, a speed that changes
by a fraction of g times the frame interval.

Names follow filterpy: x, P, F, Q, H, R, with ``kf_predict`` / ``kf_update``
pure functions; :class:`VelocityFilter` runs its update through
:func:`velocity_update`, the same update for ``H = [I 0]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..units import mps_per_unit

__all__ = ["CHI2_2DOF_999", "FILTER_MODELS", "FilterStep", "VelocityFilter", "kf_predict", "kf_update",
           "singer_transition", "velocity_update"]

#: chi-square quantile for 2 degrees of freedom at 99.9 %: -2 ln(0.001)
CHI2_2DOF_999 = -2.0 * math.log(1e-3)  # 13.8155...

_G = 9.8  # m/s^2, as in the paper's eq. 28
#: a u innovation this many sigmas off frees the longitudinal acceleration for a manoeuvre
_MANOEUVRE_Z = 2.0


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


def velocity_update(x, P, z, R):
    """:func:`kf_update` for a state whose first two components, (u, v), are measured: ``H = [I 0]``.

    The same update in a few products of the 2 x 2 innovation covariance's
    explicit inverse, for the filter's every frame; the covariance in the
    form ``P - K S K^T``, symmetrised (S is well conditioned: it holds the
    measurement's own covariance).

    Returns
    -------
    x, P : ndarray
        The updated mean and covariance.
    nis : float
        The normalised innovation squared.
    """
    y0, y1 = z[0] - x[0], z[1] - x[1]
    a, b, d = P[0, 0] + R[0, 0], P[0, 1] + R[0, 1], P[1, 1] + R[1, 1]
    det = a * d - b * b
    Si = np.array([[d, -b], [-b, a]]) / det
    nis = (d * y0 * y0 - 2.0 * b * y0 * y1 + a * y1 * y1) / det
    PH = P[:, :2]
    K = PH @ Si
    x_new = x + K @ np.array([y0, y1])
    P_new = P - K @ PH.T
    return x_new, 0.5 * (P_new + P_new.T), float(nis)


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


#: the filter's models of how the velocity changes between frames
FILTER_MODELS = ("accel", "random-walk")


def singer_transition(dt: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """One axis of the Singer model over dt: the transition of [velocity, acceleration] and its unit process noise.

    The acceleration is a first-order Gauss-Markov process, ``a' = -a / tau + w``
    with ``w`` white, scaled here so that the acceleration's stationary
    variance is 1 (``w``'s spectral density ``2 / tau``); the velocity
    integrates it, ``u' = a``.

    Parameters
    ----------
    dt : float
        Step, seconds (>= 0).
    tau : float
        The acceleration's correlation time, seconds (> 0).

    Returns
    -------
    F : ndarray, shape (2, 2)
        ``[[1, tau (1 - e)], [0, e]]`` with ``e = exp(-dt / tau)``.
    Q : ndarray, shape (2, 2)
        The process noise over the step for a stationary acceleration
        variance of 1: the integral of ``F(s) G (2 / tau) G^T F(s)^T`` over
        ``s`` in [0, dt] with ``G = [0, 1]``. For dt much shorter than tau it
        is ``(2 / tau) [[dt^3 / 3, dt^2 / 2], [dt^2 / 2, dt]]``, white jerk.

    Examples
    --------
    >>> F, Q = singer_transition(0.0, 2.0)
    >>> F.tolist(), Q.tolist()
    ([[1.0, 0.0], [0.0, 1.0]], [[0.0, 0.0], [0.0, 0.0]])
    """
    x = dt / tau
    one_e = -math.expm1(-x)  # 1 - e, exact for small x
    one_e2 = -math.expm1(-2.0 * x)  # 1 - e^2
    # (2 / tau) times the integrals of tau^2 (1 - E)^2, tau (1 - E) E and E^2 over [0, dt], E = exp(-s / tau)
    if x < 1e-3:  # the first's closed form cancels to x^3: its series
        q11 = tau**2 * (2.0 / 3.0 * x**3 - 0.5 * x**4 + 7.0 / 30.0 * x**5)
    else:
        q11 = tau**2 * (2.0 * x - 4.0 * one_e + one_e2)
    q12 = tau * (2.0 * one_e - one_e2)
    F = np.array([[1.0, tau * one_e], [0.0, 1.0 - one_e]])
    Q = np.array([[q11, q12], [q12, one_e2]])
    return F, Q


class VelocityFilter:
    """Kalman filter on (u, v) with an innovation gate: the velocity and its acceleration, or a random walk.

    ``model="accel"`` (the default): the state is ``[u, v, a_u, a_v]``, each
    axis a Singer model (:func:`singer_transition`): an acceleration of
    ``accel_sigma`` g (one sigma; ``lateral_accel_sigma`` for v, the
    side-slip velocity's rate of change, which is not the lateral
    acceleration ``u r``) that lasts about ``accel_time`` seconds. Between
    frames the velocity follows the acceleration, so the filter averages the
    frames' noise over a few tenths of a second without lagging a steady
    acceleration or braking. A measurement outside the gate whose u stands
    out by itself is tried once more as a manoeuvre, the longitudinal
    acceleration freed by ``manoeuvre_accel`` g (a hard braking's onset);
    only if it fails that too is it rejected. ``model="random-walk"``: the state is ``[u, v]``,
    a random walk whose velocity may change by ``accel_sigma * g * dt`` (one
    sigma) over a step of dt seconds.

    Parameters
    ----------
    accel_sigma : float, optional
        The acceleration's sigma, in g. Default 0.15 with ``"accel"`` (a
        car's accelerations in ordinary driving); 0.5 with ``"random-walk"``
        (between the paper's bounds of +0.3 g / -1.3 g a frame, eqs. 28-29,
        admitting hard braking within 3 sigma).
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
    model : str
        ``"accel"`` or ``"random-walk"`` (:data:`FILTER_MODELS`).
    lateral_accel_sigma : float, optional
        ``"accel"``: the sigma of v's rate of change, in g. Default 0.05
        (0.5 m/s^2); the random walk takes ``accel_sigma`` for both.
    accel_time : float
        ``"accel"``: the acceleration's correlation time, seconds. Default 2.
    manoeuvre_accel : float
        ``"accel"``: how far the acceleration may jump at a measurement that
        fails the gate, in g (one sigma). Default 1.3, the paper's braking
        bound.

    Attributes
    ----------
    x : ndarray, shape (4,) or (2,), or None
        State mean ([u, v, a_u, a_v] or [u, v]); None until the first
        measurement. :attr:`velocity` is its (u, v).
    P : ndarray or None
        State covariance.
    Q : ndarray
        Process noise of the last prediction.
    R : ndarray, shape (2, 2) or None
        Covariance of the last measurement.
    t : float or None
        Time of the state.
    manoeuvres : int
        Measurements taken as a manoeuvre (``"accel"``).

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

    def __init__(self, *, accel_sigma: float | None = None, speed_unit: str = "m/s",
                 gate: float | None = CHI2_2DOF_999, reset_after: float = 1.0, model: str = "accel",
                 accel_time: float = 2.0, manoeuvre_accel: float = 1.3, lateral_accel_sigma: float | None = None):
        if model not in FILTER_MODELS:
            raise ValueError(f"model must be one of {', '.join(FILTER_MODELS)}, not {model!r}")
        if accel_sigma is None:
            accel_sigma = 0.15 if model == "accel" else 0.5
        if not (accel_sigma > 0 and math.isfinite(accel_sigma)):
            raise ValueError(f"accel_sigma must be a positive number of g, got {accel_sigma!r}")
        if gate is not None and not gate > 0:
            raise ValueError(f"gate must be positive (or None), got {gate!r}")
        if not reset_after > 0:
            raise ValueError(f"reset_after must be positive seconds, got {reset_after!r}")
        if not (accel_time > 0 and math.isfinite(accel_time)):
            raise ValueError(f"accel_time must be positive seconds, got {accel_time!r}")
        if lateral_accel_sigma is None:
            lateral_accel_sigma = 0.05 if model == "accel" else accel_sigma
        if not (lateral_accel_sigma > 0 and math.isfinite(lateral_accel_sigma)):
            raise ValueError(f"lateral_accel_sigma must be a positive number of g, got {lateral_accel_sigma!r}")
        if not (manoeuvre_accel >= 0 and math.isfinite(manoeuvre_accel)):
            raise ValueError(f"manoeuvre_accel must be a number of g >= 0, got {manoeuvre_accel!r}")
        self.model = model
        self.accel_sigma = float(accel_sigma)
        self.lateral_accel_sigma = float(lateral_accel_sigma)
        self.accel_time = float(accel_time)
        self.manoeuvre_accel = float(manoeuvre_accel)
        self.speed_unit = speed_unit
        self.gate = gate
        self.reset_after = float(reset_after)
        g = _G / mps_per_unit(speed_unit)  # one g in the speed unit per second
        # random walk: speed change (one sigma) per second; accel: the acceleration's sigma, speed unit per second
        self._rate = self.accel_sigma * g
        self._rate_v = self.lateral_accel_sigma * g
        self._jump = self.manoeuvre_accel * g
        self._n = 4 if model == "accel" else 2
        self._steps: dict = {}  # dt -> (F, Q) of the accel model
        self.x = None
        self.P = None
        self.Q = np.zeros((self._n, self._n))
        self.R = None
        self.t = None
        self.t_update = None  # time of the last accepted measurement
        self.manoeuvres = 0

    @property
    def initialised(self) -> bool:
        """True once a measurement has set the state."""
        return self.x is not None

    @property
    def velocity(self) -> tuple[float, float] | None:
        """The state's (u, v), or None before the first measurement."""
        if self.x is None:
            return None
        return float(self.x[0]), float(self.x[1])

    def process_noise(self, dt: float) -> np.ndarray:
        """Q for a step of dt seconds, in the speed unit squared (per second squared for the accelerations).

        ``"random-walk"``: ``(accel_sigma g dt)^2 I``. ``"accel"``: each
        axis's :func:`singer_transition` noise times ``(accel_sigma g)^2``.
        """
        if self.model == "random-walk":
            q = self._rate * dt
            return np.diag([q * q, q * q])
        return self._transition(dt)[1]

    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The accel model's F and Q over dt (4 x 4, axes u, v, a_u, a_v), kept per step length."""
        key = round(dt, 9)
        found = self._steps.get(key)
        if found is None:
            f, q = singer_transition(dt, self.accel_time)
            F, Q = np.eye(4), np.zeros((4, 4))
            F[0, 2] = F[1, 3] = f[0, 1]
            F[2, 2] = F[3, 3] = f[1, 1]
            for axis, rate in ((0, self._rate), (1, self._rate_v)):
                Q[axis::2, axis::2] = q * rate**2
            if len(self._steps) > 64:
                self._steps.clear()
            found = self._steps[key] = (F, Q)
        return found

    def reset(self) -> None:
        """Forget the state; the next measurement initialises it."""
        self.x = self.P = self.R = self.t = self.t_update = None

    def _predicted(self, dt: float):
        """The state and covariance predicted dt seconds ahead, and the process noise used."""
        F, Q = (None, self.process_noise(dt)) if self.model == "random-walk" else self._transition(dt)
        return (*kf_predict(self.x, self.P, Q, F), Q)

    def predict(self, t: float) -> None:
        """Propagate the state to time t (no-op before the first measurement or for t <= the state's time)."""
        if self.x is None:
            return
        dt = t - self.t
        if dt > 0:
            self.x, self.P, self.Q = self._predicted(dt)
            self.t = t

    def _initialise(self, z: np.ndarray, R: np.ndarray) -> None:
        if self.model == "random-walk":
            self.x, self.P = z.copy(), R.copy()
        else:
            self.x = np.concatenate([z, (0.0, 0.0)])
            self.P = np.zeros((4, 4))
            self.P[:2, :2] = R
            self.P[2, 2], self.P[3, 3] = self._rate**2, self._rate_v**2
        self.R = R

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
            # grows in one step at the next one, as far as the vehicle can have changed its speed in the
            # whole stretch, not by the sum of the frames' steps
            return FilterStep("empty" if self.x is None else "predicted")
        if R is None:
            raise ValueError("a measurement needs its covariance R")
        z = np.asarray(z, dtype=float)
        R = np.asarray(R, dtype=float)
        if self.x is None or t - self.t_update > self.reset_after:
            status = "initialised" if self.x is None else "reset"
            self._initialise(z, R)
            self.t = self.t_update = t
            return FilterStep(status)
        dt = max(t - self.t, 0.0)
        x, P, Q = self._predicted(dt)
        xu, Pu, nis = velocity_update(x, P, z, R)
        if self.gate is not None and nis > self.gate and self.model == "accel" and self._jump > 0:
            # a manoeuvre: a step of the longitudinal acceleration of manoeuvre_accel (one sigma) since the last
            # update ([dt, 1] of it), when u's innovation stands out by itself
            y = z[0] - x[0]
            if y * y > _MANOEUVRE_Z**2 * (P[0, 0] + R[0, 0]):
                g = np.array([dt, 1.0])
                Pm = P.copy()
                Pm[0::2, 0::2] += np.outer(g, g) * self._jump**2
                xm, Pm, nis_m = velocity_update(x, Pm, z, R)
                if nis_m <= self.gate:
                    self.manoeuvres += 1
                    xu, Pu, nis = xm, Pm, nis_m
        if self.gate is not None and nis > self.gate:
            return FilterStep("rejected", nis)  # the state stays at its time; the next step predicts from there
        self.Q = Q
        self.x, self.P, self.R = xu, Pu, R
        self.t = self.t_update = t
        return FilterStep("updated", nis)

    @property
    def sigmas(self):
        """One-sigma uncertainties (sigma_u, sigma_v) of the state, or None."""
        if self.P is None:
            return None
        return math.sqrt(self.P[0, 0]), math.sqrt(self.P[1, 1])
