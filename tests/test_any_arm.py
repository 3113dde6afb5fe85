"""Issue 14, the controller side: one gain set (any-arm.toml) on any arm, and the
readings that serve it. Each reading is checked against an oracle of its own (the
engine-vs-reference_loop cases are in tests/test_engine.py):

* R-6 computed torque: with no disturbance and no fault the loop the stack acts on is
  q̈ = u (the logged τh with compensation off), and the stack sees Ht = 1 (F = ∂σ/∂q̇);
* R-7 effort limits: |τ_cmd| never exceeds the limit; while a joint is saturated the
  adaptive gains do not grow (conditional integration), and they do without it;
* R-8 the QPPC edge law: the tangent-line extension is continuous at the clamp point,
  finite far out, and the stop law still raises;
* R-9 the plant: masses, levers and inertias within ±mass_error of the nominal,
  seeded, the controller's model untouched;
* per-joint vectors derived from the arm, the one-line arm swap, the schema errors;
* the robustness matrix at a short horizon (ur3, panda, double_pendulum).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from mmctl.control import kernels as ck
from mmctl.control.qppc import QPPC, QPPCParams
from mmctl.errors import DomainError, ScenarioError
from mmctl.models import load_arm
from mmctl.sim.engine import System, simulate
from mmctl.sim.plant import PlantConfig, friction_torque, perturbed_arms
from mmctl.sim.scenario import arm_vector, load_scenario


def _any(arm="ur5", **over):
    o = {"formation": {"arms": [arm] * 4}}
    for k, v in over.items():
        o.setdefault(k, {}).update(v)
    return load_scenario("any-arm").with_overrides(o)


# ------------------------------------------------------------------ R-6 computed torque
def test_inverse_dynamics_closed_loop_is_qdd_equals_u():
    scen = _any("panda", compensation={"enabled": False}, actuators={"saturate": False},
                simulation={"dt": 0.001, "log_dt": 0.001})
    seen = []
    res = simulate(scen, duration=0.3, progress=False,
                   monitor=lambda k, t, v: seen.append((v.F.copy(), v.dsigma_dqdot.copy())))
    assert res.ok, res.status
    tr, dt = res.traj, scen.simulation.dt
    qdd = np.diff(tr["dq"], axis=0) / dt                 # semi-implicit Euler: exact
    u = tr["tau_h"][:-1]                                 # the stack's command, rad/s^2
    np.testing.assert_allclose(qdd, u, rtol=1e-6, atol=1e-6 * np.abs(u).max())
    assert np.abs(u).max() > 0.1                          # a real transient
    for F, d in seen:                                     # the stack sees Ht = 1
        np.testing.assert_array_equal(F, d)
    # and the command reaching the joints is M(q) u + C q̇ + G (Pinocchio's RNEA)
    arm = load_arm("panda")
    mdl = arm.model
    mdl.gravity = pin.Motion(np.array([0, 0, -9.81]), np.zeros(3))
    data = mdl.createData()
    k = 50
    tau = pin.rnea(mdl, data, tr["q"][k, 0], tr["dq"][k, 0], tr["tau_h"][k, 0])
    np.testing.assert_allclose(tr["tau_cmd"][k, 0], tau, rtol=1e-8, atol=1e-8)


# ---------------------------------------------------------------- R-7 effort limits
@pytest.fixture(scope="module")
def saturated_pair():
    base = {"actuators": {"saturate": True, "effort_scale": 0.03},
            "feedforward": {"kind": "nonlinear"}, "simulation": {"log_dt": 0.001}}
    scen = load_scenario("paper").with_overrides(base)
    free = scen.with_overrides({"actuators": {"antiwindup": False}})
    with np.errstate(all="ignore"):
        return (simulate(scen, duration=1.0, progress=False),
                simulate(free, duration=1.0, progress=False), System(scen).actuators.limit)


def test_saturation_is_never_exceeded_and_acts(saturated_pair):
    aw, _, lim = saturated_pair
    tau = aw.traj["tau_cmd"]
    assert np.all(np.abs(tau) <= lim[None] * (1 + 1e-12))
    at = np.isclose(np.abs(tau), lim[None], rtol=1e-12)
    assert at.mean() > 0.05                               # the limit really binds
    assert max(max(r) for r in aw.meta["saturated_s"]) > 0.05


def test_antiwindup_freezes_the_adaptive_gains_while_saturated(saturated_pair):
    aw, free, lim = saturated_pair
    for res, frozen in ((aw, True), (free, False)):
        tau, g1, g2 = res.traj["tau_cmd"], res.traj["gamma1"], res.traj["gamma2"]
        at = np.isclose(np.abs(tau[:-1]), lim[None], rtol=1e-12)
        grow = np.maximum(np.diff(g1, axis=0), np.diff(g2, axis=0))
        if frozen:
            assert np.all(grow[at] <= 1e-15)              # never up while at the bound
        else:
            assert grow[at].max() > 1e-6                  # the plain law winds up


def test_saturate_off_is_the_paper_command():
    s = load_scenario("paper")
    assert not s.actuators.saturate and s.qppc.edge == "stop" and not s.plant.active


# -------------------------------------------------------------------- R-8 QPPC edge
def test_qppc_edge_saturate_is_the_tangent_line_past_the_clamp_point():
    beta, m = 0.5, 0.5
    Ec = math.tan(beta * (math.pi / 2 - m))
    E = np.array([Ec * (1 - 1e-9), Ec * (1 + 1e-9), 3.0, 50.0, -50.0])
    out = np.empty((4, E.size))
    bad = ck.qppc_transform(E, np.zeros_like(E), beta, 0.0, out[0], out[1], out[2], out[3], m)
    assert bad == -1
    Z, r = out[0], out[2]
    assert Z[0] == pytest.approx(Z[1], rel=1e-7)          # continuous at E_c
    assert r[0] == pytest.approx(r[1], rel=1e-6)          # and so is the slope
    zc = 1 / math.tan(m)
    assert Z[2] == pytest.approx(zc + r[1] * (3.0 - Ec), rel=1e-12)
    assert Z[3] == -Z[4] and np.all(np.isfinite(Z)) and np.all(r > 0)
    q = QPPC(QPPCParams(beta0=2.0, beta_inf=0.5, Ta=1.0))
    with pytest.raises(DomainError):
        q.transform(np.array([[3.0]]), np.array([[0.0]]), 2.0)
    qs = QPPC(QPPCParams(beta0=2.0, beta_inf=0.5, Ta=1.0, edge="saturate", edge_margin=m))
    assert np.isfinite(qs.transform(np.array([[3.0]]), np.array([[0.0]]), 2.0).Z).all()


def test_edge_saturate_keeps_a_run_going_that_stop_ends():
    over = {"qppc": {"beta0": 2.0, "beta_inf": 0.02, "Ta": 0.5, "edge": "stop"},
            "disturbance": {"amplitude": 0.05},           # unrejected (R-11 off)
            "disturbance_observer": {"bandwidth": 0.0},
            "actuators": {"mode": "clamp"}}              # R-12 alone keeps it inside
    stop = simulate(_any("double_pendulum", **over), duration=1.5, progress=False)
    over["qppc"]["edge"] = "saturate"
    sat = simulate(_any("double_pendulum", **over), duration=1.5, progress=False)
    Ec = math.tan(0.02 * (math.pi / 2 - sat.scenario.qppc.edge_margin))
    assert np.abs(sat.traj["E"]).max() > Ec                # the extension was used
    assert not stop.ok and "domain" in stop.status
    assert sat.ok and np.all(np.isfinite(sat.traj["tau_cmd"]))


# ---------------------------------------------------------------------- R-9 plant
def test_plant_perturbation_is_bounded_seeded_and_leaves_the_controller_nominal():
    arms = [load_arm("ur5")] * 4
    cfg = PlantConfig(mass_error=0.2, seed=7)
    a, b = perturbed_arms(arms, cfg), perturbed_arms(arms, cfg)
    c = perturbed_arms(arms, PlantConfig(mass_error=0.2, seed=8))
    nom = arms[0].model
    ratios = []
    for arm in a:
        for j in range(1, nom.njoints):
            Y0, Y = nom.inertias[j], arm.model.inertias[j]
            ratios.append(Y.mass / Y0.mass)
            assert 0.8 - 1e-12 <= Y.mass / Y0.mass <= 1.2 + 1e-12
            I0, I1 = Y0.inertia, Y.inertia
            k = np.nonzero(np.abs(I0) > 1e-12)
            if k[0].size:
                f = I1[k] / I0[k]
                assert np.allclose(f, f[0]) and 0.8 - 1e-12 <= f[0] <= 1.2 + 1e-12
    assert np.std(ratios) > 0.01                           # independent draws per link/arm
    assert all(x.model.inertias[3].mass == y.model.inertias[3].mass for x, y in zip(a, b))
    assert a[0].model.inertias[3].mass != c[0].model.inertias[3].mass
    assert arms[0].model.inertias[3].mass == load_arm("ur5").model.inertias[3].mass
    sysm = System(_any("ur5", plant={"mass_error": 0.2}))
    assert sysm.plant is not sysm.dynamics
    q = np.tile(sysm.dynamics.arms[0].neutral(), (4, 1))
    Mn, Mp = sysm.dynamics.mass_matrix(q), sysm.plant.mass_matrix(q)
    assert not np.allclose(Mn, Mp)
    np.testing.assert_array_equal(Mn, System(_any("ur5")).dynamics.mass_matrix(q))
    ft = friction_torque(PlantConfig(viscous=2.0, coulomb=1.0, coulomb_velocity=0.1),
                         np.array([1.0, -1.0, 0.0]))
    np.testing.assert_allclose(ft, [-2 - math.tanh(10), 2 + math.tanh(10), 0.0])


# ------------------------------------------------------- per-joint vectors, arm swap
def test_derived_vectors_and_the_one_line_arm_swap():
    panda = load_arm("panda")
    mid = arm_vector(panda, "mid_limits")
    m = panda.model
    np.testing.assert_allclose(mid, 0.5 * (m.lowerPositionLimit + m.upperPositionLimit))
    ur3 = load_arm("ur3")                                  # ±2π: a span over 2π -> neutral
    np.testing.assert_array_equal(arm_vector(ur3, "mid_limits"), np.zeros(6))
    for arm, N in (("ur10", 6), ("panda", 7), ("double_pendulum", 2)):
        s = load_scenario("any-arm").with_overrides({"formation": {"arms": [arm] * 4}})
        sysm = System(s)
        st = sysm.initial_state()
        qL0 = sysm.leader(0.0).q
        assert st["q"].shape == (4, N)
        np.testing.assert_allclose(st["q"], np.broadcast_to(qL0 + 0.2, (4, N)))
        np.testing.assert_allclose(st["qhat"], np.broadcast_to(qL0, (4, N)))
        np.testing.assert_allclose(qL0, arm_vector(sysm.dynamics.arms[0], "mid_limits"))
        np.testing.assert_allclose(sysm.disturbance.amplitude, 0.0)
    s = _any("ur5", disturbance={"amplitude": 0.02})
    np.testing.assert_allclose(System(s).disturbance.amplitude,
                               0.02 * np.tile(load_arm("ur5").effort_limit, (4, 1)))


@pytest.mark.parametrize("over, expect", [
    ({"actuators": {"effort_scale": -1}}, "[actuators] effort_scale = -1"),
    ({"actuators": {"saturate": "yes"}}, "[actuators] saturate = \"yes\""),
    ({"qppc": {"edge": "clamp"}}, "[qppc] edge = \"clamp\""),
    ({"qppc": {"edge_margin": 2.0}}, "[qppc] edge_margin = 2.0"),
    ({"plant": {"mass_error": 1.5}}, "[plant] mass_error = 1.5"),
    ({"plant": {"seed": -1}}, "[plant] seed = -1"),
    ({"plant": {"mass": 0.1}}, "[plant]: unknown key 'mass'"),
    ({"leader": {"offset": "middle"}}, "[leader] offset = \"middle\""),
    ({"initial": {"q": "leadr"}}, "[initial] q = \"leadr\""),
    ({"disturbance": {"scale": "limit"}}, "[disturbance] scale = \"limit\""),
    ({"feedforward": {"kind": "computed"}}, "[feedforward] kind = \"computed\""),
])
def test_bad_new_keys_give_one_line(over, expect):
    with pytest.raises(ScenarioError) as ei:
        load_scenario("any-arm").with_overrides(over)
    msg = str(ei.value)
    assert "\n" not in msg and "any-arm.toml" in msg and expect in msg, msg


def test_new_readings_agree_between_the_combined_and_batched_backends():
    scen = _any("ur5", disturbance={"amplitude": 0.01}, plant={"mass_error": 0.1},
                actuators={"effort_scale": 0.05})
    a = simulate(scen, duration=0.5, progress=False)
    b = simulate(scen.with_overrides({"simulation": {"dynamics": "batched"}}), duration=0.5,
                 progress=False)
    assert a.ok and b.ok and b.meta["dynamics"] == "ArmBatch"
    assert max(max(r) for r in a.meta["saturated_s"]) > 0          # the limits bind
    for k in ("q", "dq", "tau_cmd", "gamma1", "theta"):
        scale = max(np.abs(a.traj[k]).max(), 1e-12)
        assert np.abs(a.traj[k] - b.traj[k]).max() <= 1e-9 * scale, k


@pytest.mark.parametrize("argv, expect", [
    (["--arms", "ur5,nosuch"], "nosuch"),
    (["--duration", "3"], "--duration 3: must exceed Ta"),
    (["--model-error", "1.5"], "--model-error 1.5"),
    (["--workers", "0"], "--workers 0"),
])
def test_robustness_bad_input_is_one_line(argv, expect, capsys):
    from mmctl.cli import main
    assert main(["robustness", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and expect in err and "Traceback" not in err, err


# ------------------------------------------------------------ the matrix (short)
@pytest.mark.slow            # 30 s; the CLI's checks and outside plants run by default
def test_robustness_matrix_short_horizon(capsys, tmp_path):
    """ur3, panda and double_pendulum over every fault case and level, 7.5 s (faults
    from 7 s). What holds at this horizon (measured; the full matrix is in
    docs/reproduction.md): every case at levels <= 0.02 runs to the end, within the
    effort limits, without chatter and within the issue's 0.02 rad; no fault, no
    disturbance tracks to 1e-3 rad."""
    from mmctl.cli import main
    rc = main(["robustness", "--arms", "ur3,panda,double_pendulum", "--duration", "7.5",
               "--out", str(tmp_path), "--json", "--workers", "1"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    cases = out["cases"]
    assert len(cases) == 3 * 3 * 4
    keys = {"arm", "fault", "disturbance", "status", "max_abs_tracking_error_after_Ta",
            "peak_tau_over_limit", "reversals_per_s"}
    assert all(set(c) == keys for c in cases)
    for c in cases:
        if c["disturbance"] <= 0.02:
            assert c["status"] == "ok", c
            assert c["peak_tau_over_limit"] <= 1.0 + 1e-9, c
            assert c["reversals_per_s"] < 50, c
            assert c["max_abs_tracking_error_after_Ta"] < 0.02, c
        if c["disturbance"] == 0 and c["fault"] == "none":
            assert c["max_abs_tracking_error_after_Ta"] < 1e-3, c
    for name in ("robustness.csv", "robustness.md", "robustness.png"):
        assert (tmp_path / name).stat().st_size > 100


@pytest.mark.slow
@pytest.mark.parametrize("model_error", [0.0, 0.2])
def test_full_robustness_matrix_holds_what_docs_reproduction_reports(model_error):
    """The full matrix (19 arms x 3 fault cases x 4 levels, 15 s; 80-300 s on 2 workers,
    benchmarks/README.md): the measured claims of docs/reproduction.md "Any arm": every
    case at levels <= 0.02 meets the issue's target (nominal: < 0.02 rad, within the
    limits, no chatter; 20 % model error: < 0.05 rad, in fact < 0.02), and at 0.05 every
    nominal run reaches its end (under 20 % model error all but one: so100, 50 % + δ)."""
    from mmctl.study import robustness as rb
    rows = rb.run_cases(rb.cases(rb.default_arms(), model_error=model_error), workers=2)
    assert len(rows) == 19 * 3 * 4
    for r in rows:
        if r["status"] == "ok":
            assert r["peak_tau_over_limit"] <= 1.0 + 1e-9, r
        if r["disturbance"] <= rb.TARGET_LEVEL:
            assert rb.verdict(r) == "ok", r
            assert r["max_abs_tracking_error_after_Ta"] < 0.02, r
        if r["fault"] == "none" and r["disturbance"] == 0.0:
            assert r["max_abs_tracking_error_after_Ta"] < 3e-3, r
            assert r["reversals_per_s"] < 5, r
    high = [r for r in rows if r["disturbance"] > rb.TARGET_LEVEL]
    assert sum(r["status"] == "ok" for r in high) >= len(high) - (1 if model_error else 0)
