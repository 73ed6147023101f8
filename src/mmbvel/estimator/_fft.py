"""One small interface to the real 2-D FFT, so the backend can be swapped.

``opencv`` (``cv2.dft``, a dependency anyway) is the default for the power
spectrum: its packed real transform is about twice as fast as pocketfft on a
256 x 192 frame. ``scipy`` (pocketfft, BSD) is always available too;
``numpy`` is a fallback; ``pyfftw`` (GPL) and ``mkl_fft`` (proprietary MKL)
are used only when the user installs them (optional extras, never required).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BACKENDS", "DEFAULT_BACKEND", "available_backends", "make_rfft2", "make_power2"]

BACKENDS = ("opencv", "scipy", "numpy", "pyfftw", "mkl_fft")
DEFAULT_BACKEND = "opencv"


def available_backends() -> list[str]:
    """The backends that can be imported here."""
    out = ["opencv", "scipy", "numpy"]
    for name in ("pyfftw", "mkl_fft"):
        try:
            __import__(name)
            out.append(name)
        except ImportError:
            pass
    return out


def make_rfft2(shape, backend: str = "scipy"):
    """A function ``f(x) -> complex array (H, W//2 + 1)`` computing the real 2-D FFT of float32 x.

    The function may reuse its output buffer between calls (pyfftw and opencv do):
    use the result before the next call.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown FFT backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if backend == "opencv":
        import cv2

        h, w = shape
        full = np.empty((h, w, 2), np.float32)  # cv2.dft's full complex output, reused

        def f(x):
            cv2.dft(np.ascontiguousarray(x, dtype=np.float32), dst=full, flags=cv2.DFT_COMPLEX_OUTPUT)
            return full[:, : w // 2 + 1].view(np.complex64)[..., 0]  # the half-plane, as a view

        return f
    if backend == "scipy":
        from scipy import fft as sfft

        def f(x):
            return sfft.rfft2(x, workers=1, overwrite_x=True)

        fast = _pocketfft_direct(shape)
        return fast or f
    if backend == "numpy":
        return lambda x: np.fft.rfft2(x)
    if backend == "pyfftw":
        try:
            import pyfftw
        except ImportError:
            raise ValueError("FFT backend 'pyfftw' is not installed (pip install pyfftw)") from None
        a = pyfftw.empty_aligned(shape, dtype="float32")
        plan = pyfftw.builders.rfft2(a, threads=1, planner_effort="FFTW_MEASURE")

        def f(x):
            a[...] = x
            return plan()

        return f
    try:
        import mkl_fft
    except ImportError:
        raise ValueError("FFT backend 'mkl_fft' is not installed (pip install mkl_fft)") from None
    return lambda x: mkl_fft.rfft2(x)


def _pocketfft_direct(shape):
    """scipy's pocketfft r2c without the dispatch layer, into one output buffer, if it checks out.

    About 10 us less per 256 x 192 frame than ``scipy.fft.rfft2``, and no
    200 kB allocation per call. It is a private entry point, so it is used
    only when its result equals the public ``scipy.fft.rfft2`` on a test
    array; otherwise None. Float32 input only (the estimator's); anything
    else goes through the public function.
    """
    try:
        from scipy import fft as sfft
        from scipy.fft._pocketfft import pypocketfft as pp

        x = np.random.default_rng(0).standard_normal(shape).astype(np.float32)
        ref = sfft.rfft2(x, workers=1)
        h, w = shape
        buf = np.empty((h, w // 2 + 1), np.complex64)

        def f(a):
            if a.dtype != np.float32 or a.shape != (h, w):
                return sfft.rfft2(a, workers=1)
            # r2c(a, axes, forward, inorm (0: unnormalised), out, nthreads)
            return pp.r2c(a, (0, 1), True, 0, buf, 1)

        got = f(x.copy())
        if got.shape == ref.shape and got.dtype == ref.dtype and np.array_equal(got, ref):
            return f
    except Exception:  # any change in the private API: fall back to the public one
        return None
    return None


def make_power2(shape, backend: str = DEFAULT_BACKEND):
    """A function ``g(x, out) -> out`` filling ``out`` (float32, H x (W//2 + 1)) with ``|rfft2(x)|^2``.

    The half-plane power spectrum of a float32 frame, the estimator's first
    stage, in the layout of ``numpy.fft.rfft2`` (row 0 is omega_y = 0,
    column 0 is omega_x = 0). With ``"opencv"`` it comes straight from
    ``cv2.dft``'s packed (CCS) real transform: columns 1 .. W/2 - 1 hold
    the complex values as (re, im) pairs, and the first column (and the
    last, for an even W) holds the real transform of the columns omega_x = 0
    (and W/2), itself packed along the rows. The other backends square
    :func:`make_rfft2`'s output.
    """
    h, w = shape
    if backend != "opencv":
        fft = make_rfft2(shape, backend)

        def g(x, out):
            F = fft(x)
            if F.dtype == np.complex64 and out.dtype == np.float32:
                np.abs(F, out=out)
            else:
                out[...] = np.abs(F)
            np.square(out, out=out)
            return out

        return g
    import cv2

    from ._compiled import KERNEL

    buf = np.empty((h, w), np.float32)
    if KERNEL is not None:  # the unpacking in one compiled pass
        def g_compiled(x, out):
            cv2.dft(x, dst=buf)
            KERNEL.packed_power(h, w, buf, out)
            return out

        return g_compiled
    nk = (w - 1) // 2  # complex columns k = 1 .. nk
    nm = (h - 1) // 2  # complex rows m = 1 .. nm of a packed column
    col = np.empty(h // 2 + 1, np.float32)

    def packed_column(c, k, out):
        # a real column's DFT packed along the rows: DC, (re, im) pairs, and for an even H the Nyquist row
        col[0] = c[0] * c[0]
        np.square(c[1 : 2 * nm : 2], out=col[1 : nm + 1])
        col[1 : nm + 1] += c[2 : 2 * nm + 1 : 2] ** 2
        if h % 2 == 0:
            col[h // 2] = c[h - 1] * c[h - 1]
        out[: h // 2 + 1, k] = col
        out[h // 2 + 1 :, k] = col[1 : (h + 1) // 2][::-1]  # the real column's conjugate symmetry

    def g(x, out):
        cv2.dft(x, dst=buf)
        inner = out[:, 1 : nk + 1]
        np.abs(buf[:, 1 : 2 * nk + 1].view(np.complex64), out=inner)  # the (re, im) pairs
        np.square(inner, out=inner)
        packed_column(buf[:, 0], 0, out)
        if w % 2 == 0:
            packed_column(buf[:, w - 1], w // 2, out)
        return out

    return g
