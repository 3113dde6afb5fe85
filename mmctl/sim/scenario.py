"""Scenario files: TOML -> typed, frozen, validated dataclasses.

A scenario is the single source of truth for one experiment: the formation (which
arms, where, which gravity), the communication graph, the leader trajectory, the
initial states, the disturbance, the observer / QPPC / sliding-surface / learner /
fault-compensation parameters, the actuator faults and the step size. The package
ships ``paper.toml`` (our defended reading of Tables 2-3), ``paper-literal.toml``
(Tables 2-3 exactly as printed), ``ur5-formation.toml`` (example-robot-data arms) and
``any-arm.toml`` (one gain set for any arm). A file of your own starts with
``extends = "any-arm"`` and holds only what differs; ``--set qppc.Ta=10`` changes one
key from the command line (:mod:`mmctl.sim.scenario_merge`).

Every section maps onto a dataclass (the experiment's own sections onto those of
:mod:`mmctl.sim.scenario_config`, importable from here too; the components' sections
onto their parameter dataclasses). Every value is checked when the file is loaded,
before any run, against the schema of :mod:`mmctl.sim.schema` (type -- a bool or a
string is never a number --, finiteness, range, shape, sizes against the limits of
:mod:`mmctl._checks`), then by the component's own frozen parameter dataclass. A bad
value gives one :class:`~mmctl.errors.ScenarioError` line naming the file, the TOML
section and key as written, the value, and 1-based indices, e.g.
``my.toml: [graph] edges[3] = [1, 9]: follower 9 outside 1..7``.
"""
from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..control.actuators import ActuatorParams
from ..control.basis import BASIS_OPTIONS_PARAMS
from ..control.controller import LearnerOptions
from ..control.disturbance_observer import DisturbanceObserverParams
from ..control.compensation import FaultCompensationParams
from ..control.faults import FaultParams
from ..control.learners import LEARNER_PARAMS
from ..control.qppc import QPPCParams
from ..control.surfaces import SURFACE_PARAMS
from .._checks import toml_error
from .._params import declared
from ..errors import MmctlError, ScenarioError
from ..multiagent.graph import CommGraph
from ..multiagent.observer import ObserverParams
from . import schema as sc
from .scenario_checks import (  # noqa: F401 (API)
    check_cross,
    check_dims,
    check_dof,
    check_folder_name,
    horizon_steps,
    in_range,
)
from .plant import PlantConfig
from .scenario_config import (
    ComponentConfig,
    DisturbanceConfig,
    FeedforwardConfig,
    FormationConfig,
    GraphConfig,
    InitialConfig,
    LeaderConfig,
    SimulationConfig,
)
from .network_config import (NETWORK_KEYS, SENSORS_KEYS, NetworkConfig,
                             SensorsConfig, check_network_cross)
from .schema import Bad, toml_repr
from .scenario_merge import (  # noqa: F401 (API)
    BUILTIN,
    EXTENDS,
    blame_set,
    builtin_path,
    merge_tables,
    parse_sets,
    read_toml,
    resolve_extends,
    shipped_scenarios,
)

#: per-joint vectors derived from the arm (see :func:`joint_vector`)
ARM_DERIVED = ("neutral", "mid_limits")


@dataclass(frozen=True)
class Scenario:
    """A whole experiment. Build with :func:`load_scenario`."""
    name: str
    description: str
    source: str
    simulation: SimulationConfig
    formation: FormationConfig
    graph: GraphConfig
    leader: LeaderConfig
    initial: InitialConfig
    disturbance: DisturbanceConfig
    feedforward: FeedforwardConfig
    observer: ObserverParams
    qppc: QPPCParams
    surface: ComponentConfig
    learner: ComponentConfig
    compensation: FaultCompensationParams
    faults: tuple[FaultParams, ...]
    raw: dict = field(repr=False, default_factory=dict)
    actuators: ActuatorParams = field(default_factory=ActuatorParams)
    plant: PlantConfig = field(default_factory=PlantConfig)
    disturbance_observer: DisturbanceObserverParams = field(
        default_factory=DisturbanceObserverParams)
    #: the files this one extends, nearest first (``extends``; empty if none)
    extends: tuple[str, ...] = ()
    #: issue 20: the message model of the graph and the sensors (None: ideal, as the
    #: paper; mmctl.sim.network_config)
    network: NetworkConfig | None = None
    sensors: SensorsConfig | None = None

    @property
    def n(self) -> int:
        return len(self.formation.arms)

    def comm_graph(self) -> CommGraph:
        """The communication graph as a :class:`CommGraph` (validated)."""
        edges = [(a - 1, b - 1) for a, b in self.graph.edges]
        return CommGraph.from_edges(self.n, edges, pinned=[p - 1 for p in self.graph.pinned])

    def with_overrides(self, overrides: dict) -> "Scenario":
        """A copy built from this scenario's TOML with ``{section: {key: value}}``
        merged in (validated like a file)."""
        raw = merge_tables(self.raw, overrides)
        return scenario_from_dict(raw, source=self.source + " (+overrides)", name=self.name,
                                  bases=self.extends)


