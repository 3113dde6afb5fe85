"""Quantised prescribed performance control, QPPC (paper eqs. 13-19).

docs/equations.md §4::

    E  = q − q̂,   Ė = q̇ − q̂̇                                           (10)
    Et = (2/π) arctan(E)                                                  (12)
    β(t) = (β0 − β∞) ((Ta − t)/Ta)² + β∞   (t < Ta),   β∞   (t ≥ Ta)       (14)
    β̇(t) = −(2/Ta)(β0 − β∞)(Ta − t)/Ta    (t < Ta),   0    (t ≥ Ta)       (15)
    Z  = tan(π Et / (2β)) = tan(arctan(E)/β)                               (16)
    Ż  = r Ė − R                                                           (19)
    r  = sec²(arctan(E)/β) / (β (1 + E²)),
    R  = sec²(arctan(E)/β) · arctan(E) · β̇ / β²

While β ≥ 1 every E is admissible; once β < 1 the transform requires
``|arctan E| < π β / 2`` (``|E| < tan(π β / 2)``, eqs. 17-18). Leaving that domain
raises :class:`mmctl.errors.DomainError`.

β is a scalar function of time shared by all arms and joints (the paper's β_{i,s}
have common parameters in Table 3: β0 = 10, β∞ = 0.5, Ta = 20 s).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._checks import finite
from .._jit import flat
from .._kdata import KernelData
from .._params import pack_params
from ..errors import DomainError, ParameterError
from . import kernels as _k
from .params import QPPC_EDGES, QPPCParams

__all__ = ["QPPCParams", "QPPC", "QPPCOutput", "DOMAIN_MARGIN", "QPPC_EDGES"]

#: the transform is declared out of its domain when |arctan(E)|/β >= π/2 − DOMAIN_MARGIN
#: (keeps tan(arctan(E)/β) <= ~1/DOMAIN_MARGIN = 1e9, finite and usable)
DOMAIN_MARGIN = 1e-9


class QPPCOutput(NamedTuple):
    """Result of :meth:`QPPC.transform`: Z, Ż, r, R as (n, N) arrays; β, β̇ scalars."""

    Z: np.ndarray
    Zdot: np.ndarray
    r: np.ndarray
    R: np.ndarray
    beta: float
    beta_dot: float


class QPPC:
    """Performance function β(t) and error transform Z = tan(arctan(E)/β) (eqs. 13-19)."""

    def __init__(self, params: QPPCParams):
        if not isinstance(params, QPPCParams):
            raise ParameterError(f"QPPC.params must be QPPCParams, got {params!r}")
        self.params = params

    # ----------------------------------------------------------- performance function

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: the declared parameters (:func:`~mmctl._params.pack_params`:
        ``[beta0, beta_inf, Ta, edge margin (0 = stop)]``, slots
        ``mmctl.control.step_kernels.QP_*``)."""
        return KernelData(prm=pack_params(self.params))

    @property
    def edge_value(self) -> float:
        """The kernels' edge argument: 0 (stop) or the saturation margin."""
        p = self.params
        return float(p.edge_margin) if p.edge == "saturate" else 0.0

    def beta(self, t: float) -> float:
        """β(t), eq. 14 (continuous, with continuous derivative, at t = Ta)."""
        return self._scalars(t)[0]

    def beta_dot(self, t: float) -> float:
        """β̇(t), eq. 15."""
        return self._scalars(t)[1]

    def beta_ddot(self, t: float) -> float:
        """β̈(t) = 2 (β0 − β∞)/Ta² for t < Ta, 0 after (jumps at Ta)."""
        return self._scalars(t)[2]

    def envelope(self, t: float) -> float:
        """Bound on |E| (eqs. 17-18): tan(π β/2) if β < 1, else ``inf``."""
        return self._scalars(t)[3]

    def _scalars(self, t: float) -> tuple[float, float, float, float]:
        """(β, β̇, β̈, envelope) at t (:func:`mmctl.control.kernels.qppc_beta`)."""
        p = self.params
        return _k.qppc_beta(float(t), float(p.beta0), float(p.beta_inf), float(p.Ta))

    # ---------------------------------------------------------------------- transform
    def _angle(self, E: np.ndarray, t: float, beta: float) -> tuple[np.ndarray, np.ndarray]:
        a = np.arctan(E)
        u = a / beta
        bad = ~np.isfinite(E) | (np.abs(u) >= math.pi / 2.0 - DOMAIN_MARGIN)
        if np.any(bad):
            idx = tuple(int(k) for k in np.argwhere(bad)[0]) if E.ndim else ()
            raise self._domain_error(E, t, beta, idx)
        return a, u

    def _domain_error(self, E: np.ndarray, t: float, beta: float, idx: tuple) -> DomainError:
        """The DomainError for entry ``idx`` of E (first offending entry, row-major)."""
        if E.ndim >= 2:
            arm, joint = idx[0], idx[1]
        elif E.ndim == 1:
            arm, joint = None, idx[0]
        else:
            arm = joint = None
        val = float(E[idx])
        where = f"arm index {arm}, joint index {joint}"
        return DomainError(
            f"QPPC transform left its domain at t = {t:.6g} s ({where}, 0-based): "
            f"E = {val:.6g}, |arctan E| = {abs(math.atan(val)) if math.isfinite(val) else val:.6g} "
            f">= pi*beta/2 = {math.pi * beta / 2:.6g} (beta = {beta:.6g}; "
            f"|E| must stay below {self.envelope(t):.6g})",
            arm=arm, joint=joint, time=float(t), quantity="E", value=val)

    def transform(self, E: np.ndarray, Edot: np.ndarray, t: float) -> QPPCOutput:
        """Z (eq. 16), Ż = r Ė − R and r, R (eq. 19) for errors E, Ė of shape (n, N).

        ``Edot`` is Ė = q̇ − q̂̇ (not e = q̇ − v). Raises
        :class:`mmctl.errors.DomainError` (``arm``, ``joint``: first offending entry,
        0-based; ``time``; ``quantity='E'``; ``value``) if some
        ``|arctan E| >= π β(t)/2`` (to within :data:`DOMAIN_MARGIN`) or E is not finite.
        """
        finite("QPPC", "t", t)
        E = np.asarray(E, dtype=float)
        beta, beta_dot, _, _ = self._scalars(t)
        shape = E.shape
        Ef = flat(E, shape)
        out = np.empty((4, Ef.shape[0]))
        bad = _k.qppc_transform(Ef, flat(Edot, shape), beta, beta_dot,
                                out[0], out[1], out[2], out[3], self.edge_value)
        if bad >= 0:
            raise self._domain_error(E, t, beta, tuple(int(i) for i in np.unravel_index(bad, shape)))
        Z, Zdot, r, R = (x.reshape(shape) for x in out)
        return QPPCOutput(Z=Z, Zdot=Zdot, r=r, R=R, beta=beta, beta_dot=beta_dot)

    def rate_terms(self, E: np.ndarray, Edot: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(ṙ, Ṙ), the time derivatives of r and R of eq. 19 along E(t), so that
        Z̈ = ṙ Ė + r Ë − Ṙ (they enter f of eq. 21). Not used by the control law.

        With u = arctan(E)/β, S = sec² u, u̇ = Ė/(β(1+E²)) − arctan(E) β̇/β²,
        Ṡ = 2 S tan(u) u̇::

            ṙ = Ṡ/(β(1+E²)) − S (β̇ (1+E²) + 2 β E Ė) / (β (1+E²))²
            Ṙ = (Ṡ a + S ȧ) β̇/β² + S a (β̈/β² − 2 β̇²/β³),   a = arctan E, ȧ = Ė/(1+E²)

        (β̈ jumps at Ta; at t ≥ Ta the one-sided value 0 is used.)
        """
        finite("QPPC", "t", t)
        E = np.asarray(E, dtype=float)
        Edot = np.asarray(Edot, dtype=float)
        beta, bd, bdd = self.beta(t), self.beta_dot(t), self.beta_ddot(t)
        a, u = self._angle(E, t, beta)
        Z = np.tan(u)
        S = 1.0 + Z * Z
        w = 1.0 + E * E
        adot = Edot / w
        udot = adot / beta - a * bd / beta ** 2
        Sdot = 2.0 * S * Z * udot
        r_dot = Sdot / (beta * w) - S * (bd * w + beta * 2.0 * E * Edot) / (beta * w) ** 2
        R_dot = (Sdot * a + S * adot) * bd / beta ** 2 + S * a * (bdd / beta ** 2
                                                                 - 2.0 * bd ** 2 / beta ** 3)
        return r_dot, R_dot
