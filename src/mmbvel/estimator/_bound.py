"""The Cramer-Rao bound of ``spectral-fit``'s model: its Fisher information at the true velocity.

``spectral-fit`` reports sigmas from the Fisher information of its Whittle
fit at the parameters it *found*; a design tool needs the same information
at the parameters that are *true*, on a frame whose truth is known (a
rendered one). This takes a frame through the estimator's own front end
(the periodic component's spectrum, the rings' medians), selects the samples
the fine stage would select about the true V, solves every radial group's
level and background by reweighted least squares at the true (U, V, H), and
returns the inverse of the information of (U, V, H) with the levels
profiled out (:func:`~mmbvel.estimator._score.profiled_score`'s Schur
complement), propagated to (u, v). A cam's turn share and phase may be
taken as unknown too (``free``): the bound of a sensor whose cam was never
calibrated. No sigma scale is applied: it is the bound the model allows,
not the estimator's report.
"""

from __future__ import annotations

import numpy as np

from . import _model as M
from . import _spectrum as S
from ._config import EstimatorConfig, default_config
from ._fit import SpectralFit
from ._frontend import FrontEnd
from ._methods import get_method
from ._stroke import TRIANGLE, Stroke, as_stroke

__all__ = ["FREE_PARAMETERS", "fisher_bound"]


class _BoundStage:
    """The front end and the sample selection of one frame size, kept between frames of that size."""

    def __init__(self, stroke: Stroke, config: EstimatorConfig):
        spec = get_method("spectral-fit")
        self.front_end = FrontEnd(spec, 0.03, 0.45, "opencv", "window", config.front_end)
        self.fit = SpectralFit(stroke, config)
        self.config = config
        self.shape = None

    def samples(self, frame, U: float, V: float, H: float):
        spectrum = self.front_end.spectrum(frame)
        if spectrum.invalid is not None:
            return None
        if self.front_end.shape != self.shape:
            self.shape = self.front_end.shape
            self.fit.prepare(self.shape, self.front_end.kernel_widths)
        P, band = spectrum.P, spectrum.band
        med = S.ring_medians(S.polar_spectrum(P, band.grid))
        # the fine stage's strips, about the true V
        return self.fit.selector.select(P, band, self.fit.fine_strips((U, V, H)), med)


#: the stroke's parameters the bound can take as unknown (estimated with the V)
FREE_PARAMETERS = ("share", "phase")
#: the central differences' half-steps of the model's change with each (share; phase in periods)
FREE_STEPS = {"share": 0.01, "phase": 0.005}


