"""What to build: the stroke speed, the half-stroke, the frame size and a voice coil's schedule vc(u).

Every search scores candidates with the Cramer-Rao bound on rendered frames
(:func:`~mmbvel.design.bound_table`, a few frames per speed, the same
positions and noise for every candidate) times the estimator's efficiency
measured by :func:`~mmbvel.design.predict` on the design itself: the bound
needs no estimation and tracks the estimator's RMS error closely (``mmbvel
bench design``). The fixed-vc pick is then checked on frames rendered and
estimated (:func:`recommend`): a candidate whose frames do not all come out
valid gives way to the next.

The cost is the worst relative error ``max_u sigma_u / u`` over the speeds
(the paper's eq. 21 is its first-order form, smallest at vc = u for one
speed, eq. 22). The half-stroke H (px) stays fixed when vc changes, so the
exposure ``T = 2 H / (vc scale)`` follows it; a V flatter than 80 degrees
(u > 5.7 vc at v = 0) is out of reach of the estimator's ridge seeds and not
considered.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._predict import DesignPrediction, SensorDesign, bound_table, predict, worst_relative

__all__ = ["VcSearch", "HalfStrokeRow", "SizeRow", "Recommendation", "search_vc", "half_stroke_tradeoff",
           "smallest_size", "recommend", "MAX_V_ANGLE_DEG"]

#: the flattest V arm (from the omega_y axis of the spectrum, degrees) a candidate may have
MAX_V_ANGLE_DEG = 80.0


@dataclass(frozen=True)
class VcSearch:
    """The stroke speeds tried and their predicted sigma_u at every speed.

    ``sigma_u[i, j]``: vc ``grid[i]`` at speed ``speeds[j]`` (inf where the
    candidate is out of reach); ``best``: the vc of smallest worst relative
    error; ``schedule``: each speed's best vc (a voice coil's vc(u)) and
    ``schedule_sigma_u`` its sigma_u.
    """

    grid: np.ndarray
    speeds: np.ndarray
    sigma_u: np.ndarray
    sigma_v: np.ndarray
    best: float
    best_worst: float
    schedule: np.ndarray
    schedule_sigma_u: np.ndarray
    schedule_sigma_v: np.ndarray

    @property
    def worst(self) -> np.ndarray:
        """The worst relative error of each candidate vc."""
        return np.array([worst_relative(self.speeds, s) for s in self.sigma_u])

    def worst_at(self, vc: float) -> float:
        """The worst relative error of the grid's vc nearest ``vc``."""
        return float(self.worst[int(np.argmin(np.abs(np.log(self.grid / vc))))])

    @property
    def schedule_worst(self) -> float:
        """The worst relative error of the schedule."""
        return worst_relative(self.speeds, self.schedule_sigma_u)

    @property
    def gain(self) -> float:
        """How many times smaller the schedule's worst relative error is than the best fixed vc's."""
        return self.best_worst / self.schedule_worst


@dataclass(frozen=True)
class HalfStrokeRow:
    """One half-stroke of the trade-off: its exposure, the longest blur along x, the predicted worst errors."""

    half_stroke: float
    exposure: float
    blur_px: float
    worst_u: float
    worst_v: float


@dataclass(frozen=True)
class SizeRow:
    """One frame size: its predicted worst relative error of u."""

    shape: tuple[int, int]
    worst_u: float


@dataclass(frozen=True)
class Recommendation:
    """Everything :func:`recommend` found; ``check`` is the recommended fixed-vc design rendered and estimated."""

    vc: VcSearch
    half_strokes: tuple[HalfStrokeRow, ...]
    sizes: tuple[SizeRow, ...]
    smallest: tuple[int, int] | None
    target_u: float | None
    check: DesignPrediction | None
    efficiency: tuple[float, float]
    frames: int = 3


def _reachable(design: SensorDesign, speeds, v: float) -> bool:
    """Whether every speed's V arms stay within :data:`MAX_V_ANGLE_DEG` of the omega_x axis's normal."""
    lim = math.radians(MAX_V_ANGLE_DEG)
    return all(max(math.atan2(u, abs(design.vc + v)), math.atan2(u, abs(v - design.vc))) <= lim for u in speeds)


def _candidate(design: SensorDesign, **changes) -> SensorDesign | None:
    """The design with ``changes``, or None when it cannot be built (the exposure too long, the stroke too large)."""
    try:
        return design.with_(**changes)
    except ValueError:
        return None


