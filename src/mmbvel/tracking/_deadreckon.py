"""Dead reckoning: the camera's velocity mounted on the vehicle, the heading from a gyro, the path in the plane.

Frames (all seen from above, z up):

- image: x along the image columns, y along the rows (the image model); the
  estimator gives the ground's speed (u_img, v_img) along them, u_img >= 0.
- body: forward and left of the vehicle, at its centre of gravity (CG).
- world: x, y fixed to the ground, heading psi counter-clockwise from x,
  psi = 0 at the start.

The paper integrates the MMB velocity vector with the yaw rate of a MEMS gyro
(Sec. V-E-4, Figs. 25-27). The equations are :mod:`mmbvel.kinematics`'s; here
they get the camera's mount and the speed unit (:class:`Mount`) and a state
carried from frame to frame (:class:`DeadReckoner`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kinematics import body_to_world, cg_velocity, trapezoid_step
from ..units import mps_per_unit

__all__ = ["DeadReckoner", "Mount"]


@dataclass(frozen=True)
class Mount:
    """How the camera sits on the vehicle: image velocity to body velocity at the CG.

    Parameters
    ----------
    rotation_deg : float
        Rotation of the image axes from the default mount, degrees,
        positive counter-clockwise seen from above. The default mount (0)
        has image +x pointing to the vehicle's rear and image +y to its
        right, so that the ground's image velocity is the vehicle's
        (forward, left) velocity unchanged.
    mirror : bool
        The image y axis is flipped (a mirror in the optics, or a sensor
        read out bottom-up): v_img changes sign before the rotation.
    offset : (float, float)
        Position of the camera relative to the CG in metres, (forward,
        left). A yawing vehicle moves its camera faster than its CG on the
        outside of the turn; the lever-arm term removes that.
    speed_unit : str
        Unit of the velocities (that of vc), to add the lever-arm term
        (computed in m/s) in the same unit.

    Notes
    -----
    With M = R(rotation) diag(1, -1 if mirror else 1), the camera's body
    velocity is ``(u_cam, v_cam) = M (u_img, v_img)``, so a rotation of +90
    degrees maps (1, 0) to (0, 1): image +x then points to the vehicle's
    right, and ground streaming along +x means the vehicle moves left.
    The CG velocity follows from ``v_cam = v_cg + w x r_c`` (w the yaw rate
    about +z, r_c the offset; :func:`mmbvel.kinematics.cg_velocity`, eq. (8)):

        u_cg = u_cam + w y_c,    v_cg = v_cam - w x_c

    The estimator returns u_img >= 0 only (a blurred frame cannot tell
    forward from backward travel), so with the default mount the vehicle is
    always taken to move forward; reversing is not observable.

    Examples
    --------
    >>> Mount().apply(10.0, 0.5)
    (10.0, 0.5)
    >>> u, v = Mount(rotation_deg=90).apply(1.0, 0.0)
    >>> round(u, 12), round(v, 12)
    (0.0, 1.0)
    """

    rotation_deg: float = 0.0
    mirror: bool = False
    offset: tuple[float, float] = (0.0, 0.0)
    speed_unit: str = "m/s"

    def __post_init__(self):
        if not math.isfinite(self.rotation_deg):
            raise ValueError(f"rotation_deg must be finite, got {self.rotation_deg!r}")
        if len(self.offset) != 2 or not all(math.isfinite(c) for c in self.offset):
            raise ValueError(f"offset must be two finite numbers (forward, left) in metres, got {self.offset!r}")
        mps_per_unit(self.speed_unit)  # a clear ValueError for an unknown unit

    @property
    def turns_nothing(self) -> bool:
        """The default mount's axes (no rotation, no mirror): M = I, image velocity is body velocity."""
        return self.rotation_deg == 0.0 and not self.mirror

    @property
    def matrix(self) -> np.ndarray:
        """The 2 x 2 matrix M taking (u_img, v_img) to the camera's (forward, left) velocity."""
        a = math.radians(self.rotation_deg)
        c, s = math.cos(a), math.sin(a)
        m = -1.0 if self.mirror else 1.0
        return np.array([[c, -s * m], [s, c * m]])

    def apply(self, u_img, v_img, yaw_rate=0.0):
        """Body (forward, left) velocity of the CG from the image velocity.

        Parameters
        ----------
        u_img, v_img : float or ndarray
            Ground speed along image +x and +y (the estimator's u, v).
        yaw_rate : float or ndarray
            Yaw rate in rad/s, counter-clockwise positive, for the
            lever-arm term.

        Returns
        -------
        u_cg, v_cg : float or ndarray
            In the same unit as the input.
        """
        if self.turns_nothing:
            u_cam, v_cam = u_img, v_img  # the default mount: no mixing of u and v (nor of a missing one)
        else:
            (a, b), (c, d) = self.matrix
            u_cam = a * u_img + b * v_img
            v_cam = c * u_img + d * v_img
        k = 1.0 / mps_per_unit(self.speed_unit)  # m/s of the lever arm into the speed unit
        u_cg, v_cg = cg_velocity(u_cam, v_cam, yaw_rate, self.offset, units_per_mps=k)
        if np.ndim(u_cg) == 0:
            return float(u_cg), float(v_cg)
        return u_cg, v_cg

    def covariance(self, sigma_u: float, sigma_v: float) -> np.ndarray:
        """Covariance of the body velocity, ``M diag(sigma_u^2, sigma_v^2) M^T`` (gyro noise neglected)."""
        if self.turns_nothing:
            return np.array([[sigma_u * sigma_u, 0.0], [0.0, sigma_v * sigma_v]])
        M = self.matrix
        return M @ np.diag([sigma_u * sigma_u, sigma_v * sigma_v]) @ M.T


