"""What a scenario builds: the controller's nominal dynamics model, the plant model, the
graph, observer, leader, controller, faults, disturbance, feed-forward, actuators and
disturbance observer (:class:`System`), and the formation's default base poses.

Both clients of the controller step build one: the engine (:func:`mmctl.sim.engine.simulate`)
and the stand-alone :class:`mmctl.sim.io_controller.Controller`.
"""
from __future__ import annotations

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
from ..models import Formation, load_arm
from ..models.batch import ArmBatch
from ..multiagent.leader import SinusoidLeader
from ..multiagent.observer import DistributedObserver
from .disturbance import Disturbance
from .plant import perturbed_arms
from .scenario import Scenario, as_array, joint_vector

__all__ = ["System", "default_base_poses", "BATCHED_FROM_ARMS", "stacked_aba_minv",
           "stacked_minv"]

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
        self.dob = DisturbanceObserver(s.disturbance_observer,
                                       inner_loop=self.feedforward.inverse_dynamics)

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


def stacked_aba_minv(dyn):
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


def stacked_minv(dyn):
    """``dyn.minv_flat`` (M⁻¹(q) alone, eq. 2) as the fused step reads it, like
    :func:`stacked_aba_minv`: the controller's model at the measured q under
    ``[sensors]`` (the engine and :class:`~mmctl.sim.io_controller.Controller`)."""
    if isinstance(dyn, Formation):
        return dyn.minv_flat
    shape = (dyn.n * dyn.dof, dyn.dof)
    last = [None, None]

    def minv(q):
        Minv = dyn.minv_flat(q)
        if Minv is not last[0]:
            last[0], last[1] = Minv, Minv.reshape(shape)
        return last[1]
    return minv