def fisher_bound(frame, vc: float, u: float, v: float, half_stroke: float, *, stroke=None, phase: float = 0.0,
                 free=(), rounds: int = 3, config: EstimatorConfig | None = None,
                 _stage: _BoundStage | None = None) -> np.ndarray:
    """Covariance of (u, v) at the Cramer-Rao bound of ``spectral-fit``'s model, for a frame of known velocity.

    Parameters
    ----------
    frame : ndarray
        A grey frame of the true motion (u, v), e.g. rendered by
        :func:`mmbvel.sim.render_frame`.
    vc : float
        Modulation speed; u, v in its unit.
    u, v : float
        The true velocity.
    half_stroke : float
        The true half-stroke ``vc T / 2`` in pixels.
    stroke : Stroke, str or float, optional
        The true stroke (as :class:`~mmbvel.Estimator`'s ``stroke``): the
        triangle by default; a locked cam's turn share for a cam; an
        :class:`~mmbvel.estimator.UnlockedCam` of known share for a cam not
        locked to the exposure, at ``phase``.
    phase : float
        The stroke's phase in the frame (periods, as
        :class:`mmbvel.sim.SensorConfig`'s), for an unlocked cam.
    free : sequence of str
        Stroke parameters not known to the estimator, estimated with the V
        (``"share"``, ``"phase"``: a cam whose turn share was never
        measured, a stroke not locked to the exposure): their information
        is profiled out too, from the model's change with each (central
        differences of 0.01 in the share, 0.005 periods in the phase). The
        bound of a sensor whose cam is not calibrated.
    rounds : int
        Rounds of reweighted least squares for the groups' levels.
    config : EstimatorConfig, optional

    Returns
    -------
    cov : ndarray, shape (2, 2)
        Covariance of (u, v) from the inverse Fisher information of
        (U, V, H) and the ``free`` parameters (Whittle's likelihood, every
        spectrum sample independent), the groups' levels and backgrounds
        profiled out; all NaN when the frame holds no spectrum or the
        information is singular.

    Notes
    -----
    ``U = H u / vc``, ``V = H v / vc`` (:mod:`mmbvel.estimator._model`), so
    ``d(u, v) / d(U, V, H) = vc / H [[1, 0, -U / H], [0, 1, -V / H]]``.

    Examples
    --------
    >>> from mmbvel.sim import SensorConfig, load_texture, render_frame
    >>> sensor = SensorConfig(vc=25.0, noise_sigma=2.0).with_half_stroke(40.0)
    >>> frame = render_frame(load_texture("polyhaven_asphalt_02"), sensor, u=40.0, rng=1)
    >>> cov = fisher_bound(frame, 25.0, 40.0, 0.0, 40.0)
    >>> bool(0 < cov[0, 0] ** 0.5 < 0.4)
    True
    """
    config = config or default_config()
    model = TRIANGLE if stroke is None else as_stroke(stroke, None)
    free = tuple(free)
    unknown = [f for f in free if f not in FREE_PARAMETERS]
    if unknown or len(set(free)) != len(free):
        raise ValueError(f"free takes each of {', '.join(FREE_PARAMETERS)} at most once, got {free!r}")
    share = float(model.turn_share or 0.0)
    if model.unlocked and model.turn_share is None:
        raise ValueError("the bound needs the true stroke: an unlocked cam with its turn share (UnlockedCam(share))")
    if not model.unlocked and phase != 0.0:
        raise ValueError("a phase other than 0 is an unlocked cam's: give stroke=UnlockedCam(share)")
    if "share" in free and share <= 0.0:
        raise ValueError("the share can be free only for a cam (a share > 0): the triangle's model does not change "
                         "to first order with the share")
    stage = _stage or _BoundStage(TRIANGLE if model.unlocked else model, config)
    H = float(half_stroke)
    U, V = H * u / vc, H * v / vc
    nan = np.full((2, 2), np.nan)
    samples = stage.samples(frame, U, V, H)
    if samples is None or samples.p.size < 10:
        return nan
    n_turn = config.cam.model_pieces
    pieces = M.stroke_pieces(phase, share, n_turn=n_turn) if model.unlocked else model.pieces(n_turn)
    pr = M._Problem(samples.p, samples.kx, samples.ky, samples.group, config.fit.groups, stage.fit._blur, pieces,
                    config.fit.clip)
    th = np.array([U, V, H], dtype=float)
    w = np.ones_like(pr.p)
    Mm = None
    for _ in range(max(rounds, 1)):
        _, G, dG, b, Mm, pc = pr.evaluate(th, w, Mm, True, with_nll=False)
        w = 1.0 / (Mm * Mm)
    rows = [dG]
    for name in free:
        step = FREE_STEPS[name]
        at = [(phase, share + sgn * step) if name == "share" else (phase + sgn * step, share) for sgn in (1, -1)]
        hi, lo = (pr.power(th, M.stroke_pieces(ph, sh, n_turn=n_turn), False)[0] for ph, sh in at)
        rows.append(((hi.astype(float) - lo) / (2.0 * step)).astype(np.float32)[None])
    info, _ = M._scoring(np.vstack(rows), G, b, w, (pc - Mm) * w, pr.starts)
    if free:
        try:
            Si = np.linalg.inv(info)[:3, :3]
        except np.linalg.LinAlgError:
            Si = None
        if Si is not None and not np.isfinite(Si).all():
            Si = None
    else:
        Si = M._inv3(info)
    if Si is None:
        return nan
    jac = vc / H * np.array([[1.0, 0.0, -U / H], [0.0, 1.0, -V / H]])
    return jac @ Si @ jac.T
