"""One small interface to the real 2-D FFT, so the backend can be swapped.

``scipy`` (pocketfft, BSD) is the default and always available. ``numpy`` is
a fallback; ``pyfftw`` (GPL) and ``mkl_fft`` (proprietary MKL) are used only
when the user installs them (optional extras, never required).
"""

from __future__ import annotations

import numpy as np

__all__ = ["BACKENDS", "available_backends", "make_rfft2"]

BACKENDS = ("scipy", "numpy", "pyfftw", "mkl_fft")


def available_backends() -> list[str]:
    """The backends that can be imported here."""
    out = ["scipy", "numpy"]
    for name in ("pyfftw", "mkl_fft"):
        try:
            __import__(name)
            out.append(name)
        except ImportError:
            pass
    return out


def make_rfft2(shape, backend: str = "scipy"):
    """A function ``f(x) -> complex array (H, W//2 + 1)`` computing the real 2-D FFT of float32 x.

    The function may reuse its output buffer between calls (pyfftw does):
    use the result before the next call.
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown FFT backend {backend!r}; choose one of {', '.join(BACKENDS)}")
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
