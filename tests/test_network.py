"""Imperfect networks and sensors (issue 20): ``[network]``, ``[sensors]``.

Oracles: messages delayed by hand between the agents of ``Controller.agents()`` (the
engine's ring buffers must give the same trajectory), the analytic properties of the
loss models (a binomial interval, the geometric burst length 1/p_bg), the encoder's
half count, the closed-form response of the filtered finite difference to a sinusoid,
and the engine's own numbers without the sections (bit for bit)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mmctl import Controller, load_scenario, simulate
from mmctl.errors import ScenarioError
from mmctl.sim.agents import AgentMessage
from mmctl.sim.network import Network, Sensors
from mmctl.sim.network_config import NetworkConfig, SensorsConfig
from mmctl.sim.plants_factory import make_plant
from mmctl.sim.system import System

DT = 1e-3
DUR = 1.0


def _paper(**over):
    base = {"simulation": {"log_dt": DT, "duration": DUR}}
    base.update(over)
    return load_scenario("paper").with_overrides(base)


def _compose(scen, inbox_of):
    """The agents of ``scen``'s controller over a Pinocchio plant; ``inbox_of(k, msgs,
    hist)`` gives every agent's inbox at step k from the agents' messages of step k
    (``hist``: every earlier step's). Returns q (steps + 1, n, N)."""
    ctrl = Controller(scen)
    agents = ctrl.agents()
    plant = make_plant(scen, "pinocchio", system=ctrl.system)
    q, dq = ctrl.initial_state()
    plant.reset(q, dq)
    msgs = {a.id: a.initial_message() for a in agents}
    hist, qs = [], [q.copy()]
    steps = int(round(scen.simulation.duration / ctrl.dt))
    for k in range(steps):
        hist.append(msgs)
        inbox = inbox_of(k, msgs, hist)
        tau = np.zeros_like(q)
        out = {}
        for i, a in enumerate(agents):
            tau[i], out[a.id] = a.update(k * ctrl.dt, q[i], dq[i], inbox[a.id])
        msgs = out
        q, dq = plant.step(tau)
        qs.append(q.copy())
    return np.array(qs), agents


def _leader_by_hand(scen):
    """The leader's q_L(t), v_0(t) in closed form (Table 3), independent of the kernels."""
    L = scen.leader
    A, w, c = np.broadcast_arrays(np.asarray(L.amplitude, float), float(L.omega),
                                  np.asarray(L.offset, float))
    return lambda t: (A * np.sin(w * t) + c, A * w * np.cos(w * t))


@pytest.mark.parametrize("predict", [False, True], ids=["held", "leader_prediction"])
def test_a_delay_of_d_steps_equals_messages_delayed_by_hand(predict):
    # the neighbours' q̂_j, v_j of step k − D, and the pinned followers' q_L, v_0 of step
    # k − D, or (leader_prediction) the leader's model evaluated at the receiver's own
    # time k dt: the closed form, what a sinusoid's prediction from any sample gives
    D = 7
    scen = _paper(network={"delay": D * DT, "leader_prediction": predict})
    res = simulate(scen, progress=False)
    assert res.ok, res.status
    leader = _leader_by_hand(scen)

    def by_hand(k, msgs, hist):
        old = hist[max(k - D, 0)]
        box = {i: {j: AgentMessage(j, k, old[j].qhat, old[j].v) for j in a_in}
               for i, a_in in in_nbrs.items()}
        qL, v0 = leader(k * DT if predict else max(k - D, 0) * DT)
        for i in pinned:
            box[i][0] = AgentMessage(0, k, qL, v0)
        return box
    ctrl = Controller(scen)
    in_nbrs = {a.id: a.in_neighbours for a in ctrl.agents()}
    pinned = [a.id for a in ctrl.agents() if a.pinned]
    assert pinned == [1, 4] == list(scen.graph.pinned)
    q_hand, _ = _compose(scen, by_hand)
    assert q_hand.shape == res.traj["q"].shape
    assert np.abs(q_hand - res.traj["q"]).max() <= 1e-12
    # and the delay acts: the ideal run differs
    ideal = simulate(_paper(), progress=False)
    assert np.abs(ideal.traj["qhat"] - res.traj["qhat"]).max() > 1e-6
    # 8 graph edges + 2 leader edges, a message each step 0..1000
    assert res.metrics["network"] == {"sent": 10 * 1001, "lost": 0, "stale": 0}


def test_the_leader_edges_carry_the_leader_the_neighbour_edges_do_not():
    # only the leader edges delayed (from = 0 rows): the pinned observers' q̂ lags by the
    # delay's ~ v_0 d, the graph's messages arrive at once; the same held q_L by hand
    D = 20
    net = {"edge": [{"from": 0, "to": 1, "delay": D * DT},
                    {"from": 0, "to": 4, "delay": D * DT}]}
    scen = _paper(network=net)
    res = simulate(scen, progress=False)
    assert res.ok, res.status
    leader = _leader_by_hand(scen)
    ctrl = Controller(scen)
    in_nbrs = {a.id: a.in_neighbours for a in ctrl.agents()}

    def by_hand(k, msgs, hist):
        box = {i: {j: msgs[j] for j in a_in} for i, a_in in in_nbrs.items()}
        qL, v0 = leader(max(k - D, 0) * DT)
        for i in (1, 4):
            box[i][0] = AgentMessage(0, k, qL, v0)
        return box
    q_hand, _ = _compose(scen, by_hand)
    assert np.abs(q_hand - res.traj["q"]).max() <= 1e-12
    ideal = simulate(_paper(), progress=False)
    assert np.abs(ideal.traj["qhat"] - res.traj["qhat"]).max() > 1e-6


@pytest.mark.parametrize("predict", [False, True], ids=["held", "predicted"])
def test_simulate_and_the_agents_over_network_agree_under_the_same_seed(predict):
    net = {"delay": 0.004, "jitter": 0.003, "period": 0.002, "loss": 0.2, "seed": 11,
           "leader_prediction": predict, "neighbour_prediction": predict,
           "edge": [{"from": 1, "to": 2, "delay": 0.009, "loss": 0.5},
                    {"from": 0, "to": 4, "delay": 0.006, "loss": 0.4}]}
    scen = _paper(network=net)
    res = simulate(scen, progress=False)
    assert res.ok, res.status
    network = Network(Controller(scen))
    assert network.edges[-2:] == [(0, 1), (0, 4)]     # after the graph's 8
    q_net, _ = _compose(scen, lambda k, msgs, hist: network.deliver(k, msgs))
    assert np.abs(q_net - res.traj["q"]).max() <= 1e-12
    c = res.metrics["network"]
    assert c["lost"] > 0 and c["stale"] > 0          # jitter > period: some reordering
    # the agents' network counted the same messages (its last step is steps − 1)
    other = simulate(scen, duration=DUR - DT, progress=False).metrics["network"]
    assert network.counts == other


def _messages(n, N, k):
    """Synthetic messages of step k: q̂_j = 100 j + k, v_j = −(100 j + k)."""
    return {j: AgentMessage(j, k, np.full(N, 100.0 * j + k), np.full(N, -(100.0 * j + k)))
            for j in range(1, n + 1)}


@pytest.fixture(scope="module")
def paper_system():
    return System(load_scenario("paper"))


def _run(net, steps):
    """inbox[k][i][j].qhat[0] for k < steps (the followers' messages; not the leader's)."""
    out = []
    for k in range(steps):
        box = net.deliver(k, _messages(net.n, net.N, k))
        out.append({i: {j: float(m.qhat[0]) for j, m in b.items() if j}
                    for i, b in box.items()})
    return out


def test_a_lost_edge_holds_the_initial_message_forever(paper_system):
    cfg = NetworkConfig(edge=(_edge(5, 2, loss=1.0),))
    net = Network(paper_system, cfg)
    boxes = _run(net, 300)
    for k, box in enumerate(boxes):
        assert box[2][5] == 500.0                     # 5 -> 2: the step-0 message
        assert box[2][1] == 100.0 + k                 # 1 -> 2: delivered at once
    assert net.counts["lost"] == 300


def test_the_period_holds_each_message_for_period_over_dt_steps(paper_system):
    p = 5
    net = Network(paper_system, NetworkConfig(period=p * DT))
    boxes = _run(net, 60)
    for k, box in enumerate(boxes):
        for i, b in box.items():
            for j, x in b.items():
                assert x == 100.0 * j + p * (k // p)
    assert net.counts["sent"] == (8 + 2) * 12


def test_the_pinned_followers_hold_the_leaders_signal(paper_system):
    # 0 -> 1 lost: follower 1 holds q_L(0), v_0(0) forever; 0 -> 4 delayed 5 steps: the
    # leader's signal of step k − 5; unpinned followers get no leader message
    D = 5
    cfg = NetworkConfig(edge=(_edge(0, 1, loss=1.0), _edge(0, 4, delay=D * DT)))
    net = Network(paper_system, cfg)
    assert net.edges[8:] == [(0, 1), (0, 4)]
    leader = _leader_by_hand(paper_system.scenario)
    for k in range(200):
        box = net.deliver(k, _messages(net.n, net.N, k))
        assert [i for i, b in box.items() if 0 in b] == [1, 4]
        m1, m4 = box[1][0], box[4][0]
        assert m1.sender == m4.sender == 0 and m1.step == m4.step == k
        for m, t in ((m1, 0.0), (m4, max(k - D, 0) * DT)):
            qL, v0 = leader(t)
            assert np.abs(m.qhat - qL).max() <= 1e-15 and np.abs(m.v - v0).max() <= 1e-15
        assert net.age(1, 0) == k and net.age(4, 0) == min(k, D)
    c = net.counts
    assert c["sent"] == 10 * 200 and c["lost"] == 200


def test_leader_prediction_restores_the_leader_after_any_delay_jitter_and_loss(paper_system):
    # the stamped sample rotated by the model over its age: the exact q_L(k dt), v_0(k dt)
    # (a sinusoid's prediction is exact), whatever the sample's age
    cfg = NetworkConfig(delay=0.006, jitter=0.004, loss=0.4, period=0.002, seed=7,
                        leader_prediction=True)
    net = Network(paper_system, cfg)
    held = Network(paper_system, NetworkConfig(delay=0.006, jitter=0.004, loss=0.4,
                                               period=0.002, seed=7))
    leader = _leader_by_hand(paper_system.scenario)
    ages = []
    for k in range(3000):
        msgs = _messages(net.n, net.N, k)
        box, hbox = net.deliver(k, msgs), held.deliver(k, msgs)
        qL, v0 = leader(k * DT)
        for i in (1, 4):
            age = net.age(i, 0)
            ages.append(age)
            assert np.abs(box[i][0].qhat - qL).max() <= 1e-14
            assert np.abs(box[i][0].v - v0).max() <= 1e-14
            assert held.age(i, 0) == age                 # the same draws, the same sample
            q_old, v_old = leader((k - age) * DT)         # held: the sample as it is
            assert np.abs(hbox[i][0].qhat - q_old).max() <= 1e-15
            assert np.abs(hbox[i][0].v - v_old).max() <= 1e-15
            for j, m in box[i].items():                   # the neighbours: held as they are
                if j:
                    assert np.array_equal(m.qhat, hbox[i][j].qhat)
    assert max(ages) >= 10                                # some samples were old


def test_neighbour_prediction_is_exact_for_a_ramp(paper_system):
    # q̂_j(k) = j + 3 j k dt, v_j = 3 j (its derivative): a first-order hold of any held
    # sample gives today's q̂_j; held as it is, the sample of its send step
    cfg = dict(delay=0.004, jitter=0.003, loss=0.3, period=0.002, seed=2)
    net = Network(paper_system, NetworkConfig(**cfg, neighbour_prediction=True))
    held = Network(paper_system, NetworkConfig(**cfg))
    N = net.N

    def ramp(k):
        return {j: AgentMessage(j, k, np.full(N, j + 3.0 * j * k * DT), np.full(N, 3.0 * j))
                for j in range(1, net.n + 1)}
    for k in range(2000):
        box, hbox = net.deliver(k, ramp(k)), held.deliver(k, ramp(k))
        for i, b in box.items():
            for j, m in b.items():
                if j == 0:
                    continue
                age = held.age(i, j)
                assert np.abs(m.qhat - (j + 3.0 * j * k * DT)).max() <= 1e-12
                assert np.array_equal(m.v, np.full(N, 3.0 * j))
                ramp_then = j + 3.0 * j * (k - age) * DT
                assert np.abs(hbox[i][j].qhat - ramp_then).max() <= 1e-12
    assert net.counts == held.counts and net.counts["lost"] > 0


def test_a_delay_and_jitter_deliver_each_message_within_its_window(paper_system):
    d, jit = 0.003, 0.004          # 3 ms + U(0, 4 ms): at the next step, 4..7 steps later
    net = Network(paper_system, NetworkConfig(delay=d, jitter=jit, seed=3))
    ages = []
    for k in range(2000):
        net.deliver(k, _messages(net.n, net.N, k))
        if k >= 10:
            ages.append(net.age(2, 1))
    ages = np.array(ages)
    assert ages.min() >= 4 and ages.max() <= 7          # never older than the worst delay
    assert set(np.unique(ages)) == {4, 5, 6, 7}


def test_bernoulli_losses_are_within_the_binomial_interval(paper_system):
    p, steps = 0.2, 4000
    net = Network(paper_system, NetworkConfig(loss=p, seed=5))
    _run(net, steps)
    c = net.counts
    n_msg = (8 + 2) * steps                           # the graph's 8, the leader's 2
    assert c["sent"] == n_msg
    sd = math.sqrt(n_msg * p * (1 - p))
    assert abs(c["lost"] - n_msg * p) <= 4.0 * sd     # ~1 in 16 000 to fail by chance
    # a different seed draws other losses, the same seed the same ones
    again = Network(paper_system, NetworkConfig(loss=p, seed=5))
    other = Network(paper_system, NetworkConfig(loss=p, seed=6))
    _run(again, steps)
    _run(other, steps)
    assert again.counts == c and other.counts != c


def test_gilbert_elliott_bursts_last_one_over_p_bg_on_average(paper_system):
    p_gb, p_bg, steps = 0.05, 0.25, 8000
    net = Network(paper_system, NetworkConfig(loss_model="gilbert_elliott", p_gb=p_gb,
                                              p_bg=p_bg, seed=9))
    lost = np.zeros((steps, len(net.edges)), dtype=bool)
    for k in range(steps):
        net.deliver(k, _messages(net.n, net.N, k))
        if k:
            lost[k] = [net.age(i, j) > 0 for (j, i) in net.edges]
    bursts = []
    for e in range(lost.shape[1]):
        run = 0
        for x in lost[1:, e]:
            if x:
                run += 1
            elif run:
                bursts.append(run)
                run = 0
    b = np.array(bursts)
    mean, sd = b.mean(), math.sqrt((1 - p_bg) / p_bg ** 2 / b.size)   # geometric
    assert abs(mean - 1.0 / p_bg) <= 4.0 * sd, (mean, b.size)
    rate = lost[1:].mean()                                             # stationary
    assert abs(rate - p_gb / (p_gb + p_bg)) <= 0.02


def test_encoder_quantisation_is_within_half_a_count():
    counts = 4096
    res = 2 * math.pi / counts
    rng = np.random.default_rng(0)
    q = rng.uniform(-10, 10, 5000)
    sen = Sensors(SensorsConfig(counts_per_rev=counts), DT, q.size)
    qm, dqm = sen.measure(0, q, np.ones_like(q))
    err = np.abs(qm - q)
    assert err.max() <= res / 2 * (1 + 1e-12)
    assert err.max() > 0.49 * res                     # it quantises
    assert np.abs(qm / res - np.round(qm / res)).max() < 1e-6
    assert np.array_equal(dqm, np.ones_like(q))       # the measured q̇ is left alone


def test_the_differentiated_velocity_of_a_sinusoid_is_the_filtered_derivative():
    A, f, fc = 0.7, 1.0, 5.0
    w, wc = 2 * math.pi * f, 2 * math.pi * fc
    sen = Sensors(SensorsConfig(velocity="differentiated", velocity_cutoff=fc), DT, 1)
    t = np.arange(6000) * DT
    y = np.array([sen.measure(k, [A * math.sin(w * tk)], [0.0])[1][0]
                  for k, tk in enumerate(t)])
    late = t >= 2.0                                       # the transient e^{-wc t} gone
    # exact: the discrete system (1 − a)(1 − z⁻¹) / (dt (1 − a z⁻¹)) at z = e^{iω dt}
    a = math.exp(-wc * DT)
    z = np.exp(1j * w * DT)
    H = (1 - a) * (1 - 1 / z) / (DT * (1 - a / z))
    exact = A * np.imag(H * np.exp(1j * w * t))
    assert np.abs(y - exact)[late].max() <= 1e-9
    # continuous: ωc / (s + ωc) of A ω cos(ω t), to O(ω dt)
    gain = wc / math.hypot(w, wc)
    cont = A * w * gain * np.cos(w * t - math.atan2(w, wc))
    assert np.abs(y - cont)[late].max() <= 0.01 * A * w


def test_noise_has_the_given_std_and_is_seeded():
    sen = Sensors(SensorsConfig(q_noise=0.01, dq_noise=0.2, seed=4), DT, 4000)
    q = np.zeros(4000)
    qm, dqm = sen.measure(3, q, q)
    assert abs(qm.std() - 0.01) < 0.001 and abs(dqm.std() - 0.2) < 0.02
    again = Sensors(SensorsConfig(q_noise=0.01, dq_noise=0.2, seed=4), DT, 4000)
    assert np.array_equal(again.measure(3, q, q)[0], qm)
    assert not np.array_equal(again.measure(4, q, q)[0], qm)


def test_perfect_sections_give_todays_numbers_bit_for_bit():
    ideal = simulate(_paper(), progress=False)
    both = simulate(_paper(network={"seed": 3, "jitter": 0.0}, sensors={"seed": 2}),
                    progress=False)
    for key in ("q", "dq", "qhat", "v", "tau_cmd", "theta"):
        assert np.array_equal(ideal.traj[key], both.traj[key]), key
    assert "network" not in ideal.metrics and "network" not in ideal.meta
    assert both.metrics["network"]["sent"] == 10 * 1001        # 8 graph + 2 leader edges
    # a prediction over a zero age is the held sample itself: still today's numbers
    pred = simulate(_paper(network={"leader_prediction": True, "neighbour_prediction": True,
                                    "period": DT, "delay": 0.0, "loss": 0.0}),
                    progress=False)
    for key in ("q", "dq", "qhat", "v", "tau_cmd", "theta"):
        assert np.array_equal(ideal.traj[key], pred.traj[key]), key


def test_the_controller_sees_the_encoder_and_the_metrics_the_true_state():
    counts = 256
    res = 2 * math.pi / counts
    r = simulate(_paper(sensors={"counts_per_rev": counts}), progress=False)
    assert r.ok, r.status
    seen = r.traj["E"] + r.traj["qhat"]                    # eq. 10: E = q_measured − q̂
    assert np.abs(seen / res - np.round(seen / res)).max() < 1e-6
    q = r.traj["q"]                                        # the log keeps the true q
    assert np.abs(q / res - np.round(q / res)).max() > 0.1
    assert np.abs(seen - q).max() <= res / 2 * (1 + 1e-9)


def _edge(src, dst, delay=None, loss=None):
    from mmctl.sim.network_config import EdgeOverride
    return EdgeOverride(src, dst, delay, loss)


@pytest.mark.parametrize("over, match", [
    ({"network": {"delay": -0.01}}, r"\[network\] delay = -0\.01: must be a number >= 0"),
    ({"network": {"loss": 1.5}}, r"\[network\] loss = 1\.5: must be a number >= 0 and <= 1"),
    ({"network": {"period": 0.0015}},
     r"\[network\] period = 0\.0015: must be a whole multiple of \[simulation\] dt = 0\.001"),
    ({"network": {"edge": [{"from": 3, "to": 4, "delay": 0.01}]}},
     r"\[network\] edge\[1\] = \{from = 3, to = 4\}: the graph has no edge 3 -> 4"),
    ({"network": {"edge": [{"from": 0, "to": 2, "delay": 0.01}]}},
     r"\[network\] edge\[1\] = \{from = 0, to = 2\}: follower 2 is not pinned, the leader "
     r"sends to 1, 4 \(\[graph\] pinned\)"),
    ({"network": {"edge": [{"from": -1, "to": 2}]}},
     r"\[network\] edge\[1\] = .*from = -1: must be a follower number \(an integer >= 1\) "
     r"or 0 \(the leader\)"),
    ({"network": {"edge": [{"from": 1, "to": 0}]}},
     r"\[network\] edge\[1\] = .*to = 0: must be a follower number \(an integer >= 1\)"),
    ({"network": {"leader_prediction": 1}},
     r"\[network\] leader_prediction = 1: must be true or false"),
    ({"network": {"edge": [{"from": 1, "to": 2, "loss": -1}]}},
     r"\[network\] edge\[1\] = .*loss = -1: must be a number >= 0 and <= 1"),
    ({"network": {"p_gb": 0.1}}, r"\[network\] p_gb = 0\.1: acts only with loss_model"),
    ({"network": {"loss_model": "burst"}}, r"\[network\] loss_model = \"burst\": must be one of"),
    ({"sensors": {"counts_per_rev": 0}},
     r"\[sensors\] counts_per_rev = 0: must be an integer >= 1"),
    ({"sensors": {"velocity": "differentiated"}}, r"\[sensors\] velocity = .*needs velocity_cutoff"),
    ({"sensors": {"q_noise": -1.0}}, r"\[sensors\] q_noise = -1\.0: must be a number >= 0"),
    ({"sensors": {"typo": 1}}, r"\[sensors\]: unknown key 'typo'"),
])
def test_bad_input_is_one_line_naming_the_key_and_the_value(over, match):
    with pytest.raises(ScenarioError, match=match) as exc:
        load_scenario("paper").with_overrides(over)
    assert "\n" not in str(exc.value)


_GE = {"loss_model": "gilbert_elliott", "p_gb": 0.1, "p_bg": 0.3}
#: (section, key) -> (reference, perturbed): every key must act on the trajectory
KEY_CASES = {
    ("network", "delay"): ({}, {"delay": 0.005}),
    ("network", "jitter"): ({"delay": 0.002}, {"delay": 0.002, "jitter": 0.004}),
    ("network", "period"): ({}, {"period": 0.005}),
    ("network", "loss"): ({}, {"loss": 0.3}),
    ("network", "loss_model"): ({}, _GE),
    ("network", "p_gb"): (_GE, {**_GE, "p_gb": 0.2}),
    ("network", "p_bg"): (_GE, {**_GE, "p_bg": 0.6}),
    ("network", "seed"): ({"loss": 0.3}, {"loss": 0.3, "seed": 1}),
    ("network", "edge"): ({}, {"edge": [{"from": 1, "to": 2, "delay": 0.02, "loss": 0.5}]}),
    ("network", "leader_prediction"): ({"delay": 0.005},
                                       {"delay": 0.005, "leader_prediction": True}),
    ("network", "neighbour_prediction"): ({"delay": 0.005},
                                          {"delay": 0.005, "neighbour_prediction": True}),
    ("sensors", "counts_per_rev"): ({}, {"counts_per_rev": 1024}),
    ("sensors", "q_noise"): ({}, {"q_noise": 1e-3}),
    ("sensors", "dq_noise"): ({}, {"dq_noise": 1e-2}),
    ("sensors", "velocity"): ({}, {"velocity": "differentiated", "velocity_cutoff": 50.0}),
    ("sensors", "velocity_cutoff"): ({"velocity": "differentiated", "velocity_cutoff": 50.0},
                                     {"velocity": "differentiated", "velocity_cutoff": 20.0}),
    ("sensors", "seed"): ({"q_noise": 1e-3}, {"q_noise": 1e-3, "seed": 1}),
}


def test_every_key_has_a_case():
    from mmctl.sim.network_config import NETWORK_KEYS, SENSORS_KEYS
    assert {k for s, k in KEY_CASES if s == "network"} == set(NETWORK_KEYS)
    assert {k for s, k in KEY_CASES if s == "sensors"} == set(SENSORS_KEYS)


@pytest.mark.parametrize("sec, key", list(KEY_CASES), ids=[f"{s}.{k}" for s, k in KEY_CASES])
def test_every_key_changes_the_trajectory(sec, key):
    ref, pert = KEY_CASES[(sec, key)]
    a = simulate(_paper(**{sec: ref}), duration=0.5, progress=False)
    b = simulate(_paper(**{sec: pert}), duration=0.5, progress=False)
    assert a.ok and b.ok, (a.status, b.status)
    assert not np.array_equal(a.traj["qhat" if sec == "network" else "q"],
                              b.traj["qhat" if sec == "network" else "q"])


def test_the_process_router_delivers_through_the_network(tmp_path):
    import importlib.util
    import json
    import subprocess
    import sys
    from pathlib import Path
    ex_path = Path(__file__).resolve().parents[1] / "examples" / "agents_processes.py"
    spec = importlib.util.spec_from_file_location("agents_processes", ex_path)
    ex = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ex)
    # --delay, --loss, --period on top of a --network table (jitter, seed, the leader
    # edge's own loss): the router applies the whole model, the leader's edge included
    net = {"delay": 0.003, "jitter": 0.002, "loss": 0.3, "period": 0.002, "seed": 2,
           "edge": [{"from": 0, "to": 1, "loss": 0.5}]}
    table = {"jitter": 0.002, "seed": 2, "delay": 0.1, "edge": net["edge"]}
    out = tmp_path / "run.npz"
    import os                                   # the processes import this checkout's mmctl
    root = str(ex_path.parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [root] + [x for x in os.environ.get("PYTHONPATH", "").split(os.pathsep) if x])}
    p = subprocess.run([sys.executable, str(ex_path), "--followers", "3", "--duration", "0.5",
                        "--network", json.dumps(table), "--delay", "0.003", "--loss", "0.3",
                        "--period", "0.002", "--out", str(out)],
                       capture_output=True, text=True, timeout=900, env=env)
    assert p.returncode == 0, p.stderr
    # a bad value: one line naming the key and the value, exit 2, no process started
    bad = subprocess.run([sys.executable, str(ex_path), "--period", "0.0015"],
                         capture_output=True, text=True, timeout=300, env=env)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1, bad.stderr
    assert "[network] period = 0.0015: must be a whole multiple" in bad.stderr
    scen = ex.formation("paper", 3, 0.5, net).with_overrides(
        {"simulation": {"log_dt": DT}})
    res = simulate(scen, progress=False)
    q_proc = np.load(out)["q"]
    assert q_proc.shape == res.traj["q"].shape
    assert np.abs(q_proc - res.traj["q"]).max() <= 1e-12
    ideal = simulate(ex.formation("paper", 3, 0.5).with_overrides(
        {"simulation": {"log_dt": DT}}), progress=False)
    assert np.abs(ideal.traj["qhat"] - res.traj["qhat"]).max() > 1e-6


