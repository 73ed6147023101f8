"""Pure stages of the spectral estimator (paper Sec. III): from frame to ridge lines.

Each function takes arrays and returns arrays; the stages of the
:class:`~mmbvel.Estimator` (its front end and ridge stage) own the
precomputed grids and call them in order:

    check_frame -> edge_filter -> apply window -> power_spectrum
    -> polar_spectrum -> whiten_rings -> angular_profile / ridge_points
    -> fit_ridge_line -> velocity (mmbvel.physics)

``spectral-fit`` takes no window: its spectrum is the periodic component's
(:func:`~mmbvel.estimator._periodic.make_periodic_power`, also importable
from here), and its model fit is in ``_model``.

Geometry: a frame of H rows and W columns has the half-plane spectrum of
``rfft2`` (omega_x >= 0). A point of the polar grid is
``(omega_x, omega_y) = rho (cos theta, sin theta)`` in cycles per pixel with
theta in [-90, 90) degrees. A blur segment of slope m = dy/dx becomes a ridge
at ``theta = atan(-1/m)``: the up-stroke (m1 > 0) lies at theta < 0, the
return stroke (m2 < 0) at theta > 0 whenever |v| < vc.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from . import _compiled as C
from ._periodic import (
    make_periodic_power,
    smooth_component_factors,
    smooth_component_spectrum,
)

__all__ = [
    "PolarGrid",
    "check_frame",
    "to_gray_float",
    "edge_filter",
    "hann_window",
    "smooth_component_factors",
    "smooth_component_spectrum",
    "make_periodic_power",
    "kernel_width_bins",
    "blockiness",
    "power_spectrum",
    "polar_grid",
    "polar_spectrum",
    "whiten_rings",
    "angular_profile",
    "ridge_points",
    "window_columns",
    "ridge_points_windows",
    "ridge_lanes",
    "fit_ridge_line",
    "BandGrid",
    "band_grid",
    "band_samples",
]

MIN_SIDE = 32
#: rings' medians are taken over every MEDIAN_STEP-th direction of the polar grid
MEDIAN_STEP = 3
_TINY32 = np.finfo(np.float32).tiny


def to_gray_float(frame, *, out: np.ndarray | None = None) -> np.ndarray:
    """Convert a frame (2-D grey, or H x W x 3/4 colour in BGR order) to float32 grey.

    Integer frames keep their grey levels (16-bit frames are scaled to the
    8-bit range) so thresholds mean the same for every bit depth. ``out``,
    a float32 array of the frame's shape, is filled and returned when given.
    """
    a = np.asarray(frame)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        import cv2

        a8 = a[..., :3]
        if a8.dtype not in (np.uint8, np.uint16, np.float32):
            a8 = a8.astype(np.float32)
        a = cv2.cvtColor(np.ascontiguousarray(a8), cv2.COLOR_BGR2GRAY)
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if a.ndim != 2:
        raise ValueError(f"a frame must be a 2-D grey image or an H x W x 3 colour image, got shape {a.shape}")
    if a.dtype.kind not in "uifb":
        raise ValueError(f"a frame must hold numbers, got dtype {a.dtype}")
    if out is None or out.shape != a.shape:
        out = np.empty(a.shape, np.float32)
    np.copyto(out, a, casting="unsafe")
    if a.dtype == np.uint16:
        out *= np.float32(1.0 / 257.0)
    elif a.dtype == np.bool_:
        out *= np.float32(255.0)
    return out


def check_frame(gray: np.ndarray, *, finite: bool = False) -> str | None:
    """Why a grey frame cannot hold a usable blur, or None if it may.

    Checks size, non-finite values (skipped when ``finite``, e.g. for frames
    converted from integers), a blank (constant) frame and saturation.
    """
    import cv2

    h, w = gray.shape
    if h < MIN_SIDE or w < MIN_SIDE:
        return f"frame too small ({h} x {w}); at least {MIN_SIDE} x {MIN_SIDE} pixels are needed"
    lo, hi, _, _ = cv2.minMaxLoc(gray)
    if not finite and not (math.isfinite(lo) and math.isfinite(hi) and math.isfinite(float(gray.sum()))):
        return "frame contains non-finite values"
    if hi >= 254.5:
        sat_hi = float(np.count_nonzero(gray >= hi)) / gray.size
        if sat_hi > 0.5:
            return f"saturated frame: {100 * sat_hi:.0f}% of pixels at full scale"
    if lo <= 0.5:
        sat_lo = float(np.count_nonzero(gray <= lo)) / gray.size
        if sat_lo > 0.5:
            return f"black frame: {100 * sat_lo:.0f}% of pixels at zero (underexposed or covered)"
    if hi - lo < 1e-6:
        return "blank frame: no texture (constant grey level)"
    return None


def edge_filter(gray: np.ndarray, *, size: int = 9, out: np.ndarray | None = None) -> np.ndarray:
    """High-pass the frame: subtract its local mean over a ``size`` x ``size`` box (an edge filter).

    Removes illumination gradients and the mean so the window does not leak
    low-frequency power across the spectrum. The box's slight anisotropy
    only touches the innermost rings, which the estimator does not use
    (its response is within a few per cent of 1 beyond 2/size cycles/px).
    """
    import cv2

    g = np.asarray(gray, dtype=np.float32)
    blur = cv2.blur(g, (size, size), borderType=cv2.BORDER_REFLECT)
    if out is None:
        return g - blur
    np.subtract(g, blur, out=out)
    return out


def edge_filter_gain(shape, *, size: int = 9) -> np.ndarray:
    """Power gain |H|^2 of :func:`edge_filter` on the unshifted half-plane grid of an H x W frame.

    ``H = 1 - D(wx) D(wy)`` with ``D`` the box's Dirichlet kernel. Dividing a
    spectrum by it undoes the box's anisotropy, so the filter only serves to
    keep low-frequency power from leaking through the window.
    """
    h, w = shape
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]

    def dirichlet(f):
        num = np.sin(np.pi * size * f)
        den = size * np.sin(np.pi * f)
        return np.where(np.abs(den) > 1e-12, num / np.where(np.abs(den) > 1e-12, den, 1.0), 1.0)

    H = 1.0 - dirichlet(fx) * dirichlet(fy)
    return (H * H).astype(np.float32)


def hann_window(shape) -> np.ndarray:
    """Separable 2-D Hann window (float32)."""
    h, w = shape
    return np.outer(np.hanning(h), np.hanning(w)).astype(np.float32)


def blockiness(gray, block: int = 8) -> float:
    """How strongly a frame shows a JPEG block grid: 1 for none, 2-3 for quality 75, 5-500 for 50-30.

    The mean absolute difference between neighbouring columns (rows) is
    averaged by the column's phase on a ``block``-pixel grid; the ratio of
    the strongest phase to the median phase, the larger over both axes.
    Any grid offset counts (a crop of a JPEG). Uncompressed frames give
    1.01-1.04.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> smooth = rng.normal(100, 5, (64, 64))
    >>> blocky = smooth + 20 * (np.arange(64) % 8 == 7)  # a step at every 8th column
    >>> round(blockiness(smooth), 2) < 1.2 < blockiness(blocky)
    True
    """
    g = np.ascontiguousarray(gray, dtype=np.float32)
    if g.ndim != 2 or min(g.shape) < 2:
        return 1.0
    cols, rows = edge_sums(g)
    out = 1.0
    for d in (cols, rows):
        n = d.size // block * block
        if n < 2 * block:
            continue
        ph = sorted(d[:n].reshape(-1, block).sum(axis=0).tolist())  # (the row count cancels in the ratio)
        m = len(ph)
        med = ph[m // 2] if m % 2 else 0.5 * (ph[m // 2 - 1] + ph[m // 2])
        top = ph[-1]
        out = max(out, top / med if med > 0 else (math.inf if top > 0 else 1.0))
    return out


def edge_sums(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sums of the float32 frame ``g``'s absolute neighbour differences down each column pair (W - 1 of them)
    and along each row pair (H - 1), in float64 (compiled when ``_ckernel`` is built, the same sums in numpy)."""
    h, w = g.shape
    if C.KERNEL is not None:
        cols, rows = np.empty(w - 1), np.empty(h - 1)
        C.KERNEL.edge_sums(g, h, w, cols, rows)
        return cols, rows
    g64 = g.astype(np.float64)
    return np.abs(np.diff(g64, axis=1)).sum(axis=0), np.abs(np.diff(g64, axis=0)).sum(axis=1)


