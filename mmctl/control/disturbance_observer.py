"""A nonlinear disturbance observer for the computed-torque inner loop (R-11 of
docs/reproduction.md; not in the paper).

With the inverse-dynamics feed-forward (R-6) the command is τ = M(q) u + C q̇ + G and
the closed loop the controller acts on is q̈ = u + a, where the acceleration a lumps
everything the nominal model does not predict: the disturbance Γ, the actuator
fault (eq. 4: M⁻¹(τ_applied − τ_cmd)), the plant's model error and friction (R-9). Chen et al.
(2000, "A nonlinear disturbance observer for robotic manipulators", IEEE TIE 47(4))
estimate it without differentiating q̇; in acceleration units (their L(q) = K M⁻¹(q)):

    â = z + K q̇,        ż = −K (z + K q̇ + u_eff),                       (R-11)

so that dâ/dt = K (a − â): a first-order filter of bandwidth K (1/s) on the true
lumped acceleration. ``u_eff`` is the acceleration the nominal model predicts from
the torque actually commanded: u − â plus M⁻¹(τ_clamped − τ_cmd) on joints the
actuators saturate (R-7), so a clamped command is not read as a disturbance (no
wind-up). The stack's command becomes u − â. With the engine's explicit Euler step
the discrete estimate is exactly â_{k+1} = â_k + K dt (a_k − â_k), stable for
K dt < 2; the scenario check asks K dt <= 0.5.

``bandwidth = 0`` (the default) is off and changes no bit of a run.
"""
from __future__ import annotations

from dataclasses import dataclass

from .. import _jit
from . import step_kernels as _cs

# dob_advance calls step_kernels' minv_entry
_jit.cache_depends_on(__file__, _cs.__file__)

from .._jit import njit  # noqa: E402  (after the dependency registration)
import numpy as np  # noqa: E402

from .._kdata import KernelData, Layout, ipack  # noqa: E402
from .._params import Params, between, pack_params, param, slots  # noqa: E402
from ..errors import ParameterError  # noqa: E402
from .step_kernels import minv_entry  # noqa: E402

__all__ = ["DisturbanceObserverParams", "DisturbanceObserver", "DOB_K", "IDOB_LAW",
           "DOB_OFF", "DOB_ON", "MAX_BANDWIDTH_DT", "dob_correct", "dob_advance",
           "dob_integrate"]

#: the largest K dt the scenario check accepts (the Euler filter is stable below 2)
MAX_BANDWIDTH_DT = 0.5


@dataclass(frozen=True)
class DisturbanceObserverParams(Params):
    """``bandwidth`` K (1/s, >= 0): the observer's first-order bandwidth; 0 = off."""
    bandwidth: float = param(0.0, check=between(0.0, 1e6), unit="1/s",
                             doc="K of â = z + K q̇, ż = −K(z + K q̇ + u_eff) (R-11); 0 = off")


# kernel-data slots: float [K] (the declared parameter), int [law (DOB_OFF, DOB_ON)]
(DOB_K,) = slots(DisturbanceObserverParams)("bandwidth")
(IDOB_LAW,) = Layout("disturbance observer int", ("law",))("law")
DOB_OFF, DOB_ON = Layout("disturbance observer laws", ("off", "on"))("off", "on")


class DisturbanceObserver:
    """The observer of eq. R-11 over the formation's joints; its state is z (n, N)."""

    def __init__(self, params: DisturbanceObserverParams, inner_loop: bool = True):
        """``inner_loop``: whether the command is the computed-torque loop (R-6), the
        only loop the observer acts on (its law is off otherwise)."""
        if not isinstance(params, DisturbanceObserverParams):
            raise ParameterError(f"DisturbanceObserver.params must be "
                                 f"DisturbanceObserverParams, got {params!r}")
        self.params = params
        self.inner_loop = bool(inner_loop)

    @property
    def K(self) -> float:
        return float(self.params.bandwidth)

    @property
    def active(self) -> bool:
        return self.K > 0.0

    def initial_state(self, dq0) -> np.ndarray:
        """z(0) = −K q̇(0), so that â(0) = 0."""
        return -self.K * np.asarray(dq0, dtype=float)

    def estimate(self, z, dq) -> np.ndarray:
        """â = z + K q̇ (rad/s²)."""
        return np.asarray(z, dtype=float) + self.K * np.asarray(dq, dtype=float)

    def derivative(self, z, dq, u_eff) -> np.ndarray:
        """ż = −K (z + K q̇ + u_eff)."""
        return -self.K * (self.estimate(z, dq) + np.asarray(u_eff, dtype=float))

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: float ``[K]`` (``DOB_K``), int ``[law]`` (``IDOB_LAW``: on when
        active on the computed-torque loop); the state z is a row of the engine's
        integrated states."""
        on = self.active and self.inner_loop
        return KernelData(prm=pack_params(self.params), iprm=ipack(DOB_ON if on else DOB_OFF))


@njit
def dob_estimate(seg, z, dq, out):
    """â = z + K q̇ into ``out`` (flat over joints)."""
    K = seg[DOB_K]
    for j in range(out.shape[0]):
        out[j] = z[j] + K * dq[j]


@njit
def dob_rate(seg, ahat, u_eff, out):
    """ż = −K (â + u_eff) into ``out`` (â from :func:`dob_estimate`)."""
    K = seg[DOB_K]
    for j in range(out.shape[0]):
        out[j] = -K * (ahat[j] + u_eff[j])


@njit
def dob_correct(seg, iseg, z, dq, u, ahat, u_eff):
    """The stack's command corrected by the estimate (R-11): on, â = z + K q̇ and
    ``u_eff`` = u − â; off, ``u_eff`` = u."""
    m = u.shape[0]
    if iseg[IDOB_LAW] == DOB_ON:
        dob_estimate(seg, z, dq, ahat)
        for j in range(m):
            u_eff[j] = u[j] - ahat[j]
        return
    for j in range(m):
        u_eff[j] = u[j]


@njit
def dob_advance(seg, iseg, Minv, tau_u, tau_c, nsat, ahat, u_eff, zdot, n, N):
    """The observer's rate (R-11), on: ``u_eff`` += M⁻¹ (τ_c − τ_u) where the actuators
    limited the command ``tau_u`` to ``tau_c`` (``nsat`` > 0: a clamped command is not
    read as a disturbance), then ż = −K (â + u_eff). Off: nothing."""
    if iseg[IDOB_LAW] != DOB_ON:
        return
    if nsat > 0:
        for i in range(n):
            for a in range(N):
                j = i * N + a
                acc = 0.0
                for b in range(N):
                    jb = i * N + b
                    acc += minv_entry(Minv, j, jb, a, b, N) * (tau_c[jb] - tau_u[jb])
                u_eff[j] += acc
    dob_rate(seg, ahat, u_eff, zdot)


@njit
def dob_integrate(iseg, dt, z, zdot):
    """Explicit Euler of z over one period (on; off: z is left as it is)."""
    if iseg[IDOB_LAW] != DOB_ON:
        return
    for j in range(z.shape[0]):
        z[j] = z[j] + dt * zdot[j]
