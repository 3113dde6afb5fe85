"""Numba kernels of the integral-RL window and the replay stack of the critic learners.

The critic learners (:mod:`mmctl.control.learners`: CNNODP, actor-critic) learn from
the integral-RL residual over a window Tw (eqs. 33-34): :func:`irl_record` keeps the
sampled history of σ, N(σ, τ) = Qσ² + Rτ², φ in a ring buffer, the window's residual
data (the discounted ∫ N by the trapezoid rule, Δσ, Δφ) and a FIFO replay stack of
such data (eq. 35); :func:`learner_update` evaluates the Bellman residuals and writes
θ̂̇ (eqs. 34-35). The window's arrays are allocated by :func:`new_window_state`
(layouts ``IW_*``, ``FW_*``, ``WD_*`` below) and owned by
:class:`mmctl.control.irl_window.IRLWindow`, or, in the fused simulation step, by the
controller's kernel data (:mod:`mmctl.control.step_kernels` calls
:func:`learner_update` on them): a learner's history is the same whichever path ran.
The learner's control law (eq. 32) is :func:`mmctl.control.kernels.learner_law`.

Conventions as in :mod:`mmctl.control.kernels`: joints flattened (j = i*N + s),
per-joint rows of 2-D arrays, outputs into caller-provided arrays, no allocation in
the kernels. The only jitted code of another file it calls is ``_jit.view``
(registered with ``_jit.cache_depends_on``).
"""
from __future__ import annotations

import math

import numpy as np

from .. import _jit
from .._kdata import Layout

_jit.cache_depends_on(__file__, _jit.__file__)

from .._jit import njit, view  # noqa: E402  (after the dependency registration)

__all__ = [
    "irl_record", "irl_reset", "irl_reset_window", "learner_update", "new_window_state",
    "LEARN_CNNODP", "LEARN_ACTOR_CRITIC", "LEARN_IAC", "IW", "FW", "IW_SIZE", "FW_SIZE",
    "WD_I", "WD_DSIG", "WD_P", "WD_NORM", "WD_DPHI", "JOINT_PAD", "padded_joints",
]

# learner kinds: the learners with an IRL window (learner_update's ``kind``), and the
# identifier-actor-critic (mmctl.control.iac; controller_calc calls iac_kernels for it)
LEARN_CNNODP, LEARN_ACTOR_CRITIC, LEARN_IAC = Layout(
    "learner kinds", ("cnnodp", "actor_critic", "iac"))("cnnodp", "actor_critic", "iac")

# IRL window integer state (ist) and float state (fst) layouts
_IW = Layout("IRL window int", ("count", "head", "ready", "r_count", "r_head", "cap", "L", "K",
                               "store"))
IW_COUNT, IW_HEAD, IW_READY, IW_RCOUNT, IW_RHEAD, IW_CAP, IW_L, IW_K, IW_STORE = _IW(
    "count", "head", "ready", "r_count", "r_head", "cap", "L", "K", "store")
IW_SIZE = _IW.size
_FW = Layout("IRL window float", ("dt", "tol", "w", "lam", "Q", "R", "period", "r_last_t"))
FW_DT, FW_TOL, FW_W, FW_LAM, FW_Q, FW_R, FW_PERIOD, FW_RLAST = _FW(
    "dt", "tol", "w", "lam", "Q", "R", "period", "r_last_t")
FW_SIZE = _FW.size              # then cap sample times, cap weights, scratch, the weight cache
# fields of the window data wd[row, :, j] (joints contiguous, so that the kernels' loops
# over joints vectorise): ∫, Δσ, residual p, (1 + ΔφᵀΔφ)², Δφ (K)
WD_I, WD_DSIG, WD_P, WD_NORM, WD_DPHI = Layout(
    "IRL window data", ("i", "dsig", "p", "norm", "dphi"))("i", "dsig", "p", "norm", "dphi")
IW = {name: getattr(_IW, name) for name in _IW.names}
FW = {name: getattr(_FW, name) for name in _FW.names}


@njit
def irl_reset_window(ist, fst, wd):
    """Forget the sampled window (not the replay stack) and empty the weights' cache
    (it holds only exact values, but emptied, a run's state depends on the run alone)."""
    ist[IW_COUNT] = 0
    ist[IW_HEAD] = -1
    ist[IW_READY] = 0
    for c in range(wd.shape[1]):
        for j in range(wd.shape[2]):
            wd[0, c, j] = 0.0
    cap = ist[IW_CAP]
    c0 = FW_SIZE + 2 * cap + (2 + 2 * ist[IW_K]) * wd.shape[2]
    for i in range(cap):
        fst[c0 + i] = math.nan
        fst[c0 + cap + i] = 0.0
        fst[c0 + 2 * cap + i] = math.nan
        fst[c0 + 3 * cap + i] = 0.0


