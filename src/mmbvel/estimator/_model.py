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
exactly at each step. The periodogram of a windowed frame is the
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

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import _compiled as C
from ._compiled import compiled_kernel  # noqa: F401
from ._cubature import HANN_BLUR_BINS, _four_point, window_blur, window_cubature  # noqa: F401

__all__ = [
    "stroke_pieces",
    "psf_power",
    "v_power",
    "window_blur",
    "window_cubature",
    "best_half_stroke",
    "plain_blur_evidence",
    "nll_at",
    "PsfFit",
    "fit_psf_power",
    "HANN_BLUR_BINS",
]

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
    return _stroke_pieces(float(phase) % 1.0, min(max(float(turn_fraction), 0.0), 0.45), int(n_turn))


@functools.lru_cache(maxsize=1024)
def _stroke_pieces(ph: float, w: float, n_turn: int):
    """:func:`stroke_pieces` of a phase in [0, 1) and a share in [0, 0.45], cached (the fits ask for the same few
    strokes frame after frame); the arrays read-only."""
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
    out = []
    for a, b, s in segs:
        for off in (0.0, 1.0):
            lo, hi = max(a + off, ph), min(b + off, ph + 1.0)
            if hi > lo + 1e-12:
                out.append((lo, hi - lo, s))
    out.sort()
    f, s = np.array([o[1] for o in out]), np.array([o[2] for o in out])
    f.flags.writeable = False
    s.flags.writeable = False
    return f, s


