"""Numba kernels of the control laws: the one implementation of every per-joint law.

The component classes (:mod:`~mmctl.control.qppc`, :mod:`~mmctl.control.surfaces`,
:mod:`~mmctl.control.basis`, :mod:`~mmctl.control.learners`,
:mod:`~mmctl.control.compensation`, :mod:`~mmctl.control.faults`) validate their
inputs, flatten them and call these kernels; the composed control step
(:mod:`mmctl.control.step_kernels`, called by the fused simulation step
``mmctl.sim.kernels.formation_step``) calls the very same kernels on its
preallocated rows. A law changed here changes both paths.

Conventions

* joints are flattened: index ``j = i*N + s`` over arms ``i`` and joints ``s``;
  per-joint inputs/outputs are float64 C-contiguous 1-D arrays of length m = n*N,
  per-joint vectors (m, K) 2-D arrays, several outputs one (rows, m) array;
* outputs are written into caller-provided arrays (no allocation in the kernels);
* scalar parameters are float64 (codes are ints); a kernel that can leave its domain
  returns the first offending flat index (or -1) and the caller raises.

The operation order of every formula is the one of the numpy code it replaced, so
results agree with the formulas of the docstrings to the last bits. This module calls
no kernel of another file, so it needs no ``_jit.cache_depends_on``.
"""
from __future__ import annotations

import math

import numpy as np

from .._jit import njit

__all__ = [
    "qppc_beta", "qppc_transform", "surface_eval", "basis_eval", "learner_law",
    "irl_record", "irl_reset", "irl_reset_window", "learner_update", "comp_boundary",
    "compensation_eval",
    "fault_delta", "fault_apply",
    "SURF_AGITSMC", "SURF_CASE1", "SURF_CASE2", "SURF_CASE3", "SURF_AGITSMC_GAINS",
    "SURF_CASE1_GAIN",
    "BASIS_PAPER", "BASIS_SIGMA", "LAW_CRITIC", "LAW_FEEDBACK",
    "LEARN_CNNODP", "LEARN_ACTOR_CRITIC", "COMP_ROBUST", "COMP_COMMAND", "COMP_DERIVATIVES",
    "COMP_PROJECT", "IW", "FW", "IW_SIZE", "FW_SIZE", "WD_I", "WD_DSIG", "WD_P", "WD_NORM",
    "WD_DPHI",
]

TWO_OVER_PI = 2.0 / math.pi
HALF_PI = math.pi / 2.0
#: QPPC domain margin (mmctl.control.qppc.DOMAIN_MARGIN)
DOMAIN_MARGIN = 1e-9

# surface kinds (surface_eval)
SURF_AGITSMC, SURF_CASE1, SURF_CASE2, SURF_CASE3, SURF_AGITSMC_GAINS, SURF_CASE1_GAIN = range(6)
# bases
BASIS_PAPER, BASIS_SIGMA = 0, 1
BASIS_FEATURES, BASIS_GRAD_SIGMA, BASIS_GRAD_DQ = 1, 2, 4
# control laws
LAW_CRITIC, LAW_FEEDBACK = 0, 1
# learners with an IRL window, and the identifier-actor-critic (mmctl.control.iac)
LEARN_CNNODP, LEARN_ACTOR_CRITIC, LEARN_IAC = 0, 1, 2
# compensation modes
COMP_ROBUST, COMP_COMMAND, COMP_DERIVATIVES, COMP_PROJECT = 0, 1, 2, 3

# IRL window integer state (ist) and float state (fst) layouts
IW_COUNT, IW_HEAD, IW_READY, IW_RCOUNT, IW_RHEAD, IW_CAP, IW_L, IW_K, IW_STORE = range(9)
IW_SIZE = 9
FW_DT, FW_TOL, FW_W, FW_LAM, FW_Q, FW_R, FW_PERIOD, FW_RLAST = range(8)
FW_SIZE = 8                     # then cap sample times, cap weights, m scratch
# columns of the window data wd[row, j, :]: ∫, Δσ, residual p, (1 + ΔφᵀΔφ)², Δφ (K)
WD_I, WD_DSIG, WD_P, WD_NORM, WD_DPHI = range(5)
IW = dict(count=IW_COUNT, head=IW_HEAD, ready=IW_READY, r_count=IW_RCOUNT, r_head=IW_RHEAD,
          cap=IW_CAP, L=IW_L, K=IW_K, store=IW_STORE)