# --------------------------------------------------------------------------- loading
def resolve_scenario_path(spec: str | Path | None) -> Path:
    """A built-in name (``paper``), a path to a .toml file, or None (= ``paper``)."""
    if spec is None:
        spec = "paper"
    if str(spec) == "" or "\x00" in str(spec):
        raise ScenarioError(f"scenario {str(spec)!r}: give a .toml path or one of "
                            f"{', '.join(BUILTIN)}")
    p = Path(spec)
    if p.is_dir():
        raise ScenarioError(f"scenario {str(p)!r} is a directory, not a scenario file "
                            f"(give a .toml file)")
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ScenarioError(f"scenario file {str(p)!r} not found")
        return p
    if str(spec) in BUILTIN:
        return builtin_path(str(spec))
    raise ScenarioError(f"unknown scenario {str(spec)!r}: give a .toml path or one of "
                        f"{', '.join(BUILTIN)}")


def load_scenario(spec: str | Path | None = None, *, sets=None) -> Scenario:
    """Load and validate a scenario (built-in name or TOML path). A file's ``extends``
    chain is merged in first (:mod:`mmctl.sim.scenario_merge`); ``sets`` are
    ``--set SECTION.KEY=VALUE`` strings applied on top. What is validated, and kept
    as ``raw``, is the merged result; a problem at a key a ``--set`` gave is reported
    with that option instead of the file."""
    path = resolve_scenario_path(spec)
    raw, bases = resolve_extends(read_toml(path), path)
    name = raw.get("name", path.stem)
    scen = scenario_from_dict(raw, source=str(path), name=name, bases=bases)
    return apply_sets(scen, sets) if sets else scen


def apply_sets(scen: Scenario, sets) -> Scenario:
    """``scen`` with ``--set SECTION.KEY=VALUE`` strings merged over its ``raw`` and
    validated again (the one-line message names the option when the problem is at a
    key it set; :func:`mmctl.sim.scenario_merge.blame_set`)."""
    if not sets:
        return scen
    over, parsed = parse_sets(sets, _TOP_KEYS)
    merged = merge_tables(scen.raw, over)
    try:
        return scenario_from_dict(merged, source=scen.source,
                                  name=merged.get("name", scen.name), bases=scen.extends)
    except ScenarioError as exc:
        raise ScenarioError(blame_set(str(exc), scen.source, parsed)) from None


_TOP_KEYS = ("name", "description", "simulation", "formation", "graph", "leader", "initial",
             "disturbance", "feedforward", "observer", "qppc", "surface", "learner",
             "compensation", "faults", "actuators", "plant", "disturbance_observer",
             "network", "sensors")

#: plain sections: TOML table name -> dataclass (every key declared, mmctl._params)
SECTIONS: dict[str, type] = {
    "simulation": SimulationConfig, "formation": FormationConfig, "graph": GraphConfig,
    "leader": LeaderConfig, "initial": InitialConfig, "disturbance": DisturbanceConfig,
    "feedforward": FeedforwardConfig, "observer": ObserverParams, "qppc": QPPCParams,
    "compensation": FaultCompensationParams, "actuators": ActuatorParams,
    "plant": PlantConfig, "disturbance_observer": DisturbanceObserverParams,
}
#: component sections: name -> (kind registry, default kind, extra non-parameter keys)
COMPONENTS: dict[str, tuple[dict, str, dict]] = {
    "surface": (SURFACE_PARAMS, "agitsmc", {}),
    "learner": (LEARNER_PARAMS, "cnnodp", sc.LEARNER_EXTRA),
}
# the [learner] keys of no learner class, from their declarations
sc.LEARNER_EXTRA.update(sc.declared_keys("learner", LearnerOptions), basis_options=None)
sc.BASIS_OPTIONS.update({kind: sc.Table(sc.declared_keys(f"learner.basis.{kind}", *classes))
                         for kind, classes in BASIS_OPTIONS_PARAMS.items()})

