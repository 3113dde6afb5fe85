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

import numpy as np

from .._jit import njit
from .._kdata import KernelData, ipack
from .._params import Params, between, pack_params, param, slots
from ..errors import ParameterError

__all__ = ["DisturbanceObserverParams", "DisturbanceObserver", "DOB_K", "IDOB_ACTIVE",
           "MAX_BANDWIDTH_DT"]

#: the largest K dt the scenario check accepts (the Euler filter is stable below 2)
MAX_BANDWIDTH_DT = 0.5


@dataclass(frozen=True)
class DisturbanceObserverParams(Params):
    """``bandwidth`` K (1/s, >= 0): the observer's first-order bandwidth; 0 = off."""
    bandwidth: float = param(0.0, check=between(0.0, 1e6), unit="1/s",
                             doc="K of â = z + K q̇, ż = −K(z + K q̇ + u_eff) (R-11); 0 = off")


# kernel-data slots: float [K] (the declared parameter), int [active]
(DOB_K,) = slots(DisturbanceObserverParams)("bandwidth")
IDOB_ACTIVE = 0


class DisturbanceObserver:
    """The observer of eq. R-11 over the formation's joints; its state is z (n, N)."""

    def __init__(self, params: DisturbanceObserverParams):
        if not isinstance(params, DisturbanceObserverParams):
            raise ParameterError(f"DisturbanceObserver.params must be "
                                 f"DisturbanceObserverParams, got {params!r}")
        self.params = params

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
        """Kernel data: float ``[K]`` (``DOB_K``), int ``[active]`` (``IDOB_ACTIVE``);
        the state z is a row of the engine's integrated states."""
        return KernelData(prm=pack_params(self.params), iprm=ipack(int(self.active)))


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