@njit
def irl_reset(ist, fst, wd):
    """Forget the sampled window and the replay stack."""
    irl_reset_window(ist, fst, wd)
    ist[IW_RCOUNT] = 0
    ist[IW_RHEAD] = -1
    fst[FW_RLAST] = -math.inf


@njit
def irl_record(t, sigma, tau, phi, ring, wd, ist, fst):
    """Record (t, σ, N(σ, τ), φ) in the IRL window ring buffer (eq. 34) and, once the
    window is full, its residual data (∫, Δσ, Δφ) and the FIFO replay stack (eq. 35).

    ``ring`` (2+K, cap, mp): σ, N = Qσ² + Rτ², φ_k per sample (joints contiguous, m of
    them padded to mp = :func:`padded_joints` (m) with zeros); ``wd`` (1+L, 4+K, mp):
    row 0 the window's (∫, Δσ, p, (1 + ΔφᵀΔφ)², Δφ), rows 1.. the replay samples
    (∫_l, Δσ_l, p_l, (1 + Δφ_lᵀΔφ_l)², Δφ_l); ``ist``/``fst`` the integer / float
    state (layouts IW_*, FW_*; fst holds the
    cap sample times from FW_SIZE and cap scratch weights after them).

    Protocol (mmctl.control.learners): a call within tol of the last sample replaces
    it, one at least dt after it appends, one in between records nothing, one before
    it restarts the history.
    """
    cap = ist[IW_CAP]
    tol = fst[FW_TOL]
    push = True
    if ist[IW_COUNT] != 0:
        since = t - fst[FW_SIZE + ist[IW_HEAD]]
        if abs(since) <= tol:
            push = False
        elif since >= fst[FW_DT] - tol:
            push = True
        elif since > 0.0:
            return                                   # intermediate stage: no record
        else:                                        # time went backwards: new run
            irl_reset(ist, fst, wd)
    if push:
        ist[IW_HEAD] = (ist[IW_HEAD] + 1) % cap
        ist[IW_COUNT] = min(ist[IW_COUNT] + 1, cap)
    h = ist[IW_HEAD]
    m = sigma.shape[0]
    mp = ring.shape[2]                               # m padded (padded_joints)
    K = ist[IW_K]
    Q = fst[FW_Q]
    R = fst[FW_R]
    fst[FW_SIZE + h] = t
    for j in range(m):
        s = sigma[j]
        u = tau[j]
        ring[0, h, j] = s
        ring[1, h, j] = Q * s * s + R * u * u
        for k in range(K):
            ring[2 + k, h, j] = phi[j, k]
    if ist[IW_COUNT] != cap:
        return
    # ---- window data (trapezoid rule on the samples, oldest .. newest)
    o = (h + 1) % cap
    t1 = fst[FW_SIZE + o]
    w = fst[FW_W]
    wts = FW_SIZE + cap
    # the weights e^{−w (t_i − t1)}, each offset's two last (offset, weight) pairs kept: the
    # offset of a sample i places older is one of the (at most) two floats next to i dt
    # while t stays in one binade, so the exp is evaluated only when t crosses a power
    # of two (the same exp of the same offset: the same weight, bit for bit)
    c0 = FW_SIZE + 2 * cap + (2 + 2 * K) * mp
    idx = o                                          # ring indices without a modulo
    for i in range(cap):
        d = fst[FW_SIZE + idx] - t1
        if d == fst[c0 + i]:
            wv = fst[c0 + cap + i]
        elif d == fst[c0 + 2 * cap + i]:
            wv = fst[c0 + 3 * cap + i]
        else:
            wv = math.exp(-w * d)
            fst[c0 + 2 * cap + i] = fst[c0 + i]
            fst[c0 + 3 * cap + i] = fst[c0 + cap + i]
            fst[c0 + i] = d
            fst[c0 + cap + i] = wv
        fst[wts + i] = wv
        idx += 1
        if idx == cap:
            idx = 0
    disc = fst[wts + cap - 1]                        # e^{−w Tw}
    lam = fst[FW_LAM]
    acc = fst[FW_SIZE + 2 * cap:FW_SIZE + 2 * cap + mp]  # the window integrals, per joint
    wn = fst[FW_SIZE + 2 * cap + mp:FW_SIZE + 2 * cap + 2 * mp]  # N e^{−w (t − t1)} of the
    for j in range(mp):                              # previous sample
        acc[j] = 0.0
        wn[j] = ring[1, o, j] * fst[wts]
    prev = o                                         # ∫ by the trapezoid rule, sample by
    for i in range(1, cap):                          # sample (each joint sums in order):
        idx = prev + 1                               # piece (dt/2)(N_i w_i + N_{i−1} w_{i−1}),
        if idx == cap:                               # each product formed once (the same
            idx = 0                                  # rounding as forming it twice; /2 exact)
        half = 0.5 * (fst[FW_SIZE + idx] - fst[FW_SIZE + prev])
        wc = fst[wts + i]
        for j in range(mp):
            cur = ring[1, idx, j] * wc
            acc[j] += half * (cur + wn[j])
            wn[j] = cur
        prev = idx
    for j in range(mp):                              # (per-joint arithmetic in the
        wd[0, WD_I, j] = acc[j]                      # order of the scalar reading;
        sh = ring[0, h, j]                           # the loops run over contiguous
        so = ring[0, o, j]                           # joints, k outside)
        wd[0, WD_DSIG, j] = lam * (disc * (sh * sh) - so * so)
        wn[j] = 0.0                                  # now Δφᵀ Δφ
    for k in range(K):
        rh = ring[2 + k, h]
        ro = ring[2 + k, o]
        dst = wd[0, WD_DPHI + k]
        for j in range(mp):
            dk = disc * rh[j] - ro[j]
            dst[j] = dk
            wn[j] += dk * dk
    for j in range(mp):
        wd[0, WD_NORM, j] = (1.0 + wn[j]) * (1.0 + wn[j])
    ist[IW_READY] = 1
    # ---- replay stack: one sample every period (FIFO of L)
    if ist[IW_STORE] == 0:
        return
    L = ist[IW_L]
    if (not push) and ist[IW_RCOUNT] != 0 and abs(t - fst[FW_RLAST]) <= tol:
        row = ist[IW_RHEAD]                          # refresh the same sample
    elif t - fst[FW_RLAST] >= fst[FW_PERIOD] - tol:
        row = (ist[IW_RHEAD] + 1) % L
        ist[IW_RHEAD] = row
        ist[IW_RCOUNT] = min(ist[IW_RCOUNT] + 1, L)
        fst[FW_RLAST] = t
    else:
        return
    for c in range(WD_DPHI + K):                     # (p is the update's)
        if c != WD_P:
            src = wd[0, c]
            dst = wd[1 + row, c]
            for j in range(mp):
                dst[j] = src[j]


