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

from .. import _jit
from . import step_kernels as _cs

# the kernels below call step_kernels' mass_times / minv_entry
_jit.cache_depends_on(__file__, _cs.__file__)

from .._jit import njit  # noqa: E402  (after the dependency registration)
import numpy as np  # noqa: E402

from .._kdata import KernelData, Layout, ipack  # noqa: E402
from ..errors import ParameterError  # noqa: E402
from .step_kernels import mass_times, minv_entry  # noqa: E402

__all__ = ["FeedForward", "FEEDFORWARD_KINDS", "feedforward_ht", "feedforward_apply",
           "IFF_LAW", "FF_NONE", "FF_GRAVITY", "FF_NONLINEAR", "FF_INVERSE_DYNAMICS"]

FEEDFORWARD_KINDS = ("none", "gravity", "nonlinear", "inverse_dynamics")
#: the kernel's law codes, one per kind (FEEDFORWARD_KINDS order)
FF_LAWS = Layout("feed-forward laws", FEEDFORWARD_KINDS)
FF_NONE, FF_GRAVITY, FF_NONLINEAR, FF_INVERSE_DYNAMICS = FF_LAWS(*FEEDFORWARD_KINDS)
#: kernel-data slots: int [law]
(IFF_LAW,) = Layout("feed-forward int", ("law",))("law")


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
        """Kernel data: int ``[law]`` (``IFF_LAW``: the kind's code ``FF_*``, in
        FEEDFORWARD_KINDS order); the torque row itself is the engine's signal."""
        return KernelData(iprm=ipack(getattr(FF_LAWS, self.kind)))


@njit
def feedforward_ht(iseg, Minv, Ht, n, N):
    """The input gain the controller designs for (eq. 3): the diagonal of M⁻¹, or 1
    for the computed-torque loop (R-6: the stack designs q̈)."""
    if iseg[IFF_LAW] == FF_INVERSE_DYNAMICS:
        for j in range(n * N):
            Ht[j] = 1.0
        return
    for i in range(n):
        for a in range(N):
            j = i * N + a
            Ht[j] = minv_entry(Minv, j, j, a, a, N)


@njit
def feedforward_apply(iseg, Minv, u, ff, out, n, N):
    """The command ``out`` from the controller's output ``u`` (m,) and the model row
    ``ff`` by the kind's law: none, out = u (the paper); gravity / nonlinear,
    out = u + ff (R-1); inverse dynamics, out = M(q) u + ff (R-6: ff = C q̇ + G, M u
    by a Cholesky solve on each arm's M⁻¹ block)."""
    law = iseg[IFF_LAW]
    m = n * N
    if law == FF_INVERSE_DYNAMICS:
        blk = np.empty((N, N))
        scr = np.empty((N, N))
        for i in range(n):
            for a in range(N):
                for b in range(N):
                    blk[a, b] = minv_entry(Minv, i * N + a, i * N + b, a, b, N)
            mass_times(blk, u[i * N:(i + 1) * N], out[i * N:(i + 1) * N], scr)
        for j in range(m):
            out[j] += ff[j]
    elif law == FF_NONE:
        for j in range(m):
            out[j] = u[j]
    else:
        for j in range(m):
            out[j] = u[j] + ff[j]
