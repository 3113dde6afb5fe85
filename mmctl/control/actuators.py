"""Actuator effort limits: saturation of the commanded torque with anti-windup
(R-7 of docs/reproduction.md; not in the paper).

The paper's law is unbounded; a real joint delivers at most its rated effort. With
``[actuators] saturate = true`` the command τ_cmd (feedback + feed-forward) is clamped
per joint at ``effort_scale`` times the URDF's ``<limit effort>`` (``ArmModel.effort_limit``;
its documented default where the URDF has none) before the actuator fault (eq. 4)
acts on it. While a joint is saturated the adaptive laws integrate conditionally
(:func:`mmctl.control.step_kernels.controller_antiwindup`): γ̂1, γ̂2 may only decrease,
the surface integral is frozen in the direction that pushes the command further
into the bound, θ̂ is frozen. ``antiwindup = false`` keeps the saturation only (for
the comparison of R-7).

``mode``: ``"clamp"`` clamps each joint on its own; ``"scale"`` (R-12) scales the
feedback part of an arm's command by one factor α ∈ [0, 1] so that every joint fits
(τ = τ_ff + α (τ_cmd − τ_ff)): the arm's acceleration command keeps its direction, where
a per-joint clamp turns it and lets a saturated joint's coupling drive its neighbours
(:func:`mmctl.control.step_kernels.actuator_scale`; the anti-windup then acts on every joint
of the scaled arm). A joint whose feed-forward alone exceeds its limit is clamped.
"""
from __future__ import annotations

import numpy as np

from .._kdata import KernelData, ipack, pack
from .._params import ipack_params
from ..errors import ParameterError
from . import step_kernels as _cs
from .params import ACTUATOR_MODES, ActuatorParams

__all__ = ["ActuatorParams", "Actuators", "ACTUATOR_MODES"]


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

    def apply(self, tau: np.ndarray, ff: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """(limited τ, side (+1 / −1: cut upwards / downwards, 0 free)) of a command
        (n, N); ``ff`` (n, N): its feed-forward part, kept by ``mode = "scale"``. The
        engine's own kernel (:func:`~mmctl.control.step_kernels.actuators_limit`) on a
        copy."""
        tau = np.asarray(tau, dtype=float)
        n, N = tau.shape
        out = np.empty(n * N)
        side = np.zeros(n * N)
        kd = self.kernel_data()
        ffv = np.zeros(n * N) if ff is None else \
            np.ascontiguousarray(np.broadcast_to(np.asarray(ff, dtype=float), tau.shape)
                                 ).reshape(-1).copy()
        _cs.actuators_limit(kd.prm, kd.iprm, np.ascontiguousarray(tau).reshape(-1).copy(),
                            ffv, N, side, out)
        return out.reshape(n, N), side.reshape(n, N)

    @property
    def law(self) -> int:
        """The law code (``mmctl.control.step_kernels.AC_LAW_*``): off unless
        ``saturate``, else the ``mode``."""
        return _cs.AC_LAWS.off if not self.saturate else getattr(_cs.AC_LAWS, self.params.mode)

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: int ``[saturate, antiwindup, mode, law]``, float ``[limit (m)]``
        (``mmctl.control.step_kernels.IAC_*, AC_*``: the declared int parameters,
        :func:`~mmctl._params.ipack_params`, mode in ACTUATOR_MODES order, then the law
        code :attr:`law` the kernel selects by)."""
        return KernelData(prm=pack(self.limit),
                          iprm=ipack(ipack_params(self.params), self.law))
