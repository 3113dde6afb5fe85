"""No parameter silently dropped (issue 9): every field of every parameter dataclass a
scenario can set, for the active components, changes the engine's trajectory when it
is perturbed. A field that the engine packed for no kernel (or a kernel that ignores
its slot) leaves the trajectory bit-identical and fails here.

The base is ``paper.toml`` over 0.6 s with the fault moved to 0.3 s (so that the
fault's parameters act within the run). Fields that cannot act on the dynamics are
listed in EXEMPT with the reason, and checked for the effect they do have.

Every learner kind is covered, field by field (issue 18), and the [learner] keys that
are no learner's fields (basis, effort, basis_options). A field a kind carries but does
not use is either refused at load (LEARNER_REFUSED: the identifier-actor-critic's Tw
and L) or, for kind = "none" (no learner at all), listed in LEARNER_IGNORED and
checked to leave the run bit-identical."""
from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from mmctl.control.learners import LEARNER_PARAMS
from mmctl.control.surfaces import SURFACE_PARAMS
from mmctl.sim.engine import simulate
from mmctl.sim.scenario import SECTIONS, load_scenario

DURATION = 0.6
BASE_OVER = {"faults": [{"Phi": 0.9, "delta_bias": 0.05, "delta_amp": 0.05,
                         "delta_omega": 0.8, "onset": 0.3, "arms": "all", "joints": "all"}]}

#: fields with no effect on the trajectory by design, and why
EXEMPT = {
    ("formation", "spacing"): "base translation: fixed-base dynamics do not depend on it "
                              "(placement for the 3-D view; checked on meta.base_poses)",
    ("formation", "locked_joints"): "the Table-2 arms have no joint to lock (ArmModel tests)",
    ("formation", "base_poses"): "checked under physical gravity below (paper gravity is a "
                                 "constant torque)",
    ("simulation", "dynamics"): "the rigid-body backend (combined or batched): the same "
                                "dynamics to rounding (tests/test_engine.py)",
    ("simulation", "threads"): "threads of the batched backend: the same numbers",
    ("observer", "h_law"): "two forms of the same law (eq. 8 resolved or solved); "
                           "test_multiagent checks they agree",
    ("plant", "engine"): "who integrates the same rigid bodies: MuJoCo and Drake agree "
                         "with the engine to 1e-10 rad (tests/test_outside_plants.py)",
    ("plant", "dynamics"): "the URDF's <dynamics>: the Table-2 arms declare none; z1's "
                           "damping changes the run (tests/test_outside_plants.py)",
}

#: fields that act only under another setting of the same component: the setting
#: under which both the reference and the perturbed run are made
CONTEXT = {
    # the barrier exponent acts only on the raw error with a finite envelope ρ (with
    # error = "qppc" or while β >= 1, ρ = ∞ and the gain is k1, A-7/A-8)
    ("surface", "case1", "k2"): {"surface": {"case1": {"error": "raw"}},
                                 "initial": {"q": [0.2, 0.2], "qhat": [0.2, 0.2]},
                                 "qppc": {"beta0": 0.9, "beta_inf": 0.5, "Ta": 0.5}},
    # issue 14: the edge law acts once E reaches the clamp point (here within 0.3 s)
    ("qppc", None, "edge"): {"qppc": {"beta0": 0.9, "beta_inf": 0.5, "Ta": 0.3}},
    ("qppc", None, "edge_margin"): {"qppc": {"beta0": 0.9, "beta_inf": 0.5, "Ta": 0.3,
                                             "edge": "saturate"}},
    # the effort limits act once the command reaches them (5 % of the R-arms' limits)
    ("actuators", None, "saturate"): {"actuators": {"effort_scale": 0.05}},
    ("actuators", None, "effort_scale"): {"actuators": {"saturate": True, "effort_scale": 0.05}},
    ("actuators", None, "antiwindup"): {"actuators": {"saturate": True, "effort_scale": 0.05}},
    ("actuators", None, "mode"): {"actuators": {"saturate": True, "effort_scale": 0.0005},
                                  "feedforward": {"kind": "none"}},
    # the disturbance observer acts on the computed-torque loop only
    ("disturbance_observer", None, "bandwidth"): {"feedforward": {"kind": "inverse_dynamics"}},
    # the Coulomb velocity scale acts with a Coulomb term, the seed with a model error
    ("plant", None, "coulomb_velocity"): {"plant": {"coulomb": 0.5}},
    ("plant", None, "seed"): {"plant": {"mass_error": 0.2}},
    # the IAC's forgetting stops while tr Γ > K·gamma_max: with β = 0.5, tr Γ does not
    # reach the cap within the run; with β = 5 it does (at ≈ 0.46 s)
    ("learner", "identifier_actor_critic", "gamma_max"): {"learner": {"beta": 5.0}},
}


