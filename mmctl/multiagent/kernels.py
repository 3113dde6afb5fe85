"""Numba kernels of the multi-agent layer: the leader trajectory and the distributed
observer (eqs. 6-8). They are the one implementation of these laws:
:class:`~mmctl.multiagent.leader.SinusoidLeader` and
:class:`~mmctl.multiagent.observer.DistributedObserver` call them, and so does the
fused simulation step (``mmctl.sim.kernels``).

Conventions: float64 C-contiguous arrays only (one compiled specialisation each);
outputs are written into arrays the caller passes; no allocation.
"""
from __future__ import annotations

import math

from .. import _jit
from . import params as _params_decl

# the OB_* gain slots are generated from the declaration: recompile when it changes
_jit.cache_depends_on(__file__, _params_decl.__file__, _jit.__file__)

from .._jit import njit, view  # noqa: E402  (after the dependency registration)
from .._kdata import Layout  # noqa: E402
from .._params import slots  # noqa: E402
from .params import ObserverParams  # noqa: E402

__all__ = ["leader_signal", "leader_calc", "observer_calc", "observer_agent_calc",
           "observer_network_calc", "observer_step"]

# ---- the leader's kernel-data segment (SinusoidLeader.kernel_data): [A (N), w (N), c (N)]
# ---- the observer's segments (DistributedObserver.kernel_data), the information
#      matrix 𝓗 = L + B in CSR form (rows in order, columns increasing):
#      float: [g1, g2, g3, g4 (the declared parameters), b (n), 𝓗 values (nnz),
#              LU of 𝓗 (n*n, coupled form only)]
#      int:   [n, coupled, nnz, row pointers (n+1), column indices (nnz), pivots (n)]
_OB = slots(ObserverParams)
OB_G1, OB_G2, OB_G3, OB_G4 = _OB("g1", "g2", "g3", "g4")
OB_B = _OB.size
IOB_N, IOB_COUPLED, IOB_NNZ, IOB_PTR = Layout("observer int", ("n", "coupled", "nnz", "ptr"))(
    "n", "coupled", "nnz", "ptr")
#: the last int of the segment selects the law: the whole formation (observer_calc),
#: one agent whose neighbours' states arrive as messages (observer_agent_calc), or the
#: whole formation whose neighbour terms are the messages the receivers hold
#: (observer_network_calc: the [network] model, issue 20); agent_held: one agent
#: whose leader signal q_L, v_0 also arrives as a message (the last two rows of nbr)
OBS_LAWS = Layout("observer laws", ("formation", "agent", "network", "agent_held"))
OBS_FORMATION, OBS_AGENT, OBS_NETWORK, OBS_AGENT_HELD = OBS_LAWS(
    "formation", "agent", "network", "agent_held")


@njit
def leader_signal(t, amplitude, omega, offset, out):
    """q_L, v_0, h_0, ḣ_0 (Table 3) of ``q_L = A sin(w t) + c`` into ``out`` (4, N)."""
    for s in range(offset.shape[0]):
        a = amplitude[s]
        w = omega[s]
        sn = math.sin(w * t)
        cs = math.cos(w * t)
        out[0, s] = a * sn + offset[s]
        out[1, s] = a * w * cs
        out[2, s] = -a * (w * w) * sn
        out[3, s] = -a * (w * w * w) * cs


@njit
def leader_calc(seg, t, out):
    """The leader signal (4, N) from its kernel-data segment (see SinusoidLeader)."""
    N = seg.shape[0] // 3
    leader_signal(t, seg[0:N], seg[N:2 * N], seg[2 * N:3 * N], out)


@njit(inline="always")
def observer_rates(sq, sv, b, qL, v0, v, h, g1, g2, g3):
    """Eqs. 6-7 of one follower and joint from its row sums ``sq`` = (𝓗 q̂)_i and
    ``sv`` = (𝓗 v)_i: (q̂̇_i, v̇_i). Every observer law below calls it, so the laws
    differ only in where their neighbour terms come from."""
    dq = sq - b * qL
    dv = sv - b * v0
    return v - g1 * dq, h - g2 * dq - g3 * dv                          # eqs. 6, 7