FW = dict(dt=FW_DT, tol=FW_TOL, w=FW_W, lam=FW_LAM, Q=FW_Q, R=FW_R, period=FW_PERIOD,
          r_last_t=FW_RLAST)


# ------------------------------------------------------------------------- helpers
@njit
def _sig(x, k):
    """sig^k(x) = |x|^k sign(x) (Section 4.3.1); sign(nan) = nan."""
    if x > 0.0:
        sg = 1.0
    elif x < 0.0:
        sg = -1.0
    elif x == 0.0:
        sg = 0.0
    else:
        sg = x
    return abs(x) ** k * sg


@njit
def _case1_gain(E, rho, k1, k2):
    """Case 1 barrier gain k1 ρ^k2/(ρ^k2 − |E|^k2) = k1/(1 − (|E|/ρ)^k2) and |E|/ρ
    (0 for ρ = inf) (A-8)."""
    ratio = 0.0 if math.isinf(rho) else abs(E) / rho
    return k1 / (1.0 - ratio ** k2), ratio


@njit
def _agitsmc_gains(E, e, a1, a2, p1, p2):
    """b1, b2 of eq. 20 and ∂b2/∂e: b1 = a1 (2 − Et²)^−p1, Et = (2/π) arctan E."""
    x1 = TWO_OVER_PI * math.atan(E)
    x2 = TWO_OVER_PI * math.atan(e)
    d1 = 2.0 - x1 * x1
    d2 = 2.0 - x2 * x2
    b1 = a1 * d1 ** (-p1)
    b2 = a2 * d2 ** (-p2)
    # ∂b2/∂e = b2 · p2 · 2 x2 · (2/π) / ((2 − x2²)(1 + e²))
    db2_de = b2 * p2 * 2.0 * x2 * TWO_OVER_PI / (d2 * (1.0 + e * e))
    return b1, b2, db2_de


# ---------------------------------------------------------------------------- QPPC
@njit
def qppc_beta(t, beta0, beta_inf, Ta):
    """(β, β̇, β̈, envelope) at t (eqs. 14-15, 17-18): envelope tan(πβ/2) if β < 1 else inf."""
    if t >= Ta:
        beta = beta_inf
        bd = 0.0
        bdd = 0.0
    else:
        s = (Ta - t) / Ta
        beta = (beta0 - beta_inf) * s * s + beta_inf
        bd = -2.0 / Ta * (beta0 - beta_inf) * (Ta - t) / Ta
        bdd = 2.0 * (beta0 - beta_inf) / (Ta * Ta)
    env = math.tan(math.pi * beta / 2.0) if beta < 1.0 else math.inf
    return beta, bd, bdd, env


@njit
def qppc_transform(E, Edot, beta, beta_dot, Z, Zdot, r, R, edge=0.0):
    """Z = tan(arctan(E)/β), Ż = r Ė − R, r, R (eqs. 16, 19) into Z, Zdot, r, R.

    ``edge`` = 0 (``[qppc] edge = "stop"``): returns the first flat index with E
    non-finite or |arctan E|/β >= π/2 − margin (outputs then incomplete), or -1.
    ``edge`` > 0 (``edge = "saturate"``, the margin m): past the clamp point
    |E| >= E_c = tan(β (π/2 − m)) (inside the envelope) the transform continues as
    its tangent line there, Z = sgn(E) (cot m + r_c (|E| − E_c)), r = r_c,
    R = sgn(E) R_c (the values at E_c): Z, r, R stay finite, the gain never vanishes
    (the barrier's r ∝ sec² would make a sampled loop unstable, arctan's 1/(1 + E²)
    would leave no authority far out); only a non-finite E is an error."""
    lim = HALF_PI - DOMAIN_MARGIN
    clamp = HALF_PI - edge
    bb = beta_dot / (beta * beta)
    Ec = math.tan(beta * clamp) if beta * clamp < HALF_PI else math.inf
    for j in range(E.shape[0]):
        x = E[j]
        if not math.isfinite(x):
            return j
        if edge > 0.0 and abs(x) >= Ec:
            sg = 1.0 if x > 0.0 else -1.0
            zc = math.tan(clamp)
            s2 = 1.0 + zc * zc
            rr = s2 / (beta * (1.0 + Ec * Ec))
            RR = sg * s2 * math.atan(Ec) * bb
            Z[j] = sg * (zc + rr * (abs(x) - Ec))
            r[j] = rr
            R[j] = RR
            Zdot[j] = rr * Edot[j] - RR
            continue
        a = math.atan(x)
        u = a / beta
        if abs(u) >= lim:
            return j
        z = math.tan(u)
        sec2 = 1.0 + z * z                                   # sec²(arctan(E)/β)
        rr = sec2 / (beta * (1.0 + x * x))
        RR = sec2 * a * bb
        Z[j] = z
        r[j] = rr
        R[j] = RR
        Zdot[j] = rr * Edot[j] - RR
    return -1


