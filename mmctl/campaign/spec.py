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
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._checks import MAX_RUNS, folder_name_problem, path_problem, shown, toml_error
from ..errors import MmctlError
from ..sim.schema import toml_repr
from ..sim.scenario import (BUILTIN, Scenario, apply_sets, horizon_steps, load_scenario,
                            scenario_from_dict)
from .axes import (AXIS_KINDS, DISTRIBUTIONS, FAULT_COLUMNS, Axis, Point,  # noqa: F401 (API)
                   build_axis, dof_of, is_number)
from .keys import CampaignError, set_key

__all__ = ["CampaignError", "CampaignSpec", "Axis", "Point", "RunPlan", "load_campaign",
           "parse_campaign", "run_id_of", "AXIS_KINDS", "DISTRIBUTIONS"]

_TOP = ("name", "description", "scenario", "duration", "seed", "axis")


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
    max_runs: int = MAX_RUNS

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
                  max_runs: int = MAX_RUNS, sets=()) -> CampaignSpec:
    """Read, expand and validate a campaign file (``duration`` overrides the file's;
    more than ``max_runs`` runs is refused before anything is expanded; ``sets``:
    ``--set SECTION.KEY=VALUE`` options for the base scenario)."""
    raw_path = str(path)
    if not raw_path.strip():
        raise CampaignError("the campaign file name is empty")
    problem = path_problem(raw_path)
    if problem:
        raise CampaignError(f"campaign file {shown(raw_path)}: {problem}")
    p = Path(path)
    if p.is_dir():
        raise CampaignError(f"campaign file {str(p)!r} is a folder, not a .toml file")
    if not p.is_file():
        raise CampaignError(f"campaign file {str(p)!r} not found")
    if raw_path.endswith(("/", os.sep)):
        raise CampaignError(f"campaign file {raw_path!r} ends with '/' but is a file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise CampaignError(f"{p}: cannot read: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8-sig")               # a byte-order mark is fine
    except UnicodeDecodeError as exc:
        raise CampaignError(f"{p}: not a UTF-8 text file (byte 0x{data[exc.start]:02x} at "
                            f"offset {exc.start})") from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{p}: invalid TOML: {toml_error(exc, text)}") from None
    except RecursionError:
        raise CampaignError(f"{p}: invalid TOML: nested too deeply") from None
    return parse_campaign(raw, path=str(p), duration=duration, max_runs=max_runs,
                          sets=sets)


def parse_campaign(raw: dict, *, path: str = "<campaign>", duration: float | None = None,
                   max_runs: int = MAX_RUNS, sets=()) -> CampaignSpec:
    """:func:`load_campaign` on an already parsed TOML dict."""
    def fail(msg: str):
        raise CampaignError(f"{path}: {msg}")

    if not isinstance(raw, dict):
        fail(f"a campaign must be a TOML table, got {type(raw).__name__}")
    if isinstance(max_runs, bool) or not isinstance(max_runs, int) or max_runs < 1:
        raise CampaignError(f"--max-runs must be an integer >= 1, got {max_runs!r}")
    unknown = sorted(set(raw) - set(_TOP))
    if unknown:
        fail(f"unknown top-level key {unknown[0]!r} (known: {', '.join(_TOP)})")
    name = raw.get("name", Path(path).stem)
    problem = folder_name_problem(name)
    if problem:
        origin = "" if "name" in raw else " (from the file name; set name = \"...\")"
        fail(f"name = {toml_repr(name)}{origin}: {problem} (it becomes "
             f"results/campaigns/<name>/)")
    description = raw.get("description", "")
    if not isinstance(description, str):
        fail(f"description = {toml_repr(description)}: must be a string")
    spec = raw.get("scenario", "paper")
    if not isinstance(spec, str) or not spec:
        fail(f"scenario must be a built-in name ({', '.join(BUILTIN)}) or a .toml path, "
             f"got {spec!r}")
    if path_problem(spec):
        fail(f"scenario = {shown(spec)}: {path_problem(spec)}")
    if spec not in BUILTIN and not Path(spec).is_absolute():
        near = Path(path).parent / spec
        if not path_problem(str(near)) and near.exists():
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
    if not is_number(T) or not T > 0:
        fail(f"{what} must be a number of seconds > 0, got {T!r}")
    if T < base.simulation.dt:
        fail(f"{what} = {T!r} is shorter than the scenario's step dt = {base.simulation.dt}")
    _horizon(base, T, what, fail)
    seed = raw.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        fail(f"seed must be an integer >= 0, got {seed!r}")
    axes_raw = raw.get("axis", [])
    if isinstance(axes_raw, dict):
        axes_raw = [axes_raw]
    if not isinstance(axes_raw, list) or not all(isinstance(a, dict) for a in axes_raw):
        fail("axis must be [[axis]] tables")
    if len(axes_raw) > 32:
        fail(f"{len(axes_raw)} [[axis]] tables: at most 32")
    _no_shared_keys(axes_raw, fail)
    axes = tuple(build_axis(a, k + 1, base, seed, path, max_runs)
                 for k, a in enumerate(axes_raw))
    total = math.prod(len(a.points) for a in axes)
    if total > max_runs:
        fail(f"{' x '.join(f'{len(a.points):,}' for a in axes)} = {total:,} runs exceeds the "
             f"limit of {max_runs:,} runs per campaign (mmctl sweep --max-runs N raises it)")
    for ax in axes:
        for pt in ax.points:
            _resolve(base, (pt,), path, T, culprit=(ax, pt), what=what)
    runs = [_resolve(base, combo, path, T, index=idx, axes=axes, what=what)
            for idx, combo in enumerate(itertools.product(*(a.points for a in axes)))]
    return CampaignSpec(path=path, name=name, description=description, raw=raw,
                        scenario_spec=spec, base=base, duration=float(T), seed=seed,
                        axes=axes, runs=runs, dof=dof_of(base, fail), max_runs=max_runs,
                        sets=tuple(sets or ()))


def _horizon(scen: Scenario, T: float, what: str, fail) -> None:
    """The horizon against the step and log limits of :mod:`mmctl._checks`."""
    try:
        horizon_steps(scen, T, what=what)
    except MmctlError as exc:
        fail(str(exc))


def _no_shared_keys(axes_raw: list, fail) -> None:
    """Two axes on one key: the later one would overwrite the earlier one's value."""
    seen: dict[str, int] = {}
    for k, a in enumerate(axes_raw, start=1):
        key = "faults" if a.get("kind") == "faults" else a.get("key")
        if not isinstance(key, str):
            continue
        key = key.strip()
        if key in seen:
            fail(f"[[axis]] #{k} (key = {key!r}): the same key as [[axis]] #{seen[key]} (two "
                 f"axes on one key: the later one overwrites the earlier; merge their values "
                 f"into one axis)")
        seen[key] = k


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
             culprit=None, what: str = "duration") -> RunPlan:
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
        scen = scenario_from_dict(raw, source=base.source, name=base.name)
        sim, bsim = scen.simulation, base.simulation
        if (sim.dt, sim.log_dt) != (bsim.dt, bsim.log_dt):      # an axis on dt / log_dt
            horizon_steps(scen, T, what=what)
    except MmctlError as exc:
        msg = str(exc)
        if msg.startswith(base.source + ": "):
            msg = msg[len(base.source) + 2:]
        if culprit:
            ax, pt = culprit
            raise CampaignError(f"{path}: {ax.label}: value {_show(pt)} is rejected: {msg}") from None
        cols = ", ".join(f"{c} = {_fmt(v)}" for c, v in values.items())
        raise CampaignError(f"{path}: run {index + 1} ({cols}) is rejected: {msg}") from None
    return RunPlan(run_id=run_id_of(raw, T), index=index, values=values, raw=raw, duration=T)


def _show(pt: Point) -> str:
    if len(pt.settings) == 1 and pt.settings[0][0] != "faults":
        return _fmt(pt.settings[0][1])
    return "(" + ", ".join(f"{c} = {_fmt(v)}" for c, v in pt.columns.items()) + ")"


def _fmt(v) -> str:
    return json.dumps(v) if isinstance(v, (list, dict)) else repr(v)