@njit(inline="always")
def _formation_rows(seg, iseg):
    """The formation layout's arrays (n, nnz, ptr, col, g1..g4, b, val): 𝓗 in CSR form,
    the gains and the pinning vector, as :func:`observer_calc` and
    :func:`observer_network_calc` read them."""
    n = iseg[IOB_N]
    nnz = iseg[IOB_NNZ]
    ptr = iseg[IOB_PTR:IOB_PTR + n + 1]
    col = iseg[IOB_PTR + n + 1:IOB_PTR + n + 1 + nnz]
    b = seg[OB_B:OB_B + n]
    val = seg[OB_B + n:OB_B + n + nnz]
    return n, nnz, ptr, col, seg[OB_G1], seg[OB_G2], seg[OB_G3], seg[OB_G4], b, val


@njit
def observer_calc(seg, iseg, qhat, v, h, leader, qhat_dot, v_dot, h_dot):
    """Eqs. 6-8 for all followers, written into ``qhat_dot, v_dot, h_dot`` (n, N).

    ``seg``/``iseg`` the observer's kernel data (layout above: the gains, the pinning
    vector b and the information matrix 𝓗 = L + B in CSR form), ``leader`` the (4, N)
    rows q_L, v_0, h_0, ḣ_0. The bracket of (6)-(7) is ``(𝓗 x − b x_L)_i`` (L 1 = 0):
    a sum over the row's stored entries, in column order (skipping 𝓗's zeros changes
    no bit of the dense sum), so a step costs O(edges), not O(n²).
    Coupled = 0: ḣ_i = ḣ_0 − g4 (h_i − h_0) (the resolved eq. 8); 1: solve
    𝓗 ḣ = −g4 (𝓗 h − b h_0) + b ḣ_0 with the dense LU factors of 𝓗 (O(n²) a step).
    """
    n, nnz, ptr, col, g1, g2, g3, g4, b, val = _formation_rows(seg, iseg)
    coupled = iseg[IOB_COUPLED]
    piv = iseg[IOB_PTR + n + 1 + nnz:IOB_PTR + n + 1 + nnz + n]
    N = qhat.shape[1]
    for s in range(N):
        qL = leader[0, s]
        v0 = leader[1, s]
        h0 = leader[2, s]
        j0 = leader[3, s]
        for i in range(n):
            sq = 0.0
            sv = 0.0
            for p in range(ptr[i], ptr[i + 1]):
                j = col[p]
                sq += val[p] * qhat[j, s]
                sv += val[p] * v[j, s]
            qhat_dot[i, s], v_dot[i, s] = observer_rates(sq, sv, b[i], qL, v0, v[i, s],
                                                         h[i, s], g1, g2, g3)
            if coupled == 0:
                h_dot[i, s] = j0 - g4 * (h[i, s] - h0)                 # eq. 8, resolved
            else:
                sh = 0.0
                for p in range(ptr[i], ptr[i + 1]):
                    sh += val[p] * h[col[p], s]
                h_dot[i, s] = -g4 * (sh - b[i] * h0) + b[i] * j0       # right-hand side
        if coupled != 0:                                               # eq. 8 as written
            lu = view(seg[OB_B + n + nnz:], (n, n))
            for i in range(n):                                         # row interchanges
                p = piv[i]
                if p != i:
                    tmp = h_dot[i, s]
                    h_dot[i, s] = h_dot[p, s]
                    h_dot[p, s] = tmp
            for i in range(n):                                         # L y = P rhs
                acc = h_dot[i, s]
                for j in range(i):
                    acc -= lu[i, j] * h_dot[j, s]
                h_dot[i, s] = acc
            for i in range(n - 1, -1, -1):                             # U x = y
                acc = h_dot[i, s]
                for j in range(i + 1, n):
                    acc -= lu[i, j] * h_dot[j, s]
                h_dot[i, s] = acc / lu[i, i]