# ------------------------------------------------------------------------ surfaces
@njit
def surface_eval(kind, prm, E, Edot, e, dE, Ht, Z, Zdot, r, state, rho, out):
    """σ, F, state derivative and ∂σ/∂q̇ of a sliding surface into ``out`` (4, m).

    kind SURF_AGITSMC (eqs. 20-21), prm = [a1, a2, b3, p1, p2, exact]::

        σ = b1 Z + b2 Ż + b3 s,  ṡ = b1 Z + b2 Ż,  d = b2 r (+ (∂b2/∂e) Ż if exact), F = d Ht

    (reads E, e, Z, Zdot, r, state, Ht). SURF_AGITSMC_GAINS: b1, b2, ∂b2/∂e into rows
    0-2 (reads E, e). SURF_CASE1_GAIN: Case 1's barrier gain and |E|/ρ into rows 0-1
    (reads E, rho; no domain check). The comparison surfaces act on the error pair (E, Edot) given
    (raw E, Ė or QPPC's Z, Ż, A-7) with ∂Edot/∂q̇ = dE:

    * SURF_CASE1, prm = [k1, k2, k3]: σ = Ė + k1/(1 − (|E|/ρ)^k2) sig^k3(E) (A-8), ρ = rho
      (inf: gain k1); returns the first index with |E| >= ρ, else -1;
    * SURF_CASE2, prm = [k4, k5]: σ = Ė + k4 s, ṡ = sig^k5(E);
    * SURF_CASE3, prm = [k6, k7, k8, k9, eps]: σ = E + k6 sig^k7(E) + k8 sig^k9(Ė),
      d = k8 k9 (Ė² + eps²)^((k9 − 1)/2) dE;

    with d = dE (cases 1-2) and F = d Ht.
    """
    m = E.shape[0]
    if kind == SURF_AGITSMC:
        a1, a2, b3, p1, p2, exact = prm[0], prm[1], prm[2], prm[3], prm[4], prm[5]
        for j in range(m):
            b1, b2, db2 = _agitsmc_gains(E[j], e[j], a1, a2, p1, p2)
            u = b1 * Z[j] + b2 * Zdot[j]
            d = b2 * r[j]
            if exact != 0.0:
                d = d + db2 * Zdot[j]
            out[0, j] = u + b3 * state[j]
            out[1, j] = d * Ht[j]
            out[2, j] = u
            out[3, j] = d
        return -1
    if kind == SURF_AGITSMC_GAINS:
        a1, a2, p1, p2 = prm[0], prm[1], prm[3], prm[4]
        for j in range(m):
            b1, b2, db2 = _agitsmc_gains(E[j], e[j], a1, a2, p1, p2)
            out[0, j] = b1
            out[1, j] = b2
            out[2, j] = db2
        return -1
    if kind == SURF_CASE1_GAIN:
        for j in range(m):
            out[0, j], out[1, j] = _case1_gain(E[j], rho[j], prm[0], prm[1])
        return -1
    if kind == SURF_CASE1:
        k1, k2, k3 = prm[0], prm[1], prm[2]
        for j in range(m):
            gain, ratio = _case1_gain(E[j], rho[j], k1, k2)
            if not ratio < 1.0:
                return j
            d = dE[j]
            out[0, j] = Edot[j] + gain * _sig(E[j], k3)
            out[1, j] = d * Ht[j]
            out[2, j] = 0.0
            out[3, j] = d
        return -1
    if kind == SURF_CASE2:
        k4, k5 = prm[0], prm[1]
        for j in range(m):
            d = dE[j]
            out[0, j] = Edot[j] + k4 * state[j]
            out[1, j] = d * Ht[j]
            out[2, j] = _sig(E[j], k5)
            out[3, j] = d
        return -1
    # SURF_CASE3
    k6, k7, k8, k9, eps = prm[0], prm[1], prm[2], prm[3], prm[4]
    expo = (k9 - 1.0) / 2.0
    for j in range(m):
        x = E[j]
        xd = Edot[j]
        d = k8 * k9 * (xd * xd + eps * eps) ** expo * dE[j]
        out[0, j] = x + k6 * _sig(x, k7) + k8 * _sig(xd, k9)
        out[1, j] = d * Ht[j]
        out[2, j] = 0.0
        out[3, j] = d
    return -1


