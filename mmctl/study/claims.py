"""The paper's claims checked against our runs: the claims.json objects.

Every ``claim_*`` function is pure: it takes metrics dicts
(:func:`mmctl.analysis.metrics.compute_metrics` output, one per strategy) or measured
costs, and returns one claims.json object::

    {"id": str, "claim": str, "paper": ..., "measured": ..., "holds": bool, "note": str}

:func:`build_claims` assembles every claim of the study from one reading's runs and
the learner cost measurement (:mod:`mmctl.study.learner_cost`).

Definitions (argued in ``docs/notes/analysis.md``):

* **max position error** of an arm/joint = ``max |E|`` over the logged samples with
  ``t >= Ta`` (``metrics["max_abs_E_after_Ta"]``; ``quantity=`` may select
  ``"max_abs_tracking_error_after_Ta"``, |q − q_L|, instead). The reduction of AGITSMC
  against a case is ``1 − m_AGITSMC / m_case`` per arm and joint, and at formation
  level ``1 − max m_AGITSMC / max m_case``. The claim ("up to 25 %") *holds* when
  AGITSMC reduces the formation-level maximum against every case (reduction > 0)
  **and** the largest per-arm/joint reduction reaches at least ``min_fraction`` (0.5)
  of the paper's figure.
* **peak torque**: the same with ``max |tau_cmd|`` (``metrics["peak_abs_tau"]``, over
  the whole run by default; ``window="after_Ta"`` for t >= Ta); paper figure 16.5 %.
* **lowest IAE / ITAE / ISV**: holds when AGITSMC's value is strictly the lowest of the
  strategies run on every joint (one claim per index).
* **CNNODP converges faster**: the settling time (first time after which |E| stays
  below 2 % of the final envelope tan(π β∞ / 2) on every arm and joint,
  ``metrics["convergence"]``) of CNNODP is at most ``(1 − margin)`` times the
  actor-critic's (``margin = 0.05``), or the actor-critic never settles while CNNODP does.
* **CNNODP converges to a smaller error**: mean |E| over the last 100 s of CNNODP at
  most ``(1 − margin)`` times the actor-critic's.
* **critic-only costs about half the computation**: ratio of the medians of measured
  per-step learner costs (seconds of the learner update alone, or operation counts)
  CNNODP / actor-critic within ``band = [0.35, 0.65]``.

A strategy whose run did not finish (``status != "ok"`` or ``partial``) is left out of
the comparisons (its numbers cover a shorter horizon) and the note says so; a claim
with nothing left to compare has ``holds: false`` and a note starting
"not evaluable": a claim is said to hold only when our runs show it.
"""
from __future__ import annotations

import math
import statistics
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from .._io import to_jsonable
from ..analysis.paper_tables import (BASELINES, HEADLINE, METRICS, PROPOSED, STRATEGIES, TABLE5,
                                     canonical_strategy)
from ..errors import ParameterError
from .strategies import STRATEGY_LABELS, SURFACE_STRATEGIES

__all__ = [
    "CLAIM_KEYS", "make_claim", "reduction_matrix", "run_usable", "by_canonical", "get_path",
    "competition_rank", "pct",
    "claim_max_position_error_reduction", "claim_peak_torque_reduction",
    "claims_lowest_indices", "claim_cnnodp_faster", "claim_cnnodp_smaller_error",
    "claim_critic_cost_ratio", "cost_claims", "build_claims",
]


CLAIM_KEYS = ("id", "claim", "paper", "measured", "holds", "note")


def make_claim(id: str, claim: str, paper: Any, measured: Any, holds: bool, note: str) -> dict:
    """One claims.json object (JSON-ready: numpy values converted, NaN -> null)."""
    return to_jsonable({"id": id, "claim": claim, "paper": paper, "measured": measured,
                        "holds": bool(holds), "note": note})


def run_usable(m: Mapping | None) -> tuple[bool, str]:
    if m is None:
        return False, "no run"
    status = m.get("status", "ok")
    if status != "ok" or m.get("partial", False):
        return False, f"run stopped: {status}"
    return True, ""


