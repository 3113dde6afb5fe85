"""Scenario files: TOML -> typed, frozen, validated dataclasses.

A scenario is the single source of truth for one experiment: the formation (which
arms, where, which gravity), the communication graph, the leader trajectory, the
initial states, the disturbance, the observer / QPPC / sliding-surface / learner /
fault-compensation parameters, the actuator faults and the step size. The package
ships ``paper.toml`` (our defended reading of Tables 2-3), ``paper-literal.toml``
(Tables 2-3 exactly as printed) and ``ur5-formation.toml`` (example-robot-data arms).
Copy one, edit it, and run ``mmctl run my.toml``.

Every section maps onto a dataclass; an unknown key is rejected with the key, the
section and the file named; component parameters are validated by the component's
own frozen dataclass at load time, so a bad gain fails before any simulation starts.
"""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..control.compensation import FaultCompensationParams
from ..control.faults import FaultParams
from ..control.learners import LEARNER_PARAMS
from ..control.qppc import QPPCParams
from ..control.surfaces import SURFACE_PARAMS
from ..errors import MmctlError, ScenarioError
from ..multiagent.graph import CommGraph
from ..multiagent.observer import ObserverParams

#: scenarios shipped with the package (``mmctl run NAME``)
BUILTIN = ("paper", "paper-literal", "ur5-formation")

FEEDFORWARD_KINDS = ("none", "gravity", "nonlinear")
INTEGRATORS = ("semi-implicit-euler", "rk4")
DYNAMICS_BACKENDS = ("auto", "combined", "batched")
GRAVITY_MODES = ("paper", "physical", "none")


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class SimulationConfig:
    """[simulation]: fixed step ``dt`` (s), logging period ``log_dt`` (s), horizon;
    ``log_arms``: the arms written to trajectory.npz ("default": all up to 64 arms, else
    16 spread from the first to the last; "all"; or a list of 1-based arms; metrics
    always cover every arm); ``dynamics``: the rigid-body backend ("auto": the combined
    Pinocchio model below 100 arms, the batched per-arm one from 100 on; "combined";
    "batched"); ``threads``: threads of the batched backend's Pinocchio calls."""
    duration: float = 350.0
    dt: float = 1e-3
    log_dt: float = 0.01
    integrator: str = "semi-implicit-euler"
    log_arms: str | tuple[int, ...] = "default"
    dynamics: str = "auto"
    threads: int = 1

    def __post_init__(self):
        la = self.log_arms
        if not (la in ("default", "all") or (isinstance(la, tuple) and la and all(
                isinstance(a, int) and not isinstance(a, bool) and a >= 1 for a in la))):
            raise ScenarioError(f"[simulation] log_arms = {la!r}: must be \"default\", \"all\" "
                                f"or a non-empty list of 1-based arm numbers")
        if self.dynamics not in DYNAMICS_BACKENDS:
            raise ScenarioError(f"[simulation] dynamics = {self.dynamics!r}: must be one of "
                                f"{', '.join(DYNAMICS_BACKENDS)}")
        if isinstance(self.threads, bool) or not isinstance(self.threads, int) or \
                not 1 <= self.threads <= 256:
            raise ScenarioError(f"[simulation] threads = {self.threads!r}: must be a whole "
                                f"number from 1 to 256")
        for name in ("duration", "dt", "log_dt"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v <= 0:
                raise ScenarioError(f"[simulation] {name} must be a number > 0, got {v!r}")
        if self.log_dt < self.dt:
            raise ScenarioError(f"[simulation] log_dt ({self.log_dt}) must be >= dt ({self.dt})")
        if self.dt > self.duration:
            raise ScenarioError(f"[simulation] dt ({self.dt}) exceeds duration ({self.duration})")
        if self.integrator not in INTEGRATORS:
            raise ScenarioError(f"[simulation] integrator must be one of {INTEGRATORS}, "
                                f"got {self.integrator!r}")

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))

    @property
    def log_every(self) -> int:
        return max(1, int(round(self.log_dt / self.dt)))


