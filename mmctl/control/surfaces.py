"""Sliding surfaces: AGITSMC (paper eqs. 20-21) and the comparison surfaces of
Section 4.3.1 / Table 4 (Case 1, ref. 13; Case 2, ref. 12; Case 3, ref. 11).

Every surface has the same interface (``docs/architecture.md``, ``control`` contract)::

    surface.name, surface.uses_qppc, surface.has_integral
    surface.evaluate(E, Edot, e, Ht, qppc_out, t, state, rho=None) -> SurfaceOutput

with, per arm ``i`` and joint ``s`` (all arrays ``(n, N)``):

* ``E = q − q̂``, ``Edot = Ė = q̇ − q̂̇``, ``e = q̇ − v`` (eqs. 10-11),
* ``Ht`` the diagonal of M⁻¹ (eq. 3: q̈ = Ht τ + Δ),
* ``qppc_out`` a :class:`mmctl.control.qppc.QPPCOutput` ``(Z, Zdot, r, R, beta,
  beta_dot)`` (only read by surfaces with ``uses_qppc``; may be ``None`` otherwise),
* ``state`` the surface's dynamic state, one ``(n, N)`` array (the sliding integral;
  zero and unused for surfaces without one) which the engine integrates with
  ``SurfaceOutput.state_dot``,
* ``rho`` the prescribed-performance bound on |E| used by Case 1 (QPPC's envelope
  tan(πβ/2), ``inf`` while β ≥ 1).

Each surface returns σ and its input gain F of ``σ̇ = F τ + f`` (eq. 21), where τ is
the joint torque and q̈ = Ht τ + Δ: ``F = (∂σ/∂q̇) Ht`` and
``dsigma_dqdot = ∂σ/∂q̇ = F / Ht`` (used by the chain-rule critic basis, A-5).
f holds Δ and everything else the controller never evaluates.

Readings of the garbled / ambiguous formulas (A-4, A-7, A-8) are documented in
``docs/notes/surfaces_learners.md`` and are switchable parameters where cheap.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from .._checks import choice
from .._jit import flat
from .._kdata import KernelData, ipack
from .._params import pack_params
from ..errors import DomainError, ParameterError
from . import kernels as _k
from .params import (ERROR_READINGS, AGITSMCParams, Case1Params, Case2Params,  # noqa: F401
                     Case3Params)

__all__ = [
    "SurfaceOutput", "AGITSMCParams", "Case1Params", "Case2Params", "Case3Params",
    "AGITSMC", "Case1Surface", "Case2Surface", "Case3Surface", "make_surface",
    "SURFACE_PARAMS", "SURFACE_CLASSES", "sig", "envelope_from_beta",
]

_TWO_OVER_PI = 2.0 / math.pi



class SurfaceOutput(NamedTuple):
    """Output of :meth:`evaluate`; every field is an ``(n, N)`` array.

    ``sigma``: the sliding variable σ; ``F``: input gain of σ̇ = F τ + f (eq. 21);
    ``state_dot``: derivative of the surface's integral state (zeros if none);
    ``dsigma_dqdot``: ∂σ/∂q̇ = F / Ht.
    """

    sigma: np.ndarray
    F: np.ndarray
    state_dot: np.ndarray
    dsigma_dqdot: np.ndarray


def sig(x: np.ndarray, k: float) -> np.ndarray:
    """``sig^k(x) = |x|^k sign(x)`` (Section 4.3.1)."""
    x = np.asarray(x, dtype=float)
    return np.abs(x) ** k * np.sign(x)


def envelope_from_beta(beta: Any) -> np.ndarray | float:
    """QPPC bound on |E| from β (eqs. 17-18): tan(πβ/2) where β < 1, ``inf`` otherwise."""
    b = np.asarray(beta, dtype=float)
    with np.errstate(invalid="ignore", over="ignore"):
        env = np.where(b < 1.0, np.tan(np.pi * np.minimum(b, 1.0) / 2.0), np.inf)
    return float(env) if env.ndim == 0 else env


def _first_index(mask: np.ndarray) -> tuple[int | None, int | None]:
    if mask.ndim == 0:
        return None, None
    idx = tuple(int(k) for k in np.argwhere(mask)[0])
    if mask.ndim == 1:
        return None, idx[0]
    return idx[0], idx[1]


def _qppc_field(qppc_out: Any, name: str, owner: str) -> np.ndarray:
    if qppc_out is None:
        raise ParameterError(f"{owner}.evaluate needs the QPPC output (qppc_out is None)")
    return np.asarray(getattr(qppc_out, name), dtype=float)


def _kernel(kind: int, prm: np.ndarray, shape: tuple, E=None, Edot=None, e=None, dE=None,
            Ht=None, Z=None, Zdot=None, r=None, state=None, rho=None):
    """Call :func:`mmctl.control.kernels.surface_eval` (the one implementation of the
    surface laws) on arguments broadcast to ``shape``; returns (out (4, *shape), bad)
    with ``bad`` the first offending flat index or -1."""
    m = int(np.prod(shape))
    unused = np.zeros(m)
    args = [flat(x, shape) if x is not None else unused
            for x in (E, Edot, e, dE, Ht, Z, Zdot, r, state, rho)]
    out = np.empty((4, m))
    bad = _k.surface_eval(kind, prm, *args, out)
    return out.reshape((4,) + tuple(shape)), bad


def _kernel_params(surface) -> np.ndarray:
    """The surface's parameters as the float64 vector surface_eval reads (the declared
    parameters in order, :func:`~mmctl._params.pack_params`; cached for the current
    ``surface.params`` object)."""
    cached = surface.__dict__.get("_kprm")
    if cached is None or cached[0] is not surface.params:
        cached = surface.__dict__["_kprm"] = (surface.params, pack_params(surface.params))
    return cached[1]


# -------------------------------------------------------------------------- surfaces
def _case_error(params, E, Edot, qppc_out, owner: str):
    """The error a comparison surface acts on (A-7): ``("raw")`` (E, Ė, ∂Ė/∂q̇ = 1)
    or ``("qppc")`` the QPPC-transformed pair (Z, Ż, ∂Ż/∂q̇ = r, eqs. 17-19)."""
    if params.error == "raw":
        E = np.asarray(E, dtype=float)
        return E, np.asarray(Edot, dtype=float), 1.0
    if qppc_out is None:
        raise ParameterError(f"{owner}: error = 'qppc' needs the QPPC output (qppc_out is None)")
    return (np.asarray(qppc_out.Z, dtype=float), np.asarray(qppc_out.Zdot, dtype=float),
            np.asarray(qppc_out.r, dtype=float))


class _Surface:
    name = ""
    uses_qppc = False
    has_integral = False
    params_class: type = object

    def __init__(self, params=None):
        if params is None:
            params = self.params_class()
        if not isinstance(params, self.params_class):
            raise ParameterError(
                f"{type(self).__name__}.params must be {self.params_class.__name__}, "
                f"got {params!r}")
        self.params = params

    def initial_state(self, shape: tuple[int, int]) -> np.ndarray:
        """The surface's state at t = 0: zeros of ``shape``."""
        return np.zeros(shape)

    #: the kernel code of this surface (mmctl.control.kernels.SURF_*)
    kernel_kind = -1

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: the parameters :func:`~mmctl.control.kernels.surface_eval` reads
        for this kind, and ``[kind, uses QPPC, acts on Z]`` (slots ``ISF_*``)."""
        on_z = getattr(self.params, "error", "raw") == "qppc"
        return KernelData(prm=_kernel_params(self),
                          iprm=ipack(self.kernel_kind, int(bool(self.uses_qppc)), int(on_z)))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.params!r})"


class AGITSMC(_Surface):
    """Adaptive-gain integral terminal sliding mode surface (eqs. 20-21)::

        σ  = b1 Z + b2 Ż + b3 ∫₀ᵗ (b1 Z + b2 Ż) dr                           (20)
        b1 = a1 / (2 − ((2/π) arctan E)²)^(2 c1),  b2 = a2 / (2 − ((2/π) arctan e)²)^(2 c2)
        σ̇  = F τ + f,   F = b2 r Ht                                          (21)

    Z, Ż = r Ė − R and r come from QPPC (eqs. 16, 19). State: the integral
    ∫(b1 Z + b2 Ż); ``state_dot = b1 Z + b2 Ż``. ``dsigma_dqdot = b2 r`` (paper F) or
    ``b2 r + (∂b2/∂e) Ż`` (``input_gain='exact'``), see :class:`AGITSMCParams`.
    """
    kernel_kind = _k.SURF_AGITSMC

    name = "agitsmc"
    uses_qppc = True
    has_integral = True
    params_class = AGITSMCParams

    def adaptive_gains(self, E: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(b1, b2) of eq. 20: b1 from E = q − q̂, b2 from e = q̇ − v."""
        b1, b2, _ = self._gains(np.asarray(E, dtype=float), np.asarray(e, dtype=float))
        return b1, b2

    def _gains(self, E, e):
        # b1 = a1 (2 − Et²)^−p1, b2 likewise, and
        # ∂b2/∂e = b2 · p2 · 2 x2 · (2/π) / ((2 − x2²)(1 + e²))  (kernel _agitsmc_gains)
        shape = np.broadcast_shapes(np.shape(E), np.shape(e))
        out, _ = _kernel(_k.SURF_AGITSMC_GAINS, _kernel_params(self), shape, E=E, e=e)
        return out[0], out[1], out[2]

    def evaluate(self, E, Edot, e, Ht, qppc_out, t, state, rho=None) -> SurfaceOutput:
        """σ, F, state derivative and ∂σ/∂q̇ of eqs. 20-21 (``rho`` is ignored)."""
        E = np.asarray(E, dtype=float)
        e = np.asarray(e, dtype=float)
        shape = E.shape
        Z = _qppc_field(qppc_out, "Z", "AGITSMC")
        Zd = _qppc_field(qppc_out, "Zdot", "AGITSMC")
        r = _qppc_field(qppc_out, "r", "AGITSMC")
        # u = b1 Z + b2 Ż, σ = u + b3 s, d = b2 r (+ ∂b2/∂e Ż), F = d Ht  (kernel)
        out, _ = _kernel(_k.SURF_AGITSMC, _kernel_params(self), shape, E=E, e=e, Ht=Ht,
                         Z=Z, Zdot=Zd, r=r, state=state)
        return SurfaceOutput(out[0], out[1], out[2], out[3])