#: learner fields a kind's dataclass carries but the kind has no use for, refused at
#: load when a scenario sets them (checked in test_unused_learner_keys_are_refused)
LEARNER_REFUSED = {("identifier_actor_critic", "Tw"): "no IRL window (A-12)",
                   ("identifier_actor_critic", "L"): "no replay (A-12)"}
#: kind = "none" has no learner: τh = −(λ/R) F σ uses lam and R only; it shares the
#: CNNODP table so that a file switches to it with ``kind`` alone (checked in
#: test_the_no_learner_ignores_exactly_the_learning_keys)
LEARNER_IGNORED = {("none", k): "no learner" for k in
                   ("p0", "w", "Tw", "L", "replay", "sample_every", "Q")}
#: the [learner] keys that are not fields of a learner class: (key, path) -> the value
#: in paper.toml or the default; perturbed by _value_for
LEARNER_OPTIONS = {"basis": "paper", "effort": "acceleration", "paper.eps": 1e-3,
                   "sigma.K": 1, "sigma.powers": [2], "sigma.scale": 1.0}


def _merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


@functools.lru_cache(maxsize=None)
def _base():
    return load_scenario("paper").with_overrides(BASE_OVER)


@functools.lru_cache(maxsize=None)
def _run_key(over_key: str):
    import json
    over = json.loads(over_key)
    scen = _base().with_overrides(over) if over else _base()
    with np.errstate(all="ignore"):
        res = simulate(scen, duration=DURATION, progress=False)
    return res


def _run(over: dict):
    import json
    return _run_key(json.dumps(over, sort_keys=True))


