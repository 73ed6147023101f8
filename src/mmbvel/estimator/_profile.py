"""The angular profile of the whitened spectrum: its peaks, the ridges' seed directions, rivals to them.

The profile is the mean whitened power along each direction
(:func:`~mmbvel.estimator._spectrum.angular_profile`); both ridges of a V
stand out of it as peaks, one each side of theta = 0 (the up-stroke's at
theta < 0). ``ridge`` and ``spectral-fit`` search the ridge points only near
those peaks, and call a frame ambiguous when another direction is nearly as
strong as a ridge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._config import RidgeConfig

__all__ = ["Peaks", "profile_peaks", "profile_contrast", "seed_directions", "ambiguity", "rival_directions", "profile_ridge", "median"]


_RIDGE_DEFAULTS = RidgeConfig()


def median(x: np.ndarray) -> float:
    """Median of a small 1-D array (np.partition; np.median's overhead dominates here)."""
    n = x.size
    h = n // 2
    if n % 2:
        return float(np.partition(x, h)[h])
    p = np.partition(x, (h - 1, h))
    return 0.5 * float(p[h - 1] + p[h])


def profile_contrast(profile: np.ndarray) -> float:
    """Peak of the angular profile over its median: 1 for a spectrum with no ridges."""
    med = median(profile)
    return float(profile.max()) / med if med > 0 else 0.0


def _smooth_circular(x: np.ndarray, sigma_bins: float) -> np.ndarray:
    n = x.size
    r = int(math.ceil(3 * sigma_bins))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma_bins) ** 2)
    k /= k.sum()
    xp = np.concatenate([x[-r:], x, x[:r]])
    return np.convolve(xp, k, mode="valid")[:n]


@dataclass(frozen=True)
class Peaks:
    """An angular profile smoothed by 0.5 degrees, its median and its local maxima (shared by the seeds and checks)."""

    sm: np.ndarray
    base: float
    maxima: np.ndarray  # indices of the local maxima of sm
    dth: float


def profile_peaks(profile, theta: np.ndarray) -> Peaks:
    """The :class:`Peaks` of an angular profile sampled at directions ``theta`` (a Peaks is returned as it is)."""
    if isinstance(profile, Peaks):
        return profile
    dth = float(theta[1] - theta[0])
    sm = _smooth_circular(profile, max(1.0, math.radians(0.5) / dth))
    base = median(sm)
    # local maxima of the circular profile: above the left neighbour, not below the right one
    left = np.concatenate([sm[-1:], sm[:-1]])
    right = np.concatenate([sm[1:], sm[:1]])
    is_max = (sm > left) & (sm >= right)
    return Peaks(sm=sm, base=base, maxima=np.nonzero(is_max)[0], dth=dth)


def seed_directions(profile, theta: np.ndarray, *, exclude_zero: float = 0.0, cfg: RidgeConfig = _RIDGE_DEFAULTS):
    """The two ridge directions (and search half-widths) from the angular profile.

    The up-stroke ridge lies at theta < 0, the return stroke's at theta > 0.
    Returns None when the profile has a single peak away from theta = 0 (a
    single blur direction: no modulation). ``exclude_zero`` ignores peaks
    within that angle of theta = 0 (and then never returns the merged pair
    of a crawl).
    """
    pk = profile_peaks(profile, theta)
    sm, base, dth = pk.sm, pk.base, pk.dth
    # local maxima with prominence
    idx = pk.maxima[sm[pk.maxima] > base * 1.15]
    if idx.size == 0:
        return None
    # Painted edges along the driving direction put a line on the omega_y axis (theta = +-90 deg),
    # where no measurable V has its ridges: seeds come only from inside that.
    idx = idx[np.abs(theta[idx]) <= cfg.seed_max_theta]
    if idx.size == 0:
        return None
    if exclude_zero > 0:
        # the V beside a line at theta = 0 must still stand out against that line (zebra stripes),
        # unlike speckle bumps beside the merged ridge of a crawl
        top_all = float(sm[idx].max())
        idx = idx[(np.abs(theta[idx]) >= exclude_zero) & (sm[idx] - base >= cfg.alt_relative * (top_all - base))]
        if idx.size == 0:
            return None
    # both strokes carry equal energy: a bump far below the strongest peak is not the other ridge
    top = float(sm[idx].max())
    idx = idx[sm[idx] - base >= cfg.seed_relative * (top - base)]
    neg = [i for i in idx if theta[i] < 0]
    pos = [i for i in idx if theta[i] >= 0]
    if (not neg or not pos) and exclude_zero > 0:
        return None
    if not neg or not pos:
        # one peak only: a merged pair at standstill/crawl straddles theta = 0
        i = int(idx[np.argmax(sm[idx])])
        if abs(theta[i]) > math.radians(6.0):
            return None
        w = _peak_halfwidth(sm, i, base) * dth + math.radians(4.0)
        return [(-0.5 * w, 0.5 * w), (0.5 * w, 0.5 * w)]
    i1 = max(neg, key=lambda i: sm[i])
    i2 = max(pos, key=lambda i: sm[i])
    # reject a single ridge seen across the +-90 degree wrap as two
    sep = abs(theta[i2] - theta[i1])
    if min(sep, math.pi - sep) < math.radians(1.0):
        return None
    out = []
    for i in (i1, i2):
        hw = _peak_halfwidth(sm, i, base) * dth
        out.append((float(theta[i]), float(min(max(1.5 * hw, math.radians(2.0)), math.radians(20.0)))))
    return out


