"""The whitened polar spectrum the ridge stage searches: all of it, or only the constraint windows (eqs. 26-34).

Both kinds answer the ridge stage's questions the same way: the ridge points
of window i (:meth:`FullSpectrum.points`), the whole whitened spectrum
(:meth:`FullSpectrum.full`, for a ridge the constraints lost), and the line
fits of all windows at once where that is cheaper
(:meth:`WindowedSpectrum.line_fits`; None: fit window by window).
"""

from __future__ import annotations

import math

import numpy as np

from . import _compiled as C
from . import _spectrum as S
from ._frontend import Band
from ._slopes import angle_sigmas

__all__ = ["FullSpectrum", "WindowedSpectrum", "constraint_windows"]


class FullSpectrum:
    """The whole ring-whitened polar spectrum ``white`` (rings x directions) on ``band``'s polar grid."""

    def __init__(self, white: np.ndarray, band: Band):
        self.white = white
        self._grid = band.grid

    def points(self, i: int, lo: float, hi: float, margin: float):
        """``(wx, wy, power, theta)`` of the window ``(lo, hi)``: :func:`~mmbvel.estimator._spectrum.ridge_points`."""
        return S.ridge_points(self.white, self._grid, lo, hi, margin=margin)

    def full(self) -> np.ndarray:
        return self.white

    def line_fits(self, margin: float, beta_prev: float | None, min_points: int):
        """None: the full spectrum's windows are fitted one by one."""
        return None


