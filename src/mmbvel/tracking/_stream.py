"""The tracking loop: a stream of frames and a gyro through a :class:`Tracker`, row by row.

What ``mmbvel track`` runs between reading its input and writing its files,
and what any other caller (the report's drives) can run on frames it makes
itself: the gyro's yaw rate at each frame (bridged across gaps, which are
reported), the stationary start (the gyro's bias removed, zero-velocity
updates), and :meth:`Tracker.process`. :func:`run_track` is ``mmbvel
track``'s loop: the same, each frame handed to the outputs the caller
gives (callables; the files are theirs). Pure of files.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..kinematics import unbiased_yaw_rate
from ._faults import FrameInspection, TimestampCheck, TimingFault, bridged_yaw_rate_sigma
from ._gyro import GyroGap, GyroInterpolator
from ._remote import EstimatorProcess, EstimatorProcessError
from ._tracker import Estimated, Tracker, TrackRow

__all__ = ["TrackedFrame", "inspect_ahead", "run_track", "track_frames"]


@dataclass(frozen=True)
class TrackedFrame:
    """One frame of :func:`track_frames`.

    Attributes
    ----------
    index : int
        The frame's number in the stream (the source's, when it gives one).
    row : TrackRow
        What the tracker made of it.
    readable : bool
        False when the frame could not be read (it came as None).
    gyro_gap : GyroGap or None
        The gap of the gyro log its yaw rate was bridged across, if any.
    timing : TimingFault or None
        Frames dropped before this one, or its time stamp repeating the one
        before (:class:`TimestampCheck` at the estimator's frame interval).
    frame : ndarray or None
        The frame as it came (not copied), for a caller that shows it.
    """

    index: int
    row: TrackRow
    readable: bool
    gyro_gap: GyroGap | None = None
    timing: TimingFault | None = None
    frame: np.ndarray | None = field(default=None, repr=False, compare=False)


def _rate_source(gyro, stationary_start: float):
    """``t -> (rate, gap)`` from None, a log mapping or a callable."""
    if gyro is None:
        return lambda t: (0.0, None)
    if isinstance(gyro, Mapping):
        t = np.asarray(gyro["t"], dtype=float)
        rate, _ = unbiased_yaw_rate(t, gyro["yaw_rate"], stationary_start)
        return GyroInterpolator(t, rate)
    if not callable(gyro):
        raise TypeError(f"gyro must be None, a log {{'t', 'yaw_rate'}} or a callable of t, not {type(gyro).__name__}")

    def rate_at(t):
        out = gyro(t)
        return out if isinstance(out, tuple) else (out, None)

    return rate_at


def track_frames(tracker: Tracker, frames: Iterable, *, gyro=None,
                 stationary_start: float = 0.0) -> Iterator[TrackedFrame]:
    """Track a stream of frames with a gyro, yielding each frame's row as it comes.

    Parameters
    ----------
    tracker : Tracker
        The tracker, fresh for the stream (its filter and dead reckoning
        carry state from frame to frame). With an
        :class:`EstimatorProcess` for its estimator, the frames are
        estimated up to its ``depth`` ahead in the child process while this
        one tracks them: the same rows, each yielded once its frame's
        estimate is back.
    frames : iterable
        ``(t, frame, error)`` tuples in time order, or ``(index, t, frame,
        error)`` as :func:`mmbvel.io.open_source` yields them: t in
        seconds, frame a 2-D array or None when it could not be read, error
        why (or None); or ``(index, t, frame, error, inspection)`` with the
        frame's :meth:`Tracker.inspect` made ahead (:func:`inspect_ahead`).
    gyro : None, mapping or callable
        The yaw rate (rad/s, counter-clockwise positive) on the frames'
        clock. A log ``{"t": ..., "yaw_rate": ...}`` is interpolated
        (:class:`GyroInterpolator`: linear across gaps, held outside the
        log), its stationary bias removed when ``stationary_start`` > 0
        (:func:`mmbvel.kinematics.stationary_gyro_bias`). A callable of t
        returning ``(rate, gap)`` (a :class:`GyroInterpolator`) or a rate
        is used as it is: the bias is then the caller's. None: no yaw rate
        (heading 0, no lever-arm term).
    stationary_start : float
        The vehicle stands still for the first ``stationary_start`` seconds
        from the first frame's time (0 on a folder's clock): those
        frames are zero-velocity updates (:meth:`Tracker.process` with
        ``stationary=True``); 0 for none.

    Yields
    ------
    TrackedFrame
        One per frame, in order. A gap over 1.5 frame periods (dropped
        frames) or a repeated time stamp is flagged in its ``timing``; no
        row is made up for the frames that are missing.

    Raises
    ------
    ValueError
        For a log with fewer than two samples in the stationary start, or
        one :class:`GyroInterpolator` refuses (raised by the call, before
        any frame is taken).

    Examples
    --------
    >>> import mmbvel
    >>> from mmbvel.sim import SensorConfig, MotionState, render_frame, load_texture
    >>> tex = load_texture("polyhaven_asphalt_floor")
    >>> sensor = SensorConfig(vc=6.944, speed_unit="m/s").with_half_stroke(40)
    >>> frames = [(k / 30, render_frame(tex, sensor, MotionState(u=10.0, origin=(-k * 10.0 * 1000 / 30, 0.0))), None)
    ...           for k in range(3)]
    >>> gyro = {"t": [0.0, 1.0], "yaw_rate": [0.0, 0.0]}
    >>> rows = [f.row for f in track_frames(Tracker(mmbvel.Estimator(6.944, speed_unit="m/s")), frames, gyro=gyro)]
    >>> [r.valid for r in rows], round(rows[-1].x, 1)
    ([True, True, True], 0.7)
    """
    return _track(tracker, frames, _rate_source(gyro, stationary_start), float(stationary_start))


def _track(tracker, frames, rate_at, stationary_start):
    """The frames through the tracker; with an :class:`EstimatorProcess`, a few estimated ahead (:func:`_pipelined`)."""
    steps = _steps(tracker, frames, rate_at, stationary_start)
    if isinstance(tracker.estimator, EstimatorProcess):
        yield from _pipelined(tracker, steps)
        return
    for step in steps:
        yield _processed(tracker, step)


class _Step(NamedTuple):
    """A frame on its way through :func:`_track`: what :meth:`Tracker.process` is given, and the row's extras."""

    index: int
    t: float
    frame: object
    error: str | None
    inspection: FrameInspection | None
    rate: float
    gap: GyroGap | None
    timing: TimingFault | None
    stationary: bool


