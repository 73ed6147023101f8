"""The window's spectral kernel as a cubature: the points at which the fit averages its model (``_model``).

The periodogram of a windowed frame is its spectrum convolved with the
window's kernel; the fit's model is blurred by averaging it over a few
frequency offsets that match the kernel's second moments.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["HANN_BLUR_BINS", "window_blur", "window_cubature"]

HANN_BLUR_BINS = 1.0 / math.sqrt(3.0)  #: the Hann window's kernel, RMS width in bins


def window_cubature(shape, points: int = 4, *, widths=None) -> np.ndarray:
    """Cubature offsets (m x 2, cycles/px) of the window's spectral kernel for :func:`fit_psf_power`.

    Both rules match the kernel's mean and second moments (RMS width
    ``widths`` bins on each axis, no correlation): 4 points at ``+-sqrt(2)``
    RMS widths on each axis (odd moments vanish too), or 3 at the corners of
    a triangle of radius ``sqrt(2)`` RMS widths (25 % less work).

    Parameters
    ----------
    shape : (int, int)
        Frame rows H and columns W.
    points : int
        3 or 4.
    widths : (float, float), optional
        The kernel's RMS widths in bins along omega_x (columns) and omega_y
        (rows), e.g. from
        :func:`~mmbvel.estimator._spectrum.kernel_width_bins`; the Hann
        window's ``HANN_BLUR_BINS`` on both by default.
    """
    bx, by = window_blur(shape, widths=widths)
    if points == 4:
        return _four_point(bx, by)
    if points != 3:
        raise ValueError(f"points must be 3 or 4, not {points!r}")
    return np.array([(bx * math.cos(a), by * math.sin(a)) for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)])


def _four_point(bx: float, by: float) -> np.ndarray:
    """The 4-point rule's offsets ``(+-bx, 0)``, ``(0, +-by)`` (see :func:`window_blur`)."""
    return np.array([[bx, 0.0], [-bx, 0.0], [0.0, by], [0.0, -by]])


def window_blur(shape, *, widths=None):
    """Cubature offsets ``(bx, by)`` (cycles/px) of the window's spectral kernel for :func:`fit_psf_power`.

    The periodogram of a windowed frame is its spectrum convolved with the
    window's kernel, of RMS width ``widths`` bins on each axis (Hann:
    1/sqrt(3)); averaging the model at ``(+-bx, 0)`` and ``(0, +-by)`` with
    ``b = sqrt(2)`` RMS widths matches that kernel's second moments. It
    matters where the ridges are narrower than a few bins (long strokes at
    high speed): without it the fit makes the ridges' width, so H, come out
    wrong.
    """
    h, w = shape
    wx, wy = (HANN_BLUR_BINS, HANN_BLUR_BINS) if widths is None else widths
    return (wx * math.sqrt(2.0) / w, wy * math.sqrt(2.0) / h)
