"""The any-arm robustness matrix (issue 14; ``mmctl robustness``).

For each arm, a 4-arm formation of that arm runs ``any-arm.toml`` (one shipped gain
set, the arm swapped by one override) over

* the fault cases :data:`FAULT_CASES`: none; a 20 % loss on the pinned arm (1); a
  50 % loss plus an additive fault on the farthest arm from the leader (4, three hops
  down the chain graph); every onset :data:`ONSET_AFTER_TA` s after Ta;
* the disturbance levels :data:`LEVELS`, fractions of each joint's effort limit
  (``[disturbance] scale = "effort_limit"``, 3 rad/s on every joint of every arm),

optionally against a perturbed plant (``model_error``: ``[plant] mass_error``, the
controller nominal). Each case reports the status, max |q − q_L| after Ta, the peak
|τ_cmd| over the effort limit and the direction reversals of τ_cmd per second after
Ta (step-rate chatter is ≈ 1/(2 dt) = 500/s; a smooth command ≈ 1/s).

:func:`run_cases` is the one parallel map (spawned processes, like
:func:`mmctl.study.runner.run_tasks`).
"""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import time
from pathlib import Path

import numpy as np

__all__ = ["FAULT_CASES", "LEVELS", "default_arms", "cases", "run_case", "run_cases",
           "verdict", "write_outputs", "CHATTER_PER_S", "TARGET_RAD", "TARGET_MODEL_ERROR_RAD"]

#: seconds after Ta at which the faults start
ONSET_AFTER_TA = 2.0
#: disturbance levels: fractions of each joint's effort limit
LEVELS = (0.0, 0.01, 0.02, 0.05)
#: the issue's targets: max |q − q_L| after Ta at levels <= 0.02 (nominal plant, and
#: with --model-error), and a smooth command (reversals of τ_cmd per second below
#: this: step-rate chatter is ~500/s at dt = 1 ms, the 3 rad/s disturbance ~1-2/s)
TARGET_RAD = 0.02
TARGET_MODEL_ERROR_RAD = 0.05
TARGET_LEVEL = 0.02
CHATTER_PER_S = 50.0


def fault_cases(Ta: float) -> dict:
    onset = Ta + ONSET_AFTER_TA
    return {
        "none": [],
        "loss20_pinned": [{"Phi": 0.8, "delta_bias": 0.0, "delta_amp": 0.0, "delta_omega": 0.8,
                           "onset": onset, "arms": [1], "joints": "all"}],
        "loss50_additive_farthest": [{"Phi": 0.5, "delta_bias": 0.05, "delta_amp": 0.05,
                                      "delta_omega": 0.8, "onset": onset, "arms": [4],
                                      "joints": "all"}],
    }


FAULT_CASES = tuple(fault_cases(5.0))


def default_arms() -> list[str]:
    """Every example-robot-data arm, plus the paper's R-1."""
    from ..models.robot import EXAMPLE_ROBOTS
    return list(EXAMPLE_ROBOTS) + ["R-1"]


def cases(arms, levels=LEVELS, duration=None, model_error=0.0, scenario="any-arm",
          plant=None, sets=()) -> list[dict]:
    """The matrix as picklable task dicts. ``plant``: ``[plant]`` keys of an outside
    simulator (``{"engine": "mujoco", "dynamics": "urdf"}``), or None (mmctl's own);
    ``sets``: ``--set SECTION.KEY=VALUE`` options applied to the scenario before each
    case's own changes."""
    return [{"arm": a, "fault": f, "disturbance": float(d), "duration": duration,
             "model_error": float(model_error), "scenario": scenario,
             "plant": dict(plant) if plant else None, "sets": list(sets)}
            for a in arms for f in FAULT_CASES for d in levels]


