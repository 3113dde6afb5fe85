"""The paper's full control law for a formation, composed from its parts.

``FormationController`` wires one QPPC transform (eqs. 13-19), one sliding surface
(AGITSMC eqs. 20-21 or a comparison surface of Section 4.3.1), one critic basis and
learner (CNNODP eqs. 31-35, the actor-critic baseline, or none) and one adaptive
fault compensator (eqs. 37-42). Swapping any of them is one constructor argument.

The controller holds no time-varying state of its own: the sliding-surface integral,
the learner weights and the compensator gains are passed in and their derivatives
returned, so the engine owns integration and logging. (The learner keeps a sampled
history of its own inputs for the integral-RL window, eq. 34: that is its memory,
not a state the engine integrates.)
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._kdata import KernelData, ipack
from . import step_kernels as _cs
from .._params import OneOf, Params, param
from .basis import BASIS_CLASSES, BasisInputs
from ..errors import ParameterError
from .qppc import QPPC

#: how the cost N(σ, τ) measures control effort (see FormationController)
EFFORT_WEIGHTS = ("torque", "acceleration")


@dataclass(frozen=True)
class LearnerOptions(Params):
    """The ``[learner]`` keys that are no learner's parameters: the critic basis and
    the effort the cost weighs (its ``basis_options`` are declared by the basis:
    :data:`mmctl.control.basis.BASIS_OPTIONS_PARAMS`)."""
    basis: str = param("paper", check=OneOf(tuple(BASIS_CLASSES)),
                       doc="the critic basis φ (A-5): Table 3's, or powers of σ")
    effort: str = param("torque", check=OneOf(EFFORT_WEIGHTS),
                        doc="the effort in N = σ² + R e²: e = τ, or the acceleration Ht τ")


class ControllerOutput(NamedTuple):
    """Everything one control step produces; arrays are (n, N) unless noted."""
    tau_gamma: np.ndarray      # commanded torque of the fault-tolerant law (eq. 39)
    tau_h: np.ndarray          # approximate optimal control (eq. 32 / 37)
    alpha: np.ndarray          # eq. 38
    sigma: np.ndarray          # sliding variable
    F: np.ndarray              # input gain of the surface, σ̇ = F τ + f
    E: np.ndarray              # q − q̂
    Edot: np.ndarray           # q̇ − q̂̇
    e: np.ndarray              # q̇ − v
    phi: np.ndarray            # critic basis (n, N, K)
    surface_dot: np.ndarray    # derivative of the surface's integral state
    theta_dot: np.ndarray      # learner weight derivative (n, N, K')
    gamma1_dot: np.ndarray
    gamma2_dot: np.ndarray


class FormationController:
    """QPPC + sliding surface + learner + fault compensation, vectorised over arms and
    joints. ``compute`` is the one control step.

    ``effort`` chooses how the learner's cost N = Qσ² + R·effort² measures the
    control effort:

    * ``"torque"`` (the paper, eq. 22): effort = τ. The optimal law (eqs. 27, 32) is
      then τh = −(1/R)(λFσ + ½F∇φᵀθ̂), whose loop gain on σ is λF²/R with
      F = b2·r·Ht. Ht (the diagonal of M⁻¹) spans 0.025-1.7 over the Table-2 arms,
      so the same λ gives σ time constants from ~0.1 s to ~300 s.
    * ``"acceleration"``: effort = Ht·τ, the joint acceleration the torque produces
      through the diagonal of M⁻¹ (a dimensionally consistent, inertia-invariant
      cost). In u = Ht·τ the surface reads σ̇ = (F/Ht)·u + f, so the same learner
      runs with input gain F/Ht = ∂σ/∂q̇ and returns u_h; τh = u_h / Ht. The loop
      gain on σ becomes λ(b2·r)²/R, the same on every arm. See docs/reproduction.md.
    """

    def __init__(self, qppc: QPPC, surface, basis, learner, compensator, *,
                 effort: str = "torque"):
        if effort not in EFFORT_WEIGHTS:
            raise ParameterError(f"FormationController.effort must be one of {EFFORT_WEIGHTS}, "
                                 f"got {effort!r}")
        self.effort = effort
        self.qppc = qppc
        self.surface = surface
        self.basis = basis
        self.learner = learner
        self.compensator = compensator

    def compute(self, t: float, q, dq, qhat, qhat_dot, v, Ht, surface_state, theta,
                gamma1, gamma2) -> ControllerOutput:
        """One control step at time ``t``.

        ``q, dq`` plant joint states, ``qhat, qhat_dot, v`` the follower's observer
        position, its derivative and observer velocity, ``Ht`` the diagonal of M⁻¹
        (eq. 3); the rest are the controller's states.
        """
        E = q - qhat                      # eq. 10
        Edot = dq - qhat_dot
        e = dq - v                        # eq. 11
        if self.surface.uses_qppc:
            qp = self.qppc.transform(E, Edot, t)
        else:
            qp = None
        rho = self.qppc.envelope(t)
        out = self.surface.evaluate(E, Edot, e, Ht, qp, t, surface_state, rho=rho)
        inp = BasisInputs(q=q, dq=dq, qhat=qhat, qhat_dot=qhat_dot, sigma=out.sigma)
        phi = self.basis.features(inp)
        grad_phi = self.basis.grad_sigma(inp, out.dsigma_dqdot)
        if self.effort == "torque":
            tau_h = self.learner.control(out.sigma, out.F, grad_phi, theta)
            effort = tau_h
        else:  # learn in u = Ht·τ: input gain F/Ht
            effort = self.learner.control(out.sigma, out.dsigma_dqdot, grad_phi, theta)
            tau_h = effort / Ht
        tau_gamma, alpha = self.compensator.command(tau_h, out.sigma, out.F, t, gamma1, gamma2)
        g1dot, g2dot = self.compensator.derivatives(out.sigma, out.F, alpha, t, gamma1, gamma2)
        theta_dot = self.learner.theta_dot(t, out.sigma, effort, phi, theta)
        return ControllerOutput(tau_gamma=tau_gamma, tau_h=tau_h, alpha=alpha, sigma=out.sigma,
                                F=out.F, E=E, Edot=Edot, e=e, phi=phi, surface_dot=out.state_dot,
                                theta_dot=theta_dot, gamma1_dot=g1dot, gamma2_dot=g2dot)

    # ------------------------------------------------------------------ kernel data
    #: the sub-components, in the order :func:`mmctl.control.step_kernels.controller_calc`
    #: takes their segments
    PARTS = ("qppc", "surface", "basis", "learner", "compensator")

    def kernel_data(self, n: int, N: int, dt: float) -> KernelData:
        """The controller's kernel data: its own ``[effort]`` (``ICT_*``), its state rows
        at t = 0 (surface integral, γ̂1, γ̂2: ``CX_*``), and in ``parts`` the segments of
        its sub-components (each built by the component itself). ``memory`` is
        ``(TH, ring, wd, ist, fst)``: the learner's θ̂ / θ̂̇ / φ / ∇φ block (``TH_*``, θ̂(0)
        from the learner) and its IRL window."""
        m = n * N
        parts = {name: getattr(self, name).kernel_data(n, N, dt) for name in self.PARTS}
        lr = self.learner
        KW = int(lr.n_weights)
        WK = max(int(self.basis.K), KW, 1)
        TH = np.zeros((4, m, WK))
        TH[_cs.TH_THETA, :, :KW] = np.asarray(lr.initial_theta(), dtype=float).reshape(m, KW)
        X0 = np.zeros((_cs.CX_ROWS, m))
        g1, g2 = self.compensator.initial_state((n, N))
        X0[_cs.CX_G1], X0[_cs.CX_G2] = g1.reshape(-1), g2.reshape(-1)
        kd = KernelData(iprm=ipack(0 if self.effort == "torque" else 1), state0=X0,
                        memory=(TH,) + tuple(parts["learner"].memory))
        kd.parts = parts
        kd.n_weights = KW
        return kd
