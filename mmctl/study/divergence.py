"""Why and how a run of the study stopped, and the post-hoc analyses of the runs.

* :func:`stop_info`: when and why a run stopped (engine status, time, arm, joint and
  quantity, the growth of |σ|, |τ_cmd|, γ̂1 between the first and last finite logged
  samples); a run that stops before :data:`TRACE_MAX_S` is re-simulated up to its stop
  logging every step (:func:`full_rate_trace`) to show how it diverged;
* :func:`integral_split`: where IAE and ISV accumulate (before / after Ta);
* :func:`common_horizon`: AGITSMC against each stopped case over their common horizon;
* :func:`learner_difference`: how far apart the CNNODP and actor-critic runs are.

The analyses take ``{strategy: SimulationResult}`` as loaded by
:func:`mmctl.sim.results.load_result`. They are for the discussion in ``report.md``
only: Table 5 and the claims use the engine's full-rate integrals.
"""
from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..analysis.metrics import trapezoid
from ..sim.results import SimulationResult
from .strategies import STRATEGY_LABELS, SURFACE_STRATEGIES, build_scenario

__all__ = ["stop_info", "status_with_time", "stopped_text", "full_rate_trace", "finite_prefix",
           "integral_split", "common_horizon", "learner_difference", "TRACE_MAX_S",
           "TRACE_STEPS", "COMMON_MARGIN_S"]


def stop_info(res: SimulationResult) -> dict | None:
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


def status_with_time(r: Mapping) -> str:
    """The engine's status, which names the time (``t = ... s: ...``); prefixed with
    the stop time if it does not."""
    status = str(r["status"])
    if status.lstrip().startswith("t ="):
        return status
    t = (r.get("stop") or {}).get("time")
    return f"t = {t:.4f} s: {status}" if isinstance(t, (int, float)) else status


def stopped_text(r: Mapping) -> str:
    return f"stopped: {status_with_time(r)}"


#: a run that stops before this time is re-simulated up to its stop, logging every
#: step, to show how it diverged (``stop["trace"]``)
TRACE_MAX_S = 30.0
TRACE_STEPS = 8
_TRACE_KEYS = ("E", "sigma", "tau_cmd", "gamma1")


def full_rate_trace(task: Mapping, scen, t_stop: float) -> list[dict]:
    """The last :data:`TRACE_STEPS` finite steps before a stop, from a re-run of the
    same scenario logged at every step: per step t and the largest |E|, |σ|, |τ_cmd|,
    |γ̂1| over arms and joints (and where the largest |σ| is)."""
    from ..sim.engine import simulate
    dt = scen.simulation.dt
    ov = {k: dict(v) for k, v in task["overrides"].items()}
    ov.setdefault("simulation", {})["log_dt"] = dt
    diag = build_scenario(task["spec"], ov)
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


def finite_prefix(tr: Mapping) -> int:
    """Number of leading logged samples with finite t, E and tau_cmd."""
    t = np.asarray(tr["t"], dtype=float)
    ok = np.isfinite(t)
    for k in ("E", "tau_cmd"):
        ok &= np.isfinite(np.asarray(tr[k], dtype=float).reshape(t.size, -1)).all(axis=1)
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else int(t.size)


def integral_split(loaded: Mapping[str, SimulationResult], Ta: float) -> dict:
    """Where IAE and ISV accumulate: per strategy, the logged-trapezoid ∫|E|dt and
    ∫τ_cmd²dt (mean over arms, per joint) over [0, Ta) and [Ta, t_end], and the RMS
    τ_cmd after Ta. Approximate (logged samples), for the discussion only; Table 5
    uses the engine's full-rate integrals."""
    out = {}
    for s, res in loaded.items():
        tr = res.traj
        n = finite_prefix(tr)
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


def common_horizon(loaded: Mapping[str, SimulationResult], Ta: float) -> dict:
    """AGITSMC against each *stopped* surface case over their common horizon
    [0, t_c], t_c = the case's last finite logged sample − :data:`COMMON_MARGIN_S`
    (only if t_c > Ta): max |E|
    after Ta, peak |τ_cmd|, IAE and ISV (mean over arms, per joint; trapezoid on the
    logged samples) and the reductions 1 − AGITSMC / case. Not a claim (the claims
    and Table 5 are on the whole horizon, and leave stopped runs out); it says what the
    stopped case did while it ran."""
    if "agitsmc" not in loaded or not loaded["agitsmc"].ok:
        return {}
    a = loaded["agitsmc"].traj
    na = finite_prefix(a)
    out = {}
    for s in SURFACE_STRATEGIES[1:]:
        if s not in loaded or loaded[s].ok:
            continue
        tr = loaded[s].traj
        n = finite_prefix(tr)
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


def learner_difference(loaded: Mapping[str, SimulationResult]) -> dict | None:
    """How far apart the CNNODP (``agitsmc``) and actor-critic runs are: max |ΔE| and
    max |Δτ_cmd| over the common finite samples, and the largest final |θ̂| (critic
    weights; for the actor-critic also the actor's)."""
    if "agitsmc" not in loaded or "actor_critic" not in loaded:
        return None
    a, b = loaded["agitsmc"].traj, loaded["actor_critic"].traj
    n = min(finite_prefix(a), finite_prefix(b))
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
