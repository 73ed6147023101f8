"""What an Estimator carries from frame to frame: the last estimate, the last fit, the checks for rounded turns.

On a stream ``spectral-fit`` starts each frame's fit from the last frame's
half-stroke, and fits most frames from the last frame's V without the ridge
stage (:func:`tracked_fit`): the polar spectrum, the ridges' search, their
line fits and checks are about a quarter of a frame's time. Any doubt sends
the frame through the full path, as does every
``StreamConfig.track_full_every``-th frame. Every
``TurnCheckConfig.every``-th fitted frame of the default (triangle) stroke
gets a score test for rounded turns (:class:`TurnChecks`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ._config import EstimatorConfig, TurnCheckConfig
from ._fit import FitOutcome, SpectralFit, Track
from ._frontend import Spectrum
from ._result import EstimateResult, TurnCheck
from ._stroke import TRIANGLE

__all__ = ["StreamState", "TurnChecks", "tracked_fit"]


class StreamState:
    """The state an Estimator carries between frames.

    Attributes
    ----------
    previous : EstimateResult or None
        The last valid estimate (the constrained methods' windows, a
        tracked frame's result).
    sigma_gamma : (float, float)
        Its ridge slopes' standard errors.
    half_stroke : float or None
        ``spectral-fit``: the last frame's fitted half-stroke H (px), where
        the next full frame's fit starts.
    track : Track or None
        What the next frame may be fitted from without the ridge stage.
    track_left : int
        Frames that may still skip the ridge stage before a full one.
    age : int
        Frames since :attr:`previous` (1: the last frame's).
    """

    def __init__(self):
        self.previous: EstimateResult | None = None
        self.age = 0
        self.sigma_gamma = (math.inf, math.inf)
        self.half_stroke: float | None = None
        self.track: Track | None = None
        self.track_left = 0

    def forget(self) -> None:
        """Forget the last frame (:meth:`~mmbvel.Estimator.reset`)."""
        self.previous = None
        self.sigma_gamma = (math.inf, math.inf)
        self.half_stroke = None
        self.track = None

    def new_sensor(self) -> None:
        """A new frame size: the half-stroke and the track no longer hold (the last estimate still bounds the next)."""
        self.half_stroke = None
        self.track = None

    def keep(self, outcome: FitOutcome, frames_left: int | None = None) -> None:
        """Keep what the next frames start from of a fit's outcome.

        ``frames_left``: a full frame's new track may skip the ridge stage on
        that many frames (None: a tracked frame's, which counts on).
        """
        if outcome.half_stroke is not None:
            self.half_stroke = outcome.half_stroke
        if outcome.track is not None:
            self.track = outcome.track
            if frames_left is not None:
                self.track_left = frames_left

    def remember(self, result: EstimateResult, sigma_gamma) -> None:
        """A valid estimate: the next frame's previous one."""
        self.previous = result
        self.sigma_gamma = sigma_gamma
        self.age = 0


class TurnChecks:
    """The score tests for rounded turns of a stream's fits, every ``config.every``-th (see :class:`TurnCheck`)."""

    def __init__(self, config: TurnCheckConfig):
        self.config = config
        self.restart()

    def restart(self) -> None:
        """Forget the checks (a new frame size: a new sensor, perhaps)."""
        self.z: list[float] = []
        self._countdown = self.config.every - 1

    def due(self) -> bool:
        """Whether this fitted frame is checked (counts it)."""
        if self._countdown > 0:
            self._countdown -= 1
            return False
        self._countdown = self.config.every - 1
        return True

    def add(self, z: float) -> None:
        if math.isfinite(z):
            self.z.append(z)

    def verdict(self) -> TurnCheck:
        """The mean statistic, the checks so far, and whether the mean stands clearly above an ideal stroke's."""
        cfg = self.config
        z = self.z
        n = len(z)
        mean = float(np.mean(z)) if n else math.nan
        rounded = (n >= cfg.min_checks and mean > cfg.floor
                   and mean - 2.5 * cfg.sd / math.sqrt(n) > cfg.ideal)
        return TurnCheck(mean_z=mean, checks=n, rounded=bool(rounded))


def tracked_fit(fit: SpectralFit, stream: StreamState, spectrum: Spectrum, vc: float,
                config: EstimatorConfig, pieces=None) -> FitOutcome | None:
    """``spectral-fit`` on a stream without the ridge stage: the fine fit from the last frame's V, or None.

    The last frame was a plain fit (``stream.track``: its (U, V, H), and
    the last full frame's rings' medians, band, deviance a sample and
    quality). The fit starts there, on the same rings' medians (the levels
    of every group are free, so a change of gain or exposure between frames
    does not matter), with no H search, and is taken only when it settles
    (a step under ``track_settled`` sigma in u and v), H stays within
    ``warm_h_tol``, the V explains the samples nearly as well as the last
    full frame's (``track_min_deviance``) and stays clear of a crawl, of the
    omega_y axis and, flat, of a plain blur. Else None, and the frame takes
    the full path, as every ``track_full_every``-th frame does.

    A cam with a known turn share tracks with the last full frame's phase
    and share, and skips the candidates' search; so does a frame the
    triangle fell back from to a cam (``CamConfig.track_off_phase``). An unlocked stroke's phase
    drifts from frame to frame, but u depends little on it once U, V, H are
    fitted, and every ``track_full_every``-th frame searches it again. The
    candidates' spread stays in sigma. Once the stream knows the drift of
    the phase (:mod:`~mmbvel.estimator._phase`), ``pieces`` are the
    stroke's at this frame's phase, and the sigmas a locked cam's.
    """
    cfg = config.stream
    tr = stream.track
    prev = stream.previous
    if stream.track_left <= 0 or tr.band != spectrum.band.rho_max or prev is None or not prev.valid:
        return None
    stream.track_left -= 1
    H0 = tr.H
    known_phase = pieces is not None
    if not known_phase:
        pieces = tr.pieces
    found, samples = fit.fine_fit((tr.U, tr.V, H0), pieces, spectrum.P, spectrum.band, tr.med, (),
                                  cfg.track_iterations, settle=cfg.track_settled, settle_shape=True)
    U, V, H = found.U, found.V, found.H
    if not (math.isfinite(U) and math.isfinite(V) and H > 1.0) or abs(H / H0 - 1.0) >= cfg.warm_h_tol \
            or found.last_shape_z >= cfg.track_settled:
        return None
    devn = found.deviance / max(found.n, 1)
    if found.deviance < config.fit.min_deviance or devn < cfg.track_min_deviance * tr.devn:
        return None
    u, v = vc * abs(U) / H, vc * V / H
    if u < cfg.track_min_u * vc or fit.not_a_modulation(samples, (U, V, H), pieces, vc):
        return None
    # (a frame the triangle fell back from is tracked with the cam's stroke: its sigmas and tests are the cam's)
    fallen_back = fit.stroke == TRIANGLE and tr.pieces is not None
    su, sv = fit.sigmas(found, vc, (0.0, 0.0) if known_phase else tr.stroke_var, searched=not known_phase,
                        cam=fallen_back)
    if not (math.isfinite(su) and math.isfinite(sv)):
        return None
    geometry, sigma_gamma = fit.geometry(U, V, H, u, su)
    # no ridge points this frame; the quality is the last full frame's, less as the V explains less
    result = replace(prev, u=float(u), v=float(v), sigma_u=float(su), sigma_v=float(min(sv, 2 * vc)),
                     quality=float(tr.quality * min(1.0, devn / tr.devn)), n_points=(0, 0), **geometry)
    turn = (samples, (U, V, H)) if (not fit.stroke.unlocked or known_phase) and not fallen_back else None
    return FitOutcome(result, sigma_gamma, tr.crawl, H, turn, tr._replace(U=U, V=V, H=H), pieces=pieces,
                      uvh=(U, V, H), devn=devn)
