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

__all__ = ["StrokeChoice", "choose_stroke", "cam_candidates", "canonical_phase"]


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


def canonical_phase(phase: float) -> float:
    """The stroke phase in [0.25, 0.75]: a phase phi and 0.5 - phi give the same |K|^2 (the path turned 180 deg)."""
    ph = phase % 1.0
    if ph < 0.25:
        return 0.5 - ph
    if ph > 0.75:
        return 1.5 - ph
    return ph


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