def kernel_width_bins(window_1d) -> float:
    """RMS width, in frequency bins, of the main lobe of a window's spectral power kernel ``|W|^2``.

    The periodogram of a windowed frame is its spectrum convolved with
    ``|W|^2``; a model fitted to it is blurred by a cubature that matches
    this width (:func:`mmbvel.estimator._model.window_cubature`). The main
    lobe (out to the first null) holds what blurs a ridge; the far
    sidelobes of a tapered window add to the full second moment without
    blurring the ridge's shape. Hann: 1 / sqrt(3) = 0.577 bins; none (the
    rectangular window of the periodic component): 0.335 bins.
    """
    w = np.asarray(window_1d, dtype=float)
    n = w.size
    over = 64
    P = np.abs(np.fft.rfft(w, over * n)) ** 2
    f = np.arange(P.size) / over  # bins
    rising = np.nonzero(np.diff(P) > 0)[0]
    null = int(rising[0]) + 1 if rising.size else P.size
    Pm, fm = P[:null], f[:null]
    both = np.where(fm > 0, 2.0, 1.0) * Pm  # the kernel is even: count both sides
    return float(math.sqrt(np.dot(both, fm * fm) / both.sum()))


def power_spectrum(windowed: np.ndarray, *, fft=None, shift: bool = True, out: np.ndarray | None = None) -> np.ndarray:
    """Half-plane power spectrum ``|rfft2|^2`` (float32).

    Parameters
    ----------
    windowed : ndarray, shape (H, W)
        The edge-filtered, windowed frame (float32).
    fft : callable, optional
        A real 2-D FFT (see :func:`mmbvel.estimator._fft.make_rfft2`);
        scipy.fft by default.
    shift : bool
        Centre the omega_y axis (fftshift on rows), for display: row
        ``H // 2`` is then omega_y = 0. The estimator uses the unshifted
        layout (row 0 is omega_y = 0), which its polar maps wrap around.
    out : ndarray, optional
        A float32 (H, W // 2 + 1) array to fill (unshifted layout only), so
        the estimator allocates nothing per frame.

    Returns
    -------
    P : ndarray, shape (H, W // 2 + 1)
        Column 0 is omega_x = 0.
    """
    if fft is None:
        from scipy import fft as _sfft

        F = _sfft.rfft2(windowed, workers=1)
    else:
        F = fft(windowed)
    if out is not None and not shift and F.dtype == np.complex64 and out.dtype == np.float32 and out.shape == F.shape:
        P = np.abs(F, out=out)
    else:
        P = np.abs(F)
    np.square(P, out=P)
    if P.dtype != np.float32:
        P = P.astype(np.float32)
    return np.fft.fftshift(P, axes=0) if shift else P


