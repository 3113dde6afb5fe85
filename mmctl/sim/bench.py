"""Benchmark: the engine against a floor of its unavoidable Pinocchio calls.

The floor loop makes exactly the dynamics calls the engine makes per step (one
``aba_minv`` of the dynamics model: ABA in the world convention, then the inverse mass
matrix; with ``[sensors]`` its two halves ``minv_flat`` and ``aba_flat``; plus the
feed-forward's model call where it is state dependent), for the same number of steps,
with no controller. ``ratio = engine / floor`` is the engine's own
overhead: everything the fused step computes plus the loop.

With an outside plant (``mmctl bench --plant mujoco``) the same scenario also runs on
MuJoCo (or Drake) right after the engine's run: ``mujoco_over_engine`` is the wall time
of that loop over the engine's (the controller step is the same; the plant's step
replaces the fused Euler update), the target of issue 19 ≤ 2.

:func:`tiled_scenario` builds the large formations of ``mmctl bench --arms N``: the
Table-2 arms R-1..R-7 tiled over N arms, a chain, tree or ring graph, the rest as in
the base scenario.
"""
from __future__ import annotations

import resource
import time

import numpy as np

from ..errors import ParameterError
from ..multiagent.graph import GRAPHS, graph_edges
from .engine import System, simulate
from .network import sensors_exact
from .scenario import Scenario
from .system import stacked_aba_minv


def tiled_scenario(base: Scenario, arms: int, graph: str = "chain") -> Scenario:
    """``base`` with ``arms`` Table-2 arms (R-1..R-7 repeated) on a ``graph`` graph."""
    if isinstance(arms, bool) or not isinstance(arms, (int, np.integer)) or arms < 1:
        raise ParameterError(f"--arms must be a whole number >= 1, got {arms!r}")
    specs = [f"R-{1 + (i % 7)}" for i in range(int(arms))]
    edges, pinned = graph_edges(int(arms), graph)
    import dataclasses
    over = {"formation": {"arms": specs}, "graph": {"edges": edges, "pinned": pinned}}
    scen = base.with_overrides(over)
    return dataclasses.replace(scen, name=f"{base.name}-x{arms}-{graph}")


def floor_loop(system: System, steps: int) -> tuple[float, float]:
    """(wall, CPU) seconds of ``steps`` iterations of the engine's Pinocchio calls per
    step (CPU: this thread's time, less sensitive to a loaded machine)."""
    dyn = system.dynamics
    st = system.initial_state()
    q, dq = st["q"].reshape(-1).copy(), st["dq"].reshape(-1).copy()
    tau = np.zeros_like(q)
    ff = system.feedforward
    dynamic_ff = ff.active and not ff.is_constant(dyn)
    n, N = system.n, system.N
    step = stacked_aba_minv(dyn)                        # the engine's own call
    sen = system.scenario.sensors
    if sen is not None and not sensors_exact(sen):      # M⁻¹ at q_m, then ABA at q
        def step(q, dq, tau):
            Minv = dyn.minv_flat(q)
            return dyn.aba_flat(q, dq, tau), Minv
    t0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(steps):
        ddq, Minv = step(q, dq, tau)
        if dynamic_ff:
            ff.torque(dyn, q.reshape(n, N), dq.reshape(n, N))
    wall, cpu = time.perf_counter() - t0, time.thread_time() - c0
    if steps and not np.isfinite(Minv).all():   # keep the result alive, and sane
        raise RuntimeError("floor loop went non-finite")
    return wall, cpu


