"""Batched dynamics (issue 10): ArmBatch vs the combined-model Formation, per step.

Table-2 arms tiled R-1..R-7 up to n arms, paper gravity, one fresh subprocess per n.
In it: ArmBatch is built first (its build time and the process's peak RSS right after,
``resource.getrusage``), then, up to ``--formation-max`` arms, the combined Formation
(its build time and the peak RSS after it). Then the ``aba_minv(q, dq, tau)`` step of
every variant (Formation; ArmBatch with each thread count and M^-1 method) is timed in
interleaved chunks (A B C A B C ...), so that all variants of one n see the same machine
load (this machine is shared): ``us_per_arm_step`` is the best chunk, ``..._median``
the median chunk, ``speedup_vs_formation`` / ``speedup_2_threads`` are ratios of best
chunks within the run.

    python benchmarks/bench_batch.py                       # the README table, JSON lines
    python benchmarks/bench_batch.py --arms 7,70 --threads 1
    python benchmarks/bench_batch.py --crossover           # n = 7..140: where batch wins

Prints one JSON object per variant and n: {"backend", "arms", "threads",
"minv_method", "groups", "build_s", "peak_rss_mb", "us_per_arm_step",
"us_per_arm_step_median", "speedup_vs_formation", "steps", "loadavg"}. The combined
Formation's build grows superlinearly (issue 10: 5 s / 1.6 GB at 140 arms, 36 s / 11 GB
at 280), hence ``--formation-max`` (default 140).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

TABLE2 = ("R-1", "R-2", "R-3", "R-4", "R-5", "R-6", "R-7")
CHUNKS = 7


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # Linux: KiB


def run_n(n: int, threads: list[int], methods: list[str], with_formation: bool,
          budget_s: float) -> list[dict]:
    """Build the backends for n tiled arms and time their aba_minv step, interleaved."""
    import numpy as np

    from mmctl.models import Formation, load_arm
    from mmctl.models.batch import ArmBatch

    kinds = [load_arm(name) for name in TABLE2]
    arms = [kinds[i % len(kinds)] for i in range(n)]
    variants: list[tuple[dict, object]] = []
    for method in methods:
        for th in threads:
            t0 = time.perf_counter()
            dyn = ArmBatch(arms, gravity="paper", threads=th, minv_method=method)
            build = time.perf_counter() - t0
            variants.append(({"backend": "batch", "arms": n, "threads": th,
                              "minv_method": method, "groups": len(dyn.groups),
                              "build_s": round(build, 4),
                              "peak_rss_mb": round(_peak_rss_mb(), 1)}, dyn))
    if with_formation:
        t0 = time.perf_counter()
        dyn = Formation(arms, gravity="paper")
        build = time.perf_counter() - t0
        variants.insert(0, ({"backend": "formation", "arms": n, "threads": 1,
                             "minv_method": "computeMinverse", "groups": 1,
                             "build_s": round(build, 4),
                             "peak_rss_mb": round(_peak_rss_mb(), 1)}, dyn))
    rng = np.random.default_rng(1)
    nv = n * arms[0].nv
    q, dq, tau = (np.ascontiguousarray(rng.normal(size=nv)) for _ in range(3))
    reps = []
    for _, dyn in variants:                   # warm up, then size the chunks
        step = dyn.aba_minv
        step(q, dq, tau)
        t0 = time.perf_counter()
        k = 0
        while time.perf_counter() - t0 < 0.05 or k < 3:
            step(q, dq, tau)
            k += 1
        per = (time.perf_counter() - t0) / k
        reps.append(max(3, int(budget_s / CHUNKS / per)))
    times: list[list[float]] = [[] for _ in variants]
    for _ in range(CHUNKS):
        for v, (_, dyn) in enumerate(variants):
            step = dyn.aba_minv
            t0 = time.perf_counter()
            for _ in range(reps[v]):
                step(q, dq, tau)
            times[v].append((time.perf_counter() - t0) / reps[v] / n * 1e6)
    best = [min(t) for t in times]
    ref = best[0] if with_formation else None
    out = []
    for v, (info, _) in enumerate(variants):
        info.update(us_per_arm_step=round(best[v], 3),
                    us_per_arm_step_median=round(float(np.median(times[v])), 3),
                    speedup_vs_formation=None if ref is None else round(ref / best[v], 3),
                    steps=CHUNKS * reps[v], loadavg=round(os.getloadavg()[0], 2))
        if info["backend"] == "batch" and info["threads"] > 1:
            one = next((b for (i, _), b in zip(variants, best) if i["backend"] == "batch"
                        and i["threads"] == 1 and i["minv_method"] == info["minv_method"]),
                       None)
            info["speedup_2_threads"] = None if one is None else round(one / best[v], 3)
        out.append(info)
    return out


def _spawn(n: int, threads: str, methods: str, with_formation: bool, budget_s: float
           ) -> list[dict]:
    cmd = [sys.executable, os.path.abspath(__file__), "--one", str(n), threads, methods,
           str(int(with_formation)), str(budget_s)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        return [{"arms": n, "error": (out.stderr.strip().splitlines() or ["?"])[-1]}]
    return [json.loads(line) for line in out.stdout.strip().splitlines()]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arms", default="7,70,140,700,2000", help="comma-separated arm counts")
    ap.add_argument("--threads", default="1,2", help="comma-separated thread counts")
    ap.add_argument("--minv", default="aba,rnea_inv", help="ArmBatch minv_method(s)")
    ap.add_argument("--formation-max", type=int, default=140,
                    help="largest n for the combined Formation (default 140)")
    ap.add_argument("--budget", type=float, default=2.0,
                    help="seconds of timing per variant and n (default 2)")
    ap.add_argument("--crossover", action="store_true",
                    help="Formation vs ArmBatch (1 thread, aba) at n = 7..140")
    ap.add_argument("--one", nargs=5, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        n, threads, methods, with_f, budget = a.one
        for row in run_n(int(n), [int(t) for t in threads.split(",")], methods.split(","),
                         bool(int(with_f)), float(budget)):
            print(json.dumps(row))
        return 0
    if a.crossover:
        arms, threads, methods = "7,14,21,28,35,42,49,56,63,70,105,140", "1", "aba"
    else:
        arms, threads, methods = a.arms, a.threads, a.minv
    for n in (int(x) for x in arms.split(",")):
        for row in _spawn(n, threads, methods, n <= a.formation_max, a.budget):
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