@njit(inline="always")
def _add_products(acc, x, y, n):
    """acc[j] += x[j] * y[j] for j < n (each product rounded, then added: the residuals'
    θ̂ᵀΔφ and the replay sum Σ_l Δφ_l p_l, joint by joint)."""
    for j in range(n):
        acc[j] += x[j] * y[j]


@njit
def learner_update(kind, t, sigma, tau, phi, theta, ring, wd, ist, fst, p0, pa, out):
    """Record the sample (:func:`irl_record`) and write θ̂̇ into ``out`` (m, n_weights);
    the Bellman residual p goes to ``wd[0, :, WD_P]`` and the replay residuals p_l to
    ``wd[1:1+count, :, WD_P]``. Returns 1 once the window is full (θ̂̇ = 0 before).

    LEARN_CNNODP (eqs. 34-35)::

        p = ∫ + Δσ + θ̂ᵀΔφ,  θ̂̇ = −p0 [Δφ p/(1 + ΔφᵀΔφ)² + Σ_l Δφ_l p_l/(1 + Δφ_lᵀΔφ_l)²]

    LEARN_ACTOR_CRITIC (theta = [Ŵc, Ŵa])::

        p = ∫ + Δσ + ŴcᵀΔφ,  dŴc = −p0 Δφ p/(1 + ΔφᵀΔφ)²,  dŴa = −pa (Ŵa − Ŵc)
    """
    irl_record(t, sigma, tau, phi, ring, wd, ist, fst)
    m = sigma.shape[0]
    nw = theta.shape[1]
    if ist[IW_READY] == 0:
        for j in range(m):
            wd[0, WD_P, j] = 0.0
            for k in range(nw):
                out[j, k] = 0.0
        return 0
    K = ist[IW_K]
    c = ist[IW_RCOUNT]
    D = WD_DPHI
    # scratch (fst, after the sample times and weights): the window's p/(1 + ΔφᵀΔφ)²,
    # a replay sample's residual, θ̂ and the replay sum with joints contiguous (K, m);
    # every joint's arithmetic is the scalar reading's, in its order
    mp = ring.shape[2]
    s0 = FW_SIZE + 2 * ist[IW_CAP]
    ratio = fst[s0:s0 + mp]
    al = fst[s0 + mp:s0 + 2 * mp]
    thT = view(fst[s0 + 2 * mp:], (K, mp))
    acc = view(fst[s0 + (2 + K) * mp:], (K, mp))
    for k in range(K):
        tk = thT[k]
        for j in range(m):
            tk[j] = theta[j, k]
        for j in range(m, mp):                       # the padding: zeros
            tk[j] = 0.0
    for j in range(mp):
        al[j] = 0.0
    for k in range(K):
        _add_products(al, thT[k], wd[0, D + k], mp)
    # (p formed in the scratch, then stored: a loop that stores into wd while it reads
    # wd does not vectorise, the compiler cannot tell the rows apart)
    for j in range(mp):
        ratio[j] = wd[0, WD_I, j] + wd[0, WD_DSIG, j] + al[j]
    pw = wd[0, WD_P]
    for j in range(mp):
        pw[j] = ratio[j]
    for j in range(mp):
        ratio[j] = ratio[j] / wd[0, WD_NORM, j]
    if kind == LEARN_ACTOR_CRITIC:
        for j in range(m):
            for k in range(K):
                out[j, k] = -p0 * wd[0, D + k, j] * ratio[j]
                out[j, K + k] = -pa * (theta[j, K + k] - theta[j, k])
        return 1
    if c == 0:
        for j in range(m):
            for k in range(K):
                out[j, k] = -p0 * wd[0, D + k, j] * ratio[j]
        return 1
    for k in range(K):                               # Σ_l Δφ_l p_l/(1 + Δφ_lᵀΔφ_l)²
        ak = acc[k]
        for j in range(mp):
            ak[j] = 0.0
    for ll in range(c):
        r = 1 + ll
        for j in range(mp):
            al[j] = 0.0
        for k in range(K):
            _add_products(al, wd[r, D + k], thT[k], mp)
        for j in range(mp):
            al[j] = wd[r, WD_I, j] + wd[r, WD_DSIG, j] + al[j]
        pw = wd[r, WD_P]
        for j in range(mp):
            pw[j] = al[j]
        for j in range(mp):
            al[j] = al[j] / wd[r, WD_NORM, j]
        for k in range(K):
            _add_products(acc[k], wd[r, D + k], al, mp)
    for j in range(m):
        for k in range(K):
            out[j, k] = -p0 * wd[0, D + k, j] * ratio[j] - p0 * acc[k, j]
    return 1


