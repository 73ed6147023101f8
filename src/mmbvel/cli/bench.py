"""``mmbvel bench``: benchmarks kept apart from the tests (accuracy now; speed to come)."""

from __future__ import annotations

import argparse
import json
import sys

from ._common import positive_float, progress

_HELP = """\
mmbvel bench accuracy: render frames of known velocity from every bundled real
road photo and a procedural asphalt (vc = 25 km/h, u evenly over 3-100 km/h,
v within +-5 km/h, half-strokes 20-60 px, noise sigma 2), estimate them with
every method and print the errors per method (like paper Table II) and per
speed band (like Table IV), with the targets for the default method.
"""


def add_parser(sub):
    from ..estimator import METHODS

    p = sub.add_parser("bench", help="benchmarks (accuracy)", description=_HELP,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    bsub = p.add_subparsers(dest="bench", metavar="BENCH")
    a = bsub.add_parser("accuracy", help="velocity errors per method and speed band", description=_HELP,
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    a.add_argument("--quick", action="store_true", help="a small sample (a few textures, fewer speeds)")
    a.add_argument("--speeds", type=int, default=20, help="speeds per texture, evenly over 3-100 km/h (default 20)")
    a.add_argument("--frames", type=int, default=3, help="consecutive frames per case (default 3)")
    a.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS, help="methods to compare (default all)")
    a.add_argument("--textures", nargs="+", help="texture names (default: all bundled plus procedural)")
    a.add_argument("--noise", type=float, default=2.0, help="noise sigma, 8-bit grey levels (default 2)")
    a.add_argument("--vc", type=positive_float("--vc"), default=25.0, help="modulation speed, km/h (default 25)")
    a.add_argument("--seed", type=int, default=2017, help="random seed (default 2017)")
    a.add_argument("--json", metavar="FILE", help="also write the per-frame records and summaries as JSON")
    a.set_defaults(run=run_accuracy)
    p.set_defaults(run=lambda args: (p.print_help(), 2)[1])
    return p


def run_accuracy(args) -> int:
    from ..bench.accuracy import check_targets, format_report, make_cases, run_accuracy, summarize
    from ..sim import list_textures
    from .main import UsageError

    textures = args.textures
    if textures:
        known = set(list_textures()) | {"procedural"}
        bad = [t for t in textures if t not in known]
        if bad:
            raise UsageError(f"unknown texture(s) {', '.join(bad)}; choose from {', '.join(sorted(known))}")
    n_speeds = args.speeds
    if args.quick:
        textures = textures or ["polyhaven_asphalt_02", "polyhaven_asphalt_floor", "skimage_gravel", "procedural"]
        n_speeds = min(n_speeds, 8)
    if n_speeds < 2 or args.frames < 1:
        raise UsageError("--speeds must be >= 2 and --frames >= 1")
    cases = make_cases(textures=textures, n_speeds=n_speeds, noise_sigma=args.noise, seed=args.seed)
    print(f"accuracy benchmark: {len(cases)} cases x {args.frames} frames, vc = {args.vc:g} km/h, noise sigma {args.noise:g}, seed {args.seed}", flush=True)
    records = run_accuracy(cases, vc=args.vc, methods=tuple(args.methods), frames_per_case=args.frames,
                           progress=lambda it: progress(it, desc="frames", total=len(cases)))
    print(format_report(records))
    if args.json:
        per_method, per_band = summarize(records)
        with open(args.json, "w") as fh:
            json.dump({"records": records, "per_method": per_method,
                       "per_band": [{"method": m, "lo": lo, "hi": hi, **s} for (m, lo, hi), s in per_band.items()]},
                      fh, indent=1, default=float)
        print(f"wrote {args.json}", file=sys.stderr)
    del check_targets
    return 0
