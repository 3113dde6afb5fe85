"""Model feed-forward: torque the controller adds to its command (R-1 of
docs/reproduction.md; not in the paper).

``kind``: ``none`` (the paper); ``gravity``, G(q); ``nonlinear``, C(q, q̇) q̇ + G(q);
both from the Pinocchio model the controller holds, times ``scale``. In the paper's
constant-gravity mode G is a constant, computed once; otherwise it is re-evaluated
every step (:meth:`FeedForward.torque`)."""
from __future__ import annotations

import numpy as np

from .._kdata import KernelData, ipack
from ..errors import ParameterError

__all__ = ["FeedForward", "FEEDFORWARD_KINDS"]

FEEDFORWARD_KINDS = ("none", "gravity", "nonlinear")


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
        """τ_ff (n, N) at (q, q̇) from ``dynamics`` (a Formation or an ArmBatch)."""
        if self.kind == "none":
            return np.zeros(np.shape(q))
        g = dynamics.gravity(q) if self.kind == "gravity" else dynamics.nonlinear_effects(q, dq)
        return self.scale * g

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: ``[active]``; the torque row itself is the engine's signal."""
        return KernelData(iprm=ipack(int(self.active)))
