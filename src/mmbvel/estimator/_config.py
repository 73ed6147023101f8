"""The estimator's tunables, grouped by stage, as frozen dataclasses with documented defaults.

An :class:`~mmbvel.Estimator` takes one :class:`EstimatorConfig`
(``Estimator(vc, config=EstimatorConfig(fit=FitConfig(iterations=3)))``);
without one it takes the default in force, which :func:`config_context`
changes for the code run inside it (for code that builds its own
Estimators, such as the command line). How each default was measured is in
``docs/design/estimator-constants.md``.

Examples
--------
>>> from dataclasses import replace
>>> from mmbvel.estimator import EstimatorConfig, TurnCheckConfig
>>> cfg = EstimatorConfig(turn_check=TurnCheckConfig(every=1))
>>> cfg.turn_check.every, cfg.fit.groups
(1, 8)
>>> replace(cfg, fit=replace(cfg.fit, recentre=False)).fit.recentre
False
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field

__all__ = [
    "FrontEndConfig",
    "RidgeConfig",
    "FitConfig",
    "CamConfig",
    "StreamConfig",
    "TurnCheckConfig",
    "LearnConfig",
    "PhaseConfig",
    "EstimatorConfig",
    "config_context",
    "default_config",
]


def _positive_int(cls_name: str, **values) -> None:
    for name, x in values.items():
        if not (isinstance(x, int) and x >= 1):
            raise ValueError(f"{cls_name}.{name} must be an integer >= 1, got {x!r}")


@dataclass(frozen=True)
class FrontEndConfig:
    """Frame to power spectrum: the band a JPEG-compressed frame keeps.

    Attributes
    ----------
    jpeg_bands : tuple of (float, float)
        ``(blockiness at least, the band's outer radius in cycles/px)``,
        strongest first: ``spectral-fit``'s band ends at the first radius
        whose blockiness the frame reaches
        (:func:`~mmbvel.estimator._spectrum.blockiness`), since a JPEG's
        quantisation removes the fine texture and its 8 x 8 block grid
        puts lines across the spectrum. Default ``((4.0, 0.3), (1.5,
        0.35))``: 0.35 from about quality 90, 0.3 from about 60; ``()``
        keeps the full band.
    jpeg_check_every : int
        On a stream, frames between two compression checks (a stream's
        compression does not change). Default 30.
    max_crawl_blockiness : float
        A crawl or standstill read by ``ridge`` or ``spectral-fit`` is
        refused on a frame this blocky: it lives on the omega_x axis, where
        the block grid puts a line of its own; and ``spectral-fit`` does
        not decide between rival directions there (the grid makes rivals
        of its own, ``RidgeConfig.rival_fits``). Default 6.0.
    """

    jpeg_bands: tuple[tuple[float, float], ...] = ((4.0, 0.3), (1.5, 0.35))
    jpeg_check_every: int = 30
    max_crawl_blockiness: float = 6.0

    def __post_init__(self):
        _positive_int("FrontEndConfig", jpeg_check_every=self.jpeg_check_every)


@dataclass(frozen=True)
class RidgeConfig:
    """The ridge stage: ridge points, the two ridge lines and the checks on them.

    Attributes
    ----------
    min_points : int
        Ridge points a ridge line needs. Default 4.
    min_balance : float
        The weaker ridge's share of the stronger one's energy below which
        the frame holds one blur direction (both strokes last half the
        exposure, so both ridges carry about equal energy). Default 0.15.
    margin_paper, margin_ridge : float
        The noise margin of a ridge point (see
        :func:`~mmbvel.estimator._spectrum.ridge_points`) for the paper's
        methods, whose every point stands alone (default 6.0), and in the
        seeded windows of ``ridge`` and ``spectral-fit``, which hold few
        false alarms (default 4.0).
    ring_correlation : float
        Neighbouring rings per independent sample in the robust direction
        fit's variance (the Hann window correlates them). Default 2.0.
    seed_relative : float
        A seed peak of the angular profile needs this share of the
        strongest peak's height above the median. Default 0.2.
    profile_seed_min : float
        A ridge with too few points takes its direction from the angular
        profile (``spectral-fit`` only) when its peak there is this many
        times the profile's median. Default 1.45.
    alt_relative : float
        A V beside a stronger line at theta = 0 (zebra stripes) needs this
        share of that line's height. Default 0.1.
    zero_line_deg : float
        A V beside a line at theta = 0 is sought beyond this angle
        (degrees; the line's shoulders reach several degrees out). Default
        8.0 (u above about 0.14 vc).
    ambiguous : float
        A rival direction this high (a share of a ridge's height above the
        median) on the ridge's side of the profile makes the frame
        ambiguous. Default 0.8.
    rival_fits : bool
        ``spectral-fit`` fits an ambiguous frame from its ridges and from
        each rival in place of its ridge, and keeps the V that explains the
        spectrum clearly best (``FitConfig.rival_margin``); False refuses
        every ambiguous frame. Default True.
    contested : float
        With ``rival_fits``, a rival this high (below ``ambiguous``) makes
        the frame contested: its ridges' V stands unless a rival's explains
        the spectrum clearly better. Default 0.65.
    seed_max_theta_deg : float
        Seeds and ridges lie within this angle of the omega_x axis
        (degrees): beyond, u exceeds 9.5 vc, and painted edges along x put
        a line on the omega_y axis. Default 84.0.
    axis_deg : float
        Both ridges closer than this to the omega_y axis (degrees): no V.
        Default 87.0.
    max_u_over_vc : float
        u beyond this many vc is out of the measurable range (the error
        grows as u^2 / vc, eq. 20, and a plain blur can fake so flat a
        V). Default 10.0.
    line_bins : float
        A sharp line (a scratched lens) is masked this many frequency bins
        each side. Default 2.0.
    max_lines : int
        Sharp lines masked at most. Default 2.
    line_outer_rho, line_min_outer : float
        A direction is masked as a sharp line only when, beyond
        ``line_outer_rho`` cycles/px (default 0.3), it is still
        ``line_min_outer`` times the background (default 3.0): a painted
        line on the road is blurred with the texture and has faded there.
    """

    min_points: int = 4
    min_balance: float = 0.15
    margin_paper: float = 6.0
    margin_ridge: float = 4.0
    ring_correlation: float = 2.0
    seed_relative: float = 0.2
    profile_seed_min: float = 1.45
    alt_relative: float = 0.1
    zero_line_deg: float = 8.0
    ambiguous: float = 0.8
    rival_fits: bool = True
    contested: float = 0.65
    seed_max_theta_deg: float = 84.0
    axis_deg: float = 87.0
    max_u_over_vc: float = 10.0
    line_bins: float = 2.0
    max_lines: int = 2
    line_outer_rho: float = 0.3
    line_min_outer: float = 3.0

    def __post_init__(self):
        _positive_int("RidgeConfig", min_points=self.min_points)

    @property
    def zero_line(self) -> float:
        """``zero_line_deg`` in radians."""
        return math.radians(self.zero_line_deg)

    @property
    def seed_max_theta(self) -> float:
        """``seed_max_theta_deg`` in radians."""
        return math.radians(self.seed_max_theta_deg)


@dataclass(frozen=True)
class FitConfig:
    """``spectral-fit``'s model fit: which samples, how many Fisher steps, the checks and the sigmas.

    Attributes
    ----------
    half_width : float
        The coarse stage takes the samples within this distance (cycles/px)
        of either ridge line. Default 0.036.
    groups : int
        Radial groups, each with its own texture level and background.
        Default 8.
    h_candidates : tuple of float
        Half-stroke amplitudes tried first, in px of a 256-pixel-wide frame
        (scaled with the frame's width). Default (15, 25, 40, 65, 100).
    clip : float
        Samples above this many times the model are clipped there (spectral
        lines: speckle exceeds 8 times its mean with probability e^-8).
        Default 8.0.
    min_deviance : float
        The deviance a fit needs to be a V. Default 50.0.
    plain_min_evidence : float
        A flat V must beat a plain blur along its path (the stroke shrunk
        10-fold) by this deviance (:func:`~mmbvel.estimator._model.plain_blur_evidence`).
        Default 0.0.
    plain_step : int
        That comparison takes every ``plain_step``-th sample. Default 4.
    plain_flat : float
        ...and is made on V's flatter than ``|U| = plain_flat H``
        (u > 3 vc, ridges beyond 72 degrees), where a plain blur along x
        can fake one. Default 3.0.
    coarse_step : int
        The half-stroke search and the first Fisher steps take every
        ``coarse_step``-th sample. Default 3.
    coarse_iterations : int
        Fisher steps of that coarse stage. Default 3.
    min_seed : float
        Below ``u = min_seed vc`` (a crawl, a standstill) the fit starts
        from there. Default 0.04.
    axis_bins : float
        Samples within this many bins of either frequency axis stay out of
        the fit (painted edges along the image axes put lines there; the
        omega_x axis stays in when crawling). Default 1.5.
    crawl_sigma_u, crawl_sigma_v : float
        Floors on a crawl's sigmas: ``crawl_sigma_u vc`` and
        ``crawl_sigma_v vc^2 / u`` (the ridges overlap and v shows only in
        how they lean). Defaults 0.009 and 0.004.
    ridge_widths : float
        The fine stage keeps the samples within ``ridge_widths / (segment
        length)`` of each ridge line... Default 2.0.
    min_half_width : float
        ...but at least this (cycles/px; 3 bins of a 256-wide frame).
        Default 0.012.
    iterations : int
        Fisher-scoring steps of the fine stage. Default 2.
    recentre : bool
        A frame fitted from the coarse stage (no previous half-stroke)
        takes ``iterations`` more steps on strips recentred about the V
        found: Fisher scoring converges linearly here, so the first steps
        stop short of the optimum. Default True.
    reuse : float
        The fine fit takes the last frame's samples again when its strips
        moved by less than this share of their width (in direction, at the
        band's outer radius, and in width); negative never. Default 0.1.
    min_h : float
        A fitted half-stroke below this (px of a 256-wide frame) on a V
        flatter than ``|U| = flat_v H`` is one blur direction split by
        speckle, not a modulation. Default 8.0.
    flat_v : float
        See ``min_h``. Default 2.0 (u > 2 vc).
    line_min_deviance : float
        The deviance a sample a V found beside a masked sharp line needs.
        Default 0.3.
    sigma_scale : float
        The Fisher information's sigmas are scaled by this (what the model
        leaves out of the texture, its structure within a group and its
        anisotropy, adds to the error). Default 1.25.
    rival_margin : float
        Of the V's an ambiguous frame's ridges and rivals make
        (``RidgeConfig.rival_fits``), the best must beat every other by
        this deviance, both scored on the samples near either V's ridges.
        Default 50.0.
    rival_min_deviance : float
        ...and a rival's V (or the ridges' V of an ambiguous frame) needs
        this deviance a sample to be a candidate at all. Default 0.1.
    """

    half_width: float = 0.036
    groups: int = 8
    h_candidates: tuple[float, ...] = (15.0, 25.0, 40.0, 65.0, 100.0)
    clip: float = 8.0
    min_deviance: float = 50.0
    plain_min_evidence: float = 0.0
    plain_step: int = 4
    plain_flat: float = 3.0
    coarse_step: int = 3
    coarse_iterations: int = 3
    min_seed: float = 0.04
    axis_bins: float = 1.5
    crawl_sigma_u: float = 0.009
    crawl_sigma_v: float = 0.004
    ridge_widths: float = 2.0
    min_half_width: float = 0.012
    iterations: int = 2
    recentre: bool = True
    reuse: float = 0.1
    min_h: float = 8.0
    flat_v: float = 2.0
    line_min_deviance: float = 0.3
    sigma_scale: float = 1.25
    rival_margin: float = 50.0
    rival_min_deviance: float = 0.1

    def __post_init__(self):
        _positive_int("FitConfig", groups=self.groups, plain_step=self.plain_step, coarse_step=self.coarse_step)


@dataclass(frozen=True)
class CamConfig:
    """The cam's stroke models of ``spectral-fit``: the candidates tried and how finely the turn is cut.

    Attributes
    ----------
    turn_candidates : tuple of float
        Turn shares tried for an unlocked cam of unknown share, at the
        phase found. Default (0.05, 0.1, 0.15, 0.2).
    turn_first : float
        The share the phase is searched with, before that. Default 0.125.
    phase_candidates : tuple of float
        Stroke phases tried for an unlocked cam: a phase phi and 0.5 - phi
        give the same ``|K|^2``, so these canonical phases in [0.25, 0.75]
        cover every eighth of the period. Default (0.25, 0.375, 0.5, 0.625,
        0.75).
    phase_refine : float
        ...then this much each side of the best. Default 1/16.
    h_steps : tuple of float
        Every stroke model searches its own half-stroke at these multiples
        of the triangle's (which takes a cam's rounded turns and split
        segment for a shorter stroke). Default (1.0, 1.4, 2.0, 2.8).
    iterations : int
        Fisher steps from the best of them. Default 3.
    turn_h_steps : tuple of float
        The multiples of the phase's fit's H tried for each turn share.
        Default (0.85, 1.0, 1.2).
    search_pieces : int
        Pieces a cam's top turn is cut into while candidates are compared.
        Default 3.
    model_pieces : int
        ...and in the model fitted then. Default 12: on a locked cam of
        share 0.2, 6 pieces read u 0.17 % low, 12 0.10 %, 24 0.07 %
        (the turn's piecewise-linear path; the rest is the estimator's).
    sigma_scale : float
        The sigma scale of an unlocked cam's fit, in place of
        :attr:`FitConfig.sigma_scale` (the candidates' remaining misfit adds
        to the error; their spread is added too). Default 1.9.
    h_scan : float
        An unlocked cam's fitted V is then scanned along its ray (U / H and
        V / H kept) for H within this share of the fitted one, in steps of
        ``h_scan_step``, and fitted again from the best when that is not
        the fit's own H. A stroke whose exposure starts mid-segment splits
        that segment in two, and the two halves' fringes make the likelihood
        ripple in H: a peak at the true half-stroke some 3 % wide, lower
        ones beside it, where a fit started 40 % away stops. 0 turns it
        off. Default 0.25.
    h_scan_step : float
        See ``h_scan``. Default 0.02.
    phase_polish : float
        An unlocked cam's picked phase is then fitted finely: at this many
        periods each side of it and the parabola's vertex, with the model's
        turns (``model_pieces``) on the fine fit's samples. 0 turns it off.
        Default 1/32.
    fallback_z : float or None
        A frame fitted with the triangle (the default stroke) whose score
        test for rounded turns exceeds this is fitted again as an unlocked
        cam of unknown share, the triangle competing, when the stream does
        not learn its share (``learn_stroke``); not a frame refused (its V
        beyond the vehicle's limits from the last estimate). None: never.
        Default 3.0.
    fallback_phases : tuple of float
        Stroke phases of further score tests for rounded turns, taken when
        the phase-0 test (the stream's stroke check) stays under
        ``fallback_z``: the frame falls back when one of them exceeds
        ``fallback_phases_z``, and keeps the cam only when its fit found
        what the test saw: a phase off the locked ones (by
        ``track_off_phase``) and a share under the largest of
        ``turn_candidates``. A cam whose exposure starts a quarter-period
        off fans its ridges unlike one at phase 0, and the phase-0 test
        misses it; painted lines set these tests off too, and their cams
        pick a locked phase or the largest share (measured in
        docs/design/estimator-constants.md). Default (0.25, 0.75).
    fallback_phases_z : float
        See ``fallback_phases``. Default 5.0.
    track_off_phase : float or None
        A frame fallen back to a cam whose picked phase lies at least this
        far (in periods) from the phases of a cam locked to the exposure
        (0 and 0.5, which fold onto each other) starts the stream's next
        frames: they are fitted with its stroke from its V, without the
        ridge stage, until the next full frame. Off the locked phases the
        triangle reads u 5-10 % fast and its score test at phase 0 misses
        the cam; near them the next full frame's test finds it again, and
        painted lines that set the test off pick a cam there. None: the
        next frames start from the triangle. Default 0.1.
    track_min_quality : float
        ...and whose quality (:attr:`~mmbvel.EstimateResult.quality`) is at
        least this: a V that barely stands out of the texture picks its cam
        poorly (a roll vibration's, taken for a cam, at 0.01-0.04), and the
        frames carried on from it would read as it does. Default 0.04.
    rival_z : float or None
        A frame seen alone that the ridges call ambiguous, and whose
        candidates' fits all give one V (which a painted grid may pull
        every seed to), is refused; unless the frame fallen back (none
        learning the share) fits that V as an unlocked cam whose rounded
        turns explain the rival directions: a score test for rounded turns
        at phase 0 or one of ``rival_phases`` above this, and the cam's V
        explaining the samples along the rival directions better than the
        triangle's by ``rival_gain`` in deviance (a cam's turn fans its
        ridges into rivals; a painted line is neither V's). None (the
        default): such frames stay refused. 1.0 takes 2.5 % more of the
        mechanism scenario's frames, and as many of the roll scenario's,
        whose vibration fans a V that is not the ground's (measured in
        docs/design/estimator-constants.md).
    rival_phases : tuple of float
        See ``rival_z``. Default (0.25, 0.75).
    rival_gain : float
        See ``rival_z``. Default 40.0.
    """

    turn_candidates: tuple[float, ...] = (0.05, 0.1, 0.15, 0.2)
    turn_first: float = 0.125
    phase_candidates: tuple[float, ...] = (0.25, 0.375, 0.5, 0.625, 0.75)
    phase_refine: float = 1.0 / 16
    h_steps: tuple[float, ...] = (1.0, 1.4, 2.0, 2.8)
    iterations: int = 3
    turn_h_steps: tuple[float, ...] = (0.85, 1.0, 1.2)
    search_pieces: int = 3
    model_pieces: int = 12
    sigma_scale: float = 1.9
    h_scan: float = 0.25
    h_scan_step: float = 0.02
    phase_polish: float = 1.0 / 32
    fallback_z: float | None = 3.0
    fallback_phases: tuple[float, ...] = (0.25, 0.75)
    fallback_phases_z: float = 5.0
    track_off_phase: float | None = 0.1
    track_min_quality: float = 0.04
    rival_z: float | None = None
    rival_phases: tuple[float, ...] = (0.25, 0.75)
    rival_gain: float = 40.0

    def __post_init__(self):
        _positive_int("CamConfig", search_pieces=self.search_pieces, model_pieces=self.model_pieces)


@dataclass(frozen=True)
class StreamConfig:
    """``spectral-fit`` on a stream: the start from the last half-stroke, and frames fitted from the last V.

    Attributes
    ----------
    warm_iterations : int
        Fisher steps from the last frame's half-stroke H, with no H search.
        Default 2.
    warm_h_tol : float
        That fit is kept when H moved by less than this share... Default 0.15.
    warm_settled : float
        ...at once when its last step was under this many sigmas... Default 1.0.
    warm_max_step : float
        ...else only when under this many sigmas (a wrong H creeps by 4-6
        a step) and neither ``H / warm_h_check`` nor ``H warm_h_check``
        explains the frame better (a new sensor or exposure). Default 3.0.
    warm_h_check : float
        See ``warm_max_step``. Default 1.5.
    warm_check_step : int
        That comparison takes every ``warm_check_step``-th sample. Default 4.
    track_full_every : int
        A frame may skip the ridge stage and be fitted from the last frame's
        V when that frame was a plain fit; every ``track_full_every``-th
        frame takes the full path with the ridge stage's checks. Default 8.
    track_iterations : int
        Fisher steps of such a frame at most... Default 3.
    track_settled : float
        ...the last one moving the V's shape (u and v) by under this many
        of its sigmas, or the frame takes the full path. Default 1.0.
    track_min_deviance : float
        Such a frame's deviance a sample must stay above this share of the
        last full frame's. Default 0.7.
    track_min_u : float
        ...and u above this many vc (slower, the crawl's checks decide).
        Default 0.15.
    """

    warm_iterations: int = 2
    warm_h_tol: float = 0.15
    warm_settled: float = 1.0
    warm_max_step: float = 3.0
    warm_h_check: float = 1.5
    warm_check_step: int = 4
    track_full_every: int = 8
    track_iterations: int = 3
    track_settled: float = 1.0
    track_min_deviance: float = 0.7
    track_min_u: float = 0.15

    def __post_init__(self):
        _positive_int("StreamConfig", warm_check_step=self.warm_check_step, track_full_every=self.track_full_every)


@dataclass(frozen=True)
class TurnCheckConfig:
    """The stream's score tests for rounded turns (:attr:`~mmbvel.Estimator.turn_check`).

    Attributes
    ----------
    every : int
        Fitted frames between two checks. Default 30.
    min_checks : int
        Checks before a verdict. Default 10.
    ideal : float
        The highest mean statistic an ideal stroke's stream gives. Default 0.9.
    sd : float
        One check's spread about its stream's mean. Default 1.4.
    floor : float
        A mean below this is never a verdict of rounded turns (a long
        stream's standard error shrinks, and a road texture unlike the
        bundled photos may sit a little above ``ideal``). Default 1.2.
    """

    every: int = 30
    min_checks: int = 10
    ideal: float = 0.9
    sd: float = 1.4
    floor: float = 1.2

    def __post_init__(self):
        _positive_int("TurnCheckConfig", every=self.every)


@dataclass(frozen=True)
class LearnConfig:
    """A stream's learning of its cam's turn share, and whether its stroke is locked (:mod:`mmbvel.estimator._learn`).

    Attributes
    ----------
    every : int
        Fitted frames between two scored ones while learning. Default 3.
    settled_every : int
        ... once the share has settled (its sigma below a third of
        ``use_sigma``, not moved by the last ``min_frames`` scores; or,
        with the triangle in use, the share plus three sigmas below twice
        ``min_share``, as on an ideal stroke): the learning then only
        watches. Default 30.
    sample_step : int
        Every ``sample_step``-th sample of the fit is scored. Default 2.
        With 3 and 2 a score costs about 1 ms on a 256 x 192 frame's fit,
        about a tenth of a locked cam's stream time while learning.
    min_frames : int
        Scored frames before a step is taken. Default 20.
    use_sigma : float
        The share's standard error (the likelihood's, before
        ``model_sigma``) below which the estimator takes it, when it stands
        more than two sigmas from the share in use. Default 0.02: a share
        error of 0.02 moves u by about 0.26 %, where an unmodelled share of
        0.1 moves it by about 0.85 %.
    step : float
        The secant's length in share for the model's derivative. Default
        0.05.
    max_share : float
        The largest share learnt. Default 0.4.
    model_sigma : float
        The model's misfit of the share, added to the reported sigma in
        quadrature. Default 0.01: the shares learnt on 13 drives of 20 s
        (0.05-0.2, locked and unlocked) lay 0.011 RMS from the truth, where
        the frames alone gave a sigma of about 0.006.
    min_share : float
        The smallest share taken: a share learnt below it keeps the
        triangle. Default 0.03: unmodelled, such a share moves u by about
        0.08 % (the effect grows as the share squared), while the cam's
        model costs several times the triangle's closed form a frame.
    unlock : bool
        Whether a learnt cam is tested for a stroke not locked to the
        exposure, and learnt as an unlocked cam (its share and its phase's
        drift) when it is. Default True.
    lock_every : int
        Fitted frames between two tests of the lock, once a share is in use.
        Default 5.
    lock_frames : int
        Tests before the verdict. Default 8.
    lock_gain : float
        The mean deviance an unlocked cam's phase search gains over the
        locked cam's fit, on the same samples, above which the cam is taken
        as unlocked. Default 8: on 20 s drives a locked cam of share 0.1 or
        0.2 gained 0.6-1.1 a test, an unlocked one of 0.1 drifting 0.137
        periods a frame 47 (median 28).
    lock_doubt : float
        A mean within this factor of ``lock_gain`` (5.3-12 by default)
        after ``lock_frames`` tests is no verdict yet: the tests go on...
        Default 1.5. (An unlocked cam of 0.15 on a straight drive gained 7.9
        over its first 8 tests, its phase near the locked one's at most of
        them, and 15.6 over 14.)
    lock_max_frames : int
        ...up to this many, then the mean decides against ``lock_gain``.
        Default 24.
    profile_step : float
        An unlocked cam's share is learnt from the likelihood's profile at
        the share in use and this far each side of it
        (:meth:`~mmbvel.estimator._fit.SpectralFit.share_profile_score`).
        Default 0.02 (at most ``min_share``).
    profile_iterations : int
        Fisher steps of each of the profile's fits. Default 3.
    profile_frames : int
        Scored frames before a step of the profile, which moves by at most
        twice ``profile_step``. Default 12.
    """

    every: int = 3
    settled_every: int = 30
    sample_step: int = 2
    min_frames: int = 20
    use_sigma: float = 0.02
    step: float = 0.05
    max_share: float = 0.4
    model_sigma: float = 0.01
    min_share: float = 0.03
    unlock: bool = True
    lock_every: int = 5
    lock_frames: int = 8
    lock_gain: float = 8.0
    lock_doubt: float = 1.5
    lock_max_frames: int = 24
    profile_step: float = 0.02
    profile_iterations: int = 3
    profile_frames: int = 12

    def __post_init__(self):
        _positive_int("LearnConfig", every=self.every, settled_every=self.settled_every,
                      sample_step=self.sample_step, min_frames=self.min_frames, lock_every=self.lock_every,
                      lock_frames=self.lock_frames, profile_iterations=self.profile_iterations,
                      profile_frames=self.profile_frames, lock_max_frames=self.lock_max_frames)
        if self.lock_max_frames < self.lock_frames:
            raise ValueError(f"LearnConfig.lock_max_frames must be at least lock_frames ({self.lock_frames}), "
                             f"got {self.lock_max_frames!r}")
        if not (self.lock_doubt >= 1.0 and math.isfinite(self.lock_doubt)):
            raise ValueError(f"LearnConfig.lock_doubt must be a number >= 1, got {self.lock_doubt!r}")
        if not 0 < self.profile_step <= max(self.min_share, 1e-3):
            raise ValueError("LearnConfig: need 0 < profile_step <= min_share (the profile's lower share stays >= 0)")
        if not (0 < self.use_sigma and 0 < self.step < 0.2 and 0 < self.max_share < 0.45 and self.model_sigma >= 0
                and 0 <= self.min_share < self.max_share):
            raise ValueError("LearnConfig: need use_sigma > 0, 0 < step < 0.2, 0 < max_share < 0.45, model_sigma >= 0, "
                             "0 <= min_share < max_share")


@dataclass(frozen=True)
class PhaseConfig:
    """A stream's learning of an unlocked cam's phase drift (:mod:`mmbvel.estimator._phase`).

    Only a cam of known turn share (``stroke="cam", turn_share=...``) learns
    it.

    Attributes
    ----------
    min_frames : int
        Phase picks (every frame's, while learning) before the drift is
        fitted. Default 24.
    inlier : float
        A pick within this many periods of the drift's prediction is one
        of it. Default 0.1 (a pick's own scatter is about 0.05).
    min_inliers : float
        The share of the picks that must be inliers for the drift to be
        learnt. Default 0.7.
    max_rms : float
        ...and their root-mean-square distance at most this. Default 0.06.
    pick_sigma : float
        A pick's standard error (periods), for the filter. Default 0.05.
    check_sigma : float
        Once learnt, a full-path frame checks its phase about the prediction
        when the prediction's sigma exceeds this (on a stream it stays about
        0.02, so nearly every full-path frame checks)... Default 0.015.
    check_step : float
        ...by fits at the prediction and ``check_step`` either side of it and
        the parabola's vertex, on the frame's own fit; a best a step or more
        away (a phase that jumped: a dropped frame) has the frame search the
        whole period. A stream still learning its share searches at every
        check. Default 1/32, the search's polish (``CamConfig.phase_polish``).
    check_every : int
        Every this many full-path frames the check is a search of the whole
        period. Default 4: with ``StreamConfig.track_full_every`` 8, one frame
        in 32.
    phase_walk, drift_walk : float
        The random walk a frame of the phase (periods) and of the drift
        (periods a frame), the filter's process noise. Defaults 0.002 and
        1e-5.
    edge : float
        A check predicted within this of the fold (0.25 or 0.75) is not
        taken in: a pick there is pulled inward. Default 0.05.
    lost : float
        A check further than this from the prediction (or 3 of its sigmas)
        is a miss. Default 0.15.
    misses : int
        ...and this many in a row start the learning afresh. Default 3.
    """

    min_frames: int = 24
    inlier: float = 0.1
    min_inliers: float = 0.7
    max_rms: float = 0.06
    pick_sigma: float = 0.05
    check_sigma: float = 0.015
    check_step: float = 1.0 / 32
    check_every: int = 4
    phase_walk: float = 0.002
    drift_walk: float = 1e-5
    edge: float = 0.05
    lost: float = 0.15
    misses: int = 3

    def __post_init__(self):
        _positive_int("PhaseConfig", min_frames=self.min_frames, check_every=self.check_every, misses=self.misses)
        if not (self.min_frames >= 3 and 0 < self.inlier < 0.25 and 0 < self.min_inliers <= 1 and self.max_rms > 0
                and self.pick_sigma > 0 and self.check_sigma > 0 and self.phase_walk >= 0 and self.drift_walk >= 0
                and 0 <= self.edge < 0.25 and 0 < self.lost < 0.25 and 0 < self.check_step < 0.25):
            raise ValueError("PhaseConfig: need min_frames >= 3, 0 < inlier < 0.25, 0 < min_inliers <= 1, max_rms, "
                             "pick_sigma and check_sigma > 0, phase_walk and drift_walk >= 0, 0 < lost < 0.25, "
                             "0 < check_step < 0.25")


@dataclass(frozen=True)
class EstimatorConfig:
    """Every tunable of the :class:`~mmbvel.Estimator`, one group a stage.

    Attributes
    ----------
    front_end : FrontEndConfig
    ridge : RidgeConfig
    fit : FitConfig
    cam : CamConfig
    stream : StreamConfig
    turn_check : TurnCheckConfig
    learn : LearnConfig
    phase : PhaseConfig
    """

    front_end: FrontEndConfig = field(default_factory=FrontEndConfig)
    ridge: RidgeConfig = field(default_factory=RidgeConfig)
    fit: FitConfig = field(default_factory=FitConfig)
    cam: CamConfig = field(default_factory=CamConfig)
    stream: StreamConfig = field(default_factory=StreamConfig)
    turn_check: TurnCheckConfig = field(default_factory=TurnCheckConfig)
    learn: LearnConfig = field(default_factory=LearnConfig)
    phase: PhaseConfig = field(default_factory=PhaseConfig)


_DEFAULT: ContextVar[EstimatorConfig] = ContextVar("mmbvel_estimator_config", default=EstimatorConfig())


def default_config() -> EstimatorConfig:
    """The configuration an :class:`~mmbvel.Estimator` built without one takes (see :func:`config_context`)."""
    return _DEFAULT.get()


@contextmanager
def config_context(config: EstimatorConfig) -> Iterator[EstimatorConfig]:
    """Make ``config`` the default of the Estimators built inside the ``with`` block.

    For code that builds its own Estimators (the command line, the
    benchmarks); an Estimator keeps the configuration it was built with.

    Examples
    --------
    >>> from mmbvel import Estimator
    >>> from mmbvel.estimator import EstimatorConfig, TurnCheckConfig, config_context
    >>> with config_context(EstimatorConfig(turn_check=TurnCheckConfig(every=1))):
    ...     Estimator(25.0).config.turn_check.every
    1
    >>> Estimator(25.0).config.turn_check.every
    30
    """
    if not isinstance(config, EstimatorConfig):
        raise TypeError(f"config must be an EstimatorConfig, not {type(config).__name__}")
    token = _DEFAULT.set(config)
    try:
        yield config
    finally:
        _DEFAULT.reset(token)
