"""Turn benchmark: does a steady turn lean the velocity that a stream reports?

Each case is a steady turn (u 5-60 m/s, a lateral acceleration a = w u of up
to 1.5 g, either way) seen by a sensor drawn from a spread of geometries (vc,
half-stroke, ground scale, texture), rendered twice, at +w and at -w, on the
same ground with the same noise. Every frame goes through a
:class:`~mmbvel.tracking.Tracker` with the camera's exposure and the frame's
yaw rate, as ``mmbvel track --exposure S --gyro G`` runs it, with no velocity
filter, so what is scored is the frame's own estimate after whatever the
tracker applies to it.

The score is the regression of the relative u error on
``G = w u T / (4 vc)``, the lean a single trail's bend through the turn's
field would give: a slope of 1 means the frames lean that way, 0 that the
turn does not change u. The pairing cancels the texture's own error in the
slope. Also reported: the slope on ``w m_c / u`` (m_c the stroke's centre,
:func:`mmbvel.sim.stroke_centre`), the lean a reference at the stroke's start
instead of its centre would give, and the same regressions for v (in m/s).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from ..estimator import Estimator
from ..sim import (
    MotionState,
    SensorConfig,
    list_textures,
    load_texture,
    render_frame,
    stroke_centre,
)
from ..tracking import Tracker

__all__ = ["TurnCase", "format_turn", "make_turn_cases", "run_turn", "summarize_turn"]

#: (vc m/s, ground scale px/m) pairs of the cases: the paper's 25 km/h at 1000 px/m, and faster strokes
GEOMETRIES = ((6.944, 1000.0), (10.0, 625.0), (10.0, 1000.0), (25.0, 1000.0))
TARGET_SLOPE = 0.2


@dataclass(frozen=True)
class TurnCase:
    """One steady turn, rendered at +w and -w."""

    texture: str
    u: float
    v: float
    lateral_accel: float
    vc: float
    scale: float
    half_stroke: float
    seed: int

    @property
    def yaw_rate(self) -> float:
        """The ground's turn rate in the image, rad/s, for the + frame."""
        return self.lateral_accel / self.u


def make_turn_cases(n_cases: int = 60, *, u_range=(5.0, 60.0), accel_max: float = 15.0, half_stroke_range=(20.0, 60.0),
                    textures=None, seed: int = 2017) -> list[TurnCase]:
    """Cases spread over speed, lateral acceleration, geometry and texture; seeded.

    Parameters
    ----------
    n_cases : int
        Number of turns (each is rendered at +w and -w).
    u_range : (float, float)
        Speeds, m/s, evenly spread.
    accel_max : float
        Largest lateral acceleration w u, m/s^2; each case's is uniform in
        [0.1, 1] of it.
    half_stroke_range : (float, float)
        Half-strokes, px.
    textures : list of str, optional
        Texture names; every bundled photo by default.
    seed : int
        Random seed.
    """
    if n_cases < 2:
        raise ValueError(f"n_cases must be at least 2, got {n_cases!r}")
    rng = np.random.default_rng([seed, 26])
    textures = list(textures) if textures is not None else list_textures()
    edges = np.linspace(u_range[0], u_range[1], n_cases + 1)
    cases = []
    for i, (lo, hi) in enumerate(itertools.pairwise(edges)):
        u = float(rng.uniform(lo, hi))
        vc, scale = GEOMETRIES[i % len(GEOMETRIES)]
        cases.append(TurnCase(texture=textures[i % len(textures)], u=u, v=float(rng.uniform(-0.05, 0.05) * u),
                              lateral_accel=float(rng.uniform(0.1, 1.0) * accel_max), vc=vc, scale=scale,
                              half_stroke=float(rng.uniform(*half_stroke_range)), seed=int(rng.integers(2**31))))
    return cases