def test_metrics_json_counts_the_messages(tmp_path):
    import json
    from mmctl.analysis.pipeline import save_result
    res = simulate(_paper(network={"loss": 0.5, "period": 0.002, "seed": 1}), duration=0.2,
                   progress=False)
    save_result(res, tmp_path / "run", figures=False, html=False)
    m = json.loads((tmp_path / "run" / "metrics.json").read_text())
    c = m["network"]
    assert c["sent"] == 10 * 101        # steps 0, 2, ..., 200 on 8 graph + 2 leader edges
    sd = math.sqrt(c["sent"] * 0.25)
    assert abs(c["lost"] - 0.5 * c["sent"]) <= 4 * sd and c["stale"] == 0
    meta = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert meta["network"]["loss"] == 0.5 and meta["network"]["period"] == 0.002


REALISTIC = {"network": {"delay": 0.01, "jitter": 0.002, "loss": 0.05, "period": 0.01},
             "sensors": {"counts_per_rev": 2 ** 17, "velocity": "differentiated",
                         "velocity_cutoff": 50.0}}


def test_any_arm_meets_its_target_over_the_issues_realistic_network_and_sensors():
    # 10 ms + 2 ms jitter, 5 % loss, 100 Hz messages, 2^17 counts/rev, q̇ differentiated
    # at 50 Hz: in the envelope and max |q − q_L| after Ta < 0.02 rad (measured 0.0070
    # with the leader's signal held too, 0.0053 with leader_prediction; ideal 0.00014:
    # the held neighbours' states delay the followers' references)
    r = simulate(load_scenario("any-arm").with_overrides(REALISTIC), progress=False)
    assert r.ok, r.status
    m = r.metrics
    assert m["envelope_violations"] == 0
    assert m["max_abs_tracking_error_after_Ta"]["overall"] < 0.02
    c = m["network"]
    assert c["sent"] == (3 + 1) * 1501 and 0 < c["lost"] < 0.1 * c["sent"]   # + 0 -> 1
