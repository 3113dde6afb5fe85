"""Batched dynamics (issue 10): ArmBatch vs the combined-model Formation, per step.

Table-2 arms tiled R-1..R-7 up to n arms, paper gravity. For each configuration, in a
fresh subprocess (so that the peak RSS is that configuration's): the backend's build
time, the process's peak RSS (``resource.getrusage``) and the cost of one
``aba_minv(q, dq, tau)`` step per arm (best and median of 5 timed chunks; random
states, the same every step: the cost does not depend on them).

    python benchmarks/bench_batch.py                       # the README table, JSON lines
    python benchmarks/bench_batch.py --arms 7,70 --threads 1
    python benchmarks/bench_batch.py --crossover           # Formation vs ArmBatch, small n

Prints one JSON object per line: {"backend", "arms", "threads", "minv_method",
"groups", "build_s", "peak_rss_mb", "us_per_arm_step", "us_per_arm_step_median",
"steps"}. The combined Formation is only run up to ``--formation-max`` arms (its build
grows superlinearly: issue 10 measured 5 s / 1.6 GB at 140 arms, 36 s / 11 GB at 280).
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


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # Linux: KiB


def run_one(backend: str, n: int, threads: int, minv_method: str, budget_s: float) -> dict:
    """Build one backend for n tiled arms and time its aba_minv step (in this process)."""
    import numpy as np

    from mmctl.models import Formation, load_arm
    from mmctl.models.batch import ArmBatch

    kinds = [load_arm(name) for name in TABLE2]
    arms = [kinds[i % len(kinds)] for i in range(n)]
    t0 = time.perf_counter()
    if backend == "formation":
        dyn = Formation(arms, gravity="paper")
        groups = 1
    else:
        dyn = ArmBatch(arms, gravity="paper", threads=threads, minv_method=minv_method)
        groups = len(dyn.groups)
    build_s = time.perf_counter() - t0
    rng = np.random.default_rng(1)
    nv = n * dyn.dof
    q, dq, tau = (np.ascontiguousarray(rng.normal(size=nv)) for _ in range(3))
    step = dyn.aba_minv
    step(q, dq, tau)
    t0 = time.perf_counter()
    reps = 0
    while time.perf_counter() - t0 < 0.1 * budget_s / 5 or reps < 3:
        step(q, dq, tau)
        reps += 1
    per = (time.perf_counter() - t0) / reps
    chunk = max(3, int(budget_s / 5 / per))
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(chunk):
            step(q, dq, tau)
        times.append((time.perf_counter() - t0) / chunk)
    us = np.array(times) / n * 1e6
    return {"backend": backend, "arms": n, "threads": threads if backend == "batch" else 1,
            "minv_method": minv_method if backend == "batch" else "computeMinverse",
            "groups": groups, "build_s": round(build_s, 4),
            "peak_rss_mb": round(_peak_rss_mb(), 1),
            "us_per_arm_step": round(float(us.min()), 3),
            "us_per_arm_step_median": round(float(np.median(us)), 3),
            "steps": 5 * chunk}


def _spawn(backend: str, n: int, threads: int, minv_method: str, budget_s: float) -> dict:
    cmd = [sys.executable, os.path.abspath(__file__), "--one", backend, str(n), str(threads),
           minv_method, str(budget_s)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        return {"backend": backend, "arms": n, "threads": threads, "error":
                (out.stderr.strip().splitlines() or ["?"])[-1]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--arms", default="7,70,700,2000", help="comma-separated arm counts")
    ap.add_argument("--threads", default="1,2", help="comma-separated thread counts")
    ap.add_argument("--minv", default="aba,rnea_inv", help="ArmBatch minv_method(s)")
    ap.add_argument("--formation-max", type=int, default=140,
                    help="largest n for the combined Formation (default 140)")
    ap.add_argument("--budget", type=float, default=2.0, help="seconds of timing per config")
    ap.add_argument("--crossover", action="store_true",
                    help="Formation vs ArmBatch (1 thread, aba) at n = 7..140")
    ap.add_argument("--one", nargs=5, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        backend, n, threads, method, budget = a.one
        print(json.dumps(run_one(backend, int(n), int(threads), method, float(budget))))
        return 0
    if a.crossover:
        for n in (7, 14, 21, 28, 35, 49, 70, 105, 140):
            print(json.dumps(_spawn("formation", n, 1, "aba", a.budget)), flush=True)
            print(json.dumps(_spawn("batch", n, 1, "aba", a.budget)), flush=True)
        return 0
    for n in (int(x) for x in a.arms.split(",")):
        if n <= a.formation_max:
            print(json.dumps(_spawn("formation", n, 1, "aba", a.budget)), flush=True)
        for method in a.minv.split(","):
            for th in (int(x) for x in a.threads.split(",")):
                print(json.dumps(_spawn("batch", n, th, method, a.budget)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
