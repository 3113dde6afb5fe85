"""The ``[network]`` and ``[sensors]`` models as arrays, for the engine and for agents.

* :func:`attach` gives an engine :class:`~mmctl.sim.plan.Plan` its network and sensor
  arrays (the kernels: :mod:`mmctl.sim.network_kernels`) and switches its observer to
  the ``OBS_NETWORK`` law, whose neighbour terms are the messages the receivers hold.
  Without the sections the plan keeps :func:`inactive_arrays` and the fused step runs
  exactly as before.
* :class:`Network` runs the same kernel between :class:`~mmctl.sim.agents.AgentController`
  s: ``deliver(k, messages)`` takes every agent's message of step k and returns each
  agent's inbox, the messages it holds at step k. Same seed, same draws: the composed
  agents give ``simulate``'s numbers (``tests/test_network.py``).
* :class:`Sensors` applies the sensor kernel to a (q, q̇) sequence (tests, studies).

Edges are the off-diagonal entries of the observer's information matrix 𝓗 in its CSR
order (row i the receiver, columns j the senders, increasing): edge e is the e-th of
them; then one leader edge 0 -> i per pinned follower i (b_i > 0), in follower order,
carrying the leader's q_L, v_0 (eqs. 6-7's b_i q_L, b_i v_0). Edge e's random draws are
keyed by e, so the leader edges, numbered after the graph's, change no graph edge's
draws.
"""
from __future__ import annotations

import math

import numpy as np

from ..multiagent.kernels import IOB_NNZ, IOB_PTR, OB_B, OBS_NETWORK, leader_calc
from . import layout as L
from . import network_kernels as nk
from .network_config import period_steps

__all__ = ["attach", "inactive_arrays", "network_arrays", "sensor_arrays", "sensors_exact",
           "Network", "Sensors", "network_counts"]


def inactive_arrays(m: int, N: int) -> dict:
    """The arrays of a plan without [network] / [sensors] (the step skips both)."""
    return {"NETF": np.zeros(nk.NF_HEAD), "NETI": np.zeros(nk.NI_HEAD, dtype=np.int64),
            "NRING": np.zeros((0, 1, 2 * N)), "SENF": np.zeros(nk.SF_SIZE),
            "SENI": np.zeros(nk.SI_SIZE, dtype=np.int64), "SENX": np.zeros((nk.SX_ROWS, m))}


def _csr(observer_iprm: np.ndarray):
    n = int(observer_iprm[0])
    nnz = int(observer_iprm[IOB_NNZ])
    ptr = observer_iprm[IOB_PTR:IOB_PTR + n + 1]
    col = observer_iprm[IOB_PTR + n + 1:IOB_PTR + n + 1 + nnz]
    row = np.repeat(np.arange(n), np.diff(ptr))
    return n, nnz, row, col


