"""The run's state for the live view: a buffer the tracking loop appends to, and the server's digest of it.

The tracking loop's only work is :meth:`LiveState.add`: a reference to the
frame's :class:`~mmbvel.tracking.TrackRow` (and to the frame and its
estimate) appended under a lock. Everything else happens in the server's
thread: :meth:`LiveState.take` hands over the rows added since the last
call, and :class:`RunDigest` turns them into plain records, keeps the last
minute of them for the plots and a thinned path of the whole drive, and
answers a new viewer's snapshot.

A record is a list, in the order of :data:`RECORD_FIELDS`, of JSON values:
numbers, None for what a row does not have (an invalid row's velocity), the
validity as a bool and the reason as a string.
"""

from __future__ import annotations

import math
import threading
from collections import Counter, deque

__all__ = ["RECORD_FIELDS", "LiveState", "RunDigest", "record_from_row"]

#: the fields of a record, in order (velocities in the run's speed unit, slip in degrees, metres, radians)
RECORD_FIELDS = ("t", "u", "v", "sigma_u", "sigma_v", "valid", "slip_deg", "distance_m", "quality",
                 "x", "y", "heading", "reason")

_MAX_WARNINGS = 200  # a run's warnings the page lists; the count of the rest is kept
_MAX_PATH = 20_000  # path points kept; beyond, every other one is dropped


