"""The faults a real camera and gyro have, found in the stream rather than read as motion.

Each check takes values and returns values (no files, no printing):

- :func:`noise_sigma` and :func:`frame_change`: a frame's sensor noise and
  how far it differs from the one before, the two numbers
  :class:`RepeatedFrameCheck` compares to find a camera stuck on its last
  buffer. Two exposures differ at least by their noise (the mean absolute
  difference of two independent noisy frames is ``2 sigma / sqrt(pi)``,
  1.13 sigma), and a moving textured road by more; a re-delivered buffer
  differs by nothing, or by a re-encoding's rounding.
- :func:`sharp_edge_counts` and :class:`OcclusionCheck`: a lens partly
  covered by something sharp and high-contrast. The ground's edges are
  blurred by the stroke (at least along one arm of the V); an object on the
  lens is not, and its outline swamps the blur's spectrum. An outline that is
  sharp across both image axes is that object.
- :class:`TimestampCheck`: dropped frames (a gap over 1.5 frame periods) and
  repeated timestamps.
- :func:`clean_gyro`: a gyro log's samples that are not finite, beyond a
  vehicle's yaw rate, or spikes off the median of their neighbours; they are
  dropped so that the interpolation bridges them as a flagged gap.
- :func:`bridged_yaw_rate_sigma`: how uncertain a yaw rate bridged across a
  gap is, for the heading's variance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..estimator import _compiled
from ._gyro import GyroInterpolator

__all__ = [
    "GYRO_RATE_LIMIT",
    "FrameInspection",
    "GyroCleaning",
    "OcclusionCheck",
    "RepeatedFrameCheck",
    "TimestampCheck",
    "TimingFault",
    "bridged_yaw_rate_sigma",
    "clean_gyro",
    "frame_change",
    "inspect_frame",
    "noise_sigma",
    "sharp_edge_counts",
]

#: rad/s: no road vehicle turns faster (a car spinning out reaches about 2); a reading beyond is a fault
GYRO_RATE_LIMIT = 5.0
#: rad/s^2: the yaw acceleration that sets how fast a bridged yaw rate's uncertainty grows
YAW_ACCEL_SIGMA = 1.0



def _grey(frame) -> np.ndarray:
    f = np.asarray(frame)
    if f.ndim != 2:
        raise ValueError(f"a frame is a 2-D grey array, got shape {f.shape}")
    return f.astype(np.float32, copy=False)


def _lsb(frame) -> float:
    """One grey level: 1 for an integer frame, 1/255 of the range of a float one."""
    f = np.asarray(frame)
    if np.issubdtype(f.dtype, np.integer):
        return 1.0
    span = float(np.nanmax(f) - np.nanmin(f)) if f.size else 0.0
    return span / 255.0 if span > 0 else 1.0


def noise_sigma(frame) -> float:
    """The sensor noise's standard deviation in one frame (Immerkaer's estimator).

    Parameters
    ----------
    frame : array_like, 2-D
        A grey frame.

    Returns
    -------
    float
        ``sqrt(pi / 2) / (6 (W - 2) (H - 2)) * sum |frame * N|`` with N the
        3 x 3 difference of Laplacians, in the frame's grey levels. Texture
        with fine detail adds to it, so it bounds the noise from above.

    References
    ----------
    J. Immerkaer, "Fast noise variance estimation", Computer Vision and
    Image Understanding 64(2), 1996.

    Examples
    --------
    >>> import numpy as np
    >>> f = 100 + np.random.default_rng(0).normal(0, 2.0, (192, 256))
    >>> round(noise_sigma(f), 1)
    2.0
    """
    f = np.asarray(frame)
    if f.dtype != np.uint8:
        f = _grey(f)
    h, w = f.shape
    if h < 3 or w < 3:
        return 0.0
    if f.dtype == np.uint8:
        total = _laplacian_difference_l1(f)
    else:
        # N is separable: the second difference along x, then along y
        d2x = f[:, :-2] + f[:, 2:] - 2 * f[:, 1:-1]
        c = d2x[:-2] + d2x[2:] - 2 * d2x[1:-1]
        total = np.abs(c).sum(dtype=np.float64)
    return _immerkaer(total, h, w)


def _immerkaer(total, h: int, w: int) -> float:
    """:func:`noise_sigma` from ``sum |frame * N|`` of an h x w frame."""
    return float(math.sqrt(math.pi / 2) * total / (6.0 * (w - 2) * (h - 2)))


_SECOND_DIFFERENCE = np.array([1.0, -2.0, 1.0], dtype=np.float32)


def _laplacian_difference_l1(frame: np.ndarray) -> int:
    """``sum |frame * N|`` over the interior of an 8-bit frame, exactly, in OpenCV (which releases the GIL).

    N is separable (the second difference along x, then along y); its
    values stay within +-2040, so int16 holds them and the integer L1 sum
    is exact.
    """
    import cv2

    c = cv2.sepFilter2D(frame, cv2.CV_16S, _SECOND_DIFFERENCE, _SECOND_DIFFERENCE, borderType=cv2.BORDER_REPLICATE)
    return int(cv2.norm(c[1:-1, 1:-1], cv2.NORM_L1))


def frame_change(frame, previous, *, step: int = 1) -> float:
    """Mean absolute difference of two frames, grey levels (inf for frames of different shapes).

    ``step``: on every ``step``-th row and column only (a stuck frame is
    identical everywhere; a quarter of the pixels measures the change of a
    256 x 192 frame to about 1 %).
    """
    a, b = np.asarray(frame), np.asarray(previous)
    if a.shape != b.shape or a.ndim != 2:
        return math.inf
    a, b = a[::step, ::step], b[::step, ::step]
    if a.dtype == np.uint8 and b.dtype == np.uint8 and a.size:
        import cv2

        # an integer sum of |a - b|, exact, over the mean's count: the same number as the float path's
        return float(cv2.norm(np.ascontiguousarray(a), np.ascontiguousarray(b), cv2.NORM_L1)) / a.size
    a, b = _grey(a), _grey(b)
    return float(np.abs(a - b, dtype=np.float32).mean(dtype=np.float64))


class RepeatedFrameCheck:
    """Finds frames identical to the one before, or identical within the sensor's noise.

    A frame is repeated when its mean absolute difference from the last
    frame is 0, or below ``ratio`` times its own noise sigma
    (:func:`noise_sigma`). Two separate exposures differ by at least 1.13
    sigma (their noise alone), a moving road's by 1.5-2 sigma more; a stuck
    camera's re-delivered buffer by nothing, or by a re-encoding's rounding.
    Comparing with the frame's own noise keeps the test blind to the
    frame's brightness: a darkened or brightened frame scales both.

    Parameters
    ----------
    ratio : float
        Threshold on ``change / sigma``; 0.25 leaves a factor of 4.5 below
        the smallest change of two real exposures.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> check = RepeatedFrameCheck()
    >>> a, b = (100 + rng.normal(0, 2.0, (64, 64)) for _ in range(2))
    >>> check(a), check(b), check(b.copy()), check(b + 0.1)
    (False, False, True, True)
    """

    def __init__(self, *, ratio: float = 0.25):
        if not ratio > 0:
            raise ValueError(f"ratio must be positive, got {ratio!r}")
        self.ratio = float(ratio)
        self._previous = None
        self._previous_sample = None

    def __call__(self, frame, *, sigma: float | None = None, sample: np.ndarray | None = None) -> bool:
        """True when ``frame`` repeats the last frame given (which it then stays); ``sigma`` its noise if known,
        ``sample`` its :attr:`FrameInspection.sample` if made."""
        f = np.asarray(frame)
        # an 8-bit frame's every other row and column, kept for the next frame's comparison: made once a frame
        if sample is None:
            sample = _repeat_sample(f)
        previous, self._previous = self._previous, f
        previous_sample, self._previous_sample = self._previous_sample, sample
        if previous is None:
            return False
        if sample is not None and previous_sample is not None and previous.shape == f.shape:
            import cv2

            change = float(cv2.norm(sample, previous_sample, cv2.NORM_L1)) / sample.size  # frame_change's number
        else:
            change = frame_change(f, previous, step=2)
        if change == 0.0:
            return True
        if not math.isfinite(change):
            return False
        return change < self.ratio * (noise_sigma(f) if sigma is None else sigma)

    def reset(self) -> None:
        """Forget the last frame (after an unreadable one, the next is compared with nothing)."""
        self._previous = self._previous_sample = None


def sharp_edge_counts(frame, threshold: float, *, step: int = 1) -> tuple[int, int]:
    """Pixels whose central difference along x, and along y, exceeds ``threshold`` grey levels a pixel.

    ``step``: along x on every ``step``-th row only, along y on every
    ``step``-th column, the counts scaled back to the whole frame.

    Examples
    --------
    >>> import numpy as np
    >>> f = np.zeros((32, 32)); f[8:24, 8:24] = 100.0
    >>> sharp_edge_counts(f, 20.0)
    (64, 64)
    >>> sharp_edge_counts(f, 20.0, step=2)
    (64, 64)
    """
    f = np.asarray(frame)
    t2 = np.float32(2.0 * threshold)  # |f(x + 1) - f(x - 1)| / 2 > threshold
    if f.dtype == np.uint8 and f.ndim == 2 and min(f.shape) > 2 and math.isfinite(t2):
        return _sharp_edge_counts_8bit(f, math.floor(float(t2)), step)
    rows, cols = _grey(f[::step]), _grey(f[:, ::step])
    nx = np.count_nonzero(np.abs(rows[:, 2:] - rows[:, :-2]) > t2)
    ny = np.count_nonzero(np.abs(cols[2:, :] - cols[:-2, :]) > t2)
    return int(nx * step), int(ny * step)


def _sharp_edge_counts_8bit(frame: np.ndarray, floor_t2: int, step: int) -> tuple[int, int]:
    """:func:`sharp_edge_counts` of an 8-bit frame in OpenCV: an integer difference exceeds the doubled
    threshold exactly when it exceeds its floor, ``floor_t2``."""
    import cv2

    def count(a, b):
        d = cv2.absdiff(a, b)
        if floor_t2 < 0:
            return d.size
        if floor_t2 >= 255:
            return 0
        return cv2.countNonZero(cv2.threshold(d, floor_t2, 255, cv2.THRESH_BINARY)[1])

    rows, cols = frame[::step], np.ascontiguousarray(frame[:, ::step])
    nx = count(rows[:, 2:], rows[:, :-2])
    ny = count(cols[2:, :], cols[:-2, :])
    return int(nx * step), int(ny * step)


class OcclusionCheck:
    """Finds a frame with a sharp, high-contrast outline across both image axes: a lens partly covered.

    Parameters
    ----------
    sigmas : float
        An edge is sharp when its central difference exceeds this many
        noise sigmas a pixel (the frame's own, :func:`noise_sigma`, at least
        half a grey level). The stroke-blurred ground of the bundled roads
        stays under 6 sigmas; at a crawl, the ground's edges parallel to the
        stroke reach 12 along one axis only.
    share : float
        Sharp pixels along each axis, as a share of the frame's pixels,
        that make the frame occluded.

    Examples
    --------
    >>> import numpy as np
    >>> f = 100 + np.random.default_rng(2).normal(0, 2.0, (192, 256))
    >>> check = OcclusionCheck()
    >>> check(f) is None
    True
    >>> f[40:100, 40:100] = 10.0
    >>> check(f)
    'a sharp outline across the frame (a lens partly covered?)'
    """

    #: the edges are counted on every ``step``-th row (along x) and column (along y)
    step = 2

    def __init__(self, *, sigmas: float = 8.0, share: float = 1e-3):
        if not sigmas > 0 or not 0 < share < 1:
            raise ValueError(f"sigmas must be positive and share in (0, 1), got {sigmas!r}, {share!r}")
        self.sigmas = float(sigmas)
        self.share = float(share)

    def __call__(self, frame, *, sigma: float | None = None) -> str | None:
        """The reason the frame cannot be read, or None; ``sigma`` its noise if known."""
        f = np.asarray(frame)
        threshold = self.sigmas * max(noise_sigma(f) if sigma is None else sigma, 0.5 * _lsb(f))
        return self._verdict(*sharp_edge_counts(f, threshold, step=self.step), f.size)

    def _verdict(self, nx: int, ny: int, size: int) -> str | None:
        if min(nx, ny) >= self.share * size:
            return "a sharp outline across the frame (a lens partly covered?)"
        return None


@dataclass(frozen=True)
class FrameInspection:
    """The checks of one frame that need no other frame, made ahead of tracking it (in a decoding thread).

    Attributes
    ----------
    sigma : float
        Its noise sigma (:func:`noise_sigma`).
    occlusion : str or None
        :class:`OcclusionCheck`'s verdict at that sigma.
    sample : ndarray or None
        An 8-bit frame's every other row and column (contiguous), which
        :class:`RepeatedFrameCheck` compares with the next frame's.
    """

    sigma: float
    occlusion: str | None
    sample: np.ndarray | None = field(default=None, compare=False, repr=False)


def inspect_frame(frame, occlusion: OcclusionCheck) -> FrameInspection:
    """The checks of a frame that need no other: its noise sigma (:func:`noise_sigma`), ``occlusion``'s verdict at
    it, and the sample the repeat check compares, as a :class:`FrameInspection`.

    An 8-bit frame is measured in one pass of the compiled kernel where it
    is built (the same integers as OpenCV's filters give, so the same sigma
    and verdict): a thread decoding ahead of the estimator then takes the
    interpreter's lock once for all three, not at each of nine calls.
    """
    f = np.asarray(frame)
    kernel = _compiled.KERNEL
    if kernel is not None and f.dtype == np.uint8 and f.ndim == 2 and min(f.shape) > 2 and f.flags.c_contiguous:
        h, w = f.shape
        sample = np.empty(((h + 1) // 2, (w + 1) // 2), np.uint8)
        found = kernel.frame_checks(f, h, w, occlusion.sigmas, occlusion.step, sample)
        if found is not None:
            total, nx, ny = found
            return FrameInspection(_immerkaer(total, h, w), occlusion._verdict(nx, ny, f.size), sample)
    sigma = noise_sigma(f)
    return FrameInspection(sigma, occlusion(f, sigma=sigma), _repeat_sample(f))


def _repeat_sample(f: np.ndarray) -> np.ndarray | None:
    """An 8-bit frame's every other row and column, contiguous (None for another frame)."""
    return np.ascontiguousarray(f[::2, ::2]) if f.dtype == np.uint8 and f.ndim == 2 and f.size else None


