"""The comparative study under Monte-Carlo: ``mmctl compare --monte-carlo N``.

Each strategy of :mod:`mmctl.study.strategies` runs on the same N *draws* of the
scenario (paired draws: draw ``i`` gives every strategy the same scenario overrides;
only ``[surface] kind`` / ``[learner] kind`` differ between the runs of one draw). The
runs go to the campaign machinery (:func:`mmctl.campaign.executor.run_tasks`, Dask);
each draw's claims are the claim functions of :mod:`mmctl.study.claims` applied to
that draw's runs.

What a draw sets (:func:`draw_overrides`; ``docs/notes/compare.md`` argues the ranges),
every quantity independent and uniform unless said, around the scenario's values
(subscript 0; :class:`DrawRanges` holds the widths):

* ``[initial] q``: q0 + U(−0.5, 0.5) rad per joint; ``[initial] dq``: dq0 + U(−0.2,
  0.2) rad/s per joint (the plant's initial state; the same for every follower, as the
  schema has it). The observer's initial states are the controller's choice and stay.
* ``[disturbance] amplitude``: amplitude0 × U(0.5, 1.5) per joint; ``[disturbance]
  phase``: U(0, 2π) rad (Γ = amplitude sin(ω t + phase) + bias; ω and bias stay).
* ``[[faults]]``: one fault (the scenario's first ``[[faults]]`` entry as template:
  δ terms and joints kept) on one arm drawn uniformly among the n followers; onset
  onset0 × U(0.5, 1.5); severity: the loss 1 − Φ drawn log-uniform between
  (1 − Φ0)/5 and min(5 (1 − Φ0), 0.99) (a factor of 5 either way of the scenario's
  loss, at least 1 % effectiveness left).

Seeds: draw ``i`` (1-based) uses ``numpy.random.default_rng`` on the ``i``-th child of
``SeedSequence(seed)`` (``spawn``), so the draws of N = 3 are the first three of N = 50
and a draw does not depend on N; the seed and every drawn value are recorded.

Statistics (:func:`t_interval`, :func:`wilson_interval`):

* Table 5 cells: mean ± the 95 % Student-t interval over the draws whose run finished
  (mean ± t_{0.975, n−1} s / √n); the number of finished and stopped runs is in every
  row (a stopped run is counted, never averaged in silently).
* a claim's fraction k / N: k = draws in which it holds (a claim that is not evaluable
  in a draw, e.g. because a run diverged, does not hold there), with the 95 % Wilson
  score interval. Verdict (:func:`mc_verdict`): "holds" when the interval's lower end
  is above 1/2, "does not hold" when its upper end is below 1/2, else "undecided".
* ranking frequencies: per index and joint, how often each surface ranks 1st..4th
  (competition ranking among the surfaces whose run finished in that draw) or stopped.

The cost claims (learner cost: timed and counted) do not depend on a draw; they have
no Monte-Carlo fraction (``mc_fraction`` null, ``mc_n`` 0).
"""
from __future__ import annotations

import copy
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write_text, dumps_json, to_jsonable
from ..analysis.paper_tables import METRICS, TABLE5, canonical_strategy
from ..errors import ParameterError
from .claims import build_claims, competition_rank, run_usable
from .strategies import STRATEGY_LABELS, SURFACE_STRATEGIES, build_scenario, strategy_overrides
from .table5 import fmt

__all__ = ["MC_DEFAULT_N", "MC_FOLDER", "COST_CLAIMS", "DrawRanges", "draw_overrides",
           "mc_tasks", "run_montecarlo", "t_interval", "wilson_interval", "mc_verdict",
           "mc_table5", "claim_fractions", "ranking_frequencies", "attach_mc",
           "mc_markdown", "write_mc_table5_csv"]

#: draws of ``mmctl compare --monte-carlo`` when no number is given
MC_DEFAULT_N = 50
#: sub-folder of the study holding the Monte-Carlo runs
MC_FOLDER = "montecarlo"
#: claims that do not depend on a draw (no Monte-Carlo fraction)
COST_CLAIMS = ("critic_only_half_cost", "critic_only_half_cost_flops",
               "identifier_actor_critic_third_cost")