def by_canonical(metrics_by_strategy: Mapping[str, Mapping]) -> dict[str, Mapping]:
    out: dict[str, Mapping] = {}
    for label, m in metrics_by_strategy.items():
        name = canonical_strategy(label)
        if name in out:
            raise ParameterError(f"two runs map to strategy {name!r} (label {label!r})")
        out[name] = m
    return out


def get_path(m: Mapping, path: Sequence[str]) -> Any:
    cur: Any = m
    for p in path:
        if not isinstance(cur, Mapping) or p not in cur:
            return None
        cur = cur[p]
    return cur


def _matrix(m: Mapping, path: Sequence[str]) -> np.ndarray | None:
    v = get_path(m, path)
    if v is None:
        return None
    a = np.array(v, dtype=float)  # None -> nan
    return a


def reduction_matrix(proposed: np.ndarray, baseline: np.ndarray) -> np.ndarray:
    """``1 − proposed / baseline`` elementwise; NaN where the baseline is not > 0."""
    p = np.asarray(proposed, dtype=float)
    b = np.asarray(baseline, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 1.0 - p / b
    return np.where(b > 0, r, np.nan)


def pct(x: float | None) -> str:
    return "n/a" if x is None or not math.isfinite(x) else f"{100 * x:+.1f} %"


def _split_usable(ms: Mapping[str, Mapping], names: Iterable[str]) -> tuple[list[str], list[str]]:
    """(usable strategies, "name (why)" of the skipped ones) among ``names`` present in ms."""
    ok, skipped = [], []
    for s in names:
        if s not in ms:
            continue
        good, why = run_usable(ms[s])
        if good:
            ok.append(s)
        else:
            skipped.append(f"{s} ({why})")
    return ok, skipped


def _reduction_claim(metrics_by_strategy, *, cid, text, paper_value_, path, what,
                     proposed, baselines, min_fraction) -> dict:
    ms = by_canonical(metrics_by_strategy)
    proposed = canonical_strategy(proposed)
    baselines = [canonical_strategy(b) for b in (baselines or [s for s in ms if s != proposed])]
    paper = {"value": paper_value_, "where": "Abstract",
             "text": f"up to {100 * paper_value_:g} %"}
    good, why = run_usable(ms.get(proposed))
    if not good:
        return make_claim(cid, text, paper, None, False,
                          f"not evaluable: {proposed} {why}")
    ok, skipped = _split_usable(ms, baselines)
    missing = [b for b in baselines if b not in ms]
    p = _matrix(ms[proposed], path)
    if p is None or not np.isfinite(p).any():
        return make_claim(cid, text, paper, None, False,
                          f"not evaluable: {proposed} has no {'.'.join(path)} "
                          "(no sample after Ta?)")
    if not ok:
        return make_claim(cid, text, paper, None, False,
                          "not evaluable: no finished baseline run"
                          + (f"; skipped {', '.join(skipped)}" if skipped else "")
                          + (f"; missing {', '.join(missing)}" if missing else ""))
    per_case = {}
    best, best_case, best_at = -math.inf, None, None
    all_positive = True
    for case in ok:
        b = _matrix(ms[case], path)
        if b is None or b.shape != p.shape:
            return make_claim(cid, text, paper, None, False,
                              f"not evaluable: {case} has no {'.'.join(path)} of shape {p.shape}")
        r = reduction_matrix(p, b)
        formation = float(reduction_matrix(np.nanmax(p), np.nanmax(b)))
        finite = np.isfinite(r)
        if finite.any():
            idx = np.unravel_index(np.nanargmax(np.where(finite, r, -np.inf)), r.shape)
            rmax, rmin = float(r[idx]), float(np.nanmin(r))
        else:
            idx, rmax, rmin = None, math.nan, math.nan
        per_case[case] = {
            "per_arm_joint": r, "max": rmax, "min": rmin,
            "max_at": ({"arm": int(idx[0]) + 1, "joint": int(idx[1]) + 1} if idx is not None else None),
            "formation": formation,
            "proposed_formation_max": float(np.nanmax(p)), "case_formation_max": float(np.nanmax(b)),
        }
        if not formation > 0:
            all_positive = False
        if math.isfinite(rmax) and rmax > best:
            best, best_case, best_at = rmax, case, per_case[case]["max_at"]
    best = best if math.isfinite(best) else None
    reaches = best is not None and best >= min_fraction * paper_value_
    holds = all_positive and reaches
    measured = {"quantity": ".".join(path), "max": best, "max_case": best_case, "max_at": best_at,
                "per_case": per_case}
    parts = [f"{what}: largest per-arm/joint reduction of {proposed} {pct(best)}"
             + (f" (vs {best_case}, arm {best_at['arm']} joint {best_at['joint']})" if best_at else "")
             + f" against the paper's up to {100 * paper_value_:g} %;"]
    parts.append("formation-level reduction " + ", ".join(
        f"vs {c} {pct(v['formation'])}" for c, v in per_case.items()) + ".")
    crit = (f"Holds if the formation-level reduction is > 0 against every case and the "
            f"largest reduction reaches {100 * min_fraction * paper_value_:g} % "
            f"({min_fraction:g} of the paper's).")
    if not all_positive:
        parts.append(f"{proposed} does not reduce it against "
                     + ", ".join(c for c, v in per_case.items() if not v["formation"] > 0) + ".")
    elif not reaches:
        parts.append("The reduction is smaller than the criterion.")
    if best is not None and best > 2 * paper_value_:
        parts.append("Our reduction is well above the paper's figure.")
    if skipped:
        parts.append(f"Left out: {', '.join(skipped)}.")
    if missing:
        parts.append(f"Not run: {', '.join(missing)}.")
    return make_claim(cid, text, paper, measured, holds, " ".join(parts + [crit]))


def claim_max_position_error_reduction(metrics_by_strategy: Mapping[str, Mapping], *,
                                       proposed: str = PROPOSED,
                                       baselines: Sequence[str] | None = BASELINES,
                                       quantity: str = "max_abs_E_after_Ta",
                                       min_fraction: float = 0.5) -> dict:
    """AGITSMC reduces the maximum position error by up to 25 % (module docstring)."""
    if quantity not in ("max_abs_E_after_Ta", "max_abs_tracking_error_after_Ta"):
        raise ParameterError(f"claim_max_position_error_reduction: unknown quantity {quantity!r}")
    what = ("max |E| after Ta" if quantity == "max_abs_E_after_Ta"
            else "max |q - q_L| after Ta")
    return _reduction_claim(
        metrics_by_strategy, cid="max_position_error_reduction",
        text=HEADLINE["max_position_error_reduction"]["text"],
        paper_value_=HEADLINE["max_position_error_reduction"]["value"],
        path=(quantity, "per_arm"), what=what, proposed=proposed,
        baselines=baselines, min_fraction=min_fraction)


def claim_peak_torque_reduction(metrics_by_strategy: Mapping[str, Mapping], *,
                                proposed: str = PROPOSED,
                                baselines: Sequence[str] | None = BASELINES,
                                window: str = "all", min_fraction: float = 0.5) -> dict:
    """AGITSMC reduces the peak control torque (max |tau_cmd|) by up to 16.5 %.

    ``window="all"``: the whole run; ``"after_Ta"``: t >= Ta only."""
    if window == "all":
        path, what = ("peak_abs_tau", "per_arm"), "peak |tau_cmd| over the run"
    elif window == "after_Ta":
        path, what = ("peak_abs_tau", "after_Ta", "per_arm"), "peak |tau_cmd| after Ta"
    else:
        raise ParameterError(f"claim_peak_torque_reduction: window must be 'all' or 'after_Ta', got {window!r}")
    return _reduction_claim(
        metrics_by_strategy, cid="peak_torque_reduction" + ("" if window == "all" else "_after_Ta"),
        text=HEADLINE["peak_torque_reduction"]["text"],
        paper_value_=HEADLINE["peak_torque_reduction"]["value"],
        path=path, what=what, proposed=proposed, baselines=baselines,
        min_fraction=min_fraction)


def competition_rank(values: Mapping[str, float]) -> dict[str, int]:
    """Competition ranking (1 = lowest; ties share the better rank); NaN/None left out."""
    finite = {k: v for k, v in values.items() if v is not None and math.isfinite(v)}
    order = sorted(finite.values())
    return {k: 1 + order.index(v) for k, v in finite.items()}


def claims_lowest_indices(metrics_by_strategy: Mapping[str, Mapping], *,
                          proposed: str = PROPOSED) -> list[dict]:
    """One claim per index (IAE, ITAE, ISV): the proposed strategy's per-joint value
    (``metrics["per_joint"]``, mean over arms) is strictly the lowest on every joint."""
    ms = by_canonical(metrics_by_strategy)
    proposed = canonical_strategy(proposed)
    usable = [s for s in ms if run_usable(ms[s])[0]]
    skipped = [f"{s} ({run_usable(ms[s])[1]})" for s in ms if s not in usable]
    out = []
    for metric in METRICS:
        cid = f"lowest_{metric}"
        text = f"AGITSMC has the lowest {metric} on every joint (Table 5)"
        paper_vals = {s: list(TABLE5[s][metric]) for s in STRATEGIES}
        paper = {"values": paper_vals,
                 "ranking": [sorted(STRATEGIES, key=lambda s: TABLE5[s][metric][j]) for j in range(2)]}
        if proposed not in usable or len(usable) < 2:
            why = (f"{proposed} {run_usable(ms.get(proposed))[1]}" if proposed not in usable
                   else "fewer than two finished runs")
            out.append(make_claim(cid, text, paper, None, False, f"not evaluable: {why}"))
            continue
        vals = {s: np.array(ms[s]["per_joint"][metric], dtype=float) for s in usable}
        nj = len(vals[proposed])
        ranking, ranks, fails = [], [], []
        for j in range(nj):
            col = {s: float(v[j]) for s, v in vals.items()}
            r = competition_rank(col)
            order = sorted(r, key=lambda s: (r[s], s))
            ranking.append(order)
            others = [col[s] for s in col if s != proposed and math.isfinite(col[s])]
            lowest = math.isfinite(col[proposed]) and all(col[proposed] < o for o in others)
            ranks.append(r.get(proposed))
            if not lowest:
                fails.append(j)
        holds = not fails
        measured = {"values": {s: v.tolist() for s, v in vals.items()}, "ranking": ranking,
                    "proposed_rank": ranks}
        if holds:
            note = f"{proposed} is lowest on every joint ({len(usable)} strategies compared)."
        else:
            note = "; ".join(
                f"joint {j + 1}: {proposed} ranks {ranks[j]} of {len(ranking[j])} "
                f"(lowest: {ranking[j][0]} {vals[ranking[j][0]][j]:.4g} vs {proposed} {vals[proposed][j]:.4g})"
                for j in fails) + "."
        if skipped:
            note += f" Left out: {', '.join(skipped)}."
        out.append(make_claim(cid, text, paper, measured, holds, note))
    return out


def _learner_pair(cnnodp: Mapping | None, ac: Mapping | None, key: str):
    for name, m in (("CNNODP", cnnodp), ("actor-critic", ac)):
        good, why = run_usable(m)
        if not good:
            return None, f"not evaluable: {name} {why}"
    c = get_path(cnnodp, ("convergence", key))
    a = get_path(ac, ("convergence", key))
    return (c, a), ""


def claim_cnnodp_faster(cnnodp: Mapping, actor_critic: Mapping, *, margin: float = 0.05) -> dict:
    """CNNODP converges faster than actor-critic: settling time (``metrics["convergence"]
    ["settling_time_s"]``) at most ``(1 − margin)`` × the actor-critic's, or the
    actor-critic never settles within the run while CNNODP does."""
    text = HEADLINE["cnnodp_faster"]["text"]
    paper = {"where": HEADLINE["cnnodp_faster"]["where"], "value": "faster (qualitative)"}
    pair, why = _learner_pair(cnnodp, actor_critic, "settling_time_s")
    if pair is None:
        return make_claim("cnnodp_faster", text, paper, None, False, why)
    tc, ta = pair
    thr = get_path(cnnodp, ("convergence", "threshold"))
    measured = {"settling_time_s": {"CNNODP": tc, "actor-critic": ta}, "threshold": thr,
                "band": get_path(cnnodp, ("convergence", "band")),
                "ratio": (tc / ta) if (tc is not None and ta) else None}
    if tc is None:
        holds, note = False, "CNNODP never stays inside the band until the end of the run."
    elif ta is None:
        holds, note = True, f"CNNODP settles at {tc:.3g} s; actor-critic never settles in the run."
    else:
        holds = tc <= (1 - margin) * ta
        note = (f"settling time CNNODP {tc:.3g} s vs actor-critic {ta:.3g} s "
                f"(ratio {tc / ta:.3g}, needs <= {1 - margin:g})." if ta > 0 else
                f"settling time CNNODP {tc:.3g} s vs actor-critic {ta:.3g} s.")
    band = get_path(cnnodp, ("convergence", "band"))
    thr_s = f"{thr:.3g}" if isinstance(thr, (int, float)) else str(thr)
    band_s = f"{100 * band:g} %" if isinstance(band, (int, float)) else "a band"
    note += (f" Settling: first time after which |E| < {thr_s} rad ({band_s} of tan(pi beta_inf/2)) "
             "on every arm and joint until the end of the run.")
    return make_claim("cnnodp_faster", text, paper, measured, holds, note)


def claim_cnnodp_smaller_error(cnnodp: Mapping, actor_critic: Mapping, *,
                               margin: float = 0.05) -> dict:
    """CNNODP converges to a smaller error: mean |E| over the last window (100 s) at
    most ``(1 − margin)`` × the actor-critic's."""
    text = HEADLINE["cnnodp_smaller_error"]["text"]
    paper = {"where": HEADLINE["cnnodp_smaller_error"]["where"], "value": "smaller (qualitative)"}
    pair, why = _learner_pair(cnnodp, actor_critic, "mean_abs_E_last_window")
    if pair is None:
        return make_claim("cnnodp_smaller_error", text, paper, None, False, why)
    mc, ma = pair
    win = get_path(cnnodp, ("convergence", "window_used_s"))
    measured = {"mean_abs_E_last_window": {"CNNODP": mc, "actor-critic": ma},
                "window_s": win, "ratio": (mc / ma) if (mc is not None and ma) else None}
    if mc is None or ma is None or not ma > 0:
        return make_claim("cnnodp_smaller_error", text, paper, measured, False,
                          "not evaluable: mean |E| missing or zero")
    holds = mc <= (1 - margin) * ma
    note = (f"mean |E| over the last {win:.4g} s: CNNODP {mc:.4g} rad vs actor-critic {ma:.4g} rad "
            f"(ratio {mc / ma:.3g}, needs <= {1 - margin:g}).")
    return make_claim("cnnodp_smaller_error", text, paper, measured, holds, note)


def claim_critic_cost_ratio(cnnodp_costs: float | Sequence[float],
                            actor_critic_costs: float | Sequence[float], *,
                            band: tuple[float, float] = (0.35, 0.65),
                            unit: str = "s per control step") -> dict:
    """Critic-only costs about half the computation of actor-critic: the ratio of the
    medians of the per-step costs lies within ``band``."""
    text = HEADLINE["critic_only_cost_ratio"]["text"]
    paper = {"value": HEADLINE["critic_only_cost_ratio"]["value"], "where": "Section 4.2",
             "text": "about one-half"}
    c = np.atleast_1d(np.asarray(cnnodp_costs, dtype=float))
    a = np.atleast_1d(np.asarray(actor_critic_costs, dtype=float))
    if c.size == 0 or a.size == 0 or not np.all(np.isfinite(c)) or not np.all(np.isfinite(a)):
        return make_claim("critic_only_half_cost", text, paper, None, False,
                          "not evaluable: empty or non-finite cost samples")
    mc, ma = float(statistics.median(c.tolist())), float(statistics.median(a.tolist()))
    ratio = mc / ma if ma > 0 else math.nan
    holds = math.isfinite(ratio) and band[0] <= ratio <= band[1]
    measured = {"median_cnnodp": mc, "median_actor_critic": ma, "ratio": ratio, "unit": unit,
                "samples": [int(c.size), int(a.size)], "band": list(band)}
    note = (f"median learner cost CNNODP {mc:.4g} vs actor-critic {ma:.4g} {unit}: ratio "
            f"{ratio:.3g}; holds if within [{band[0]:g}, {band[1]:g}].")
    return make_claim("critic_only_half_cost", text, paper, measured, holds, note)


def cost_claims(costs: dict | None, error: str | None = None) -> list[dict]:
    """The two computation claims from :func:`mmctl.study.learner_cost.measure_learner_costs`
    output: timed (medians of the per-step samples) and counted (operation counts);
    one "not evaluable" claim when ``costs`` is None (``error`` says why)."""
    if costs is None:
        text = HEADLINE["critic_only_cost_ratio"]["text"]
        return [make_claim("critic_only_half_cost", text, {"value": 0.5}, None, False,
                           f"not evaluable: {error or 'the learner cost was not measured'}")]
    timed = claim_critic_cost_ratio(costs["samples_s"]["cnnodp"], costs["samples_s"]["actor_critic"],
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
    flop = claim_critic_cost_ratio(fc["total"], fa["total"], unit="flops per joint and step")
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


def build_claims(metrics: Mapping[str, Mapping], costs: dict | None = None,
                 cost_error: str | None = None) -> list[dict]:
    """Every claim of the study from the metrics of one reading's runs
    (``{strategy: metrics}``, strategy names of :data:`STRATEGIES`) and the learner
    cost measurement (None: not evaluable)."""
    surf = {STRATEGY_LABELS[s]: metrics[s] for s in SURFACE_STRATEGIES if s in metrics}
    out = [claim_max_position_error_reduction(surf)]
    vs_leader = claim_max_position_error_reduction(surf, quantity="max_abs_tracking_error_after_Ta")
    vs_leader["id"] = "max_position_error_reduction_vs_leader"
    out.append(vs_leader)
    out.append(claim_peak_torque_reduction(surf))
    out.append(claim_peak_torque_reduction(surf, window="after_Ta"))
    out += claims_lowest_indices(surf)
    cn, ac = metrics.get("agitsmc"), metrics.get("actor_critic")
    out.append(claim_cnnodp_faster(cn, ac))
    out.append(claim_cnnodp_smaller_error(cn, ac))
    out += cost_claims(costs, cost_error)
    out.append(claim_iac_third_cost(costs))
    return out


def claim_iac_third_cost(costs: dict | None, band: tuple[float, float] = (0.25, 0.42)) -> dict:
    """Critic-only costs about one third of the identifier-actor-critic (Section 4.2):
    the ratio of the counted operations per joint and step (CNNODP's from
    :func:`~mmctl.study.learner_cost.learner_flops`, the IAC's from
    :func:`mmctl.control.iac.iac_flops`, A-12) lies within ``band``. Counted, not timed:
    the count is deterministic; the timed ratios are in ``benchmarks/bench_iac_cost.py``."""
    from ..control.iac import iac_flops
    h = HEADLINE["identifier_actor_critic_cost_ratio"]
    paper = {"value": h["value"], "where": h["where"], "text": "about one-third"}
    if costs is None or "flops_per_joint_step" not in costs:
        return make_claim("identifier_actor_critic_third_cost", h["text"], paper, None, False,
                          "not evaluable: the learner cost was not measured")
    fc = costs["flops_per_joint_step"]["cnnodp"]
    fi = iac_flops(int(costs.get("K", 7)))
    ratio = fc["total"] / fi["total"]
    holds = band[0] <= ratio <= band[1]
    measured = {"cnnodp": fc["total"], "identifier_actor_critic": fi["total"], "ratio": ratio,
                "unit": "flops per joint and step", "band": list(band),
                "terms": {"CNNODP": fc["terms"], "identifier-actor-critic": fi["terms"]}}
    note = (f"counted: CNNODP {fc['total']} vs identifier-actor-critic {fi['total']} flops per "
            f"joint and step (K = {costs.get('K', 7)}, A-12 in docs/reproduction.md): ratio "
            f"{ratio:.3g}; holds if within [{band[0]:g}, {band[1]:g}]. The IAC's cost grows "
            f"with K² (its least-squares critic), CNNODP's with K and the replay length.")
    return make_claim("identifier_actor_critic_third_cost", h["text"], paper, measured, holds,
                      note)
