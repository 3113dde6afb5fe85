"""One declaration per parameter (layer 0: imports nothing of mmctl but its errors).

A component's frozen parameter dataclass declares each parameter once, with
:func:`param`: its default, its check (a range, a set of options), its unit and a
one-line doc::

    @dataclass(frozen=True)
    class ToyParams(Params):
        gain: float = param(2.0, check=positive, unit="1/s", doc="the loop gain (eq. 1)")
        mode: str = param("fast", check=OneOf(("fast", "slow")), doc="which law")

A check is a :class:`Range`, a choice (:class:`OneOf`), a per-joint :class:`Vector`, a
:class:`Selection` of indices, or a list of :class:`Names`, :class:`Poses` or
:class:`Pairs` ([from, to]); ``required=True`` marks a key a scenario file must give
(its default is only a placeholder the check refuses). A default of None means
"unset" (accepted as such; the component derives the value).

Everything else is derived from that declaration:

* the check of the dataclass (:class:`Params.__post_init__` runs
  :func:`check_declared`: type, finiteness, range; a ``check_together`` hook holds the
  checks that span parameters, e.g. ``beta_inf < beta0``), and the scenario schema's
  check and message (:func:`mmctl.sim.schema.checker_for_field` reads the same
  declaration);
* the float segment of the component's kernel data: :func:`pack_params` packs the
  parameters with ``pack`` set, in declaration order (``pack=True`` for every float,
  ``pack=False`` for one the kernel does not read, ``pack=callable`` for a value
  derived from the parameters, e.g. an exponent); :func:`ipack_params` the int
  segment (``ipack=True``: ints, bools, a choice as its option index);
* the slot numbers the kernels read: :func:`slots` (``S = slots(ToyParams)``,
  ``S.gain == 0``; ``S("gain", "other")`` gives a tuple of plain ints by name, so a
  kernel module writes ``TY_GAIN, TY_OTHER = S("gain", "other")``: numba sees plain int
  globals, compile-time constants, and no number is written by hand);
* the resolved-scenario dump (:mod:`mmctl.sim.scenario_dump`) and the key tables of
  ``docs/scenarios.md`` (:mod:`mmctl.sim.schema_docs`).

A kernel module that reads slots generated from a dataclass of another file registers
that file with :func:`mmctl._jit.cache_depends_on` (the constants are compiled in).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._kdata import Layout
from .errors import ParameterError

__all__ = ["Param", "param", "Range", "OneOf", "Vector", "Selection", "Names", "Poses", "Pairs",
           "positive", "nonnegative", "between",
           "Params", "check_declared", "declared", "declaration", "pack_params",
           "ipack_params", "slots", "islots", "Slots", "option_codes", "common_slots"]


def _fmt(x: float) -> str:
    return f"{x:g}"


# --------------------------------------------------------------------------- checks
@dataclass(frozen=True)
class Range:
    """A real range: ``lo``/``hi`` bounds (None: unbounded), ``lo_open``/``hi_open``
    for strict ones; ``inf_ok``: +inf is accepted too (a parameter whose "off" value is
    unbounded). For an int parameter the bounds are inclusive integers."""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    inf_ok: bool = False

    def describe(self, noun: str = "a number") -> str:
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {_fmt(self.lo)}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {_fmt(self.hi)}")
        text = noun + (" " + " and ".join(parts) if parts else "")
        return text + (" (or inf)" if self.inf_ok else "")

    def holds(self, x: float) -> bool:
        if self.inf_ok and x == math.inf:
            return True
        if not math.isfinite(x):
            return False
        if self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo):
            return False
        if self.hi is not None and (x >= self.hi if self.hi_open else x > self.hi):
            return False
        return True


@dataclass(frozen=True)
class OneOf:
    """One of a fixed set of strings."""
    options: tuple[str, ...]

    def describe(self, noun: str = "") -> str:
        return "one of " + ", ".join(repr(o) for o in self.options)

    def holds(self, x: Any) -> bool:
        return isinstance(x, str) and x in self.options


@dataclass(frozen=True)
class Vector:
    """A per-joint vector: a non-empty list of finite numbers in ``elem``, or (with
    ``scalar``) one number for every joint, or one of ``words`` (a value derived from
    the arm, e.g. ``"mid_limits"``). A list is stored as a tuple."""
    scalar: bool = True
    words: tuple[str, ...] = ()
    elem: Range = Range()
    kind = "vector"

    def describe(self, noun: str = "") -> str:
        inner = self.elem.describe()
        text = f"{inner} or a list of {inner[2:]}s" if self.scalar else f"a list of {inner[2:]}s"
        if self.words:
            text = f"{text.replace(' or a list', ', a list')} or one of " + \
                ", ".join(f'"{w}"' for w in self.words)
        return text

    def holds(self, x: Any) -> bool:
        if isinstance(x, str):
            return x in self.words
        if _is_real(x):
            return self.scalar and self.elem.holds(float(x))
        return isinstance(x, (tuple, list)) and len(x) > 0 and all(
            _is_real(v) and self.elem.holds(float(v)) for v in x)


@dataclass(frozen=True)
class Selection:
    """A selection of arms, joints or followers: one of ``words`` (``"all"``) or a
    non-empty list of distinct indices >= ``base`` (1 in a scenario file; a
    component holding 0-based indices declares ``base=0`` and ``none_ok``: None = all,
    the file's ``"all"``). A list is stored as a tuple."""
    noun: str = "arm"
    words: tuple[str, ...] = ("all",)
    base: int = 1
    none_ok: bool = False
    mask_ok: bool = False
    kind = "selection"

    def describe(self, noun: str = "") -> str:
        if self.base != 1:                      # a component's own (Python) form
            return (("None, " if self.none_ok else "") + f"a list of {self.base}-based "
                    f"{self.noun} numbers" + (" or a boolean mask" if self.mask_ok else ""))
        text = f"a list of 1-based {self.noun} numbers"
        return ", ".join(f'"{w}"' for w in self.words) + f" or {text}" if self.words else text

    def holds(self, x: Any) -> bool:
        if x is None:
            return self.none_ok
        if isinstance(x, str):
            return x in self.words
        if not isinstance(x, (tuple, list)):
            return False
        if self.mask_ok and x and all(isinstance(v, (bool, np.bool_)) for v in x):
            return True
        return (len(x) > 0 or self.base == 0) and \
            all(_is_int(v) and v >= self.base for v in x) and len(set(x)) == len(x)


@dataclass(frozen=True)
class Names:
    """A list of ``min_len``..``max_len`` names (non-blank strings): ``noun`` names,
    ``detail`` saying what a name may be (arms: a Table-2 name, a URDF path, ...).
    Stored as a tuple."""
    noun: str = "arm"
    detail: str = ""
    min_len: int = 0
    max_len: int | None = None
    kind = "names"

    def describe(self, noun: str = "") -> str:
        return f"a list of {self.noun} names" + (f" ({self.detail})" if self.detail else "")

    def holds(self, x: Any) -> bool:
        return isinstance(x, (tuple, list)) and _sized(self, x) and \
            all(isinstance(v, str) and v.strip() for v in x)

    def stored(self, x):
        return tuple(x)


@dataclass(frozen=True)
class Poses:
    """A list of ``min_len``..``max_len`` poses ``[x, y, z, roll, pitch, yaw]`` (six
    finite numbers: m, rad), e.g. one base pose per arm. Stored as a tuple of tuples."""
    min_len: int = 1
    max_len: int | None = None
    kind = "poses"
    #: one pose, as the messages name it
    row = "[x, y, z, roll, pitch, yaw] (6 numbers)"

    def describe(self, noun: str = "") -> str:
        return "a list of [x, y, z, roll, pitch, yaw] poses"

    def holds(self, x: Any) -> bool:
        return isinstance(x, (tuple, list)) and _sized(self, x) and all(
            isinstance(r, (tuple, list)) and len(r) == 6 and
            all(_is_real(v) and math.isfinite(v) for v in r) for r in x)

    def stored(self, x):
        return tuple(tuple(float(v) for v in r) for r in x)


@dataclass(frozen=True)
class Pairs:
    """A list of at most ``max_len`` directed pairs ``[from, to]`` of 1-based ``noun``
    numbers (``rows`` of which ``row`` is one: graph edges, ``to`` receives from
    ``from``): no pair twice, ``from != to``. Stored as a tuple of tuples."""
    noun: str = "follower"
    rows: str = "edges"
    row: str = "edge"
    max_len: int | None = None
    min_len = 0
    kind = "pairs"

    def describe(self, noun: str = "") -> str:
        return f"a list of [from, to] pairs of {self.noun} numbers"

    def holds(self, x: Any) -> bool:
        if not (isinstance(x, (tuple, list)) and _sized(self, x)):
            return False
        ok = all(isinstance(r, (tuple, list)) and len(r) == 2 and r[0] != r[1] and
                 all(_is_int(v) and v >= 1 for v in r) for r in x)
        return ok and len({tuple(r) for r in x}) == len(x)

    def stored(self, x):
        return tuple(tuple(int(v) for v in r) for r in x)


def _sized(check, x) -> bool:
    return len(x) >= check.min_len and (check.max_len is None or len(x) <= check.max_len)


#: > 0 and >= 0 (finite)
positive = Range(lo=0.0, lo_open=True)
nonnegative = Range(lo=0.0)


def between(lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False) -> Range:
    """``lo <= x <= hi`` (``lo_open``/``hi_open``: strict)."""
    return Range(lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open)


# ---------------------------------------------------------------------- declaration
#: the parameter kinds (from the annotation): a float, an int, a bool, a string, a
#: float or None, a non-empty tuple of ints; a :class:`Vector`, :class:`Selection`,
#: :class:`Names`, :class:`Poses` or :class:`Pairs` check gives its own kind
#: (:data:`CHECK_KINDS`) whatever the annotation
KINDS = {"float": "float", "int": "int", "bool": "bool", "str": "str",
         "float | None": "float?", "tuple[int, ...]": "ints"}
CHECK_KINDS = ("vector", "selection", "names", "poses", "pairs")

#: the checks a declaration may give
Check = Range | OneOf | Vector | Selection | Names | Poses | Pairs


@dataclass(frozen=True)
class Param:
    """One parameter's declaration (``dataclasses.field(...).metadata["param"]``);
    ``name``/``kind``/``default`` are filled in from the dataclass field; ``required``:
    a scenario file must give the key (the default is only a placeholder, which the
    check refuses)."""
    check: Check | None = None
    unit: str = ""
    doc: str = ""
    pack: bool | Callable | None = None
    ipack: bool | Callable = False
    required: bool = False
    name: str = ""
    kind: str = ""
    default: Any = None

    @property
    def packed(self) -> bool:
        return bool(self.pack) if self.pack is not None else self.kind == "float"

    def describe(self) -> str:
        """What the value must be (the text after "must be")."""
        if self.kind in CHECK_KINDS:
            return self.check.describe()
        if self.kind == "bool":
            return "true or false"
        if self.kind == "str":
            return self.check.describe() if self.check is not None else "a string"
        if self.kind in ("int", "ints"):
            noun = "an integer"
            if isinstance(self.check, Range):
                r = self.check
                if r.lo is not None and r.hi is not None:
                    noun = f"an integer in {int(r.lo)}..{int(r.hi)}"
                elif r.lo is not None:
                    noun = f"an integer >= {int(r.lo)}"
            return noun if self.kind == "int" else f"a non-empty list of {noun[3:]}s"
        return (self.check or Range()).describe()


def param(default: Any, *, check: Check | None = None, unit: str = "", doc: str = "",
          pack: bool | Callable | None = None, ipack: bool | Callable = False,
          required: bool = False):
    """A dataclass field declaring one parameter (see the module docstring)."""
    return dataclasses.field(default=default, metadata={"param": Param(
        check=check, unit=unit, doc=doc, pack=pack, ipack=ipack, required=required)})


_CACHE: dict[type, tuple[Param, ...]] = {}


def declared(cls_or_obj) -> tuple[Param, ...]:
    """The declared parameters of a parameter dataclass (or instance), in order."""
    cls = cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj)
    out = _CACHE.get(cls)
    if out is None:
        out = []
        for f in dataclasses.fields(cls):
            p = f.metadata.get("param")
            if p is None:
                continue
            ann = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
            kind = getattr(p.check, "kind", None) or KINDS.get(ann)
            if kind is None:
                raise TypeError(f"{cls.__name__}.{f.name}: cannot declare a parameter of "
                                f"type {ann} (known: {', '.join(KINDS)})")
            out.append(dataclasses.replace(p, name=f.name, kind=kind, default=f.default))
        out = _CACHE[cls] = tuple(out)
    return out


