"""Kernel data: how a component hands its parameters and state to the compiled step
(layer 0: imports nothing of mmctl).

In the spirit of Crocoddyl's ``createData()``, every component of the closed loop
(leader, observer, QPPC, sliding surface, basis, learner, compensator, faults,
disturbance, feed-forward, the controller's effort reading) has a method
``kernel_data(n, N, dt) -> KernelData``. The component decides what goes in it and
in which order; the *slots* are named by constants defined next to the component's
numba kernel (``mmctl.control.step_kernels.QP_BETA0`` ...), and only that kernel reads
them. The engine (:mod:`mmctl.sim.plan`) concatenates the components' segments into
its arenas and tells each component's kernel where its own segment starts; it never
looks inside one.

``KernelData`` fields:

* ``prm``: float64 parameters (1-D), the component's segment of the float arena;
* ``iprm``: int64 parameters and codes (1-D), its segment of the integer arena;
* ``state0``: the component's integrated state at t = 0, float64 ``(rows, m)``
  (m = n*N flat joints, ``j = i*N + s``), or an empty ``(0, m)`` array: the engine
  integrates these rows (explicit Euler unless the component says otherwise) and
  logs the ones the results format names;
* ``memory``: arrays the kernel updates in place that are not integrated (the
  learner's IRL window); passed to the kernel as they are.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["KernelData", "Arena", "pack", "ipack"]

_EMPTY_F = np.zeros(0)
_EMPTY_I = np.zeros(0, dtype=np.int64)


@dataclass
class KernelData:
    """One component's packed parameters and state (see the module docstring)."""
    prm: np.ndarray = field(default_factory=lambda: _EMPTY_F.copy())
    iprm: np.ndarray = field(default_factory=lambda: _EMPTY_I.copy())
    state0: np.ndarray | None = None
    memory: tuple = ()

    def __post_init__(self):
        self.prm = np.ascontiguousarray(np.atleast_1d(np.asarray(self.prm, dtype=np.float64)))
        self.iprm = np.ascontiguousarray(np.atleast_1d(np.asarray(self.iprm, dtype=np.int64)))
        if self.prm.ndim != 1 or self.iprm.ndim != 1:
            raise ValueError("KernelData.prm and .iprm must be 1-D")
        if self.state0 is not None:
            self.state0 = np.ascontiguousarray(np.asarray(self.state0, dtype=np.float64))
            if self.state0.ndim != 2:
                raise ValueError("KernelData.state0 must be (rows, m)")

    @property
    def state_rows(self) -> int:
        return 0 if self.state0 is None else int(self.state0.shape[0])


def pack(*values) -> np.ndarray:
    """Concatenate scalars and arrays (raveled) into one float64 vector."""
    parts = [np.atleast_1d(np.asarray(v, dtype=np.float64)).ravel() for v in values]
    return np.concatenate(parts) if parts else _EMPTY_F.copy()


def ipack(*values) -> np.ndarray:
    """Concatenate integers and integer arrays (raveled) into one int64 vector."""
    parts = [np.atleast_1d(np.asarray(v, dtype=np.int64)).ravel() for v in values]
    return np.concatenate(parts) if parts else _EMPTY_I.copy()


class Arena:
    """Concatenates named segments into one array and remembers where each starts."""

    def __init__(self, dtype):
        self.dtype = dtype
        self.parts: list[np.ndarray] = []
        self.offsets: dict[str, tuple[int, int]] = {}
        self.size = 0

    def add(self, name: str, values: np.ndarray) -> int:
        a = np.asarray(values, dtype=self.dtype).ravel()
        off = self.size
        self.parts.append(a)
        self.offsets[name] = (off, a.size)
        self.size += a.size
        return off

    def array(self, pad: int = 1) -> np.ndarray:
        return np.concatenate(self.parts + [np.zeros(pad, dtype=self.dtype)])