def _refine_log(grid, cost) -> float:
    """The minimum of ``cost`` over the log-spaced ``grid``, refined by a parabola through the best and its neighbours."""
    i = int(np.argmin(cost))
    if 0 < i < len(grid) - 1 and np.all(np.isfinite(cost[i - 1:i + 2])):
        x = np.log(grid[i - 1:i + 2])
        a, b, _ = np.polyfit(x, np.log(cost[i - 1:i + 2]), 2)
        if a > 0:
            return float(np.exp(np.clip(-b / (2 * a), x[0], x[2])))
    return float(grid[i])


def search_vc(design: SensorDesign, texture, speeds, *, efficiency=(1.0, 1.0), v: float = 0.0, grid=None,
              frames: int = 3, seed: int = 0, progress=None) -> VcSearch:
    """The stroke speed that minimises the worst relative error of u over ``speeds``, and each speed's own best.

    Parameters
    ----------
    design : SensorDesign
        The design whose other settings (half-stroke, camera) stay.
    texture : str, path or ndarray
    speeds : sequence of float
        Speeds u > 0.
    efficiency : (float, float)
        The estimator's RMS error over the bound for u and v (from :func:`~mmbvel.design.predict`).
    grid : sequence of float, optional
        The vc to try; by default 15 log-spaced from half the lowest speed
        (at least a twentieth of the highest) to 1.5 times the highest; the
        design's own vc is always added.
    frames : int
        Frames per speed and candidate for the bound.

    Returns
    -------
    VcSearch
    """
    speeds = np.asarray([u for u in speeds if u > 0], float)
    if not speeds.size:
        raise ValueError("the vc search needs speeds above 0")
    if grid is None:
        lo = max(speeds.min(), speeds.max() / 20.0) / 2.0
        grid = np.geomspace(lo, 1.5 * speeds.max(), 15)
    grid = np.unique(np.append(np.asarray(grid, float), design.vc))  # the design's own vc, on the same scale
    su = np.full((grid.size, speeds.size), np.inf)
    sv = np.full_like(su, np.inf)
    it = range(grid.size) if progress is None else progress(range(grid.size))
    for i in it:
        cand = _candidate(design, vc=float(grid[i]))
        if cand is None:
            continue
        reach = np.array([_reachable(cand, [u], v) for u in speeds])
        if not reach.any():
            continue
        b = bound_table(cand, texture, speeds[reach], v=v, frames=frames, seed=seed)
        su[i, reach], sv[i, reach] = b[:, 0] * efficiency[0], b[:, 1] * efficiency[1]
    worst = np.array([worst_relative(speeds, s) for s in su])
    best_i = int(np.argmin(worst))
    best = _refine_log(grid, worst) if np.isfinite(worst[best_i]) else math.nan
    if math.isfinite(best) and abs(math.log(best / grid[best_i])) > 1e-9:
        # the refined vc's own figure (the grid's neighbours bracket it)
        cand = _candidate(design, vc=best)
        if cand is None or not _reachable(cand, speeds, v):
            best = float(grid[best_i])
    rel = su / speeds[None, :]
    sched_i = np.argmin(rel, axis=0)
    schedule = np.array([_refine_log(grid, rel[:, j]) for j in range(speeds.size)])
    cols = np.arange(speeds.size)
    return VcSearch(grid, speeds, su, sv, float(best), float(worst[best_i]), schedule, su[sched_i, cols],
                    sv[sched_i, cols])


def half_stroke_tradeoff(design: SensorDesign, texture, speeds, *, efficiency=(1.0, 1.0), v: float = 0.0,
                         factors=(0.5, 0.75, 1.0, 1.5, 2.0), frames: int = 3, seed: int = 0) -> tuple[HalfStrokeRow, ...]:
    """The design's half-stroke times each of ``factors`` (vc kept, so the exposure scales with it): worst errors.

    A longer stroke draws longer, finer-sloped ridges, but each arm of the V
    then holds fewer independent samples of the texture across it, and the
    ground moves further during the exposure (``blur_px``, the travel along
    x at the highest speed). Designs that cannot be built (a stroke over half
    the rows, an exposure beyond the frame period) are left out.
    """
    rows = []
    speeds = [float(u) for u in speeds if u > 0]
    for k in factors:
        cand = _candidate(design, half_stroke=design.half_stroke * k)
        if cand is None:
            continue
        b = bound_table(cand, texture, speeds, v=v, frames=frames, seed=seed)
        rows.append(HalfStrokeRow(cand.half_stroke, cand.exposure, 2.0 * cand.half_stroke * max(speeds) / cand.vc,
                                  worst_relative(speeds, b[:, 0] * efficiency[0]),
                                  float(np.max(b[:, 1]) * efficiency[1])))
    return tuple(rows)


