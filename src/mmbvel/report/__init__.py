"""The paper reproduced: each of its results recomputed on simulated stand-ins, beside the published numbers.

:func:`run_paper` runs the experiments (plain data back), :func:`format_markdown`
writes the report, :func:`plot_figures` draws its figures (needs matplotlib).
``mmbvel paper`` chains them. The paper's numbers are quoted in the
``PAPER_*`` constants, each citing its table.
"""

from ._paper import (
    PAPER_TABLE_I,
    PAPER_TABLE_II,
    PAPER_TABLE_III,
    PAPER_TABLE_IV,
    PAPER_TABLE_V,
    PAPER_TABLE_VI,
    PAPER_VC_KMH,
    SECTIONS,
    PaperReport,
    PaperSettings,
    environment_info,
    experiment_accuracy,
    experiment_fig8,
    experiment_fig13,
    experiment_optimal_vc,
    experiment_table1,
    experiment_table3,
    experiment_table5,
    experiment_table6,
    format_markdown,
    plot_figures,
    run_paper,
    settings_for,
)

__all__ = [
    "PAPER_TABLE_I",
    "PAPER_TABLE_II",
    "PAPER_TABLE_III",
    "PAPER_TABLE_IV",
    "PAPER_TABLE_V",
    "PAPER_TABLE_VI",
    "PAPER_VC_KMH",
    "SECTIONS",
    "PaperReport",
    "PaperSettings",
    "environment_info",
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
]
