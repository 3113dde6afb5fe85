"""The engine's one loop (the fused numba step fed by every component's kernel data)
against the oracle of ``tests/reference_loop.py``: the same closed loop written
component by component with the classes' own methods and ABA at the full torque.

Both follow the same laws; they differ only in rounding (the engine adds M⁻¹ τ to
Pinocchio's free ABA acceleration), so trajectories must agree to ~1e-9 relative on
short runs. No timing is asserted here (see benchmarks/)."""
from __future__ import annotations

import functools

import numpy as np
import pytest

from mmctl.sim.engine import System, simulate
from mmctl.sim.scenario import load_scenario

from reference_loop import reference_simulate

RTOL = 1e-9
KEYS = ("q", "dq", "qhat", "E", "sigma", "tau_h", "tau_cmd", "tau_applied", "theta",
        "gamma1", "gamma2")
FAULT_ONE_ARM = {"faults": [{"Phi": 0.6, "delta_bias": 0.2, "delta_amp": 0.1,
                             "delta_omega": 2.0, "onset": 0.5, "arms": [3], "joints": "all"}]}

CASES = {
    "paper": {},
    "agitsmc-exact": {"surface": {"input_gain": "exact"}},
    # each comparison surface on both A-7 readings (paper.toml picks one of them)
    **{f"{kind}-{err}": {"surface": {"kind": kind, kind: {"error": err}}}
       for kind in ("case1", "case2", "case3") for err in ("qppc", "raw")},
    "actor_critic": {"learner": {"kind": "actor_critic"}},
    "identifier_actor_critic": {"learner": {"kind": "identifier_actor_critic"}},
    "none": {"learner": {"kind": "none"}},
    "compensation-off": {"compensation": {"enabled": False}},
    "fault-one-arm": FAULT_ONE_ARM,
    "sigma-basis-torque-effort": {"learner": {"basis": "sigma", "basis_options": {"K": 2},
                                              "effort": "torque"}},
    "coupled-h-no-feedforward": {"observer": {"h_law": "coupled"},
                                 "feedforward": {"kind": "none"}},
    "nonlinear-feedforward": {"feedforward": {"kind": "nonlinear", "scale": 0.5}},
    "rk4": {"simulation": {"integrator": "rk4"}},
    # issue 14's readings (each against the oracle's own numpy version)
    "inverse-dynamics": {"feedforward": {"kind": "inverse_dynamics", "scale": 0.8}},
    "saturate-antiwindup": {"actuators": {"saturate": True, "effort_scale": 0.02},
                            "feedforward": {"kind": "nonlinear"}},
    "saturate-no-antiwindup": {"actuators": {"saturate": True, "effort_scale": 0.02,
                                             "antiwindup": False}},
    "qppc-edge-saturate": {"qppc": {"beta0": 0.8, "beta_inf": 0.3, "Ta": 1.0,
                                    "edge": "saturate", "edge_margin": 0.3}},
    "plant-model-error": {"plant": {"mass_error": 0.2, "viscous": 0.5, "coulomb": 0.3,
                                    "seed": 3}},
    "plant-rk4-id": {"plant": {"mass_error": 0.1, "viscous": 0.2},
                     "simulation": {"integrator": "rk4"},
                     "feedforward": {"kind": "inverse_dynamics"}},
    "saturate-scale-nonlinear": {"actuators": {"saturate": True, "effort_scale": 0.02,
                                               "mode": "scale"},
                                 "feedforward": {"kind": "nonlinear"}},
    "dob-inverse-dynamics-fault": {"feedforward": {"kind": "inverse_dynamics"},
                                   "disturbance_observer": {"bandwidth": 300.0},
                                   "plant": {"mass_error": 0.2, "viscous": 0.3},
                                   **FAULT_ONE_ARM},
    "dob-saturate-scale": {"feedforward": {"kind": "inverse_dynamics"},
                           "actuators": {"saturate": True, "effort_scale": 0.05,
                                         "mode": "scale"},
                           "disturbance_observer": {"bandwidth": 200.0}},
    "compensation-rate-bound": {"compensation": {"rate_bound": 0.05}, **FAULT_ONE_ARM},
    "effort-limit-disturbance": {"disturbance": {"scale": "effort_limit",
                                                 "amplitude": [0.001, 0.002]}},
}


#: the cases that stop within the 2 s: the raw-error Cases 1 and 3 (A-7), and the
#: saturating QPPC edge from the paper's initial error (it diverges at 8 ms, where the
#: "stop" edge leaves the domain at 3 ms), compared on where they stop
STOPPING = {"case1-raw", "case3-raw", "qppc-edge-saturate"}


def _scenario(overrides: dict):
    return load_scenario("paper").with_overrides(overrides)