def run_turn(cases, *, frames_per_case: int = 3, fps: float = 30.0, noise_sigma: float = 2.0, progress=None):
    """Render every case at +w and -w and track its frames; one record per frame.

    Returns
    -------
    records : list of dict
        Case settings, the sign of the turn, the tracker's raw u and v (image
        axes, m/s), validity, and the lean variables ``G`` and ``lever``.
    """
    textures = {}
    records = []
    for case in progress(cases) if progress else cases:
        if case.texture not in textures:
            textures[case.texture] = load_texture(case.texture)
        tex = textures[case.texture]
        sensor = SensorConfig(vc=case.vc, speed_unit="m/s", scale=case.scale,
                              noise_sigma=noise_sigma).with_half_stroke(case.half_stroke)
        T = sensor.exposure
        m_c = stroke_centre(sensor)
        origin = np.random.default_rng([case.seed, 0]).uniform(0, 2000, size=2)
        step = np.array([case.u, case.v]) * sensor.scale / fps
        for sign in (1.0, -1.0):
            w = sign * case.yaw_rate
            tracker = Tracker(Estimator(case.vc, speed_unit="m/s", frame_interval=1.0 / fps), velocity_filter=None,
                              exposure=T)
            for k in range(frames_per_case):
                ox, oy = origin - k * step
                motion = MotionState(u=case.u, v=case.v, yaw_rate=w, origin=(float(ox), float(oy)))
                frame = render_frame(tex, sensor, motion, rng=np.random.default_rng([case.seed, 1, k]))
                # the ground turns in the image at -(the vehicle's yaw rate) through the default mount
                row = tracker.process(k / fps, frame, -w)
                records.append({"seed": case.seed, "texture": case.texture, "u_true": case.u, "v_true": case.v,
                                "vc": case.vc, "scale": case.scale, "half_stroke": case.half_stroke, "exposure": T,
                                "yaw_rate": w, "lateral_accel": sign * case.lateral_accel, "sign": sign, "frame": k,
                                "valid": row.raw_u is not None, "u": row.raw_u, "v": row.raw_v,
                                "G": w * case.u * T / (4 * case.vc), "lever": w * m_c / case.u})
    return records


def _slope(x, y):
    """Least-squares slope of y on x with an intercept, and its standard error."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.size < 3 or np.ptp(x) == 0:
        return math.nan, math.nan
    A = np.vstack([x, np.ones_like(x)]).T
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    r = y - A @ coef
    cov = np.linalg.inv(A.T @ A) * (r @ r) / max(x.size - 2, 1)
    return float(coef[0]), float(math.sqrt(cov[0, 0]))


def summarize_turn(records) -> dict:
    """The regressions, and the errors, over the valid frames whose twin (same case, frame, other turn) is valid."""
    by_key = {}
    for r in records:
        by_key.setdefault((r["seed"], r["frame"]), []).append(r)
    rows = [r for pair in by_key.values() if len(pair) == 2 and all(p["valid"] for p in pair) for r in pair]
    n_pairs = len(rows) // 2
    out = {"frames": len(records), "valid": float(np.mean([r["valid"] for r in records])) if records else math.nan,
           "pairs": n_pairs}
    if n_pairs < 2:
        return out
    e_u = np.array([r["u"] / r["u_true"] - 1.0 for r in rows])
    e_v = np.array([r["v"] - r["v_true"] for r in rows])
    G = np.array([r["G"] for r in rows])
    lever = np.array([r["lever"] for r in rows])
    lat = np.array([abs(r["lateral_accel"]) for r in rows])
    slope_G = _slope(G, e_u)
    out.update(
        slope_G=slope_G, slope_lever=_slope(lever, e_u), slope_v_G=_slope(G, e_v),
        eu_pct=float(np.mean(np.abs(e_u)) * 100), ev_mps=float(np.mean(np.abs(e_v))),
        G_max_pct=float(np.max(np.abs(G)) * 100), lateral_accel_max=float(lat.max()),
        u_range=(float(min(r["u_true"] for r in rows)), float(max(r["u_true"] for r in rows))),
        passed=bool(abs(slope_G[0]) <= TARGET_SLOPE),
        resolved=bool(slope_G[1] <= TARGET_SLOPE / 2),
    )
    return out


def format_turn(summary: dict) -> str:
    """The summary as text, with the target."""
    lines = [(f"frames {summary['frames']}, valid {100 * summary['valid']:.1f} %, pairs (+w, -w both valid) "
              f"{summary['pairs']}")]
    if "slope_G" not in summary:
        lines.append("too few valid pairs for a regression")
        return "\n".join(lines)
    s, se = summary["slope_G"]
    lo, hi = summary["u_range"]
    verdict = "PASS" if summary["passed"] else "FAIL"
    if se > TARGET_SLOPE / 2:
        verdict += f" (not resolved: +- {se:.2f}; run more --cases)"
    lever, lever_se = summary["slope_lever"]
    sv, sv_se = summary["slope_v_G"]
    lines += [
        (f"u {lo:.1f}-{hi:.1f} m/s, lateral acceleration up to {summary['lateral_accel_max']:.1f} m/s^2, "
         f"w u T / (4 vc) up to {summary['G_max_pct']:.2f} %"),
        (f"u error on w u T / (4 vc) (a trail's bend):  slope {s:+.3f} +- {se:.3f}  "
         f"target |slope| <= {TARGET_SLOPE:g}: {verdict}"),
        f"u error on w m_c / u (the stroke's start as the reference):  slope {lever:+.3f} +- {lever_se:.3f}",
        f"v error (m/s) on w u T / (4 vc):  slope {sv:+.3f} +- {sv_se:.3f} m/s",
        f"mean |e_u| {summary['eu_pct']:.3f} %, mean |e_v| {summary['ev_mps']:.4f} m/s",
    ]
    return "\n".join(lines)
