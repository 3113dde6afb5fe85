"""Cost of issue 20's [network] + [sensors] in the engine (target: <= 1.3x the ideal run).

    python benchmarks/bench_network.py                 # paper, 350 s, best of 2 each
    python benchmarks/bench_network.py --duration 60 --arms 70   # linear in edges

The imperfect run is the issue's realistic combination: 10 ms delay + 2 ms jitter, 5 %
Bernoulli loss, 100 Hz messages, 2^17 counts/rev, differentiated velocity at 50 Hz.
Times are the loop's CPU time (meta cpu_time_s, the JIT excluded), alternating runs.
"""
from __future__ import annotations

import argparse
import json

from mmctl import load_scenario, simulate

REALISTIC = {"network": {"delay": 0.01, "jitter": 0.002, "loss": 0.05, "period": 0.01},
             "sensors": {"counts_per_rev": 2 ** 17, "velocity": "differentiated",
                         "velocity_cutoff": 50.0}}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=350.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--arms", type=int, default=0, help="tile the paper arms (0: paper's 7)")
    a = ap.parse_args(argv)
    base = load_scenario("paper")
    if a.arms:
        arms = [base.formation.arms[i % base.n] for i in range(a.arms)]
        edges = [[i, i + 1] for i in range(1, a.arms)] + [[a.arms, 1]]
        base = base.with_overrides({"formation": {"arms": arms},
                                    "graph": {"edges": edges, "pinned": [1]},
                                    "faults": []})
    imperfect = base.with_overrides(REALISTIC)
    best = {"ideal": float("inf"), "imperfect": float("inf")}
    out = {}
    for _ in range(a.repeat):
        for name, scen in (("ideal", base), ("imperfect", imperfect)):
            r = simulate(scen, duration=a.duration, progress=False)
            best[name] = min(best[name], r.meta["cpu_time_s"])
            out[name] = {"status": r.status, "network": r.metrics.get("network")}
    out["cpu_s"] = best
    out["ratio"] = best["imperfect"] / best["ideal"]
    out["edges"] = len(base.graph.edges)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