@dataclass(frozen=True)
class FormationConfig:
    """[formation]: arm specs (Table-2 name, URDF path or example-robot-data name),
    base poses ``[x, y, z, roll, pitch, yaw]`` (m, rad; default: a row along x),
    gravity mode and the paper's constant gravity vector, locked joints for
    example-robot-data arms (e.g. grippers)."""
    arms: tuple[str, ...] = ()
    base_poses: tuple[tuple[float, ...], ...] | None = None
    gravity: str = "paper"
    paper_gravity: tuple[float, ...] | None = None
    locked_joints: tuple[str, ...] = ()
    spacing: float | None = None

    def __post_init__(self):
        if not self.arms:
            raise ScenarioError("[formation] arms must list at least one arm")
        if self.gravity not in GRAVITY_MODES:
            raise ScenarioError(f"[formation] gravity must be one of {GRAVITY_MODES}, "
                                f"got {self.gravity!r}")
        if self.base_poses is not None:
            if len(self.base_poses) != len(self.arms):
                raise ScenarioError(f"[formation] base_poses has {len(self.base_poses)} entries "
                                    f"for {len(self.arms)} arms")
            for k, p in enumerate(self.base_poses):
                if len(p) != 6:
                    raise ScenarioError(f"[formation] base_poses[{k}] must be [x, y, z, roll, "
                                        f"pitch, yaw], got {list(p)!r}")


@dataclass(frozen=True)
class GraphConfig:
    """[graph]: ``edges = [[from, to], ...]`` (1-based followers; ``to`` receives from
    ``from``) and ``pinned`` (1-based followers that receive the leader)."""
    edges: tuple[tuple[int, int], ...] = ()
    pinned: tuple[int, ...] = ()


@dataclass(frozen=True)
class LeaderConfig:
    """[leader]: q_L(t) = amplitude * sin(omega t) + offset (Table 3), per joint."""
    amplitude: tuple[float, ...] = (0.3, 0.3)
    omega: float = 0.08
    offset: tuple[float, ...] = (0.2, -0.2)


@dataclass(frozen=True)
class InitialConfig:
    """[initial]: per-joint initial states, the same for every follower (Table 3)."""
    q: tuple[float, ...] = (2.0, 2.0)
    dq: tuple[float, ...] = (0.0, 0.0)
    qhat: tuple[float, ...] = (0.2, 0.2)
    v: tuple[float, ...] = (0.0, 0.0)
    h: tuple[float, ...] = (0.0, 0.0)


@dataclass(frozen=True)
class DisturbanceConfig:
    """[disturbance]: Γ_i = amplitude * sin(omega t) + bias (Table 3), per joint, from
    ``onset`` (s) on the arms listed in ``arms`` (1-based, or "all")."""
    amplitude: tuple[float, ...] = (0.25, 0.25)
    omega: float = 3.0
    bias: tuple[float, ...] = (0.0, 0.0)
    onset: float = 0.0
    arms: str | tuple[int, ...] = "all"

    def __post_init__(self):
        if not isinstance(self.onset, (int, float)) or isinstance(self.onset, bool) \
                or not math.isfinite(self.onset) or self.onset < 0:
            raise ScenarioError(f"[disturbance] onset must be a number >= 0, got {self.onset!r}")
        if self.arms != "all" and not (isinstance(self.arms, tuple) and all(
                isinstance(a, int) and not isinstance(a, bool) and a >= 1 for a in self.arms)):
            raise ScenarioError(f"[disturbance] arms must be \"all\" or a list of 1-based arm "
                                f"indices, got {self.arms!r}")


@dataclass(frozen=True)
class FeedforwardConfig:
    """[feedforward]: model terms the controller adds to its command. ``none`` is the
    paper; ``gravity`` adds G(q); ``nonlinear`` adds C(q, q̇) q̇ + G(q), all from
    Pinocchio. ``scale`` multiplies it (1.0 = exact model)."""
    kind: str = "none"
    scale: float = 1.0

    def __post_init__(self):
        if self.kind not in FEEDFORWARD_KINDS:
            raise ScenarioError(f"[feedforward] kind must be one of {FEEDFORWARD_KINDS}, "
                                f"got {self.kind!r}")


