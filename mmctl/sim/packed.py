"""The compiled steps' fixed arrays as one argument: a table of (address, shape).

A call from Python into a numba function unboxes every array argument (type check,
reference count, the array struct): about 0.05-0.1 µs each, ~1.5 µs for the fused
step's 19 fixed arrays, a sizeable part of a 7-arm step (benchmarks/README.md, issue
18). The arrays of a run never change identity (every write is in place), so the loop
passes them once, as an int64 table ``T`` of rows ``(address, d0, d1, d2)`` (one row per
argument, in the kernel's order), and the kernels here rebuild each array from its row
(``numba.carray``: no copy, no allocation) before calling the step with the arrays that
do change every call (Pinocchio's q̈_free and M⁻¹, the measurements).

Lifetime: a table does not own its arrays. :func:`table` returns it together with the
tuple of the arrays it points to; the caller keeps that tuple alive for as long as it
calls the kernel, and rebinds none of the arrays (it writes them in place only).
:func:`table` refuses an array that is not C-contiguous or not of the kernel's dtype and
dimension.

* :func:`formation_step_packed` ``(k, T, ddq0, Minv)``: :func:`mmctl.sim.kernels.formation_step`
  with the 19 fixed arrays of :data:`FORMATION_SPEC` (``Plan.args`` order);
* :func:`controller_update_packed` ``(k, T, Minv, q, dq)``:
  :func:`mmctl.sim.controller_kernels.controller_update` with the 14 of
  :data:`CONTROLLER_SPEC`.
"""
from __future__ import annotations

import numpy as np
from numba import carray

from .. import _jit
from . import controller_kernels as _ctk
from . import kernels as _sk

_jit.cache_depends_on(__file__, _sk.__file__, _ctk.__file__)

from .._jit import f64_pointer as _f64_pointer  # noqa: E402
from .._jit import i64_pointer as _i64_pointer  # noqa: E402
from .._jit import njit  # noqa: E402  (after the dependency registration)
from .controller_kernels import controller_update  # noqa: E402
from .kernels import formation_step  # noqa: E402

__all__ = ["formation_step_packed", "controller_update_packed", "table", "FORMATION_SPEC",
           "CONTROLLER_SPEC"]

#: each fixed argument's (dtype, ndim), in the kernel's order: the fused step's
#: P, IP, X, XD, S, W, TH, ring, wd, ist, fst, NBR, LOG, NETF, NETI, NRING, SENF, SENI, SENX
FORMATION_SPEC = (("f", 1), ("i", 1), ("f", 2), ("f", 2), ("f", 2), ("f", 2), ("f", 3),
                  ("f", 3), ("f", 3), ("i", 1), ("f", 1), ("f", 2), ("f", 2), ("f", 1),
                  ("i", 1), ("f", 3), ("f", 1), ("i", 1), ("f", 2))
#: the controller step's P, IP, X, XD, S, W, TH, ring, wd, ist, fst, NBR, info
CONTROLLER_SPEC = (("f", 1), ("i", 1), ("f", 2), ("f", 2), ("f", 2), ("f", 2), ("f", 3),
                   ("f", 3), ("f", 3), ("i", 1), ("f", 1), ("f", 2), ("f", 1))
_DTYPES = {"f": np.float64, "i": np.int64}
_ROW = 4


def table(arrays, spec) -> tuple[np.ndarray, tuple]:
    """(the int64 table of ``arrays`` for a kernel with argument ``spec``, the arrays
    themselves: keep them alive while the table is used)."""
    arrays = tuple(arrays)
    if len(arrays) != len(spec):
        raise ValueError(f"packed table: {len(arrays)} arrays for {len(spec)} arguments")
    T = np.zeros(_ROW * len(spec), dtype=np.int64)
    for e, (a, (kind, ndim)) in enumerate(zip(arrays, spec)):
        if (type(a) is not np.ndarray or a.dtype != _DTYPES[kind] or a.ndim != ndim
                or not a.flags.c_contiguous):
            raise ValueError(f"packed table: argument {e + 1} must be a C-contiguous "
                             f"{np.dtype(_DTYPES[kind]).name} array of {ndim} dimension(s), "
                             f"got {type(a).__name__} {getattr(a, 'dtype', '')} "
                             f"{getattr(a, 'shape', '')}")
        T[_ROW * e] = a.ctypes.data
        T[_ROW * e + 1:_ROW * e + 1 + ndim] = a.shape
    return T, arrays


@njit
def _f1(T, e):
    o = _ROW * e
    return carray(_f64_pointer(T[o]), (T[o + 1],))


@njit
def _f2(T, e):
    o = _ROW * e
    return carray(_f64_pointer(T[o]), (T[o + 1], T[o + 2]))


@njit
def _f3(T, e):
    o = _ROW * e
    return carray(_f64_pointer(T[o]), (T[o + 1], T[o + 2], T[o + 3]))


@njit
def _i1(T, e):
    o = _ROW * e
    return carray(_i64_pointer(T[o]), (T[o + 1],))


@njit
def formation_step_packed(k, T, ddq0, Minv):
    """:func:`mmctl.sim.kernels.formation_step` with its fixed arrays from the table
    ``T`` (:data:`FORMATION_SPEC`); returns its code."""
    return formation_step(k, _f1(T, 0), _i1(T, 1), ddq0, Minv, _f2(T, 2), _f2(T, 3),
                          _f2(T, 4), _f2(T, 5), _f3(T, 6), _f3(T, 7), _f3(T, 8), _i1(T, 9),
                          _f1(T, 10), _f2(T, 11), _f2(T, 12), _f1(T, 13), _i1(T, 14),
                          _f3(T, 15), _f1(T, 16), _i1(T, 17), _f2(T, 18))


@njit
def controller_update_packed(k, T, Minv, q, dq):
    """:func:`mmctl.sim.controller_kernels.controller_update` with its fixed arrays from
    the table ``T`` (:data:`CONTROLLER_SPEC`); returns its code."""
    return controller_update(k, _f1(T, 0), _i1(T, 1), Minv, q, dq, _f2(T, 2), _f2(T, 3),
                             _f2(T, 4), _f2(T, 5), _f3(T, 6), _f3(T, 7), _f3(T, 8),
                             _i1(T, 9), _f1(T, 10), _f2(T, 11), _f1(T, 12))