# --------------------------------------------------------------------------- bases
@njit
def basis_eval(kind, eps, powers, scale, q, dq, qhat, qhat_dot, sigma, d, phi, grad, what):
    """Critic basis (Table 3 / A-5) per joint. ``what`` is a bit mask:
    BASIS_FEATURES writes φ into ``phi`` (m, K); BASIS_GRAD_SIGMA writes ∂φ/∂σ into
    ``grad`` (m, K); BASIS_GRAD_DQ (paper basis) writes ∂φ/∂q̇ into ``grad``.

    BASIS_PAPER (K = 7)::

        φ = [0.1 q q̇, q q̂̇, 0.1 q̇ q̇, 0.1 q̇ q̂, 0.1 q̇ q̂̇, q̂ q̂̇, q̂̇ q̂̇]
        ∂φ/∂q̇ = [0.1 q, 0, 0.2 q̇, 0.1 q̂, 0.1 q̂̇, 0, 0],  ∂φ/∂σ = ∂φ/∂q̇ · d/(d² + eps²)

    BASIS_SIGMA: x = σ/scale, φ_k = x^p_k, ∂φ_k/∂σ = p_k x^(p_k − 1)/scale.
    """
    m = q.shape[0] if kind == BASIS_PAPER else sigma.shape[0]
    feats = (what & BASIS_FEATURES) != 0
    gsig = (what & BASIS_GRAD_SIGMA) != 0
    gdq = (what & BASIS_GRAD_DQ) != 0
    if kind == BASIS_PAPER:
        e2 = eps * eps
        for j in range(m):
            a = q[j]
            b = dq[j]
            c = qhat[j]
            h = qhat_dot[j]
            if feats:
                phi[j, 0] = 0.1 * a * b
                phi[j, 1] = a * h
                phi[j, 2] = 0.1 * b * b
                phi[j, 3] = 0.1 * b * c
                phi[j, 4] = 0.1 * b * h
                phi[j, 5] = c * h
                phi[j, 6] = h * h
            if gsig or gdq:
                fac = 1.0
                if gsig:
                    dj = d[j]
                    fac = dj / (dj * dj + e2)
                g0 = 0.1 * a
                g2 = 0.2 * b
                g3 = 0.1 * c
                g4 = 0.1 * h
                if gsig:
                    grad[j, 0] = g0 * fac
                    grad[j, 1] = 0.0 * fac
                    grad[j, 2] = g2 * fac
                    grad[j, 3] = g3 * fac
                    grad[j, 4] = g4 * fac
                    grad[j, 5] = 0.0 * fac
                    grad[j, 6] = 0.0 * fac
                else:
                    grad[j, 0] = g0
                    grad[j, 1] = 0.0
                    grad[j, 2] = g2
                    grad[j, 3] = g3
                    grad[j, 4] = g4
                    grad[j, 5] = 0.0
                    grad[j, 6] = 0.0
        return
    K = powers.shape[0]
    for j in range(m):
        x = sigma[j] / scale
        for k in range(K):
            p = powers[k]
            if feats:
                phi[j, k] = x ** p
            if gsig:
                grad[j, k] = p * x ** (p - 1.0) / scale


# ------------------------------------------------------------------------ learners
@njit
def learner_law(kind, lam, R, sigma, F, grad, W, off, K, out):
    """The learner's control into ``out`` (m,).

    LAW_CRITIC (eq. 32, generalised by 1/R): τh = −(λ F σ + ½ F ∇φᵀ W)/R with
    W = W[:, off:off+K] (CNNODP: the critic θ̂; actor-critic: the actor weights).
    LAW_FEEDBACK (no learner): τh = −(λ/R) F σ.
    """
    m = sigma.shape[0]
    if kind == LAW_FEEDBACK:
        g = -(lam / R)
        for j in range(m):
            out[j] = g * F[j] * sigma[j]
        return
    for j in range(m):
        acc = 0.0
        for k in range(K):
            acc += grad[j, k] * W[j, off + k]
        out[j] = -(lam * F[j] * sigma[j] + 0.5 * F[j] * acc) / R