def declaration(cls, name: str) -> Param | None:
    """The declaration of ``cls.name``, or None if it has none."""
    for p in declared(cls):
        if p.name == name:
            return p
    return None


def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _problem(p: Param, v: Any) -> str | None:
    """None if ``v`` is a valid value of ``p``, else what it must be (None is valid
    where the default is None: "unset", the default applies)."""
    kind, check = p.kind, p.check
    if v is None and (kind == "float?" or p.default is None and not p.required):
        return None
    if kind in ("float", "float?"):
        ok = _is_real(v) and (check or Range()).holds(float(v))
    elif kind == "int":
        ok = _is_int(v) and (not isinstance(check, Range) or check.holds(float(v)))
    elif kind == "bool":
        ok = isinstance(v, (bool, np.bool_))
    elif kind == "str":
        ok = isinstance(v, str) and (check is None or check.holds(v))
    elif kind in CHECK_KINDS:
        ok = check.holds(v)
    else:
        return None                              # "ints": checked entry by entry
    return None if ok else p.describe() + (" or None" if kind == "float?" else "")


def check_declared(obj) -> None:
    """Check every declared parameter of ``obj``; raises ParameterError
    ``Owner.name must be ..., got value`` (an entry of a list: ``name[i]``, 1-based).
    A list for a tuple-of-ints parameter is stored as a tuple."""
    owner = type(obj).__name__
    for p in declared(obj):
        v = getattr(obj, p.name)
        if p.kind == "ints":
            if isinstance(v, (str, bytes)) or not isinstance(v, (tuple, list)) or not v:
                raise ParameterError(f"{owner}.{p.name} must be {p.describe()}, got {v!r}")
            object.__setattr__(obj, p.name, tuple(v))
            entry = dataclasses.replace(p, kind="int")
            for i, x in enumerate(v, start=1):
                bad = _problem(entry, x)
                if bad:
                    raise ParameterError(f"{owner}.{p.name}[{i}] must be {bad}, got {x!r}")
            continue
        bad = _problem(p, v)
        if bad:
            raise ParameterError(f"{owner}.{p.name} must be {bad}, got {v!r}")
        if isinstance(v, (list, tuple)) and hasattr(p.check, "stored"):
            object.__setattr__(obj, p.name, p.check.stored(v))
        elif isinstance(v, list) and p.kind in ("vector", "selection"):
            object.__setattr__(obj, p.name, tuple(v))


