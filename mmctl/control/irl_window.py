"""The integral-RL window of the critic learners (eq. 34) and their replay stack
(eq. 35): the sampled history of σ, N(σ, τ), φ over Tw and the window's residual data,
in four arrays the kernels (:func:`mmctl.control.irl_kernels.irl_record`,
``learner_update``) update in place."""
from __future__ import annotations

import numpy as np

from .._checks import positive
from .._jit import flat
from ..errors import ParameterError
from . import irl_kernels as _irl

__all__ = ["IRLWindow"]


class IRLWindow:
    """Ring buffers of t, σ, N(σ, τ), φ over the window Tw and the window's residual
    data (∫, Δσ, Δφ) of eq. 34; plus an optional FIFO replay stack of L such data.

    The state lives in four preallocated arrays that the kernels
    (:func:`mmctl.control.irl_kernels.irl_record`, ``learner_update``) update in place
    (joints flattened, m = n*N, padded to mp >= m with zeros that the views below leave
    out): ``ring`` (2+K, cap, mp) the samples' σ, N, φ; ``wd`` (1+L, 4+K, mp) the
    window's (∫, Δσ, p, (1 + ΔφᵀΔφ)², Δφ) in row 0 and the replay
    samples in rows 1..; ``ist`` / ``fst`` the counters and the sample times (layouts
    ``mmctl.control.irl_kernels.IW`` / ``FW``). The fused simulation step updates the
    same arrays, so a learner's history is the same whichever engine path ran.
    """

    def __init__(self, shape, dt, K, Tw, w, lam, Q, R, L=0, sample_period=None, owner=""):
        positive(owner, "dt", dt)
        if Tw < dt * (1.0 - 1e-9):
            raise ParameterError(f"{owner}: Tw (= {Tw!r}) must be >= the step dt (= {dt!r})")
        self.shape = tuple(int(k) for k in shape)
        self.dt, self.K = float(dt), int(K)
        self.w, self.lam, self.Q, self.R = float(w), float(lam), float(Q), float(R)
        self.M = max(1, int(round(Tw / dt)))
        self.cap = self.M + 1
        self.tol = 1e-6 * self.dt
        n, N = self.shape
        self.m = n * N
        self.L = int(L)
        self.period = sample_period
        self.ring, self.wd, self.ist, self.fst = _irl.new_window_state(
            self.m, self.K, self.cap, self.L, self.L > 0 and sample_period is not None,
            self.dt, self.tol, self.w, self.lam, self.Q, self.R, sample_period)

    def reset(self) -> None:
        _irl.irl_reset(self.ist, self.fst, self.wd)

    def reset_window(self) -> None:
        _irl.irl_reset_window(self.ist, self.fst, self.wd)

    # -- state views
    count = property(lambda self: int(self.ist[_irl.IW_COUNT]))
    head = property(lambda self: int(self.ist[_irl.IW_HEAD]))
    ready = property(lambda self: bool(self.ist[_irl.IW_READY]))
    r_count = property(lambda self: int(self.ist[_irl.IW_RCOUNT]))

    def _nn(self, a: np.ndarray) -> np.ndarray:
        return a.reshape(self.shape + a.shape[1:])

    @property
    def I(self) -> np.ndarray:                       # noqa: E743 (eq. 34's integral)
        return self._nn(self.wd[0, _irl.WD_I, :self.m].copy())

    @property
    def dsig(self) -> np.ndarray:
        return self._nn(self.wd[0, _irl.WD_DSIG, :self.m].copy())

    @property
    def dphi(self) -> np.ndarray:
        return self._nn(self.wd[0, _irl.WD_DPHI:, :self.m].T.copy())

    @property
    def residual(self) -> np.ndarray:
        """p of the last :func:`learner_update` (n, N)."""
        return self._nn(self.wd[0, _irl.WD_P, :self.m].copy())

    # -- recording
    def record(self, t, sigma, tau, phi) -> None:
        n, N = self.shape
        _irl.irl_record(float(t), flat(sigma, self.shape), flat(tau, self.shape),
                      flat(phi, self.shape + (self.K,)).reshape(self.m, self.K),
                      self.ring, self.wd, self.ist, self.fst)

    def update(self, kind: int, t, sigma, tau, phi, theta, p0: float, pa: float) -> np.ndarray:
        """Record the sample and return θ̂̇ (n, N, n_weights) (kernel learner_update)."""
        nw = theta.shape[-1]
        out = np.empty((self.m, nw))
        _irl.learner_update(kind, float(t), flat(sigma, self.shape), flat(tau, self.shape),
                          flat(phi, self.shape + (self.K,)).reshape(self.m, self.K),
                          flat(theta, theta.shape).reshape(self.m, nw),
                          self.ring, self.wd, self.ist, self.fst, float(p0), float(pa), out)
        return out.reshape(self.shape + (nw,))

    # -- inspection
    def replay_arrays(self):
        """Views (∫_l, Δσ_l, Δφ_l) of the stored samples, (count, n, N[, K])."""
        c = self.r_count
        rows = self.wd[1:1 + c, :, :self.m]
        return (rows[:, _irl.WD_I].reshape((c,) + self.shape),
                rows[:, _irl.WD_DSIG].reshape((c,) + self.shape),
                rows[:, _irl.WD_DPHI:].transpose(0, 2, 1).reshape((c,) + self.shape + (self.K,)))

    def replay_residuals(self) -> np.ndarray:
        """p_l of the last update, (count, n, N)."""
        c = self.r_count
        return self.wd[1:1 + c, _irl.WD_P, :self.m].reshape((c,) + self.shape).copy()


