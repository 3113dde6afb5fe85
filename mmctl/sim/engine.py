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
import pinocchio as pin

from ..control.actuators import Actuators
from ..control.basis import make_basis
from ..control.compensation import FaultCompensator
from ..control.controller import FormationController
from ..control.disturbance_observer import DisturbanceObserver
from ..control.faults import ActuatorFault
from ..control.feedforward import FeedForward
from ..control.learners import make_learner
from ..control.qppc import QPPC
from ..control.surfaces import make_surface
from ..errors import DomainError, MmctlError, ParameterError, SimulationError
from ..models import Formation, load_arm
from ..models.batch import ArmBatch
from ..multiagent.leader import SinusoidLeader
from ..multiagent.observer import DistributedObserver
from ..control import step_kernels as cs
from . import kernels as sk
from .disturbance import Disturbance
from .metrics import run_metrics
from .jit_step import compiled_step
from .plan import LOG_KEYS_NN, Plan
from .plant import friction_torque, perturbed_arms
from .progress import Progress
from .results import SimulationResult
from .scenario import Scenario, as_array, joint_vector

__all__ = ["System", "simulate", "StepView", "SimulationResult", "LOG_KEYS_NN", "run_meta",
           "default_base_poses", "default_log_arms", "LOG_ALL_ARMS_UP_TO"]

#: formations up to this many arms log every arm by default; larger ones log
#: :func:`default_log_arms` (every arm's metrics are accumulated at the full rate)
LOG_ALL_ARMS_UP_TO = 64
#: the number of arms logged by default beyond LOG_ALL_ARMS_UP_TO
LOG_SUBSET_SIZE = 16
#: ``[simulation] dynamics = "auto"`` uses the batched per-arm backend (ArmBatch) from
#: this many arms on (its per-step cost is linear in arms; the combined model's grows
#: with its dense M⁻¹: the crossover measured in benchmarks/README.md)
BATCHED_FROM_ARMS = 100


class System:
    """Everything a scenario builds: the dynamics model, graph, observer, leader,
    controller, faults, disturbance and feed-forward. Exposed so notebooks can poke at
    the pieces; every piece is a component with ``kernel_data``."""

    def __init__(self, scenario: Scenario):
        s = scenario
        self.scenario = s
        loaded: dict[str, object] = {}          # one model per distinct arm (build linear in arms)
        for spec in s.formation.arms:
            if spec not in loaded:
                loaded[spec] = (load_arm(spec, locked_joints=s.formation.locked_joints)
                                if s.formation.locked_joints else load_arm(spec))
        arms = [loaded[spec] for spec in s.formation.arms]
        if s.formation.base_poses is not None:
            poses = [_se3(p) for p in s.formation.base_poses]
        else:
            poses = default_base_poses(arms, s.formation.spacing)
        kw = {}
        if s.formation.paper_gravity is not None:
            kw["paper_gravity"] = s.formation.paper_gravity
        backend = s.simulation.dynamics
        if backend == "auto":
            backend = "batched" if len(arms) >= BATCHED_FROM_ARMS else "combined"

        def build(arm_list):
            if backend == "combined":
                return Formation(arm_list, poses, gravity=s.formation.gravity, **kw)
            return ArmBatch(arm_list, poses, gravity=s.formation.gravity,
                            threads=s.simulation.threads, **kw)
        #: the controller's (nominal) dynamics model; ``formation``: the combined
        #: Pinocchio model (also what the 3-D views draw), None when the batched
        #: backend runs the dynamics
        self.dynamics = build(arms)
        self.formation = self.dynamics if backend == "combined" else None
        #: the plant integrated by the engine: the nominal model, or the perturbed
        #: copy of [plant] (mmctl.sim.plant)
        self.plant_config = s.plant
        self.plant = build(perturbed_arms(arms, s.plant)) if s.plant.active else self.dynamics
        self.n, self.N = self.dynamics.n, self.dynamics.dof
        n, N = self.n, self.N
        self.graph = s.comm_graph()
        self.observer = DistributedObserver(s.observer, self.graph)
        arm0 = arms[0]
        self.leader = SinusoidLeader(as_array(s.leader.amplitude, N, "[leader] amplitude"),
                                     s.leader.omega,
                                     joint_vector(s.leader.offset, N, "[leader] offset", arm0))
        self.qppc = QPPC(s.qppc)
        surface = make_surface(s.surface.kind, s.surface.params)
        basis = make_basis(s.learner.options.get("basis", "paper"),
                           **dict(s.learner.options.get("basis_options", {})))
        learner = make_learner(s.learner.kind, s.learner.params, (n, N), s.simulation.dt, basis)
        compensator = FaultCompensator(s.compensation)
        self.controller = FormationController(self.qppc, surface, basis, learner, compensator,
                                              effort=s.learner.options.get("effort", "torque"))
        self.faults = [ActuatorFault(f, (n, N)) for f in s.faults]
        self.disturbance = Disturbance.from_config(
            s.disturbance, n, N, lambda v, what: as_array(v, N, what))
        effort_limit = np.stack([a.effort_limit for a in arms])
        if s.disturbance.scale == "effort_limit":       # fractions of each joint's limit
            d = self.disturbance
            self.disturbance = Disturbance(d.amplitude * effort_limit, d.omega,
                                           d.bias * effort_limit, d.onset, d.phase)
        self.feedforward = FeedForward(s.feedforward.kind, s.feedforward.scale)
        self.actuators = Actuators(s.actuators, effort_limit)
        self.dob = DisturbanceObserver(s.disturbance_observer)

    def apply_faults(self, tau_cmd: np.ndarray, t: float) -> np.ndarray:
        """The torque reaching the joints (eq. 4, every fault in turn)."""
        tau = tau_cmd
        for f in self.faults:
            tau = f.apply(tau, t)
        return tau

    def initial_state(self) -> dict:
        """The states at t = 0 (the scenario's [initial] per joint; controller states
        from its components), each (n, N) (theta (n, N, n_weights))."""
        s, n, N = self.scenario, self.n, self.N
        ones = np.ones((n, 1))
        arm0 = self.dynamics.arms[0]
        qL0 = self.leader(0.0).q
        st = {k: ones * joint_vector(getattr(s.initial, k), N, f"[initial] {k}", arm0, qL0)
              for k in ("q", "dq", "qhat", "v", "h")}
        st["q"] = st["q"] + as_array(s.initial.q_error, N, "[initial] q_error")
        ctrl = self.controller
        st["surface"] = np.zeros((n, N))
        st["theta"] = ctrl.learner.initial_theta()
        st["gamma1"], st["gamma2"] = ctrl.compensator.initial_state((n, N))
        return st


