"""This checkout against another commit, in one process, chunk by chunk (issue 18).

    python benchmarks/bench_ab.py --base 4fb301d                 # engine step, paper
    python benchmarks/bench_ab.py --base 4fb301d --controller 7  # Controller.update
    python benchmarks/bench_ab.py --base HEAD~3 --controller 1000 --chunks 12 --size 20

The other commit's ``mmctl`` package is exported (``git archive``) into a temporary
folder as the package ``mmctl_base`` (mmctl imports itself relatively, so both load side
by side). The two versions then alternate chunk by chunk in this one process, so a
shared machine's drift hits both alike: an engine chunk (the Pinocchio pair and the
fused step, the loop of ``simulate``) followed by a floor chunk (the same version's
Pinocchio pair alone), or ``Controller.update`` chunks followed by its M⁻¹ call alone.
Thread CPU time; prints best and median chunks, the ratios and the median of the
paired this / base chunk ratios. The numba cache of the exported copy is built on the
first run (a minute or two).
"""
from __future__ import annotations

import argparse
import importlib
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def export(rev: str, into: Path) -> None:
    """``rev``'s mmctl package as ``into/mmctl_base``."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "mmctl"], check=True,
                         capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=tar, check=True)
    (into / "mmctl").rename(into / "mmctl_base")


def _mod(pkg: str, name: str):
    return importlib.import_module(f"{pkg}.{name}")


def engine_setup(pkg: str, steps: int) -> dict:
    scen = _mod(pkg, "sim.scenario").load_scenario("paper")
    system, eng, sk = _mod(pkg, "sim.system"), _mod(pkg, "sim.engine"), _mod(pkg, "sim.kernels")
    sysm = system.System(scen)
    plan = _mod(pkg, "sim.plan").Plan(sysm, steps, eng._log_arms(scen, sysm.n))
    eng.attach_imperfections(plan)
    step, tbl, keep, _ = _mod(pkg, "sim.jit_step").compiled_packed_step(plan, announce=False)
    X, S = plan.X, plan.S
    q, dq, tau = X[sk.X_Q], X[sk.X_DQ], S[sk.S_TAUF]
    return {"pair": system.stacked_aba_minv(sysm.dynamics), "step": step, "tbl": tbl,
            "keep": keep, "plan": plan, "x": (q, dq, tau), "x2": (q.copy(), dq.copy(), tau.copy()),
            "k": 0}


def engine_chunk(v: dict, size: int) -> tuple[float, float]:
    pair, step, tbl = v["pair"], v["step"], v["tbl"]
    q, dq, tau = v["x"]
    k = v["k"]
    a = time.thread_time()
    for i in range(size):
        ddq0, Minv = pair(q, dq, tau)
        if step(k + i, tbl, ddq0, Minv):
            raise SystemExit(f"the step failed at k = {k + i}")
    b = time.thread_time()
    q2, dq2, t2 = v["x2"]
    for i in range(size):
        pair(q2, dq2, t2)
    c = time.thread_time()
    v["k"] = k + size
    return (b - a) / size * 1e6, (c - b) / size * 1e6


def controller_setup(pkg: str, arms: int) -> dict:
    scen = _mod(pkg, "sim.scenario").load_scenario("paper")
    if arms != 7:
        scen = _mod(pkg, "sim.bench").tiled_scenario(scen, arms)
    ctrl = _mod(pkg, "sim.io_controller").Controller(scen)
    q, dq = ctrl.initial_state()
    ctrl.reset(q, dq, t=0.0)
    return {"c": ctrl, "q": np.ascontiguousarray(q), "dq": np.ascontiguousarray(dq), "k": 0}


def controller_chunk(v: dict, size: int) -> tuple[float, float]:
    ctrl, q, dq, k = v["c"], v["q"], v["dq"], v["k"]
    dt = ctrl.dt
    a = time.thread_time()
    for i in range(size):
        ctrl.update((k + i) * dt, q, dq)
    b = time.thread_time()
    qf = q.reshape(-1)
    for i in range(size):
        ctrl._minv(qf)
    c = time.thread_time()
    v["k"] = k + size
    return (b - a) / size * 1e6, (c - b) / size * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", required=True, help="the other commit (any git revision)")
    ap.add_argument("--controller", type=int, metavar="ARMS",
                    help="time Controller.update at ARMS arms instead of the engine step")
    ap.add_argument("--chunks", type=int, default=None)
    ap.add_argument("--size", type=int, default=None, help="steps or updates per chunk")
    a = ap.parse_args(argv)
    ctl = a.controller is not None
    chunks = a.chunks or (40 if ctl else 150)
    size = a.size or (300 if ctl else 1000)
    if ctl and chunks * size * 1e-3 > 15.0:
        ap.error("the controller runs open loop (q held): keep chunks x size <= 15 000 "
                 "updates (the QPPC envelope closes around a held error)")
    with tempfile.TemporaryDirectory() as tmp:
        export(a.base, Path(tmp))
        sys.path.insert(0, tmp)
        names = {"base": "mmctl_base", "this": "mmctl"}
        if ctl:
            V = {k: controller_setup(p, a.controller) for k, p in names.items()}
            chunk, what, floor = controller_chunk, f"Controller.update, {a.controller} arms", "M⁻¹"
        else:
            V = {k: engine_setup(p, chunks * size + 10) for k, p in names.items()}
            chunk, what, floor = engine_chunk, "engine step, paper", "floor"
        res = {k: ([], []) for k in V}
        for _ in range(chunks):
            for k, v in V.items():
                x, f = chunk(v, size)
                res[k][0].append(x)
                res[k][1].append(f)
    print(f"{what}: {chunks} chunks of {size}, thread CPU µs, base = {a.base}")
    for k, (x, f) in res.items():
        x, f = np.array(x), np.array(f)
        print(f"  {k:4s} best {x.min():9.2f} median {np.median(x):9.2f} | {floor} best "
              f"{f.min():9.2f} median {np.median(f):9.2f} | ratio best {x.min() / f.min():.3f}"
              f" median of chunks {np.median(x / f):.3f}")
    pairs = np.array(res["this"][0]) / np.array(res["base"][0])
    print(f"  this / base, median of the paired chunks: {np.median(pairs):.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
