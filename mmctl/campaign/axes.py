"""The axes of a campaign file (``[[axis]]`` tables, :mod:`.spec`): their points, the
random draws, the faults axis, and the size checks that run before anything is
expanded (:data:`mmctl._checks.MAX_RUNS`, :data:`~mmctl._checks.MAX_DRAWN_VALUES`).

A value listed twice in one axis (a grid value, a fault's arm, joint, onset or Phi) is
refused: it is the same run twice.
"""
from __future__ import annotations

import copy
import itertools
import json
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from .._checks import MAX_DRAWN_VALUES, MAX_RUNS, folder_name_problem
from ..errors import MmctlError
from .keys import CampaignError, parse_key

if TYPE_CHECKING:  # pragma: no cover
    from ..sim.scenario import Scenario

__all__ = ["AXIS_KINDS", "DISTRIBUTIONS", "FAULT_COLUMNS", "Axis", "Point", "build_axis",
           "canonical", "dof_of", "is_number"]

AXIS_KINDS = ("grid", "random", "faults")
DISTRIBUTIONS = ("uniform", "normal", "choice")
_AXIS_KEYS = {
    "grid": ("kind", "key", "values"),
    "random": ("kind", "key", "distribution", "samples", "low", "high", "mean", "std", "values"),
    "faults": ("kind", "arms", "joints", "onsets", "Phi", "delta_bias", "delta_amp",
               "delta_omega"),
}
_NEEDS = {"uniform": ("low", "high"), "normal": ("mean", "std"), "choice": ("values",)}
#: table columns of the faults axis
FAULT_COLUMNS = ("fault.arm", "fault.joint", "fault.onset", "fault.Phi")



@dataclass(frozen=True)
class Point:
    """One value of an axis: the keys it sets and the table columns it shows."""
    settings: tuple[tuple[str, Any], ...]
    columns: dict = field(hash=False)


@dataclass(frozen=True)
class Axis:
    """One ``[[axis]]``: ``index`` is 1-based (as in the file)."""
    index: int
    kind: str
    key: str | None
    points: tuple[Point, ...]
    seed: tuple[int, int] | None = None

    @property
    def label(self) -> str:
        return f"[[axis]] #{self.index}" + (f" (key = {self.key!r})" if self.key else
                                            f" (kind = {self.kind!r})")

    @property
    def columns(self) -> tuple[str, ...]:
        return tuple(self.points[0].columns) if self.points else ()


def build_axis(table: dict, index: int, base: Scenario, seed: int, path: str,
               max_runs: int = MAX_RUNS) -> Axis:
    """One ``[[axis]]`` table as an :class:`Axis` (its points; a random axis drawn),
    every count checked against ``max_runs`` before anything is expanded."""
    kind = table.get("kind")
    key = table.get("key")
    where = f"{path}: [[axis]] #{index}" + (f" (key = {key!r})" if isinstance(key, str) else "")

    def fail(msg: str):
        raise CampaignError(f"{where}: {msg}")

    if kind not in AXIS_KINDS:
        fail(f"kind must be one of {', '.join(AXIS_KINDS)}, got {kind!r}")
    known = _AXIS_KEYS[kind]
    unknown = [k for k in table if k not in known]
    if unknown:
        fail(f"unknown key {unknown[0]!r} for kind = {kind!r} (known: {', '.join(known)})")
    if kind == "faults":
        return Axis(index, kind, None, _fault_points(table, base, fail, max_runs))
    if "key" not in table:
        fail("key is missing (a dotted scenario path such as \"learner.lam\")")
    try:
        parse_key(key)
    except CampaignError as exc:
        fail(str(exc))
    if kind == "grid":
        values = table.get("values")
        if not isinstance(values, list):
            fail(f"values must be a list, got {values!r}")
        if not values:
            fail("values is empty (an axis needs at least one value)")
        _check_count(len(values), max_runs, "values", fail)
        _no_repeats(values, "values", fail)
        for i, v in enumerate(values, start=1):
            _check_special_key(key, v, f"values[{i}]", fail)
        return Axis(index, kind, key, tuple(_point(key, v) for v in values))
    dist = table.get("distribution", "uniform")
    if dist not in DISTRIBUTIONS:
        fail(f"distribution must be one of {', '.join(DISTRIBUTIONS)}, got {dist!r}")
    for k in table:
        if k in ("low", "high", "mean", "std", "values") and k not in _NEEDS[dist]:
            fail(f"{k} does not apply to distribution = {dist!r} (it takes "
                 f"{', '.join(_NEEDS[dist])})")
    for k in _NEEDS[dist]:
        if k not in table:
            fail(f"distribution = {dist!r} needs {k}")
    n = table.get("samples")
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        fail(f"samples must be an integer >= 1, got {n!r}")
    _check_count(n, max_runs, "samples", fail)
    if dist == "choice" and isinstance(table.get("values"), list):
        for i, v in enumerate(table["values"], start=1):
            _check_special_key(key, v, f"values[{i}]", fail)
    elif key.strip() in _SPECIAL_KEYS:
        fail(f"a {dist} distribution draws numbers; {key.strip()} takes a string "
             f"(use distribution = \"choice\" or a grid)")
    ss = (seed, index)
    rng = np.random.default_rng(np.random.SeedSequence(list(ss)))
    draws = _draw(rng, dist, table, n, fail)
    return Axis(index, kind, key, tuple(_point(key, v, draw=i + 1) for i, v in enumerate(draws)),
                seed=ss)


