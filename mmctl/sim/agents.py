"""One controller per robot: the formation's control law split over its followers.

``Controller.agents()`` returns one :class:`AgentController` per follower. Agent i
runs the paper's law for its own arm only: its own QPPC, sliding surface, learner,
compensation, feed-forward and effort limits on its own nominal model, and its row of
the dynamic distributed observer (eqs. 6-7), whose neighbour terms Σ_j 𝓗_ij x_j come
from its in-neighbours' messages instead of a shared state::

    agents = ctrl.agents()
    inbox = {a.id: a.initial_message() for a in agents}           # step k0
    for k ...:
        out = {}
        for a in agents:
            tau_i, out[a.id] = a.update(t, q[i], dq[i], {j: inbox[j] for j in a.in_neighbours})
        inbox = out                                                # they hold step k + 1

A message (:class:`AgentMessage`) carries the sender's id, the step it is valid for and
its observer states q̂_i, v_i; agent i's update at step k needs the messages of step k
from every in-neighbour, and returns its own message of step k + 1 (its states after
the period). With every message delivered in time (perfect communication) the agents
compose to the formation :class:`~mmctl.sim.io_controller.Controller`: the neighbour
sums run in the formation's column order (:func:`mmctl.multiagent.kernels.observer_agent_calc`),
so the numbers agree to rounding of the per-arm Pinocchio models
(``tests/test_agents.py``: ≤ 1e-12).

With ``[sensors]`` each agent measures its own arm (:meth:`AgentController.sensors`:
the formation's seeded draws of that arm's joints) and sees only those measurements.

The leader's trajectory is known to every agent (its q_L, v_0, h_0, ḣ_0 in closed form,
Table 3); the resolved ḣ law (``[observer] h_law = "closed"``, eq. 8) needs nothing
else of the others. Over an imperfect network (issue 20, ``[network]``) a pinned
agent's q_L, v_0 (its b_i q_L, b_i v_0 terms of eqs. 6-7) come as a message too: the
inbox's entry ``0`` (:class:`mmctl.sim.network.Network` sends the leader's); without it
the agent uses the closed form. h_0, ḣ_0 of the resolved eq. 8 stay the closed form
(``docs/networks.md``). The coupled form solves one linear system over the whole graph
and cannot be split: ``agents()`` refuses it.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._kdata import KernelData, ipack, pack
from ..errors import ParameterError
from ..multiagent.kernels import OBS_AGENT, OBS_AGENT_HELD
from .layout import C_OBSERVER, X_OBS
from .system import System, _pose_list

__all__ = ["AgentController", "AgentMessage", "AgentObserver", "agent_controllers"]


class AgentMessage(NamedTuple):
    """What agent ``sender`` (1-based id) sends its out-neighbours: its observer states
    q̂_i, v_i (N,) valid at ``step``. Sender 0 is the leader: ``qhat``, ``v`` are its
    q_L, v_0."""
    sender: int
    step: int
    qhat: np.ndarray
    v: np.ndarray


class AgentObserver:
    """Row i (0-based) of a :class:`~mmctl.multiagent.observer.DistributedObserver` as
    one agent's observer: kernel data in the ``OBS_AGENT`` layout (the row's entries of
    𝓗 in the formation's column order, −1 for itself, message slots for the others)."""

    def __init__(self, observer, i: int):
        if observer.params.h_law != "closed":
            raise ParameterError(f"Controller.agents(): [observer] h_law = "
                                 f"{observer.params.h_law!r} solves one linear system over "
                                 f"the whole graph and cannot run as one controller per arm; "
                                 f"use h_law = \"closed\"")
        H = np.asarray(observer.graph.info_matrix, dtype=float)
        self.params = observer.params
        self.graph = observer.graph
        self.i = i
        cols = np.nonzero(H[i])[0]                   # increasing: the formation's order
        #: in-neighbours (0-based), in message-slot order
        self.in_neighbours = [int(j) for j in cols if j != i]
        slot = {j: c for c, j in enumerate(self.in_neighbours)}
        self._cols = cols
        self._local = np.array([-1 if j == i else slot[int(j)] for j in cols], dtype=np.int64)
        self._vals = H[i, cols]
        self._b = float(np.asarray(observer.graph.pinned, dtype=float)[i])
        #: whether the follower is pinned (b_i > 0): it may hold a leader message
        self.pinned = self._b != 0.0
        #: message slots: the in-neighbours', then the leader's if pinned (the last)
        self.n_messages = len(self.in_neighbours) + int(self.pinned)

    def kernel_data(self, n=None, N=None, dt=None) -> KernelData:
        p = self.params
        nnz = int(self._cols.size)
        return KernelData(prm=pack(p.g1, p.g2, p.g3, p.g4, self._b, self._vals),
                          iprm=ipack(1, 0, nnz, [0, nnz], self._local, [0], OBS_AGENT))