def scenario_for(task: dict):
    from ..sim.scenario import load_scenario
    base = load_scenario(task["scenario"], sets=task.get("sets"))
    Ta = base.qppc.Ta
    over = {"formation": {"arms": [task["arm"]] * 4},
            "disturbance": {"scale": "effort_limit", "amplitude": task["disturbance"]}}
    faults = fault_cases(Ta)[task["fault"]]
    if faults:
        over["faults"] = faults
    if task["model_error"] > 0:
        over["plant"] = {"mass_error": task["model_error"], "seed": 1}
    if task.get("plant"):
        over.setdefault("plant", {}).update(task["plant"])
    return base.with_overrides(over)


def run_case(task: dict) -> dict:
    """One case (the worker): a dict of the JSON fields (+ wall time, t_end)."""
    from ..errors import MmctlError
    from ..sim.engine import simulate
    row = {"arm": task["arm"], "fault": task["fault"], "disturbance": task["disturbance"],
           "model_error": task["model_error"]}
    t0 = time.perf_counter()
    try:
        scen = scenario_for(task)
        with np.errstate(all="ignore"):
            res = simulate(scen, duration=task["duration"], progress=False)
    except MmctlError as exc:
        row.update(status=f"error: {exc}", max_abs_tracking_error_after_Ta=None,
                   peak_tau_over_limit=None, reversals_per_s=None, wall_s=0.0, t_end=0.0)
        return row
    I = res.integrals
    lim = np.asarray(res.meta["effort_limit"], dtype=float)
    trk = float(np.max(I["max_abs_tracking_error_after_Ta"]))
    pk = float(np.max(I["peak_abs_tau"] / lim))
    rev = float(np.max(I["tau_reversals_per_s"]))
    before_Ta = float(res.meta["t_end"]) < scen.qppc.Ta   # stopped before Ta: no value
    fin = lambda x: x if (np.isfinite(x) and not before_Ta) else None    # noqa: E731
    row.update(status=res.status, max_abs_tracking_error_after_Ta=fin(trk),
               peak_tau_over_limit=fin(pk), reversals_per_s=fin(rev),
               wall_s=time.perf_counter() - t0, t_end=float(res.meta["t_end"]))
    return row


def run_cases(tasks, workers: int = 1, progress=None) -> list[dict]:
    """Every case (:func:`run_case`), in task order; ``workers`` > 1: spawned processes."""
    tasks = list(tasks)
    emit = progress or (lambda line: None)
    out: dict[int, dict] = {}

    def done(i, r):
        out[i] = r
        emit(f"[{len(out)}/{len(tasks)}] {r['arm']} {r['fault']} d={r['disturbance']:g}: "
             f"{verdict(r)}")
    if workers <= 1 or len(tasks) <= 1:
        for i, t in enumerate(tasks):
            done(i, run_case(t))
    else:
        ctx = multiprocessing.get_context("spawn")
        with cf.ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx) as pool:
            futs = {pool.submit(run_case, t): i for i, t in enumerate(tasks)}
            try:
                for fut in cf.as_completed(futs):
                    done(futs[fut], fut.result())
            except BaseException:
                for f in futs:
                    f.cancel()
                for p in list(getattr(pool, "_processes", {}).values()):
                    p.terminate()
                raise
    return [out[i] for i in range(len(tasks))]


def verdict(r: dict) -> str:
    """"ok" when the row meets its target, else why not (the level's target: the
    tracking bound at levels <= 0.02, reaching the end at higher levels)."""
    if r["status"] != "ok":
        return "stopped: " + r["status"].split(";")[0][:80]
    if r["disturbance"] > TARGET_LEVEL + 1e-12:
        return "ok (reaches the end)"
    bound = TARGET_MODEL_ERROR_RAD if r["model_error"] > 0 else TARGET_RAD
    why = []
    trk = r["max_abs_tracking_error_after_Ta"]
    if trk is None or trk >= bound:
        why.append(f"|q - q_L| = {trk if trk is None else round(trk, 4)} >= {bound}")
    if r["model_error"] == 0:
        if r["peak_tau_over_limit"] is None or r["peak_tau_over_limit"] > 1.0 + 1e-9:
            why.append(f"peak |tau|/limit = {r['peak_tau_over_limit']}")
        if r["reversals_per_s"] is None or r["reversals_per_s"] >= CHATTER_PER_S:
            why.append(f"chatter {r['reversals_per_s']}/s")
    return "ok" if not why else "miss: " + "; ".join(why)


