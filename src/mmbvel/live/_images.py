"""The live view's pictures: a frame and its power spectrum, downsampled and JPEG-encoded.

Run in the server's thread a few times a second at most, never in the
tracking loop. The spectrum is the one the demo's figure draws
(:func:`mmbvel.plot.plot_frame_spectrum`: edge filtered, Hann windowed, on
the full (omega_x, omega_y) plane, log10 power, colours over its 2-99.8 %
range), resampled to a square: omega_x and omega_y both run from -1/2 to
1/2 cycles/px, left to right and top to bottom, so the page draws a ridge
line ``omega_y = gamma omega_x`` as a line through the centre.
"""

from __future__ import annotations

import base64

import cv2
import numpy as np

__all__ = ["frame_picture", "spectrum_picture", "data_url"]

_JPEG_QUALITY = 85


def _grey(frame) -> np.ndarray:
    """The frame as a 2-D float32 array (a BGR frame converted to grey)."""
    a = np.asarray(frame)
    if a.ndim == 3:
        a = cv2.cvtColor(a.astype(np.float32) if a.dtype not in (np.uint8, np.uint16) else a, cv2.COLOR_BGR2GRAY)
    return a.astype(np.float32, copy=False)


def frame_picture(frame, *, max_width: int = 320) -> bytes:
    """The frame as a JPEG no wider than ``max_width``, its grey levels stretched over their 0.5-99.5 % range.

    Parameters
    ----------
    frame : array_like
        Grey (H x W) or BGR (H x W x 3) frame of any numeric type.
    max_width : int
        The picture's largest width, pixels.

    Returns
    -------
    bytes
        The JPEG file.

    Examples
    --------
    >>> jpg = frame_picture(np.random.default_rng(0).integers(0, 255, (192, 256)).astype(np.uint8))
    >>> jpg[:2] == b"\\xff\\xd8"
    True
    """
    g = _grey(frame)
    h, w = g.shape
    if w > max_width:
        g = cv2.resize(g, (max_width, max(1, round(h * max_width / w))), interpolation=cv2.INTER_AREA)
    lo, hi = (float(q) for q in np.percentile(g, [0.5, 99.5]))
    scale = 255.0 / (hi - lo) if hi > lo else 1.0
    u8 = np.clip((g - lo) * scale, 0, 255).astype(np.uint8)
    ok, buf = cv2.imencode(".jpg", u8, [cv2.IMWRITE_JPEG_QUALITY, _JPEG_QUALITY])
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise RuntimeError("cv2.imencode failed")
    return buf.tobytes()


def spectrum_picture(frame, *, size: int = 256) -> bytes:
    """The frame's log power spectrum on the full plane, as a ``size`` x ``size`` JPEG in the magma colours.

    Parameters
    ----------
    frame : array_like
        Grey (H x W) or BGR frame.
    size : int
        The picture's side, pixels.

    Returns
    -------
    bytes
        The JPEG file: column c is omega_x = c / size - 1/2, row r is
        omega_y = r / size - 1/2 (cycles/px), about.
    """
    from ..plot import _log_spectrum  # the figure's spectrum; matplotlib is not imported for it

    logp, lo, hi = _log_spectrum(_grey(frame))
    scale = 255.0 / (hi - lo) if hi > lo else 1.0
    u8 = np.clip((logp - lo) * scale, 0, 255).astype(np.uint8)
    u8 = cv2.resize(u8, (size, size), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", cv2.applyColorMap(u8, cv2.COLORMAP_MAGMA), [cv2.IMWRITE_JPEG_QUALITY, _JPEG_QUALITY])
    if not ok:  # pragma: no cover
        raise RuntimeError("cv2.imencode failed")
    return buf.tobytes()


def data_url(jpeg: bytes) -> str:
    """A ``data:image/jpeg;base64,...`` URL of a JPEG file's bytes."""
    return "data:image/jpeg;base64," + base64.b64encode(jpeg).decode("ascii")
