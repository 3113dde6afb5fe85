"""Numba kernels of the control laws: the one implementation of every per-joint law.

The component classes (:mod:`~mmctl.control.qppc`, :mod:`~mmctl.control.surfaces`,
:mod:`~mmctl.control.basis`, :mod:`~mmctl.control.learners`,
:mod:`~mmctl.control.compensation`, :mod:`~mmctl.control.faults`) validate their
inputs, flatten them and call these kernels; the composed control step
(:mod:`mmctl.control.step_kernels`, called by the fused simulation step
``mmctl.sim.kernels.formation_step``) calls the very same kernels on its
preallocated rows. A law changed here changes both paths. The integral-RL window and
replay stack of the critic learners (eqs. 33-35) have their own module,
:mod:`mmctl.control.irl_kernels`; the identifier-actor-critic's update is in
:mod:`mmctl.control.iac_kernels`.

Conventions

* joints are flattened: index ``j = i*N + s`` over arms ``i`` and joints ``s``;
  per-joint inputs/outputs are float64 C-contiguous 1-D arrays of length m = n*N,
  per-joint vectors (m, K) 2-D arrays, several outputs one (rows, m) array;
* outputs are written into caller-provided arrays (no allocation in the kernels);
* scalar parameters are float64 (codes are ints); a kernel that can leave its domain
  returns the first offending flat index (or -1) and the caller raises.

The operation order of every formula is the one of the numpy code it replaced, so
results agree with the formulas of the docstrings to the last bits. This module calls
no kernel of another file; the surfaces' parameter slots (``SA_*``, ``SC1_*``, ...) are
generated from their declarations in :mod:`mmctl.control.params`, registered with
``_jit.cache_depends_on`` (the slot numbers are compiled in).
"""
from __future__ import annotations

import math

from .. import _jit
from . import params as _params_decl

_jit.cache_depends_on(__file__, _params_decl.__file__)

from .._jit import njit  # noqa: E402  (after the dependency registration)
from .._kdata import Layout  # noqa: E402
from .._params import slots  # noqa: E402
from .params import AGITSMCParams, Case1Params, Case2Params, Case3Params  # noqa: E402

__all__ = [
    "qppc_beta", "qppc_transform", "surface_eval", "basis_eval", "learner_law",
    "comp_boundary", "compensation_eval",
    "fault_delta", "fault_apply",
    "SURF_AGITSMC", "SURF_CASE1", "SURF_CASE2", "SURF_CASE3", "SURF_AGITSMC_GAINS",
    "SURF_CASE1_GAIN",
    "BASIS_PAPER", "BASIS_SIGMA", "LAW_CRITIC", "LAW_FEEDBACK",
    "COMP_ROBUST", "COMP_COMMAND", "COMP_DERIVATIVES", "COMP_PROJECT",
]

TWO_OVER_PI = 2.0 / math.pi
HALF_PI = math.pi / 2.0
#: QPPC domain margin (mmctl.control.qppc.DOMAIN_MARGIN)
DOMAIN_MARGIN = 1e-9

# surface kinds (surface_eval)
SURF_KINDS = Layout("surface kinds", ("agitsmc", "case1", "case2", "case3", "agitsmc_gains",
                                      "case1_gain"))
SURF_AGITSMC, SURF_CASE1, SURF_CASE2, SURF_CASE3, SURF_AGITSMC_GAINS, SURF_CASE1_GAIN = SURF_KINDS(
    "agitsmc", "case1", "case2", "case3", "agitsmc_gains", "case1_gain")
# the surfaces' float segments (surface_eval's prm), from their declarations
SA_A1, SA_A2, SA_B3, SA_P1, SA_P2, SA_EXACT = slots(AGITSMCParams)(
    "a1", "a2", "b3", "c1", "c2", "input_gain")          # c1, c2 slots: the powers p1, p2
