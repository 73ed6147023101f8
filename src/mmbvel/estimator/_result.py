"""The result of one frame's estimate."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class EstimateResult:
    """Velocity estimated from one frame.

    Attributes
    ----------
    u, v : float or None
        Longitudinal (>= 0) and lateral speed of the ground relative to the
        sensor, in the unit of vc. None when ``valid`` is False.
    sigma_u, sigma_v : float or None
        One-sigma uncertainty of u and v. ``spectral-fit`` (the default):
        the inverse Fisher information of its model fit, propagated to u
        and v and scaled by ``FitConfig.sigma_scale`` (an unlocked cam's
        ``CamConfig.sigma_scale``, the spread of its stroke candidates
        added), with floors for a crawl. The other methods: propagated from
        the spread of the ridge points about the fitted lines (paper eqs.
        13-20). sigma_v is at most 2 vc (unknown).
    m1, m2 : float or None
        Blur slopes dy/dx of the up- and return stroke (paper eq. 6).
    alpha, beta : float or None
        Half opening angle and bisector of the V in radians (eqs. 9-10);
        beta is the side-slip angle for an aligned mount.
    gamma1, gamma2 : float or None
        Slopes of the two ridge lines in the power spectrum,
        ``omega_y = gamma omega_x`` (``gamma = -1/m``).
    quality : float
        0 (no usable ridge) to 1 (strong, sharp ridges on both strokes).
    valid : bool
        False when the frame holds no usable modulated blur; then the
        numbers are None and ``error`` says why.
    error : str or None
        Why the frame is not valid.
    method : str
        The estimator that produced it.
    n_points : tuple of int
        Ridge points used for each line; (0, 0) for a spectral-fit frame of
        a stream fitted from the last frame's V without the ridge stage.
    """

    u: float | None
    v: float | None
    sigma_u: float | None
    sigma_v: float | None
    m1: float | None = None
    m2: float | None = None
    alpha: float | None = None
    beta: float | None = None
    gamma1: float | None = None
    gamma2: float | None = None
    quality: float = 0.0
    valid: bool = False
    error: str | None = None
    method: str = ""
    n_points: tuple[int, int] = (0, 0)

    @classmethod
    def invalid(cls, reason: str, method: str = "") -> EstimateResult:
        """A result that carries no numbers, only the reason."""
        return cls(u=None, v=None, sigma_u=None, sigma_v=None, valid=False, error=reason, method=method)

    @property
    def slip_angle(self) -> float | None:
        """Side-slip angle atan2(v, u) in radians, or None."""
        if not self.valid:
            return None
        return math.atan2(self.v, self.u)

    def to_dict(self) -> dict:
        """A JSON-ready dict; non-finite numbers become None."""
        d = asdict(self)
        for k, val in d.items():
            if isinstance(val, float) and not math.isfinite(val):
                d[k] = None
        d["n_points"] = list(self.n_points)
        return d


@dataclass(frozen=True)
class TurnCheck:
    """Whether a stream's frames look like a stroke whose turns are rounded (a cam), see ``Estimator.turn_check``.

    The default model is the image model's ideal stroke, which turns at
    once. A cam rounds its turns, and the ideal model then reads u about
    1-3 % fast with sigmas that do not cover it (docs/accuracy.md,
    mechanism). One frame cannot tell (the fit takes the rounding up into
    a shorter half-stroke), but a stream can: every
    ``TurnCheckConfig.every``-th frame's fit (30 by default) gets a score
    test for rounded turns, and their mean says more the more there are.

    Attributes
    ----------
    mean_z : float
        Mean of the checks' signed score statistics (nan before the first):
        an ideal stroke's streams gave -0.3 to +0.9 on the bundled photos,
        cams' mostly 1-6, more for longer turns (cams whose turns last under
        10 % of the period often read -0.1 to 0.7).
    checks : int
        Frames checked so far.
    rounded : bool
        True once the mean stands clearly above what ideal strokes give
        (at least 10 checks, and the mean above 0.9 by 2.5 of its standard
        errors, and above 1.2): then measure the turn share (``mmbvel calibrate-stroke``)
        and run the cam's model (``stroke="cam", turn_share=...``, or the
        share itself for a cam locked to the exposure). False says only
        that the evidence is not there (yet): short turns (under 10 % of the
        period) often go unflagged.
    """

    mean_z: float
    checks: int
    rounded: bool