class AgentController:
    """Follower ``id`` (1-based) of a formation controller, as its own controller (module
    docstring). ``update(t, q_i, dq_i, inbox) -> (tau_i, message)``; ``q_i``, ``dq_i``
    and ``tau_i`` are (N,); ``inbox`` maps each in-neighbour's id to its message of this
    step (and, optionally for a pinned agent, ``0`` to the leader's q_L, v_0 it holds).
    ``in_neighbours``: the ids it listens to; ``pinned``: whether it hears the leader;
    ``controller``: its one-arm :class:`~mmctl.sim.io_controller.Controller`."""

    def __init__(self, formation_ctrl, i: int):
        Controller = type(formation_ctrl)           # the formation's class, for one arm
        full = formation_ctrl.system
        s = full.scenario
        self.id = i + 1
        self.N = full.N
        obs = AgentObserver(full.observer, i)
        #: the in-neighbours' ids (1-based), in message-slot order
        self.in_neighbours = [j + 1 for j in obs.in_neighbours]
        #: whether it is pinned (b_i > 0): the leader's message (inbox id 0) counts
        self.pinned = obs.pinned
        #: the followers this agent's messages go to (1-based)
        adj = np.asarray(full.graph.adjacency)
        self.out_neighbours = [int(j) + 1 for j in np.nonzero(adj[:, i])[0] if j != i]
        over = {
            "formation": {"arms": [s.formation.arms[i]],
                          "base_poses": [_pose_list(full.dynamics.base_poses[i])]},
            "graph": {"edges": [], "pinned": [1]},
            "faults": [], "disturbance": {"amplitude": 0.0, "bias": 0.0},
            "simulation": {"log_arms": "all"}}
        if s.network is not None:               # the messages: mmctl.sim.network.Network
            over["network"] = {"edge": []}
        own = s.with_overrides(over)
        sysm = System(own)
        sysm.observer = obs
        self.system = sysm
        self.controller = Controller(own, allow_skips=formation_ctrl.allow_skips, system=sysm)
        st = full.initial_state()                    # the formation's own row i
        self._initial = {k: np.asarray(st[k], dtype=float)[i] for k in ("q", "dq")}
        self.reset(self._initial["q"], self._initial["dq"])

    @property
    def dt(self) -> float:
        return self.controller.dt

    def reset(self, q0, dq0, t: float = 0.0) -> None:
        self.controller.reset(np.asarray(q0, dtype=float).reshape(1, self.N),
                              np.asarray(dq0, dtype=float).reshape(1, self.N), t=t)

    def sensors(self):
        """This arm's own :class:`~mmctl.sim.network.Sensors` of the scenario's
        ``[sensors]`` (None without the section): ``qm, dqm = sensors.measure(k, q_i,
        dq_i)``, then ``update(t, qm, dqm, inbox)``; its draws are keyed by the arm's flat
        joint indices, so it measures what the formation's sensors measure of arm i."""
        return self.controller.sensors(offset=(self.id - 1) * self.N)

    def initial_message(self) -> AgentMessage:
        """The message of the first step after ``reset`` (its initial observer states)."""
        return self._message(self.controller._k + 1)

    def _message(self, step: int) -> AgentMessage:
        X = self.controller._plan.X
        return AgentMessage(self.id, int(step), X[X_OBS].copy(), X[X_OBS + 1].copy())

    def update(self, t: float, q_i, dq_i, inbox: dict) -> tuple[np.ndarray, AgentMessage]:
        ctrl = self.controller
        k = ctrl._k + 1
        nbr = ctrl._plan.NBR
        if not isinstance(inbox, dict):
            raise ParameterError(f"agent {self.id}: the inbox must map in-neighbour ids to "
                                 f"messages, got {type(inbox).__name__}")
        for c, j in enumerate(self.in_neighbours):
            msg = inbox.get(j)
            if msg is None:
                raise ParameterError(f"agent {self.id}: the inbox misses in-neighbour {j} at "
                                     f"step {k} (it holds {sorted(inbox)})")
            self._check_step(msg, k, f"the message from in-neighbour {j}")
            nbr[2 * c] = msg.qhat
            nbr[2 * c + 1] = msg.v
        lead = inbox.get(0)
        if lead is not None:                        # the leader's q_L, v_0 as a message
            if not self.pinned:
                raise ParameterError(f"agent {self.id}: the inbox has a leader message (id "
                                     f"0), but follower {self.id} is not pinned")
            self._check_step(lead, k, "the leader's message (id 0)")
            nbr[-2] = lead.qhat
            nbr[-1] = lead.v
        ctrl._plan.int_segment(C_OBSERVER)[-1] = OBS_AGENT if lead is None else OBS_AGENT_HELD
        tau = ctrl.update(t, np.asarray(q_i, dtype=float).reshape(1, self.N),
                          np.asarray(dq_i, dtype=float).reshape(1, self.N))
        return tau[0], self._message(ctrl._k + 1)

    def _check_step(self, msg, k: int, what: str) -> None:
        if msg.step != k:
            raise ParameterError(f"agent {self.id}: {what} is for step {msg.step}, this "
                                 f"update is step {k} ({'stale' if msg.step < k else 'early'})")

    def __repr__(self) -> str:
        return (f"AgentController(id={self.id}, in_neighbours={self.in_neighbours}, "
                f"k={self.controller._k})")


def agent_controllers(formation_ctrl) -> list[AgentController]:
    """One :class:`AgentController` per follower of ``formation_ctrl``."""
    return [AgentController(formation_ctrl, i) for i in range(formation_ctrl.n)]
