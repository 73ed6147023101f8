"""Accuracy benchmark: render known velocities from real road photos, estimate, tabulate errors.

Reports what the paper's Tables II and IV report (mean and spread of the
velocity errors per method and per speed band) plus validity, the share of
frames valid but wrong (:func:`is_wrong`), slip-angle error, and whether the
reported sigmas are honest (coverage), for several scenarios:

``ideal``      ideal triangle stroke, noise sigma 2
``mechanism``  cam turn rounded over 5-20 % of the exposure, random stroke phase, noise 2-6
``markings``   painted lines, a doubled centre line, zebra stripes, cracks, a manhole cover
``crawl``      standstill and crawling, u from 0 to 3 km/h
``roll``       roll vibration within the exposure (paper Fig. 13: u = 30 km/h, 0.3-2.7 deg,
               600-11 400 r/min)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..estimator import DEFAULT_METHOD, METHODS, Estimator
from ..evaluation import sigma_coverage
from ..sim import MotionState, SensorConfig, list_textures, load_texture, procedural_asphalt, render_frame
from ..sim._features import FEATURES, add_feature

__all__ = [
    "AccuracyCase",
    "SCENARIOS",
    "BANDS",
    "make_cases",
    "run_accuracy",
    "is_wrong",
    "summarize",
    "check_targets",
    "format_report",
]

BANDS = ((0, 20), (20, 40), (40, 60), (60, 80), (80, 100.0001))
SCENARIOS = ("ideal", "mechanism", "markings", "crawl", "roll")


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
    feature: str | None = None
    roll_amplitude_deg: float = 0.0
    roll_frequency_hz: float = 0.0
    scenario: str = "ideal"


def make_cases(
    *,
    scenario: str = "ideal",
    textures=None,
    n_speeds: int = 20,
    u_range=(3.0, 100.0),
    v_max: float = 5.0,
    half_stroke_range=(20.0, 60.0),
    noise_sigma: float = 2.0,
    seed: int = 2017,
) -> list[AccuracyCase]:
    """Cases of one scenario, evenly over speed and randomly over the rest, for every texture; seeded.

    Parameters
    ----------
    scenario : str
        One of :data:`SCENARIOS`.
    textures : list of str, optional
        Texture names; every bundled photo plus ``"procedural"`` by default.
    n_speeds : int
        Speeds per texture (spread evenly over ``u_range``; crawl uses 0-3).
    """
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; choose one of {', '.join(SCENARIOS)}")
    rng = np.random.default_rng([seed, SCENARIOS.index(scenario)])
    textures = list(textures) if textures is not None else list_textures() + ["procedural"]
    cases = []
    lo_u, hi_u = (0.0, 3.0) if scenario == "crawl" else u_range
    edges = np.linspace(lo_u, hi_u, n_speeds + 1)
    for ti, tex in enumerate(textures):
        for j, (lo, hi) in enumerate(zip(edges[:-1], edges[1:])):
            kw = dict(
                texture=tex,
                u=float(rng.uniform(lo, hi)),
                v=float(rng.uniform(-v_max, v_max)),
                half_stroke=float(rng.uniform(*half_stroke_range)),
                noise_sigma=noise_sigma,
                seed=int(rng.integers(2**31)),
                scenario=scenario,
            )
            if scenario == "crawl" and j == 0:
                kw["u"] = 0.0  # exact standstill once per texture
            if scenario == "mechanism":
                kw.update(profile="cam", turn_fraction=float(rng.uniform(0.05, 0.2)), phase=float(rng.uniform(0, 1)),
                          noise_sigma=float(rng.uniform(2.0, 6.0)))
            elif scenario == "markings":
                kw.update(feature=FEATURES[(ti * n_speeds + j) % len(FEATURES)])
            elif scenario == "roll":
                kw.update(u=30.0, v=0.0, roll_amplitude_deg=float(rng.uniform(0.3, 2.7)),
                          roll_frequency_hz=float(rng.uniform(600, 11400) / 60.0))
            cases.append(AccuracyCase(**kw))
    return cases


def run_accuracy(cases, *, vc: float = 25.0, methods=METHODS, frames_per_case: int = 3, fps: float = 30.0, progress=None,
                 stroke=None, calibrated_turn: bool = False):
    """Render every case and estimate it with every method.

    Each case is ``frames_per_case`` consecutive frames at ``fps`` (so the
    constrained methods see a previous frame); every frame is scored.
    ``stroke`` is the stroke model ``spectral-fit`` assumes (see
    :class:`~mmbvel.Estimator`): ``"cam"`` for a sensor known to have a
    cam, or the Estimator's keyword arguments ``{"stroke": ..., "turn_share":
    ...}``. With ``calibrated_turn`` (and ``stroke="cam"``) it is given each
    case's turn share, as a cam whose turn profile was measured.

    Returns
    -------
    records : list of dict
        One per (case, frame, method): true and estimated u, v, sigmas, validity.
    """
    textures = {}
    records = []
    it = progress(cases) if progress else cases
    for case in it:
        kw = dict(stroke) if isinstance(stroke, dict) else {"stroke": stroke}
        if calibrated_turn and kw["stroke"] == "cam":
            kw["turn_share"] = case.turn_fraction
        ests = {m: Estimator(vc, m, frame_interval=1.0 / fps, **(kw if m == "spectral-fit" else {})) for m in methods}
        for k, frame in enumerate(case_frames(case, vc=vc, frames=frames_per_case, fps=fps, textures=textures)):
            for m, est in ests.items():
                r = est.estimate(frame)
                records.append(
                    dict(
                        scenario=case.scenario,
                        method=m,
                        texture=case.texture,
                        feature=case.feature,
                        u_true=case.u,
                        v_true=case.v,
                        half_stroke=case.half_stroke,
                        frame=k,
                        valid=r.valid,
                        u=r.u,
                        v=r.v,
                        sigma_u=r.sigma_u,
                        sigma_v=r.sigma_v,
                        quality=r.quality,
                        error=r.error,
                    )
                )
    return records


def case_frames(case: AccuracyCase, *, vc: float = 25.0, frames: int = 3, fps: float = 30.0, textures=None):
    """The ``frames`` consecutive frames of ``case`` at ``fps`` (8-bit grey arrays), rendered as :func:`run_accuracy`
    renders them; ``textures`` (a dict) keeps the textures for the next cases."""
    textures = {} if textures is None else textures
    key = (case.texture, case.feature, case.seed if case.feature else 0)
    if key not in textures:
        base = procedural_asphalt(seed=7) if case.texture == "procedural" else load_texture(case.texture)
        textures[key] = add_feature(base, case.feature, seed=case.seed) if case.feature else base
    tex = textures[key]
    sensor = SensorConfig(
        vc=vc,
        noise_sigma=case.noise_sigma,
        profile=case.profile,
        turn_fraction=case.turn_fraction,
        phase=case.phase,
    ).with_half_stroke(case.half_stroke)
    rng = np.random.default_rng(case.seed)
    if case.feature:
        # look at the feature: it is drawn about the texture's centre
        th, tw = tex.shape
        ox, oy = tw / 2 - 128 + rng.uniform(-40, 40), th / 2 - 96 + rng.uniform(-40, 40)
    else:
        ox, oy = rng.uniform(0, 1024, size=2)
    dx_frame = case.u / 3.6 * sensor.scale / fps  # ground travel between frames in px
    dy_frame = case.v / 3.6 * sensor.scale / fps
    for k in range(frames):
        motion = MotionState(
            u=case.u, v=case.v, origin=(ox - k * dx_frame, oy - k * dy_frame),
            roll_amplitude_deg=case.roll_amplitude_deg, roll_frequency_hz=case.roll_frequency_hz,
            roll_phase=float(rng.uniform(0, 2 * np.pi)),
        )
        yield render_frame(tex, sensor, motion, rng=rng)


def is_wrong(u: float, u_true: float) -> bool:
    """Whether an estimate of u is wrong: off by more than 5 % of u, or by more than 1 km/h below 20 km/h."""
    return abs(u - u_true) > (1.0 if u_true < 20.0 else 0.05 * u_true)


def _stats(rows):
    n = len(rows)
    ok = [r for r in rows if r["valid"]]
    nan = math.nan
    out = dict(n=n, valid=len(ok) / n if n else nan,
               wrong=sum(is_wrong(r["u"], r["u_true"]) for r in ok) / n if n else nan)
    keys = ("eu_mean", "eu_std", "eu_pct", "ev_mean", "ev_std", "eu_max", "slip_deg", "cover_u", "cover_v", "sigma_u_pct",
            "cover1_u", "cover3_u", "ratio_u", "cover1_v", "cover3_v", "ratio_v")
    out.update({k: nan for k in keys})
    if not ok:
        return out
    u = np.array([r["u"] for r in ok])
    ut = np.array([r["u_true"] for r in ok])
    v = np.array([r["v"] for r in ok])
    vt = np.array([r["v_true"] for r in ok])
    su = np.array([r["sigma_u"] for r in ok])
    sv = np.array([r["sigma_v"] for r in ok])
    eu, ev = np.abs(u - ut), np.abs(v - vt)
    moving = ut > 0
    slip = np.degrees(np.abs(np.arctan2(v, u) - np.arctan2(vt, ut)))
    out.update(
        eu_mean=float(eu.mean()),
        eu_std=float(eu.std()),
        eu_pct=float((eu[moving] / ut[moving] * 100).mean()) if moving.any() else nan,
        ev_mean=float(ev.mean()),
        ev_std=float(ev.std()),
        eu_max=float(eu.max()),
        slip_deg=float(slip[moving].mean()) if moving.any() else nan,
        sigma_u_pct=float(np.median(su[moving] / ut[moving] * 100)) if moving.any() else nan,
    )
    for axis, e, sg in (("u", eu, su), ("v", ev, sv)):
        c = sigma_coverage(e, sg)
        out.update({f"cover1_{axis}": c["within"][1.0], f"cover_{axis}": c["within"][2.0],
                    f"cover3_{axis}": c["within"][3.0], f"ratio_{axis}": c["median_ratio"]})
    return out


def summarize(records):
    """Statistics per (scenario, method) and per (scenario, method, speed band).

    Returns
    -------
    per_method : dict
        ``{(scenario, method): stats}`` over all speeds, plus
        ``(scenario, method, "fast")`` over u >= 20 and
        ``(scenario, method, "slow")`` over u < 20.
    per_band : dict
        ``{(scenario, method, lo, hi): stats}``.
    """
    def order(m):
        return METHODS.index(m) if m in METHODS else 99

    scen = [s for s in SCENARIOS if any(r["scenario"] == s for r in records)]
    per_method, per_band = {}, {}
    for sc in scen:
        rs = [r for r in records if r["scenario"] == sc]
        for m in sorted({r["method"] for r in rs}, key=order):
            rm = [r for r in rs if r["method"] == m]
            per_method[(sc, m)] = _stats(rm)
            fast = [r for r in rm if r["u_true"] >= 20]
            slow = [r for r in rm if r["u_true"] < 20]
            if fast:
                per_method[(sc, m, "fast")] = _stats(fast)
            if slow:
                per_method[(sc, m, "slow")] = _stats(slow)
            if sc in ("ideal", "mechanism", "markings"):
                for lo, hi in BANDS:
                    rows = [r for r in rm if lo <= r["u_true"] < hi]
                    if rows:
                        per_band[(sc, m, lo, hi)] = _stats(rows)
    return per_method, per_band


def check_targets(per_method, method=DEFAULT_METHOD):
    """The accuracy targets for ``method``: list of (scenario, text, passed).

    The paper-level targets on ``ideal``, and the precision targets on
    every scenario.
    """
    out = []

    def get(sc, part=None):
        return per_method.get((sc, method) if part is None else (sc, method, part))

    s_f, s_s, s_a = get("ideal", "fast"), get("ideal", "slow"), get("ideal")
    if s_a:
        if s_f:
            out.append(("ideal", f"paper level: u >= 20: mean |e_u| {s_f['eu_pct']:.2f} % <= 2.5 %", s_f["eu_pct"] <= 2.5))
            out.append(("ideal", f"u >= 20: mean |e_u| {s_f['eu_pct']:.2f} % <= 0.5 %", s_f["eu_pct"] <= 0.5))
            out.append(("ideal", f"u >= 20: slip angle error {s_f['slip_deg']:.3f} deg <= 0.15", s_f["slip_deg"] <= 0.15))
            out.append(("ideal", f"u >= 20: median sigma_u {s_f['sigma_u_pct']:.2f} % of u < 1 %", s_f["sigma_u_pct"] < 1.0))
        if s_s:
            out.append(("ideal", f"paper level: u < 20: mean |e_u| {s_s['eu_mean']:.2f} km/h <= 0.5", s_s["eu_mean"] <= 0.5))
            out.append(("ideal", f"u < 20: mean |e_u| {s_s['eu_mean']:.3f} km/h <= 0.2", s_s["eu_mean"] <= 0.2))
        out.append(("ideal", f"paper level: mean |e_v| {s_a['ev_mean']:.2f} km/h <= 0.83", s_a["ev_mean"] <= 0.83))
        out.append(("ideal", f"mean |e_v| {s_a['ev_mean']:.3f} km/h <= 0.3", s_a["ev_mean"] <= 0.3))
        out.append(("ideal", f"valid {100 * s_a['valid']:.1f} % >= 98 %", s_a["valid"] >= 0.98))
        out.append(("ideal", f"coverage |e_u| <= 2 sigma_u: {100 * s_a['cover_u']:.1f} % >= 90 %", s_a["cover_u"] >= 0.9))
    m_f, m_s, m_a = get("mechanism", "fast"), get("mechanism", "slow"), get("mechanism")
    if m_a:
        if m_f:
            out.append(("mechanism", f"u >= 20: mean |e_u| {m_f['eu_pct']:.2f} % <= 1.0 %", m_f["eu_pct"] <= 1.0))
        if m_s:
            out.append(("mechanism", f"u < 20: mean |e_u| {m_s['eu_mean']:.3f} km/h <= 0.3", m_s["eu_mean"] <= 0.3))
        out.append(("mechanism", f"mean |e_v| {m_a['ev_mean']:.3f} km/h <= 0.4", m_a["ev_mean"] <= 0.4))
        out.append(("mechanism", f"coverage |e_u| <= 2 sigma_u: {100 * m_a['cover_u']:.1f} % >= 90 %", m_a["cover_u"] >= 0.9))
    k_f = get("markings", "fast")
    if k_f:
        out.append(("markings", f"u >= 20: mean |e_u| {k_f['eu_pct']:.2f} % <= 1.0 %", k_f["eu_pct"] <= 1.0))
    c_a = get("crawl")
    if c_a:
        out.append(("crawl", f"u 0-3 km/h: mean |e_u| {c_a['eu_mean']:.3f} km/h <= 0.2", c_a["eu_mean"] <= 0.2))
    return out


def format_report(records, *, unit: str = "km/h", stroke=None) -> str:
    """Plain-text tables per scenario: per method (like paper Table II) and per speed band (like Table IV)."""
    per_method, per_band = summarize(records)
    lines = []
    head = (f"{'method':<12} {'frames':>6} {'valid%':>7} {'wrong%':>6} {'|e_u| mean':>10} {'std':>6} {'|e_u| %':>8} "
            f"{'|e_v| mean':>10} {'std':>6} {'slip deg':>8} {'cov_u%':>6} {'cov_v%':>6} {'med s_u%':>8}")
    for sc in SCENARIOS:
        keys = [k for k in per_method if k[0] == sc and len(k) == 2]
        if not keys:
            continue
        lines.append(f"== scenario: {sc} ==")
        if sc == "ideal":
            lines.append("Per method (like paper Table II; paper: regression 1.61/1.38, constrained 1.38/1.05,")
            lines.append("weighted 0.98/0.90, combined 0.94/0.88 km/h mean/std of |e_u|)")
        lines.append(head)
        for k in keys:
            s = per_method[k]
            lines.append(
                f"{k[1]:<12} {s['n']:>6d} {100 * s['valid']:>7.1f} {100 * s['wrong']:>6.2f} {s['eu_mean']:>10.3f} "
                f"{s['eu_std']:>6.3f} {s['eu_pct']:>8.2f} {s['ev_mean']:>10.3f} {s['ev_std']:>6.3f} {s['slip_deg']:>8.3f} "
                f"{100 * s['cover_u']:>6.1f} {100 * s['cover_v']:>6.1f} {s['sigma_u_pct']:>8.2f}"
            )
        lines.append("")
        lines.append("Sigmas: share of valid frames with |error| <= 1, 2, 3 sigma (68.3, 95.4, 99.7 % for a Gaussian) "
                     "and the median |error| / sigma (0.67)")
        lines.append(f"{'method':<12} {'u 1s%':>6} {'2s%':>6} {'3s%':>6} {'med':>5}   {'v 1s%':>6} {'2s%':>6} {'3s%':>6} "
                     f"{'med':>5}")
        for k in keys:
            s = per_method[k]
            lines.append(
                f"{k[1]:<12} {100 * s['cover1_u']:>6.1f} {100 * s['cover_u']:>6.1f} {100 * s['cover3_u']:>6.1f} "
                f"{s['ratio_u']:>5.2f}   {100 * s['cover1_v']:>6.1f} {100 * s['cover_v']:>6.1f} "
                f"{100 * s['cover3_v']:>6.1f} {s['ratio_v']:>5.2f}"
            )
        bands = [k for k in per_band if k[0] == sc]
        if bands:
            lines.append("")
            lines.append(f"Per speed band (like paper Table IV), errors in {unit}")
            lines.append(f"{'method':<12} {'band':>8} {'frames':>6} {'valid%':>7} {'wrong%':>6} {'|e_u| mean':>10} {'std':>6} "
                         f"{'|e_u| %':>8} {'|e_v| mean':>10}")
            for k in bands:
                s = per_band[k]
                band = f"{k[2]:.0f}-{k[3]:.0f}"
                lines.append(
                    f"{k[1]:<12} {band:>8} {s['n']:>6d} {100 * s['valid']:>7.1f} {100 * s['wrong']:>6.2f} "
                    f"{s['eu_mean']:>10.3f} {s['eu_std']:>6.3f} "
                    f"{s['eu_pct']:>8.2f} {s['ev_mean']:>10.3f}"
                )
        lines.append("")
    checks = check_targets(per_method)
    if checks:
        model = "" if stroke is None else f", stroke model {stroke}"
        lines.append(f"Targets for the default method ({DEFAULT_METHOD}{model}):")
        for sc, text, ok in checks:
            lines.append(f"  [{'PASS' if ok else 'FAIL'}] {sc}: {text}")
    return "\n".join(lines)
