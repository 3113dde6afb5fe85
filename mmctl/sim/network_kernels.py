"""Numba kernels of the imperfect network and sensors (issue 20; ``docs/networks.md``).

:func:`network_step` moves the observers' messages over the graph, and the leader's
signal to the pinned followers, for one control step k: every sender's q̂_j, v_j (the
leader's q_L, v_0 on a leader edge 0 -> i) is sent every T_c (``period`` steps), each
message is lost (Bernoulli, or the Gilbert–Elliott two-state chain) or delayed by a
whole number of steps (the edge's delay plus U(0, jitter), rounded up to the next
step) and put in the edge's ring buffer at the slot of its arrival step; the message
arriving at step k, if newer than the one the receiver holds, replaces it (zero-order
hold; an older one is dropped and counted *stale*). The receivers' held messages are the rows the observer's
``OBS_NETWORK`` law reads (:func:`mmctl.multiagent.kernels.observer_network_calc`): per
CSR entry (i, j) of 𝓗 the q̂_j, v_j receiver i holds, and on the diagonal entry (i, i)
of a pinned follower the leader's q_L, v_0 it holds. With a prediction on (an edge's
``use`` entry >= 0) the message arrives in a row of its own and every step the
receiver's row is the held sample predicted over its age τ = (k − stamp) dt: the
leader's model q_L − c, v_0 / ω rotated by ω τ (exact for the sinusoid of Table 3), or
q̂_j + v_j τ, v_j for a neighbour (first-order hold).
Cost: O(edges) a step, memory O(edges x ring length).

:func:`sensors_measure` turns the true q, q̇ into what the controller measures: additive
Gaussian noise, encoder quantisation, and either a noisy measured q̇ or the filtered
finite difference of the measured q (first-order low-pass, exact ZOH discretisation), or
the velocity of a second-order kinematic observer of the measured q (a critically damped
double pole at the cutoff, exact ZOH discretisation).

Every random number is a counter-based draw, a function of (seed, edge or joint, step,
stream) through splitmix64 (:func:`uniform`): the results do not depend on the order of
the calls, so the engine's fused step and a Python loop over agents
(:class:`mmctl.sim.network.Network`) draw the same numbers.

Layouts (built by :mod:`mmctl.sim.network`):

* network ints ``NI`` (int64): header ``NI_*``, then per edge e (E of them: the graph's
  ``NI_EG`` in the order of the observer's CSR off-diagonal entries, then one leader
  edge per pinned follower, in follower order) the blocks ``sender`` (−1: the leader),
  ``pos`` (the held row pair the message arrives in: the CSR entry, or nnz + e with a
  prediction), ``ge`` (Gilbert–Elliott state: 0 good, 1 bad), ``held`` (send step, the
  stamp, of the held message, −1: the initial one), ``sent``, ``lost``, ``stale``,
  ``use`` (the CSR entry the prediction writes, −1: none), then the rings' send steps
  and arrival steps (E x R each);
* network floats ``NF``: ``[dt, p_gb, p_bg]``, then per edge ``delay`` (s), ``jitter``
  (s), ``loss`` (the Bernoulli rate; the good state's rate under Gilbert–Elliott), then
  the leader's ω (N) and offset c (N) (its prediction);
* ``NRING`` (E, R, 2 N): the messages in flight (q̂ then v);
* sensor floats ``SF`` (``SF_*``), ints ``SI`` (``SI_*``: ``SI_OFFSET`` is the flat index
  of the first coordinate, the key of its draws: a per-arm sensor of arm i has i N),
  state ``SX`` (``SX_ROWS``, m): the true q, q̇ of the step (restored after the
  controller), the previous measured q and the filter's output (the observer: its q̂
  and q̇̂), the measured q_m, q̇_m of the step and the plant's total torque
  τ_applied + Γ − G of the engine's step.
"""
from __future__ import annotations

import math

import numpy as np

from .. import _jit
from .._kdata import Layout

_jit.cache_depends_on(__file__, _jit.__file__)      # _jit.iview is inlined here

from .._jit import iview, njit  # noqa: E402  (after the dependency registration)

__all__ = ["uniform", "gauss", "network_step", "leader_predict", "sensors_measure",
           "sensors_swap", "sensors_restore"]

# ---- network int header
_NI = Layout("network int header", ("active", "E", "period", "R", "model", "seed", "n", "EG"))
(NI_ACTIVE, NI_E, NI_PERIOD, NI_R, NI_MODEL, NI_SEED, NI_N, NI_EG) = _NI(*_NI.names)
NI_HEAD = _NI.size
#: the per-edge int blocks after the header, in order
_NB = Layout("network edge blocks", ("sender", "pos", "ge", "held", "sent", "lost", "stale",
                                     "use"))
(NB_SENDER, NB_POS, NB_GE, NB_HELD, NB_SENT, NB_LOST, NB_STALE, NB_USE) = _NB(*_NB.names)
N_NB = _NB.size
# ---- network float header
_NF = Layout("network float header", ("dt", "p_gb", "p_bg"))
NF_DT, NF_PGB, NF_PBG = _NF(*_NF.names)
NF_HEAD = _NF.size
# loss models
LOSS_BERNOULLI, LOSS_GE = Layout("loss models", ("bernoulli", "gilbert_elliott"))(
    "bernoulli", "gilbert_elliott")