def peak_rss_mb() -> float:
    """Peak resident set size of this process (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench(scenario: Scenario, duration: float | None = None, plant: dict | None = None
          ) -> dict:
    """Build and run the scenario, then the floor loop; wall times, per-step costs,
    the ratio, the peak RSS. ``plant``: ``[plant]`` keys of an outside simulator
    (``{"engine": "mujoco", "dynamics": "rigid"}``): the same scenario is then run a
    second time on it, in the same process right after the engine's run, and the result
    has ``plant_wall_s``, ``plant_cpu_s``, ``<engine>_over_engine`` (wall) and
    ``<engine>_over_engine_cpu`` (:func:`plant_ratio`)."""
    if plant is not None and plant.get("engine", "pinocchio") != "pinocchio":
        scenario = scenario.with_overrides({"plant": {"engine": "pinocchio",
                                                      "dynamics": "rigid"}})
    t0 = time.perf_counter()
    system = System(scenario)
    build = time.perf_counter() - t0
    T = scenario.simulation.duration if duration is None else float(duration)
    steps = int(round(T / scenario.simulation.dt))
    t0 = time.perf_counter()
    res = simulate(scenario, duration=T, progress=False, system=system)
    total = time.perf_counter() - t0
    floor, floor_cpu = floor_loop(system, steps)
    eng, eng_cpu = res.wall_time_s, res.meta.get("cpu_time_s", float("nan"))
    n = system.n
    out = {"scenario": scenario.name, "arms": n, "steps": steps, "simulated_s": T,
            "build_s": build, "engine_wall_s": eng, "floor_wall_s": floor,
            "ratio": eng / floor if floor > 0 else float("inf"),
            "engine_cpu_s": eng_cpu, "floor_cpu_s": floor_cpu,
            "ratio_cpu": eng_cpu / floor_cpu if floor_cpu > 0 else float("inf"),
            "threads": int(getattr(system.dynamics, "threads", 1)),
            "realtime_factor": T / eng if eng > 0 else float("inf"),
            "us_per_step_engine": 1e6 * eng / steps, "us_per_step_floor": 1e6 * floor / steps,
            "us_per_arm_step": 1e6 * eng / steps / n,
            "simulate_call_s": total, "jit_load_s": res.meta.get("jit_load_s", 0.0),
            "peak_rss_mb": peak_rss_mb(), "status": res.status}
    if plant is not None and plant.get("engine", "pinocchio") != "pinocchio":
        out.update(plant_ratio(scenario, T, plant, eng, eng_cpu))
    return out


def bench_controller(scenario: Scenario, updates: int = 3000) -> dict:
    """``Controller.update`` called from a plain Python loop, as a user's loop calls it:
    ``updates`` periods of the scenario's closed loop (the plant integrated outside the
    timed call: semi-implicit Euler on the scenario's own dynamics backend, batched
    from 100 arms on); the seconds inside ``update``
    only, per call and per arm, and the engine's cost per step on the same horizon in
    the same run (the ratio: what the Python call costs over the fused loop). The floor
    (``us_per_update_floor``): the update's one Pinocchio call, M⁻¹(q)
    (:func:`~mmctl.sim.system.stacked_minv`), timed alone right after each update.
    ``cpu_us_*``: the same with this thread's CPU time (each includes about one
    ``thread_time`` call, ~0.1-0.3 µs; robust on a loaded machine, where the wall
    figures count the time the thread waits for a core)."""
    from .io_controller import Controller
    from .system import stacked_minv
    system = System(scenario)
    ctrl = Controller(scenario, system=system)
    dyn = system.plant
    minv = stacked_minv(system.dynamics)      # the update's Pinocchio call, timed alone
    q, dq = ctrl.initial_state()
    dt = ctrl.dt
    warm = min(50, updates)
    spent = floor = cpu = cpu_floor = 0.0
    clock, cclock = time.perf_counter, time.thread_time
    for k in range(updates + warm):
        c0 = cclock()
        t0 = clock()
        tau = ctrl.update(k * dt, q, dq)
        t1 = clock()
        c1 = cclock()
        minv(q.reshape(-1))
        t2 = clock()
        if k >= warm:
            spent += t1 - t0
            floor += t2 - t1
            cpu += c1 - c0
            cpu_floor += cclock() - c1
        t = k * dt
        dq = dq + dt * dyn.forward_dynamics(q, dq, system.apply_faults(tau, t),
                                            system.disturbance(t))
        q = q + dt * dq
    T = (updates + warm) * dt
    res = simulate(scenario, duration=T, progress=False, system=System(scenario))
    n = ctrl.n
    us = 1e6 * spent / updates
    eng = 1e6 * res.wall_time_s / int(round(T / dt))
    fl = 1e6 * floor / updates
    return {"scenario": scenario.name, "arms": n, "updates": updates,
            "us_per_update": us, "us_per_arm_update": us / n,
            "us_per_update_floor": fl, "us_per_arm_update_floor": fl / n,
            "update_over_floor": us / fl if fl > 0 else float("inf"),
            "cpu_us_per_update": 1e6 * cpu / updates,
            "cpu_us_per_update_floor": 1e6 * cpu_floor / updates,
            "us_per_step_engine": eng, "update_over_engine_step": us / eng,
            "status": ctrl.state.status}


def plant_ratio(scenario: Scenario, T: float, plant: dict, eng_wall: float,
                eng_cpu: float) -> dict:
    """Run ``scenario`` for ``T`` s on the outside ``plant`` (the same controller step,
    then the simulator's step) and compare its loop's wall and CPU time with the
    engine's (``eng_wall``, ``eng_cpu``, measured just before in this process)."""
    name = plant["engine"]
    scen = scenario.with_overrides({"plant": dict(plant)})
    res = simulate(scen, duration=T, progress=False)
    wall, cpu = res.wall_time_s, res.meta.get("cpu_time_s", float("nan"))
    steps = int(round(T / scenario.simulation.dt))
    return {"plant": dict(plant), "plant_wall_s": wall, "plant_cpu_s": cpu,
            "us_per_step_plant": 1e6 * wall / steps, "plant_status": res.status,
            f"{name}_over_engine": wall / eng_wall if eng_wall > 0 else float("inf"),
            f"{name}_over_engine_cpu": cpu / eng_cpu if eng_cpu > 0 else float("inf")}


__all__ = ["bench", "bench_controller", "plant_ratio", "floor_loop", "tiled_scenario",
           "graph_edges", "GRAPHS", "peak_rss_mb"]
