"""Frame streams for tracking: a folder of frames, a video file or a camera, and a background prefetcher.

Every source yields ``(index, t, frame, error)`` tuples in order: ``frame``
a 2-D grey array, or None with ``error`` saying why the frame could not be
read (the stream goes on). :class:`Prefetcher` decodes ahead in a thread
with a bounded queue, so decoding overlaps estimation and memory stays flat
however long the input.
"""

from __future__ import annotations

import math
import os
import queue
import re
import threading
import time
from pathlib import Path

__all__ = ["IMAGE_EXTENSIONS", "FrameSource", "FrameSourceError", "Prefetcher", "open_source"]

#: file name endings read from a folder of frames (case-insensitive)
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff")

_DEFAULT_FPS = 30.0
_MAX_READ_FAILURES = 8  # consecutive failed reads that end a video or camera stream


class FrameSourceError(Exception):
    """An input that cannot be opened as a frame stream (missing, empty, not a video); the message says why."""


class FrameSource:
    """A stream of frames; iterate for ``(index, t, frame_or_None, error_or_None)``.

    Attributes
    ----------
    kind : str
        ``"folder"``, ``"video"`` or ``"camera"``.
    name : str
        The input as given.
    fps : float
        Frame rate (given, or the video's own, else 30).
    total : int or None
        Number of frames when known (a folder's files, a video's frame count).
    stopped_at : int or None
        Set when the stream ended before ``total`` (a video truncated or
        broken mid-stream): the number of frames it gave; the frames after
        it come as unreadable, up to ``total``.
    """

    stopped_at = None

    kind = ""

    def __init__(self, name: str, fps: float, total: int | None):
        self.name = name
        self.fps = float(fps)
        self.total = total

    def label(self, index: int) -> str:
        """How warnings name frame ``index``."""
        return f"frame {index}"

    def close(self) -> None:
        """Release the input (a no-op for folders)."""

    def __iter__(self):
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _natural_key(name: str):
    # frame_2 before frame_10 whether or not the numbers are zero-padded
    return [int(p) if p.isdigit() else p.lower() for p in re.split(r"(\d+)", name)]


class _FolderSource(FrameSource):
    kind = "folder"

    def __init__(self, folder: Path, fps: float):
        with os.scandir(folder) as it:
            names = [e.name for e in it if e.name.lower().endswith(IMAGE_EXTENSIONS) and not e.is_dir()]
        if not names:
            raise FrameSourceError(
                f"no frames in folder {str(folder)!r} (looked for {', '.join(IMAGE_EXTENSIONS)} files)")
        names.sort(key=_natural_key)
        self.folder = folder
        self.names = names
        super().__init__(str(folder), fps, len(names))

    def label(self, index: int) -> str:
        return f"frame {index} ({self.names[index]})"

    def __iter__(self):
        from ._images import FrameReadError, read_frame, read_png

        folder = str(self.folder)
        for k, name in enumerate(self.names):
            t = k / self.fps
            try:
                if name[-4:].lower() == ".png":  # (the commonest: one OpenCV call, see read_png)
                    yield k, t, read_png(os.path.join(folder, name)), None
                else:
                    yield k, t, read_frame(self.folder / name), None
            except FrameReadError as exc:
                yield k, t, None, str(exc)


