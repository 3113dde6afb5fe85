"""Adaptive fault compensation (paper eqs. 37-42, Section 3.4).

docs/equations.md §7, per arm i and joint s::

    τh  = −λ F σ − ½ F ∇φᵀ θ̂                                (37, from the learner)
    α   = τh − γ̂2 σ / ρ,     ρ = sqrt(σ² + k22² e^(−2t) + floor²)   (38)
    τγ  = (γ̂1 + 1) α                                          (39)
    τ   = Φ τγ + δ                                            (40, mmctl.control.faults)
    γ̂̇1 = −k11 γ̂1 − k12 F σ α                                  (41)
    γ̂̇2 = −k21 γ̂2 + F σ² / ρ                                   (42)

``rate_bound`` ν (R-13 of docs/reproduction.md; ∞ in the paper) normalises the
gradient of (41): γ̂̇1 = −k11 γ̂1 − k12 x / (1 + (x/ν)²), x = F σ α, so that one spike of σ
cannot move γ̂1 by more than k12 ν / 2 per second.

``floor`` (``boundary_floor``, ambiguity A-6) is 0 in the paper: then ρ → |σ| and the
robust term γ̂2 σ/ρ becomes γ̂2 sign(σ) within a few seconds (k22 e^(−t) ≈ 4e-8 at
t = 20 s), which chatters under a fixed step. A floor > 0 keeps a boundary layer of
width ~floor for all t.

Signs (checked against the Lyapunov steps 1-3 of Section 3.5; the derivation is in
docs/notes/multiagent_qppc_faults.md): with V = ½σ² + (γ1/(2 k12)) γ̃1² + ½ γ̃2²,
γ̃1 = γ̂1 − 1/γ1, γ̃2 = γ̂2 − γ2, the −k12 F σ α of (41) cancels the unknown-sign part
γ1 F σ γ̂1 α of V̇s, leaving (1 + γ1) F σ α; the −γ̂2 σ/ρ of (38) and the +F σ²/ρ of (42)
then cancel the γ̂2 cross term and leave −γ2 F σ²/ρ, which dominates F |σ| γ2 up to
F γ2 k22 e^(−t) (Lemma 2). All three signs of docs/equations.md §7 are the ones this needs.

Non-negativity: (42) keeps γ̂2 ≥ 0 (at γ̂2 = 0, γ̂̇2 = F σ²/ρ ≥ 0). (41) keeps γ̂1 ≥ 0
only while σ α ≤ 0, i.e. while τh opposes σ (true for τh = −λ F σ, not guaranteed
once the critic term is added); the paper's claim γ̂1(t) > 0 silently assumes it, as
does its step-1 bound Φ σ α ≤ γ1 σ α. :meth:`FaultCompensator.project` clips both
estimates to ≥ 0 after each integration step.

The dynamic state (γ̂1, γ̂2), each (n, N), is owned and integrated by the engine.
"""
from __future__ import annotations

import numpy as np

from .._checks import finite
from .._jit import flat
from .._kdata import KernelData
from .._params import ipack_params, pack_params
from ..errors import ParameterError
from . import kernels as _k
from .params import FaultCompensationParams

__all__ = ["FaultCompensationParams", "FaultCompensator"]