# random streams
ST_LOSS, ST_JITTER, ST_GE = Layout("random streams", ("loss", "jitter", "ge"))(
    "loss", "jitter", "ge")
# ---- sensors: floats (rad per count (0: none), stds, e^(-wc dt), the velocity
# observer's e^(A dt)), ints (SI_DIFF: the velocity law VEL_*), state rows
_SF = Layout("sensor floats", ("res", "q_noise", "dq_noise", "a", "p11", "p12", "p21", "p22"))
SF_RES, SF_QN, SF_DQN, SF_A, SF_P11, SF_P12, SF_P21, SF_P22 = _SF(*_SF.names)
SF_SIZE = _SF.size
_SI = Layout("sensor ints", ("active", "law", "started", "seed", "offset"))
SI_ACTIVE, SI_DIFF, SI_STARTED, SI_SEED, SI_OFFSET = _SI(*_SI.names)
SI_SIZE = _SI.size
VEL_MEASURED, VEL_DIFFERENTIATED, VEL_OBSERVER = Layout(
    "velocity laws", ("measured", "differentiated", "observer"))("measured", "differentiated",
                                                                 "observer")
_SX = Layout("sensor state rows", ("q", "dq", "qprev", "y", "qm", "dqm", "tau"))
SX_Q, SX_DQ, SX_QPREV, SX_Y, SX_QM, SX_DQM, SX_TAU = _SX(*_SX.names)
SX_ROWS = _SX.size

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
def network_step(k, NF, NI, NRING, qhat, v, lead, held):
    """Step k of the network: send (every period), lose or delay, deliver, hold, predict.

    ``qhat``, ``v`` (n, N): the senders' observer states at step k; ``lead`` (>= 2, N):
    the leader's q_L, v_0 at step k (rows 0, 1); ``held`` (2 (nnz + E), N): the
    receivers' held messages per CSR entry (rows 2p, 2p + 1; a pinned follower's
    diagonal entry: the leader's), then the raw held samples of the predicted edges,
    updated in place."""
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
    use = _blk(NI, E, NB_USE)
    EG = NI[NI_EG]
    lw = NF[NF_HEAD + 3 * E:NF_HEAD + 3 * E + qhat.shape[1]]
    lc = NF[NF_HEAD + 3 * E + qhat.shape[1]:NF_HEAD + 3 * E + 2 * qhat.shape[1]]
    o = NI_HEAD + N_NB * E
    rsend = iview(NI[o:], (E, R))
    rarr = iview(NI[o + E * R:], (E, R))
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
                if j < 0:                               # a leader edge: q_L, v_0
                    for s in range(N):
                        NRING[e, slot, s] = lead[0, s]
                        NRING[e, slot, N + s] = lead[1, s]
                else:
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
        u = use[e]
        if u >= 0:                                      # the receiver's prediction
            p = pos[e]
            age = k - max(hstep[e], 0)
            if age == 0:
                for s in range(N):
                    held[2 * u, s] = held[2 * p, s]
                    held[2 * u + 1, s] = held[2 * p + 1, s]
            elif e >= EG:
                leader_predict(held[2 * p], held[2 * p + 1], lw, lc, age * dt,
                               held[2 * u], held[2 * u + 1])
            else:
                tau = age * dt
                for s in range(N):
                    held[2 * u, s] = held[2 * p, s] + held[2 * p + 1, s] * tau
                    held[2 * u + 1, s] = held[2 * p + 1, s]


@njit
def leader_predict(q, v, omega, offset, tau, q_out, v_out):
    """The leader's q_L, v_0 a time ``tau`` after the sample ``q``, ``v`` (N,), by its
    model q_L = A sin(ω t) + c (Table 3): x = q − c and v / ω rotate by ω τ,
    x(τ) = x cos ωτ + (v / ω) sin ωτ, v(τ) = v cos ωτ − ω x sin ωτ (ω = 0: v τ). Uses
    the sample and the model's ω, c only (not the leader's clock or amplitude)."""
    for s in range(q.shape[0]):
        w = omega[s]
        x = q[s] - offset[s]
        if w == 0.0:
            q_out[s] = q[s] + v[s] * tau
            v_out[s] = v[s]
        else:
            cs = math.cos(w * tau)
            sn = math.sin(w * tau)
            q_out[s] = x * cs + (v[s] / w) * sn + offset[s]
            v_out[s] = v[s] * cs - w * x * sn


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
    law = SI[SI_DIFF]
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
        if law == VEL_OBSERVER:                     # x̂' = A x̂ + B q_m, ZOH (docs/networks.md)
            if not started:
                SX[SX_QPREV, j] = qm
                SX[SX_Y, j] = 0.0
            x1 = SX[SX_QPREV, j]
            x2 = SX[SX_Y, j]
            SX[SX_QPREV, j] = SF[SF_P11] * x1 + SF[SF_P12] * x2 + (1.0 - SF[SF_P11]) * qm
            SX[SX_Y, j] = SF[SF_P21] * x1 + SF[SF_P22] * x2 - SF[SF_P21] * qm
            dqmr[j] = x2
        elif law == VEL_DIFFERENTIATED:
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