def scenario_from_dict(raw: dict, *, source: str = "<dict>", name: str | None = None,
                       bases: tuple = ()) -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML). An ``extends`` key is
    resolved against the folder of ``source`` (the current folder for ``"<dict>"``);
    ``bases``: the files an already resolved dict extended (recorded only)."""
    try:
        if isinstance(raw, dict) and EXTENDS in raw:
            here = Path(source) if Path(source).suffix == ".toml" else Path("<dict>.toml")
            raw, bases = resolve_extends(raw, here)
        return _scenario_from_dict(raw, source, name, tuple(str(b) for b in bases))
    except ScenarioError as exc:
        msg = str(exc)
        if not msg.startswith(source):
            msg = f"{source}: {msg}"
        raise ScenarioError(msg) from None
    except MmctlError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def _key_error(where: str, key: str, value: Any, bad: Bad) -> ScenarioError:
    """``[section] key = value: problem`` (or ``key[i] = entry`` for a list entry)."""
    if bad.index is not None:
        return ScenarioError(f"{where} {key}[{bad.index}] = {toml_repr(bad.value)}: "
                             f"{bad.problem}")
    return ScenarioError(f"{where} {key} = {toml_repr(value)}: {bad.problem}")


def _check_table(table: Any, where: str, keys: dict) -> dict:
    """Check every key of one TOML table against ``keys`` (key -> checker)."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{where} = {toml_repr(table)}: must be a table "
                            f"({where} followed by key = value lines)")
    out = {}
    for key, v in table.items():
        if key not in keys:
            raise ScenarioError(f"{where}: unknown key {key!r} (known: {', '.join(keys)})")
        try:
            out[key] = keys[key](v)
        except Bad as exc:
            raise _key_error(where, key, v, exc) from None
    return out


def _field_keys(section: str, cls, *more: str) -> dict:
    return {f.name: sc.checker_for_field(section, f, *more) for f in dataclasses.fields(cls)}


#: "Owner.key problem" as the components word their ParameterError
_COMPONENT_MSG = re.compile(r"^[A-Za-z_]\w*(?:\([^)]*\))?\.(\w+) (.*)$", re.S)
_OWNER_PREFIX = re.compile(r"^[A-Za-z_]\w*(?:\([^)]*\))?: (.*)$", re.S)


def _translate(msg: str, where: str, table: dict, cls) -> str:
    """A component's ParameterError, reworded with the TOML key instead of the class
    field (``QPPCParams.beta_inf must be < beta0`` -> ``[qppc] beta_inf = 0.9: must
    be < beta0``)."""
    m = _COMPONENT_MSG.match(msg)
    if m:
        key, rest = m.groups()
        rest = re.sub(r",? got [^,]*$", "", rest).strip()
        if key in table:
            return f"{where} {key} = {toml_repr(table[key])}: {rest}"
        fields = {f.name: f for f in dataclasses.fields(cls)} if cls else {}
        if key in fields:
            return f"{where} {key} (default {toml_repr(fields[key].default)}): {rest}"
        return f"{where} {key}: {rest}"
    m = _OWNER_PREFIX.match(msg)
    return f"{where}: {m.group(1) if m else msg}"


def _build(cls, table: dict, where: str):
    """``cls(**table)`` for an already checked table; a component's own range checks
    are reworded with the TOML key (:func:`_translate`)."""
    try:
        return cls(**table)
    except ScenarioError as exc:
        if str(exc).startswith("["):
            raise
        raise ScenarioError(_translate(str(exc), where, table, cls)) from None
    except (MmctlError, TypeError, ValueError) as exc:
        raise ScenarioError(_translate(str(exc), where, table, cls)) from None


