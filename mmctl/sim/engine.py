"""Fixed-step closed-loop simulation of a leader-follower formation: one loop.

The engine owns time. Per step ``k`` (t = k dt) it

1. asks the dynamics model (Pinocchio) for q̈_free = ABA(q, q̇, Γ(t) − G) and M⁻¹(q)
   (one call pair on the combined :class:`~mmctl.models.Formation`);
2. (feed-forward of the physical-gravity / nonlinear kinds only) asks Pinocchio for
   G(q) or C(q, q̇) q̇ + G(q);
3. makes one call of the fused numba step :func:`mmctl.sim.kernels.formation_step`:
   leader, distributed observer (eqs. 6-8), the diagonal Ht of M⁻¹ (eq. 3), the
   controller (QPPC, sliding surface, critic basis, learner, fault compensation:
   :func:`mmctl.control.step_kernels.controller_calc`), feed-forward, actuator faults
   (eq. 4), logging, the full-rate IAE / ITAE / ISV, and the integration of every
   state: semi-implicit Euler (the controller is sampled and held over the step, as a
   digital controller would be; q̈ = q̈_free + M⁻¹ τ_applied since ABA is affine in τ);
4. with ``integrator = "rk4"``, integrates the plant itself with four ABA calls under
   the held torque (the controller's states stay explicit Euler); with ``[plant]``
   active (:mod:`mmctl.sim.plant`) the plant is a perturbed copy of the controller's
   model, integrated here (one more ABA per step, semi-implicit Euler) while the
   step's Ht and feed-forward come from the nominal model.

Issue 14's readings live in the fused step too (each off in ``paper.toml``): the
computed-torque inner loop (``[feedforward] kind = "inverse_dynamics"``: the controller
sees Ht = 1 and τ = M(q) u + C q̇ + G, M u from the step's M⁻¹), the actuator effort
limits with anti-windup (``[actuators]``, :mod:`mmctl.control.actuators`) and the
QPPC edge law (``[qppc] edge``).

Issue 20 (``[network]``, ``[sensors]``, off unless the sections are present;
``docs/networks.md``): :func:`mmctl.sim.network.attach` gives the plan per-edge ring
buffers and the sensors' state; the fused step then moves the observers' messages
(delay, jitter, period, loss) and hands the controller the measured q, q̇ while the
plant and the metrics keep the true ones; ``metrics["network"]`` counts the messages.
With ``[sensors]`` the controller's model is evaluated at the measured state too: per
step the measurement (:func:`~mmctl.sim.network_kernels.sensors_measure`), M⁻¹(q_m)
alone (``minv_flat``, eq. 3's Ht) and the feed-forward at (q_m, q̇_m), the fused step
without the plant, then the plant's ABA at the true state and full torque
(``aba_flat``) and :func:`~mmctl.sim.kernels.plant_step_measured` (its Euler update and
the next step's measurement): still two Pinocchio calls a step.

Every component hands the step its parameters and state as kernel data
(:mod:`mmctl._kdata`, :mod:`mmctl.sim.plan`); the component classes' ``compute`` /
``derivatives`` / ``apply`` methods call the same numba kernels, and the tests use them
as the oracle of this loop (``tests/reference_loop.py``).

A state that goes non-finite, or an error that leaves the QPPC domain, stops the run
with a :class:`~mmctl.errors.SimulationError` naming the time, arm, joint and
quantity; :func:`simulate` then returns what it had as a partial result.
"""
from __future__ import annotations

import math
import sys
import time as _time

import numpy as np

from .._jit import entry_point
from ..errors import DomainError, MmctlError, ParameterError, SimulationError
from ..models import Formation
from ..control import step_kernels as cs
from . import kernels as sk
from . import network_kernels as nk
from .metrics import run_metrics
from .network import attach as attach_imperfections
from .network import network_counts
from .jit_step import compiled_packed_step
from .plan import LOG_KEYS_NN, Plan
from .plant import friction_torque
from .progress import Progress
from .results import SimulationResult
from .scenario import Scenario
from .stops import check_finite as _check_finite  # noqa: F401 (tests' oracle loop)
from .stops import check_finite, domain_to_simulation_error, raise_step_error  # noqa: F401
from .system import (BATCHED_FROM_ARMS, System, _pose_list, default_base_poses,  # noqa: F401
                     stacked_aba_minv, stacked_minv)