@dataclass(frozen=True)
class ComponentConfig:
    """A component chosen by ``kind`` with its validated parameter dataclass."""
    kind: str
    params: Any
    options: dict = field(default_factory=dict)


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

    @property
    def n(self) -> int:
        return len(self.formation.arms)

    def comm_graph(self) -> CommGraph:
        """The communication graph as a :class:`CommGraph` (validated)."""
        edges = [(a - 1, b - 1) for a, b in self.graph.edges]
        return CommGraph.from_edges(self.n, edges, pinned=[p - 1 for p in self.graph.pinned])

    def replace(self, **sections) -> "Scenario":
        """A copy with some sections replaced (dataclasses.replace semantics)."""
        return dataclasses.replace(self, **sections)

    def with_overrides(self, overrides: dict) -> "Scenario":
        """A copy built from this scenario's TOML with ``{section: {key: value}}``
        merged in (validated like a file)."""
        raw = _deep_merge(self.raw, overrides)
        return scenario_from_dict(raw, source=self.source + " (+overrides)", name=self.name)


# --------------------------------------------------------------------------- loading
def builtin_path(name: str) -> Path:
    """Path of a scenario shipped in the package."""
    ref = resources.files("mmctl.scenarios").joinpath(f"{name}.toml")
    return Path(str(ref))


def resolve_scenario_path(spec: str | Path | None) -> Path:
    """A built-in name (``paper``), a path to a .toml file, or None (= ``paper``)."""
    if spec is None:
        spec = "paper"
    p = Path(spec)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ScenarioError(f"scenario file {str(p)!r} not found")
        return p
    if str(spec) in BUILTIN:
        return builtin_path(str(spec))
    raise ScenarioError(f"unknown scenario {str(spec)!r}: give a .toml path or one of "
                        f"{', '.join(BUILTIN)}")


def load_scenario(spec: str | Path | None = None) -> Scenario:
    """Load and validate a scenario (built-in name or TOML path)."""
    path = resolve_scenario_path(spec)
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: invalid TOML: {exc}") from None
    name = raw.get("name", path.stem)
    return scenario_from_dict(raw, source=str(path), name=name)


_TOP_KEYS = ("name", "description", "simulation", "formation", "graph", "leader", "initial",
             "disturbance", "feedforward", "observer", "qppc", "surface", "learner",
             "compensation", "faults")


