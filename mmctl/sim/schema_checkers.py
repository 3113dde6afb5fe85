"""The scenario schema's value checkers: each takes a value as TOML parsed it and
returns the clean Python value, or raises :class:`Bad` with the problem (the text after
the colon of the loader's one-line message, ``FILE: [section] key = VALUE: problem``;
list entries are named by their 1-based index). A bool is never a number, a string is
never a number, a list is never a scalar, non-finite numbers are rejected everywhere.
Which key gets which checker is :mod:`mmctl.sim.schema`'s job (from the declarations).
"""
from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from typing import Any

from .._checks import MAX_MAGNITUDE

__all__ = ["Bad", "Number", "Integer", "Bool", "Choice", "Text", "Vector", "ListOf",
           "Selection", "IndexList", "PairList", "Table", "toml_repr"]


class Bad(Exception):
    """A checker's verdict: ``problem`` (text after the colon) and, for an entry of a
    list, its 1-based ``index`` and ``value`` (the message then names ``key[index]``)."""

    def __init__(self, problem: str, index: int | None = None, value: Any = None):
        super().__init__(problem)
        self.problem, self.index, self.value = problem, index, value


#: a message shows at most this many entries of a list (and this many characters of a
#: string), so that a huge value still gives a readable line
_SHOW_ENTRIES, _SHOW_CHARS = 8, 60


def toml_repr(v: Any) -> str:
    """A value written as in a TOML file (strings quoted, true/false, nan/inf); long
    lists and strings are shortened (``[1, 2, ... (200000 entries)]``)."""
    if isinstance(v, str) and len(v) > _SHOW_CHARS:
        return toml_repr(v[:_SHOW_CHARS])[:-1] + f'..." ({len(v)} characters)'
    if isinstance(v, (list, tuple)) and len(v) > _SHOW_ENTRIES:
        head = ", ".join(toml_repr(x) for x in v[:_SHOW_ENTRIES - 2])
        return f"[{head}, ... ({len(v)} entries)]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        text = json.dumps(v, ensure_ascii=False)     # TOML basic-string escapes
        return "".join(c if c.isprintable() else f"\\u{ord(c):04x}" for c in text)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_repr(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_repr(x)}" for k, x in v.items()) + "}"
    return repr(v)


def _kind(v: Any) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, (list, tuple)):
        return "a list"
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, float):
        return "a float"
    if isinstance(v, int):
        return "an integer"
    return type(v).__name__


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _fmt(x: float) -> str:
    return f"{x:g}"


# --------------------------------------------------------------------------- checkers
@dataclasses.dataclass(frozen=True)
class Number:
    """A finite real number (int or float, never a bool or a string) in a range:
    ``lo``/``hi`` bounds, ``lo_open``/``hi_open`` for strict ones; ``inf_ok``: +inf is
    also accepted (a key whose default is "unbounded"). Returns a float."""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    inf_ok: bool = False

    def describe(self) -> str:
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {_fmt(self.lo)}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {_fmt(self.hi)}")
        return "a number" + (" " + " and ".join(parts) if parts else "")

    def __call__(self, v: Any) -> float:
        if not _is_number(v):
            raise Bad(f"must be {self.describe()}, not {_kind(v)}")
        f = float(v)
        if self.inf_ok and f == math.inf:
            return f
        if not math.isfinite(f):
            raise Bad(f"must be a finite number{' or inf' if self.inf_ok else ''}, "
                      f"not {toml_repr(f)}")
        if abs(f) > MAX_MAGNITUDE:
            raise Bad(f"must be a number of magnitude at most {MAX_MAGNITUDE:g}")
        if self.lo is not None and (f <= self.lo if self.lo_open else f < self.lo):
            raise Bad(f"must be {self.describe()}")
        if self.hi is not None and (f >= self.hi if self.hi_open else f > self.hi):
            raise Bad(f"must be {self.describe()}")
        return f


