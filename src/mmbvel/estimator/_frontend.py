"""The front end: from a frame to its power spectrum, and the band of frequencies the later stages use.

The paper's methods window the frame (Hann) before the FFT; ``spectral-fit``
takes the periodic component's spectrum, with no window
(:func:`~mmbvel.estimator._spectrum.make_periodic_power`), and ends its band
lower on a JPEG-compressed frame. :class:`FrontEnd` owns the buffers, FFT
plans and polar grids of one frame size and returns each frame's
:class:`Spectrum`.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from . import _spectrum as S
from ._config import FrontEndConfig
from ._fft import make_power2
from ._methods import Method

__all__ = ["Band", "Spectrum", "FrontEnd", "blocky_crawl"]


class Band(NamedTuple):
    """The grids of one band of frequencies ``rho_min < rho < rho_max`` of a frame size.

    ``grid`` is the polar grid, ``maps`` its remap tables stacked (both
    windows' and the rings' medians' directions come from them), ``n_med``
    the directions the rings' medians take, ``samples`` the half-plane's
    frequencies in the band (``spectral-fit`` only), ``window_maps`` the
    constraint windows' remap tables by size (a cache).
    """

    rho_max: float
    grid: S.PolarGrid
    maps: np.ndarray
    n_med: int
    samples: S.BandGrid | None
    window_maps: dict


class Spectrum(NamedTuple):
    """One frame's power spectrum ``P`` (unshifted half-plane, float32) and the band in use.

    ``invalid`` says why the frame holds no usable blur (then ``P`` and
    ``band`` are None); ``new_shape`` that the frame's size differs from the
    last frame's (a new sensor, perhaps).
    """

    P: np.ndarray | None
    band: Band | None
    new_shape: bool = False
    invalid: str | None = None


class FrontEnd:
    """Frames to power spectra for one method: buffers, FFT plans and the polar grids of the frame size in use.

    Parameters
    ----------
    method : Method
        The estimator's method (``model_fit``: the periodic component's
        spectrum and a band that follows the compression).
    rho_min, rho_max : float
        The band of spatial frequencies, cycles per pixel.
    fft_backend : str
        See :func:`~mmbvel.estimator._fft.make_rfft2`.
    highpass : str
        ``"window"`` or ``"box"`` (see :class:`~mmbvel.Estimator`).
    config : FrontEndConfig
    """

    def __init__(self, method: Method, rho_min: float, rho_max: float, fft_backend: str, highpass: str,
                 config: FrontEndConfig):
        self.method = method
        self.rho_min, self.rho_max = rho_min, rho_max
        self.fft_backend = fft_backend
        self.highpass = highpass
        self.config = config
        self.shape = None
        self.window = None
        self.kernel_widths = None
        self.band: Band | None = None
        self._gray = None
        self._bands: dict = {}
        self._jpeg_check = 0
        #: the last compression check's blockiness (spectral-fit; 0 before the first)
        self.blockiness = 0.0

    def spectrum(self, frame) -> Spectrum:
        """The frame's power spectrum, or why the frame cannot hold a usable blur."""
        if (
            type(frame) is np.ndarray
            and frame.dtype == np.uint8
            and frame.shape == self.shape
            and frame.flags.c_contiguous
            and self.highpass == "window"
        ):
            # an 8-bit grey frame like the last (a stream): the checks on its bytes (the same
            # grey levels, a quarter of the memory), then as below
            reason = S.check_frame(frame, finite=True)
            if reason:
                return Spectrum(None, None, invalid=reason)
            gray = edges = self._gray
            np.copyto(edges, frame, casting="unsafe")
            self.apply_window(edges)
            new_shape = False
        else:
            try:
                gray = S.to_gray_float(frame, out=self._gray if self.shape == np.shape(frame)[:2] else None)
            except ValueError as exc:
                return Spectrum(None, None, invalid=str(exc))
            reason = S.check_frame(gray, finite=np.asarray(frame).dtype.kind in "uib")
            if reason:
                return Spectrum(None, None, invalid=reason)
            new_shape = self._prepare(gray.shape)
            if self.highpass == "box":
                edges = S.edge_filter(gray, out=self._edges)
            else:
                # No spatial filter: the window (spectral-fit: the periodic component) confines the
                # mean and any smooth shading to the innermost frequency bins, inside rho_min, and
                # float32 keeps their rounding far below the ridges.
                edges = gray
            self.apply_window(edges)
        if self.method.model_fit:
            self._check_compression(gray)  # (its window is none: gray is the frame's grey levels)
        # |rfft2|^2 (spectral-fit: of the periodic component), unshifted (row 0 is omega_y = 0)
        P = self._power_fn(edges, self._power)
        if self.highpass == "box":
            P *= self._inv_gain
        return Spectrum(P, self.band, new_shape=new_shape)

    def apply_window(self, edges: np.ndarray) -> None:
        """Window the frame in place (the paper's methods); spectral-fit takes it as it is.

        (Its periodic component needs no window, and with none the frame's
        mean stays in the DC bin, which the spectrum sets to 0: float32
        rounds it at about 1e-8 of a ridge bin's power elsewhere.)
        """
        if self.window is not None:
            edges *= self.window

    def power_spectrum(self, edges: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The power spectrum of a filtered, windowed float32 frame of the size in use, into ``out`` if given."""
        if out is None:
            out = np.empty_like(self._power)
        return self._power_fn(edges, out)

    def recheck_compression(self) -> None:
        """Check the next frame's compression (after :meth:`~mmbvel.Estimator.reset`)."""
        self._jpeg_check = 0

    def _prepare(self, shape) -> bool:
        """Buffers, plans and grids for frames of ``shape``; whether the shape is new."""
        if self.shape == shape:
            return False
        self.shape = shape
        if self.method.model_fit:
            # the model-based fit takes the periodic component's spectrum, with no window (every pixel
            # counts: see make_periodic_power); the paper's methods keep their Hann window
            self.window = None
            self.kernel_widths = _rectangle_kernel_widths(tuple(shape))
        else:
            self.window = S.hann_window(shape)
        self._bands = {}
        self.band = None
        self._jpeg_check = 0
        self._use_band(self.rho_max)
        self._gray = np.empty(shape, np.float32)
        if self.method.model_fit:
            self._power_fn = S.make_periodic_power(shape, self.fft_backend)
        else:
            self._power_fn = make_power2(shape, self.fft_backend)
        if self.highpass == "box":
            # undo the edge filter's anisotropic gain (eq. 25 holds for the unfiltered frame)
            self._edges = np.empty(shape, np.float32)
            self._inv_gain = (1.0 / np.maximum(S.edge_filter_gain(shape), 1e-4)).astype(np.float32)
        h, w = shape
        self._power = np.empty((h, w // 2 + 1), np.float32)  # the power spectrum, refilled every frame
        return True

    def _use_band(self, rho_max: float) -> None:
        """The band ending at ``rho_max`` (its grids kept per radius)."""
        if self.band is not None and rho_max == self.band.rho_max:
            return
        if rho_max not in self._bands:
            grids = _band_grids(tuple(self.shape), self.rho_min, rho_max, self.method.model_fit)
            # the windows' remap tables are this front end's own (each frame writes its windows' into them)
            self._bands[rho_max] = Band(rho_max, *grids, {})
        self.band = self._bands[rho_max]

    def _check_compression(self, gray: np.ndarray) -> None:
        """spectral-fit: the band's outer radius for the frame's JPEG compression (see ``FrontEndConfig.jpeg_bands``)."""
        if self._jpeg_check > 0:
            self._jpeg_check -= 1
            return
        self._jpeg_check = self.config.jpeg_check_every - 1
        b = self.blockiness = S.blockiness(gray)
        rho = next((r for level, r in self.config.jpeg_bands if b >= level), self.rho_max)
        self._use_band(min(rho, self.rho_max))


@functools.lru_cache(maxsize=8)
def _rectangle_kernel_widths(shape) -> tuple[float, float]:
    """The periodic component's kernel widths (bins, x then y) for frames of ``shape`` (cached)."""
    return S.kernel_width_bins(np.ones(shape[1])), S.kernel_width_bins(np.ones(shape[0]))


@functools.lru_cache(maxsize=16)
def _band_grids(shape, rho_min: float, rho_max: float, samples: bool):
    """A band's ``(grid, maps, n_med, samples)`` of :class:`Band`, built once a frame size and band and shared.

    The windowed path samples the same directions for the rings' medians as
    whiten_rings, and the constraint windows' directions, in one remap: the
    maps of both. Every array is read-only.
    """
    grid = S.polar_grid(shape, rho_min=rho_min, rho_max=rho_max)
    maps = np.stack([grid.map_x, grid.map_y])
    band = S.band_grid(shape, rho_min=rho_min, rho_max=rho_max) if samples else None
    arrays = [grid.rho, grid.theta, grid.map_x, grid.map_y, maps]
    for tier in band.tiers if band is not None else ():
        arrays += [a for a in tier if isinstance(a, np.ndarray)]
    for a in arrays:
        a.flags.writeable = False
    return grid, maps, maps[:, :, :: S.MEDIAN_STEP].shape[2], band


def blocky_crawl(frame, limit: float) -> str | None:
    """Why a crawl read from ``frame`` is refused, or None: a JPEG block grid at least ``limit`` strong.

    A standstill or a crawl lives on the omega_x axis, where a JPEG's 8 x 8
    block grid puts its own line.
    """
    b = S.blockiness(S.to_gray_float(frame))
    if b < limit:
        return None
    return (f"the frame is JPEG-compressed so heavily (blockiness {b:.1f}) that its 8 x 8 block grid "
            "reads as a standstill: no crawl can be told from it (save frames with less compression)")