def scenario_from_dict(raw: dict, *, source: str = "<dict>", name: str | None = None) -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML)."""
    try:
        return _scenario_from_dict(raw, source, name)
    except ScenarioError as exc:
        msg = str(exc)
        if not msg.startswith(source):
            msg = f"{source}: {msg}"
        raise ScenarioError(msg) from None
    except MmctlError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def _scenario_from_dict(raw: dict, source: str, name: str | None) -> Scenario:
    unknown = sorted(set(raw) - set(_TOP_KEYS))
    if unknown:
        raise ScenarioError(f"unknown top-level key {unknown[0]!r} (known: {', '.join(_TOP_KEYS)})")
    sim = _section(SimulationConfig, raw, "simulation")
    form = _section(FormationConfig, raw, "formation")
    graph = _section(GraphConfig, raw, "graph")
    leader = _section(LeaderConfig, raw, "leader")
    init = _section(InitialConfig, raw, "initial")
    dist = _section(DisturbanceConfig, raw, "disturbance")
    ff = _section(FeedforwardConfig, raw, "feedforward")
    observer = _section(ObserverParams, raw, "observer")
    qppc = _section(QPPCParams, raw, "qppc")
    surface = _component(raw, "surface", SURFACE_PARAMS, default_kind="agitsmc",
                         extra_keys=())
    learner = _component(raw, "learner", LEARNER_PARAMS, default_kind="cnnodp",
                         extra_keys=("basis", "basis_options", "effort"))
    comp = _section(FaultCompensationParams, raw, "compensation")
    faults_raw = raw.get("faults", [])
    if isinstance(faults_raw, dict):
        faults_raw = [faults_raw]
    faults = tuple(_build(FaultParams, _one_based_selection(dict(f), f"faults[{k}]"),
                          f"[[faults]] #{k + 1}") for k, f in enumerate(faults_raw))
    scen = Scenario(name=name or raw.get("name", "scenario"), description=raw.get("description", ""),
                    source=source, simulation=sim, formation=form, graph=graph, leader=leader,
                    initial=init, disturbance=dist, feedforward=ff, observer=observer, qppc=qppc,
                    surface=surface, learner=learner, compensation=comp, faults=faults, raw=raw)
    _check_dims(scen)
    if scen.disturbance.arms != "all" and max(scen.disturbance.arms) > scen.n:
        raise ScenarioError(f"[disturbance] arms names arm {max(scen.disturbance.arms)}, but the "
                            f"formation has {scen.n} arms")
    scen.comm_graph()  # validates reachability, self-loops, indices
    return scen


def _section(cls, raw: dict, name: str):
    table = raw.get(name, {})
    if not isinstance(table, dict):
        raise ScenarioError(f"[{name}] must be a table, got {type(table).__name__}")
    return _build(cls, dict(table), f"[{name}]")


def _component(raw: dict, name: str, registry: dict, *, default_kind: str,
               extra_keys: tuple[str, ...]) -> ComponentConfig:
    """A component section: ``kind`` picks the active one; its parameters are the
    section's plain keys, or a sub-table named after the kind (``[surface.case1]``).
    Every kind's sub-table present is validated, so a file can carry the parameters
    of all alternatives (Table 4) and switch between them with ``kind`` alone."""
    table = dict(raw.get(name, {}))
    kind = table.pop("kind", default_kind)
    if kind not in registry:
        raise ScenarioError(f"[{name}] kind must be one of {', '.join(registry)}, got {kind!r}")
    options = {k: table.pop(k) for k in extra_keys if k in table}
    subs = {k: table.pop(k) for k in list(table) if k in registry and isinstance(table[k], dict)}
    for k, v in subs.items():  # validate the alternatives too
        if registry[k] is not None:
            _build(registry[k], dict(v), f"[{name}.{k}]")
    flat = table
    merged = dict(subs.get(kind, {}))
    merged.update(flat)
    params = _build(registry[kind], merged, f"[{name}] (kind = {kind!r})") if registry[kind] else None
    options["alternatives"] = subs
    return ComponentConfig(kind=kind, params=params, options=options)


def _build(cls, table: dict, where: str):
    names = {f.name: f for f in dataclasses.fields(cls)}
    for key in table:
        if key not in names:
            raise ScenarioError(f"{where}: unknown key {key!r} (known: {', '.join(names)})")
    kwargs = {k: _freeze(v) for k, v in table.items()}
    try:
        return cls(**kwargs)
    except ScenarioError:
        raise
    except MmctlError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def _one_based_selection(table: dict, where: str) -> dict:
    """Scenario files number arms and joints from 1 (as the paper does); the fault
    model takes 0-based indices. ``"all"`` (or absent) selects every arm / joint."""
    for key in ("arms", "joints"):
        if key not in table:
            continue
        sel = table[key]
        if sel == "all":
            table[key] = None
            continue
        if not isinstance(sel, list) or not all(isinstance(x, int) and not isinstance(x, bool)
                                                and x >= 1 for x in sel):
            raise ScenarioError(f"{where}: {key} must be \"all\" or a list of 1-based "
                                f"indices, got {sel!r}")
        table[key] = tuple(x - 1 for x in sel)
    return table


def _freeze(v):
    if isinstance(v, list):
        return tuple(_freeze(x) for x in v)
    return v


def _check_dims(s: Scenario) -> None:
    for sec, obj in (("leader", s.leader), ("initial", s.initial), ("disturbance", s.disturbance)):
        lens = {f.name: len(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if isinstance(getattr(obj, f.name), tuple) and f.name != "arms"}
        if len(set(lens.values())) > 1:
            raise ScenarioError(f"[{sec}] per-joint vectors have different lengths: {lens}")


def _deep_merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out


def as_array(values, N: int, what: str) -> np.ndarray:
    """A per-joint vector of length N (scalars broadcast)."""
    a = np.atleast_1d(np.asarray(values, dtype=float))
    if a.size == 1:
        a = np.full(N, float(a[0]))
    if a.shape != (N,):
        raise ScenarioError(f"{what} has {a.size} entries, the arms have {N} joints")
    return a
