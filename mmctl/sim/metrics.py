"""Run metrics: the ``metrics.json`` object of a results folder, and ``res.metrics``.

This module is at the sim layer (it needs only numpy and the QPPC component), so that
:func:`mmctl.sim.engine.simulate` fills ``SimulationResult.metrics`` with the very dict
``metrics.json`` holds (:func:`run_metrics`); :mod:`mmctl.analysis.metrics` re-exports
it under its old name.

:func:`compute_metrics` turns one run's logged trajectory (the arrays of
``trajectory.npz``, see ``docs/architecture.md``) and its ``meta.json`` into a
JSON-serialisable dict. Definitions (Section 4.3.1 of the paper, Table 5; our choices
are argued in ``docs/notes/analysis.md``):

* ``IAE = ∫ |E| dt``, ``ITAE = ∫ t |E| dt``, ``ISV = ∫ τ² dt`` per arm and joint over
  the whole run, with ``E = q − q̂`` (the QPPC angle error, eq. 10) and
  ``τ = tau_cmd`` (the torque the controller commands, compensation and feed-forward
  included, before the actuator fault). The engine accumulates these at the full
  step rate; pass them as ``integrals`` and they are used as they are. Without them
  the logged samples are integrated with the trapezoid rule (``integrals_source``
  says which). ``per_joint`` is the mean over arms (the paper averages the seven
  arms, Table 5); ``per_arm`` keeps every arm.
* "after Ta" means the logged samples with ``t >= Ta`` (the end of the QPPC funnel,
  β = β∞ from then on).
* ``envelope_violations``: the number of (sample, arm, joint) triples with
  ``|E| >= tan(π β / 2)`` among the samples where ``β < 1`` (the transform is only a
  constraint once β < 1). A well-behaved run has 0.
* ``tau_sign_changes_per_s``: after Ta, the number of sign changes of ``tau_cmd``
  between consecutive logged samples (exact zeros skipped) divided by the time span,
  averaged over arms and joints. It is measured on the *logged* samples, so the
  largest rate it can show is ``1 / log_dt``: chatter at the step frequency shows as
  a rate near that bound (aliased); a smooth input that keeps its sign (the paper's
  constant G = 9.8 load) shows 0, one that follows the leader a few 0.01 /s.
* ``convergence``: the settling time (first logged time after which
  ``|E| < band · tan(π β∞ / 2)`` holds on every arm and joint until the end of the run;
  ``band = 0.02``) and the mean ``|E|`` over the last ``window_s = 100`` s.

A partial run (a state went non-finite) is measured on its finite prefix: the
trajectory is cut at the first sample where ``t``, ``q``, ``E`` or ``tau_cmd`` is not
finite (``samples_used`` / ``nonfinite_from_t`` say where).

A run that stopped before Ta (or a run too short to reach it) has no "after Ta"
window: every measure defined on it (``max_abs_E_after_Ta``, the chatter rates
``tau_sign_changes_per_s`` / ``tau_reversals_per_s``) is ``null`` ("n/a"), not 0, and
so is ``envelope_violations`` when no sample had β < 1 (nothing was checked).

β(t) and the envelope tan(π β / 2) of a trajectory that did not log them come from
the QPPC component itself (:class:`mmctl.control.qppc.QPPC` built from
``meta["qppc"]``; docs/equations.md section 4, eqs. 14 and 17-18), never from a second
copy of the formula.

JSON: every number is a Python float or int; NaN becomes ``null`` and ±inf the
strings ``"inf"`` / ``"-inf"`` (:func:`mmctl._io.to_jsonable`, the one converter); a
quantity that cannot be measured (no sample after Ta, a zero-length run) is ``null``.
"""
from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .._io import atomic_write_bytes, atomic_write_json, atomic_write_text  # noqa: F401
from .._io import to_jsonable
from ..errors import ParameterError

__all__ = [
    "compute_metrics", "atomic_write_text", "atomic_write_bytes",
    "write_metrics_json", "envelope_from", "qppc_of", "beta_series", "envelope_series",
    "settling_time", "mean_abs_last", "sign_change_rate", "trapezoid",
    "convergence_measures", "beta_inf_of", "reached_Ta", "run_metrics",
    "CONVERGENCE_BAND", "CONVERGENCE_WINDOW_S",
]

