"""The computation claim: the learner's cost per control step, timed and counted.

"Critic-only needs about half the computation of actor-critic" (Section 4.2) is
measured by :func:`measure_learner_costs`: record the learner's inputs (σ, F, ∇φ, φ)
over a short AGITSMC/CNNODP run of the scenario, feed the same recorded inputs to a
fresh :class:`~mmctl.control.learners.CNNODP` and
:class:`~mmctl.control.learners.ActorCritic` (Table-3 basis, the scenario's shape and
dt), time ``control`` + ``theta_dot`` (+ the Euler update of θ) per step with
:func:`measure_step_cost`, interleaved and repeated, and take the medians.
:func:`learner_flops` counts the floating-point work of the same step, term by term,
from the code (docs/equations.md section 6, eqs. 32-35).
"""
from __future__ import annotations

import math
import statistics
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import MmctlError, ParameterError
from .strategies import build_scenario, scenario_spec, strategy_overrides

__all__ = ["measure_learner_costs", "learner_flops", "measure_step_cost", "COST_RECORD_S",
           "COST_WARMUP_STEPS", "COST_REPEATS", "COST_NUMBER", "COST_SCALE"]


#: learner cost measurement: recorded seconds, warm-up steps, repeats, calls per
#: repeat, and the tiling factor of the scaled measurement
COST_RECORD_S = 1.0
COST_WARMUP_STEPS = 600
COST_REPEATS = 31
COST_NUMBER = 50
COST_SCALE = 64


def measure_step_cost(fn: Callable[[], Any], *, repeats: int = 21, number: int = 50) -> list[float]:
    """Time ``fn()`` (one learner update): ``repeats`` samples, each the mean wall time of
    ``number`` consecutive calls (``time.perf_counter``). Returns seconds per call."""
    if repeats < 1 or number < 1:
        raise ParameterError(f"measure_step_cost: repeats and number must be >= 1, got {repeats}, {number}")
    fn()  # warm-up (caches, lazy compilation)
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        out.append((time.perf_counter() - t0) / number)
    return out


def learner_flops(kind: str, K: int = 7, M: int = 50, L: int = 10) -> dict:
    """Floating-point operations per joint and control step of the learner as
    implemented (counted by hand from ``mmctl.control.kernels.learner_law`` and
    ``mmctl.control.irl_kernels``: ``irl_record``, ``learner_update``; plus the Euler
    update of θ). Every written +, −, ×, ÷, unary minus and ``exp`` counts 1; copies
    and comparisons count 0; the window weights e^{−w(t−t1)} (cap = M+1 scalars shared
    by all joints, identical for both learners) are not counted.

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
    scen = build_scenario(spec, strategy_overrides("agitsmc"))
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
    ``number`` steps are taken with :func:`measure_step_cost`,
    alternating between the learners so that a change of machine load hits both.
    Returns the per-step samples (s), their medians, the ratio, and the
    :func:`learner_flops` counts. With ``scale`` > 1 the same is timed once more on the
    inputs tiled ``scale`` times along the arm axis (``scaled``: seconds per joint),
    where the per-call overhead of the Python API no longer hides the arithmetic."""
    from ..control.basis import make_basis
    from ..control.learners import ActorCriticParams, CNNODPParams
    spec = scenario if isinstance(scenario, tuple) else scenario_spec(scenario)[0]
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


def time_learner_steps(data, learners: dict, dt, warmup_steps, repeats, number):
    """Per-step timings (``control`` + ``theta_dot`` + θ ← θ + dt θ̇) of the given fresh
    learners fed the same recorded ``data``, interleaved; ``(samples, finite)``. A
    learner whose ``theta_dot`` takes the input gain and ∇φ (the identifier-actor-
    critic) is given them."""
    import inspect
    nrec = data["sigma"].shape[0]
    steppers = {}
    for kind, lrn in learners.items():
        st = {"k": 0, "theta": lrn.initial_theta()}
        wants_gain = "grad_phi" in inspect.signature(lrn.theta_dot).parameters

        def step(lrn=lrn, st=st, wants_gain=wants_gain):
            k = st["k"]
            i = k % nrec
            th = st["theta"]
            s, F, g = data["sigma"][i], data["F"][i], data["grad_phi"][i]
            tau = lrn.control(s, F, g, th)
            if wants_gain:
                thd = lrn.theta_dot(k * dt, s, tau, data["phi"][i], th, F=F, grad_phi=g)
            else:
                thd = lrn.theta_dot(k * dt, s, tau, data["phi"][i], th)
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
                samples[kind] += measure_step_cost(step, repeats=1, number=number)
    finite = {k: bool(np.isfinite(st["theta"]).all()) for k, (_, st) in steppers.items()}
    return samples, finite


def _time_learners(data, cp, ap, dt, basis, warmup_steps, repeats, number):
    """Per-step timings of fresh CNNODP and actor-critic learners fed ``data``."""
    from ..control.learners import make_learner
    nrec, n, N = data["sigma"].shape
    learners = {"cnnodp": make_learner("cnnodp", cp, (n, N), dt, basis),
                "actor_critic": make_learner("actor_critic", ap, (n, N), dt, basis)}
    samples, finite = time_learner_steps(data, learners, dt, warmup_steps, repeats, number)
    return samples, finite, int(getattr(learners["cnnodp"], "replay_count", 0))
