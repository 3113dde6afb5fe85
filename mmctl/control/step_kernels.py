"""The composed control step: one controller step as numba kernels on kernel data.

:func:`controller_calc` is one step of :class:`mmctl.control.controller.FormationController`
on flat joints, composed of the per-law kernels of :mod:`mmctl.control.kernels`,
:mod:`mmctl.control.irl_kernels` and :mod:`mmctl.control.iac_kernels`: the errors (eqs. 10-11), QPPC (eqs. 13-19), the
sliding surface (:func:`surface_calc`: eqs. 20-21 or a comparison case, A-7/A-8),
the critic basis, the learner's law (eq. 32) and update (eqs. 34-35), the fault
compensation (eqs. 37-42). The rest of the fused simulation step
(``mmctl.sim.kernels.formation_step``) around it is here too:
:func:`controller_integrate` (explicit Euler of the controller's states, γ̂ projected
onto >= 0), :func:`faults_calc` (every actuator fault, eq. 4), the effort limits
:func:`actuator_saturate` / :func:`actuator_scale` and
:func:`controller_antiwindup` (R-7), the actuators' own law :func:`actuators_limit`
(off, clamp, scale) and :func:`actuators_windup`, :func:`minv_entry` and
:func:`mass_times` (M u for the inverse-dynamics feed-forward, issue 14).

Data. Every kernel here reads its component's segment of the engine's arenas (a
:class:`~mmctl._kdata.KernelData` built by the component's ``kernel_data()``); the
slot constants of those segments (``QP_*``, ``ISF_*``, ``BS_*``, ``LR_*``, ``CP_*``,
``ICT_*``, ``IAC_*``/``AC_*``, ``FT_*``; the feed-forward's ``IFF_LAW``/``FF_*`` and the
disturbance observer's are next to their own kernels), the controller's
workspace rows ``CW_*``, state rows ``CX_*`` and learner memory ``TH_*`` are named
here, next to the kernels that read them. Conventions as in
:mod:`mmctl.control.kernels` (joints flattened, j = i*N + s; outputs into
caller-provided arrays).
"""
from __future__ import annotations

import math

from .. import _jit
from . import iac_kernels as _iac
from . import irl_kernels as _irl
from . import kernels as _ck
from . import learner_params as _lp
from . import params as _cp

# this module's cached machine code embeds the law kernels and the slot numbers
# generated from the parameter declarations: recompile when they change
_jit.cache_depends_on(__file__, _ck.__file__, _irl.__file__, _iac.__file__, _cp.__file__,
                      _lp.__file__)

from .._jit import njit  # noqa: E402  (after the dependency registration)
from .._kdata import Layout  # noqa: E402
from .._params import common_slots, islots, option_codes, slots  # noqa: E402
from .irl_kernels import LEARN_ACTOR_CRITIC, LEARN_IAC, learner_update  # noqa: E402
from .kernels import (BASIS_FEATURES, BASIS_GRAD_SIGMA, COMP_COMMAND,  # noqa: E402
                      COMP_DERIVATIVES, COMP_PROJECT, SURF_AGITSMC, basis_eval,
                      comp_boundary, compensation_eval, fault_apply, learner_law,
                      qppc_beta, qppc_transform, surface_eval)

__all__ = [
    "surface_calc", "controller_calc", "controller_integrate", "faults_calc",
    "actuator_saturate", "actuator_scale", "actuators_limit", "actuators_windup",
    "controller_antiwindup", "mass_times", "minv_entry",
    "CW_ROWS", "CX_ROWS", "CTRL_OK", "CTRL_QPPC_DOMAIN", "CTRL_SURFACE_DOMAIN",
]

# ==================================================================== kernel data
# Every component's segment of the engine's arenas (``KernelData``, mmctl._kdata),
# its slots named here, next to the kernels that read them. The component classes
# build the segments (``kernel_data()``); nothing outside this module, the fused
# simulation step (mmctl.sim.kernels) and the component's class reads a slot. The
# slots of declared parameters are generated from the declarations
# (mmctl._params.slots: the float segment is pack_params(params), in declaration
# order); the others (codes, derived sizes, rows) by a Layout (mmctl._kdata): their
# order declared once, as names, read by name.
#
# QPPC (mmctl.control.qppc.QPPC):            float [beta0, beta_inf, Ta, edge margin
#                                            (0: stop at the domain edge)]
QP_BETA0, QP_BETA_INF, QP_TA, QP_EDGE = slots(_cp.QPPCParams)("beta0", "beta_inf", "Ta",
                                                             "edge_margin")
