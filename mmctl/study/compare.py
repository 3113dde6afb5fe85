"""The comparative study of Section 4.3 (issue 5): ``mmctl compare``.

:func:`run_comparison` runs, for one scenario reading (``paper`` by default) and, with
``literal=True``, also for ``paper-literal``, every strategy of
:mod:`mmctl.study.strategies` (the four surfaces with CNNODP, and the actor-critic on
AGITSMC). The runs are independent and go through :func:`mmctl.study.runner.run_tasks`
into ``out_dir/runs/<reading>/<strategy>/``. A run that blows up is reported as
*stopped*, with when and why (:mod:`mmctl.study.divergence`), instead of numbers.

Then, in ``out_dir`` (every file written atomically; ``COMPLETE`` last):

* ``table5.csv`` / ``table5.md`` — Table 5 of the main reading, ours beside the
  paper's, relative difference and rankings (:mod:`mmctl.study.table5`), plus, in the
  Markdown, the learner comparison and the literal reading; ``table5_<literal>.csv``
  for the literal reading;
* ``claims.json`` — the paper's claims checked on the main reading (and
  ``claims_<literal>.json`` on the literal one), :func:`mmctl.study.claims.build_claims`;
* ``fig10``-``fig19`` — :func:`mmctl.analysis.comparison_figures.save_comparison_figures` of the
  main reading (surfaces: the four surface runs; learners: CNNODP vs actor-critic);
* ``report.md`` — what was run, the tables, the claims that hold and those that do
  not, the stopped runs and what they show (:mod:`mmctl.study.report`);
* ``summary.json`` — the runs (status, wall time, folder), the learner cost
  measurement (:mod:`mmctl.study.learner_cost`), the files written.

With ``monte_carlo=N`` (``mmctl compare --monte-carlo N``) every strategy also runs on N
paired random draws of the main reading (:mod:`mmctl.study.montecarlo`): the runs go to
``montecarlo/runs/<run id>/`` (``montecarlo/draws.json``: the seed and every drawn
value), ``montecarlo.json`` holds the aggregates, ``table5_mc.csv`` Table 5 as mean and
95 % t-interval, the claims in ``claims.json`` gain ``mc_fraction``, ``mc_ci``,
``mc_n`` (Wilson interval) and report.md gives both verdicts side by side.

Definitions of every measure: ``docs/notes/analysis.md``; this study:
``docs/notes/compare.md``.
"""
from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path

from .._io import RUN_FILES, staged_dir
from ..errors import MmctlError, ParameterError
from ..sim import results as rio
from .claims import build_claims
from .divergence import common_horizon, integral_split, learner_difference
from .learner_cost import measure_learner_costs
from .report import provenance, write_claims_json, write_study_report, write_study_table5_md
from .runner import RunTask, run_tasks
from .strategies import (CNNODP_LABEL, LITERAL_SCENARIO, STRATEGY_LABELS, SURFACE_STRATEGIES,
                         build_scenario, parse_strategies, scenario_spec, spec_digest,
                         strategy_overrides)
from .montecarlo import MC_FOLDER, attach_mc, run_montecarlo, write_mc_table5_csv
from .table5 import table5_rows, write_table5_csv

__all__ = ["run_comparison"]


#: what a study folder of ``mmctl compare`` holds (a folder holding only these, or
#: COMPLETE, may be replaced without --force)
STUDY_FILES = RUN_FILES + ("runs", "table5*.csv", "table5*.md", "claims*.json", "report.md",
                           "summary.json", "fig1[0-9]*.png", "fig1[0-9]*.html", MC_FOLDER,
                           "montecarlo.json")