__all__ = ["System", "simulate", "StepView", "SimulationResult", "LOG_KEYS_NN", "run_meta",
           "default_base_poses", "default_log_arms", "LOG_ALL_ARMS_UP_TO"]

#: formations up to this many arms log every arm by default; larger ones log
#: :func:`default_log_arms` (every arm's metrics are accumulated at the full rate)
LOG_ALL_ARMS_UP_TO = 64
#: the number of arms logged by default beyond LOG_ALL_ARMS_UP_TO
LOG_SUBSET_SIZE = 16


def default_log_arms(n: int) -> np.ndarray:
    """0-based arms logged by default: all up to :data:`LOG_ALL_ARMS_UP_TO` arms, else
    :data:`LOG_SUBSET_SIZE` arms evenly spread from the first to the last."""
    if n <= LOG_ALL_ARMS_UP_TO:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, LOG_SUBSET_SIZE)).astype(np.int64))


def _log_arms(s: Scenario, n: int) -> np.ndarray:
    sel = getattr(s.simulation, "log_arms", None)
    if sel is None or sel == "default":
        return default_log_arms(n)
    if sel == "all":
        return np.arange(n)
    return np.asarray(sorted({int(a) - 1 for a in sel}), dtype=np.int64)




class StepView:
    """Read-only access to the signals of the step just taken, for a ``monitor``
    (:func:`simulate`): named by the paper's symbols, each an (n, N) copy."""

    def __init__(self, plan: Plan):
        self._plan = plan

    def _row(self, block, row) -> np.ndarray:
        return self._plan.nn(block[row]).copy()

    @property
    def sigma(self) -> np.ndarray:
        return self._row(self._plan.W, cs.CW_SIGMA)

    @property
    def F(self) -> np.ndarray:
        """Input gain of σ̇ = F τ + f (eq. 21)."""
        return self._row(self._plan.W, cs.CW_F)

    @property
    def dsigma_dqdot(self) -> np.ndarray:
        return self._row(self._plan.W, cs.CW_DSDQ)

    @property
    def tau_h(self) -> np.ndarray:
        return self._row(self._plan.W, cs.CW_TAUH)

    @property
    def E(self) -> np.ndarray:
        return self._row(self._plan.W, cs.CW_E)

    @property
    def disturbance_estimate(self) -> np.ndarray:
        """â of the disturbance observer (R-11), rad/s²; zeros when it is off."""
        return self._row(self._plan.S, sk.S_AHAT)

    def _th(self, which) -> np.ndarray:
        p = self._plan
        K = int(p.sysm.controller.basis.K)
        return p.TH[which, :, :K].reshape(p.n, p.N, K).copy()

    @property
    def phi(self) -> np.ndarray:
        """The critic basis φ (n, N, K) the learner saw this step (zeros without one)."""
        return self._th(cs.TH_PHI)

    @property
    def grad_phi(self) -> np.ndarray:
        return self._th(cs.TH_GRAD)

    @property
    def theta(self) -> np.ndarray:
        return self._plan.theta().copy()

    def learner_inputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(σ, the learner's input gain, ∇φ, φ) as the controller hands them to the
        learner: the gain is F (torque effort) or ∂σ/∂q̇ (acceleration effort)."""
        gain = self.F if self._plan.sysm.controller.effort == "torque" else self.dsigma_dqdot
        return self.sigma, gain, self.grad_phi, self.phi


def simulate(scenario: Scenario, *, duration: float | None = None, progress: bool | None = None,
             system: System | None = None, monitor=None, plant=None) -> SimulationResult:
    """Run a scenario; never raises on a blow-up (the result says ``status``).

    ``duration`` overrides the scenario's horizon (s); ``progress`` shows a progress
    bar (None: on a terminal only; unless False, a cold numba cache is announced by one
    "compiling kernels" line on stderr); ``system`` reuses a built :class:`System`;
    ``monitor(k, t, view)``, if given, is called after every step with a
    :class:`StepView` of that step's signals (it slows the loop down: for studies and
    notebooks, not for long runs). ``plant``: an outside :class:`mmctl.plants.Plant`
    to integrate instead of the engine's own (default: the scenario's ``[plant] engine``,
    ``"pinocchio"``: the engine's own). On an outside plant the step is the same
    controller step, then the plant's step under the commanded torque."""
    sysm = system or System(scenario)
    s = scenario
    dt = s.simulation.dt
    T = s.simulation.duration if duration is None else duration
    if isinstance(T, bool) or not isinstance(T, (int, float)) or not math.isfinite(T) or T < dt:
        raise ParameterError(f"duration must be a finite number of seconds >= the step dt = "
                             f"{dt:g} s, got {duration!r}")
    T = float(T)
    steps = int(round(T / dt))
    plan = Plan(sysm, steps, _log_arms(s, sysm.n))
    attach_imperfections(plan)                  # [network], [sensors] (issue 20)
    dyn = sysm.dynamics
    n, N = plan.n, plan.N
    rk4 = s.simulation.integrator == "rk4"
    # the plant integrated here (not in the fused step): RK4, or the [plant] model
    py_plant = _rk4_plant if rk4 else (_euler_plant if sysm.plant is not dyn else None)
    X, S = plan.X, plan.S
    qf, dqf, tauf = X[sk.X_Q], X[sk.X_DQ], S[sk.S_TAUF]
    ext, hold = _outside_plant(plant, plan), None
    if ext is not None:                 # the controller step, then the outside plant's
        plan.IP[sk.H_PLANT_EULER] = 0
        py_plant, hold = _outside_step(ext, plan)
    ffrow = S[sk.S_FF]
    ff, ff_dyn = sysm.feedforward, plan.ff_dynamic
    aba_minv = stacked_aba_minv(dyn)
    jit_s = 0.0
    SENF, SENI, SENX = plan.SENF, plan.SENI, plan.SENX
    # [sensors] (issue 20): the controller's model at the measured q_m, q̇_m (M⁻¹ and the
    # feed-forward), the plant's ABA at the true state after the controller step
    sensed = SENI[nk.SI_ACTIVE] != 0
    if sensed:
        minv_c = stacked_minv(dyn)
        qm, dqm = SENX[nk.SX_QM], SENX[nk.SX_DQM]
        ddq0 = np.zeros(plan.m)                 # unread: the fused step skips the plant
        measure, secs = entry_point(nk.sensors_measure, (0, dt, SENF, SENI, SENX, qf, dqf))
        jit_s += secs
        measure(0, dt, SENF, SENI, SENX, qf, dqf)
        plant_measures = py_plant is None       # the fused Euler plant, measured next
        if plant_measures:
            plan.IP[sk.H_PLANT_EULER] = 0
            pstep, plant_aba, tot, secs = _measured_plant(plan)
            jit_s += secs
    else:
        plant_measures = False
    IP = plan.IP
    # the fused step with its 19 fixed arrays in one table argument (mmctl.sim.packed),
    # built after everything above that could rebind a plan array; ``_keep`` holds them
    step, tbl, _keep, secs = compiled_packed_step(plan, announce=progress is not False)
    jit_s += secs
    log_every = plan.log_every
    view = StepView(plan) if monitor is not None else None
    bar = Progress(steps, enabled=progress, label=s.name)       # the clock starts after the JIT
    upd = bar.update if getattr(bar, "enabled", True) else None
    status, err = "ok", None
    k = 0
    t0 = _time.perf_counter()
    c0 = _time.thread_time()
    fast = (hold is None and not sensed and not ff_dyn and monitor is None
            and py_plant is None)
    try:
        if fast:        # the common case: the pair of Pinocchio calls, the fused step
            k = _plain_loop(step, tbl, aba_minv, qf, dqf, tauf, steps, upd, log_every, plan)
        for k in ([] if fast else range(steps + 1)):
            if hold is not None:
                hold[:] = tauf                                  # Γ(t) − G of this step
            if sensed:                                          # the measured state
                if k and not plant_measures:
                    measure(k, dt, SENF, SENI, SENX, qf, dqf)
                Minv = minv_c(qm)
                if ff_dyn:
                    ffrow[:] = ff.torque(dyn, qm.reshape(n, N), dqm.reshape(n, N)).reshape(-1)
            else:
                ddq0, Minv = aba_minv(qf, dqf, tauf)
                if ff_dyn:
                    ffrow[:] = ff.torque(dyn, qf.reshape(n, N), dqf.reshape(n, N)).reshape(-1)
            code = step(k, tbl, ddq0, Minv)
            if code:
                raise_step_error(plan, code, k)
            if monitor is not None:
                monitor(k, k * dt, view)
            if py_plant is not None and k < steps:
                py_plant(plan, k * dt, dt)
            elif plant_measures and k < steps:              # [sensors]: ABA at the true q
                code = pstep(k, dt, plant_aba(qf, dqf, tot), qf, dqf, SENF, SENI, SENX)
                if code:
                    raise_step_error(plan, code, k)
            if upd is not None and k % log_every == 0:
                upd(k)
    except SimulationError as exc:
        status, err = str(exc), exc
        k = getattr(exc, "step", k)
    except MmctlError as exc:
        k = getattr(exc, "step", k)
        status = f"t = {k * dt:.4f} s: {exc}"
        err = SimulationError(status, time=k * dt)
    finally:
        bar.close()
    wall = _time.perf_counter() - t0
    cpu = _time.thread_time() - c0
    sysm.controller.learner.sync_from_kernel()
    li = int(IP[sk.H_LI])
    t_end = (k * dt) if status != "ok" else steps * dt
    meta = run_meta(sysm, duration=T, status=status, t_end=t_end, wall=wall)
    meta["jit_load_s"] = jit_s
    if ext is not None:
        meta["plant"]["engine"] = _PLANT_NAMES.get(type(ext).__name__, type(ext).__name__)
        meta["plant"]["dynamics"] = getattr(ext, "dynamics", "rigid")
    meta["cpu_time_s"] = cpu
    for key in ("network", "sensors"):                         # issue 20, when present
        cfg = getattr(s, key)
        if cfg is not None:
            meta[key] = dataclass_dict(cfg)
            if key == "network":
                meta[key]["edge"] = [dataclass_dict(e) for e in cfg.edge]
    meta["effort_limit"] = sysm.actuators.limit.tolist()      # (n, N), N*m
    if sysm.actuators.saturate:                                # seconds at the bound
        meta["saturated_s"] = plan.nn(S[sk.S_TSAT]).tolist()
    if plan.log_arms.size != n:
        meta["log_arms"] = [int(a) + 1 for a in plan.log_arms]
    v = plan.nn
    integrals = {"IAE": v(S[sk.S_IAE]).copy(), "ITAE": v(S[sk.S_ITAE]).copy(),
                 "ISV": v(S[sk.S_ISV]).copy(), "ISV_feedback": v(S[sk.S_ISVFB]).copy(),
                 "tau_reversals_per_s": v(S[sk.S_REV]) / max(t_end - s.qppc.Ta, dt),
                 "max_abs_E_after_Ta": v(S[sk.S_MAXE]).copy(),
                 "max_abs_tracking_error_after_Ta": v(S[sk.S_MAXTRK]).copy(),
                 "peak_abs_tau": v(S[sk.S_PEAK]).copy(),
                 "peak_abs_tau_after_Ta": v(S[sk.S_PEAKTA]).copy()}

    res = SimulationResult(scenario=s, traj=plan.traj(li), integrals=integrals, meta=meta,
                           status=status, wall_time_s=wall, error=err)
    res.metrics = run_metrics(res)              # the dict metrics.json holds
    if s.network is not None and res.metrics:  # the messages of the graph (issue 20)
        res.metrics["network"] = network_counts(plan.NETI)
    return res


