"""The fused engine step, compiled for one plan's argument types (or loaded from
numba's on-disk cache), and the one line that says so when numba has to compile."""
from __future__ import annotations

import sys
import time as _time

import numpy as np
from numba import typeof

from .._jit import on_compile
from . import kernels as sk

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
