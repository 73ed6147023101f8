"""A standstill told from the frames themselves: the cue for a zero-velocity update mid-drive.

At a standstill the V collapses onto one line and a frame cannot tell u
from a little more than its noise: u >= 0, so the noise folds onto it and
the estimator reads u of about 1.5 sigma_u (0.05-0.13 m/s with vc at
6.9 m/s), and v, not defined there, with a sigma of 1-2 m/s. The filter
would carry that into the path (2.8 m over a 10 s stop). A short window of
frames tells it apart from a crawl: at a standstill their mean u stays
under twice their mean sigma_u, a crawl of 0.2 m/s reads over three times.
"""

from __future__ import annotations

from collections import deque

__all__ = ["StandstillDetector"]


class StandstillDetector:
    """Whether the vehicle stands still, from each valid frame's own u and sigma_u.

    A standstill begins once the last ``frames`` valid frames' mean u is
    under ``ratio`` times their mean sigma_u and under ``max_share`` of vc;
    it ends at the first frame whose u exceeds ``leave`` sigmas (moving
    off: a new one then needs a whole window of quiet frames), or once the
    window's mean u is no longer under ``ratio`` of its mean sigma_u.

    Parameters
    ----------
    vc : float
        The sensor's vc, in the unit of u.
    frames : int
        The window (default 15: half a second at 30 frames/s).
    ratio : float
        Default 2.0.
    leave : float
        Default 4.0.
    max_share : float
        Default 0.03 (0.21 m/s with vc at 6.9 m/s).

    Examples
    --------
    >>> d = StandstillDetector(6.944, frames=3)
    >>> [d.update(u, 0.06) for u in (0.09, 0.1, 0.08, 0.11, 0.6)]
    [False, False, True, True, False]
    """

    def __init__(self, vc: float, *, frames: int = 15, ratio: float = 2.0, leave: float = 4.0,
                 max_share: float = 0.03):
        if not (vc > 0 and frames >= 1 and ratio > 0 and leave > ratio and max_share > 0):
            raise ValueError("need vc > 0, frames >= 1, ratio > 0, leave > ratio and max_share > 0")
        self.vc = float(vc)
        self.frames = int(frames)
        self.ratio = float(ratio)
        self.leave = float(leave)
        self.max_share = float(max_share)
        self.still = False
        self._window: deque = deque(maxlen=self.frames)

    def reset(self) -> None:
        """Forget the frames seen (a gap in the stream)."""
        self.still = False
        self._window.clear()

    def update(self, u: float, sigma_u: float) -> bool:
        """A valid frame's u and sigma_u (the unit of vc); whether the vehicle stands still at it."""
        u, s = abs(float(u)), float(sigma_u)
        if not (s > 0):
            return self.still
        if u > self.leave * s:  # moving: a standstill needs a whole window of quiet frames again
            self.still = False
            self._window.clear()
            return False
        self._window.append((u, s))
        n = len(self._window)
        mean_u = sum(x for x, _ in self._window) / n
        mean_s = sum(y for _, y in self._window) / n
        quiet = mean_u < self.ratio * mean_s and mean_u < self.max_share * self.vc
        self.still = quiet and (self.still or n == self.frames)
        return self.still
