"""Engine benchmarks (issues 9 and 10): ``mmctl bench`` numbers, measured in one run.

    python benchmarks/bench_engine.py                      # paper 350 s + the arm sweep
    python benchmarks/bench_engine.py --paper-only --repeat 3
    python benchmarks/bench_engine.py --arms 7,70,700,2000 --duration 2 --threads 1,2
    python benchmarks/bench_engine.py --json

* paper: the 350 s paper scenario (7 Table-2 arms x 2 joints, 350 000 steps): engine
  wall and CPU time against the floor of its Pinocchio calls (``mmctl.sim.bench``), the
  best of ``--repeat`` runs; ``ratio_cpu`` (thread CPU time) is the robust figure on a
  shared machine, ``ratio`` (wall) the one a user sees.
* arms: the Table-2 arms tiled over N arms on a chain (``mmctl bench --arms N``), each N
  in a fresh subprocess (peak RSS is per process), for each thread count: build time,
  µs per arm-step (CPU), peak RSS; the 2-thread speed-up.
Prints one JSON line per measurement (``--json``: one object at the end).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys

ONE = r"""
import json, sys
from mmctl.sim.bench import bench, tiled_scenario
from mmctl.sim.scenario import load_scenario
n, T, threads = int(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
scen = tiled_scenario(load_scenario("paper"), n, "chain")
if threads != 1:
    scen = scen.with_overrides({"simulation": {"threads": threads}})
bench(scen, duration=min(T, 0.05))            # JIT load outside the measurement
r = bench(scen, duration=T)
r["us_per_arm_step_cpu"] = 1e6 * r["engine_cpu_s"] / r["steps"] / r["arms"]
print(json.dumps(r))
"""


def paper(repeat: int) -> dict:
    from mmctl.sim.bench import bench
    from mmctl.sim.scenario import load_scenario
    scen = load_scenario("paper")
    bench(scen, duration=0.05)
    runs = [bench(scen) for _ in range(repeat)]
    best = min(runs, key=lambda r: r["ratio_cpu"])
    return {"what": "paper-350s", "runs": runs, "best": best,
            "ratio_cpu_all": [r["ratio_cpu"] for r in runs],
            "ratio_wall_all": [r["ratio"] for r in runs]}


def arms_point(n: int, T: float, threads: int) -> dict:
    out = subprocess.run([sys.executable, "-c", ONE, str(n), str(T), str(threads)],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--paper-only", action="store_true")
    ap.add_argument("--arms", default="7,70,700,2000")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated s per arm point")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    res = {"paper": paper(a.repeat)}
    if not a.json:
        b = res["paper"]["best"]
        print(json.dumps({k: b[k] for k in ("engine_wall_s", "floor_wall_s", "ratio",
                                            "engine_cpu_s", "floor_cpu_s", "ratio_cpu")}))
    if not a.paper_only:
        pts = []
        for n in (int(x) for x in a.arms.split(",")):
            for th in (int(x) for x in a.threads.split(",")):
                r = arms_point(n, a.duration, th)
                pts.append(r)
                if not a.json:
                    print(json.dumps({k: r[k] for k in ("arms", "threads", "build_s",
                                                        "us_per_arm_step", "us_per_arm_step_cpu",
                                                        "ratio", "ratio_cpu", "peak_rss_mb")}))
        res["arms"] = pts
    if a.json:
        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