def write_outputs(rows: list[dict], out: Path, meta: dict) -> list[Path]:
    """robustness.csv, robustness.md and robustness.png in ``out``."""
    import csv
    import io

    from .._io import atomic_write_text
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    verdicts = [verdict(r) for r in rows]
    buf = io.StringIO()
    fields = list(rows[0]) + ["verdict"] if rows else ["verdict"]
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for r, v in zip(rows, verdicts):
        w.writerow({**r, "verdict": v})
    paths = [atomic_write_text(out / "robustness.csv", buf.getvalue())]
    lines = [f"# Robustness matrix ({meta.get('scenario', 'any-arm')}, "
             f"duration {meta.get('duration')} s, model error {meta.get('model_error', 0)})", "",
             f"Targets at disturbance <= {TARGET_LEVEL} (fraction of each joint's effort limit): "
             f"status ok, max |q - q_L| after Ta < "
             f"{TARGET_MODEL_ERROR_RAD if meta.get('model_error') else TARGET_RAD} rad, "
             f"|tau| within the limit, < {CHATTER_PER_S:g} reversals/s. Wall time "
             f"{meta.get('wall_s', 0):.1f} s on {meta.get('workers', 1)} worker(s).", "",
             "| arm | fault | disturbance | status | max abs(q - q_L) after Ta (rad) | peak tau/limit "
             "| reversals/s | verdict |", "|---|---|---|---|---|---|---|---|"]
    f = lambda x, p=4: "-" if x is None else f"{x:.{p}g}"   # noqa: E731
    for r, v in zip(rows, verdicts):
        st = "ok" if r["status"] == "ok" else "stopped"
        lines.append(f"| {r['arm']} | {r['fault']} | {r['disturbance']:g} | {st} | "
                     f"{f(r['max_abs_tracking_error_after_Ta'])} | {f(r['peak_tau_over_limit'], 3)} | "
                     f"{f(r['reversals_per_s'], 3)} | {v} |")
    held = sum(v.startswith("ok") for v in verdicts)
    lines += ["", f"{held} of {len(rows)} cases meet their target."]
    paths.append(atomic_write_text(out / "robustness.md", "\n".join(lines) + "\n"))
    paths.append(_figure(rows, out / "robustness.png"))
    return paths


def _figure(rows, path: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    arms = list(dict.fromkeys(r["arm"] for r in rows))
    cols = list(dict.fromkeys((r["fault"], r["disturbance"]) for r in rows))
    M = np.full((len(arms), len(cols)), np.nan)
    fail = np.zeros_like(M, dtype=bool)
    for r in rows:
        i, j = arms.index(r["arm"]), cols.index((r["fault"], r["disturbance"]))
        v = r["max_abs_tracking_error_after_Ta"]
        M[i, j] = v if v is not None else np.nan
        fail[i, j] = not verdict(r).startswith("ok")
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * len(cols), 1.2 + 0.35 * len(arms)))
    data = np.clip(np.nan_to_num(M, nan=10.0), 1e-5, 10.0)
    im = ax.imshow(data, cmap="viridis", norm=LogNorm(1e-4, 10.0), aspect="auto")
    for i, j in zip(*np.nonzero(fail)):
        ax.text(j, i, "x", ha="center", va="center", color="red", fontsize=9, weight="bold")
    ax.set_yticks(range(len(arms)), arms, fontsize=7)
    ax.set_xticks(range(len(cols)), [f"{f.split('_')[0]}\nd={d:g}" for f, d in cols],
                  fontsize=6, rotation=90)
    fig.colorbar(im, ax=ax, label="max |q - q_L| after Ta (rad)")
    ax.set_title("any-arm robustness (x: target missed)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
