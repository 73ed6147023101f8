"""The model-based stage: a maximum-likelihood fit of the V-shaped PSF's power spectrum.

The frame is the road texture convolved with the PSF of the stroke path, so
its expected periodogram is the texture spectrum times ``|K(omega)|^2``
(paper eq. 24) plus sensor noise. Near the two ridges the texture spectrum
varies slowly, so the model of the whitened periodogram ``p`` is

    M(omega) = b_g |K(omega; U, V, H)|^2 + c_g

with ``b_g`` (texture level) and ``c_g`` (background: speckle of the
texture away from the ridges and sensor noise) free in each of a few radial
groups. ``|K|^2`` is exact for a piecewise-linear path (the ideal triangle
stroke, a stroke not phase-locked to the exposure, a rounded cam turn cut
into short pieces). The periodogram of a stationary texture is
exponentially distributed about its mean, so the fit maximises Whittle's
likelihood ``-sum(log M + p / M)`` by Fisher scoring (iteratively reweighted
Gauss-Newton with weights ``1 / M^2``); the linear parameters are solved
exactly at each step. The periodogram of a Hann-windowed frame is the
spectrum convolved with the window's kernel, so the model is averaged over a
4-point cubature of that kernel (:func:`window_blur`): without it the fit
gets narrow ridges' widths, and so H, wrong, and u with them. Samples far
above the model (spectral lines of painted edges or a manhole's grid, which
a stationary texture does not make) are clipped.

Parameters are the path's displacements over the exposure in pixels: the
stroke's half amplitude H (``vc T / 2`` in pixels), and ``U = H u / vc``,
``V = H v / vc``, so ``u = vc U / H`` and ``v = vc V / H``: the slopes of the
V (eqs. 5-8) are ``m1 = (V + H) / U`` and ``m2 = (V - H) / U``; the scale of
the camera and the exposure never enter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["stroke_pieces", "psf_power", "v_power", "window_blur", "PsfFit", "fit_psf_power", "HANN_BLUR_BINS"]

#: RMS width, in frequency bins, of the Hann window's spectral power kernel (1 / sqrt(3))
HANN_BLUR_BINS = 1.0 / math.sqrt(3.0)
_TWO_PI = 2.0 * math.pi


def stroke_pieces(phase: float = 0.0, turn_fraction: float = 0.0, *, n_turn: int = 3):
    """The stroke as linear pieces over one exposure: time fractions and normalised stroke speeds.

    Parameters
    ----------
    phase : float
        Where in the stroke period the exposure starts (periods; 0 = the
        image model's up-and-back stroke).
    turn_fraction : float
        Share of the period each turn lasts on a cam (half-sine speed ramp,
        as :func:`mmbvel.sim.modulation_displacement`); 0 for the triangle.
    n_turn : int
        Pieces a top turn is cut into (the bottom turn gets half as many
        each side).

    Returns
    -------
    f : ndarray
        Time fraction of each piece (sums to 1).
    s : ndarray
        Mean stroke speed of each piece in units of vc (+1 up, -1 back).
    """
    w = min(max(float(turn_fraction), 0.0), 0.45)
    if w <= 1e-9:
        segs = [(0.0, 0.5, 1.0), (0.5, 1.0, -1.0)]
    else:
        h = w / 2
        nb = max(1, (n_turn + 1) // 2)

        def ramp(a, b, c, sign):
            # mean of sign * sin(pi (f - c) / w) over [a, b]
            return sign * (w / math.pi) * (math.cos(math.pi * (a - c) / w) - math.cos(math.pi * (b - c) / w)) / (b - a)

        segs = [(k * h / nb, (k + 1) * h / nb, ramp(k * h / nb, (k + 1) * h / nb, 0.0, 1.0)) for k in range(nb)]
        segs.append((h, 0.5 - h, 1.0))
        segs += [(0.5 - h + k * w / n_turn, 0.5 - h + (k + 1) * w / n_turn,
                  ramp(0.5 - h + k * w / n_turn, 0.5 - h + (k + 1) * w / n_turn, 0.5, -1.0)) for k in range(n_turn)]
        segs.append((0.5 + h, 1.0 - h, -1.0))
        segs += [(1.0 - h + k * h / nb, 1.0 - h + (k + 1) * h / nb,
                  ramp(1.0 - h + k * h / nb, 1.0 - h + (k + 1) * h / nb, 1.0, 1.0)) for k in range(nb)]
    ph = float(phase) % 1.0
    out = []
    for a, b, s in segs:
        for off in (0.0, 1.0):
            lo, hi = max(a + off, ph), min(b + off, ph + 1.0)
            if hi > lo + 1e-12:
                out.append((lo, hi - lo, s))
    out.sort()
    return np.array([o[1] for o in out]), np.array([o[2] for o in out])


def psf_power(kx, ky, U: float, V: float, H: float, f, s, *, jacobian: bool = False):
    """``|K(omega)|^2`` of the piecewise-linear stroke path (paper eq. 24's PSF term), and its gradient.

    The path is ``p(t) = (2 U t, 2 V t + H m(t))`` for t in [0, 1] with the
    stroke m made of the pieces ``(f, s)`` of :func:`stroke_pieces`. A
    piece of displacement ``D_j`` centred at ``c_j`` contributes
    ``f_j sinc(omega . D_j) exp(-2 pi i omega . c_j)`` to K.

    Parameters
    ----------
    kx, ky : ndarray
        Frequencies in cycles per pixel (x along columns, y along rows).
    U, V, H : float
        Path displacements in pixels (see the module's docstring).
    f, s : ndarray
        Pieces of the stroke.
    jacobian : bool
        Also return ``d|K|^2 / d(U, V, H)`` as a (3, n) array.
    """
    kx = np.asarray(kx)
    ky = np.asarray(ky)
    dt = np.float32 if kx.dtype == np.float32 else np.float64  # float32 in: computed in float32 (fast)
    kx, ky = kx.astype(dt, copy=False), ky.astype(dt, copy=False)
    f = np.asarray(f, dtype=float)
    s = np.asarray(s, dtype=float)
    dx = 2.0 * f * U
    dy = 2.0 * f * (V + H * s)
    # centres of the pieces along the path
    cx = np.cumsum(dx) - 0.5 * dx
    cy = np.cumsum(dy) - 0.5 * dy
    # d a_j / dU = 2 f_j kx, d c_j / dU = kx C_j (the same with ky for V); for H: 2 f_j s_j and Cs_j
    C = 2.0 * (np.cumsum(f) - 0.5 * f)
    Cs = 2.0 * (np.cumsum(f * s) - 0.5 * f * s)
    n = kx.size
    Kr = np.zeros(n, dt)
    Ki = np.zeros(n, dt)
    if jacobian:
        Ar, Ai, Br, Bi = (np.zeros(n, dt) for _ in range(4))
    pi = dt(math.pi)
    for j in range(f.size):
        a = kx * dt(dx[j]) + ky * dt(dy[j])
        a[a == 0] = dt(1e-9)  # sinc and its slope are smooth through 0
        pa = pi * a
        sa = np.sin(pa)
        sn = sa / pa
        ph = (kx * dt(cx[j]) + ky * dt(cy[j])) * dt(_TWO_PI)
        c, si = np.cos(ph), np.sin(ph)
        fj = dt(f[j])
        w = fj * sn
        Kr += w * c  # K = sum_j f_j sinc(a_j) exp(-i ph_j)
        Ki -= w * si
        if jacobian:
            ds = (np.cos(pa) - sn) / a  # sinc'(a)
            # f_j exp(-i ph) (x - i y) with x = 2 f_j (s_j) sinc', y = 2 pi C_j sinc
            for (R, I, xs, cj) in ((Ar, Ai, 1.0, C[j]), (Br, Bi, s[j], Cs[j])):
                x = ds * dt(2.0 * f[j] * xs)
                y = sn * dt(_TWO_PI * cj)
                R += fj * (x * c - y * si)
                I -= fj * (x * si + y * c)
    G = Kr * Kr + Ki * Ki
    if not jacobian:
        return G
    gA = 2 * (Kr * Ar + Ki * Ai)  # 2 Re(conj(K) dK)
    gB = 2 * (Kr * Br + Ki * Bi)
    return G, np.stack([kx * gA, ky * gA, ky * gB])


def v_power(kx, ky, U: float, V: float, H: float, *, jacobian: bool = False):
    """``|K|^2`` of the ideal V (two equal halves, the image model's stroke) in closed form, float32.

    With ``a = omega . (U, V + H)`` and ``b = omega . (U, V - H)`` (the two
    halves' displacements), ``|K|^2 = (S_a^2 + S_b^2 + 2 S_a S_b cos(pi (a + b))) / 4``
    with ``S = sinc``. The same as :func:`psf_power` with the ideal
    :func:`stroke_pieces`, at a fraction of the cost.
    """
    f32 = np.float32
    U, V, H = f32(U), f32(V), f32(H)
    xu = kx * U
    a = xu + ky * (V + H)
    b = xu + ky * (V - H)
    # a = 0 exactly would divide 0 by 0: nudge it (sinc and its slope are smooth there)
    a[a == 0] = f32(1e-6)
    b[b == 0] = f32(1e-6)
    pa, pb = f32(math.pi) * a, f32(math.pi) * b
    sa, ca, sb, cb = np.sin(pa), np.cos(pa), np.sin(pb), np.cos(pb)
    Sa = sa / pa
    Sb = sb / pb
    C = ca * cb - sa * sb  # cos(pi (a + b))
    SaSb = Sa * Sb
    G = Sa * Sa
    G += Sb * Sb
    G += 2 * SaSb * C
    G *= f32(0.25)
    if not jacobian:
        return G
    # sinc'(a) = (cos(pi a) - sinc(a)) / a
    dSa = (ca - Sa) / a
    dSb = (cb - Sb) / b
    t = f32(math.pi) * SaSb * (sa * cb + ca * sb)  # pi S_a S_b sin(pi (a + b))
    Ga = dSa * (Sa + Sb * C)
    Ga -= t
    Gb = dSb * (Sb + Sa * C)
    Gb -= t
    gs = Ga + Gb
    gs *= f32(0.5)
    Ga -= Gb
    Ga *= f32(0.5)
    return G, np.stack([kx * gs, ky * gs, ky * Ga])


def _power(kx, ky, theta, pieces, jacobian):
    if pieces is None:
        return v_power(kx, ky, *theta, jacobian=jacobian)
    return psf_power(kx, ky, *theta, *pieces, jacobian=jacobian)


def _blurred_power(kx4, ky4, n, theta, pieces, jacobian):
    """The model power, averaged over the 4 cubature points when ``n`` is given (``kx4, ky4``: 4 stacked copies)."""
    out = _power(kx4, ky4, theta, pieces, jacobian)
    if n is None:
        return out
    if not jacobian:
        return out.reshape(4, n).mean(axis=0)
    G, dG = out
    return G.reshape(4, n).mean(axis=0), dG.reshape(3, 4, n).mean(axis=1)


def window_blur(shape):
    """Cubature offsets (cycles/px) of the Hann window's spectral kernel for :func:`fit_psf_power`.

    The periodogram of a windowed frame is its spectrum convolved with the
    window's kernel, of RMS width 1/sqrt(3) bins on each axis; averaging the
    model at ``(+-bx, 0)`` and ``(0, +-by)`` with ``b = sqrt(2)`` RMS widths
    matches that kernel's second moments. It matters where the ridges are
    narrower than a few bins (long strokes at high speed): without it the
    fit makes the ridges' width, so H, come out wrong.
    """
    h, w = shape
    return (HANN_BLUR_BINS * math.sqrt(2.0) / w, HANN_BLUR_BINS * math.sqrt(2.0) / h)


@dataclass(frozen=True)
class PsfFit:
    """Result of :func:`fit_psf_power`."""

    U: float
    V: float
    H: float
    cov: np.ndarray  #: 3 x 3 covariance of (U, V, H) from the Fisher information (independent samples)
    deviance: float  #: 2 (nll of the no-ridge model - nll of the fit): the evidence for the V
    n: int  #: number of spectrum samples used
    converged: bool


def _solve_linear(G, p, w, starts, sizes):
    """Per group (contiguous runs from ``starts``), weighted least squares of p on (G, 1): level b, background c."""
    wG = w * G
    wp = w * p
    red = np.add.reduceat
    sw, sg, sgg, sp, sgp = (red(w, starts), red(wG, starts), red(wG * G, starts), red(wp, starts),
                            red(wp * G, starts))
    det = sgg * sw - sg * sg
    ok = det > 1e-9 * np.maximum(sgg * sw, 1e-300)
    safe = np.where(ok, det, 1.0)
    b = np.where(ok, (sgp * sw - sg * sp) / safe, 0.0)
    c = np.where(ok, (sgg * sp - sg * sgp) / safe, sp / np.maximum(sw, 1e-300))
    return np.repeat(np.maximum(b, 1e-6), sizes), np.repeat(np.maximum(c, 1e-3), sizes)


def _fisher(dG, G, b, w, starts, sizes):
    """Fisher information of (U, V, H, b_1..b_k, c_1..c_k) under Whittle's likelihood (weights 1/M^2).

    Sums in float32 (thousands of positive terms: relative error ~1e-6),
    the small matrix in float64.
    """
    k = sizes.size
    J3 = dG * b
    Jw = J3 * w
    wG = w * G
    red = np.add.reduceat
    F = np.zeros((3 + 2 * k, 3 + 2 * k))
    F[:3, :3] = Jw @ J3.T
    F[:3, 3:3 + k] = red(Jw * G, starts, axis=1)
    F[:3, 3 + k:] = red(Jw, starts, axis=1)
    d = np.arange(k)
    F[3 + d, 3 + d] = red(wG * G, starts)
    F[3 + d, 3 + k + d] = red(wG, starts)
    F[3 + k + d, 3 + k + d] = red(w, starts)
    return np.triu(F) + np.triu(F, 1).T, J3


def fit_psf_power(p, kx, ky, group, n_groups: int, theta0, *, pieces=None, iterations: int = 2,
                  blur=None, clip: float = 8.0, h_candidates=None,
                  covariance: bool = True) -> PsfFit:
    """Maximum-likelihood (Whittle) fit of ``b_g |K|^2 + c_g`` to whitened periodogram samples.

    Parameters
    ----------
    p : ndarray
        Periodogram samples divided by their ring's median.
    kx, ky : ndarray
        Their frequencies, cycles per pixel.
    group : ndarray of int
        Radial group of each sample (0 .. n_groups - 1): b and c are free per group.
    n_groups : int
        Number of groups.
    theta0 : tuple
        Start ``(U, V, H)``; only the ratios U/H and V/H matter when
        ``h_candidates`` is given (H is then picked from them first).
    pieces : tuple, optional
        ``(f, s)`` of :func:`stroke_pieces`; the ideal V (:func:`v_power`) by default.
    iterations : int
        Fisher-scoring steps on all samples.
    blur : tuple, optional
        ``(bx, by)`` of :func:`window_blur`: the model is then blurred by the
        window's spectral kernel (4 times the cost).
    clip : float
        Samples above ``clip`` times the model are clipped there (robust
        to the spectral lines of painted edges and grids, which the texture
        model does not hold); 0 turns it off.
    h_candidates : sequence of float, optional
        Half-stroke amplitudes (px) to try first, keeping U/H and V/H.
    covariance : bool
        Compute the covariance (the Fisher information of all parameters).

    Returns
    -------
    PsfFit
    """
    theta = np.array(theta0, dtype=float)
    order = np.argsort(group, kind="stable")
    group = np.asarray(group)[order]
    p = np.asarray(p, dtype=np.float32)[order]
    kx = np.asarray(kx, dtype=np.float32)[order]
    ky = np.asarray(ky, dtype=np.float32)[order]
    n = p.size
    blurred = blur is not None
    if blurred:
        bx, by = (np.float32(b) for b in blur)
        kx_all = np.concatenate([kx + bx, kx - bx, kx, kx])
        ky_all = np.concatenate([ky, ky, ky + by, ky - by])
    else:
        kx_all, ky_all = kx, ky
    sizes_all = np.bincount(group, minlength=n_groups)
    sizes = sizes_all[sizes_all > 0]
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])

    def evaluate(th, w, M_prev, jac, with_nll=True):
        out = _blurred_power(kx_all, ky_all, n if blurred else None, th, pieces, jac)
        G, dG = out if jac else (out, None)
        pc = p if (not clip or M_prev is None) else np.minimum(p, clip * M_prev)
        b, c = _solve_linear(G, pc, w, starts, sizes)
        M = b * G + c
        if clip:
            pc = np.minimum(p, clip * M)
        nll = float(np.sum(np.log(M)) + np.sum(pc / M)) if with_nll else math.nan
        return nll, G, dG, b, M, pc

    ones = np.ones_like(p)
    if h_candidates is not None:
        ru, rv = theta[0] / theta[2], theta[1] / theta[2]
        best = None
        for h in h_candidates:
            th = np.array([ru * h, rv * h, h])
            nll = evaluate(th, ones, None, False)[0]
            if best is None or nll < best[0]:
                best = (nll, th)
        theta = best[1]
    M = None
    w = ones
    converged = False
    F = None
    n_eval = max(iterations, 1)
    for it in range(n_eval):
        # the likelihood's value only for the deviance, at the last evaluation
        nll, G, dG, b, M, pc = evaluate(theta, w, M, True, with_nll=it == n_eval - 1)
        w = 1.0 / (M * M)
        # Gauss-Newton on (U, V, H) and every group's level and background together (the
        # levels trade off against the width H: alternating between them converges slowly)
        F, J3 = _fisher(dG, G, b, w, starts, sizes)
        if iterations == 0:
            break
        r = (pc - M) * w
        g = np.concatenate([J3 @ r, np.add.reduceat(r * G, starts), np.add.reduceat(r, starts)]).astype(float)
        try:
            step = np.linalg.solve(F + 1e-9 * np.diag(np.diag(F)), g)[:3]
        except np.linalg.LinAlgError:
            break
        # a trust region: H within a factor 1.4, the direction of the V within 20 %
        scale = 1.0
        if abs(step[2]) > 0.4 * theta[2]:
            scale = 0.4 * theta[2] / abs(step[2])
        lim = 0.2 * math.hypot(theta[0], theta[1], theta[2])
        if math.hypot(step[0], step[1]) > lim:
            scale = min(scale, lim / math.hypot(step[0], step[1]))
        theta = theta + scale * step
        theta[2] = max(theta[2], 1.0)
        converged = scale == 1.0 and abs(step[2]) < 1e-2 * theta[2] and math.hypot(step[0], step[1]) < 1e-3 * theta[2]
    # the covariance from the Fisher information of all parameters (the levels included), taken
    # at the last evaluation (the final step moves the parameters by a fraction of their sigma)
    cov = np.full((3, 3), np.inf)
    if covariance and F is not None:
        try:
            cov = np.linalg.inv(F)[:3, :3]
        except np.linalg.LinAlgError:
            pass
    # the no-ridge model: one level per group
    c0 = np.repeat(np.maximum(np.add.reduceat(pc.astype(float), starts) / sizes, 1e-3), sizes)
    nll0 = float(np.sum(np.log(c0)) + np.sum(pc / c0))
    return PsfFit(U=float(theta[0]), V=float(theta[1]), H=float(theta[2]), cov=cov,
                  deviance=2.0 * (nll0 - nll), n=int(p.size), converged=bool(converged))
