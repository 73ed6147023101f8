"""A cam's turn share from the frames alone, by likelihood: no reference speed.

The turn share (the part of each stroke period the cam's rounded turns last)
is the sensor's, the same in every frame. A wrong share biases u by about
-13 % of u per unit of share error at any speed, so a reference speed cannot
tell it from a scale error of vc; but the spectrum's fit can: the model of
the right share explains the frames best. Every frame is fitted with a cam
of each share of a grid, all on one sample set per frame
(:meth:`Estimator.share_profile <mmbvel.estimator.Estimator.share_profile>`),
and the deviances summed over the frames peak at the share.

On 150 simulated 256 x 192 frames (u 4-25 m/s, noise 2-6 grey levels) the
share reads low, by 0.004-0.008 locked and 0.006-0.015 unlocked on an
asphalt texture and up to 0.023 on gravel, where sigma is 0.003-0.005: a
misfit of the model. It is not for fitting an unlocked cam's phase per
frame: with every frame's true phase held it comes out as low, and the
phase integrated out (a tempered log-sum-exp of the deviance over a phase
grid, or a Laplace-corrected profile) moves it by under 0.004. It depends on how freely the texture's
level follows the radius: with ``groups=4`` 256 x 192 frames read it closer
(mean error -0.003 over 32 trials, not -0.009; 28 within 0.01, not 18), but
a locked cam of share 0.1 on 59 frames of 128 x 96 reads 0.142 +- 0.010
with 4 groups, 0.099 +- 0.007 with 8, and 0.107, 0.125, 0.129 with 6, 16,
2: no one number suits every frame size, so the groups stay the estimate's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ._config import default_config
from ._estimator import Estimator
from ._stroke import turn_fraction

__all__ = ["LOCKED_SHARES", "MODEL_SIGMA", "UNLOCKED_SHARES", "TurnShareProfile", "turn_share_from_frames"]

#: the shares tried for a locked cam by default
LOCKED_SHARES = tuple(round(0.025 * k, 3) for k in range(13))
#: ...and for an unlocked cam, whose phase is fitted at every share: the same grid (one of 0.05 read 0.05 as
#: 0.053-0.059 on 60 frames of two drives, where 0.025 read 0.046-0.053: the likelihood is not a parabola over 0.1)
UNLOCKED_SHARES = LOCKED_SHARES
#: frames needed at least
MIN_FRAMES = 10
#: the share's model error, added in quadrature to the likelihood's sigma: over 32 simulated trials (150 frames of
#: 256 x 192 each, two textures, shares 0.05-0.2, locked and unlocked) the share came out 0.011 off (RMS, mostly low),
#: where the likelihood's own sigma said 0.003-0.005
MODEL_SIGMA = 0.01


@dataclass(frozen=True)
class TurnShareProfile:
    """The result of :func:`turn_share_from_frames`.

    Attributes
    ----------
    turn_share : float or None
        The share at which the summed likelihood peaks (the vertex of the
        parabola through the best share of the grid and its neighbours); 0
        when it peaks at the grid's first share 0 (a triangle, or a share
        too small to tell). None when there is none (``error`` says why).
    sigma : float or None
        Its standard error: the likelihood's (``sigma_likelihood``) and the
        model's misfit (:data:`MODEL_SIGMA`) in quadrature.
    shares : tuple of float
        The shares tried.
    deviance : tuple of float
        The deviance summed over the frames used at each share, relative to
        its largest (so 0 at the best share of the grid); twice the
        log-likelihood, untempered.
    n_frames : int
        Frames used: those whose fit held at every share.
    u_slope : float or None
        The mean relative change of u per unit of share, d ln u / d share,
        about the share found (negative: a larger share reads u slower).
    error : str or None
        Why there is no share.
    sigma_likelihood : float or None
        The likelihood's own standard error (see
        :func:`turn_share_from_frames`): the scatter from trial to trial,
        not the model's misfit.
    """

    turn_share: float | None
    sigma: float | None
    shares: tuple
    deviance: tuple
    n_frames: int
    u_slope: float | None
    error: str | None = field(default=None)
    sigma_likelihood: float | None = None


def turn_share_from_frames(frames, vc: float, *, locked: bool, shares=None, progress=None,
                           groups: int | None = None) -> TurnShareProfile:
    """A cam's turn share from its frames alone, where the summed likelihood over the frames peaks.

    Parameters
    ----------
    frames : sequence of array_like
        Frames from the sensor (grey or colour), at least 10; crawls and
        frames with no V are left out.
    vc : float
        Modulation speed (any unit: the share does not depend on it).
    locked : bool
        The stroke is locked to the exposure (:class:`~mmbvel.estimator.LockedCam`);
        else its phase is fitted at every share (:class:`~mmbvel.estimator.UnlockedCam`).
    shares : sequence of float, optional
        Turn shares to try, increasing, evenly spaced, in [0, 0.45); by default
        :data:`LOCKED_SHARES` or :data:`UNLOCKED_SHARES` (both in steps of 0.025).
    progress : callable, optional
        Wraps an iterable to show progress (``tqdm.tqdm``).
    groups : int, optional
        The fits' radial groups (``FitConfig.groups``); an estimate's (8) by default.

    Returns
    -------
    TurnShareProfile

    Notes
    -----
    Each frame's fits share one sample set, so the deviances of its shares
    differ by the share alone, and the frames' sum is twice the total
    log-likelihood l(s) as a function of the share (less a constant). The
    share is the vertex of the parabola through the best share of the grid
    and its two neighbours; at the grid's first share 0 the parabola through
    the first three, its vertex held to 0 or above. Where the three start at
    0 the parabola is one in the share's square (a turn moves the model as
    w^2 there). Its sigma is the larger
    of two: the curvature's, ``1 / sqrt(-l'')`` tempered by
    ``CamConfig.sigma_scale`` for the correlation of neighbouring spectrum
    bins (the frames' own misfit shows in it), and the sandwich estimate
    ``sqrt(sum_i g_i^2) / |l''|`` from each frame's slope g_i of its
    log-likelihood at the share (the frames are independent; it holds
    whatever the bins' correlation): ``sigma_likelihood``. ``sigma`` adds
    the model's misfit, :data:`MODEL_SIGMA`, in quadrature. ``u_slope`` is each frame's change of
    ln(u / vc) across the two shares about the peak, averaged.

    On 150 simulated 256 x 192 frames it takes about 11 s locked, 30 s
    unlocked here; its trials agree to 0.001-0.004, as ``sigma_likelihood``
    says, but it reads the share low by 0.004-0.023 (see the module's
    docstring), which ``sigma`` covers.
    """
    frames = list(frames)
    if len(frames) < MIN_FRAMES:
        raise ValueError(f"need at least {MIN_FRAMES} frames to learn a turn share from them, got {len(frames)}")
    shares = _check_shares(LOCKED_SHARES if shares is None and locked else UNLOCKED_SHARES if shares is None
                           else shares)
    cfg = default_config()
    if groups is not None:  # (FitConfig checks it) only the groups change: the fits are otherwise an estimate's
        cfg = replace(cfg, fit=replace(cfg.fit, groups=groups))
    est = Estimator(vc, config=cfg)
    dev, ru = [], []
    for f in progress(frames) if progress else frames:
        prof = est.share_profile(f, shares, locked=locked)
        if prof is not None and np.isfinite(prof.deviance).all():
            dev.append(prof.deviance)
            ru.append(prof.u_ratio)
    dev, ru = np.asarray(dev, dtype=float).reshape(-1, len(shares)), np.asarray(ru, dtype=float)
    total = dev.sum(axis=0)
    out = {"shares": shares, "n_frames": int(dev.shape[0]),
           "deviance": tuple(float(t) for t in total - (total.max() if total.size else 0.0))}
    if dev.shape[0] < MIN_FRAMES:
        return TurnShareProfile(None, None, u_slope=None, error=f"only {dev.shape[0]} of {len(frames)} frames held "
                                f"a V fitted at every share (at least {MIN_FRAMES} needed): crawls, or no modulation?",
                                **out)
    k = int(np.argmax(total))
    if k == len(shares) - 1 or (k == 0 and shares[0] > 0.0):
        return TurnShareProfile(None, None, u_slope=None, error=f"the likelihood peaks at the edge of the shares "
                                f"tried ({shares[k]:g}): the turn share lies beyond them", **out)
    share, sigma, j = _peak(np.asarray(shares), dev, total, k, scale=est.config.cam.sigma_scale)
    # d ln u / d share across the neighbours of the share found
    slope = np.log(ru[:, j + 1] / ru[:, j - 1]) / (shares[j + 1] - shares[j - 1])
    return TurnShareProfile(share, math.hypot(sigma, MODEL_SIGMA), u_slope=float(np.mean(slope)),
                            sigma_likelihood=sigma, **out)


def _check_shares(shares) -> tuple:
    """``shares`` as a tuple of at least three increasing, evenly spaced turn shares, or a ValueError."""
    shares = tuple(turn_fraction(s, "each share", "a number") for s in shares)
    steps = np.diff(shares)
    if len(shares) < 3 or (steps <= 0).any() or np.ptp(steps) > 1e-6 * max(steps.max(), 1e-9):
        raise ValueError(f"shares must be at least three increasing, evenly spaced turn shares, got {shares!r}")
    return shares


def _peak(shares: np.ndarray, dev: np.ndarray, total: np.ndarray, k: int, *, scale: float):
    """The vertex of the parabola about the grid's best share ``k``, its sigma, and the centre of the three points.

    ``dev`` is each frame's deviance at each share (rows), ``total`` their
    sum. See :func:`turn_share_from_frames`.
    """
    j = min(max(k, 1), len(shares) - 2)
    x = shares[j - 1:j + 2]
    a, b, _ = np.polyfit(x, total[j - 1:j + 2], 2)
    if not a < 0:
        # no curvature about the best share: the three points are flat or bent up, the likelihood tells nothing
        return float(shares[k]), math.inf, j
    share = -b / (2.0 * a)
    if x[0] == 0.0:
        # next to 0 a turn moves the model as the share's square (it cuts the stroke's apex by an area in w^2):
        # the parabola in s^2 there, whose vertex in s read 0.05 as 0.028 on 60 unlocked frames (0.046 in s^2)
        aq, bq, _ = np.polyfit(x**2, total[j - 1:j + 2], 2)
        if aq < 0:
            share = math.sqrt(max(-bq / (2.0 * aq), 0.0))
    if k == 0:
        share = max(share, 0.0)  # a share below 0 is the triangle's: its best is there
    share = min(max(share, x[0]), x[2])
    # l = deviance / 2: l'' = a, each frame's slope of l at the share from its own parabola
    per = np.polyfit(x, dev[:, j - 1:j + 2].T, 2)
    g = per[0] * share + 0.5 * per[1]
    sigma_curv = scale / math.sqrt(-a)
    sigma_sandwich = math.sqrt(float(g @ g)) / -a
    return float(share), float(max(sigma_curv, sigma_sandwich)), j
