"""The plant mmctl's engine integrates, as a :class:`~mmctl.plants.Plant`.

Semi-implicit Euler exactly as :func:`mmctl.sim.kernels.formation_step` does it: per
step one ABA on the combined :class:`~mmctl.models.Formation` at the free torque
Γ(t) − G (Convention.WORLD) and M⁻¹ from the same factorisation, then per arm block
``q̈ = q̈_free + M⁻¹ τ_applied`` (ABA is affine in τ; M⁻¹'s block read from its upper
triangle as the kernel reads it), ``q̇ += dt q̈``, ``q += dt q̇``. With
``integrator="rk4"``: four ABA calls under the held τ_applied, Γ evaluated at the
stage times (t, t + dt/2, t + dt/2, t + dt), as the engine's ``_rk4_plant``.
"""
from __future__ import annotations

import numpy as np

from .base import Plant

__all__ = ["PinocchioPlant"]


class PinocchioPlant(Plant):
    """mmctl's own plant (module docstring); arguments as :class:`Plant`."""

    def _reset(self, q0, dq0):
        self._q = q0.reshape(-1).copy()
        self._dq = dq0.reshape(-1).copy()

    def state(self):
        return self._q.reshape(self._shape).copy(), self._dq.reshape(self._shape).copy()

    def _advance(self, t, tau_a):
        f = self.formation
        if self.integrator == "semi-implicit-euler":
            free = (self.gamma(t) + self.gravity_torque).reshape(-1)
            ddq0, Minv = f.aba_minv(self._q, self._dq, np.ascontiguousarray(free))
            blocks = np.take(Minv, f._sym_blk)                     # (n, N, N), upper triangle
            ddq = ddq0.reshape(self._shape) + np.einsum("iab,ib->ia", blocks, tau_a)
            self._dq = self._dq + self._dt * ddq.reshape(-1)
            self._q = self._q + self._dt * self._dq
        else:
            dt, shape = self._dt, self._shape
            q, dq = self._q.reshape(shape), self._dq.reshape(shape)

            def fn(tt, qq, vv):
                return vv, f.forward_dynamics(qq, vv, tau_a + self.gamma(tt))
            k1q, k1v = fn(t, q, dq)
            k2q, k2v = fn(t + dt / 2, q + dt / 2 * k1q, dq + dt / 2 * k1v)
            k3q, k3v = fn(t + dt / 2, q + dt / 2 * k2q, dq + dt / 2 * k2v)
            k4q, k4v = fn(t + dt, q + dt * k3q, dq + dt * k3v)
            self._q = (q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)).reshape(-1)
            self._dq = (dq + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)).reshape(-1)
        return self.state()