class Params:
    """Base of the declared parameter dataclasses: ``__post_init__`` checks every
    declaration (:func:`check_declared`), then :meth:`check_together`."""

    def __post_init__(self) -> None:
        check_declared(self)
        self.check_together()

    def check_together(self) -> None:
        """Checks that span parameters (override; raise ParameterError
        ``Owner.name ...`` naming the parameter at fault)."""


# ------------------------------------------------------------------- kernel packing
def _packed_value(p: Param, obj, how) -> float:
    return float(how(obj)) if callable(how) else float(getattr(obj, p.name))


def pack_params(obj) -> np.ndarray:
    """The float segment: every parameter with ``pack`` set, in declaration order
    (a ``pack`` callable gives the value packed from the parameter set)."""
    return np.array([_packed_value(p, obj, p.pack) for p in declared(obj) if p.packed],
                    dtype=np.float64)


def ipack_params(obj) -> np.ndarray:
    """The int segment: every parameter with ``ipack`` set, in declaration order (a
    bool as 0/1, a choice as its option index, or the ``ipack`` callable's value)."""
    out = []
    for p in declared(obj):
        if not p.ipack:
            continue
        v = getattr(obj, p.name)
        if callable(p.ipack):
            out.append(int(p.ipack(obj)))
        elif isinstance(p.check, OneOf):
            out.append(p.check.options.index(v))
        else:
            out.append(int(v))
    return np.array(out, dtype=np.int64)