_PLANT_NAMES = {"PinocchioPlant": "pinocchio", "MujocoPlant": "mujoco", "DrakePlant": "drake"}


def _plain_loop(step, tbl, aba_minv, qf, dqf, tauf, steps, upd, log_every, plan) -> int:
    """The engine loop without outside plant, sensors, state-dependent feed-forward or
    monitor (the loop below with its tests hoisted: the same calls in the same order).
    Returns the last step; an error raised in step k carries ``step = k``."""
    k = 0
    try:
        for k in range(steps + 1):
            ddq0, Minv = aba_minv(qf, dqf, tauf)
            code = step(k, tbl, ddq0, Minv)
            if code:
                raise_step_error(plan, code, k)
            if upd is not None and k % log_every == 0:
                upd(k)
    except MmctlError as exc:
        exc.step = k
        raise
    return k


def _outside_plant(plant, plan: Plan):
    """The outside plant of this run (the argument, or the scenario's ``[plant] engine``
    built by :func:`mmctl.sim.plants_factory.make_plant`), checked against the
    controller (arms, joints by name, dt) and reset to the initial state; or None."""
    sysm = plan.sysm
    s = sysm.scenario
    if plant is None and not s.plant.external:
        return None
    if plant is None:
        from .plants_factory import make_plant
        plant = make_plant(s, s.plant.engine, system=sysm, dynamics=s.plant.dynamics)
    name = type(plant).__name__
    if (plant.n, plant.N) != (plan.n, plan.N):
        raise ParameterError(f"{name}: {plant.n} arms x {plant.N} joints, the controller has "
                             f"{plan.n} x {plan.N}")
    if abs(plant.dt - plan.dt) > 1e-12 * plan.dt:
        raise ParameterError(f"{name}: dt = {plant.dt:g} s, the controller's period is "
                             f"{plan.dt:g} s")
    plant.check_joint_names([list(a.joint_names) for a in sysm.dynamics.arms])
    plant.reset(plan.nn(plan.X[sk.X_Q]).copy(), plan.nn(plan.X[sk.X_DQ]).copy())
    return plant


