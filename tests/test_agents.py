"""One controller per arm (issue 19, item 3): ``Controller.agents()``.

The oracle is the formation ``Controller``: with perfect communication the agents,
each on its own one-arm model and observer row, must compose to it; and the process
example (one OS process per agent, the plant in another, messages over localhost
sockets) must equal the in-process composition."""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mmctl import Controller, load_scenario
from mmctl.errors import ParameterError
from mmctl.sim.plants_factory import make_plant

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "agents_processes.py"


def _compose(agents, plant, q, dq, steps, dt):
    inbox = {a.id: a.initial_message() for a in agents}
    qs = [q.copy()]
    taus = []
    for k in range(steps):
        t = k * dt
        tau = np.zeros_like(q)
        out = {}
        for i, a in enumerate(agents):
            tau[i], out[a.id] = a.update(t, q[i], dq[i], {j: inbox[j] for j in a.in_neighbours})
        inbox = out
        q, dq = plant.step(tau)
        qs.append(q)
        taus.append(tau)
    return np.array(qs), np.array(taus)


@pytest.mark.parametrize("name", ["paper", "any-arm"])
def test_agents_compose_to_the_formation_controller(name):
    scen = load_scenario(name)
    if name == "any-arm":
        scen = scen.with_overrides({"formation": {"arms": ["ur5"] * 4},
                                    "disturbance": {"amplitude": 0.01, "onset": 0.5}})
    ctrl = Controller(scen)
    agents = ctrl.agents()
    assert [a.id for a in agents] == list(range(1, ctrl.n + 1))
    # the message graph is the communication graph: j -> i iff a_ij = 1
    adj = np.asarray(ctrl.system.graph.adjacency)
    for a in agents:
        assert a.in_neighbours == [j + 1 for j in np.nonzero(adj[a.id - 1])[0]]
    q, dq = ctrl.initial_state()
    dt = ctrl.dt
    steps = int(round(2.0 / dt))
    pa = make_plant(scen, "pinocchio", system=ctrl.system)
    pa.reset(q, dq)
    qa, ta = _compose(agents, pa, q, dq, steps, dt)
    pf = make_plant(scen, "pinocchio", system=ctrl.system)
    pf.reset(q, dq)
    qf, tf = [q.copy()], []
    qq, dd = q, dq
    for k in range(steps):
        tau = ctrl.update(k * dt, qq, dd)
        qq, dd = pf.step(tau)
        qf.append(qq)
        tf.append(tau)
    assert np.abs(qa - np.array(qf)).max() <= 1e-12
    assert np.abs(ta - np.array(tf)).max() <= 1e-12 * max(1.0, np.abs(ta).max())


def test_agent_inbox_errors_name_the_agent_the_neighbour_and_the_step():
    ctrl = Controller(load_scenario("paper"))
    agents = ctrl.agents()
    a2 = agents[1]                                   # paper: follower 2 hears 1 and 5
    assert a2.in_neighbours == [1, 5]
    q, dq = ctrl.initial_state()
    msgs = {a.id: a.initial_message() for a in agents}
    with pytest.raises(ParameterError, match=r"agent 2: the inbox misses in-neighbour 5 at step 0"):
        a2.update(0.0, q[1], dq[1], {1: msgs[1]})
    stale = msgs[5]._replace(step=-1)
    with pytest.raises(ParameterError,
                       match=r"agent 2: the message from in-neighbour 5 is for step -1, this "
                             r"update is step 0 \(stale\)"):
        a2.update(0.0, q[1], dq[1], {1: msgs[1], 5: stale})
    _, out = a2.update(0.0, q[1], dq[1], {1: msgs[1], 5: msgs[5]})
    assert out.sender == 2 and out.step == 1


def test_the_coupled_observer_cannot_be_split():
    scen = load_scenario("paper").with_overrides({"observer": {"h_law": "coupled"}})
    with pytest.raises(ParameterError, match="h_law = 'coupled'.*cannot run as one controller"):
        Controller(scen).agents()


def test_one_process_per_agent_equals_the_in_process_composition(tmp_path):
    spec = importlib.util.spec_from_file_location("agents_processes", EXAMPLE)
    ex = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ex)
    out = tmp_path / "run.npz"
    p = subprocess.run([sys.executable, str(EXAMPLE), "--followers", "3", "--duration", "2",
                        "--out", str(out)], capture_output=True, text=True,
                       env=_env_with_this_checkout(), timeout=600)
    assert p.returncode == 0, p.stderr
    q_proc = np.load(out)["q"]
    scen = ex.formation("paper", 3, 2.0)
    ctrl = Controller(scen)
    plant = make_plant(scen, "pinocchio", system=ctrl.system)
    q, dq = ctrl.initial_state()
    plant.reset(q, dq)
    q_in, _ = _compose(ctrl.agents(), plant, q, dq, int(round(2.0 / ctrl.dt)), ctrl.dt)
    assert q_proc.shape == q_in.shape == (2001, 3, 2)
    assert np.abs(q_proc - q_in).max() <= 1e-12


def _env_with_this_checkout() -> dict:
    """The example's processes import this checkout's mmctl (not another install's)."""
    root = str(Path(__file__).resolve().parents[1])
    return {**os.environ, "PYTHONPATH": os.pathsep.join(
        [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])}