def _steps(tracker, frames, rate_at, stationary_start):
    """Each source item as a :class:`_Step`: its time held where a stamp repeats, its yaw rate, its stationarity."""
    t_first = t_last = None
    timing = TimestampCheck(getattr(tracker.estimator, "frame_interval", 1.0 / 30.0))
    for k, item in enumerate(frames):
        inspection = None
        if len(item) == 5:
            index, t, frame, error, inspection = item
        else:
            index, (t, frame, error) = (item[0], item[1:]) if len(item) == 4 else (k, item)
        if t_first is None:
            t_first = float(t)  # 0 on a folder's clock; a bag's first image stamp
        fault = timing(t)
        if fault is not None and fault.kind == "repeated" and t_last is not None:
            t = max(float(t), t_last)  # an earlier stamp is held at the last one: time never runs back
        t = float(t)
        t_last = t
        rate, gap = rate_at(t)
        yield _Step(index, t, frame, error, inspection, rate, gap, fault,
                    0 < stationary_start and t - t_first <= stationary_start)


def _processed(tracker, step: _Step, estimated: Estimated | None = None) -> TrackedFrame:
    """:meth:`Tracker.process` of a step, as a :class:`TrackedFrame`."""
    t, gap = step.t, step.gap
    row = tracker.process(t, step.frame, step.rate, error=step.error, inspection=step.inspection,
                          stationary=step.stationary, estimated=estimated,
                          yaw_rate_sigma=None if gap is None else bridged_yaw_rate_sigma(gap, t))
    return TrackedFrame(step.index, row, step.frame is not None, gap, step.timing, step.frame)