@njit
def irl_reset_window(ist, fst, wd):
    """Forget the sampled window (not the replay stack)."""
    ist[IW_COUNT] = 0
    ist[IW_HEAD] = -1
    ist[IW_READY] = 0
    for j in range(wd.shape[1]):
        for c in range(wd.shape[2]):
            wd[0, j, c] = 0.0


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

    ``ring`` (2+K, cap, m): σ, N = Qσ² + Rτ², φ_k per sample (joints contiguous); ``wd`` (1+L, m, 4+K):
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
    idx = o                                          # ring indices without a modulo
    for i in range(cap):
        fst[wts + i] = math.exp(-w * (fst[FW_SIZE + idx] - t1))
        idx += 1
        if idx == cap:
            idx = 0
    disc = fst[wts + cap - 1]                        # e^{−w Tw}
    lam = fst[FW_LAM]
    acc = fst[FW_SIZE + 2 * cap:FW_SIZE + 2 * cap + m]   # the window integrals, per joint
    for j in range(m):
        acc[j] = 0.0
    prev = o                                         # ∫ by the trapezoid rule, sample by
    for i in range(1, cap):                          # sample (each joint sums in order)
        idx = prev + 1
        if idx == cap:
            idx = 0
        dtm = fst[FW_SIZE + idx] - fst[FW_SIZE + prev]
        wc = fst[wts + i]
        wp = fst[wts + i - 1]
        for j in range(m):
            acc[j] += dtm * (0.5 * (ring[1, idx, j] * wc + ring[1, prev, j] * wp))
        prev = idx
    for j in range(m):
        wd[0, j, 0] = acc[j]
        sh = ring[0, h, j]
        so = ring[0, o, j]
        wd[0, j, WD_DSIG] = lam * (disc * (sh * sh) - so * so)
        nd = 0.0
        for k in range(K):
            dk = disc * ring[2 + k, h, j] - ring[2 + k, o, j]
            wd[0, j, WD_DPHI + k] = dk
            nd += dk * dk
        wd[0, j, WD_NORM] = (1.0 + nd) * (1.0 + nd)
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
    for j in range(m):
        wd[1 + row, j, WD_I] = wd[0, j, WD_I]
        wd[1 + row, j, WD_DSIG] = wd[0, j, WD_DSIG]
        wd[1 + row, j, WD_NORM] = wd[0, j, WD_NORM]
        for k in range(K):
            wd[1 + row, j, WD_DPHI + k] = wd[0, j, WD_DPHI + k]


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
            wd[0, j, WD_P] = 0.0
            for k in range(nw):
                out[j, k] = 0.0
        return 0
    K = ist[IW_K]
    c = ist[IW_RCOUNT]
    D = WD_DPHI
    for j in range(m):
        acc = 0.0
        for k in range(K):
            acc += theta[j, k] * wd[0, j, D + k]
        p = wd[0, j, WD_I] + wd[0, j, WD_DSIG] + acc
        wd[0, j, WD_P] = p
        ratio = p / wd[0, j, WD_NORM]
        if kind == LEARN_ACTOR_CRITIC:
            for k in range(K):
                out[j, k] = -p0 * wd[0, j, D + k] * ratio
                out[j, K + k] = -pa * (theta[j, K + k] - theta[j, k])
            continue
        if c == 0:
            for k in range(K):
                out[j, k] = -p0 * wd[0, j, D + k] * ratio
            continue
        for k in range(K):                           # Σ_l Δφ_l p_l/(1 + Δφ_lᵀΔφ_l)²
            out[j, k] = 0.0
        for ll in range(c):
            r = 1 + ll
            al = 0.0
            for k in range(K):
                al += wd[r, j, D + k] * theta[j, k]
            pl = wd[r, j, WD_I] + wd[r, j, WD_DSIG] + al
            wd[r, j, WD_P] = pl
            rl = pl / wd[r, j, WD_NORM]
            for k in range(K):
                out[j, k] += wd[r, j, D + k] * rl
        for k in range(K):
            out[j, k] = -p0 * wd[0, j, D + k] * ratio - p0 * out[j, k]
    return 1