class Case1Surface(_Surface):
    """Case 1 comparison surface (ref. 13; Section 4.3.1, Table 4), reading A-8::

        ϑ = Ė + k1 ρ^k2 / (ρ^k2 − |E|^k2) · sig^k3(E),   F = Ht

    evaluated as ``k1 / (1 − (|E|/ρ)^k2)`` so that ρ = ∞ (QPPC's β ≥ 1) gives the gain
    k1. ρ is the prescribed-performance bound: pass ``rho`` (scalar or (n, N)); if it
    is ``None`` it is taken from ``qppc_out.beta`` as tan(πβ/2) (∞ while β ≥ 1), or ∞
    if there is no QPPC output. Acts on the raw error E (``error = 'raw'``, as printed)
    or on QPPC's transformed pair (Z, Ż) with ∂Ż/∂q̇ = r (``error = 'qppc'``, then ρ = ∞: the
    transform already keeps E inside the envelope), A-7.
    Raises :class:`DomainError` if some |E| ≥ ρ (the barrier is undefined there).
    No integral state.
    """
    kernel_kind = _k.SURF_CASE1

    name = "case1"

    @property
    def uses_qppc(self) -> bool:
        return self.params.error == "qppc"
    params_class = Case1Params

    def _barrier(self, E, rho):
        shape = np.broadcast_shapes(np.shape(E), np.shape(rho))
        out, _ = _kernel(_k.SURF_CASE1_GAIN, _kernel_params(self), shape, E=E, rho=rho)
        return out[0], out[1]

    def evaluate(self, E, Edot, e, Ht, qppc_out, t, state, rho=None) -> SurfaceOutput:
        E, Edot, dEdot = _case_error(self.params, E, Edot, qppc_out, "Case1Surface")
        shape = E.shape
        if self.params.error == "qppc":
            rho = math.inf     # the transform already keeps E inside the envelope
        if rho is None:
            rho = (envelope_from_beta(qppc_out.beta)
                   if qppc_out is not None and hasattr(qppc_out, "beta") else math.inf)
        # σ = Ė + k1/(1 − (|E|/ρ)^k2) sig^k3(E), F = d Ht  (kernel; first |E| >= ρ -> bad)
        out, bad = _kernel(_k.SURF_CASE1, _kernel_params(self), shape, E=E, Edot=Edot,
                           dE=dEdot, Ht=Ht, rho=rho)
        if bad >= 0:
            mask = np.zeros(shape, dtype=bool)
            mask[np.unravel_index(bad, shape)] = True
            arm, joint = _first_index(mask)
            idx = tuple(k for k in (arm, joint) if k is not None)
            val = float(E[idx]) if idx else float(E)
            rho_b = np.broadcast_to(np.asarray(rho, dtype=float), shape)
            rv = float(rho_b[idx]) if idx else float(rho_b)
            raise DomainError(
                f"Case 1 surface left its domain at t = {float(t):.6g} s (arm index {arm}, "
                f"joint index {joint}, 0-based): |E| = {abs(val):.6g} >= rho = {rv:.6g}",
                arm=arm, joint=joint, time=float(t), quantity="E", value=val)
        return SurfaceOutput(out[0], out[1], out[2], out[3])