# surface (mmctl.control.surfaces):          float [the kind's parameters, see
#                                            surface_eval], int [kind, uses QPPC,
#                                            acts on QPPC's Z]
ISF_KIND, ISF_USES_QPPC, ISF_CASE_QPPC = Layout("surface int", ("kind", "uses_qppc", "case_qppc"))(
    "kind", "uses_qppc", "case_qppc")
# basis (mmctl.control.basis):               float [eps, scale, powers (K)], int [kind, K]
BS_EPS, BS_SCALE, BS_POW = Layout("basis float", ("eps", "scale", "powers"))("eps", "scale",
                                                                         "powers")
IBS_KIND, IBS_K = Layout("basis int", ("kind", "K"))("kind", "K")
# learner (mmctl.control.learners):          float [lam, p0, R, (pa), ...: the kind's
#                                            declared parameters], int [law, learner
#                                            kind (-1: none), weight offset of the
#                                            policy, K, n_weights]
_LEARNERS = (_lp.CNNODPParams, _lp.ActorCriticParams, _lp.IdentifierActorCriticParams)
LR_LAM, LR_P0, LR_R = common_slots(_LEARNERS, "lam", "p0", "R")
LR_PA = common_slots(_LEARNERS[1:], "pa")[0]            # actor-critic kinds only
#: the identifier-actor-critic's segment is its kernel vector (iac_kernels.P_*: its
#: declared parameters, then the step tolerance) and its Kf identifier powers; its
#: memory is (diag (1, m, D_SIZE), unused, ist, [fst | ref (m)])
LR_IAC = 0
ILR_LAW, ILR_KIND, ILR_OFF, ILR_K, ILR_KW = Layout(
    "learner int", ("law", "kind", "offset", "K", "n_weights"))("law", "kind", "offset", "K",
                                                                "n_weights")
# compensator (mmctl.control.compensation):  float [k11, k12, k21, k22, floor, ν, δ], int [enabled]
CP_K11, CP_K12, CP_K21, CP_K22, CP_FLOOR, CP_NU, CP_DZ = slots(_cp.FaultCompensationParams)(
    "k11", "k12", "k21", "k22", "boundary_floor", "rate_bound", "deadzone")
(ICP_ENABLED,) = islots(_cp.FaultCompensationParams)("enabled")
# controller (mmctl.control.controller):     int [effort: 0 torque, 1 acceleration]
(ICT_EFFORT,) = Layout("controller int", ("effort",))("effort")
# feed-forward (mmctl.control.feedforward):  its own kernels and slots (IFF_LAW, FF_*)
# actuators (mmctl.control.actuators):        int [saturate, anti-windup, mode];
#                                            float [limit (m)]
#                                            then [law (AC_LAW_*: off, clamp, scale)]
IAC_SATURATE, IAC_ANTIWINDUP, IAC_MODE = islots(_cp.ActuatorParams)("saturate", "antiwindup",
                                                                   "mode")
IAC_LAW = islots(_cp.ActuatorParams).size
AC_MODE_CLAMP, AC_MODE_SCALE = option_codes(_cp.ActuatorParams, "mode")("clamp", "scale")
AC_LAWS = Layout("actuator laws", ("off",) + _cp.ACTUATOR_MODES)
AC_LAW_OFF, AC_LAW_CLAMP, AC_LAW_SCALE = AC_LAWS("off", "clamp", "scale")
AC_LIMIT = 0
# faults (mmctl.control.faults.ActuatorFaults): int [count]; float per fault
#                                            [Phi, bias, amp, omega, onset, mask (m)]
FT_PHI, FT_BIAS, FT_AMP, FT_OMEGA, FT_ONSET, FT_MASK = Layout(
    "fault float", ("Phi", "bias", "amp", "omega", "onset", "mask"))(
    "Phi", "bias", "amp", "omega", "onset", "mask")

