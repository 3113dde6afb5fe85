"""Numba kernels of the imperfect network and sensors (issue 20; ``docs/networks.md``).

:func:`network_step` moves the observers' messages over the graph for one control step
k: every sender's q̂_j, v_j is sent every T_c (``period`` steps), each message is lost
(Bernoulli, or the Gilbert–Elliott two-state chain) or delayed by a whole number of
steps (the edge's delay plus U(0, jitter), rounded up to the next step) and put in the
edge's ring buffer at the slot of its arrival step; the message arriving at step k, if
newer than the one the receiver holds, replaces it (zero-order hold; an older one is
dropped and counted *stale*). The receivers' held messages are the rows the observer's
``OBS_NETWORK`` law reads (:func:`mmctl.multiagent.kernels.observer_network_calc`).
Cost: O(edges) a step, memory O(edges x ring length).

:func:`sensors_measure` turns the true q, q̇ into what the controller measures: additive
Gaussian noise, encoder quantisation, and either a noisy measured q̇ or the filtered
finite difference of the measured q (first-order low-pass, exact ZOH discretisation).

Every random number is a counter-based draw, a function of (seed, edge or joint, step,
stream) through splitmix64 (:func:`uniform`): the results do not depend on the order of
the calls, so the engine's fused step and a Python loop over agents
(:class:`mmctl.sim.network.Network`) draw the same numbers.

Layouts (built by :mod:`mmctl.sim.network`):

* network ints ``NI`` (int64): header ``NI_*``, then per edge e (E of them, in the
  order of the observer's CSR off-diagonal entries) the blocks ``sender``, ``pos`` (the
  CSR entry), ``ge`` (Gilbert–Elliott state: 0 good, 1 bad), ``held`` (send step of the
  held message, −1: the initial one), ``sent``, ``lost``, ``stale``, then the rings'
  send steps and arrival steps (E x R each);
* network floats ``NF``: ``[dt, p_gb, p_bg]``, then per edge ``delay`` (s), ``jitter``
  (s), ``loss`` (the Bernoulli rate; the good state's rate under Gilbert–Elliott);
* ``NRING`` (E, R, 2 N): the messages in flight (q̂ then v);
* sensor floats ``SF`` (``SF_*``), ints ``SI`` (``SI_*``: ``SI_OFFSET`` is the flat index
  of the first coordinate, the key of its draws: a per-arm sensor of arm i has i N),
  state ``SX`` (``SX_ROWS``, m): the true q, q̇ of the step (restored after the
  controller), the previous measured q, the filter's output, the measured q_m, q̇_m of
  the step and the plant's total torque τ_applied + Γ − G of the engine's step.
"""
from __future__ import annotations

import math

import numpy as np

from .._jit import njit

__all__ = ["uniform", "gauss", "network_step", "sensors_measure", "sensors_swap",
           "sensors_restore"]

# ---- network int header
(NI_ACTIVE, NI_E, NI_PERIOD, NI_R, NI_MODEL, NI_SEED, NI_N) = range(7)
NI_HEAD = 7
#: the per-edge int blocks after the header, in order
(NB_SENDER, NB_POS, NB_GE, NB_HELD, NB_SENT, NB_LOST, NB_STALE) = range(7)
N_NB = 7
# ---- network float header
NF_DT, NF_PGB, NF_PBG = range(3)
NF_HEAD = 3
# loss models
LOSS_BERNOULLI, LOSS_GE = 0, 1
# random streams
ST_LOSS, ST_JITTER, ST_GE = 0, 1, 2
# ---- sensors
SF_RES, SF_QN, SF_DQN, SF_A = range(4)            # rad per count (0: none), stds, e^(-wc dt)
SF_SIZE = 4
SI_ACTIVE, SI_DIFF, SI_STARTED, SI_SEED, SI_OFFSET = range(5)
SI_SIZE = 5
SX_Q, SX_DQ, SX_QPREV, SX_Y, SX_QM, SX_DQM, SX_TAU = range(7)
SX_ROWS = 7

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30, _S27, _S31, _S11 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(11)


@njit
def _mix(x):
    """splitmix64's output function of x + golden (uint64 arithmetic, wrapping)."""
    z = x + _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


@njit
def uniform(seed, a, b, stream):
    """A uniform number in [0, 1), a function of (seed, a, b, stream) only (a: the
    edge or joint, b: the step)."""
    h = _mix(np.uint64(seed))
    h = _mix(h ^ np.uint64(a))
    h = _mix(h ^ np.uint64(b))
    h = _mix(h ^ np.uint64(stream))
    return float(h >> _S11) * (1.0 / 9007199254740992.0)


@njit
def gauss(seed, a, b, stream):
    """A standard normal number (Box–Muller on two counter-based uniforms)."""
    u1 = uniform(seed, a, b, 2 * stream)
    u2 = uniform(seed, a, b, 2 * stream + 1)
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)


@njit
def _blk(NI, E, c):
    o = NI_HEAD + c * E
    return NI[o:o + E]


