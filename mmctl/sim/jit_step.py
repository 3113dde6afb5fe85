"""The fused engine step, compiled for one plan's argument types (or loaded from
numba's on-disk cache), and the one line that says so when numba has to compile."""
from __future__ import annotations

import sys
import time as _time

import numpy as np
from numba import typeof

from .._jit import on_compile
from . import kernels as sk
from . import packed as _packed

#: seconds the first compile of the fused step takes (measured on the 2-core machine)
COMPILE_ESTIMATE_S = 45


def _say_compiling() -> None:
    print(f"mmctl: compiling kernels (once, about {COMPILE_ESTIMATE_S} s; later runs load "
          f"them from the cache)", file=sys.stderr, flush=True)


def compiled_step(plan, announce: bool = True):
    """The fused step compiled (first run) or loaded from numba's cache for this plan's
    argument types, and the seconds that took. Returns the overload's entry point (it
    skips the dispatcher's per-call type resolution). ``announce``: say so on stderr
    when numba has to compile (a cold cache), not when it loads from the cache."""
    t0 = _time.perf_counter()
    nv = plan.m
    Minv0 = np.zeros((nv, nv) if plan.sysm.formation is not None else (nv, plan.N))
    args = plan.args(0, np.zeros(nv), Minv0)
    sig = tuple(typeof(a) for a in args)
    with on_compile(_say_compiling if announce else lambda: None):
        sk.formation_step.compile(sig)
    entry = sk.formation_step.overloads[sk.formation_step.signatures[
        sk.formation_step.signatures.index(sig)]].entry_point
    return entry, _time.perf_counter() - t0


def compiled_packed_step(plan, announce: bool = True):
    """(entry point of :func:`mmctl.sim.packed.formation_step_packed` for this plan, its
    table of the plan's fixed arrays, the arrays (keep them alive with the table), the
    seconds the compile or cache load took). Call as ``entry(k, T, ddq0, Minv)``: one
    argument for the 19 arrays that :meth:`Plan.args` passes one by one. Build it after
    everything that rebinds a plan array (``mmctl.sim.network.attach``)."""
    t0 = _time.perf_counter()
    nv = plan.m
    Minv0 = np.zeros((nv, nv) if plan.sysm.formation is not None else (nv, plan.N))
    full = plan.args(0, np.zeros(nv), Minv0)
    T, keep = _packed.table(full[1:3] + full[5:], _packed.FORMATION_SPEC)
    sig = tuple(typeof(a) for a in (0, T, full[3], Minv0))
    fn = _packed.formation_step_packed
    with on_compile(_say_compiling if announce else lambda: None):
        fn.compile(sig)
    entry = fn.overloads[fn.signatures[fn.signatures.index(sig)]].entry_point
    return entry, T, keep, _time.perf_counter() - t0