class FaultCompensator:
    """α, τγ (eqs. 38-39) and the adaptive laws of γ̂1, γ̂2 (eqs. 41-42).

    All array arguments broadcast against each other (normally (n, N)); ``t`` is the
    absolute time in seconds (it enters e^(−2t)).
    """

    def __init__(self, params: FaultCompensationParams):
        if not isinstance(params, FaultCompensationParams):
            raise ParameterError(
                f"FaultCompensator.params must be FaultCompensationParams, got {params!r}")
        self.params = params

    @property
    def enabled(self) -> bool:
        return bool(self.params.enabled)

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: ``[k11, k12, k21, k22, floor, ν]``, ``[enabled]``
        (``CP_*``/``ICP_*``; ν = ``rate_bound``, inf for the paper's law)."""
        return KernelData(prm=pack_params(self.params), iprm=ipack_params(self.params))

    def initial_state(self, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """(γ̂1(0), γ̂2(0)) filled with gamma1_0, gamma2_0."""
        p = self.params
        return np.full(shape, float(p.gamma1_0)), np.full(shape, float(p.gamma2_0))

    def boundary(self, t: float) -> float:
        """ε(t)² = k22² e^(−2t) + floor², the term added to σ² under the square root."""
        finite("FaultCompensator", "t", t)
        p = self.params
        return _k.comp_boundary(float(t), float(p.k22), float(p.boundary_floor))

    def _eval(self, mode: int, t: float | None, shape, tau_h=None, sigma=None, F=None,
              alpha=None, gamma1=None, gamma2=None) -> np.ndarray:
        """One call of :func:`mmctl.control.kernels.compensation_eval` on arguments
        broadcast to ``shape``; returns its (2, *shape) output."""
        p = self.params
        m = int(np.prod(shape))
        unused = np.zeros(m)
        args = [flat(x, shape) if x is not None else unused
                for x in (tau_h, sigma, F, alpha, gamma1, gamma2)]
        bnd = self.boundary(t) if t is not None else 0.0
        out = np.empty((2, m))
        _k.compensation_eval(mode, *args, bnd, float(p.k11), float(p.k12), float(p.k21), out,
                             float(p.rate_bound), float(p.deadzone))
        return out.reshape((2,) + tuple(shape))

    def robust_term(self, sigma: np.ndarray, t: float) -> np.ndarray:
        """σ/ρ = σ / sqrt(σ² + k22² e^(−2t) + floor²), in [−1, 1] (0 where σ = ρ = 0)."""
        sigma = np.asarray(sigma, dtype=float)
        return self._eval(_k.COMP_ROBUST, t, sigma.shape, sigma=sigma)[0]

    def command(self, tau_h: np.ndarray, sigma: np.ndarray, F: np.ndarray, t: float,
                gamma1: np.ndarray, gamma2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(tau_gamma, alpha)``: α = τh − γ̂2 σ/ρ (eq. 38), τγ = (γ̂1 + 1) α
        (eq. 39). Disabled: both equal τh. ``F`` is unused (kept for a uniform call)."""
        tau_h = np.asarray(tau_h, dtype=float)
        if not self.params.enabled:
            return tau_h.copy(), tau_h.copy()
        shape = np.broadcast_shapes(tau_h.shape, np.shape(sigma), np.shape(gamma1),
                                    np.shape(gamma2))
        out = self._eval(_k.COMP_COMMAND, t, shape, tau_h=tau_h, sigma=sigma,
                         gamma1=gamma1, gamma2=gamma2)
        return out[0], out[1]

    def derivatives(self, sigma: np.ndarray, F: np.ndarray, alpha: np.ndarray, t: float,
                    gamma1: np.ndarray, gamma2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(gamma1_dot, gamma2_dot)``: eqs. 41-42,
        γ̂̇1 = −k11 γ̂1 − k12 F σ α,  γ̂̇2 = −k21 γ̂2 + F σ²/ρ. Disabled: zeros."""
        shape = np.broadcast_shapes(np.shape(sigma), np.shape(F), np.shape(alpha),
                                    np.shape(gamma1), np.shape(gamma2))
        if not self.params.enabled:
            return np.zeros(shape), np.zeros(shape)
        out = self._eval(_k.COMP_DERIVATIVES, t, shape, sigma=sigma, F=F, alpha=alpha,
                         gamma1=gamma1, gamma2=gamma2)
        return out[0], out[1]

    @staticmethod
    def project(gamma1: np.ndarray, gamma2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Clip both estimates to >= 0 (call after each explicit integration step)."""
        g1 = np.asarray(gamma1, dtype=float)
        g2 = np.asarray(gamma2, dtype=float)
        if g1.shape != g2.shape:
            return (FaultCompensator.project(g1, g1)[0], FaultCompensator.project(g2, g2)[0])
        m = g1.size
        out = np.empty((2, m))
        z = np.zeros(m)
        # every argument given (nu, dz unused here): a call that leaves numba's defaults
        # out misses its C dispatcher and re-resolves the types each time (~3 ms a call)
        _k.compensation_eval(_k.COMP_PROJECT, z, z, z, z, flat(g1, g1.shape), flat(g2, g2.shape),
                             0.0, 0.0, 0.0, 0.0, out, np.inf, 0.0)
        return out[0].reshape(g1.shape), out[1].reshape(g2.shape)