class DeadReckoner:
    """Integrate body velocity and yaw rate into a planar path, one frame at a time.

    Parameters
    ----------
    speed_unit : str
        Unit of the velocities given to :meth:`step`; positions come out in
        metres.
    x0, y0, heading0 : float
        Starting pose (m, m, rad).

    Attributes
    ----------
    x, y, heading : float
        Current pose.
    distance : float
        Path length travelled so far, metres.

    Notes
    -----
    The stream form of :mod:`mmbvel.kinematics`: both the heading and the
    position use the trapezoid rule between consecutive steps, eq. (2)
    ``psi_k = psi_{k-1} + (r_{k-1} + r_k) dt / 2`` and eq. (5)
    ``p_k = p_{k-1} + (w_{k-1} + w_k) dt / 2`` with the world velocity of
    eq. (4) ``w = (u cos psi - v sin psi, u sin psi + v cos psi)``; the
    headings are those of :func:`mmbvel.kinematics.integrate_heading` at the
    step times. The stream's gap policy: a step with an unknown velocity
    (None) holds the last known body velocity; before the first known one
    nothing moves (the motion is unknown and is not invented), and the
    interval that ends at the first one adds nothing.

    Examples
    --------
    >>> dr = DeadReckoner()
    >>> for k in range(11):
    ...     pose = dr.step(k * 0.1, 2.0, 0.0, 0.0)
    >>> [round(c, 9) for c in pose]
    [2.0, 0.0, 0.0]
    """

    def __init__(self, *, speed_unit: str = "m/s", x0: float = 0.0, y0: float = 0.0, heading0: float = 0.0):
        self.speed_unit = speed_unit
        self._mps = mps_per_unit(speed_unit)
        self.x, self.y, self.heading = float(x0), float(y0), float(heading0)
        self.distance = 0.0
        self.t = None
        self._rate = 0.0
        self._body = None  # last known body velocity (m/s), held through unknown steps
        self._world = None  # world velocity (m/s) at the last step, None before any is known

    @property
    def body_velocity(self) -> tuple[float, float] | None:
        """The body velocity the last step moved with (m/s; held through unknown steps), None before any."""
        return self._body

    def step(self, t: float, u, v, yaw_rate: float = 0.0):
        """Advance to time t with body velocity (u, v) (None if unknown) and yaw rate (rad/s).

        Returns
        -------
        x, y, heading : float
            Pose at t (metres, radians).
        """
        yaw_rate = float(yaw_rate)
        dt = 0.0
        if self.t is not None:
            dt = float(t) - self.t
            if dt < 0:
                raise ValueError(f"time went backwards: {t} after {self.t}")
            self.heading += trapezoid_step(self._rate, yaw_rate, dt)  # eq. (2)
        if u is not None and v is not None:
            self._body = (float(u) * self._mps, float(v) * self._mps)
        world = None
        if self._body is not None:
            # an unknown velocity holds the last known body velocity, which turns with the vehicle
            world = body_to_world(*self._body, self.heading)  # eq. (4)
        if self._world is not None and world is not None:
            dx = trapezoid_step(self._world[0], world[0], dt)  # eq. (5)
            dy = trapezoid_step(self._world[1], world[1], dt)
            self.x += dx
            self.y += dy
            self.distance += math.hypot(dx, dy)
        self._world = world
        self.t = float(t)
        self._rate = yaw_rate
        return self.x, self.y, self.heading