#: fraction of the final envelope tan(π β∞ / 2) that defines "converged"
CONVERGENCE_BAND = 0.02
#: width (s) of the end-of-run window for the mean |E|
CONVERGENCE_WINDOW_S = 100.0

_NN_KEYS = ("q", "qhat", "v", "E", "tau_cmd")


# --------------------------------------------------------------------------- JSON
def write_metrics_json(path: str | os.PathLike, metrics: Mapping) -> Path:
    """Write a metrics dict as strict JSON (:func:`mmctl._io.to_jsonable`), atomically."""
    return atomic_write_json(path, metrics)


# --------------------------------------------------------------------------- helpers
def trapezoid(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Trapezoid rule over axis 0 (``y`` of shape (T, ...)); 0 for fewer than 2 samples."""
    y = np.asarray(y, dtype=float)
    t = np.asarray(t, dtype=float)
    if y.shape[0] < 2:
        return np.zeros(y.shape[1:])
    dt = np.diff(t).reshape((-1,) + (1,) * (y.ndim - 1))
    return np.sum(0.5 * (y[1:] + y[:-1]) * dt, axis=0)


def qppc_of(meta: Mapping | None):
    """The QPPC component (:class:`mmctl.control.qppc.QPPC`) of a run, from
    ``meta["qppc"]`` (beta0, beta_inf, Ta); None if meta has none."""
    from ..control.qppc import QPPC, QPPCParams  # numba-backed: imported when needed
    if meta is None or not isinstance(meta.get("qppc"), Mapping):
        return None
    qp = meta["qppc"]
    try:
        return QPPC(QPPCParams(beta0=float(qp["beta0"]), beta_inf=float(qp["beta_inf"]),
                               Ta=float(qp["Ta"])))
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(f"meta['qppc'] = {dict(qp)!r} is not a QPPC parameter set: "
                             f"{exc}") from None


def beta_series(t: np.ndarray, qppc) -> np.ndarray:
    """β at each time of ``t`` (eq. 14), evaluated by ``qppc.beta`` (the QPPC kernel)."""
    return np.array([qppc.beta(x) for x in np.asarray(t, dtype=float).ravel()],
                    dtype=float).reshape(np.shape(t))


def envelope_series(t: np.ndarray, qppc) -> np.ndarray:
    """tan(π β / 2) at each time of ``t`` (eqs. 17-18; inf while β >= 1), by
    ``qppc.envelope``."""
    return np.array([qppc.envelope(x) for x in np.asarray(t, dtype=float).ravel()],
                    dtype=float).reshape(np.shape(t))


def envelope_from(traj: Mapping, meta: Mapping | None = None) -> np.ndarray:
    """The envelope tan(π β / 2) per logged sample (inf while β >= 1).

    Taken from ``traj["envelope"]``, else computed from ``traj["beta"]``, else from the
    QPPC of ``meta["qppc"]`` (:func:`qppc_of`)."""
    t = np.asarray(traj["t"], dtype=float)
    if "envelope" in traj:
        env = np.asarray(traj["envelope"], dtype=float)
        if "beta" in traj:  # make "inf while beta >= 1" explicit whatever was logged
            env = np.where(np.asarray(traj["beta"], dtype=float) >= 1.0, np.inf, env)
        return env
    if "beta" in traj:
        beta = np.asarray(traj["beta"], dtype=float)
        with np.errstate(over="ignore"):
            return np.where(beta < 1.0, np.tan(np.pi * np.minimum(beta, 1.0) / 2.0), np.inf)
    qp = qppc_of(meta)
    if qp is None:
        raise ParameterError("trajectory has neither 'envelope' nor 'beta' and meta has no 'qppc'")
    return envelope_series(t, qp)


def _beta(traj: Mapping, meta: Mapping | None) -> np.ndarray | None:
    if "beta" in traj:
        return np.asarray(traj["beta"], dtype=float)
    qp = qppc_of(meta)
    return beta_series(traj["t"], qp) if qp is not None else None


def beta_inf_of(traj: Mapping, meta: Mapping | None) -> float:
    """β∞: ``meta["qppc"]["beta_inf"]`` if given, else the last logged β."""
    if meta is not None and "qppc" in meta and meta["qppc"].get("beta_inf") is not None:
        return float(meta["qppc"]["beta_inf"])
    b = _beta(traj, meta)
    if b is None or b.size == 0:
        raise ParameterError("cannot tell beta_inf: meta has no 'qppc' and the trajectory no 'beta'")
    return float(b[-1])


def reached_Ta(t: np.ndarray, Ta: float) -> bool:
    """Whether a run has logged samples at or after Ta (its "after Ta" measures exist)."""
    t = np.asarray(t, dtype=float)
    return bool(np.any(t >= Ta))


def settling_time(t: np.ndarray, E: np.ndarray, threshold: float) -> float | None:
    """First logged time after which ``|E| < threshold`` on every arm and joint until the
    last sample; ``None`` if the last sample is outside (never settles in the run)."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return None
    aE = np.abs(np.asarray(E, dtype=float)).reshape(t.size, -1)
    inside = np.all(aE < threshold, axis=1)
    if not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    k = 0 if outside.size == 0 else int(outside[-1]) + 1
    return float(t[k])


def mean_abs_last(t: np.ndarray, E: np.ndarray, window: float) -> tuple[float | None, float]:
    """Mean of ``|E|`` over all arms, joints and the logged samples with
    ``t >= t_end − window``. Returns (mean, actual window length in s)."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return None, 0.0
    sel = t >= t[-1] - window
    return float(np.mean(np.abs(np.asarray(E, dtype=float)[sel]))), float(t[-1] - t[sel][0])


def sign_change_rate(t: np.ndarray, x: np.ndarray) -> np.ndarray | None:
    """Sign changes per second of ``x`` (T, ...) along axis 0, per trailing entry.

    Exact zeros are skipped (a change is counted between the neighbouring non-zero
    samples). ``None`` when fewer than 2 samples or zero time span."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.size < 2 or not t[-1] > t[0]:
        return None
    flat = x.reshape(t.size, -1)
    s = np.sign(flat)
    # forward-fill zeros with the last non-zero sign (leading zeros stay 0)
    idx = np.where(s != 0, np.arange(t.size)[:, None], 0)
    np.maximum.accumulate(idx, axis=0, out=idx)
    filled = np.take_along_axis(s, idx, axis=0)
    changes = np.sum((filled[1:] * filled[:-1]) < 0, axis=0)
    return (changes / (t[-1] - t[0])).reshape(x.shape[1:])


def convergence_measures(traj: Mapping, meta: Mapping | None = None, *,
                         band: float = CONVERGENCE_BAND,
                         window_s: float = CONVERGENCE_WINDOW_S) -> dict:
    """Convergence of the angle error E of one run (used for the CNNODP vs actor-critic
    claims):

    * ``threshold = band * tan(pi * beta_inf / 2)`` (``band = 0.02``: 2 % of the final
      QPPC envelope; 0.02 rad for beta_inf = 0.5);
    * ``settling_time_s``: :func:`settling_time` of E with that threshold (``None`` if
      the run ends outside the band, or beta_inf >= 1 leaves no envelope);
    * ``mean_abs_E_last_window``: mean |E| over arms, joints and the logged samples of
      the last ``window_s`` seconds (``window_used_s`` is shorter for a shorter run).
    """
    t = np.asarray(traj["t"], dtype=float)
    E = np.asarray(traj["E"], dtype=float)
    try:
        b_inf = beta_inf_of(traj, meta)
        threshold = band * math.tan(math.pi * b_inf / 2.0) if b_inf < 1.0 else None
    except ParameterError:
        threshold = None
    ts = settling_time(t, E, threshold) if threshold is not None else None
    mlast, wlen = mean_abs_last(t, E, window_s)
    return {"band": band, "threshold": threshold, "settling_time_s": ts,
            "window_s": window_s, "window_used_s": wlen, "mean_abs_E_last_window": mlast}


#: the engine's full-rate per-arm extremes (SimulationResult.integrals)
FULL_RATE_EXTREMES = ("max_abs_E_after_Ta", "max_abs_tracking_error_after_Ta", "peak_abs_tau",
                      "peak_abs_tau_after_Ta")


def _full_rate_extremes(integrals, n: int, N: int) -> dict | None:
    """The engine's full-rate extremes as (n, N) arrays, or None if it gave none."""
    if integrals is None or not all(k in integrals for k in FULL_RATE_EXTREMES):
        return None
    out = {k: np.asarray(integrals[k], dtype=float) for k in FULL_RATE_EXTREMES}
    if any(a.shape != (n, N) for a in out.values()):
        raise ParameterError(f"integrals: the full-rate extremes must have shape ({n}, {N})")
    return out


def _stat_block(x: np.ndarray | None) -> dict:
    """{"per_arm": (n,N), "per_joint": max over arms (N,), "overall": max} of an (n,N) array."""
    if x is None:
        return {"per_arm": None, "per_joint": None, "overall": None}
    return {"per_arm": x.tolist(), "per_joint": np.max(x, axis=0).tolist(),
            "overall": float(np.max(x))}


def _as_arrays(traj: Mapping) -> dict[str, np.ndarray]:
    if "t" not in traj:
        raise ParameterError("trajectory: missing array 't'")
    out = {}
    for k in traj.keys() if hasattr(traj, "keys") else traj:
        out[k] = np.asarray(traj[k])
    return out


def _finite_prefix(tr: dict[str, np.ndarray]) -> int:
    T = tr["t"].shape[0]
    ok = np.isfinite(tr["t"].astype(float))
    for k in ("q", "E", "tau_cmd"):
        if k in tr:
            ok &= np.all(np.isfinite(tr[k].reshape(T, -1)), axis=1)
    bad = np.flatnonzero(~ok)
    return T if bad.size == 0 else int(bad[0])


# --------------------------------------------------------------------------- main
def compute_metrics(traj: Mapping[str, np.ndarray], meta: Mapping, *, Ta: float | None = None,
                    integrals: Mapping[str, np.ndarray] | None = None,
                    band: float = CONVERGENCE_BAND,
                    window_s: float = CONVERGENCE_WINDOW_S) -> dict:
    """The ``metrics.json`` object of one run (see the module docstring for definitions).

    ``traj``: logged arrays (``t (T,)``, ``q, qhat, v, E, tau_cmd (T,n,N)``, ``q_L, v_0
    (T,N)``, ``theta (T,n,N,K)``, ``beta``/``envelope (T,)``); ``meta``: the run's
    meta.json dict; ``Ta``: end of the QPPC funnel (default ``meta["qppc"]["Ta"]``);
    ``integrals``: the engine's full-rate accumulators ``{"IAE", "ITAE", "ISV"}`` each
    (n, N), used instead of integrating the logged samples.

    Keys: scenario, status, partial, duration, t_end, dt, log_dt, arms (the number of
    follower arms n; with ``meta["log_arms"]`` the per-arm measures of the logged
    arrays cover the logged arms only, the integrals every arm), arm_specs (meta's
    arm specs), dof,
    wall_time_s, Ta, samples, samples_used, nonfinite_from_t, integrals_source,
    per_joint {IAE, ITAE, ISV: [N]}, per_arm {IAE, ITAE, ISV: [[N]] * n},
    max_abs_E_after_Ta / max_abs_tracking_error_after_Ta {per_arm, per_joint, overall},
    peak_abs_tau {per_arm, per_joint, overall, after_Ta: {...}},
    envelope_violations (int), envelope_violations_detail {per_arm, first_time,
    samples_checked}, final_observer_error {position, velocity, max_position,
    max_velocity}, theta_final ([n][N][K]), tau_sign_changes_per_s (float),
    tau_sign_changes_detail {per_arm, max_measurable_per_s}, convergence {band,
    threshold, settling_time_s, window_s, mean_abs_E_last_window}.
    """
    tr = _as_arrays(traj)
    for k in ("E", "q", "tau_cmd"):
        if k not in tr:
            raise ParameterError(f"trajectory: missing array {k!r}")
    if tr["E"].ndim != 3:
        raise ParameterError(f"trajectory: 'E' must have shape (T, n, N), got {tr['E'].shape}")
    T, n, N = tr["E"].shape
    for k in ("q", "qhat", "v", "tau_cmd"):
        if k in tr and tr[k].shape != (T, n, N):
            raise ParameterError(f"trajectory: {k!r} has shape {tr[k].shape}, expected {(T, n, N)}")
    if tr["t"].shape != (T,):
        raise ParameterError(f"trajectory: 't' has shape {tr['t'].shape}, expected ({T},)")
    if Ta is None:
        try:
            Ta = float(meta["qppc"]["Ta"])
        except (KeyError, TypeError):
            raise ParameterError("compute_metrics: Ta not given and meta has no qppc.Ta") from None
    Ta = float(Ta)
    # a run that logged only some arms (meta["log_arms"], 1-based): the integrals
    # cover every arm, the logged measures the logged ones
    n_all = int(meta.get("n", n)) if meta.get("log_arms") is not None else n

    env_full = envelope_from(tr, meta)
    beta_full = _beta(tr, meta)
    k_end = _finite_prefix(tr)
    cut = {k: v[:k_end] if (isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == T) else v
           for k, v in tr.items()}
    t = cut["t"].astype(float)
    E = cut["E"].astype(float)
    tau = cut["tau_cmd"].astype(float)
    env = env_full[:k_end]
    beta = beta_full[:k_end] if beta_full is not None else None

    # ---- integrals (Table 5)
    if integrals is not None:
        per_arm = {}
        for key in ("IAE", "ITAE", "ISV"):
            if key not in integrals:
                raise ParameterError(f"integrals: missing {key!r}")
            a = np.asarray(integrals[key], dtype=float)
            if a.shape != (n_all, N):
                raise ParameterError(f"integrals[{key!r}] has shape {a.shape}, "
                                     f"expected {(n_all, N)}")
            per_arm[key] = a
        if "ISV_feedback" in integrals:      # ∫ (τ_cmd − model feed-forward)² dt
            per_arm["ISV_feedback"] = np.asarray(integrals["ISV_feedback"], dtype=float)
        source = "engine (full rate)"
    else:
        aE = np.abs(E)
        per_arm = {"IAE": trapezoid(aE, t),
                   "ITAE": trapezoid(t[:, None, None] * aE, t),
                   "ISV": trapezoid(tau * tau, t)}
        source = "trapezoid (logged samples)"
    per_joint = {k: np.mean(v, axis=0).tolist() for k, v in per_arm.items()}

    # ---- after Ta
    after = t >= Ta
    has_after = bool(np.any(after))
    max_E = np.max(np.abs(E[after]), axis=0) if has_after else None
    if has_after and "q_L" in cut:
        track = np.abs(cut["q"][after].astype(float) - cut["q_L"][after].astype(float)[:, None, :])
        max_track = np.max(track, axis=0)
    else:
        max_track = None
    peak = np.max(np.abs(tau), axis=0) if t.size else None
    peak_after = np.max(np.abs(tau[after]), axis=0) if has_after else None
    peak_block = _stat_block(peak)
    peak_block["after_Ta"] = _stat_block(peak_after)
    # the engine's full-rate extremes (every arm, every step): they replace the logged
    # ones when only some arms were logged (meta["log_arms"]), so that the extremes of
    # metrics.json still cover the whole formation
    full = _full_rate_extremes(integrals, n_all, N)
    if full is not None and meta.get("log_arms") is not None:
        max_E, max_track = full["max_abs_E_after_Ta"], full["max_abs_tracking_error_after_Ta"]
        peak_block = _stat_block(full["peak_abs_tau"])
        peak_block["after_Ta"] = _stat_block(full["peak_abs_tau_after_Ta"])

    # ---- envelope violations (once beta < 1)
    constrained = (beta < 1.0) if beta is not None else np.isfinite(env)
    constrained &= np.isfinite(env)
    viol = (np.abs(E) >= env[:, None, None]) & constrained[:, None, None]
    per_arm_viol = np.sum(viol, axis=0).astype(int)
    any_viol = np.flatnonzero(np.any(viol.reshape(len(t), -1), axis=1))
    env_detail = {"per_arm": per_arm_viol.tolist(),
                  "first_time": float(t[any_viol[0]]) if any_viol.size else None,
                  "samples_checked": int(np.sum(constrained))}

    # ---- observer error at the end
    if t.size and all(k in cut for k in ("qhat", "q_L", "v", "v_0")):
        ep = np.abs(cut["qhat"][-1] - cut["q_L"][-1][None, :]).astype(float)
        ev = np.abs(cut["v"][-1] - cut["v_0"][-1][None, :]).astype(float)
        obs = {"position": ep.tolist(), "velocity": ev.tolist(),
               "max_position": float(np.max(ep)), "max_velocity": float(np.max(ev))}
    else:
        obs = {"position": None, "velocity": None, "max_position": None, "max_velocity": None}

    theta_final = cut["theta"][-1].astype(float).tolist() if ("theta" in cut and t.size) else None

    # ---- chatter measure
    rate = sign_change_rate(t[after], tau[after]) if has_after else None
    log_dt = meta.get("log_dt")
    if log_dt is None and t.size > 1:
        log_dt = float(np.median(np.diff(t)))
    chatter = {"per_arm": rate.tolist() if rate is not None else None,
               "max_measurable_per_s": (1.0 / log_dt) if log_dt else None}

    # ---- convergence measures
    conv = convergence_measures(cut, meta, band=band, window_s=window_s)

    duration = meta.get("duration")
    t_run = meta.get("t_end")
    if not isinstance(t_run, (int, float)):
        t_run = float(tr["t"][-1]) if T else None
    has_reversals = (integrals is not None and "tau_reversals_per_s" in integrals
                     and t_run is not None and t_run > Ta)
    out = {
        "scenario": meta.get("scenario"),
        "status": meta.get("status", "ok"),
        "partial": bool(meta.get("partial", meta.get("status", "ok") != "ok")),
        "duration": float(duration) if duration is not None else (float(t[-1]) if t.size else 0.0),
        "t_end": float(t[-1]) if t.size else None,
        "dt": meta.get("dt"),
        "log_dt": log_dt,
        "arms": n_all,
        "arm_specs": list(meta.get("arms", [])),
        "dof": int(meta.get("dof", N)),
        "wall_time_s": meta.get("wall_time_s"),
        "Ta": Ta,
        "samples": int(T),
        "samples_used": int(k_end),
        "nonfinite_from_t": (float(tr["t"][k_end]) if k_end < T else None),
        "integrals_source": source,
        "per_joint": per_joint,
        "per_arm": {k: v.tolist() for k, v in per_arm.items()},
        "max_abs_E_after_Ta": _stat_block(max_E),
        "max_abs_tracking_error_after_Ta": _stat_block(max_track),
        "peak_abs_tau": peak_block,
        # n/a (null) when no sample had beta < 1: nothing was checked
        "envelope_violations": int(np.sum(per_arm_viol)) if env_detail["samples_checked"] else None,
        "envelope_violations_detail": env_detail,
        "final_observer_error": obs,
        "theta_final": theta_final,
        "tau_sign_changes_per_s": float(np.mean(rate)) if rate is not None else None,
        "tau_sign_changes_detail": chatter,
        # full-rate chatter measure from the engine: direction reversals of τ_cmd per
        # second after Ta (a smooth torque reverses ~2x per period of its fastest
        # component, the 3 rad/s disturbance: ~1/s; step-rate chatter: ~1/(2 dt))
        # (n/a when the run ended at or before Ta: the engine then counts over no time)
        "tau_reversals_per_s": (float(np.mean(integrals["tau_reversals_per_s"]))
                                if has_reversals else None),
        "tau_reversals_per_s_max": (float(np.max(integrals["tau_reversals_per_s"]))
                                    if has_reversals else None),
        "convergence": conv,
    }
    return to_jsonable(out)


def run_metrics(res) -> dict:
    """The metrics of an engine result (:class:`~mmctl.sim.results.SimulationResult`
    with its scenario and full-rate integrals): what ``metrics.json`` holds. A run
    that logged no sample has none (``{}``)."""
    if len(res.traj.get("t", ())) == 0:
        return {}
    Ta = res.scenario.qppc.Ta if res.scenario is not None else None
    return compute_metrics(res.traj, res.meta, Ta=Ta, integrals=res.integrals or None)
