"""The comparative study of Section 4.3 (issue 5): ``mmctl compare``.

:func:`run_comparison` runs, for one scenario reading (``paper`` by default) and, with
``literal=True``, also for ``paper-literal``:

* the four sliding surfaces of Section 4.3.1 with the CNNODP learner — strategies
  ``agitsmc``, ``case1``, ``case2``, ``case3`` (override ``[surface] kind``; each
  surface's Table-3/4 parameters come from the scenario file's ``[surface.<kind>]``
  sub-table, everything else is the scenario's, A-7);
* the actor-critic baseline of Section 4.3.2 on the AGITSMC surface — strategy
  ``actor_critic`` (override ``[learner] kind``; same λ, p0, w, Tw, Q, R, A-9).
  ``agitsmc`` doubles as the CNNODP run of the learner comparison.

The runs are independent and go to a :class:`concurrent.futures.ProcessPoolExecutor`
(the workers receive the scenario as a name, a path or a raw TOML dict plus the
strategy's overrides, and rebuild it). Each run is saved with
:func:`mmctl.analysis.pipeline.save_result` (no per-run figures) into
``out_dir/runs/<reading>/<strategy>/``. A run that blows up is not an error: the
engine returns the partial trajectory with its status (time, arm, joint, quantity),
and the study reports the strategy as *stopped*, with when and why, instead of numbers.

Then, in ``out_dir`` (every file written atomically; ``COMPLETE`` last):

* ``table5.csv`` / ``table5.md`` — Table 5 of the main reading, ours beside the
  paper's, relative difference and rankings (:func:`mmctl.analysis.claims.build_table5`),
  plus, in the Markdown, the learner comparison and the literal reading;
  ``table5_<literal>.csv`` for the literal reading;
* ``claims.json`` — the paper's claims checked on the main reading (and
  ``claims_<literal>.json`` on the literal one), see :func:`build_claims`;
* ``fig10``-``fig19`` — :func:`mmctl.analysis.figures.save_comparison_figures` of the
  main reading (surfaces: the four surface runs; learners: CNNODP vs actor-critic);
* ``report.md`` — what was run, the tables, the claims that hold and those that do
  not, the stopped runs and what they show;
* ``summary.json`` — the runs (status, wall time, folder), the learner cost
  measurement, the files written.

The computation claim ("critic-only needs about half the computation of
actor-critic") is measured by :func:`measure_learner_costs`: record the learner's
inputs (σ, F, ∇φ, φ) over a short AGITSMC/CNNODP run of the scenario, feed the same
recorded inputs to a fresh :class:`~mmctl.control.learners.CNNODP` and
:class:`~mmctl.control.learners.ActorCritic` (Table-3 basis, the scenario's shape
and dt), time ``control`` + ``theta_dot`` (+ the Euler update of θ) per step with
:func:`mmctl.analysis.claims.measure_step_cost`, interleaved and repeated, and take
the medians. :func:`learner_flops` counts the floating-point work of the same step,
term by term, from the code.

Definitions of every measure: ``docs/notes/analysis.md``; this study:
``docs/notes/compare.md``.
"""
from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import re
import statistics
import sys
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MmctlError, ParameterError
from ..sim import results as rio
from . import claims as C
from .metrics import atomic_write_text, to_jsonable
from .paper_tables import METRICS

__all__ = [
    "STRATEGIES", "SURFACE_STRATEGIES", "LEARNER_STRATEGIES", "LITERAL_SCENARIO",
    "STRATEGY_LABELS", "parse_strategies", "strategy_overrides", "run_comparison",
    "build_claims", "measure_learner_costs", "learner_flops", "stop_info",
    "learner_table_markdown", "integral_split", "common_horizon", "learner_difference",
]

#: every strategy, in the order they are run and reported
STRATEGIES: tuple[str, ...] = ("agitsmc", "case1", "case2", "case3", "actor_critic")
#: the Table-5 strategies (surfaces, learner CNNODP)
SURFACE_STRATEGIES: tuple[str, ...] = ("agitsmc", "case1", "case2", "case3")
#: the learner comparison: (CNNODP run, actor-critic run)
LEARNER_STRATEGIES: tuple[str, ...] = ("agitsmc", "actor_critic")
#: the second reading run with ``literal=True``
LITERAL_SCENARIO = "paper-literal"

#: how a strategy is called in the tables and figures
STRATEGY_LABELS: dict[str, str] = {
    "agitsmc": "AGITSMC", "case1": "Case 1", "case2": "Case 2", "case3": "Case 3",
    "actor_critic": "actor-critic",
}
#: the label of the ``agitsmc`` run in the learner comparison
CNNODP_LABEL = "CNNODP"

_ALIASES = {
    "agitsmc": "agitsmc", "proposed": "agitsmc", "cnnodp": "agitsmc",
    "case1": "case1", "case2": "case2", "case3": "case3",
    "actorcritic": "actor_critic", "ac": "actor_critic",
}

#: learner cost measurement: recorded steps, warm-up steps, repeats, calls per repeat
COST_RECORD_S = 1.0
COST_WARMUP_STEPS = 600
COST_REPEATS = 31
COST_NUMBER = 50
COST_SCALE = 64


# --------------------------------------------------------------------------- strategies
def parse_strategies(spec: str | Iterable[str] | None) -> tuple[str, ...]:
    """Strategy names from ``"a,b,..."`` or an iterable (None: all of :data:`STRATEGIES`).

    Case, spaces, ``_`` and ``-`` are ignored ("Case 1", "case_1" -> ``case1``;
    "actor-critic" -> ``actor_critic``; "cnnodp" -> ``agitsmc``, the CNNODP run).
    Returned without duplicates in the order of :data:`STRATEGIES`. An unknown name
    raises :class:`~mmctl.errors.ParameterError` naming it and the known ones."""
    if spec is None:
        return STRATEGIES
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    chosen = set()
    for raw in items:
        if not isinstance(raw, str):
            raise ParameterError(f"strategies: expected names, got {raw!r}; known: "
                                 f"{', '.join(STRATEGIES)}")
        if not raw.strip():
            continue
        key = re.sub(r"[\s_\-]+", "", raw).lower()
        if key not in _ALIASES:
            raise ParameterError(f"unknown strategy {raw.strip()!r}: known strategies are "
                                 f"{', '.join(STRATEGIES)}")
        chosen.add(_ALIASES[key])
    if not chosen:
        raise ParameterError(f"strategies: none given (got {spec!r}); known: {', '.join(STRATEGIES)}")
    return tuple(s for s in STRATEGIES if s in chosen)


def strategy_overrides(strategy: str) -> dict:
    """The scenario overrides that select a strategy (``{section: {key: value}}``)."""
    if strategy in SURFACE_STRATEGIES:
        return {"surface": {"kind": strategy}, "learner": {"kind": "cnnodp"}}
    if strategy == "actor_critic":
        return {"surface": {"kind": "agitsmc"}, "learner": {"kind": "actor_critic"}}
    raise ParameterError(f"unknown strategy {strategy!r}: known strategies are {', '.join(STRATEGIES)}")


