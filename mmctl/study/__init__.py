"""The study layer: studies made of many runs (above analysis, below cli).

It may import :mod:`mmctl.analysis`, :mod:`mmctl.sim` and :mod:`mmctl.control`;
nothing below it imports it. One module per job:

* :mod:`mmctl.study.strategies` — strategy names, labels, overrides, the scenario specs;
* :mod:`mmctl.study.runner` — running the runs (:func:`~mmctl.study.runner.run_tasks`,
  the one place that owns the process pool);
* :mod:`mmctl.study.divergence` — why a run stopped, the full-rate re-simulation of a
  divergence, and the post-hoc analyses (integral split, common horizon, learners);
* :mod:`mmctl.study.learner_cost` — learner cost timing and FLOP counts;
* :mod:`mmctl.study.claims` — the paper's claims checked against the runs;
* :mod:`mmctl.study.table5` — Table 5 beside the paper's (rows, Markdown, CSV);
* :mod:`mmctl.study.report` — claims.json, table5.md, report.md, provenance;
* :mod:`mmctl.study.montecarlo` — the study under Monte-Carlo (paired seeded draws,
  t / Wilson intervals, claim fractions, ranking frequencies);
* :mod:`mmctl.study.compare` — :func:`~mmctl.study.compare.run_comparison`, the
  comparative study of Section 4.3 (``mmctl compare``, ``--monte-carlo N``).

The names below are imported lazily (``import mmctl.study`` loads nothing heavy).
Definitions: ``docs/notes/compare.md`` and ``docs/notes/analysis.md``.
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "run_comparison": "compare",
    "run_tasks": "runner", "run_task": "runner", "RunTask": "runner",
    "STRATEGIES": "strategies", "SURFACE_STRATEGIES": "strategies",
    "LEARNER_STRATEGIES": "strategies", "LITERAL_SCENARIO": "strategies",
    "STRATEGY_LABELS": "strategies", "parse_strategies": "strategies",
    "strategy_overrides": "strategies",
    "build_claims": "claims", "build_table5": "table5",
    "measure_learner_costs": "learner_cost", "learner_flops": "learner_cost",
    "stop_info": "divergence",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module 'mmctl.study' has no attribute {name!r}")
