"""``mmctl robustness``: the any-arm robustness matrix (issue 14,
:mod:`mmctl.study.robustness`)."""
from __future__ import annotations

import json
import os
import re
import sys
import time

from .._checks import MAX_RUNS, MAX_WORKERS, path_problem, shown
from .._io import check_folder
from ..errors import MmctlError, ParameterError, ScenarioError
from . import (PLANT_HELP, add_set_option, command, finite_number, plant_spec,
               require_plant, scenario_help)


def add_parser(sub) -> None:
    p = command(
        sub, "robustness", help="one gain set on every arm, under faults and disturbances",
        description="Run one scenario (default any-arm: one set of gains for any arm) on "
                    "a formation of four copies of each arm in ARMS, under three actuator "
                    "fault cases (none; 20 % lost effectiveness on the arm that hears the "
                    "leader; 50 % lost plus an additive fault on the farthest arm) and four "
                    "disturbance levels (0, 1, 2 and 5 % of each joint's effort limit). "
                    "Write robustness.csv, robustness.md and robustness.png into DIR.",
        examples=["mmctl robustness --arms ur3,panda --duration 10",
                  "mmctl robustness --arms my.urdf --set qppc.Ta=8    # your arm, one change",
                  "mmctl robustness --model-error 0.1 --out results/rob10"])
    p.add_argument("--arms", metavar="ARMS",
                   help="comma-separated arm names or URDF paths (default: every "
                        "example-robot-data arm and R-1)")
    p.add_argument("--scenario", default="any-arm", metavar="SCENARIO",
                   help=scenario_help("any-arm"))
    add_set_option(p)
    p.add_argument("--duration", type=finite_number, default=None, metavar="S",
                   help="simulated seconds per case (default: the scenario's)")
    p.add_argument("--out", default="results/robustness", metavar="DIR",
                   help="output folder (default results/robustness/)")
    p.add_argument("--model-error", type=finite_number, default=0.0, metavar="FRACTION",
                   help="error of the simulated arms' masses and inertias, in [0, 1) "
                        "([plant] mass_error; the controller keeps the nominal model; "
                        "with --plant mujoco/drake the URDF inertials, per link; default 0)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="parallel processes (default: the number of cores)")
    p.add_argument("--json", action="store_true", help="print the cases as one JSON object")
    p.add_argument("--plant", type=plant_spec, metavar="ENGINE[:DYNAMICS]", help=PLANT_HELP)
    p.add_argument("--max-runs", type=int, default=MAX_RUNS, metavar="N",
                   help=f"refuse a matrix of more than N cases before any run "
                        f"(default {MAX_RUNS:,})")
    p.set_defaults(func=run)


def _arms(text: str | None, default) -> list[str]:
    """``--arms`` as a list: comma-separated, none empty, none twice, paths the file
    system can take."""
    if text is None:
        return default()
    arms = [a.strip() for a in text.split(",")]
    if not text.strip() or any(not a for a in arms):
        raise ParameterError(f"--arms {shown(text)}: give comma-separated arm names (an empty "
                             f"entry at position {[bool(a) for a in arms].index(False) + 1})")
    seen: dict[str, int] = {}
    for k, a in enumerate(arms, start=1):
        if a in seen:
            raise ParameterError(f"--arms {shown(text)}: arm {k} ({shown(a)}) repeats arm "
                                 f"{seen[a]}: list each arm once")
        seen[a] = k
        problem = path_problem(a)
        if problem:
            raise ParameterError(f"--arms: arm {k} ({shown(a)}): {problem}")
    return arms


def _check_arm(scen, arm: str, k: int) -> None:
    """The 4-arm formation of ``arm`` loads and builds (a URDF file is read, parsed and
    checked against the scenario's per-joint vectors), before any case runs."""
    from ..analysis.pipeline import build_system
    from ..models.robot import EXAMPLE_ROBOTS
    from ..models.table2 import TABLE2
    try:
        s4 = scen.with_overrides({"formation": {"arms": [arm] * 4}})
        if arm not in TABLE2 and arm not in EXAMPLE_ROBOTS:
            build_system(s4)
    except MmctlError as exc:
        msg = re.sub(r"^.*?\(\+overrides\): (\[formation\] arms(\[\d+\])?( = \S+)?: )?", "",
                     str(exc))
        raise ParameterError(f"--arms: arm {k} ({shown(arm)}): {msg}") from None


def run(args) -> int:
    from ..sim.scenario import horizon_steps, load_scenario
    from ..study import robustness as rb
    if args.max_runs < 1:
        raise ParameterError(f"--max-runs must be an integer >= 1, got {args.max_runs}")
    if not 0.0 <= args.model_error < 1.0:
        raise ScenarioError(f"--model-error {args.model_error:g}: must be >= 0 and < 1")
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise ScenarioError(f"--workers {args.workers}: must be in 1..{MAX_WORKERS}")
    if path_problem(args.out) or not args.out.strip():
        check_folder(args.out, option="--out")          # the one-line refusal
    arms = _arms(args.arms, rb.default_arms)
    n_cases = len(arms) * len(rb.FAULT_CASES) * len(rb.LEVELS)
    if n_cases > args.max_runs:
        raise ParameterError(f"--arms: {len(arms):,} arms x {len(rb.FAULT_CASES)} faults x "
                             f"{len(rb.LEVELS)} levels = {n_cases:,} cases exceeds the limit of "
                             f"{args.max_runs:,} (--max-runs N raises it)")
    scen = load_scenario(args.scenario, sets=args.sets)  # bad file/--set: one line, exit 2
    try:
        scen.with_overrides({"formation": {"arms": [scen.formation.arms[0]] * 4}})
    except MmctlError as exc:
        raise ParameterError(f"--scenario {args.scenario}: robustness swaps in a 4-arm "
                             f"formation of each arm (chain graph 1-2-3-4, faults on arms 1 "
                             f"and 4), and this scenario does not take one: {exc}") from None
    if args.duration is not None:
        if not args.duration > scen.qppc.Ta:
            raise ScenarioError(f"--duration {args.duration:g}: must exceed Ta = "
                                f"{scen.qppc.Ta:g} s (the targets are measured after Ta)")
        horizon_steps(scen, args.duration)
    for k, a in enumerate(arms, start=1):               # every arm checked before any run
        _check_arm(scen, a, k)
    out = check_folder(args.out, option="--out")        # before any run, like mmctl run
    workers = args.workers or os.cpu_count() or 1
    if args.plant is not None:                          # checked once, before any run
        require_plant(args.plant)
        scen.with_overrides({"plant": args.plant, "formation": {"arms": [arms[0]] * 4}})
    tasks = rb.cases(arms, duration=args.duration, model_error=args.model_error,
                     scenario=args.scenario, plant=args.plant, sets=args.sets)
    tty = sys.stderr.isatty() and not args.json
    t0 = time.perf_counter()
    rows = rb.run_cases(tasks, workers=workers,
                        progress=(lambda line: print(line, file=sys.stderr)) if tty else None)
    wall = time.perf_counter() - t0
    meta = {"scenario": args.scenario, "set": list(args.sets),
            "duration": args.duration or scen.simulation.duration,
            "model_error": args.model_error, "plant": args.plant or {"engine": "pinocchio"},
            "wall_s": wall, "workers": workers}
    rb.write_outputs(rows, out, meta)
    if args.json:
        keys = ("arm", "fault", "disturbance", "status", "max_abs_tracking_error_after_Ta",
                "peak_tau_over_limit", "reversals_per_s")
        print(json.dumps({"cases": [{k: r[k] for k in keys} for r in rows], **meta}))
    else:
        held = sum(rb.verdict(r).startswith("ok") for r in rows)
        print(f"{held} of {len(rows)} cases meet their target ({wall:.1f} s); "
              f"{out / 'robustness.md'}")
    errors = [r for r in rows if str(r["status"]).startswith("error:")]
    if errors:
        print(f"mmctl robustness: {len(errors)} case(s) could not run (first: {errors[0]['arm']} "
              f"{errors[0]['fault']}: {errors[0]['status'][:200]})", file=sys.stderr)
        return 1
    return 0
