"""Cost of issue 20's [network] + [sensors] in the engine (target: <= 1.3x the ideal run,
linear in edges at 1000 arms).

    python benchmarks/bench_network.py                       # paper 60 s + 10..1000 arms
    python benchmarks/bench_network.py --duration 5 --repeat 12 --calls   # a loaded machine
    python benchmarks/bench_network.py --duration 0 --arms 10,100,300,1000

The imperfect run is the issue's realistic combination: 10 ms delay + 2 ms jitter, 5 %
Bernoulli loss, 100 Hz messages, 2^17 counts/rev, differentiated velocity at 50 Hz.
Four variants of each scenario (ideal, network only, sensors only, both) run
alternately in one process, ``--repeat`` rounds; the figures are the best round of each
(wall: ``simulate``'s loop wall time; CPU: its thread CPU time, the JIT excluded). The
formations of ``--arms`` are the Table-2 arms tiled on a ring graph (n edges), for
``--arms-duration`` seconds: the per-edge cost is the network's increment per step and
edge, the sensors' the increment per step and joint. ``--calls`` adds the per-call
costs (thread CPU, best of 15 chunks) of the Pinocchio calls the sensors change and of
the small kernels, and the network kernel alone on rings of 7 to 3000 edges.
"""
from __future__ import annotations

import argparse
import json
import time

from mmctl import load_scenario, simulate
from mmctl.sim.bench import tiled_scenario

NETWORK = {"delay": 0.01, "jitter": 0.002, "loss": 0.05, "period": 0.01}
SENSORS = {"counts_per_rev": 2 ** 17, "velocity": "differentiated", "velocity_cutoff": 50.0}
REALISTIC = {"network": NETWORK, "sensors": SENSORS}
TABLE2_DOF = 2                  # the tiled Table-2 arms' joints
VARIANTS = {"ideal": {}, "network": {"network": NETWORK}, "sensors": {"sensors": SENSORS},
            "both": REALISTIC}


def compare(base, duration: float, repeat: int) -> dict:
    """Best-of-``repeat`` wall and CPU seconds of the four variants of ``base``, run
    alternately, and their ratios to the ideal run."""
    scens = {k: base.with_overrides(v) if v else base for k, v in VARIANTS.items()}
    wall = {k: float("inf") for k in scens}
    cpu = dict(wall)
    status = {}
    for _ in range(repeat):
        for name, scen in scens.items():
            r = simulate(scen, duration=duration, progress=False)
            wall[name] = min(wall[name], r.wall_time_s)
            cpu[name] = min(cpu[name], r.meta["cpu_time_s"])
            status[name] = r.status
    steps = int(round(duration / base.simulation.dt))
    out = {"scenario": base.name, "arms": base.n, "edges": len(base.graph.edges),
           "steps": steps,
           "wall_s": wall, "cpu_s": cpu, "status": status,
           "ratio_wall": {k: wall[k] / wall["ideal"] for k in scens},
           "ratio_cpu": {k: cpu[k] / cpu["ideal"] for k in scens},
           "us_per_step_wall": {k: 1e6 * wall[k] / steps for k in scens}}
    return out


def per_edge(res: dict, dof: int) -> dict:
    """µs per step and edge (network), per step and joint (sensors), from the CPU times."""
    steps, E, m = res["steps"], res["edges"], res["arms"] * dof
    c = res["cpu_s"]
    return {"us_per_edge_step_network": 1e6 * (c["network"] - c["ideal"]) / steps / E,
            "us_per_joint_step_sensors": 1e6 * (c["sensors"] - c["ideal"]) / steps / m,
            "us_per_edge_step_both": 1e6 * (c["both"] - c["ideal"]) / steps / E}


def _best(f, calls: int, rounds: int = 15) -> float:
    """µs per call of ``f()``: the best of ``rounds`` chunks of ``calls`` (thread CPU)."""
    best = float("inf")
    for _ in range(rounds):
        c0 = time.thread_time()
        for _ in range(calls):
            f()
        best = min(best, (time.thread_time() - c0) / calls)
    return 1e6 * best