@dataclass(frozen=True)
class DrawRanges:
    """The widths of the draws around the scenario's values (module docstring)."""
    q_half_width: float = 0.5              #: rad, uniform around [initial] q
    dq_half_width: float = 0.2             #: rad/s, uniform around [initial] dq
    amplitude_factor: tuple[float, float] = (0.5, 1.5)   #: uniform factor on the amplitude
    onset_factor: tuple[float, float] = (0.5, 1.5)       #: uniform factor on the fault onset
    loss_factor: float = 5.0               #: loss 1 − Φ log-uniform within ÷/× this factor
    max_loss: float = 0.99                 #: at least 1 % effectiveness left

    def __post_init__(self):
        for name in ("q_half_width", "dq_half_width"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ParameterError(f"DrawRanges: {name} must be a number >= 0, got {v!r}")
        for name in ("amplitude_factor", "onset_factor"):
            lo, hi = getattr(self, name)
            if not (0 <= lo <= hi and math.isfinite(hi)):
                raise ParameterError(f"DrawRanges: {name} must be (low, high) with "
                                     f"0 <= low <= high, got {(lo, hi)!r}")
        if not (self.loss_factor >= 1 and 0 < self.max_loss < 1):
            raise ParameterError(f"DrawRanges: loss_factor must be >= 1 and max_loss in (0, 1), "
                                 f"got {self.loss_factor!r}, {self.max_loss!r}")


def _fault_template(raw: Mapping) -> dict:
    faults = raw.get("faults", [])
    if isinstance(faults, Mapping):
        faults = [faults]
    if not faults:
        raise ParameterError("mmctl compare --monte-carlo: the scenario has no [[faults]] entry "
                             "(a draw needs one as the template of its fault)")
    return dict(faults[0])


def draw_overrides(spec, n_draws: int, seed: int = 0,
                   ranges: DrawRanges = DrawRanges()) -> list[dict]:
    """The N draws of a scenario spec (:func:`~mmctl.study.strategies.scenario_spec`):
    ``[{"draw": i (1-based), "seed": [seed, i - 1] (the SeedSequence entropy and spawn
    key), "values": {column: value}, "overrides": {section: ...}}]``."""
    if not isinstance(n_draws, int) or isinstance(n_draws, bool) or n_draws < 1:
        raise ParameterError(f"--monte-carlo must be an integer >= 1, got {n_draws!r}")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ParameterError(f"--seed must be an integer >= 0, got {seed!r}")
    scen = build_scenario(spec)
    template = _fault_template(scen.raw)
    q0 = np.atleast_1d(np.asarray(scen.initial.q, dtype=float))
    dq0 = np.atleast_1d(np.asarray(scen.initial.dq, dtype=float))
    a0 = np.atleast_1d(np.asarray(scen.disturbance.amplitude, dtype=float))
    onset0 = float(template.get("onset", 0.0))
    loss0 = 1.0 - float(template.get("Phi", 1.0))
    if not loss0 > 0:
        raise ParameterError(f"mmctl compare --monte-carlo: the template fault's Phi = "
                             f"{template.get('Phi')!r} is no loss (needs Phi < 1)")
    lo_loss = loss0 / ranges.loss_factor
    hi_loss = max(min(loss0 * ranges.loss_factor, ranges.max_loss), lo_loss)
    n_arms = scen.n
    out = []
    for i, child in enumerate(np.random.SeedSequence(seed).spawn(n_draws)):
        rng = np.random.default_rng(child)
        q = q0 + rng.uniform(-ranges.q_half_width, ranges.q_half_width, size=q0.shape)
        dq = dq0 + rng.uniform(-ranges.dq_half_width, ranges.dq_half_width, size=dq0.shape)
        amp = a0 * rng.uniform(*ranges.amplitude_factor, size=a0.shape)
        phase = float(rng.uniform(0.0, 2 * math.pi))
        arm = int(rng.integers(1, n_arms + 1))
        onset = onset0 * float(rng.uniform(*ranges.onset_factor))
        loss = float(math.exp(rng.uniform(math.log(lo_loss), math.log(hi_loss))))
        phi = 1.0 - loss
        fault = dict(template, arms=[arm], onset=onset, Phi=phi)
        values = {"initial.q": q.tolist(), "initial.dq": dq.tolist(),
                  "disturbance.amplitude": amp.tolist(), "disturbance.phase": phase,
                  "fault.arm": arm, "fault.onset": onset, "fault.Phi": phi}
        overrides = {"initial": {"q": q.tolist(), "dq": dq.tolist()},
                     "disturbance": {"amplitude": amp.tolist(), "phase": phase},
                     "faults": [fault]}
        out.append({"draw": i + 1, "seed": [int(seed), i], "values": values,
                    "overrides": overrides})
    return out


def mc_tasks(spec, draws: Sequence[Mapping], strategies: Sequence[str], duration: float) -> list:
    """One campaign :class:`~mmctl.campaign.executor.Task` per (draw, strategy), draw-major:
    the draw's overrides with the strategy's (disjoint sections) merged in."""
    from ..campaign.executor import Task
    _, raw, source, name = spec
    tasks = []
    for d in draws:
        for s in strategies:
            so = strategy_overrides(s)
            clash = set(so) & set(d["overrides"])
            if clash:       # pragma: no cover - the sections are fixed above
                raise ParameterError(f"a draw and strategy {s} both set {sorted(clash)}")
            over = {**copy.deepcopy(d["overrides"]), **so}
            tasks.append(Task(raw, over, float(duration), labels={"draw": d["draw"], "strategy": s},
                              source=source, name=name).with_id())
    return tasks


# --------------------------------------------------------------------------- statistics
def t_interval(values: Sequence[float], confidence: float = 0.95) -> dict:
    """``{"n", "mean", "sd", "lo", "hi"}``: the Student-t interval of the mean of the
    finite ``values`` (mean ± t_{(1+c)/2, n−1} s / √n, s the sample standard deviation);
    n = 1 gives lo = hi = None, n = 0 a mean of None."""
    from scipy.stats import t as student_t
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    n = int(x.size)
    if n == 0:
        return {"n": 0, "mean": None, "sd": None, "lo": None, "hi": None}
    mean = float(x.mean())
    if n == 1:
        return {"n": 1, "mean": mean, "sd": None, "lo": None, "hi": None}
    sd = float(x.std(ddof=1))
    half = float(student_t.ppf(0.5 + confidence / 2, n - 1)) * sd / math.sqrt(n)
    return {"n": n, "mean": mean, "sd": sd, "lo": mean - half, "hi": mean + half}


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float] | None:
    """The Wilson score interval of a proportion k / n (None for n = 0):
    (p̂ + z²/2n ± z √(p̂(1 − p̂)/n + z²/4n²)) / (1 + z²/n), z the normal quantile."""
    from scipy.stats import norm
    if n <= 0:
        return None
    if not 0 <= k <= n:
        raise ParameterError(f"wilson_interval: need 0 <= k <= n, got k = {k}, n = {n}")
    z = float(norm.ppf(0.5 + confidence / 2))
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # exact ends at k = 0 and k = n (centre ∓ half is 0 / 1 there, up to rounding)
    return (0.0 if k == 0 else max(0.0, centre - half)), (1.0 if k == n else min(1.0, centre + half))