def _draw(rng, dist: str, table: dict, n: int, fail) -> list:
    if dist == "choice":
        values = table["values"]
        if not isinstance(values, list) or not values:
            fail(f"values must be a non-empty list, got {values!r}")
        return [copy.deepcopy(values[int(i)]) for i in rng.integers(0, len(values), size=n)]
    a_name, b_name = _NEEDS[dist]
    a, b = (_numeric(table[k], k, fail) for k in (a_name, b_name))
    if n * max(a.size, 1) > MAX_DRAWN_VALUES:
        fail(f"samples = {n} draws of {max(a.size, 1)} numbers = {n * max(a.size, 1):,} "
             f"numbers exceeds the limit of {MAX_DRAWN_VALUES:,}")
    if a.shape != b.shape:
        fail(f"{a_name} and {b_name} must have the same shape, got {table[a_name]!r} and "
             f"{table[b_name]!r}")
    if dist == "uniform":
        if np.any(b < a):
            fail(f"high must be >= low, got low = {table['low']!r}, high = {table['high']!r}")
        x = rng.uniform(a, b, size=(n,) + a.shape)
    else:
        if np.any(b < 0):
            fail(f"std must be >= 0, got {table['std']!r}")
        x = rng.normal(a, b, size=(n,) + a.shape)
    return [v.tolist() for v in x] if a.ndim else [float(v) for v in x]


def _numeric(v, name: str, fail) -> np.ndarray:
    ok = is_number(v) or (isinstance(v, list) and v and all(is_number(x) for x in v))
    if not ok:
        fail(f"{name} must be a number or a list of numbers, got {v!r}")
    return np.asarray(v, dtype=float)


def _point(key: str, value, *, draw: int | None = None) -> Point:
    cols = {}
    if isinstance(value, list) and value and all(is_number(x) for x in value):
        for i, x in enumerate(value):
            cols[f"{key}[{i}]"] = x
    elif isinstance(value, (list, dict)):
        cols[key] = json.dumps(value)
    else:
        cols[key] = value
    if draw is not None:
        cols[f"{key}#draw"] = draw
    return Point(settings=((key, value),), columns=cols)


