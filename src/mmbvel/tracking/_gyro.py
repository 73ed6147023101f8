"""The gyro's yaw rate at the frame times, with gaps in the log found and flagged rather than hidden.

A dropped gyro stretch is bridged by linear interpolation (the best guess
without a model of the manoeuvre), and every frame that falls in one is
reported, so that nobody mistakes a bridged heading for a measured one. A
missing rate is never replaced by zero: that would silently straighten a
turn.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["GyroGap", "GyroInterpolator", "find_gyro_gaps"]


@dataclass(frozen=True)
class GyroGap:
    """A stretch of time the gyro log does not cover.

    Attributes
    ----------
    start, end : float
        The gap's bounds in seconds: the last sample before it and the first
        after it; -inf / +inf for the times before the log starts or after
        it ends.
    kind : str
        ``"gap"`` (between two samples), ``"before"`` or ``"after"`` (outside
        the log's time span).
    """

    start: float
    end: float
    kind: str

    def describe(self) -> str:
        """A short phrase for warnings."""
        if self.kind == "before":
            return f"before the gyro log starts (t = {self.end:.3f} s); yaw rate held at its first sample"
        if self.kind == "after":
            return f"after the gyro log ends (t = {self.start:.3f} s); yaw rate held at its last sample"
        return (f"in a {self.end - self.start:.3f} s gap of the gyro log "
                f"(t = {self.start:.3f} to {self.end:.3f} s); bridged by linear interpolation")


def find_gyro_gaps(t, *, max_gap_periods: float = 3.0) -> list[tuple[float, float]]:
    """Intervals between consecutive gyro samples longer than ``max_gap_periods`` typical periods.

    The typical period is the median sample spacing.

    Examples
    --------
    >>> find_gyro_gaps([0.0, 0.01, 0.02, 0.03, 0.2, 0.21])
    [(0.03, 0.2)]
    """
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        return []
    d = np.diff(t)
    period = float(np.median(d))
    idx = np.nonzero(d > max_gap_periods * period)[0]
    return [(float(t[i]), float(t[i + 1])) for i in idx]


class GyroInterpolator:
    """Yaw rate at any time from a gyro log, saying when that time is not covered by it.

    Parameters
    ----------
    t, yaw_rate : array_like
        The log: strictly increasing times (s, at least two samples) and
        yaw rates (rad/s, counter-clockwise positive), all finite.
    max_gap_periods : float
        A spacing longer than this many median periods is a gap.
    dropped : array_like of float, optional
        Times of samples taken out of the log (not finite, spikes:
        :func:`~mmbvel.tracking.clean_gyro`): the spacing around each is a
        gap however short.

    Attributes
    ----------
    period : float
        Median sample spacing, seconds.
    gaps : list of (float, float)
        The gaps found in the log.

    Examples
    --------
    >>> g = GyroInterpolator([0.0, 0.01, 0.02, 0.1, 0.11], [0.0, 0.0, 0.1, 0.5, 0.5])
    >>> rate, gap = g(0.06)
    >>> round(rate, 6), gap.kind
    (0.3, 'gap')
    >>> g(0.005)
    (0.0, None)
    """

    def __init__(self, t, yaw_rate, *, max_gap_periods: float = 3.0, dropped=()):
        t = np.asarray(t, dtype=float)
        r = np.asarray(yaw_rate, dtype=float)
        if t.ndim != 1 or t.shape != r.shape:
            raise ValueError("t and yaw_rate must be 1-D arrays of the same length")
        if t.size < 2:
            raise ValueError(f"a gyro log needs at least two samples, got {t.size}")
        if not np.all(np.isfinite(t)):
            raise ValueError(f"gyro time on sample {int(np.nonzero(~np.isfinite(t))[0][0])} is not finite")
        if not np.all(np.isfinite(r)):
            raise ValueError(f"gyro yaw_rate on sample {int(np.nonzero(~np.isfinite(r))[0][0])} is not finite")
        if np.any(np.diff(t) <= 0):
            raise ValueError("gyro times must increase")
        if not max_gap_periods > 1:
            raise ValueError(f"max_gap_periods must exceed 1, got {max_gap_periods!r}")
        self.t, self.yaw_rate = t, r
        self._t_list, self._rate_list = t.tolist(), r.tolist()  # a frame's look-up in Python floats: no numpy calls
        self.max_gap_periods = float(max_gap_periods)
        self.period = float(np.median(np.diff(t)))
        self.gaps = find_gyro_gaps(t, max_gap_periods=max_gap_periods)
        self._limit = self.max_gap_periods * self.period
        d = np.asarray(dropped, dtype=float).ravel()
        self._dropped = np.sort(d[np.isfinite(d)])
        self._dropped_list = self._dropped.tolist()
        for a in self._dropped:
            i = int(np.searchsorted(t, a))
            if 0 < i < t.size and (float(t[i - 1]), float(t[i])) not in self.gaps:
                self.gaps.append((float(t[i - 1]), float(t[i])))
        self.gaps.sort()

    @property
    def span(self) -> tuple[float, float]:
        """First and last sample time."""
        return float(self.t[0]), float(self.t[-1])

    def __call__(self, t: float):
        """Yaw rate at time t and the :class:`GyroGap` it falls in (None when covered).

        Returns
        -------
        rate : float
            Linearly interpolated yaw rate, held at the end samples outside
            the log.
        gap : GyroGap or None
        """
        t = float(t)
        ts, rates = self._t_list, self._rate_list
        # a tiny tolerance: frame and gyro clocks that share the start must not flag frame 0
        eps = 1e-9 * max(1.0, abs(t))
        if t < ts[0] - eps:
            return rates[0], GyroGap(-math.inf, ts[0], "before")
        if t > ts[-1] + eps:
            return rates[-1], GyroGap(ts[-1], math.inf, "after")
        i = bisect.bisect_right(ts, t) - 1
        i = min(max(i, 0), len(ts) - 2)
        t0, t1 = ts[i], ts[i + 1]
        r0, r1 = rates[i], rates[i + 1]
        w = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
        rate = r0 + w * (r1 - r0)
        gap = None
        if t0 + eps < t < t1 - eps:
            dropped = self._dropped_list
            j = bisect.bisect_right(dropped, t0)
            if t1 - t0 > self._limit or (j < len(dropped) and dropped[j] < t1):
                gap = GyroGap(t0, t1, "gap")
        return rate, gap