class Slots(Layout):
    """Slot numbers of a segment by parameter name: a :class:`~mmctl._kdata.Layout` of one
    slot per name from 0, ``S.gain``, ``S("a", "b")`` (a tuple of plain ints), ``S.size``
    (the segment's length), ``S.names``."""

    _MISSING = "{owner} packs no parameter {name!r} (packed: {names})"

    def __init__(self, owner: str, names: tuple[str, ...]):
        super().__init__(owner, tuple(names))

    @property
    def span(self):
        """Not here: a segment has one slot per name, so ``S.span`` asks for a parameter
        called span (and gets the missing-parameter message)."""
        raise AttributeError("span")


def slots(cls) -> Slots:
    """The float segment's slots of ``cls`` (see :func:`pack_params`)."""
    return Slots(cls.__name__, tuple(p.name for p in declared(cls) if p.packed))


def islots(cls) -> Slots:
    """The int segment's slots of ``cls`` (see :func:`ipack_params`)."""
    return Slots(cls.__name__, tuple(p.name for p in declared(cls) if p.ipack))


def option_codes(cls, name: str) -> Slots:
    """The codes :func:`ipack_params` gives the options of the choice ``cls.name``, by
    option: ``option_codes(ActuatorParams, "mode")("clamp", "scale") == (0, 1)``."""
    p = declaration(cls, name)
    if p is None or not isinstance(p.check, OneOf):
        raise TypeError(f"{cls.__name__}.{name} is not a declared choice")
    return Slots(f"{cls.__name__}.{name}", p.check.options)


def common_slots(classes, *names: str) -> tuple[int, ...]:
    """The float slots of ``names``, which must be the same in every class of
    ``classes`` (a kernel that reads them for any of those kinds); raises TypeError
    naming the class that differs."""
    first = slots(classes[0])(*names)
    for c in classes[1:]:
        got = slots(c)(*names)
        if got != first:
            raise TypeError(f"{c.__name__} packs {', '.join(names)} at slots {got}, "
                            f"{classes[0].__name__} at {first}: declare them in the same order")
    return first