def _fault_points(table: dict, base: Scenario, fail, max_runs: int) -> tuple[Point, ...]:
    n = base.n
    dof = dof_of(base, fail)
    arms = _selection(table.get("arms", "all"), n, "arms", "arm", fail)
    joints = _selection(table.get("joints", "all"), dof, "joints", "joint", fail)
    lists = {}
    for name in ("onsets", "Phi"):
        v = table.get(name)
        if v is None:
            fail(f"{name} is missing (a list of numbers)")
        if is_number(v):
            v = [v]
        if not isinstance(v, list) or not all(is_number(x) for x in v):
            fail(f"{name} must be a list of numbers, got {v!r}")
        if not v:
            fail(f"{name} is empty (an axis needs at least one value)")
        _no_repeats(v, name, fail)
        lists[name] = v
    count = len(arms) * len(joints) * len(lists["onsets"]) * len(lists["Phi"])
    _check_count(count, max_runs, f"arms x joints x onsets x Phi = {len(arms)} x "
                 f"{len(joints)} x {len(lists['onsets'])} x {len(lists['Phi'])}", fail)
    faults = base.raw.get("faults", [])
    if isinstance(faults, dict):
        faults = [faults]
    template = dict(faults[0]) if faults else {}
    for k in ("delta_bias", "delta_amp", "delta_omega"):
        if k in table:
            if not is_number(table[k]):
                fail(f"{k} must be a number, got {table[k]!r}")
            template[k] = table[k]
    points = []
    for a, j, onset, phi in itertools.product(arms, joints, lists["onsets"], lists["Phi"]):
        fault = dict(template, arms=[a], joints=[j], onset=onset, Phi=phi)
        points.append(Point(settings=(("faults", [fault]),),
                            columns=dict(zip(FAULT_COLUMNS, (a, j, onset, phi)))))
    return tuple(points)


def _selection(sel, count: int, name: str, what: str, fail) -> list[int]:
    if sel == "all":
        return list(range(1, count + 1))
    if isinstance(sel, int) and not isinstance(sel, bool):
        sel = [sel]
    if not isinstance(sel, list) or not all(isinstance(x, int) and not isinstance(x, bool)
                                            for x in sel):
        fail(f"{name} must be \"all\" or a list of 1-based {what} numbers, got {sel!r}")
    if not sel:
        fail(f"{name} is empty (an axis needs at least one value)")
    _no_repeats(sel, name, fail)
    for x in sel:
        if not 1 <= x <= count:
            fail(f"{name}: {what} {x} does not exist (the base scenario has {count} "
                 f"{what}s, numbered from 1)")
    return list(sel)


def dof_of(base: Scenario, fail) -> int:
    """Joints per arm of the base scenario's formation (Pinocchio's nv of each arm)."""
    from ..models import load_arm
    f = base.formation
    dofs = set()
    for spec in dict.fromkeys(f.arms):
        try:
            arm = load_arm(spec, locked_joints=f.locked_joints) if f.locked_joints else load_arm(spec)
        except MmctlError as exc:
            fail(f"cannot load arm {spec!r} of the base scenario: {exc}")
        dofs.add(int(arm.nv))
    if len(dofs) != 1:
        fail(f"the base scenario's arms have different joint counts {sorted(dofs)}")
    return dofs.pop()


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_count(count: int, limit: int, what: str, fail) -> None:
    if count > limit:
        fail(f"{what} = {count:,} runs exceeds the limit of {limit:,} runs per campaign "
             f"(mmctl sweep --max-runs N raises it)")


def canonical(v) -> str:
    """A value as canonical JSON (an integer as a float: 5 and 5.0 are one value)."""
    def norm(x):
        if isinstance(x, bool) or not isinstance(x, (int, float, list, tuple, dict)):
            return x
        if isinstance(x, (int, float)):
            return float(x)
        if isinstance(x, dict):
            return {str(k): norm(y) for k, y in x.items()}
        return [norm(y) for y in x]
    return json.dumps(norm(v), sort_keys=True, default=repr)


def _no_repeats(values: list, name: str, fail) -> None:
    """Refuse a value listed twice (two runs with one run id)."""
    seen: dict[str, int] = {}
    for i, v in enumerate(values, start=1):
        c = canonical(v)
        if c in seen:
            fail(f"{name}[{i}] = {_fmt(v)} repeats {name}[{seen[c]}] (each value once: "
                 f"the same value twice is the same run)")
        seen[c] = i


#: keys a scenario takes as a plain string that names a folder or describes the run
_SPECIAL_KEYS = ("name", "description")


def _check_special_key(key: str, value, where: str, fail) -> None:
    """An axis on ``name`` sets the result-folder name: the one folder-name rule."""
    k = key.strip()
    if k == "name":
        problem = folder_name_problem(value)
        if problem:
            fail(f"{where} = {_fmt(value)}: name {problem}")
    elif k == "description" and not isinstance(value, str):
        fail(f"{where} = {_fmt(value)}: description must be a string")


def _fmt(v) -> str:
    return json.dumps(v) if isinstance(v, (list, dict)) else repr(v)