@dataclass(frozen=True)
class PolarGrid:
    """A polar sampling of the half-plane spectrum of an H x W frame."""

    shape: tuple[int, int]
    rho: np.ndarray  # (n_rho,) cycles/px
    theta: np.ndarray  # (n_theta,) radians in [-pi/2, pi/2)
    map_x: np.ndarray  # (n_rho, n_theta) float32 column into the padded spectrum
    map_y: np.ndarray  # (n_rho, n_theta) float32 row

    @property
    def dtheta(self) -> float:
        return float(self.theta[1] - self.theta[0])


def polar_grid(shape, *, rho_min: float = 0.03, rho_max: float = 0.45, n_theta: int = 360) -> PolarGrid:
    """Build the polar grid and the remap tables of :func:`polar_spectrum`.

    Rings are spaced one frequency bin of the shorter side apart; the maps
    address the unshifted half-plane spectrum (row 0 is omega_y = 0) and
    wrap negative omega_y rows around, as the FFT lays them out.
    """
    h, w = shape
    d_rho = 1.0 / min(h, w)
    rho = np.arange(rho_min, rho_max + 1e-9, d_rho)
    theta = -np.pi / 2 + np.arange(n_theta) * (np.pi / n_theta)
    R, TH = np.meshgrid(rho, theta, indexing="ij")
    # omega_x >= 0 on every ray, so bilinear interpolation never needs column -1
    map_x = (R * np.cos(TH) * w).astype(np.float32)
    map_y = np.mod(R * np.sin(TH) * h, h).astype(np.float32)
    return PolarGrid(shape=(h, w), rho=rho, theta=theta, map_x=map_x, map_y=map_y)


