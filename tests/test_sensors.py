"""``[sensors]``: the controller sees only the measured q, q̇ (issue 20, item 2).

Oracle: the controller outside the engine (``mmctl.Controller``, and the per-arm
``AgentController`` s over ``Network``), fed the measurements of its own
``sensors()`` and driving a plant integrated here at the true state (semi-implicit Euler
on Pinocchio's ABA at the applied torque, the faults by the fault classes, Γ by the
disturbance's own call). Such a controller can only evaluate its nominal model (M⁻¹ of
eq. 3's Ht, the state-dependent feed-forward) at what it is given, the measured q_m,
q̇_m; ``simulate`` with the section must give the same trajectory. The encoders here
are coarse (2^12 counts: r = 1.5e-3 rad) so that M⁻¹(q_m) and M⁻¹(q) differ well above
the tolerance (the engine evaluating them at the true q, as the commit before did,
fails them by 2e-6 rad on the paper formation and 0.6 rad on the UR5s under the
computed-torque feed-forward).
"""
from __future__ import annotations

import numpy as np
import pytest

from mmctl import Controller, load_scenario, simulate
from mmctl.errors import ParameterError
from mmctl.sim.network import Network, Sensors
from mmctl.sim.network_config import SensorsConfig
from mmctl.sim.plant import friction_torque
from mmctl.sim.plants_factory import make_plant

DT = 1e-3
COARSE = {"counts_per_rev": 2 ** 12, "q_noise": 2e-4, "velocity": "differentiated",
          "velocity_cutoff": 50.0, "seed": 5}


def _scen(name="paper", duration=1.0, **over):
    if name == "paper":
        s = load_scenario("paper")
    else:                                   # any-arm: physical gravity, inverse dynamics
        s = load_scenario("any-arm").with_overrides({
            "formation": {"arms": [name] * 4},
            "faults": [{"arms": [2], "joints": [1], "Phi": 0.8, "delta_bias": 0.5,
                        "onset": 0.3}]})
    base = {"simulation": {"log_dt": s.simulation.dt, "duration": duration}}
    base.update(over)
    return s.with_overrides(base)


def measured_loop(ctrl: Controller, duration: float):
    """``ctrl`` fed its own sensors' measurements of a plant integrated here at the true
    state; q at every period (steps + 1, n, N)."""
    sysm = ctrl.system
    plant, cfg = sysm.plant, sysm.plant_config
    sen = ctrl.sensors()
    q, dq = ctrl.initial_state()
    ctrl.reset(q, dq)
    dt = ctrl.dt
    qs = [q.copy()]
    for k in range(int(round(duration / dt))):
        t = k * dt
        qm, dqm = sen.measure(k, q, dq)
        tau = ctrl.update(t, qm, dqm)
        ddq = plant.forward_dynamics(q, dq, sysm.apply_faults(tau, t),
                                     sysm.disturbance(t) + friction_torque(cfg, dq))
        dq = dq + dt * ddq
        q = q + dt * dq
        qs.append(q.copy())
    return np.array(qs)


