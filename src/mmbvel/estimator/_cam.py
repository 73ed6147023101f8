"""A cam's stroke model for ``spectral-fit``: its pieces, and for an unlocked cam the phase and turn share picked.

A cam's turns fan energy beside each ridge, and a stroke not locked to the
exposure splits one segment in two. The triangle fitted to a cam's frame
takes the rounded turns and the split segment for a shorter stroke, and
started there the cam's fit stops short of its optimum: so each stroke
model searches its own half-stroke H, upward from the triangle's
(``CamConfig.h_steps``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from . import _model as M
from ._config import CamConfig

__all__ = [
    "StrokeChoice",
    "StrokeProfile",
    "best_phase",
    "choose_stroke",
    "cam_candidates",
    "canonical_phase",
    "fold_phase",
    "fold_slope",
    "searching",
    "stroke_profile",
]


class StrokeChoice(NamedTuple):
    """The stroke model a frame is fitted with.

    Attributes
    ----------
    pieces : tuple or None
        ``(f, s)`` of :func:`~mmbvel.estimator._model.stroke_pieces`, or
        None for the ideal V's closed form.
    uvh : (float, float, float)
        The (U, V, H) fitted with it, where the fine fit starts.
    variance : (float, float)
        An unlocked cam's: the variance of u / vc and v / vc over the
        candidates tried, weighted by their likelihood (part of the error).
    pick : (float, float) or None
        An unlocked cam's ``(phase, turn share)`` of the candidate taken
        (None: the triangle stood).
    """

    pieces: object
    uvh: tuple
    variance: tuple = (0.0, 0.0)
    pick: tuple | None = None


class StrokeProfile(NamedTuple):
    """The fits of one frame's samples with each of a few stroke models (:func:`stroke_profile`).

    Attributes
    ----------
    deviance : ndarray
        Each stroke model's deviance (-inf where its fit did not hold).
    u_ratio, v_ratio : ndarray
        Its fitted ``|U| / H`` and ``V / H`` (u / vc and v / vc; nan where
        the fit did not hold).
    phase : ndarray
        The stroke phase fitted with it (0 for a locked cam).
    n : int
        The samples fitted (the same for every model).
    """

    deviance: np.ndarray
    u_ratio: np.ndarray
    v_ratio: np.ndarray
    phase: np.ndarray
    n: int


def fold_phase(phase):
    """The stroke phase (a number or an array) in [0.25, 0.75]: a phase phi and 0.5 - phi give the same |K|^2
    (the path turned 180 deg)."""
    ph = np.mod(phase, 1.0)
    return np.where(ph < 0.25, 0.5 - ph, np.where(ph > 0.75, 1.5 - ph, ph))


def fold_slope(phase):
    """d :func:`fold_phase` / d phase: +1 on [0.25, 0.75] (mod 1), -1 on the folded branches."""
    ph = np.mod(phase, 1.0)
    return np.where((ph >= 0.25) & (ph <= 0.75), 1.0, -1.0)


def canonical_phase(phase: float) -> float:
    """:func:`fold_phase` of one phase, a float."""
    return float(fold_phase(phase))


def choose_stroke(stroke, samples, uvh, deviance: float, fit_model: Callable, cfg: CamConfig) -> StrokeChoice:
    """The cam's stroke model and the (U, V, H) fitted with it, from the triangle's fit ``uvh`` (deviance ``deviance``).

    A known turn share with a locked stroke (:class:`~mmbvel.estimator.LockedCam`)
    is taken as it is. For an unlocked cam the phase is fitted per frame: every
    eighth of the period is tried (a phase phi and 0.5 - phi give the same
    spectrum), then a sixteenth each side of the best, and the candidate the
    spectrum likes best (largest deviance) is kept; without a known share the
    triangle's ``deviance`` is the one to beat. The turn share is the cam's,
    the same in every frame: the stroke's when known; else the phase is found
    with a share of ``cfg.turn_first`` and then the share among a few at that
    phase (one frame tells the turn share poorly: a calibrated share measures
    better).

    For an unlocked cam the candidates' slopes also give the uncertainty of
    the choice (:attr:`StrokeChoice.variance`, the deviances tempered by the
    sigma scale for correlated bins).

    ``fit_model(samples, pieces, start, steps)`` fits one stroke model
    (:meth:`~mmbvel.estimator._fit.SpectralFit.fit_stroke_model`).
    """
    if not stroke.unlocked:
        pc = stroke.pieces(cfg.model_pieces)
        f = fit_model(samples, pc, uvh, cfg.h_steps)
        return StrokeChoice(pc, (f.U, f.V, f.H) if f.deviance > -math.inf and f.H > 0 else uvh)
    best, tried = cam_candidates(samples, uvh, deviance, stroke.turn_share, fit_model, cfg)
    variance = (0.0, 0.0)
    if tried:
        d = np.array([t[0] for t in tried])
        wts = np.exp((d - d.max()) / (2.0 * cfg.sigma_scale**2))
        wts /= wts.sum()
        ru, rv = np.abs([t[1] for t in tried]), np.array([t[2] for t in tried])
        variance = (float(wts @ (ru - wts @ ru) ** 2), float(wts @ (rv - wts @ rv) ** 2))
    if best[1] is None:
        return StrokeChoice(None, uvh, variance, None)
    return StrokeChoice(M.stroke_pieces(*best[1], n_turn=cfg.model_pieces), best[2], variance, best[1])


def cam_candidates(samples, uvh, deviance: float, turn, fit_model: Callable, cfg: CamConfig):
    """An unlocked cam's stroke candidates (see :func:`choose_stroke`), each fitted from ``uvh`` with its own H search.

    Returns ``best = [deviance, (phase, turn share) or None, (U, V, H)]``
    (None: no candidate beat the triangle's ``deviance``) and ``tried``,
    the ``(deviance, U / H, V / H)`` of every candidate. ``turn`` None:
    the share is picked among ``cfg.turn_candidates`` after the phase,
    and the triangle (``uvh``, ``deviance``) competes and is in ``tried``;
    with a ``turn`` the best candidate is taken (the frame is the cam's).
    """
    contender = turn is None
    best = [deviance if contender else -math.inf, None, uvh]
    tried = [(deviance, uvh[0] / uvh[2], uvh[1] / uvh[2])] if contender else []
    done: set = set()

    def consider(phase: float, w: float, start, steps) -> None:
        key = (round(canonical_phase(phase), 9), round(w, 9))
        if key in done:
            return
        done.add(key)
        f = fit_model(samples, M.stroke_pieces(phase, w, n_turn=cfg.search_pieces), start, steps)
        d = f.deviance if math.isfinite(f.deviance) and f.H > 0 else -math.inf
        if d > -math.inf:
            tried.append((d, f.U / f.H, f.V / f.H))
        if d > best[0]:
            best[:] = [d, (phase, w), (f.U, f.V, f.H)]

    for phase in cfg.phase_candidates:
        consider(phase, cfg.turn_first if turn is None else turn, uvh, cfg.h_steps)
    if best[1] is not None:
        phase, w = best[1]
        for ph in (phase - cfg.phase_refine, phase + cfg.phase_refine):
            consider(ph, w, uvh, cfg.h_steps)
    if turn is None and best[1] is not None:
        # the turn share at the phase found, each from that fit
        phase, start = best[1][0], best[2]
        for w in cfg.turn_candidates:
            consider(phase, w, start, cfg.turn_h_steps)
    return best, tried


def stroke_profile(samples, uvh, deviance: float, shares, unlocked: bool, fit_model: Callable, cfg: CamConfig, *,
                   iterations: int = 3, phase_step: float = 1.0 / 32, scan: Callable | None = None
                   ) -> StrokeProfile | None:
    """One frame's cam models of turn share ``shares`` (increasing) fitted to the same ``samples``.

    ``uvh`` and ``deviance`` are the triangle's coarse fit; ``fit_model(samples,
    pieces, start, steps, iterations)`` fits one stroke model
    (:meth:`~mmbvel.estimator._fit.SpectralFit.fit_stroke_model`). Returns
    None when an unlocked cam's phase search finds no candidate.

    Notes
    -----
    The deviances of different shares are compared with each other (summed
    over frames, :func:`~mmbvel.estimator.turn_share_from_frames`), so what
    changes from share to share must be the share alone: every model is fitted
    to the same samples, its turns cut as finely as the fitted model's
    (``cfg.model_pieces``), and each share starts from its neighbour's
    converged fit, walking outward from the share nearest ``cfg.turn_first``
    (only that first share searches H, from the triangle's). A fit started
    afresh at every share stops at a different distance from its optimum each
    time, and that noise, not the share, shapes a profile of the deviance.
    An unlocked cam's phase is profiled out at each share: the phase search of
    :func:`cam_candidates` at the first share, then at every share three
    phases ``phase_step`` apart about its neighbour's, the parabola's vertex
    fitted too when it lies between them; the best is the share's. With
    ``scan(pieces, (U, V, H))`` (:meth:`~mmbvel.estimator._fit.SpectralFit.ray_start`)
    an unlocked cam's first share also tries the best H along its fit's ray.
    """
    shares = [float(s) for s in shares]
    k0 = int(np.argmin(np.abs(np.asarray(shares) - cfg.turn_first)))
    phase0, start0 = 0.0, None
    if unlocked:
        best, _ = cam_candidates(samples, uvh, deviance, max(shares[k0], 1e-6), searching(fit_model), cfg)
        if best[1] is None:
            return None
        phase0, start0 = best[1][0], best[2]
    n = len(shares)
    dev, ru, rv, ph = np.full(n, -math.inf), np.full(n, math.nan), np.full(n, math.nan), np.zeros(n)
    state: list = [None] * n
    order = [(k0, None)] + [(k, k - 1) for k in range(k0 + 1, n)] + [(k, k + 1) for k in range(k0 - 1, -1, -1)]
    for k, prev in order:
        if unlocked:
            phase, start = (phase0, start0) if prev is None else state[prev]
            f, phase = best_phase(samples, shares[k], phase, start, fit_model, cfg, iterations, phase_step)
            if prev is None and _holds(f):  # (the phase search's fits stop short, and with coarser turns)
                f, phase = best_phase(samples, shares[k], phase, (f.U, f.V, f.H), fit_model, cfg, iterations,
                                      phase_step)
                start = None if scan is None or not _holds(f) else scan(
                    M.stroke_pieces(phase, shares[k], n_turn=cfg.model_pieces), (f.U, f.V, f.H))
                if start is not None:  # a split segment's ripple in H: the search's H may sit on a side peak
                    g, g_phase = best_phase(samples, shares[k], phase, start, fit_model, cfg, iterations, phase_step)
                    if _holds(g) and g.deviance > f.deviance:
                        f, phase = g, g_phase
        elif prev is None:
            pieces = M.stroke_pieces(0.0, shares[k], n_turn=cfg.model_pieces)
            f = fit_model(samples, pieces, uvh, cfg.h_steps, iterations)
            if _holds(f):  # the H search's fit stops short: the first share must be as converged as the rest
                f = fit_model(samples, pieces, (f.U, f.V, f.H), (1.0,), iterations)
            phase = 0.0
        else:
            phase, f = 0.0, fit_model(samples, M.stroke_pieces(0.0, shares[k], n_turn=cfg.model_pieces),
                                      state[prev][1], (1.0,), iterations)
        if _holds(f):
            dev[k], ru[k], rv[k], ph[k] = f.deviance, abs(f.U) / f.H, f.V / f.H, phase
            state[k] = (phase, (f.U, f.V, f.H))
        else:  # the next share starts where this one did
            state[k] = state[prev] if prev is not None else (phase0, start0 or uvh)
    return StrokeProfile(dev, ru, rv, ph, int(samples.p.size))


def searching(fit_model: Callable) -> Callable:
    """``fit_model`` with the phase search's own number of Fisher steps (``CamConfig.iterations``)."""
    return lambda samples, pieces, start, steps: fit_model(samples, pieces, start, steps, None)


def _holds(f) -> bool:
    return math.isfinite(f.deviance) and math.isfinite(f.U) and math.isfinite(f.V) and f.H > 1.0


def best_phase(samples, share: float, phase: float, start, fit_model: Callable, cfg: CamConfig, iterations: int,
                step: float):
    """The fit of an unlocked cam of turn ``share`` at its best phase near ``phase``: ``(fit, phase)``.

    Three phases ``step`` apart about ``phase``, each from ``start``; where
    the parabola through their deviances peaks between them (not beyond a
    step and a half), that phase is fitted too, from the best of the three.
    """
    fits = [fit_model(samples, M.stroke_pieces(p, share, n_turn=cfg.model_pieces), start, (1.0,), iterations)
            for p in (phase - step, phase, phase + step)]
    d = np.array([f.deviance if _holds(f) else -math.inf for f in fits])
    j = int(np.argmax(d))
    best, best_phase = fits[j], phase + (j - 1) * step
    curv = d[0] - 2.0 * d[1] + d[2]
    if np.isfinite(d).all() and curv < 0:
        x = min(max(0.5 * (d[0] - d[2]) / curv, -1.5), 1.5)
        if abs(x - (j - 1)) > 0.05:
            p = phase + x * step
            f = fit_model(samples, M.stroke_pieces(p, share, n_turn=cfg.model_pieces), (best.U, best.V, best.H),
                          (1.0,), iterations)
            if _holds(f) and f.deviance > best.deviance:
                best, best_phase = f, p
    return best, best_phase
