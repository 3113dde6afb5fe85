"""One controller per robot, each in its own OS process, and the plant in another.

    python examples/agents_processes.py --followers 3 --duration 2 --out run.npz

Every agent (``mmctl.Controller(...).agents()[i]``) runs in its own process and talks
to the plant process over a localhost TCP socket (``multiprocessing.connection``,
authenticated with a random key). The plant process is also the message router: in
lockstep, per period k it sends each agent its measurement (q_i, q̇_i) and the
messages of its in-neighbours for step k; each agent answers with its torque and its
own message of step k + 1; when every torque is in, the plant steps (``PinocchioPlant``:
the scenario's faults and disturbance) and routes the messages. With every message
delivered (perfect communication) the run equals the in-process composition of the
agents (``tests/test_agents.py``: ≤ 1e-12 rad).

Over an imperfect network (issue 20)::

    python examples/agents_processes.py --delay 0.01 --loss 0.05 --period 0.01

(s, rate, s; ``--jitter``, ``--seed``, ``--leader-prediction`` too, or any ``[network]``
table as JSON: ``--network '{"delay": 0.01, "loss_model": "gilbert_elliott", ...}'``,
the flags overriding its keys) the router applies the scenario's ``[network]`` model on
the sockets: it delivers through :class:`mmctl.sim.network.Network`, so each agent gets
the messages it holds at step k, the pinned ones also the leader's q_L, v_0 (inbox id
0), and the run equals ``simulate`` of the same scenario (``tests/test_network.py``).

The formation is the scenario's first ``--followers`` arms on a chain graph (follower 1
pinned), so that any count of processes is a valid formation.
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import secrets
import sys
import time
from multiprocessing.connection import Client, Listener

import numpy as np


def formation(scenario: str, followers: int, duration: float, network: dict | None = None):
    """The scenario, cut to its first ``followers`` arms on a chain graph (``network``:
    its [network] table)."""
    from mmctl import load_scenario
    base = load_scenario(scenario)
    arms = list(base.formation.arms)
    if not 1 <= followers <= len(arms):
        raise SystemExit(f"agents_processes: --followers {followers}: the scenario has "
                         f"{len(arms)} arms")
    over = {"formation": {"arms": arms[:followers]},
            "graph": {"edges": [[i, i + 1] for i in range(1, followers)], "pinned": [1]},
            "simulation": {"duration": duration}}
    if network is not None:
        over["network"] = dict(network)
    if base.formation.base_poses is not None:
        over["formation"]["base_poses"] = [list(p) for p in base.formation.base_poses[:followers]]
    over["faults"] = [_fault_dict(f) for f in base.faults
                      if f.arms is None or max(f.arms) < followers]
    return base.with_overrides(over)


def _fault_dict(f) -> dict:
    """A fault of the scenario as its [[faults]] table (arms and joints 1-based)."""
    import dataclasses
    d = dataclasses.asdict(f)
    for key in ("arms", "joints"):
        d[key] = "all" if d[key] is None else [int(x) + 1 for x in d[key]]
    return d


def agent_main(address, authkey, args, i: int) -> None:
    """Agent i (0-based): connect, announce, then answer every step until told to stop."""
    from mmctl import Controller
    scen = formation(args["scenario"], args["followers"], args["duration"], args["network"])
    agent = Controller(scen).agents()[i]
    with Client(address, authkey=authkey) as conn:
        conn.send(("hello", agent.id, agent.initial_message()))
        while True:
            msg = conn.recv()
            if msg[0] == "stop":
                return
            _, k, t, q_i, dq_i, inbox = msg
            tau, out = agent.update(t, q_i, dq_i, inbox)
            conn.send(("tau", agent.id, k, tau, out))


def plant_main(address_q, authkey, args, result_q) -> None:
    """The plant and the router: listens, steps the plant in lockstep with the agents."""
    from mmctl import Controller
    from mmctl.sim.network import Network
    from mmctl.sim.plants_factory import make_plant
    scen = formation(args["scenario"], args["followers"], args["duration"], args["network"])
    ctrl = Controller(scen)
    net = Network(ctrl) if scen.network is not None else None
    plant = make_plant(scen, "pinocchio", system=ctrl.system)
    q, dq = ctrl.initial_state()
    plant.reset(q, dq)
    n = ctrl.n
    graph_in = [a.in_neighbours for a in ctrl.agents()]
    with Listener(("127.0.0.1", 0), authkey=authkey) as listener:
        address_q.put(listener.address)
        conns, inbox = {}, {}
        for _ in range(n):
            c = listener.accept()
            kind, aid, first = c.recv()
            conns[aid], inbox[aid] = c, first
        steps = int(round(args["duration"] / ctrl.dt))
        qs = [q.copy()]
        t0 = time.perf_counter()
        for k in range(steps):
            t = k * ctrl.dt
            held = net.deliver(k, inbox) if net is not None else None
            for aid, c in conns.items():
                box = held[aid] if held is not None else {j: inbox[j] for j in graph_in[aid - 1]}
                c.send(("step", k, t, q[aid - 1], dq[aid - 1], box))
            tau = np.zeros_like(q)
            nxt = {}
            for aid, c in conns.items():
                _, sender, kk, tau_i, out = c.recv()
                assert sender == aid and kk == k, (sender, aid, kk, k)
                tau[aid - 1] = tau_i
                nxt[aid] = out
            inbox = nxt
            q, dq = plant.step(tau)
            qs.append(q.copy())
        wall = time.perf_counter() - t0
        for c in conns.values():
            c.send(("stop",))
            c.close()
    result_q.put({"q": np.array(qs), "wall_s": wall, "steps": steps})


def run(scenario="paper", followers=3, duration=2.0, timeout=600.0, network=None) -> dict:
    """Start the plant and one process per agent; return {"q": (steps + 1, n, N), ...}."""
    ctx = mp.get_context("spawn")
    authkey = secrets.token_bytes(16)
    args = {"scenario": scenario, "followers": followers, "duration": duration,
            "network": network}
    address_q, result_q = ctx.Queue(), ctx.Queue()
    plant = ctx.Process(target=plant_main, args=(address_q, authkey, args, result_q))
    plant.start()
    procs = [plant]
    try:
        address = _wait(address_q, procs, timeout)
        for i in range(followers):
            p = ctx.Process(target=agent_main, args=(address, authkey, args, i))
            p.start()
            procs.append(p)
        out = _wait(result_q, procs, timeout)
    finally:
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.terminate()
    return out


def _wait(q, procs, timeout: float):
    """The next item of ``q``; stops at once (one line) if a process died first, or
    after ``timeout`` seconds."""
    import queue
    t_end = time.monotonic() + timeout
    while True:
        try:
            return q.get(timeout=0.5)
        except queue.Empty:
            dead = [p for p in procs if p.exitcode not in (None, 0)]
            if dead:
                raise SystemExit(f"agents_processes: {dead[0].name} died (exit code "
                                 f"{dead[0].exitcode}); see its traceback above")
            if time.monotonic() > t_end:
                raise SystemExit(f"agents_processes: no answer in {timeout:g} s")


def network_table(a) -> dict | None:
    """The [network] table of the command line: --network's JSON, then the flags."""
    import json
    net = {}
    if a.network:
        try:
            net = json.loads(a.network)
        except json.JSONDecodeError as exc:
            _refuse(f"--network {a.network!r}: not JSON ({exc})")
        if not isinstance(net, dict):
            _refuse(f"--network {a.network!r}: must be a JSON object (a [network] table)")
    for key in ("delay", "jitter", "loss", "period", "seed"):
        if getattr(a, key) is not None:
            net[key] = getattr(a, key)
    if a.leader_prediction:
        net["leader_prediction"] = True
    if not net and not a.network:
        return None
    from mmctl.errors import MmctlError
    try:                        # bad values: one line, before any process starts
        formation(a.scenario, a.followers, a.duration, net)
    except MmctlError as exc:   # the loader's one line (file, [network] key, value)
        _refuse(str(exc))
    return net


