"""``mmbvel track``'s messages while it runs and its closing summary: the warnings, the counts, the last lines."""

from __future__ import annotations

import math
import sys

from ..kinematics import stationary_gyro_bias
from ..units import SPEED_UNITS
from ._common import learnt_share_line, phase_drift_line, rounded_turn_warning

__all__ = ["MAX_FRAME_WARNINGS", "Messages", "Stats", "count_and_warn", "stroke_lines", "summary"]

#: warnings of single frames (and notes of gyro runs) printed at most; the rest are counted
MAX_FRAME_WARNINGS = 100


class Messages:
    """Warnings and notes on stderr, written through the progress bar when there is one."""

    def __init__(self, live=None):
        self.bar = None
        self.live = live  # the live view's state, which lists the warnings too
        self.count = 0
        self.suppressed = 0

    def _write(self, text: str) -> None:
        write = getattr(self.bar, "write", None)
        if write is not None:
            write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr, flush=True)

    def note(self, text: str) -> None:
        self._write(f"mmbvel track: note: {text}")

    def warn(self, text: str) -> None:
        self._write(f"mmbvel track: warning: {text}")
        if self.live is not None:
            self.live.warn(text)

    def frame_warning(self, text: str) -> None:
        # one line per bad frame, but a dark tunnel must not bury the terminal
        self.count += 1
        if self.count <= MAX_FRAME_WARNINGS:
            self.warn(text)
        else:
            self.suppressed += 1


#: a frame's own u under this (m/s) reads as standing still, for the note on a stationary start (at a true
#: standstill the estimator reads u of 0.05-0.25 m/s: u >= 0, so its noise does not average out; v is not
#: defined there, its sigma 1-2 m/s)
STANDSTILL_MPS = 0.3
#: the shortest leading standstill (s) the note names
STANDSTILL_MIN_S = 1.0
#: the note's --stationary-start stops this long (s) before the last frame read as standing still: the frames
#: moving off read under STANDSTILL_MPS for a few frames more
STANDSTILL_MARGIN_S = 0.2


class Stats:
    """The run's counts for the summary: frames, valid ones, each kind of invalid row, the faults and gyro gaps.

    ``standstill``: the speed (the run's unit) under which a frame's own u
    reads as standing still; ``still_until`` is then the time of the last
    row of the run's leading standstill (None when the first valid row
    already moves), for :func:`stationary_note`.
    """

    def __init__(self, standstill: float = 0.0):
        self.standstill = float(standstill)
        self.still_until = None
        self._still = True
        self.frames = 0
        self.standing = 0  # rows held at zero velocity (a stationary start, or a standstill told from the frames)
        self.valid = 0
        self.unreadable = 0
        self.no_estimate = 0
        self.rejected = 0
        self.resets = 0
        self.t_first = None
        self.t_last = None
        self.gyro_gaps = set()
        self.gyro_frames = 0
        self.repeated = 0
        self.dropped = 0  # frames missing between timestamps
        self.drop_gaps = 0
        self.repeated_stamps = 0
        self._last_status = None
        self._run_start = True

    def lost(self, row, step) -> bool:
        """Whether frames were lost at this row: unreadable, repeated, or dropped before it."""
        dropped = step.timing is not None and step.timing.kind == "dropped"
        return not step.readable or row.status == "repeated" or dropped

    def first_of_run(self, row, step, source) -> bool:
        """Whether an invalid row is warned of: not a repeated frame after another (a stuck camera is warned once
        a run), nor a stopped video's rows (warned once at the end)."""
        stopped = getattr(source, "stopped_at", None)
        if stopped is not None and step.index >= stopped:
            return False
        return self._run_start

    def add(self, row, step=None) -> None:
        self.frames += 1
        self._run_start = not (row.status == "repeated" and self._last_status == "repeated")
        self._last_status = row.status
        self.repeated += row.status == "repeated"
        timing = getattr(step, "timing", None)
        if timing is not None:
            if timing.kind == "dropped":
                self.dropped += timing.missing
                self.drop_gaps += 1
            else:
                self.repeated_stamps += 1
        if self._still and row.valid and row.raw_u is not None:
            if abs(row.raw_u) < self.standstill:
                self.still_until = row.t
            else:
                self._still = False
        self.valid += row.valid
        self.unreadable += row.status == "unreadable"
        self.no_estimate += row.status == "invalid"
        self.rejected += row.status == "rejected"
        self.resets += row.status == "reset"
        self.standing += row.status == "stationary"
        if self.t_first is None:
            self.t_first = row.t
        self.t_last = row.t


def stationary_note(stats: Stats, gyro, stationary_start: float) -> str | None:
    """The note that a run whose first seconds read as standing still could take the gyro's bias from them
    (``--stationary-start``), or None: no gyro, a stationary start given, or under ``STANDSTILL_MIN_S`` of it."""
    if gyro is None or stationary_start > 0 or stats.still_until is None or stats.t_first is None:
        return None
    still = stats.still_until - stats.t_first
    if still < STANDSTILL_MIN_S:
        return None
    try:
        bias = stationary_gyro_bias(gyro.t, gyro.yaw_rate, still, start=stats.t_first)
    except ValueError:  # under two gyro samples in it
        return None
    seconds = math.floor(10.0 * (still - STANDSTILL_MARGIN_S)) / 10.0
    return (f"the first {still:.1f} s read as standing still (the frames' u under {STANDSTILL_MPS:g} m/s); "
            f"--stationary-start {seconds:g} would hold them at zero velocity from the first frame and take the "
            f"gyro's bias from every gyro sample in them (their mean yaw rate {bias:+.5f} rad/s)")


