"""Checks of a scenario that span keys or sections (the per-key checks are in
:mod:`mmctl.sim.schema`): the result-folder name, the arm specs, per-joint vector
lengths against each other and the arms' joint count, indices against the arm count,
the graph, and the sizes of a run against the limits of :mod:`mmctl._checks`.

Every function raises :class:`~mmctl.errors.ScenarioError` (or the schema's
:class:`~mmctl.sim.schema.Bad`) worded with the TOML section and key, the value and
1-based indices; the loader prefixes the file name.
"""
from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .._checks import (MAX_LOG_SAMPLES, MAX_STEPS, MAX_WINDOW_SAMPLES, folder_name_problem,
                       path_problem)
from ..errors import GraphError, ScenarioError
from ..control.disturbance_observer import MAX_BANDWIDTH_DT
from ..models.robot import example_robot_names
from ..models.table2 import TABLE2
from .schema import Bad, _kind, toml_repr

if TYPE_CHECKING:  # annotations only (scenario.py imports this module)
    from .scenario import Scenario
    from .scenario_config import FormationConfig

def check_folder_name(name: Any, what: str = "name") -> str:
    """A scenario ``name`` becomes ``results/<name>/``: it must be a plain folder name
    (:func:`mmctl._checks.folder_name_problem`, the rule every command shares), so a
    file someone sends you writes only into its own folder."""
    problem = folder_name_problem(name)
    if problem:
        raise Bad(problem)
    return name


def in_range(where: str, key: str, values, count: int, noun: str) -> None:
    for i, x in enumerate(values, start=1):
        if not 1 <= x <= count:
            raise ScenarioError(f"{where} {key}[{i}] = {x}: {noun} {x} outside 1..{count}"
                                f"{_COUNT_SOURCE.get(noun, '').format(n=count)}")


#: where a count comes from, for the messages
_COUNT_SOURCE = {"arm": " ([formation] arms lists {n})", "follower": " ([formation] arms lists {n})",
                 "joint": " (the arms have {n} joints)"}


def check_arms(form: FormationConfig) -> None:
    known = set(TABLE2) | set(example_robot_names())
    for i, spec in enumerate(form.arms, start=1):
        s = spec.strip()
        if s in known:
            continue
        if s.startswith("<"):
            continue
        problem = path_problem(s)
        if problem:
            raise ScenarioError(f"[formation] arms[{i}] = {toml_repr(spec)}: {problem}")
        if Path(s).expanduser().is_file() and not s.endswith(("/", os.sep)):
            continue
        if s.lower().endswith((".urdf", ".xml")) or "/" in s or os.sep in s:
            raise ScenarioError(f"[formation] arms[{i}] = {toml_repr(spec)}: URDF file not found")
        raise ScenarioError(f"[formation] arms[{i}] = {toml_repr(spec)}: not a Table-2 arm "
                            f"({', '.join(TABLE2)}), an example-robot-data arm or a URDF file")


#: per-joint vectors: (section, key); their lengths must agree (one entry per joint)
PER_JOINT = (("leader", "amplitude"), ("leader", "offset"),
             *(("initial", k) for k in ("q", "dq", "qhat", "v", "h", "q_error")),
             ("disturbance", "amplitude"), ("disturbance", "bias"),
             ("formation", "paper_gravity"))


def check_dims(secs: dict) -> int | None:
    """Every per-joint vector has the same length, the joint count N of the arms when
    it is known without loading a model (Table-2 arms: 2). Returns N or None."""
    form = secs["formation"]
    check_arms(form)
    N = None
    if all(a in TABLE2 for a in form.arms):
        N = 2                                   # Table 2: planar two-link arms
    first = None
    for sec, key in PER_JOINT:
        v = getattr(secs[sec], key)
        if not isinstance(v, tuple):
            continue
        if N is not None and len(v) != N:
            raise ScenarioError(f"[{sec}] {key} = {toml_repr(v)}: has {len(v)} entries, the "
                                f"arms ({', '.join(dict.fromkeys(form.arms))}) have {N} joints")
        if first is None:
            first = (sec, key, len(v))
        elif len(v) != first[2]:
            raise ScenarioError(f"[{sec}] {key} = {toml_repr(v)}: has {len(v)} entries but "
                                f"[{first[0]}] {first[1]} has {first[2]} (one per joint)")
    return N if N is not None else (first[2] if first else None)


