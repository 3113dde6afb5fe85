"""Running the study's simulations: one task per (reading, strategy).

:func:`run_tasks` is the one place where runs are executed, so that another executor
(here, the Dask campaign machinery of issue 11) is swapped in one place::

    run_tasks(tasks, workers=1, progress=None) -> list[dict]      # in task order

A task (:class:`RunTask`, a picklable dict) names the scenario spec
(:func:`mmctl.study.strategies.scenario_spec`), the strategy's overrides, the simulated
duration and the run folder. :func:`run_task` (the worker) builds the scenario,
simulates it, saves the folder with :func:`mmctl.analysis.pipeline.save_result` (no
per-run figures) and returns a picklable summary (:class:`RunSummary`). A run that
blows up is not an error: the engine returns the partial trajectory with its status,
and the summary carries :func:`~mmctl.study.divergence.stop_info`.

The runs go to the campaign machinery (:mod:`mmctl.campaign.executor`, Dask
distributed: an embedded ``LocalCluster``, or a scheduler by address), the same pool
``mmctl sweep`` uses; ``workers <= 1`` runs the tasks in-process, one after the other.
"""
from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TypedDict

import numpy as np

from ..errors import MmctlError
from .divergence import TRACE_MAX_S, full_rate_trace, status_with_time, stop_info
from .strategies import build_scenario

__all__ = ["RunTask", "RunSummary", "run_tasks", "run_task"]


class RunTask(TypedDict):
    """One run of the study (picklable)."""

    spec: tuple          #: :func:`~mmctl.study.strategies.scenario_spec` of the reading
    overrides: dict      #: ``{section: {key: value}}`` (the strategy's)
    duration: float      #: simulated seconds
    folder: str          #: the run folder to write
    reading: str         #: the scenario reading's name
    strategy: str        #: the strategy's name


class RunSummary(TypedDict):
    """What :func:`run_task` returns (picklable; ``metrics`` is the metrics.json dict)."""

    reading: str
    strategy: str
    folder: str
    status: str
    ok: bool
    t_end: float | None
    duration: float | None
    sim_wall_time_s: float
    wall_time_s: float
    stop: dict | None
    surface: str
    learner: str
    metrics: dict


def run_task(task: RunTask) -> RunSummary:
    """Worker: build the scenario, simulate, save the run folder, return a summary
    (status, stop info, metrics). Picklable in and out."""
    from ..analysis.pipeline import save_result
    from ..sim.engine import simulate
    t0 = time.perf_counter()
    scen = build_scenario(task["spec"], task["overrides"])
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        # a diverging run overflows before the engine stops it; its status says so
        warnings.simplefilter("ignore", RuntimeWarning)
        res = simulate(scen, duration=task["duration"], progress=False)
        metrics = save_result(res, Path(task["folder"]), figures=False)
        stop = stop_info(res)
        if stop is not None and isinstance(stop.get("time"), (int, float)) \
                and stop["time"] <= TRACE_MAX_S:
            try:
                stop["trace"] = full_rate_trace(task, scen, float(stop["time"]))
            except MmctlError as exc:          # a diagnostic only
                stop["trace_error"] = str(exc)
    return {"reading": task["reading"], "strategy": task["strategy"], "folder": task["folder"],
            "status": res.status, "ok": res.ok, "t_end": res.meta.get("t_end"),
            "duration": res.meta.get("duration"), "sim_wall_time_s": res.wall_time_s,
            "wall_time_s": time.perf_counter() - t0, "stop": stop,
            "surface": scen.surface.kind, "learner": scen.learner.kind, "metrics": metrics}


def _progress_line(k: int, total: int, r: RunSummary) -> str:
    head = f"mmctl compare: [{k}/{total}] {r['reading']}/{r['strategy']}"
    if r["ok"]:
        return f"{head}: ok, {r['t_end']:g} s simulated in {r['wall_time_s']:.1f} s wall"
    return f"{head}: STOPPED ({status_with_time(r)}) after {r['wall_time_s']:.1f} s wall"


def run_tasks(tasks: Sequence[RunTask], workers: int = 1,
              progress: Callable[[str], None] | None = None, *,
              scheduler: str | None = None, security=None,
              client=None) -> list[RunSummary]:
    """Run every task (:func:`run_task`) and return their summaries **in task order**,
    on the campaign machinery (:func:`mmctl.campaign.executor.run_tasks`: one pool for
    every multi-run command). ``workers``: Dask worker processes of an embedded
    ``LocalCluster`` (``<= 1``, or a single task: in this process, no Dask);
    ``scheduler`` (with its ``security``, a ``distributed.security.Security`` for a
    ``tls://`` address) / ``client``: an existing Dask cluster instead. ``progress``: called
    with one line per finished run (in completion order), or None for silence."""
    from ..campaign.executor import run_tasks as run_many
    tasks = list(tasks)
    emit = progress if progress is not None else (lambda line: None)
    local = (workers <= 1 or len(tasks) <= 1) and scheduler is None and client is None

    def report(done: int, total: int, r: RunSummary) -> None:
        emit(_progress_line(done, total, r))
    return run_many(tasks, fn=run_task, workers=0 if local else min(workers, len(tasks)),
                    scheduler=scheduler, security=security, client=client, progress=report, label="runs",
                    raise_errors=True)
