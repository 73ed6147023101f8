"""An unlocked cam's phase on a stream: the drift of the stroke against the exposure, learnt from the frames.

A cam that is not locked to the exposure runs at its own rate, so the
phase at which each exposure starts moves on by the same share of the
stroke's period from one frame to the next: ``phi_k = phi_0 + delta k``
(mod 1). One frame tells its phase poorly (the phase search of
:func:`~mmbvel.estimator._cam.cam_candidates` picks it to about 0.06 of the
period), and a fit with the wrong phase reads u off by a few tenths of a
per cent. A stream has every frame's pick: fitted together they give
``phi_0`` and ``delta``, and with them each frame's phase to a few
thousandths. The frames are then fitted as a cam of that phase, as a
locked cam is, without the search.

A phase phi and 0.5 - phi give the same spectrum, so every pick is a
canonical phase in [0.25, 0.75] (:func:`~mmbvel.estimator._cam.canonical_phase`),
and ``(phi_0, delta)`` is known up to ``(0.5 - phi_0, -delta)``, which
predicts the same canonical phases.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ._cam import canonical_phase, fold_phase, fold_slope
from ._config import PhaseConfig

__all__ = ["PhaseDrift", "fit_phase_drift", "fold_phase"]


def fit_phase_drift(k, picks, *, inlier: float = 0.1, delta_step: float = 1e-3, phase_step: float = 0.01):
    """The drift ``(phi_0, delta)`` that best explains canonical phase ``picks`` at frames ``k``.

    A grid over ``delta`` in [0, 0.5] (periods a frame, ``delta_step``
    apart) and ``phi_0`` in [0, 1) (``phase_step`` apart) scores each pair
    by the picks' squared distances to the predicted canonical phases,
    each capped at ``inlier`` (a pick of the wrong phase does not pull);
    the best is then refined by Gauss-Newton on the picks within
    ``inlier`` of it (the fold is piecewise linear in the phase).

    Returns
    -------
    phi_0, delta : float
    inliers : ndarray of bool
        The picks within ``inlier`` of the refined drift's prediction.
    rms : float
        Their root-mean-square distance to it (periods).
    """
    k = np.asarray(k, dtype=float)
    c = np.asarray(picks, dtype=float)
    k = k - k[0]
    deltas = np.arange(0.0, 0.5 + 0.5 * delta_step, delta_step)
    phis = np.arange(0.0, 1.0, phase_step)
    best = (math.inf, 0.0, 0.0)
    for chunk in np.array_split(deltas, max(1, deltas.size // 64)):
        pred = fold_phase(phis[None, :, None] + chunk[:, None, None] * k[None, None, :])
        cost = np.minimum((pred - c) ** 2, inlier**2).sum(axis=2)
        i, j = np.unravel_index(np.argmin(cost), cost.shape)
        if cost[i, j] < best[0]:
            best = (float(cost[i, j]), float(phis[j]), float(chunk[i]))
    phi0, delta = best[1], best[2]
    for _ in range(4):
        raw = phi0 + delta * k
        r = c - fold_phase(raw)
        keep = np.abs(r) < inlier
        if keep.sum() < 3:
            break
        s = fold_slope(raw)
        J = np.stack([s, s * k], axis=1)[keep]
        step, *_ = np.linalg.lstsq(J, r[keep], rcond=None)
        phi0, delta = phi0 + float(step[0]), delta + float(step[1])
    r = c - fold_phase(phi0 + delta * k)
    keep = np.abs(r) < inlier
    rms = float(np.sqrt(np.mean(r[keep] ** 2))) if keep.any() else math.inf
    return phi0 % 1.0, delta, keep, rms


class PhaseDrift:
    """An unlocked cam's phase drift learnt over a stream's frames (see the module's docstring).

    Frames are counted from the stream's start (every call of
    :meth:`~mmbvel.Estimator.estimate`, valid or not: the cam runs on
    between them). While learning, each frame's phase pick is added
    (:meth:`add`); once ``config.min_frames`` picks are in, the drift is
    fitted to them (:func:`fit_phase_drift`), and it is :attr:`learnt` when
    most lie near it. From then the frames take the predicted phase
    (:meth:`predict`), and a full-path frame checks it: every
    ``config.check_every``-th by a search of the whole period, the others
    about the prediction whenever its sigma has grown past
    ``config.check_sigma`` (:meth:`check_due`; a check whose best phase
    lies at the edge of its bracket searches too); a Kalman filter of the
    phase and the drift takes each check in.
    Checks far from the prediction ``config.misses`` times in a row (a
    dropped frame, a cam that changed its rate) and the learning starts
    afresh.
    """

    def __init__(self, config: PhaseConfig):
        self.config = config
        self.restart()

    def restart(self) -> None:
        """Forget the picks and the drift (a new sensor, a lost phase)."""
        self.picks: deque = deque(maxlen=2 * self.config.min_frames)
        self.phi = 0.0  # the raw phase at frame k_ref
        self.delta = 0.0
        self.k_ref = 0
        self.P = np.zeros((2, 2))
        self.rms = math.inf
        self.learnt = False
        self._misses = 0
        self._since_search = 0

    def predict(self, k: int) -> float | None:
        """The canonical phase predicted for frame ``k``, or None while the drift is not learnt."""
        if not self.learnt:
            return None
        return canonical_phase(self.phi + self.delta * (k - self.k_ref))

    def sigma(self, k: int) -> float:
        """The predicted phase's standard error at frame ``k`` (periods; inf while not learnt)."""
        if not self.learnt:
            return math.inf
        h = np.array([1.0, k - self.k_ref])
        return math.sqrt(max(float(h @ self.P @ h), 0.0))

    def check_due(self, k: int) -> str | None:
        """How full-path frame ``k`` checks its phase (counts the frame): ``"search"`` (the whole period: always
        while learning, and every ``check_every``-th full-path frame), ``"local"`` (about the prediction, when
        its sigma exceeds ``check_sigma``) or None."""
        if not self.learnt:
            return "search"
        self._since_search += 1
        if self._since_search >= self.config.check_every:
            self._since_search = 0
            return "search"
        return "local" if self.sigma(k) > self.config.check_sigma else None

    def add(self, k: int, phase: float) -> None:
        """Frame ``k``'s phase pick (any phase; folded to the canonical one)."""
        c = canonical_phase(phase)
        if self.learnt:
            self._check(k, c)
            return
        self.picks.append((k, c))
        if len(self.picks) >= self.config.min_frames:
            self._learn()

    def _learn(self) -> None:
        cfg = self.config
        k, c = np.array(self.picks, dtype=float).T
        phi0, delta, keep, rms = fit_phase_drift(k, c, inlier=cfg.inlier)
        if keep.mean() < cfg.min_inliers or rms > cfg.max_rms:
            return
        # the fit's covariance, the picks' scatter no smaller than a pick's own
        dk = k[keep] - k[0]
        J = np.stack([np.ones_like(dk), dk], axis=1)
        sig2 = max(rms, cfg.pick_sigma) ** 2
        self.P = np.linalg.inv(J.T @ J) * sig2
        self.phi, self.delta, self.k_ref, self.rms = phi0, delta, int(k[0]), rms
        self.learnt = True
        self._misses = self._since_search = 0

    def _check(self, k: int, c: float) -> None:
        """A check's pick into the phase and drift (an extended Kalman filter's step through the fold)."""
        cfg = self.config
        dk = k - self.k_ref
        A = np.array([[1.0, dk], [0.0, 1.0]])
        phi = self.phi + self.delta * dk
        P = A @ self.P @ A.T + np.diag([cfg.phase_walk**2, cfg.drift_walk**2]) * abs(dk)
        s = float(fold_slope(phi))
        pred = canonical_phase(phi)
        if min(pred - 0.25, 0.75 - pred) < cfg.edge:
            # by the fold a pick there is pulled inward (both sides of it give the same spectrum): no check
            return
        r = c - pred
        S = P[0, 0] + cfg.pick_sigma**2
        if abs(r) > max(cfg.lost, 3.0 * math.sqrt(S)):
            self._misses += 1
            if self._misses >= cfg.misses:
                self.restart()
            return
        self._misses = 0
        gain = P[:, 0] * s / S
        x = np.array([phi, self.delta]) + gain * r
        self.P = P - np.outer(gain, s * P[0, :])
        self.phi, self.delta, self.k_ref = float(x[0]), float(x[1]), k
