"""``mmctl bench [SCENARIO] [--duration S] [--arms N] [--graph chain|tree|ring]
[--threads T] [--json]``: the engine against its Pinocchio floor."""
from __future__ import annotations

import json

from ..errors import ParameterError
from . import command, finite_number, plant_spec, require_plant, scenario_help

#: the keys of ``--json`` (issue 10), then the extra ones
JSON_KEYS = ("arms", "steps", "build_s", "engine_wall_s", "floor_wall_s", "ratio",
             "us_per_arm_step", "peak_rss_mb", "threads")
EXTRA_KEYS = ("scenario", "simulated_s", "engine_cpu_s", "floor_cpu_s", "ratio_cpu",
              "us_per_step_engine", "us_per_step_floor", "realtime_factor", "jit_load_s",
              "status")


def add_parser(sub) -> None:
    from ..multiagent.graph import GRAPHS
    p = command(
        sub, "bench", help="time the engine against its Pinocchio floor",
        description="Build and run a scenario (default: paper, full horizon) and a loop of "
                    "only the rigid-body calls the engine makes per step (Pinocchio's "
                    "forward dynamics ABA and the inverse mass matrix M^-1); report the build "
                    "time, wall and CPU times, their ratio, the cost per arm-step and the peak "
                    "memory. --arms N tiles the paper's Table-2 arms R-1..R-7 over N arms "
                    "on a --graph.",
        examples=["mmctl bench                                   # paper, 350 s",
                  "mmctl bench any-arm --duration 2",
                  "mmctl bench --arms 2000 --duration 1 --threads 2 --json",
                  "mmctl bench --controller --arms 1000 --json   # Controller.update",
                  "mmctl bench --plant mujoco --json            # + the run on MuJoCo"])
    p.add_argument("scenario", nargs="?", default="paper", metavar="SCENARIO",
                   help=scenario_help())
    p.add_argument("--duration", type=finite_number, metavar="S",
                   help="simulated seconds (default: the scenario's)")
    p.add_argument("--arms", type=int, metavar="N", help="tile the Table-2 arms over N arms")
    p.add_argument("--graph", default="chain", choices=GRAPHS,
                   help="graph of the tiled formation (default chain; leader pinned to arm 1)")
    p.add_argument("--threads", type=int, default=1, metavar="N",
                   help="threads of the batched dynamics (default 1)")
    p.add_argument("--controller", action="store_true",
                   help="time mmctl.Controller.update called from a Python loop (per call "
                        "and per arm), against the engine's step in the same run")
    p.add_argument("--updates", type=int, default=3000, metavar="N",
                   help="with --controller: timed update calls (default 3000)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plant", type=plant_spec, metavar="ENGINE[:DYNAMICS]",
                   help="also run the scenario on an outside simulator (mujoco, drake; "
                        ":urdf keeps the URDF's damping and friction) and report its wall "
                        "time over the engine's (--json: <engine>_over_engine)")
    p.set_defaults(func=run)

def run(args) -> int:
    from ..sim.bench import bench, tiled_scenario
    from ..sim.scenario import horizon_steps, load_scenario
    if args.arms is not None and args.arms < 1:
        raise ParameterError(f"--arms must be a whole number >= 1, got {args.arms}")
    if args.threads < 1:
        raise ParameterError(f"--threads must be >= 1, got {args.threads}")
    scen = load_scenario(args.scenario)
    if args.arms is not None:
        scen = tiled_scenario(scen, args.arms, args.graph)
    if args.threads != 1:
        scen = scen.with_overrides({"simulation": {"threads": args.threads}})
    if args.controller:
        from ..sim.bench import bench_controller
        if args.updates < 1:
            raise ParameterError(f"--updates must be a whole number >= 1, got {args.updates}")
        horizon_steps(scen, (args.updates + 50) * scen.simulation.dt, what="--updates")
        r = bench_controller(scen, updates=args.updates)
        if args.json:
            print(json.dumps(r))
            return 0
        print(f"scenario {r['scenario']}: {r['arms']} arms, {r['updates']} Controller.update "
              f"calls: {r['us_per_update']:.1f} us a call, {r['us_per_arm_update']:.2f} us "
              f"per arm (its Pinocchio M^-1 call alone {r['us_per_update_floor']:.1f} us); "
              f"the engine's step {r['us_per_step_engine']:.1f} us "
              f"(update / engine step {r['update_over_engine_step']:.2f})")
        return 0
    if args.duration is not None:
        horizon_steps(scen, args.duration)       # > 0, >= dt, within the size limits
    plant = args.plant if args.plant and args.plant["engine"] != "pinocchio" else None
    if plant is not None:                       # before any work: installed, and allowed
        require_plant(plant)
        scen.with_overrides({"plant": plant})
    r = bench(scen, duration=args.duration, plant=plant)
    pkeys = ()
    if plant is not None:
        e = plant["engine"]
        pkeys = ("plant", "plant_wall_s", "plant_cpu_s", "us_per_step_plant", "plant_status",
                 f"{e}_over_engine", f"{e}_over_engine_cpu")
    if args.json:
        print(json.dumps({k: r[k] for k in JSON_KEYS + EXTRA_KEYS + pkeys}))
        return 0
    steps = r["steps"]
    print(f"scenario {r['scenario']}: {r['arms']} arms, {steps} steps "
          f"({r['simulated_s']:g} s simulated), built in {r['build_s']:.2f} s")
    print(f"  engine {r['engine_wall_s']:.2f} s wall ({r['us_per_step_engine']:.1f} us/step, "
          f"{r['us_per_arm_step']:.2f} us per arm-step), floor {r['floor_wall_s']:.2f} s "
          f"({r['us_per_step_floor']:.1f} us/step: the engine's Pinocchio calls)")
    print(f"  ratio engine/floor {r['ratio']:.2f} wall, {r['ratio_cpu']:.2f} CPU; "
          f"real-time factor {r['realtime_factor']:.1f}; peak RSS {r['peak_rss_mb']:.0f} MB")
    print(f"  JIT load {r['jit_load_s']:.2f} s; run status: {r['status']}")
    if plant is not None:
        e = plant["engine"]
        print(f"  on {e}:{plant['dynamics']} {r['plant_wall_s']:.2f} s wall "
              f"({r['us_per_step_plant']:.1f} us/step): {e}/engine {r[e + '_over_engine']:.2f} "
              f"wall, {r[e + '_over_engine_cpu']:.2f} CPU; run status: {r['plant_status']}")
    return 0
