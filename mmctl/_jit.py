"""Numba plumbing shared by the kernel modules (layer 0: imports nothing of mmctl).

* :func:`njit` is ``numba.njit(cache=True)``: compiled machine code is kept on disk
  (``__pycache__`` next to the module, or ``NUMBA_CACHE_DIR``) so only the very first
  process pays the compile time.
* :func:`cache_depends_on` fixes a known hole of numba's cache: a cached function that
  calls a jitted function of *another* file embeds that function's machine code, but
  its cache entry is only invalidated when its *own* file changes. A module that calls
  kernels of other modules (``mmctl.sim.kernels`` calls the multiagent and control
  kernels) registers those files here, *before* defining its functions; its cache
  entries are then stamped with the content hashes of all of them (and of the files
  those register in turn: the stamp is transitive, :func:`dependency_closure`), so
  editing a dependency recompiles the caller instead of silently running stale code.
  A kernel module whose slot constants are generated from a parameter declaration in
  another file (:mod:`mmctl._params`) registers that file too.
* :func:`on_compile` calls a function once when numba starts *compiling* inside a
  block (its ``numba:compile`` event: a cache miss), not when it loads a function from
  its cache: how ``simulate`` knows to say "compiling kernels" on a cold cache only.
* :func:`view` (:func:`iview`) gives the first elements of a C-contiguous float64
  (int64) array as an array of another shape (``numba.carray`` on its data pointer):
  what ``reshape`` gives, without its call into numba's C helper (~45 cycles; the
  fused step took about a dozen a step).
* :func:`flat` is the array adapter the component classes use to call a kernel with
  numpy broadcasting semantics: every kernel takes C-contiguous float64 1-D arrays (one
  compiled specialisation per kernel, whatever the caller's shapes).
"""
from __future__ import annotations

import contextlib
import hashlib
import os

import numpy as np
from numba import carray as _carray
from numba import njit as _numba_njit
from numba import types as _types
from numba.extending import intrinsic as _intrinsic

__all__ = ["njit", "cache_depends_on", "dependency_closure", "flat", "flat_like", "entry_point",
           "f64_pointer", "i64_pointer", "view", "iview",
           "on_compile"]

#: absolute source path of a kernel module -> absolute paths of the files it calls into
_DEPENDENCIES: dict[str, tuple[str, ...]] = {}


def njit(*args, **kw):
    """``numba.njit`` with ``cache=True`` (and ``error_model='numpy'``: a float
    division by zero gives inf/nan like numpy instead of raising)."""
    kw.setdefault("cache", True)
    kw.setdefault("error_model", "numpy")
    return _numba_njit(*args, **kw)


def cache_depends_on(module_file: str, *dependency_files: str) -> None:
    """Stamp the numba cache entries of the functions defined in ``module_file`` with
    the content of ``dependency_files`` too. Call at the top of the module, before any
    ``@njit`` function is defined."""
    _DEPENDENCIES[os.path.abspath(module_file)] = tuple(os.path.abspath(f)
                                                        for f in dependency_files)


_HASHES: dict[tuple, bytes] = {}


def dependency_closure(module_file: str) -> tuple[str, ...]:
    """Every file the module's cache entries are stamped with: its registered
    dependencies, theirs, and so on (a registered dependency that is itself registered
    brings its own files: the stamp is transitive), in first-seen order."""
    out: list[str] = []
    todo = list(_DEPENDENCIES.get(os.path.abspath(module_file), ()))
    while todo:
        f = todo.pop(0)
        if f in out or f == os.path.abspath(module_file):
            continue
        out.append(f)
        todo.extend(_DEPENDENCIES.get(f, ()))
    return tuple(out)


def _content_hash(path: str) -> bytes:
    st = os.stat(path)
    key = (path, st.st_mtime_ns, st.st_size)
    h = _HASHES.get(key)
    if h is None:
        with open(path, "rb") as f:
            h = hashlib.sha256(f.read()).digest()
        _HASHES[key] = h
    return h