def _pipelined(tracker, steps):
    """The steps with the tracker's :class:`EstimatorProcess` estimating up to its ``depth`` frames ahead.

    Each frame is checked (:meth:`Tracker.check`) and handed to the estimator
    in stream order, reset before it where :meth:`Tracker.reset_due` will
    say so; where that depends on the rows of frames still in flight
    (:meth:`Tracker.reset_certainly_not_due`: over ``reset_after`` s without
    a valid row), they are processed first. So the estimator sees what it
    would in one process, and the rows are the same.
    """
    remote = tracker.estimator
    pending = deque()  # (step, checked, submitted, reset before it)
    try:
        for step in steps:
            if pending and not tracker.reset_certainly_not_due(step.t, [(p[0].t, p[3]) for p in pending]):
                while pending:
                    yield _collected(tracker, remote, pending.popleft())
            reset = not pending and tracker.reset_due(step.t)
            if reset:
                remote.reset()
            checked = None if step.frame is None else tracker.check(step.frame, step.inspection)
            submitted = step.frame is not None and checked is None
            if submitted:
                while remote.in_flight >= remote.depth:
                    yield _collected(tracker, remote, pending.popleft())
                remote.submit(step.frame)
            pending.append((step, checked, submitted, reset))
            while pending and not pending[0][2]:  # a frame not estimated waits for nothing
                yield _collected(tracker, remote, pending.popleft())
        while pending:
            yield _collected(tracker, remote, pending.popleft())
    finally:  # a caller that stops early: what the child estimated ahead is dropped, its state kept
        try:
            while remote.in_flight and not remote.closed:
                remote.collect()
        except EstimatorProcessError:
            pass


def _collected(tracker, remote, item) -> TrackedFrame:
    step, checked, submitted, _ = item
    if submitted:
        result, failure = remote.collect()
        return _processed(tracker, step, Estimated(None, result, failure))
    return _processed(tracker, step, Estimated(checked))


def run_track(tracker: Tracker, frames: Iterable, outputs=(), *, gyro=None,
              stationary_start: float = 0.0) -> Iterator[TrackedFrame]:
    """``mmbvel track``'s loop: :func:`track_frames`, each frame handed to every output as it comes.

    Parameters
    ----------
    tracker, frames, gyro, stationary_start
        As :func:`track_frames`; ``frames`` typically a
        :class:`mmbvel.io.Prefetcher` decoding a source ahead in a thread.
    outputs : sequence of callable
        Each called with every :class:`TrackedFrame`, in order, before it
        is yielded (a :class:`mmbvel.io.TrackLogWriter` writing
        velocity.csv and trajectory.tum, a ROS 2 bag, a CAN log, the live
        view's state).

    Yields
    ------
    TrackedFrame
        Each frame, once every output has it: a caller that stops
        iterating (Ctrl-C) leaves every output complete to that frame.

    Examples
    --------
    >>> import mmbvel
    >>> from mmbvel.sim import SensorConfig, MotionState, render_frame, load_texture
    >>> tex = load_texture("polyhaven_asphalt_floor")
    >>> sensor = SensorConfig(vc=6.944, speed_unit="m/s").with_half_stroke(40)
    >>> frames = [(k / 30, render_frame(tex, sensor, MotionState(u=10.0, origin=(-k * 10.0 * 1000 / 30, 0.0))), None)
    ...           for k in range(3)]
    >>> seen = []
    >>> steps = list(run_track(Tracker(mmbvel.Estimator(6.944, speed_unit="m/s")), frames, [seen.append]))
    >>> len(seen), seen[-1] is steps[-1]
    (3, True)
    """
    outputs = tuple(outputs)
    for step in track_frames(tracker, frames, gyro=gyro, stationary_start=stationary_start):
        for out in outputs:
            out(step)
        yield step


def inspect_ahead(tracker: Tracker):
    """A function that adds a source's item its frame's :meth:`Tracker.inspect`, for a thread decoding ahead.

    It maps ``(index, t, frame, error)`` to ``(index, t, frame, error,
    inspection)``, which :func:`track_frames` takes: given to a
    :class:`mmbvel.io.Prefetcher` as its ``prepare``, the checks of each
    frame that need no other frame run in the decoding thread, beside the
    estimator. It reads no state the tracking changes.

    Examples
    --------
    >>> import numpy as np, mmbvel
    >>> frame = np.full((32, 32), 100, np.uint8)
    >>> index, t, f, error, found = inspect_ahead(Tracker(mmbvel.Estimator(25.0)))((0, 0.0, frame, None))
    >>> found.sigma, found.occlusion
    (0.0, None)
    """
    def prepare(item):
        index, t, frame, error = item
        inspection: FrameInspection | None = tracker.inspect(frame) if frame is not None else None
        return index, t, frame, error, inspection

    return prepare