def _outside_step(plant, plan: Plan):
    """(the engine's plant hook for an outside plant, the buffer the loop fills with
    Γ(t) − G before each step). On the fast path the plant integrates τ_applied (the
    step's fault kernels) + Γ(t) − G held over the step; otherwise its own
    ``step(τ_cmd)`` applies the faults and Γ."""
    X, S = plan.X, plan.S
    qf, dqf = X[sk.X_Q], X[sk.X_DQ]
    tau_a, tau_c = S[sk.S_TAUA], S[sk.S_TAUC]
    hold = np.empty(plan.m)
    assert sk.X_DQ == sk.X_Q + 1
    qdq = X[sk.X_Q:sk.X_DQ + 1].reshape(-1)          # q and q̇: one contiguous view
    n, N = plan.n, plan.N

    if plant.supports_total:
        step_total = plant.total_stepper(tau_a, hold, qf, dqf)   # τ_applied + Γ − G

        def advance(plan_, t, dt):
            step_total()
            if not math.isfinite(qdq @ qdq):                    # one dot product a step
                check_finite(t + dt, q=plan.nn(qf), dq=plan.nn(dqf))
    else:
        def advance(plan_, t, dt):
            q, dq = plant.step(tau_c.reshape(n, N))
            check_finite(t + dt, q=q, dq=dq)
            qf[:] = q.reshape(-1)
            dqf[:] = dq.reshape(-1)
    return advance, hold


