"""Plants (issue 19): µs per ``step()`` of each plant on the paper formation.

The 7 Table-2 arms of ``paper.toml`` (paper gravity, its faults and disturbance, dt =
1 ms), built by :func:`mmctl.sim.plants_factory.make_plant`. Each plant steps a held
sinusoidal torque; the plants are timed in interleaved chunks (A B C A B C ...) so that
all see the same machine load (the machine is shared); ``us_per_step`` is the best
chunk, ``us_per_step_median`` the median. ``engine_us`` (MuJoCo only): ``mj_step``
alone, without the adapter's Python (faults, Γ, index copies).

    python benchmarks/bench_plants.py            # JSON lines, one per plant
    python benchmarks/bench_plants.py --steps 2000 --chunks 7
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=1000, help="steps per chunk")
    ap.add_argument("--chunks", type=int, default=7)
    ap.add_argument("--plants", default="pinocchio,mujoco,drake")
    args = ap.parse_args(argv)
    from mmctl.sim.engine import System
    from mmctl.sim.plants_factory import make_plant
    from mmctl.sim.scenario import load_scenario
    s = load_scenario("paper")
    sysm = System(s)
    kinds = args.plants.split(",")
    plants = {k: make_plant(s, k, system=sysm) for k in kinds}
    n, N = sysm.n, sysm.N
    st = sysm.initial_state()
    times = {k: [] for k in kinds}
    for p in plants.values():
        p.reset(st["q"], st["dq"])
    tau = np.zeros((n, N))
    for _ in range(args.chunks):
        for k, p in plants.items():
            t0 = time.perf_counter()
            for j in range(args.steps):
                tau[:] = np.sin(0.001 * j)
                p.step(tau)
            times[k].append((time.perf_counter() - t0) / args.steps * 1e6)
    for k in kinds:
        row = {"plant": k, "arms": n, "joints": N, "steps": args.steps * args.chunks,
               "us_per_step": round(min(times[k]), 2),
               "us_per_step_median": round(statistics.median(times[k]), 2),
               "loadavg": round(os.getloadavg()[0], 2)}
        if k == "mujoco":
            import mujoco
            p = plants[k]
            t0 = time.perf_counter()
            for _ in range(args.steps):
                mujoco.mj_step(p.model, p.data)
            row["engine_us"] = round((time.perf_counter() - t0) / args.steps * 1e6, 2)
        print(json.dumps(row))


if __name__ == "__main__":
    main()
