"""The motion of a drive: the CG's body-frame velocity and yaw rate in time, and the side-slip model.

A :class:`DriveMotion` comes from a built-in scenario
(:func:`mmbvel.sim.scenario_motion`) or a motion log (:func:`load_motion`,
:func:`motion_from_columns`). Conventions as in :mod:`mmbvel.sim._drive`:
body x forward, y left; u forward and v leftward velocity of the CG (m/s);
yaw rate counter-clockwise positive (rad/s).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

__all__ = [
    "GRAVITY",
    "BUNDLED_MOTIONS",
    "VehicleModel",
    "DriveMotion",
    "motion_from_columns",
    "load_motion",
    "bundled_motion_path",
]

#: Standard gravity, m/s^2.
GRAVITY = 9.80665

#: Motion logs bundled in ``mmbvel/data/motion`` (see its ATTRIBUTION.md), by name.
BUNDLED_MOTIONS = {"highway": "comma2k19_example1_rav4_20Hz.csv"}

_MOTION_PKG = "mmbvel.data.motion"
_GENERIC_COLUMNS = ("t", "u", "v", "yaw_rate")
_COMMA_COLUMNS = ("t_s", "u_fwd_mps", "v_right_mps", "yaw_rate_ccw_radps")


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
