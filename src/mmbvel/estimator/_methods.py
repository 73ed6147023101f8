"""The estimator's methods (paper Table II, plus this project's own), as objects in a registry.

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
    spectrum to every spectrum sample near both ridges
    (:mod:`mmbvel.estimator._fit`); its spectrum is the frame's periodic
    component's, with no window. The default: the most precise here
    (``mmbvel bench accuracy``), and the slowest: on a stream, where most
    frames are fitted from the last frame's V, about 1.5 times ``ridge``'s
    time (1.2-1.8 ms a 256 x 192 frame here); on a frame seen alone, with
    the ridge stage and the half-stroke search, 4-7 ms (``mmbvel bench
    speed``, docs/speed.md).

:data:`METHODS` holds the names (for argument parsers and loops),
:data:`METHOD_REGISTRY` the :class:`Method` objects by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal, get_args

import numpy as np

from . import _spectrum as S
from ._config import RidgeConfig
from ._profile import median

__all__ = ["MethodName", "Method", "METHODS", "METHOD_REGISTRY", "DEFAULT_METHOD", "get_method"]

MethodName = Literal["regression", "constrained", "weighted", "combined", "ridge", "spectral-fit"]


@dataclass(frozen=True)
class Method:
    """What one method does at each stage.

    Attributes
    ----------
    name : str
        Its name in :data:`METHODS`.
    constrained : bool
        The ridges are searched within the directions the previous
        estimate and the acceleration limits allow (eqs. 26-34).
    weighted : bool
        The paper's weights ``w_s w_p`` in the line fit (eq. 35).
    seeded : bool
        The ridges' directions are seeded from the angular profile and
        fitted robustly, with the checks for rivals and crawls (``ridge``,
        ``spectral-fit``).
    model_fit : bool
        ``spectral-fit``: the periodic component's spectrum (no window), its
        band following the frame's compression, a second chance beside a
        masked sharp line, ridges seeded from the profile when their points
        are too few, then the model fit.
    """

    name: MethodName
    constrained: bool = False
    weighted: bool = False
    seeded: bool = False
    model_fit: bool = False

    def margin(self, cfg: RidgeConfig) -> float:
        """The ridge points' noise margin: the seeded windows hold few false alarms, so a lower level keeps more."""
        return cfg.margin_ridge if self.seeded else cfg.margin_paper

    def fit_line(self, wx, wy, power, theta, beta_prev: float, cfg: RidgeConfig) -> tuple[float, float]:
        """A ridge's slope ``gamma`` and its standard error from its points.

        The seeded methods fit the direction robustly
        (:func:`robust_direction_fit`); the paper's fit a line through the
        origin (eq. 37), weighted by :func:`paper_weights` about
        ``beta_prev`` when ``weighted``.
        """
        if self.seeded:
            return robust_direction_fit(wx, wy, power, theta, cfg)
        weights = paper_weights(theta, power, beta_prev) if self.weighted else None
        return S.fit_ridge_line(wx, wy, weights)


_ALL = (
    Method("regression"),
    Method("constrained", constrained=True),
    Method("weighted", weighted=True),
    Method("combined", constrained=True, weighted=True),
    Method("ridge", seeded=True),
    Method("spectral-fit", seeded=True, model_fit=True),
)
#: the methods' names, in the paper's order, then this project's
METHODS: tuple[MethodName, ...] = tuple(m.name for m in _ALL)
assert METHODS == get_args(MethodName)
#: the :class:`Method` of each name
METHOD_REGISTRY = MappingProxyType({m.name: m for m in _ALL})
DEFAULT_METHOD: MethodName = "spectral-fit"


_RIDGE_DEFAULTS = RidgeConfig()


def get_method(name: str) -> Method:
    """The :class:`Method` called ``name``, or a ValueError listing the methods."""
    try:
        return METHOD_REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown method {name!r}; choose one of {', '.join(METHODS)}") from None


def paper_weights(theta: np.ndarray, power: np.ndarray, beta_prev: float) -> np.ndarray:
    """w = w_s * w_p (paper eq. 35, Fig. 11d)."""
    w_p = power / power.max()
    # angular distance (mod pi) from the direction pi/2 + beta that a rounded turn fills
    d = np.mod(theta - (math.pi / 2 + beta_prev) + math.pi / 2, math.pi) - math.pi / 2
    w_s = np.abs(d) / (math.pi / 2)
    return np.maximum(w_s * w_p, 1e-9)


def robust_direction_fit(wx, wy, power, theta, cfg: RidgeConfig = _RIDGE_DEFAULTS):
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
        s = 1.4826 * median(np.abs(r - median(r))) + 1e-6
        keep = np.abs(r) < 3.0 * s
        if np.count_nonzero(keep) < cfg.min_points:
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
    var = float(np.dot(wk * wk, r * r)) / (sw * sw) * n / max(n - 1, 1) * cfg.ring_correlation
    sigma_t = math.sqrt(var)
    c2 = math.cos(t_hat) ** 2
    return math.tan(t_hat), sigma_t / max(c2, 1e-12)
