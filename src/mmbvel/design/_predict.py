"""What a sensor design will measure: the default estimator's sigmas and the Cramer-Rao bound, speed by speed.

For each speed the design's frames are rendered on the user's texture
(:func:`mmbvel.sim.render_frame`, random positions on the texture and sensor
noise, all seeded) and

- the Cramer-Rao bound of ``spectral-fit``'s model is computed on each frame
  at the *true* velocity (:func:`mmbvel.estimator.fisher_bound`): the
  inverse Fisher information of (U, V, H), the levels profiled out;
- the default estimator (:class:`~mmbvel.Estimator`, each frame seen alone)
  estimates each frame: its RMS error and the share of valid frames.

The prediction of the estimator's sigma is the bound at that speed times the
estimator's efficiency, the ratio of its RMS error to the bound pooled over
every frame of the run (:func:`efficiency`): the bound's shape in speed is
smooth and well measured by a few frames, the ratio (about 1.0-1.4 on the
bundled photos) needs many frames, which pooling gives. The per-speed RMS of
the same frames is reported beside it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..estimator import Estimator, fisher_bound
from ..sim import MotionState, SensorConfig, load_texture, render_frame
from ..units import mps_per_unit

__all__ = ["SensorDesign", "SpeedPrediction", "DesignPrediction", "predict", "bound_table", "efficiency",
           "resolve_texture"]

#: How the prediction is computed, for the records
METHOD_TEXT = ("predicted sigma = the Cramer-Rao bound of the spectral-fit model (its Fisher information at the true "
               "velocity on frames rendered for the design on the texture) x the estimator's efficiency (its RMS "
               "error over the bound, pooled over every rendered frame of the run, each estimated by the default "
               "estimator seen alone)")


@dataclass(frozen=True)
class SensorDesign:
    """A sensor to predict: the camera, the stroke and the ground's scale.

    Parameters
    ----------
    vc : float
        Stroke speed, in ``speed_unit`` (u and v come out in it).
    half_stroke : float
        Stroke amplitude ``vc T / 2`` in pixels (with ``scale``, it sets the
        exposure T).
    shape : (int, int)
        Frame rows and columns.
    noise_sigma : float
        Sensor noise, 8-bit grey levels.
    bit_depth : int or None
        8, 16, or None (no quantisation).
    speed_unit : str
        ``"km/h"``, ``"m/s"`` or ``"mph"``.
    profile : str
        ``"triangle"`` (a voice coil's ideal stroke) or ``"cam"`` (rounded
        turns, taken as locked to the exposure).
    turn_fraction : float
        A cam's turn share of the period.
    scale : float
        Pixels per metre of ground: only turns the half-stroke into an
        exposure time (and the frame rate's limit).
    fps : float, optional
        Frame rate: the exposure must fit in a frame period.
    texture_px_per_m : float, optional
        Resolution of the texture photo; None: one photo pixel per frame pixel.
    """

    vc: float = 25.0
    half_stroke: float = 40.0
    shape: tuple[int, int] = (192, 256)
    noise_sigma: float = 2.0
    bit_depth: int | None = 8
    speed_unit: str = "km/h"
    profile: str = "triangle"
    turn_fraction: float = 0.0
    scale: float = 1000.0
    fps: float | None = None
    texture_px_per_m: float | None = None

    def __post_init__(self):
        mps_per_unit(self.speed_unit)
        if not (self.vc > 0 and math.isfinite(self.vc)):
            raise ValueError(f"vc must be a positive number, got {self.vc!r}")
        if not (self.half_stroke > 0 and math.isfinite(self.half_stroke)):
            raise ValueError(f"the half-stroke must be a positive number of pixels, got {self.half_stroke!r}")
        rows, cols = self.shape
        if rows < 32 or cols < 32:
            raise ValueError(f"the frame must be at least 32 x 32 pixels, got {rows} x {cols}")
        if self.half_stroke > rows / 2:
            raise ValueError(f"a half-stroke of {self.half_stroke:g} px is too large for a frame of {rows} rows: the "
                             f"V spans its height; keep it under {rows / 2:g} px (half the rows)")
        if self.fps is not None and self.exposure > 1.0 / self.fps:
            raise ValueError(f"the exposure {self.exposure * 1e3:.2f} ms (half-stroke {self.half_stroke:g} px at vc "
                             f"{self.vc:g} {self.speed_unit}, {self.scale:g} px/m) is longer than a frame period at "
                             f"{self.fps:g} frames/s")
        self.sensor()  # the simulator's checks (noise, bit depth, profile, turn share)

    @classmethod
    def from_exposure(cls, exposure: float, **kw) -> "SensorDesign":
        """A design whose stroke is given in time: the half-stroke from the exposure, vc and the scale."""
        base = SensorConfig(vc=kw.get("vc", 25.0), exposure=exposure, scale=kw.get("scale", 1000.0),
                            speed_unit=kw.get("speed_unit", "km/h"))
        return cls(half_stroke=base.half_stroke_px, **kw)

    @property
    def exposure(self) -> float:
        """Exposure time T, s: ``2 H / (vc scale)``."""
        return 2.0 * self.half_stroke / (self.vc * mps_per_unit(self.speed_unit) * self.scale)

    def sensor(self, *, noise: bool = True) -> SensorConfig:
        """The simulator's :class:`~mmbvel.sim.SensorConfig` of this design."""
        return SensorConfig(vc=self.vc, exposure=self.exposure, scale=self.scale, shape=tuple(self.shape),
                            speed_unit=self.speed_unit, profile=self.profile, turn_fraction=self.turn_fraction,
                            noise_sigma=self.noise_sigma if noise else 0.0, bit_depth=self.bit_depth,
                            texture_px_per_m=self.texture_px_per_m)

    @property
    def stroke_model(self):
        """The stroke the estimator and the bound model: None (the triangle) or a locked cam's share."""
        return self.turn_fraction if self.profile == "cam" and self.turn_fraction > 0 else None

    def with_(self, **changes) -> "SensorDesign":
        """A copy with some fields changed (checked again)."""
        return replace(self, **changes)


@dataclass(frozen=True)
class SpeedPrediction:
    """What the design measures at one speed (speeds in the design's unit, slip angles in degrees).

    ``sigma_*``: the prediction for the default estimator; ``crb_*``: the
    Cramer-Rao bound; ``rms_*`` and ``bias_*``: measured on this run's
    frames at this speed (valid frames); ``valid_share``: their share of
    valid frames; ``frames``: frames rendered.
    """

    u: float
    v: float
    sigma_u: float
    sigma_v: float
    sigma_slip: float
    crb_u: float
    crb_v: float
    crb_slip: float
    rms_u: float
    rms_v: float
    rms_slip: float
    bias_u: float
    bias_v: float
    valid_share: float
    frames: int

    @property
    def ratio_u(self) -> float:
        """The prediction over the bound for u (the estimator's efficiency)."""
        return self.sigma_u / self.crb_u if self.crb_u > 0 else math.nan

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["sigma_u_pct"] = 100.0 * self.sigma_u / self.u if self.u > 0 else math.nan
        d["ratio_to_bound"] = self.ratio_u
        return d


@dataclass(frozen=True)
class DesignPrediction:
    """A design's predictions over speed, and how they were made."""

    design: SensorDesign
    texture: str
    points: tuple[SpeedPrediction, ...]
    efficiency_u: float
    efficiency_v: float
    frames: int
    seed: int
    seconds: float
    method: str = METHOD_TEXT
    extra: dict = field(default_factory=dict)

    @property
    def u(self) -> np.ndarray:
        return np.array([p.u for p in self.points])

    @property
    def sigma_u(self) -> np.ndarray:
        return np.array([p.sigma_u for p in self.points])

    @property
    def crb_u(self) -> np.ndarray:
        return np.array([p.crb_u for p in self.points])

    def worst_relative_u(self) -> float:
        """The largest sigma_u / u over the speeds (u > 0)."""
        return worst_relative(self.u, self.sigma_u)


def worst_relative(u, sigma) -> float:
    """max sigma / u over the speeds u > 0 (NaN when none)."""
    u, sigma = np.asarray(u, float), np.asarray(sigma, float)
    keep = u > 0
    return float(np.max(sigma[keep] / u[keep])) if keep.any() else math.nan


def resolve_texture(texture) -> tuple[np.ndarray, str]:
    """A texture array and its name from a bundled name, ``"procedural"``, a file, or an array."""
    if isinstance(texture, np.ndarray):
        if texture.ndim != 2 or min(texture.shape) < 16:
            raise ValueError(f"the texture must be a 2-D grey image of at least 16 x 16, got shape {texture.shape}")
        return np.asarray(texture, float), "array"
    return load_texture(texture), str(texture)


def _frames(tex, design: SensorDesign, u: float, v: float, n: int, rng):
    """``n`` frames of the design at (u, v) on random positions of the texture, with their seeded noise."""
    sensor = design.sensor()
    th, tw = tex.shape
    for _ in range(n):
        origin = (float(rng.uniform(0, tw)), float(rng.uniform(0, th)))
        yield render_frame(tex, sensor, MotionState(u=u, v=v, origin=origin), rng=rng)


def _slip_var(cov, u: float, v: float) -> float:
    """Variance of the slip angle atan2(v, u) (rad^2) from the covariance of (u, v)."""
    r2 = u * u + v * v
    if r2 <= 0:
        return math.nan
    g = np.array([-v / r2, u / r2])
    return float(g @ cov @ g)


def bound_table(design: SensorDesign, texture, speeds, *, v: float = 0.0, frames: int = 3, seed: int = 0):
    """The Cramer-Rao bound's sigma of u, v and the slip angle (deg) at each speed: quick, no estimation.

    The frames of speed ``j`` come from the seed ``(seed, j)``, the same
    positions and noise for every design (common random numbers: designs
    compare with less noise). Returns an array of shape (len(speeds), 3).
    """
    tex, _ = resolve_texture(texture)
    out = np.full((len(speeds), 3), np.nan)
    for j, u in enumerate(speeds):
        covs = [fisher_bound(f, design.vc, u, v, design.half_stroke, stroke=design.stroke_model)
                for f in _frames(tex, design, float(u), v, frames, np.random.default_rng([seed, j]))]
        out[j] = _bound_sigmas(covs, float(u), v)
    return out


def _bound_sigmas(covs, u: float, v: float) -> np.ndarray:
    """RMS over frames of the bound's sigmas (u, v, slip in degrees): the root of the mean variance."""
    ok = [c for c in covs if np.all(np.isfinite(c))]
    if not ok:
        return np.full(3, np.inf)
    c = np.mean(ok, axis=0)
    return np.array([math.sqrt(c[0, 0]), math.sqrt(c[1, 1]), math.degrees(math.sqrt(max(_slip_var(c, u, v), 0.0)))])


def _measure_speed(tex, design: SensorDesign, u: float, v: float, frames: int, rng, estimator: Estimator) -> dict:
    """Render ``frames`` frames at (u, v), bound and estimate each: the per-frame errors and bounds."""
    errs, covs, valid = [], [], 0
    for frame in _frames(tex, design, u, v, frames, rng):
        covs.append(fisher_bound(frame, design.vc, u, v, design.half_stroke, stroke=design.stroke_model))
        estimator.reset()  # every frame seen alone
        r = estimator.estimate(frame)
        if r.valid:
            valid += 1
            errs.append((r.u - u, r.v - v, math.atan2(r.v, r.u) - math.atan2(v, u) if u > 0 else math.nan))
    return dict(errors=np.array(errs).reshape(-1, 3), covs=covs, valid=valid, frames=frames)


def efficiency(measured) -> tuple[float, float]:
    """The estimator's RMS error over the bound for u and v, pooled over speeds.

    The mean over speeds of (mean squared error / mean bound variance), its
    root: each speed counts alike, whatever its sigma's size.
    """
    ratios = []
    for m in measured:
        e = m["errors"]
        ok = [c for c in m["covs"] if np.all(np.isfinite(c))]
        if e.shape[0] < 2 or not ok:
            continue
        c = np.mean(ok, axis=0)
        ratios.append((np.mean(e[:, 0] ** 2) / c[0, 0], np.mean(e[:, 1] ** 2) / c[1, 1]))
    if not ratios:
        return math.nan, math.nan
    r = np.mean(ratios, axis=0)
    return float(math.sqrt(r[0])), float(math.sqrt(r[1]))


def predict(design: SensorDesign, texture, speeds, *, v: float = 0.0, frames: int = 16, seed: int = 0,
            progress=None) -> DesignPrediction:
    """Predict what the design measures on the texture at each speed: the estimator's sigmas and the bound.

    Parameters
    ----------
    design : SensorDesign
    texture : str, path or ndarray
        The road: a bundled texture's name, ``"procedural"``, a photo at the
        sensor's scale, or a grey array.
    speeds : sequence of float
        The speeds u (>= 0) to predict, in the design's unit.
    v : float
        The lateral speed at every u.
    frames : int
        Frames rendered at each speed (more: a tighter figure).
    seed : int
        Seed of the positions on the texture and of the noise; speed ``j``
        draws from ``(seed, j)``.
    progress : callable, optional
        Wraps the speeds' iteration (a progress bar).

    Returns
    -------
    DesignPrediction

    Examples
    --------
    >>> d = SensorDesign(vc=25.0, half_stroke=40.0, noise_sigma=2.0)
    >>> p = predict(d, "polyhaven_asphalt_02", [40.0], frames=4, seed=1)
    >>> pt = p.points[0]
    >>> bool(0 < pt.crb_u < pt.sigma_u < 0.05 * pt.u), pt.valid_share
    (True, 1.0)
    """
    speeds = [float(u) for u in speeds]
    if not speeds:
        raise ValueError("give at least one speed")
    if any(not (u >= 0 and math.isfinite(u)) for u in speeds):
        raise ValueError(f"speeds must be finite and >= 0, got {speeds}")
    if frames < 2:
        raise ValueError(f"frames must be at least 2, got {frames}")
    t0 = time.perf_counter()
    tex, name = resolve_texture(texture)
    est = Estimator(design.vc, speed_unit=design.speed_unit, stroke=design.stroke_model)
    it = range(len(speeds)) if progress is None else progress(range(len(speeds)))
    measured = [_measure_speed(tex, design, speeds[j], v, frames, np.random.default_rng([seed, j]), est) for j in it]
    ku, kv = efficiency(measured)
    points = tuple(_point(u, v, m, ku, kv) for u, m in zip(speeds, measured))
    return DesignPrediction(design, name, points, ku, kv, frames, seed, time.perf_counter() - t0)


def _point(u: float, v: float, m: dict, ku: float, kv: float) -> SpeedPrediction:
    crb = _bound_sigmas(m["covs"], u, v)
    e = m["errors"]
    nan = math.nan
    rms, bias = np.full(3, nan), np.full(3, nan)
    if e.shape[0]:
        rms[:2], bias[:2] = np.sqrt(np.mean(e[:, :2] ** 2, axis=0)), e[:, :2].mean(axis=0)
        if u > 0:
            rms[2] = math.sqrt(float(np.mean(e[:, 2] ** 2)))
    k_slip = math.hypot(ku, kv) / math.sqrt(2.0)  # the slip angle mixes both
    return SpeedPrediction(
        u=u, v=v, sigma_u=float(crb[0] * ku), sigma_v=float(crb[1] * kv), sigma_slip=float(crb[2] * k_slip),
        crb_u=float(crb[0]), crb_v=float(crb[1]), crb_slip=float(crb[2]),
        rms_u=float(rms[0]), rms_v=float(rms[1]), rms_slip=float(math.degrees(rms[2])),
        bias_u=float(bias[0]), bias_v=float(bias[1]), valid_share=m["valid"] / m["frames"], frames=m["frames"])