def stroke_lines(tracker, *, live: bool = False) -> list:
    """The stroke check's verdict and the learnt turn share, as the summary (or, ``live``, the live view) says them."""
    check = tracker.estimator.turn_check
    learnt = tracker.estimator.learnt_share
    lines = []
    if check.checks and not (learnt is not None and learnt.in_use):  # the learnt share speaks for the stroke then
        if check.rounded and live:
            return [rounded_turn_warning(check, "track")] + ([learnt_share_line(learnt)] if learnt else [])
        verdict = ("rounded turns (a cam): see the warning" if check.rounded else
                   "no sign of rounded turns" if check.checks >= 10 else "too few checks for a verdict")
        lines.append(f"stroke check: mean turn score {check.mean_z:.2f} over {check.checks} checks ({verdict})")
    if learnt is not None:
        lines.append(learnt_share_line(learnt))
    if tracker.estimator.phase_drift is not None:
        lines.append(phase_drift_line(tracker.estimator.phase_drift))
    return lines


def summary(stats: Stats, tracker, args, gyro, elapsed: float, how: str, paths) -> str:
    """Print the closing summary (``how``: how the frames were processed); returns its text."""
    unit = args.speed_unit
    mps = SPEED_UNITS[unit]
    n = stats.frames
    duration = (stats.t_last - stats.t_first) if n > 1 else 0.0
    distance = tracker.dead_reckoner.distance
    pct = 100.0 * stats.valid / n if n else 0.0
    lines = [f"mmbvel track: {n} frames over {duration:.3f} s, {stats.valid} valid ({pct:.1f} %): "
             f"{stats.unreadable} unreadable, {stats.no_estimate} without an estimate, "
             f"{stats.rejected} rejected by the filter, {stats.resets} filter resets",
             f"  faults: {stats.repeated} repeated frames, {stats.dropped} dropped frames ({stats.drop_gaps} gaps), "
             f"{stats.repeated_stamps} repeated timestamps"]
    if stats.standing:
        bias = tracker.gyro_bias
        lines.append(f"  standing still: {stats.standing} frames held at zero velocity, the heading held"
                     + (f"; the gyro's bias learnt there {bias:+.5f} rad/s" if gyro is not None and bias else ""))
    if gyro is None:
        lines.append("  gyro: none, heading held at 0")
    else:
        lo, hi = gyro.span
        inside = sum(g.kind == "gap" for g in stats.gyro_gaps)
        outside = len(stats.gyro_gaps) - inside
        lines.append(f"  gyro: {len(gyro.t)} samples over {lo:.3f}-{hi:.3f} s; {len(stats.gyro_gaps)} gaps bridged "
                     f"({inside} inside the log, {outside} outside its time span; {stats.gyro_frames} frames flagged)")
    if duration > 0:
        mean = distance / duration
        lines.append(f"  distance {distance:.3f} m, mean speed {mean:.4g} m/s ({mean / mps:.4g} {unit})")
    else:
        lines.append(f"  distance {distance:.3f} m")
    x, y, heading = tracker.dead_reckoner.x, tracker.dead_reckoner.y, tracker.dead_reckoner.heading
    lines.append(f"  final pose x = {x:.3f} m, y = {y:.3f} m, heading = {math.degrees(heading):.2f} deg")
    lines += ["  " + line for line in stroke_lines(tracker)]
    fps = n / elapsed if elapsed > 0 else math.inf
    lines.append(f"  processing {fps:.1f} frames/s ({how})")
    lines.append(f"  wrote {paths[0]} and {paths[1]}")
    text = "\n".join(lines)
    print(text, flush=True)
    return text


def count_and_warn(say, stats, step, source) -> bool:
    """A frame's counts in the summary and its warnings (a gyro gap, its timing, the first invalid frame of a run);
    whether frames were lost."""
    row = step.row
    if step.gyro_gap is not None:
        stats.gyro_frames += 1
        if step.gyro_gap not in stats.gyro_gaps:
            stats.gyro_gaps.add(step.gyro_gap)
            say.warn(f"{source.label(step.index)} at t = {row.t:.3f} s is {step.gyro_gap.describe()}")
    stats.add(row, step)
    if step.timing is not None:
        say.frame_warning(f"{source.label(step.index)} at t = {row.t:.3f} s: {step.timing.describe()}")
    if not row.valid and stats.first_of_run(row, step, source):
        say.frame_warning(f"{source.label(step.index)} at t = {row.t:.3f} s: {row.reason}"
                          + (" (a camera stuck on its last buffer?)" if row.status == "repeated" else ""))
    return stats.lost(row, step)