def _num(x) -> float | None:
    """A finite float, else None (JSON has no NaN)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def record_from_row(row) -> list:
    """A :class:`~mmbvel.tracking.TrackRow` as a record (:data:`RECORD_FIELDS`).

    Parameters
    ----------
    row : TrackRow
        One frame's row.

    Returns
    -------
    list
        The record; the slip angle is ``atan2(v, u)`` of a valid row, as
        velocity.csv writes it.

    Examples
    --------
    >>> from mmbvel.tracking import TrackRow
    >>> r = record_from_row(TrackRow(1.0, 20.0, 1.0, 0.1, 0.1, True, None, 5.0, 0.0, 0.0))
    >>> r[0], r[5], round(r[6], 3)
    (1.0, True, 2.862)
    """
    valid = bool(row.valid)
    u, v = (_num(row.u), _num(row.v)) if valid else (None, None)
    slip = math.degrees(math.atan2(v, u)) if u is not None and v is not None else None
    return [float(row.t), u, v, _num(row.sigma_u) if valid else None, _num(row.sigma_v) if valid else None, valid,
            slip, _num(row.distance), _num(row.quality), _num(row.x), _num(row.y), _num(row.heading),
            None if valid else (row.reason or row.status or "not valid")]


class LiveState:
    """What the tracking loop hands to the live view, thread-safe.

    Parameters
    ----------
    info : dict, optional
        What the page shows of the run: ``speed_unit`` (default km/h),
        ``input``, ``method``, ``vc``, ``fps`` and the like (JSON values).

    Notes
    -----
    :meth:`add` is the loop's one call a frame: it keeps references, copies
    nothing and converts nothing. ``status`` may be set to a callable
    returning a list of lines (the stroke check, the learnt share); the
    server calls it about once a second from its own thread.

    Examples
    --------
    >>> from mmbvel.tracking import TrackRow
    >>> s = LiveState(info={"speed_unit": "m/s"})
    >>> s.add(TrackRow(0.0, 5.0, 0.0, 0.1, 0.1, True, None, 0.0, 0.0, 0.0))
    >>> [r.u for r in s.take()], s.take()
    ([5.0], [])
    """

    def __init__(self, *, info: dict | None = None):
        self.info = {"speed_unit": "km/h", **(info or {})}
        self.status = None
        self._lock = threading.Lock()
        self._rows = []
        self._frame = None  # (seq, t, frame, estimate) of the latest frame that came with one
        self._seq = 0
        self._warnings = []
        self._more_warnings = 0
        self._finished = None
        #: the command's exit status, once it has finished (None while running)
        self.exit_status = None

    def add(self, row, frame=None, estimate=None) -> None:
        """Append one row, and the reference to its frame and estimate (None: none, or not valid).

        Parameters
        ----------
        row : TrackRow or list
            The frame's row, or a record (:data:`RECORD_FIELDS`).
        frame : ndarray, optional
            The frame (kept by reference until the next one; not copied).
        estimate : EstimateResult, optional
            The frame's valid estimate, whose ridge slopes the page draws.
        """
        with self._lock:
            self._rows.append(row)
            if frame is not None:
                self._seq += 1
                self._frame = (self._seq, row.t if hasattr(row, "t") else row[0], frame, estimate)

    def warn(self, text: str) -> None:
        """A warning of the run, listed on the page."""
        with self._lock:
            if len(self._warnings) < _MAX_WARNINGS:
                self._warnings.append(str(text))
            else:
                self._more_warnings += 1

    def finish(self, summary: str = "", status: int | None = None) -> None:
        """The input has ended (``summary``: the closing lines the command printed; ``status``: its exit status)."""
        with self._lock:
            self._finished = str(summary)
            self.exit_status = status

    def take(self) -> list:
        """The rows added since the last call, oldest first."""
        with self._lock:
            rows, self._rows = self._rows, []
        return rows

    def latest_frame(self):
        """``(seq, t, frame, estimate)`` of the latest frame, or None before the first."""
        with self._lock:
            return self._frame

    def notes(self) -> dict:
        """The warnings, their overflow count and the finishing summary (None while running)."""
        with self._lock:
            return {"warnings": list(self._warnings), "more_warnings": self._more_warnings,
                    "finished": self._finished}


class RunDigest:
    """The server's store of a run: the last ``window`` seconds of records, the path, the counts.

    Parameters
    ----------
    window : float
        Seconds of records a new viewer gets for the plots (and a bit more).

    Examples
    --------
    >>> d = RunDigest(window=1.0)
    >>> _ = d.ingest([[k * 0.5, 10.0, 0.0, 0.1, 0.1, True, 0.0, k * 1.0, 0.9, k * 1.0, 0.0, 0.0, None]
    ...               for k in range(6)])
    >>> snap = d.snapshot()
    >>> len(snap["recent"]), len(snap["path"]), snap["counts"]["frames"]
    (3, 6, 6)
    """

    def __init__(self, *, window: float = 60.0):
        self.window = float(window)
        self.lock = threading.RLock()  # held by the server while it ingests and broadcasts, and for a snapshot
        self._recent = deque()
        self._path = []  # [t, x, y]
        self._path_step = 1  # every n-th point is kept (doubles when the path is thinned)
        self._path_skip = 0
        self.frames = 0
        self.valid = 0
        self.last = None
        self.last_invalid = None  # [t, reason]
        self.reasons = Counter()

    def ingest(self, records: list) -> list:
        """Take new records; returns them (what a broadcast sends)."""
        with self.lock:
            for rec in records:
                self._one(rec)
            if self._recent:
                t_end = self._recent[-1][0]
                while self._recent and self._recent[0][0] < t_end - self.window * 1.05:
                    self._recent.popleft()
        return records

    def _one(self, rec) -> None:
        self.frames += 1
        self.last = rec
        if rec[5]:
            self.valid += 1
        else:
            self.last_invalid = [rec[0], rec[12]]
            self.reasons[_reason_kind(rec[12])] += 1
        self._recent.append(rec)
        if rec[9] is not None and rec[10] is not None:
            self._path_skip += 1
            if self._path_skip >= self._path_step:
                self._path_skip = 0
                self._path.append([rec[0], rec[9], rec[10]])
                if len(self._path) > _MAX_PATH:
                    self._path = self._path[::2]
                    self._path_step *= 2

    def counts(self) -> dict:
        """Frames, valid frames, the last invalid frame's time and reason, the invalid frames by reason."""
        with self.lock:
            return {"frames": self.frames, "valid": self.valid, "last_invalid": self.last_invalid,
                    "reasons": self.reasons.most_common(8)}

    def snapshot(self) -> dict:
        """What a new viewer needs: the recent records, the path, the latest record and the counts."""
        with self.lock:
            return {"fields": list(RECORD_FIELDS), "recent": list(self._recent), "path": list(self._path),
                    "path_step": self._path_step, "last": self.last, "counts": self.counts()}


def _reason_kind(reason: str | None) -> str:
    """A reason without its numbers (``outlier rejected by the filter (NIS 40.1 ...)`` -> its words before the bracket)."""
    text = (reason or "not valid").split(" (")[0].split(";")[0]
    return text[:80]
