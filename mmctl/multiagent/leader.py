"""Leader trajectory (Section 4.1, Table 3).

The observer (eqs. 6-8) needs the leader's position ``q_L``, velocity ``v_0``,
acceleration ``h_0`` and jerk ``ḣ_0``; :class:`SinusoidLeader` gives all four
analytically.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .._checks import finite
from ..errors import ParameterError
from .._kdata import KernelData, pack
from .kernels import leader_calc

__all__ = ["LeaderSignal", "SinusoidLeader"]


class LeaderSignal(NamedTuple):
    """Leader data at one instant, each an (N,) array: q_L, v_0, h_0, ḣ_0 (eqs. 6-8)."""

    q: np.ndarray
    v: np.ndarray
    h: np.ndarray
    jerk: np.ndarray


def _vector(owner: str, name: str, value: Any) -> np.ndarray:
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{owner}.{name} must be a number or a 1-D array, got {value!r}") from exc
    if arr.ndim != 1 or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{owner}.{name} must be finite, scalar or 1-D, got {value!r}")
    return arr


class SinusoidLeader:
    """``q_L(t) = amplitude * sin(omega * t) + offset`` per joint (Table 3).

    Table 3: ``amplitude = 0.3``, ``omega = 0.08`` rad/s, ``offset = [0.2, -0.2]``
    (:meth:`table3`). ``amplitude`` and ``omega`` may be scalars or (N,) arrays;
    ``offset`` fixes N (a scalar offset gives N = len(amplitude) or 1).
    Derivatives are analytic: v = A w cos(w t), h = -A w^2 sin(w t),
    jerk = -A w^3 cos(w t).
    """

    def __init__(self, amplitude: Any = 0.3, omega: Any = 0.08, offset: Any = (0.2, -0.2)):
        a = _vector("SinusoidLeader", "amplitude", amplitude)
        w = _vector("SinusoidLeader", "omega", omega)
        c = _vector("SinusoidLeader", "offset", offset)
        try:
            a, w, c = np.broadcast_arrays(a, w, c)
        except ValueError as exc:
            raise ParameterError(
                f"SinusoidLeader: amplitude {a.shape}, omega {w.shape} and offset {c.shape} "
                "do not broadcast to one (N,) shape") from exc
        self.amplitude, self.omega, self.offset = (np.array(x) for x in (a, w, c))
        for x in (self.amplitude, self.omega, self.offset):
            x.setflags(write=False)
        self._kd = self.kernel_data()

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: ``[amplitude (N), omega (N), offset (N)]``
        (:func:`mmctl.multiagent.kernels.leader_calc`)."""
        return KernelData(prm=pack(self.amplitude, self.omega, self.offset))

    @classmethod
    def table3(cls) -> "SinusoidLeader":
        """The paper's leader: q_L = [0.3 sin(0.08 t) + 0.2, 0.3 sin(0.08 t) - 0.2]."""
        return cls(0.3, 0.08, (0.2, -0.2))

    @property
    def N(self) -> int:
        return self.offset.shape[0]

    def __call__(self, t: float) -> LeaderSignal:
        finite("SinusoidLeader", "t", t)
        out = np.empty((4, self.offset.shape[0]))
        leader_calc(self._kd.prm, float(t), out)
        return LeaderSignal(q=out[0], v=out[1], h=out[2], jerk=out[3])

    def __repr__(self) -> str:
        return (f"SinusoidLeader(amplitude={self.amplitude.tolist()}, omega={self.omega.tolist()}, "
                f"offset={self.offset.tolist()})")
