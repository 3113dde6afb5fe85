"""The scenario schema: one checker per TOML key, applied when a file is loaded.

Every key of every section has a *checker* (:mod:`mmctl.sim.schema_checkers`) that
takes the value as TOML parsed it and returns the clean Python value, or raises
:class:`Bad` with the problem; the loader (:mod:`mmctl.sim.scenario`) turns that into the one-line message
``FILE: [section] key = VALUE: problem`` (indices 1-based, as the user wrote them).
A bool is never a number, a string is never a number, a list is never a scalar,
non-finite numbers are rejected everywhere.

Adding a key
------------
A key is declared once, in its section's parameter dataclass, with
:func:`mmctl._params.param` (default, check -- a range, options, a
:class:`~mmctl._params.Vector`, :class:`~mmctl._params.Selection`, a list of
:class:`~mmctl._params.Names`, :class:`~mmctl._params.Poses` or
:class:`~mmctl._params.Pairs` --, unit, doc): every section, the components' (their
dataclasses live with them) and the experiment's own (:mod:`mmctl.sim.scenario_config`,
:mod:`mmctl.sim.plant`). Its check and message here (:func:`checker_for_param`), its
kernel slot, its line in the resolved-scenario dump and its row in
``docs/scenarios.md`` all come from that declaration (docs/architecture.md, "One
declaration per parameter"); an entry of :data:`SECTION_KEYS` only refines the check
for scenario files. What a value alone cannot tell (an arm spec naming no file, an
index past the arm count, a graph the leader does not reach) is checked across keys
in :mod:`mmctl.sim.scenario_checks`.

Adding a section: define its dataclass, add it to :data:`mmctl.sim.scenario.SECTIONS`
(with a field of the same name on :class:`~mmctl.sim.scenario.Scenario`, with a
default); its key table follows from the declarations.
"""
from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from .._checks import MAX_ARMS, MAX_MAGNITUDE, MAX_REPLAY, MAX_WINDOW_SAMPLES  # noqa: F401
from .._params import KINDS, OneOf, Param, Range
from .schema_checkers import (Bad, Bool, Choice, IndexList, Integer, ListOf,  # noqa: F401
                              Number, PairList, Selection, Table, Text, Vector, _kind,
                              toml_repr)

__all__ = ["Bad", "Number", "Integer", "Bool", "Choice", "Text", "Vector", "ListOf",
           "Selection", "IndexList", "PairList", "Table", "SECTION_KEYS", "add_key",
           "toml_repr", "checker_for_field", "checker_for_param"]


# ------------------------------------------------------------------ field -> checker
_BY_ANNOTATION = {"float": Number(), "int": Integer(), "bool": Bool(), "str": Text(),
                  "float | None": Number()}


def checker_for_param(p: Param) -> Callable:
    """The schema checker of a declared parameter (:mod:`mmctl._params`): its kind and
    its declared range or options, worded as the other keys' checks."""
    r = p.check if isinstance(p.check, Range) else None
    if p.kind in ("float", "float?"):
        return Number() if r is None else Number(lo=r.lo, hi=r.hi, lo_open=r.lo_open,
                                                 hi_open=r.hi_open, inf_ok=r.inf_ok)
    if p.kind in ("int", "ints"):
        lo = None if r is None or r.lo is None else int(r.lo)
        hi = None if r is None or r.hi is None else int(r.hi)
        elem = Integer(lo=lo, hi=hi)
        return elem if p.kind == "int" else ListOf(elem, min_len=1, max_len=64)
    if p.kind == "bool":
        return Bool()
    if p.kind == "vector":
        e = p.check.elem
        return Vector(Number(lo=e.lo, hi=e.hi, lo_open=e.lo_open, hi_open=e.hi_open),
                      scalar=p.check.scalar, words=p.check.words)
    if p.kind == "selection":            # a file writes "all" and 1-based numbers
        return Selection(p.check.noun, words=p.check.words if p.check.base == 1 else ("all",))
    c = p.check
    if p.kind == "names":
        return ListOf(Text(nonempty=True), min_len=c.min_len, max_len=c.max_len,
                      noun=f"{c.noun}s", desc=c.describe())
    if p.kind == "poses":
        return ListOf(ListOf(Number(), length=6, noun="numbers", desc=c.row),
                      min_len=c.min_len, max_len=c.max_len, noun="poses", desc=c.describe())
    if p.kind == "pairs":
        return PairList(c.noun, rows=c.rows, key=p.name, max_len=c.max_len, row=c.row)
    return Choice(c.options) if isinstance(c, OneOf) else Text()


def declared_keys(section: str, *classes, more: tuple = ()) -> dict:
    """key -> checker of every field of ``classes`` (:func:`checker_for_field`)."""
    return {f.name: checker_for_field(section, f, *more)
            for cls in classes for f in dataclasses.fields(cls)}


def checker_for_field(section: str, f: dataclasses.Field, *more: str) -> Callable:
    """The checker of a component field: the entry of :data:`SECTION_KEYS` if any (a
    refinement for scenario files), else the field's declaration
    (:func:`checker_for_param`), else one from its annotation (``float`` -> finite
    number, ``int`` -> integer, ``bool``, ``str``)."""
    for sec in (section, *more):
        spec = SECTION_KEYS.get(sec, {}).get(f.name)
        if spec is not None:
            return spec
    p = f.metadata.get("param")
    if p is not None:
        return checker_for_param(_param_of_field(f, p))
    ann = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    return _BY_ANNOTATION.get(ann, lambda v: v)


def _param_of_field(f: dataclasses.Field, p: Param) -> Param:
    ann = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
    kind = getattr(p.check, "kind", None) or KINDS.get(ann, "float")
    return dataclasses.replace(p, name=f.name, kind=kind, default=f.default)


def add_key(section: str, key: str, checker: Callable) -> None:
    """Register (or refine) the checker of ``[section] key``; see the module docstring."""
    SECTION_KEYS.setdefault(section, {})[key] = checker


def _refused(problem: str) -> Callable:
    """The checker of a key that a kind's dataclass has but the kind does not use."""
    def check(v: Any):
        raise Bad(problem)
    return check


#: section -> key -> checker: refinements, for scenario files, of the checks the
#: declarations give (every key of every section is declared, mmctl._params)
SECTION_KEYS: dict[str, dict[str, Callable]] = {
    # the identifier-actor-critic has no IRL window and no replay: refused, not ignored
    "learner.identifier_actor_critic": {k: _refused(f"the identifier-actor-critic has no "
                                                    f"{what} (A-12), so {k} would be ignored; "
                                                    f"remove it or move it to [learner.cnnodp]")
                                        for k, what in (("Tw", "IRL window"), ("L", "replay"))},
    # a scenario asks eps > 0 (the class allows 0, k9 >= 1)
    "surface.case3": {"eps": Number(lo=0.0, lo_open=True)},
}

#: the [learner] keys that are no learner's parameters (``basis``, ``effort``: the
#: declarations of mmctl.control.controller.LearnerOptions) and, per basis, its
#: basis_options table (mmctl.control.basis.BASIS_OPTIONS_PARAMS); filled by
#: mmctl.sim.scenario from those declarations
LEARNER_EXTRA: dict[str, Callable | None] = {}
BASIS_OPTIONS: dict[str, Table] = {}

#: re-exported limits (see mmctl._checks)
LIMITS = {"replay length L": MAX_REPLAY, "IRL window Tw/dt": MAX_WINDOW_SAMPLES}
