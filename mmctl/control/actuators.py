"""Actuator effort limits: saturation of the commanded torque with anti-windup
(R-7 of docs/reproduction.md; not in the paper).

The paper's law is unbounded; a real joint delivers at most its rated effort. With
``[actuators] saturate = true`` the command τ_cmd (feedback + feed-forward) is clamped
per joint at ``effort_scale`` times the URDF's ``<limit effort>`` (``ArmModel.effort_limit``;
its documented default where the URDF has none) before the actuator fault (eq. 4)
acts on it. While a joint is saturated the adaptive laws integrate conditionally
(:func:`mmctl.control.kernels.controller_antiwindup`): γ̂1, γ̂2 may only decrease,
the surface integral is frozen in the direction that pushes the command further
into the bound, θ̂ is frozen. ``antiwindup = false`` keeps the saturation only (for
the comparison of R-7).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._kdata import KernelData, ipack, pack
from ..errors import ParameterError

__all__ = ["ActuatorParams", "Actuators"]


@dataclass(frozen=True)
class ActuatorParams:
    """``saturate``: clamp the command at the limits; ``effort_scale`` (> 0): the
    fraction of the URDF effort limit allowed; ``antiwindup``: conditional
    integration while saturated."""
    saturate: bool = False
    effort_scale: float = 1.0
    antiwindup: bool = True

    def __post_init__(self):
        for name in ("saturate", "antiwindup"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"ActuatorParams.{name} must be true or false, "
                                     f"got {getattr(self, name)!r}")
        x = self.effort_scale
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not 0.0 < x <= 100.0:
            raise ParameterError(f"ActuatorParams.effort_scale must be a number in (0, 100], "
                                 f"got {x!r}")


class Actuators:
    """The formation's actuators: per-joint limits (n, N) = effort_scale × the arms'
    effort limits."""

    def __init__(self, params: ActuatorParams, effort_limit):
        if not isinstance(params, ActuatorParams):
            raise ParameterError(f"Actuators.params must be ActuatorParams, got {params!r}")
        self.params = params
        self.limit = float(params.effort_scale) * np.asarray(effort_limit, dtype=float)
        if not np.all(np.isfinite(self.limit)) or np.any(self.limit <= 0):
            raise ParameterError("Actuators: every joint's effort limit must be finite and > 0")

    @classmethod
    def for_arms(cls, params: ActuatorParams, arms) -> "Actuators":
        return cls(params, np.stack([a.effort_limit for a in arms]))

    @property
    def saturate(self) -> bool:
        return bool(self.params.saturate)

    def apply(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(clamped τ, side (+1 upper, −1 lower, 0 free)) of a command (n, N)."""
        tau = np.asarray(tau, dtype=float)
        if not self.saturate:
            return tau.copy(), np.zeros_like(tau)
        out = np.clip(tau, -self.limit, self.limit)
        side = np.where(tau > self.limit, 1.0, np.where(tau < -self.limit, -1.0, 0.0))
        return out, side

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: int ``[saturate, antiwindup]``, float ``[limit (m)]``
        (``mmctl.control.kernels.IAC_*, AC_*``)."""
        p = self.params
        return KernelData(prm=pack(self.limit), iprm=ipack(int(p.saturate), int(p.antiwindup)))