SC1_K1, SC1_K2, SC1_K3 = slots(Case1Params)("k1", "k2", "k3")
SC2_K4, SC2_K5 = slots(Case2Params)("k4", "k5")
SC3_K6, SC3_K7, SC3_K8, SC3_K9, SC3_EPS = slots(Case3Params)("k6", "k7", "k8", "k9", "eps")
# bases
BASIS_PAPER, BASIS_SIGMA = Layout("basis kinds", ("paper", "sigma"))("paper", "sigma")
BASIS_FEATURES, BASIS_GRAD_SIGMA, BASIS_GRAD_DQ = 1, 2, 4
# control laws
LAW_CRITIC, LAW_FEEDBACK = Layout("learner laws", ("critic", "feedback"))("critic", "feedback")
# compensation modes
_COMP = Layout("compensation modes", ("robust", "command", "derivatives", "project"))
COMP_ROBUST, COMP_COMMAND, COMP_DERIVATIVES, COMP_PROJECT = _COMP("robust", "command",
                                                                "derivatives", "project")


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
        a1, a2, b3, p1, p2, exact = (prm[SA_A1], prm[SA_A2], prm[SA_B3], prm[SA_P1],
                                      prm[SA_P2], prm[SA_EXACT])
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
        a1, a2, p1, p2 = prm[SA_A1], prm[SA_A2], prm[SA_P1], prm[SA_P2]
        for j in range(m):
            b1, b2, db2 = _agitsmc_gains(E[j], e[j], a1, a2, p1, p2)
            out[0, j] = b1
            out[1, j] = b2
            out[2, j] = db2
        return -1
    if kind == SURF_CASE1_GAIN:
        for j in range(m):
            out[0, j], out[1, j] = _case1_gain(E[j], rho[j], prm[SC1_K1], prm[SC1_K2])
        return -1
    if kind == SURF_CASE1:
        k1, k2, k3 = prm[SC1_K1], prm[SC1_K2], prm[SC1_K3]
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
        k4, k5 = prm[SC2_K4], prm[SC2_K5]
        for j in range(m):
            d = dE[j]
            out[0, j] = Edot[j] + k4 * state[j]
            out[1, j] = d * Ht[j]
            out[2, j] = _sig(E[j], k5)
            out[3, j] = d
        return -1
    # SURF_CASE3
    k6, k7, k8, k9, eps = prm[SC3_K6], prm[SC3_K7], prm[SC3_K8], prm[SC3_K9], prm[SC3_EPS]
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


# -------------------------------------------------------------------- compensation
@njit
def comp_boundary(t, k22, floor):
    """ε(t)² = (k22 e^(−t))² + floor² (eq. 38, A-6)."""
    x = k22 * math.exp(-t)
    return x * x + floor * floor


@njit
def compensation_eval(mode, tau_h, sigma, F, alpha, g1, g2, bnd, k11, k12, k21, out,
                      nu=math.inf, dz=0.0):
    """Adaptive fault compensation (eqs. 38-42) into ``out`` (2, m); ρ = sqrt(σ² + bnd),
    σ/ρ = 0 where ρ = 0.

    COMP_ROBUST: row 0 = σ/ρ. COMP_COMMAND: α = τh − γ̂2 σ/ρ (38), τγ = (γ̂1 + 1) α (39)
    into rows (τγ, α). COMP_DERIVATIVES: γ̂̇1 = −k11 γ̂1 − k12 F σ α (41),
    γ̂̇2 = −k21 γ̂2 + F σ²/ρ (42); with a finite ``nu`` (``rate_bound``, R-13) the
    gradient of (41) is normalised, −k12 x / (1 + (x/ν)²) with x = F σ α, so that
    |γ̂̇1 + k11 γ̂1| <= k12 ν / 2; with ``dz`` = δ > 0 (``deadzone``, R-14) both
    estimates only leak while |σ| < δ (the dead-zone modification of robust adaptive
    control: no drift on a σ that is measurement noise). COMP_PROJECT: max(γ̂1, 0), max(γ̂2, 0) (nan stays nan).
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
        elif s < dz and -s < dz:                          # the dead zone
            out[0, j] = -k11 * g1[j]
            out[1, j] = -k21 * g2[j]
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