# The controller's workspace W (rows, m): its outputs (public, read by the engine
# for logging and the command) and its scratch rows.
CW = Layout("controller workspace", (
    "E", "Edot", "e", "Z", "Zdot", "r", "rr", "rho", "ones", "sigma", "F", "sdot", "dsdq",
    "tau_h", "effort", "tau_g", "alpha", "g1dot", "g2dot"))
(CW_E, CW_EDOT, CW_E_VEL, CW_Z, CW_ZDOT, CW_R, CW_RR, CW_RHO, CW_ONES, CW_SIGMA, CW_F,
 CW_SDOT, CW_DSDQ, CW_TAUH, CW_EFFORT, CW_TAUG, CW_ALPHA, CW_G1D, CW_G2D) = CW(
    "E", "Edot", "e", "Z", "Zdot", "r", "rr", "rho", "ones", "sigma", "F", "sdot", "dsdq",
    "tau_h", "effort", "tau_g", "alpha", "g1dot", "g2dot")
CW_ROWS = CW.size
# The controller's state rows (integrated and projected by
# controller_integrate): the surface integral, γ̂1, γ̂2
CX = Layout("controller states", ("surface", "gamma1", "gamma2"))
CX_SURF, CX_G1, CX_G2 = CX("surface", "gamma1", "gamma2")
CX_ROWS = CX.size
# The learner's memory TH (4, m, max(K, n_weights, 1)): θ̂, θ̂̇, φ, ∂φ/∂σ
TH_THETA, TH_THETA_DOT, TH_PHI, TH_GRAD = Layout(
    "learner memory", ("theta", "theta_dot", "phi", "grad"))("theta", "theta_dot", "phi", "grad")

# controller_calc return codes
CTRL_OK, CTRL_QPPC_DOMAIN, CTRL_SURFACE_DOMAIN = Layout(
    "controller codes", ("ok", "qppc_domain", "surface_domain"))("ok", "qppc_domain",
                                                                 "surface_domain")


@njit
def surface_calc(seg, iseg, E, Edot, e, ones, Ht, Z, Zdot, r, state, env, rho, out):
    """The sliding surface from its kernel data: fills ``rho`` (the Case-1 bound: the
    QPPC envelope, or inf when the case acts on Z, A-7) and calls surface_eval on the
    error pair the surface acts on (raw (E, Ė, 1) or QPPC's (Z, Ż, r))."""
    kind = iseg[ISF_KIND]
    on_z = iseg[ISF_CASE_QPPC] != 0
    rv = math.inf if on_z else env
    for j in range(rho.shape[0]):
        rho[j] = rv
    if kind != SURF_AGITSMC and on_z:                # act on (Z, Ż), ∂Ż/∂q̇ = r
        return surface_eval(kind, seg, Z, Zdot, e, r, Ht, Z, Zdot, r, state, rho, out)
    return surface_eval(kind, seg, E, Edot, e, ones, Ht, Z, Zdot, r, state, rho, out)


