"""``mmctl.Controller``: the control law outside the simulator (issue 18, item 4).

The oracle is an independent plant integration written here: semi-implicit Euler on
Pinocchio's full ABA at the applied torque (``Formation.forward_dynamics``), the
actuator faults by the fault classes' own ``apply`` and the disturbance Γ(t) by the
disturbance's own call; the engine instead adds M⁻¹ τ_applied to ABA's free
acceleration inside its fused step. Both must give the same trajectory.
"""
from __future__ import annotations

import numpy as np
import pytest

from mmctl import Controller, load_scenario, simulate
from mmctl.errors import MmctlError, ParameterError, SimulationError


def plant_loop(ctrl: Controller, duration: float):
    """Drive ``ctrl`` over its own scenario's plant, integrated independently; returns
    q at every period (steps + 1, n, N) and the commanded torques."""
    sysm = ctrl.system
    plant = sysm.plant
    cfg = sysm.plant_config
    from mmctl.sim.plant import friction_torque
    q, dq = ctrl.initial_state()
    ctrl.reset(q, dq)
    dt = ctrl.dt
    steps = int(round(duration / dt))
    qs = [q.copy()]
    taus = []
    for k in range(steps):
        t = k * dt
        tau = ctrl.update(t, q, dq)
        tau_applied = sysm.apply_faults(tau, t)
        ddq = plant.forward_dynamics(q, dq, tau_applied,
                                     sysm.disturbance(t) + friction_torque(cfg, dq))
        dq = dq + dt * ddq
        q = q + dt * dq
        qs.append(q.copy())
        taus.append(tau)
    return np.array(qs), np.array(taus)


def _every_step(scen, duration):
    return scen.with_overrides({"simulation": {"log_dt": scen.simulation.dt,
                                               "duration": duration}})


def _any_arm(arm: str):
    return load_scenario("any-arm").with_overrides({
        "formation": {"arms": [arm] * 4},
        "disturbance": {"amplitude": 0.01, "bias": 0.005, "onset": 6.0},
        "faults": [{"arms": [2], "joints": [1, 2], "Phi": 0.8, "delta_bias": 0.5,
                    "onset": 8.0}]})


@pytest.mark.parametrize("name,duration", [("paper", 30.0), ("ur5", 30.0), ("panda", 30.0)])
def test_controller_over_an_independent_plant_matches_simulate(name, duration):
    scen = load_scenario("paper") if name == "paper" else _any_arm(name)
    scen = _every_step(scen, duration)
    res = simulate(scen)
    assert res.status == "ok", res.status
    qs, taus = plant_loop(Controller(scen), duration)
    assert qs.shape == res.traj["q"].shape
    assert np.abs(qs - res.traj["q"]).max() <= 1e-12
    assert np.abs(taus - res.traj["tau_cmd"][:-1]).max() <= 1e-9 * max(1.0, np.abs(taus).max())


