"""``mmctl robustness``: the any-arm robustness matrix (issue 14,
:mod:`mmctl.study.robustness`)."""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from ..errors import ScenarioError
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
    p.set_defaults(func=run)


def run(args) -> int:
    from ..sim.scenario import load_scenario
    from ..study import robustness as rb
    scen = load_scenario(args.scenario, sets=args.sets)   # bad file/--set: one line, exit 2
    arms = [a.strip() for a in args.arms.split(",")] if args.arms else rb.default_arms()
    if not arms or any(not a for a in arms):
        raise ScenarioError(f"--arms {args.arms!r}: give comma-separated arm names")
    for a in dict.fromkeys(arms):                       # every arm checked before any run
        scen.with_overrides({"formation": {"arms": [a] * 4}})
    if args.duration is not None and not args.duration > scen.qppc.Ta:
        raise ScenarioError(f"--duration {args.duration:g}: must exceed Ta = {scen.qppc.Ta:g} s "
                            f"(the targets are measured after Ta)")
    if not 0.0 <= args.model_error < 1.0:
        raise ScenarioError(f"--model-error {args.model_error:g}: must be >= 0 and < 1")
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers {args.workers}: must be >= 1")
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
    rb.write_outputs(rows, Path(args.out), meta)
    if args.json:
        keys = ("arm", "fault", "disturbance", "status", "max_abs_tracking_error_after_Ta",
                "peak_tau_over_limit", "reversals_per_s")
        print(json.dumps({"cases": [{k: r[k] for k in keys} for r in rows], **meta}))
    else:
        held = sum(rb.verdict(r).startswith("ok") for r in rows)
        print(f"{held} of {len(rows)} cases meet their target ({wall:.1f} s); "
              f"{Path(args.out) / 'robustness.md'}")
    return 0
