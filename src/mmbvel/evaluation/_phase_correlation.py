"""The phase-correlation baseline: ground velocity from the shift between consecutive unmodulated frames.

This is what an optical-flow ground sensor does: ``cv2.phaseCorrelate`` of
frame k and frame k + 1 gives the ground's displacement in pixels, and the
frame interval and the camera scale turn it into a speed. Unlike the MMB
method it needs two frames, a short exposure (no blur), and a ground shift
between frames well inside the field of view.

Mount (the drive simulator's default): image +x points to the vehicle's
rear and image +y to its right. When the vehicle moves forward, the ground
moves toward the rear, along image +x; when it moves left, the ground moves
right, along image +y. So the vehicle's forward and leftward velocity of the
camera point are ``u = dx fps / scale`` and ``v = dy fps / scale`` with
(dx, dy) the ground's shift in pixels per frame along image (+x, +y).

Range and validity: the shift is measured modulo the frame size. A ground
shift of more than half the field of view (W/2 along x, H/2 along y) between
frames cannot be told from a shorter one the other way (it wraps), and once
the frames share no ground at all the correlation peak is noise.

Only the second case can be seen in the frames, and the response alone sees
it poorly. On the bundled road photos (96 x 128 and 192 x 256 crops, Hann
window) the response falls with the shift, from about 0.9 at a few px to
0.1-0.3 at half the width, while pairs that share no ground give 0.03-0.3
and now and then more: a 0.1 threshold passes many of them. The
peak-to-sidelobe ratio separates the two far better (4-12 for no shared
ground, above 20 for a real match at half the width, growing with the frame
size), so a pair must pass both thresholds. A texture that repeats itself
can still fool both. The wrapped case looks like a good match of the wrong
shift and is not flagged; :func:`beyond_range` flags both cases from the
true velocity when it is known.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PhaseCorrelationVelocities", "phase_correlation_velocities", "beyond_range"]


@dataclass(frozen=True)
class PhaseCorrelationVelocities:
    """Velocities of consecutive frame pairs from phase correlation.

    Attributes
    ----------
    t : ndarray
        Time of each pair (s): the midpoint of its two frames.
    u, v : ndarray
        Forward and leftward velocity of the camera point (m/s, body frame);
        NaN where not valid.
    shift_x, shift_y : ndarray
        The measured ground shift from frame k to frame k + 1 (px, along
        image +x and +y), as ``cv2.phaseCorrelate`` reports it.
    response : ndarray
        ``cv2.phaseCorrelate``'s response: the normalised correlation peak
        summed over its 5 x 5 neighbourhood (about 0.9 for a clean shift of
        a few px, lower as the shared ground shrinks).
    peak_ratio : ndarray
        Peak-to-sidelobe ratio of the phase-correlation surface: (peak -
        mean) / standard deviation outside the 5 x 5 peak. About 4-6 for
        frames that share no ground, tens for a real match.
    valid : ndarray of bool
        ``response >= min_response`` and ``peak_ratio >= min_peak_ratio``.
    shape : (int, int)
        The frames' (rows, columns).
    """

    t: np.ndarray
    u: np.ndarray
    v: np.ndarray
    shift_x: np.ndarray
    shift_y: np.ndarray
    response: np.ndarray
    peak_ratio: np.ndarray
    valid: np.ndarray
    shape: tuple

    def __len__(self) -> int:
        return int(self.t.size)


def phase_correlation_velocities(
    frames,
    fps: float,
    scale: float,
    window: bool = True,
    *,
    min_response: float = 0.1,
    min_peak_ratio: float = 15.0,
    t=None,
) -> PhaseCorrelationVelocities:
    """Ground velocity of each pair of consecutive frames by phase correlation.

    Parameters
    ----------
    frames : iterable of 2-D arrays
        Unmodulated, short-exposure grey frames, in order, all one shape
        (any numeric dtype). Read one at a time, so a generator keeps only
        two in memory.
    fps : float
        Frame rate (frames/s); sets the interval when ``t`` is not given.
    scale : float
        Camera scale (pixels per metre of ground).
    window : bool, optional
        Apply a Hann window before correlating (``cv2.createHanningWindow``),
        which suppresses the edge discontinuity that otherwise biases the
        peak toward zero shift.
    min_response : float, optional
        Pairs whose correlation response is below this are not valid.
    min_peak_ratio : float, optional
        Pairs whose peak-to-sidelobe ratio is below this are not valid (0
        turns the check off); see Notes.
    t : array_like, optional
        Frame times (s), one per frame; default ``k / fps``.

    Returns
    -------
    PhaseCorrelationVelocities
        One entry per pair (one fewer than the frames).

    Raises
    ------
    ValueError
        For a non-positive fps or scale, frames of different shapes, a frame
        that is not 2-D, or ``t`` of the wrong length or not increasing.

    Notes
    -----
    ``cv2.phaseCorrelate(a, b)`` returns the shift that takes ``a`` to
    ``b``: for ``b = np.roll(a, (dy, dx), axis=(0, 1))`` it returns
    ``(dx, dy)``. The sign is part of this function's tests.

    The shift is measured modulo the frame size, so a pair must share ground
    and move less than half the field of view; why both thresholds are
    needed is in the module's docstring (range and validity).

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> a = rng.normal(size=(96, 128))
    >>> b = np.roll(a, (-2, 5), axis=(0, 1))    # ground moves 5 px toward the rear, 2 px left
    >>> r = phase_correlation_velocities([a, b], fps=30.0, scale=100.0)
    >>> round(float(r.u[0]), 2), round(float(r.v[0]), 2)   # m/s forward, m/s left
    (1.5, -0.6)
    """
    fps = _positive("fps", fps)
    scale = _positive("scale", scale)
    times = None if t is None else np.asarray(t, dtype=float)
    shifts, responses, ratios, shape, n_frames = _correlate_pairs(frames, window)
    if times is None:
        times = np.arange(n_frames) / fps
    elif times.shape != (n_frames,):
        raise ValueError(f"t has {times.size} times for {n_frames} frames")
    return _pair_velocities(times, shifts, responses, ratios, shape, scale, min_response, min_peak_ratio)


def _positive(name: str, x) -> float:
    """``x`` as a float, or a ValueError naming ``name`` unless it is positive and finite."""
    x = float(x)
    if not (x > 0 and np.isfinite(x)):
        raise ValueError(f"{name} must be positive, got {x!r}")
    return x


def _correlate_pairs(frames, window: bool):
    """Phase-correlate each frame with the one before it, reading the frames one at a time.

    Parameters
    ----------
    frames : iterable of 2-D arrays
        The frames, in order, all one shape.
    window : bool
        Apply a Hann window (``cv2.createHanningWindow``) before correlating.

    Returns
    -------
    shifts : list of (float, float)
        ``cv2.phaseCorrelate``'s (dx, dy) from frame k to frame k + 1.
    responses : list of float
        Its response of each pair.
    ratios : list of float
        The peak-to-sidelobe ratio of each pair.
    shape : (int, int) or None
        The frames' shape; None when there were none.
    n_frames : int
        How many frames were read.

    Raises
    ------
    ValueError
        For a frame that is not 2-D or not the shape of frame 0.
    """
    import cv2

    shifts, responses, ratios, shape, win, prev, prev_fft = [], [], [], None, None, None, None
    n_frames = 0
    for k, frame in enumerate(frames):
        a = np.asarray(frame)
        if a.ndim != 2:
            raise ValueError(f"frame {k} is not a 2-D grey image (shape {a.shape})")
        a = a.astype(np.float64, copy=False)
        if shape is None:
            shape = a.shape
            if window:
                win = cv2.createHanningWindow((shape[1], shape[0]), cv2.CV_64F)
        elif a.shape != shape:
            raise ValueError(f"frame {k} is {a.shape[0]} x {a.shape[1]}, frame 0 is {shape[0]} x {shape[1]}")
        spec = np.fft.rfft2((a - a.mean()) * win if win is not None else a - a.mean())
        if prev is not None:
            (dx, dy), resp = cv2.phaseCorrelate(prev, a, win) if win is not None else cv2.phaseCorrelate(prev, a)
            shifts.append((dx, dy))
            responses.append(resp)
            ratios.append(_peak_to_sidelobe(prev_fft, spec, shape))
        prev, prev_fft = a, spec
        n_frames += 1
    return shifts, responses, ratios, shape, n_frames


def _pair_velocities(times, shifts, responses, ratios, shape, scale, min_response,
                     min_peak_ratio) -> PhaseCorrelationVelocities:
    """The velocities of the frame pairs from their shifts, with the validity thresholds applied.

    Parameters
    ----------
    times : ndarray
        The frame times (s), one per frame.
    shifts, responses, ratios : list
        From :func:`_correlate_pairs`, one per pair.
    shape : (int, int) or None
        The frames' shape.
    scale : float
        Camera scale (px/m).
    min_response, min_peak_ratio : float
        The thresholds of :func:`phase_correlation_velocities`.

    Returns
    -------
    PhaseCorrelationVelocities

    Raises
    ------
    ValueError
        When the frame times do not increase.
    """
    sh = np.asarray(shifts, dtype=float).reshape(-1, 2)
    resp = np.asarray(responses, dtype=float)
    dt = np.diff(times)
    if np.any(dt <= 0):
        raise ValueError("frame times must increase")
    ratio = np.asarray(ratios, dtype=float)
    valid = np.isfinite(resp) & (resp >= min_response) & (ratio >= min_peak_ratio)
    # mount: ground along image +x <=> vehicle forward, ground along image +y <=> vehicle left
    u = np.where(valid, sh[:, 0] / (scale * dt), np.nan) if sh.size else np.empty(0)
    v = np.where(valid, sh[:, 1] / (scale * dt), np.nan) if sh.size else np.empty(0)
    t_mid = 0.5 * (times[1:] + times[:-1])
    return PhaseCorrelationVelocities(t_mid, u, v, sh[:, 0].copy(), sh[:, 1].copy(), resp, ratio, valid,
                                      tuple(shape) if shape is not None else (0, 0))


def _peak_to_sidelobe(spec_a, spec_b, shape) -> float:
    """(peak - mean) / std of the phase-correlation surface outside the 5 x 5 peak (wrapping around)."""
    cross = spec_b * np.conj(spec_a)
    mag = np.abs(cross)
    cross = np.divide(cross, mag, out=np.zeros_like(cross), where=mag > 1e-12 * max(float(mag.max()), 1e-300))
    surface = np.fft.irfft2(cross, s=shape)
    i, j = np.unravel_index(int(np.argmax(surface)), surface.shape)
    side = np.ones(surface.shape, dtype=bool)
    side[np.ix_(np.arange(i - 2, i + 3) % shape[0], np.arange(j - 2, j + 3) % shape[1])] = False
    rest = surface[side]
    sd = float(rest.std())
    return float((surface[i, j] - rest.mean()) / sd) if sd > 0 else 0.0


def beyond_range(u, v, fps: float, scale: float, shape) -> np.ndarray:
    """Which true velocities move the ground more than half the field of view between frames.

    Parameters
    ----------
    u, v : array_like
        Forward and leftward velocity of the camera point (m/s).
    fps : float
        Frame rate (frames/s).
    scale : float
        Camera scale (px/m).
    shape : (int, int)
        Frame (rows, columns).

    Returns
    -------
    ndarray of bool
        True where ``|u| scale / fps > W / 2`` or ``|v| scale / fps > H / 2``:
        phase correlation cannot measure these shifts (they wrap around).
    """
    h, w = int(shape[0]), int(shape[1])
    k = float(scale) / float(fps)
    return (np.abs(np.asarray(u, dtype=float)) * k > w / 2) | (np.abs(np.asarray(v, dtype=float)) * k > h / 2)