class WindowedSpectrum:
    """The whitened polar spectrum sampled only inside the constraint windows (paper eqs. 30-34).

    One remap samples every MEDIAN_STEP-th direction (for the rings'
    medians) and both windows' directions; both windows' ridge points come
    from one pass over all rings (:func:`~mmbvel.estimator._spectrum.ridge_points_windows`),
    the same points as :func:`~mmbvel.estimator._spectrum.ridge_points` on
    the full whitened spectrum. The full polar spectrum is computed only
    when asked for (a lost ridge).
    """

    def __init__(self, P: np.ndarray, band: Band, windows):
        import cv2

        self._P = P
        self._grid = band.grid
        self._windows = windows
        slices, n = S.window_columns(band.grid, windows)
        self._slices = slices
        n_med = band.n_med
        m = len(windows)
        cache = band.window_maps
        maps = cache.get((m, n))
        if maps is None:
            # the medians' directions stay; each frame writes its windows' after them
            maps = np.empty((2, band.grid.rho.size, n_med + m * n), np.float32)
            maps[:, :, :n_med] = band.maps[:, :, :: S.MEDIAN_STEP]
            if len(cache) >= 16:  # widths wander after a lost ridge: keep memory flat
                cache.clear()
            cache[(m, n)] = maps
        for j, (a, b) in enumerate(slices):
            c = n_med + j * n
            maps[:, :, c : c + b - a] = band.maps[:, :, a:b]
            if b - a < n:
                maps[:, :, c + b - a : c + n] = band.maps[:, :, b - 1 : b]
        samples = cv2.remap(P, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        self.med = S.ring_medians(samples[:, :n_med], step=1)
        white = np.divide(samples[:, n_med:], self.med)
        self._white = white.reshape(white.shape[0], len(windows), n)
        self._points = None
        self._margin = None
        self._full = None

    def points(self, i: int, lo: float, hi: float, margin: float):
        """``(wx, wy, power, theta)`` of window i, as :func:`~mmbvel.estimator._spectrum.ridge_points` gives them."""
        if self._points is None or margin != self._margin:
            *arrays, counts = S.ridge_points_windows(self._white, self._grid, self._windows, margin=margin,
                                                     slices=self._slices)
            self._points, a = [], 0
            for c in counts:
                self._points.append(tuple(x[a : a + c] for x in arrays))
                a += c
            self._margin = margin
        return self._points[i]

    def line_fits(self, margin: float, beta_prev: float | None, min_points: int):
        """The paper's line fits in all windows at once, or None if a window has fewer than ``min_points`` points.

        Returns ``(gammas, sigmas, counts, peaks, energies)``, lists with an
        entry per window: what the ridge stage gathers window by window from
        :func:`~mmbvel.estimator._spectrum.fit_ridge_line` (weighted by
        :func:`~mmbvel.estimator._methods.paper_weights` when ``beta_prev``
        is given), to rounding: the sums run over every ring with zero
        weight where no point was kept.
        """
        wx, wy, pw, tp, keep = S.ridge_lanes(self._white, self._grid, self._windows, margin=margin,
                                               slices=self._slices)
        if C.KERNEL is not None and wx.dtype == np.float64 and pw.dtype == np.float32 and keep.dtype == bool:
            return _compiled_line_fits(wx, wy, pw, tp, keep, beta_prev, min_points)
        n = np.add.reduce(keep, axis=1, dtype=float)
        counts = [int(c) for c in n.tolist()]
        if min(counts) < min_points:
            return None
        if beta_prev is None:
            w = keep.astype(float)
        else:
            # paper_weights, each window's power normalised by its own strongest point
            w_p = pw / np.maximum.reduce(np.where(keep, pw, np.float32(0.0)), axis=1, keepdims=True)
            d = np.mod(tp - (math.pi / 2 + beta_prev) + math.pi / 2, math.pi) - math.pi / 2
            w = np.maximum(np.abs(d) / (math.pi / 2) * w_p, 1e-9)
            w *= keep
            w *= (n / np.add.reduce(w, axis=1))[:, None]  # mean 1 over each window's points
        # fit_ridge_line in every window (eq. 37 and the sandwich variance)
        wx_ = w * wx
        sxx = np.add.reduce(wx_ * wx, axis=1)
        gamma = np.add.reduce(wx_ * wy, axis=1) / sxx
        r = wy - gamma[:, None] * wx
        n_eff = n * n / np.add.reduce(w * w, axis=1)
        s2 = np.add.reduce(w * r * r, axis=1) / np.maximum(n * (1.0 - 1.0 / n_eff), 1e-12)
        var = s2 * np.add.reduce(wx_ * wx_, axis=1) / (sxx * sxx)
        gammas = gamma.tolist()
        if not all(x > 0 for x in sxx.tolist()) or not all(map(math.isfinite, gammas)):
            return None
        # the median power of each window's points (as profile.median) and its energy above the background
        srt = np.sort(np.where(keep, pw, np.float32(np.inf)), axis=1)
        peaks = []
        for j, c in enumerate(counts):
            h = c // 2
            peaks.append(float(srt[j, h]) if c % 2 else 0.5 * float(srt[j, h - 1] + srt[j, h]))
        energies = np.add.reduce(np.maximum(pw - 1.0, 0.0) * keep, axis=1, dtype=float).tolist()
        return gammas, np.sqrt(np.maximum(var, 0.0)).tolist(), counts, peaks, energies

    def full(self) -> np.ndarray:
        """The whole whitened polar spectrum (computed on first use)."""
        if self._full is None:
            polar = S.polar_spectrum(self._P, self._grid)
            self._full = S.whiten_rings(polar, out=polar, med=self.med)
        return self._full


def _compiled_line_fits(wx, wy, pw, tp, keep, beta_prev, min_points: int):
    """:meth:`WindowedSpectrum.line_fits`'s sums in the compiled kernel (the same fits, to float64's rounding)."""
    m, n = wx.shape
    out = np.empty((m, 5))
    C.KERNEL.lane_fits(m, n, np.ascontiguousarray(wx), np.ascontiguousarray(wy), np.ascontiguousarray(pw),
                       np.ascontiguousarray(tp), np.ascontiguousarray(keep).view(np.uint8),
                       math.nan if beta_prev is None else float(beta_prev), out)
    gammas, var, counts, peaks, energies = (out[:, k].tolist() for k in range(5))
    counts = [int(c) for c in counts]
    if min(counts) < min_points or not all(map(math.isfinite, gammas)):
        return None
    return gammas, np.sqrt(np.maximum(out[:, 1], 0.0)).tolist(), counts, peaks, energies


def constraint_windows(prev, prev_sigma_gamma, vc: float, limits) -> list:
    """Admissible ridge directions from the previous estimate (paper eqs. 26-34).

    ``limits`` are the admissible changes of speed from one frame to the
    next, ``(du_up, du_down, dv_max)`` in the unit of vc (eqs. 28-29);
    ``prev_sigma_gamma`` the previous ridge slopes' standard errors, which
    widen the windows (eq. 34).
    """
    du_up, du_down, dv_max = limits
    u_prev = max(prev.u, 1e-6)
    a_prev, b_prev = prev.alpha, prev.beta
    # eq. 30-31: alpha bounds from the admissible change of u
    a_lo = math.atan(vc / (u_prev + du_up))
    a_hi = math.atan(vc / max(u_prev - du_down, 1e-6))
    d_aL = abs(a_lo - a_prev)
    d_aU = abs(a_hi - a_prev)
    s_a, s_b = angle_sigmas(prev_sigma_gamma, (prev.gamma1, prev.gamma2))
    widen = s_a + s_b  # eq. 34
    alpha_lo = a_prev - d_aL - widen
    alpha_hi = min(a_prev + d_aU + widen, math.pi / 2)
    # the same for beta with the lateral acceleration limit
    v_prev = prev.v
    d_b = abs(math.atan2(abs(v_prev) + dv_max, u_prev) - math.atan2(abs(v_prev), u_prev))
    beta_lo = b_prev - d_b - widen
    beta_hi = b_prev + d_b + widen
    half = math.pi / 2
    # ridge 1: theta1 = beta + alpha - pi/2; ridge 2: theta2 = beta - alpha + pi/2
    w1 = (max(beta_lo + alpha_lo - half, -half), min(beta_hi + alpha_hi - half, 0.0))
    w2 = (max(beta_lo - alpha_hi + half, 0.0), min(beta_hi - alpha_lo + half, half))
    return [w1, w2]
