"""``mmctl compare [SCENARIO] [--out DIR] [--duration S] [--strategies a,b,...]
[--workers N] [--no-literal] [--quiet]``: the comparative study of Section 4.3
(Table 5, the headline claims, Figures 10-19). See :mod:`mmctl.study.compare`."""
from __future__ import annotations

import os

from ..errors import ParameterError
from . import finite_number

def add_parser(sub) -> None:
    from ..study.strategies import LITERAL_SCENARIO, STRATEGIES
    p = sub.add_parser(
        "compare", help="the comparative study of Section 4.3 (Table 5, claims, Figures 10-19)",
        description="Run the four sliding surfaces (AGITSMC, Case 1-3, learner CNNODP) and the "
                    "actor-critic baseline (AGITSMC surface) in parallel, on SCENARIO and "
                    f"(unless --no-literal) on {LITERAL_SCENARIO}; write table5.csv/.md, "
                    "claims.json, fig10-fig19, report.md and the run folders into DIR. A "
                    "strategy that diverges is reported as stopped (when and why), not "
                    "retried or tuned.")
    p.add_argument("scenario", nargs="?", default="paper",
                   help="built-in name (paper, paper-literal, ...) or a .toml file (default: paper)")
    p.add_argument("--out", metavar="DIR", default="results/compare",
                   help="output folder (default results/compare/)")
    p.add_argument("--force", action="store_true",
                   help="replace DIR even if it holds files mmctl did not write")
    p.add_argument("--duration", type=finite_number, metavar="S",
                   help="simulated seconds per run (default: the scenario's, 350 s)")
    p.add_argument("--strategies", metavar="a,b,...",
                   help=f"comma-separated subset of {','.join(STRATEGIES)} (default: all)")
    p.add_argument("--workers", type=int, metavar="N",
                   help=f"parallel processes (default: the number of CPUs, {os.cpu_count()})")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="submit the runs to an existing Dask scheduler (tcp://HOST:8786) "
                        "instead of an embedded LocalCluster")
    p.add_argument("--no-literal", action="store_true",
                   help=f"do not also run the strategies on {LITERAL_SCENARIO}")
    p.add_argument("--quiet", action="store_true", help="no progress lines and no summary")
    p.set_defaults(func=run)


def run(args) -> int:
    from .._io import check_out_dir
    from ..study.compare import run_comparison
    from ..study.strategies import STRATEGY_LABELS, parse_strategies
    from ..sim.scenario import horizon_steps, load_scenario
    scen = load_scenario(args.scenario)               # fail on a bad file before any run
    if args.duration is not None:
        horizon_steps(scen, args.duration)
    from ..study.compare import STUDY_FILES
    check_out_dir(args.out, force=args.force, ours=STUDY_FILES)
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers must be >= 1, got {args.workers}")
    strategies = parse_strategies(args.strategies)      # fail before any run starts
    res = run_comparison(args.scenario, strategies=strategies, duration=args.duration,
                         out_dir=args.out, workers=args.workers, literal=not args.no_literal,
                         progress=False if args.quiet else None, force=args.force,
                         scheduler=args.scheduler)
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
    print(f"  report: {os.path.join(res['out_dir'], 'report.md')}")
