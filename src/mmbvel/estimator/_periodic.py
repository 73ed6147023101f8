"""The periodic component's power spectrum: ``spectral-fit``'s spectrum, which needs no window.

The periodic-plus-smooth decomposition (L. Moisan, "Periodic plus smooth
image decomposition", J. Math. Imaging Vis. 39, 2011) takes out of a frame
the smooth component that the jumps between its opposite borders make, so
the DFT of what is left holds no cross of leakage from those jumps.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

__all__ = ["smooth_component_factors", "smooth_component_spectrum", "make_periodic_power"]


def smooth_component_factors(shape):
    """The spectra of the smooth component per unit jump at the frame's borders: ``(A, B)``.

    The periodic-plus-smooth decomposition (L. Moisan, "Periodic plus smooth
    image decomposition", J. Math. Imaging Vis. 39, 2011) splits a frame
    ``x = p + s``: ``s`` is smooth and ``p`` periodic, so the DFT of ``p``
    holds no cross of leakage from the jumps between opposite borders (which
    the DFT's periodic extension sees), and needs no window. ``s`` solves
    the discrete Poisson equation ``laplacian(s) = b``, ``b`` being the
    jumps across the borders, so on the ``rfft2`` half-plane

        s^(q, r) = A(q, r) d^_rows(r) + B(q, r) d^_cols(q)

    with ``d_rows = x[-1, :] - x[0, :]``, ``d_cols = x[:, -1] - x[:, 0]``,
    ``A = (1 - exp(2 pi i q / H)) / L``, ``B = (1 - exp(2 pi i r / W)) / L``
    and ``L = 2 cos(2 pi q / H) + 2 cos(2 pi r / W) - 4`` (the Laplacian's
    eigenvalues); ``s^(0, 0) = 0`` (the mean stays in ``p``).

    Returns
    -------
    A, B : ndarray, complex64, shape (H, W // 2 + 1)
    """
    h, w = shape
    q, r, inv_lap = _inverse_laplacian(shape)
    A = (1.0 - np.exp(2j * np.pi * q / h))[:, None] * inv_lap
    B = (1.0 - np.exp(2j * np.pi * r / w))[None, :] * inv_lap
    return A.astype(np.complex64), B.astype(np.complex64)


def _inverse_laplacian(shape):
    """``(q, r, 1 / L)`` on the ``rfft2`` half-plane: the inverse eigenvalues of the periodic discrete Laplacian.

    ``L = 2 cos(2 pi q / H) + 2 cos(2 pi r / W) - 4``, with ``1 / L`` set to 0
    at (0, 0) (the smooth component has no mean: it stays in the periodic
    one). The row and column indices ``q``, ``r`` come with it.
    """
    h, w = shape
    q, r = np.arange(h), np.arange(w // 2 + 1)
    lap = 2.0 * np.cos(2.0 * np.pi * q / h)[:, None] + 2.0 * np.cos(2.0 * np.pi * r / w)[None, :] - 4.0
    lap[0, 0] = 1.0
    inv_lap = 1.0 / lap
    inv_lap[0, 0] = 0.0
    return q, r, inv_lap


def smooth_component_spectrum(x, factors, out=None, tmp=None) -> np.ndarray:
    """``rfft2`` of the smooth component of frame ``x`` (see :func:`smooth_component_factors`).

    ``rfft2(x) - smooth_component_spectrum(x, factors)`` is the spectrum of
    the periodic component. Costs two 1-D FFTs of the border jumps and a few
    passes over the half-plane; ``out`` and ``tmp`` (complex64, the
    half-plane's shape) spare the allocations.
    """
    A, B = factors
    x = np.asarray(x)
    # (a float32 frame's border differences are FFT'd in float32: numpy >= 2 keeps complex64)
    d_rows = np.fft.rfft(x[-1, :] - x[0, :]).astype(np.complex64, copy=False)
    d_cols = np.fft.fft(x[:, -1] - x[:, 0]).astype(np.complex64, copy=False)
    if out is None:
        out = np.empty(A.shape, np.complex64)
    np.multiply(A, d_rows[None, :], out=out)
    if tmp is None:
        out += B * d_cols[:, None]
    else:
        np.multiply(B, d_cols[:, None], out=tmp)
        out += tmp
    return out


def make_periodic_power(shape, backend: str = "opencv"):
    """A function ``g(x, out) -> out`` filling ``out`` (float32, H x (W//2 + 1)) with the periodic component's power.

    ``|rfft2(p)|^2`` of the periodic component ``p`` of the float32 frame
    ``x`` (:func:`smooth_component_factors`), in the layout of
    :func:`~mmbvel.estimator._spectrum.power_spectrum` (unshifted) and with the DC bin set to 0:
    ``spectral-fit``'s spectrum, which needs no window. A window keeps
    only part of the frame's samples (Hann an effective 26 %, a Tukey 0.5
    window 55 %) and correlates neighbouring bins; the periodic component
    keeps them all, each bin independent for a stationary texture. Its
    periodogram is the spectrum blurred by the rectangular window's kernel
    (a main lobe of 0.335 bins RMS), without the cross from the borders.
    """
    from ._fft import make_rfft2

    if backend == "opencv":
        return _packed_periodic_power(shape)
    h, w = shape
    nr = w // 2 + 1
    factors = smooth_component_factors(shape)
    smooth = np.empty((h, nr), np.complex64)
    tmp = np.empty((h, nr), np.complex64)
    spectrum = make_rfft2(shape, backend)

    def g(x, out):
        F = spectrum(x)
        smooth_component_spectrum(x, factors, out=smooth, tmp=tmp)
        np.subtract(F, smooth, out=smooth)
        np.abs(smooth, out=out)
        np.square(out, out=out)
        out[0, 0] = 0.0
        return out

    return g


def _packed_periodic_power(shape):
    """:func:`make_periodic_power` from ``cv2.dft``'s packed (CCS) real transform (half the cost of its complex output).

    Columns 1 .. (W - 1) // 2 of the half-plane are (re, im) pairs of the
    packed output; columns 0 and W / 2 (even W) are each a real column's
    DFT packed along the rows (see :func:`~mmbvel.estimator._fft.make_power2`),
    read out here by index (rows past H / 2 are conjugates). The smooth component
    (:func:`smooth_component_factors`) is built as its rank-2 numerator
    ``a(q) d_rows(r) + d_cols(q) b(r)``, one small matrix product, times
    ``1 / L``; the border jumps' DFTs are matrix products too (1-D FFT
    calls cost more than that at these sizes). The tables are built once a
    frame size and shared (:func:`_packed_tables`); each function has its
    own buffers.
    """
    import cv2

    from ._compiled import KERNEL

    h, w = shape
    t = _packed_tables(tuple(shape))
    buf = np.empty((h, w), np.float32)
    if KERNEL is not None:  # the tail after the transform in one compiled pass
        pairs = [a.view(np.float32) for a in (t.a, t.b, t.dft_rows, t.dft_cols)]

        def g_compiled(x, out):
            if x.dtype != np.float32 or not x.flags.c_contiguous:
                x = np.ascontiguousarray(x, np.float32)
            cv2.dft(x, dst=buf)
            KERNEL.periodic(h, w, x, buf, *pairs, t.inv_lap, out)
            return out

        return g_compiled
    nk, cols, ks = t.nk, t.cols, t.ks
    left = np.empty((h, 2), np.complex64)  # [a(q), d_cols^(q)]
    left[:, 0] = t.a
    right = np.empty((2, w // 2 + 1), np.complex64)  # [d_rows^(r), b(r)]
    right[1] = t.b
    d_rows, d_cols = np.empty(w, np.float32), np.empty(h, np.float32)
    smooth = np.empty((h, w // 2 + 1), np.complex64)
    smooth_pairs = smooth.view(np.float32)
    diff = np.empty((h, 2 * nk), np.float32)
    packed = np.zeros((h + 1, len(cols)), np.float32)

    def g(x, out):
        cv2.dft(x, dst=buf)
        np.subtract(x[-1], x[0], out=d_rows)
        np.subtract(x[:, -1], x[:, 0], out=d_cols)
        np.matmul(d_rows, t.dft_rows, out=right[0])
        np.matmul(d_cols, t.dft_cols, out=left[:, 1])
        np.matmul(left, right, out=smooth)
        np.multiply(smooth_pairs, t.inv_lap2, out=smooth_pairs)
        # |F - s|^2 on the (re, im) pairs as plain floats
        np.subtract(buf[:, 1 : 2 * nk + 1], smooth_pairs[:, 2 : 2 * nk + 2], out=diff)
        np.square(diff, out=diff)
        np.add(diff[:, 0::2], diff[:, 1::2], out=out[:, 1 : nk + 1])
        packed[:h] = buf[:, cols]
        se = smooth[:, ks]
        re = packed[t.i_re] - se.real
        im = packed[t.i_im] * t.sign - se.imag
        out[:, ks] = re * re + im * im
        out[0, 0] = 0.0
        return out

    return g


class _PackedTables(NamedTuple):
    """The constant tables of :func:`_packed_periodic_power` for one frame size (read-only, shared)."""

    nk: int  # complex columns k = 1 .. nk of the packed output
    cols: list  # the packed output's real columns (0, and W - 1 for even W) ...
    ks: list  # ... and the half-plane columns they hold (0, W / 2)
    a: np.ndarray  # a(q) = 1 - exp(2 pi i q / H)
    b: np.ndarray  # b(r) = 1 - exp(2 pi i r / W)
    dft_rows: np.ndarray  # the W-point DFT onto the half-plane's columns
    dft_cols: np.ndarray  # the H-point DFT
    inv_lap: np.ndarray  # 1 / L (float32)
    inv_lap2: np.ndarray  # 1 / L repeated for the (re, im) pairs
    i_re: np.ndarray  # the packed rows of each row's real part ...
    i_im: np.ndarray  # ... and imaginary part, in columns 0 and W / 2
    sign: np.ndarray  # -1 on the conjugate rows


@functools.lru_cache(maxsize=8)
def _packed_tables(shape) -> _PackedTables:
    """:class:`_PackedTables` for frames of ``shape`` (cached: built once a size, about 5 ms at 256 x 192)."""
    h, w = shape
    nk = (w - 1) // 2
    q, r, inv_lap = _inverse_laplacian(shape)
    # columns 0 and W / 2: row m of the unpacked column is (re, im) = (c[i_re], sign c[i_im]) of
    # the packed one, a zero appended for the real rows (m = 0, H / 2)
    cols = [0] + ([w - 1] if w % 2 == 0 else [])
    ks = [0] + ([w // 2] if w % 2 == 0 else [])
    m = np.minimum(q, h - q)  # row m > H / 2 is the conjugate of row H - m
    i_re = np.where(m == 0, 0, 2 * m - 1)
    i_im = np.where(m == 0, h, 2 * m)
    if h % 2 == 0:
        i_re[h // 2], i_im[h // 2] = h - 1, h
    tables = _PackedTables(
        nk, cols, ks,
        (1.0 - np.exp(2j * np.pi * q / h)).astype(np.complex64),
        (1.0 - np.exp(2j * np.pi * r / w)).astype(np.complex64),
        np.exp(-2j * np.pi * np.outer(np.arange(w), r) / w).astype(np.complex64),
        np.exp(-2j * np.pi * np.outer(q, q) / h).astype(np.complex64),
        inv_lap.astype(np.float32),
        np.repeat(inv_lap.astype(np.float32), 2, axis=1),
        i_re, i_im,
        np.where(q > h // 2, -1.0, 1.0).astype(np.float32)[:, None],
    )
    for a in tables:
        if isinstance(a, np.ndarray):
            a.flags.writeable = False
    return tables