class Case2Surface(_Surface):
    """Case 2 comparison surface (ref. 12; Section 4.3.1, Table 4)::

        ϑ = Ė + k4 ∫₀ᵗ sig^k5(E) dr,   F = Ht

    State: ∫ sig^k5(E); ``state_dot = sig^k5(E)``. Acts on the raw error E (``error = 'raw'``)
    or on QPPC's (Z, Ż) (``error = 'qppc'``), A-7.
    """
    kernel_kind = _k.SURF_CASE2

    name = "case2"

    @property
    def uses_qppc(self) -> bool:
        return self.params.error == "qppc"
    has_integral = True
    params_class = Case2Params

    def evaluate(self, E, Edot, e, Ht, qppc_out, t, state, rho=None) -> SurfaceOutput:
        E, Edot, dEdot = _case_error(self.params, E, Edot, qppc_out, "Case2Surface")
        shape = E.shape
        # σ = Ė + k4 s, ṡ = sig^k5(E), F = d Ht  (kernel)
        out, _ = _kernel(_k.SURF_CASE2, _kernel_params(self), shape, E=E, Edot=Edot,
                         dE=dEdot, Ht=Ht, state=state)
        return SurfaceOutput(out[0], out[1], out[2], out[3])


class Case3Surface(_Surface):
    """Case 3 comparison surface (ref. 11; Section 4.3.1, Table 4)::

        ϑ = E + k6 sig^k7(E) + k8 sig^k9(Ė),   F = k8 k9 |Ė|^(k9 − 1) Ht

    With k9 = 2, F → 0 at Ė = 0; :attr:`Case3Params.eps` keeps it positive
    (``F = k8 k9 (Ė² + eps²)^((k9−1)/2) Ht``). Acts on the raw error E (``error = 'raw'``) or on
    QPPC's (Z, Ż) (``error = 'qppc'``), A-7. No
    integral state.
    """
    kernel_kind = _k.SURF_CASE3

    name = "case3"

    @property
    def uses_qppc(self) -> bool:
        return self.params.error == "qppc"
    params_class = Case3Params

    def evaluate(self, E, Edot, e, Ht, qppc_out, t, state, rho=None) -> SurfaceOutput:
        p = self.params
        E, Edot, dEdot = _case_error(p, E, Edot, qppc_out, "Case3Surface")
        shape = E.shape
        # σ = E + k6 sig^k7(E) + k8 sig^k9(Ė), d = k8 k9 (Ė² + eps²)^((k9−1)/2) dE,
        # F = d Ht  (kernel)
        out, _ = _kernel(_k.SURF_CASE3, _kernel_params(self), shape, E=E, Edot=Edot,
                         dE=dEdot, Ht=Ht)
        return SurfaceOutput(out[0], out[1], out[2], out[3])


