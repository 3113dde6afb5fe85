"""Cost of the identifier-actor-critic learner against CNNODP (Section 4.2, A-12).

The study claims "critic-only (CNNODP) needs about one third of the computation of
identifier-actor-critic". :func:`measure_iac_cost` times one learner step
(``control`` + ``theta_dot`` + θ ← θ + dt θ̇) of CNNODP, the actor-critic and the
identifier-actor-critic on identical recorded inputs, the way
:func:`mmctl.study.learner_cost.measure_learner_costs` times the first two (same
recording, same interleaving, same medians), and puts the operation counts of
:func:`mmctl.study.learner_cost.learner_flops` and :func:`mmctl.control.iac.iac_flops`
beside them. The IAC is fed the recorded F and ∇φ explicitly (its ``theta_dot`` needs
them; the other learners do not).
"""
from __future__ import annotations

import statistics

import numpy as np

from . import learner_cost as _lc
from .strategies import scenario_spec

__all__ = ["measure_iac_cost", "IAC_COST_KINDS"]

#: the learners timed, in the order of the interleaving
IAC_COST_KINDS = ("cnnodp", "actor_critic", "identifier_actor_critic")


def _make(kind, cp, dt, shape, basis):
    from ..control.iac import IdentifierActorCritic, IdentifierActorCriticParams
    from ..control.learners import ActorCriticParams, make_learner
    if kind == "identifier_actor_critic":
        return IdentifierActorCritic(IdentifierActorCriticParams.from_cnnodp(cp), shape, dt, basis)
    if kind == "actor_critic":
        return make_learner(kind, ActorCriticParams.from_cnnodp(cp), shape, dt, basis)
    return make_learner(kind, cp, shape, dt, basis)


def _time(data, cp, dt, basis, warmup_steps, repeats, number):
    nrec, n, N = data["sigma"].shape
    learners = {kind: _make(kind, cp, dt, (n, N), basis) for kind in IAC_COST_KINDS}
    return _lc.time_learner_steps(data, learners, dt, warmup_steps, repeats, number)


def measure_iac_cost(scenario="paper", *, record_s: float = _lc.COST_RECORD_S,
                     warmup_steps: int = _lc.COST_WARMUP_STEPS,
                     repeats: int = _lc.COST_REPEATS, number: int = _lc.COST_NUMBER,
                     scale: int = _lc.COST_SCALE) -> dict:
    """Timed and counted cost per step of CNNODP, actor-critic and IAC (see the module
    docstring). Returns per-step samples (s), medians, the ratios CNNODP/IAC (timed on
    the scenario's (n, N) and, with ``scale`` > 1, per joint on the inputs tiled
    ``scale`` times along the arm axis), and the operation counts."""
    from ..control.basis import make_basis
    from ..control.iac import IdentifierActorCriticParams, iac_flops
    from ..control.learners import CNNODPParams
    spec = scenario if isinstance(scenario, tuple) else scenario_spec(scenario)[0]
    data, scen = _lc._record_learner_inputs(spec, record_s)
    dt = scen.simulation.dt
    nrec, n, N = data["sigma"].shape
    basis = make_basis("paper")
    lp = scen.learner.params
    cp = lp if isinstance(lp, CNNODPParams) else CNNODPParams(
        lam=lp.lam, p0=lp.p0, w=lp.w, Tw=lp.Tw, L=lp.L, Q=lp.Q, R=lp.R)
    samples, finite = _time(data, cp, dt, basis, warmup_steps, repeats, number)
    med = {k: float(statistics.median(v)) for k, v in samples.items()}
    scaled = None
    if scale and scale > 1:
        tiled = {k: np.tile(v, (1, scale) + (1,) * (v.ndim - 2)) for k, v in data.items()}
        s_samples, _ = _time(tiled, cp, dt, basis, warmup_steps, max(5, repeats // 2),
                             max(5, number // 5))
        joints = n * scale * N
        s_med = {k: float(statistics.median(v)) / joints for k, v in s_samples.items()}
        scaled = {"shape": [n * scale, N], "median_s_per_joint": s_med,
                  "ratio_time_cnnodp_iac": s_med["cnnodp"] / s_med["identifier_actor_critic"]}
    M = max(1, int(round(cp.Tw / dt)))
    L = cp.L if cp.replay else 0
    Kf = len(IdentifierActorCriticParams().id_powers)
    flops = {"cnnodp": _lc.learner_flops("cnnodp", basis.K, M, L),
             "actor_critic": _lc.learner_flops("actor_critic", basis.K, M, L),
             "identifier_actor_critic": iac_flops(basis.K, Kf)}
    fi = flops["identifier_actor_critic"]["total"]
    fc = flops["cnnodp"]
    return {
        "samples_s": samples, "median_s": med,
        "ratio_time_cnnodp_iac": med["cnnodp"] / med["identifier_actor_critic"],
        "ratio_time_ac_iac": med["actor_critic"] / med["identifier_actor_critic"],
        "flops_per_joint_step": flops,
        "ratio_flops_cnnodp_iac": fc["total"] / fi,
        "ratio_flops_cnnodp_no_replay_iac": (fc["total"] - fc["terms"].get("replay", 0)) / fi,
        "ratio_flops_ac_iac": flops["actor_critic"]["total"] / fi,
        "claimed_ratio": 1.0 / 3.0,
        "shape": [n, N], "dt": dt, "K": basis.K, "Kf": Kf, "L": L, "M": M,
        "recorded_steps": int(nrec), "record_s": record_s, "warmup_steps": warmup_steps,
        "repeats": repeats, "number": number, "theta_finite": finite, "scaled": scaled,
        "what": "control + theta_dot + Euler update of theta, one call for all n x N joints",
    }
