"""The Estimator: state, buffers and precomputed grids around the pure spectral stages.

Methods (paper Table II, plus this project's own):

``regression``
    Local maxima of the power spectrum on each ring, one per half-plane,
    and a first-order line fit through the origin (paper Sec. III-A, Fig. 9).
``constrained``
    The same, keeping only maxima inside the boundary constraints that the
    vehicle's longitudinal dynamics put on alpha and beta given the previous
    frame's estimate (eqs. 26-34).
``weighted``
    Weighted least squares with ``w = w_s * w_p`` (eqs. 35-37): w_p the
    normalised power of each point, w_s a weight that falls linearly to zero
    toward the direction pi/2 + beta where a rounded cam turn spreads its
    energy (Fig. 11d).
``combined``
    Boundary constraints and weights together (the paper's best).
``ridge``
    This project's robust ridge fit: seed directions from the angular
    profile of the whitened spectrum, ridge points only near them, a
    weighted fit of the ridge direction with outlier rejection.
``spectral-fit``
    ``ridge``, then a maximum-likelihood fit of the V-shaped PSF's power
    spectrum (paper eq. 24: texture level times ``|K(omega)|^2`` plus
    background, blurred by the rectangular window's kernel) to every
    spectrum sample near both ridges, by Fisher scoring on Whittle's
    likelihood (:mod:`mmbvel.estimator._model`); sigma from the Fisher
    information. Its spectrum is the frame's periodic component's
    (:func:`~mmbvel.estimator._spectrum.make_periodic_power`): no window, so
    every pixel counts. The default: the most precise here (``mmbvel bench
    accuracy``), and the slowest (about 3 ms a frame; ``ridge`` 1.4 ms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from ..units import mps_per_unit
from . import _spectrum as S
from . import _model as M
from ._fft import DEFAULT_BACKEND, make_power2, make_rfft2
from ._result import EstimateResult, TurnCheck

__all__ = ["METHODS", "DEFAULT_METHOD", "Estimator", "estimate"]

METHODS = ("regression", "constrained", "weighted", "combined", "ridge", "spectral-fit")
DEFAULT_METHOD = "spectral-fit"

_G = 9.8  # m/s^2, as in the paper's eq. 28
_MIN_POINTS = 4
_MIN_BALANCE = 0.15
_SEED_RELATIVE = 0.2  # a seed peak needs this share of the strongest peak's height
# a ridge with too few points may take its direction from the angular profile when its peak there
# is this many times the profile's median (noisy true V's: 1.3-2.0, mostly above 1.45; a plain
# blur's speckle bumps read as a V: 1.2-1.7, mostly below)
_PROFILE_SEED_MIN = 1.45
_ALT_RELATIVE = 0.1  # a V beside a stronger line at theta = 0 needs this share of its height
_ZERO_LINE = math.radians(8.0)  # a V beside a line at theta = 0 is sought beyond this (u > ~0.14 vc)
_AMBIGUOUS = 0.8  # a rival direction at 80 % of a ridge's height (above the median) makes the frame ambiguous
_SEED_MAX_THETA = math.radians(84.0)  # ridges beyond: u > 9.5 vc, outside the measurable range
# spectral-fit: spectrum samples within this distance (cycles/px) of either ridge line enter the fit
_FIT_HALF_WIDTH = 0.036
_FIT_GROUPS = 8  # radial groups, each with its own texture level and background
# half-stroke amplitudes tried first, px of a 256-pixel-wide frame (scaled with the frame's width)
_FIT_H_CANDIDATES = (15.0, 25.0, 40.0, 65.0, 100.0)
_FIT_CLIP = 8.0  # samples above 8 x the model (probability e^-8 for speckle) are spectral lines: clipped
_FIT_MIN_DEVIANCE = 50.0
# the V must beat a plain blur along its path (the stroke shrunk 10-fold), compared on every
# _PLAIN_STEP-th sample with unweighted levels: true V's, noise 2-6, win by 0.03-1 a sample;
# plain blurs read as a V by -0.07-0.7 (the first two of which this removes)
_PLAIN_MIN_EVIDENCE = 0.0
_PLAIN_STEP = 4
_PLAIN_FLAT = 3.0  # ...checked on flat V's (u > 3 vc, ridges beyond 72 deg), where a plain blur along x can fake one
# a crawl's result is refused on frames with a JPEG block grid this strong (1.01-1.04 uncompressed,
# 1.3-4 at quality 90-75, where crawls read right; 2-40 at 60-50, 3-500 at 50-30, where many read
# wrong). It was 3 before the band followed the compression (_JPEG_BANDS), refusing most crawls at 75.
_BLOCKY_MAX = 6.0
# A JPEG's quantisation removes the fine texture, and its 8 x 8 block grid puts lines across the
# spectrum: spectral-fit's band then ends lower. (blockiness at least, band's outer radius in cycles/px):
# quality 90-75 gives 1.3-4 (0.35: 0.60 % at quality 75, 112 of 120 frames valid, against 0.67 % and
# 109 with the full band), 60 and below 2-40 (0.3: 96 valid at quality 60, 1.11 %, against 59 and 2.26 %)
_JPEG_BANDS = ((4.0, 0.3), (1.5, 0.35))
_JPEG_CHECK_EVERY = 30  # on a stream, frames between two checks (its compression does not change)
_FIT_COARSE_STEP = 3  # the H search and the first steps on every third sample
_FIT_COARSE_ITERATIONS = 3
_FIT_TURN_CANDIDATES = (0.05, 0.1, 0.15, 0.2)  # cam turn shares tried with stroke="cam"
_FIT_TURN_FIRST = 0.125  # ...after the phase, which is searched with this share
# stroke phases tried with stroke="cam": a phase phi and 0.5 - phi give the same |K|^2 (the path turned
# by 180 degrees), so these (the canonical phases in [0.25, 0.75]) cover every eighth of the period...
_FIT_PHASE_CANDIDATES = (0.25, 0.375, 0.5, 0.625, 0.75)
_FIT_PHASE_REFINE = 1.0 / 16  # ...and then a sixteenth each side of the best
# The triangle fitted to a cam's frame takes the rounded turns and a split segment for a shorter
# stroke (15-26 px for a 40 px one): every stroke model searches its own H from the triangle's upward
_FIT_STROKE_H_STEPS = (1.0, 1.4, 2.0, 2.8)
_FIT_STROKE_ITERATIONS = 3  # steps from the best of them
_FIT_TURN_H_STEPS = (0.85, 1.0, 1.2)  # the turn shares at the phase found: H near that fit's
_FIT_STROKE_PIECES = 3  # pieces a cam's top turn is cut into while the candidates are compared (then 6)
_FIT_TURN_PIECES = 6  # pieces a cam's top turn is cut into in the model (3 bias u by -0.35 % at a 0.2 turn, 6 by +0.03 %)
_FIT_MIN_SEED = 0.04  # below u = 0.04 vc (a crawl, standstill) the fit starts from there
_FIT_AXIS_BINS = 1.5  # samples within 1.5 bins of either frequency axis stay out of the fit
_CRAWL_SIGMA_U = 0.009
_CRAWL_SIGMA_V = 0.004
_FIT_RIDGE_WIDTHS = 2.0  # stage 2 keeps samples within 2 / (segment length) of each ridge line...
_FIT_MIN_HALF_WIDTH = 0.012  # ...but at least this (3 bins of a 256-wide frame)
_FIT_ITERATIONS = 2  # then Fisher-scoring steps on every sample
# Fisher scoring converges linearly here (each step leaves 0.2-0.5 of the way to the optimum in u),
# so two steps stop short of it, toward their start. A fit without a previous frame (whose start is
# the coarse stage's, on every third sample) takes two more, on strips about the V found (ideal frames
# seen alone: 0.289 -> 0.266 %; 8 steps in all 0.258 %). Streams start from the last frame's fit
_FIT_RECENTRE = True
_FIT_REUSE = 0.1  # the fine fit takes the last frame's samples again when its strips moved less than this (x width)
# a fitted half-stroke below this (px of a 256-wide frame) is one blur direction split by speckle,
# not a modulation (sharp frames and plain motion blurs read as flat V's at 150-200 km/h)
_FIT_MIN_H = 8.0
_FIT_FLAT_V = 2.0  # ...when the V is flatter than U = 2 H (u > 2 vc)
_LINE_BINS = 2.0  # a sharp line's spectrum is masked this many bins each side (scratched lens)
_MAX_LINES = 2
_LINE_OUTER_RHO = 0.3  # ...when, beyond this radius (cycles/px), it is still this many times the
_LINE_MIN_OUTER = 3.0  # background (scratches on the periodic component: 3.7-10; 12-140 under a Tukey window, which
# does not spread a sharp line over its sidelobes; on 42 scratched frames 28 read right, 29 then)
_LINE_MIN_DEVIANCE = 0.3  # the V found beside a masked line needs this deviance a sample (real: 5 % below)
_LINE_TRIGGERS = ("only one blur direction", "ambiguous ridges")
_FIT_WARM = True  # start from the last frame's H on a stream
_FIT_WARM_ITERATIONS = 2  # steps from the last frame's H (a stream), with no H search
_FIT_WARM_H_TOL = 0.15  # ...kept when H moved less than this from there
_FIT_WARM_SETTLED = 1.0  # ...at once when the last step was under 1 sigma; else only when under
_FIT_WARM_MAX_STEP = 3.0  # 3 sigma (a wrong H creeps: 4-6 sigma a step) and neither H / 1.5 nor 1.5 H
_FIT_WARM_H_CHECK = 1.5  # explains the frame better (a new sensor or exposure),
_FIT_WARM_CHECK_STEP = 4  # compared on every 4th sample
# On a stream, a frame may skip the ridge stage (the polar spectrum, the ridges' search, their
# line fits and checks: a quarter of a frame's time) and be fitted from the last frame's V and
# rings' medians, when that frame was a plain fit (not a crawl, no masked line) and the fit
# settles there at once; any doubt sends the frame through the full path, as does every
# _TRACK_FULL_EVERY-th frame (the ridge stage's checks: rivals, lines, crawls)
_TRACK = True
_TRACK_FULL_EVERY = 8
# Fisher steps at most, the last moving the V's shape (U / H, V / H: u and v) by under _TRACK_SETTLED of its
# sigmas. (Session 8 stopped on a step under 1 sigma in U, V and H each, but U and H are strongly correlated:
# such a step could still move u by several of its sigmas, and the fit lagged behind a changing speed: at
# 0.57 g (8 photos x 60 frames) the mean signed error was -0.13 / +0.18 sigma accelerating / braking, now
# -0.05 / +0.12, against +0.07 / +0.06 on the full path. 0.5 sigma and 4 steps make it -0.01 / +0.08, at
# 9 % more time a frame, which the 2 ms target could not spare in slow spells.)
_TRACK_ITERATIONS = 3
_TRACK_SETTLED = 1.0
_TRACK_MIN_DEVIANCE = 0.7  # the deviance a sample must stay above this share of the last full frame's
_TRACK_MIN_U = 0.15  # ...and u above this (x vc): slower, the crawl's checks decide
_TRACK_CAM = True  # stroke="cam" with a turn share tracks too, with the last full frame's phase
# The Fisher information counts every sample as independent, which they are for the periodic
# component's spectrum of a stationary texture; what the model leaves out (the texture's own
# structure within a group, its anisotropy) adds to the error. Calibrated on the ideal scenario
# with seed 99 (the benchmark uses 2017): there the 90 % quantile of |e_u| / sigma_u is 2.03
# unscaled, and 2 sigma at this scale covers 95 %.
_FIT_SIGMA_SCALE = 1.25
# stroke="cam" picks the turn share and phase among a few candidates, whose remaining misfit
# adds to the error: calibrated on the mechanism scenario with seed 99 (with the candidates'
# spread added, the 95 % quantile of |e_u| / sigma_u is 1.96 at this scale, 2 sigma covering
# 95.1 %; with a calibrated turn share 1.73, covering 97.0 %).
_FIT_SIGMA_SCALE_CAM = 1.9
_TURN_CHECK_EVERY = 30  # a stream's frames between two score tests for rounded turns (see TurnCheck)
_TURN_CHECK_MIN = 10  # ...checks before a verdict
_TURN_CHECK_IDEAL = 0.9  # the highest mean z of an ideal stroke's streams (22 streams of 20-30 frames, real photos)
_TURN_CHECK_SD = 1.4  # one check's spread about its stream's mean (ideal strokes: 1.1-1.5)
_TURN_CHECK_FLOOR = 1.2  # ...and never a mean below this (a long stream's standard error shrinks; a road
# texture unlike the bundled photos may sit a little above 0.9)
_RING_CORRELATION = 2.0  # the Hann window correlates neighbouring rings: about 2 rings per independent sample
_MARGIN_PAPER = 6.0
_MARGIN_RIDGE = 4.0
_AXIS_DEG = 87.0  # both ridges closer than this to the omega_y axis: no V
_MAX_U_OVER_VC = 10.0  # beyond, the V is too flat to measure (error grows as u^2/vc, eq. 20); a plain blur can fake it


class _Track(NamedTuple):
    """What a stream's next frames start from (see :meth:`Estimator._tracked_fit`): the last fit's V, and the
    last full frame's rings' medians, band, deviance a sample and quality, its stroke pieces and, for a cam,
    its candidates' spread."""

    U: float
    V: float
    H: float
    med: np.ndarray
    band: float
    devn: float
    quality: float
    pieces: object
    stroke_var: tuple