#: scenario registry: kind -> parameter dataclass (used by mmctl.sim.scenario)
SURFACE_PARAMS: dict[str, type] = {
    "agitsmc": AGITSMCParams, "case1": Case1Params, "case2": Case2Params,
    "case3": Case3Params,
}
#: kind -> surface class
SURFACE_CLASSES: dict[str, type] = {
    "agitsmc": AGITSMC, "case1": Case1Surface, "case2": Case2Surface, "case3": Case3Surface,
}


def _build(cls, kw: dict):
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(kw) - names)
    if unknown:
        raise ParameterError(f"{cls.__name__}: unknown field(s) {', '.join(unknown)} "
                             f"(known: {', '.join(sorted(names))})")
    return cls(**kw)


def make_surface(kind: str, params=None, **overrides) -> _Surface:
    """Build a surface by ``kind`` in {'agitsmc', 'case1', 'case2', 'case3'}.

    ``params`` may be the kind's parameter dataclass, a dict of its fields, or
    ``None`` (defaults = the paper's Tables 3-4); keyword ``overrides`` replace fields::

        make_surface("agitsmc", a1=12.0)
        make_surface("case1", Case1Params(k1=5.0))
    """
    choice("make_surface", "kind", kind, tuple(SURFACE_CLASSES))
    cls = SURFACE_PARAMS[kind]
    if params is None or isinstance(params, dict):
        params = _build(cls, {**(params or {}), **overrides})
    elif isinstance(params, cls):
        if overrides:
            params = _build(cls, {**dataclasses.asdict(params), **overrides})
    else:
        raise ParameterError(
            f"make_surface: params for kind {kind!r} must be {cls.__name__}, a dict or None, "
            f"got {params!r}")
    return SURFACE_CLASSES[kind](params)
