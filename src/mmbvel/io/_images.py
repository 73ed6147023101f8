"""Read and write frames (PNG, JPEG, TIFF, ...), keeping their bit depth."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ._png import PNG_SIGNATURE, decode_grey_png, read_grey_png

__all__ = ["FrameReadError", "read_frame", "read_png", "write_frame"]


class FrameReadError(Exception):
    """A frame file that cannot be read as an image; the message says why."""


def read_frame(path) -> np.ndarray:
    """Read an image file as a 2-D grey array in its own bit depth (uint8 or uint16, or float32).

    Colour images (BGR/BGRA) are converted to grey; 16-bit images stay 16-bit.

    Raises
    ------
    FrameReadError
        If the file is missing, empty, truncated or not an image.
    """
    import cv2

    p = Path(path)
    try:
        # the bytes first, in one call; the checks that name what is wrong only when they are not there
        data = np.fromfile(p, dtype=np.uint8)
    except OSError as exc:
        data = exc
    if not isinstance(data, np.ndarray) or data.size == 0:
        _unreadable(p, data)
    truncated = _looks_truncated(data)
    if truncated:
        raise FrameReadError(f"truncated {truncated} file: {str(p)!r}")
    img = decode_grey_png(data)  # a grey PNG without OpenCV (see mmbvel.io._png); None: anything else
    if img is not None:
        return img
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise FrameReadError(f"not a readable image (unknown format, truncated or corrupt): {str(p)!r}")
    return _grey(img)


def read_png(path: str) -> np.ndarray:
    """:func:`read_frame` of a PNG file, in one call.

    The same array as :func:`read_frame` gives, or its error. A grey PNG is
    read and decoded by :func:`~mmbvel.io._png.read_grey_png`, any other by
    OpenCV's ``imread``; each lets the interpreter's lock go once for the
    whole call, so that a thread decoding a folder ahead of the estimator
    takes the lock once a frame (each time it does, the estimator's thread
    may wait for it).

    A damaged PNG fails to decode (libpng may say so on stderr), and
    :func:`read_frame` then names the fault.
    """
    import cv2

    img = read_grey_png(path)
    if img is not None:
        return img
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        return read_frame(path)
    return _grey(img)


def _grey(img: np.ndarray) -> np.ndarray:
    """A decoded image as :func:`read_frame` returns it: grey, in its own bit depth (or float32)."""
    import cv2

    if img.ndim == 3:
        if img.shape[2] == 4:
            img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
        elif img.shape[2] == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        else:
            img = img[..., 0]
    if img.dtype not in (np.uint8, np.uint16):
        img = img.astype(np.float32)
    return img


def _unreadable(p: Path, error) -> None:
    """Raise the FrameReadError that says why ``p`` gave no bytes (``error``: the OSError of reading it, if any)."""
    if not p.exists():
        raise FrameReadError(f"no such file: {str(p)!r}")
    if p.is_dir():
        raise FrameReadError(f"is a directory, not an image: {str(p)!r}")
    try:
        size = os.path.getsize(p)
    except OSError as exc:
        raise FrameReadError(f"cannot read {str(p)!r}: {exc.strerror}") from None
    if size == 0:
        raise FrameReadError(f"empty file: {str(p)!r}")
    raise FrameReadError(f"cannot read {str(p)!r}: {getattr(error, 'strerror', None) or error}")


def write_frame(path, frame: np.ndarray) -> None:
    """Write a frame losslessly (PNG/TIFF keep 8 or 16 bits)."""
    import cv2

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    ok = cv2.imwrite(str(p), frame)
    if not ok:
        raise OSError(f"could not write image {str(p)!r} (unsupported extension?)")


def _looks_truncated(data: np.ndarray) -> str | None:
    """The format name if a PNG or JPEG lacks its end marker (decoders may return a partial image)."""
    head = data[:8].tobytes()
    tail = data[-16:].tobytes()
    if head.startswith(PNG_SIGNATURE) and b"IEND" not in tail:
        return "PNG"
    if head.startswith(b"\xff\xd8") and b"\xff\xd9" not in data[-64:].tobytes():
        return "JPEG"
    return None