class Estimator:
    """Estimate (u, v) frame after frame from modulated-motion-blur frames.

    Parameters
    ----------
    vc : float
        Modulation speed of the sensor (> 0). u and v come out in its unit.
    method : str
        One of :data:`METHODS`; ``"spectral-fit"`` by default.
    speed_unit : str
        Unit of vc (``"km/h"``, ``"m/s"``, ``"mph"``). Only the boundary
        constraints use it, to turn the vehicle's acceleration limits into
        speed steps.
    frame_interval : float
        Time between frames in seconds (paper: 1/30 s), for the constraints.
    max_accel, max_decel : float
        Acceleration limits in units of g (paper eq. 28: 0.3 g and 1.3 g).
    max_lateral_accel : float
        Lateral acceleration limit in g, for the constraint on beta.
    rho_min, rho_max : float
        Band of spatial frequencies used, in cycles per pixel. On a
        JPEG-compressed frame ``spectral-fit`` ends its band lower (0.35 at
        quality 90-75, 0.3 below, by the frame's 8 x 8 blockiness), where
        the quantisation has not yet taken the texture; a stream is checked
        every 30 frames.
    fft_backend : str
        ``"opencv"`` (default: ``cv2.dft``'s packed real transform, the
        fastest here), ``"scipy"``, ``"numpy"``, or the optional
        ``"pyfftw"`` / ``"mkl_fft"`` when installed.
    stroke : str or float
        The stroke the model of ``spectral-fit`` assumes: ``"triangle"``
        (default, the image model's instant turns), a number (a cam whose
        turns last that share of the exposure, paper Fig. 11, with the
        stroke locked to the exposure), or ``"cam"`` (a cam whose stroke is
        not locked: the stroke's phase against the exposure is fitted per
        frame, every eighth of the period and then a sixteenth each side of
        the best, and the turn share too, among 0.05 ... 0.2, unless
        ``turn_share`` gives it). The cam's model is exact but slower: about
        3 times the triangle's time a frame for a locked cam, 30 times for
        ``"cam"`` (25 with ``turn_share``: about 60-75 ms here).
    turn_share : float, optional
        With ``stroke="cam"``: the cam's turn share of the exposure, when
        known (measured once: it is the cam's, the same in every frame; see
        :func:`~mmbvel.estimator.calibrate_turn_share`, ``mmbvel
        calibrate-stroke``).
        One frame tells it poorly; known, the mechanism scenario of ``mmbvel
        bench accuracy`` reads u at 0.86 % instead of 1.15 %.
    highpass : str
        What stands for the paper's edge filter: ``"window"`` (default) uses
        no spatial filter, since the window already confines any smooth
        shading to the innermost frequency bins, inside rho_min (the Hann
        window of the paper's methods; for ``spectral-fit`` the periodic
        component, whose smooth twin takes the frame's ramps and the jumps
        at its borders); ``"box"`` subtracts a 9 x 9 local mean
        (:func:`~mmbvel.estimator._spectrum.edge_filter`) and divides its
        gain back out of the spectrum. Both measure the same in ``mmbvel
        bench accuracy``; "window" is cheaper.

    Notes
    -----
    The estimator keeps state from frame to frame (call :meth:`reset`
    between unrelated frames). ``spectral-fit`` on a stream starts from
    the last frame's half-stroke, and fits most frames from the last
    frame's V without the ridge stage (its result then reports
    ``n_points`` (0, 0)); any doubt, and every 8th frame, takes the full
    path with the ridge stage's checks. The constrained methods search
    the ridges within the windows the last estimate and the acceleration
    limits allow.

    Examples
    --------
    >>> from mmbvel import Estimator
    >>> from mmbvel.sim import render_frame, load_texture, SensorConfig
    >>> tex = load_texture("polyhaven_asphalt_02")
    >>> frame = render_frame(tex, SensorConfig(vc=25.0), u=40.0, v=2.0)
    >>> est = Estimator(vc=25.0)
    >>> r = est.estimate(frame)
    >>> round(r.u), round(r.v)
    (40, 2)
    """

    def __init__(
        self,
        vc: float,
        method: str = DEFAULT_METHOD,
        *,
        speed_unit: str = "km/h",
        frame_interval: float = 1.0 / 30.0,
        max_accel: float = 0.3,
        max_decel: float = 1.3,
        max_lateral_accel: float = 1.3,
        rho_min: float = 0.03,
        rho_max: float = 0.45,
        fft_backend: str = DEFAULT_BACKEND,
        highpass: str = "window",
        stroke="triangle",
        turn_share: float | None = None,
    ):
        vc = _check_vc(vc)
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
        mps = mps_per_unit(speed_unit)
        if not frame_interval > 0:
            raise ValueError(f"frame_interval must be positive, got {frame_interval!r}")
        if not 0 < rho_min < rho_max <= 0.5:
            raise ValueError("need 0 < rho_min < rho_max <= 0.5 cycles per pixel")
        self.vc = vc
        self.method = method
        self.speed_unit = speed_unit
        self.frame_interval = frame_interval
        # speed change bounds per frame in the unit of vc (eqs. 28-29)
        k = _G * frame_interval / mps
        self.du_up = max_accel * k
        self.du_down = max_decel * k
        self.dv_max = max_lateral_accel * k
        self.rho_min = rho_min
        self.rho_max = rho_max
        make_rfft2((8, 8), fft_backend)  # fail now, with a clear message, for an unknown backend
        self.fft_backend = fft_backend
        if highpass not in ("window", "box"):
            raise ValueError(f"highpass must be 'window' or 'box', not {highpass!r}")
        self.highpass = highpass
        if isinstance(stroke, str):
            if stroke not in ("triangle", "cam"):
                raise ValueError(f"stroke must be 'triangle', 'cam' or a turn fraction in [0, 0.45), not {stroke!r}")
        else:
            stroke = _turn_fraction(stroke, "stroke", "'triangle', 'cam' or a turn fraction")
        self.stroke = stroke
        if turn_share is not None:
            if stroke != "cam":
                raise ValueError("turn_share is the turn share of a cam whose stroke is not locked to the exposure: "
                                 f"it needs stroke='cam', not {stroke!r} (a number for stroke is a locked cam's turn share)")
            turn_share = _turn_fraction(turn_share, "turn_share", "a number")
        self.turn_share = turn_share
        self._shape = None
        self._gray = None
        self._last_pairs = True
        self._previous: EstimateResult | None = None
        self._prev_sigma_gamma = (math.inf, math.inf)
        self._h_prev: float | None = None  # spectral-fit: the last frame's half-stroke, px
        self._lines: tuple = ()  # directions of sharp lines masked in this frame
        self._peaks = None  # this frame's angular profile, smoothed, and its maxima
        self._stroke_var = None  # stroke="cam": the variance of u/vc, v/vc over the stroke candidates
        self._cam_pick = None  # stroke="cam": this frame's (phase, turn share), when a cam's candidate won
        self._last_sigma_gamma = (math.inf, math.inf)
        self._turn_z: list[float] = []  # the turn checks' statistics (see turn_check)
        self._turn_countdown = _TURN_CHECK_EVERY - 1
        # spectral-fit on a stream: the last fit's (U, V, H), and the last full frame's rings' medians, band,
        # deviance a sample and quality (see _tracked_fit)
        self._track = None
        self._track_left = 0  # frames that may still skip the ridge stage before a full one

    # ---------------------------------------------------------------- state
    def set_modulation_speed(self, vc: float) -> None:
        """Change vc between frames (an adaptive modulation speed, paper eq. 22).

        The previous estimate stays: it is a velocity, in the same unit, and
        the boundary constraints of the next frame are computed from it with
        the new vc.
        """
        vc = _check_vc(vc)
        if self._h_prev is not None:
            self._h_prev *= vc / self.vc  # the stroke's amplitude goes with its speed at a fixed exposure
        self._track = None
        self.vc = vc

    def reset(self) -> None:
        """Forget the previous frame (the constrained methods start afresh, spectral-fit searches for H)."""
        self._previous = None
        self._prev_sigma_gamma = (math.inf, math.inf)
        self._h_prev = None
        self._jpeg_check = 0
        self._track = None

    @property
    def turn_check(self) -> TurnCheck:
        """Whether the frames seen so far look like a stroke with rounded turns (a cam): see :class:`TurnCheck`.

        spectral-fit with the default (triangle) stroke checks every
        ``_TURN_CHECK_EVERY``-th frame it fits (not crawls); the checks
        describe the sensor, so :meth:`reset` keeps them, and a new frame
        size starts them afresh. Each check costs about one frame's fit.
        """
        z = self._turn_z
        n = len(z)
        mean = float(np.mean(z)) if n else math.nan
        rounded = (n >= _TURN_CHECK_MIN and mean > _TURN_CHECK_FLOOR
                   and mean - 2.5 * _TURN_CHECK_SD / math.sqrt(n) > _TURN_CHECK_IDEAL)
        return TurnCheck(mean_z=mean, checks=n, rounded=bool(rounded))

    @property
    def previous(self) -> EstimateResult | None:
        """The last valid estimate, which the constrained methods use."""
        return self._previous

    def _prepare(self, shape) -> None:
        if self._shape == shape:
            return
        self._shape = shape
        self._h_prev = None
        self._track = None
        self._turn_z = []  # a new frame size: a new sensor, perhaps
        self._turn_countdown = _TURN_CHECK_EVERY - 1
        if self.method == "spectral-fit":
            # the model-based fit takes the periodic component's spectrum, with no window (every pixel
            # counts: see make_periodic_power); the paper's methods keep their Hann window
            self._window = None
            self._kernel_widths = (S.kernel_width_bins(np.ones(shape[1])), S.kernel_width_bins(np.ones(shape[0])))
        else:
            self._window = S.hann_window(shape)
        self._bands: dict = {}
        self._rho_band = None
        self._jpeg_check = 0
        self._use_band(self.rho_max)
        self._gray = np.empty(shape, np.float32)
        if self.method == "spectral-fit":
            self._power_fn = S.make_periodic_power(shape, self.fft_backend)
        else:
            self._power_fn = make_power2(shape, self.fft_backend)
        if self.highpass == "box":
            # undo the edge filter's anisotropic gain (eq. 25 holds for the unfiltered frame)
            self._edges = np.empty(shape, np.float32)
            self._inv_gain = (1.0 / np.maximum(S.edge_filter_gain(shape), 1e-4)).astype(np.float32)
        h, w = shape
        self._power = np.empty((h, w // 2 + 1), np.float32)  # the power spectrum, refilled every frame
        if self.method == "spectral-fit":
            self._mark = np.zeros(h * (w // 2 + 1), bool)
            self._sample_cache = None  # the last fine fit's samples (see _fit_samples)
            self._blur4 = M.window_cubature(shape, 4, widths=self._kernel_widths)

    def _use_band(self, rho_max: float) -> None:
        """The polar grid, its maps and spectral-fit's band for the outer radius ``rho_max`` (kept per radius)."""
        if rho_max == self._rho_band:
            return
        if rho_max not in self._bands:
            shape = self._shape
            grid = S.polar_grid(shape, rho_min=self.rho_min, rho_max=rho_max)
            # the windowed path samples the same directions for the rings' medians as whiten_rings,
            # and the constraint windows' directions, in one remap: the maps of both, by window width
            maps = np.stack([grid.map_x, grid.map_y])
            band = S.band_grid(shape, rho_min=self.rho_min, rho_max=rho_max) if self.method == "spectral-fit" else None
            self._bands[rho_max] = (grid, maps, maps[:, :, :: S.MEDIAN_STEP].shape[2], band)
        self._grid, self._maps, self._n_med, self._band = self._bands[rho_max]
        self._theta = self._grid.theta
        self._window_maps: dict = {}
        self._rho_band = rho_max

    def _check_compression(self, gray: np.ndarray) -> None:
        """spectral-fit: the band's outer radius for the frame's JPEG compression (see ``_JPEG_BANDS``)."""
        if self._jpeg_check > 0:
            self._jpeg_check -= 1
            return
        self._jpeg_check = _JPEG_CHECK_EVERY - 1
        b = S.blockiness(gray)
        rho = next((r for level, r in _JPEG_BANDS if b >= level), self.rho_max)
        self._use_band(min(rho, self.rho_max))

    def _apply_window(self, edges: np.ndarray) -> None:
        """Window the frame in place (the paper's methods); spectral-fit takes it as it is.

        (Its periodic component needs no window, and with none the frame's
        mean stays in the DC bin, which the spectrum sets to 0: float32
        rounds it at about 1e-8 of a ridge bin's power elsewhere.)
        """
        if self._window is not None:
            edges *= self._window

    # ------------------------------------------------------------- estimate
    def estimate(self, frame) -> EstimateResult:
        """Estimate the velocity from one frame; updates the state of the constrained methods.

        Parameters
        ----------
        frame : array_like
            Grey (H x W) or colour (H x W x 3, BGR) image, any integer or
            float dtype; 16-bit frames are scaled to 8-bit grey levels.

        Returns
        -------
        EstimateResult
            ``valid`` is False (and u, v None) when the frame holds no
            usable modulated blur; ``error`` then says why.
        """
        if (
            type(frame) is np.ndarray
            and frame.dtype == np.uint8
            and frame.shape == self._shape
            and frame.flags.c_contiguous
            and self.highpass == "window"
        ):
            # an 8-bit grey frame like the last (a stream): the checks on its bytes (the same
            # grey levels, a quarter of the memory), then as below
            reason = S.check_frame(frame, finite=True)
            if reason:
                return EstimateResult.invalid(reason, self.method)
            gray = edges = self._gray
            np.copyto(edges, frame, casting="unsafe")
            self._apply_window(edges)
        else:
            try:
                gray = S.to_gray_float(frame, out=self._gray if self._shape == np.shape(frame)[:2] else None)
            except ValueError as exc:
                return EstimateResult.invalid(str(exc), self.method)
            reason = S.check_frame(gray, finite=np.asarray(frame).dtype.kind in "uib")
            if reason:
                return EstimateResult.invalid(reason, self.method)
            self._prepare(gray.shape)
            if self.highpass == "box":
                edges = S.edge_filter(gray, out=self._edges)
            else:
                # No spatial filter: the window (spectral-fit: the periodic component) confines the
                # mean and any smooth shading to the innermost frequency bins, inside rho_min, and
                # float32 keeps their rounding far below the ridges.
                edges = gray
            self._apply_window(edges)
        if self.method == "spectral-fit":
            self._check_compression(gray)  # (its window is none: gray is the frame's grey levels)
        # |rfft2|^2 (spectral-fit: of the periodic component), unshifted (row 0 is omega_y = 0)
        P = self._power_fn(edges, self._power)
        if self.highpass == "box":
            P *= self._inv_gain
        # spectral-fit on a stream: most frames are fitted from the last frame's V (see _tracked_fit)
        result = self._tracked_fit(P) if self._track is not None else None
        if result is None:
            self._track = None  # the full path, which may start tracking again
            if self.method in ("constrained", "combined") and self._previous is not None:
                # the constraints say where both ridges must be: sample only there (and sparsely
                # for the rings' medians), the full spectrum only if a ridge is lost
                windows = self._constraint_windows(self._previous)
                spec = _WindowedSpectrum(self, P, windows)
                result = self._estimate_from_spectrum(spec, windows=windows)
            else:
                result, med = self._full_spectrum_result(P)
                if self.method == "spectral-fit" and result.valid:
                    result = self._model_fit(result, P, med)
        if result.valid and self._last_pairs and self.method in ("ridge", "spectral-fit"):
            # a standstill or a crawl lives on the omega_x axis, where a JPEG's 8 x 8 block grid puts its
            # own line (half of the 3-12 km/h frames read as a crawl at quality 50 and below)
            b = S.blockiness(S.to_gray_float(frame))
            if b >= _BLOCKY_MAX:
                result = EstimateResult.invalid(
                    f"the frame is JPEG-compressed so heavily (blockiness {b:.1f}) that its 8 x 8 block grid "
                    "reads as a standstill: no crawl can be told from it (save frames with less compression)",
                    self.method)
        if result.valid:
            self._previous = result
            self._prev_sigma_gamma = self._last_sigma_gamma
        return result

    def _estimate_from_spectrum(self, white, windows=None) -> EstimateResult:
        half = math.pi / 2
        method = self.method
        contrast = math.inf  # the paper's methods need no angular profile: their points stand alone
        ridge_like = method in ("ridge", "spectral-fit")
        if ridge_like:
            profile = S.angular_profile(white)
            contrast = _profile_contrast(profile)
            if contrast < 1.3:
                return EstimateResult.invalid(
                    f"no blur ridges in the spectrum (angular contrast {contrast:.2f}): "
                    "no texture, pure noise or no blur",
                    self.method,
                )
            peaks = _profile_peaks(profile, self._theta)
            self._peaks = peaks
        prev = self._previous
        if windows is not None:
            pass  # the caller sampled the spectrum in these constraint windows
        elif method in ("constrained", "combined") and prev is not None:
            windows = self._constraint_windows(prev)
        elif not ridge_like:
            windows = [(-half, 0.0), (0.0, half)]
        else:
            seeds = _seed_directions(peaks, self._theta)
            # A strong straight edge across the driving direction (zebra stripes) puts a line at
            # theta = 0 that can outshine the V: try the best V away from theta = 0 first.
            # (the line's shoulders reach several degrees out: peaks within _ZERO_LINE of it are its own)
            alt = _seed_directions(peaks, self._theta, exclude_zero=_ZERO_LINE)
            if alt is not None and alt != seeds and alt[0][0] + alt[0][1] < alt[1][0] - alt[1][1]:
                gap = math.radians(3.0)  # the windows stay off the line itself
                alt_windows = [(max(alt[0][0] - alt[0][1], -_SEED_MAX_THETA), min(alt[0][0] + alt[0][1], -gap)),
                               (max(alt[1][0] - alt[1][1], gap), min(alt[1][0] + alt[1][1], _SEED_MAX_THETA))]
                first = self._fit_windows(white, alt_windows, ridge_like, prev, contrast, profile_seeds=False)
                if first.valid:
                    return self._unambiguous(first, peaks)
            if seeds is None:
                return EstimateResult.invalid(
                    "only one blur direction found: no modulation in the frame (or |v| >= vc)", self.method
                )
            # painted edges along x put a line on the omega_y axis: the windows stop short of it
            lim = _SEED_MAX_THETA
            windows = [(max(s - w, -lim), min(s + w, lim)) for s, w in seeds]
        result = self._fit_windows(white, windows, ridge_like, prev, contrast)
        return self._unambiguous(result, peaks) if ridge_like else result

    def _full_spectrum_result(self, P: np.ndarray):
        """The ridge stage on the whole (ring-whitened polar) spectrum; spectral-fit's masked-line retry.

        Returns the result and the rings' medians.
        """
        polar = S.polar_spectrum(P, self._grid)
        med = S.ring_medians(polar)
        white = S.whiten_rings(polar, out=polar, med=med)
        self._lines = ()
        result = self._estimate_from_spectrum(white)
        if not result.valid and self.method == "spectral-fit":
            result = self._without_fixed_lines(white, result)
        return result, med

    def _without_fixed_lines(self, white: np.ndarray, failed: EstimateResult) -> EstimateResult:
        """A frame spoiled by a sharp straight line (a scratch on the lens, a wire): the V beside it.

        A line that does not move with the ground is not blurred: its
        spectrum is a narrow line through the origin, far stronger than the
        ridges, and the frame reads as one blur direction or as ambiguous.
        Such a line keeps its power out to the outer rings, where a painted
        line on the road, blurred like the texture, has none left (outside
        the ridges): so the strongest direction is masked (every sample
        within ``_LINE_BINS`` bins of its line) only when it is still
        ``_LINE_MIN_OUTER`` times the background beyond ``_LINE_OUTER_RHO``,
        and the V sought again, up to ``_MAX_LINES`` times; the fit then
        leaves those samples out too. The frame stays invalid unless a
        balanced, unambiguous V is found.
        """
        err = failed.error or ""
        if not any(k in err for k in _LINE_TRIGGERS):
            return failed
        grid = self._grid
        h, w = self._shape
        band = _LINE_BINS / max(h, w)
        rho = grid.rho[:, None]
        half = np.arcsin(np.minimum(band / rho, 1.0))  # the line's half-width in angle, ring by ring
        masked = white.copy()
        lines = []
        for _ in range(_MAX_LINES):
            pk = _profile_peaks(S.angular_profile(masked), self._theta)
            inside = pk.maxima[np.abs(self._theta[pk.maxima]) <= _SEED_MAX_THETA]
            if inside.size == 0:
                break
            t = float(self._theta[inside[np.argmax(pk.sm[inside])]])
            d = np.abs((self._theta[None, :] - t + math.pi / 2) % math.pi - math.pi / 2)
            # a sharp line keeps its power out to the outer rings; a painted line on the ground is
            # blurred with the texture, and there only a ridge is left
            near = d <= half
            on = white[near & (grid.rho > _LINE_OUTER_RHO)[:, None]]
            if not (on.size and _median(on) >= _LINE_MIN_OUTER):
                break
            masked[near] = 1.0  # the whitened background level
            lines.append(t)
            self._lines = tuple(lines)
            r = self._estimate_from_spectrum(masked)
            if r.valid:
                return r
        self._lines = ()
        return failed

    def _profile_ridge(self, lo: float, hi: float, pw: np.ndarray):
        """A ridge's direction from the angular profile where too few ridge points stand out (a noisy frame).

        The strongest local maximum of the smoothed profile within the
        window ``(lo, hi)``, if it is ``_PROFILE_SEED_MIN`` times the median; its slope
        ``gamma = tan(theta)``, a sigma of its half-width, and its height
        (the median of the points there are, if any). None if no peak.
        """
        pk = self._peaks
        th = self._theta
        idx = pk.maxima[(th[pk.maxima] >= lo) & (th[pk.maxima] <= hi) & (pk.sm[pk.maxima] >= pk.base * _PROFILE_SEED_MIN)]
        if idx.size == 0:
            return None
        i = int(idx[np.argmax(pk.sm[idx])])
        g = math.tan(float(th[i]))
        hw = max(_peak_halfwidth(pk.sm, i, pk.base) * pk.dth, math.radians(1.0))
        return g, (1.0 + g * g) * hw, (_median(pw) if pw.size else float(pk.sm[i]))

    def _unambiguous(self, r: EstimateResult, profile) -> EstimateResult:
        """Invalid when another direction on a ridge's side of the profile is nearly as strong as that ridge.

        Painted grids (a manhole cover), zebra stripes or cracks add straight
        spectral lines; when one is within ``_AMBIGUOUS`` of a ridge's height
        the frame cannot tell which is the ridge, and a wrong pick reads u
        off by 5-40 %. A crawl (both ridges in one window) is not checked.
        """
        if not r.valid or self._last_pairs:
            return r
        a = _ambiguity(profile, self._theta, (math.atan(r.gamma1), math.atan(r.gamma2)))
        if a < _AMBIGUOUS:
            return r
        return EstimateResult.invalid(
            f"ambiguous ridges: another direction is {100 * a:.0f}% as strong as a ridge "
            "(painted lines, a grid or a crack in view?)",
            self.method,
        )

    def _fit_windows(self, white, windows, ridge_like, prev, contrast, *, profile_seeds: bool = True) -> EstimateResult:
        """Ridge points in the two windows, a line through each, and the velocity.

        With ``profile_seeds`` (spectral-fit, the seeds' own windows), a window
        with too few ridge points takes its ridge's direction from the angular
        profile (:meth:`_profile_ridge`): the model fit then has to confirm it.
        """
        grid = self._grid
        half = math.pi / 2
        method = self.method
        # the paper's methods take every local maximum that stands out on its own; the seeded
        # ridge windows hold few false alarms, so a lower level keeps more true points
        margin = _MARGIN_RIDGE if ridge_like else _MARGIN_PAPER
        pairs = None
        self._last_pairs = True  # until two separate ridges are fitted, nothing to refine
        if ridge_like and windows[0][1] >= windows[1][0]:
            # the two search windows overlap (crawling): find both ridges ring by ring together
            pairs = S.ridge_point_pairs(white, grid, windows[0][0], windows[1][1], margin=margin)
        gammas, sigmas, counts, peaks, energies = [], [], [], [], []
        failure = None
        if pairs is None and not ridge_like and isinstance(white, _WindowedSpectrum):
            # both constraint windows in one pass (the loop's fits, to rounding); the loop
            # only when a window lost its ridge
            beta_prev = prev.beta if prev is not None else 0.0
            fitted = white.line_fits(margin, beta_prev if method in ("weighted", "combined") else None)
            if fitted is not None:
                gammas, sigmas, counts, peaks, energies = fitted
                windows = ()
        for i, (lo, hi) in enumerate(windows):
            if pairs is not None:
                wx, wy, pw, tp = pairs[i]
            elif isinstance(white, _WindowedSpectrum):
                wx, wy, pw, tp = white.points(i, margin)
            else:
                wx, wy, pw, tp = S.ridge_points(white, grid, lo, hi, margin=margin)
            if wx.size < _MIN_POINTS and method in ("constrained", "combined") and prev is not None:
                # the constraint lost the ridge (e.g. after a bad frame): release it
                lo, hi = (-half, 0.0) if i == 0 else (0.0, half)
                full = white.full() if isinstance(white, _WindowedSpectrum) else white
                wx, wy, pw, tp = S.ridge_points(full, grid, lo, hi, margin=margin)
            if wx.size < _MIN_POINTS:
                seed = None
                if profile_seeds and method == "spectral-fit" and pairs is None and not isinstance(white, _WindowedSpectrum):
                    seed = self._profile_ridge(lo, hi, pw)
                if seed is None:
                    which = "up-stroke" if i == 0 else "return-stroke"
                    failure = f"the {which} ridge was not found ({wx.size} ridge points): no usable modulated blur"
                    break
                # too noisy for ridge points, but the angular profile holds the ridge: its direction
                # seeds the model fit, which then has to explain the spectrum on its own
                g, sg, pk = seed
                gammas.append(g)
                sigmas.append(sg)
                counts.append(int(wx.size))
                peaks.append(pk)
                energies.append(math.nan)
                continue
            if ridge_like:
                g, sg = _robust_direction_fit(wx, wy, pw, tp)
            else:
                weights = None
                if method in ("weighted", "combined"):
                    beta_prev = prev.beta if prev is not None else 0.0
                    weights = _paper_weights(tp, pw, beta_prev)
                g, sg = S.fit_ridge_line(wx, wy, weights)
            gammas.append(g)
            sigmas.append(sg)
            counts.append(int(wx.size))
            peaks.append(_median(pw))
            energies.append(float(np.sum(np.maximum(pw - 1.0, 0.0))))
        if failure is None:
            # Both strokes last T/2 whatever the phase, so both ridges carry about equal
            # energy; one ridge far weaker than the other is a single blur direction.
            # (a ridge seeded from the profile has no points to weigh: the seeds' heights were compared)
            balance = 1.0 if any(math.isnan(e) for e in energies) else min(energies) / max(max(energies), 1e-12)
            if balance < _MIN_BALANCE:
                weak = "up-stroke" if energies[0] < energies[1] else "return-stroke"
                failure = (
                    f"only one blur direction: the {weak} ridge has {100 * balance:.0f}% of the other's energy "
                    "(no modulation, or |v| >= vc)"
                )
        if failure is not None:
            if pairs is not None:
                # one ridge along omega_x that never splits in two: the V is closed, u ~ 0
                return self._standstill_result(windows[1][1], contrast)
            return EstimateResult.invalid(failure, self.method)
        result = self._result(gammas, sigmas, counts, peaks, contrast)
        self._last_pairs = pairs is not None
        if pairs is not None and result.valid:
            # ridges resolved only on the outer rings: speckle can split one ridge in two,
            # so a crawl cannot be told from standstill better than about u itself
            result = replace(result, sigma_u=max(result.sigma_u, 0.5 * result.u))
        return result

    def _fit_samples(self, lines, med: np.ndarray, *, reuse: bool = False):
        """Whitened spectrum samples within ``w`` of any ridge line ``(theta, w)`` of ``lines``.

        Returns the samples divided by their ring's median, their frequencies
        and their radial groups. With ``reuse`` (the fine fit) they come
        sorted by group, and the last such call's samples are taken again
        when each of its lines lies within ``_FIT_REUSE`` of a strip's width
        of these, in direction (at the band's outer radius) and in width:
        only the values are read anew. On a stream the lines move by a
        fraction of that from frame to frame (70 % of the speed benchmark's
        frames reuse them). Which samples are taken does not depend on the
        frame's values, so nothing is biased; the strips sit at most 10 % of
        their width off (25 % cost a point of coverage on the ideal set).
        """
        crawl = min(abs(t) for t, _ in lines) <= math.radians(8.0)
        key = (self._rho_band, self._lines, crawl)
        c = self._sample_cache
        if reuse and c is not None and c[0] == key and self._near_lines(c[1], lines):
            idx, kx, ky, ring, group = c[2]
            p = self._P.ravel()[idx] / med[:, 0][ring]
            return p, kx, ky, group
        h, w = self._shape
        # Straight painted edges along the image axes (lane lines, zebra stripes) put spectral
        # lines on the axes, which no texture model holds: the fit leaves the axes' bins out
        # (the omega_x axis only when no ridge lies along it, as when crawling)
        ax = _FIT_AXIS_BINS / w
        ay = -1.0 if crawl else _FIT_AXIS_BINS / h
        mark = self._mark
        parts = []
        for t, wd in lines:
            i, kx, ky, ring = S.band_samples(self._band, t, wd)
            keep = (kx > ax) & (np.abs(ky) > ay)
            if wd < _FIT_HALF_WIDTH:
                # the tiers' direction windows are wider than the strip near their inner edge
                keep &= _line_distance(kx, ky, t) <= wd
            for tl in self._lines:  # a masked sharp line's samples stay out
                keep &= _line_distance(kx, ky, tl) > _LINE_BINS / max(h, w)
            # the union of the neighbourhoods (they meet near the origin)
            keep &= ~mark[i]
            i = i[keep]
            mark[i] = True
            parts.append((i, kx[keep], ky[keep], ring[keep]))
        idx, kx, ky, ring = (np.concatenate(c) for c in zip(*parts))
        mark[idx] = False
        ring_med = med[:, 0]
        ring = np.minimum(ring, ring_med.size - 1)  # ring >= 0: the band starts at rho_min
        group = ring * _FIT_GROUPS // ring_med.size
        if reuse:
            # kept for the next frames, sorted by group (as the fit needs them) once for all of them
            order = np.argsort(group.astype(np.uint8), kind="stable")
            idx, kx, ky, ring, group = (a[order] for a in (idx, kx, ky, ring, group))
            for a in (idx, kx, ky, ring, group):
                a.flags.writeable = False  # shared with the next frames' fits
            self._sample_cache = (key, tuple(lines), (idx, kx, ky, ring, group))
        p = self._P.ravel()[idx] / ring_med[ring]
        return p, kx, ky, group

    def _near_lines(self, old, new) -> bool:
        """Whether every ridge line of ``new`` lies within ``_FIT_REUSE`` strip widths of ``old``'s, and its width too."""
        if len(old) != len(new):
            return False
        rho = self._rho_band
        for (t0, w0), (t1, w1) in zip(old, new):
            if abs(w1 - w0) > _FIT_REUSE * w1 or abs(t1 - t0) * rho > _FIT_REUSE * w1:
                return False
        return True

    def _fit_stroke(self, p, kx, ky, group, uvh, deviance: float):
        """A cam's stroke model for ``spectral-fit``: its pieces and the (U, V, H) fitted with them.

        A cam's turns fan energy beside each ridge, and a stroke not locked to
        the exposure splits one segment in two. Each stroke model searches its
        own half-stroke H, upward from the triangle's ``uvh``
        (``_FIT_STROKE_H_STEPS``): the triangle fitted to a cam's frame takes
        the rounded turns and the split segment for a shorter stroke, and
        started there the cam's fit stops short of its optimum (on the
        mechanism scenario with each frame's own turn and phase: 1.11 % and a
        bias of -0.54 % without the search, 0.86 % and +0.07 % with it).

        A known turn share with a locked stroke (``stroke`` a number) is taken
        as it is. With ``stroke="cam"`` the phase is fitted per frame: every
        eighth of the period is tried (a phase phi and 0.5 - phi give the
        same spectrum), then a sixteenth each side of the best, and the
        candidate the spectrum likes best (largest deviance) is kept; without
        a known share the triangle's ``deviance`` is the one to beat.
        The turn share is the cam's, the same in every frame: ``turn_share``
        when given (a calibrated cam); else the phase is found with a share of
        ``_FIT_TURN_FIRST`` and then the share among a few at that phase (one
        frame tells the turn share poorly: a calibrated share measures
        better).

        With ``"cam"``, the candidates' slopes also give the uncertainty of
        the choice (``self._stroke_var``: the variance of u / vc and v / vc
        over the candidates, weighted by their likelihood, the deviances
        tempered by the sigma scale for correlated bins), which
        :meth:`_model_fit` adds to the fit's own.
        """
        if self.stroke != "cam":
            pc = self._locked_pieces()
            f = self._fit_stroke_model((p, kx, ky, group), pc, uvh, _FIT_STROKE_H_STEPS)
            return pc, ((f.U, f.V, f.H) if f.deviance > -math.inf and f.H > 0 else uvh)
        best, tried = self._cam_candidates(p, kx, ky, group, uvh, deviance, self.turn_share)
        self._stroke_var = (0.0, 0.0)
        if tried:
            d = np.array([t[0] for t in tried])
            wts = np.exp((d - d.max()) / (2.0 * _FIT_SIGMA_SCALE_CAM**2))
            wts /= wts.sum()
            ru, rv = np.abs([t[1] for t in tried]), np.array([t[2] for t in tried])
            self._stroke_var = (float(wts @ (ru - wts @ ru) ** 2), float(wts @ (rv - wts @ rv) ** 2))
        self._cam_pick = best[1]
        if best[1] is None:
            return None, uvh
        return M.stroke_pieces(*best[1], n_turn=_FIT_TURN_PIECES), best[2]

    def _cam_candidates(self, p, kx, ky, group, uvh, deviance: float, turn):
        """The cam's stroke candidates of :meth:`_fit_stroke`, each fitted from ``uvh`` with its own H search.

        Returns ``best = [deviance, (phase, turn share) or None, (U, V, H)]``
        (None: no candidate beat the triangle's ``deviance``) and ``tried``,
        the ``(deviance, U / H, V / H)`` of every candidate. ``turn`` None:
        the share is picked among ``_FIT_TURN_CANDIDATES`` after the phase,
        and the triangle (``uvh``, ``deviance``) competes and is in ``tried``;
        with a ``turn`` the best candidate is taken.
        """

        # with a known share the frame is the cam's: the triangle is no candidate (it was kept on 40 of
        # 580 mechanism frames, which read 1.4 % fast); without one it stays the one to beat, so that a
        # triangle sensor reads as one (ideal: 0.38 %; 0.51 % when a cam's candidate is forced)
        contender = turn is None
        best = [deviance if contender else -math.inf, None, uvh]
        tried = [(deviance, uvh[0] / uvh[2], uvh[1] / uvh[2])] if contender else []
        done: set = set()

        def consider(phase: float, w: float, start, steps) -> None:
            key = (round(_canonical_phase(phase), 9), round(w, 9))
            if key in done:
                return
            done.add(key)
            f = self._fit_stroke_model((p, kx, ky, group), M.stroke_pieces(phase, w, n_turn=_FIT_STROKE_PIECES),
                                       start, steps)
            d = f.deviance if math.isfinite(f.deviance) and f.H > 0 else -math.inf
            if d > -math.inf:
                tried.append((d, f.U / f.H, f.V / f.H))
            if d > best[0]:
                best[:] = [d, (phase, w), (f.U, f.V, f.H)]

        for phase in _FIT_PHASE_CANDIDATES:
            consider(phase, _FIT_TURN_FIRST if turn is None else turn, uvh, _FIT_STROKE_H_STEPS)
        if best[1] is not None:
            phase, w = best[1]
            for ph in (phase - _FIT_PHASE_REFINE, phase + _FIT_PHASE_REFINE):
                consider(ph, w, uvh, _FIT_STROKE_H_STEPS)
        if turn is None and best[1] is not None:
            # the turn share at the phase found, each from that fit
            phase, start = best[1][0], best[2]
            for w in _FIT_TURN_CANDIDATES:
                consider(phase, w, start, _FIT_TURN_H_STEPS)
        return best, tried

    def _fit_stroke_model(self, samples, pieces, start, steps):
        """One stroke model fitted to ``samples`` from ``start``: H searched at ``start``'s H times ``steps``, then
        ``_FIT_STROKE_ITERATIONS`` Fisher steps."""
        return M.fit_psf_power(*samples, _FIT_GROUPS, start, pieces=pieces, blur=self._blur4, clip=_FIT_CLIP,
                               iterations=_FIT_STROKE_ITERATIONS, covariance=False,
                               h_candidates=[start[2] * k for k in steps])

    def _model_fit(self, r: EstimateResult, P: np.ndarray, med: np.ndarray) -> EstimateResult:
        """spectral-fit: maximum-likelihood fit of the V-PSF's power spectrum near both ridges.

        Stage 1 fits every third sample within ``_FIT_HALF_WIDTH`` of either
        ridge, starting from the ridge fit and a few half-stroke lengths;
        stage 2 refits all samples within a few ridge widths (which the
        segments' lengths from stage 1 give) of each ridge. On a stream the
        previous frame's half-stroke replaces stage 1 when the fit from it
        settles (see ``_FIT_WARM_*``). A fit that fails, strays from its
        seed, or gives a flat V with a tiny half-stroke makes the frame
        invalid (crawls keep the ridge stage's standstill result).
        """
        self._P = P
        vc = self.vc
        if r.u < _FIT_MIN_SEED * vc:
            # standstill or a crawl: the ridges overlap along omega_x; start from a small V
            r0 = r
            v0 = min(max(r.v, -0.5 * vc), 0.5 * vc)
            u0 = _FIT_MIN_SEED * vc
            r = replace(r, u=u0, v=v0, gamma1=-u0 / (vc + v0), gamma2=-u0 / (v0 - vc))
        else:
            r0 = None
        fit = None
        if _FIT_WARM and r0 is None and self._h_prev is not None and self.stroke != "cam":
            # a stream from one sensor: the half-stroke H (px) stays put from frame to frame, so
            # the fit starts from the last frame's H and the ridge stage's slopes (no H search)
            H = self._h_prev
            pieces = self._locked_pieces()
            # (a first step under 1 sigma: the start was at the optimum, and one step suffices)
            fit, (p, kx, ky, group) = self._fine_fit(H * r.u / vc, H * r.v / vc, H, pieces, med, _FIT_WARM_ITERATIONS,
                                                     settle=_FIT_WARM_SETTLED)
            ok = math.isfinite(fit.U) and math.isfinite(fit.V) and abs(fit.H / H - 1.0) < _FIT_WARM_H_TOL
            if ok and fit.last_step_z >= _FIT_WARM_SETTLED:
                # still moving: check that no other H (a new sensor or exposure) explains the frame better
                sl = slice(None, None, _FIT_WARM_CHECK_STEP)
                hs = (H / _FIT_WARM_H_CHECK, H, H * _FIT_WARM_H_CHECK)
                ok = fit.last_step_z < _FIT_WARM_MAX_STEP and M.best_half_stroke(
                    p[sl], kx[sl], ky[sl], group[sl], _FIT_GROUPS, (fit.U / fit.H, fit.V / fit.H), hs,
                    pieces=pieces, clip=_FIT_CLIP) == 1
            if not ok:
                fit = None  # the full search decides
        if fit is None:
            t1, t2 = math.atan(r.gamma1), math.atan(r.gamma2)
            p, kx, ky, group = self._fit_samples([(t1, _FIT_HALF_WIDTH), (t2, _FIT_HALF_WIDTH)], med)
            sl = slice(None, None, _FIT_COARSE_STEP)
            scale = self._shape[1] / 256.0  # the half-strokes tried first scale with the frame's width
            h0 = 40.0 * scale
            coarse = M.fit_psf_power(p[sl], kx[sl], ky[sl], group[sl], _FIT_GROUPS,
                                     (h0 * r.u / vc, h0 * r.v / vc, h0), h_candidates=[h * scale for h in _FIT_H_CANDIDATES],
                                     blur=self._blur4, clip=_FIT_CLIP, iterations=_FIT_COARSE_ITERATIONS,
                                     covariance=False)
            U, V, H = coarse.U, coarse.V, coarse.H
            if not (math.isfinite(U) and math.isfinite(V) and H > 1.0):
                return r0 or EstimateResult.invalid("the V model did not converge", self.method)
            pieces = None
            if self.stroke != "triangle":
                pieces, (U, V, H) = self._fit_stroke(p[sl], kx[sl], ky[sl], group[sl], (U, V, H), coarse.deviance)
            fit, (p, kx, ky, group) = self._fine_fit(U, V, H, pieces, med, _FIT_ITERATIONS)
            if _FIT_RECENTRE and math.isfinite(fit.U) and math.isfinite(fit.V) and fit.H > 1.0:
                # two more steps, on strips about the V found (the first lay about the coarse stage's)
                again, samples = self._fine_fit(fit.U, fit.V, fit.H, pieces, med, _FIT_ITERATIONS)
                if math.isfinite(again.U) and math.isfinite(again.V) and again.H > 1.0:
                    fit, (p, kx, ky, group) = again, samples
        U, V, H = fit.U, fit.V, fit.H
        if not (math.isfinite(U) and math.isfinite(V) and H > 1.0) or fit.deviance < _FIT_MIN_DEVIANCE:
            # the model did not take hold: the ridges are not a V's
            return r0 or EstimateResult.invalid(
                f"the V model explains too little of the spectrum (deviance {fit.deviance:.0f})", self.method)
        if r0 is None:
            reason = self._not_a_modulation((p, kx, ky, group), (U, V, H), pieces)
            if reason:
                return EstimateResult.invalid(reason, self.method)
        u, v = vc * abs(U) / H, vc * V / H
        # the fit must stay near the ridges it was seeded from
        ref = r0 or r
        if abs(u - ref.u) > max(8.0 * ref.sigma_u, 0.1 * ref.u) + 0.02 * vc or \
                abs(v - ref.v) > max(8.0 * ref.sigma_v, 0.2 * vc):
            return ref if r0 is not None else EstimateResult.invalid("the V model and the ridges disagree", self.method)
        stroke_var = (0.0, 0.0)
        if self.stroke == "cam" and self._stroke_var is not None:
            stroke_var, self._stroke_var = self._stroke_var, None
        su, sv = self._fit_sigmas(fit, stroke_var)
        cam_pick, self._cam_pick = self._cam_pick, None
        if r0 is not None or self._last_pairs:
            # Crawling, the ridges overlap: v then shows only in how far apart they lean (which
            # vanishes with u) and in the segments' lengths, which the window's blur muddles.
            # Floors calibrated on the crawl scenario with seed 99 (the benchmark uses 2017).
            su = max(su, _CRAWL_SIGMA_U * vc)
            sv = max(sv, _CRAWL_SIGMA_V * vc * vc / max(u, 0.01 * vc))
        else:
            self._h_prev = H  # the next frame's start (crawls leave it: their H is poorly measured)
            if self.stroke == "triangle" and not self._lines:
                self._check_turn(p, kx, ky, group, (U, V, H))
        devn = fit.deviance / max(fit.n, 1)
        if self._lines and devn < _LINE_MIN_DEVIANCE:
            # the second chance, beside a masked line, must be a clear V
            return EstimateResult.invalid(f"a sharp line (a scratch on the lens?) was masked, and the V beside it "
                                          f"is too weak (deviance {devn:.2f} a sample)", self.method)
        geometry = self._fitted_geometry(U, V, H, u, su)
        # a cam with a calibrated share keeps its pick; without one, the triangle competes on every full frame
        # (tracking the last frame's cam pick read the ideal set at 0.39 % for 0.36 %)
        trackable = self.stroke != "cam" or (_TRACK_CAM and cam_pick is not None and self.turn_share is not None)
        if _TRACK and r0 is None and not self._lines and trackable and u >= _TRACK_MIN_U * vc:
            # a plain fit: the next frames may start from it (see _tracked_fit); a cam's with its phase and turn
            self._track = _Track(U, V, H, med, self._rho_band, devn, r.quality, pieces, stroke_var)
            self._track_left = _TRACK_FULL_EVERY - 1
        return replace(r, u=float(u), v=float(v), sigma_u=float(su), sigma_v=float(min(sv, 2 * vc)), **geometry)

    def _tracked_fit(self, P: np.ndarray) -> EstimateResult | None:
        """spectral-fit on a stream without the ridge stage: the fine fit from the last frame's V, or None.

        The last frame was a plain fit (``self._track``: its (U, V, H), and
        the last full frame's rings' medians, band, deviance a sample and
        quality). The fit starts there, on the same rings' medians (the
        levels of every group are free, so a change of gain or exposure
        between frames does not matter), with no H search, and is taken only
        when it settles (a step under ``_TRACK_SETTLED`` sigma in u and v), H stays within
        ``_FIT_WARM_H_TOL``, the V explains the samples nearly as well as the
        last full frame's (``_TRACK_MIN_DEVIANCE``) and stays clear of a
        crawl, of the omega_y axis and, flat, of a plain blur. Else None, and
        the frame takes the full path, as every ``_TRACK_FULL_EVERY``-th
        frame does.

        A cam with a known turn share (``stroke="cam"``, ``turn_share``)
        tracks with the last full frame's phase and share, and skips the
        candidates' search: about 7 ms a frame instead of 40-90. An unlocked
        stroke's phase drifts from frame to frame, but u depends little on
        it once U, V, H are fitted (the locked model, phase 0, with each
        mechanism frame's true share: 0.94 %, against 0.88 % with the
        phase searched), and every ``_TRACK_FULL_EVERY``-th frame searches
        it again. The candidates' spread stays in sigma.
        """
        tr = self._track
        U0, V0, H0, med, pieces = tr.U, tr.V, tr.H, tr.med, tr.pieces
        prev = self._previous
        if self.method != "spectral-fit" or self._track_left <= 0 or tr.band != self._rho_band \
                or prev is None or not prev.valid:
            return None
        self._track_left -= 1
        self._P = P
        vc = self.vc
        fit, (p, kx, ky, group) = self._fine_fit(U0, V0, H0, pieces, med, _TRACK_ITERATIONS,
                                                 settle=_TRACK_SETTLED, settle_shape=True)
        U, V, H = fit.U, fit.V, fit.H
        if not (math.isfinite(U) and math.isfinite(V) and H > 1.0) or abs(H / H0 - 1.0) >= _FIT_WARM_H_TOL \
                or fit.last_shape_z >= _TRACK_SETTLED:
            return None
        devn = fit.deviance / max(fit.n, 1)
        if fit.deviance < _FIT_MIN_DEVIANCE or devn < _TRACK_MIN_DEVIANCE * tr.devn:
            return None
        u, v = vc * abs(U) / H, vc * V / H
        if u < _TRACK_MIN_U * vc or self._not_a_modulation((p, kx, ky, group), (U, V, H), pieces):
            return None
        su, sv = self._fit_sigmas(fit, tr.stroke_var)
        if not (math.isfinite(su) and math.isfinite(sv)):
            return None
        self._h_prev = H
        if self.stroke == "triangle":
            self._check_turn(p, kx, ky, group, (U, V, H))
        geometry = self._fitted_geometry(U, V, H, u, su)
        self._track = tr._replace(U=U, V=V, H=H)
        # no ridge points this frame; the quality is the last full frame's, less as the V explains less
        return replace(prev, u=float(u), v=float(v), sigma_u=float(su), sigma_v=float(min(sv, 2 * vc)),
                       quality=float(tr.quality * min(1.0, devn / tr.devn)), n_points=(0, 0), **geometry)

    def _locked_pieces(self):
        """The model's stroke pieces for a triangle (None: the closed form) or a locked cam's turn share."""
        return None if self.stroke == "triangle" else M.stroke_pieces(0.0, self.stroke, n_turn=_FIT_TURN_PIECES)

    def _not_a_modulation(self, samples, uvh, pieces) -> str | None:
        """Why a fitted V is no modulation's (a plain blur, a sharp frame), or None: the checks of a plain fit."""
        U, V, H = uvh
        if H < _FIT_MIN_H * self._shape[1] / 256.0 and abs(U) > _FIT_FLAT_V * H:
            # a V this short and flat is one blur direction split by speckle (a plain motion blur, a
            # sharp frame); a short stroke at low speed still makes a clear, steep V
            return (f"the V came out flat with a half-stroke of {H:.1f} px: too short to be the modulation "
                    "(a plain motion blur or a sharp frame?)")
        sl = slice(None, None, _PLAIN_STEP)
        if abs(U) > _PLAIN_FLAT * H and M.plain_blur_evidence(
                *(a[sl] for a in samples), _FIT_GROUPS, uvh, pieces=pieces, clip=_FIT_CLIP, rounds=1) < _PLAIN_MIN_EVIDENCE:
            # the stroke adds nothing a plain blur along the same path would not explain
            return "the V explains the spectrum no better than a plain motion blur: no modulation in the frame"
        if max(math.atan2(abs(U), abs(V + H)), math.atan2(abs(U), abs(V - H))) > _SEED_MAX_THETA:
            # a ridge beyond the directions the seeds may take, next to the omega_y axis (whose bins the fit
            # leaves out): one arm lies along the driving direction, a plain blur split by a speckle bump
            u, v = self.vc * abs(U) / H, self.vc * V / H
            return (f"the V model put a ridge next to the omega_y axis (v = {v:.3g}, u = {u:.3g}): one arm along "
                    "the driving direction, a plain motion blur (no modulation?) or |v| too close to vc")
        return None

    def _fitted_geometry(self, U: float, V: float, H: float, u: float, su: float) -> dict:
        """The fitted V's slopes and angles (:func:`_v_geometry`); keeps their sigmas for the next frame's windows."""
        g1, g2 = -abs(U) / (V + H), -abs(U) / (V - H)
        self._last_sigma_gamma = (su / max(u, 1e-9) * abs(g1), su / max(u, 1e-9) * abs(g2))
        return _v_geometry(g1, g2)

    def _fit_sigmas(self, fit: M.PsfFit, stroke_var=(0.0, 0.0)) -> tuple[float, float]:
        """sigma_u, sigma_v of ``u = vc U / H``, ``v = vc V / H``: the fit's covariance times the stroke model's
        sigma scale, and for ``stroke="cam"`` the spread of u / vc, v / vc over the candidates (``stroke_var``)."""
        vc, U, V, H = self.vc, fit.U, fit.V, fit.H
        scale = _FIT_SIGMA_SCALE_CAM if self.stroke == "cam" else _FIT_SIGMA_SCALE
        Jac = np.array([[vc / H, 0.0, -vc * abs(U) / H**2], [0.0, vc / H, -vc * V / H**2]])
        cov = Jac @ fit.cov @ Jac.T * scale**2
        su, sv = math.sqrt(max(cov[0, 0], 0.0)), math.sqrt(max(cov[1, 1], 0.0))
        if self.stroke == "cam":
            # the turn and phase picked from a few candidates: their spread is part of the error
            su, sv = math.hypot(su, vc * math.sqrt(stroke_var[0])), math.hypot(sv, vc * math.sqrt(stroke_var[1]))
        return su, sv

    def _check_turn(self, p, kx, ky, group, uvh) -> None:
        """Every ``_TURN_CHECK_EVERY``-th fitted frame: the score test for rounded turns on its samples (see turn_check)."""
        if self._turn_countdown > 0:
            self._turn_countdown -= 1
            return
        self._turn_countdown = _TURN_CHECK_EVERY - 1
        z = M.turn_score(p, kx, ky, group, _FIT_GROUPS, uvh, blur=self._blur4, clip=_FIT_CLIP)
        if math.isfinite(z):
            self._turn_z.append(z)

    def _fine_fit(self, U: float, V: float, H: float, pieces, med: np.ndarray, iterations: int, settle=None,
                  settle_shape: bool = False):
        """Stage 2 of :meth:`_model_fit`: all samples within a few ridge widths of each ridge, from (U, V, H).

        Returns the fit and its samples ``(p, kx, ky, group)``.
        """
        # ridge j lies across the segment (U, V +- H): its width goes as 1 / length
        widths = [min(max(_FIT_RIDGE_WIDTHS / math.hypot(U, V + sgn * H), _FIT_MIN_HALF_WIDTH), _FIT_HALF_WIDTH)
                  for sgn in (1.0, -1.0)]
        t1, t2 = math.atan(-abs(U) / (V + H)), math.atan(-abs(U) / (V - H))
        samples = self._fit_samples([(t1, widths[0]), (t2, widths[1])], med, reuse=True)
        fit = M.fit_psf_power(*samples, _FIT_GROUPS, (U, V, H), pieces=pieces, blur=self._blur4,
                              clip=_FIT_CLIP, iterations=iterations, settle=settle, settle_shape=settle_shape)
        return fit, samples

    def _standstill_result(self, merged_halfwidth: float, contrast: float) -> EstimateResult:
        """Standstill: a single ridge on the omega_x axis; u is 0 to within the ridge's width, v unknown."""
        vc = self.vc
        # the two ridges (at +-atan(u / vc)) would have split beyond about this width
        slack = math.radians(4.0)
        sigma_u = vc * math.tan(max(merged_halfwidth - slack, math.radians(0.5)) / 2)
        self._last_sigma_gamma = (sigma_u / vc, sigma_u / vc)
        return EstimateResult(
            u=0.0,
            v=0.0,
            sigma_u=float(sigma_u),
            sigma_v=float(vc),
            m1=math.inf,
            m2=-math.inf,
            alpha=math.pi / 2,
            beta=0.0,
            gamma1=0.0,
            gamma2=0.0,
            quality=float(np.clip((contrast - 1.3) / 2.0, 0.0, 1.0) * 0.5),
            valid=True,
            error=None,
            method=self.method,
            n_points=(0, 0),
        )

    def _constraint_windows(self, prev: EstimateResult):
        """Admissible ridge directions from the previous estimate (paper eqs. 26-34)."""
        vc = self.vc
        u_prev = max(prev.u, 1e-6)
        a_prev, b_prev = prev.alpha, prev.beta
        # eq. 30-31: alpha bounds from the admissible change of u
        a_lo = math.atan(vc / (u_prev + self.du_up))
        a_hi = math.atan(vc / max(u_prev - self.du_down, 1e-6))
        d_aL = abs(a_lo - a_prev)
        d_aU = abs(a_hi - a_prev)
        s_a, s_b = _angle_sigmas(self._prev_sigma_gamma, (prev.gamma1, prev.gamma2))
        widen = s_a + s_b  # eq. 34
        alpha_lo = a_prev - d_aL - widen
        alpha_hi = min(a_prev + d_aU + widen, math.pi / 2)
        # the same for beta with the lateral acceleration limit
        v_prev = prev.v
        d_b = abs(math.atan2(abs(v_prev) + self.dv_max, u_prev) - math.atan2(abs(v_prev), u_prev))
        beta_lo = b_prev - d_b - widen
        beta_hi = b_prev + d_b + widen
        half = math.pi / 2
        # ridge 1: theta1 = beta + alpha - pi/2; ridge 2: theta2 = beta - alpha + pi/2
        w1 = (max(beta_lo + alpha_lo - half, -half), min(beta_hi + alpha_hi - half, 0.0))
        w2 = (max(beta_lo - alpha_hi + half, 0.0), min(beta_hi - alpha_lo + half, half))
        return [w1, w2]

    def _result(self, gammas, sigmas, counts, peaks, contrast) -> EstimateResult:
        g1, g2 = gammas
        s1, s2 = sigmas
        self._last_sigma_gamma = (s1, s2)
        vc = self.vc
        if not (math.isfinite(g1) and math.isfinite(g2)):
            return EstimateResult.invalid("ridge fit failed (degenerate ridge points)", self.method)
        if g1 > 2 * s1 or g2 < -2 * s2:
            return EstimateResult.invalid(
                "both ridges on one side of omega_x: not a V (|v| >= vc, or vc is wrong)", self.method
            )
        # within their noise of the omega_x axis (a crawl): the ridges cannot have crossed it
        g1, g2 = min(g1, 0.0), max(g2, 0.0)
        d = g1 - g2
        if d == 0.0:
            return self._standstill_result(math.radians(4.5), contrast)
        u, v, sigma_u, sigma_v = _velocity_and_sigma(g1, g2, s1, s2, vc)
        # |v| < vc for a V: sigma_v beyond twice that says no more than "unknown"
        sigma_v = min(sigma_v, 2 * vc) if math.isfinite(sigma_v) else 2 * vc
        near_axis = math.radians(_AXIS_DEG)
        if abs(math.atan(g1)) > near_axis and abs(math.atan(g2)) > near_axis:
            return EstimateResult.invalid(
                "only one blur direction: both ridges lie along the omega_y axis (no modulation, or u >> vc)",
                self.method,
            )
        if not math.isfinite(u) or u > _MAX_U_OVER_VC * vc:
            return EstimateResult.invalid(
                "ridges nearly parallel to the omega_y axis: speed beyond the measurable range (u >> vc) "
                "or no modulation",
                self.method,
            )
        quality = (_clip01((min(peaks) - 3.0) / 30.0) * _clip01((contrast - 1.3) / 2.0)
                   * min(1.0, max(min(counts), _MIN_POINTS) / 20.0))
        return EstimateResult(
            u=float(u),
            v=float(v),
            sigma_u=float(sigma_u),
            sigma_v=float(sigma_v),
            **_v_geometry(g1, g2),
            quality=quality,
            valid=True,
            error=None,
            method=self.method,
            n_points=(counts[0], counts[1]),
        )


class _WindowedSpectrum:
    """The whitened polar spectrum sampled only inside the constraint windows (paper eqs. 30-34).

    One remap samples every MEDIAN_STEP-th direction (for the rings'
    medians) and both windows' directions; both windows' ridge points come
    from one pass over all rings (:func:`~mmbvel.estimator._spectrum.ridge_points_windows`),
    the same points as :func:`~mmbvel.estimator._spectrum.ridge_points` on
    the full whitened spectrum. The full polar spectrum is computed only
    when asked for (a lost ridge).
    """

    def __init__(self, est: "Estimator", P: np.ndarray, windows):
        import cv2

        self._est = est
        self._P = P
        self._windows = windows
        slices, n = S.window_columns(est._grid, windows)
        self._slices = slices
        n_med = est._n_med
        m = len(windows)
        maps = est._window_maps.get((m, n))
        if maps is None:
            # the medians' directions stay; each frame writes its windows' after them
            maps = np.empty((2, est._grid.rho.size, n_med + m * n), np.float32)
            maps[:, :, :n_med] = est._maps[:, :, :: S.MEDIAN_STEP]
            if len(est._window_maps) >= 16:  # widths wander after a lost ridge: keep memory flat
                est._window_maps.clear()
            est._window_maps[(m, n)] = maps
        for j, (a, b) in enumerate(slices):
            c = n_med + j * n
            maps[:, :, c : c + b - a] = est._maps[:, :, a:b]
            if b - a < n:
                maps[:, :, c + b - a : c + n] = est._maps[:, :, b - 1 : b]
        samples = cv2.remap(P, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        self.med = S.ring_medians(samples[:, :n_med], step=1)
        white = np.divide(samples[:, n_med:], self.med)
        self._white = white.reshape(white.shape[0], len(windows), n)
        self._points = None
        self._margin = None
        self._full = None

    def points(self, i: int, margin: float):
        """``(wx, wy, power, theta)`` of window i, as :func:`~mmbvel.estimator._spectrum.ridge_points` gives them."""
        if self._points is None or margin != self._margin:
            *arrays, counts = S.ridge_points_windows(self._white, self._est._grid, self._windows, margin=margin,
                                                     slices=self._slices)
            self._points, a = [], 0
            for c in counts:
                self._points.append(tuple(x[a : a + c] for x in arrays))
                a += c
            self._margin = margin
        return self._points[i]

    def line_fits(self, margin: float, beta_prev: float | None):
        """The paper's line fits in all windows at once, or None if a window has too few points.

        Returns ``(gammas, sigmas, counts, peaks, energies)``, lists with an
        entry per window: what :meth:`Estimator._fit_windows` gathers window
        by window from :func:`~mmbvel.estimator._spectrum.fit_ridge_line`
        (weighted by :func:`_paper_weights` when ``beta_prev`` is given), to
        rounding: the sums run over every ring with zero weight where no
        point was kept.
        """
        wx, wy, pw, tp, keep = S.ridge_lanes(self._white, self._est._grid, self._windows, margin=margin,
                                               slices=self._slices)
        n = np.add.reduce(keep, axis=1, dtype=float)
        counts = [int(c) for c in n.tolist()]
        if min(counts) < _MIN_POINTS:
            return None
        if beta_prev is None:
            w = keep.astype(float)
        else:
            # _paper_weights, each window's power normalised by its own strongest point
            w_p = pw / np.maximum.reduce(np.where(keep, pw, np.float32(0.0)), axis=1, keepdims=True)
            d = np.mod(tp - (math.pi / 2 + beta_prev) + math.pi / 2, math.pi) - math.pi / 2
            w = np.maximum(np.abs(d) / (math.pi / 2) * w_p, 1e-9)
            w *= keep
            w *= (n / np.add.reduce(w, axis=1))[:, None]  # mean 1 over each window's points
        # fit_ridge_line in every window (eq. 37 and the sandwich variance)
        wx_ = w * wx
        sxx = np.add.reduce(wx_ * wx, axis=1)
        gamma = np.add.reduce(wx_ * wy, axis=1) / sxx
        r = wy - gamma[:, None] * wx
        n_eff = n * n / np.add.reduce(w * w, axis=1)
        s2 = np.add.reduce(w * r * r, axis=1) / np.maximum(n * (1.0 - 1.0 / n_eff), 1e-12)
        var = s2 * np.add.reduce(wx_ * wx_, axis=1) / (sxx * sxx)
        gammas = gamma.tolist()
        if not all(x > 0 for x in sxx.tolist()) or not all(map(math.isfinite, gammas)):
            return None
        # the median power of each window's points (as _median) and its energy above the background
        srt = np.sort(np.where(keep, pw, np.float32(np.inf)), axis=1)
        peaks = []
        for j, c in enumerate(counts):
            h = c // 2
            peaks.append(float(srt[j, h]) if c % 2 else 0.5 * float(srt[j, h - 1] + srt[j, h]))
        energies = np.add.reduce(np.maximum(pw - 1.0, 0.0) * keep, axis=1, dtype=float).tolist()
        return gammas, np.sqrt(np.maximum(var, 0.0)).tolist(), counts, peaks, energies

    def full(self) -> np.ndarray:
        if self._full is None:
            polar = S.polar_spectrum(self._P, self._est._grid)
            self._full = S.whiten_rings(polar, out=polar, med=self.med)
        return self._full


def estimate(frame, vc: float, method: str = DEFAULT_METHOD, **options) -> EstimateResult:
    """Estimate the velocity from one frame, with no memory of earlier frames.

    Parameters
    ----------
    frame : array_like
        Grey or colour (BGR) frame.
    vc : float
        Modulation speed; u and v come out in its unit.
    method : str
        One of :data:`METHODS`.
    **options
        Further keyword arguments of :class:`Estimator`.

    Returns
    -------
    EstimateResult

    Examples
    --------
    >>> import mmbvel
    >>> from mmbvel.sim import render_frame, load_texture
    >>> frame = render_frame(load_texture("polyhaven_asphalt_04"), u=30.0, v=-2.0)
    >>> r = mmbvel.estimate(frame, vc=25.0)
    >>> r.valid, round(r.u)
    (True, 30)
    """
    return Estimator(vc, method, **options).estimate(frame)


# ------------------------------------------------------------------ helpers
def _turn_fraction(x, name: str, kinds: str) -> float:
    """A cam's turn share of the exposure as a float in [0, 0.45), or a ValueError naming the argument."""
    try:
        w = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {kinds} in [0, 0.45), not {x!r}") from None
    if not 0.0 <= w < 0.45:
        raise ValueError(f"{name} (a cam's turn fraction) must be in [0, 0.45), got {x!r}")
    return w


def _canonical_phase(phase: float) -> float:
    """The stroke phase in [0.25, 0.75]: a phase phi and 0.5 - phi give the same |K|^2 (the path turned 180 deg)."""
    ph = phase % 1.0
    if ph < 0.25:
        return 0.5 - ph
    if ph > 0.75:
        return 1.5 - ph
    return ph


def _check_vc(vc) -> float:
    try:
        vc = float(vc)
    except (TypeError, ValueError):
        raise ValueError(f"vc must be a number, got {vc!r}") from None
    if not (vc > 0 and math.isfinite(vc)):
        raise ValueError(f"vc must be a positive finite number, got {vc!r}")
    return vc


def _profile_contrast(profile: np.ndarray) -> float:
    """Peak of the angular profile over its median: 1 for a spectrum with no ridges."""
    med = _median(profile)
    return float(profile.max()) / med if med > 0 else 0.0


def _smooth_circular(x: np.ndarray, sigma_bins: float) -> np.ndarray:
    n = x.size
    r = int(math.ceil(3 * sigma_bins))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma_bins) ** 2)
    k /= k.sum()
    xp = np.concatenate([x[-r:], x, x[:r]])
    return np.convolve(xp, k, mode="valid")[:n]


def _line_distance(kx, ky, theta: float):
    """Distance (cycles/px) of frequencies from the line through the origin in direction ``theta``."""
    return np.abs(ky * math.cos(theta) - kx * math.sin(theta))


@dataclass(frozen=True)
class _Peaks:
    """An angular profile smoothed by 0.5 degrees, its median and its local maxima (shared by the seeds and checks)."""

    sm: np.ndarray
    base: float
    maxima: np.ndarray  # indices of the local maxima of sm
    dth: float


def _profile_peaks(profile, theta: np.ndarray) -> _Peaks:
    if isinstance(profile, _Peaks):
        return profile
    dth = float(theta[1] - theta[0])
    sm = _smooth_circular(profile, max(1.0, math.radians(0.5) / dth))
    base = _median(sm)
    # local maxima of the circular profile: above the left neighbour, not below the right one
    left = np.concatenate([sm[-1:], sm[:-1]])
    right = np.concatenate([sm[1:], sm[:1]])
    is_max = (sm > left) & (sm >= right)
    return _Peaks(sm=sm, base=base, maxima=np.nonzero(is_max)[0], dth=dth)


def _seed_directions(profile, theta: np.ndarray, *, exclude_zero: float = 0.0):
    """The two ridge directions (and search half-widths) from the angular profile.

    The up-stroke ridge lies at theta < 0, the return stroke's at theta > 0.
    Returns None when the profile has a single peak away from theta = 0 (a
    single blur direction: no modulation). ``exclude_zero`` ignores peaks
    within that angle of theta = 0 (and then never returns the merged pair
    of a crawl).
    """
    pk = _profile_peaks(profile, theta)
    sm, base, dth = pk.sm, pk.base, pk.dth
    # local maxima with prominence
    idx = pk.maxima[sm[pk.maxima] > base * 1.15]
    if idx.size == 0:
        return None
    # Painted edges along the driving direction put a line on the omega_y axis (theta = +-90 deg),
    # where no measurable V has its ridges (u > 9.5 vc): seeds come only from inside that.
    idx = idx[np.abs(theta[idx]) <= _SEED_MAX_THETA]
    if idx.size == 0:
        return None
    if exclude_zero > 0:
        # the V beside a line at theta = 0 must still stand out against that line (zebra stripes),
        # unlike speckle bumps beside the merged ridge of a crawl
        top_all = float(sm[idx].max())
        idx = idx[(np.abs(theta[idx]) >= exclude_zero) & (sm[idx] - base >= _ALT_RELATIVE * (top_all - base))]
        if idx.size == 0:
            return None
    # both strokes carry equal energy: a bump far below the strongest peak is not the other ridge
    top = float(sm[idx].max())
    idx = idx[sm[idx] - base >= _SEED_RELATIVE * (top - base)]
    neg = [i for i in idx if theta[i] < 0]
    pos = [i for i in idx if theta[i] >= 0]
    if (not neg or not pos) and exclude_zero > 0:
        return None
    if not neg or not pos:
        # one peak only: a merged pair at standstill/crawl straddles theta = 0
        i = int(idx[np.argmax(sm[idx])])
        if abs(theta[i]) > math.radians(6.0):
            return None
        w = _peak_halfwidth(sm, i, base) * dth + math.radians(4.0)
        return [(-0.5 * w, 0.5 * w), (0.5 * w, 0.5 * w)]
    i1 = max(neg, key=lambda i: sm[i])
    i2 = max(pos, key=lambda i: sm[i])
    # reject a single ridge seen across the +-90 degree wrap as two
    sep = abs(theta[i2] - theta[i1])
    if min(sep, math.pi - sep) < math.radians(1.0):
        return None
    out = []
    for i in (i1, i2):
        hw = _peak_halfwidth(sm, i, base) * dth
        out.append((float(theta[i]), float(min(max(1.5 * hw, math.radians(2.0)), math.radians(20.0)))))
    return out


def _ambiguity(profile: np.ndarray, theta: np.ndarray, ridges) -> float:
    """Height of the strongest rival direction on a ridge's side of the profile, over that ridge's (worst ridge).

    Rivals are local maxima of the smoothed profile more than 3 degrees from
    the ridge, within +-84 degrees and at least 3 degrees from theta = 0 (a
    line there is zebra stripes, which the seeds handle); heights above the
    profile's median.
    """
    pk = _profile_peaks(profile, theta)
    sm, base, idx = pk.sm, pk.base, pk.maxima
    t_all = theta[idx]
    idx = idx[(np.abs(t_all) <= _SEED_MAX_THETA) & (np.abs(t_all) > math.radians(3.0))]
    worst = 0.0
    for t in ridges:
        j = int(np.argmin(np.abs(theta - t)))
        h = float(sm[max(j - 2, 0):j + 3].max()) - base
        rivals = idx[(np.sign(theta[idx]) == np.sign(t)) & (np.abs(theta[idx] - t) > math.radians(3.0))]
        if rivals.size and h > 0:
            worst = max(worst, (float(sm[rivals].max()) - base) / h)
    return worst


def _peak_halfwidth(sm: np.ndarray, i: int, base: float) -> float:
    """Half-width (bins) of a circular profile's peak at its half height above base."""
    n = sm.size
    level = base + 0.5 * (sm[i] - base)
    lo = 0
    while lo < n // 4 and sm[(i - lo - 1) % n] > level:
        lo += 1
    hi = 0
    while hi < n // 4 and sm[(i + hi + 1) % n] > level:
        hi += 1
    return 0.5 * (lo + hi) + 0.5


def _robust_direction_fit(wx, wy, power, theta):
    """Weighted mean direction of ridge points with iterative 3-sigma rejection.

    Each point's direction error shrinks with radius (the ridge's angular
    width goes as 1/rho) and with power; weights ``rho^2 * min(power, 100)``.
    Returns ``(gamma, sigma_gamma)`` with ``gamma = tan(theta)``.
    """
    rho2 = wx * wx + wy * wy
    w = rho2 * np.minimum(power, 100.0)
    t_hat = float(np.dot(theta, w) / w.sum())
    tk, wk = theta, w
    for _ in range(3):
        r = theta - t_hat
        s = 1.4826 * _median(np.abs(r - _median(r))) + 1e-6
        keep = np.abs(r) < 3.0 * s
        if np.count_nonzero(keep) < _MIN_POINTS:
            break
        tk, wk = theta[keep], w[keep]
        t_new = float(np.dot(tk, wk) / wk.sum())
        if t_new == t_hat:
            break
        t_hat = t_new
    r = tk - t_hat
    n = tk.size
    sw = float(wk.sum())
    # residual spread of the weighted mean, with neighbouring rings counted as one sample
    var = float(np.dot(wk * wk, r * r)) / (sw * sw) * n / max(n - 1, 1) * _RING_CORRELATION
    sigma_t = math.sqrt(var)
    c2 = math.cos(t_hat) ** 2
    return math.tan(t_hat), sigma_t / max(c2, 1e-12)


def _velocity_and_sigma(g1: float, g2: float, s1: float, s2: float, vc: float):
    """u, v and their sigmas from the ridge slopes and their standard errors.

    Eqs. 7-8 with ``m = -1/gamma`` and the covariance propagation of eqs.
    13-18 done in one step through d(u, v)/d(gamma1, gamma2); scalar math
    of :func:`mmbvel.physics.velocity_from_ridge_slopes` and
    :func:`mmbvel.physics.jacobian_velocity_wrt_ridge_slopes` (a test
    checks they agree).
    """
    d = g1 - g2
    u = 2.0 * vc * g1 * g2 / d
    v = -vc * (g1 + g2) / d
    d2 = d * d
    du1, du2 = -2.0 * vc * g2 * g2 / d2, 2.0 * vc * g1 * g1 / d2
    dv1, dv2 = 2.0 * vc * g2 / d2, -2.0 * vc * g1 / d2
    return u, v, math.hypot(du1 * s1, du2 * s2), math.hypot(dv1 * s1, dv2 * s2)


def _v_geometry(g1: float, g2: float) -> dict:
    """The V's slopes and angles from the ridge slopes: m = -1/gamma (eq. 6), alpha, beta (eqs. 9-10)."""
    m1 = -1.0 / g1 if g1 != 0 else math.inf
    m2 = -1.0 / g2 if g2 != 0 else -math.inf
    a1, a2 = math.atan(m1), math.atan(m2)
    return dict(m1=float(m1), m2=float(m2), alpha=0.5 * (a1 - a2), beta=0.5 * (a1 + a2),
                gamma1=float(g1), gamma2=float(g2))


def _clip01(x: float) -> float:
    return 0.0 if x < 0.0 else 1.0 if x > 1.0 else float(x)


def _median(x: np.ndarray) -> float:
    """Median of a small 1-D array (np.partition; np.median's overhead dominates here)."""
    n = x.size
    h = n // 2
    if n % 2:
        return float(np.partition(x, h)[h])
    p = np.partition(x, (h - 1, h))
    return 0.5 * float(p[h - 1] + p[h])


def _paper_weights(theta: np.ndarray, power: np.ndarray, beta_prev: float) -> np.ndarray:
    """w = w_s * w_p (paper eq. 35, Fig. 11d)."""
    w_p = power / power.max()
    # angular distance (mod pi) from the direction pi/2 + beta that a rounded turn fills
    d = np.mod(theta - (math.pi / 2 + beta_prev) + math.pi / 2, math.pi) - math.pi / 2
    w_s = np.abs(d) / (math.pi / 2)
    return np.maximum(w_s * w_p, 1e-9)


def _angle_sigmas(sigma_gamma, gammas):
    """sigma_alpha and sigma_beta from the ridge slopes' standard errors (alpha, beta are half-sums of the ridge angles)."""
    (s1, s2), (g1, g2) = sigma_gamma, gammas
    st1 = s1 / (1 + g1 * g1)  # d atan(gamma) = d gamma / (1 + gamma^2)
    st2 = s2 / (1 + g2 * g2)
    s = 0.5 * math.hypot(st1, st2)
    s = min(s, 0.2) if math.isfinite(s) else 0.2
    return s, s