# --------------------------------------------------------------------------- scenarios
def _scenario_spec(scenario) -> tuple[Any, str]:
    """(what a worker needs to rebuild the scenario, its name). Accepts a built-in
    name, a path, or a Scenario. The parent reads and validates the file once and
    sends its parsed TOML (a dict) to every worker, so all the runs of one study use
    the same scenario even if the file changes while they run."""
    from ..sim.scenario import Scenario, load_scenario
    if isinstance(scenario, os.PathLike):
        scenario = os.fspath(scenario)
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"run_comparison: scenario must be a name, a path or a Scenario, "
                             f"got {scenario!r}")
    import copy
    return ("raw", copy.deepcopy(scenario.raw), scenario.source, scenario.name), scenario.name


def _spec_digest(spec) -> str:
    """sha256 of the scenario's parsed TOML (provenance in summary.json)."""
    import hashlib
    import json
    return hashlib.sha256(json.dumps(to_jsonable(spec[1]), sort_keys=True).encode()).hexdigest()


def _provenance() -> dict:
    """Best-effort code provenance: the git commit of the mmctl checkout and whether
    its tracked files differ from it (None outside a git checkout)."""
    import subprocess
    root = Path(__file__).resolve().parents[2]
    info: dict[str, Any] = {"git_commit": None, "git_dirty": None}
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode == 0:
            info["git_commit"] = head.stdout.strip()
            st = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10)
            info["git_dirty"] = bool(st.stdout.strip()) if st.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        pass
    info["python"] = sys.version.split()[0]
    info["numpy"] = np.__version__
    return info


def _build_scenario(spec, overrides: Mapping | None = None):
    """The Scenario of a spec from :func:`_scenario_spec`, with ``overrides`` merged."""
    from ..sim.scenario import scenario_from_dict
    _, raw, source, name = spec
    scen = scenario_from_dict(raw, source=source, name=name)
    return scen.with_overrides(dict(overrides)) if overrides else scen


# --------------------------------------------------------------------------- one run
def stop_info(res) -> dict | None:
    """When and why a run stopped (None if it finished): the engine's status, the
    time, arm, joint (1-based) and quantity of the error, and the largest |σ|,
    |τ_cmd| and γ̂1 at the first and at the last finite logged sample (the growth a
    reader can check)."""
    if res.ok:
        return None
    err = getattr(res, "error", None)
    info = {"status": res.status,
            "time": getattr(err, "time", None) if err is not None else res.meta.get("t_end"),
            "arm": (err.arm + 1) if (err is not None and err.arm is not None) else None,
            "joint": (err.joint + 1) if (err is not None and err.joint is not None) else None,
            "quantity": (getattr(err, "quantity", "") or None) if err is not None else None}
    if info["time"] is None:
        info["time"] = res.meta.get("t_end")
    tr = res.traj
    t = np.asarray(tr.get("t", ()), dtype=float)
    samples = {}
    if t.size:
        keys = [k for k in ("sigma", "tau_cmd", "gamma1") if k in tr]
        finite = np.ones(t.size, bool)
        for k in keys:
            a = np.asarray(tr[k], dtype=float).reshape(t.size, -1)
            finite &= np.isfinite(a).all(axis=1)
        idx = np.flatnonzero(finite)
        picks = {}
        if idx.size:
            picks["first"] = int(idx[0])
            if idx[-1] != idx[0]:
                picks["last"] = int(idx[-1])
        for name, i in picks.items():
            samples[name] = {"t": float(t[i]),
                             **{f"max_abs_{k}": float(np.max(np.abs(np.asarray(tr[k])[i])))
                                for k in keys}}
    info["logged"] = samples
    return info


#: a run that stops before this time is re-simulated up to its stop, logging every
#: step, to show how it diverged (``stop["trace"]``)
TRACE_MAX_S = 30.0
TRACE_STEPS = 8
_TRACE_KEYS = ("E", "sigma", "tau_cmd", "gamma1")


def _full_rate_trace(task: dict, scen, t_stop: float) -> list[dict]:
    """The last :data:`TRACE_STEPS` finite steps before a stop, from a re-run of the
    same scenario logged at every step: per step t and the largest |E|, |σ|, |τ_cmd|,
    |γ̂1| over arms and joints (and where the largest |σ| is)."""
    from ..sim.engine import simulate
    dt = scen.simulation.dt
    ov = {k: dict(v) for k, v in task["overrides"].items()}
    ov.setdefault("simulation", {})["log_dt"] = dt
    diag = _build_scenario(task["spec"], ov)
    res = simulate(diag, duration=min(task["duration"] or t_stop, t_stop + 2 * dt), progress=False)
    tr = res.traj
    t = np.asarray(tr["t"], dtype=float)
    if not t.size:
        return []
    finite = np.ones(t.size, bool)
    for k in _TRACE_KEYS:
        finite &= np.isfinite(np.asarray(tr[k], dtype=float).reshape(t.size, -1)).all(axis=1)
    idx = np.flatnonzero(finite)[-TRACE_STEPS:]
    out = []
    for i in idx:
        sig = np.abs(np.asarray(tr["sigma"][i]))
        a, j = np.unravel_index(int(np.argmax(sig)), sig.shape)
        row = {"t": float(t[i]), "argmax_sigma": {"arm": int(a) + 1, "joint": int(j) + 1}}
        for k in _TRACE_KEYS:
            row[f"max_abs_{k}"] = float(np.max(np.abs(np.asarray(tr[k][i]))))
        out.append(row)
    return out


def _run_task(task: dict) -> dict:
    """Worker: build the scenario, simulate, save the run folder, return a summary
    (status, stop info, metrics). Picklable in and out."""
    from ..sim.engine import simulate
    from .pipeline import save_result
    t0 = time.perf_counter()
    scen = _build_scenario(task["spec"], task["overrides"])
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        # a diverging run overflows before the engine stops it; its status says so
        warnings.simplefilter("ignore", RuntimeWarning)
        res = simulate(scen, duration=task["duration"], progress=False)
        metrics = save_result(res, Path(task["folder"]), figures=False)
        stop = stop_info(res)
        if stop is not None and isinstance(stop.get("time"), (int, float)) \
                and stop["time"] <= TRACE_MAX_S:
            try:
                stop["trace"] = _full_rate_trace(task, scen, float(stop["time"]))
            except MmctlError as exc:          # a diagnostic only
                stop["trace_error"] = str(exc)
    return {"reading": task["reading"], "strategy": task["strategy"], "folder": task["folder"],
            "status": res.status, "ok": res.ok, "t_end": res.meta.get("t_end"),
            "duration": res.meta.get("duration"), "sim_wall_time_s": res.wall_time_s,
            "wall_time_s": time.perf_counter() - t0, "stop": stop,
            "surface": scen.surface.kind, "learner": scen.learner.kind, "metrics": metrics}


def _progress_line(k: int, total: int, r: dict) -> str:
    head = f"mmctl compare: [{k}/{total}] {r['reading']}/{r['strategy']}"
    if r["ok"]:
        return f"{head}: ok, {r['t_end']:g} s simulated in {r['wall_time_s']:.1f} s wall"
    return f"{head}: STOPPED ({_status_with_time(r)}) after {r['wall_time_s']:.1f} s wall"