def _install_locators() -> None:
    """Put dependency-aware variants of numba's cache locators first in its list.

    They only claim functions of modules registered with :func:`cache_depends_on` (the
    stock locators handle everything else) and differ from the stock ones only in the
    source stamp. Uses numba's internal ``CacheImpl._locator_classes`` (stable since
    0.49); if that is not there, caching falls back to numba's plain behaviour.
    """
    try:
        from numba.core import caching
        base_classes = (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator,
                        caching.UserWideCacheLocator)
        registry = caching.CacheImpl._locator_classes
    except (ImportError, AttributeError):  # pragma: no cover - other numba layout
        return
    if any(getattr(c, "_mmctl_dependency_locator", False) for c in registry):
        return

    class _DependencyStamp:
        _mmctl_dependency_locator = True

        @classmethod
        def from_function(cls, py_func, py_file):
            if os.path.abspath(py_file) not in _DEPENDENCIES:
                return None
            return super().from_function(py_func, py_file)

        def get_source_stamp(self):
            own = super().get_source_stamp()
            deps = dependency_closure(self._py_file)
            return (own,) + tuple(_content_hash(p) for p in deps)

    variants = [type("Dependency" + b.__name__, (_DependencyStamp, b), {}) for b in base_classes]
    registry[0:0] = variants


_install_locators()


@contextlib.contextmanager
def on_compile(callback):
    """Inside the block, call ``callback()`` once, as numba starts compiling a function
    (not when it loads one from the cache). Without numba's event API: never."""
    try:
        from numba.core import event as ev
    except ImportError:  # pragma: no cover - other numba layout
        yield
        return

    class _First(ev.Listener):
        fired = False

        def on_start(self, event):
            if not self.fired:
                self.fired = True
                callback()

        def on_end(self, event):
            pass

    with ev.install_listener("numba:compile", _First()):
        yield


def _pointer_intrinsic(item, name: str):
    """An intrinsic that makes an int64 address a pointer to ``item`` (numba type)."""
    def pointer(typingctx, addr):
        sig = _types.CPointer(item)(_types.int64)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))
        return sig, codegen
    pointer.__name__ = pointer.__qualname__ = name
    return _intrinsic(pointer)


#: in a kernel: an int64 address as a float64 / int64 pointer (for ``numba.carray``)
f64_pointer = _pointer_intrinsic(_types.float64, "f64_pointer")
i64_pointer = _pointer_intrinsic(_types.int64, "i64_pointer")


@njit(inline="always")
def view(a, shape):
    """In a kernel: the first prod(``shape``) elements of the C-contiguous float64 array
    ``a`` as a C array of ``shape``, sharing its memory (``a.reshape`` of that part, with
    no size check: the caller's shapes are the layout's)."""
    return _carray(f64_pointer(a.ctypes.data), shape)


@njit(inline="always")
def iview(a, shape):
    """:func:`view` of a C-contiguous int64 array."""
    return _carray(i64_pointer(a.ctypes.data), shape)


def flat(x, shape: tuple[int, ...]) -> np.ndarray:
    """``x`` as float64, broadcast to ``shape``, C-contiguous, raveled (a view of ``x``
    when it already is all that)."""
    a = np.asarray(x, dtype=np.float64)
    if a.shape != shape:
        a = np.broadcast_to(a, shape)
    if not a.flags.c_contiguous:
        a = np.ascontiguousarray(a)
    return a.reshape(-1)


def flat_like(x) -> tuple[np.ndarray, tuple[int, ...]]:
    """(``flat(x, x.shape)``, ``x.shape``)."""
    a = np.asarray(x, dtype=np.float64)
    return flat(a, a.shape), a.shape


def entry_point(dispatcher, args: tuple):
    """``dispatcher`` compiled (or loaded from the cache) for the types of ``args``:
    (the overload's entry point, which skips the dispatcher's per-call type resolution,
    and the seconds that took)."""
    import time
    from numba import typeof
    t0 = time.perf_counter()
    sig = tuple(typeof(a) for a in args)
    dispatcher.compile(sig)
    entry = dispatcher.overloads[dispatcher.signatures[dispatcher.signatures.index(sig)]].entry_point
    return entry, time.perf_counter() - t0
