"""One declaration per parameter (issue 18, items 1 and 5): a parameter declared once
with mmctl._params gives the dataclass check, the scenario-schema check and message,
the kernel packing and slot, the resolved-scenario dump and the docs row; every result
folder holds the fully resolved scenario.toml, which reruns the run bit for bit."""
from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from mmctl._params import (OneOf, Params, Range, declared, ipack_params, islots,
                           pack_params, param, positive, slots)
from mmctl.control import step_kernels as sk
from mmctl.control.learners import LEARNER_PARAMS
from mmctl.control.surfaces import SURFACE_PARAMS
from mmctl.errors import ParameterError, ScenarioError
from mmctl.sim import scenario as scen_mod
from mmctl.sim import schema as sc
from mmctl.sim import schema_docs
from mmctl.sim.scenario import SECTIONS, load_scenario, scenario_from_dict
from mmctl.sim.scenario_dump import _field_lines, dump_scenario, provenance

ROOT = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ a toy component
@dataclass(frozen=True)
class ToyParams(Params):
    """A component built the documented way (docs/architecture.md)."""
    gain: float = param(2.0, check=positive, unit="1/s", doc="the loop gain (eq. 1)")
    offset: float = param(0.5, check=Range(lo=-1.0, hi=1.0), unit="rad", doc="an offset")
    start: float = param(0.0, pack=False, doc="initial state, not a kernel parameter")
    mode: str = param("fast", check=OneOf(("fast", "slow")), ipack=True, doc="which law")
    on: bool = param(True, ipack=True, doc="on/off")


TOY = slots(ToyParams)
TY_GAIN, TY_OFFSET = TOY("gain", "offset")          # plain ints, generated
ITY_MODE, ITY_ON = islots(ToyParams)("mode", "on")


@njit(cache=False)
def _toy_kernel(seg, iseg, x):
    sign = 1.0 if iseg[ITY_MODE] == 0 else -1.0
    return sign * seg[TY_GAIN] * (x - seg[TY_OFFSET]) if iseg[ITY_ON] else 0.0


def test_toy_declaration_gives_check_schema_packing_slot_dump_and_docs_row():
    # the dataclass check, from the declaration
    with pytest.raises(ParameterError, match=r"^ToyParams\.gain must be a number > 0, got -1$"):
        ToyParams(gain=-1)
    with pytest.raises(ParameterError, match=r"ToyParams\.mode must be one of 'fast', 'slow'"):
        ToyParams(mode="medium")
    with pytest.raises(ParameterError, match=r"ToyParams\.offset must be a number >= -1 and <= 1"):
        ToyParams(offset=1.5)
    # the schema check and its one-line message (as the loader words it)
    keys = scen_mod._field_keys("toy", ToyParams)
    with pytest.raises(ScenarioError, match=r"^\[toy\] gain = 0: must be a number > 0$"):
        scen_mod._check_table({"gain": 0}, "[toy]", keys)
    with pytest.raises(ScenarioError, match=r"^\[toy\] on = 1: must be true or false"):
        scen_mod._check_table({"on": 1}, "[toy]", keys)
    assert scen_mod._check_table({"gain": 3, "mode": "slow"}, "[toy]", keys) == \
        {"gain": 3.0, "mode": "slow"}
    # the packing and the slots (start is not packed; mode and on are ints)
    p = ToyParams(gain=3.0, offset=0.25, mode="slow")
    np.testing.assert_array_equal(pack_params(p), [3.0, 0.25])
    np.testing.assert_array_equal(ipack_params(p), [1, 1])
    assert (TY_GAIN, TY_OFFSET, TOY.size) == (0, 1, 2) and type(TY_GAIN) is int
    assert _toy_kernel(pack_params(p), ipack_params(p), 1.0) == -3.0 * 0.75
    for missing in ("start", "span"):       # no layout attribute answers for a parameter
        with pytest.raises(AttributeError, match=f"packs no parameter '{missing}'"):
            getattr(TOY, missing)
    # the dump line and the docs row
    lines = _field_lines(p, {}, "toy")
    assert "gain = 3.0  # 1/s; the loop gain (eq. 1)" in lines
    assert 'mode = "slow"  # which law' in lines
    row = schema_docs.param_rows("`[toy]`", "toy", ToyParams)
    assert row[0] == "| `[toy]` | `gain` | 2.0 | 1/s | a number > 0 | the loop gain (eq. 1) |"
    assert row[1] == "|  | `offset` | 0.5 | rad | a number >= -1 and <= 1 | an offset |"


