"""``mmctl bench [SCENARIO] [--duration S] [--path auto|fast|generic] [--json]``."""
from __future__ import annotations

import json

from ..sim.bench import bench
from ..sim.scenario import horizon_steps, load_scenario
from . import finite_number


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="time the engine against its Pinocchio floor",
                       description="Run a scenario (default: paper, full horizon) and a loop of "
                                   "only the Pinocchio calls the engine needs per step; report "
                                   "wall times, their ratio and the real-time factor.")
    p.add_argument("scenario", nargs="?", default="paper")
    p.add_argument("--duration", type=finite_number, metavar="S", help="simulated seconds")
    p.add_argument("--path", choices=("auto", "fast", "generic"), default="auto",
                   help="engine path: auto (fast when the scenario allows it, default), "
                        "fast (error if impossible) or generic")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args) -> int:
    scen = load_scenario(args.scenario)
    if args.duration is not None:
        horizon_steps(scen, args.duration)       # > 0, >= dt, within the size limits
    fast = {"auto": None, "fast": True, "generic": False}[getattr(args, "path", "auto")]
    r = bench(scen, duration=args.duration, fast=fast)
    if args.json:
        keys = ("scenario", "steps", "engine", "engine_wall_s", "floor_wall_s", "ratio",
                "realtime_factor", "floor_generic_wall_s", "ratio_generic_floor",
                "simulate_call_s", "jit_load_s")
        print(json.dumps({k: r[k] for k in keys} | {"status": r["status"]}))
    else:
        steps = r["steps"]
        print(f"scenario {r['scenario']}: {steps} steps ({r['simulated_s']} s simulated), "
              f"{r['engine']} path")
        print(f"  engine {r['engine_wall_s']:.2f} s ({r['us_per_step_engine']:.1f} us/step), "
              f"floor {r['floor_wall_s']:.2f} s ({r['us_per_step_floor']:.1f} us/step, "
              f"the {r['engine']} path's Pinocchio calls)")
        print(f"  ratio engine/floor {r['ratio']:.2f}, real-time factor {r['realtime_factor']:.1f}")
        print(f"  generic floor (inverse_mass + forward_dynamics) "
              f"{r['floor_generic_wall_s']:.2f} s "
              f"({1e6 * r['floor_generic_wall_s'] / steps:.1f} us/step): "
              f"ratio {r['ratio_generic_floor']:.2f}")
        print(f"  simulate() call {r['simulate_call_s']:.2f} s incl. JIT load "
              f"{r['jit_load_s']:.2f} s")
        print(f"  run status: {r['status']}")
    return 0
