"""Critic bases φ for the value function Ĉ⁰ = θ̂ᵀ φ (paper eqs. 30-32, Table 3).

The control law (32), ``τh = −λ F σ − ½ F ∇φᵀ θ̂``, needs ∇φ = ∂φ/∂σ, but the
paper's basis (Table 3) is written in the joint states, not in σ (ambiguity A-5).
Two readings are offered:

* :class:`PaperBasis`: the Table-3 features, with ∂φ/∂σ through the chain rule on the
  joint velocity, ``∂φ/∂σ ≈ (∂φ/∂q̇) / (∂σ/∂q̇)``, regularised as
  ``(∂φ/∂q̇) · d / (d² + eps²)`` with ``d = ∂σ/∂q̇`` (``SurfaceOutput.dsigma_dqdot``)
  so it stays finite where d → 0. For d ≫ eps and F = d Ht this makes
  ``½ F ∇φᵀθ̂ = ½ Ht (∂φ/∂q̇)ᵀθ̂``: the critic acts through M⁻¹'s diagonal on the
  joint-velocity gradient of the learned cost.
* :class:`SigmaBasis`: a basis in σ itself, ``φ_k = (σ/scale)^{p_k}`` (default even
  powers 2, 4, ..., 2K) with its analytic gradient.

Interface (``docs/architecture.md``): ``.K``, ``.features(inp) -> (n, N, K)``,
``.grad_sigma(inp, dsigma_dqdot) -> (n, N, K)``; ``inp`` is a :class:`BasisInputs`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .._checks import choice, positive_int
from .._jit import flat
from .._kdata import KernelData, ipack, pack
from .._params import Params, Range, param, positive
from ..errors import ParameterError
from . import kernels as _k

__all__ = ["BasisInputs", "PaperBasis", "SigmaBasis", "SigmaBasisShorthand", "make_basis",
           "BASIS_CLASSES", "BASIS_OPTIONS_PARAMS"]


class BasisInputs(NamedTuple):
    """Per-joint signals a basis may read, each ``(n, N)``: plant position ``q`` and
    velocity ``dq``, observer position ``qhat`` and its derivative ``qhat_dot``
    (eq. 6), and the sliding variable ``sigma``. Fields a basis does not use may be
    ``None``."""

    q: np.ndarray | None = None
    dq: np.ndarray | None = None
    qhat: np.ndarray | None = None
    qhat_dot: np.ndarray | None = None
    sigma: np.ndarray | None = None


def _need(inp: BasisInputs, names: tuple[str, ...], owner: str) -> list[np.ndarray]:
    out = []
    for nm in names:
        v = getattr(inp, nm)
        if v is None:
            raise ParameterError(f"{owner} needs BasisInputs.{nm} (got None)")
        out.append(np.asarray(v, dtype=float))
    return out


_NONE = np.zeros(0)
_NONE2 = np.zeros((0, 0))


def _paper_eval(basis, inp: BasisInputs, d, what: int, owner: str) -> np.ndarray:
    """Call :func:`mmctl.control.kernels.basis_eval` for the Table-3 basis."""
    q, dq, qh, qhd = _need(inp, ("q", "dq", "qhat", "qhat_dot"), owner)
    shape = np.broadcast_shapes(q.shape, dq.shape, qh.shape, qhd.shape)
    m = int(np.prod(shape))
    res = np.empty((m, 7))
    df = flat(d, shape) if d is not None else _NONE
    args = (flat(q, shape), flat(dq, shape), flat(qh, shape), flat(qhd, shape), _NONE, df)
    if what == _k.BASIS_FEATURES:
        _k.basis_eval(_k.BASIS_PAPER, float(basis.eps), _NONE, 1.0, *args, res, _NONE2, what)
    else:
        _k.basis_eval(_k.BASIS_PAPER, float(basis.eps), _NONE, 1.0, *args, _NONE2, res, what)
    return res.reshape(shape + (7,))


def _sigma_eval(basis, inp: BasisInputs, what: int, owner: str) -> np.ndarray:
    """Call :func:`mmctl.control.kernels.basis_eval` for a σ basis."""
    (s,) = _need(inp, ("sigma",), owner)
    shape = s.shape
    res = np.empty((s.size, basis.K))
    args = (_NONE, _NONE, _NONE, _NONE, flat(s, shape), _NONE)
    if what == _k.BASIS_FEATURES:
        _k.basis_eval(_k.BASIS_SIGMA, 0.0, basis._powers, float(basis.scale), *args, res,
                      _NONE2, what)
    else:
        _k.basis_eval(_k.BASIS_SIGMA, 0.0, basis._powers, float(basis.scale), *args, _NONE2,
                      res, what)
    return res.reshape(shape + (basis.K,))


@dataclass(frozen=True)
class PaperBasis(Params):
    """Table 3 basis, K = 7 per joint (q̂̇ is the observer position's derivative)::

        φ = [0.1 q q̇,  q q̂̇,  0.1 q̇ q̇,  0.1 q̇ q̂,  0.1 q̇ q̂̇,  q̂ q̂̇,  q̂̇ q̂̇]ᵀ
        ∂φ/∂q̇ = [0.1 q, 0, 0.2 q̇, 0.1 q̂, 0.1 q̂̇, 0, 0]ᵀ

    ``grad_sigma`` returns ``(∂φ/∂q̇) · d/(d² + eps²)``, ``d = ∂σ/∂q̇`` (A-5).
    Requires eps > 0.
    """

    eps: float = param(1e-3, check=positive,
                       doc="regularisation of ∂φ/∂σ = (∂φ/∂q̇) d/(d² + eps²), d = ∂σ/∂q̇ (A-5)")
    name = "paper"

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: ``[eps, 1, 0 × K]``, ``[BASIS_PAPER, K]`` (slots ``BS_*``/``IBS_*``)."""
        return KernelData(prm=pack(self.eps, 1.0, np.zeros(self.K)),
                          iprm=ipack(_k.BASIS_PAPER, self.K))

    @property
    def K(self) -> int:
        return 7

    def features(self, inp: BasisInputs) -> np.ndarray:
        """φ of Table 3, shape (n, N, 7)."""
        return _paper_eval(self, inp, None, _k.BASIS_FEATURES, "PaperBasis.features")

    def grad_dq(self, inp: BasisInputs) -> np.ndarray:
        """∂φ/∂q̇, shape (n, N, 7)."""
        return _paper_eval(self, inp, None, _k.BASIS_GRAD_DQ, "PaperBasis.grad_dq")

    def grad_sigma(self, inp: BasisInputs, dsigma_dqdot) -> np.ndarray:
        """∂φ/∂σ ≈ (∂φ/∂q̇) · d/(d² + eps²), d = ∂σ/∂q̇ (A-5), shape (n, N, 7)."""
        return _paper_eval(self, inp, dsigma_dqdot, _k.BASIS_GRAD_SIGMA,
                           "PaperBasis.grad_sigma")


@dataclass(frozen=True)
class SigmaBasis(Params):
    """Basis in σ (the other reading of A-5)::

        φ_k = (σ/scale)^{p_k},   ∂φ_k/∂σ = p_k (σ/scale)^{p_k − 1} / scale

    ``powers`` (positive integers) default to ``(2,)``; :meth:`even` builds
    ``(2, 4, ..., 2K)``. With ``powers=(2,)`` and λ = 0, θ̂ is the coefficient P of
    C = P σ² (the Riccati value of a linear problem). Requires scale > 0.
    """

    powers: tuple[int, ...] = param((2,), check=Range(1, 64),
                                    doc="the powers p_k of φ_k = (σ/scale)^p_k (distinct)")
    scale: float = param(1.0, check=positive, doc="the scale of σ in φ_k")
    name = "sigma"

    def check_together(self) -> None:
        if len(set(self.powers)) != len(self.powers):
            raise ParameterError(f"SigmaBasis.powers must be distinct, got {self.powers!r}")
        object.__setattr__(self, "_powers", np.array(self.powers, dtype=np.float64))

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: ``[0, scale, powers]``, ``[BASIS_SIGMA, K]`` (slots ``BS_*``)."""
        return KernelData(prm=pack(0.0, self.scale, self._powers),
                          iprm=ipack(_k.BASIS_SIGMA, self.K))

    @classmethod
    def even(cls, K: int = 1, scale: float = 1.0) -> "SigmaBasis":
        """Even powers ``(2, 4, ..., 2K)``."""
        positive_int("SigmaBasis", "K", K)
        return cls(tuple(2 * k for k in range(1, K + 1)), scale)

    @property
    def K(self) -> int:
        return len(self.powers)

    def features(self, inp: BasisInputs) -> np.ndarray:
        return _sigma_eval(self, inp, _k.BASIS_FEATURES, "SigmaBasis.features")

    def grad_sigma(self, inp: BasisInputs, dsigma_dqdot=None) -> np.ndarray:
        """Analytic ∂φ/∂σ (``dsigma_dqdot`` is not used)."""
        return _sigma_eval(self, inp, _k.BASIS_GRAD_SIGMA, "SigmaBasis.grad_sigma")


BASIS_CLASSES = {"paper": PaperBasis, "sigma": SigmaBasis}


@dataclass(frozen=True)
class SigmaBasisShorthand(Params):
    """``[learner] basis_options`` of ``basis = "sigma"`` that is no field of
    :class:`SigmaBasis`: ``K`` builds the even powers (:meth:`SigmaBasis.even`)."""
    K: int = param(1, check=Range(1, 64), doc="K even powers: powers = [2, 4, ..., 2K] "
                   "(instead of powers)")


#: basis kind -> the declarations of its ``basis_options`` keys
BASIS_OPTIONS_PARAMS = {"paper": (PaperBasis,), "sigma": (SigmaBasis, SigmaBasisShorthand)}


def make_basis(kind: str = "paper", **kw):
    """Build a basis: ``make_basis('paper', eps=1e-3)``,
    ``make_basis('sigma', K=3)`` (even powers), ``make_basis('sigma', powers=(2, 4))``."""
    choice("make_basis", "kind", kind, tuple(BASIS_CLASSES))
    try:
        if kind == "sigma" and "K" in kw:
            if "powers" in kw:
                raise ParameterError("make_basis('sigma'): give K or powers, not both")
            return SigmaBasis.even(kw.pop("K"), **kw)
        if kind == "sigma" and "powers" in kw:
            kw["powers"] = tuple(kw["powers"])
        return BASIS_CLASSES[kind](**kw)
    except TypeError as exc:
        raise ParameterError(f"make_basis({kind!r}): {exc}") from None