# --------------------------------------------------------- the package's components
#: the sections whose parameters are packed for a kernel (their own slots)
_PACKED = ("observer", "qppc", "compensation", "actuators", "disturbance_observer")


def _declared_classes():
    out = {name: SECTIONS[name] for name in _PACKED}
    out.update({f"surface.{k}": c for k, c in SURFACE_PARAMS.items()})
    out.update({f"learner.{k}": c for k, c in LEARNER_PARAMS.items() if k != "none"})
    return out


CLASSES = _declared_classes()


@pytest.mark.parametrize("section", sorted(set(CLASSES) | set(SECTIONS)))
def test_every_scenario_parameter_is_declared_with_a_doc(section):
    """Every key of every section (the plain ones too: [formation], [graph], ...) and of
    every surface and learner kind is declared with a doc; a kernel's parameters pack
    into exactly its slots."""
    cls = CLASSES.get(section) or SECTIONS[section]
    decl = {p.name: p for p in declared(cls)}
    for f in dataclasses.fields(cls):
        assert f.name in decl, f"{cls.__name__}.{f.name} has no param(...) declaration"
        assert decl[f.name].doc, f"{cls.__name__}.{f.name} has no doc"
    if section in CLASSES:
        assert len(pack_params(cls())) == slots(cls).size


def _perturbed(p, value):
    if isinstance(value, bool):
        return not value
    if isinstance(value, str):
        return next(o for o in p.check.options if o != value)
    if value == math.inf:
        return 5.0
    return value * 1.1 if value else 0.1


#: a context under which a derived slot reads the parameter
_CONTEXT = {("qppc", "edge_margin"): {"edge": "saturate"}}


@pytest.mark.parametrize("section, name", [(s, p.name) for s, c in sorted(CLASSES.items())
                                           for p in declared(c) if p.packed])
def test_a_packed_parameter_moves_exactly_its_own_slot(section, name):
    """No hand numbering: changing one declared parameter changes the kernel segment at
    the slot generated for it, and nowhere else."""
    cls = CLASSES[section]
    base = cls(**_CONTEXT.get((section, name), {}))
    p = next(d for d in declared(cls) if d.name == name)
    value = getattr(base, name)
    new = dataclasses.replace(base, **{name: 0.1 if value is None else _perturbed(p, value)})
    a, b = pack_params(base), pack_params(new)
    changed = np.flatnonzero(a != b)
    assert changed.tolist() == [getattr(slots(cls), name)], (section, name, a, b)


def test_the_step_kernels_read_the_generated_slots():
    from mmctl.control import iac_kernels as ik
    from mmctl.control.learner_params import IdentifierActorCriticParams
    from mmctl.control.params import ActuatorParams, FaultCompensationParams, QPPCParams
    from mmctl.multiagent import kernels as mk
    from mmctl.multiagent.params import ObserverParams
    assert (sk.CP_K12, sk.CP_NU) == slots(FaultCompensationParams)("k12", "rate_bound")
    assert sk.QP_EDGE == slots(QPPCParams).edge_margin
    assert sk.IAC_MODE == islots(ActuatorParams).mode
    assert mk.OB_B == slots(ObserverParams).size == 4
    assert ik.P_TOL == slots(IdentifierActorCriticParams).size and ik.P_SIZE == ik.P_TOL + 1
    for cls in LEARNER_PARAMS.values():              # the step reads them for every kind
        assert (slots(cls).lam, slots(cls).p0, slots(cls).R) == (sk.LR_LAM, sk.LR_P0, sk.LR_R)


def _lower_bound_cases():
    out = []
    for section, cls in sorted(CLASSES.items()):
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for p in declared(cls):
            if p.kind not in ("float", "float?"):
                continue
            chk = sc.checker_for_field(section, fields[p.name], section.split(".")[0])
            if getattr(chk, "lo", None) is None:        # no lower bound, or refused outright
                continue
            out.append((section, p.name, chk.lo - (0 if chk.lo_open else 1), chk.describe()))
    return out


@pytest.mark.parametrize("section, name, bad, described", _lower_bound_cases())
def test_a_scenario_value_below_the_declared_range_is_one_line(section, name, bad, described):
    if "." in section:
        comp, kind = section.split(".")
        over = {comp: {"kind": kind, kind: {name: bad}}}
    else:
        over = {section: {name: bad}}
    raw = {**load_scenario("paper").raw}
    raw = scen_mod._deep_merge(raw, over)
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(raw, source="my.toml")
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg == f"my.toml: [{section}] {name} = {sc.toml_repr(float(bad))}: must be {described}"


