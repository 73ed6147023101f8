"""Accuracy benchmark: render known velocities from real road photos, estimate, tabulate errors.

Reports what the paper's Tables II and IV report: mean and spread of the
velocity errors per method and per speed band, plus the fraction of frames
found valid, and checks the targets of the foundation issue for the default
method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..estimator import DEFAULT_METHOD, METHODS, Estimator
from ..sim import MotionState, SensorConfig, list_textures, load_texture, procedural_asphalt, render_frame

__all__ = ["AccuracyCase", "make_cases", "run_accuracy", "summarize", "format_report", "BANDS"]

BANDS = ((0, 20), (20, 40), (40, 60), (60, 80), (80, 100.0001))


@dataclass(frozen=True)
class AccuracyCase:
    """One short constant-velocity sequence to render and estimate."""

    texture: str
    u: float
    v: float
    half_stroke: float
    noise_sigma: float
    seed: int
    profile: str = "triangle"
    turn_fraction: float = 0.0
    phase: float = 0.0


def make_cases(
    *,
    textures=None,
    n_speeds: int = 20,
    u_range=(3.0, 100.0),
    v_max: float = 5.0,
    half_stroke_range=(20.0, 60.0),
    noise_sigma: float = 2.0,
    seed: int = 2017,
) -> list[AccuracyCase]:
    """Cases spread evenly over speed, randomly over lateral speed and stroke, for every texture; seeded."""
    rng = np.random.default_rng(seed)
    textures = list(textures) if textures is not None else list_textures() + ["procedural"]
    cases = []
    for ti, tex in enumerate(textures):
        # evenly over the range, jittered within each step, so every band of Table IV is sampled alike
        edges = np.linspace(u_range[0], u_range[1], n_speeds + 1)
        for lo, hi in zip(edges[:-1], edges[1:]):
            cases.append(
                AccuracyCase(
                    texture=tex,
                    u=float(rng.uniform(lo, hi)),
                    v=float(rng.uniform(-v_max, v_max)),
                    half_stroke=float(rng.uniform(*half_stroke_range)),
                    noise_sigma=noise_sigma,
                    seed=int(rng.integers(2**31)),
                )
            )
    return cases


def run_accuracy(cases, *, vc: float = 25.0, methods=METHODS, frames_per_case: int = 3, fps: float = 30.0, progress=None):
    """Render every case and estimate it with every method.

    Each case is ``frames_per_case`` consecutive frames at ``fps`` (so the
    constrained methods see a previous frame); every frame is scored.

    Returns
    -------
    records : list of dict
        One per (case, frame, method): true and estimated u, v, validity.
    """
    textures = {}
    records = []
    it = progress(cases) if progress else cases
    for case in it:
        if case.texture not in textures:
            textures[case.texture] = (
                procedural_asphalt(seed=7) if case.texture == "procedural" else load_texture(case.texture)
            )
        tex = textures[case.texture]
        sensor = SensorConfig(
            vc=vc,
            noise_sigma=case.noise_sigma,
            profile=case.profile,
            turn_fraction=case.turn_fraction,
            phase=case.phase,
        ).with_half_stroke(case.half_stroke)
        rng = np.random.default_rng(case.seed)
        ox, oy = rng.uniform(0, 1024, size=2)
        ests = {m: Estimator(vc, m, frame_interval=1.0 / fps) for m in methods}
        dx_frame = case.u / 3.6 * sensor.scale / fps  # ground travel between frames in px
        dy_frame = case.v / 3.6 * sensor.scale / fps
        for k in range(frames_per_case):
            motion = MotionState(u=case.u, v=case.v, origin=(ox - k * dx_frame, oy - k * dy_frame))
            frame = render_frame(tex, sensor, motion, rng=rng)
            for m, est in ests.items():
                r = est.estimate(frame)
                records.append(
                    dict(
                        method=m,
                        texture=case.texture,
                        u_true=case.u,
                        v_true=case.v,
                        half_stroke=case.half_stroke,
                        frame=k,
                        valid=r.valid,
                        u=r.u,
                        v=r.v,
                        sigma_u=r.sigma_u,
                        sigma_v=r.sigma_v,
                        error=r.error,
                    )
                )
    return records


def _stats(rows):
    n = len(rows)
    ok = [r for r in rows if r["valid"]]
    out = dict(n=n, valid=len(ok) / n if n else math.nan)
    if ok:
        eu = np.array([abs(r["u"] - r["u_true"]) for r in ok])
        ev = np.array([abs(r["v"] - r["v_true"]) for r in ok])
        pu = np.array([abs(r["u"] - r["u_true"]) / r["u_true"] * 100 for r in ok])
        out.update(
            eu_mean=float(eu.mean()),
            eu_std=float(eu.std()),
            eu_pct=float(pu.mean()),
            ev_mean=float(ev.mean()),
            ev_std=float(ev.std()),
            eu_max=float(eu.max()),
        )
    else:
        out.update(eu_mean=math.nan, eu_std=math.nan, eu_pct=math.nan, ev_mean=math.nan, ev_std=math.nan, eu_max=math.nan)
    return out


def summarize(records):
    """Statistics per method (Table II) and per method and speed band (Table IV)."""
    methods = sorted({r["method"] for r in records}, key=lambda m: METHODS.index(m) if m in METHODS else 99)
    per_method = {m: _stats([r for r in records if r["method"] == m]) for m in methods}
    per_band = {}
    for m in methods:
        for lo, hi in BANDS:
            rows = [r for r in records if r["method"] == m and lo <= r["u_true"] < hi]
            if rows:
                per_band[(m, lo, hi)] = _stats(rows)
    return per_method, per_band


def check_targets(per_band, per_method, method=DEFAULT_METHOD):
    """The foundation issue's accuracy targets for ``method``: list of (text, passed)."""
    checks = []
    for (m, lo, hi), s in per_band.items():
        if m != method:
            continue
        if lo >= 20:
            checks.append((f"u {lo:.0f}-{hi:.0f} km/h: mean |e_u| {s['eu_pct']:.2f} % <= 2.5 %", s["eu_pct"] <= 2.5))
        else:
            checks.append((f"u {lo:.0f}-{hi:.0f} km/h: mean |e_u| {s['eu_mean']:.2f} km/h <= 0.5", s["eu_mean"] <= 0.5))
    s = per_method[method]
    checks.append((f"all speeds: mean |e_v| {s['ev_mean']:.2f} km/h <= 0.83", s["ev_mean"] <= 0.83))
    return checks