@dataclass(frozen=True)
class TimingFault:
    """A frame's time stamp that does not follow the frame rate.

    Attributes
    ----------
    kind : str
        ``"dropped"`` (frames missing before this one) or ``"repeated"``
        (the same or an earlier time stamp as the frame before).
    dt : float
        The time since the frame before, s.
    missing : int
        Frames missing before this one (0 for a repeated stamp).
    """

    kind: str
    dt: float
    missing: int = 0

    def describe(self) -> str:
        """A short phrase for warnings and the row's reason."""
        if self.kind == "repeated":
            return f"repeated timestamp ({self.dt * 1e3:+.1f} ms after the frame before)"
        frames = "frame" if self.missing == 1 else "frames"
        return f"{self.missing} dropped {frames} before it ({self.dt:.3f} s after the frame before)"


class TimestampCheck:
    """Flags dropped frames (a gap over ``max_periods`` frame periods) and repeated time stamps.

    Parameters
    ----------
    period : float
        The frame period, s.
    max_periods : float
        A gap longer than this many periods has dropped frames.

    Examples
    --------
    >>> check = TimestampCheck(0.1)
    >>> [check(t) for t in (0.0, 0.1, 0.2)]
    [None, None, None]
    >>> check(0.5).describe()
    '2 dropped frames before it (0.300 s after the frame before)'
    >>> check(0.5).kind
    'repeated'
    >>> check(0.7) is None  # the frame stamped 0.5 again took its period
    True
    """

    def __init__(self, period: float, *, max_periods: float = 1.5):
        if not (period > 0 and math.isfinite(period)):
            raise ValueError(f"period must be a positive number of seconds, got {period!r}")
        if not max_periods > 1:
            raise ValueError(f"max_periods must exceed 1, got {max_periods!r}")
        self.period = float(period)
        self.max_periods = float(max_periods)
        self._last = None
        self._repeats = 0  # frames stamped with the last time again: the next gap holds their periods too

    def __call__(self, t: float) -> TimingFault | None:
        """The fault of the frame at time t, or None."""
        t = float(t)
        last, self._last = self._last, t if self._last is None else max(t, self._last)
        if last is None:
            return None
        dt = t - last
        if dt <= 1e-6 * self.period:
            self._repeats += 1
            return TimingFault("repeated", dt)
        repeats, self._repeats = self._repeats, 0
        if dt > (self.max_periods + repeats) * self.period:
            return TimingFault("dropped", dt, max(1, int(round(dt / self.period)) - 1 - repeats))
        return None