@njit
def controller_calc(t, qp, sfs, sfi, bss, bsi, lrs, lri, cps, cpi, cti, q, dq, qhat, qhat_dot,
                    v, Ht, X, XD, W, TH, ring, wd, ist, fst):
    """One control step of :class:`mmctl.control.controller.FormationController` on
    flat joints: errors (eqs. 10-11), QPPC (eqs. 13-19), the sliding surface
    (eqs. 20-21 or a comparison case), the critic basis, the learner's law (eq. 32)
    and update (eqs. 34-35, recorded), the fault compensation (eqs. 37-42).

    Segments: ``qp`` QPPC, ``sfs/sfi`` surface, ``bss/bsi`` basis, ``lrs/lri`` learner,
    ``cps/cpi`` compensator, ``cti`` the controller's effort reading. ``X``/``XD`` the
    controller's state rows (CX_*) and their derivatives, ``W`` its workspace (CW_*),
    ``TH`` the learner's θ̂, θ̂̇, φ, ∇φ, ``ring, wd, ist, fst`` its IRL window.
    Returns (code, first offending flat index, β, envelope)."""
    m = q.shape[0]
    E = W[CW_E]
    Edot = W[CW_EDOT]
    ee = W[CW_E_VEL]
    for j in range(m):
        E[j] = q[j] - qhat[j]                                  # eq. 10
        Edot[j] = dq[j] - qhat_dot[j]
        ee[j] = dq[j] - v[j]                                   # eq. 11
    beta, bd, _, env = qppc_beta(t, qp[QP_BETA0], qp[QP_BETA_INF], qp[QP_TA])
    if sfi[ISF_USES_QPPC] != 0:
        bad = qppc_transform(E, Edot, beta, bd, W[CW_Z], W[CW_ZDOT], W[CW_R], W[CW_RR],
                             qp[QP_EDGE])
        if bad >= 0:
            return CTRL_QPPC_DOMAIN, bad, beta, env
    bad = surface_calc(sfs, sfi, E, Edot, ee, W[CW_ONES], Ht, W[CW_Z], W[CW_ZDOT], W[CW_R],
                       X[CX_SURF], env, W[CW_RHO], W[CW_SIGMA:CW_SIGMA + 4])
    if bad >= 0:
        return CTRL_SURFACE_DOMAIN, bad, beta, env
    sigma = W[CW_SIGMA]
    F = W[CW_F]
    dsdq = W[CW_DSDQ]
    for j in range(m):
        XD[CX_SURF, j] = W[CW_SDOT, j]
    theta = TH[TH_THETA]
    phi = TH[TH_PHI]
    grad = TH[TH_GRAD]
    K = lri[ILR_K]
    learn = lri[ILR_KIND]
    if learn >= 0:
        K_b = bsi[IBS_K]
        basis_eval(bsi[IBS_KIND], bss[BS_EPS], bss[BS_POW:BS_POW + K_b], bss[BS_SCALE], q, dq,
                   qhat, qhat_dot, sigma, dsdq, phi, grad, BASIS_FEATURES | BASIS_GRAD_SIGMA)
    tau_h = W[CW_TAUH]
    eff = W[CW_EFFORT]
    if cti[ICT_EFFORT] == 0:                                   # N = σ² + R τ²
        learner_law(lri[ILR_LAW], lrs[LR_LAM], lrs[LR_R], sigma, F, grad, theta, lri[ILR_OFF],
                    K, tau_h)
        for j in range(m):
            eff[j] = tau_h[j]
    else:                                                      # N = σ² + R (Ht τ)²
        learner_law(lri[ILR_LAW], lrs[LR_LAM], lrs[LR_R], sigma, dsdq, grad, theta,
                    lri[ILR_OFF], K, eff)
        for j in range(m):
            tau_h[j] = eff[j] / Ht[j]
    tau_g = W[CW_TAUG]
    if cpi[ICP_ENABLED] != 0:
        bnd = comp_boundary(t, cps[CP_K22], cps[CP_FLOOR])
        compensation_eval(COMP_COMMAND, tau_h, sigma, F, W[CW_ALPHA], X[CX_G1], X[CX_G2], bnd,
                          cps[CP_K11], cps[CP_K12], cps[CP_K21], W[CW_TAUG:CW_TAUG + 2])
        compensation_eval(COMP_DERIVATIVES, tau_h, sigma, F, W[CW_ALPHA], X[CX_G1], X[CX_G2],
                          bnd, cps[CP_K11], cps[CP_K12], cps[CP_K21], XD[CX_G1:CX_G1 + 2],
                          cps[CP_NU], cps[CP_DZ])
    else:
        for j in range(m):
            tau_g[j] = tau_h[j]
            W[CW_ALPHA, j] = tau_h[j]
            XD[CX_G1, j] = 0.0
            XD[CX_G2, j] = 0.0
    if learn == LEARN_IAC:                                     # identifier, critic, actor
        gain = F if cti[ICT_EFFORT] == 0 else dsdq
        pe = LR_IAC + _iac.P_SIZE
        _iac.iac_update(t, sigma, eff, gain, phi[:, :K], grad[:, :K], theta, lrs[LR_IAC:pe],
                        lrs[pe:], ist, fst[0:_iac.FS_SIZE], fst[_iac.FS_SIZE:_iac.FS_SIZE + m],
                        ring[0], TH[TH_THETA_DOT])
    elif learn >= 0:                                           # eqs. 34-35 (records)
        pa = lrs[LR_PA] if learn == LEARN_ACTOR_CRITIC else 0.0
        learner_update(learn, t, sigma, eff, phi, theta, ring, wd, ist, fst,
                       lrs[LR_P0], pa, TH[TH_THETA_DOT])
    return CTRL_OK, -1, beta, env


