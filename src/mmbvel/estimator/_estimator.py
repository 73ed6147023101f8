"""The Estimator: validation and the state carried between frames, around the stages that take and return values.

A frame goes through the stages in order::

    FrontEnd.spectrum            frame -> power spectrum, band      (_frontend)
    RidgeStage.run               spectrum -> two ridge lines, u, v  (_ridge, _methods, _profile)
    SpectralFit.fit              ridges -> the V model's fit        (_fit, _cam, _model; spectral-fit)

and on a stream ``spectral-fit`` may fit a frame from the last frame's V
instead of the ridge stage (:func:`~mmbvel.estimator._stream.tracked_fit`).
The methods are in :mod:`mmbvel.estimator._methods`, the tunables in
:mod:`mmbvel.estimator._config`, the stroke models in
:mod:`mmbvel.estimator._stroke`.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Literal

from ..units import mps_per_unit
from ._cam import canonical_phase
from ._config import EstimatorConfig, default_config
from ._fft import DEFAULT_BACKEND, make_rfft2
from ._fit import FitOutcome, SpectralFit
from ._frontend import FrontEnd, Spectrum, blocky_crawl
from ._learn import LearntShare, LockTest, ShareLearner, lock_gain
from ._methods import DEFAULT_METHOD, METHODS, MethodName, get_method
from ._phase import PhaseDrift
from ._result import EstimateResult, TurnCheck
from ._ridge import RidgeStage
from ._rivals import decide_rivals, rivals_explained
from ._stream import StreamState, TurnChecks, tracked_fit
from ._stroke import TRIANGLE, LockedCam, Stroke, StrokeName, UnlockedCam, as_stroke
from ._threads import one_blas_thread

__all__ = ["METHODS", "DEFAULT_METHOD", "Estimator", "estimate"]

_G = 9.8  # m/s^2, as in the paper's eq. 28


def _check_vc(vc) -> float:
    try:
        vc = float(vc)
    except (TypeError, ValueError):
        raise ValueError(f"vc must be a number, got {vc!r}") from None
    if not (vc > 0 and math.isfinite(vc)):
        raise ValueError(f"vc must be a positive finite number, got {vc!r}")
    return vc


class Estimator:
    """Estimate (u, v) frame after frame from modulated-motion-blur frames.

    Parameters
    ----------
    vc : float
        Modulation speed of the sensor (> 0). u and v come out in its unit.
    method : str
        One of :data:`METHODS` (see :mod:`mmbvel.estimator._methods`);
        ``"spectral-fit"`` by default.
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
        JPEG-compressed frame ``spectral-fit`` ends its band lower (by
        default 0.35 at quality 90-75, 0.3 below, by the frame's 8 x 8
        blockiness: ``FrontEndConfig.jpeg_bands``), where the quantisation
        has not yet taken the texture; a stream is checked every 30 frames.
    fft_backend : str
        ``"opencv"`` (default: ``cv2.dft``'s packed real transform, the
        fastest here), ``"scipy"``, ``"numpy"``, or the optional
        ``"pyfftw"`` / ``"mkl_fft"`` when installed.
    stroke : Triangle, LockedCam, UnlockedCam, str, float or None
        The stroke the model of ``spectral-fit`` assumes, a value of
        :mod:`mmbvel.estimator._stroke` or its older spelling:
        ``"triangle"`` (:class:`~mmbvel.estimator.Triangle`: the image
        model's instant turns); None (the default) is the triangle, a
        frame whose score test asks for rounded turns fitted again as an
        unlocked cam (``CamConfig.fallback_z``; not on a stream that learns
        its share), and a stream's next frames fitted with the cam it picked
        when its phase lies off the locked ones (``track_off_phase``); a
        number (a
        :class:`~mmbvel.estimator.LockedCam` whose turns last that share of
        the exposure, paper Fig. 11, with the stroke locked to the
        exposure); or ``"cam"`` (an :class:`~mmbvel.estimator.UnlockedCam`:
        the stroke's phase against the exposure is fitted per frame, every
        eighth of the period and then a sixteenth each side of the best,
        and the turn share too, among 0.05 ... 0.2, unless ``turn_share``
        gives it). The cam's model is exact but slower: on a 256 x 192
        frame seen alone, where the triangle takes about 4.5 ms here, a
        locked cam takes about 3 times as long (13 ms), an unlocked one
        about 7 times with ``turn_share`` (35 ms) and 10 times without
        (50 ms); on a stream an unlocked cam with a known share fits most
        frames from the last one's phase, in a fraction of that.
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
    config : EstimatorConfig, optional
        The tunables of every stage (:mod:`mmbvel.estimator._config`); the
        default in force (:func:`~mmbvel.estimator.config_context`) when
        not given.
    learn_stroke : bool
        Learn a locked cam's turn share from the stream itself
        (:mod:`mmbvel.estimator._learn`), starting from ``stroke`` (the
        triangle or a locked cam), and fit with it once its sigma is small
        enough (:attr:`learnt_share`). For a stream of frames from one
        sensor; spectral-fit only. Default False.

    Attributes
    ----------
    front_end : FrontEnd
        Frame to power spectrum (:mod:`mmbvel.estimator._frontend`).
    ridge_stage : RidgeStage
        The ridge lines and the velocity they give (:mod:`mmbvel.estimator._ridge`).
    fit_stage : SpectralFit or None
        ``spectral-fit``'s model fit (:mod:`mmbvel.estimator._fit`); None
        for the other methods.
    stream : StreamState
        What is carried from frame to frame (:mod:`mmbvel.estimator._stream`).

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
        method: MethodName = DEFAULT_METHOD,
        *,
        speed_unit: str = "km/h",
        frame_interval: float = 1.0 / 30.0,
        max_accel: float = 0.3,
        max_decel: float = 1.3,
        max_lateral_accel: float = 1.3,
        rho_min: float = 0.03,
        rho_max: float = 0.45,
        fft_backend: str = DEFAULT_BACKEND,
        highpass: Literal["window", "box"] = "window",
        stroke: Stroke | StrokeName | float | None = None,
        turn_share: float | None = None,
        config: EstimatorConfig | None = None,
        learn_stroke: bool = False,
    ):
        vc = _check_vc(vc)
        spec = get_method(method)
        mps = mps_per_unit(speed_unit)
        if not frame_interval > 0:
            raise ValueError(f"frame_interval must be positive, got {frame_interval!r}")
        if not 0 < rho_min < rho_max <= 0.5:
            raise ValueError("need 0 < rho_min < rho_max <= 0.5 cycles per pixel")
        make_rfft2((8, 8), fft_backend)  # fail now, with a clear message, for an unknown backend
        if highpass not in ("window", "box"):
            raise ValueError(f"highpass must be 'window' or 'box', not {highpass!r}")
        stroke_model = as_stroke("triangle" if stroke is None else stroke, turn_share)
        if config is None:
            config = default_config()
        elif not isinstance(config, EstimatorConfig):
            raise TypeError(f"config must be an EstimatorConfig, not {type(config).__name__}")
        self.vc = vc
        self.method = method
        self.speed_unit = speed_unit
        self.frame_interval = frame_interval
        self.rho_min = rho_min
        self.rho_max = rho_max
        self.fft_backend = fft_backend
        self.highpass = highpass
        self.stroke_model = stroke_model
        self.config = config
        # speed change bounds per frame in the unit of vc (eqs. 28-29)
        k = _G * frame_interval / mps
        limits = (max_accel * k, max_decel * k, max_lateral_accel * k)
        self.front_end = FrontEnd(spec, rho_min, rho_max, fft_backend, highpass, config.front_end)
        self.ridge_stage = RidgeStage(spec, config.ridge, limits)
        self.fit_stage = SpectralFit(stroke_model, config) if spec.model_fit else None
        # the triangle's frames that ask for rounded turns are fitted again as an unlocked cam
        fallback = spec.model_fit and stroke is None and turn_share is None and config.cam.fallback_z is not None
        # (a quick one: without the scan of H and the phase's polish, which cost a third more on its frames and
        # move the default's mechanism scenario by under 0.01 km/h)
        quick = replace(config.cam, h_scan=0.0, phase_polish=0.0)
        self._cam_stage = SpectralFit(UnlockedCam(), replace(config, cam=quick), track_picks=True) \
            if fallback else None
        self.stream = StreamState()
        self._spec = spec
        self._turn_checks = TurnChecks(config.turn_check)
        if learn_stroke and (self.fit_stage is None or stroke_model.unlocked):
            raise ValueError("learn_stroke needs the spectral-fit method and a locked stroke (the triangle or a "
                             f"locked cam), not method {method!r} with stroke {stroke_model!r}")
        self._first_stroke = stroke_model
        self._learner = self._new_learner() if learn_stroke else None
        # a learnt cam is tested for a stroke not locked to the exposure
        self._lock_test = LockTest(config.learn) if learn_stroke and config.learn.unlock else None
        # an unlocked cam of known share learns its phase's drift over the stream
        drifts = spec.model_fit and stroke_model.unlocked and stroke_model.turn_share is not None
        self._phase = PhaseDrift(config.phase) if drifts else None
        self._frame = 0  # frames seen (the cam turns on between them, valid or not)
        # the arguments as given (config as resolved): a twin's recipe
        self._settings = dict(vc=vc, method=method, speed_unit=speed_unit, frame_interval=frame_interval,
                              max_accel=max_accel, max_decel=max_decel, max_lateral_accel=max_lateral_accel,
                              rho_min=rho_min, rho_max=rho_max, fft_backend=fft_backend, highpass=highpass,
                              stroke=stroke, turn_share=turn_share, config=config, learn_stroke=learn_stroke)

    @property
    def settings(self) -> dict:
        """The keyword arguments this estimator was built with: ``Estimator(**est.settings)`` is a fresh one like it.

        ``config`` is the configuration in force when it was built (the
        default then, when none was given). What the stream has learnt since
        (the previous estimate, a learnt turn share, a changed vc) is not in
        them.

        Examples
        --------
        >>> est = Estimator(25.0, speed_unit="m/s", stroke=0.1)
        >>> twin = Estimator(**est.settings)
        >>> twin.speed_unit, twin.stroke
        ('m/s', 0.1)
        """
        return dict(self._settings)

    @property
    def fresh(self) -> bool:
        """Whether the estimator is as it was built: no frame estimated, vc unchanged."""
        return self._frame == 0 and self.vc == self._settings["vc"] and self.stream.previous is None

    # ---------------------------------------------------------------- state
    @property
    def stroke(self) -> str | float:
        """The stroke model in its older spelling: ``"triangle"``, ``"cam"`` or a locked cam's turn share.

        See :attr:`stroke_model` for the value.
        """
        return self.stroke_model.keyword

    @property
    def turn_share(self) -> float | None:
        """An unlocked cam's known turn share (``stroke="cam", turn_share=...``), else None."""
        return self.stroke_model.turn_share if self.stroke_model.unlocked else None

    @property
    def du_up(self) -> float:
        """The largest rise of u from one frame to the next, in the unit of vc (eq. 28)."""
        return self.ridge_stage.limits[0]

    @property
    def du_down(self) -> float:
        """The largest fall of u from one frame to the next (eq. 28)."""
        return self.ridge_stage.limits[1]

    @property
    def dv_max(self) -> float:
        """The largest change of v from one frame to the next."""
        return self.ridge_stage.limits[2]

    def set_modulation_speed(self, vc: float) -> None:
        """Change vc between frames (an adaptive modulation speed, paper eq. 22).

        The previous estimate stays: it is a velocity, in the same unit, and
        the boundary constraints of the next frame are computed from it with
        the new vc.
        """
        vc = _check_vc(vc)
        if self.stream.half_stroke is not None:
            self.stream.half_stroke *= vc / self.vc  # the stroke's amplitude goes with its speed at a fixed exposure
        self.stream.track = None
        self.vc = vc

    def reset(self) -> None:
        """Forget the previous frame (the constrained methods start afresh, spectral-fit searches for H)."""
        self.stream.forget()
        self.front_end.recheck_compression()
        if self._phase is not None:
            self._phase.restart()

    @property
    def turn_check(self) -> TurnCheck:
        """Whether the frames seen so far look like a stroke with rounded turns (a cam): see :class:`TurnCheck`.

        spectral-fit with the default (triangle) stroke checks every
        ``TurnCheckConfig.every``-th frame it fits (30 by default; not
        crawls); the checks describe the sensor, so :meth:`reset` keeps
        them, and a new frame size starts them afresh. Each check costs
        about one frame's fit.
        """
        return self._turn_checks.verdict()

    @property
    def learnt_share(self) -> LearntShare | None:
        """What the stream has learnt of its cam's turn share (``learn_stroke``), else None.

        Every ``LearnConfig.every``-th fitted frame (not crawls) is scored;
        once the share's sigma is below ``LearnConfig.use_sigma`` the frames
        are fitted with it (:attr:`stroke_model` becomes that
        :class:`~mmbvel.estimator.LockedCam`). The cam is then tested for a
        stroke not locked to the exposure (``LearnConfig.unlock``); an
        unlocked one becomes an :class:`~mmbvel.estimator.UnlockedCam` of the
        share, which learns its phase's drift (:attr:`phase_drift`) and the
        share on from there (``unlocked`` in the result). :meth:`reset` keeps
        it; a new frame size starts it afresh.
        """
        if self._learner is None:
            return None
        learnt = self._learner.learnt
        if not learnt.unlocked:
            learnt = learnt._replace(unlocked=None if self._lock_test is None else self._lock_test.verdict)
        return learnt

    @property
    def previous(self) -> EstimateResult | None:
        """The last valid estimate, which the constrained methods use."""
        return self.stream.previous

    # ------------------------------------------------------------- estimate
    def estimate(self, frame) -> EstimateResult:
        """Estimate the velocity from one frame; updates the state carried to the next.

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
        if self.fit_stage is None:  # the paper's methods: no matrix products to speak of
            return self._estimate(frame)
        with one_blas_thread():  # the fit's many small products: see mmbvel.estimator._threads
            return self._estimate(frame)

    @property
    def phase_drift(self) -> PhaseDrift | None:
        """An unlocked cam's phase drift as the stream has learnt it (:class:`~mmbvel.estimator._phase.PhaseDrift`:
        ``learnt``, ``delta`` in periods a frame), or None for any other stroke."""
        return self._phase

    def _estimate(self, frame) -> EstimateResult:
        """:meth:`estimate`'s work."""
        self._frame += 1
        self.stream.age += 1
        spectrum = self.front_end.spectrum(frame)
        if spectrum.invalid is not None:
            return EstimateResult.invalid(spectrum.invalid, self.method)
        if spectrum.new_shape:
            self._new_shape()
        # spectral-fit on a stream: most frames are fitted from the last frame's V (an unlocked cam once it
        # knows its phase's drift: till then each frame searches its phase)
        phase = None if self._phase is None else self._phase.predict(self._frame)
        learning = self._phase is not None and phase is None
        track = self.stream.track
        outcome = self._tracked(spectrum, phase) if track is not None and not learning else None
        if outcome is None:
            self.stream.track = None  # the full path, which may start tracking again
            outcome = self._full_path(spectrum, phase)
            if learning and not outcome.result.valid and track is not None and self.stream.track_left > 0:
                # a frame the full path refuses (ambiguous ridges, mostly) is fitted from the last frame's V and
                # phase, as the stream does once the drift is learnt
                self.stream.track = track
                outcome = self._tracked(spectrum) or outcome
        result = outcome.result
        if result.valid and outcome.crawl and self._spec.seeded:
            # a standstill or a crawl lives on the omega_x axis, where a JPEG's 8 x 8 block grid puts its
            # own line: at heavy compression slow frames read as a crawl
            reason = blocky_crawl(frame, self.config.front_end.max_crawl_blockiness)
            if reason:
                result = EstimateResult.invalid(reason, self.method)
        if result.valid:
            self.stream.remember(result, outcome.sigma_gamma)
        return result

    def share_profile(self, frame, shares, *, locked: bool, sample_step: int = 2):
        """The frame fitted with a cam of each turn share of ``shares`` (increasing), on one sample set.

        For :func:`~mmbvel.estimator.turn_share_from_frames`: the frame is seen
        alone (the ridge stage unconstrained; the stream's state is neither
        used nor changed, but a new frame size restarts it as in :meth:`estimate`) and fitted as :meth:`SpectralFit.stroke_profile
        <mmbvel.estimator._fit.SpectralFit.stroke_profile>` says, with the
        stroke locked to the exposure (phase 0) or, not ``locked``, its phase
        fitted at every share.

        Returns
        -------
        StrokeProfile or None
            Each share's deviance and fitted u / vc, v / vc
            (:class:`~mmbvel.estimator._cam.StrokeProfile`); None when the
            frame holds no V to fit (invalid, a crawl).
        """
        if self.fit_stage is None:
            raise ValueError(f"a turn share profile needs the spectral-fit method, not {self.method!r}")
        spectrum = self.front_end.spectrum(frame)
        if spectrum.invalid is not None:
            return None
        if spectrum.new_shape:
            self._new_shape()
        with one_blas_thread():
            ridges = self.ridge_stage.run(spectrum.P, spectrum.band, self.vc, None, None)
            return self.fit_stage.stroke_profile(ridges, spectrum.P, spectrum.band, self.vc, shares,
                                                 unlocked=not locked, sample_step=sample_step)

    def _full_path(self, spectrum: Spectrum, phase: float | None = None):
        """The ridge stage, then (spectral-fit) the model fit: a ridge stage's or a fit's outcome.

        ``phase``: an unlocked cam's phase predicted by its drift, which the
        frame is fitted at (and checks: :meth:`_check_phase`).
        """
        st = self.stream
        ridges = self.ridge_stage.run(spectrum.P, spectrum.band, self.vc, st.previous, st.sigma_gamma)
        if self.fit_stage is None:
            return ridges
        if ridges.rivals and self.front_end.blockiness < self.config.front_end.max_crawl_blockiness:
            # rival directions: the V of its ridges' and their rivals' that the spectrum holds, if one does
            # (not on a heavy JPEG, whose block grid makes rivals of its own)
            prior = None if st.previous is None else (st.previous, st.age, self.ridge_stage.limits)
            as_cam = None
            if self._cam_stage is not None and self._learner is None and self.config.cam.rival_z is not None:
                def as_cam(seed, fit):
                    return self._rivals_as_cam(seed, fit, ridges, spectrum)
            decided = decide_rivals(self.fit_stage, ridges, spectrum.P, spectrum.band, self.vc, st.half_stroke,
                                    phase, prior, as_cam)
            if decided is None:
                return ridges
            ridges, outcome, own = decided
        elif ridges.result.valid:
            outcome = self.fit_stage.fit(ridges, spectrum.P, spectrum.band, self.vc, st.half_stroke, phase)
            own = True
        else:
            return ridges
        # (a frame whose V a rival's decision gave reads a velocity, but tells the stream nothing of its sensor:
        # its phase pick and its scores could be a rival's)
        if phase is None:
            if outcome.pick is not None and self._phase is not None and own:
                self._phase.add(self._frame, outcome.pick[0])
        elif own:
            self._check_phase(ridges, spectrum, outcome, phase)
        fallback = self._cam_stage is not None and self._learner is None
        z, further = None, ()  # phase 0's test, and those at the further phases on its levels
        if fallback and outcome.turn_samples is not None:  # (the triangle's fit: a fallback has no other stroke)
            z, *further = self.fit_stage.turn_scores(*outcome.turn_samples, (0.0, *self.config.cam.fallback_phases))
        self._check_turns(outcome, spectrum, ridges.med, phase=phase, learn=own, z=z)
        off_phase = False  # the fallback asked for by a test off phase 0 alone
        if fallback and z is not None and not z > self.config.cam.fallback_z:
            for z_other in further:  # a cam a quarter-period off, which phase 0's test misses
                if z_other > self.config.cam.fallback_phases_z:
                    z, off_phase = z_other, True
                    break
        if fallback and z is not None and z > self.config.cam.fallback_z and outcome.result.valid:
            # (a frame refused, its V beyond the vehicle's limits from the last estimate, is not fitted again)
            cam = self._cam_stage.fit(ridges, spectrum.P, spectrum.band, self.vc, st.half_stroke)
            if cam.result.valid and (not off_phase or self._off_phase_cam(cam)):
                outcome = self._fallen_back(cam, outcome)
        st.keep(outcome, self.config.stream.track_full_every - 1)
        return outcome

    def _fallen_back(self, cam: FitOutcome, triangle: FitOutcome) -> FitOutcome:
        """The outcome of a frame the triangle's fit ``triangle`` fell back from to the cam's fit ``cam``: the next
        full frame starts from the triangle's half-stroke, the next tracked ones from the cam's V and stroke when
        its phase lies off the locked ones and its V stands out (``CamConfig.track_off_phase``,
        ``track_min_quality``)."""
        keep = self._off_locked(cam) and cam.result.quality >= self.config.cam.track_min_quality
        return cam._replace(turn_samples=None, half_stroke=triangle.half_stroke, track=cam.track if keep else None)

    def _off_locked(self, cam: FitOutcome) -> bool:
        """Whether a cam's fit picked a phase off the locked ones by ``CamConfig.track_off_phase`` (False: none, or
        no pick)."""
        off = self.config.cam.track_off_phase
        return off is not None and cam.pick is not None and abs(canonical_phase(cam.pick[0]) - 0.5) >= off

    def _off_phase_cam(self, cam: FitOutcome) -> bool:
        """Whether a cam's fit, asked for by a score test off phase 0 alone (``CamConfig.fallback_phases``), found
        what that test saw: a phase off the locked ones (near them the phase-0 test would have fired) and a share
        under the largest candidate (a painted line along the road, taken for the turns' fan, picked it)."""
        return self._off_locked(cam) and cam.pick[1] < max(self.config.cam.turn_candidates)

    def _rivals_as_cam(self, seed, fit: FitOutcome, ridges, spectrum: Spectrum) -> FitOutcome | None:
        """The one V ``fit`` (the triangle's, from ``seed``) of an ambiguous frame seen alone, fitted again as an
        unlocked cam when its rounded turns explain the frame's rivals (``CamConfig.rival_z``), else None."""
        cfg = self.config.cam
        if fit.turn_samples is None:
            return None
        if not any(z > cfg.rival_z for z in self.fit_stage.turn_scores(*fit.turn_samples, (0.0, *cfg.rival_phases))):
            return None
        cam = self._cam_stage.fit(seed, spectrum.P, spectrum.band, self.vc, self.stream.half_stroke)
        if not cam.result.valid or cam.uvh is None:
            return None
        gain = rivals_explained(self.fit_stage, ridges, spectrum.P, spectrum.band, cam, fit)
        return self._fallen_back(cam, fit) if gain > cfg.rival_gain else None

    def _check_phase(self, ridges, spectrum: Spectrum, outcome: FitOutcome, phase: float) -> None:
        """The check of a learnt drift on a full-path frame fitted at the predicted ``phase``: the phase about the
        prediction (:meth:`SpectralFit.local_phase <mmbvel.estimator._fit.SpectralFit.local_phase>`), or searched
        over the whole period when :meth:`PhaseDrift.check_due <mmbvel.estimator._phase.PhaseDrift.check_due>`
        says so or the local check's best lies at its bracket's edge (a phase that jumped: a frame dropped).
        The search's fit may miss the sensor's H, so the estimate stays the predicted phase's. A stream still
        learning its share (not yet :attr:`ShareLearner.settled <mmbvel.estimator._learn.ShareLearner.settled>`)
        searches at every check: its share is learnt at the predicted phases, and the local check, started from
        the fit at the prediction, leans to it (an unlocked 0.15 cam learnt 0.09 that way)."""
        check = self._phase.check_due(self._frame)
        if check is None:
            return
        learning = self._learner is not None and not self._learner.settled
        if check == "local" and not learning and outcome.turn_samples is not None:
            pick = self.fit_stage.local_phase(*outcome.turn_samples, phase)
            if pick is not None:
                self._phase.add(self._frame, pick)
                return
        searched = self.fit_stage.fit(ridges, spectrum.P, spectrum.band, self.vc, self.stream.half_stroke)
        if searched.pick is not None:
            self._phase.add(self._frame, searched.pick[0])

    def _tracked(self, spectrum: Spectrum, phase: float | None = None) -> FitOutcome | None:
        """A frame fitted from the last frame's V (an unlocked cam's at ``phase``), or None (the full path decides)."""
        pieces = None if phase is None else self.fit_stage.phase_pieces(phase)
        outcome = tracked_fit(self.fit_stage, self.stream, spectrum, self.vc, self.config, pieces)
        if outcome is not None:
            self.stream.keep(outcome)
            self._check_turns(outcome, spectrum, outcome.track.med, phase=phase)
        return outcome

    def _check_turns(self, outcome: FitOutcome, spectrum: Spectrum, med, *, phase: float | None = None,
                     learn: bool = True, z: float | None = None) -> None:
        """The score tests of a fit that may be tested: rounded turns (the triangle's), the share being learnt and
        the lock of a learnt cam's stroke.

        ``spectrum`` and ``med`` (its rings' medians) are the frame's, from
        which the learning takes its samples; ``phase`` an unlocked cam's, at
        which the frame was fitted (its drift known). ``z``: the frame's
        score for rounded turns when computed already (a fallback's), which
        the stream's check then takes on its frames. Not ``learn``: nothing
        kept (a frame a rival's decision gave).
        """
        if outcome.turn_samples is None:
            return
        if self.stroke_model == TRIANGLE and learn and self._turn_checks.due():
            self._turn_checks.add(self.fit_stage.turn_score(*outcome.turn_samples) if z is None else z)
        learner = self._learner
        if learner is None or learner.unlocked and phase is None or not learn:
            return
        if learner.due():
            uvh = outcome.turn_samples[1]
            wide = self.fit_stage.wide_samples(spectrum.P, spectrum.band, uvh, med)
            if learner.unlocked:  # the likelihood's profile about the share in use, at the frame's phase
                share = learner.add(*self.fit_stage.share_profile_score(wide, uvh, learner.at, phase),
                                    any_sign=True)
            else:
                share = learner.add(*self.fit_stage.share_score(wide, uvh, learner.at, phase or 0.0))
            if share is not None:
                self._use_learnt(share)
        if self._lock_test is not None and learner.in_use and not learner.unlocked and self._lock_test.due():
            gain, pick = lock_gain(*outcome.turn_samples, learner.at, self.fit_stage.fit_stroke_model,
                                   self.config.cam)
            if self._lock_test.add(self._frame, gain, pick):
                self._go_unlocked()

    def _use_learnt(self, share: float) -> None:
        """Fit with a share the learning took: a locked or an unlocked cam's, or the triangle again."""
        learner = self._learner
        if share <= 0.0:
            if learner.unlocked:  # the cam is gone: it may be tested again once a share is back
                learner.relock()
                self._phase = None
                self._lock_test.restart()
            self._use_stroke(TRIANGLE)
        else:
            self._use_stroke(UnlockedCam(share) if learner.unlocked else LockedCam(share))

    def _go_unlocked(self) -> None:
        """The learnt cam's stroke is not locked: an unlocked cam of the share, learning its phase's drift from its
        own fits' phase picks on. (Not from the lock test's: searched from the locked cam's fit, they lean to the
        locked phase, and on one drive 20 of 24 lay at 0.44-0.56 whatever the true phase, which a drift of 0.5
        periods a frame explains best.)"""
        learner = self._learner
        learner.go_unlocked()
        self._use_stroke(UnlockedCam(learner.at))
        self._phase = PhaseDrift(self.config.phase)

    def _use_stroke(self, stroke) -> None:
        """Fit the next frames with ``stroke`` (a learnt share): the stream's track holds the old stroke's pieces."""
        self.stroke_model = stroke
        self.fit_stage.stroke = stroke
        self.stream.track = None

    def _new_shape(self) -> None:
        """Frames of a new size (a new sensor, perhaps): the stream's fits and checks start afresh."""
        self.stream.new_sensor()
        self._turn_checks.restart()
        if self._phase is not None:
            self._phase.restart()
        if self._learner is not None:
            self._learner = self._new_learner()
            self._use_stroke(self._first_stroke)
            if self._lock_test is not None:
                self._lock_test.restart()
                self._phase = None  # (the learnt unlocked cam's: a stroke given unlocked cannot learn)
        for stage in (self.fit_stage, self._cam_stage):
            if stage is not None:
                stage.prepare(self.front_end.shape, self.front_end.kernel_widths)

    def _new_learner(self) -> ShareLearner:
        """The learning of the share from the stroke the estimator was given (a locked cam's share, or 0)."""
        start = self._first_stroke.turn_share or 0.0
        return ShareLearner(self.config.learn, self.config.cam.sigma_scale, start=start)


def estimate(frame, vc: float, method: MethodName = DEFAULT_METHOD, **options) -> EstimateResult:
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
        Further keyword arguments of :class:`Estimator` (``stroke``,
        ``turn_share``, ``config``, ...).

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