def polar_spectrum(P: np.ndarray, grid: PolarGrid) -> np.ndarray:
    """Sample the unshifted half-plane spectrum on the polar grid (bilinear, rows wrapping)."""
    import cv2

    return cv2.remap(P, grid.map_x, grid.map_y, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


def ring_medians(polar: np.ndarray, *, step: int = MEDIAN_STEP) -> np.ndarray:
    """Median power of each ring (over every ``step``-th direction), shape (n_rho, 1)."""
    sub = polar[:, ::step]
    k = sub.shape[1] // 2
    # the (upper) median, without np.median's overhead; numpy's vectorised sort of a few
    # hundred floats a row beats np.partition, and the k-th value is the same
    med = np.sort(sub, axis=1)[:, k : k + 1]
    return np.maximum(med, _TINY32)


def whiten_rings(polar: np.ndarray, *, step: int = MEDIAN_STEP, out: np.ndarray | None = None, med=None) -> np.ndarray:
    """Divide each ring by its median power: removes the texture's and the edge filter's radial spectrum.

    After whitening, background (texture away from the ridges, and noise) is
    about 1 everywhere and the ridges stand out by their gain |K|^2 over it.
    The median is taken over every ``step``-th direction, which is as robust
    and three times cheaper.
    """
    if med is None:
        med = ring_medians(polar, step=step)
    if out is None:
        return polar / med
    return np.divide(polar, med, out=out)


def angular_profile(white: np.ndarray, ring_weights: np.ndarray | None = None, *, clip: float = 50.0) -> np.ndarray:
    """Mean whitened power along each direction (paper Figs. 14e, 18d: the "sum along the angular direction")."""
    x = np.minimum(white, clip)
    if ring_weights is None:
        return np.add.reduce(x, axis=0) / x.shape[0]  # the mean, without np.mean's overhead
    return (ring_weights[:, None] * x).sum(axis=0) / ring_weights.sum()


def ridge_points(white: np.ndarray, grid: PolarGrid, lo: float, hi: float, *, threshold=None, margin: float = 5.0):
    """Per ring, the direction of greatest whitened power within [lo, hi] (radians).

    The local maximum is refined to sub-bin precision by a parabola through
    the logarithm of the three samples around it.

    Returns
    -------
    wx, wy : ndarray
        Ridge points in cycles per pixel.
    power : ndarray
        Whitened power at each point.
    theta : ndarray
        Direction of each point (radians).
    """
    th = grid.theta
    a, b = _angle_slice(grid, lo, hi)
    empty = np.empty(0)
    if b - a < 3:
        return empty, empty, empty, empty
    sub = white[:, a:b]
    k = np.argmax(sub, axis=1)
    rows = np.arange(sub.shape[0])
    peak = sub[rows, k]
    if threshold is None:
        threshold = _noise_threshold(grid, hi - lo, margin)
    keep = (peak > threshold) & (k >= 1) & (k <= b - a - 2)
    rows, k, peak = rows[keep], k[keep], peak[keep]
    if rows.size == 0:
        return empty, empty, empty, empty
    # sub-bin refinement: a parabola through the log power of the three samples at the peak
    y0 = np.log(np.maximum(sub[rows, k - 1], 1e-12))
    y1 = np.log(peak)
    y2 = np.log(np.maximum(sub[rows, k + 1], 1e-12))
    den = y0 - 2 * y1 + y2
    off = np.minimum(np.maximum(0.5 * (y0 - y2) / np.where(den < 0, den, -1.0), -0.5), 0.5) * (den < 0)
    theta = th[a] + (k + off) * grid.dtheta
    rho = grid.rho[rows]
    return rho * np.cos(theta), rho * np.sin(theta), peak, theta


def window_columns(grid: PolarGrid, windows) -> tuple[list, int]:
    """The polar grid's directions that :func:`ridge_points_windows` samples.

    Returns each window's index range ``(a, b)`` of directions within
    ``(lo, hi)`` (radians), and the widest window's count ``n``: window j
    is sampled on directions ``a .. b - 1`` then ``b - 1`` repeated up to n
    (an empty window on direction ``min(a, n_theta - 1)``, n times; unused).
    """
    slices = [_angle_slice(grid, lo, hi) for lo, hi in windows]
    n = max(max(b - a for a, b in slices), 1)
    last = grid.theta.size - 1
    return [(a, b) if b > a else (min(a, last), min(a, last) + 1) for a, b in slices], n


def ridge_points_windows(white: np.ndarray, grid: PolarGrid, windows, *, margin: float = 5.0, slices=None):
    """:func:`ridge_points` of several direction windows in one pass over all rings.

    Parameters
    ----------
    white : ndarray, shape (n_rho, m, n)
        Whitened power in the m windows, sampled on the directions that
        :func:`window_columns` gives (each padded to n by repeating its last
        direction, which never wins the arg-max over the original).
    grid : PolarGrid
        The full polar grid.
    windows : sequence of m ``(lo, hi)``
        Direction windows in radians.
    margin : float
        As for :func:`ridge_points`.
    slices : list, optional
        The windows' direction ranges as :func:`window_columns` gives them.

    Returns
    -------
    wx, wy, power, theta : ndarray
        The points of all windows, window after window, each window's as
        :func:`ridge_points` gives them on the full whitened spectrum (the
        same operations on the same samples; only the noise threshold is
        computed another way, equal to rounding).
    counts : list of int
        The number of points of each window.

    Notes
    -----
    Every ring of every window is refined, kept or not, and the kept
    points picked out at the end: a few more numbers, far fewer numpy
    calls, which is what costs at this size.
    """
    wx, wy, peak, theta, keep = ridge_lanes(white, grid, windows, margin=margin, slices=slices)
    # window by window, then ring by ring, as ridge_points orders them
    return wx[keep], wy[keep], peak[keep], theta[keep], np.add.reduce(keep, axis=1).tolist()


def ridge_lanes(white: np.ndarray, grid: PolarGrid, windows, *, margin: float = 5.0, slices=None):
    """The work of :func:`ridge_points_windows` before the kept points are picked out.

    Returns ``wx, wy, power, theta, keep``, each of shape (m, n_rho): the
    refined peak of every ring in every window, and whether it is a ridge
    point. ``slices``: the windows' direction ranges from
    :func:`window_columns`, if at hand.
    """
    n_rho, m, n = white.shape
    if slices is None:
        slices = window_columns(grid, windows)[0]
    # per window: its first direction, the last arg-max a point may have (one direction of
    # context each side), log2 of its span for the threshold
    consts = np.array([(grid.theta[a], b - a - 2, math.log2(hi - lo) if hi > lo else -math.inf)
                       for (a, b), (lo, hi) in zip(slices, windows)])
    theta0, k_max, log_span = consts[:, 0:1], consts[:, 1:2], consts[:, 2:3]
    log_bins, offsets = _window_tables(grid, m, n)
    if C.KERNEL is not None and white.dtype == np.float32 and white.flags.c_contiguous:
        wx, wy, theta = (np.empty((m, n_rho)) for _ in range(3))
        peak, keep = np.empty((m, n_rho), np.float32), np.empty((m, n_rho), bool)
        C.KERNEL.ridge_lanes(white, m, n, np.ascontiguousarray(consts[:, 0]), consts[:, 1].astype(np.int64),
                            np.ascontiguousarray(consts[:, 2]), log_bins, grid.rho, float(grid.theta[1] - grid.theta[0]),
                            margin / math.log(2.0), wx, wy, peak, theta, keep.view(np.uint8))
        return wx, wy, peak, theta, keep
    # _noise_threshold's level, (ln max(span rho min(H, W), 2) + margin) / ln 2, in log2 terms
    threshold = np.maximum(log_bins + log_span, 1.0)
    threshold += margin / math.log(2.0)
    k = white.argmax(axis=2)
    # the peak and its two neighbours on every ring of every window, by flat index
    y = white.reshape(-1).take(k + offsets, mode="clip").transpose(0, 2, 1)  # (3, m, n_rho)
    k = k.T
    peak = y[1]
    keep = (peak > threshold) & (k >= 1) & (k <= k_max)
    # sub-bin refinement as in ridge_points (kept peaks exceed the threshold: log(peak) as there)
    y0, y1, y2 = np.log(np.maximum(y, 1e-12))
    den = y0 - 2 * y1 + y2
    neg = den < 0
    off = np.minimum(np.maximum(0.5 * (y0 - y2) / np.where(neg, den, -1.0), -0.5), 0.5) * neg
    theta = theta0 + (k + off) * float(grid.theta[1] - grid.theta[0])  # grid.dtheta
    rho = grid.rho
    wx = rho * np.cos(theta)
    wy = rho * np.sin(theta)
    return wx, wy, peak, theta, keep


_WINDOW_TABLES: dict = {}


def _window_tables(grid: PolarGrid, m: int, n: int):
    """log2 of each ring's independent bins per radian, and flat offsets of the (peak - 1, peak, peak + 1) samples."""
    key = (id(grid), m, n)
    t = _WINDOW_TABLES.get(key)
    if t is None or t[0] is not grid:
        n_rho = grid.rho.size
        log_bins = np.log2(grid.rho * min(grid.shape))
        offsets = np.arange(0, n_rho * m * n, n).reshape(n_rho, m) + _NEIGHBOURS
        if len(_WINDOW_TABLES) > 256:
            _WINDOW_TABLES.clear()
        t = _WINDOW_TABLES[key] = (grid, log_bins, offsets)
    return t[1], t[2]


_NEIGHBOURS = np.array([-1, 0, 1]).reshape(3, 1, 1)


def _angle_slice(grid: PolarGrid, lo: float, hi: float):
    """Index range [a, b) of the grid directions within [lo, hi]."""
    th0, dth, n = float(grid.theta[0]), grid.dtheta, grid.theta.size
    a = max(int(math.ceil((lo - th0) / dth - 1e-9)), 0)
    b = min(int(math.floor((hi - th0) / dth + 1e-9)) + 1, n)
    return a, b


_THRESHOLDS: dict = {}


def _noise_threshold(grid: PolarGrid, span: float, margin: float = 5.0) -> np.ndarray:
    """Per ring, a level the background rarely exceeds anywhere within ``span`` radians.

    Whitened background power is exponential with median 1; the arc of a
    ring of radius rho spans about ``span * rho * min(H, W)`` independent
    frequency bins, whose largest value stays below ``(ln n + 3) / ln 2``
    with probability ``1 - exp(-exp(-margin))`` (0.7 % for margin 5).
    Independent of the polar grid's sampling.
    """
    key = (float(grid.rho[0]), float(grid.rho[-1]), grid.rho.size, grid.shape, round(span, 9), margin)
    t = _THRESHOLDS.get(key)
    if t is None:
        n_ind = np.maximum(span * grid.rho * min(grid.shape), 2.0)
        t = (np.log(n_ind) + margin) / math.log(2.0)
        if len(_THRESHOLDS) > 4096:
            _THRESHOLDS.clear()
        _THRESHOLDS[key] = t
    return t


def ridge_point_pairs(white: np.ndarray, grid: PolarGrid, lo: float, hi: float, *, threshold=None, margin: float = 5.0):
    """Per ring, the two strongest separate local maxima within [lo, hi]: two ridges close together.

    At a crawl the two ridges straddle theta = 0 only a few degrees apart and
    merge on the inner rings; only rings where both appear as distinct maxima
    are used. Returns two tuples ``(wx, wy, power, theta)``, the first for
    the lower direction (up-stroke), the second for the upper.
    """
    th = grid.theta
    a, b = _angle_slice(grid, lo, hi)
    empty = (np.empty(0),) * 4
    if b - a < 5:
        return empty, empty
    sub = white[:, a:b]
    if threshold is None:
        threshold = _noise_threshold(grid, hi - lo, margin)
    left, mid, right = sub[:, :-2], sub[:, 1:-1], sub[:, 2:]
    is_max = (mid > left) & (mid >= right) & (mid > np.broadcast_to(np.reshape(threshold, (-1, 1)), mid.shape))
    rows = np.nonzero(is_max.sum(axis=1) >= 2)[0]
    pts = [[], []]
    for i in rows:
        ks = np.nonzero(is_max[i])[0] + 1
        vals = sub[i, ks]
        top = ks[np.argsort(vals)[-2:]]
        k1, k2 = sorted(int(k) for k in top)
        if k2 - k1 < 2:
            continue
        # the dip between must be real: below half the weaker peak
        dip = float(sub[i, k1:k2 + 1].min())
        if dip > 0.5 * min(sub[i, k1], sub[i, k2]):
            continue
        for j, k in enumerate((k1, k2)):
            y0, y1, y2 = (math.log(max(float(sub[i, k + d]), 1e-12)) for d in (-1, 0, 1))
            den = y0 - 2 * y1 + y2
            off = 0.5 * (y0 - y2) / den if den < 0 else 0.0
            off = min(max(off, -0.5), 0.5)
            t = th[a] + (k + off) * grid.dtheta
            pts[j].append((grid.rho[i], t, float(sub[i, k])))
    res = []
    for j in range(2):
        if not pts[j]:
            res.append(empty)
            continue
        a = np.array(pts[j])
        rho, t, p = a[:, 0], a[:, 1], a[:, 2]
        res.append((rho * np.cos(t), rho * np.sin(t), p, t))
    return res[0], res[1]


def fit_ridge_line(wx: np.ndarray, wy: np.ndarray, weights: np.ndarray | None = None):
    """Least-squares line through the origin, ``omega_y = gamma omega_x`` (paper eqs. 36-37).

    Parameters
    ----------
    wx, wy : ndarray
        Ridge points.
    weights : ndarray, optional
        The diagonal of W (eq. 35); unweighted (the paper's first-order
        regression) when None.

    Returns
    -------
    gamma : float
        ``(Ox^T W Ox)^-1 Ox^T W Oy`` (eq. 37).
    sigma_gamma : float
        Its standard error from the weighted residual spread.
    """
    n = wx.size
    if n < 2:
        return math.nan, math.inf
    if weights is None:
        w = np.ones(n)
        sw = float(n)
    else:
        w = np.asarray(weights, dtype=float)
        sw = float(w.sum())
        if not sw > 0:
            return math.nan, math.inf
        w = w * (n / sw)  # normalise to mean 1
        sw = float(n)
    wx_ = w * wx
    sxx = float(np.dot(wx_, wx))
    if sxx <= 0:
        return math.nan, math.inf
    gamma = float(np.dot(wx_, wy)) / sxx  # eq. 37
    r = wy - gamma * wx
    sww = float(np.dot(w, w))
    n_eff = sw * sw / sww
    s2 = float(np.dot(w * r, r)) / max(sw * (1.0 - 1.0 / n_eff), 1e-12)
    # sandwich form: robust to weights that are not inverse variances
    var = s2 * float(np.dot(wx_, wx_)) / sxx**2
    return gamma, math.sqrt(max(var, 0.0))


@dataclass(frozen=True)
class BandGrid:
    """Half-plane frequencies inside the ring band, in radial tiers sorted by direction.

    A ridge's neighbourhood ``|q| < width`` spans a direction window of
    about ``width / rho``: narrow on the outer tiers, where most samples are,
    so each tier is searched by direction instead of scanning every sample.
    """

    tiers: tuple  # of (rho_lo, theta_sorted, flat_index, kx, ky, ring)

    @functools.cached_property
    def flat(self) -> tuple:
        """The tiers concatenated, for the compiled selection: ``(theta, index, kx, ky, ring, tier_starts, tier_lo)``.

        float64, int64, float32, float32, int64, int64 (one more than tiers)
        and float64; built on first use and kept with the grid (read-only).
        """
        cat = [np.concatenate([t[j] for t in self.tiers]) for j in range(1, 6)]
        arrays = [np.ascontiguousarray(a, dt) for a, dt in
                  zip(cat, (np.float64, np.int64, np.float32, np.float32, np.int64))]
        arrays.append(np.concatenate([[0], np.cumsum([t[1].size for t in self.tiers])]).astype(np.int64))
        arrays.append(np.array([t[0] for t in self.tiers], np.float64))
        for a in arrays:
            a.flags.writeable = False
        return tuple(arrays)


def band_grid(shape, *, rho_min: float = 0.03, rho_max: float = 0.45, n_tiers: int = 3) -> BandGrid:
    """The half-plane frequencies (cycles/px) with rho_min < rho < rho_max, unshifted layout, in tiers."""
    h, w = shape
    ky = np.fft.fftfreq(h).astype(np.float32)[:, None]
    kx = (np.arange(w // 2 + 1) / w).astype(np.float32)[None, :]
    KX, KY = np.broadcast_arrays(kx, ky)
    R = np.hypot(KX, KY)
    TH = np.arctan2(KY, KX)
    # the omega_x = 0 column holds both signs of omega_y; fold its negative half to +pi/2's twin
    flat = np.arange(R.size).reshape(R.shape)
    edges = rho_min * (rho_max / rho_min) ** (np.arange(n_tiers + 1) / n_tiers)
    # the nearest ring of the polar grid (spacing one bin of the shorter side), for whitening
    ring = np.rint((R - rho_min) * min(h, w)).astype(np.intp)
    tiers = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (R > lo) & (R <= hi)
        order = np.argsort(TH[m], kind="stable")
        tiers.append((float(lo), TH[m][order].astype(np.float64), flat[m][order], KX[m][order], KY[m][order],
                      ring[m][order]))
    return BandGrid(tiers=tuple(tiers))


def band_samples(band: BandGrid, theta: float, width: float):
    """Flat indices, frequencies and ring numbers of band samples within ``width`` of the ridge line."""
    parts = []
    for lo, th, idx, kx, ky, ring in band.tiers:
        half = math.asin(width / lo) if width < lo else math.pi / 2
        a, b = theta - half, theta + half
        windows = [(a, b)]
        # directions are taken mod pi: a window past +-pi/2 continues at the other end
        if a < -math.pi / 2:
            windows.append((a + math.pi, math.pi / 2))
        if b > math.pi / 2:
            windows.append((-math.pi / 2, b - math.pi))
        for lo_t, hi_t in windows:
            i0, i1 = np.searchsorted(th, (lo_t, hi_t))
            if i1 > i0:
                parts.append((idx[i0:i1], kx[i0:i1], ky[i0:i1], ring[i0:i1]))
    if not parts:
        e = np.empty(0, np.float32)
        return np.empty(0, np.intp), e, e, np.empty(0, np.intp)
    if len(parts) == 1:
        return parts[0]
    return tuple(np.concatenate(c) for c in zip(*parts))