@functools.lru_cache(maxsize=None)
def _pair(name: str, duration: float = 2.0):
    """(engine result, engine system, oracle (traj, integrals, status, system))."""
    scen = _scenario(CASES[name])
    se = System(scen)
    with np.errstate(all="ignore"):
        re = simulate(scen, duration=duration, progress=False, system=se)
        ref = reference_simulate(scen, duration)
    return re, se, ref


def _assert_close(a, b, what):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} != {b.shape}"
    fa, fb = np.isfinite(a), np.isfinite(b)
    np.testing.assert_array_equal(fa, fb, err_msg=f"{what}: non-finite entries differ")
    np.testing.assert_array_equal(a[~fa], b[~fb], err_msg=f"{what}: non-finite entries differ")
    a, b = a[fa], b[fb]
    scale = max(float(np.nanmax(np.abs(b))) if b.size else 0.0, 1e-12)
    err = float(np.nanmax(np.abs(a - b))) if a.size else 0.0
    assert err <= RTOL * scale, f"{what}: max |engine - oracle| = {err:.3g} (scale {scale:.3g})"


@pytest.mark.parametrize("name", sorted(CASES))
def test_engine_matches_the_component_by_component_oracle(name):
    re, se, (traj, integrals, status, sref) = _pair(name)
    if status != "ok":                 # the raw-error cases 1 and 3 overflow in ms (A-7)
        assert name in STOPPING, f"{name} stopped in the oracle: {status}"
        # the same time, quantity, arm and joint (the values differ: they overflow)
        assert not re.ok and re.status.split(" (")[0] == status.split(" (")[0], \
            (re.status, status)
        assert re.traj["t"].shape == traj["t"].shape
        return
    assert name not in STOPPING, f"{name} was expected to stop"
    assert re.ok, re.status
    assert re.traj["t"].shape == traj["t"].shape
    for k in KEYS + ("q_L", "v_0", "h_0", "beta", "envelope"):
        ref = traj[k]
        if k == "theta":                    # the engine logs the learner's logged_weights
            ref = ref[..., :re.traj[k].shape[-1]]
        _assert_close(re.traj[k], ref, f"{name}: {k}")
    for k in integrals:
        _assert_close(re.integrals[k], integrals[k], f"{name}: integral {k}")
    # the learner's memory (the engine updates the learner's own arrays)
    le, lr = se.controller.learner, sref.controller.learner
    _assert_close(le.residual, lr.residual, f"{name}: learner residual")
    if hasattr(lr, "replay_samples"):
        assert le.replay_count == lr.replay_count
        for a, b in zip(le.replay_samples(), lr.replay_samples()):
            _assert_close(a, b, f"{name}: replay samples")


def test_the_oracles_rk4_is_the_classical_fourth_order_method():
    """The oracle's RK step, checked on its own: exact for a cubic in t (order 4 means
    exact for polynomials of degree <= 4 in y' = p(t)), and its global error on the
    harmonic oscillator with a forcing term falls 16x when h halves."""
    from reference_loop import explicit_rk_step
    y = explicit_rk_step(lambda t, y: np.array([4 * t ** 3 - 3 * t ** 2]), 0.5,
                         np.array([0.0]), 0.3)
    assert y[0] == pytest.approx((0.8 ** 4 - 0.8 ** 3) - (0.5 ** 4 - 0.5 ** 3), abs=1e-15)

    def f(t, y):                         # x'' = -x + cos 2t, x(0) = 1, x'(0) = 0
        return np.array([y[1], -y[0] + np.cos(2 * t)])

    def exact(t):                        # x = (4/3) cos t - (1/3) cos 2t
        return np.array([4 / 3 * np.cos(t) - np.cos(2 * t) / 3,
                         -4 / 3 * np.sin(t) + 2 / 3 * np.sin(2 * t)])
    errs = []
    for h in (0.1, 0.05, 0.025):
        y, t = exact(0.0), 0.0
        for _ in range(int(round(2.0 / h))):
            y, t = explicit_rk_step(f, t, y, h), t + h
        errs.append(np.abs(y - exact(2.0)).max())
    assert 14.0 < errs[0] / errs[1] < 18.0 and 14.0 < errs[1] / errs[2] < 18.0, errs


def test_full_rate_extremes_bound_the_logged_samples():
    re, _, _ = _pair("paper")
    tr, ig = re.traj, re.integrals
    after = tr["t"] >= re.scenario.qppc.Ta
    assert np.all(ig["peak_abs_tau"] >= np.abs(tr["tau_cmd"]).max(axis=0) - 1e-15)
    if after.any():
        assert np.all(ig["max_abs_E_after_Ta"] >= np.abs(tr["E"][after]).max(axis=0))


