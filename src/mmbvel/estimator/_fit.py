"""``spectral-fit``'s model stage: the V-PSF's power spectrum fitted to the samples near both ridges.

Stage 1 (coarse) takes every third spectrum sample within ``half_width``
of either ridge line the ridge stage found, searches the half-stroke H among
a few candidates and takes a few Fisher steps; a cam's stroke model then
searches its own H (:mod:`mmbvel.estimator._cam`). Stage 2 (fine) refits
every sample within a few ridge widths of each ridge, and again on strips
recentred about the V it found. On a stream the last frame's H replaces
stage 1 (and the second fine fit) when the fit from it settles. The model and its Fisher scoring are in
:mod:`mmbvel.estimator._model`; u and v come from the fitted displacements,
``u = vc |U| / H`` and ``v = vc V / H``, and their sigmas from the Fisher
information (:meth:`SpectralFit.sigmas`).

:meth:`SpectralFit.fit` takes the ridge stage's :class:`~mmbvel.estimator._ridge.RidgeOutcome`
and returns a :class:`FitOutcome`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from . import _compiled as C
from . import _model as M
from . import _spectrum as S
from ._cam import (
    StrokeChoice,
    StrokeProfile,
    best_phase,
    cam_candidates,
    choose_stroke,
    stroke_profile,
)
from ._config import EstimatorConfig
from ._frontend import Band
from ._learn import share_score
from ._result import EstimateResult
from ._score import turn_score, turn_scores
from ._slopes import ridge_slopes, v_geometry
from ._stroke import TRIANGLE, Stroke

__all__ = ["Samples", "Track", "FitOutcome", "SampleSelector", "SpectralFit"]


class Samples(NamedTuple):
    """Spectrum samples for the fit: their power over their ring's median, frequencies (cycles/px) and radial groups."""

    p: np.ndarray
    kx: np.ndarray
    ky: np.ndarray
    group: np.ndarray

    def every(self, step: int) -> Samples:
        """Every ``step``-th sample."""
        sl = slice(None, None, step)
        return Samples(self.p[sl], self.kx[sl], self.ky[sl], self.group[sl])


class Track(NamedTuple):
    """What a stream's next frames start from: the last fit's V and the last full frame's view of the spectrum.

    ``U, V, H`` the last fit; ``med`` the last full frame's rings' medians,
    ``band`` its band's outer radius, ``devn`` its deviance a sample,
    ``quality`` its quality, ``crawl`` its ridge stage's crawl flag;
    ``pieces`` its stroke pieces and ``stroke_var`` its cam candidates'
    spread (see :meth:`SpectralFit.sigmas`).
    """

    U: float
    V: float
    H: float
    med: np.ndarray
    band: float
    devn: float
    quality: float
    pieces: object
    stroke_var: tuple
    crawl: bool


class FitOutcome(NamedTuple):
    """What the model stage returns for a frame.

    Attributes
    ----------
    result : EstimateResult
    sigma_gamma : (float, float)
        The ridge slopes' standard errors (of the fitted V's, or the ridge
        stage's when the fit did not replace its result).
    crawl : bool
        The ridge stage's crawl flag (:class:`~mmbvel.estimator._ridge.Ridges`).
    half_stroke : float or None
        The fitted H, where the next frame may start from it (None: keep
        the last one).
    turn_samples : (Samples, (U, V, H)) or None
        A fit the stream's check for rounded turns and its learning of the
        turn share may test (a locked stroke's, or an unlocked cam's at a
        phase the stream knows).
    track : Track or None
        What the next frames may start from, skipping the ridge stage.
    pick : (float, float) or None
        An unlocked cam's ``(phase, turn share)`` found by its search on this
        frame (None: no search, or the triangle stood).
    pieces : tuple or None
        The stroke pieces the V was fitted with (None: the ideal triangle).
    uvh : (float, float, float) or None
        The fitted V's (U, V, H) in pixels (None: no fit).
    devn : float
        The fit's deviance a sample (nan: no fit).
    """

    result: EstimateResult
    sigma_gamma: tuple[float, float]
    crawl: bool
    half_stroke: float | None = None
    turn_samples: tuple | None = None
    track: Track | None = None
    pick: tuple | None = None
    pieces: tuple | None = None
    uvh: tuple | None = None
    devn: float = math.nan


def _v_holds(fit) -> bool:
    """Whether a fit's V is one: U and V finite, H over a pixel."""
    return math.isfinite(fit.U) and math.isfinite(fit.V) and fit.H > 1.0


def _line_distance(kx, ky, theta: float):
    """Distance (cycles/px) of frequencies from the line through the origin in direction ``theta``."""
    return np.abs(ky * math.cos(theta) - kx * math.sin(theta))