def network_arrays(cfg, observer_kd, leader_prm: np.ndarray, dt: float, N: int) -> dict:
    """NETF, NETI, NRING of a [network] config over the observer's CSR structure (its
    kernel data, layout ``mmctl.multiagent.kernels``) and the leader's segment
    (``[A (N), ω (N), c (N)]``): the graph's edges, then the pinned followers' leader
    edges (module docstring)."""
    n, nnz, row, col = _csr(observer_kd.iprm)
    b = np.asarray(observer_kd.prm[OB_B:OB_B + n], dtype=float)
    off = np.nonzero(row != col)[0]
    EG = off.size
    pinned = np.nonzero(b != 0.0)[0]
    diag = np.array([int(np.nonzero((row == i) & (col == i))[0][0]) for i in pinned],
                    dtype=np.int64)
    E = EG + pinned.size
    sender = np.concatenate([col[off], np.full(pinned.size, -1)]).astype(np.int64)
    receiver = np.concatenate([row[off], pinned]).astype(np.int64)
    entry = np.concatenate([off, diag]).astype(np.int64)    # the CSR entry it feeds
    over = {(e.src, e.dst): e for e in cfg.edge}
    delay = np.full(E, float(cfg.delay))
    loss = np.full(E, float(cfg.loss))
    for e in range(E):
        o = over.get((int(sender[e]) + 1, int(receiver[e]) + 1))
        if o is not None:
            if o.delay is not None:
                delay[e] = o.delay
            if o.loss is not None:
                loss[e] = o.loss
    jitter = np.full(E, float(cfg.jitter))
    dmax = int(math.ceil((delay + jitter).max() / dt - 1e-9)) if E else 0
    R = max(dmax, 0) + 1
    lead = np.asarray(leader_prm, dtype=float)
    NF = np.concatenate([[dt, cfg.p_gb, cfg.p_bg], delay, jitter, loss,
                         lead[N:2 * N], lead[2 * N:3 * N]]).astype(np.float64)
    head = np.zeros(nk.NI_HEAD, dtype=np.int64)
    head[nk.NI_ACTIVE] = 1
    head[nk.NI_E] = E
    head[nk.NI_PERIOD] = period_steps(cfg.period, dt)
    head[nk.NI_R] = R
    head[nk.NI_MODEL] = nk.LOSS_GE if cfg.loss_model == "gilbert_elliott" else nk.LOSS_BERNOULLI
    head[nk.NI_SEED] = int(cfg.seed)
    head[nk.NI_N] = n
    head[nk.NI_EG] = EG
    predict = np.concatenate([np.full(EG, bool(cfg.neighbour_prediction)),
                              np.full(pinned.size, bool(cfg.leader_prediction))])
    blocks = [np.zeros(E, dtype=np.int64) for _ in range(nk.N_NB)]
    blocks[nk.NB_SENDER] = sender
    # a predicted edge's message arrives in a row pair of its own (nnz + e), the
    # prediction writes the CSR entry's; otherwise it arrives in the CSR entry's
    blocks[nk.NB_POS] = np.where(predict, nnz + np.arange(E), entry).astype(np.int64)
    blocks[nk.NB_USE] = np.where(predict, entry, -1).astype(np.int64)
    blocks[nk.NB_HELD][:] = -1
    rings = [np.zeros(E * R, dtype=np.int64), np.full(E * R, -1, dtype=np.int64)]
    NI = np.concatenate([head, *blocks, *rings]).astype(np.int64)
    return {"NETF": NF, "NETI": NI, "NRING": np.zeros((E, R, 2 * N)),
            "edges": [(int(s) + 1, int(r) + 1) for s, r in zip(sender, receiver)],
            "entry": entry, "nnz": nnz}


def sensor_arrays(cfg, dt: float, m: int, offset: int = 0) -> dict:
    """SENF, SENI, SENX of a [sensors] config for m coordinates whose draws are keyed by
    the flat indices offset, ..., offset + m − 1 (the formation's: 0; arm i's: i N)."""
    F = np.zeros(nk.SF_SIZE)
    F[nk.SF_RES] = 0.0 if cfg.counts_per_rev is None else 2.0 * math.pi / cfg.counts_per_rev
    F[nk.SF_QN] = cfg.q_noise
    F[nk.SF_DQN] = cfg.dq_noise
    law = {"measured": nk.VEL_MEASURED, "differentiated": nk.VEL_DIFFERENTIATED,
           "observer": nk.VEL_OBSERVER}[cfg.velocity]
    if law == nk.VEL_DIFFERENTIATED:
        F[nk.SF_A] = math.exp(-2.0 * math.pi * cfg.velocity_cutoff * dt)
    elif law == nk.VEL_OBSERVER:          # e^(A dt), A = [[-2w, 1], [-w^2, 0]]: (A + w I)^2 = 0
        w = 2.0 * math.pi * cfg.velocity_cutoff
        ex = math.exp(-w * dt)
        F[nk.SF_P11], F[nk.SF_P12] = ex * (1.0 - w * dt), ex * dt
        F[nk.SF_P21], F[nk.SF_P22] = -ex * w * w * dt, ex * (1.0 + w * dt)
    I = np.zeros(nk.SI_SIZE, dtype=np.int64)
    I[nk.SI_ACTIVE] = 1
    I[nk.SI_DIFF] = law
    I[nk.SI_SEED] = int(cfg.seed)
    I[nk.SI_OFFSET] = int(offset)
    return {"SENF": F, "SENI": I, "SENX": np.zeros((nk.SX_ROWS, m))}


def sensors_exact(cfg) -> bool:
    """Whether a [sensors] config measures the true q, q̇ exactly (no quantiser, no
    noise, q̇ measured): the engine then runs the ideal loop (bit for bit)."""
    return (cfg.counts_per_rev is None and cfg.q_noise == 0.0 and cfg.dq_noise == 0.0
            and cfg.velocity == "measured")


