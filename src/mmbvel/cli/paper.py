"""``mmbvel paper``: every table and figure of the paper recomputed, beside the published numbers, as a markdown report."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ._common import jsonable, progress

_HELP = """\
Recompute each result of Lee, Kim & Kim (2017) with this implementation and
write DIR/report.md with the PNG figures it shows: one section per result
(Fig. 8, Tables I-VI, Fig. 13, Figs. 25-27 and the optimal modulation speed
of eq. 22, tried), each a table "paper | this implementation | how it was
measured". The paper's numbers are quoted from its tables; everything else is
measured in the run, on simulated stand-ins for the paper's road experiments
(the report says so). Also writes DIR/report.json with the numbers.

The full run takes several minutes (single-threaded timings; the drives of
Table VI dominate); --quick runs small samples in about two minutes. The
seed fixes every random draw, so a run is reproducible; the report states
the seed, the versions, the machine and the wall time. Without matplotlib
the report is written without figures.

Exit status: 0 done, 2 bad arguments (e.g. DIR exists and is not empty:
pass --force to overwrite it).
"""


def add_parser(sub):
    p = sub.add_parser("paper", help="the paper's tables and figures recomputed, beside the published numbers",
                       description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", required=True, metavar="DIR", help="output folder for report.md, report.json and the figures")
    p.add_argument("--quick", action="store_true", help="small samples (about two minutes)")
    p.add_argument("--seed", type=int, default=2017, help="random seed (default 2017)")
    p.add_argument("--force", action="store_true", help="write into DIR even when it is not empty (files are replaced)")
    p.add_argument("--no-figures", action="store_true", help="write the report without figures")
    p.add_argument("--sections", nargs="+", metavar="NAME", default=None,
                   help="run only these sections (fig8 table1 accuracy table3 table5 fig13 table6 optimal_vc)")
    # a smaller knob than --quick, for the test suite: sample sizes and drives times SCALE (0 < SCALE <= 1)
    p.add_argument("--scale", type=float, default=1.0, help=argparse.SUPPRESS)
    p.set_defaults(run=run)
    return p


def _jsonable(x):
    return jsonable(x, skip=("curves", "series"))


def run(args) -> int:
    from ..report import SECTIONS, format_markdown, plot_figures, run_paper, settings_for
    from .main import UsageError

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {str(out)!r} is a file, not a folder")
    if out.is_dir() and any(out.iterdir()) and not args.force:
        raise UsageError(f"--out {str(out)!r} exists and is not empty; pass --force to overwrite its report")
    if not (0 < args.scale <= 1):
        raise UsageError(f"--scale must lie in (0, 1], got {args.scale!r}")
    sections = tuple(args.sections) if args.sections else SECTIONS
    bad = [s for s in sections if s not in SECTIONS]
    if bad:
        raise UsageError(f"unknown section(s) {', '.join(bad)}; choose from {', '.join(SECTIONS)}")
    settings = settings_for(quick=args.quick, seed=args.seed, scale=args.scale)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create --out {str(out)!r}: {exc}") from None
    print(f"mmbvel paper: {'quick' if args.quick else 'full'} run, seed {args.seed}, sections {' '.join(sections)} ...",
          file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    rep = run_paper(settings, progress=lambda it, desc="", total=None: progress(it, desc=desc, total=total),
                    sections=sections)
    notes, figures = [], {}
    if args.no_figures:
        notes.append("figures left out (--no-figures)")
    else:
        t = time.perf_counter()
        try:
            figures = plot_figures(rep, out)
        except ImportError as exc:
            notes.append(f"no figures: matplotlib is not installed ({exc}); `pip install mmbvel[plot]` adds them")
        rep.timings["figures"] = time.perf_counter() - t
    rep.wall_time_s = time.perf_counter() - t0
    (out / "report.md").write_text(format_markdown(rep, figures, notes=notes))
    (out / "report.json").write_text(json.dumps(_jsonable(rep.to_dict()), indent=1, allow_nan=False) + "\n")
    n_fig = sum(len(v) for v in figures.values())
    print(f"wrote {out / 'report.md'}, report.json and {n_fig} figure(s) in {rep.wall_time_s:.0f} s")
    return 0