def mc_verdict(ci: Sequence[float] | None) -> str:
    """"holds" (the interval lies above 1/2), "does not hold" (below), else "undecided"."""
    if ci is None:
        return "n/a"
    lo, hi = ci
    return "holds" if lo > 0.5 else ("does not hold" if hi < 0.5 else "undecided")


# --------------------------------------------------------------------------- aggregates
def mc_table5(per_draw: Sequence[Mapping[str, Mapping | None]], strategies: Sequence[str],
              confidence: float = 0.95) -> list[dict]:
    """One row per strategy: ``{"strategy", "label", "n_draws", "n_ok", "n_stopped",
    "stats": {metric: [t_interval per joint]}, "paper": {metric: [...]} | None}`` over
    the draws (``per_draw[i] = {strategy: metrics or None}``); only finished runs enter
    the means."""
    rows = []
    for s in strategies:
        ms = [d.get(s) for d in per_draw]
        ok = [m for m in ms if run_usable(m)[0]]
        nj = max((len(m["per_joint"]["IAE"]) for m in ok), default=0)
        stats = {k: [t_interval([m["per_joint"][k][j] for m in ok], confidence)
                     for j in range(nj)] for k in METRICS}
        canon = canonical_strategy(STRATEGY_LABELS[s]) if s in SURFACE_STRATEGIES else None
        rows.append({"strategy": s, "label": STRATEGY_LABELS[s], "n_draws": len(ms),
                     "n_ok": len(ok), "n_stopped": len(ms) - len(ok), "stats": stats,
                     "paper": ({k: list(TABLE5[canon][k]) for k in METRICS}
                               if canon in TABLE5 else None)})
    return rows