@njit
def network_step(k, NF, NI, NRING, qhat, v, held):
    """Step k of the network: send (every period), lose or delay, deliver, hold.

    ``qhat``, ``v`` (n, N): the senders' observer states at step k; ``held`` (2 nnz, N):
    the receivers' held messages per CSR entry (rows 2p, 2p + 1), updated in place."""
    E = NI[NI_E]
    if E == 0:
        return
    R = NI[NI_R]
    seed = NI[NI_SEED]
    model = NI[NI_MODEL]
    dt = NF[NF_DT]
    pgb = NF[NF_PGB]
    pbg = NF[NF_PBG]
    delay = NF[NF_HEAD:NF_HEAD + E]
    jitter = NF[NF_HEAD + E:NF_HEAD + 2 * E]
    loss = NF[NF_HEAD + 2 * E:NF_HEAD + 3 * E]
    sender = _blk(NI, E, NB_SENDER)
    pos = _blk(NI, E, NB_POS)
    ge = _blk(NI, E, NB_GE)
    hstep = _blk(NI, E, NB_HELD)
    sent = _blk(NI, E, NB_SENT)
    lost = _blk(NI, E, NB_LOST)
    stale = _blk(NI, E, NB_STALE)
    o = NI_HEAD + N_NB * E
    rsend = NI[o:o + E * R].reshape((E, R))
    rarr = NI[o + E * R:o + 2 * E * R].reshape((E, R))
    N = qhat.shape[1]
    send = k % NI[NI_PERIOD] == 0
    for e in range(E):
        if send:
            sent[e] += 1
            if model == LOSS_GE:
                drop = ge[e] == 1 or (loss[e] > 0.0 and uniform(seed, e, k, ST_LOSS) < loss[e])
                u = uniform(seed, e, k, ST_GE)
                if ge[e] == 0:
                    if u < pgb:
                        ge[e] = 1
                elif u < pbg:
                    ge[e] = 0
            else:
                drop = loss[e] > 0.0 and uniform(seed, e, k, ST_LOSS) < loss[e]
            if drop:
                lost[e] += 1
            else:
                d = delay[e]
                if jitter[e] > 0.0:
                    d += jitter[e] * uniform(seed, e, k, ST_JITTER)
                D = int(math.ceil(d / dt - 1e-9))
                if D < 0:
                    D = 0
                a = k + D
                slot = a % R
                if rarr[e, slot] == a:                  # an older one arrives then too
                    stale[e] += 1
                j = sender[e]
                for s in range(N):
                    NRING[e, slot, s] = qhat[j, s]
                    NRING[e, slot, N + s] = v[j, s]
                rsend[e, slot] = k
                rarr[e, slot] = a
        slot = k % R
        if rarr[e, slot] == k:                          # a message arrives now
            rarr[e, slot] = -1
            if rsend[e, slot] > hstep[e]:
                hstep[e] = rsend[e, slot]
                p = pos[e]
                for s in range(N):
                    held[2 * p, s] = NRING[e, slot, s]
                    held[2 * p + 1, s] = NRING[e, slot, N + s]
            else:
                stale[e] += 1


@njit
def sensors_measure(k, dt, SF, SI, SX, q, dq):
    """The measurement of step k from the true ``q``, ``dq`` (m,) (left unchanged) into
    ``SX`` rows SX_QM, SX_DQM; coordinate j's draws are keyed by its flat index
    ``SI[SI_OFFSET] + j``."""
    m = q.shape[0]
    seed = SI[SI_SEED]
    off = SI[SI_OFFSET]
    res = SF[SF_RES]
    qn = SF[SF_QN]
    dqn = SF[SF_DQN]
    diff = SI[SI_DIFF] != 0
    a = SF[SF_A]
    started = SI[SI_STARTED] != 0
    qmr = SX[SX_QM]
    dqmr = SX[SX_DQM]
    for j in range(m):
        qm = q[j]
        if qn > 0.0:
            qm += qn * gauss(seed, off + j, k, 0)
        if res > 0.0:
            qm = res * math.floor(qm / res + 0.5)
        if diff:
            if not started:
                SX[SX_QPREV, j] = qm
                SX[SX_Y, j] = 0.0
            u = (qm - SX[SX_QPREV, j]) / dt
            y = a * SX[SX_Y, j] + (1.0 - a) * u
            SX[SX_Y, j] = y
            SX[SX_QPREV, j] = qm
            dqmr[j] = y
        elif dqn > 0.0:
            dqmr[j] = dq[j] + dqn * gauss(seed, off + j, k, 1)
        else:
            dqmr[j] = dq[j]
        qmr[j] = qm
    SI[SI_STARTED] = 1


@njit
def sensors_swap(SX, q, dq):
    """Save the true ``q``, ``dq`` in ``SX`` (rows SX_Q, SX_DQ) and put the step's
    measurement (rows SX_QM, SX_DQM, from :func:`sensors_measure`) in their place, for
    the controller; :func:`sensors_restore` puts the true ones back."""
    for j in range(q.shape[0]):
        SX[SX_Q, j] = q[j]
        SX[SX_DQ, j] = dq[j]
        q[j] = SX[SX_QM, j]
        dq[j] = SX[SX_DQM, j]


@njit
def sensors_restore(SX, q, dq):
    """Put the true q, q̇ of the step back (after the controller saw the measured ones)."""
    for j in range(q.shape[0]):
        q[j] = SX[SX_Q, j]
        dq[j] = SX[SX_DQ, j]
