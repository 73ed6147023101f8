"""Score tests of the V model: the efficient score and information of a step of the model along a direction, the
fit's (U, V, H) and every group's level and background profiled out (a Lagrange-multiplier test, with no fit of the
step itself).

:func:`turn_score` tests the ideal V against one with rounded turns (the
stroke check and the fallback to the cam; :func:`turn_scores` at several
stroke phases on one set of levels); :func:`profiled_score` is the
general test, the direction a :class:`PowerDifference` of two strokes (the
learnt turn share's secant, :func:`~mmbvel.estimator._learn.share_score`)
that the compiled kernel takes whole, or any callable on the fit's problem
(:class:`~mmbvel.estimator._model._Problem`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import _compiled as C
from . import _model as M

__all__ = ["MODEL", "PowerDifference", "profiled_score", "profiled_scores", "turn_score", "turn_scores"]


def turn_score(p, kx, ky, group, n_groups: int, theta, *, blur=None, clip: float = 8.0, turn: float = 0.1,
               n_turn: int = 3, rounds: int = 2, phase: float = 0.0) -> float:
    """Score test of the ideal V against a V whose turns are rounded (a cam), at the V's fit ``theta``.

    The Lagrange-multiplier test for adding ``lambda (|K_turn|^2 - |K|^2)``
    to the model, ``|K_turn|^2`` being the same path with its turns rounded
    over ``turn`` of the period (:func:`~mmbvel.estimator._model.stroke_pieces`,
    at ``phase``), with (U, V, H) and every group's level and background as nuisance
    parameters, profiled out. The levels come from ``rounds`` rounds of
    reweighted least squares at ``theta`` (which should be the fit's).

    Returns
    -------
    float
        The signed statistic ``z = g / sqrt(I)`` (efficient score over the
        square root of its information): about standard normal for an
        ideal V's spectrum, positive when the samples ask for rounded
        turns. One frame's z says little (a cam's frames average 1-6, an
        ideal stroke's -0.4 to +0.9 on real photos); a stream's mean says
        more.
    """
    return turn_scores(p, kx, ky, group, n_groups, theta, (phase,), blur=blur, clip=clip, turn=turn, n_turn=n_turn,
                       rounds=rounds)[0]


def turn_scores(p, kx, ky, group, n_groups: int, theta, phases, *, blur=None, clip: float = 8.0, turn: float = 0.1,
                n_turn: int = 3, rounds: int = 2) -> list[float]:
    """:func:`turn_score` at each stroke phase of ``phases``, on one set of levels (what the tests share is
    computed once: each z is the one :func:`turn_score` gives at its phase)."""
    # the rounded stroke's |K|^2 on the same (shifted) samples, less the ideal V's
    directions = [PowerDifference(M.stroke_pieces(ph, turn, n_turn=n_turn)) for ph in phases]
    out = profiled_scores(p, kx, ky, group, n_groups, theta, None, directions, blur=blur, clip=clip, rounds=rounds)
    return [g / math.sqrt(info) if info > 0 else math.nan for g, info in out]


#: :class:`PowerDifference`'s second stroke when it is the model's own
MODEL = "the model's own"


class PowerDifference(NamedTuple):
    """A direction of :func:`profiled_score`: ``(|K_a|^2 - |K_b|^2) / scale`` on the fit's samples.

    ``a`` and ``b`` are strokes (``(f, s)`` of
    :func:`~mmbvel.estimator._model.stroke_pieces`, or None for the ideal V);
    ``b`` :data:`MODEL` is the model's own ``|K|^2`` at the
    fit. The compiled kernel takes such a direction whole; any other callable
    ``direction(problem, theta, G)`` runs the numpy-driven path.
    """

    a: object
    b: object = MODEL
    scale: float = 1.0

    def __call__(self, pr: M._Problem, th, G):
        A = pr.power(th, self.a, False)[0]
        B = G if isinstance(self.b, str) else pr.power(th, self.b, False)[0]
        return (A - B) / np.float32(self.scale)


def profiled_score(p, kx, ky, group, n_groups: int, theta, pieces, direction, *, blur=None, clip: float = 8.0,
                   rounds: int = 2) -> tuple[float, float]:
    """The efficient score and information of a step of the model ``|K|^2`` along ``direction``, at the fit ``theta``.

    The model ``b (|K|^2 + lambda D) + c`` with ``D = direction(problem,
    theta, |K|^2)`` (the change of ``|K|^2`` on the samples, per unit of
    lambda), (U, V, H) and every group's level and background profiled out:
    the score of lambda at 0 less its projection on (U, V, H), and the
    Schur complement of its information. The levels come from ``rounds``
    rounds of reweighted least squares at ``theta`` (which should be the
    fit's, with the stroke ``pieces``). Returns ``(g, info)``, NaN when the
    (U, V, H) block is singular or the information is not positive.
    """
    return profiled_scores(p, kx, ky, group, n_groups, theta, pieces, (direction,), blur=blur, clip=clip,
                           rounds=rounds)[0]


def profiled_scores(p, kx, ky, group, n_groups: int, theta, pieces, directions, *, blur=None, clip: float = 8.0,
                    rounds: int = 2) -> list[tuple[float, float]]:
    """:func:`profiled_score` of each of ``directions`` on one set of levels: ``(g, info)`` of each, as
    :func:`profiled_score` gives it alone. The compiled kernel takes :class:`PowerDifference` directions of one
    second stroke and scale in one call (each with a first stroke)."""
    directions = list(directions)
    pr = M._Problem(p, kx, ky, group, n_groups, blur, pieces, clip)
    th = np.array(theta, dtype=float)
    kernel = C.KERNEL
    if kernel is not None and M.FUSED_FIT and pr.n > 0 and directions and all(
            isinstance(d, PowerDifference) for d in directions):
        # the same in compiled calls (_cfit.c): directions of one second stroke and scale together
        first = directions[0]
        b_model = isinstance(first.b, str)
        args = (pr.base_kx, pr.base_ky, pr.offsets2, pr.p, pr.starts, *M._pieces_arrays(pieces), float(th[0]),
                float(th[1]), float(th[2]), int(rounds), float(clip or 0.0))
        together = len(directions) > 1 and all(d.a is not None and d.b is first.b and d.scale == first.scale
                                               for d in directions)
        if together:
            fa, sa = (np.concatenate([np.asarray(d.a[k], float) for d in directions]) for k in (0, 1))
            counts = np.array([len(d.a[0]) for d in directions], np.int64)
            return list(kernel.profiled_score(*args, fa, sa, *M._pieces_arrays(None if b_model else first.b),
                                              float(first.scale), b_model, counts))
        return [kernel.profiled_score(*args, *M._pieces_arrays(d.a),
                                      *M._pieces_arrays(None if isinstance(d.b, str) else d.b), float(d.scale),
                                      isinstance(d.b, str)) for d in directions]
    w = np.ones_like(pr.p)
    Mm = None
    for _ in range(max(rounds, 1)):
        _, G, dG, b, Mm, pc = pr.evaluate(th, w, Mm, True, with_nll=False)
        w = 1.0 / (Mm * Mm)
    r = (pc - Mm) * w
    out = []
    for direction in directions:
        # the model's derivative in lambda is b D: _scoring multiplies every row by the levels b
        dG4 = np.vstack([dG, np.asarray(direction(pr, th, G), dtype=np.float32)[None]])
        S, g = M._scoring(dG4, G, b, w, r, pr.starts)
        S3i = M._inv3(S[:3, :3])
        if S3i is None:
            out.append((math.nan, math.nan))
            continue
        c = S[:3, 3]
        info = float(S[3, 3] - c @ S3i @ c)
        out.append((float(g[3] - c @ S3i @ g[:3]), info) if info > 0 else (math.nan, math.nan))
    return out