def claim_fractions(claims_per_draw: Sequence[Sequence[Mapping]],
                    confidence: float = 0.95) -> dict[str, dict]:
    """``{claim id: {"k", "n", "fraction", "ci", "evaluable", "verdict"}}`` from each
    draw's claims (a claim absent from a draw counts as not holding there; ``evaluable``:
    draws whose note does not start with "not evaluable")."""
    ids: list[str] = []
    for cl in claims_per_draw:
        for c in cl:
            if c["id"] not in ids and c["id"] not in COST_CLAIMS:
                ids.append(c["id"])
    n = len(claims_per_draw)
    out = {}
    for cid in ids:
        k = ev = 0
        for cl in claims_per_draw:
            c = next((c for c in cl if c["id"] == cid), None)
            if c is None:
                continue
            k += bool(c["holds"])
            ev += not str(c.get("note", "")).startswith("not evaluable")
        ci = wilson_interval(k, n, confidence)
        out[cid] = {"k": k, "n": n, "fraction": k / n if n else None,
                    "ci": list(ci) if ci else None, "evaluable": ev, "verdict": mc_verdict(ci)}
    return out


def ranking_frequencies(per_draw: Sequence[Mapping[str, Mapping | None]],
                        surfaces: Sequence[str] = SURFACE_STRATEGIES) -> dict:
    """``{metric: [ {strategy: {"1": count, ..., "stopped": count}} per joint ]}``: per
    draw, the competition ranking (1 = lowest) among the surfaces whose run finished."""
    surfaces = [s for s in surfaces if any(s in d for d in per_draw)]
    places = [str(r) for r in range(1, len(surfaces) + 1)] + ["stopped"]
    nj = max((len(m["per_joint"]["IAE"]) for d in per_draw for m in d.values()
              if run_usable(m)[0]), default=0)
    out: dict[str, list] = {}
    for k in METRICS:
        out[k] = []
        for j in range(nj):
            counts = {s: dict.fromkeys(places, 0) for s in surfaces}
            for d in per_draw:
                vals = {s: float(d[s]["per_joint"][k][j]) for s in surfaces
                        if run_usable(d.get(s))[0]}
                rk = competition_rank(vals)
                for s in surfaces:
                    counts[s][str(rk[s]) if s in rk else "stopped"] += 1
            out[k].append(counts)
    return out


def attach_mc(claims: Sequence[dict], fractions: Mapping[str, Mapping]) -> list[dict]:
    """The single-run claims with ``mc_fraction``, ``mc_ci``, ``mc_n`` (and
    ``mc_verdict``, ``mc_evaluable``) added: null / 0 for a claim without draws (the
    cost claims)."""
    out = []
    for c in claims:
        f = fractions.get(c["id"])
        out.append(dict(c, mc_fraction=f["fraction"] if f else None,
                        mc_ci=f["ci"] if f else None, mc_n=f["n"] if f else 0,
                        mc_verdict=f["verdict"] if f else "n/a (does not depend on a draw)",
                        mc_evaluable=f["evaluable"] if f else 0))
    return out


