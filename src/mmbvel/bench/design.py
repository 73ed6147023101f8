"""Design benchmark: does ``mmbvel design`` predict the RMS error the default estimator makes?

For each texture and speed it runs the prediction as ``mmbvel design`` does
(its default frame count and seed), then measures the default estimator's
RMS error independently: other seeds (other positions on the texture, other
noise) and more frames. The ratio predicted / measured, for u and for v, is
summarised by its median and its worst (the largest of ratio and 1 / ratio)
per texture. The pure-bound prediction (the bound alone, efficiency 1) and
the per-speed RMS of the prediction's own frames are scored beside it.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..design import SensorDesign, predict

__all__ = ["DEFAULT_TEXTURES", "run_design_bench", "summarize_design", "format_design_report"]

#: photos of different grain and contrast, none used to tune the predictor
DEFAULT_TEXTURES = ("polyhaven_asphalt_01", "polyhaven_brushed_concrete", "skimage_gravel")


def run_design_bench(*, textures=DEFAULT_TEXTURES, speeds=tuple(range(10, 81, 10)), design: SensorDesign | None = None,
                     frames: int = 16, seed: int = 0, reference_frames: int = 48, reference_seed: int = 1_000_003,
                     v: float = 0.0, progress=None) -> list[dict]:
    """Predict and measure each (texture, speed); one record per pair.

    Returns
    -------
    records : list of dict
        ``texture, u, predicted_u, predicted_v, bound_u, bound_v, own_rms_u,
        own_rms_v, measured_u, measured_v, valid_share, measured_valid``
        and the seconds the prediction took (``seconds``, per texture).
    """
    design = design or SensorDesign()
    records = []
    items = list(textures)
    for tex in progress(items) if progress else items:
        p = predict(design, tex, speeds, v=v, frames=frames, seed=seed)
        ref = predict(design, tex, speeds, v=v, frames=reference_frames, seed=reference_seed)
        for a, b in zip(p.points, ref.points):
            records.append(dict(texture=tex, u=a.u, predicted_u=a.sigma_u, predicted_v=a.sigma_v, bound_u=a.crb_u,
                                bound_v=a.crb_v, own_rms_u=a.rms_u, own_rms_v=a.rms_v, measured_u=b.rms_u,
                                measured_v=b.rms_v, valid_share=a.valid_share, measured_valid=b.valid_share,
                                seconds=p.seconds))
    return records


def _ratio_stats(pred, meas) -> tuple[float, float]:
    r = np.asarray(pred, float) / np.asarray(meas, float)
    r = r[np.isfinite(r) & (r > 0)]
    if not r.size:
        return math.nan, math.nan
    worst = np.exp(np.abs(np.log(r)))
    return float(np.median(worst)), float(worst.max())


def summarize_design(records) -> dict:
    """Per texture and over all: median and worst factor between prediction and measurement.

    A factor is ``max(p / m, m / p)`` (1 is perfect). Keys per predictor:
    ``"predicted"`` (the default), ``"bound"`` (the bound alone),
    ``"own_rms"`` (the prediction's frames' own RMS, speed by speed).
    """
    out = {}
    groups = sorted({r["texture"] for r in records})
    for g in groups + ["all"]:
        rs = [r for r in records if g == "all" or r["texture"] == g]
        row = {}
        for name, key in (("predicted", "predicted"), ("bound", "bound"), ("own_rms", "own_rms")):
            for axis in ("u", "v"):
                med, worst = _ratio_stats([r[f"{key}_{axis}"] for r in rs], [r[f"measured_{axis}"] for r in rs])
                row[f"{name}_{axis}"] = (med, worst)
        row["n"] = len(rs)
        row["seconds"] = float(np.mean([r["seconds"] for r in rs]))
        out[g] = row
    return out


def format_design_report(records, *, frames: int, reference_frames: int, unit: str = "km/h") -> str:
    """The summary table: median / worst factor per texture, for u and v, per predictor."""
    s = summarize_design(records)
    lines = [f"Design prediction ({frames} frames a speed, seed 0) against the default estimator's RMS error on "
             f"{reference_frames} other frames a speed (other seeds); factor = max(pred/meas, meas/pred), "
             "median / worst over the speeds",
             f"{'texture':<28} {'n':>3} {'pred u':>12} {'pred v':>12} {'bound u':>12} {'bound v':>12} "
             f"{'own rms u':>12} {'own rms v':>12} {'s/run':>6}"]
    for g, row in s.items():
        cells = " ".join(f"{row[k][0]:>5.2f} / {row[k][1]:<4.2f}" for k in
                         ("predicted_u", "predicted_v", "bound_u", "bound_v", "own_rms_u", "own_rms_v"))
        lines.append(f"{g:<28} {row['n']:>3} {cells} {row['seconds']:>6.1f}")
    lines.append("")
    lines.append(f"{'texture':<28} {'u':>6} {'pred s_u':>9} {'meas':>8} {'bound':>8} {'pred s_v':>9} {'meas':>8} "
                 f"{'valid':>6}  ({unit})")
    for r in records:
        lines.append(f"{r['texture']:<28} {r['u']:>6.1f} {r['predicted_u']:>9.4f} {r['measured_u']:>8.4f} "
                     f"{r['bound_u']:>8.4f} {r['predicted_v']:>9.4f} {r['measured_v']:>8.4f} "
                     f"{100 * r['measured_valid']:>5.0f}%")
    ok = s["all"]["predicted_u"][0] <= 1.3 and s["all"]["predicted_v"][0] <= 1.3 and \
        s["all"]["predicted_u"][1] <= 2.0 and s["all"]["predicted_v"][1] <= 2.0
    lines.append("")
    lines.append(f"[{'PASS' if ok else 'FAIL'}] predicted sigma within 1.3 of the measured RMS in the median and 2 at "
                 "worst, for u and v")
    return "\n".join(lines)