def _refuse(line: str) -> None:
    """Bad input: one line on stderr, exit status 2 (as the mmctl CLI)."""
    print(f"agents_processes: {line}", file=sys.stderr)
    raise SystemExit(2)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--followers", type=int, default=3)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--out", help="save q (steps + 1, n, N) to this .npz")
    ap.add_argument("--network", help="a [network] table as JSON, e.g. '{\"delay\": 0.01}'")
    ap.add_argument("--delay", type=float, help="[network] delay: s, every edge's")
    ap.add_argument("--jitter", type=float, help="[network] jitter: s, + U(0, jitter)")
    ap.add_argument("--loss", type=float, help="[network] loss: the Bernoulli loss rate")
    ap.add_argument("--period", type=float, help="[network] period: s, a message every "
                                                 "period (a multiple of dt)")
    ap.add_argument("--seed", type=int, help="[network] seed: the draws")
    ap.add_argument("--leader-prediction", action="store_true",
                    help="[network] leader_prediction = true")
    a = ap.parse_args(argv)
    out = run(a.scenario, a.followers, a.duration, network=network_table(a))
    if a.out:
        np.savez(a.out, q=out["q"])
    print(f"{a.followers} agent processes + 1 plant process: {out['steps']} steps in "
          f"{out['wall_s']:.2f} s ({1e6 * out['wall_s'] / max(out['steps'], 1):.0f} µs a step)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