#: frame sizes tried for the smallest that meets a target: the design's scaled by these
SIZE_FACTORS = (0.375, 0.5, 0.625, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5)


def smallest_size(design: SensorDesign, texture, speeds, target_u: float, *, efficiency=(1.0, 1.0), v: float = 0.0,
                  factors=SIZE_FACTORS, frames: int = 2, seed: int = 0) -> tuple[tuple[SizeRow, ...], tuple | None]:
    """The smallest frame (the design's aspect, the same half-stroke in px) whose worst sigma_u / u meets ``target_u``.

    ``target_u`` is a fraction (0.003 for 0.3 %). Sizes are tried from
    small to large until one meets it; returns the rows tried and the
    smallest shape that meets it (None if none does).
    """
    if not target_u > 0:
        raise ValueError(f"the target must be positive, got {target_u!r}")
    speeds = [float(u) for u in speeds if u > 0]
    rows, found = [], None
    r0, c0 = design.shape
    for k in factors:
        shape = (int(2 * round(r0 * k / 2)), int(2 * round(c0 * k / 2)))
        cand = _candidate(design, shape=shape)
        if cand is None:
            continue
        b = bound_table(cand, texture, speeds, v=v, frames=frames, seed=seed)
        worst = worst_relative(speeds, b[:, 0] * efficiency[0])
        rows.append(SizeRow(shape, worst))
        if worst <= target_u:
            found = shape
            break
    return tuple(rows), found


def recommend(design: SensorDesign, texture, speeds, *, prediction: DesignPrediction, v: float = 0.0,
              target_u: float | None = None, frames: int = 3, check_frames: int = 8, seed: int = 0,
              progress=None) -> Recommendation:
    """The searches of this module for one design, texture and speed range, the vc pick checked on rendered frames.

    ``prediction`` is the design's own (:func:`~mmbvel.design.predict`):
    its efficiency scales the bound. The best fixed vc is rendered and
    estimated (``check_frames`` a speed); if any speed's frames do not all
    come out valid, the next best candidate of the grid is checked, up to
    three.
    """
    eff = (prediction.efficiency_u, prediction.efficiency_v)
    if not all(math.isfinite(e) and e > 0 for e in eff):
        eff = (1.0, 1.0)  # no valid frame to measure it: the bound alone
    pos = [float(u) for u in speeds if u > 0]
    vcs = search_vc(design, texture, pos, efficiency=eff, v=v, frames=frames, seed=seed, progress=progress)
    check = None
    order = [vcs.best] + [float(vcs.grid[i]) for i in np.argsort(vcs.worst) if vcs.grid[i] != vcs.best]
    for vc in order[:3]:
        cand = _candidate(design, vc=vc)
        if cand is None or not math.isfinite(vc):
            continue
        check = predict(cand, texture, pos, v=v, frames=check_frames, seed=seed + 1)
        if min(p.valid_share for p in check.points) >= 1.0:
            break
    if check is not None and check.design.vc != vcs.best:
        vcs = _with_best(vcs, check.design.vc)
    hs = half_stroke_tradeoff(design, texture, pos, efficiency=eff, v=v, frames=frames, seed=seed)
    sizes, smallest = ((), None)
    if target_u is not None:
        sizes, smallest = smallest_size(design, texture, pos, target_u, efficiency=eff, v=v, seed=seed)
    return Recommendation(vcs, hs, sizes, smallest, target_u, check, eff, frames)


def _with_best(vcs: VcSearch, vc: float) -> VcSearch:
    """The search with another grid point as its pick (the best's frames were not all valid)."""
    from dataclasses import replace

    i = int(np.argmin(np.abs(vcs.grid - vc)))
    return replace(vcs, best=float(vcs.grid[i]), best_worst=float(vcs.worst[i]))
