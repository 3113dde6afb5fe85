"""What the comparative study runs (paper Section 4.3): strategy names, labels, the
scenario overrides that select them, and the scenario each run is built from.

* the four sliding surfaces of Section 4.3.1 with the CNNODP learner: strategies
  ``agitsmc``, ``case1``, ``case2``, ``case3`` (override ``[surface] kind``; each
  surface's Table-3/4 parameters come from the scenario file's ``[surface.<kind>]``
  sub-table, everything else is the scenario's, A-7);
* the actor-critic baseline of Section 4.3.2 on the AGITSMC surface: strategy
  ``actor_critic`` (override ``[learner] kind``; same λ, p0, w, Tw, Q, R, A-9);
* the identifier-actor-critic baseline (Section 4.2's cost comparison; Bhasin et al.
  2013, A-12) on the AGITSMC surface: strategy ``identifier_actor_critic`` (override
  ``[learner] kind = "identifier_actor_critic"``; its own keys from
  ``[learner.identifier_actor_critic]`` or their defaults).
  ``agitsmc`` doubles as the CNNODP run of the learner comparison.

A scenario is handed to the workers as a *spec* (:func:`scenario_spec`): the parent
reads and validates the file once and sends its parsed TOML, so every run of one study
uses the same scenario even if the file changes while they run; :func:`build_scenario`
rebuilds it with a strategy's overrides; :func:`spec_digest` is its sha256.
"""
from __future__ import annotations

import os
import re
from collections.abc import Iterable, Mapping
from typing import Any

from .._io import to_jsonable
from ..errors import ParameterError

__all__ = ["STRATEGIES", "SURFACE_STRATEGIES", "LEARNER_STRATEGIES", "LITERAL_SCENARIO",
           "STRATEGY_LABELS", "CNNODP_LABEL", "parse_strategies", "strategy_overrides",
           "scenario_spec", "spec_digest", "build_scenario"]


#: every strategy, in the order they are run and reported
STRATEGIES: tuple[str, ...] = ("agitsmc", "case1", "case2", "case3", "actor_critic",
                               "identifier_actor_critic")

#: the Table-5 strategies (surfaces, learner CNNODP)
SURFACE_STRATEGIES: tuple[str, ...] = ("agitsmc", "case1", "case2", "case3")

#: the learner comparison: (CNNODP run, actor-critic run)
LEARNER_STRATEGIES: tuple[str, ...] = ("agitsmc", "actor_critic")

#: the second reading run with ``literal=True``
LITERAL_SCENARIO = "paper-literal"

#: how a strategy is called in the tables and figures
STRATEGY_LABELS: dict[str, str] = {
    "agitsmc": "AGITSMC", "case1": "Case 1", "case2": "Case 2", "case3": "Case 3",
    "actor_critic": "actor-critic", "identifier_actor_critic": "identifier-actor-critic",
}

#: the label of the ``agitsmc`` run in the learner comparison
CNNODP_LABEL = "CNNODP"

_ALIASES = {
    "agitsmc": "agitsmc", "proposed": "agitsmc", "cnnodp": "agitsmc",
    "case1": "case1", "case2": "case2", "case3": "case3",
    "actorcritic": "actor_critic", "ac": "actor_critic",
    "identifieractorcritic": "identifier_actor_critic", "iac": "identifier_actor_critic",
}


def parse_strategies(spec: str | Iterable[str] | None) -> tuple[str, ...]:
    """Strategy names from ``"a,b,..."`` or an iterable (None: all of :data:`STRATEGIES`).

    Case, spaces, ``_`` and ``-`` are ignored ("Case 1", "case_1" -> ``case1``;
    "actor-critic" -> ``actor_critic``; "cnnodp" -> ``agitsmc``, the CNNODP run).
    Returned without duplicates in the order of :data:`STRATEGIES`. An unknown name
    raises :class:`~mmctl.errors.ParameterError` naming it and the known ones."""
    if spec is None:
        return STRATEGIES
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    chosen = set()
    for raw in items:
        if not isinstance(raw, str):
            raise ParameterError(f"strategies: expected names, got {raw!r}; known: "
                                 f"{', '.join(STRATEGIES)}")
        if not raw.strip():
            continue
        key = re.sub(r"[\s_\-]+", "", raw).lower()
        if key not in _ALIASES:
            raise ParameterError(f"unknown strategy {raw.strip()!r}: known strategies are "
                                 f"{', '.join(STRATEGIES)}")
        chosen.add(_ALIASES[key])
    if not chosen:
        raise ParameterError(f"strategies: none given (got {spec!r}); known: {', '.join(STRATEGIES)}")
    return tuple(s for s in STRATEGIES if s in chosen)


def strategy_overrides(strategy: str) -> dict:
    """The scenario overrides that select a strategy (``{section: {key: value}}``)."""
    if strategy in SURFACE_STRATEGIES:
        return {"surface": {"kind": strategy}, "learner": {"kind": "cnnodp"}}
    if strategy in ("actor_critic", "identifier_actor_critic"):
        return {"surface": {"kind": "agitsmc"}, "learner": {"kind": strategy}}
    raise ParameterError(f"unknown strategy {strategy!r}: known strategies are {', '.join(STRATEGIES)}")


def scenario_spec(scenario) -> tuple[Any, str]:
    """(what a worker needs to rebuild the scenario, its name). Accepts a built-in
    name, a path, or a Scenario. The parent reads and validates the file once and
    sends its parsed TOML (a dict) to every worker, so all the runs of one study use
    the same scenario even if the file changes while they run."""
    from ..sim.scenario import Scenario, load_scenario
    if isinstance(scenario, os.PathLike):
        scenario = os.fspath(scenario)
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    if not isinstance(scenario, Scenario):
        raise ParameterError(f"run_comparison: scenario must be a name, a path or a Scenario, "
                             f"got {scenario!r}")
    import copy
    return ("raw", copy.deepcopy(scenario.raw), scenario.source, scenario.name), scenario.name


def spec_digest(spec) -> str:
    """sha256 of the scenario's parsed TOML (provenance in summary.json)."""
    import hashlib
    import json
    return hashlib.sha256(json.dumps(to_jsonable(spec[1]), sort_keys=True).encode()).hexdigest()


def build_scenario(spec, overrides: Mapping | None = None):
    """The Scenario of a spec from :func:`scenario_spec`, with ``overrides`` merged."""
    from ..sim.scenario import scenario_from_dict
    _, raw, source, name = spec
    scen = scenario_from_dict(raw, source=source, name=name)
    return scen.with_overrides(dict(overrides)) if overrides else scen
