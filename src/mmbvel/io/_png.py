"""A grey PNG decoded without OpenCV, in one call that lets the interpreter's lock go once.

A camera's frames saved as PNG are mostly 8- or 16-bit grey, not
interlaced. For those :func:`read_grey_png` and :func:`decode_grey_png` give
the same array as ``cv2.imread`` / ``cv2.imdecode(..., cv2.IMREAD_UNCHANGED)``
(the compiled :mod:`mmbvel.io._cpng`: the chunks checked, the image data
inflated by zlib straight into one buffer, the scanlines' filters undone in
one loop; libpng reconstructs the rows one at a time through its
callbacks). A 256 x 192 frame is read and decoded in about 60 % of
``cv2.imread``'s time, zlib's inflate most of it. Anything else (colour, a
palette, transparency, bit depths under 8, interlacing, a chunk that could
change the pixels, a chunk's bad CRC, an image stream that does not inflate
to exactly the image's size, truncated or trailing data) gives None, and
OpenCV decodes the file or names what is wrong.

The format is the PNG specification's (W3C, second edition): an 8-byte
signature, then chunks of a 4-byte big-endian length, a 4-byte type, the
data and a CRC-32 of type and data; IHDR first, the image data in one or
more IDAT chunks (one zlib stream), IEND last. The image data's CRCs are
not computed: its zlib stream's Adler-32 checks it.
"""

from __future__ import annotations

import numpy as np

try:
    from . import _cpng
except ImportError:  # pragma: no cover - a build without a C compiler or zlib: OpenCV decodes every PNG
    _cpng = None

__all__ = ["PNG_SIGNATURE", "decode_grey_png", "fast_png", "read_grey_png"]

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def fast_png() -> bool:
    """Whether :func:`read_grey_png` and :func:`decode_grey_png` decode (:mod:`mmbvel.io._cpng` was built)."""
    return _cpng is not None


def _array(decoded) -> np.ndarray | None:
    if decoded is None:
        return None
    width, height, depth, rows = decoded
    if depth == 8:
        return np.frombuffer(rows, np.uint8).reshape(height, width)
    return np.frombuffer(rows, ">u2").reshape(height, width).astype(np.uint16)


def decode_grey_png(data) -> np.ndarray | None:
    """A non-interlaced 8- or 16-bit grey PNG file's pixels from its bytes, as ``cv2.imdecode(...,
    cv2.IMREAD_UNCHANGED)`` gives them.

    Parameters
    ----------
    data : bytes-like
        The whole file.

    Returns
    -------
    ndarray or None
        ``uint8`` or ``uint16`` (native byte order), shape (height, width),
        writable; None when the file is not such a PNG, is damaged in any
        way, or the compiled part is not built: the caller then decodes it
        with OpenCV, which also says what is wrong with a damaged file.
    """
    if _cpng is None:
        return None
    return _array(_cpng.decode_buffer(data))


def read_grey_png(path) -> np.ndarray | None:
    """:func:`decode_grey_png` of the file at ``path``, read in the same call; None also when it cannot be read."""
    if _cpng is None:
        return None
    return _array(_cpng.decode_file(path))