@dataclass(frozen=True)
class GyroCleaning:
    """A gyro log with its faulty samples taken out.

    Attributes
    ----------
    t, yaw_rate : ndarray
        The samples kept.
    dropped : list of (float, float, str)
        Each run of dropped samples: the times of the first and last
        (NaN when the time itself was not finite) and why
        (``"not finite"``, ``"beyond 5 rad/s"`` or ``"a spike"``).
    count : int
        Samples dropped.
    """

    t: np.ndarray
    yaw_rate: np.ndarray
    dropped: list
    count: int = 0

    @property
    def dropped_times(self) -> list:
        """The times of the first and last sample of each run dropped (NaN where a time was not finite)."""
        return [x for first, last, _ in self.dropped for x in (first, last)]

    def interpolator(self, yaw_rate=None) -> GyroInterpolator:
        """The samples kept as a :class:`GyroInterpolator` that flags the gaps the drops left.

        ``yaw_rate``: the kept samples' rates to use instead (the bias
        removed, say), one for each of :attr:`t`.
        """
        return GyroInterpolator(self.t, self.yaw_rate if yaw_rate is None else yaw_rate, dropped=self.dropped_times)


def clean_gyro(t, yaw_rate, *, limit: float = GYRO_RATE_LIMIT, window: int = 5, spike_sigmas: float = 8.0,
               floor: float = 0.05) -> GyroCleaning:
    """Drop a gyro log's samples that are not finite, beyond a vehicle's yaw rate, or spikes.

    Parameters
    ----------
    t, yaw_rate : array_like
        The log (s, rad/s).
    limit : float
        The largest believable |yaw rate|, rad/s.
    window : int
        Samples of the running median (odd).
    spike_sigmas : float
        A sample is a spike when it differs from the running median of its
        neighbours by more than this many robust sigmas of those residuals
        (1.4826 times their median absolute value over the log), plus
        ``floor``.
    floor : float
        rad/s added to the spike threshold, so that a quiet gyro's tiny
        residuals do not make its noise a spike.

    Returns
    -------
    GyroCleaning

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(10) * 0.01
    >>> r = np.full(10, 0.1); r[3] = np.nan; r[6] = 3.0
    >>> c = clean_gyro(t, r)
    >>> c.t.size, [(round(a, 2), why) for a, _, why in c.dropped]
    (8, [(0.03, 'not finite'), (0.06, 'a spike')])
    """
    t = np.asarray(t, dtype=float)
    r = np.asarray(yaw_rate, dtype=float)
    if t.shape != r.shape or t.ndim != 1:
        raise ValueError("t and yaw_rate must be 1-D arrays of the same length")
    why = np.full(t.size, "", dtype=object)
    why[~(np.isfinite(t) & np.isfinite(r))] = "not finite"
    why[(why == "") & (np.abs(np.nan_to_num(r)) > limit)] = f"beyond {limit:g} rad/s"
    ok = why == ""
    if ok.sum() >= window:
        kept = r[ok]
        half = window // 2
        padded = np.pad(kept, half, mode="edge")
        residual = kept - np.median(np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1), axis=1)
        scale = 1.4826 * float(np.median(np.abs(residual)))
        spikes = np.abs(residual) > spike_sigmas * scale + floor
        idx = np.nonzero(ok)[0][spikes]
        why[idx] = "a spike"
        ok[idx] = False
    dropped = []
    for k in np.nonzero(~ok)[0]:
        tk = float(t[k]) if np.isfinite(t[k]) else math.nan
        if dropped and dropped[-1][2] == why[k] and dropped[-1][3] == k - 1:
            dropped[-1] = (dropped[-1][0], tk, why[k], k)
        else:
            dropped.append((tk, tk, why[k], k))
    return GyroCleaning(t[ok], r[ok], [(a, b, w) for a, b, w, _ in dropped], int((~ok).sum()))


def bridged_yaw_rate_sigma(gap, t: float) -> float:
    """The one-sigma uncertainty (rad/s) of a yaw rate bridged across a gyro gap at time t.

    It grows with the time to the nearest sample at ``YAW_ACCEL_SIGMA``
    (1 rad/s^2), up to :data:`GYRO_RATE_LIMIT`: a short dropout is nearly
    known, a gyro that stopped long ago says nothing.

    Parameters
    ----------
    gap : GyroGap
        The gap the frame falls in.
    t : float
        The frame's time, s.

    Examples
    --------
    >>> from mmbvel.tracking import GyroGap
    >>> round(bridged_yaw_rate_sigma(GyroGap(1.0, 1.4, "gap"), 1.1), 6)
    0.1
    """
    near = min(abs(t - gap.start), abs(gap.end - t))
    if not math.isfinite(near):
        near = abs(t - gap.start) if math.isfinite(gap.start) else abs(gap.end - t)
    return float(min(GYRO_RATE_LIMIT, YAW_ACCEL_SIGMA * near))
