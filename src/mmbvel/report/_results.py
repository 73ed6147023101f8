"""The typed results of the report's experiments: one frozen dataclass per experiment and per level below it.

Each result's :meth:`~_Result.to_dict` gives the plain data of
``report.json`` (:func:`dataclasses.asdict`, field names as keys). Results
keyed by a value of the experiment (Table III by environment, Table V by
camera angle, Table VI by drive) write that mapping itself, without a level
named after the field, and a drive writes ``radius_error_m`` only for the
circles. The mappings inside are plain dicts (what :func:`dataclasses.asdict`
copies); the statistics that :mod:`mmbvel.bench` computes (Tables I, II and
IV) are kept as the bench returns them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
import numpy as np

__all__ = [
    "AbsStats",
    "abs_stats",
    "RatioCurves",
    "Fig8Row",
    "Fig8Result",
    "Table1Result",
    "ScenarioAccuracy",
    "AccuracyResult",
    "AngleErrors",
    "EnvironmentRun",
    "EnvironmentPair",
    "Table3Result",
    "RotationErrors",
    "RotationRun",
    "Table5Result",
    "Fig13Result",
    "DriveTrack",
    "PositionErrors",
    "VelocitySummary",
    "DriveCurves",
    "RadiusErrors",
    "DriveResult",
    "Table6Result",
    "VcRun",
    "VcComparison",
    "OptimalVcResult",
]


@dataclass(frozen=True)
class _Result:
    """A result that writes itself as the plain data of ``report.json``."""

    def to_dict(self) -> dict:
        """The result as plain dicts, lists and numbers (:func:`dataclasses.asdict`)."""
        return asdict(self)


# --------------------------------------------------------------------------- statistics
@dataclass(frozen=True)
class AbsStats(_Result):
    """Count, mean, standard deviation and maximum of absolute errors (NaN when there are none)."""

    n: int
    mean: float
    std: float
    max: float


def abs_stats(errors) -> AbsStats:
    """Statistics of ``|e|`` over the finite errors, ``None`` (an invalid frame) left out.

    Parameters
    ----------
    errors : iterable of float or None

    Returns
    -------
    AbsStats

    Examples
    --------
    >>> abs_stats([1.0, -3.0, None, float("nan")])
    AbsStats(n=2, mean=2.0, std=1.0, max=3.0)
    >>> abs_stats([None]).n
    0
    """
    e = np.abs(np.asarray([x for x in errors if x is not None and math.isfinite(x)], dtype=float))
    if e.size == 0:
        return AbsStats(n=0, mean=math.nan, std=math.nan, max=math.nan)
    return AbsStats(n=int(e.size), mean=float(e.mean()), std=float(e.std()), max=float(e.max()))


# --------------------------------------------------------------------------- Fig. 8
@dataclass(frozen=True)
class RatioCurves(_Result):
    """The three error-propagation ratios over the u grid for one vc, km/h per rad (eq. 19)."""

    su_sa: np.ndarray
    sv_sa: np.ndarray
    sv_sb: np.ndarray


@dataclass(frozen=True)
class Fig8Row(_Result):
    """One longitudinal speed of Fig. 8: the vc that minimises sigma_u/sigma_alpha, and the ratios at vc = 25."""

    u: float
    vc_opt_analytic: float
    vc_opt_mc: float
    vc_opt_eq22: float
    at_vc25_analytic: tuple
    at_vc25_mc: tuple
    sv_sb_spread: float


@dataclass(frozen=True)
class Fig8Result(_Result):
    """Fig. 8: the ratio curves per vc over ``u_grid``, and one :class:`Fig8Row` per speed."""

    u_grid: np.ndarray
    curves: dict  # vc (km/h) -> RatioCurves
    v_b: float
    rows: tuple  # of Fig8Row
    sigma: float
    samples: int
    vc_scan: tuple  # (first, last, step), km/h


# --------------------------------------------------------------------------- Table I
@dataclass(frozen=True)
class Table1Result(_Result):
    """Table I: the timings of :func:`mmbvel.bench.speed.run_speed` (method and reference -> statistics, ms)."""

    methods: dict
    references: dict
    repeats: int
    frame_shape: list
    machine: dict


# --------------------------------------------------------------------------- Tables II and IV
@dataclass(frozen=True)
class ScenarioAccuracy(_Result):
    """One scenario of the accuracy benchmark: statistics per method and per (method, band low, band high)."""

    cases: int
    frames: int
    per_method: dict  # method -> statistics of mmbvel.bench.accuracy.summarize
    per_band: dict  # (method, lo, hi) km/h -> statistics


@dataclass(frozen=True)
class AccuracyResult(_Result):
    """Tables II and IV on the two stand-ins: ``ideal`` (a triangle stroke) and ``mechanism`` (a cam)."""

    ideal: ScenarioAccuracy
    mechanism: ScenarioAccuracy

    def scenario(self, name: str) -> ScenarioAccuracy:
        """The scenario ``"ideal"`` or ``"mechanism"``."""
        return {"ideal": self.ideal, "mechanism": self.mechanism}[name]


# --------------------------------------------------------------------------- Table III
@dataclass(frozen=True)
class AngleErrors(_Result):
    """Mean |e| of the inclinations atan m1, atan m2, of alpha, beta (deg) and of u, v (km/h); valid share."""

    e_m1: float
    e_m2: float
    e_alpha: float
    e_beta: float
    e_u: float
    e_v: float
    valid: float


@dataclass(frozen=True)
class EnvironmentRun(_Result):
    """The sequences of one environment (or its clear control) at speed ``u``: method -> :class:`AngleErrors`."""

    u: float
    frames: int
    methods: dict


@dataclass(frozen=True)
class EnvironmentPair(_Result):
    """One environment of Table III and the same sequences on the clear ground."""

    weather: EnvironmentRun
    clear: EnvironmentRun


@dataclass(frozen=True)
class Table3Result(_Result):
    """Table III: environment -> :class:`EnvironmentPair`."""

    environments: dict

    def to_dict(self) -> dict:
        """Environment -> its pair (the mapping itself, as ``report.json`` holds it)."""
        return {env: pair.to_dict() for env, pair in self.environments.items()}


# --------------------------------------------------------------------------- Table V
@dataclass(frozen=True)
class RotationErrors(_Result):
    """|e| of v and of the slip angle in the image and the body axes, and of u (image axes); valid share."""

    img_v: AbsStats
    img_slip: AbsStats
    body_v: AbsStats
    body_slip: AbsStats
    u: AbsStats
    valid: float


@dataclass(frozen=True)
class RotationRun(_Result):
    """One camera angle of Table V: method -> :class:`RotationErrors`."""

    frames: int
    methods: dict


@dataclass(frozen=True)
class Table5Result(_Result):
    """Table V: camera angle theta (deg) -> :class:`RotationRun`."""

    angles: dict

    def to_dict(self) -> dict:
        """Angle -> its run (the mapping itself, as ``report.json`` holds it)."""
        return {theta: run.to_dict() for theta, run in self.angles.items()}


# --------------------------------------------------------------------------- Fig. 13
@dataclass(frozen=True)
class Fig13Result(_Result):
    """Fig. 13: mean |e_u|, |e_v| (km/h) and the valid share per method on the amplitude x frequency grid."""

    amplitudes_deg: np.ndarray
    frequencies_rpm: np.ndarray
    u: float
    e_u: dict  # method -> (amplitudes, frequencies) array
    e_v: dict
    valid: dict
    frames_per_cell: int
    camera_height_m: float


# --------------------------------------------------------------------------- Table VI
@dataclass(frozen=True)
class DriveTrack:
    """A drive tracked frame by frame: the track's rows, and the gyro with its standstill bias removed.

    ``u`` and ``v`` are NaN where the frame gave no valid estimate.
    """

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    u: np.ndarray
    v: np.ndarray
    valid: np.ndarray
    gyro: dict  # {"t": s, "yaw_rate": rad/s}, the bias removed
    gyro_bias: float


@dataclass(frozen=True)
class PositionErrors(_Result):
    """Position errors of a track against the truth, m (``max_percent``: of the distance travelled)."""

    mean: float
    rmse: float
    max: float
    final: float
    max_percent: float


@dataclass(frozen=True)
class VelocitySummary(_Result):
    """Per-frame velocity errors of a track: mean |e_u|, |e_v| in km/h, |e_u| in %, the slip in deg."""

    u_mean_abs_kmh: float
    u_mean_percent: float
    v_mean_abs_kmh: float
    slip_mean_abs_deg: float
    valid_fraction: float


@dataclass(frozen=True)
class DriveCurves(_Result):
    """The series drawn in Figs. 25-27 (SI units); ``report.json`` leaves them out."""

    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    x: np.ndarray
    y: np.ndarray
    enc_x: np.ndarray
    enc_y: np.ndarray
    enc_speed: np.ndarray
    truth_t: np.ndarray
    truth_u: np.ndarray
    truth_v: np.ndarray
    truth_x: np.ndarray
    truth_y: np.ndarray
    err_dist: np.ndarray
    err: np.ndarray
    enc_err_dist: np.ndarray
    enc_err: np.ndarray


@dataclass(frozen=True)
class RadiusErrors(_Result):
    """Mean |r_est - r_true| on a circle drive, m: MMB + gyro and encoder + gyro."""

    mmb: float
    encoder: float


@dataclass(frozen=True)
class DriveResult(_Result):
    """One drive of Table VI: MMB + gyro and the encoder + gyro against the truth."""

    name: str
    duration_s: float
    distance_m: float
    frames: int
    standstill_s: float
    gyro_bias_removed: float
    duration_setting_s: float | None
    mmb: PositionErrors
    encoder: PositionErrors
    velocity: VelocitySummary
    curves: DriveCurves
    radius_error_m: RadiusErrors | None = None  # the circles only

    def to_dict(self) -> dict:
        """The drive as plain data; ``radius_error_m`` only when there is one."""
        d = asdict(self)
        if self.radius_error_m is None:
            del d["radius_error_m"]
        return d


@dataclass(frozen=True)
class Table6Result(_Result):
    """Table VI and Figs. 25-27: drive name -> :class:`DriveResult`."""

    drives: dict

    def to_dict(self) -> dict:
        """Drive name -> its result (the mapping itself, as ``report.json`` holds it)."""
        return {name: drive.to_dict() for name, drive in self.drives.items()}


# --------------------------------------------------------------------------- eq. 22
@dataclass(frozen=True)
class VcRun(_Result):
    """The sequences at one speed with vc fixed or adapted: |e_u|, |e_v| (km/h), the mean vc, the valid share."""

    e_u: AbsStats
    e_v: AbsStats
    vc_mean: float
    valid: float


@dataclass(frozen=True)
class VcComparison(_Result):
    """One starting speed of the eq. 22 trial: vc fixed at 25 km/h against vc adapted to u."""

    fixed: VcRun
    adaptive: VcRun


@dataclass(frozen=True)
class OptimalVcResult(_Result):
    """Eq. 22 tried: starting speed (km/h) -> :class:`VcComparison`, and how the trial was set up."""

    speeds: dict
    vc_range: tuple
    method: str
    half_stroke_at_25: float
    exposure_s: float