def _measured_plant(plan: Plan):
    """The plant of the fused semi-implicit Euler under ``[sensors]``, run by the loop
    after the fused step: the plant's ABA at the true state and the step's total torque
    τ_applied + Γ − G (left by the fused step in ``SENX[SX_TAU]``), then
    :func:`~mmctl.sim.kernels.plant_step_measured` (the Euler update and the next step's
    measurement). One ABA a step: the controller's M⁻¹ at the measured q is the step's
    other Pinocchio call. Returns (the kernel's entry point, the ABA, the torque row,
    the seconds the kernel took to compile or load)."""
    X, SENX = plan.X, plan.SENX
    step, secs = entry_point(sk.plant_step_measured,
                             (0, plan.dt, np.zeros(plan.m), X[sk.X_Q], X[sk.X_DQ],
                              plan.SENF, plan.SENI, SENX))
    return step, plan.sysm.plant.aba_flat, SENX[nk.SX_TAU], secs


def _euler_plant(plan: Plan, t: float, dt: float) -> None:
    """Semi-implicit Euler of the [plant] model over [t, t + dt] under the held
    τ_applied, the disturbance and the plant's friction (one ABA call), in place on
    the plan's q, q̇; raises SimulationError if they go non-finite."""
    sysm = plan.sysm
    tau_app = plan.nn(plan.S[sk.S_TAUA])
    q = plan.nn(plan.X[sk.X_Q])
    dq = plan.nn(plan.X[sk.X_DQ])
    tau = tau_app + sysm.disturbance(t) + friction_torque(sysm.plant_config, dq)
    dqn = dq + dt * sysm.plant.forward_dynamics(q, dq, tau)
    qn = q + dt * dqn
    check_finite(t + dt, q=qn, dq=dqn)
    plan.X[sk.X_Q] = qn.reshape(-1)
    plan.X[sk.X_DQ] = dqn.reshape(-1)