def test_docs_component_tables_are_current():
    text = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    assert schema_docs.render(text) == text, \
        "docs/scenarios.md is stale: run python -m mmctl.sim.schema_docs docs/scenarios.md"
    assert "| `[compensation]` | `k11` | 0.1 | 1/s | a number > 0 |" in text


# ------------------------------------------------------------ the resolved scenario
@pytest.mark.parametrize("name", ["paper", "paper-literal", "ur5-formation", "any-arm"])
def test_dump_is_loadable_and_a_fixed_point(name):
    s = load_scenario(name)
    text = dump_scenario(s)
    s2 = scenario_from_dict(tomllib.loads(text), source="dumped.toml")
    assert dump_scenario(s2) == text
    # the same scenario: every section equal, the arm-derived values now numbers
    for sec in ("simulation", "graph", "disturbance", "feedforward", "observer", "qppc",
                "compensation", "actuators", "plant", "disturbance_observer", "faults"):
        assert getattr(s2, sec) == getattr(s, sec), sec
    assert (s2.surface.kind, s2.surface.params) == (s.surface.kind, s.surface.params)
    assert (s2.learner.kind, s2.learner.params) == (s.learner.kind, s.learner.params)
    assert s2.formation.arms == s.formation.arms and s2.formation.base_poses is not None


def test_dump_writes_the_arm_derived_vectors_as_numbers():
    from mmctl.models.robot import load_arm
    from mmctl.sim.scenario import arm_vector
    s = load_scenario("any-arm").with_overrides(
        {"leader": {"offset": "mid_limits"}, "initial": {"q": "leader", "qhat": "neutral"}})
    d = tomllib.loads(dump_scenario(s))
    mid = arm_vector(load_arm("ur5"), "mid_limits")
    assert d["leader"]["offset"] == mid.tolist()          # bit for bit (repr floats)
    assert d["initial"]["q"] == (np.asarray(s.leader.amplitude) * 0.0 + mid).tolist()
    assert d["initial"]["qhat"] == arm_vector(load_arm("ur5"), "neutral").tolist()
    assert d["formation"]["base_poses"][1][0] > 0 and "spacing" not in d["formation"]
    assert d["compensation"]["rate_bound"] == 100.0 and d["learner"]["cnnodp"]["Tw"] == 0.05


def test_dump_keeps_every_alternative_and_fault():
    s = load_scenario("paper").with_overrides(
        {"compensation": {"rate_bound": math.inf},
         "faults": [{"Phi": 0.5, "arms": [2, 3], "joints": [1]}]})
    d = tomllib.loads(dump_scenario(s))
    assert d["compensation"]["rate_bound"] == math.inf
    assert d["faults"] == [{"Phi": 0.5, "delta_bias": 0.05, "delta_amp": 0.05,
                            "delta_omega": 0.8, "onset": 0.0, "arms": [2, 3], "joints": [1]}]
    assert set(s.surface.options["alternatives"]) <= set(d["surface"])


def test_provenance_names_the_versions():
    import numba
    p = provenance()
    assert set(p["versions"]) == {"mmctl", "pin", "numpy", "numba", "python"}
    assert p["versions"]["numba"] == numba.__version__
    if (Path(__file__).resolve().parents[1] / ".git").exists():
        assert len(p["git_commit"]) == 40 and int(p["git_commit"], 16) >= 0


def test_mmctl_run_of_a_result_scenario_reproduces_the_run(tmp_path):
    from mmctl.cli import main
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["run", "paper", "--duration", "0.3", "--out", str(a), "--quiet",
                 "--no-figures"]) == 0
    d = tomllib.loads((a / "scenario.toml").read_text(encoding="utf-8"))
    assert d["simulation"]["duration"] == 0.3             # the horizon that ran
    meta = json.loads((a / "meta.json").read_text(encoding="utf-8"))
    assert meta["versions"]["python"] and meta["versions"]["pin"]
    assert main(["run", str(a / "scenario.toml"), "--out", str(b), "--quiet",
                 "--no-figures"]) == 0
    ta, tb = np.load(a / "trajectory.npz"), np.load(b / "trajectory.npz")
    assert sorted(ta.files) == sorted(tb.files)
    for k in ta.files:
        np.testing.assert_array_equal(ta[k], tb[k], err_msg=k)
    assert (b / "scenario.toml").read_text() == (a / "scenario.toml").read_text()
