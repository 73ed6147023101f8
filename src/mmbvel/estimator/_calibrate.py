"""A cam's turn share from frames at a known speed: the calibration that ``stroke="cam", turn_share=...`` needs.

One frame tells a cam's turn share poorly (docs/accuracy.md), but the share
biases u steadily, by about -15 % of u per unit of share: too small a share
reads u fast, too large a one slow. So frames taken at a known speed (a
rolling road, a cruise at a GPS-measured speed) pin it: the share at which
the mean relative error of u crosses zero. On 13 simulated cam streams of 30
frames each (noise 2-6, random phase, u 20-100 km/h) it came within 0.015 of
the true share on 11 and 0.025 on one, with sigmas of 0.007-0.02; the 13th,
with 7 valid frames, was 0.11 off with a sigma of 0.09.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from ._estimator import Estimator
from ._stroke import TRIANGLE, LockedCam, UnlockedCam, turn_fraction

__all__ = ["DEFAULT_SHARES", "TurnShareCalibration", "calibrate_turn_share"]

#: turn shares tried by default (a cam's turn lasts 0-30 % of the period)
DEFAULT_SHARES = (0.0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3)


@dataclass(frozen=True)
class TurnShareCalibration:
    """The result of :func:`calibrate_turn_share`.

    Attributes
    ----------
    turn_share : float or None
        Where the mean relative error of u crosses zero (linear between the
        two shares around the crossing); None when it does not cross within
        ``shares`` (``error`` says which way).
    sigma : float or None
        Its standard error, from the mean's standard error and the slope.
    shares : tuple of float
        The shares tried.
    bias : tuple of float
        Mean relative error of u, (u - u_true) / u_true, at each share
        (nan where no frame was valid).
    bias_sigma : tuple of float
        Standard error of each mean.
    valid : tuple of int
        Frames with a valid estimate at each share.
    n_frames : int
        Frames given.
    error : str or None
        Why there is no share.
    """

    turn_share: float | None
    sigma: float | None
    shares: tuple
    bias: tuple
    bias_sigma: tuple
    valid: tuple
    n_frames: int
    error: str | None = field(default=None)


def calibrate_turn_share(frames, vc: float, u_true, *, shares=DEFAULT_SHARES, locked: bool = False,
                         progress=None) -> TurnShareCalibration:
    """A cam's turn share from frames of known longitudinal speed.

    Every frame is estimated with ``Estimator(vc, stroke=UnlockedCam(s))``
    for each share ``s`` (about 35 ms a 256 x 192 frame and share here), or
    with ``locked``, for a cam locked to the exposure, ``Estimator(vc,
    stroke=LockedCam(s))`` (the triangle for 0; about 13 ms), and the share
    is where the mean relative error of u crosses zero.

    Parameters
    ----------
    frames : sequence of array_like
        Frames from the sensor (grey or colour), at least 10.
    vc : float
        Modulation speed, in the unit of ``u_true``.
    u_true : float or sequence of float
        The true longitudinal speed (one for all frames, or one per frame),
        > 0.1 vc: a crawl tells the share nothing.
    shares : sequence of float
        Turn shares to try, increasing, in [0, 0.45).
    locked : bool
        The stroke is locked to the exposure (every frame starts at the
        bottom of the stroke): calibrate the locked cam's model, which
        ``stroke=SHARE`` then runs.
    progress : callable, optional
        Wraps an iterable to show progress (e.g. ``tqdm.tqdm``).

    Returns
    -------
    TurnShareCalibration
    """
    frames = list(frames)
    if len(frames) < 10:
        raise ValueError(f"need at least 10 frames to calibrate a turn share, got {len(frames)}")
    u = np.asarray(u_true, dtype=float)
    if u.ndim == 0:
        u = np.full(len(frames), float(u))
    if u.shape != (len(frames),):
        raise ValueError(f"u_true must be one speed or one per frame ({len(frames)}), got {u.shape[0]}")
    if not np.all(np.isfinite(u)):
        raise ValueError("u_true must be finite")
    vc = float(vc)
    if not (np.all(u > 0.1 * vc)):
        raise ValueError(f"u_true must exceed 0.1 vc ({0.1 * vc:g}): at a crawl the V tells the turn share nothing")
    shares = tuple(turn_fraction(s, "each share", "a number") for s in shares)
    if len(shares) < 2 or any(b <= a for a, b in itertools.pairwise(shares)):
        raise ValueError(f"shares must be at least two increasing turn shares, got {shares!r}")
    bias, se, nvalid = [], [], []
    it = progress(shares) if progress else shares
    for s in it:
        est = Estimator(vc, stroke=(LockedCam(s) if s > 0 else TRIANGLE) if locked else UnlockedCam(s))
        rel = []
        for f, ut in zip(frames, u):
            est.reset()
            r = est.estimate(f)
            if r.valid:
                rel.append((r.u - ut) / ut)
        rel = np.asarray(rel)
        nvalid.append(int(rel.size))
        bias.append(float(rel.mean()) if rel.size else math.nan)
        se.append(float(rel.std(ddof=1) / math.sqrt(rel.size)) if rel.size > 1 else math.nan)
    out = {"shares": shares, "bias": tuple(bias), "bias_sigma": tuple(se), "valid": tuple(nvalid), "n_frames": len(frames)}
    b = np.asarray(bias)
    if not np.isfinite(b).all():
        return TurnShareCalibration(None, None, error="no valid estimate at some share: are these a modulated "
                                    "camera's frames, and is vc right?", **out)
    # u reads fast with too small a share and slow with too large a one: the first crossing downward
    for i in range(len(shares) - 1):
        if b[i] >= 0.0 > b[i + 1] or b[i] > 0.0 >= b[i + 1]:
            slope = (b[i + 1] - b[i]) / (shares[i + 1] - shares[i])
            share = shares[i] - b[i] / slope
            sigma = math.hypot(se[i], se[i + 1]) / math.sqrt(2.0) / abs(slope)
            return TurnShareCalibration(float(share), float(sigma), **out)
    way = "below" if b[0] < 0 else "above"
    return TurnShareCalibration(None, None, error=f"u reads {'slow' if b[0] < 0 else 'fast'} at every share: the "
                                f"turn share lies {way} the shares tried (or u_true or vc is off)", **out)