@njit
def observer_agent_calc(seg, iseg, qhat, v, h, nbr, leader, held_leader, qhat_dot, v_dot,
                        h_dot):
    """Eqs. 6-8 (resolved ḣ) for one follower i whose in-neighbours' q̂_j, v_j arrive as
    messages: ``nbr`` (2 K, N, or 2 K + 2), rows 2c and 2c + 1 the q̂ and v of message
    slot c; ``held_leader``: the b_i q_L, b_i v_0 terms use the leader's message, the
    last two rows of ``nbr`` (issue 20: the leader edge 0 -> i), else ``leader``'s.

    The segment is the formation's row i of 𝓗 (layout as :func:`observer_calc`, with
    n = 1): the row's entries in the formation's column order, a column index c >= 0
    naming message slot c and −1 the follower itself. The sums therefore run in the
    same order as row i of :func:`observer_calc`: the same numbers, bit for bit. The
    resolved eq. 8 uses the leader's h_0, ḣ_0 of ``leader`` in both cases."""
    nnz = iseg[IOB_NNZ]
    col = iseg[IOB_PTR + 2:IOB_PTR + 2 + nnz]
    g1 = seg[OB_G1]
    g2 = seg[OB_G2]
    g3 = seg[OB_G3]
    g4 = seg[OB_G4]
    b = seg[OB_B]
    val = seg[OB_B + 1:OB_B + 1 + nnz]
    N = qhat.shape[1]
    nl = nbr.shape[0] - 2
    for s in range(N):
        qL = leader[0, s]
        v0 = leader[1, s]
        if held_leader:
            qL = nbr[nl, s]
            v0 = nbr[nl + 1, s]
        h0 = leader[2, s]
        j0 = leader[3, s]
        sq = 0.0
        sv = 0.0
        for p in range(nnz):
            c = col[p]
            if c < 0:
                sq += val[p] * qhat[0, s]
                sv += val[p] * v[0, s]
            else:
                sq += val[p] * nbr[2 * c, s]
                sv += val[p] * nbr[2 * c + 1, s]
        qhat_dot[0, s], v_dot[0, s] = observer_rates(sq, sv, b, qL, v0, v[0, s], h[0, s],
                                                     g1, g2, g3)
        h_dot[0, s] = j0 - g4 * (h[0, s] - h0)                         # eq. 8, resolved


@njit
def observer_network_calc(seg, iseg, qhat, v, h, held, leader, qhat_dot, v_dot, h_dot):
    """Eqs. 6-8 (resolved ḣ) for all followers, the neighbour terms from the messages
    each receiver holds: ``held`` (>= 2 nnz, N), rows 2p and 2p + 1 the q̂_j, v_j that
    receiver i holds from sender j for the CSR entry p = (i, j) of 𝓗, and on a pinned
    follower's diagonal entry p = (i, i) the leader's q_L, v_0 it holds (its b_i q_L,
    b_i v_0 terms; written by :func:`mmctl.sim.network_kernels.network_step`; an
    unpinned follower's diagonal rows are unused). The resolved eq. 8 uses ``leader``'s
    h_0, ḣ_0. The sums run in the order of :func:`observer_calc`: with every message
    delivered at once the same numbers, bit for bit."""
    n, nnz, ptr, col, g1, g2, g3, g4, b, val = _formation_rows(seg, iseg)
    N = qhat.shape[1]
    for s in range(N):
        qL = leader[0, s]
        v0 = leader[1, s]
        h0 = leader[2, s]
        j0 = leader[3, s]
        for i in range(n):
            sq = 0.0
            sv = 0.0
            qLi = qL
            v0i = v0
            for p in range(ptr[i], ptr[i + 1]):
                j = col[p]
                if j == i:
                    sq += val[p] * qhat[i, s]
                    sv += val[p] * v[i, s]
                    if b[i] != 0.0:                                    # the leader edge
                        qLi = held[2 * p, s]
                        v0i = held[2 * p + 1, s]
                else:
                    sq += val[p] * held[2 * p, s]
                    sv += val[p] * held[2 * p + 1, s]
            qhat_dot[i, s], v_dot[i, s] = observer_rates(sq, sv, b[i], qLi, v0i, v[i, s],
                                                         h[i, s], g1, g2, g3)
            h_dot[i, s] = j0 - g4 * (h[i, s] - h0)                     # eq. 8, resolved


@njit
def observer_step(seg, iseg, qhat, v, h, nbr, leader, qhat_dot, v_dot, h_dot):
    """The observer's rates by the law its segment selects (its last int: OBS_*)."""
    law = iseg[iseg.shape[0] - 1]
    if law == OBS_AGENT or law == OBS_AGENT_HELD:
        observer_agent_calc(seg, iseg, qhat, v, h, nbr, leader, law == OBS_AGENT_HELD,
                            qhat_dot, v_dot, h_dot)
    elif law == OBS_NETWORK:
        observer_network_calc(seg, iseg, qhat, v, h, nbr, leader, qhat_dot, v_dot, h_dot)
    else:
        observer_calc(seg, iseg, qhat, v, h, leader, qhat_dot, v_dot, h_dot)