def check_cross(s: Scenario, N: int | None) -> None:
    """Checks that span keys or sections: indices against the arm count, sizes."""
    n = s.n
    sim = s.simulation
    horizon_steps(s, sim.duration, what="[simulation] duration")
    if sim.log_dt > sim.duration:
        raise ScenarioError(f"[simulation] log_dt = {toml_repr(sim.log_dt)}: must be <= "
                            f"duration (= {sim.duration:g})")
    if s.disturbance.arms != "all":
        in_range("[disturbance]", "arms", s.disturbance.arms, n, "arm")
    log_arms = getattr(sim, "log_arms", "all")
    if isinstance(log_arms, tuple):
        in_range("[simulation]", "log_arms", log_arms, n, "arm")
    # [graph]: the pairs' shape, self-loops and repeats are the declared check's
    # (mmctl._params.Pairs); the follower numbers against the arm count are checked here
    for k, (a, b) in enumerate(s.graph.edges, start=1):
        for x in (a, b):
            if x > n:
                raise ScenarioError(f"[graph] edges[{k}] = {toml_repr([a, b])}: follower {x} "
                                    f"outside 1..{n} ([formation] arms lists {n})")
    in_range("[graph]", "pinned", s.graph.pinned, n, "follower")
    try:
        s.comm_graph()
    except GraphError as exc:
        lost = getattr(exc, "unreachable", None)
        if lost is None:
            raise ScenarioError("[graph] " + re.sub(r"^CommGraph\S*:? ", "", str(exc))) from None
        names = ", ".join(str(i + 1) for i in lost)
        raise ScenarioError(f"[graph] edges, pinned: the leader does not reach follower(s) "
                            f"{names} of the {n} in [formation] arms: no directed "
                            f"path from a pinned follower (pinned = {list(s.graph.pinned)}); pin "
                            f"one of them or add an edge from a reachable follower") from None
    K = s.disturbance_observer.bandwidth
    if K > 0:
        if s.feedforward.kind != "inverse_dynamics":
            raise ScenarioError(f"[disturbance_observer] bandwidth = {toml_repr(K)}: needs "
                                f"[feedforward] kind = \"inverse_dynamics\" (it estimates "
                                f"the computed-torque loop's acceleration error), got "
                                f"{toml_repr(s.feedforward.kind)}")
        if K * sim.dt > MAX_BANDWIDTH_DT:
            raise ScenarioError(f"[disturbance_observer] bandwidth = {toml_repr(K)}: times "
                                f"[simulation] dt (= {sim.dt:g}) is {K * sim.dt:.3g}, must be "
                                f"<= {MAX_BANDWIDTH_DT:g} (the sampled filter)")
    pl = s.plant
    if pl.external and (pl.viscous > 0.0 or pl.coulomb > 0.0):
        key = "viscous" if pl.viscous > 0.0 else "coulomb"
        raise ScenarioError(f"[plant] {key} = {toml_repr(getattr(pl, key))}: the friction "
                            f"law of mmctl's own plant, not available on engine = "
                            f"{toml_repr(pl.engine)} (set it to 0; dynamics = \"urdf\" "
                            f"applies the URDF's own damping and friction there)")
    if pl.engine == "drake" and sim.integrator == "rk4":
        raise ScenarioError("[plant] engine = \"drake\": the Drake plant integrates by "
                            "semi-implicit Euler only; [simulation] integrator = \"rk4\" "
                            "is not available on it")
    lp = s.learner.params
    if lp is not None:
        if lp.Tw < sim.dt * (1.0 - 1e-9):
            raise ScenarioError(f"[learner] Tw = {toml_repr(lp.Tw)}: must be >= [simulation] "
                                f"dt (= {sim.dt:g})")
        _limit(f"[learner] Tw = {toml_repr(lp.Tw)}: the IRL window Tw / dt", lp.Tw / sim.dt,
               MAX_WINDOW_SAMPLES)


def _limit(what: str, count: float, limit: int) -> int:
    if not math.isfinite(count) or count > limit:
        raise ScenarioError(f"{what} = {count:.3g} exceeds the limit of {limit:,}")
    return int(round(count))


def horizon_steps(s: Scenario, duration: float, *, what: str = "--duration") -> int:
    """The number of steps of a run of ``duration`` seconds, after checking it against
    the limits (steps and log samples) and the step size; raises ScenarioError with
    the limit. Call it before simulating (the CLI does, for ``--duration``)."""
    sim = s.simulation
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or \
            not math.isfinite(duration) or duration <= 0:
        raise ScenarioError(f"{what} = {duration!r}: must be a finite number > 0")
    if duration < sim.dt:
        raise ScenarioError(f"{what} = {duration:g}: shorter than one step ([simulation] "
                            f"dt = {sim.dt:g} s)")
    steps = _limit(f"{what} = {duration:g} at dt = {sim.dt:g} s: steps (duration / dt)",
                   duration / sim.dt, MAX_STEPS)
    _limit(f"{what} = {duration:g} at log_dt = {sim.log_dt:g} s: log samples "
           f"(duration / log_dt)", duration / sim.log_dt, MAX_LOG_SAMPLES)
    return steps


def check_dof(s: Scenario, N: int) -> None:
    """Check the per-joint vectors and the faults' joints against the arms' joint
    count ``N`` (known once the models are loaded, e.g. for URDF arms); message names
    the file and key."""
    try:
        for sec, key in PER_JOINT:
            v = getattr(getattr(s, sec), key)
            if isinstance(v, tuple) and len(v) != N:
                raise ScenarioError(f"[{sec}] {key} = {toml_repr(v)}: has {len(v)} entries, "
                                    f"the arms have {N} joints")
        for k, f in enumerate(s.faults, start=1):
            for j in f.joints or ():
                if j >= N:
                    raise ScenarioError(f"[[faults]] #{k} joints: joint {j + 1} outside 1..{N}")
    except ScenarioError as exc:
        raise ScenarioError(f"{s.source}: {exc}") from None