# -------------------------------------------------------------------- compensation
@njit
def comp_boundary(t, k22, floor):
    """ε(t)² = (k22 e^(−t))² + floor² (eq. 38, A-6)."""
    x = k22 * math.exp(-t)
    return x * x + floor * floor


@njit
def compensation_eval(mode, tau_h, sigma, F, alpha, g1, g2, bnd, k11, k12, k21, out,
                      nu=math.inf):
    """Adaptive fault compensation (eqs. 38-42) into ``out`` (2, m); ρ = sqrt(σ² + bnd),
    σ/ρ = 0 where ρ = 0.

    COMP_ROBUST: row 0 = σ/ρ. COMP_COMMAND: α = τh − γ̂2 σ/ρ (38), τγ = (γ̂1 + 1) α (39)
    into rows (τγ, α). COMP_DERIVATIVES: γ̂̇1 = −k11 γ̂1 − k12 F σ α (41),
    γ̂̇2 = −k21 γ̂2 + F σ²/ρ (42); with a finite ``nu`` (``rate_bound``, R-13) the
    gradient of (41) is normalised, −k12 x / (1 + (x/ν)²) with x = F σ α, so that
    |γ̂̇1 + k11 γ̂1| <= k12 ν / 2. COMP_PROJECT: max(γ̂1, 0), max(γ̂2, 0) (nan stays nan).
    """
    m = out.shape[1]
    if mode == COMP_PROJECT:
        for j in range(m):
            a = g1[j]
            b = g2[j]
            out[0, j] = a if (a >= 0.0 or a != a) else 0.0
            out[1, j] = b if (b >= 0.0 or b != b) else 0.0
        return
    for j in range(m):
        s = sigma[j]
        rho = math.sqrt(s * s + bnd)
        rt = s / rho if rho > 0.0 else 0.0
        if mode == COMP_ROBUST:
            out[0, j] = rt
        elif mode == COMP_COMMAND:
            a = tau_h[j] - g2[j] * rt
            out[0, j] = (g1[j] + 1.0) * a
            out[1, j] = a
        else:
            if nu == math.inf:
                out[0, j] = -k11 * g1[j] - k12 * F[j] * s * alpha[j]
            else:
                x = F[j] * s * alpha[j]
                y = x / nu
                out[0, j] = -k11 * g1[j] - k12 * x / (1.0 + y * y)
            out[1, j] = -k21 * g2[j] + F[j] * s * rt


# -------------------------------------------------------------------------- faults
@njit
def fault_delta(t, bias, amp, omega):
    """Additive fault δ(t) = bias + amp sin(omega t) (eq. 4, Table 3)."""
    return bias + amp * math.sin(omega * t)


@njit
def fault_apply(t, Phi, bias, amp, omega, onset, mask, tau, out):
    """Eq. 4 into ``out``: Φ τ + δ(t) where ``mask`` != 0 once t >= onset, else τ
    (``out`` may be ``tau``)."""
    m = tau.shape[0]
    if t >= onset:
        d = fault_delta(t, bias, amp, omega)
        for j in range(m):
            out[j] = Phi * tau[j] + d if mask[j] != 0.0 else tau[j]
    else:
        for j in range(m):
            out[j] = tau[j]


def new_window_state(m: int, K: int, cap: int, L: int, store: bool, dt: float, tol: float,
                     w: float, lam: float, Q: float, R: float, period: float | None):
    """Allocate the (ring, wd, ist, fst) arrays of an IRL window (see irl_record)."""
    ring = np.zeros((2 + K, cap, m))
    wd = np.zeros((1 + max(L, 1), m, WD_DPHI + K))
    ist = np.zeros(IW_SIZE, dtype=np.int64)
    ist[IW_CAP], ist[IW_L], ist[IW_K] = cap, L, K
    ist[IW_STORE] = int(bool(store) and L > 0 and period is not None)
    fst = np.zeros(FW_SIZE + 2 * cap + m)             # + scratch: the window integrals
    fst[FW_DT], fst[FW_TOL], fst[FW_W], fst[FW_LAM] = dt, tol, w, lam
    fst[FW_Q], fst[FW_R] = Q, R
    fst[FW_PERIOD] = -1.0 if period is None else float(period)
    irl_reset(ist, fst, wd)
    return ring, wd, ist, fst