@pytest.mark.parametrize("name, overrides", [
    ("ur5-formation", {}),                         # N = 6, physical gravity, nonlinear ff
    ("paper", {"formation": {"gravity": "physical"}, "feedforward": {"kind": "gravity"}}),
], ids=["ur5-formation", "paper-physical-gravity"])
def test_other_formations_agree(name, overrides):
    scen = load_scenario(name).with_overrides(overrides)
    re = simulate(scen, duration=0.5, progress=False)
    traj, _, status, _ = reference_simulate(scen, 0.5)
    assert re.ok and status == "ok"
    for k in KEYS:
        _assert_close(re.traj[k], traj[k], f"{name}: {k}")


def test_the_fault_case_really_differs_on_the_faulty_arm():
    re, _, _ = _pair("fault-one-arm")
    tr = re.traj
    late = tr["t"] >= 0.5
    diff = np.abs(tr["tau_applied"][late] - tr["tau_cmd"][late]).max(axis=(0, 2))
    assert diff[2] > 1e-3 and np.all(diff[np.arange(7) != 2] == 0.0)


def test_learner_window_is_filled_and_replay_used():
    re, se, _ = _pair("paper")
    lr = se.controller.learner
    assert lr.ready and lr.replay_count == lr.params.L
    assert np.abs(re.traj["theta"][-1]).max() > 0


@pytest.mark.parametrize("overrides", [
    {"qppc": {"Ta": 0.5, "beta0": 0.8, "beta_inf": 0.05}},                        # QPPC domain
    {"surface": {"kind": "case1", "case1": {"error": "raw"}},                     # Case 1 domain
     "qppc": {"Ta": 0.5, "beta0": 0.8, "beta_inf": 0.05}},
    {"simulation": {"dt": 0.02, "log_dt": 0.02}, "learner": {"lam": 1e4}},        # blow-up
], ids=["qppc-domain", "case1-domain", "non-finite"])
def test_failures_stop_like_the_oracle(overrides):
    scen = _scenario(overrides)
    with np.errstate(all="ignore"):
        re = simulate(scen, duration=2.0, progress=False)
        traj, _, status, _ = reference_simulate(scen, 2.0)
    assert not re.ok and status != "ok"
    assert re.status.split(":")[0] == status.split(":")[0]       # the same time
    if "domain" in status:
        assert re.status == status
    assert re.error is not None and re.error.time is not None
    assert re.traj["t"].shape == traj["t"].shape


def test_log_arms_subset_keeps_every_arm_in_the_metrics():
    scen = _scenario({"simulation": {"log_arms": [2, 5]}})
    full = _pair("paper")[0]
    part = simulate(scen, duration=2.0, progress=False)
    assert part.meta["log_arms"] == [2, 5]
    assert part.traj["q"].shape[1] == 2
    np.testing.assert_array_equal(part.traj["q"], full.traj["q"][:, [1, 4]])
    for k in full.integrals:
        np.testing.assert_array_equal(part.integrals[k], full.integrals[k])
    # metrics.json of the subset run still covers every arm (full-rate extremes)
    from mmctl.analysis.metrics import compute_metrics
    m = compute_metrics(part.traj, part.meta, integrals=part.integrals)
    mf = compute_metrics(full.traj, full.meta, integrals=full.integrals)
    assert m["arms"] == 7 and len(m["per_arm"]["IAE"]) == 7
    assert len(m["peak_abs_tau"]["per_arm"]) == 7
    assert m["peak_abs_tau"]["overall"] >= mf["peak_abs_tau"]["overall"]   # between samples too
    assert m["per_joint"] == mf["per_joint"]


def test_batched_and_combined_dynamics_give_the_same_run():
    scen = _scenario(FAULT_ONE_ARM)
    a = simulate(scen, duration=1.0, progress=False)
    b = simulate(scen.with_overrides({"simulation": {"dynamics": "batched"}}), duration=1.0,
                 progress=False)
    assert a.meta["dynamics"] == "Formation" and b.meta["dynamics"] == "ArmBatch"
    for k in KEYS:
        _assert_close(b.traj[k], a.traj[k], f"batched vs combined: {k}")


def test_a_log_too_large_for_memory_goes_to_disk_with_the_same_numbers(monkeypatch, tmp_path):
    """Issue 10: past LOG_IN_MEMORY_BYTES the log is a memory-mapped temporary file; the
    trajectory, the saved npz and the metrics are those of the in-memory log."""
    import mmctl.sim.plan as plan
    from mmctl.analysis.pipeline import save_result
    from mmctl.sim.results import load_result
    scen = _scenario({})
    mem = simulate(scen, duration=0.5, progress=False)
    monkeypatch.setattr(plan, "LOG_IN_MEMORY_BYTES", 1024)
    disk = simulate(scen, duration=0.5, progress=False)
    assert not disk.traj["q"].flags["OWNDATA"]                # a view of the mapped log
    for k in mem.traj:
        np.testing.assert_array_equal(disk.traj[k], mem.traj[k])
    save_result(disk, tmp_path / "d", figures=False)
    back = load_result(tmp_path / "d")
    np.testing.assert_array_equal(back.traj["E"], mem.traj["E"])
