"""``mmctl robustness``: the any-arm robustness matrix (issue 14,
:mod:`mmctl.study.robustness`)."""
from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

from ..errors import ScenarioError
from . import PLANT_HELP, finite_number, plant_spec, require_plant


def add_parser(sub) -> None:
    p = sub.add_parser(
        "robustness", help="one gain set (any-arm.toml) on every arm x faults x disturbances",
        description="Run any-arm.toml on a 4-arm formation of each arm over {no fault, 20 % "
                    "loss on the pinned arm, 50 % loss + additive fault on the farthest arm} x "
                    "disturbance levels {0, 0.01, 0.02, 0.05} x each joint's effort limit; "
                    "write robustness.csv, robustness.md and robustness.png.")
    p.add_argument("--arms", help="comma-separated arms (default: every example-robot-data "
                                  "arm and R-1)")
    p.add_argument("--duration", type=finite_number, default=None,
                   help="simulated seconds per case (default: the scenario's)")
    p.add_argument("--out", default="results/robustness", help="output folder")
    p.add_argument("--json", action="store_true", help="print the cases as one JSON object")
    p.add_argument("--model-error", type=finite_number, default=0.0,
                   help="[plant] mass_error of the simulated plant (controller nominal)")
    p.add_argument("--workers", type=int, default=None, help="processes (default: the cores)")
    p.add_argument("--scenario", default="any-arm", help="the gain set (default any-arm)")
    p.add_argument("--plant", type=plant_spec, metavar="ENGINE[:DYNAMICS]", help=PLANT_HELP)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..sim.scenario import load_scenario
    from ..study import robustness as rb
    scen = load_scenario(args.scenario)                 # bad file: one line, exit 2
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
                     scenario=args.scenario, plant=args.plant)
    tty = sys.stderr.isatty() and not args.json
    t0 = time.perf_counter()
    rows = rb.run_cases(tasks, workers=workers,
                        progress=(lambda line: print(line, file=sys.stderr)) if tty else None)
    wall = time.perf_counter() - t0
    meta = {"scenario": args.scenario, "duration": args.duration or scen.simulation.duration,
            "model_error": args.model_error, "plant": args.plant or {"engine": "pinocchio"}, "wall_s": wall, "workers": workers}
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