def _held0(qhat0: np.ndarray, v0: np.ndarray, lead0: np.ndarray, NI: np.ndarray,
           nnz: int) -> np.ndarray:
    """The held messages at the start: every receiver holds its senders' initial q̂, v,
    and a pinned follower the leader's q_L, v_0 at step 0 (``lead0`` rows 0, 1)."""
    N = qhat0.shape[1]
    E = int(NI[nk.NI_E])
    held = np.zeros((2 * (nnz + E), N))
    o = nk.NI_HEAD

    def blk(c):
        return NI[o + c * E:o + (c + 1) * E]
    sender, pos, use = blk(nk.NB_SENDER), blk(nk.NB_POS), blk(nk.NB_USE)
    for e in range(E):
        j = int(sender[e])
        x = (lead0[0], lead0[1]) if j < 0 else (qhat0[j], v0[j])
        for p in (int(pos[e]), int(use[e])):
            if p >= 0:
                held[2 * p], held[2 * p + 1] = x
    return held


def attach(plan) -> None:
    """Give an engine plan the scenario's [network] / [sensors] arrays (no-op without
    them): the network's arrays, the held messages as the plan's NBR, the observer's
    law switched to OBS_NETWORK; the sensors' arrays (unless they measure exactly:
    :func:`sensors_exact`)."""
    s = plan.sysm.scenario
    n, N, m, dt = plan.n, plan.N, plan.m, plan.dt
    if s.network is not None:
        obs_kd = plan.sysm.observer.kernel_data(n, N, dt)
        lead_prm = plan.sysm.leader.kernel_data(n, N, dt).prm
        arrs = network_arrays(s.network, obs_kd, lead_prm, dt, N)
        plan.NETF, plan.NETI, plan.NRING = arrs["NETF"], arrs["NETI"], arrs["NRING"]
        plan.net_edges = arrs["edges"]
        X = plan.X
        plan.NBR = _held0(X[L.X_OBS].reshape(n, N), X[L.X_OBS + 1].reshape(n, N),
                          _leader_at(lead_prm, 0.0, N), plan.NETI, arrs["nnz"])
        plan.int_segment(L.C_OBSERVER)[-1] = OBS_NETWORK
    if s.sensors is not None and not sensors_exact(s.sensors):
        arrs = sensor_arrays(s.sensors, dt, m)
        plan.SENF, plan.SENI, plan.SENX = arrs["SENF"], arrs["SENI"], arrs["SENX"]


def _leader_at(lead_prm: np.ndarray, t: float, N: int) -> np.ndarray:
    """The leader's (4, N) signal at t by the engine's kernel (the same bits)."""
    out = np.empty((4, N))
    leader_calc(np.ascontiguousarray(lead_prm, dtype=float), float(t), out)
    return out


def network_counts(NI: np.ndarray) -> dict:
    """``{"sent", "lost", "stale"}`` summed over the edges, the graph's and the leader's
    (what metrics.json reports): messages sent, lost by the loss model, and delivered
    after a newer one from the same sender (dropped: the receiver keeps the newer)."""
    E = int(NI[nk.NI_E])
    o = nk.NI_HEAD

    def tot(c):
        return int(NI[o + c * E:o + (c + 1) * E].sum())
    return {"sent": tot(nk.NB_SENT), "lost": tot(nk.NB_LOST), "stale": tot(nk.NB_STALE)}


