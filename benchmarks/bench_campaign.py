"""Campaign throughput on Dask (issue 11 targets), printed as JSON.

    python benchmarks/bench_campaign.py                 # 100 runs of the 30 s paper scenario
    python benchmarks/bench_campaign.py --runs 20 --duration 10

Measures, in one process, on an embedded LocalCluster of ``--workers`` processes
(default: one per core):

* ``single_run_s``: median wall of one task done in this process, warm (build the
  scenario, simulate, compute the metrics: exactly what a worker does per run);
* ``campaign_wall_s``: ``Campaign.run`` of a Monte-Carlo campaign of ``--runs`` runs
  (``initial.q`` drawn uniformly, so every run is distinct), from the cluster start to
  the last file (table, plots, report) written; ``run_tasks_wall_s``: the executor
  alone on the same tasks and a running cluster;
* ``ratio`` = campaign_wall / (runs x single_run / workers) (target <= 1.15) and the
  same for the executor alone;
* ``process_pool_wall_s``: the same tasks on a warm ``ProcessPoolExecutor`` of as many
  processes (no Dask): the machine's own cost of concurrent simulations, and
  ``run_tasks_vs_pool`` = executor wall / pool wall;
* scheduler overhead per task: ``idle_gap_ms`` — mean time a worker sits idle between
  the end of one task and the start of its next (dispatch, result transfer);
  ``overhead_per_task_ms`` — (executor wall x workers − Σ task walls) / runs, which
  also carries the ramp-up and the tail; ``noop_task_ms`` — executor wall x workers per
  task for tasks that do nothing (target < 50 ms).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=100)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--noop", type=int, default=200, help="no-op tasks for the dispatch cost")
    args = ap.parse_args(argv)

    import dask
    from distributed import Client, LocalCluster

    from mmctl.campaign import Campaign, run_tasks
    from mmctl.campaign.executor import _WORKER_CONFIG, run_task, warm_up

    camp = Campaign.from_dict({
        "name": "bench", "scenario": "paper", "duration": args.duration, "seed": 11,
        "axis": [{"kind": "random", "key": "initial.q", "distribution": "uniform",
                  "low": [1.5, 1.5], "high": [2.5, 2.5], "samples": args.runs}]})
    tasks = camp.tasks()
    load0 = os.getloadavg()

    warm_up(tasks[0].scenario)
    singles = []
    for t in tasks[:3]:
        t0 = time.perf_counter()
        r = run_task(t)
        singles.append(time.perf_counter() - t0)
        assert r["ok"], r["status"]
    single = statistics.median(singles)
    ideal = args.runs * single / args.workers

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        df = camp.run(out_dir=os.path.join(tmp, "campaign"), workers=args.workers,
                      progress=False)
        campaign_wall = time.perf_counter() - t0
        assert len(df) == args.runs and bool(df["ok"].all())

        with dask.config.set(_WORKER_CONFIG):      # the embedded cluster's settings
            cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
        client = Client(cluster)
        try:
            run_tasks(tasks[:args.workers], client=client, progress=False)   # warm the workers
            t0 = time.perf_counter()
            res = run_tasks(tasks, client=client, progress=False)
            exec_wall = time.perf_counter() - t0
            t0 = time.perf_counter()
            run_tasks([None] * args.noop, client=client, fn=warm_up, progress=False)
            noop_wall = time.perf_counter() - t0
        finally:
            client.close()
            cluster.close()

    # the same tasks on a plain process pool (no Dask), warmed the same way: what two
    # concurrent simulations cost on this machine, whatever runs them
    import concurrent.futures as cf
    import multiprocessing
    with cf.ProcessPoolExecutor(args.workers, mp_context=multiprocessing.get_context("spawn"),
                                initializer=warm_up) as pool:
        list(pool.map(run_task, tasks[:args.workers]))
        t0 = time.perf_counter()
        pool_res = list(pool.map(run_task, tasks))
        pool_wall = time.perf_counter() - t0
    assert all(r["ok"] for r in pool_res)

    by_worker: dict[str, list] = {}
    for r in res:
        by_worker.setdefault(r["worker"], []).append((r["started"], r["finished"]))
    gaps = []
    for spans in by_worker.values():
        spans.sort()
        gaps += [b[0] - a[1] for a, b in zip(spans, spans[1:])]
    task_sum = sum(r["wall_time_s"] for r in res)
    out = {
        "runs": args.runs, "duration_s": args.duration, "workers": args.workers,
        "cpu_count": os.cpu_count(), "loadavg_before": load0, "loadavg_after": os.getloadavg(),
        "single_run_s": single, "single_runs_s": singles,
        "ideal_s": ideal,
        "campaign_wall_s": campaign_wall, "ratio": campaign_wall / ideal,
        "run_tasks_wall_s": exec_wall, "run_tasks_ratio": exec_wall / ideal,
        "mean_task_wall_s": task_sum / len(res),
        "process_pool_wall_s": pool_wall, "process_pool_ratio": pool_wall / ideal,
        "run_tasks_vs_pool": exec_wall / pool_wall,
        "mean_task_wall_pool_s": sum(r["wall_time_s"] for r in pool_res) / len(pool_res),
        "idle_gap_ms": 1e3 * statistics.mean(gaps) if gaps else None,
        "overhead_per_task_ms": 1e3 * (exec_wall * args.workers - task_sum) / len(res),
        "noop_task_ms": 1e3 * noop_wall * args.workers / args.noop,
        "targets": {"ratio": 1.15, "overhead_ms": 50.0},
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