def _perturb(value, field_name: str, choices=None):
    """A different, valid value of the same kind."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, str):
        others = [c for c in (choices or ()) if c != value]
        return others[0] if others else None
    if isinstance(value, (int, float)):
        if isinstance(value, int) and not isinstance(value, bool):
            return value + 1 if field_name != "L" else max(1, value // 2)
        return value * 1.1 if value != 0 else 0.1
    if isinstance(value, tuple):
        if not value:
            return None
        v = list(value)
        v[0] = _perturb(v[0], field_name)
        return v
    return None


CHOICES = {"h_law": ("closed", "coupled"), "gain_exponent": ("2c", "c"),
           "input_gain": ("paper", "exact"), "error": ("raw", "qppc"),
           "integrator": ("semi-implicit-euler", "rk4"), "gravity": ("paper", "physical"),
           "kind": ("none", "gravity", "nonlinear"), "edge": ("stop", "saturate"),
           "scale": ("torque", "effort_limit"), "mode": ("clamp", "scale")}


def _cases():
    scen = load_scenario("paper").with_overrides(BASE_OVER)
    cases = []
    plain = {sec: getattr(scen, sec) for sec in SECTIONS}       # every plain section
    for sec, obj in plain.items():
        for f in dataclasses.fields(obj):
            if (sec, f.name) in EXEMPT:
                continue
            cases.append((sec, None, f.name, getattr(obj, f.name)))
    for kind, cls in SURFACE_PARAMS.items():
        alt = scen.surface.options["alternatives"].get(kind, {})
        params = cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in alt.items()})
        for f in dataclasses.fields(cls):
            cases.append(("surface", kind, f.name, getattr(params, f.name)))
    for kind, cls in LEARNER_PARAMS.items():          # every learner, every field
        lp = load_scenario("paper").with_overrides({"learner": {"kind": kind}}).learner.params
        for f in dataclasses.fields(cls):
            if (kind, f.name) in LEARNER_REFUSED or (kind, f.name) in LEARNER_IGNORED:
                continue
            cases.append(("learner", kind, f.name, getattr(lp, f.name)))
    for name, value in LEARNER_OPTIONS.items():       # the [learner] keys of no learner class
        cases.append(("learner", "options", name, value))
    for f in dataclasses.fields(type(scen.faults[0])):
        cases.append(("faults", None, f.name, getattr(scen.faults[0], f.name)))
    return cases


def _override(sec, kind, name, value):
    if sec == "surface":
        return _merge(CONTEXT.get((sec, kind, name), {}),
                      {"surface": {"kind": kind, kind: {name: value}}})
    if sec == "learner" and kind == "options":
        if "." in name:
            basis, key = name.split(".")
            return {"learner": {"basis": basis, "basis_options": {key: value}}}
        return {"learner": {name: value}}
    if sec == "learner":
        return _merge(CONTEXT.get((sec, kind, name), {}),
                      {"learner": {"kind": kind, name: value}})
    if sec == "faults":
        f = dict(BASE_OVER["faults"][0])
        f[name] = value
        return {"faults": [f]}
    return _merge(CONTEXT.get((sec, None, name), {}), {sec: {name: value}})


def _reference(sec, kind, name=None):
    """The unperturbed run with the same component kind active."""
    if sec == "surface":
        return _run(_merge(CONTEXT.get((sec, kind, name), {}), {"surface": {"kind": kind}}))
    if sec == "learner" and kind == "options":
        return _run({"learner": {"basis": name.split(".")[0]}} if "." in name else {})
    if sec == "learner":
        return _run(_merge(CONTEXT.get((sec, kind, name), {}), {"learner": {"kind": kind}}))
    return _run(CONTEXT.get((sec, None, name), {}))


def _value_for(sec, kind, name, value):
    if sec == "faults" and name in ("arms", "joints"):
        return [1] if value is None else "all"
    if sec == "disturbance" and name == "arms":
        return [1, 2] if value == "all" else "all"
    if sec == "graph" and name == "edges":
        return [list(e) for e in value] + [[1, 7]]
    if sec == "graph" and name == "pinned":
        return list(value) + [2]
    if sec == "formation" and name == "arms":
        return ["R-2"] + list(value[1:])
    if sec == "formation" and name == "paper_gravity":
        return [9.8, 9.0]
    if sec == "learner" and name == "sample_every":
        return 0.02 if value is None else None
    if sec == "learner" and name == "id_powers":
        return [0, 2]                                # distinct, same count Kf
    if sec == "learner" and kind == "options":
        return {"basis": "sigma", "effort": "torque", "sigma.powers": [2, 4]}.get(
            name, _perturb(value, name))
    if name == "kind" and sec == "feedforward":
        return "nonlinear" if value != "nonlinear" else "gravity"
    if sec == "compensation" and name == "deadzone":
        return 1e3 if value == 0.0 else 0.0          # a dead zone over every σ: no adaptation
    if sec == "compensation" and name == "rate_bound":
        return 0.05 if value == float("inf") else float("inf")
    if sec == "simulation" and name == "duration":
        return None                                  # the run's horizon: see below
    if sec == "simulation" and name == "log_dt":
        return 0.02
    if sec == "simulation" and name == "log_arms":
        return [1, 2]
    return _perturb(value, name, CHOICES.get(name))


CASES = _cases()


@pytest.mark.parametrize("sec, kind, name, value", CASES,
                         ids=[f"{c[0]}.{c[1] + '.' if c[1] else ''}{c[2]}" for c in CASES])
def test_perturbing_a_parameter_changes_the_trajectory(sec, kind, name, value):
    new = _value_for(sec, kind, name, value)
    if sec == "simulation" and name == "duration":
        # the horizon: the scenario's own duration is what `mmctl run` uses
        scen = _base().with_overrides({"simulation": {"duration": 0.5}})
        res = simulate(scen, progress=False)
        assert res.traj["t"][-1] == pytest.approx(0.5)
        return
    assert new is not None, f"no perturbation for {sec}.{name} = {value!r}"
    ref = _reference(sec, kind, name)
    pert = _run(_override(sec, kind, name, new))
    assert ref.ok or (sec, kind, name) in CONTEXT, ref.status
    a, b = ref.traj, pert.traj
    same = (a["t"].shape == b["t"].shape
            and all(np.array_equal(a[k], b[k], equal_nan=True)
                    for k in ("q", "dq", "qhat", "tau_cmd", "tau_applied", "theta")))
    assert not same, f"{sec}.{kind or ''}.{name}: {value!r} -> {new!r} left the trajectory unchanged"


def test_exempt_fields_have_their_documented_effect():
    # spacing moves the bases (meta) but not the dynamics
    a = _run({})
    b = _run({"formation": {"spacing": 7.5}})
    assert a.meta["base_poses"] != b.meta["base_poses"]
    np.testing.assert_array_equal(a.traj["q"], b.traj["q"])
    # base rotations act through physical gravity
    phys = {"formation": {"gravity": "physical"}, "feedforward": {"kind": "gravity"}}
    tilted = [[0.0, 0.0, 0.0, 0.3, 0.0, 0.0]] + [[3.0 * k, 0.0, 0.0, 0.0, 0.0, 0.0]
                                                 for k in range(1, 7)]
    c = _run(phys)
    d = _run({**phys, "formation": {"gravity": "physical", "base_poses": tilted}})
    assert c.ok and not np.array_equal(c.traj["q"], d.traj["q"])


@pytest.mark.parametrize("kind, name", sorted(LEARNER_REFUSED))
def test_unused_learner_keys_are_refused(kind, name):
    """A key the kind does not use is refused at load, in one line naming it (flat in
    [learner] or in the kind's own sub-table), rather than dropped; the refusal is
    right only while the kind really ignores it (its kernel parameters do not move)."""
    from mmctl.control.iac import IdentifierActorCriticParams
    from mmctl.errors import ScenarioError
    assert kind == "identifier_actor_critic"
    base = IdentifierActorCriticParams()
    changed = dataclasses.replace(base, **{name: _perturb(getattr(base, name), name)})
    from mmctl._params import pack_params
    np.testing.assert_array_equal(pack_params(changed), pack_params(base))
    value = _perturb(getattr(base, name), name)
    for over, where in (({"learner": {"kind": kind, name: value}}, "[learner]"),
                        ({"learner": {"kind": kind, kind: {name: value}}},
                         f"[learner.{kind}]")):
        with pytest.raises(ScenarioError) as exc:
            load_scenario("paper").with_overrides(over)
        msg = str(exc.value)
        assert "\n" not in msg and f"{where} {name} = " in msg and "would be ignored" in msg
    # the built-in files keep Tw and L where this kind does not read them
    for spec in ("paper", "paper-literal", "ur5-formation", "any-arm"):
        s = load_scenario(spec).with_overrides({"learner": {"kind": kind}})
        assert s.learner.kind == kind
        for other in ("cnnodp", "actor_critic"):
            lp = load_scenario(spec).with_overrides({"learner": {"kind": other}}).learner.params
            assert lp.Tw == 0.05 and getattr(lp, "L", 10) == 10


def test_the_no_learner_ignores_exactly_the_learning_keys():
    """kind = "none": τh = −(λ/R) F σ; lam and R act (cases above), the learning keys
    leave the run bit-identical (they are there so that kind switches alone)."""
    lp = load_scenario("paper").with_overrides({"learner": {"kind": "none"}}).learner.params
    ref = _reference("learner", "none")
    assert ref.ok and not np.any(ref.traj["theta"])
    for (kind, name) in sorted(LEARNER_IGNORED):
        new = _value_for("learner", kind, name, getattr(lp, name))
        pert = _run(_override("learner", kind, name, new))
        for k in ("q", "dq", "tau_cmd"):
            np.testing.assert_array_equal(pert.traj[k], ref.traj[k], err_msg=f"none.{name}")
    assert not np.array_equal(_run({"learner": {"kind": "cnnodp"}}).traj["q"], ref.traj["q"])


def _case_of(section: str, name: str):
    """The (sec, kind, name) of CASES that covers key ``name`` of a declared section
    (as mmctl.sim.schema_docs names it)."""
    if section == "learner":                                   # basis, effort
        return ("learner", "options", name)
    if section.startswith("learner.basis."):
        return ("learner", "options", f"{section.split('.')[2]}.{name}")
    if "." in section:                                         # surface.<kind>, learner.<kind>
        sec, kind = section.split(".")
        return (sec, kind, name)
    return (section, None, name)


def test_every_declared_key_is_covered():
    """No declared section or key is left out of the cases above: every key of every
    section whose keys are declared (the generated tables of docs/scenarios.md,
    mmctl.sim.schema_docs) is a case, or exempt / refused / ignored with its reason; and
    every kind of the surface and learner registries is covered key by key."""
    from mmctl._params import declared
    from mmctl.sim.schema_docs import component_sections
    covered = {c[:3] for c in CASES}
    covered |= {(sec, None, name) for sec, name in EXEMPT}
    covered |= {("learner", kind, name) for kind, name in {**LEARNER_REFUSED, **LEARNER_IGNORED}}
    sections = component_sections()
    assert {"simulation", "leader", "initial", "disturbance", "feedforward", "plant",
            "faults", "learner", "learner.basis.paper", "learner.basis.sigma"} <= \
        {sec for _, sec, _ in sections}
    missing = [(sec, p.name) for _, sec, cls in sections for p in declared(cls)
               if _case_of(sec, p.name) not in covered]
    assert not missing, f"declared keys no case perturbs: {missing}"
    for kind, cls in {**SURFACE_PARAMS, **LEARNER_PARAMS}.items():
        comp = "surface" if kind in SURFACE_PARAMS else "learner"
        for f in dataclasses.fields(cls):
            assert (comp, kind, f.name) in covered, (comp, kind, f.name)
