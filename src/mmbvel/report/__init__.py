"""The paper reproduced: each of its results recomputed on simulated stand-ins, beside the published numbers.

:func:`run_paper` runs the experiments (one typed result each),
:func:`format_markdown` writes the report, :func:`plot_figures` draws its
figures (needs matplotlib); the section registry :data:`REGISTRY` drives all
three. ``mmbvel paper`` chains them. The paper's numbers are quoted in the
``PAPER_*`` constants, each citing its table.

The parts: ``_quoted`` (the paper's numbers), ``_settings`` (sample sizes),
``_experiments`` (the experiments), ``_results`` (their typed results),
``_markdown`` (one formatter per section), ``_figures`` (one plotter per
section) and ``_sections`` (the registry, the run, the report).
"""

from ._experiments import (
    evaluate_drive,
    experiment_accuracy,
    experiment_fig8,
    experiment_fig13,
    experiment_optimal_vc,
    experiment_table1,
    experiment_table3,
    experiment_table5,
    experiment_table6,
    track_drive,
)
from ._quoted import (
    PAPER_TABLE_I,
    PAPER_TABLE_II,
    PAPER_TABLE_III,
    PAPER_TABLE_IV,
    PAPER_TABLE_V,
    PAPER_TABLE_VI,
    PAPER_VC_KMH,
)
from ._results import (
    AccuracyResult,
    DriveResult,
    DriveTrack,
    Fig8Result,
    Fig13Result,
    OptimalVcResult,
    Table1Result,
    Table3Result,
    Table5Result,
    Table6Result,
)
from ._sections import (
    REGISTRY,
    SECTIONS,
    PaperReport,
    Section,
    environment_info,
    format_markdown,
    plot_figures,
    run_paper,
)
from ._settings import PaperSettings, settings_for

__all__ = [
    "PAPER_TABLE_I",
    "PAPER_TABLE_II",
    "PAPER_TABLE_III",
    "PAPER_TABLE_IV",
    "PAPER_TABLE_V",
    "PAPER_TABLE_VI",
    "PAPER_VC_KMH",
    "REGISTRY",
    "SECTIONS",
    "Section",
    "PaperReport",
    "PaperSettings",
    "AccuracyResult",
    "DriveResult",
    "DriveTrack",
    "Fig8Result",
    "Fig13Result",
    "OptimalVcResult",
    "Table1Result",
    "Table3Result",
    "Table5Result",
    "Table6Result",
    "environment_info",
    "evaluate_drive",
    "experiment_accuracy",
    "experiment_fig8",
    "experiment_fig13",
    "experiment_optimal_vc",
    "experiment_table1",
    "experiment_table3",
    "experiment_table5",
    "experiment_table6",
    "format_markdown",
    "plot_figures",
    "run_paper",
    "settings_for",
    "track_drive",
]