def _section(raw: dict, name: str):
    cls = SECTIONS[name]
    where = f"[{name}]"
    keys = _field_keys(name, cls)
    table = _check_table(raw.get(name, {}), where, keys)
    for p in declared(cls):
        if p.required and p.name not in table:
            raise ScenarioError(f"{where} {p.name} is required: give "
                                f"{keys[p.name].describe()}")
    return _build(cls, table, where)


#: sections whose absence means "ideal" (the Scenario field is None): name -> (class, keys)
OPTIONAL_SECTIONS: dict[str, tuple[type, dict]] = {
    "network": (NetworkConfig, NETWORK_KEYS), "sensors": (SensorsConfig, SENSORS_KEYS)}


def _optional(raw: dict, name: str):
    if name not in raw:
        return None
    cls, keys = OPTIONAL_SECTIONS[name]
    where = f"[{name}]"
    return _build(cls, _check_table(raw[name], where, keys), where)


def _component(raw: dict, name: str) -> ComponentConfig:
    """A component section: ``kind`` picks the active one; its parameters are the
    section's plain keys, or a sub-table named after the kind (``[surface.case1]``).
    Every kind's sub-table present is validated, so a file can carry the parameters
    of all alternatives (Table 4) and switch between them with ``kind`` alone."""
    registry, default_kind, extra = COMPONENTS[name]
    where = f"[{name}]"
    table = raw.get(name, {})
    if not isinstance(table, dict):
        raise ScenarioError(f"{name} = {toml_repr(table)}: must be a table "
                            f"([{name}] followed by key = value lines)")
    table = dict(table)
    kind_check = sc.Choice(tuple(registry))
    kind = table.pop("kind", default_kind)
    try:
        kind_check(kind)
    except Bad as exc:
        raise _key_error(where, "kind", kind, exc) from None
    options = {}
    for k in list(table):
        if k in extra:
            options[k] = table.pop(k)
    options = _learner_options(options, where) if extra else options
    subs, checked = {}, {}
    for k in list(table):
        if k in registry:
            v = table.pop(k)
            sub_where = f"[{name}.{k}]"
            cls = registry[k]
            checked[k] = _check_table(v, sub_where, _field_keys(f"{name}.{k}", cls, name))
            _build(cls, checked[k], sub_where)       # validate the alternatives too
            subs[k] = dict(v)
    cls = registry[kind]
    flat = _check_table(table, where, _field_keys(f"{name}.{kind}", cls, name)) if table else {}
    merged = dict(checked.get(kind, {}))
    merged.update(flat)
    try:
        params = cls(**merged)
    except (MmctlError, TypeError, ValueError) as exc:
        m = _COMPONENT_MSG.match(str(exc))
        key = m.group(1) if m else None
        at = where if key in flat else f"[{name}.{kind}]" if key in merged else where
        raise ScenarioError(_translate(str(exc), at, merged, cls)) from None
    options["alternatives"] = subs
    return ComponentConfig(kind=kind, params=params, options=options)


def _learner_options(options: dict, where: str) -> dict:
    """``basis``, ``basis_options`` (checked for that basis, then built once) and
    ``effort`` of the [learner] section."""
    out = {}
    for k in ("basis", "effort"):
        if k in options:
            try:
                out[k] = sc.LEARNER_EXTRA[k](options[k])
            except Bad as exc:
                raise _key_error(where, k, options[k], exc) from None
    if "basis_options" in options:
        basis = out.get("basis", "paper")
        v = options["basis_options"]
        try:
            out["basis_options"] = sc.BASIS_OPTIONS[basis](v)
        except Bad as exc:
            raise _key_error(where, "basis_options", v, exc) from None
        from ..control.basis import make_basis
        try:
            make_basis(basis, **dict(out["basis_options"]))
        except (MmctlError, TypeError, ValueError) as exc:
            m = _COMPONENT_MSG.match(str(exc)) or _OWNER_PREFIX.match(str(exc))
            problem = m.groups()[-1] if m else str(exc)
            raise ScenarioError(f"{where} basis_options = {toml_repr(v)}: {problem}") from None
    return out


