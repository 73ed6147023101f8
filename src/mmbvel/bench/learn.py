"""``mmbvel bench learn``: a stream learns its cam from its own frames, with no stroke given and no reference.

Each case is a sensor whose cam rounds its turns over a share of the stroke
period, locked to the exposure or drifting against it (or an ideal stroke).
A 20 s drive of it is rendered (:class:`~mmbvel.sim.DriveSimulator`, 256 x
192, noise 3, vc 25 km/h) and tracked twice through
:class:`~mmbvel.tracking.Tracker` as ``mmbvel track`` tracks a folder: with
no stroke given (the estimator learns the share and whether the cam is
locked, :mod:`mmbvel.estimator._learn`), and with the true stroke given. The
bench reports the share learnt after 10 s, the mean |u error| of the
filtered output over the drive's last half, each way, and what the learning
costs: the CPU time of the two runs over the same frames.

One drive's figures move with anything that changes which samples a fit
takes (a neutral change of the sample cache's tolerance moves a drive's
mean |u error| by 0.2 %), so a case can be run over several drives
(:func:`case_drives`: the same sensor and motion, other textures' and
noise's seeds); the table then gives each case's mean and range, and the
targets count drives.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

__all__ = ["LearnCase", "CASES", "TARGETS", "case_drives", "run_case", "format_learn"]

#: vc of every case, m/s (25 km/h)
VC = 25.0 / 3.6
FPS = 30.0
#: the targets: the share within 0.01 after 10 s, mean |u error| over the last half, the learning's cost
TARGETS = {"share": 0.01, "u_pct": 0.2, "cost_pct": 20.0}


@dataclass(frozen=True)
class LearnCase:
    """One sensor.

    Attributes
    ----------
    name : str
    share : float
        The cam's turn share (0: the ideal stroke).
    drift : float
        Periods the stroke's phase moves on from one frame to the next (0:
        locked to the exposure).
    scenario : str
        The built-in motion (:func:`~mmbvel.sim.scenario_motion`): ``"urban"``
        (8-14 m/s, turns) or ``"straight"`` (speed steps 6-25 m/s).
    texture : str
    seed : int
    """

    name: str
    share: float
    drift: float
    scenario: str = "urban"
    texture: str = "polyhaven_asphalt_02"
    seed: int = 0


CASES = (
    LearnCase("ideal", 0.0, 0.0, seed=9),
    LearnCase("locked-0.05", 0.05, 0.0, seed=14),
    LearnCase("locked-0.1", 0.1, 0.0, seed=5),
    LearnCase("locked-0.2", 0.2, 0.0, "straight", seed=11),
    LearnCase("unlocked-0.05", 0.05, 0.21, seed=12),
    LearnCase("unlocked-0.1", 0.1, 0.137, seed=5),
    LearnCase("unlocked-0.15", 0.15, 0.137, "straight", "polyhaven_asphalt_04", seed=6),
    LearnCase("unlocked-0.2", 0.2, 0.137, seed=13),
)


#: the seed step between a case's drives (:func:`case_drives`)
SEED_STEP = 1000


def case_drives(case: LearnCase, n: int) -> list[LearnCase]:
    """``n`` drives of ``case``'s sensor and motion: the case itself, then its seed plus 1000, 2000, ... (another
    draw of the texture and the noise)."""
    if n < 1:
        raise ValueError(f"a case needs at least one drive, got {n!r}")
    return [case] + [replace(case, seed=case.seed + SEED_STEP * k) for k in range(1, n)]


def render_case(case: LearnCase, *, duration: float = 20.0, shape=(192, 256), ground: str = "tiled"):
    """The case's drive: ``(frames, t, u, v, exposure)``, the truth (m/s) at each frame's time ``t``; ``ground``
    as :class:`~mmbvel.sim.DriveSimulator` takes it."""
    from ..sim import DriveSimulator, SensorConfig, load_texture, scenario_motion

    motion = scenario_motion(case.scenario, duration=duration)
    cam = case.share > 0
    sensor = SensorConfig(vc=VC, speed_unit="m/s", shape=tuple(shape), noise_sigma=3.0,
                          profile="cam" if cam else "triangle", turn_fraction=case.share).with_half_stroke(
        40.0 * shape[1] / 256)
    sim = DriveSimulator(motion, load_texture(case.texture, seed=case.seed), sensor, fps=FPS, seed=case.seed,
                         yaw_threshold_px=2.0, phase_drift=case.drift if cam else 0.0, ground=ground)
    n = int(round(duration * FPS))
    frames = [f.frame for f in sim.frames(0, n)]
    t = np.arange(n) / FPS
    u, v, _ = motion.at(t)
    return frames, t, u, v, sensor.exposure


def _true_stroke(case: LearnCase):
    from ..estimator import TRIANGLE, LockedCam, UnlockedCam

    if case.share == 0:
        return TRIANGLE
    return LockedCam(case.share) if case.drift == 0 else UnlockedCam(case.share)


def _track(frames, t, exposure, *, learn: bool, stroke=None):
    """Track the frames as ``mmbvel track`` does a folder; the rows, the estimator, its share learnt at 10 s and the
    run's CPU seconds."""
    from ..estimator import Estimator
    from ..tracking import Tracker, track_frames

    kw = {"learn_stroke": True} if learn else {"stroke": stroke}
    est = Estimator(VC, speed_unit="m/s", frame_interval=1.0 / FPS, **kw)
    tracker = Tracker(est, exposure=exposure)
    rows, at_10 = [], None
    start = time.process_time()
    for step in track_frames(tracker, ((float(tk), f, None) for tk, f in zip(t, frames))):
        rows.append(step.row)
        if at_10 is None and step.row.t >= 10.0 - 0.5 / FPS:
            at_10 = est.learnt_share
    return rows, est, at_10, time.process_time() - start


