"""The external disturbance Γ(t) of eq. 1 as a component (Table 3: 0.25 sin 3t; a
phase, 0 by default, lets a Monte-Carlo study draw it)."""
from __future__ import annotations

import numpy as np

from .._kdata import KernelData, pack
from . import kernels as _k

__all__ = ["Disturbance"]


class Disturbance:
    """Γ_i(t) = amplitude sin(omega t + phase) + bias per arm and joint, from ``onset``
    on, on the selected arms (zero on the others and before the onset).

    ``amplitude``, ``bias``: (n, N) arrays (zeros on unselected arms); ``omega``,
    ``onset``, ``phase`` (rad, default 0: the paper's 0.25 sin 3t): scalars."""

    def __init__(self, amplitude, omega: float, bias, onset: float, phase: float = 0.0):
        self.amplitude = np.array(amplitude, dtype=float)
        self.bias = np.array(bias, dtype=float)
        self.omega = float(omega)
        self.onset = float(onset)
        self.phase = float(phase)
        self.shape = self.amplitude.shape
        self._kd = self.kernel_data()

    @classmethod
    def from_config(cls, d, n: int, N: int, per_joint) -> "Disturbance":
        """From a scenario's ``[disturbance]`` section; ``per_joint(values, what)``
        turns a TOML vector into an (N,) array."""
        arm_mask = np.ones((n, 1))
        if d.arms != "all":
            arm_mask[:] = 0.0
            arm_mask[[a - 1 for a in d.arms]] = 1.0
        return cls(arm_mask * per_joint(d.amplitude, "[disturbance] amplitude"), d.omega,
                   arm_mask * per_joint(d.bias, "[disturbance] bias"), d.onset, d.phase)

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: ``[omega, onset, amplitude (m), bias (m), phase]`` (``DS_*``; the
        phase last, at ``DS_AMP + 2 m``)."""
        return KernelData(prm=pack(self.omega, self.onset, self.amplitude, self.bias,
                                   self.phase))

    def __call__(self, t: float) -> np.ndarray:
        """Γ(t), (n, N)."""
        out = np.empty(self.amplitude.size)
        _k.disturbance_calc(self._kd.prm, float(t), out)
        return out.reshape(self.shape)