@njit
def controller_integrate(dt, X, XD, TH, KW, out2):
    """Explicit Euler of the controller's states (surface integral, θ̂, γ̂1, γ̂2), then
    γ̂ projected onto >= 0 (see FaultCompensator.project). ``out2`` (2, m) scratch."""
    m = X.shape[1]
    theta = TH[TH_THETA]
    theta_dot = TH[TH_THETA_DOT]
    for j in range(m):
        X[CX_SURF, j] = X[CX_SURF, j] + dt * XD[CX_SURF, j]
        for c in range(KW):
            theta[j, c] = theta[j, c] + dt * theta_dot[j, c]
        out2[0, j] = X[CX_G1, j] + dt * XD[CX_G1, j]
        out2[1, j] = X[CX_G2, j] + dt * XD[CX_G2, j]
    compensation_eval(COMP_PROJECT, out2[0], out2[0], out2[0], out2[0], out2[0], out2[1],
                      0.0, 0.0, 0.0, 0.0, X[CX_G1:CX_G1 + 2])


@njit
def faults_calc(seg, iseg, t, tau):
    """Every actuator fault of the set in turn (eq. 4), in place on ``tau`` (m,)."""
    m = tau.shape[0]
    stride = FT_MASK + m
    for f in range(iseg[0]):
        o = f * stride
        fault_apply(t, seg[o + FT_PHI], seg[o + FT_BIAS], seg[o + FT_AMP], seg[o + FT_OMEGA],
                    seg[o + FT_ONSET], seg[o + FT_MASK:o + stride], tau, tau)


@njit
def actuator_saturate(seg, iseg, tau, sat):
    """Actuator effort limits (``[actuators] saturate``), in place on the commanded
    torque ``tau`` (m,): τ = clamp(τ, −limit, +limit); ``sat[j]`` = +1 / −1 where the
    joint saturated at the upper / lower bound, else 0. Returns the number saturated."""
    m = tau.shape[0]
    count = 0
    for j in range(m):
        lim = seg[AC_LIMIT + j]
        x = tau[j]
        if x > lim:
            tau[j] = lim
            sat[j] = 1.0
            count += 1
        elif x < -lim:
            tau[j] = -lim
            sat[j] = -1.0
            count += 1
        else:
            sat[j] = 0.0
    return count


@njit
def actuator_scale(seg, tau, ff, N, sat):
    """Direction-preserving effort limits (``[actuators] mode = "scale"``), in place
    on the commanded torque ``tau`` (m,) = feedback + ``ff`` (the feed-forward row):
    per arm, the feedback part is scaled by the largest α in [0, 1] that brings every
    joint within its limit, τ = ff + α (τ − ff), so that the arm's acceleration
    command keeps its direction (a per-joint clamp turns it, and the coupling of a
    clamped joint drives its neighbours, R-7). A joint whose feed-forward alone
    exceeds its limit is left out of α and clamped. ``sat[j]`` = the sign of the cut
    feedback on every joint of a scaled arm, ±1 on a clamped joint, else 0. Returns
    the number of such joints."""
    m = tau.shape[0]
    n = m // N
    count = 0
    for i in range(n):
        alpha = 1.0
        for a in range(N):
            j = i * N + a
            lim = seg[AC_LIMIT + j]
            x = tau[j]
            if -lim <= x <= lim or not (-lim < ff[j] < lim):
                continue
            fb = x - ff[j]
            aj = ((lim if fb > 0.0 else -lim) - ff[j]) / fb
            if aj < alpha:
                alpha = aj
        for a in range(N):
            j = i * N + a
            lim = seg[AC_LIMIT + j]
            fb = tau[j] - ff[j]
            sat[j] = 0.0
            if alpha < 1.0 and fb != 0.0:
                tau[j] = ff[j] + alpha * fb
                sat[j] = 1.0 if fb > 0.0 else -1.0
            if tau[j] > lim:
                tau[j] = lim
                sat[j] = 1.0
            elif tau[j] < -lim:
                tau[j] = -lim
                sat[j] = -1.0
            if sat[j] != 0.0:
                count += 1
    return count