def _execute(tasks: list[dict], workers: int, emit) -> list[dict]:
    done = []
    if workers <= 1:
        for task in tasks:
            r = _run_task(task)
            done.append(r)
            emit(_progress_line(len(done), len(tasks), r))
        return done
    # spawn: fresh interpreters, no forked copy of the parent's Pinocchio/BLAS state
    ctx = multiprocessing.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    try:
        futs = [pool.submit(_run_task, task) for task in tasks]
        for fut in cf.as_completed(futs):
            r = fut.result()
            done.append(r)
            emit(_progress_line(len(done), len(tasks), r))
    except BaseException:
        # interrupted (or a worker failed): do not wait for the running simulations;
        # stop the worker processes this pool started, then re-raise
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for proc in procs:
            if proc.is_alive():
                proc.terminate()
        for proc in procs:
            proc.join(timeout=5)
        raise
    pool.shutdown(wait=True)
    return done


# --------------------------------------------------------------------------- learner cost
def learner_flops(kind: str, K: int = 7, M: int = 50, L: int = 10) -> dict:
    """Floating-point operations per joint and control step of the learner as
    implemented (counted by hand from ``mmctl.control.kernels``: ``learner_law``,
    ``irl_record``, ``learner_update``; plus the Euler update of θ). Every written
    +, −, ×, ÷, unary minus and ``exp`` counts 1; copies and comparisons count 0; the
    window weights e^{−w(t−t1)} (cap = M+1 scalars shared by all joints, identical for
    both learners) are not counted.

    ``K`` basis size, ``M = round(Tw/dt)`` window intervals, ``L`` replay samples
    (CNNODP; 0 = no replay). Terms:

    * ``control`` (eq. 32): ∇φᵀW (2K), λFσ (2), ½F·acc (2), sum, sign, /R (3): 2K+7;
    * ``window`` (eq. 34 data): N = Qσ² + Rτ² (5), the discounted trapezoid ∫ over M+1
      samples (1 + 6M), Δσ (5), Δφ (2K): 6M+2K+11;
    * ``critic``: ΔφᵀΔφ (2K), θ̂ᵀΔφ (2K), p (2), p/(1+ΔφᵀΔφ)² (4), −p0 Δφ·ratio (3K): 7K+6;
    * ``replay`` (CNNODP): per stored sample Δφ_lᵀΔφ_l (2K), θ̂ᵀΔφ_l (2K), p_l (2),
      ratio (4), Σ accumulation (2K); then −p0·Σ and the subtraction (2K): L(6K+6)+2K;
    * ``actor`` (actor-critic): −pa (Ŵa − Ŵc) (3K);
    * ``integrate``: θ ← θ + dt θ̇, 2 per weight (K weights CNNODP, 2K actor-critic).
    """
    if kind not in ("cnnodp", "actor_critic"):
        raise ParameterError(f"learner_flops: kind must be 'cnnodp' or 'actor_critic', got {kind!r}")
    terms = {"control": 2 * K + 7, "window": 6 * M + 2 * K + 11, "critic": 7 * K + 6}
    if kind == "cnnodp":
        terms["replay"] = L * (6 * K + 6) + 2 * K if L > 0 else 0
        terms["integrate"] = 2 * K
    else:
        terms["actor"] = 3 * K
        terms["integrate"] = 2 * (2 * K)
    return {"kind": kind, "K": K, "M": M, "L": L if kind == "cnnodp" else 0,
            "terms": terms, "total": int(sum(terms.values()))}


def _record_learner_inputs(spec, duration: float) -> tuple[dict, Any]:
    """σ, F, ∇φ, φ as the controller hands them to the learner, over ``duration`` s of
    the scenario with AGITSMC and CNNODP."""
    from ..sim.engine import simulate
    scen = _build_scenario(spec, strategy_overrides("agitsmc"))
    rec = []

    def record(k, t, view):                    # the learner's inputs of every step
        s, gain, grad, phi = view.learner_inputs()
        rec.append((float(t), s, gain, grad, phi))
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        res = simulate(scen, duration=duration, progress=False, monitor=record)
    keep = [r for r in rec
            if all(np.isfinite(a).all() for a in r[1:])]
    if len(keep) < 10:
        raise MmctlError(f"learner cost: the recording run stopped too early ({res.status})")
    data = {"sigma": np.stack([r[1] for r in keep]), "F": np.stack([r[2] for r in keep]),
            "grad_phi": np.stack([r[3] for r in keep]), "phi": np.stack([r[4] for r in keep])}
    return data, scen


