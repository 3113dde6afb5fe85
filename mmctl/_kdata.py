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

A segment's slots that are not declared parameters (codes, sizes, state rows, a
workspace's rows, a law's enumeration) are named by a :class:`Layout`: the order is
written once, as a tuple of names, and a kernel module reads the numbers by name::

    ISF = Layout("surface int", ("kind", "uses_qppc", "case_qppc"))
    ISF_KIND, ISF_USES_QPPC, ISF_CASE_QPPC = ISF("kind", "uses_qppc", "case_qppc")

(plain int globals: compile-time constants for numba; unpacked by name, so a
reordering of the declaration moves every reader with it).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["KernelData", "Arena", "Layout", "pack", "ipack"]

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


class Layout:
    """Named slots, rows or codes whose order is declared once (see the module
    docstring). ``entries``: names, or ``(name, count)`` for a block of ``count``
    consecutive rows (the next name starts after it); ``start``: the first index.
    ``L.name`` / ``L("a", "b")``: the index (indices) by name; ``L.size``: one past
    the last index; ``L.span("name")``: (first, count); ``L.names``: the names in
    order."""

    #: the attributes a name would hide (``L.size`` must stay the size); refused as names
    RESERVED = ("names", "size", "span")
    #: how a missing name is reported: "Layout <owner> has no 'x' (declared: ...)"
    _MISSING = "Layout {owner} has no {name!r} (declared: {names})"

    def __init__(self, owner: str, entries, start: int = 0):
        self._owner = owner
        index, counts, at = {}, {}, int(start)
        for e in entries:
            name, count = (e, 1) if isinstance(e, str) else (str(e[0]), int(e[1]))
            if name in index:
                raise ValueError(f"Layout {owner}: {name!r} is declared twice")
            if name in self.RESERVED or name.startswith("_"):
                raise ValueError(f"Layout {owner}: {name!r} would hide an attribute of the "
                                 f"layout (reserved: {', '.join(self.RESERVED)}, and names "
                                 f"starting with '_')")
            if count < 0:
                raise ValueError(f"Layout {owner}: {name!r} has a negative count {count}")
            index[name], counts[name] = at, count
            at += count
        self._index, self._counts = index, counts
        self.names = tuple(index)
        self.size = at

    def __getattr__(self, name: str) -> int:
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self._index[name]
        except KeyError:
            raise AttributeError(self._MISSING.format(
                owner=self._owner, name=name, names=", ".join(self.names) or "none")) from None

    def __call__(self, *names: str) -> tuple[int, ...]:
        return tuple(getattr(self, n) for n in names)

    def span(self, name: str) -> tuple[int, int]:
        return getattr(self, name), self._counts[name]

    def __len__(self) -> int:
        return len(self.names)

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({self._owner}: "
                f"{', '.join(f'{n}={i}' for n, i in self._index.items())})")