def call_costs(arms=(7, 100, 1000, 3000)) -> dict:
    """µs per call of the per-step calls the two sections add or change: the ideal
    step's ``aba_minv`` against the sensed step's ``minv_flat`` + ``aba_flat`` (paper
    formation, and the batched backend at 1000 arms), the sensors' and the plant's small
    kernels, and the network kernel per edge on tiled rings (its O(edges) claim)."""
    import numpy as np

    from mmctl._jit import entry_point
    from mmctl.sim import kernels as sk
    from mmctl.sim import network_kernels as nk
    from mmctl.sim.network import network_arrays, sensor_arrays
    from mmctl.sim.network_config import NetworkConfig, SensorsConfig
    from mmctl.sim.system import System, stacked_aba_minv, stacked_minv
    paper = load_scenario("paper")
    out = {"dynamics": [], "network_step": []}
    for n in (7, 1000):
        sysm = System(paper if n == 7 else tiled_scenario(paper, n, "ring"))
        dyn = sysm.dynamics
        st = sysm.initial_state()
        q, dq = st["q"].reshape(-1).copy(), st["dq"].reshape(-1).copy()
        tau = np.zeros_like(q)
        am, mi = stacked_aba_minv(dyn), stacked_minv(dyn)
        reps = 2000 if n == 7 else 5
        row = {"arms": n, "backend": type(dyn).__name__,
               "aba_minv_us": _best(lambda: am(q, dq, tau), reps),
               "minv_flat_us": _best(lambda: mi(q), reps),
               "aba_flat_us": _best(lambda: dyn.aba_flat(q, dq, tau), reps)}
        m = q.size
        sen = sensor_arrays(SensorsConfig(**SENSORS), paper.simulation.dt, m)
        F, I, X = sen["SENF"], sen["SENI"], sen["SENX"]
        meas, _ = entry_point(nk.sensors_measure, (0, 1e-3, F, I, X, q, dq))
        pst, _ = entry_point(sk.plant_step_measured, (0, 1e-3, tau, q.copy(), dq.copy(), F, I, X))
        qq, dd = q.copy(), dq.copy()
        row["sensors_measure_us"] = _best(lambda: meas(1, 1e-3, F, I, X, q, dq), reps * 5)
        row["plant_step_measured_us"] = _best(
            lambda: pst(1, 1e-3, tau, qq, dd, F, I, X), reps * 5)
        out["dynamics"].append(row)
    cfg = NetworkConfig(**NETWORK)
    for n in arms:
        sysm = System(paper if n == 7 else tiled_scenario(paper, n, "ring"))
        kd = sysm.observer.kernel_data()
        arrs = network_arrays(cfg, kd.iprm, paper.simulation.dt, sysm.N)
        NF, NI, ring = arrs["NETF"], arrs["NETI"], arrs["NRING"]
        E = int(NI[nk.NI_E])
        qhat = np.zeros((sysm.n, sysm.N))
        held = np.zeros((2 * arrs["nnz"], sysm.N))
        kk = [0]

        def one():
            nk.network_step(kk[0], NF, NI, ring, qhat, qhat, held)
            kk[0] += 1
        us = _best(one, 1000)
        out["network_step"].append({"arms": n, "edges": E, "us_per_call": us,
                                    "us_per_edge": us / E})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=60.0, help="paper run (s; 0: skip)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--arms", default="10,100,300,1000",
                    help="tiled ring formations, comma-separated ('0': skip)")
    ap.add_argument("--arms-duration", type=float, default=1.0)
    ap.add_argument("--arms-repeat", type=int, default=3)
    ap.add_argument("--calls", action="store_true",
                    help="also the per-call costs (Pinocchio calls, the small kernels, the "
                         "network kernel per edge)")
    ap.add_argument("--json", action="store_true", help="print the JSON only")
    a = ap.parse_args(argv)
    paper = load_scenario("paper")
    out = {}
    if a.duration > 0:
        out["paper"] = compare(paper, a.duration, a.repeat)
    arms = [int(x) for x in a.arms.split(",") if int(x) > 0]
    out["tiled"] = []
    for n in arms:
        res = compare(tiled_scenario(paper, n, "ring"), a.arms_duration, a.arms_repeat)
        res.update(per_edge(res, TABLE2_DOF))
        out["tiled"].append(res)
    if a.calls:
        out["calls"] = call_costs()
    if a.json:
        print(json.dumps(out, indent=1))
        return
    if "paper" in out:
        p = out["paper"]
        print(f"paper, {a.duration:g} s ({p['steps']} steps), best of {a.repeat}:")
        print("| variant | wall s | µs/step | wall ratio | CPU ratio |")
        print("|---|---|---|---|---|")
        for k in VARIANTS:
            print(f"| {k} | {p['wall_s'][k]:.3f} | {p['us_per_step_wall'][k]:.2f} | "
                  f"{p['ratio_wall'][k]:.3f} | {p['ratio_cpu'][k]:.3f} |")
    if out["tiled"]:
        print("\n| arms (ring) | edges | ideal µs/step | both / ideal (CPU) | network µs per "
              "edge-step | sensors µs per joint-step | both µs per edge-step |")
        print("|---|---|---|---|---|---|---|")
        for r in out["tiled"]:
            print(f"| {r['arms']} | {r['edges']} | {1e6 * r['cpu_s']['ideal'] / r['steps']:.1f}"
                  f" | {r['ratio_cpu']['both']:.3f} | {r['us_per_edge_step_network']:.3f} | "
                  f"{r['us_per_joint_step_sensors']:.3f} | {r['us_per_edge_step_both']:.3f} |")
    if a.calls:
        print("\n| arms | backend | aba_minv µs | minv_flat µs | aba_flat µs | sensors_measure "
              "µs | plant_step_measured µs |")
        print("|---|---|---|---|---|---|---|")
        for r in out["calls"]["dynamics"]:
            print(f"| {r['arms']} | {r['backend']} | {r['aba_minv_us']:.2f} | "
                  f"{r['minv_flat_us']:.2f} | {r['aba_flat_us']:.2f} | "
                  f"{r['sensors_measure_us']:.2f} | {r['plant_step_measured_us']:.2f} |")
        print("\n| arms (ring) | edges | network_step µs | µs per edge |")
        print("|---|---|---|---|")
        for r in out["calls"]["network_step"]:
            print(f"| {r['arms']} | {r['edges']} | {r['us_per_call']:.2f} | "
                  f"{r['us_per_edge']:.4f} |")
    print("\n" + json.dumps(out))


if __name__ == "__main__":
    main()
