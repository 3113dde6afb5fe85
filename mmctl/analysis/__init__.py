"""Analysis layer: per-run measures (metrics.json), the paper's tables and figures.

* :mod:`mmctl.analysis.metrics` — :func:`compute_metrics` and the per-run measures;
* :mod:`mmctl.analysis.paper_tables` — the paper's Table 5 and headline figures;
* :mod:`mmctl.analysis.figures` / :mod:`mmctl.analysis.comparison_figures` — Figures 3, 5-9 / 10-19 (matplotlib, Agg canvas; imported
  lazily, so ``import mmctl.analysis`` does not load matplotlib);
* :mod:`mmctl.analysis.pipeline` — run a scenario and write its result folder.

Studies of many runs (the comparative study, its claims, Table 5 beside the paper's,
the report) are one layer up, in :mod:`mmctl.study`. A result folder is read with
:func:`mmctl.sim.results.load_result`; JSON goes through :func:`mmctl._io.to_jsonable`.
Definitions are in ``docs/notes/analysis.md``.
"""
from __future__ import annotations

from .metrics import (atomic_write_bytes, atomic_write_text, compute_metrics,
                      convergence_measures, write_metrics_json)
from .paper_tables import HEADLINE, STRATEGIES, TABLE5, canonical_strategy

_FIGURE_NAMES = ("save_run_figures", "save_comparison_figures", "fig03_graph",
                 "fig05_angle_tracking", "fig06_tracking_errors", "fig07_control_inputs",
                 "fig08_observer_errors", "fig09_critic_weights", "fig_convergence",
                 "fig_error_domain", "fig_control_inputs")

__all__ = [
    "compute_metrics", "convergence_measures", "write_metrics_json",
    "atomic_write_text", "atomic_write_bytes",
    "TABLE5", "STRATEGIES", "HEADLINE", "canonical_strategy", *_FIGURE_NAMES,
]


_COMPARISON_NAMES = {"save_comparison_figures", "fig_convergence", "fig_error_domain",
                     "fig_control_inputs"}


def __getattr__(name: str):
    if name in _FIGURE_NAMES:
        if name in _COMPARISON_NAMES:
            from . import comparison_figures as mod
        else:
            from . import figures as mod
        return getattr(mod, name)
    raise AttributeError(f"module 'mmctl.analysis' has no attribute {name!r}")