def test_state_names_what_simulate_logs():
    scen = _every_step(load_scenario("paper"), 0.5)
    res = simulate(scen)
    ctrl = Controller(scen)
    q, dq = ctrl.initial_state()
    ctrl.reset(q, dq)
    assert ctrl.state.status == "ready"
    k = 0
    ctrl.update(0.0, res.traj["q"][k], res.traj["dq"][k])
    st = ctrl.state
    # the leader of the last update, by its own class; the observer advanced one period
    lead = ctrl.system.leader(0.0)
    np.testing.assert_array_equal(st.leader_q, lead.q)
    np.testing.assert_array_equal(st.leader_dq, lead.v)
    for name in ("qhat", "v", "h", "gamma1", "gamma2"):
        np.testing.assert_allclose(getattr(st, name), res.traj[name][1], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(st.sigma, res.traj["sigma"][0])
    np.testing.assert_array_equal(st.E, res.traj["E"][0])
    assert st.envelope == pytest.approx(res.traj["envelope"][0], abs=0)
    assert st.theta.shape[:2] == (ctrl.n, ctrl.N)
    assert st.status == "ok" and st.k == 0 and st.t == 0.0
    with pytest.raises(Exception):
        st.qhat = st.qhat            # frozen view


def test_snapshot_and_restore_roll_back_exactly():
    scen = load_scenario("paper")
    ctrl = Controller(scen)
    q, dq = ctrl.initial_state()
    ctrl.reset(q, dq)
    dt = ctrl.dt
    rng = np.random.default_rng(3)
    meas = [(q + 1e-3 * rng.standard_normal(q.shape), dq + 1e-3 * rng.standard_normal(q.shape))
            for _ in range(120)]
    for k in range(60):
        ctrl.update(k * dt, *meas[k])
    snap = ctrl.snapshot()
    first = [ctrl.update(k * dt, *meas[k]) for k in range(60, 120)]
    theta_first = ctrl.state.theta
    ctrl.restore(snap)
    assert ctrl.state.k == 59
    again = [ctrl.update(k * dt, *meas[k]) for k in range(60, 120)]
    np.testing.assert_array_equal(np.array(first), np.array(again))
    np.testing.assert_array_equal(theta_first, ctrl.state.theta)
    other = Controller(load_scenario("paper").with_overrides({"qppc": {"Ta": 15.0}}))
    with pytest.raises(ParameterError, match="another scenario"):
        other.restore(snap)


def test_reset_starts_over():
    scen = load_scenario("paper")
    ctrl = Controller(scen)
    q, dq = ctrl.initial_state()
    a = [ctrl.update(k * ctrl.dt, q, dq) for k in range(50)]
    ctrl.reset(q, dq)
    b = [ctrl.update(k * ctrl.dt, q, dq) for k in range(50)]
    np.testing.assert_array_equal(np.array(a), np.array(b))


@pytest.mark.parametrize("bad,match", [
    (lambda q: q[:, :1], r"shape \(7, 2\)"),
    (lambda q: q.ravel(), r"shape \(7, 2\)"),
    (lambda q: np.where(np.arange(q.size).reshape(q.shape) == 5, np.nan, q),
     r"q\[arm 3, joint 2\] is not finite"),
    (lambda q: np.where(np.arange(q.size).reshape(q.shape) == 0, np.inf, q),
     r"q\[arm 1, joint 1\] is not finite"),
    (lambda q: q.astype(complex), "real numbers"),
])
def test_update_refuses_bad_measurements_with_nothing_changed(bad, match):
    ctrl = Controller(load_scenario("paper"))
    q, dq = ctrl.initial_state()
    ctrl.update(0.0, q, dq)
    before = ctrl.snapshot()
    with pytest.raises(ParameterError, match=match) as ei:
        ctrl.update(ctrl.dt, bad(q), dq)
    assert "\n" not in str(ei.value)
    after = ctrl.snapshot()
    assert after["k"] == before["k"]
    from mmctl.sim.layout import H_BAD
    for name, arr in before["arrays"].items():
        if name == "IP":          # its error slot names the offending entry
            arr, new = np.delete(arr, H_BAD), np.delete(after["arrays"][name], H_BAD)
        else:
            new = after["arrays"][name]
        np.testing.assert_array_equal(arr, new, err_msg=name)
    ctrl.update(ctrl.dt, q, dq)                      # and it carries on


def test_update_checks_the_period():
    ctrl = Controller(load_scenario("paper"))
    q, dq = ctrl.initial_state()
    dt = ctrl.dt
    with pytest.raises(ParameterError, match="not the next period"):
        ctrl.update(dt, q, dq)                       # the first update is at the reset time
    ctrl.update(0.4 * dt, q, dq)                     # within half a period: period 0
    with pytest.raises(ParameterError, match="allow_skips"):
        ctrl.update(3 * dt, q, dq)
    with pytest.raises(ParameterError, match="not finite"):
        ctrl.update(float("nan"), q, dq)
    for t in (None, "0", True, [0.0]):
        with pytest.raises(ParameterError, match="t must be a number of seconds"):
            ctrl.update(t, q, dq)
    with pytest.raises(ParameterError, match="not the next period"):
        ctrl.update(0.0, q, dq)                      # the same period twice


def test_allow_skips_holds_and_counts_missed_periods():
    scen = load_scenario("paper")
    ctrl = Controller(scen, allow_skips=True)
    q, dq = ctrl.initial_state()
    dt = ctrl.dt
    ctrl.update(0.0, q, dq)
    ref = Controller(scen)
    ref.update(0.0, q, dq)
    ctrl.update(4 * dt, q, dq)                       # periods 1-3 missed
    st = ctrl.state
    assert st.skipped == 3 and st.k == 4
    # the held periods: the controller's integrators ran on at the rates of period 0,
    # then period 4 was computed; the oracle does the same by hand with the kernels
    p = ref._plan
    for _ in range(3):
        ref._advance(p.P, p.IP, p.X, p.XD, p.S, p.TH)
    ref._k += 3
    tau_ref = ref.update(4 * dt, q, dq)
    np.testing.assert_array_equal(ctrl.state.tau, tau_ref)


def test_reset_refuses_a_state_outside_the_qppc_domain():
    # beta0 < 1: the domain |arctan E| < pi beta / 2 is bounded (paper's beta0 = 10 is not)
    ctrl = Controller(load_scenario("paper").with_overrides({"qppc": {"beta0": 0.9,
                                                                      "beta_inf": 0.1}}))
    q, dq = ctrl.initial_state()
    ctrl.update(0.0, q, dq)
    k_before = ctrl.state.k
    with pytest.raises(ParameterError, match="outside the QPPC domain: arm 1, joint 1"):
        ctrl.reset(q + 50.0, dq)
    assert ctrl.state.k == k_before                 # nothing changed
    with pytest.raises(ParameterError, match="not a multiple of the period"):
        ctrl.reset(q, dq, t=0.00037)


def test_a_diverging_loop_stops_with_time_arm_joint_and_needs_a_reset():
    ctrl = Controller(load_scenario("paper"))
    q, dq = ctrl.initial_state()
    dt = ctrl.dt
    with pytest.raises(SimulationError, match=r"t = \d+\.\d+ s: arm \d, joint \d"):
        for k in range(100000):                      # a plant that never moves
            ctrl.update(k * dt, q, dq)
    with pytest.raises(MmctlError, match="reset"):
        ctrl.update((k + 1) * dt, q, dq)
    ctrl.reset(q, dq)
    ctrl.update(0.0, q, dq)


def test_the_public_names():
    import mmctl
    assert mmctl.Controller is Controller
    assert callable(mmctl.load_scenario) and callable(mmctl.load_result)
    with pytest.raises(AttributeError):
        mmctl.no_such_name


@pytest.mark.parametrize("kind", ["pinocchio", "mujoco"])
def test_controller_over_a_simulator_plant_matches_simulate(kind):
    """The paper scenario for 5 s: Controller.update in closed loop with
    mmctl.plants.PinocchioPlant / MujocoPlant (rigid, semi-implicit Euler; faults and
    Γ by the plant) built by make_plant, against simulate's logged q (<= 1e-9 rad)."""
    if kind == "mujoco":
        pytest.importorskip("mujoco")
    from mmctl.sim.plants_factory import make_plant
    duration = 5.0
    scen = _every_step(load_scenario("paper"), duration)
    res = simulate(scen)
    assert res.status == "ok", res.status
    ctrl = Controller(scen)
    plant = make_plant(scen, kind, **({"dynamics": "rigid"} if kind == "mujoco" else {}))
    plant.check_joint_names(ctrl.system.dynamics.joint_names)
    q, dq = ctrl.initial_state()
    ctrl.reset(q, dq)
    plant.reset(q, dq)
    steps = int(round(duration / ctrl.dt))
    qs, taus = [q], []
    for k in range(steps):
        tau = ctrl.update(k * ctrl.dt, q, dq)
        q, dq = plant.step(tau)
        qs.append(q)
        taus.append(tau)
    assert abs(plant.t - duration) < 1e-9
    qs = np.array(qs)
    assert qs.shape == res.traj["q"].shape
    assert np.abs(qs[-1] - qs[0]).max() > 0.1                      # the formation moved
    err = np.abs(qs - res.traj["q"]).max()
    assert err <= 1e-9, f"{kind}: max |q - simulate q| = {err:.3g} rad"
    assert np.abs(np.array(taus) - res.traj["tau_cmd"][:-1]).max() <= \
        1e-9 * max(1.0, np.abs(taus).max())


@pytest.mark.parametrize("form", [
    lambda a: np.asfortranarray(a),                      # F order: copied, not misread
    lambda a: np.repeat(a, 2, axis=1)[:, ::2],           # a strided view
    lambda a: a.astype(np.float32).astype(np.float64).tolist(),   # a nested list
    lambda a: a.astype(np.dtype(">f8")),                 # an equal but other dtype
])
def test_update_reads_every_array_form_as_the_plain_float64_array(form):
    """The update's fast path (a C-contiguous float64 (n, N) array, read as a view) and
    its checked path (anything else, converted) give the same torques bit for bit."""
    scen = load_scenario("paper")
    a, b = Controller(scen), Controller(scen)
    q, dq = a.initial_state()
    q = np.ascontiguousarray(q + 0.01 * np.arange(q.size).reshape(q.shape))
    q = np.asarray(np.asarray(q, dtype=np.float32), dtype=np.float64)   # lists: exact
    for k in range(3):
        t = k * a.dt
        np.testing.assert_array_equal(a.update(t, form(q), form(dq)), b.update(t, q, dq))