# --------------------------------------------------------------------------- running
def run_montecarlo(spec, strategies: Sequence[str], n_draws: int, seed: int, duration: float,
                   out: Path, *, workers: int = 1, scheduler: str | None = None, security=None,
                   emit: Callable[[str], None] = lambda line: None,
                   ranges: DrawRanges = DrawRanges()) -> dict:
    """Run every strategy on N paired draws into ``out`` (``runs/<run id>/`` of the
    campaign executor, ``draws.json``) and return the aggregates::

        {"n", "seed", "duration", "strategies", "ranges", "draws", "runs", "per_draw_claims",
         "fractions", "table", "rankings", "stopped", "wall_time_s"}
    """
    import time

    from ..campaign.executor import run_tasks
    t0 = time.perf_counter()
    draws = draw_overrides(spec, n_draws, seed, ranges)
    tasks = mc_tasks(spec, draws, strategies, duration)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "draws.json", dumps_json(to_jsonable(
        {"seed": seed, "n": n_draws, "ranges": ranges.__dict__, "draws": draws})) + "\n")
    emit(f"mmctl compare --monte-carlo: {len(tasks)} runs ({n_draws} draws x "
         f"{len(strategies)} strategies, seed {seed}), {duration:g} s each, "
         f"{max(1, min(workers, len(tasks)))} worker(s)")

    def report(done: int, total: int, r: Mapping) -> None:
        lab = r.get("labels", {})
        emit(f"mmctl compare --monte-carlo: [{done}/{total}] draw {lab.get('draw')}/"
             f"{lab.get('strategy')}: {r.get('status')}"
             + (f" ({r['wall_time_s']:.1f} s wall)" if r.get("wall_time_s") else ""))
    local = workers <= 1 and scheduler is None
    results = run_tasks(tasks, workers=0 if local else min(workers, len(tasks)),
                        scheduler=scheduler, security=security, progress=report, out_dir=out,
                        label="draws")
    per_draw: list[dict] = [dict() for _ in draws]
    runs = []
    for task, r in zip(tasks, results):
        i, s = task.labels["draw"] - 1, task.labels["strategy"]
        m = r.get("metrics") if r.get("complete") else None
        per_draw[i][s] = m
        runs.append({"draw": i + 1, "strategy": s, "run_id": task.run_id, "status": r["status"],
                     "ok": bool(r.get("ok")) and run_usable(m)[0],
                     "t_end": (m or {}).get("t_end"), "wall_time_s": r.get("wall_time_s"),
                     "folder": str(Path(MC_FOLDER) / "runs" / task.run_id)})
    per_draw_claims = [build_claims(d, None, "not measured per draw") for d in per_draw]
    fractions = claim_fractions(per_draw_claims)
    return {"n": n_draws, "seed": seed, "duration": float(duration),
            "strategies": list(strategies), "ranges": dict(ranges.__dict__), "draws": draws,
            "runs": runs,
            "per_draw_claims": [{c["id"]: c["holds"] for c in cl if c["id"] not in COST_CLAIMS}
                                for cl in per_draw_claims],
            "fractions": fractions, "table": mc_table5(per_draw, strategies),
            "rankings": ranking_frequencies(per_draw, [s for s in SURFACE_STRATEGIES
                                                       if s in strategies]),
            "stopped": [r for r in runs if not r["ok"]],
            "wall_time_s": time.perf_counter() - t0}


# --------------------------------------------------------------------------- writing
def _cell(st: Mapping) -> str:
    if st["mean"] is None:
        return "—"
    if st["lo"] is None:
        return f"{fmt(st['mean'])} (n = 1)"
    return f"{fmt(st['mean'])} ± {fmt(st['hi'] - st['mean'])}"