@dataclasses.dataclass(frozen=True)
class Integer:
    """A whole number (TOML integer; a float such as 10.0 or a bool is refused) in
    ``lo..hi``. Returns an int."""
    lo: int | None = None
    hi: int | None = None
    what: str = "an integer"

    def describe(self) -> str:
        if self.what != "an integer":
            return self.what
        if self.lo is not None and self.hi is not None:
            return f"{self.what} in {self.lo}..{self.hi}"
        if self.lo is not None:
            return f"{self.what} >= {self.lo}"
        return self.what

    def __call__(self, v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise Bad(f"must be {self.describe()}, not {_kind(v)}")
        if abs(v) > MAX_MAGNITUDE and self.hi is None:
            raise Bad(f"must be {self.describe()} of magnitude at most {MAX_MAGNITUDE:g}")
        if (self.lo is not None and v < self.lo) or (self.hi is not None and v > self.hi):
            raise Bad(f"must be {self.describe()}")
        return int(v)


@dataclasses.dataclass(frozen=True)
class Bool:
    """``true`` or ``false`` (not 0/1, not a string)."""

    def describe(self) -> str:
        return "true or false"

    def __call__(self, v: Any) -> bool:
        if not isinstance(v, bool):
            raise Bad(f"must be true or false, not {_kind(v)}")
        return v


@dataclasses.dataclass(frozen=True)
class Choice:
    """One of a fixed set of strings."""
    options: tuple[str, ...]

    def describe(self) -> str:
        return "one of " + ", ".join(toml_repr(o) for o in self.options)

    def __call__(self, v: Any) -> str:
        if not isinstance(v, str) or v not in self.options:
            raise Bad(f"must be {self.describe()}")
        return v


@dataclasses.dataclass(frozen=True)
class Text:
    """A string (``nonempty``: not blank)."""
    nonempty: bool = False

    def describe(self) -> str:
        return "a non-empty string" if self.nonempty else "a string"

    def __call__(self, v: Any) -> str:
        if not isinstance(v, str):
            raise Bad(f"must be {self.describe()}, not {_kind(v)}")
        if self.nonempty and not v.strip():
            raise Bad(f"must be {self.describe()}")
        return v


@dataclasses.dataclass(frozen=True)
class ListOf:
    """A list of ``min_len``..``max_len`` entries, each checked by ``elem``; a bad
    entry is reported with its 1-based index. Returns a tuple."""
    elem: Callable
    min_len: int = 0
    max_len: int | None = None
    length: int | None = None
    noun: str = "entries"
    desc: str = ""

    def describe(self) -> str:
        if self.desc:
            return self.desc
        inner = getattr(self.elem, "describe", lambda: "values")()
        if self.length is not None:
            return f"a list of {self.length} {_plural(inner)}"
        return f"a list of {_plural(inner)}"

    def __call__(self, v: Any) -> tuple:
        if not isinstance(v, (list, tuple)):
            raise Bad(f"must be {self.describe()}, not {_kind(v)}")
        n = len(v)
        if self.length is not None and n != self.length:
            raise Bad(f"must be {self.describe()}, got {n} {self.noun}")
        if n < self.min_len:
            raise Bad("must not be empty" if self.min_len == 1 else
                      f"needs at least {self.min_len} {self.noun}, got {n}")
        if self.max_len is not None and n > self.max_len:
            raise Bad(f"has {n} {self.noun}, the limit is {self.max_len}")
        out = []
        for k, x in enumerate(v, start=1):
            try:
                out.append(self.elem(x))
            except Bad as exc:
                if exc.index is not None:       # nested: keep the innermost index
                    raise Bad(f"entry {exc.index}: {exc.problem}",
                              index=k, value=x) from None
                raise Bad(exc.problem, index=k, value=x) from None
        return tuple(out)


def _plural(desc: str) -> str:
    for a in ("a ", "an "):
        if desc.startswith(a):
            head, _, rest = desc[len(a):].partition(" ")
            return f"{head}s" + (f" {rest}" if rest else "")
    return desc


@dataclasses.dataclass(frozen=True)
class Vector:
    """A per-joint vector: a list of finite numbers (``elem``), or, with ``scalar``,
    also a single number (broadcast to every joint), or one of ``words`` (a value
    derived from the arm, e.g. ``"mid_limits"``)."""
    elem: Number = Number()
    scalar: bool = False
    max_len: int = 1000
    words: tuple = ()

    def describe(self) -> str:
        inner = self.elem.describe()
        text = f"{inner} or a list of {_plural(inner)}" if self.scalar else \
            f"a list of {_plural(inner)}"
        if self.words:
            text = (f"{text.replace(' or a list', ', a list')} or one of "
                    f"{', '.join(json.dumps(w) for w in self.words)}")
        return text

    def __call__(self, v: Any):
        if isinstance(v, str) and self.words:
            if v in self.words:
                return v
            raise Bad(f"must be {self.describe()}")
        if self.scalar and _is_number(v):
            try:
                return self.elem(v)
            except Bad as exc:
                raise Bad(exc.problem) from None
        if not isinstance(v, (list, tuple)):
            raise Bad(f"must be {self.describe()}, not {_kind(v)}")
        if not v:
            raise Bad("must not be empty")
        if len(v) > self.max_len:
            raise Bad(f"has {len(v)} entries, the limit is {self.max_len}")
        out = []
        for k, x in enumerate(v, start=1):
            if isinstance(x, (list, tuple, dict)):
                raise Bad(f"must be a number, not {_kind(x)} (a flat list of numbers is "
                          f"expected)", index=k, value=x)
            try:
                out.append(self.elem(x))
            except Bad as exc:
                raise Bad(exc.problem, index=k, value=x) from None
        return tuple(out)


@dataclasses.dataclass(frozen=True)
class Selection:
    """One of ``words`` (``"all"``) or a non-empty list of 1-based indices (arms,
    joints, followers)."""
    noun: str = "arm"
    words: tuple = ("all",)

    def describe(self) -> str:
        text = f"a list of 1-based {self.noun} numbers"
        return f'{", ".join(json.dumps(w) for w in self.words)} or {text}' if self.words \
            else text

    def __call__(self, v: Any):
        if isinstance(v, str) and v in self.words:
            return v
        if not isinstance(v, (list, tuple)):
            raise Bad(f"must be {self.describe()}, not {_kind(v)}")
        return IndexList(self.noun, min_len=1)(v)


@dataclasses.dataclass(frozen=True)
class IndexList:
    """A list of distinct 1-based indices (integers >= 1)."""
    noun: str = "arm"
    min_len: int = 0

    def describe(self) -> str:
        return f"a list of 1-based {self.noun} numbers"

    def __call__(self, v: Any) -> tuple:
        idx = ListOf(Integer(lo=1, what=f"a {self.noun} number (an integer >= 1)"),
                     min_len=self.min_len, max_len=100_000, desc=self.describe())(v)
        seen = set()
        for k, x in enumerate(idx, start=1):
            if x in seen:
                raise Bad(f"{self.noun} {x} is listed twice", index=k, value=x)
            seen.add(x)
        return idx


@dataclasses.dataclass(frozen=True)
class PairList:
    """A list of at most ``max_len`` directed pairs [from, to] of 1-based ``noun``
    numbers (``rows``: what they are, e.g. edges), each pair once, from != to; ``key``
    names the key in the message about a repeated pair. Returns a tuple of tuples."""
    noun: str = "follower"
    rows: str = "edges"
    key: str = "edges"
    max_len: int | None = None
    row: str = "edge"

    def describe(self) -> str:
        return f"a list of [from, to] pairs of {self.noun} numbers"

    def __call__(self, v: Any) -> tuple:
        entry = Integer(lo=1, what=f"a {self.noun} number (an integer >= 1)")
        pair = ListOf(entry, length=2, noun="numbers",
                      desc=f"a pair [from, to] of {self.noun} numbers")
        pairs = ListOf(pair, max_len=self.max_len, noun=self.rows, desc=self.describe())(v)
        seen: dict = {}
        for k, (a, b) in enumerate(pairs, start=1):
            if a == b:
                raise Bad(f"a {self.noun} cannot receive from itself", index=k, value=[a, b])
            if (a, b) in seen:
                raise Bad(f"the same {self.row} as {self.key}[{seen[(a, b)]}]",
                          index=k, value=[a, b])
            seen[(a, b)] = k
        return pairs


@dataclasses.dataclass(frozen=True)
class Table:
    """A TOML table whose keys are checked by ``keys`` (unknown keys refused)."""
    keys: dict

    def describe(self) -> str:
        return "a table"

    def __call__(self, v: Any) -> dict:
        if not isinstance(v, dict):
            raise Bad(f"must be a table ({{key = value, ...}}), not {_kind(v)}")
        out = {}
        for k, x in v.items():
            if k not in self.keys:
                raise Bad(f"unknown key {k!r} (known: {', '.join(self.keys) or 'none'})")
            try:
                out[k] = self.keys[k](x)
            except Bad as exc:
                raise Bad(f"{k} = {toml_repr(x)}: {exc.problem}") from None
        return out
