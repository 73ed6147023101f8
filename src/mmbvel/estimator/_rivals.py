"""A frame with rival directions decided by the model fit: of the V's its ridges and their rivals make, the one the
spectrum holds.

A painted grid, zebra stripes, a crack, or a cam's turn fanning a ridge put
a direction in the angular profile nearly as strong as a ridge, and the
ridge stage alone cannot tell which is the V's. It hands ``spectral-fit``
the V's of the candidates (:attr:`RidgeOutcome.rivals
<mmbvel.estimator._ridge.RidgeOutcome>`): its ridges', and each rival's in
place of a ridge. Each is fitted as any frame is (its checks included); the
fits that hold and agree within their sigmas are one V, and on a stream a V
beyond the change from the last estimate that the vehicle's limits allow
(paper eq. 28) is none. When more than one V remains, each is scored by
Whittle's likelihood on one sample set, the samples near either V's ridges,
with the V held and the texture's levels solved. A painted line fitted as a
ridge explains only its own strip, the true V both of its ridges: the
comparison on their union sees that. A V taken so must stand out of the
texture, ``FitConfig.rival_min_deviance`` a sample (not a rolling
camera's smeared V, or a JPEG's block grid).

- A frame the ridges alone call ambiguous (``RidgeConfig.ambiguous``) takes
  the best V when it beats every other by ``FitConfig.rival_margin`` in
  deviance; or, on a stream, the one V that holds. A frame seen alone with
  one V holding stays refused: a grid's lattice can pull every seed to one
  wrong V, and only the stream's last estimate shows it (with
  ``CamConfig.rival_z``, off by default, it is taken as a cam whose turns
  explain the rivals: :func:`rivals_explained`).
- A contested frame (a rival ``RidgeConfig.contested`` of a ridge's height)
  keeps its ridges' V unless a rival's beats it, and every other, by that
  margin; on a stream, only while that V lies within the vehicle's limits
  from the last estimate (else it is decided as an ambiguous frame).
"""

from __future__ import annotations

import math

from . import _model as M
from ._result import EstimateResult

__all__ = ["decide_rivals", "rivals_explained"]


def decide_rivals(fit_stage, ridges, P, band, vc: float, h_prev: float | None, phase: float | None = None,
                  prior=None, as_cam=None):
    """The V of ``ridges.rivals`` that the spectrum holds, fitted by ``fit_stage`` (a
    :class:`~mmbvel.estimator._fit.SpectralFit`).

    ``ridges`` is a :class:`~mmbvel.estimator._ridge.RidgeOutcome` with
    rivals: refused as ambiguous, or valid and contested. ``prior``, on a
    stream, is ``(previous, frames, limits)``: the last valid estimate, the
    frames since, and the admissible change of u and v a frame (``(du_up,
    du_down, dv_max)`` in vc's unit of speed, paper eq. 28). A rival's V
    beyond that change, widened by three of the two estimates' combined
    sigmas, is not a candidate. ``as_cam(seed, fit)``, when given, may
    take the one V of an ambiguous frame seen alone (else refused): it
    returns that V's fit as a cam whose turns explain the rivals
    (:func:`rivals_explained`), or None.

    Returns
    -------
    (RidgeOutcome, FitOutcome, bool) or None
        The winning candidate as a ridge stage's outcome, its fit, and
        whether it is a contested frame's own ridges' (which stands, valid or
        not, when no rival wins, as it would without rivals); None when an
        ambiguous frame stays refused.
    """
    fits = []
    before = cache = fit_stage.selector.cache
    for cand in ridges.rivals:
        seed = ridges.candidate(cand)
        fits.append((seed, fit_stage.fit(seed, P, band, vc, h_prev, phase)))
        if len(fits) == 1:
            cache = fit_stage.selector.cache  # what the ridges' own fit leaves the next frame
    contested = ridges.result.valid
    cfg = fit_stage.config.fit
    held = []  # the distinct V's that hold within the vehicle's limits, the ridges' own first
    for seed, o in fits:
        if _holds(o) and _admissible(o.result, prior) and not any(_same(o.result, h.result) for _, h in held):
            held.append((seed, o))
    own = fits[0] if contested else None  # what stands when no rival wins
    if contested and _holds(own[1]) and not _admissible(own[1].result, prior):
        # its own V lies beyond the change the vehicle allows from the last estimate: it stands no more
        prev, n = prior[0], max(int(prior[1]), 1)
        when = "a frame" if n == 1 else f"{n} frames"
        own = (own[0], own[1]._replace(result=EstimateResult.invalid(
            f"ambiguous ridges: a rival direction stands beside a ridge, and the ridges' V lies beyond the "
            f"vehicle's limits from the last estimate (u {own[1].result.u:.3g} here, {prev.u:.3g} {when} before, "
            "in vc's unit)", own[1].result.method)))
    if contested and held and held[0][1] is fits[0][1]:
        best = _best(fit_stage, ridges, P, band, held) if len(held) > 1 else 0
        pick = own if best in (0, None) else _clear(held[best], cfg, own)
    elif len(held) == 1:
        if prior is not None:
            pick = _clear(held[0], cfg, own)
        else:
            cam = None if as_cam is None or contested else as_cam(*held[0])
            pick = own if cam is None else (held[0][0], cam)
    else:
        best = _best(fit_stage, ridges, P, band, held) if held else None
        pick = own if best is None else _clear(held[best], cfg, own)
    # the next frame starts as it would have without the rivals' fits: after the ridges' own fit, or (a frame
    # refused) after none
    if contested and pick is own:
        fit_stage.selector.cache = cache
    elif pick is None:
        fit_stage.selector.cache = before
    return None if pick is None else (*pick, contested and pick is fits[0])


