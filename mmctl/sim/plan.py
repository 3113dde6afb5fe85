"""The arrays of one run: the components' kernel data placed in the engine's arenas.

:class:`Plan` asks every component of a :class:`~mmctl.sim.engine.System` for its
kernel-facing :class:`~mmctl._kdata.KernelData`
(``kernel_data(n, N, dt)``), concatenates the segments into the float arena ``P`` and
the int arena ``IP`` and records, per component, where its segment starts (the table
of :mod:`mmctl.sim.kernels`, components ``C_*``). It allocates the engine's own blocks
(states ``X``/``XD``, signals ``S``, the log) and reads nothing inside a component's
segment: a new component (a surface, a learner) brings its own kernel data.
"""
from __future__ import annotations

import numpy as np

from .._kdata import Arena
from ..control import step_kernels as cs
from ..control.faults import faults_kernel_data
from . import kernels as sk
from .network import inactive_arrays

__all__ = ["Plan", "LOG_KEYS_NN"]

#: the logged per-joint fields (n, N) in the results format (docs/architecture.md),
#: named with the rows they are read from in mmctl.sim.layout.LOG_FIELDS
LOG_KEYS_NN = sk.LOG_KEYS_NN


class Plan:
    """All arrays of one run of ``steps`` steps, built from a System.

    ``log_arms``: 0-based indices of the arms whose trajectories are logged (every
    arm's metrics are accumulated at the full rate regardless)."""

    def __init__(self, sysm, steps: int, log_arms=None):
        s = sysm.scenario
        n, N = sysm.n, sysm.N
        m = n * N
        dt = float(s.simulation.dt)
        self.sysm, self.n, self.N, self.m, self.steps, self.dt = sysm, n, N, m, steps, dt
        self.log_every = s.simulation.log_every
        self.log_arms = np.arange(n) if log_arms is None else np.asarray(log_arms, dtype=np.int64)
        la = self.log_arms
        self.log_idx = (la[:, None] * N + np.arange(N)[None, :]).reshape(-1).astype(np.int64)
        ml = self.log_idx.size

        ctrl_kd = sysm.controller.kernel_data(n, N, dt)
        parts = ctrl_kd.parts
        kds = {sk.C_LEADER: sysm.leader.kernel_data(n, N, dt),
               sk.C_OBSERVER: sysm.observer.kernel_data(n, N, dt),
               sk.C_QPPC: parts["qppc"], sk.C_SURFACE: parts["surface"],
               sk.C_BASIS: parts["basis"], sk.C_LEARNER: parts["learner"],
               sk.C_COMP: parts["compensator"], sk.C_CTRL: ctrl_kd,
               sk.C_FAULTS: faults_kernel_data(sysm.faults, n, N),
               sk.C_DIST: sysm.disturbance.kernel_data(n, N, dt),
               sk.C_FF: sysm.feedforward.kernel_data(n, N, dt),
               sk.C_ACT: sysm.actuators.kernel_data(n, N, dt),
               sk.C_DOB: sysm.dob.kernel_data(n, N, dt)}
        # float arena: [dt | segments]; int arena: [header | logged joints | segments]
        P = Arena(np.float64)
        P.add("header", np.array([dt, float(s.qppc.Ta)]))      # layout.P_DT, P_TA
        IP = np.zeros(sk.H_SIZE, dtype=np.int64)
        ints = Arena(np.int64)
        ints.add("header", IP)
        ints.add("log", self.log_idx)
        for c in range(sk.N_COMPONENTS):
            kd = kds[c]
            IP[sk.H_TABLE + 4 * c] = P.add(str(c), kd.prm)
            IP[sk.H_TABLE + 4 * c + 1] = kd.prm.size
            IP[sk.H_TABLE + 4 * c + 2] = ints.add(str(c), kd.iprm)
            IP[sk.H_TABLE + 4 * c + 3] = kd.iprm.size
        IP[sk.H_N], IP[sk.H_NJ], IP[sk.H_STEPS] = n, N, steps
        IP[sk.H_LOG_EVERY] = self.log_every
        # the fused step integrates the plant unless the engine does it (RK4, [plant])
        IP[sk.H_PLANT_EULER] = int(s.simulation.integrator == "semi-implicit-euler"
                                   and sysm.plant is sysm.dynamics)
        IP[sk.H_ML] = ml
        self.KW = int(ctrl_kd.n_weights)
        IP[sk.H_KW] = self.KW
        self.KWLOG = int(getattr(sysm.controller.learner, "logged_weights", self.KW))
        IP[sk.H_KWLOG] = self.KWLOG
        IP[sk.H_LOGIDX] = sk.H_SIZE
        self.IP = ints.array()          # the header part is IP, filled above
        self.P = P.array()

        # states
        X = np.zeros((sk.X_ROWS, m))
        st = sysm.initial_state()
        for row, key in ((sk.X_Q, "q"), (sk.X_DQ, "dq"), (sk.X_OBS, "qhat"),
                         (sk.X_OBS + 1, "v"), (sk.X_OBS + 2, "h")):
            X[row] = np.asarray(st[key], dtype=float).reshape(-1)
        X[sk.X_CTRL:sk.X_CTRL + cs.CX_ROWS] = ctrl_kd.state0
        X[sk.X_DOB] = sysm.dob.initial_state(X[sk.X_DQ])
        self.X, self.XD = X, np.zeros_like(X)
        # signals
        S = np.zeros((sk.S_ROWS, m))
        dyn = sysm.dynamics
        G = dyn.paper_gravity if dyn.gravity_mode == "paper" else np.zeros((n, N))
        S[sk.S_G] = np.asarray(G, dtype=float).reshape(-1)
        S[sk.S_TAUF] = (sysm.disturbance(0.0) - np.asarray(G).reshape(n, N)).reshape(-1)
        ff = sysm.feedforward
        self.ff_dynamic = ff.active and not ff.is_constant(dyn)
        if ff.active and not self.ff_dynamic:
            S[sk.S_FF] = ff.torque(dyn, X[sk.X_Q].reshape(n, N), X[sk.X_DQ].reshape(n, N)
                                   ).reshape(-1)
        self.S = S
        self.W = np.zeros((cs.CW_ROWS, m))
        self.W[cs.CW_ONES] = 1.0
        self.TH, self.ring, self.wd, self.ist, self.fst = ctrl_kd.memory
        #: the neighbours' observer states of a per-agent controller (its inbox, rows
        #: q̂, v per message slot: mmctl.multiagent.kernels.observer_agent_calc)
        self.NBR = np.zeros((2 * int(getattr(sysm.observer, "n_messages", 0)), N))
        #: issue 20's network and sensor arrays: inactive here (the step skips them);
        #: the engine's mmctl.sim.network.attach fills them from [network] / [sensors]
        for name, a in inactive_arrays(m, N).items():
            setattr(self, name, a)
        self.net_edges = []
        self.LW = 3 + 3 * N + sk.N_LOGGED * ml + ml * self.KWLOG
        self.LOG, self.log_on_disk = _log_buffer(steps // self.log_every + 1, self.LW)

    def args(self, k: int, ddq0, Minv) -> tuple:
        return (k, self.P, self.IP, ddq0, Minv, self.X, self.XD, self.S, self.W, self.TH,
                self.ring, self.wd, self.ist, self.fst, self.NBR, self.LOG, self.NETF,
                self.NETI, self.NRING, self.SENF, self.SENI, self.SENX)

    def int_segment(self, c: int) -> np.ndarray:
        """Component ``c``'s int kernel data in the arena (a view of ``IP``: writing it
        changes what the step reads; its last int selects the law where it has one)."""
        o = int(self.IP[sk.H_TABLE + 4 * c + 2])
        return self.IP[o:o + int(self.IP[sk.H_TABLE + 4 * c + 3])]

    def nn(self, a: np.ndarray) -> np.ndarray:
        return a.reshape(self.n, self.N)

    def theta(self) -> np.ndarray:
        return self.TH[cs.TH_THETA, :, :self.KW].reshape(self.n, self.N, self.KW)

    def traj(self, li: int) -> dict:
        """The logged arrays in the results layout (docs/architecture.md); the arm axis
        holds the logged arms."""
        N, KW = self.N, self.KWLOG
        na = self.log_arms.size
        ml = na * N
        L = self.LOG[:li]
        # in memory: copies; a log on disk (larger than LOG_IN_MEMORY_BYTES): views of the
        # mapped file, read page by page by whoever uses them (the npz writer streams)
        take = (lambda a: a) if self.log_on_disk else (lambda a: a.copy())
        out = {"t": take(L[:, 0]), "beta": take(L[:, 1]), "envelope": take(L[:, 2])}
        for c, key in enumerate(("q_L", "v_0", "h_0")):
            out[key] = take(L[:, 3 + c * N:3 + (c + 1) * N])
        base = 3 + 3 * N
        for c, key in enumerate(LOG_KEYS_NN):
            out[key] = take(L[:, base + c * ml:base + (c + 1) * ml]).reshape(li, na, N)
        base += len(LOG_KEYS_NN) * ml
        out["theta"] = take(L[:, base:base + ml * KW]).reshape(li, na, N, KW)
        return out


#: a log larger than this goes to a memory-mapped temporary file (unlinked at once: the
#: OS frees it with the last reference), so a long or wide run's memory stays bounded
LOG_IN_MEMORY_BYTES = 512 * 1024 ** 2


def _log_buffer(rows: int, width: int) -> tuple[np.ndarray, bool]:
    """(the log array, whether it is on disk): in memory, or a mapped temporary file
    beyond :data:`LOG_IN_MEMORY_BYTES`."""
    if rows * width * 8 <= LOG_IN_MEMORY_BYTES:
        return np.empty((rows, width)), False
    import os
    import tempfile
    fd, path = tempfile.mkstemp(prefix="mmctl-log-", suffix=".f64")
    try:
        os.ftruncate(fd, rows * width * 8)
        mm = np.memmap(path, dtype=np.float64, mode="r+", shape=(rows, width))
    finally:
        os.close(fd)
        os.unlink(path)
    return np.asarray(mm), True           # a plain ndarray view of the mapping (numba)