@njit
def controller_antiwindup(sat, XD, TH, KW):
    """Conditional integration on the saturated joints (``sat[j]`` = ±1, the side):
    the adaptive gains γ̂1, γ̂2 may only decrease (a larger gain pushes the command
    further into the bound), the surface integral s is frozen when its rate pushes
    τ further into the bound (τh falls with s: ∂τh/∂s = −λ F b3/R < 0, so the
    rate ṡ with sign(ṡ) = −sat is frozen), and the learner's θ̂ is frozen."""
    m = sat.shape[0]
    theta_dot = TH[TH_THETA_DOT]
    for j in range(m):
        sj = sat[j]
        if sj == 0.0:
            continue
        if XD[CX_SURF, j] * sj < 0.0:
            XD[CX_SURF, j] = 0.0
        if XD[CX_G1, j] > 0.0:
            XD[CX_G1, j] = 0.0
        if XD[CX_G2, j] > 0.0:
            XD[CX_G2, j] = 0.0
        for c in range(KW):
            theta_dot[j, c] = 0.0


@njit
def minv_entry(Minv, j, jb, a, b, N):
    """M⁻¹ entry (j, jb) of one arm (flat indices j = i N + a, jb = i N + b) from the
    upper triangle: ``Minv`` is the dense (nv, nv) matrix or the stacked blocks (nv, N)."""
    if Minv.shape[1] == N:                                      # per-arm blocks
        if b >= a:
            return Minv[j, b]
        return Minv[jb, a]
    if jb >= j:
        return Minv[j, jb]
    return Minv[jb, j]


@njit
def actuators_limit(seg, iseg, tau_u, ff, N, sat, tau_c):
    """The actuators' effort limits by their own law (``IAC_LAW``: off, clamp, scale;
    R-7, R-12): ``tau_c`` = the limited command ``tau_u`` (m,) (``ff``: its
    feed-forward part, kept by the scale law), ``sat`` the saturation side. Returns
    the number of limited joints (0 when off)."""
    for j in range(tau_c.shape[0]):
        tau_c[j] = tau_u[j]
    law = iseg[IAC_LAW]
    if law == AC_LAW_CLAMP:
        return actuator_saturate(seg, iseg, tau_c, sat)
    if law == AC_LAW_SCALE:
        return actuator_scale(seg, tau_c, ff, N, sat)
    return 0


@njit
def actuators_windup(iseg, sat, nsat, XD, TH, KW):
    """The actuators' anti-windup (``[actuators] antiwindup``): the controller's
    conditional integration (:func:`controller_antiwindup`) on the limited joints."""
    if nsat > 0 and iseg[IAC_ANTIWINDUP] != 0:
        controller_antiwindup(sat, XD, TH, KW)


@njit
def mass_times(Minv_block, u, out, A):
    """out = M u for one arm, solving M⁻¹ out = u (M⁻¹ the arm's (N, N) block from
    Pinocchio, symmetric positive definite) by Cholesky in the scratch ``A`` (N, N)."""
    N = u.shape[0]
    for a in range(N):
        for b in range(N):
            A[a, b] = Minv_block[a, b]
    for a in range(N):                                 # A = L Lᵀ (lower, in place)
        s = A[a, a]
        for c in range(a):
            s -= A[a, c] * A[a, c]
        d = math.sqrt(s)
        A[a, a] = d
        for b in range(a + 1, N):
            s = A[b, a]
            for c in range(a):
                s -= A[b, c] * A[a, c]
            A[b, a] = s / d
    for a in range(N):                                 # L y = u
        s = u[a]
        for c in range(a):
            s -= A[a, c] * out[c]
        out[a] = s / A[a, a]
    for a in range(N - 1, -1, -1):                     # Lᵀ x = y
        s = out[a]
        for c in range(a + 1, N):
            s -= A[c, a] * out[c]
        out[a] = s / A[a, a]