def ambiguity(profile, theta: np.ndarray, ridges, *, cfg: RidgeConfig = _RIDGE_DEFAULTS) -> float:
    """Height of the strongest rival direction on a ridge's side of the profile, over that ridge's (worst ridge).

    Rivals are local maxima of the smoothed profile more than 3 degrees from
    the ridge, within ``cfg.seed_max_theta`` (84 degrees) and at least 3
    degrees from theta = 0 (a line there is zebra stripes, which the seeds
    handle); heights above the profile's median.
    """
    return max((rel for _, rel in _strongest_rivals(profile_peaks(profile, theta), theta, ridges, cfg)),
               default=0.0)


def rival_directions(profile, theta: np.ndarray, ridges, level: float, *, cfg: RidgeConfig = _RIDGE_DEFAULTS):
    """The strongest rival direction on each ridge's side of the profile that stands ``level`` of that ridge's height.

    Rivals as :func:`ambiguity` takes them. Returns one entry per ridge of
    ``ridges`` (directions, radians): ``(theta, half_width)`` of the rival
    (its peak's half-width at half height, radians), or None where no rival
    stands that high.
    """
    pk = profile_peaks(profile, theta)
    out = []
    for i, rel in _strongest_rivals(pk, theta, ridges, cfg):
        out.append((float(theta[i]), _peak_halfwidth(pk.sm, i, pk.base) * pk.dth) if rel >= level else None)
    return out


def _strongest_rivals(pk: Peaks, theta: np.ndarray, ridges, cfg: RidgeConfig):
    """Per ridge, its strongest rival's index in ``theta`` and height over the ridge's (-1 and 0 when none)."""
    sm, base, idx = pk.sm, pk.base, pk.maxima
    t_all = theta[idx]
    idx = idx[(np.abs(t_all) <= cfg.seed_max_theta) & (np.abs(t_all) > math.radians(3.0))]
    out = []
    for t in ridges:
        j = int(np.argmin(np.abs(theta - t)))
        h = float(sm[max(j - 2, 0):j + 3].max()) - base
        rivals = idx[(np.sign(theta[idx]) == np.sign(t)) & (np.abs(theta[idx] - t) > math.radians(3.0))]
        if rivals.size and h > 0:
            i = int(rivals[np.argmax(sm[rivals])])
            out.append((i, (float(sm[i]) - base) / h))
        else:
            out.append((-1, 0.0))
    return out


def profile_ridge(peaks: Peaks, theta: np.ndarray, lo: float, hi: float, pw: np.ndarray, cfg: RidgeConfig):
    """A ridge's direction from the angular profile where too few ridge points stand out (a noisy frame).

    The strongest local maximum of the smoothed profile within the window
    ``(lo, hi)``, if it is ``cfg.profile_seed_min`` times the median; its
    slope ``gamma = tan(theta)``, a sigma of its half-width, and its height
    (the median of the points ``pw`` there are, if any). None if no peak.
    """
    pk = peaks
    th = theta
    idx = pk.maxima[(th[pk.maxima] >= lo) & (th[pk.maxima] <= hi) & (pk.sm[pk.maxima] >= pk.base * cfg.profile_seed_min)]
    if idx.size == 0:
        return None
    i = int(idx[np.argmax(pk.sm[idx])])
    g = math.tan(float(th[i]))
    hw = max(_peak_halfwidth(pk.sm, i, pk.base) * pk.dth, math.radians(1.0))
    return g, (1.0 + g * g) * hw, (median(pw) if pw.size else float(pk.sm[i]))


def _peak_halfwidth(sm: np.ndarray, i: int, base: float) -> float:
    """Half-width (bins) of a circular profile's peak at its half height above base."""
    n = sm.size
    level = base + 0.5 * (sm[i] - base)
    lo = 0
    while lo < n // 4 and sm[(i - lo - 1) % n] > level:
        lo += 1
    hi = 0
    while hi < n // 4 and sm[(i + hi + 1) % n] > level:
        hi += 1
    return 0.5 * (lo + hi) + 0.5