def mc_markdown(mc: Mapping) -> str:
    """The Monte-Carlo section of the report: the draws, Table 5 (mean ± 95 % t-interval
    half-width), the claim fractions (Wilson intervals), the ranking frequencies, the
    stopped runs."""
    r = mc["ranges"]
    L = [f"{mc['n']} paired draws (seed {mc['seed']}; `{MC_FOLDER}/draws.json` holds every "
         f"drawn value), {mc['duration']:g} s each, {len(mc['runs'])} runs in "
         f"{mc['wall_time_s']:.0f} s wall. Each draw: [initial] q ± {r['q_half_width']:g} rad "
         f"and dq ± {r['dq_half_width']:g} rad/s (uniform, per joint), disturbance amplitude × "
         f"U{tuple(r['amplitude_factor'])} per joint and phase U(0, 2π), one fault on a "
         f"uniformly drawn arm with onset × U{tuple(r['onset_factor'])} and loss 1 − Φ "
         f"log-uniform within a factor {r['loss_factor']:g} of the scenario's. Every strategy "
         "sees the same draws.", ""]
    L += ["### Table 5 under Monte-Carlo", "",
          "Mean ± half-width of the 95 % Student-t interval over the draws whose run "
          "finished (n ok / stopped per row).", ""]
    nj = max((len(row["stats"]["IAE"]) for row in mc["table"]), default=0)
    head = ["strategy", "n ok / stopped"] + [f"{k} j{j + 1}" for k in METRICS for j in range(nj)]
    L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in mc["table"]:
        L.append("| " + " | ".join([row["label"], f"{row['n_ok']} / {row['n_stopped']}"]
                                   + [_cell(row["stats"][k][j]) for k in METRICS
                                      for j in range(nj)]) + " |")
    L += ["", "### Claims under Monte-Carlo", "",
          "Fraction of draws in which the claim holds, 95 % Wilson interval; verdict: "
          "holds if the interval lies above 1/2, does not hold if below, else undecided.", "",
          "| claim | holds in | fraction | 95 % CI | evaluable draws | verdict |",
          "|---|---|---|---|---|---|"]
    for cid, f in mc["fractions"].items():
        L.append(f"| {cid} | {f['k']} / {f['n']} | {f['fraction']:.2f} | "
                 f"[{f['ci'][0]:.2f}, {f['ci'][1]:.2f}] | {f['evaluable']} | {f['verdict']} |")
    L += ["", "### Ranking frequencies of the surfaces", "",
          "How many draws each surface ranks 1st (lowest) .. last on each index, per joint "
          "(among the surfaces whose run finished in that draw).", ""]
    for k, joints in mc["rankings"].items():
        for j, counts in enumerate(joints):
            places = list(next(iter(counts.values()))) if counts else []
            L += [f"{k}, joint {j + 1}:", "",
                  "| surface | " + " | ".join(places) + " |", "|---|" + "---|" * len(places)]
            for s, c in counts.items():
                L.append(f"| {STRATEGY_LABELS[s]} | " + " | ".join(str(c[p]) for p in places) + " |")
            L.append("")
    stopped = mc["stopped"]
    L += [f"### Stopped runs: {len(stopped)} of {len(mc['runs'])}", ""]
    if stopped:
        by = {}
        for s in stopped:
            by.setdefault(s["strategy"], []).append(s)
        for strat, lst in by.items():
            L.append(f"- {STRATEGY_LABELS[strat]}: {len(lst)} — "
                     + "; ".join(f"draw {s['draw']}: {str(s['status']).replace('|', '/')}"
                                 for s in lst[:10]) + (" ..." if len(lst) > 10 else ""))
    else:
        L.append("- none: every run finished.")
    return "\n".join(L).rstrip() + "\n"


MC_CSV_COLUMNS = ("strategy", "label", "metric", "joint", "n_ok", "n_stopped", "mean", "sd",
                  "ci_lo", "ci_hi", "paper")


def write_mc_table5_csv(rows: Sequence[Mapping], path: str | os.PathLike) -> Path:
    """Long-format CSV of :func:`mc_table5`: one line per (strategy, metric, joint);
    ``ci_lo``/``ci_hi`` the 95 % t-interval; empty = not available."""
    import csv
    import io
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(MC_CSV_COLUMNS)

    def cell(x: Any) -> str:
        return "" if x is None else repr(float(x))
    for row in rows:
        for k in METRICS:
            for j, st in enumerate(row["stats"][k]):
                paper = row["paper"][k][j] if row["paper"] and j < len(row["paper"][k]) else None
                w.writerow([row["strategy"], row["label"], k, j + 1, row["n_ok"], row["n_stopped"],
                            cell(st["mean"]), cell(st["sd"]), cell(st["lo"]), cell(st["hi"]),
                            cell(paper)])
    return atomic_write_text(path, buf.getvalue())