def psf_power(kx, ky, U: float, V: float, H: float, f, s, *, jacobian: bool = False, parts: bool = False):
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
    parts : bool
        With ``jacobian``, return ``(G, gA, gB)`` instead, the gradient being
        ``(kx gA, ky gA, ky gB)`` (the fit's inner loop).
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
    # every piece at once: (pieces x n) arrays, the sums over the pieces as products with their weights
    k2 = np.stack([kx, ky])
    a = np.stack([dx, dy]).T.astype(dt) @ k2  # a_j = omega . D_j
    a[a == 0] = dt(1e-9)  # sinc and its slope are smooth through 0
    pa = a * dt(math.pi)
    sn = np.sin(pa)
    sn /= pa
    ph = (np.stack([cx, cy]).T * _TWO_PI).astype(dt) @ k2
    c, si = np.cos(ph), np.sin(ph)
    fw = f.astype(dt)
    snc, sns = sn * c, sn * si
    Kr = fw @ snc  # K = sum_j f_j sinc(a_j) exp(-i ph_j)
    Ki = -(fw @ sns)
    if jacobian:
        ds = np.cos(pa)
        ds -= sn
        ds /= a  # sinc'(a)
        dsc, dss = ds * c, ds * si
        # f_j exp(-i ph) (x - i y) with x = 2 f_j (s_j) sinc', y = 2 pi C_j sinc
        wx, wy = (2.0 * f * f).astype(dt), (_TWO_PI * f * C).astype(dt)
        Ar, Ai = wx @ dsc - wy @ sns, -(wx @ dss + wy @ snc)
        wx, wy = (2.0 * f * f * s).astype(dt), (_TWO_PI * f * Cs).astype(dt)
        Br, Bi = wx @ dsc - wy @ sns, -(wx @ dss + wy @ snc)
    G = Kr * Kr + Ki * Ki
    if not jacobian:
        return G
    gA = 2 * (Kr * Ar + Ki * Ai)  # 2 Re(conj(K) dK)
    gB = 2 * (Kr * Br + Ki * Bi)
    if parts:
        return G, gA, gB
    return G, np.stack([kx * gA, ky * gA, ky * gB])


def _v_parts(kx, ky, U: float, V: float, H: float, jacobian: bool):
    """The ideal V's ``4 |K|^2`` and, with ``jacobian``, ``A, B`` with ``d(4 |K|^2)/d(U, V, H) = 2 pi (kx A, ky A, ky B)``.

    float32, with as few array operations as the closed form allows (the
    fit's inner loop); see :func:`v_power`.
    """
    f32 = np.float32
    pi = math.pi
    xu = kx * f32(pi * U)
    pa = ky * f32(pi * (V + H))
    pa += xu
    pb = ky * f32(pi * (V - H))
    pb += xu
    # pi a = 0 exactly would divide 0 by 0: a nudge far below any real value (sinc is smooth there)
    pa += f32(1e-30)
    pb += f32(1e-30)
    sa, ca, sb, cb = np.sin(pa), np.cos(pa), np.sin(pb), np.cos(pb)
    Sa = sa / pa
    Sb = sb / pb
    C = ca * cb
    C -= sa * sb  # cos(pi (a + b))
    SaSb = Sa * Sb
    G = Sa * Sa
    G += Sb * Sb
    t = SaSb * C
    G += t
    G += t
    if not jacobian:
        return G, None, None
    # sinc'(a) = pi (cos(pi a) - sinc(a)) / (pi a); the pi goes into the 2 pi outside
    dSa = ca - Sa
    dSa /= pa
    dSb = cb - Sb
    dSb /= pb
    t = sa * cb
    t += ca * sb
    t *= SaSb  # S_a S_b sin(pi (a + b))
    Ga = Sb * C
    Ga += Sa
    Ga *= dSa
    Ga -= t
    Gb = Sa * C
    Gb += Sb
    Gb *= dSb
    Gb -= t
    return G, Ga + Gb, Ga - Gb


def v_power(kx, ky, U: float, V: float, H: float, *, jacobian: bool = False):
    """``|K|^2`` of the ideal V (two equal halves, the image model's stroke) in closed form, float32.

    With ``a = omega . (U, V + H)`` and ``b = omega . (U, V - H)`` (the two
    halves' displacements), ``|K|^2 = (S_a^2 + S_b^2 + 2 S_a S_b cos(pi (a + b))) / 4``
    with ``S = sinc``. The same as :func:`psf_power` with the ideal
    :func:`stroke_pieces`, at a fraction of the cost.
    """
    kx = np.asarray(kx, dtype=np.float32)
    ky = np.asarray(ky, dtype=np.float32)
    G, A, B = _v_parts(kx, ky, U, V, H, jacobian)
    G *= np.float32(0.25)
    if not jacobian:
        return G
    k = np.float32(math.pi / 2)  # (2 pi) / 4
    return G, np.stack([k * kx * A, k * ky * A, k * ky * B])


def _parts(kx, ky, theta, pieces, jacobian):
    """``(G, A, B, c, k)``: ``|K|^2 = c G`` and ``d|K|^2/d(U, V, H) = c k (kx A, ky A, ky B)``."""
    if pieces is None:
        G, A, B = _v_parts(kx, ky, *theta, jacobian)
        return G, A, B, 0.25, 2.0 * math.pi
    if not jacobian:
        return psf_power(kx, ky, *theta, *pieces), None, None, 1.0, 1.0
    return (*psf_power(kx, ky, *theta, *pieces, jacobian=True, parts=True), 1.0, 1.0)


def _blurred_power(kx4, ky4, n, theta, pieces, jacobian, offsets=None):
    """The model power averaged over m cubature points, or at the points when ``n`` is None.

    ``kx4, ky4`` are the m stacked shifted copies of the n samples,
    ``kx4 = [kx + dx_1, ..., kx + dx_m]`` for the ``offsets`` (m x 2,
    cycles/px; see :func:`window_cubature`), which the gradient needs.
    Returns ``|K|^2`` and, with ``jacobian``, its (3, n) gradient in (U, V, H).
    """
    G, A, B, c, k = _parts(kx4, ky4, theta, pieces, jacobian)
    f32 = np.float32
    if n is None:
        G *= f32(c)
        if not jacobian:
            return G
        kA = f32(c * k) * A
        return G, np.stack([kx4 * kA, ky4 * kA, f32(c * k) * ky4 * B])
    m = kx4.size // n
    Gm = G.reshape(m, n).sum(axis=0)
    Gm *= f32(c / m)
    if not jacobian:
        return Gm
    if offsets is None:
        raise ValueError("the blurred model's gradient needs the cubature's offsets")
    Am, Bm = A.reshape(m, n), B.reshape(m, n)
    kx = kx4[:n] - f32(offsets[0, 0])
    ky = ky4[:n] - f32(offsets[0, 1])
    off = offsets.astype(np.float32)
    # mean over the points of (kx_j A_j, ky_j A_j, ky_j B_j), the shifts taken out of the sums
    sA = Am.sum(axis=0)
    dG = np.empty((3, n), np.float32)
    np.multiply(kx, sA, out=dG[0])
    dG[0] += off[:, 0] @ Am
    np.multiply(ky, sA, out=dG[1])
    dG[1] += off[:, 1] @ Am
    np.multiply(ky, Bm.sum(axis=0), out=dG[2])
    dG[2] += off[:, 1] @ Bm
    dG *= f32(c * k / m)
    return Gm, dG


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
    #: the last Fisher-scoring step in (U, V, H) divided by those parameters' sigmas (how far from converged)
    last_step_z: float = math.inf
    #: the same for the V's shape (U / H, V / H, which give u and v), with ``settle_shape`` (else inf): U and H
    #: are strongly correlated, so a step well under sigma in each may still move u by several of its sigmas
    last_shape_z: float = math.inf


def _solve_linear(G, p, w, starts, sizes):
    """Per group (contiguous runs from ``starts``), weighted least squares of p on (G, 1): level b, background c.

    Returns b and c per sample (``sizes``: the groups' lengths). The five
    sums of every group come from one reduction; the 2 x 2 solves in float64.
    """
    X = np.empty((5, G.size), np.float32)
    X[0] = w
    np.multiply(w, G, out=X[1])
    np.multiply(X[1], G, out=X[2])
    np.multiply(w, p, out=X[3])
    np.multiply(X[3], G, out=X[4])
    sw, sg, sgg, sp, sgp = np.add.reduceat(X, starts, axis=1).astype(float)
    det = sgg * sw - sg * sg
    ok = det > 1e-9 * sgg * sw
    if not ok.all():  # G flat within a group: its mean alone
        det[~ok] = 1.0
    bc = np.array([(sgp * sw - sg * sp) / det, (sgg * sp - sg * sgp) / det])
    if not ok.all():
        bc[0, ~ok] = 0.0
        bc[1, ~ok] = sp[~ok] / np.maximum(sw[~ok], 1e-300)
    np.maximum(bc, ((1e-6,), (1e-3,)), out=bc)
    b, c = np.repeat(bc.astype(np.float32), sizes, axis=1)  # (fancy indexing is 10 x slower)
    return b, c


def _inv3(S):
    """Inverse of a symmetric positive 3 x 3 matrix by its adjugate (numpy's solvers cost 20-40 us here), or None."""
    (a, b, c), (_, d, e), (_, _, f) = S.tolist()
    A, B, C = d * f - e * e, c * e - b * f, b * e - c * d
    det = a * A + b * B + c * C
    if not det > 1e-12 * abs(a * d * f) or not math.isfinite(det):
        return None
    D, E, F = a * f - c * c, b * c - a * e, a * d - b * b
    return np.array([[A, B, C], [B, D, E], [C, E, F]]) / det


def _scoring(dG, G, b, w, r, starts):
    """Fisher information and score of (U, V, H) with every group's level and background profiled out.

    Under Whittle's likelihood (weights ``w = 1 / M^2``, residual ``r = (p - M) w``)
    the information of (U, V, H, b_1..b_k, c_1..c_k) is ``[[A, B], [B^T, D]]``
    with D block-diagonal (2 x 2 a group); the Schur complement
    ``A - B D^-1 B^T`` is the information of (U, V, H) alone, and its
    inverse their covariance. Sums in float32 (thousands of positive terms:
    relative error ~1e-6), the small matrices in float64.

    ``dG`` may hold more rows than (U, V, H): the gradient of ``|K|^2``
    in further parameters (every row is multiplied by the levels ``b``
    here, as for U, V, H); S and g then have that many.

    Returns
    -------
    S : ndarray
        3 x 3 information of (U, V, H), the levels profiled out.
    g : ndarray
        The matching score: the Gauss-Newton step is ``S^-1 g``.
    """
    k = dG.shape[0]  # (U, V, H), or more rows for a score test (see turn_score)
    if C.KERNEL is not None and k <= 8:
        # one compiled pass, the sums and the small matrices in float64
        out = np.empty(k * k + k)
        C.KERNEL.fisher(np.ascontiguousarray(dG, np.float32), k, G, b, w, r, np.asarray(starts, np.int64), out)
        return out[: k * k].reshape(k, k), out[k * k :]
    J3 = dG * b
    X = np.empty((2 * k + 5, G.size), np.float32)
    Jw = X[k : 2 * k]
    np.multiply(J3, w, out=Jw)
    np.multiply(Jw, G, out=X[0:k])
    np.multiply(w, G, out=X[2 * k + 1])
    np.multiply(X[2 * k + 1], G, out=X[2 * k])
    X[2 * k + 2] = w
    np.multiply(r, G, out=X[2 * k + 3])
    X[2 * k + 4] = r
    A = (Jw @ J3.T).astype(float)
    gt = (J3 @ r).astype(float)
    sums = np.add.reduceat(X, starts, axis=1).astype(float)
    Bb, Bc = sums[0:k], sums[k : 2 * k]
    dgg, dg, d1, gb, gc = sums[2 * k :]
    det = dgg * d1 - dg * dg
    ok = det > 1e-9 * np.maximum(dgg * d1, 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    # rows of B D^-1, group by group
    Pb = Bb * (d1 * inv) - Bc * (dg * inv)
    Pc = Bc * (dgg * inv) - Bb * (dg * inv)
    S = A - Pb @ Bb.T - Pc @ Bc.T
    g = gt - Pb @ gb - Pc @ gc
    return 0.5 * (S + S.T), g


def _shape_step(theta, step, cov) -> float:
    """A step in (U, V, H) from ``theta`` measured in the V's shape (U / H, V / H): the larger of its two
    components over their sigmas, linearised at ``theta`` (``cov``: the covariance of (U, V, H))."""
    U, V, H = (float(x) for x in theta)
    dU, dV, dH = (float(x) for x in step)
    (c00, _, c02), (_, c11, c12), (_, _, c22) = cov.tolist()
    # d(U / H) = (dU - (U / H) dH) / H, its variance (c00 - 2 ru c02 + ru^2 c22) / H^2, and the same for V
    # (plain floats: numpy's small products cost 20 us a step here; the 1 / H cancels)
    ru, rv = U / H, V / H
    su2 = c00 - 2.0 * ru * c02 + ru * ru * c22
    sv2 = c11 - 2.0 * rv * c12 + rv * rv * c22
    zu = abs(dU - ru * dH) / math.sqrt(max(su2, 1e-300))
    zv = abs(dV - rv * dH) / math.sqrt(max(sv2, 1e-300))
    return max(zu, zv)


#: fit_psf_power's loop in one compiled call where the kernel is built (False: driven from Python, each model
#: evaluation and information sum compiled; the tests compare the two)
FUSED_FIT = True


class _Problem:
    """The samples of one fit, sorted by group, with the cubature's shifted copies and the model evaluation."""

    def __init__(self, p, kx, ky, group, n_groups, blur, pieces, clip):
        if not self._group_compiled(p, kx, ky, group, n_groups):
            self._group(p, kx, ky, group, n_groups)
        self.offsets = None
        if blur is not None:
            offsets = np.asarray(blur, dtype=float)
            if offsets.shape == (2,):  # (bx, by): the 4-point rule
                offsets = _four_point(*offsets)
            self.offsets = offsets
        # the compiled kernel takes the samples once (base_kx, base_ky) and the cubature's shifts as numbers; the
        # numpy path their m shifted copies (kx, ky), made when first asked for
        #: the cubature's shifts as an m x 2 float64 array, one (0, 0) without blur (the fused loop's)
        self.offsets2 = np.zeros((1, 2)) if self.offsets is None else np.ascontiguousarray(self.offsets, float)
        self._pairs = list(map(tuple, self.offsets2.tolist()))  # (dx, dy) pairs: the kernel's power calls'
        self._shifted = None
        self.pieces, self.clip = pieces, clip

    def _group(self, p, kx, ky, group, n_groups) -> None:
        """The samples sorted by group (float32), each group's size and first sample (numpy)."""
        group = np.asarray(group)
        if group.size > 1 and not (group[1:] >= group[:-1]).all():
            # radix sort on a small integer type (the groups are few)
            order = np.argsort(group.astype(np.uint8 if n_groups <= 256 else np.int32), kind="stable")
            group = group[order]
            p, kx, ky = np.asarray(p)[order], np.asarray(kx)[order], np.asarray(ky)[order]
        self.p = np.ascontiguousarray(p, dtype=np.float32)
        self.base_kx = np.ascontiguousarray(kx, dtype=np.float32)
        self.base_ky = np.ascontiguousarray(ky, dtype=np.float32)
        self.n = self.p.size
        sizes_all = np.bincount(group, minlength=n_groups)
        self.sizes = sizes = sizes_all[sizes_all > 0]
        # each group's first sample (the groups are sorted); [0] with no samples
        self.starts = np.cumsum(sizes) - sizes if sizes.size else np.zeros(1, np.int64)

    def _group_compiled(self, p, kx, ky, group, n_groups) -> bool:
        """:meth:`_group` in one compiled pass (a stable counting sort: the same samples in the same order), where
        the kernel is built and the samples are float32 with int64 groups in ``[0, n_groups)``; False otherwise."""
        kernel = C.KERNEL
        if kernel is None or not FUSED_FIT:
            return False
        arrays = (p, kx, ky)
        if not all(isinstance(a, np.ndarray) and a.dtype == np.float32 and a.ndim == 1 for a in arrays) or \
                not isinstance(group, np.ndarray) or group.dtype != np.int64 or not 0 < group.size == p.size:
            return False
        n = p.size
        out = [np.empty(n, np.float32) for _ in range(3)]
        starts, sizes = np.empty(n_groups, np.int64), np.empty(n_groups, np.int64)
        k = kernel.group_samples(*(np.ascontiguousarray(a) for a in arrays), np.ascontiguousarray(group),
                                 int(n_groups), *out, starts, sizes)
        if k < 1:
            return False
        self.p, self.base_kx, self.base_ky = out
        self.n = n
        self.starts, self.sizes = starts[:k], sizes[:k]
        return True

    @property
    def kx(self) -> np.ndarray:
        """The samples' omega_x, the cubature's m shifted copies one after another (float32)."""
        return self._copies()[0]

    @property
    def ky(self) -> np.ndarray:
        """The samples' omega_y, as :attr:`kx`."""
        return self._copies()[1]

    def _copies(self):
        if self._shifted is None:
            kx, ky = self.base_kx, self.base_ky
            if self.offsets is None:
                self._shifted = (kx, ky)
            else:
                off = self.offsets.astype(np.float32)
                self._shifted = ((kx[None, :] + off[:, :1]).ravel(), (ky[None, :] + off[:, 1:]).ravel())
        return self._shifted

    def power(self, th, pieces, jac: bool):
        """``(G, dG)``: the model ``|K|^2`` at ``th`` with the stroke ``pieces`` (None: the ideal V) over the
        cubature, and with ``jac`` its (3, n) gradient (else None); compiled where the kernel is built."""
        kernel = C.KERNEL
        if kernel is None:
            out = _blurred_power(self.kx, self.ky, None if self.offsets is None else self.n, th, pieces, jac,
                                 self.offsets)
            return out if jac else (out, None)
        G = np.empty(self.n, np.float32)
        dG = np.empty((3, self.n), np.float32) if jac else None
        kx, ky, offsets = self.base_kx, self.base_ky, self._pairs
        U, V, H = float(th[0]), float(th[1]), float(th[2])
        if pieces is None:
            kernel.v_power(kx, ky, offsets, U, V, H, G, dG)
        else:
            f, s = pieces
            kernel.pieces_power(kx, ky, offsets, U, V, H, np.asarray(f).tolist(), np.asarray(s).tolist(), G, dG)
        return G, dG

    def evaluate(self, th, w, M_prev, jac, with_nll=True):
        """Model, levels and (optionally) the likelihood at ``th``; levels by least squares with weights ``w``."""
        G, dG = self.power(th, self.pieces, jac)
        p, clip = self.p, self.clip
        if C.KERNEL is not None and w.dtype == np.float32 and (M_prev is None or M_prev.dtype == np.float32):
            b, M, pc = (np.empty(self.n, np.float32) for _ in range(3))
            nll = C.KERNEL.levels(G, p, w, M_prev, float(clip or 0.0), self.starts, b, M, pc, with_nll)
            return nll, G, dG, b, M, pc
        pc = p if (not clip or M_prev is None) else np.minimum(p, clip * M_prev)
        b, c = _solve_linear(G, pc, w, self.starts, self.sizes)
        M = b * G
        M += c
        if clip:
            pc = np.minimum(p, clip * M)
        nll = float(np.sum(np.log(M)) + np.sum(pc / M)) if with_nll else math.nan
        return nll, G, dG, b, M, pc

    def with_best_h(self, theta, h_candidates):
        """``theta``'s V (its U / H and V / H) at the half-stroke of ``h_candidates`` that fits best."""
        ru, rv = theta[0] / theta[2], theta[1] / theta[2]
        h = h_candidates[self.best_h((ru, rv), h_candidates)]
        return np.array([ru * h, rv * h, h])

    def best_h(self, ratios, h_candidates) -> int:
        """Index of the half-stroke whose V (``U = ru H``, ``V = rv H``) fits best, levels unweighted."""
        ones = np.ones_like(self.p)
        ru, rv = ratios
        best, best_nll = 0, math.inf
        for i, h in enumerate(h_candidates):
            nll = self.evaluate(np.array([ru * h, rv * h, h]), ones, None, False)[0]
            if i == 0 or nll < best_nll:  # the first on ties (and when the likelihood is undefined)
                best, best_nll = i, nll
        return best


def _pieces_arrays(pieces):
    """``(f, s)`` as float64 arrays for the kernel, or (None, None) for the ideal V."""
    return (None, None) if pieces is None else (np.asarray(pieces[0], float), np.asarray(pieces[1], float))


def plain_blur_evidence(p, kx, ky, group, n_groups: int, theta, *, shrink: float = 10.0, pieces=None,
                        clip: float = 8.0, rounds: int = 2) -> float:
    """How much better the V ``theta = (U, V, H)`` explains the samples than a plain motion blur.

    The plain blur is the same path with the stroke shrunk ``shrink``-fold
    (``H / shrink``, U and V kept): one blur direction. Returns the deviance
    difference ``2 (nll_plain - nll_V)`` over the samples, the levels of each
    model solved by ``rounds`` rounds of reweighted least squares, the model
    unblurred. A true V wins by thousands; a plain blur whose speckle was
    read as a flat V does not win at all.
    """
    pr = _Problem(p, kx, ky, group, n_groups, None, pieces, clip)
    U, V, H = (float(x) for x in theta)
    return 2.0 * (_nll_at(pr, (U, V, H / shrink), rounds) - _nll_at(pr, (U, V, H), rounds))


def nll_at(p, kx, ky, group, n_groups: int, theta, *, pieces=None, blur=None, clip: float = 8.0,
           rounds: int = 3) -> float:
    """Whittle's negative log-likelihood of the samples under the V ``theta = (U, V, H)`` (stroke ``pieces``).

    The V is held; each group's level and background are solved by
    ``rounds`` rounds of reweighted least squares (the fit's own weights
    ``1 / M^2``). Two V's scored on the same samples compare by twice the
    difference, a deviance.
    """
    return _nll_at(_Problem(p, kx, ky, group, n_groups, blur, pieces, clip), tuple(float(x) for x in theta), rounds)


def _nll_at(pr: _Problem, theta, rounds: int) -> float:
    """:func:`nll_at` on a prepared problem."""
    w = np.ones_like(pr.p)
    Mm = None
    val = math.nan
    for k in range(rounds):
        val, _, _, _, Mm, _ = pr.evaluate(np.array(theta), w, Mm, False, with_nll=k == rounds - 1)
        w = 1.0 / (Mm * Mm)
    return val


def best_half_stroke(p, kx, ky, group, n_groups: int, ratios, h_candidates, *, pieces=None,
                     clip: float = 8.0, blur=None) -> int:
    """Index of the half-stroke of ``h_candidates`` whose V (``U = ru H``, ``V = rv H``) explains the samples best.

    A quick comparison: levels by unweighted least squares (as the first
    stage of :func:`fit_psf_power` does), the model unblurred unless ``blur``
    is given.
    """
    return _Problem(p, kx, ky, group, n_groups, blur, pieces, clip).best_h(ratios, h_candidates)


def _scoring_steps(pr: _Problem, theta, iterations: int, settle, settle_shape: bool):
    """Up to ``iterations`` Fisher-scoring steps of :func:`fit_psf_power` from ``theta``.

    Returns ``(theta, nll, pc, S, Si, step_z, shape_z, converged)``: the
    parameters reached, the negative log-likelihood and the clipped samples
    at the last evaluation, its information ``S`` and inverse ``Si`` (None
    when no step was taken or ``S`` was singular), and the last step's size
    and convergence (see :class:`PsfFit`).
    """
    M = None
    w = np.ones_like(pr.p)
    converged = False
    S = Si = None
    step_z = shape_z = math.inf
    n_eval = max(iterations, 1)
    for it in range(n_eval):
        # the likelihood's value only for the deviance, at the last evaluation
        nll, G, dG, b, M, pc = pr.evaluate(theta, w, M, True, with_nll=settle is not None or it == n_eval - 1)
        w = 1.0 / (M * M)
        r = (pc - M) * w
        # Gauss-Newton on (U, V, H) and every group's level and background together (the
        # levels trade off against the width H: alternating between them converges slowly)
        S, g = _scoring(dG, G, b, w, r, pr.starts)
        if iterations == 0:
            break
        Si = _inv3(S)
        if Si is None:
            break
        theta, step_z, z, converged = _fisher_step(theta, Si, g, settle_shape)
        if settle_shape:
            shape_z = z
        if settle is not None and (shape_z if settle_shape else step_z) < settle:
            break
    return theta, nll, pc, S, Si, step_z, shape_z, converged


def _fisher_step(theta, Si, g, shape: bool):
    """One Fisher-scoring step ``Si g`` from ``theta``, cut to the trust region (:func:`_trust_scale`).

    Returns the new (U, V, H) (H at least 1 px), the step over the
    parameters' sigmas (``Si`` is their covariance), the step measured in the
    V's shape (:func:`_shape_step`, linearised at the step's start; with
    ``shape``, else inf), and whether it was a whole step small enough to
    call converged.
    """
    # in plain floats after the product (numpy's indexing of 3-vectors cost half the step), the same operations
    s0, s1, s2 = (Si @ g).tolist()
    t0, t1, t2 = theta.tolist()
    scale = _trust_scale((t0, t1, t2), (s0, s1, s2))
    d0, d1, d2 = scale * s0, scale * s1, scale * s2
    shape_z = _shape_step((t0, t1, t2), (d0, d1, d2), Si) if shape else math.inf
    n0, n1, n2 = t0 + d0, t1 + d1, max(t2 + d2, 1.0)
    (c0, _, _), (_, c1, _), (_, _, c2) = Si.tolist()
    step_z = max(abs(d0) / math.sqrt(max(c0, 1e-300)), abs(d1) / math.sqrt(max(c1, 1e-300)),
                 abs(d2) / math.sqrt(max(c2, 1e-300)))
    converged = scale == 1.0 and abs(s2) < 1e-2 * n2 and math.hypot(s0, s1) < 1e-3 * n2
    return np.array([n0, n1, n2]), step_z, shape_z, converged


def _trust_scale(theta, step) -> float:
    """The share of a Fisher step taken: a trust region keeps H within a factor 1.4, the V's direction within 20 %."""
    scale = 1.0
    if abs(step[2]) > 0.4 * theta[2]:
        scale = 0.4 * theta[2] / abs(step[2])
    lim = 0.2 * math.hypot(theta[0], theta[1], theta[2])
    if math.hypot(step[0], step[1]) > lim:
        scale = min(scale, lim / math.hypot(step[0], step[1]))
    return scale


def _no_ridge_nll(pc, starts, sizes) -> float:
    """Whittle's negative log-likelihood of the no-ridge model (one level per group) of the clipped samples ``pc``."""
    sp = np.add.reduceat(pc, starts, dtype=float)
    c0 = np.maximum(sp / sizes, 1e-3)
    return float(np.dot(sizes, np.log(c0)) + np.sum(sp / c0))


def fit_psf_power(p, kx, ky, group, n_groups: int, theta0, *, pieces=None, iterations: int = 2,
                  blur=None, clip: float = 8.0, h_candidates=None,
                  covariance: bool = True, settle: float | None = None, settle_shape: bool = False) -> PsfFit:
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
    settle : float, optional
        Stop before ``iterations`` once a step moves (U, V, H) by less than
        this many of their sigmas (a start already at the optimum).
    settle_shape : bool
        Measure that step in the V's shape (U / H, V / H) and its sigmas
        instead: u and v, not the parameters (and report it as
        ``last_shape_z``).

    Returns
    -------
    PsfFit
    """
    theta = np.array(theta0, dtype=float)
    pr = _Problem(p, kx, ky, group, n_groups, blur, pieces, clip)
    kernel = C.KERNEL
    if kernel is not None and FUSED_FIT and pr.n > 0:
        # the same loop in one compiled call (_cfit.c)
        hc = None if h_candidates is None else np.asarray(h_candidates, float)
        U, V, H, nll, nll0, converged, step_z, shape_z, S, Si = kernel.fit_steps(
            pr.base_kx, pr.base_ky, pr.offsets2, pr.p, pr.starts, *_pieces_arrays(pieces), float(theta[0]),
            float(theta[1]), float(theta[2]), int(iterations), math.nan if settle is None else float(settle),
            bool(settle_shape), float(clip or 0.0), hc)
        theta = (U, V, H)
        S = np.reshape(S, (3, 3))
        Si = None if Si is None else np.reshape(Si, (3, 3))
    else:
        if h_candidates is not None:
            theta = pr.with_best_h(theta, h_candidates)
        theta, nll, pc, S, Si, step_z, shape_z, converged = _scoring_steps(pr, theta, iterations, settle,
                                                                           settle_shape)
        nll0 = _no_ridge_nll(pc, pr.starts, pr.sizes)
    # the covariance from the Fisher information of all parameters (the levels profiled out),
    # taken at the last evaluation (the final step moves the parameters by a fraction of their sigma)
    cov = np.full((3, 3), np.inf)
    if covariance and S is not None:
        Si = _inv3(S) if iterations == 0 else Si  # (with no steps the loop stopped before inverting)
        if Si is not None:
            cov = Si
    return PsfFit(U=float(theta[0]), V=float(theta[1]), H=float(theta[2]), cov=cov, deviance=2.0 * (nll0 - nll),
                  n=int(pr.n), converged=bool(converged), last_step_z=step_z, last_shape_z=shape_z)
