"""``mmctl compare [SCENARIO] [--out DIR] [--duration S] [--strategies a,b,...]
[--workers N] [--no-literal] [--monte-carlo [N]] [--seed S] [--quiet]``: the
comparative study of Section 4.3 (Table 5, the headline claims, Figures 10-19), and
with ``--monte-carlo`` every strategy on N paired random draws (Table 5 with 95 %
intervals, claim fractions, ranking frequencies). See :mod:`mmctl.study.compare` and
:mod:`mmctl.study.montecarlo`."""
from __future__ import annotations

import os

from ..errors import ParameterError
from . import add_scheduler_options, check_scheduler, command, finite_number, scenario_help

def add_parser(sub) -> None:
    from ..study.montecarlo import MC_DEFAULT_N
    from ..study.strategies import LITERAL_SCENARIO, STRATEGIES
    p = command(
        sub, "compare", help="the paper's comparative study (Section 4.3, Table 5, Figures 10-19)",
        description="Run the four sliding surfaces (the paper's adaptive-gain integral "
                    "terminal surface AGITSMC and the comparison Cases 1-3, each with the "
                    "critic-only learner CNNODP) and two learner baselines (actor-critic and "
                    "identifier-actor-critic, on the AGITSMC surface) in parallel, on "
                    f"SCENARIO and (unless --no-literal) on {LITERAL_SCENARIO}. Write "
                    "table5.csv/.md, claims.json, fig10-fig19, report.md and the run folders "
                    "into DIR. A strategy that diverges is reported as stopped (when and why), "
                    "not retried or tuned.\n\n"
                    "With --monte-carlo N every strategy also runs on N paired random draws "
                    "of SCENARIO (initial state, disturbance, fault onset, severity and arm): "
                    "Table 5 with 95 % intervals (table5_mc.csv), the fraction of draws in "
                    "which each claim holds, with a Wilson interval, and how often each "
                    "strategy takes each rank (montecarlo.json, report.md).",
        examples=["mmctl compare                                # the whole study, 350 s runs",
                  "mmctl compare --duration 60 --strategies agitsmc,case1 --no-literal",
                  "mmctl compare --monte-carlo 50 --seed 1"])
    p.add_argument("scenario", nargs="?", default="paper", metavar="SCENARIO",
                   help=scenario_help())
    p.add_argument("--out", metavar="DIR", default="results/compare",
                   help="output folder (default results/compare/)")
    p.add_argument("--force", action="store_true",
                   help="replace DIR even if it holds files mmctl did not write")
    p.add_argument("--duration", type=finite_number, metavar="S",
                   help="simulated seconds per run (default: the scenario's, 350 s)")
    p.add_argument("--strategies", metavar="LIST",
                   help=f"comma-separated subset of {', '.join(STRATEGIES)} (default: all)")
    p.add_argument("--workers", type=int, metavar="N",
                   help=f"parallel processes (default: the number of CPUs, {os.cpu_count()})")
    add_scheduler_options(p, "an embedded LocalCluster")
    p.add_argument("--no-literal", action="store_true",
                   help=f"do not also run the strategies on {LITERAL_SCENARIO}")
    p.add_argument("--monte-carlo", type=int, nargs="?", const=MC_DEFAULT_N, default=None,
                   metavar="N", dest="monte_carlo",
                   help=f"also run every strategy on N paired random draws of SCENARIO "
                        f"(initial state, disturbance amplitude and phase, fault onset, "
                        f"severity and arm; default N = {MC_DEFAULT_N})")
    p.add_argument("--seed", type=int, default=0, metavar="SEED",
                   help="seed of the Monte-Carlo draws (default 0; recorded)")
    p.add_argument("--quiet", action="store_true", help="no progress lines and no summary")
    p.set_defaults(func=run)

def run(args) -> int:
    from .._io import check_out_dir
    from ..study.compare import run_comparison
    from ..study.strategies import STRATEGY_LABELS, parse_strategies
    from ..sim.scenario import horizon_steps, load_scenario
    security = check_scheduler(args)                   # before any run, as the checks below
    scen = load_scenario(args.scenario)               # fail on a bad file before any run
    if args.duration is not None:
        horizon_steps(scen, args.duration)
    from ..study.compare import STUDY_FILES
    check_out_dir(args.out, force=args.force, ours=STUDY_FILES)
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers must be >= 1, got {args.workers}")
    strategies = parse_strategies(args.strategies)      # fail before any run starts
    if args.monte_carlo is not None and args.monte_carlo < 1:
        raise ParameterError(f"--monte-carlo must be an integer >= 1, got {args.monte_carlo}")
    if args.seed < 0:
        raise ParameterError(f"--seed must be an integer >= 0, got {args.seed}")
    if args.monte_carlo is not None:
        from ..study.montecarlo import draw_overrides
        from ..study.strategies import scenario_spec
        draw_overrides(scenario_spec(scen)[0], 1, args.seed)   # e.g. no [[faults]] template
    res = run_comparison(args.scenario, strategies=strategies, duration=args.duration,
                         out_dir=args.out, workers=args.workers, literal=not args.no_literal,
                         progress=False if args.quiet else None, force=args.force,
                         scheduler=args.scheduler, security=security, monte_carlo=args.monte_carlo,
                         seed=args.seed)
    if not args.quiet:
        _summary(res, STRATEGY_LABELS)
    return 0


def _summary(res: dict, labels: dict) -> None:
    main = res["readings"][res["scenario"]]
    print(f"mmctl compare {res['scenario']}: {len(res['strategies'])} strategies x "
          f"{len(res['readings'])} reading(s), {res['duration']:g} s each, "
          f"{res['wall_time_s']:.1f} s wall")
    for reading, rd in res["readings"].items():
        for s, r in rd["runs"].items():
            st = "ok" if r["ok"] else f"STOPPED: {r['status']}"
            print(f"  {reading}/{labels[s]}: {st}")
    held = [c["id"] for c in main["claims"] if c["holds"]]
    failed = [c["id"] for c in main["claims"] if not c["holds"]]
    print(f"  claims holding ({len(held)}/{len(main['claims'])}): {', '.join(held) or 'none'}")
    print(f"  claims not holding / not evaluable: {', '.join(failed) or 'none'}")
    mc = res.get("monte_carlo")
    if mc is not None:
        print(f"  Monte-Carlo: {mc['n']} draws (seed {mc['seed']}), {len(mc['runs'])} runs, "
              f"{len(mc['stopped'])} stopped, {mc['wall_time_s']:.1f} s wall")
        for cid, f in mc["fractions"].items():
            print(f"    {cid}: holds in {f['k']}/{f['n']} draws "
                  f"(95 % CI [{f['ci'][0]:.2f}, {f['ci'][1]:.2f}]): {f['verdict']}")
    print(f"  report: {os.path.join(res['out_dir'], 'report.md')}")