def rivals_explained(fit_stage, ridges, P, band, cam, triangle) -> float:
    """How much better the cam's V ``cam`` explains the samples along the rival directions of ``ridges`` than the
    triangle's ``triangle`` (two fits' outcomes of one V): twice the difference of Whittle's likelihoods, a deviance.

    A cam's rounded turn sweeps the blur's direction from one stroke's to
    the other's: it fans each ridge, and the fan's edge reads as a rival
    direction, whose power the cam's model holds and the triangle's lacks.
    A painted line, a crack or a grid is in neither model. The samples are
    those within each rival's width (1 degree at least) of its line, less
    the masked lines; nan when no rival stands apart from the ridges.
    """
    own = ridges.rivals[0].result  # (the ridges' own V comes first, a valid frame's or a refused one's)
    mine = (own.gamma1, own.gamma2)
    strips = []
    for cand in ridges.rivals:
        for g, sg in zip((cand.result.gamma1, cand.result.gamma2), cand.sigma_gamma):
            if not any(math.isclose(g, m, rel_tol=1e-9, abs_tol=1e-12) for m in mine):
                strips.append((math.atan(g), min(max(sg / (1.0 + g * g), math.radians(1.0)), 0.1)))
    if not strips:
        return math.nan
    cfg = fit_stage.config.fit
    samples = fit_stage.selector.select(P, band, strips, ridges.med, ridges.lines)
    nll = [M.nll_at(*samples, cfg.groups, o.uvh, pieces=o.pieces, blur=fit_stage.blur, clip=cfg.clip)
           for o in (cam, triangle)]
    return 2.0 * (nll[1] - nll[0])


def _holds(o) -> bool:
    """Whether a fit's outcome is a V a candidate may be: valid, not a crawl, fitted."""
    return o.result.valid and not o.crawl and o.uvh is not None


def _best(fit_stage, ridges, P, band, held) -> int | None:
    """The index of the V of ``held`` (pairs of seed and fit) that explains the samples near all of them best, by
    ``FitConfig.rival_margin`` in deviance over every other; None when none does."""
    cfg = fit_stage.config.fit
    strips = [s for _, o in held for s in fit_stage.fine_strips(o.uvh)]
    samples = fit_stage.selector.select(P, band, strips, ridges.med, ridges.lines)
    nll = [M.nll_at(*samples, cfg.groups, o.uvh, pieces=o.pieces, blur=fit_stage.blur, clip=cfg.clip)
           for _, o in held]
    best = min(range(len(nll)), key=nll.__getitem__)
    margin = min(2.0 * (x - nll[best]) for i, x in enumerate(nll) if i != best)
    return best if math.isfinite(margin) and margin >= cfg.rival_margin else None


def _clear(pick, cfg, own):
    """``pick`` when its V stands out of the texture (``FitConfig.rival_min_deviance`` a sample), else ``own``."""
    return pick if pick[1].devn >= cfg.rival_min_deviance else own


def _admissible(r, prior, z: float = 3.0) -> bool:
    """Whether the result ``r`` lies within the change from the stream's last estimate that ``prior`` allows."""
    if prior is None:
        return True
    prev, frames, (du_up, du_down, dv_max) = prior
    n = max(int(frames), 1)
    su, sv = z * math.hypot(r.sigma_u, prev.sigma_u), z * math.hypot(r.sigma_v, prev.sigma_v)
    return prev.u - n * du_down - su <= r.u <= prev.u + n * du_up + su and abs(r.v - prev.v) <= n * dv_max + sv


def _same(a, b, z: float = 3.0, rel: float = 0.01) -> bool:
    """Whether two fitted results are one V: u and v within ``z`` of the larger sigma, or within ``rel`` of u (the
    seeds of one V may stop a few sigma apart on a sharp frame)."""
    tol = rel * max(a.u, b.u)
    return (abs(a.u - b.u) <= max(z * max(a.sigma_u, b.sigma_u), tol)
            and abs(a.v - b.v) <= max(z * max(a.sigma_v, b.sigma_v), tol))