def format_report(records, *, unit: str = "km/h") -> str:
    """Plain-text tables: per method (like Table II) and per speed band (like Table IV)."""
    per_method, per_band = summarize(records)
    lines = []
    lines.append("Per method (like paper Table II; paper: regression 1.61/1.38, constrained 1.38/1.05,")
    lines.append("weighted 0.98/0.90, combined 0.94/0.88 km/h mean/std of |e_u|)")
    lines.append(f"{'method':<12} {'frames':>6} {'valid%':>7} {'|e_u| mean':>10} {'std':>6} {'|e_u| %':>8} {'|e_v| mean':>10} {'std':>6}")
    for m, s in per_method.items():
        lines.append(
            f"{m:<12} {s['n']:>6d} {100 * s['valid']:>7.1f} {s['eu_mean']:>10.3f} {s['eu_std']:>6.3f} {s['eu_pct']:>8.2f} {s['ev_mean']:>10.3f} {s['ev_std']:>6.3f}"
        )
    lines.append("")
    lines.append(f"Per speed band (like paper Table IV), errors in {unit}")
    lines.append(f"{'method':<12} {'band':>8} {'frames':>6} {'valid%':>7} {'|e_u| mean':>10} {'std':>6} {'|e_u| %':>8} {'|e_v| mean':>10}")
    for (m, lo, hi), s in per_band.items():
        band = f"{lo:.0f}-{hi:.0f}"
        lines.append(
            f"{m:<12} {band:>8} {s['n']:>6d} {100 * s['valid']:>7.1f} {s['eu_mean']:>10.3f} {s['eu_std']:>6.3f} {s['eu_pct']:>8.2f} {s['ev_mean']:>10.3f}"
        )
    if DEFAULT_METHOD in per_method:
        lines.append("")
        lines.append(f"Targets for the default method ({DEFAULT_METHOD}):")
        for text, ok in check_targets(per_band, per_method):
            lines.append(f"  [{'PASS' if ok else 'FAIL'}] {text}")
    return "\n".join(lines)