def _last_half_error(rows, t, u) -> tuple[float, float]:
    """Mean |u error| (% of u) over the valid rows of the drive's last half, and the share of valid rows there."""
    half = t >= t[-1] / 2
    e = [abs(r.u - uk) / uk for r, uk, h in zip(rows, u, half) if h and r.valid and uk > 0.5]
    return (100.0 * float(np.mean(e)) if e else math.nan), len(e) / max(int(half.sum()), 1)


def run_case(case: LearnCase, *, duration: float = 20.0, shape=(192, 256), ground: str = "tiled") -> dict:
    """Render one case (over ``ground``) and track it with the stroke learnt and with the true stroke; the figures
    of the table."""
    frames, t, u, v, exposure = render_case(case, duration=duration, shape=shape, ground=ground)
    rows, est, at_10, cpu = _track(frames, t, exposure, learn=True)
    true_rows, _, _, true_cpu = _track(frames, t, exposure, learn=False, stroke=_true_stroke(case))
    learnt = est.learnt_share
    share_10 = at_10.turn_share if at_10 is not None and at_10.turn_share is not None else math.nan
    u_err, valid = _last_half_error(rows, t, u)
    u_true, _ = _last_half_error(true_rows, t, u)
    drift = est.phase_drift
    return {
        "case": case.__dict__,
        "share_10s": share_10,
        "in_use_10s": bool(at_10 is not None and at_10.in_use),
        "share_final": learnt.turn_share,
        "sigma_final": learnt.sigma,
        "unlocked": learnt.unlocked,
        "drift": drift.delta if drift is not None and drift.learnt else None,
        "u_pct": u_err,
        "u_pct_true_stroke": u_true,
        "valid_last_half": valid,
        "cpu_ms": 1e3 * cpu / len(frames),
        "cpu_ms_true_stroke": 1e3 * true_cpu / len(frames),
        "cost_pct": 100.0 * (cpu / true_cpu - 1.0),
    }


def _share_error(r) -> float:
    """The share the frames were fitted with at 10 s less the cam's (0 while the triangle stands)."""
    return (r["share_10s"] if r["in_use_10s"] else 0.0) - r["case"]["share"]


def format_learn(results) -> str:
    """The bench's table, the targets and a verdict.

    ``results`` are :func:`run_case`'s, one a drive; drives of one case (the
    same name, :func:`case_drives`) make one row of their means, and a line
    under it with the range of the share's error and of u where there are
    several. The share and accuracy targets count drives; the cost target is
    the mean over every drive.
    """
    T = TARGETS
    groups: dict = {}
    for r in results:
        groups.setdefault(r["case"]["name"], []).append(r)
    several = any(len(g) > 1 for g in groups.values())
    lines = ["case            share  at 10 s  err     final  locked  drift   | u % learnt  true stroke | cost %",
             "-" * 100]
    ok = {"share": 0, "u": 0}
    for name, runs in groups.items():
        c = runs[0]["case"]
        errs = [_share_error(r) for r in runs]
        verdicts = [r["unlocked"] for r in runs]
        lock = {True: "no", False: "yes", None: "-"}[verdicts[0]] if len(set(verdicts)) == 1 else "mixed"
        drifts = [r["drift"] for r in runs if r["drift"] is not None]
        drift = f"{np.mean(drifts):.4f}" if drifts else "-"
        finals = [r["share_final"] if r["share_final"] is not None else math.nan for r in runs]
        u = [r["u_pct"] for r in runs]
        lines.append(f"{name:<15} {c['share']:5.2f} {_mean(r['share_10s'] for r in runs):8.3f} {np.mean(errs):+6.3f} "
                     f"{_mean(finals):9.3f}  {lock:<6} {drift:<7} | {_mean(u):10.3f} "
                     f"{_mean(r['u_pct_true_stroke'] for r in runs):12.3f} | "
                     f"{_mean(r['cost_pct'] for r in runs):+6.0f}")
        if len(runs) > 1:
            lines.append(f"{'':<15} {len(runs):>3} drives: err {min(errs):+.3f} .. {max(errs):+.3f}, "
                         f"u % learnt {min(u):.3f} .. {max(u):.3f}")
        ok["share"] += sum(abs(e) <= T["share"] for e in errs)
        ok["u"] += sum(x <= T["u_pct"] for x in u)
    n = len(results)
    of = f"{n} drives" if several else str(n)
    mean_cost = float(np.mean([r["cost_pct"] for r in results])) if n else math.nan
    lines += ["", "locked: the lock test's verdict (- before it is in). u %: mean |u error| of track's filtered output "
              "over the drive's last half; cost: CPU time with the learning against the true stroke given."
              + (" Rows: the means of a case's drives." if several else ""),
              "Targets:"]
    checks = [(f"share within {T['share']} after 10 s: {ok['share']} of {of}", ok["share"] == n),
              (f"mean |u error| over the last half <= {T['u_pct']} %: {ok['u']} of {of}", ok["u"] == n),
              (f"the learning's cost <= {T['cost_pct']:.0f} % on average (mean {mean_cost:+.0f} %)",
               mean_cost <= T["cost_pct"])]
    lines += [f"  [{'PASS' if good else 'FAIL'}] {text}" for text, good in checks]
    lines.append(f"verdict: {'PASS' if all(g for _, g in checks) else 'FAIL'}")
    return "\n".join(lines)


def _mean(values) -> float:
    v = [float(x) for x in values]
    return float(np.mean(v)) if v else math.nan