def default_base_poses(arms, spacing: float | None = None) -> list:
    """Bases in a row along world x, spaced by the largest reach (link-length sum)."""
    if spacing is None:
        reach = max(_reach(a) for a in arms)
        spacing = 1.25 * reach if reach > 0 else 1.0
    return [pin.SE3(np.eye(3), np.array([k * spacing, 0.0, 0.0])) for k in range(len(arms))]


def _reach(arm) -> float:
    m = arm.model
    return float(sum(np.linalg.norm(m.jointPlacements[j].translation) for j in range(1, m.njoints))) \
        + 1.0


def _se3(p) -> pin.SE3:
    x, y, z, r, pi_, yw = (float(v) for v in p)
    return pin.SE3(pin.rpy.rpyToMatrix(r, pi_, yw), np.array([x, y, z]))


def _pose_list(se3) -> list[float]:
    rpy = pin.rpy.matrixToRpy(se3.rotation)
    return [float(v) for v in se3.translation] + [float(v) for v in rpy]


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


def domain_to_simulation_error(exc: DomainError, t: float) -> SimulationError:
    """The SimulationError that stops a run on a DomainError at time t."""
    arm = exc.arm if exc.arm is not None else -1
    jnt = exc.joint if exc.joint is not None else -1
    return SimulationError(f"t = {t:.4f} s: arm {arm + 1}, joint {jnt + 1}: {exc}",
                           time=t, arm=exc.arm, joint=exc.joint, quantity=exc.quantity or "E",
                           value=exc.value)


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
             system: System | None = None, monitor=None) -> SimulationResult:
    """Run a scenario; never raises on a blow-up (the result says ``status``).

    ``duration`` overrides the scenario's horizon (s); ``progress`` shows a progress
    bar (None: on a terminal only; unless False, a cold numba cache is announced by one
    "compiling kernels" line on stderr); ``system`` reuses a built :class:`System`;
    ``monitor(k, t, view)``, if given, is called after every step with a
    :class:`StepView` of that step's signals (it slows the loop down: for studies and
    notebooks, not for long runs)."""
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
    step, jit_s = compiled_step(plan, announce=progress is not False)
    dyn = sysm.dynamics
    n, N = plan.n, plan.N
    rk4 = s.simulation.integrator == "rk4"
    # the plant integrated here (not in the fused step): RK4, or the [plant] model
    py_plant = _rk4_plant if rk4 else (_euler_plant if sysm.plant is not dyn else None)
    X, S = plan.X, plan.S
    qf, dqf, tauf = X[sk.X_Q], X[sk.X_DQ], S[sk.S_TAUF]
    ffrow = S[sk.S_FF]
    ff, ff_dyn = sysm.feedforward, plan.ff_dynamic
    aba_minv = _stacked(dyn)
    P, IP, XD, W, TH = plan.P, plan.IP, plan.XD, plan.W, plan.TH
    ring, wd, ist, fst, LOG = plan.ring, plan.wd, plan.ist, plan.fst, plan.LOG
    log_every = plan.log_every
    view = StepView(plan) if monitor is not None else None
    bar = Progress(steps, enabled=progress, label=s.name)       # the clock starts after the JIT
    upd = bar.update if getattr(bar, "enabled", True) else None
    status, err = "ok", None
    k = 0
    t0 = _time.perf_counter()
    c0 = _time.thread_time()
    try:
        for k in range(steps + 1):
            ddq0, Minv = aba_minv(qf, dqf, tauf)
            if ff_dyn:
                ffrow[:] = ff.torque(dyn, qf.reshape(n, N), dqf.reshape(n, N)).reshape(-1)
            code = step(k, P, IP, ddq0, Minv, X, XD, S, W, TH, ring, wd, ist, fst, LOG)
            if code:
                _raise(plan, code, k)
            if monitor is not None:
                monitor(k, k * dt, view)
            if py_plant is not None and k < steps:
                py_plant(plan, k * dt, dt)
            if upd is not None and k % log_every == 0:
                upd(k)
    except SimulationError as exc:
        status, err = str(exc), exc
    except MmctlError as exc:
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
    meta["cpu_time_s"] = cpu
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
    return res