CASES = {
    "paper, differentiated q̇": ("paper", {}, COARSE),
    "paper, nonlinear feed-forward, noisy measured q̇": (
        "paper", {"feedforward": {"kind": "nonlinear"}},
        {"counts_per_rev": 2 ** 12, "dq_noise": 1e-3, "seed": 2}),
    "paper, batched dynamics": ("paper", {"simulation": {"dynamics": "batched",
                                                         "log_dt": DT, "duration": 1.0}},
                                COARSE),
    "ur5, physical gravity, inverse dynamics": ("ur5", {}, COARSE),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_controller_fed_measurements_reproduces_simulate_with_sensors(case):
    name, over, sensors = CASES[case]
    T = 1.0 if name == "paper" else 0.6
    scen = _scen(name, duration=T, sensors=sensors, **over)
    res = simulate(scen, progress=False)
    assert res.ok, res.status
    qs = measured_loop(Controller(scen), scen.simulation.duration)
    assert qs.shape == res.traj["q"].shape
    assert np.abs(qs - res.traj["q"]).max() <= 1e-12
    # the sensors act: the ideal run is elsewhere
    ideal = simulate(_scen(name, duration=T, **over), progress=False)
    assert np.abs(ideal.traj["q"] - res.traj["q"]).max() > 1e-7


def test_on_an_outside_plant_the_controller_sees_the_measurements_too():
    """The engine's other arrangement (the plant after the controller step: here a
    PinocchioPlant): the measurement before the model call, every step."""
    scen = _scen("paper", sensors=COARSE)
    res = simulate(scen, progress=False, plant=make_plant(scen, "pinocchio"))
    assert res.ok, res.status
    ctrl = Controller(scen)
    plant = make_plant(scen, "pinocchio", system=ctrl.system)
    sen = ctrl.sensors()
    q, dq = ctrl.initial_state()
    plant.reset(q, dq)
    qs = [q.copy()]
    for k in range(1000):
        tau = ctrl.update(k * DT, *sen.measure(k, q, dq))
        q, dq = plant.step(tau)
        qs.append(q.copy())
    assert np.abs(np.array(qs) - res.traj["q"]).max() <= 1e-12


def test_agents_measuring_their_own_arms_over_the_network_reproduce_simulate():
    net = {"delay": 0.004, "jitter": 0.002, "period": 0.002, "loss": 0.1, "seed": 3}
    scen = _scen("paper", network=net, sensors=COARSE)
    res = simulate(scen, progress=False)
    assert res.ok, res.status
    ctrl = Controller(scen)
    agents = ctrl.agents()
    sensors = [a.sensors() for a in agents]
    network = Network(ctrl)
    plant = make_plant(scen, "pinocchio", system=ctrl.system)
    q, dq = ctrl.initial_state()
    plant.reset(q, dq)
    msgs = {a.id: a.initial_message() for a in agents}
    qs = [q.copy()]
    for k in range(1000):
        inbox = network.deliver(k, msgs)
        tau = np.zeros_like(q)
        out = {}
        for i, (a, sen) in enumerate(zip(agents, sensors)):
            qm, dqm = sen.measure(k, q[i], dq[i])
            tau[i], out[a.id] = a.update(k * DT, qm, dqm, inbox[a.id])
        msgs = out
        q, dq = plant.step(tau)
        qs.append(q.copy())
    assert np.abs(np.array(qs) - res.traj["q"]).max() <= 1e-12


def test_per_arm_sensors_draw_the_formations_numbers():
    """Partitioning: arm i's Sensors (offset i N) measures exactly the formation's
    coordinates i N .. i N + N − 1, the low-pass state included."""
    n, N = 5, 3
    cfg = SensorsConfig(counts_per_rev=1000, q_noise=0.01, velocity="differentiated",
                        velocity_cutoff=20.0, seed=9)
    whole = Sensors(cfg, DT, n * N)
    parts = [Sensors(cfg, DT, N, offset=i * N) for i in range(n)]
    rng = np.random.default_rng(0)
    for k in range(20):
        q, dq = rng.normal(size=(n, N)), rng.normal(size=(n, N))
        qm, dqm = whole.measure(k, q, dq)
        assert qm.shape == (n, N)
        for i, sen in enumerate(parts):
            qi, dqi = sen.measure(k, q[i], dq[i])
            assert np.array_equal(qi, qm[i]) and np.array_equal(dqi, dqm[i])
    # a wrong offset draws other numbers
    other = Sensors(cfg, DT, N, offset=1)
    assert not np.array_equal(other.measure(0, q[0], dq[0])[0],
                              Sensors(cfg, DT, N).measure(0, q[0], dq[0])[0])


def test_sensors_of_a_scenario_without_the_section_is_none_and_bad_sizes_are_one_line():
    ctrl = Controller(_scen("paper"))
    assert ctrl.sensors() is None
    sen = Controller(_scen("paper", sensors=COARSE)).sensors()
    with pytest.raises(ParameterError, match=r"^Sensors.measure: q and dq must have 14 "
                                             r"entries, got 12 and 14$"):
        sen.measure(0, np.zeros(12), np.zeros(14))


def test_a_blow_up_under_sensors_stops_with_a_partial_result_naming_time_and_place():
    """The sensed plant step's own non-finite check: the engine returns what it had,
    with the time, arm and joint (the ideal run of these settings blows up too)."""
    scen = _scen("paper", duration=2.0, sensors=COARSE,
                 simulation={"dt": 0.02, "log_dt": 0.02}, learner={"lam": 1e4})
    with np.errstate(all="ignore"):
        res = simulate(scen, progress=False)
    assert not res.ok
    assert res.error is not None and res.error.time is not None
    assert res.status.startswith(f"t = {res.error.time:.4f} s")
    assert "non-finite" in res.status or "domain" in res.status, res.status
    assert 0 < res.traj["t"][-1] <= res.error.time + 1e-12
