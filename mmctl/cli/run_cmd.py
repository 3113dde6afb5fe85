"""``mmctl run [SCENARIO] [--set SECTION.KEY=VALUE] [--out DIR] [--duration S]``: one
scenario (default: the paper's experiment) and its result folder."""
from __future__ import annotations

import json
import sys

import numpy as np

from .._io import MARKER
from . import (PLANT_HELP, add_set_option, command, finite_number, plant_spec,
                require_plant, scenario_help)


def add_parser(sub) -> None:
    p = command(
        sub, "run", help="run one scenario and save its results",
        description="Simulate one scenario (default: the paper's experiment) and write "
                    "its result folder DIR (default results/<name>/): trajectory.npz "
                    "(the time series; about 59 MB for the 350 s paper run, see "
                    "[simulation] log_dt and log_arms to shrink it), meta.json, "
                    "metrics.json (the integrated tracking error and control effort per "
                    "joint (IAE, ITAE, ISV), the largest errors once the performance "
                    "funnel has settled (after Ta), the peak torque) and the figures. The first run compiles the numba kernels once and says so.",
        examples=["mmctl run                                   # the paper's experiment, 350 s",
                  "mmctl run any-arm --set qppc.Ta=10 --duration 15",
                  "mmctl run my.toml --out results/try1 --no-figures"])
    p.add_argument("scenario", nargs="?", default="paper", metavar="SCENARIO",
                   help=scenario_help())
    add_set_option(p)
    p.add_argument("--out", metavar="DIR", help="result folder (default results/<name>/); "
                                                "replaced as a whole when the run is saved")
    p.add_argument("--force", action="store_true",
                   help="replace DIR even if it holds files mmctl did not write (they are "
                        "deleted)")
    p.add_argument("--duration", type=finite_number, metavar="S",
                   help="simulated seconds (default: the scenario's)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--html", action="store_true", help="also write formation.html (Meshcat)")
    p.add_argument("--json", action="store_true", help="print metrics.json to stdout")
    p.add_argument("--plant", type=plant_spec, metavar="ENGINE[:DYNAMICS]", help=PLANT_HELP)
    p.set_defaults(func=run)


def run(args) -> int:
    from ..analysis.pipeline import run_and_save
    from ..sim.scenario import horizon_steps, load_scenario
    scen = load_scenario(args.scenario, sets=args.sets)
    if args.plant is not None:
        require_plant(args.plant)
        scen = scen.with_overrides({"plant": args.plant})
    if args.duration is not None:
        horizon_steps(scen, args.duration)
    res, metrics, out = run_and_save(scen, args.out, duration=args.duration,
                                     progress=False if args.quiet else None,
                                     figures=not args.no_figures, html=args.html,
                                     force=args.force)
    if args.json:
        print(json.dumps(metrics, indent=2))
    elif not args.quiet:
        _summary(scen, res, metrics, out)
    if not res.ok:
        print(f"mmctl run {scen.name}: the run STOPPED: {res.status}", file=sys.stderr)
        for line in _before_the_stop(res.traj):
            print(f"  {line}", file=sys.stderr)
        print(f"  partial results saved in {out} (see docs/reproduction.md for the "
              f"shipped scenarios)", file=sys.stderr)
        return 1
    return 0


def _before_the_stop(tr) -> list[str]:
    """Plain facts about how a stopped run got there, from its logged trajectory:
    when an arm first lost the leader by more than half a turn, and how much torque
    was reaching the joints until then."""
    t = np.asarray(tr.get("t", ()), dtype=float)
    if t.size == 0 or "q" not in tr or "q_L" not in tr:
        return []
    with np.errstate(invalid="ignore"):
        err = np.abs(np.asarray(tr["q"]) - np.asarray(tr["q_L"])[:, None, :])
        lost = np.argwhere(err > np.pi)
    lines = []
    if lost.size:
        k, arm, joint = (int(v) for v in lost[0])
        lines.append(f"tracking lost first at t = {t[k]:.2f} s: |q - q_L| > pi rad on arm "
                     f"{arm + 1}, joint {joint + 1} (max |q - q_L| before the stop: "
                     f"{np.nanmax(err):.3g} rad)")
        upto = slice(0, max(k, 1))
    else:
        upto = slice(0, t.size)
    if "tau_applied" in tr:
        tau = np.abs(np.asarray(tr["tau_applied"])[upto])
        lines.append(f"torque reaching the joints until then: median {np.nanmedian(tau):.3g} "
                     f"N*m, max {np.nanmax(tau):.3g} N*m")
    return lines


def _summary(scen, res, m, out) -> None:
    pj = m.get("per_joint", {})

    def fmt(xs):
        return ", ".join(f"{x:.4g}" if isinstance(x, (int, float)) else "n/a" for x in xs)

    def overall(key):
        v = m.get(key)
        return v.get("overall") if isinstance(v, dict) else v

    print(f"scenario {scen.name}: {m.get('arms')} arms x {m.get('dof')} joints, "
          f"{m.get('duration')} s at dt = {m.get('dt')} s in {res.wall_time_s:.1f} s wall "
          f"({res.meta.get('engine', '?')} engine)")
    print(f"  status: {res.status}")
    for key in ("IAE", "ITAE", "ISV"):
        if key in pj:
            print(f"  {key:<5} per joint (mean over arms): {fmt(pj[key])}")
    rows = (("max |q - q_L| after Ta (rad)", overall("max_abs_tracking_error_after_Ta")),
            ("max |E| after Ta (rad)", overall("max_abs_E_after_Ta")),
            ("peak |tau_cmd| (N m)", overall("peak_abs_tau")),
            ("envelope violations", m.get("envelope_violations")),
            ("tau reversals per s after Ta", m.get("tau_reversals_per_s")),
            ("settling time (s)", (m.get("convergence") or {}).get("settling_time_s")))
    for label, val in rows:
        if val is not None:
            print(f"  {label}: {val:.4g}" if isinstance(val, float) else f"  {label}: {val}")
    files = sorted(p.name for p in out.iterdir() if p.name != MARKER) if out.is_dir() else []
    print(f"  results: {out}/ ({len(files)} files: {', '.join(files)})")
