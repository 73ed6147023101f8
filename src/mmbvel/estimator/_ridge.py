"""The ridge stage: the two ridge lines of the power spectrum, and the velocity their slopes give (paper Sec. III).

The spectrum is resampled on a polar grid and each ring divided by its
median (whitened), so background is about 1 and the ridges stand out. Then,
by method (:mod:`mmbvel.estimator._methods`): ridge points in two windows of
direction (the half-planes, the constraint windows, or windows about the
seeds the angular profile gives), a line through each window's points, and
u, v from the two slopes (eqs. 7-8). ``spectral-fit`` gets a second chance
on a frame spoiled by a sharp straight line (a scratched lens).

:meth:`RidgeStage.run` takes a frame's power spectrum and returns a
:class:`RidgeOutcome`.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from . import _spectrum as S
from ._config import RidgeConfig
from ._frontend import Band
from ._methods import Method
from ._profile import (
    ambiguity,
    median,
    profile_contrast,
    profile_peaks,
    profile_ridge,
    rival_directions,
    seed_directions,
)
from ._result import EstimateResult
from ._slopes import clip01, v_geometry, velocity_and_sigma
from ._windowed import FullSpectrum, WindowedSpectrum, constraint_windows

__all__ = ["Ridges", "RidgeOutcome", "RidgeStage"]

# the errors after which spectral-fit looks for a sharp line to mask
_LINE_TRIGGERS = ("only one blur direction", "ambiguous ridges")
_NO_SIGMA = (math.inf, math.inf)


class Ridges(NamedTuple):
    """A ridge fit: its estimate, the ridge slopes' standard errors, and whether both ridges came from one window.

    ``crawl``: the two search windows overlapped and the ridges were found
    ring by ring together (a crawl or standstill, whose u is poorly known).
    """

    result: EstimateResult
    sigma_gamma: tuple[float, float] = _NO_SIGMA
    crawl: bool = False
    rivals: tuple = ()


class RidgeOutcome(NamedTuple):
    """What the ridge stage returns for a frame.

    Attributes
    ----------
    result : EstimateResult
    sigma_gamma : (float, float)
        The ridge slopes' standard errors (the next frame's constraint
        windows widen with them).
    crawl : bool
        See :class:`Ridges`.
    lines : tuple of float
        Directions of the sharp lines masked before the V was found.
    med : ndarray or None
        The rings' medians of the whole polar spectrum (None on the
        constraint windows' path).
    rivals : tuple of Ridges
        A frame refused as ambiguous (``spectral-fit``): the V's that the
        ridges and their rivals make, the ridges' first, each valid, for the
        model fit to decide between (:mod:`~mmbvel.estimator._rivals`).
    """

    result: EstimateResult
    sigma_gamma: tuple[float, float]
    crawl: bool
    lines: tuple
    med: np.ndarray | None
    rivals: tuple = ()

    def candidate(self, ridges: Ridges) -> RidgeOutcome:
        """This outcome with the result of ``ridges`` (one of :attr:`rivals`) in place of its own."""
        return self._replace(result=ridges.result, sigma_gamma=ridges.sigma_gamma, crawl=ridges.crawl, rivals=())


class _Frame(NamedTuple):
    """What the ridge stage knows of the frame besides its spectrum."""

    grid: S.PolarGrid
    vc: float
    prev: EstimateResult | None
    prev_sigma_gamma: tuple[float, float]


class RidgeStage:
    """The ridge stage of one method.

    Parameters
    ----------
    method : Method
    config : RidgeConfig
    limits : (float, float, float)
        The admissible speed changes between frames ``(du_up, du_down,
        dv_max)`` in the unit of vc, for the constraint windows.
    """

    def __init__(self, method: Method, config: RidgeConfig, limits):
        self.method = method
        self.config = config
        self.limits = limits

    def run(self, P: np.ndarray, band: Band, vc: float, prev: EstimateResult | None,
            prev_sigma_gamma=_NO_SIGMA) -> RidgeOutcome:
        """The ridge lines of the power spectrum ``P`` and the velocity they give.

        ``prev`` is the last valid estimate and ``prev_sigma_gamma`` its
        ridge slopes' standard errors (the constrained methods search within
        the windows they allow).
        """
        frame = _Frame(band.grid, vc, prev, prev_sigma_gamma)
        if self.method.constrained and prev is not None:
            # the constraints say where both ridges must be: sample only there (and sparsely
            # for the rings' medians), the full spectrum only if a ridge is lost
            windows = self.constraint_windows(vc, prev, prev_sigma_gamma)
            ridges = self._from_spectrum(WindowedSpectrum(P, band, windows), frame, windows=windows)
            return RidgeOutcome(*ridges[:3], lines=(), med=None)
        polar = S.polar_spectrum(P, band.grid)
        med = S.ring_medians(polar)
        white = S.whiten_rings(polar, out=polar, med=med)
        ridges = self._from_spectrum(FullSpectrum(white, band), frame)
        lines = ()
        if not ridges.result.valid and self.method.model_fit:
            ridges, lines = self._without_fixed_lines(white, band, frame, ridges)
        return RidgeOutcome(*ridges[:3], lines=lines, med=med, rivals=ridges.rivals)

    def constraint_windows(self, vc: float, prev: EstimateResult, prev_sigma_gamma) -> list:
        """The admissible ridge directions after ``prev`` (see :func:`~mmbvel.estimator._windowed.constraint_windows`)."""
        return constraint_windows(prev, prev_sigma_gamma, vc, self.limits)

    def ridges(self, spec, band: Band, vc: float, prev: EstimateResult | None = None, prev_sigma_gamma=_NO_SIGMA,
               *, windows=None) -> Ridges:
        """The ridges of a whitened spectrum (a :class:`~mmbvel.estimator._windowed.FullSpectrum` or
        :class:`~mmbvel.estimator._windowed.WindowedSpectrum` on ``band``'s grid).

        ``windows`` (pairs of directions, radians) are searched when given;
        else the method's own: the constraint windows after ``prev``, the
        half-planes, or windows about the angular profile's seeds.
        """
        return self._from_spectrum(spec, _Frame(band.grid, vc, prev, prev_sigma_gamma), windows)

    def _from_spectrum(self, spec, frame: _Frame, windows=None) -> Ridges:
        """:meth:`ridges` with what it knows of the frame in one tuple."""
        seeded = self.method.seeded
        contrast = math.inf  # the paper's methods need no angular profile: their points stand alone
        peaks = None
        if seeded:
            profile = S.angular_profile(spec.full())
            contrast = profile_contrast(profile)
            if contrast < 1.3:
                return self._invalid(f"no blur ridges in the spectrum (angular contrast {contrast:.2f}): "
                                     "no texture, pure noise or no blur")
            peaks = profile_peaks(profile, frame.grid.theta)
        prev = frame.prev
        if windows is not None:
            pass  # the caller sampled the spectrum in these constraint windows
        elif self.method.constrained and prev is not None:
            windows = self.constraint_windows(frame.vc, prev, frame.prev_sigma_gamma)
        elif not seeded:
            windows = [(-math.pi / 2, 0.0), (0.0, math.pi / 2)]
        else:
            return self._from_seeds(spec, frame, peaks, contrast)
        return self._fit_windows(spec, frame, windows, contrast, peaks)

    def _from_seeds(self, spec, frame: _Frame, peaks, contrast: float) -> Ridges:
        """The seeded methods' ridges: in windows about the profile's seeds, or first beside a line at theta = 0."""
        cfg = self.config
        theta = frame.grid.theta
        lim = cfg.seed_max_theta
        seeds = seed_directions(peaks, theta, cfg=cfg)
        # A strong straight edge across the driving direction (zebra stripes) puts a line at
        # theta = 0 that can outshine the V: try the best V away from theta = 0 first.
        # (the line's shoulders reach several degrees out: peaks within zero_line of it are its own)
        alt = seed_directions(peaks, theta, exclude_zero=cfg.zero_line, cfg=cfg)
        if alt is not None and alt != seeds and alt[0][0] + alt[0][1] < alt[1][0] - alt[1][1]:
            gap = math.radians(3.0)  # the windows stay off the line itself
            alt_windows = [(max(alt[0][0] - alt[0][1], -lim), min(alt[0][0] + alt[0][1], -gap)),
                           (max(alt[1][0] - alt[1][1], gap), min(alt[1][0] + alt[1][1], lim))]
            first = self._fit_windows(spec, frame, alt_windows, contrast, peaks, profile_seeds=False)
            if first.result.valid:
                return self._unambiguous(first, peaks, theta, frame.vc)
        if seeds is None:
            return self._invalid("only one blur direction found: no modulation in the frame (or |v| >= vc)")
        # painted edges along x put a line on the omega_y axis: the windows stop short of it
        windows = [(max(s - w, -lim), min(s + w, lim)) for s, w in seeds]
        return self._unambiguous(self._fit_windows(spec, frame, windows, contrast, peaks), peaks, theta, frame.vc)

    def _without_fixed_lines(self, white: np.ndarray, band: Band, frame: _Frame, failed: Ridges):
        """A frame spoiled by a sharp straight line (a scratch on the lens, a wire): the V beside it.

        A line that does not move with the ground is not blurred: its
        spectrum is a narrow line through the origin, far stronger than the
        ridges, and the frame reads as one blur direction or as ambiguous.
        Such a line keeps its power out to the outer rings, where a painted
        line on the road, blurred like the texture, has none left (outside
        the ridges): so the strongest direction is masked (every sample
        within ``line_bins`` bins of its line) only when it is still
        ``line_min_outer`` times the background beyond ``line_outer_rho``,
        and the V sought again, up to ``max_lines`` times; the fit then
        leaves those samples out too. The frame stays invalid unless a
        balanced, unambiguous V is found.

        Returns the ridges and the directions of the lines masked (none
        when the V was not found).
        """
        cfg = self.config
        err = failed.result.error or ""
        if not any(k in err for k in _LINE_TRIGGERS):
            return failed, ()
        grid = band.grid
        theta = grid.theta
        h, w = grid.shape
        width = cfg.line_bins / max(h, w)
        rho = grid.rho[:, None]
        half = np.arcsin(np.minimum(width / rho, 1.0))  # the line's half-width in angle, ring by ring
        masked = white.copy()
        lines = []
        for _ in range(cfg.max_lines):
            pk = profile_peaks(S.angular_profile(masked), theta)
            inside = pk.maxima[np.abs(theta[pk.maxima]) <= cfg.seed_max_theta]
            if inside.size == 0:
                break
            t = float(theta[inside[np.argmax(pk.sm[inside])]])
            d = np.abs((theta[None, :] - t + math.pi / 2) % math.pi - math.pi / 2)
            # a sharp line keeps its power out to the outer rings; a painted line on the ground is
            # blurred with the texture, and there only a ridge is left
            near = d <= half
            on = white[near & (grid.rho > cfg.line_outer_rho)[:, None]]
            if not (on.size and median(on) >= cfg.line_min_outer):
                break
            masked[near] = 1.0  # the whitened background level
            lines.append(t)
            r = self._from_spectrum(FullSpectrum(masked, band), frame)
            if r.result.valid:
                return r, tuple(lines)
        return failed, ()

    def _unambiguous(self, r: Ridges, peaks, theta: np.ndarray, vc: float) -> Ridges:
        """Invalid when another direction on a ridge's side of the profile is nearly as strong as that ridge.

        Painted grids (a manhole cover), zebra stripes or cracks add straight
        spectral lines; when one is within ``ambiguous`` of a ridge's height
        the frame cannot tell which is the ridge, and a wrong pick reads u
        off by 5-40 %. A crawl (both ridges in one window) is not checked.
        With ``rival_fits`` (``spectral-fit``) the refusal, and a frame
        whose rival stands ``contested`` of a ridge's height, carry the V's
        the ridges and their strongest rivals make (:attr:`Ridges.rivals`),
        for the model fit to decide between (:mod:`~mmbvel.estimator._rivals`).
        """
        if not r.result.valid or r.crawl:
            return r
        res = r.result
        cfg = self.config
        ridges = (math.atan(res.gamma1), math.atan(res.gamma2))
        a = ambiguity(peaks, theta, ridges, cfg=cfg)
        decide = cfg.rival_fits and self.method.model_fit
        level = min(cfg.contested, cfg.ambiguous) if decide else cfg.ambiguous  # rivals from this height on
        if a < level:
            return r
        out = r if a < cfg.ambiguous else self._invalid(
            f"ambiguous ridges: another direction is {100 * a:.0f}% as strong as a ridge "
            "(painted lines, a grid or a crack in view?)")
        if not decide:
            return out
        return out._replace(rivals=self._rival_vs(r, rival_directions(peaks, theta, ridges, level, cfg=cfg), vc))

    def _rival_vs(self, r: Ridges, rivals, vc: float) -> tuple:
        """The ridges' V ``r`` and the V's made by putting each rival (``(theta, half_width)`` or None, a ridge's
        side each) in place of its ridge, one or both: those that make a measurable V."""
        res = r.result
        own = ((res.gamma1, r.sigma_gamma[0]), (res.gamma2, r.sigma_gamma[1]))
        alt = [None if c is None else (math.tan(c[0]), (1.0 + math.tan(c[0]) ** 2) * max(c[1], math.radians(1.0)))
               for c in rivals]
        out = [r]
        for pick in ((1, 0), (0, 1), (1, 1)):
            if any(k and a is None for k, a in zip(pick, alt)):
                continue
            (g1, s1), (g2, s2) = (a if k else o for k, a, o in zip(pick, alt, own))
            if not (g1 < 0.0 < g2):
                continue
            u, v, su, sv = velocity_and_sigma(g1, g2, s1, s2, vc)
            if not (math.isfinite(u) and 0.0 < u <= self.config.max_u_over_vc * vc and abs(v) < vc):
                continue
            out.append(Ridges(replace(res, u=float(u), v=float(v), sigma_u=float(su),
                                      sigma_v=_capped_sigma_v(sv, vc), **v_geometry(g1, g2)), (s1, s2)))
        return tuple(out) if len(out) > 1 else ()

    def _fit_windows(self, spec, frame: _Frame, windows, contrast: float, peaks, *,
                     profile_seeds: bool = True) -> Ridges:
        """Ridge points in the two windows, a line through each, and the velocity.

        With ``profile_seeds`` (spectral-fit, the seeds' own windows), a window
        with too few ridge points takes its ridge's direction from the angular
        profile (:func:`~mmbvel.estimator._profile.profile_ridge`): the model
        fit then has to confirm it.
        """
        cfg, method = self.config, self.method
        margin = method.margin(cfg)
        pairs = None
        if method.seeded and windows[0][1] >= windows[1][0]:
            # the two search windows overlap (crawling): find both ridges ring by ring together
            pairs = S.ridge_point_pairs(spec.full(), frame.grid, windows[0][0], windows[1][1], margin=margin)
        beta_prev = frame.prev.beta if frame.prev is not None else 0.0
        fits = ([], [], [], [], [])  # gammas, sigmas, counts, peaks, energies
        if pairs is None and not method.seeded:
            # both constraint windows in one pass (the loop's fits, to rounding); the loop
            # only when a window lost its ridge (or on the whole spectrum)
            fitted = spec.line_fits(margin, beta_prev if method.weighted else None, cfg.min_points)
            if fitted is not None:
                fits = fitted
                windows = ()
        failure = None
        for i, (lo, hi) in enumerate(windows):
            failure = self._fit_window(spec, frame, i, lo, hi, pairs, margin, beta_prev,
                                       peaks if profile_seeds and method.model_fit and pairs is None else None, fits)
            if failure:
                break
        gammas, sigmas, counts, heights, energies = fits
        if failure is None:
            # Both strokes last T/2 whatever the phase, so both ridges carry about equal
            # energy; one ridge far weaker than the other is a single blur direction.
            # (a ridge seeded from the profile has no points to weigh: the seeds' heights were compared)
            balance = 1.0 if any(math.isnan(e) for e in energies) else min(energies) / max(max(energies), 1e-12)
            if balance < cfg.min_balance:
                weak = "up-stroke" if energies[0] < energies[1] else "return-stroke"
                failure = (f"only one blur direction: the {weak} ridge has {100 * balance:.0f}% of the other's "
                           "energy (no modulation, or |v| >= vc)")
        if failure is not None:
            if pairs is not None:
                # one ridge along omega_x that never splits in two: the V is closed, u ~ 0
                return self._standstill(windows[1][1], contrast, frame.vc)._replace(crawl=True)
            return self._invalid(failure)
        r = self._from_slopes(gammas, sigmas, counts, heights, contrast, frame.vc)
        if pairs is not None and r.result.valid:
            # ridges resolved only on the outer rings: speckle can split one ridge in two,
            # so a crawl cannot be told from standstill better than about u itself
            res = r.result
            r = r._replace(result=replace(res, sigma_u=max(res.sigma_u, 0.5 * res.u)))
        return r._replace(crawl=pairs is not None)

    def _fit_window(self, spec, frame: _Frame, i: int, lo: float, hi: float, pairs, margin: float,
                    beta_prev: float, peaks, fits) -> str | None:
        """Window i's ridge line, appended to ``fits``; or why its ridge was not found.

        ``peaks``, when given, may seed a ridge with too few points from the
        angular profile.
        """
        cfg, method = self.config, self.method
        if pairs is not None:
            wx, wy, pw, tp = pairs[i]
        else:
            wx, wy, pw, tp = spec.points(i, lo, hi, margin)
        if wx.size < cfg.min_points and method.constrained and frame.prev is not None:
            # the constraint lost the ridge (e.g. after a bad frame): release it
            lo, hi = (-math.pi / 2, 0.0) if i == 0 else (0.0, math.pi / 2)
            wx, wy, pw, tp = S.ridge_points(spec.full(), frame.grid, lo, hi, margin=margin)
        gammas, sigmas, counts, heights, energies = fits
        if wx.size < cfg.min_points:
            seed = None if peaks is None else profile_ridge(peaks, frame.grid.theta, lo, hi, pw, cfg)
            if seed is None:
                which = "up-stroke" if i == 0 else "return-stroke"
                return f"the {which} ridge was not found ({wx.size} ridge points): no usable modulated blur"
            # too noisy for ridge points, but the angular profile holds the ridge: its direction
            # seeds the model fit, which then has to explain the spectrum on its own
            g, sg, height = seed
            energy = math.nan
        else:
            g, sg = method.fit_line(wx, wy, pw, tp, beta_prev, cfg)
            height = median(pw)
            energy = float(np.sum(np.maximum(pw - 1.0, 0.0)))
        gammas.append(g)
        sigmas.append(sg)
        counts.append(int(wx.size))
        heights.append(height)
        energies.append(energy)
        return None

    def _from_slopes(self, gammas, sigmas, counts, heights, contrast: float, vc: float) -> Ridges:
        """The estimate from the two ridge slopes and their standard errors, with the checks that they make a V."""
        cfg = self.config
        g1, g2 = gammas
        s1, s2 = sigmas
        sigma_gamma = (s1, s2)
        if not (math.isfinite(g1) and math.isfinite(g2)):
            return self._invalid("ridge fit failed (degenerate ridge points)", sigma_gamma)
        if g1 > 2 * s1 or g2 < -2 * s2:
            return self._invalid("both ridges on one side of omega_x: not a V (|v| >= vc, or vc is wrong)", sigma_gamma)
        # within their noise of the omega_x axis (a crawl): the ridges cannot have crossed it
        g1, g2 = min(g1, 0.0), max(g2, 0.0)
        d = g1 - g2
        if d == 0.0:
            return self._standstill(math.radians(4.5), contrast, vc)
        u, v, sigma_u, sigma_v = velocity_and_sigma(g1, g2, s1, s2, vc)
        sigma_v = _capped_sigma_v(sigma_v, vc)
        near_axis = math.radians(cfg.axis_deg)
        if abs(math.atan(g1)) > near_axis and abs(math.atan(g2)) > near_axis:
            return self._invalid("only one blur direction: both ridges lie along the omega_y axis (no modulation, "
                                 "or u >> vc)", sigma_gamma)
        if not math.isfinite(u) or u > cfg.max_u_over_vc * vc:
            return self._invalid("ridges nearly parallel to the omega_y axis: speed beyond the measurable range "
                                 "(u >> vc) or no modulation", sigma_gamma)
        quality = (clip01((min(heights) - 3.0) / 30.0) * clip01((contrast - 1.3) / 2.0)
                   * min(1.0, max(min(counts), cfg.min_points) / 20.0))
        result = EstimateResult(u=float(u), v=float(v), sigma_u=float(sigma_u), sigma_v=float(sigma_v),
                                **v_geometry(g1, g2), quality=quality, valid=True, error=None,
                                method=self.method.name, n_points=(counts[0], counts[1]))
        return Ridges(result, sigma_gamma)

    def _standstill(self, merged_halfwidth: float, contrast: float, vc: float) -> Ridges:
        """Standstill: a single ridge on the omega_x axis; u is 0 to within the ridge's width, v unknown."""
        # the two ridges (at +-atan(u / vc)) would have split beyond about this width
        slack = math.radians(4.0)
        sigma_u = vc * math.tan(max(merged_halfwidth - slack, math.radians(0.5)) / 2)
        result = EstimateResult(
            u=0.0, v=0.0, sigma_u=float(sigma_u), sigma_v=float(vc),
            m1=math.inf, m2=-math.inf, alpha=math.pi / 2, beta=0.0, gamma1=0.0, gamma2=0.0,
            quality=float(np.clip((contrast - 1.3) / 2.0, 0.0, 1.0) * 0.5),
            valid=True, error=None, method=self.method.name, n_points=(0, 0),
        )
        return Ridges(result, (sigma_u / vc, sigma_u / vc))

    def _invalid(self, reason: str, sigma_gamma=_NO_SIGMA) -> Ridges:
        return Ridges(EstimateResult.invalid(reason, self.method.name), sigma_gamma)


def _capped_sigma_v(sigma_v: float, vc: float) -> float:
    """sigma_v at most 2 vc: |v| < vc for a V, so a sigma beyond twice that says no more than "unknown" (which a
    non-finite one says too)."""
    return float(min(sigma_v, 2 * vc)) if math.isfinite(sigma_v) else float(2 * vc)
