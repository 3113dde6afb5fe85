"""Campaign files: a base scenario plus axes, expanded into validated runs.

A campaign file (TOML; ``docs/campaigns.md``)::

    scenario = "paper"          # built-in name or a path (relative to the campaign file)
    duration = 30.0             # every run's horizon (optional: the scenario's)
    seed = 1                    # seeds every random axis (optional: 0)
    [[axis]]
    kind = "grid"               # one run per value
    key = "learner.lam"
    values = [5.0, 10.0, 20.0]
    [[axis]]
    kind = "random"             # N draws: uniform (low, high) | normal (mean, std) | choice (values)
    key = "initial.q"
    distribution = "uniform"
    low = [1.5, 1.5]
    high = [2.5, 2.5]
    samples = 10
    [[axis]]
    kind = "faults"             # one single-fault run per arm x joint x onset x Phi
    arms = "all"                # or 1-based arm numbers
    joints = "all"
    onsets = [100.0, 200.0]
    Phi = [0.5, 0.9]

The campaign is the Cartesian product of its axes (a random axis contributes its N
draws as N points). Keys are dotted paths into the scenario (:mod:`.keys`). The faults
axis replaces the scenario's ``[[faults]]`` list by one fault (the scenario's first
``[[faults]]`` entry is the template for δ; ``delta_bias``, ``delta_amp``,
``delta_omega`` in the axis override it) on one arm and one joint. Axes apply in file
order, so a ``faults[0].…`` grid after a faults axis edits the generated fault.

:func:`load_campaign` checks everything before any run: the file's keys, every axis,
every axis point alone on the base scenario, then every resolved run
(:func:`~mmctl.sim.scenario.scenario_from_dict`). Any failure is one
:class:`CampaignError` line naming the campaign file, the axis (1-based, with its key)
and the value.
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MmctlError
from ..sim.scenario import BUILTIN, Scenario, apply_sets, load_scenario, scenario_from_dict
from .keys import CampaignError, parse_key, set_key

__all__ = ["CampaignError", "CampaignSpec", "Axis", "Point", "RunPlan", "load_campaign",
           "parse_campaign", "run_id_of", "AXIS_KINDS", "DISTRIBUTIONS"]

AXIS_KINDS = ("grid", "random", "faults")
DISTRIBUTIONS = ("uniform", "normal", "choice")
_TOP = ("name", "description", "scenario", "duration", "seed", "axis")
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


@dataclass(frozen=True)
class RunPlan:
    """One resolved run: its id, the swept values (table columns), the resolved
    scenario dict and the horizon."""
    run_id: str
    index: int
    values: dict
    raw: dict
    duration: float


@dataclass
class CampaignSpec:
    """A parsed, validated campaign (build with :func:`load_campaign`)."""
    path: str
    name: str
    description: str
    raw: dict
    scenario_spec: str
    base: Scenario
    duration: float
    seed: int
    axes: tuple[Axis, ...]
    runs: list[RunPlan]
    dof: int = 0
    #: ``--set SECTION.KEY=VALUE`` options applied to the base scenario
    sets: tuple[str, ...] = ()

    @property
    def columns(self) -> list[str]:
        return [c for a in self.axes for c in a.columns]

    def summary(self) -> dict:
        """The campaign for campaign.json: file contents, base scenario, axes with their
        points (random draws included) and seeds."""
        return {"path": self.path, "name": self.name, "description": self.description,
                "file": self.raw, "scenario": self.scenario_spec, "set": list(self.sets),
                "scenario_source": self.base.source, "duration": self.duration,
                "seed": self.seed, "runs": len(self.runs), "dof": self.dof,
                "axes": [{"index": a.index, "kind": a.kind, "key": a.key, "points": len(a.points),
                          "columns": list(a.columns),
                          "seed_sequence": list(a.seed) if a.seed else None,
                          "values": [p.columns for p in a.points]} for a in self.axes],
                "seeds": {"campaign": self.seed,
                          "axes": {str(a.index): list(a.seed) for a in self.axes if a.seed}}}


# --------------------------------------------------------------------------- loading
def load_campaign(path: str | Path, *, duration: float | None = None,
                  sets=()) -> CampaignSpec:
    """Read, expand and validate a campaign file (``duration`` overrides the file's;
    ``sets``: ``--set SECTION.KEY=VALUE`` options for the base scenario)."""
    if not str(path).strip():
        raise CampaignError("the campaign file name is empty")
    p = Path(path)
    if p.is_dir():
        raise CampaignError(f"campaign file {str(p)!r} is a folder, not a .toml file")
    if not p.is_file():
        raise CampaignError(f"campaign file {str(p)!r} not found")
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{p}: invalid TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        raise CampaignError(f"{p}: not UTF-8 text: {exc}") from None
    return parse_campaign(raw, path=str(p), duration=duration, sets=sets)


def parse_campaign(raw: dict, *, path: str = "<campaign>",
                   duration: float | None = None, sets=()) -> CampaignSpec:
    """:func:`load_campaign` on an already parsed TOML dict."""
    def fail(msg: str):
        raise CampaignError(f"{path}: {msg}")

    unknown = sorted(set(raw) - set(_TOP))
    if unknown:
        fail(f"unknown top-level key {unknown[0]!r} (known: {', '.join(_TOP)})")
    spec = raw.get("scenario", "paper")
    if not isinstance(spec, str) or not spec:
        fail(f"scenario must be a built-in name ({', '.join(BUILTIN)}) or a .toml path, "
             f"got {spec!r}")
    if spec not in BUILTIN and not Path(spec).is_absolute():
        near = Path(path).parent / spec
        if near.exists():
            spec = str(near)
    try:
        base = load_scenario(spec)
    except MmctlError as exc:
        fail(f"scenario = {raw.get('scenario')!r}: {exc}")
    base = apply_sets(base, sets)        # a bad --set: its own one line
    T = raw.get("duration") if duration is None else duration
    what = "--duration" if duration is not None else "duration"
    if T is None:
        T = base.simulation.duration
    if not _is_number(T) or not T > 0:
        fail(f"{what} must be a number of seconds > 0, got {T!r}")
    if T < base.simulation.dt:
        fail(f"{what} = {T!r} is shorter than the scenario's step dt = {base.simulation.dt}")
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        fail(f"seed must be an integer >= 0, got {seed!r}")
    axes_raw = raw.get("axis", [])
    if isinstance(axes_raw, dict):
        axes_raw = [axes_raw]
    if not isinstance(axes_raw, list) or not all(isinstance(a, dict) for a in axes_raw):
        fail("axis must be [[axis]] tables")
    axes = tuple(_axis(a, k + 1, base, seed, path) for k, a in enumerate(axes_raw))
    for ax in axes:
        for pt in ax.points:
            _resolve(base, (pt,), path, T, culprit=(ax, pt))
    runs = []
    for idx, combo in enumerate(itertools.product(*(a.points for a in axes))):
        runs.append(_resolve(base, combo, path, T, index=idx, axes=axes))
    return CampaignSpec(path=path, name=str(raw.get("name", Path(path).stem)),
                        description=str(raw.get("description", "")), raw=raw,
                        scenario_spec=spec, base=base, duration=float(T), seed=seed,
                        axes=axes, runs=runs, dof=_dof(base, fail), sets=tuple(sets or ()))


def run_id_of(raw: dict, duration: float) -> str:
    """The content address of a run: sha256 of the resolved scenario dict (canonical
    JSON) and the horizon, first 16 hex digits."""
    blob = json.dumps({"scenario": raw, "duration": float(duration)}, sort_keys=True,
                      separators=(",", ":"), default=_json_default)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _json_default(o):
    if isinstance(o, tuple):
        return list(o)
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(f"not JSON: {o!r}")


def _resolve(base: Scenario, combo, path: str, T: float, *, index: int = 0, axes=(),
             culprit=None) -> RunPlan:
    raw = copy.deepcopy(base.raw)
    values: dict = {}
    for k, pt in enumerate(combo):
        for key, value in pt.settings:
            try:
                set_key(raw, key, value)
            except CampaignError as exc:
                ax = culprit[0] if culprit else axes[k]
                raise CampaignError(f"{path}: {ax.label}: {exc}") from None
        values.update(pt.columns)
    try:
        scenario_from_dict(raw, source=base.source, name=base.name)
    except MmctlError as exc:
        msg = str(exc)
        if msg.startswith(base.source + ": "):
            msg = msg[len(base.source) + 2:]
        if culprit:
            ax, pt = culprit
            raise CampaignError(f"{path}: {ax.label}: value {_show(pt)} is rejected: {msg}") from None
        shown = ", ".join(f"{c} = {_fmt(v)}" for c, v in values.items())
        raise CampaignError(f"{path}: run {index + 1} ({shown}) is rejected: {msg}") from None
    return RunPlan(run_id=run_id_of(raw, T), index=index, values=values, raw=raw, duration=T)


def _show(pt: Point) -> str:
    if len(pt.settings) == 1 and pt.settings[0][0] != "faults":
        return _fmt(pt.settings[0][1])
    return "(" + ", ".join(f"{c} = {_fmt(v)}" for c, v in pt.columns.items()) + ")"


def _fmt(v) -> str:
    return json.dumps(v) if isinstance(v, (list, dict)) else repr(v)


# --------------------------------------------------------------------------- axes
def _axis(table: dict, index: int, base: Scenario, seed: int, path: str) -> Axis:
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
        return Axis(index, kind, None, _fault_points(table, base, fail))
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
    ok = _is_number(v) or (isinstance(v, list) and v and all(_is_number(x) for x in v))
    if not ok:
        fail(f"{name} must be a number or a list of numbers, got {v!r}")
    return np.asarray(v, dtype=float)


def _point(key: str, value, *, draw: int | None = None) -> Point:
    cols = {}
    if isinstance(value, list) and value and all(_is_number(x) for x in value):
        for i, x in enumerate(value):
            cols[f"{key}[{i}]"] = x
    elif isinstance(value, (list, dict)):
        cols[key] = json.dumps(value)
    else:
        cols[key] = value
    if draw is not None:
        cols[f"{key}#draw"] = draw
    return Point(settings=((key, value),), columns=cols)


def _fault_points(table: dict, base: Scenario, fail) -> tuple[Point, ...]:
    n = base.n
    dof = _dof(base, fail)
    arms = _selection(table.get("arms", "all"), n, "arms", "arm", fail)
    joints = _selection(table.get("joints", "all"), dof, "joints", "joint", fail)
    lists = {}
    for name in ("onsets", "Phi"):
        v = table.get(name)
        if v is None:
            fail(f"{name} is missing (a list of numbers)")
        if _is_number(v):
            v = [v]
        if not isinstance(v, list) or not all(_is_number(x) for x in v):
            fail(f"{name} must be a list of numbers, got {v!r}")
        if not v:
            fail(f"{name} is empty (an axis needs at least one value)")
        lists[name] = v
    faults = base.raw.get("faults", [])
    if isinstance(faults, dict):
        faults = [faults]
    template = dict(faults[0]) if faults else {}
    for k in ("delta_bias", "delta_amp", "delta_omega"):
        if k in table:
            if not _is_number(table[k]):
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
    for x in sel:
        if not 1 <= x <= count:
            fail(f"{name}: {what} {x} does not exist (the base scenario has {count} "
                 f"{what}s, numbered from 1)")
    return list(sel)


def _dof(base: Scenario, fail) -> int:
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


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