class SampleSelector:
    """The spectrum samples near the ridge lines, for one frame size; the fine fit's kept for the next frames.

    Parameters
    ----------
    shape : (int, int)
        The frame's rows and columns.
    config : EstimatorConfig
    """

    def __init__(self, shape, config: EstimatorConfig):
        h, w = shape
        self.shape = shape
        self.config = config
        self._mark = np.zeros(h * (w // 2 + 1), bool)
        self._cache = None

    @property
    def cache(self):
        """What the next fine fit may reuse (opaque; None: nothing). Set it back to undo the fits made since."""
        return self._cache

    @cache.setter
    def cache(self, state) -> None:
        self._cache = state

    @property
    def cached_indices(self) -> np.ndarray | None:
        """The flat spectrum indices of the last fine fit's samples (read-only), or None."""
        return None if self._cache is None else self._cache[2][0]

    def select(self, P: np.ndarray, band: Band, strips, med: np.ndarray, masked=(), *, reuse: bool = False) -> Samples:
        """Whitened spectrum samples within ``w`` of any ridge line ``(theta, w)`` of ``strips``.

        Returns the samples divided by their ring's median (``med``), their
        frequencies and their radial groups; the samples within
        ``line_bins`` of a masked sharp line (directions ``masked``) stay
        out. With ``reuse`` (the fine fit) they come sorted by group, and the
        last such call's samples are taken again when each of its lines lies
        within ``reuse`` of a strip's width of these, in direction (at the
        band's outer radius) and in width: only the values are read anew. On
        a stream the lines move by a fraction of that from frame to frame.
        Which samples are taken does not depend on the frame's values, so
        nothing is biased; the strips sit at most 10 % of their width off.
        """
        fit = self.config.fit
        crawl = min(abs(t) for t, _ in strips) <= math.radians(8.0)
        key = (band.rho_max, masked, crawl)
        c = self._cache
        if reuse and c is not None and c[0] == key and self._near(c[1], strips, band.rho_max):
            idx, kx, ky, ring, group = c[2]
            p = P.ravel()[idx] / med[:, 0][ring]
            return Samples(p, kx, ky, group)
        h, w = self.shape
        # Straight painted edges along the image axes (lane lines, zebra stripes) put spectral
        # lines on the axes, which no texture model holds: the fit leaves the axes' bins out
        # (the omega_x axis only when no ridge lies along it, as when crawling)
        ax = fit.axis_bins / w
        ay = -1.0 if crawl else fit.axis_bins / h
        if C.KERNEL is not None:
            idx, kx, ky, ring, group = self._compiled(band, strips, masked, ax, ay, med[:, 0].size)
        else:
            idx, kx, ky, ring, group = self._strips(band, strips, masked, ax, ay, med[:, 0].size)
        if reuse:
            # kept for the next frames, sorted by group (as the fit needs them) once for all of them
            order = np.argsort(group.astype(np.uint8), kind="stable")
            idx, kx, ky, ring, group = (a[order] for a in (idx, kx, ky, ring, group))
            for a in (idx, kx, ky, ring, group):
                a.flags.writeable = False  # shared with the next frames' fits
            self._cache = (key, tuple(strips), (idx, kx, ky, ring, group))
        p = P.ravel()[idx] / med[:, 0][ring]
        return Samples(p, kx, ky, group)

    def _compiled(self, band: Band, strips, masked, ax: float, ay: float, n_med: int):
        """:meth:`_strips` in the compiled kernel (the same samples, in the same order)."""
        flat = band.samples.flat
        th = flat[0]
        out = (np.empty(th.size, np.int64), np.empty(th.size, np.float32), np.empty(th.size, np.float32),
               np.empty(th.size, np.int64), np.empty(th.size, np.int64))
        h, w = self.shape
        n = C.KERNEL.select_strips(*flat, [(float(t), float(wd)) for t, wd in strips],
                                    [float(t) for t in masked], ax, ay, self.config.fit.half_width,
                                    self.config.ridge.line_bins / max(h, w), self._mark.view(np.uint8), n_med,
                                    self.config.fit.groups, *out)
        return tuple(a[:n] for a in out)

    def _strips(self, band: Band, strips, masked, ax: float, ay: float, n_med: int):
        """``(idx, kx, ky, ring, group)`` of the band's samples near the strips' lines (each once), in strip order."""
        fit = self.config.fit
        h, w = self.shape
        mark = self._mark
        parts = []
        for t, wd in strips:
            i, kx, ky, ring = S.band_samples(band.samples, t, wd)
            keep = (kx > ax) & (np.abs(ky) > ay)
            if wd < fit.half_width:
                # the tiers' direction windows are wider than the strip near their inner edge
                keep &= _line_distance(kx, ky, t) <= wd
            for tl in masked:  # a masked sharp line's samples stay out
                keep &= _line_distance(kx, ky, tl) > self.config.ridge.line_bins / max(h, w)
            # the union of the neighbourhoods (they meet near the origin)
            keep &= ~mark[i]
            i = i[keep]
            mark[i] = True
            parts.append((i, kx[keep], ky[keep], ring[keep]))
        idx, kx, ky, ring = (np.concatenate(c) for c in zip(*parts))
        mark[idx] = False
        ring = np.minimum(ring, n_med - 1)  # ring >= 0: the band starts at rho_min
        return idx, kx, ky, ring, ring * fit.groups // n_med

    def _near(self, old, new, rho: float) -> bool:
        """Whether every ridge line of ``new`` lies within ``reuse`` strip widths of ``old``'s, and its width too."""
        if len(old) != len(new):
            return False
        reuse = self.config.fit.reuse
        for (t0, w0), (t1, w1) in zip(old, new):
            if abs(w1 - w0) > reuse * w1 or abs(t1 - t0) * rho > reuse * w1:
                return False
        return True


@functools.lru_cache(maxsize=8)
def _cubature(shape, kernel_widths) -> np.ndarray:
    """The fits' 4-point cubature of a frame size's window kernel (:func:`~mmbvel.estimator._model.window_cubature`;
    cached, read-only)."""
    offsets = M.window_cubature(shape, 4, widths=kernel_widths)
    offsets.flags.writeable = False
    return offsets


class SpectralFit:
    """The model stage for one stroke model.

    Parameters
    ----------
    stroke : Stroke
        The stroke the model assumes (:mod:`mmbvel.estimator._stroke`).
    config : EstimatorConfig
    track_picks : bool
        An unlocked cam of unknown share keeps what the next frames may
        start from (:attr:`FitOutcome.track`) when its search picked a cam:
        the fallback's, whose stroke the stream may go on with. Default
        False: without a share the triangle competes on every full frame.
    """

    def __init__(self, stroke: Stroke, config: EstimatorConfig, *, track_picks: bool = False):
        self.stroke = stroke
        self.config = config
        self.track_picks = track_picks
        self.shape = None
        self.selector: SampleSelector | None = None
        self._blur = None

    def prepare(self, shape, kernel_widths) -> None:
        """Start on frames of ``shape`` whose spectrum is blurred by a kernel of RMS ``kernel_widths`` bins."""
        self.shape = shape
        self.selector = SampleSelector(shape, self.config)
        self._blur = _cubature(tuple(shape), tuple(kernel_widths))

    @property
    def blur(self):
        """The window's cubature the model is averaged over (:func:`~mmbvel.estimator._model.window_blur`)."""
        return self._blur

    # ------------------------------------------------------------------ the full path
    def fit(self, ridges, P: np.ndarray, band: Band, vc: float, h_prev: float | None,
            phase: float | None = None) -> FitOutcome:
        """Maximum-likelihood fit of the V-PSF's power spectrum near both ridges of ``ridges`` (a ridge stage's outcome).

        ``h_prev`` is the last frame's half-stroke (px) on a stream;
        ``phase`` an unlocked cam's phase when the stream knows it (its
        drift learnt, :mod:`~mmbvel.estimator._phase`): the frame is then
        fitted as a cam of that phase and the turn share, with no search. A fit
        that fails, strays from its seed, or gives a flat V with a tiny
        half-stroke makes the frame invalid (crawls keep the ridge stage's
        standstill result).
        """
        cfg = self.config.fit
        r, med, lines, crawl = ridges.result, ridges.med, ridges.lines, ridges.crawl
        kept = FitOutcome(ridges.result, ridges.sigma_gamma, crawl)  # the ridge stage's result stands
        if r.u < cfg.min_seed * vc:
            # standstill or a crawl: the ridges overlap along omega_x; start from a small V
            r0 = r
            v0 = min(max(r.v, -0.5 * vc), 0.5 * vc)
            u0 = cfg.min_seed * vc
            r = replace(r, u=u0, v=v0, gamma1=-u0 / (vc + v0), gamma2=-u0 / (v0 - vc))
        else:
            r0 = None
        found = None
        pieces = None if phase is None else self.phase_pieces(phase)
        if r0 is None and h_prev is not None and (not self.stroke.unlocked or pieces is not None):
            found = self._warm_fit(r, P, band, med, lines, vc, h_prev, pieces)
        if found is None:
            found = self._search_fit(r, P, band, med, lines, vc, pieces, h_prev)
            if found is None:
                return kept if r0 is not None else self._invalid(kept, "the V model did not converge")
        fit, samples, choice = found
        U, V, H = fit.U, fit.V, fit.H
        if not _v_holds(fit) or fit.deviance < cfg.min_deviance:
            # the model did not take hold: the ridges are not a V's
            return kept if r0 is not None else self._invalid(
                kept, f"the V model explains too little of the spectrum (deviance {fit.deviance:.0f})")
        if r0 is None:
            reason = self.not_a_modulation(samples, (U, V, H), choice.pieces, vc)
            if reason:
                return self._invalid(kept, reason)
        u, v = vc * abs(U) / H, vc * V / H
        # the fit must stay near the ridges it was seeded from
        ref = r0 or r
        if abs(u - ref.u) > max(8.0 * ref.sigma_u, 0.1 * ref.u) + 0.02 * vc or \
                abs(v - ref.v) > max(8.0 * ref.sigma_v, 0.2 * vc):
            return kept if r0 is not None else self._invalid(kept, "the V model and the ridges disagree")
        return self._fitted(r, r0 is not None, fit, samples, choice, ridges, band, vc)

    def _fitted(self, r: EstimateResult, from_crawl: bool, fit: M.PsfFit, samples: Samples, choice: StrokeChoice,
                ridges, band: Band, vc: float) -> FitOutcome:
        """The outcome of a fit that holds: sigmas, the V's geometry, and what the stream keeps of it.

        ``from_crawl``: the fit started from a small V in place of the ridge
        stage's crawl or standstill (``r``).
        """
        cfg = self.config
        U, V, H = fit.U, fit.V, fit.H
        u, v = vc * abs(U) / H, vc * V / H
        # an unlocked cam fitted at the phase the stream predicts (no pick: no search)
        known_phase = self.stroke.unlocked and choice.pick is None and choice.pieces is not None
        su, sv = self.sigmas(fit, vc, choice.variance, searched=not known_phase)
        half_stroke = turn = None
        if from_crawl or ridges.crawl:
            # Crawling, the ridges overlap: v then shows only in how far apart they lean (which
            # vanishes with u) and in the segments' lengths, which the window's blur muddles.
            su = max(su, cfg.fit.crawl_sigma_u * vc)
            sv = max(sv, cfg.fit.crawl_sigma_v * vc * vc / max(u, 0.01 * vc))
        else:
            half_stroke = H  # the next frame's start (crawls leave it: their H is poorly measured)
            if (not self.stroke.unlocked or known_phase) and not ridges.lines:
                turn = (samples, (U, V, H))
        devn = fit.deviance / max(fit.n, 1)
        if ridges.lines and devn < cfg.fit.line_min_deviance:
            # the second chance, beside a masked line, must be a clear V
            return FitOutcome(EstimateResult.invalid(
                f"a sharp line (a scratch on the lens?) was masked, and the V beside it is too weak (deviance "
                f"{devn:.2f} a sample)", r.method), ridges.sigma_gamma, ridges.crawl, half_stroke)
        geometry, sigma_gamma = self.geometry(U, V, H, u, su)
        # a cam with a calibrated share keeps its pick; without one, the triangle competes on every full frame
        # (unless the pick is the fallback's, track_picks)
        trackable = not self.stroke.unlocked or self.stroke.turn_share is not None and (
            choice.pick is not None or known_phase) or self.track_picks and choice.pick is not None
        track = None
        if not from_crawl and not ridges.lines and trackable and u >= cfg.stream.track_min_u * vc:
            # a plain fit: the next frames may start from it (see _stream.tracked_fit); a cam's with its phase and turn
            track = Track(U, V, H, ridges.med, band.rho_max, devn, r.quality, choice.pieces, choice.variance,
                          ridges.crawl)
        result = replace(r, u=float(u), v=float(v), sigma_u=float(su), sigma_v=float(min(sv, 2 * vc)), **geometry)
        return FitOutcome(result, sigma_gamma, ridges.crawl, half_stroke, turn, track, choice.pick, choice.pieces,
                          (U, V, H), devn)

    def phase_pieces(self, phase: float):
        """The pieces of an unlocked cam of known turn share at ``phase`` (its model's, ``CamConfig.model_pieces``)."""
        return M.stroke_pieces(phase, self.stroke.turn_share, n_turn=self.config.cam.model_pieces)

    def _warm_fit(self, r: EstimateResult, P, band: Band, med, lines, vc: float, h_prev: float, pieces=None):
        """The fine fit from the last frame's half-stroke and the ridge stage's slopes, or None when it does not hold.

        On a stream from one sensor H (px) stays put from frame to frame, so
        no H search is needed. The fit is kept when H moved by less than
        ``warm_h_tol`` and its last step was under ``warm_settled`` sigmas;
        or under ``warm_max_step`` sigmas when neither a shorter nor a longer
        H explains the samples better. ``pieces``: the stroke's at a known
        phase (an unlocked cam), else the stroke model's own. Returns
        ``(fit, samples, choice)``.
        """
        cfg = self.config.stream
        H = h_prev
        pieces = self.stroke.pieces(self.config.cam.model_pieces) if pieces is None else pieces
        # (a first step under 1 sigma: the start was at the optimum, and one step suffices)
        fit, samples = self.fine_fit((H * r.u / vc, H * r.v / vc, H), pieces, P, band, med, lines,
                                     cfg.warm_iterations, settle=cfg.warm_settled)
        ok = math.isfinite(fit.U) and math.isfinite(fit.V) and abs(fit.H / H - 1.0) < cfg.warm_h_tol
        if ok and fit.last_step_z >= cfg.warm_settled:
            # still moving: check that no other H (a new sensor or exposure) explains the frame better
            hs = (H / cfg.warm_h_check, H, H * cfg.warm_h_check)
            ok = fit.last_step_z < cfg.warm_max_step and M.best_half_stroke(
                *samples.every(cfg.warm_check_step), self.config.fit.groups, (fit.U / fit.H, fit.V / fit.H), hs,
                pieces=pieces, clip=self.config.fit.clip) == 1
        return (fit, samples, StrokeChoice(pieces, (fit.U, fit.V, fit.H))) if ok else None

    def _search_fit(self, r: EstimateResult, P, band: Band, med, lines, vc: float, pieces=None, h_prev=None):
        """The coarse stage's H search, the stroke model's, and the fine fit: ``(fit, samples, choice)``, or None.

        ``pieces``: an unlocked cam's at a known phase, fitted in place of its
        candidates' search; ``h_prev`` the stream's half-stroke, which an
        unlocked cam's scan of H also tries.
        """
        cfg = self.config.fit
        t1, t2 = math.atan(r.gamma1), math.atan(r.gamma2)
        coarse = self.selector.select(P, band, [(t1, cfg.half_width), (t2, cfg.half_width)], med, lines)
        sparse = coarse.every(cfg.coarse_step)
        scale = self.shape[1] / 256.0  # the half-strokes tried first scale with the frame's width
        h0 = 40.0 * scale
        fit = M.fit_psf_power(*sparse, cfg.groups, (h0 * r.u / vc, h0 * r.v / vc, h0),
                              h_candidates=[h * scale for h in cfg.h_candidates], blur=self._blur, clip=cfg.clip,
                              iterations=cfg.coarse_iterations, covariance=False)
        uvh = (fit.U, fit.V, fit.H)
        if not _v_holds(fit):
            return None
        choice = StrokeChoice(None, uvh)
        if pieces is not None:
            f = self.fit_stroke_model(sparse, pieces, uvh, self.config.cam.h_steps)
            choice = StrokeChoice(pieces, (f.U, f.V, f.H) if f.deviance > -math.inf and f.H > 0 else uvh)
        elif self.stroke != TRIANGLE:
            choice = self.fit_stroke(sparse, uvh, fit.deviance)
        fit, samples = self.fine_fit(choice.uvh, choice.pieces, P, band, med, lines, cfg.iterations)
        if cfg.recentre and _v_holds(fit):
            # more steps, on strips about the V found (the first lay about the coarse stage's)
            again, resampled = self.fine_fit((fit.U, fit.V, fit.H), choice.pieces, P, band, med, lines,
                                             cfg.iterations)
            if _v_holds(again):
                fit, samples = again, resampled
        if self.stroke.unlocked and choice.pieces is not None and self.config.cam.h_scan > 0 and \
                math.isfinite(fit.U) and fit.H > 1.0:
            fit, samples = self._scan_half_stroke(fit, samples, choice.pieces, P, band, med, lines, h_prev)
        if choice.pick is not None and self.config.cam.phase_polish > 0 and math.isfinite(fit.U) and fit.H > 1.0:
            fit, samples, choice = self._polish_phase(fit, samples, choice, P, band, med, lines)
        return fit, samples, choice

    def ray_start(self, samples: Samples, pieces, uvh, h_prev=None):
        """The V ``uvh`` at the H of the scan along its ray (``CamConfig.h_scan``, and ``h_prev``) that explains
        ``samples`` best with the stroke ``pieces``, or None when that is ``uvh``'s own."""
        cam = self.config.cam
        U, V, H = uvh
        k = int(round(cam.h_scan / cam.h_scan_step))
        hs = [H * (1.0 + j * cam.h_scan_step) for j in range(-k, k + 1)]
        if h_prev is not None and h_prev > 1.0:
            hs.append(float(h_prev))
        j = M.best_half_stroke(*samples, self.config.fit.groups, (U / H, V / H), hs, pieces=pieces,
                               clip=self.config.fit.clip, blur=self._blur)
        if j == k:
            return None
        h = hs[j] / H
        return U * h, V * h, H * h

    def _polish_phase(self, fit: M.PsfFit, samples: Samples, choice: StrokeChoice, P, band: Band, med, lines):
        """An unlocked cam's picked phase fitted finely: three phases ``CamConfig.phase_polish`` apart about it and
        the parabola's vertex, with the model's turns on the fine fit's samples (the search compares coarser
        candidates on fewer samples). ``(fit, samples, choice)``, the choice's pick moved to the phase kept."""
        phase, share = choice.pick
        f, ph = best_phase(samples, share, phase, (fit.U, fit.V, fit.H), self.fit_stroke_model, self.config.cam,
                           self.config.fit.iterations, self.config.cam.phase_polish)
        if ph == phase or not (math.isfinite(f.deviance) and f.deviance > fit.deviance):
            return fit, samples, choice
        pieces = M.stroke_pieces(ph, share, n_turn=self.config.cam.model_pieces)
        again, resampled = self.fine_fit((f.U, f.V, f.H), pieces, P, band, med, lines, self.config.fit.iterations)
        if not _v_holds(again):
            return fit, samples, choice
        return again, resampled, choice._replace(pieces=pieces, uvh=(again.U, again.V, again.H), pick=(ph, share))

    def local_phase(self, samples: Samples, uvh, phase: float) -> float | None:
        """An unlocked cam's phase about ``phase`` (the stream's prediction) on a fit's ``samples`` and (U, V, H),
        fitted as the search's pick is polished (:func:`~mmbvel.estimator._cam.best_phase`: three phases
        ``PhaseConfig.check_step`` apart and the parabola's vertex); None when the best lies a step or more from
        ``phase`` (the phase may have jumped: the caller searches the whole period)."""
        step = self.config.phase.check_step
        f, ph = best_phase(samples, self.stroke.turn_share, phase, uvh, self.fit_stroke_model, self.config.cam,
                           self.config.fit.iterations, step)
        if not (math.isfinite(f.deviance) and f.H > 1.0) or abs(ph - phase) >= 0.999 * step:
            return None
        return ph

    def _scan_half_stroke(self, fit: M.PsfFit, samples: Samples, pieces, P, band: Band, med, lines, h_prev=None):
        """An unlocked cam's fit moved to the best H along its ray (``CamConfig.h_scan``; and the stream's
        ``h_prev``, the sensor's, which one frame's search may miss), fitted again from there when that explains
        the samples better: ``(fit, samples)``."""
        start = self.ray_start(samples, pieces, (fit.U, fit.V, fit.H), h_prev)
        if start is None:
            return fit, samples
        again, resampled = self.fine_fit(start, pieces, P, band, med, lines, 2 * self.config.fit.iterations)
        if _v_holds(again) and again.deviance > fit.deviance:
            return again, resampled
        return fit, samples

    # ------------------------------------------------------------------ the steps
    def fine_fit(self, uvh, pieces, P, band: Band, med, lines, iterations: int, settle=None,
                 settle_shape: bool = False):
        """Stage 2: all samples within a few ridge widths of each ridge of the V ``uvh = (U, V, H)``, fitted from there.

        Returns the fit and its :class:`Samples`.
        """
        cfg = self.config.fit
        samples = self.selector.select(P, band, self.fine_strips(uvh), med, lines, reuse=True)
        fit = M.fit_psf_power(*samples, cfg.groups, tuple(uvh), pieces=pieces, blur=self._blur, clip=cfg.clip,
                              iterations=iterations, settle=settle, settle_shape=settle_shape)
        return fit, samples

    def fine_strips(self, uvh) -> list:
        """The fine stage's strips ``(theta, half width)`` about both ridge lines of the V ``uvh = (U, V, H)``."""
        cfg = self.config.fit
        U, V, H = uvh
        # ridge j lies across the segment (U, V +- H): its width goes as 1 / length
        widths = [min(max(cfg.ridge_widths / math.hypot(U, V + sgn * H), cfg.min_half_width), cfg.half_width)
                  for sgn in (1.0, -1.0)]
        return [(math.atan(g), w) for g, w in zip(ridge_slopes(U, V, H), widths)]

    def fit_stroke(self, samples: Samples, uvh, deviance: float) -> StrokeChoice:
        """The stroke model's pieces and the (U, V, H) fitted with them, from the triangle's fit ``uvh``.

        See :func:`~mmbvel.estimator._cam.choose_stroke`.
        """
        return choose_stroke(self.stroke, samples, uvh, deviance, self.fit_stroke_model, self.config.cam)

    def cam_candidates(self, samples: Samples, uvh, deviance: float, turn):
        """An unlocked cam's candidates (see :func:`~mmbvel.estimator._cam.cam_candidates`)."""
        return cam_candidates(samples, uvh, deviance, turn, self.fit_stroke_model, self.config.cam)

    def fit_stroke_model(self, samples: Samples, pieces, start, steps, iterations: int | None = None) -> M.PsfFit:
        """One stroke model fitted to ``samples`` from ``start``: H searched at ``start``'s H times ``steps``, then
        ``iterations`` Fisher steps (``CamConfig.iterations`` by default)."""
        cfg = self.config
        return M.fit_psf_power(*samples, cfg.fit.groups, start, pieces=pieces, blur=self._blur, clip=cfg.fit.clip,
                               iterations=cfg.cam.iterations if iterations is None else iterations,
                               covariance=False, h_candidates=[start[2] * k for k in steps])

    def stroke_profile(self, ridges, P: np.ndarray, band: Band, vc: float, shares, *, unlocked: bool,
                       sample_step: int = 2) -> StrokeProfile | None:
        """One frame fitted with a cam of each turn share of ``shares``, all on one sample set: a
        :class:`~mmbvel.estimator._cam.StrokeProfile`, or None (a crawl, or no V to fit).

        The samples are every ``sample_step``-th of the coarse stage's (those
        within ``FitConfig.half_width`` of either ridge line of ``ridges``, a
        ridge stage's outcome); the coarse stage's triangle fit on every
        ``FitConfig.coarse_step``-th of them gives the start. ``unlocked``:
        the stroke's phase is fitted at every share, else it is 0 (a locked
        cam). See :func:`~mmbvel.estimator._cam.stroke_profile`.
        """
        cfg = self.config.fit
        r = ridges.result
        if not r.valid or r.u < 0.1 * vc:
            return None  # a crawl: the ridges overlap, and the V's shape tells the turns nothing
        t1, t2 = math.atan(r.gamma1), math.atan(r.gamma2)
        coarse = self.selector.select(P, band, [(t1, cfg.half_width), (t2, cfg.half_width)], ridges.med,
                                      ridges.lines)
        # the coarse stage's triangle, as _search_fit starts it
        scale = self.shape[1] / 256.0
        h0 = 40.0 * scale
        fit = M.fit_psf_power(*coarse.every(cfg.coarse_step), cfg.groups, (h0 * r.u / vc, h0 * r.v / vc, h0),
                              h_candidates=[h * scale for h in cfg.h_candidates], blur=self._blur, clip=cfg.clip,
                              iterations=cfg.coarse_iterations, covariance=False)
        if not _v_holds(fit) or fit.deviance < cfg.min_deviance:
            return None
        samples = coarse.every(sample_step)
        scan = (lambda pieces, uvh: self.ray_start(samples, pieces, uvh)) if self.config.cam.h_scan > 0 else None
        return stroke_profile(samples, (fit.U, fit.V, fit.H), fit.deviance, shares, unlocked, self.fit_stroke_model,
                              self.config.cam, scan=scan)

    def not_a_modulation(self, samples: Samples, uvh, pieces, vc: float) -> str | None:
        """Why a fitted V is no modulation's (a plain blur, a sharp frame), or None: the checks of a plain fit."""
        cfg = self.config.fit
        U, V, H = uvh
        if H < cfg.min_h * self.shape[1] / 256.0 and abs(U) > cfg.flat_v * H:
            # a V this short and flat is one blur direction split by speckle (a plain motion blur, a
            # sharp frame); a short stroke at low speed still makes a clear, steep V
            return (f"the V came out flat with a half-stroke of {H:.1f} px: too short to be the modulation "
                    "(a plain motion blur or a sharp frame?)")
        if abs(U) > cfg.plain_flat * H and M.plain_blur_evidence(
                *samples.every(cfg.plain_step), cfg.groups, uvh, pieces=pieces, clip=cfg.clip,
                rounds=1) < cfg.plain_min_evidence:
            # the stroke adds nothing a plain blur along the same path would not explain
            return "the V explains the spectrum no better than a plain motion blur: no modulation in the frame"
        if max(math.atan2(abs(U), abs(V + H)), math.atan2(abs(U), abs(V - H))) > self.config.ridge.seed_max_theta:
            # a ridge beyond the directions the seeds may take, next to the omega_y axis (whose bins the fit
            # leaves out): one arm lies along the driving direction, a plain blur split by a speckle bump
            u, v = vc * abs(U) / H, vc * V / H
            return (f"the V model put a ridge next to the omega_y axis (v = {v:.3g}, u = {u:.3g}): one arm along "
                    "the driving direction, a plain motion blur (no modulation?) or |v| too close to vc")
        return None

    def sigmas(self, fit: M.PsfFit, vc: float, stroke_var=(0.0, 0.0), *, searched: bool = True,
               cam: bool = False) -> tuple[float, float]:
        """sigma_u, sigma_v of ``u = vc U / H``, ``v = vc V / H``.

        The fit's covariance (the inverse Fisher information, every sample
        independent) propagated through the Jacobian of (u, v) in (U, V, H)
        and scaled by the stroke model's sigma scale (``FitConfig.sigma_scale``,
        an unlocked cam's ``CamConfig.sigma_scale``); for an unlocked cam the
        spread of u / vc, v / vc over its candidates (``stroke_var``) is added
        in quadrature. Not ``searched``: an unlocked cam fitted at a phase
        the stream knows, whose sigmas are a locked cam's. ``cam``: the
        sigmas of an unlocked cam's search whatever this stage's stroke (a
        frame tracked with the stroke the triangle's frame fell back to).
        """
        U, V, H = fit.U, fit.V, fit.H
        unlocked = (self.stroke.unlocked or cam) and searched
        scale = self.config.cam.sigma_scale if unlocked else self.config.fit.sigma_scale
        Jac = np.array([[vc / H, 0.0, -vc * abs(U) / H**2], [0.0, vc / H, -vc * V / H**2]])
        cov = Jac @ fit.cov @ Jac.T * scale**2
        su, sv = math.sqrt(max(cov[0, 0], 0.0)), math.sqrt(max(cov[1, 1], 0.0))
        if unlocked:
            # the turn and phase picked from a few candidates: their spread is part of the error
            su, sv = math.hypot(su, vc * math.sqrt(stroke_var[0])), math.hypot(sv, vc * math.sqrt(stroke_var[1]))
        return su, sv

    @staticmethod
    def geometry(U: float, V: float, H: float, u: float, su: float):
        """The fitted V's slopes and angles (:func:`~mmbvel.estimator._slopes.v_geometry`) and its ridge slopes'
        standard errors (for the next frame's constraint windows)."""
        g1, g2 = ridge_slopes(U, V, H)
        sigma_gamma = (su / max(u, 1e-9) * abs(g1), su / max(u, 1e-9) * abs(g2))
        return v_geometry(g1, g2), sigma_gamma

    def share_score(self, samples: Samples, uvh, share: float, phase: float = 0.0) -> tuple[float, float]:
        """A cam's turn share's score and information on a fit's samples, at the stroke ``phase`` it was fitted at
        (:func:`~mmbvel.estimator._learn.share_score`)."""
        cfg = self.config
        return share_score(*samples.every(cfg.learn.sample_step), cfg.fit.groups, uvh, share, blur=self._blur,
                           clip=cfg.fit.clip, step=cfg.learn.step, n_turn=cfg.cam.model_pieces, rounds=1,
                           phase=phase)

    def wide_samples(self, P: np.ndarray, band: Band, uvh, med: np.ndarray) -> Samples:
        """The samples within ``FitConfig.half_width`` of either ridge line of the V ``uvh``, as the coarse stage
        takes them: the turns' signature lies beside the ridges, beyond the fine fit's narrower strips."""
        hw = self.config.fit.half_width
        return self.selector.select(P, band, [(math.atan(g), hw) for g in ridge_slopes(*uvh)], med)

    def share_profile_score(self, samples: Samples, uvh, share: float, phase: float) -> tuple[float, float]:
        """An unlocked cam's turn share's slope and curvature of the log-likelihood on a fit's samples, at ``phase``.

        Every ``LearnConfig.sample_step``-th sample is fitted as a cam of
        ``share`` and of ``share`` -+ ``LearnConfig.profile_step``, each from
        the frame's (U, V, H) ``uvh`` (a profile of the likelihood in the
        share, the other parameters refitted): the slope and the (negative)
        curvature of the three deviances' parabola, halved. Unlike the
        efficient score at a fixed fit, the profile holds where the model's
        change with the share is curved (on a 20 s drive a locked cam of
        0.1 profiled to 0.111, the score to 0.118).

        Returns
        -------
        g, info : float
            The log-likelihood's slope and minus its curvature per unit of
            share (``info`` may be negative on one frame), or NaN where a fit
            did not hold.
        """
        cfg = self.config
        step = cfg.learn.profile_step
        sub = samples.every(cfg.learn.sample_step)
        lo = max(share - step, 0.0)
        d = []
        for s in (lo, lo + step, lo + 2 * step):
            f = self.fit_stroke_model(sub, M.stroke_pieces(phase, s, n_turn=cfg.cam.model_pieces), uvh, (1.0,),
                                      cfg.learn.profile_iterations)
            if not (math.isfinite(f.deviance) and f.H > 1.0):
                return math.nan, math.nan
            d.append(f.deviance)
        return (d[2] - d[0]) / (4.0 * step), -(d[0] - 2.0 * d[1] + d[2]) / (2.0 * step * step)

    def turn_score(self, samples: Samples, uvh, phase: float = 0.0) -> float:
        """The score test for rounded turns on a fit's samples (:func:`~mmbvel.estimator._score.turn_score`), the
        rounded stroke at ``phase``."""
        cfg = self.config.fit
        return turn_score(*samples, cfg.groups, uvh, blur=self._blur, clip=cfg.clip, phase=phase)

    def turn_scores(self, samples: Samples, uvh, phases) -> list[float]:
        """:meth:`turn_score` at each of ``phases``, on one set of levels (:func:`~mmbvel.estimator._score.turn_scores`)."""
        cfg = self.config.fit
        return turn_scores(*samples, cfg.groups, uvh, phases, blur=self._blur, clip=cfg.clip)

    @staticmethod
    def _invalid(kept: FitOutcome, reason: str) -> FitOutcome:
        return kept._replace(result=EstimateResult.invalid(reason, kept.result.method))
