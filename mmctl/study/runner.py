"""Running the study's simulations: one task per (reading, strategy).

:func:`run_tasks` is the one place where runs are executed, so that another executor
(the Dask campaign machinery of issue 11) can replace the process pool here alone::

    run_tasks(tasks, workers=1, progress=None) -> list[dict]      # in task order

A task (:class:`RunTask`, a picklable dict) names the scenario spec
(:func:`mmctl.study.strategies.scenario_spec`), the strategy's overrides, the simulated
duration and the run folder. :func:`run_task` (the worker) builds the scenario,
simulates it, saves the folder with :func:`mmctl.analysis.pipeline.save_result` (no
per-run figures) and returns a picklable summary (:class:`RunSummary`). A run that
blows up is not an error: the engine returns the partial trajectory with its status,
and the summary carries :func:`~mmctl.study.divergence.stop_info`.

With ``workers > 1`` the tasks go to a :class:`concurrent.futures.ProcessPoolExecutor`
with *spawned* workers (no forked copy of the parent's Pinocchio/BLAS state); an
interrupt terminates the worker processes the pool started. ``workers <= 1`` runs the
tasks in-process, one after the other.
"""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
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
              progress: Callable[[str], None] | None = None) -> list[RunSummary]:
    """Run every task (:func:`run_task`) and return their summaries **in task order**.

    ``workers``: processes; ``<= 1`` runs in-process, else a spawned
    :class:`~concurrent.futures.ProcessPoolExecutor` of ``min(workers, len(tasks))``
    workers. ``progress``: called with one line per finished run (in completion order),
    or None for silence. An exception in a worker, or an interrupt, stops the workers
    this call started and is re-raised."""
    tasks = list(tasks)
    emit = progress if progress is not None else (lambda line: None)
    done: dict[int, RunSummary] = {}

    def finished(i: int, r: RunSummary) -> None:
        done[i] = r
        emit(_progress_line(len(done), len(tasks), r))

    if workers <= 1 or len(tasks) <= 1:
        for i, task in enumerate(tasks):
            finished(i, run_task(task))
        return [done[i] for i in range(len(tasks))]
    # spawn: fresh interpreters, no forked copy of the parent's Pinocchio/BLAS state
    ctx = multiprocessing.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx)
    try:
        futs = {pool.submit(run_task, task): i for i, task in enumerate(tasks)}
        for fut in cf.as_completed(futs):
            finished(futs[fut], fut.result())
    except BaseException:
        # interrupted (or a worker failed): do not wait for the running simulations;
        # stop the worker processes this pool started, then re-raise
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:
            proc.join(timeout=5)
        raise
    pool.shutdown(wait=True)
    return [done[i] for i in range(len(tasks))]