def measure_learner_costs(scenario="paper", *, record_s: float = COST_RECORD_S,
                          warmup_steps: int = COST_WARMUP_STEPS, repeats: int = COST_REPEATS,
                          number: int = COST_NUMBER, scale: int = COST_SCALE) -> dict:
    """Time one learner step (``control`` + ``theta_dot`` + θ ← θ + dt θ̇) of CNNODP
    and of the actor-critic on identical recorded inputs.

    The inputs are recorded from ``record_s`` s of ``scenario`` (AGITSMC, CNNODP). Both
    learners are built with :func:`mmctl.control.learners.make_learner` from the
    scenario's learner parameters (the actor-critic maps them as ``kind =
    'actor_critic'`` does), its shape (n, N) (the paper's (7, 2)), dt and the Table-3
    basis ``make_basis('paper')``; each computes its own τh from its own weights.
    After ``warmup_steps`` steps (window and replay stack full), ``repeats`` samples of
    ``number`` steps are taken with :func:`~mmctl.analysis.claims.measure_step_cost`,
    alternating between the learners so that a change of machine load hits both.
    Returns the per-step samples (s), their medians, the ratio, and the
    :func:`learner_flops` counts. With ``scale`` > 1 the same is timed once more on the
    inputs tiled ``scale`` times along the arm axis (``scaled``: seconds per joint),
    where the per-call overhead of the Python API no longer hides the arithmetic."""
    from ..control.basis import make_basis
    from ..control.learners import ActorCriticParams, CNNODPParams
    spec = scenario if isinstance(scenario, tuple) else _scenario_spec(scenario)[0]
    data, scen = _record_learner_inputs(spec, record_s)
    dt = scen.simulation.dt
    nrec, n, N = data["sigma"].shape
    basis = make_basis("paper")
    lp = scen.learner.params
    if isinstance(lp, CNNODPParams):
        cp = lp
    else:
        cp = CNNODPParams(lam=lp.lam, p0=lp.p0, w=lp.w, Tw=lp.Tw, L=lp.L, Q=lp.Q, R=lp.R)
    ap = ActorCriticParams.from_cnnodp(cp)
    samples, finite, replay_count = _time_learners(data, cp, ap, dt, basis, warmup_steps,
                                                   repeats, number)
    med = {k: float(statistics.median(v)) for k, v in samples.items()}
    scaled = None
    if scale and scale > 1:
        tiled = {k: np.tile(v, (1, scale) + (1,) * (v.ndim - 2)) for k, v in data.items()}
        s_samples, _, _ = _time_learners(tiled, cp, ap, dt, basis, warmup_steps,
                                         max(5, repeats // 2), max(5, number // 5))
        joints = n * scale * N
        s_med = {k: float(statistics.median(v)) / joints for k, v in s_samples.items()}
        scaled = {"shape": [n * scale, N], "median_s_per_joint": s_med,
                  "ratio_time": s_med["cnnodp"] / s_med["actor_critic"]}
    M = max(1, int(round(cp.Tw / dt)))
    flops = {k: learner_flops(k, basis.K, M, cp.L if cp.replay else 0)
             for k in ("cnnodp", "actor_critic")}
    return {
        "samples_s": samples, "median_s": med,
        "ratio_time": med["cnnodp"] / med["actor_critic"] if med["actor_critic"] > 0 else math.nan,
        "flops_per_joint_step": flops,
        "ratio_flops": flops["cnnodp"]["total"] / flops["actor_critic"]["total"],
        "shape": [n, N], "dt": dt, "K": basis.K, "L": cp.L, "M": M,
        "recorded_steps": int(nrec), "record_s": record_s, "warmup_steps": warmup_steps,
        "repeats": repeats, "number": number, "theta_finite": finite,
        "replay_count": replay_count, "scaled": scaled,
        "what": "control + theta_dot + Euler update of theta, one call for all n x N joints",
    }


def _time_learners(data, cp, ap, dt, basis, warmup_steps, repeats, number):
    """Per-step timings of fresh CNNODP and actor-critic learners fed ``data``."""
    from ..control.learners import make_learner
    nrec, n, N = data["sigma"].shape
    learners = {"cnnodp": make_learner("cnnodp", cp, (n, N), dt, basis),
                "actor_critic": make_learner("actor_critic", ap, (n, N), dt, basis)}
    steppers = {}
    for kind, lrn in learners.items():
        st = {"k": 0, "theta": lrn.initial_theta()}

        def step(lrn=lrn, st=st):
            k = st["k"]
            i = k % nrec
            th = st["theta"]
            tau = lrn.control(data["sigma"][i], data["F"][i], data["grad_phi"][i], th)
            thd = lrn.theta_dot(k * dt, data["sigma"][i], tau, data["phi"][i], th)
            st["theta"] = th + dt * thd
            st["k"] = k + 1
        steppers[kind] = (step, st)
    with np.errstate(all="ignore"):
        for step, _ in steppers.values():
            for _ in range(warmup_steps):
                step()
        samples = {k: [] for k in steppers}
        for _ in range(repeats):
            for kind, (step, _) in steppers.items():
                samples[kind] += C.measure_step_cost(step, repeats=1, number=number)
    finite = {k: bool(np.isfinite(st["theta"]).all()) for k, (_, st) in steppers.items()}
    return samples, finite, int(getattr(learners["cnnodp"], "replay_count", 0))


def _cost_claims(costs: dict | None, error: str | None = None) -> list[dict]:
    if costs is None:
        text = C.HEADLINE["critic_only_cost_ratio"]["text"]
        return [C.make_claim("critic_only_half_cost", text, {"value": 0.5}, None, False,
                             f"not evaluable: {error or 'the learner cost was not measured'}")]
    timed = C.claim_critic_cost_ratio(costs["samples_s"]["cnnodp"], costs["samples_s"]["actor_critic"],
                                      unit="s per control step")
    timed["measured"]["what"] = costs["what"]
    timed["measured"]["shape"] = costs["shape"]
    timed["note"] += (f" Timed on identical recorded inputs ({costs['recorded_steps']} steps of "
                      f"the scenario, shape {tuple(costs['shape'])}, K = {costs['K']}, "
                      f"replay L = {costs['L']}), {costs['repeats']} interleaved repeats of "
                      f"{costs['number']} steps, median. Operation count ratio: "
                      f"{costs['ratio_flops']:.3g} (see critic_only_half_cost_flops).")
    if costs.get("scaled"):
        sc = costs["scaled"]
        timed["measured"]["scaled"] = sc
        timed["note"] += (f" On the inputs tiled to shape {tuple(sc['shape'])} (per-call overhead "
                          f"amortised) the ratio per joint is {sc['ratio_time']:.3g}.")
    fc, fa = (costs["flops_per_joint_step"][k] for k in ("cnnodp", "actor_critic"))
    flop = C.claim_critic_cost_ratio(fc["total"], fa["total"], unit="flops per joint and step")
    flop["id"] = "critic_only_half_cost_flops"
    flop["measured"]["terms"] = {"CNNODP": fc["terms"], "actor-critic": fa["terms"]}
    no_replay = fc["total"] - fc["terms"].get("replay", 0)
    flop["note"] += (f" Counted from the code (learner_flops): CNNODP {fc['total']} = "
                     + " + ".join(f"{k} {v}" for k, v in fc["terms"].items())
                     + f"; actor-critic {fa['total']} = "
                     + " + ".join(f"{k} {v}" for k, v in fa["terms"].items())
                     + f". Without the experience replay CNNODP would need {no_replay} "
                     f"(ratio {no_replay / fa['total']:.3g}).")
    return [timed, flop]


# --------------------------------------------------------------------------- claims
def build_claims(metrics: Mapping[str, Mapping], costs: dict | None = None,
                 cost_error: str | None = None) -> list[dict]:
    """Every claim of the study from the metrics of one reading's runs
    (``{strategy: metrics}``, strategy names of :data:`STRATEGIES`) and the learner
    cost measurement (None: not evaluable)."""
    surf = {STRATEGY_LABELS[s]: metrics[s] for s in SURFACE_STRATEGIES if s in metrics}
    out = [C.claim_max_position_error_reduction(surf)]
    vs_leader = C.claim_max_position_error_reduction(surf, quantity="max_abs_tracking_error_after_Ta")
    vs_leader["id"] = "max_position_error_reduction_vs_leader"
    out.append(vs_leader)
    out.append(C.claim_peak_torque_reduction(surf))
    out.append(C.claim_peak_torque_reduction(surf, window="after_Ta"))
    out += C.claims_lowest_indices(surf)
    cn, ac = metrics.get("agitsmc"), metrics.get("actor_critic")
    out.append(C.claim_cnnodp_faster(cn, ac))
    out.append(C.claim_cnnodp_smaller_error(cn, ac))
    out += _cost_claims(costs, cost_error)
    h = C.HEADLINE["identifier_actor_critic_cost_ratio"]
    out.append(C.make_claim("identifier_actor_critic_third_cost", h["text"],
                            {"value": h["value"], "where": h["where"]}, None, False,
                            "not evaluable: the identifier-actor-critic baseline [25,26] is not "
                            "implemented."))
    return out


# --------------------------------------------------------------------------- tables
def _fmt(x) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    ax = abs(x)
    return f"{x:.4f}" if (ax == 0 or 1e-3 <= ax < 1e6) else f"{x:.4g}"


def _md(text: str) -> str:
    """Text safe inside a Markdown table cell (the engine's status may hold "|E|")."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _md_rows(rows: Sequence[Mapping]) -> list[dict]:
    """Copies of Table-5 rows with the status escaped for Markdown."""
    return [dict(r, status=_md(r["status"])) for r in rows]


def _md_metrics(m: Mapping) -> dict:
    return dict(m, status=_md(m.get("status", "ok")))


def _status_with_time(r: Mapping) -> str:
    """The engine's status, which names the time (``t = ... s: ...``); prefixed with
    the stop time if it does not."""
    status = str(r["status"])
    if status.lstrip().startswith("t ="):
        return status
    t = (r.get("stop") or {}).get("time")
    return f"t = {t:.4f} s: {status}" if isinstance(t, (int, float)) else status


def _stopped_text(r: Mapping) -> str:
    return f"stopped: {_status_with_time(r)}"


def learner_table_markdown(runs: Mapping[str, Mapping]) -> str:
    """CNNODP (the ``agitsmc`` run) beside the actor-critic: IAE, ITAE, ISV per joint,
    settling time into 2 % of the final envelope, mean |E| over the last 100 s, max |E|
    after Ta. ``runs`` maps strategy -> run summary (from the workers)."""
    rows = [(CNNODP_LABEL, runs.get("agitsmc")), ("actor-critic", runs.get("actor_critic"))]
    lines = ["| learner | status | IAE j1, j2 | ITAE j1, j2 | ISV j1, j2 | settling time (s) "
             "| mean abs E last window (rad) | max abs E after Ta (rad) |",
             "|---|---|---|---|---|---|---|---|"]
    for label, r in rows:
        if r is None:
            lines.append(f"| {label} | not run | — | — | — | — | — | — |")
            continue
        m = r["metrics"]
        if not r["ok"]:
            lines.append(f"| {label} | {_md(_stopped_text(r))} | — | — | — | — | — | — |")
            continue
        pj = m.get("per_joint", {})
        conv = m.get("convergence", {}) or {}
        cells = [label, "ok"] + [", ".join(_fmt(x) for x in pj.get(k, [])) for k in METRICS]
        ts = conv.get("settling_time_s")
        cells += ["never (within the run)" if ts is None else _fmt(ts),
                  _fmt(conv.get("mean_abs_E_last_window")),
                  _fmt((m.get("max_abs_E_after_Ta") or {}).get("overall"))]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _rows_for(runs: Mapping[str, Mapping]) -> list[dict]:
    ms = {STRATEGY_LABELS[s]: runs[s]["metrics"] for s in SURFACE_STRATEGIES if s in runs}
    rows = C.build_table5(ms) if ms else []
    # a stopped row's status says when as well as why
    for row in rows:
        if row["ours"] is None:
            key = next(s for s in SURFACE_STRATEGIES if STRATEGY_LABELS[s] == row["label"])
            row["status"] = _status_with_time(runs[key])
    return rows


def _horizon_note(duration: float) -> str:
    if abs(duration - 350.0) < 1e-9:
        return "Horizon: 0-350 s, the paper's."
    return (f"Horizon: 0-{duration:g} s, not the paper's 350 s: the integrals are not "
            "comparable with Table 5's (a quick look only).")


def _trace_text(trace: Sequence[Mapping]) -> str:
    return "; ".join(
        f"t = {r['t']:.3f} s: |E| {r['max_abs_E']:.3g}, |σ| {r['max_abs_sigma']:.3g} "
        f"(arm {r['argmax_sigma']['arm']}, joint {r['argmax_sigma']['joint']}), "
        f"|τ_cmd| {r['max_abs_tau_cmd']:.3g}, γ̂1 {r['max_abs_gamma1']:.3g}"
        for r in trace)


def _stopped_section(runs: Mapping[str, Mapping]) -> list[str]:
    L = []
    for s in STRATEGIES:
        r = runs.get(s)
        if r is None or r["ok"]:
            continue
        st = r["stop"] or {}
        lg = st.get("logged", {})
        growth = "; ".join(
            f"{name} logged sample t = {v['t']:.4g} s: max |σ| {v.get('max_abs_sigma', math.nan):.3g}, "
            f"max |τ_cmd| {v.get('max_abs_tau_cmd', math.nan):.3g}, "
            f"max |γ̂1| {v.get('max_abs_gamma1', math.nan):.3g}"
            for name, v in lg.items()) or "no finite logged sample"
        L.append(f"- **{STRATEGY_LABELS[s]}** (surface {r['surface']}, learner {r['learner']}): "
                 f"{_stopped_text(r)}. {growth}.")
        if st.get("trace"):
            L.append(f"  Last finite steps (re-run logged at every step; maxima over arms and "
                     f"joints): {_trace_text(st['trace'])}.")
    return L


# --------------------------------------------------------------------------- the study
def run_comparison(scenario="paper", strategies=None, duration: float | None = None,
                   out_dir: str | os.PathLike = "results/compare", workers: int | None = None,
                   literal: bool = True, progress: bool | None = None, *,
                   figures: bool = True, measure_cost: bool = True) -> dict:
    """Run the comparative study and write its files into ``out_dir`` (module docstring).

    ``scenario``: built-in name, TOML path or a :class:`~mmctl.sim.scenario.Scenario`
    (the main reading). ``strategies``: names or ``"a,b"`` (default all of
    :data:`STRATEGIES`). ``duration``: simulated seconds (default the scenario's, 350 s).
    ``workers``: processes (default ``os.cpu_count()``, at most one per run; 1 runs
    in-process). ``literal``: also run :data:`LITERAL_SCENARIO`. ``progress``: one line
    per finished run on stderr (None: only if stderr is a terminal). ``figures`` and
    ``measure_cost`` can be switched off for quick tests.

    Returns ``{"out_dir", "scenario", "duration", "strategies", "readings":
    {reading: {"scenario", "runs": {strategy: summary}, "table": rows, "claims"}},
    "table", "claims", "costs", "files", "wall_time_s"}`` (``table``/``claims``: the
    main reading's). A strategy that stops is reported, not raised.
    """
    t_start = time.perf_counter()
    strategies = parse_strategies(strategies)
    if duration is not None and not (isinstance(duration, (int, float)) and duration > 0
                                     and math.isfinite(duration)):
        raise ParameterError(f"run_comparison: duration must be > 0 s, got {duration!r}")
    if workers is None:
        workers = os.cpu_count() or 1
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ParameterError(f"run_comparison: workers must be an integer >= 1, got {workers!r}")
    stream = sys.stderr
    verbose = stream.isatty() if progress is None else bool(progress)

    def emit(line: str) -> None:
        if verbose:
            print(line, file=stream, flush=True)

    main_spec, main_name = _scenario_spec(scenario)
    readings = [(main_name, main_spec)]
    if literal and main_name != LITERAL_SCENARIO:
        lit_spec, lit_name = _scenario_spec(LITERAL_SCENARIO)
        readings.append((lit_name, lit_spec))
    main_scen = _build_scenario(main_spec)
    T = float(duration) if duration is not None else float(main_scen.simulation.duration)

    out = rio.begin(Path(out_dir))
    tasks = []
    for reading, spec in readings:
        for s in strategies:
            folder = out / "runs" / reading / s
            tasks.append({"spec": spec, "overrides": strategy_overrides(s), "duration": T,
                          "folder": str(folder), "reading": reading, "strategy": s})
    emit(f"mmctl compare: {len(tasks)} runs ({', '.join(strategies)} on "
         f"{', '.join(r for r, _ in readings)}), {T:g} s each, "
         f"{min(workers, len(tasks))} worker(s)")
    results = _execute(tasks, min(workers, len(tasks)), emit)
    by_reading: dict[str, dict[str, dict]] = {r: {} for r, _ in readings}
    for r in results:
        by_reading[r["reading"]][r["strategy"]] = r
    for reading in by_reading:   # keep the strategy order
        by_reading[reading] = {s: by_reading[reading][s] for s in strategies
                               if s in by_reading[reading]}

    costs, cost_error = None, None
    if measure_cost:
        emit("mmctl compare: timing the learner updates (CNNODP vs actor-critic)")
        try:
            costs = measure_learner_costs(main_spec)
        except MmctlError as exc:
            cost_error = f"the learner cost measurement failed ({exc})"

    files: list[Path] = []
    summary_readings = {}
    for idx, (reading, _) in enumerate(readings):
        runs = by_reading[reading]
        rows = _rows_for(runs)
        claims = build_claims({s: r["metrics"] for s, r in runs.items()},
                              costs if idx == 0 else None,
                              (cost_error or ("the learner cost was not measured" if costs is None
                                              else None)) if idx == 0 else
                              f"not measured on this reading (the cost of a learner step does not "
                              f"depend on it): see the claims of {main_name}")
        summary_readings[reading] = {"scenario": reading, "runs": runs, "table": rows,
                                     "claims": claims}
        suffix = "" if idx == 0 else f"_{reading}"
        if rows:
            files.append(C.write_table5_csv(rows, out / f"table5{suffix}.csv"))
        files.append(C.write_claims_json(claims, out / f"claims{suffix}.json"))

    main = summary_readings[main_name]
    from .metrics import load_run
    loaded = {s: load_run(r["folder"]) for s, r in main["runs"].items()}
    analysis = {"integrals_split": integral_split(loaded, main_scen.qppc.Ta),
                "common_horizon": common_horizon(loaded, main_scen.qppc.Ta),
                "learner_difference": learner_difference(loaded)}
    fig_files: list[Path] = []
    if figures:
        fig_files = _write_figures(loaded, out, T, main_scen.qppc.Ta)
        files += fig_files
    del loaded
    files.append(_write_table5_md(out / "table5.md", summary_readings, readings, T))
    files.append(_write_report(out / "report.md", summary_readings, readings, T, costs,
                               cost_error, fig_files, analysis, workers=min(workers, len(tasks)),
                               wall=time.perf_counter() - t_start))
    wall = time.perf_counter() - t_start
    summary = {
        "scenario": main_name, "readings": [r for r, _ in readings], "duration": T,
        "strategies": list(strategies), "workers": min(workers, len(tasks)),
        "wall_time_s": wall,
        "runs": {reading: {s: {k: v for k, v in r.items() if k != "metrics"}
                           for s, r in summary_readings[reading]["runs"].items()}
                 for reading, _ in readings},
        "scenario_sha256": {r: _spec_digest(sp) for r, sp in readings},
        "provenance": _provenance(),
        "costs": costs, "cost_error": cost_error, "analysis": analysis,
        "files": [str(p.relative_to(out)) for p in files] + ["summary.json"],
    }
    stale = _previous_files(out)
    files.append(rio.atomic_write_json(out / "summary.json", to_jsonable(summary)))
    _remove_stale(out, stale, summary["files"])
    rio.finish(out)
    emit(f"mmctl compare: done in {wall:.1f} s wall; results in {out}")
    return {"out_dir": str(out), "scenario": main_name, "duration": T,
            "strategies": list(strategies), "readings": summary_readings,
            "table": main["table"], "claims": main["claims"], "costs": costs,
            "analysis": analysis, "files": [str(p) for p in files], "wall_time_s": wall}


def _previous_files(out: Path) -> list[str]:
    """The files a previous study in ``out`` wrote (from its summary.json)."""
    import json
    try:
        prev = json.loads((out / "summary.json").read_text(encoding="utf-8"))
        return [str(f) for f in prev.get("files", []) if isinstance(f, str)]
    except (OSError, ValueError, AttributeError):
        return []


def _remove_stale(out: Path, previous: Sequence[str], current: Sequence[str]) -> None:
    """Remove the top-level files of a previous study that this one did not rewrite
    (e.g. ``table5_paper-literal.csv`` after ``--no-literal``), so that ``out`` only
    holds one study. Only plain file names directly in ``out`` are touched."""
    keep = set(current)
    for name in previous:
        if name in keep or "/" in name or "\\" in name or name.startswith("."):
            continue
        p = out / name
        if p.is_file():
            p.unlink()


def _write_figures(loaded: Mapping[str, tuple], out: Path, T: float, Ta: float) -> list[Path]:
    from .figures import save_comparison_figures
    window = (Ta, T) if T > Ta else (0.0, T)
    written: list[Path] = []
    surf = {STRATEGY_LABELS[s]: loaded[s] for s in SURFACE_STRATEGIES if s in loaded}
    if surf:
        written += save_comparison_figures(surf, out, kind="surfaces", domain_window=window)
    learn = {}
    if "agitsmc" in loaded:
        learn[CNNODP_LABEL] = loaded["agitsmc"]
    if "actor_critic" in loaded:
        learn["actor-critic"] = loaded["actor_critic"]
    if learn:
        written += save_comparison_figures(learn, out, kind="learners", domain_window=window)
    return written


def _finite_prefix(tr: Mapping) -> int:
    t = np.asarray(tr["t"], dtype=float)
    ok = np.isfinite(t)
    for k in ("E", "tau_cmd"):
        ok &= np.isfinite(np.asarray(tr[k], dtype=float).reshape(t.size, -1)).all(axis=1)
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else int(t.size)


def integral_split(loaded: Mapping[str, tuple], Ta: float) -> dict:
    """Where IAE and ISV accumulate: per strategy, the logged-trapezoid ∫|E|dt and
    ∫τ_cmd²dt (mean over arms, per joint) over [0, Ta) and [Ta, t_end], and the RMS
    τ_cmd after Ta. Approximate (logged samples), for the discussion only; Table 5
    uses the engine's full-rate integrals."""
    from .metrics import trapezoid
    out = {}
    for s, (tr, _) in loaded.items():
        n = _finite_prefix(tr)
        t = np.asarray(tr["t"], dtype=float)[:n]
        if n < 2:
            out[s] = None
            continue
        E = np.abs(np.asarray(tr["E"], dtype=float)[:n])
        tau2 = np.asarray(tr["tau_cmd"], dtype=float)[:n] ** 2
        pre, post = t < Ta, t >= Ta
        row = {"t_end": float(t[-1])}
        for name, y in (("IAE", E), ("ISV", tau2)):
            a = trapezoid(y[pre], t[pre]).mean(axis=0) if pre.sum() > 1 else np.zeros(y.shape[2])
            b = trapezoid(y[post], t[post]).mean(axis=0) if post.sum() > 1 else np.zeros(y.shape[2])
            row[name] = {"before_Ta": a.tolist(), "after_Ta": b.tolist()}
        if post.sum() > 1:
            span = t[post][-1] - t[post][0]
            row["rms_tau_after_Ta"] = np.sqrt(trapezoid(tau2[post], t[post]).mean(axis=0)
                                              / span).tolist() if span > 0 else None
        else:
            row["rms_tau_after_Ta"] = None
        out[s] = row
    return out


#: the common horizon with a stopped case ends this long before its last finite sample
#: (leaves the final numerical runaway out)
COMMON_MARGIN_S = 1.0


def common_horizon(loaded: Mapping[str, tuple], Ta: float) -> dict:
    """AGITSMC against each *stopped* surface case over their common horizon
    [0, t_c], t_c = the case's last finite logged sample − :data:`COMMON_MARGIN_S`
    (only if t_c > Ta): max |E|
    after Ta, peak |τ_cmd|, IAE and ISV (mean over arms, per joint; trapezoid on the
    logged samples) and the reductions 1 − AGITSMC / case. Not a claim (the claims
    and Table 5 are on the whole horizon, and leave stopped runs out); it says what the
    stopped case did while it ran."""
    from .metrics import trapezoid
    if "agitsmc" not in loaded or loaded["agitsmc"][1].get("status", "ok") != "ok":
        return {}
    a = loaded["agitsmc"][0]
    na = _finite_prefix(a)
    out = {}
    for s in SURFACE_STRATEGIES[1:]:
        if s not in loaded or loaded[s][1].get("status", "ok") == "ok":
            continue
        tr = loaded[s][0]
        n = _finite_prefix(tr)
        if n < 2:
            continue
        tc = float(tr["t"][n - 1]) - COMMON_MARGIN_S
        if tc <= Ta:
            continue
        row: dict[str, Any] = {"t_common": tc, "t_stop": float(tr["t"][n - 1])}
        for name, (trj, m) in (("AGITSMC", (a, na)), (STRATEGY_LABELS[s], (tr, n))):
            t = np.asarray(trj["t"], dtype=float)[:m]
            w = t <= tc + 1e-9
            tt = t[w]
            E = np.abs(np.asarray(trj["E"], dtype=float)[:m][w])
            tau = np.asarray(trj["tau_cmd"], dtype=float)[:m][w]
            row[name] = {"max_abs_E_after_Ta": float(E[tt >= Ta].max()),
                         "peak_abs_tau": float(np.abs(tau).max()),
                         "IAE": trapezoid(E, tt).mean(axis=0).tolist(),
                         "ISV": trapezoid(tau * tau, tt).mean(axis=0).tolist()}
        A, B = row["AGITSMC"], row[STRATEGY_LABELS[s]]
        row["reduction"] = {k: (1.0 - A[k] / B[k]) if B[k] > 0 else None
                            for k in ("max_abs_E_after_Ta", "peak_abs_tau")}
        out[s] = row
    return out


def learner_difference(loaded: Mapping[str, tuple]) -> dict | None:
    """How far apart the CNNODP (``agitsmc``) and actor-critic runs are: max |ΔE| and
    max |Δτ_cmd| over the common finite samples, and the largest final |θ̂| (critic
    weights; for the actor-critic also the actor's)."""
    if "agitsmc" not in loaded or "actor_critic" not in loaded:
        return None
    (a, _), (b, _) = loaded["agitsmc"], loaded["actor_critic"]
    n = min(_finite_prefix(a), _finite_prefix(b))
    if n < 1:
        return None
    K = np.asarray(a["theta"]).shape[-1]
    ta, tb = np.asarray(a["theta"])[:n], np.asarray(b["theta"])[:n]
    return {"samples": n, "t_end": float(np.asarray(a["t"])[n - 1]),
            "max_abs_dE": float(np.max(np.abs(np.asarray(a["E"])[:n] - np.asarray(b["E"])[:n]))),
            "max_abs_E_cnnodp": float(np.max(np.abs(np.asarray(a["E"])[:n]))),
            "max_abs_dtau": float(np.max(np.abs(np.asarray(a["tau_cmd"])[:n]
                                                - np.asarray(b["tau_cmd"])[:n]))),
            "final_max_abs_theta_cnnodp": float(np.nanmax(np.abs(ta[-1]))),
            "final_max_abs_Wc_actor_critic": float(np.nanmax(np.abs(tb[-1][..., :K]))),
            "final_max_abs_Wa_actor_critic": float(np.nanmax(np.abs(tb[-1][..., K:])))}


def _case_errors(readings) -> str:
    """Which error the comparison surfaces act on, per reading (A-7)."""
    words = {"raw": "the raw error E", "qppc": "QPPC's transformed error Z"}
    parts = []
    for name, spec in readings:
        alts = _build_scenario(spec).surface.options.get("alternatives", {})
        errs = sorted({dict(alts.get(c, {})).get("error", "raw") for c in ("case1", "case2", "case3")})
        parts.append(f"`{name}`: " + " / ".join(words.get(e, e) for e in errs))
    return "; ".join(parts)


def _what_was_run(readings, runs_by_reading, T, workers, wall) -> str:
    names = ", ".join(f"`{r}`" for r, _ in readings)
    lines = [
        f"Scenario readings: {names}. {_horizon_note(T)} dt and every gain as in the "
        "scenario files; nothing was tuned.",
        "",
        "- Surfaces (Section 4.3.1, Table 4): AGITSMC, Case 1, Case 2, Case 3 — each run "
        "changes `[surface] kind` only; learner CNNODP, observer, fault compensation, "
        "faults and feed-forward as in the scenario; each case has its own input gain F "
        f"(A-7: the cases act on {_case_errors(readings)}).",
        "- Learners (Section 4.3.2): CNNODP (the AGITSMC run) and the actor-critic baseline "
        "(A-9, Vamvoudakis & Lewis 2010 in integral-RL form) on the AGITSMC surface — "
        "`[learner] kind` only; same λ, p0 (= actor rate pa), w, Tw, Q, R.",
        f"- {sum(len(v) for v in runs_by_reading.values())} independent runs on {workers} "
        f"worker process(es), {wall:.0f} s wall in all; run folders under `runs/<reading>/<strategy>/`.",
    ]
    return "\n".join(lines)


def _runs_table(runs_by_reading) -> str:
    L = ["| reading | strategy | status | simulated (s) | wall (s) |", "|---|---|---|---|---|"]
    for reading, runs in runs_by_reading.items():
        for s, r in runs.items():
            st = "ok" if r["ok"] else _md(_stopped_text(r))
            L.append(f"| {reading} | {STRATEGY_LABELS[s]} | {st} | {_fmt(r['t_end'])} | "
                     f"{r['wall_time_s']:.1f} |")
    return "\n".join(L) + "\n"


def _write_table5_md(path: Path, summary, readings, T) -> Path:
    main_name = readings[0][0]
    main = summary[main_name]
    L = ["# Table 5: performance indices, ours beside the paper's", "",
         f"Reading `{main_name}`. {_horizon_note(T)} Ours: per joint, mean over the seven "
         "arms of IAE = ∫|E|dt, ITAE = ∫t|E|dt, ISV = ∫τ_cmd²dt (engine accumulators at "
         "full rate). Paper: Table 5 as printed (EQUATIONS.md section 9). Ranks: 1 = lowest, "
         "among the strategies run; a stopped strategy has no numbers and no rank.", ""]
    if main["table"]:
        L.append(C.table5_markdown(_md_rows(main["table"])))
    else:
        L += ["No surface strategy was run.", ""]
    L += ["## Learner comparison (Section 4.3.2; not in Table 5)", "",
          learner_table_markdown(main["runs"]), ""]
    for reading, _ in readings[1:]:
        L += [f"## The literal reading (`{reading}`)", ""]
        L.append(C.table5_markdown(_md_rows(summary[reading]["table"])) if summary[reading]["table"]
                 else "No surface strategy was run.\n")
        L += ["", learner_table_markdown(summary[reading]["runs"]), ""]
    return atomic_write_text(path, "\n".join(L).rstrip() + "\n")


def _split_table(split: Mapping[str, Any], T: float) -> list[str]:
    L = ["| run | IAE before Ta (j1, j2) | IAE after Ta | ISV before Ta | ISV after Ta "
         "| RMS τ_cmd after Ta (N·m) |", "|---|---|---|---|---|---|"]
    for s in STRATEGIES:
        if s not in split:
            continue
        r = split[s]
        if r is None:
            L.append(f"| {STRATEGY_LABELS[s]} | — | — | — | — | — |")
            continue
        f = lambda xs: ", ".join(_fmt(x) for x in xs) if xs is not None else "—"  # noqa: E731
        upto = "" if r["t_end"] >= T - 0.05 else f" (0-{r['t_end']:.4g} s)"
        L.append(f"| {STRATEGY_LABELS[s]}{upto} | {f(r['IAE']['before_Ta'])} | "
                 f"{f(r['IAE']['after_Ta'])} | {f(r['ISV']['before_Ta'])} | {f(r['ISV']['after_Ta'])} | "
                 f"{f(r['rms_tau_after_Ta'])} |")
    return L


def _write_report(path: Path, summary, readings, T, costs, cost_error, fig_files,
                  analysis=None, *, workers, wall) -> Path:
    main_name = readings[0][0]
    main = summary[main_name]
    runs_by_reading = {r: summary[r]["runs"] for r, _ in readings}
    disc: list[str] = []
    stopped = _stopped_section(main["runs"])
    if stopped:
        disc += [f"Stopped runs of `{main_name}` (left out of every comparison; the engine "
                 "stops at the first non-finite state or QPPC domain exit and keeps the "
                 "partial trajectory):", ""] + stopped + [""]
    analysis = analysis or {}
    split = analysis.get("integrals_split") or {}
    if split:
        disc += ["Where the integrals accumulate (logged samples, trapezoid, mean over arms; "
                 "a stopped run up to its last finite sample):", ""] + _split_table(split, T) + [""]
    ch = analysis.get("common_horizon") or {}
    if ch:
        disc += ["AGITSMC against the stopped cases over their common horizon, up to "
                 f"{COMMON_MARGIN_S:g} s before the case's last finite sample (not a claim: what "
                 "the case did while it ran; logged samples):", "",
                 "| case | common horizon (s) | max abs E after Ta, AGITSMC / case (rad) "
                 "| reduction | peak abs τ_cmd, AGITSMC / case (N·m) | reduction "
                 "| IAE AGITSMC / case (j1; j2) | ISV AGITSMC / case (j1; j2) |",
                 "|---|---|---|---|---|---|---|---|"]
        for s_, r in ch.items():
            A, B = r["AGITSMC"], r[STRATEGY_LABELS[s_]]
            pct = lambda x: "—" if x is None else f"{100 * x:+.1f} %"  # noqa: E731
            disc.append(
                f"| {STRATEGY_LABELS[s_]} | 0-{r['t_common']:.4g} | {_fmt(A['max_abs_E_after_Ta'])} / "
                f"{_fmt(B['max_abs_E_after_Ta'])} | {pct(r['reduction']['max_abs_E_after_Ta'])} | "
                f"{_fmt(A['peak_abs_tau'])} / {_fmt(B['peak_abs_tau'])} | "
                f"{pct(r['reduction']['peak_abs_tau'])} | "
                + "; ".join(f"{_fmt(x)} / {_fmt(y)}" for x, y in zip(A["IAE"], B["IAE"])) + " | "
                + "; ".join(f"{_fmt(x)} / {_fmt(y)}" for x, y in zip(A["ISV"], B["ISV"])) + " |")
        disc.append("")
    disc += ["Learner comparison (CNNODP = the AGITSMC run):", "",
             learner_table_markdown(main["runs"])]
    ld = analysis.get("learner_difference")
    if ld:
        disc += [f"The two learner runs differ by at most {ld['max_abs_dE']:.3g} rad in E "
                 f"(max |E| {ld['max_abs_E_cnnodp']:.3g} rad) and {ld['max_abs_dtau']:.3g} N·m in "
                 f"τ_cmd over 0-{ld['t_end']:g} s (in Figures 16-19 the curves may lie on top of "
                 f"each other). Final largest |weight|: CNNODP θ̂ {ld['final_max_abs_theta_cnnodp']:.3g}; "
                 f"actor-critic Ŵc {ld['final_max_abs_Wc_actor_critic']:.3g}, "
                 f"Ŵa {ld['final_max_abs_Wa_actor_critic']:.3g}.", ""]
    if costs is not None:
        fc = costs["flops_per_joint_step"]
        disc += [f"Learner cost per control step (all {costs['shape'][0]} × {costs['shape'][1]} "
                 f"joints in one vectorised call, identical recorded inputs): median "
                 f"{1e6 * costs['median_s']['cnnodp']:.1f} µs CNNODP vs "
                 f"{1e6 * costs['median_s']['actor_critic']:.1f} µs actor-critic "
                 f"(ratio {costs['ratio_time']:.3g}); operation count per joint "
                 f"{fc['cnnodp']['total']} vs {fc['actor_critic']['total']} flops (ratio "
                 f"{costs['ratio_flops']:.3g}). The critic-only learner has one weight vector "
                 f"instead of two, but its experience replay (eq. 35, L = {costs['L']}) "
                 f"re-evaluates L stored residuals every step.", ""]
    elif cost_error:
        disc += [f"Learner cost not measured: {cost_error}.", ""]
    disc += [f"Runs: see the table above and `summary.json`. {_horizon_note(T)}"]
    lit_rows, lit_note = None, None
    if len(readings) > 1:
        lit = readings[1][0]
        lit_rows = _md_rows(summary[lit]["table"])
        held = sum(c["holds"] for c in summary[lit]["claims"])
        parts = [f"The same strategies on `{lit}` (Tables 2-3 as printed). "
                 f"{held} of {len(summary[lit]['claims'])} claims hold there "
                 f"(`claims_{lit}.json`)."]
        st = _stopped_section(summary[lit]["runs"])
        if st:
            parts += ["", "Stopped runs:", ""] + st
        parts += ["", learner_table_markdown(summary[lit]["runs"])]
        lit_note = "\n".join(parts)
    what = _what_was_run(readings, runs_by_reading, T, workers, wall) + "\n\n" + \
        _runs_table(runs_by_reading)
    return C.write_report_md(
        path, table_rows=_md_rows(main["table"]), claims=main["claims"],
        runs={STRATEGY_LABELS[s]: _md_metrics(r["metrics"]) for s, r in main["runs"].items()},
        title=f"Comparative study (Section 4.3): `{main_name}`",
        what_was_run=what, discussion="\n".join(disc), figures=fig_files,
        literal_table_rows=lit_rows, literal_note=lit_note)
