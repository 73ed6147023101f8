"""A locked cam's turn share learnt from the stream itself: no reference speed, no calibration drive.

The turn share (the part of each stroke period the cam's rounded turns last)
is the sensor's, the same in every frame, and one frame tells it poorly; a
stream has thousands. Every ``LearnConfig.every``-th fitted frame adds the
efficient score of the share, and its information, on the samples of its
own fit (:func:`share_score`): the model's change with the share is the
secant of ``|K|^2`` across ``LearnConfig.step`` of share about the share the
frame was fitted with, and (U, V, H) and every group's level and background
are profiled out (the Schur complement of the fit's Fisher information, as
the stream's check for rounded turns does at share 0). The frames' sum is a
Fisher-scoring step from the share the frames were fitted with.

Once the step's standard error is below ``LearnConfig.use_sigma``, the
estimator takes the share (:class:`~mmbvel.estimator.LockedCam`) and the
learning goes on from there: the frames' sums carried to the new share when
the move is shorter than the secant, afresh when it is longer or from the
triangle; the share it reports is the last step's (:class:`LearntShare`).

A cam need not be locked to the exposure. Once a share is in use, every
``LearnConfig.lock_every``-th fitted frame is also fitted with its phase
searched (:func:`lock_gain`): on a locked cam the search keeps phase 0 and
gains nothing; on an unlocked one most exposures start mid-stroke and the
search gains tens of deviance units (:class:`LockTest`). An unlocked verdict
makes the estimator an :class:`~mmbvel.estimator.UnlockedCam` of the share
learnt so far, which learns its phase's drift (:mod:`~mmbvel.estimator._phase`,
from its own fits' phase picks: the tests', searched from the locked cam's
fit, lean to the locked phase) and, once it predicts each frame's phase,
the share on from there with each frame scored at its phase.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from . import _model as M
from ._cam import cam_candidates, searching
from ._config import CamConfig, LearnConfig
from ._score import PowerDifference, profiled_score

__all__ = ["LearntShare", "LockTest", "ShareLearner", "lock_gain", "share_score"]


def share_score(p, kx, ky, group, n_groups: int, theta, share: float, *, blur=None, clip: float = 8.0,
                step: float = 0.05, n_turn: int = 3, rounds: int = 2, phase: float = 0.0) -> tuple[float, float]:
    """The efficient score and information of a cam's turn share at ``share``, on one fit's samples.

    Parameters
    ----------
    p, kx, ky, group, n_groups
        The fit's samples (power, frequencies, radial group) and its groups.
    theta : (float, float, float)
        The fit's (U, V, H), fitted with the stroke of ``share``.
    share : float
        The turn share the frame was fitted with (0: the triangle).
    blur : array_like, optional
        The window's cubature offsets, as the fit's.
    clip : float
        The fit's clip of the power at ``clip`` times the model.
    step : float
        The secant's length in share: the model's derivative in the share
        is ``(|K_hi|^2 - |K_lo|^2) / step`` with ``lo = max(share - step / 2, 0)``,
        ``hi = lo + step``.
    n_turn : int
        Pieces a turn is cut into (``CamConfig.model_pieces``).
    rounds : int
        Rounds of reweighted least squares for the levels at ``theta``.
    phase : float
        The stroke's phase the frame was fitted at (0: a locked cam; an
        unlocked cam's, its drift known).

    Returns
    -------
    g, info : float
        The share's score (the log-likelihood's slope, the nuisance
        parameters profiled out) and its information, per unit of share: the
        frame alone puts the share at ``share + g / info``. NaN when the
        information is not positive.
    """
    def pieces(s):
        return None if s <= 1e-9 else M.stroke_pieces(phase, s, n_turn=n_turn)

    lo = max(share - step / 2.0, 0.0)
    secant = PowerDifference(pieces(lo + step), pieces(lo), step)
    return profiled_score(p, kx, ky, group, n_groups, theta, pieces(share), secant, blur=blur, clip=clip,
                            rounds=rounds)


class LearntShare(NamedTuple):
    """What a stream has learnt of its cam's turn share (:attr:`Estimator.learnt_share <mmbvel.Estimator.learnt_share>`).

    Attributes
    ----------
    turn_share : float or None
        The share (None before ``LearnConfig.min_frames`` frames were scored).
    sigma : float or None
        Its standard error.
    frames : int
        Frames scored in all.
    in_use : bool
        Whether the estimator fits with it (a :class:`~mmbvel.estimator.LockedCam`
        or :class:`~mmbvel.estimator.UnlockedCam` of that share) rather than the triangle.
    unlocked : bool or None
        The lock test's verdict (:class:`LockTest`): True when the stroke
        is not locked to the exposure (the share is then an unlocked cam's,
        learnt on frames fitted at the phase the stream predicts), False
        when it is, None while it is not known (no share in use yet, or too
        few tests).
    """

    turn_share: float | None
    sigma: float | None
    frames: int
    in_use: bool
    unlocked: bool | None = None


class ShareLearner:
    """The sums of the learning: see the module notes.

    Parameters
    ----------
    config : LearnConfig
    sigma_scale : float
        The information's temper for neighbouring bins' correlation
        (``CamConfig.sigma_scale``): the sigma is this times the
        curvature's, or the frames' own scatter's when that is larger.
    start : float
        The share the stream starts with (0: the triangle).
    """

    def __init__(self, config: LearnConfig, sigma_scale: float = 1.0, start: float = 0.0):
        self.config = config
        self.sigma_scale = float(sigma_scale)
        self.frames = 0
        self.at = float(start)  # the share the frames of the current sums were fitted with
        self.in_use = self.at > 0.0
        self.unlocked = False  # the share is an unlocked cam's (scored at each frame's phase)
        self._infos: deque = deque(maxlen=31)  # the profiles' recent curvatures, for their outliers
        self._share = None
        self._sigma = None
        self._stat_sigma = None
        self._countdown = 0
        self._restart()

    def _restart(self) -> None:
        # sums of g, info, g^2, g info, info^2 over the frames scored at the current share
        self._sums = np.zeros(5)
        self._n = 0

    def _shift(self, delta: float) -> None:
        """Carry the sums to a share ``delta`` from the one their frames were fitted with.

        A frame's score is close to linear in the share about its fit's
        (``g(s) = g - info (s - at)``) over a secant's length
        (``LearnConfig.step``), so a move that short between two cams' shares
        keeps the frames' evidence; a longer one, or one from or to the
        triangle (share 0, where the model's change is quadratic in the
        share), starts afresh.
        """
        sg, si, sgg, sgi, sii = self._sums
        self._sums = np.array([sg - delta * si, si, sgg - 2.0 * delta * sgi + delta * delta * sii,
                               sgi - delta * sii, sii])

    @property
    def settled(self) -> bool:
        """Whether the share is measured finely (its frames' own sigma under a third of ``use_sigma``), or is the
        triangle's with no share worth its cost within three sigmas: the frames' own sigma, since the model's
        misfit of the share does not shrink with more of them."""
        cfg = self.config
        return self._stat_sigma is not None and self._n >= cfg.min_frames and (
            self._stat_sigma < cfg.use_sigma / 3.0
            or self.at == 0.0 and self._share + 3.0 * self._stat_sigma < 2.0 * cfg.min_share)

    def due(self) -> bool:
        """Whether this fitted frame is scored (counts it): every ``every``-th, or ``settled_every``-th once
        :attr:`settled`."""
        if self._countdown > 0:
            self._countdown -= 1
            return False
        self._countdown = (self.config.settled_every if self.settled else self.config.every) - 1
        return True

    def add(self, g: float, info: float, *, any_sign: bool = False) -> float | None:
        """One frame's score and information at :attr:`at`; the share to fit with from now on, when it changes.

        ``any_sign``: a frame's information may be negative (a profile's
        curvature, noisy on one frame); the sums' must be positive.

        Returns
        -------
        float or None
            A new share for the estimator to take, else None: see
            :meth:`_step`.
        """
        if not (math.isfinite(g) and math.isfinite(info) and (info > 0 or any_sign)):
            return None
        if any_sign:
            # a profile whose fits went astray on one frame (a curvature many times the others', or of the wrong
            # sign beyond their noise) would rule the sums for the next many frames: it is left out
            typical = float(np.median(self._infos)) if len(self._infos) >= 3 else None
            if typical is None and not info > 0 or typical is not None and not -0.5 * typical < info < 4.0 * typical:
                return None
            self._infos.append(info)
        self.frames += 1
        self._sums += (g, info, g * g, g * info, info * info)
        self._n += 1
        need = self.config.profile_frames if self.unlocked else self.config.min_frames
        if self._n < need or not self._sums[1] > 0:
            return None
        return self._step()

    def _step(self) -> float | None:
        """The share the sums point to; moves there when it stands clear of the current one.

        The step is ``d = sum g / sum info``; its sigma the larger of the
        curvature's (tempered by ``sigma_scale``) and the frames' own scatter
        about the step, ``sqrt(sum (g_i - info_i d)^2) / sum info``. From the
        triangle (share 0) the model's change grows as the share squared
        (the turns' rounding is even in it), so the secant over [0, step]
        measures ``(share / step)^2`` of it: share = sqrt(step d). The
        estimator moves to the share when its sigma is below
        ``use_sigma`` and the share is more than two sigmas from the
        current one; the sums are then carried to it (:meth:`_shift`), or
        start afresh about it. An unlocked cam's
        profile (:meth:`go_unlocked`) moves by at most twice
        ``profile_step`` at a time, after ``profile_frames`` scores, as soon
        as the step stands two sigmas clear of 0: far from the share its
        frames scatter widely, and the bounded steps walk there.
        """
        cfg = self.config
        sg, si, sgg, sgi, sii = self._sums
        d = sg / si
        scatter = math.sqrt(max(sgg - 2.0 * d * sgi + d * d * sii, 0.0)) / si
        sigma_d = max(self.sigma_scale / math.sqrt(si), scatter)
        clear = abs(d) > 2.0 * sigma_d
        if self.unlocked:  # a profile's parabola: no farther than a step beyond its points
            share, sigma = self.at + min(max(d, -2.0 * cfg.profile_step), 2.0 * cfg.profile_step), sigma_d
            clear = clear or sigma_d < cfg.use_sigma and abs(share - self.at) > 2.0 * sigma_d
        elif self.at > 0.0:
            share, sigma = self.at + d, sigma_d
        else:
            share = math.sqrt(cfg.step * max(d, 0.0))
            sigma = 0.5 * sigma_d * math.sqrt(cfg.step / max(d, sigma_d))
        share = float(min(max(share, 0.0), cfg.max_share))
        self._share, self._stat_sigma, self._sigma = share, sigma, math.hypot(sigma, cfg.model_sigma)
        if self.unlocked:
            if not clear:
                return None
        elif sigma >= cfg.use_sigma or abs(share - self.at) <= 2.0 * sigma:
            return None
        # a share too small to matter keeps (or brings back) the triangle and its closed form
        target = share if share >= cfg.min_share else 0.0
        if target == self.at:
            return None
        if self.at > 0.0 and target > 0.0 and abs(target - self.at) <= cfg.step:
            self._shift(target - self.at)
        else:
            self._restart()
        self.at = target
        self.in_use = bool(target > 0.0)
        return target

    @property
    def learnt(self) -> LearntShare:
        """The share learnt so far."""
        return LearntShare(self._share, self._sigma, self.frames, self.in_use, self.unlocked)

    def go_unlocked(self) -> None:
        """The stroke is not locked: the share in use is learnt on from here as an unlocked cam's, from fresh sums."""
        self.unlocked = True
        self._restart()

    def relock(self) -> None:
        """The cam is gone (the share fell to the triangle's): a share learnt later is a locked cam's till tested."""
        self.unlocked = False


def lock_gain(samples, uvh, share: float, fit_model: Callable, cfg: CamConfig) -> tuple[float, float | None]:
    """How much better an unlocked cam of ``share`` explains a locked cam's fitted frame: ``(gain, phase)``.

    The frame's samples and (U, V, H) (``uvh``) are fitted as a cam of
    ``share`` locked to the exposure and, with the phase searched as
    :func:`~mmbvel.estimator._cam.cam_candidates` searches it, as an unlocked
    one; ``gain`` is the search's best deviance less the locked cam's (about
    0 on a locked cam: the search holds its phase), ``phase`` the one picked
    (None when no candidate's fit held). ``fit_model`` is
    :meth:`~mmbvel.estimator._fit.SpectralFit.fit_stroke_model`.
    """
    fit = searching(fit_model)
    locked = fit(samples, M.stroke_pieces(0.0, share, n_turn=cfg.search_pieces), uvh, cfg.h_steps).deviance
    best, _ = cam_candidates(samples, uvh, -math.inf, share, fit, cfg)
    if best[1] is None or not math.isfinite(locked):
        return math.nan, None
    return float(best[0] - locked), float(best[1][0])


class LockTest:
    """Whether a learnt cam's stroke is locked to the exposure: the mean :func:`lock_gain` of a few frames.

    After ``lock_frames`` tests the mean decides, unless it lies within a
    factor ``lock_doubt`` of ``lock_gain``: then the tests go on, and the
    mean decides at ``lock_max_frames``. An unlocked cam's phase drifts
    through the locked one's, where a test gains nothing, so a few tests can
    read low by the phases they fell on.

    Parameters
    ----------
    config : LearnConfig
        ``lock_every``, ``lock_frames``, ``lock_gain``, ``lock_doubt`` and
        ``lock_max_frames``.
    """

    def __init__(self, config: LearnConfig):
        self.config = config
        self.restart()

    def restart(self) -> None:
        """Forget the tests (a new share, a new sensor)."""
        self.gains: list[float] = []
        self.verdict: bool | None = None  # True: unlocked; False: locked; None: not yet known
        self._countdown = self.config.lock_every - 1

    def due(self) -> bool:
        """Whether this fitted frame is tested (counts it); never once the verdict is in."""
        if self.verdict is not None:
            return False
        if self._countdown > 0:
            self._countdown -= 1
            return False
        self._countdown = self.config.lock_every - 1
        return True

    def add(self, k: int, gain: float, phase: float | None) -> bool | None:
        """Frame ``k``'s gain (:func:`lock_gain`; not counted when its ``phase`` is None, no candidate's fit
        held); the verdict once ``lock_frames`` frames are tested."""
        if not math.isfinite(gain) or phase is None:
            return self.verdict
        self.gains.append(gain)
        cfg = self.config
        n = len(self.gains)
        if n >= cfg.lock_frames:
            mean = float(np.mean(self.gains))
            doubt = cfg.lock_gain / cfg.lock_doubt <= mean <= cfg.lock_gain * cfg.lock_doubt
            if not doubt or n >= cfg.lock_max_frames:
                self.verdict = bool(mean > cfg.lock_gain)
        return self.verdict
