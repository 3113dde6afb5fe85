"""Run metrics (``metrics.json``): :func:`compute_metrics` and the per-run measures.

They live at the sim layer, :mod:`mmctl.sim.metrics` (so that ``simulate`` can fill
``SimulationResult.metrics``); this module re-exports them, the names and definitions
unchanged.
"""
from __future__ import annotations

from .._io import to_jsonable  # noqa: F401 (historical re-export)
from ..sim.metrics import *  # noqa: F401,F403
from ..sim.metrics import __all__  # noqa: F401