class _CaptureSource(FrameSource):
    """cv2.VideoCapture: a video file (its own timestamps) or a camera (the wall clock)."""

    def __init__(self, cap, name: str, fps: float | None, *, camera: bool):
        import cv2

        self._cap = cap
        self.kind = "camera" if camera else "video"
        own = cap.get(cv2.CAP_PROP_FPS)
        if fps is None:
            fps = own if (own and math.isfinite(own) and 0 < own < 10000) else _DEFAULT_FPS
        total = None
        if not camera:
            n = cap.get(cv2.CAP_PROP_FRAME_COUNT)
            total = int(n) if n and math.isfinite(n) and n > 0 else None
        super().__init__(name, fps, total)
        self._first = None
        if not camera:
            # a file OpenCV opens but cannot decode must fail now, before any output is written
            ok, img = cap.read()
            if not ok or img is None:
                cap.release()
                raise FrameSourceError(f"no decodable frames in video {name!r}")
            self._first = (img, cap.get(cv2.CAP_PROP_POS_MSEC))

    def label(self, index: int) -> str:
        return f"frame {index} of {self.kind} {self.name}"

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def __iter__(self):
        import cv2

        cap = self._cap
        if cap is None:
            return
        camera = self.kind == "camera"
        t_start = time.monotonic()
        last_t = None
        pending = []  # times of failed reads, reported only if a good frame follows (else the stream ended)
        k = 0
        t_good = None
        try:
            while True:
                if self._first is not None:
                    (img, msec), self._first = self._first, None
                    ok = True
                else:
                    ok, img = cap.read()
                    msec = cap.get(cv2.CAP_PROP_POS_MSEC)
                if camera:
                    # camera timestamps from OpenCV are backend-dependent; the wall clock is not
                    t = time.monotonic() - t_start
                elif msec is not None and math.isfinite(msec) and (last_t is None or msec / 1e3 > last_t):
                    t = msec / 1e3
                else:
                    t = 0.0 if last_t is None else last_t + 1.0 / self.fps
                last_t = t
                if not ok or img is None:
                    pending.append(t)
                    if len(pending) > _MAX_READ_FAILURES:
                        yield from self._missing(k, t_good)
                        return
                    continue
                for tp in pending:
                    yield k, tp, None, f"could not decode {self.label(k)}"
                    k += 1
                pending.clear()
                if img.ndim == 3:
                    code = cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY
                    img = cv2.cvtColor(img, code)
                yield k, t, img, None
                t_good = t
                k += 1
        finally:
            self.close()

    def _missing(self, k: int, t_good):
        """The frames a video's header counts after the ``k`` it gave, as unreadable rows a frame period apart."""
        if self.kind != "video" or not self.total or k >= self.total:
            return
        self.stopped_at = k
        t0 = 0.0 if t_good is None else t_good
        error = f"the video stopped after {k} of the {self.total} frames its header counts (truncated or corrupt)"
        for j in range(k, self.total):
            yield j, t0 + (j - k + 1) / self.fps, None, error


def open_source(input, fps: float | None = None, *, image_topic: str | None = None) -> FrameSource:
    """Open a folder of frames, a video file, a ROS 2 bag or a camera as a frame stream.

    Parameters
    ----------
    input : str, path or int
        A folder (PNG, JPEG, TIFF files, sorted by name with numbers
        compared as numbers), a video file (anything cv2.VideoCapture
        reads), or a camera index (an int, or a string of digits that is
        not an existing path).
    fps : float, optional
        Frame rate. A folder's frame k is at t = k / fps (30 by default); a
        video uses its own timestamps (CAP_PROP_POS_MSEC), falling back to
        counting frames at fps (the video's own rate by default); a camera
        is timed by the wall clock. A ROS 2 bag (a directory with
        metadata.yaml, or a .mcap / .db3 file) is timed by its images'
        stamps (:class:`~mmbvel.io.RosbagSource`).
    image_topic : str, optional
        A bag's image topic (by default its only one).

    Returns
    -------
    FrameSource
        Iterate it once for ``(index, t, frame_or_None, error_or_None)``;
        close it (or use ``with``) when not iterated to the end.

    Raises
    ------
    FrameSourceError
        The input is missing, an empty folder, or cannot be opened.
    """
    if fps is not None and not (fps > 0 and math.isfinite(fps)):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    import cv2

    if isinstance(input, int) and not isinstance(input, bool):
        return _open_camera(input, fps)
    p = Path(input)
    from ._rosbag import RosbagSource, is_rosbag

    if is_rosbag(p):
        return RosbagSource(p, image_topic, fps)
    if image_topic is not None:
        raise FrameSourceError(f"--image-topic is for a ROS 2 bag; {str(p)!r} is not one (a directory with "
                               "metadata.yaml, or a .mcap / .db3 file)")
    if p.is_dir():
        return _FolderSource(p, fps or _DEFAULT_FPS)
    if p.exists():
        if p.suffix.lower() in IMAGE_EXTENSIONS:
            raise FrameSourceError(f"{str(p)!r} is a single image; give the folder of frames (or use mmbvel estimate)")
        cap = cv2.VideoCapture(str(p))
        if not cap.isOpened():
            cap.release()
            raise FrameSourceError(f"cannot open {str(p)!r} as a video (unknown format or corrupt)")
        return _CaptureSource(cap, str(p), fps, camera=False)
    if str(input).strip().isdigit():
        return _open_camera(int(str(input).strip()), fps)
    raise FrameSourceError(f"no such file or folder: {str(p)!r}")