def _rk4_plant(plan: Plan, t: float, dt: float) -> None:
    """RK4 of the plant over [t, t + dt] under the held τ_applied (four ABA calls), in
    place on the plan's q, q̇; raises SimulationError if they go non-finite."""
    sysm = plan.sysm
    dyn = sysm.plant
    cfg = sysm.plant_config
    tau_app = plan.nn(plan.S[sk.S_TAUA]).copy()
    q = plan.nn(plan.X[sk.X_Q]).copy()
    dq = plan.nn(plan.X[sk.X_DQ]).copy()

    def f(tt, qq, vv):
        return vv, dyn.forward_dynamics(qq, vv, tau_app + sysm.disturbance(tt)
                                        + friction_torque(cfg, vv))
    k1q, k1v = f(t, q, dq)
    k2q, k2v = f(t + dt / 2, q + dt / 2 * k1q, dq + dt / 2 * k1v)
    k3q, k3v = f(t + dt / 2, q + dt / 2 * k2q, dq + dt / 2 * k2v)
    k4q, k4v = f(t + dt, q + dt * k3q, dq + dt * k3v)
    qn = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
    dqn = dq + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    check_finite(t + dt, q=qn, dq=dqn)
    plan.X[sk.X_Q] = qn.reshape(-1)
    plan.X[sk.X_DQ] = dqn.reshape(-1)


def run_meta(sysm: System, *, duration: float, status: str, t_end: float, wall: float) -> dict:
    s = sysm.scenario
    g = sysm.graph
    return {
        "scenario": s.name, "source": s.source, "extends": list(s.extends),
        "status": status, "partial": status != "ok",
        "t_end": t_end, "arms": list(s.formation.arms),
        "arm_names": [a.name for a in sysm.dynamics.arms],
        "base_poses": [_pose_list(p) for p in sysm.dynamics.base_poses],
        "dynamics": type(sysm.dynamics).__name__,
        "gravity": s.formation.gravity, "dof": sysm.N, "n": sysm.n,
        "locked_joints": list(s.formation.locked_joints),
        "dt": s.simulation.dt, "log_dt": s.simulation.log_every * s.simulation.dt,
        "duration": duration, "integrator": s.simulation.integrator,
        "qppc": {"beta0": s.qppc.beta0, "beta_inf": s.qppc.beta_inf, "Ta": s.qppc.Ta},
        "graph": {"adjacency": g.adjacency.astype(int).tolist(),
                  "pinned": [int(b) for b in np.asarray(g.pinned).astype(int)]},
        "surface": s.surface.kind, "learner": s.learner.kind,
        "feedforward": s.feedforward.kind,
        "actuators": dataclass_dict(s.actuators), "plant": dataclass_dict(s.plant),
        "disturbance_observer": dataclass_dict(s.disturbance_observer),
        "qppc_edge": s.qppc.edge,
        "compensation": bool(s.compensation.enabled),
        "faults": [dataclass_dict(f) for f in s.faults],
        "disturbance": dataclass_dict(s.disturbance),
        "wall_time_s": wall, "engine": "fused", "python": sys.version.split()[0],
        # the scenario as run: its extends chain and any --set merged in, validated
        "resolved_scenario": s.raw,
    }


def dataclass_dict(obj) -> dict:
    import dataclasses
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out
