"""The comparative study under Monte-Carlo: wall time of ``mmctl compare --monte-carlo N``.

    python benchmarks/bench_montecarlo.py                      # N = 50, 350 s, 2 workers
    python benchmarks/bench_montecarlo.py --n 4 --duration 350 # a smaller basis
    python benchmarks/bench_montecarlo.py --json               # everything, machine readable

Runs :func:`mmctl.study.compare.run_comparison` with ``monte_carlo=N`` on the main
reading only (no literal reading, no figures, no learner cost timing: the Monte-Carlo
part is what is measured) and prints the study's wall time, the Monte-Carlo part's
wall time, the per-run wall (median and total over the runs, each on its worker) and
the throughput (runs per minute), the stopped runs and the claim fractions. Target
(issue 13): N = 50 at 350 s on 2 cores within 15 minutes wall. One run; every figure is
from that run. Progress: one line per finished run on stderr (``--quiet``: none).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--n", type=int, default=50, help="draws (default 50)")
    ap.add_argument("--duration", type=float, default=None, help="seconds (default 350)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="study folder (default: a temporary one)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    from mmctl.analysis.metrics import to_jsonable
    from mmctl.study.compare import run_comparison
    tmp = None
    out = args.out
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="mmctl-bench-mc-")
        out = f"{tmp.name}/study"
    t0 = time.perf_counter()
    res = run_comparison(args.scenario, duration=args.duration, out_dir=out,
                         workers=args.workers, literal=False, figures=False,
                         measure_cost=False, progress=not args.quiet,
                         monte_carlo=args.n, seed=args.seed)
    wall = time.perf_counter() - t0
    mc = res["monte_carlo"]
    per_run = [r["wall_time_s"] for r in mc["runs"] if r["wall_time_s"] is not None]
    report = {
        "scenario": args.scenario, "n": args.n, "duration": res["duration"],
        "workers": args.workers, "strategies": res["strategies"], "runs": len(mc["runs"]),
        "study_wall_s": wall, "mc_wall_s": mc["wall_time_s"],
        "per_run_wall_median_s": statistics.median(per_run) if per_run else None,
        "per_run_wall_sum_s": sum(per_run),
        "runs_per_minute": 60 * len(mc["runs"]) / mc["wall_time_s"],
        "stopped": len(mc["stopped"]),
        "fractions": {k: {"k": f["k"], "n": f["n"], "ci": f["ci"], "verdict": f["verdict"]}
                      for k, f in mc["fractions"].items()},
    }
    if tmp is not None:
        tmp.cleanup()
    if args.json:
        json.dump(to_jsonable(report), sys.stdout, indent=1)
        print()
        return 0
    print(f"mmctl compare --monte-carlo {args.n}: scenario {args.scenario!r}, "
          f"{report['duration']:g} s, {report['runs']} runs ({len(report['strategies'])} "
          f"strategies), {args.workers} workers")
    print(f"  study wall {wall:.1f} s; Monte-Carlo part {mc['wall_time_s']:.1f} s "
          f"({report['runs_per_minute']:.1f} runs/min); per run on its worker: median "
          f"{report['per_run_wall_median_s']:.2f} s, sum {report['per_run_wall_sum_s']:.0f} s; "
          f"stopped {report['stopped']}")
    for cid, f in report["fractions"].items():
        print(f"  {cid:40s} {f['k']:3d}/{f['n']:<3d} [{f['ci'][0]:.2f}, {f['ci'][1]:.2f}] "
              f"{f['verdict']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