def _stacked(dyn):
    """``dyn.aba_minv`` with M⁻¹ as the fused step reads it: the dense (nv, nv) matrix
    of the combined model, or the per-arm blocks stacked (nv, N) (a view of the batched
    backend's buffer, made once)."""
    if isinstance(dyn, Formation):
        return dyn.aba_minv
    nv = dyn.n * dyn.dof
    last = [None, None]                 # the backend's buffer and its (nv, N) view

    def aba_minv(q, dq, tau):
        ddq, Minv = dyn.aba_minv(q, dq, tau)
        if Minv is not last[0]:
            last[0], last[1] = Minv, Minv.reshape(nv, dyn.dof)
        return ddq, last[1]
    return aba_minv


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
    _check_finite(t + dt, q=qn, dq=dqn)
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
    _check_finite(t + dt, q=qn, dq=dqn)
    plan.X[sk.X_Q] = qn.reshape(-1)
    plan.X[sk.X_DQ] = dqn.reshape(-1)


def _check_finite(t: float, context=None, **arrays) -> None:
    for name, a in arrays.items():
        if not np.isfinite(a).all():
            bad = np.argwhere(~np.isfinite(a))[0]
            arm = int(bad[0]) if a.ndim >= 1 else None
            jnt = int(bad[1]) if a.ndim >= 2 else None
            where = f"arm {arm + 1}" + (f", joint {jnt + 1}" if jnt is not None else "")
            hint = ""
            if context is not None:
                E, tau = context
                with np.errstate(invalid="ignore"):
                    hint = (f"; the step before: max |E| = {np.nanmax(np.abs(E)):.4g} rad, "
                            f"max |tau_cmd| = {np.nanmax(np.abs(tau)):.4g} N*m")
            raise SimulationError(f"t = {t:.4f} s: {name} went non-finite at {where} "
                                  f"(value {float(a[tuple(bad)])!r}){hint}", time=t, arm=arm,
                                  joint=jnt, quantity=name, value=float(a[tuple(bad)]))


def _raise(plan: Plan, code: int, k: int) -> None:
    """Turn a fused-step error code into the SimulationError that names the time, arm,
    joint and quantity."""
    sysm = plan.sysm
    t = k * plan.dt
    v = plan.nn
    X, XD, S, W = plan.X, plan.XD, plan.S, plan.W
    if code == sk.NON_FINITE:
        _check_finite(t + plan.dt, q=v(X[sk.X_Q]), dq=v(X[sk.X_DQ]), theta=plan.theta(),
                      gamma1=v(X[sk.X_CTRL + cs.CX_G1]), gamma2=v(X[sk.X_CTRL + cs.CX_G2]),
                      sigma=v(W[cs.CW_SIGMA]), context=(v(W[cs.CW_E]), v(S[sk.S_TAUC])))
        raise SimulationError(f"t = {t + plan.dt:.4f} s: a state went non-finite", time=t)
    # a domain error: the controller class on the same state raises the same error
    bad = int(plan.IP[sk.H_BAD])
    arm, jnt = divmod(bad, plan.N)
    try:
        sysm.controller.compute(t, v(X[sk.X_Q]), v(X[sk.X_DQ]), v(X[sk.X_OBS]), v(XD[sk.X_OBS]),
                                v(X[sk.X_OBS + 1]), v(S[sk.S_HT]),
                                v(X[sk.X_CTRL + cs.CX_SURF]), plan.theta(),
                                v(X[sk.X_CTRL + cs.CX_G1]), v(X[sk.X_CTRL + cs.CX_G2]))
    except DomainError as exc:
        raise domain_to_simulation_error(exc, t) from None
    what = "QPPC transform" if code == sk.QPPC_DOMAIN else "sliding surface"
    raise SimulationError(f"t = {t:.4f} s: arm {arm + 1}, joint {jnt + 1}: the {what} left "
                          f"its domain", time=t, arm=arm, joint=jnt, quantity="E",
                          value=float(v(W[cs.CW_E])[arm, jnt]))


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