def _open_camera(index: int, fps: float | None) -> FrameSource:
    import cv2

    log = getattr(cv2, "utils", None) and getattr(cv2.utils, "logging", None)
    level = log.getLogLevel() if log else None
    if log:
        # a missing camera is reported below in one line; OpenCV's own backend chatter adds nothing
        log.setLogLevel(log.LOG_LEVEL_SILENT)
    try:
        cap = cv2.VideoCapture(index)
    finally:
        if log:
            log.setLogLevel(level)
    if not cap.isOpened():
        cap.release()
        raise FrameSourceError(f"cannot open camera {index}")
    return _CaptureSource(cap, str(index), fps or None, camera=True)


class _Failure:
    def __init__(self, exc: BaseException):
        self.exc = exc


_END = object()


class Prefetcher:
    """Iterate an iterable in a background thread, a bounded number of items ahead.

    Parameters
    ----------
    iterable : iterable
        Produces the items (e.g. a :class:`FrameSource`); it is iterated,
        and its iterator closed, in the background thread only.
    maxsize : int
        Items decoded ahead at most: the memory bound.
    prepare : callable, optional
        Applied to each item in the background thread; its result is the
        item handed on (e.g. :func:`mmbvel.tracking.inspect_ahead`: the
        checks of each frame that need no other frame, made beside the
        estimator).

    Notes
    -----
    Use it as a context manager, or iterate it to the end: either way the
    thread is stopped and joined. An exception raised by the iterable is
    re-raised in the consumer; an exception or KeyboardInterrupt in the
    consumer stops the producer at its next item. OpenCV releases the GIL
    while decoding, so the decoding really runs beside the estimator.

    Examples
    --------
    >>> with Prefetcher(range(5), maxsize=2) as items:
    ...     list(items)
    [0, 1, 2, 3, 4]
    """

    def __init__(self, iterable, *, maxsize: int = 8, prepare=None):
        if maxsize < 1:
            raise ValueError(f"maxsize must be at least 1, got {maxsize!r}")
        if prepare is not None and not callable(prepare):
            raise TypeError(f"prepare must be callable, not {type(prepare).__name__}")
        self._iterable = iterable
        self._prepare = prepare
        self._queue: queue.Queue = queue.Queue(maxsize=maxsize)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._iterating = False

    # ------------------------------------------------------------ producer
    def _put(self, item) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def _produce(self) -> None:
        it = None
        try:
            it = iter(self._iterable)
            prepare = self._prepare
            for item in it:
                if not self._put(item if prepare is None else prepare(item)):
                    return
            self._put(_END)
        except BaseException as exc:  # handed to the consumer, which re-raises it
            self._put(_Failure(exc))
        finally:
            close = getattr(it, "close", None)
            if close is not None:
                close()

    # ------------------------------------------------------------ consumer
    def start(self) -> "Prefetcher":
        """Start decoding ahead (iterating starts it too)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._produce, name="mmbvel-prefetch", daemon=True)
            self._thread.start()
        return self

    def __iter__(self):
        if self._iterating:
            raise RuntimeError("a Prefetcher can be iterated only once")
        self._iterating = True
        self.start()
        return self._items()

    def _items(self):
        try:
            while True:
                try:
                    item = self._queue.get(timeout=0.1)
                except queue.Empty:
                    if not self._thread.is_alive() and self._queue.empty():
                        return  # stopped from outside (close)
                    continue
                if item is _END:
                    return
                if isinstance(item, _Failure):
                    raise item.exc
                yield item
        finally:
            self.close()

    def close(self, timeout: float = 10.0) -> None:
        """Stop the producer, drop what it decoded ahead and join its thread."""
        self._stop.set()
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                break
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
