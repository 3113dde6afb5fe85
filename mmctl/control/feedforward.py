"""Model feed-forward: torque the controller adds to its command (R-1 of
docs/reproduction.md; not in the paper).

``kind``: ``none`` (the paper); ``gravity``, G(q); ``nonlinear``, C(q, q̇) q̇ + G(q);
both from the Pinocchio model the controller holds, times ``scale``.
``inverse_dynamics`` (R-6 of docs/reproduction.md) is the computed-torque inner loop
τ = M(q) u + scale (C(q, q̇) q̇ + G(q)): the stack designs u in acceleration units
(the controller then sees Ht = 1, and the closed loop it acts on is q̈ = u + M⁻¹Γ);
the engine forms M(q) u from Pinocchio's M⁻¹ (a Cholesky solve per arm block) and
adds the row :meth:`torque` returns (C q̇ + G). In that mode the controller's outputs
(τh, τγ: the logged ``tau_h``, the ``ISV_feedback`` integral) are accelerations in
rad/s²; ``tau_cmd`` and ``tau_applied`` stay torques. In the paper's
constant-gravity mode G is a constant, computed once; otherwise it is re-evaluated
every step (:meth:`FeedForward.torque`)."""
from __future__ import annotations

import numpy as np

from .._kdata import KernelData, ipack
from ..errors import ParameterError

__all__ = ["FeedForward", "FEEDFORWARD_KINDS"]

FEEDFORWARD_KINDS = ("none", "gravity", "nonlinear", "inverse_dynamics")


class FeedForward:
    """τ_ff = scale · (model term); see the module docstring."""

    def __init__(self, kind: str = "none", scale: float = 1.0):
        if kind not in FEEDFORWARD_KINDS:
            raise ParameterError(f"FeedForward.kind must be one of {FEEDFORWARD_KINDS}, "
                                 f"got {kind!r}")
        self.kind = kind
        self.scale = float(scale)

    @property
    def active(self) -> bool:
        return self.kind != "none"

    def is_constant(self, dynamics) -> bool:
        """True when the term does not depend on the state (paper/no gravity, G only)."""
        return self.kind == "none" or (self.kind == "gravity"
                                       and dynamics.gravity_mode != "physical")

    def torque(self, dynamics, q, dq) -> np.ndarray:
        """τ_ff (n, N) at (q, q̇) from ``dynamics`` (a Formation or an ArmBatch); for
        ``inverse_dynamics`` the model term C q̇ + G (the engine adds M u)."""
        if self.kind == "none":
            return np.zeros(np.shape(q))
        g = dynamics.gravity(q) if self.kind == "gravity" else dynamics.nonlinear_effects(q, dq)
        return self.scale * g

    @property
    def inverse_dynamics(self) -> bool:
        """True for the computed-torque inner loop (the stack designs accelerations)."""
        return self.kind == "inverse_dynamics"

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: ``[active, kind]`` (``mmctl.control.step_kernels.IFF_*``, kinds
        ``FF_*`` in FEEDFORWARD_KINDS order); the torque row itself is the engine's
        signal."""
        return KernelData(iprm=ipack(int(self.active), FEEDFORWARD_KINDS.index(self.kind)))