class Network:
    """The [network] model between agents (module docstring)::

        net = Network(ctrl)                              # the formation Controller
        msgs = {a.id: a.initial_message() for a in agents}
        for k ...:
            inbox = net.deliver(k, msgs)                 # what each agent holds at step k
            for a in agents:
                tau_i, out[a.id] = a.update(t, q_i, dq_i, inbox[a.id])
            msgs = out

    The leader is not an agent: the network sends its q_L, v_0 of step k (t = k dt, the
    scenario's leader, known to the network as to the engine) on the leader edges
    itself, and a pinned agent's inbox holds it under the id 0 (``AgentMessage(0, k,
    q_L, v_0)``; with ``leader_prediction`` already predicted to step k, as the
    receiver would). A delivered message is stamped with the receiving step k (what
    the receiver uses at k); ``age(i, j)`` says how many steps old the q̂_j, v_j (j = 0:
    the q_L, v_0) agent i holds are. ``config``: a NetworkConfig (default: the
    scenario's [network])."""

    def __init__(self, controller, config=None):
        sysm = getattr(controller, "system", controller)     # a Controller or a System
        s = sysm.scenario
        cfg = config if config is not None else s.network
        if cfg is None:
            from .network_config import NetworkConfig
            cfg = NetworkConfig()
        kd = sysm.observer.kernel_data()
        self.n, self.N = sysm.n, sysm.N
        self.dt = float(s.simulation.dt)
        self._lead_prm = np.ascontiguousarray(sysm.leader.kernel_data().prm, dtype=float)
        arrs = network_arrays(cfg, kd, self._lead_prm, self.dt, self.N)
        self._NF, self._NI, self._ring = arrs["NETF"], arrs["NETI"], arrs["NRING"]
        self.edges = arrs["edges"]
        self._nnz = arrs["nnz"]
        self._NI0 = self._NI.copy()
        entry = arrs["entry"]
        #: per receiver (0-based): [(sender id 1-based, 0: the leader; the CSR entry it
        #: reads)], the followers in column order, the leader last
        self._rows = [[] for _ in range(self.n)]
        for e, (j, r) in enumerate(self.edges):     # the graph's in CSR order, then 0's
            self._rows[r - 1].append((j, int(entry[e])))
        self._lead = np.empty((4, self.N))
        self._held = None
        self._k = None

    def _reset(self, msgs: dict) -> None:
        qhat0 = np.array([msgs[i + 1].qhat for i in range(self.n)], dtype=float)
        v0 = np.array([msgs[i + 1].v for i in range(self.n)], dtype=float)
        self._NI[:] = self._NI0
        self._ring[...] = 0.0
        self._held = _held0(qhat0, v0, _leader_at(self._lead_prm, 0.0, self.N), self._NI,
                            self._nnz)

    def deliver(self, k: int, msgs: dict) -> dict:
        """Every agent's inbox at step k (``{id: {in-neighbour id: AgentMessage}}``, and
        for a pinned agent ``0``: the leader's) from every agent's own message of step k
        (``{id: AgentMessage}``). Step 0 (or the first call) starts the network: the
        receivers hold the messages of that step."""
        from .agents import AgentMessage
        k = int(k)
        if self._held is None or k == 0:
            self._reset(msgs)
        elif k != self._k + 1:
            from ..errors import ParameterError
            raise ParameterError(f"Network.deliver: step {k} after step {self._k} (one "
                                 f"call per step, in order)")
        self._k = k
        qhat = np.ascontiguousarray([msgs[i + 1].qhat for i in range(self.n)], dtype=float)
        v = np.ascontiguousarray([msgs[i + 1].v for i in range(self.n)], dtype=float)
        leader_calc(self._lead_prm, k * self.dt, self._lead)   # the engine's t = k dt
        nk.network_step(k, self._NF, self._NI, self._ring, qhat, v, self._lead, self._held)
        H = self._held
        return {i + 1: {j: AgentMessage(j, k, H[2 * p].copy(), H[2 * p + 1].copy())
                        for j, p in self._rows[i]} for i in range(self.n)}

    def age(self, i: int, j: int) -> int:
        """Steps since the message agent ``i`` holds from ``j`` was sent (1-based ids;
        ``j = 0``: the leader's)."""
        e = self.edges.index((j, i))
        E = int(self._NI[nk.NI_E])
        sent = int(self._NI[nk.NI_HEAD + nk.NB_HELD * E + e])
        return self._k - max(sent, 0)

    @property
    def counts(self) -> dict:
        return network_counts(self._NI)


class Sensors:
    """The [sensors] model on its own, with the engine's kernel::

        sen = ctrl.sensors()                    # Controller / AgentController.sensors()
        qm, dqm = sen.measure(k, q, dq)         # step k = 0, 1, 2, ... in order

    ``measure`` takes and returns the shape it is given ((m,) or (n, N)); the true
    arrays are left unchanged. ``offset``: the flat index of the first coordinate, the
    key of its random draws (the formation's sensors: 0; one arm's, i N), so a per-arm
    Sensors draws the numbers the formation's does for that arm."""

    def __init__(self, config, dt: float, m: int, offset: int = 0):
        arrs = sensor_arrays(config, float(dt), int(m), int(offset))
        self._F, self._I, self._X = arrs["SENF"], arrs["SENI"], arrs["SENX"]
        self.dt = float(dt)
        self.m = int(m)
        self.offset = int(offset)
        self.config = config

    def measure(self, k: int, q, dq) -> tuple[np.ndarray, np.ndarray]:
        q = np.asarray(q, dtype=float)
        shape = q.shape
        qf = np.ascontiguousarray(q).reshape(-1)
        dqf = np.ascontiguousarray(dq, dtype=float).reshape(-1)
        if qf.size != self.m or dqf.size != self.m:
            from ..errors import ParameterError
            raise ParameterError(f"Sensors.measure: q and dq must have {self.m} entries, "
                                 f"got {qf.size} and {dqf.size}")
        nk.sensors_measure(int(k), self.dt, self._F, self._I, self._X, qf, dqf)
        return (self._X[nk.SX_QM].reshape(shape).copy(),
                self._X[nk.SX_DQM].reshape(shape).copy())

    def __repr__(self) -> str:
        return f"Sensors(m={self.m}, offset={self.offset}, {self.config})"