def run_comparison(scenario="paper", strategies=None, duration: float | None = None,
                   out_dir: str | os.PathLike = "results/compare", workers: int | None = None,
                   literal: bool = True, progress: bool | None = None, *,
                   figures: bool = True, measure_cost: bool = True,
                   force: bool = False, scheduler: str | None = None, security=None,
                   monte_carlo: int | None = None, seed: int = 0) -> dict:
    """Run the comparative study and write its files into ``out_dir`` (module docstring).

    ``scenario``: built-in name, TOML path or a :class:`~mmctl.sim.scenario.Scenario`
    (the main reading). ``strategies``: names or ``"a,b"`` (default all of
    :data:`~mmctl.study.strategies.STRATEGIES`). ``duration``: simulated seconds
    (default the scenario's, 350 s). ``workers``: processes (default
    ``os.cpu_count()``, at most one per run; 1 runs in-process). ``literal``: also run
    :data:`~mmctl.study.strategies.LITERAL_SCENARIO`. ``progress``: one line per
    finished run on stderr (None: only if stderr is a terminal). ``figures`` and
    ``measure_cost`` can be switched off for quick tests. The folder is written as one
    unit (:func:`mmctl._io.staged_dir`: staged beside ``out_dir``, swapped in at the end;
    ``force`` replaces a folder holding files mmctl did not write). The runs go to the
    campaign machinery (Dask: an embedded ``LocalCluster`` of ``workers`` processes, or
    the cluster at ``scheduler``, with ``security``: a ``distributed.security.Security``
    for a ``tls://`` address, :mod:`mmctl.campaign.security`). ``monte_carlo``: also run every strategy on that many
    paired draws of the main reading, seeded by ``seed`` (module docstring).

    Returns ``{"out_dir", "scenario", "duration", "strategies", "readings":
    {reading: {"scenario", "runs": {strategy: summary}, "table": rows, "claims"}},
    "table", "claims", "costs", "files", "wall_time_s"}`` (``table``/``claims``: the
    main reading's). A strategy that stops is reported, not raised.
    """
    t_start = time.perf_counter()
    strategies = parse_strategies(strategies)
    if duration is not None and not (isinstance(duration, (int, float)) and duration > 0
                                     and math.isfinite(duration)):
        raise ParameterError(f"run_comparison: duration must be > 0 s, got {duration!r}")
    if monte_carlo is not None and (not isinstance(monte_carlo, int) or isinstance(monte_carlo, bool)
                                    or monte_carlo < 1):
        raise ParameterError(f"run_comparison: monte_carlo must be an integer >= 1, got {monte_carlo!r}")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ParameterError(f"run_comparison: seed must be an integer >= 0, got {seed!r}")
    if workers is None:
        workers = os.cpu_count() or 1
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ParameterError(f"run_comparison: workers must be an integer >= 1, got {workers!r}")
    stream = sys.stderr
    verbose = stream.isatty() if progress is None else bool(progress)

    def emit(line: str) -> None:
        if verbose:
            print(line, file=stream, flush=True)

    main_spec, main_name = scenario_spec(scenario)
    readings = [(main_name, main_spec)]
    if literal and main_name != LITERAL_SCENARIO:
        lit_spec, lit_name = scenario_spec(LITERAL_SCENARIO)
        readings.append((lit_name, lit_spec))
    main_scen = build_scenario(main_spec)
    T = float(duration) if duration is not None else float(main_scen.simulation.duration)

    final = Path(out_dir)
    with staged_dir(final, force=force, ours=STUDY_FILES) as out:
        tasks: list[RunTask] = []
        for reading, spec in readings:
            for s in strategies:
                folder = out / "runs" / reading / s
                tasks.append(RunTask(spec=spec, overrides=strategy_overrides(s), duration=T,
                                     folder=str(folder), reading=reading, strategy=s))
        emit(f"mmctl compare: {len(tasks)} runs ({', '.join(strategies)} on "
             f"{', '.join(r for r, _ in readings)}), {T:g} s each, "
             f"{min(workers, len(tasks))} worker(s)")
        results = run_tasks(tasks, workers=min(workers, len(tasks)), progress=emit,
                            scheduler=scheduler, security=security)
        by_reading: dict[str, dict[str, dict]] = {r: {} for r, _ in readings}
        for r in results:
            by_reading[r["reading"]][r["strategy"]] = r
        for reading in by_reading:   # keep the strategy order
            by_reading[reading] = {s: by_reading[reading][s] for s in strategies
                                   if s in by_reading[reading]}

        costs, cost_error = None, None
        if measure_cost:
            emit("mmctl compare: timing the learner updates (CNNODP vs actor-critic)")
            try:
                costs = measure_learner_costs(main_spec)
            except MmctlError as exc:
                cost_error = f"the learner cost measurement failed ({exc})"

        mc = None
        if monte_carlo is not None:
            mc = run_montecarlo(main_spec, strategies, monte_carlo, seed, T, out / MC_FOLDER,
                                workers=workers, scheduler=scheduler, security=security,
                                emit=emit)

        files: list[Path] = []
        summary_readings = {}
        for idx, (reading, _) in enumerate(readings):
            runs = by_reading[reading]
            rows = table5_rows(runs)
            claims = build_claims({s: r["metrics"] for s, r in runs.items()},
                                  costs if idx == 0 else None,
                                  (cost_error or ("the learner cost was not measured" if costs is None
                                                  else None)) if idx == 0 else
                                  f"not measured on this reading (the cost of a learner step does not "
                                  f"depend on it): see the claims of {main_name}")
            if idx == 0 and mc is not None:
                claims = attach_mc(claims, mc["fractions"])
            summary_readings[reading] = {"scenario": reading, "runs": runs, "table": rows,
                                         "claims": claims}
            suffix = "" if idx == 0 else f"_{reading}"
            if rows:
                files.append(write_table5_csv(rows, out / f"table5{suffix}.csv"))
            files.append(write_claims_json(claims, out / f"claims{suffix}.json"))

        if mc is not None:
            files.append(write_mc_table5_csv(mc["table"], out / "table5_mc.csv"))
            files.append(rio.atomic_write_json(out / "montecarlo.json", mc))
        main = summary_readings[main_name]
        loaded = {s: rio.load_result(r["folder"], require=("t", "E", "tau_cmd"))
                  for s, r in main["runs"].items()}
        analysis = {"integrals_split": integral_split(loaded, main_scen.qppc.Ta),
                    "common_horizon": common_horizon(loaded, main_scen.qppc.Ta),
                    "learner_difference": learner_difference(loaded)}
        fig_files: list[Path] = []
        if figures:
            fig_files = _write_figures(loaded, out, T, main_scen.qppc.Ta)
            files += fig_files
        del loaded
        files.append(write_study_table5_md(out / "table5.md", summary_readings, readings, T))
        files.append(write_study_report(out / "report.md", summary_readings, readings, T, costs,
                                        cost_error, fig_files, analysis,
                                        workers=min(workers, len(tasks)),
                                        wall=time.perf_counter() - t_start, mc=mc))
        wall = time.perf_counter() - t_start
        summary = {
            "scenario": main_name, "readings": [r for r, _ in readings], "duration": T,
            "strategies": list(strategies), "workers": min(workers, len(tasks)),
            "wall_time_s": wall,
            "runs": {reading: {s: {k: v for k, v in r.items() if k != "metrics"}
                               for s, r in summary_readings[reading]["runs"].items()}
                     for reading, _ in readings},
            "scenario_sha256": {r: spec_digest(sp) for r, sp in readings},
            "provenance": provenance(),
            "costs": costs, "cost_error": cost_error, "analysis": analysis,
            "monte_carlo": (None if mc is None else
                            {"n": mc["n"], "seed": mc["seed"], "runs": len(mc["runs"]),
                             "stopped": len(mc["stopped"]), "wall_time_s": mc["wall_time_s"]}),
            "files": [str(p.relative_to(out)) for p in files] + ["summary.json"],
        }
        files.append(rio.atomic_write_json(out / "summary.json", summary))
        for reading in summary_readings.values():       # run folders relative to the study
            for r in reading["runs"].values():
                r["folder"] = str(final / Path(r["folder"]).relative_to(out))
        files = [final / Path(p).relative_to(out) for p in files]
    out = final
    emit(f"mmctl compare: done in {wall:.1f} s wall; results in {out}")
    return {"out_dir": str(out), "scenario": main_name, "duration": T,
            "strategies": list(strategies), "readings": summary_readings,
            "table": main["table"], "claims": main["claims"], "costs": costs,
            "analysis": analysis, "files": [str(p) for p in files], "wall_time_s": wall,
            "monte_carlo": mc}


def _write_figures(loaded: Mapping[str, rio.SimulationResult], out: Path, T: float,
                   Ta: float) -> list[Path]:
    """fig10-fig19 of the main reading (surfaces; CNNODP vs actor-critic)."""
    from ..analysis.comparison_figures import save_comparison_figures
    window = (Ta, T) if T > Ta else (0.0, T)
    loaded = {s: (r.traj, r.meta) for s, r in loaded.items()}
    written: list[Path] = []
    surf = {STRATEGY_LABELS[s]: loaded[s] for s in SURFACE_STRATEGIES if s in loaded}
    if surf:
        written += save_comparison_figures(surf, out, kind="surfaces", domain_window=window)
    learn = {}
    if "agitsmc" in loaded:
        learn[CNNODP_LABEL] = loaded["agitsmc"]
    for s in ("actor_critic", "identifier_actor_critic"):
        if s in loaded:
            learn[STRATEGY_LABELS[s]] = loaded[s]
    if learn:
        written += save_comparison_figures(learn, out, kind="learners", domain_window=window)
    return written