def _faults(raw: dict, n: int, N: int | None) -> tuple[FaultParams, ...]:
    faults_raw = raw.get("faults", [])
    if isinstance(faults_raw, dict):
        faults_raw = [faults_raw]
    if not isinstance(faults_raw, list) or not all(isinstance(f, dict) for f in faults_raw):
        raise ScenarioError(f"faults = {toml_repr(faults_raw)}: must be [[faults]] tables "
                            f"(an array of tables)")
    keys = _field_keys("faults", FaultParams)
    out = []
    for k, f in enumerate(faults_raw, start=1):
        where = f"[[faults]] #{k}"
        t = _check_table(f, where, keys)
        for key, count, noun in (("arms", n, "arm"), ("joints", N, "joint")):
            sel = t.get(key, "all")
            if sel == "all":
                t[key] = None
                continue
            if count is not None:
                in_range(where, key, sel, count, noun)
            t[key] = tuple(x - 1 for x in sel)
        out.append(_build(FaultParams, t, where))
    return tuple(out)


def _scenario_from_dict(raw: dict, source: str, name: str | None, bases: tuple) -> Scenario:
    if not isinstance(raw, dict):
        raise ScenarioError("a scenario must be a TOML table")
    unknown = sorted(set(raw) - set(_TOP_KEYS))
    if unknown:
        raise ScenarioError(f"unknown top-level key {unknown[0]!r} (known: {', '.join(_TOP_KEYS)})")
    name = raw.get("name", "scenario") if name is None else name
    try:
        check_folder_name(name)
    except Bad as exc:
        origin = "" if "name" in raw else " (from the file name; set name = \"...\")"
        raise ScenarioError(f"name = {toml_repr(name)}{origin}: {exc.problem}") from None
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise ScenarioError(f"description = {toml_repr(description)}: must be a string, "
                            f"not {sc._kind(description)}")
    secs = {k: _section(raw, k) for k in SECTIONS}
    comps = {k: _component(raw, k) for k in COMPONENTS}
    n = len(secs["formation"].arms)
    N = check_dims(secs)
    faults = _faults(raw, n, N)
    optional = {k: _optional(raw, k) for k in OPTIONAL_SECTIONS}
    scen = Scenario(name=name, description=description, source=source, faults=faults,
                    raw=raw, extends=bases, **secs, **comps, **optional)
    check_cross(scen, N)
    check_network_cross(scen)
    return scen


#: the old name of :func:`mmctl.sim.scenario_merge.merge_tables`
_deep_merge = merge_tables


def arm_vector(arm, kind: str) -> np.ndarray:
    """(N,) per-joint values derived from an arm: ``"neutral"`` (its neutral
    configuration) or ``"mid_limits"`` (the middle of each joint's position limits;
    the neutral value where the limits are not finite or span more than 2π)."""
    m = arm.model
    if m.nq != m.nv:
        raise ScenarioError(f"{arm.name}: {kind!r} needs one position per joint "
                            f"(nq = {m.nq}, nv = {m.nv})")
    neutral = np.asarray(pin.neutral(m), dtype=float).copy()
    if kind == "neutral":
        return neutral
    lo, hi = np.asarray(m.lowerPositionLimit, float), np.asarray(m.upperPositionLimit, float)
    ok = np.isfinite(lo) & np.isfinite(hi) & (hi > lo) & (hi - lo <= 2 * math.pi + 1e-9)
    with np.errstate(invalid="ignore", over="ignore"):
        mid = 0.5 * (lo + hi)
    return np.where(ok, mid, neutral)


def joint_vector(values, N: int, what: str, arm=None, leader=None) -> np.ndarray:
    """A per-joint vector of length N: numbers (scalars broadcast, :func:`as_array`),
    or a word derived from ``arm`` (:data:`ARM_DERIVED`) or ``"leader"`` (the vector
    ``leader``, q_L(0))."""
    if isinstance(values, str):
        if values == "leader" and leader is not None:
            return np.asarray(leader, dtype=float).copy()
        if values in ARM_DERIVED and arm is not None:
            return arm_vector(arm, values)
        raise ScenarioError(f"{what} = {toml_repr(values)}: not available here")
    return as_array(values, N, what)


def as_array(values, N: int, what: str) -> np.ndarray:
    """A per-joint vector of length N (scalars broadcast)."""
    a = np.atleast_1d(np.asarray(values, dtype=float))
    if a.size == 1:
        a = np.full(N, float(a[0]))
    if a.shape != (N,):
        raise ScenarioError(f"{what} has {a.size} entries, the arms have {N} joints")
    return a
