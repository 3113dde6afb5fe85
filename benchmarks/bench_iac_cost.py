"""Learner cost: CNNODP, actor-critic and identifier-actor-critic per step (A-12,
Section 4.2's "critic-only needs about one third of identifier-actor-critic").

    python benchmarks/bench_iac_cost.py            # table (~10 s)
    python benchmarks/bench_iac_cost.py --json     # everything, machine readable

Times ``control`` + ``theta_dot`` + the Euler update of θ on inputs recorded from 1 s
of the paper scenario (:func:`mmctl.study.iac_cost.measure_iac_cost`) and prints the
hand counts beside them. One run; the ratios are from that run.
"""
from __future__ import annotations

import argparse
import json
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from mmctl.study.iac_cost import IAC_COST_KINDS, measure_iac_cost
    from mmctl.analysis.metrics import to_jsonable
    r = measure_iac_cost(args.scenario)
    if args.json:
        json.dump(to_jsonable(r), sys.stdout, indent=1)
        print()
        return 0
    n, N = r["shape"]
    sc = r["scaled"] or {}
    print(f"learner step cost, scenario {args.scenario!r}, K = {r['K']}, M = {r['M']}, "
          f"L = {r['L']}")
    print(f"{'learner':26s} {'flops/joint':>11s} {f'us/step ({n}x{N})':>16s} "
          f"{'us/joint (tiled)':>17s}")
    for k in IAC_COST_KINDS:
        per_joint = sc.get("median_s_per_joint", {}).get(k, float("nan")) * 1e6
        print(f"{k:26s} {r['flops_per_joint_step'][k]['total']:11d} "
              f"{r['median_s'][k] * 1e6:16.2f} {per_joint:17.3f}")
    print(f"CNNODP/IAC: counted {r['ratio_flops_cnnodp_iac']:.3f} "
          f"(no replay {r['ratio_flops_cnnodp_no_replay_iac']:.3f}), timed "
          f"{r['ratio_time_cnnodp_iac']:.3f} at {n}x{N}, "
          f"{sc.get('ratio_time_cnnodp_iac', float('nan')):.3f} per joint tiled "
          f"{tuple(sc.get('shape', ()))}; claimed {r['claimed_ratio']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