#: the joint axis of the window's arrays is padded to a multiple of this (zeros, which
#: stay zeros: N = 0, Δφ = 0, (1 + ΔφᵀΔφ)² = 1), so that the loops over joints run whole
#: vector iterations at small m (14 joints: no scalar remainder); only the first m are read
JOINT_PAD = 16


def padded_joints(m: int) -> int:
    """m rounded up to a multiple of :data:`JOINT_PAD`."""
    return -(-int(m) // JOINT_PAD) * JOINT_PAD


def new_window_state(m: int, K: int, cap: int, L: int, store: bool, dt: float, tol: float,
                     w: float, lam: float, Q: float, R: float, period: float | None):
    """Allocate the (ring, wd, ist, fst) arrays of an IRL window (see irl_record)."""
    mp = padded_joints(m)
    ring = np.zeros((2 + K, cap, mp))
    wd = np.zeros((1 + max(L, 1), WD_DPHI + K, mp))
    ist = np.zeros(IW_SIZE, dtype=np.int64)
    ist[IW_CAP], ist[IW_L], ist[IW_K] = cap, L, K
    ist[IW_STORE] = int(bool(store) and L > 0 and period is not None)
    c0 = FW_SIZE + 2 * cap + (2 + 2 * K) * mp
    fst = np.zeros(c0 + 4 * cap)     # + scratch (irl_record, learner_update: mp window
    # integrals and products, then 2 mp + 2 K mp), then the weights' cache (irl_record:
    # 2 x (cap offsets, cap weights); irl_reset empties it: nan offsets)
    fst[FW_DT], fst[FW_TOL], fst[FW_W], fst[FW_LAM] = dt, tol, w, lam
    fst[FW_Q], fst[FW_R] = Q, R
    fst[FW_PERIOD] = -1.0 if period is None else float(period)
    irl_reset(ist, fst, wd)
    return ring, wd, ist, fst
