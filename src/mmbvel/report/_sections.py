"""The section registry, and the run, the markdown and the figures it drives.

Each :class:`Section` names an experiment, its markdown formatter, its
figures and its shortfalls against the paper; :data:`REGISTRY` holds them in
the report's order. :func:`run_paper` runs the chosen sections into a
:class:`PaperReport`, :func:`format_markdown` writes it and
:func:`plot_figures` draws its figures, all three by walking the registry.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from . import _figures as fig
from . import _markdown as md
from ._experiments import (
    Textures,
    experiment_accuracy,
    experiment_fig8,
    experiment_fig13,
    experiment_optimal_vc,
    experiment_table1,
    experiment_table3,
    experiment_table5,
    experiment_table6,
)
from ._settings import PaperSettings

__all__ = ["Section", "REGISTRY", "SECTIONS", "PaperReport", "environment_info", "run_paper", "format_markdown",
           "plot_figures"]


@dataclass(frozen=True)
class Section:
    """One section of the report.

    Attributes
    ----------
    name : str
        What ``--sections`` calls it.
    run : callable
        ``run(settings, progress, textures) -> result``: the experiment.
    format : callable
        ``format(result, report) -> list of str``: the section's markdown lines.
    plot : callable, optional
        ``plot(result, settings, pyplot)``, yielding ``(file name, figure)`` pairs.
    shortfalls : callable, optional
        ``shortfalls(result) -> list of str``: where the result is worse than the paper.
    """

    name: str
    run: Callable
    format: Callable
    plot: Callable | None = None
    shortfalls: Callable | None = None


#: The report's sections, in its order: name -> :class:`Section`.
REGISTRY = {s.name: s for s in (
    Section("fig8", lambda st, progress, tex: experiment_fig8(st), md.format_fig8, fig.plot_fig8),
    Section("table1", lambda st, progress, tex: experiment_table1(st, progress), md.format_table1),
    Section("accuracy", lambda st, progress, tex: experiment_accuracy(st, progress), md.format_accuracy,
            fig.plot_accuracy, md.shortfalls_accuracy),
    Section("table3", experiment_table3, md.format_table3, fig.plot_table3, md.shortfalls_table3),
    Section("table5", experiment_table5, md.format_table5, None, md.shortfalls_table5),
    Section("fig13", experiment_fig13, md.format_fig13, fig.plot_fig13),
    Section("table6", lambda st, progress, tex: experiment_table6(st, progress), md.format_table6,
            fig.plot_table6, md.shortfalls_table6),
    Section("optimal_vc", experiment_optimal_vc, md.format_optimal_vc, fig.plot_optimal_vc),
)}

#: The names of the sections, in the report's order (what ``mmbvel paper --sections`` accepts).
SECTIONS = tuple(REGISTRY)


@dataclass
class PaperReport:
    """Every experiment's results, the settings and the run's facts (seed, versions, machine, wall time).

    ``results`` maps a section's name to its experiment's typed result, in
    the order they ran; ``timings`` maps it to its run time in s.
    """

    settings: PaperSettings
    results: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    environment: dict = field(default_factory=dict)
    wall_time_s: float = 0.0

    def to_dict(self) -> dict:
        """The data of ``report.json``: settings, environment, wall time, timings and each section's results."""
        return {"settings": asdict(self.settings), "environment": self.environment, "wall_time_s": self.wall_time_s,
                "timings_s": self.timings, "results": {name: r.to_dict() for name, r in self.results.items()}}


def environment_info() -> dict:
    """Versions of the package and its libraries, and the machine."""
    from ..bench.speed import machine_info

    info = machine_info()
    for mod in ("matplotlib", "tqdm"):
        try:
            info[mod] = __import__(mod).__version__
        except ImportError:
            info[mod] = "not installed"
    info["machine"] = platform.machine()
    return info


def run_paper(settings: PaperSettings, *, progress=None, sections=SECTIONS) -> PaperReport:
    """Run the experiments and collect them in a :class:`PaperReport`.

    Parameters
    ----------
    settings : PaperSettings
        From :func:`settings_for`.
    progress : callable, optional
        ``progress(iterable, desc=..., total=...)`` wraps each experiment's
        loop (a progress bar).
    sections : sequence of str
        Which of :data:`SECTIONS` to run, in this order.

    Returns
    -------
    PaperReport

    Examples
    --------
    >>> from mmbvel.report import settings_for
    >>> rep = run_paper(settings_for(quick=True, scale=0.1), sections=["fig8"])
    >>> list(rep.results), rep.results["fig8"].rows[0].vc_opt_eq22
    (['fig8'], 10.0)
    """
    t0 = time.perf_counter()
    rep = PaperReport(settings=settings, environment=environment_info())
    textures = Textures()
    for name in sections:
        if name not in REGISTRY:
            raise ValueError(f"unknown section {name!r}; choose from {', '.join(SECTIONS)}")
        t = time.perf_counter()
        rep.results[name] = REGISTRY[name].run(settings, progress, textures)
        rep.timings[name] = time.perf_counter() - t
    rep.wall_time_s = time.perf_counter() - t0
    return rep


def format_markdown(rep: PaperReport, figures: dict | None = None, *, notes=()) -> str:
    """The report as markdown: one section per result of the paper, each a table paper | this implementation | how.

    The sections come in the registry's order, each followed by its
    figures; a closing section lists where this implementation does worse
    than the paper.

    Parameters
    ----------
    rep : PaperReport
    figures : dict, optional
        Section name -> list of image file names (relative to the report) to show.
    notes : sequence of str
        Extra lines for the header (e.g. that matplotlib is missing).

    Returns
    -------
    str
    """
    figures = figures or {}
    lines = md.format_header(rep, notes)
    found = []
    for name, section in REGISTRY.items():
        if name not in rep.results:
            continue
        result = rep.results[name]
        lines += section.format(result, rep)
        for f in figures.get(name, []):
            lines += [f"![{name}]({f})", ""]
        if section.shortfalls is not None:
            found += section.shortfalls(result)
    lines += md.format_shortfalls(found)
    return "\n".join(lines) + "\n"


def plot_figures(rep: PaperReport, out_dir) -> dict:
    """Draw the report's figures as PNG files in ``out_dir``.

    Parameters
    ----------
    rep : PaperReport
    out_dir : str or path
        An existing folder.

    Returns
    -------
    dict
        Section name -> list of the file names written.

    Raises
    ------
    ImportError
        When matplotlib is not installed.
    """
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    made = {}
    for name, section in REGISTRY.items():
        if name not in rep.results or section.plot is None:
            continue
        for file_name, figure in section.plot(rep.results[name], rep.settings, plt):
            figure.tight_layout()
            figure.savefig(out / file_name, dpi=90)
            plt.close(figure)
            made.setdefault(name, []).append(file_name)
    return made
