"""The fused simulation step: one numba call per engine step.

:func:`formation_step` does everything of one fixed step of the engine
(:mod:`mmctl.sim.engine`) except the Pinocchio calls: given q̈_free = ABA(q, q̇, Γ(t) − G)
and M⁻¹(q) (both from Pinocchio) it evaluates the leader and the observer (eqs. 6-8),
the controller (:func:`mmctl.control.step_kernels.controller_calc`: QPPC, sliding surface,
basis, learner, fault compensation), the feed-forward, the actuator faults (eq. 4),
logs, accumulates the metrics and integrates every state (semi-implicit Euler; the
plant's q̈ = q̈_free + M⁻¹ τ_applied, ABA being affine in τ; or, for RK4 and for a
``[plant]`` model, everything but the plant, which the engine then integrates).
Issue 14: with the inverse-dynamics feed-forward the controller sees Ht = 1 and the
command is M(q) u + C q̇ + G (M u by :func:`~mmctl.control.step_kernels.mass_times` on the
arm's M⁻¹ block), minus the disturbance observer's â when it is on (``C_DOB``, R-11:
:mod:`mmctl.control.disturbance_observer`); the actuators' segment (``C_ACT``) limits
the command at the effort limits, per joint or by scaling each arm's feedback (R-12),
and the controller's :func:`~mmctl.control.step_kernels.controller_antiwindup`
freezes its integrators on the limited joints.

Data. Every component hands the engine a :class:`~mmctl._kdata.KernelData` segment
(its parameters, named by slot constants next to its own kernel). The engine's plan
(:mod:`mmctl.sim.plan`) concatenates them into the arenas ``P`` (float) and ``IP``
(int) and writes, per component, where its segment starts (the table at
``IP[H_TABLE:]``, components ``C_*``); this step passes each component its own slices
and never reads inside one. The engine's own layout is named here:

* ``X`` / ``XD`` (rows, m): the integrated states and their derivatives, rows
  ``X_Q, X_DQ`` (plant), ``X_OBS`` .. +3 (observer q̂, v, h), ``X_CTRL`` .. +3 (the
  controller's rows, :data:`mmctl.control.step_kernels.CX_ROWS`), ``X_DOB`` (the
  disturbance observer's z, R-11);
* ``S`` (rows, m): the engine's signals ``S_*`` (Ht, commands, the free torque,
  metric accumulators, the actuators' saturation side and saturated time, the
  observer's â and the model's acceleration of the sent command u_eff);
* ``W``: the controller's workspace (rows ``CW_*``), ``TH, ring, wd, ist, fst``: the
  learner's memory, both owned by the controller's kernel data;
* ``LOG`` (samples, width): t, β, envelope, q_L, v_0, h_0 (N each), then the 13 logged
  per-joint fields of the logged joints (``IP`` holds their flat indices), then θ̂.

Numba types a literal argument (``3``, ``True``) as ``Literal[...]`` and would compile
the callee a second time for it: constants are passed as module attributes.
"""
from __future__ import annotations

import math

from .. import _jit
from ..control import disturbance_observer as _dob
from ..control import iac_kernels as _iac
from ..control import irl_kernels as _irl
from ..control import kernels as _ck
from ..control import step_kernels as _cs
from ..multiagent import kernels as _mk

# this module's cached machine code embeds the kernels below (the composed control step
# and, through it, the law kernels): recompile when any of them changes
_jit.cache_depends_on(__file__, _cs.__file__, _ck.__file__, _irl.__file__, _mk.__file__,
                      _iac.__file__, _dob.__file__)

from .._jit import njit  # noqa: E402  (after the dependency registration)
from ..control.step_kernels import (actuator_saturate, actuator_scale,  # noqa: E402
                                    controller_antiwindup,
                                    controller_calc, controller_integrate, faults_calc,
                                    mass_times)
import numpy as np  # noqa: E402
from ..control.disturbance_observer import dob_estimate, dob_rate  # noqa: E402
from ..multiagent.kernels import leader_calc, observer_calc  # noqa: E402

# ---- the components whose segments the plan places (table at IP[H_TABLE:])
(C_LEADER, C_OBSERVER, C_QPPC, C_SURFACE, C_BASIS, C_LEARNER, C_COMP, C_CTRL, C_FAULTS,
 C_DIST, C_FF, C_ACT, C_DOB) = range(13)
N_COMPONENTS = 13
# ---- IP header
(H_N, H_NJ, H_STEPS, H_LOG_EVERY, H_LI, H_BAD, H_PLANT_EULER, H_ML, H_KW, H_LOGIDX,
 H_KWLOG) = range(11)
H_TABLE = 11
H_SIZE = H_TABLE + 4 * N_COMPONENTS          # then the logged joints' flat indices
# ---- P header
P_DT = 0
P_HEAD = 1
# ---- rows of X / XD
X_Q, X_DQ, X_OBS, X_CTRL = 0, 1, 2, 5
X_DOB = X_CTRL + _cs.CX_ROWS                  # the disturbance observer's z
X_ROWS = X_DOB + 1
# ---- rows of S
(S_HT, S_TAUC, S_TAUA, S_FF, S_TAUF, S_G, S_IAE, S_ITAE, S_ISV, S_ISVFB, S_REV, S_PTAU,
 S_PDTAU, S_MAXE, S_MAXTRK, S_PEAK, S_PEAKTA, S_SAT, S_TSAT, S_AHAT, S_UEFF,
 S_SCRATCH) = range(22)
S_ROWS = S_SCRATCH + 4                        # scratch: the leader signal (4 N <= 4 m), then 2 rows
# ---- disturbance segment (mmctl.sim.disturbance.Disturbance): [omega, onset, amp (m), bias (m)]
DS_OMEGA, DS_ONSET, DS_AMP = range(3)
#: logged per-joint fields, in the results order (mmctl.sim.engine.LOG_KEYS_NN):
#: q, dq, qhat, v, h, E, e, sigma, tau_h, tau_cmd, tau_applied, gamma1, gamma2
N_LOGGED = 13

# return codes
OK, QPPC_DOMAIN, SURFACE_DOMAIN, NON_FINITE = 0, 1, 2, 3


@njit
def disturbance(t, amplitude, omega, bias, onset, phase, out):
    """Γ(t) = amplitude sin(omega t + phase) + bias for t >= onset, else 0 (eq. 1,
    Table 3: phase 0); flat over arms and joints (the arm selection is zeros in
    amplitude and bias). ``phase = 0`` gives exactly sin(omega t) (x + 0.0 = x)."""
    if t < onset:
        for j in range(out.shape[0]):
            out[j] = 0.0
        return
    s = math.sin(omega * t + phase)
    for j in range(out.shape[0]):
        out[j] = amplitude[j] * s + bias[j]


@njit
def disturbance_calc(seg, t, out):
    """Γ(t) from the disturbance's kernel-data segment into ``out`` (m,); the segment
    is ``[omega, onset, amplitude (m), bias (m), phase]`` (the phase last)."""
    m = out.shape[0]
    disturbance(t, seg[DS_AMP:DS_AMP + m], seg[DS_OMEGA], seg[DS_AMP + m:DS_AMP + 2 * m],
                seg[DS_ONSET], seg[DS_AMP + 2 * m], out)


@njit
def _seg(P, IP, c):
    o = IP[H_TABLE + 4 * c]
    return P[o:o + IP[H_TABLE + 4 * c + 1]]


@njit
def _iseg(IP, c):
    o = IP[H_TABLE + 4 * c + 2]
    return IP[o:o + IP[H_TABLE + 4 * c + 3]]


@njit
def _minv(Minv, j, jb, a, b, N):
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
def formation_step(k, P, IP, ddq0, Minv, X, XD, S, W, TH, ring, wd, ist, fst, LOG):
    """One engine step k (t = k dt); returns OK or an error code (IP[H_BAD]: the flat
    index for the domain errors). Leaves the states at step k+1 (unless k is the last
    step or an error occurred before the integration)."""
    n = IP[H_N]
    N = IP[H_NJ]
    m = n * N
    dt = P[P_DT]
    t = k * dt
    q = X[X_Q]
    dq = X[X_DQ]
    Ht = S[S_HT]
    ffi = _iseg(IP, C_FF)
    ff_id = ffi[_cs.IFF_ACTIVE] != 0 and ffi[_cs.IFF_KIND] == _cs.FF_INVERSE_DYNAMICS

    # ---- leader and observer (eqs. 6-8)
    lead = S[S_SCRATCH:S_SCRATCH + 4].reshape(-1)[0:4 * N].reshape((4, N))
    leader_calc(_seg(P, IP, C_LEADER), t, lead)
    observer_calc(_seg(P, IP, C_OBSERVER), _iseg(IP, C_OBSERVER),
                  X[X_OBS].reshape((n, N)), X[X_OBS + 1].reshape((n, N)),
                  X[X_OBS + 2].reshape((n, N)), lead, XD[X_OBS].reshape((n, N)),
                  XD[X_OBS + 1].reshape((n, N)), XD[X_OBS + 2].reshape((n, N)))
    if ff_id:                                                   # computed torque: the
        for j in range(m):                                      # stack designs q̈
            Ht[j] = 1.0
    else:
        for i in range(n):
            for a in range(N):
                j = i * N + a
                Ht[j] = _minv(Minv, j, j, a, a, N)              # eq. 3 diagonal

    # ---- the controller (QPPC, surface, basis, learner, compensation)
    code, bad, beta, env = controller_calc(
        t, _seg(P, IP, C_QPPC), _seg(P, IP, C_SURFACE), _iseg(IP, C_SURFACE),
        _seg(P, IP, C_BASIS), _iseg(IP, C_BASIS), _seg(P, IP, C_LEARNER),
        _iseg(IP, C_LEARNER), _seg(P, IP, C_COMP), _iseg(IP, C_COMP), _iseg(IP, C_CTRL),
        q, dq, X[X_OBS], XD[X_OBS], X[X_OBS + 1], Ht, X[X_CTRL:X_CTRL + _cs.CX_ROWS],
        XD[X_CTRL:X_CTRL + _cs.CX_ROWS], W, TH, ring, wd, ist, fst)
    if code != _cs.CTRL_OK:
        IP[H_BAD] = bad
        return QPPC_DOMAIN if code == _cs.CTRL_QPPC_DOMAIN else SURFACE_DOMAIN
    tau_g = W[_cs.CW_TAUG]

    # ---- command (+ feed-forward), actuator faults (eq. 4)
    tau_c = S[S_TAUC]
    tau_a = S[S_TAUA]
    dob_on = ff_id and _iseg(IP, C_DOB)[_dob.IDOB_ACTIVE] != 0
    if ff_id:                                                   # τ = M(q) u + C q̇ + G
        u = tau_g
        if dob_on:                                              # u − â
            ahat = S[S_AHAT]
            u = S[S_UEFF]
            dob_estimate(_seg(P, IP, C_DOB), X[X_DOB], dq, ahat)
            for j in range(m):
                u[j] = tau_g[j] - ahat[j]
        blk = np.empty((N, N))
        scr = np.empty((N, N))
        for i in range(n):
            for a in range(N):
                for b in range(N):
                    blk[a, b] = _minv(Minv, i * N + a, i * N + b, a, b, N)
            mass_times(blk, u[i * N:(i + 1) * N], tau_c[i * N:(i + 1) * N], scr)
        for j in range(m):
            tau_c[j] += S[S_FF, j]
    elif ffi[_cs.IFF_ACTIVE] != 0:
        for j in range(m):
            tau_c[j] = tau_g[j] + S[S_FF, j]
    else:
        for j in range(m):
            tau_c[j] = tau_g[j]
    aci = _iseg(IP, C_ACT)
    if aci[_cs.IAC_SATURATE] != 0:                              # effort limits
        sat = S[S_SAT]
        if dob_on:                                              # the unclamped command
            for j in range(m):
                tau_a[j] = tau_c[j]
        if aci[_cs.IAC_MODE] == _cs.AC_MODE_SCALE:
            nsat = actuator_scale(_seg(P, IP, C_ACT), tau_c, S[S_FF], N, sat)
        else:
            nsat = actuator_saturate(_seg(P, IP, C_ACT), aci, tau_c, sat)
        if nsat > 0:
            if dob_on:                                          # u_eff += M⁻¹ (τ_clamped − τ)
                u = S[S_UEFF]
                for i in range(n):
                    for a in range(N):
                        j = i * N + a
                        acc = 0.0
                        for b in range(N):
                            jb = i * N + b
                            acc += _minv(Minv, j, jb, a, b, N) * (tau_c[jb] - tau_a[jb])
                        u[j] += acc
            if aci[_cs.IAC_ANTIWINDUP] != 0:
                controller_antiwindup(sat, XD[X_CTRL:X_CTRL + _cs.CX_ROWS], TH, IP[H_KW])
            if k < IP[H_STEPS]:
                for j in range(m):
                    if sat[j] != 0.0:
                        S[S_TSAT, j] += dt
    for j in range(m):
        tau_a[j] = tau_c[j]
    faults_calc(_seg(P, IP, C_FAULTS), _iseg(IP, C_FAULTS), t, tau_a)
    if dob_on:                                                  # ż = −K (â + u_eff)
        dob_rate(_seg(P, IP, C_DOB), S[S_AHAT], S[S_UEFF], XD[X_DOB])

    # ---- full-rate extremes, every step including the last: max |E| and max |q − q_L|
    #      after Ta, peak |τ_cmd| over the run and after Ta (metrics of arms not logged)
    Ta = _seg(P, IP, C_QPPC)[_cs.QP_TA]
    E = W[_cs.CW_E]
    after = t >= Ta
    for i in range(n):
        for a in range(N):
            j = i * N + a
            at = abs(tau_c[j])
            if at > S[S_PEAK, j] or at != at:
                S[S_PEAK, j] = at
            if after:
                if at > S[S_PEAKTA, j] or at != at:
                    S[S_PEAKTA, j] = at
                ae = abs(E[j])
                if ae > S[S_MAXE, j] or ae != ae:
                    S[S_MAXE, j] = ae
                tr = abs(q[j] - lead[0, a])
                if tr > S[S_MAXTRK, j] or tr != tr:
                    S[S_MAXTRK, j] = tr

    # ---- log
    KW = IP[H_KW]
    theta = TH[_cs.TH_THETA]
    if k % IP[H_LOG_EVERY] == 0:
        li = k // IP[H_LOG_EVERY]
        row = LOG[li]
        row[0] = t
        row[1] = beta
        row[2] = env
        for c in range(3):
            for s in range(N):
                row[3 + c * N + s] = lead[c, s]
        ml = IP[H_ML]
        idx = IP[H_SIZE:H_SIZE + ml]
        base = 3 + 3 * N
        for c in range(N_LOGGED):
            if c < 5:
                src = X[c]                                      # q, dq, qhat, v, h
            elif c == 5:
                src = W[_cs.CW_E]
            elif c == 6:
                src = W[_cs.CW_E_VEL]
            elif c == 7:
                src = W[_cs.CW_SIGMA]
            elif c == 8:
                src = W[_cs.CW_TAUH]
            elif c == 9:
                src = tau_c
            elif c == 10:
                src = tau_a
            else:
                src = X[X_CTRL + _cs.CX_G1 + (c - 11)]
            for p in range(ml):
                row[base + c * ml + p] = src[idx[p]]
        base += N_LOGGED * ml
        KL = IP[H_KWLOG]                                        # the logged θ̂ columns
        for p in range(ml):
            j = idx[p]
            for c in range(KL):
                row[base + p * KL + c] = theta[j, c]
        IP[H_LI] = li + 1
    if k == IP[H_STEPS]:
        return OK

    # ---- full-rate metrics (rectangle rule on the held step)
    iae = S[S_IAE]
    itae = S[S_ITAE]
    isv = S[S_ISV]
    isvfb = S[S_ISVFB]
    rev = S[S_REV]
    ptau = S[S_PTAU]
    pdtau = S[S_PDTAU]
    for j in range(m):
        aE = abs(E[j])
        iae[j] += aE * dt
        itae[j] += t * aE * dt
        isv[j] += tau_c[j] * tau_c[j] * dt
        isvfb[j] += tau_g[j] * tau_g[j] * dt
        if k > 0:
            dtau = tau_c[j] - ptau[j]
            if t >= Ta and dtau * pdtau[j] < 0.0:
                rev[j] += 1.0
            pdtau[j] = dtau
        ptau[j] = tau_c[j]

    # ---- integrate: the plant (semi-implicit Euler, q̈ = q̈_free + M⁻¹ τ_applied, per
    #      arm block; or left to the engine's RK4), then the observer and controller
    if IP[H_PLANT_EULER] != 0:
        for i in range(n):
            for a in range(N):
                j = i * N + a
                acc = ddq0[j]
                for b in range(N):
                    jb = i * N + b
                    acc += _minv(Minv, j, jb, a, b, N) * tau_a[jb]
                dq[j] = dq[j] + dt * acc
                q[j] = q[j] + dt * dq[j]
    for r in range(X_OBS, X_OBS + 3):
        xr = X[r]
        dr = XD[r]
        for j in range(m):
            xr[j] = xr[j] + dt * dr[j]
    if dob_on:
        xr = X[X_DOB]
        dr = XD[X_DOB]
        for j in range(m):
            xr[j] = xr[j] + dt * dr[j]
    controller_integrate(dt, X[X_CTRL:X_CTRL + _cs.CX_ROWS], XD[X_CTRL:X_CTRL + _cs.CX_ROWS],
                         TH, KW, S[S_SCRATCH + 2:S_SCRATCH + 4])
    sigma = W[_cs.CW_SIGMA]
    g1 = X[X_CTRL + _cs.CX_G1]
    g2 = X[X_CTRL + _cs.CX_G2]
    finite = True
    for j in range(m):
        if not (math.isfinite(q[j]) and math.isfinite(dq[j]) and math.isfinite(g1[j])
                and math.isfinite(g2[j]) and math.isfinite(sigma[j])):
            finite = False
        for c in range(KW):
            if not math.isfinite(theta[j, c]):
                finite = False
    if not finite:
        return NON_FINITE

    # ---- the free torque Γ(t + dt) − G of the next step's ABA
    tf = S[S_TAUF]
    G = S[S_G]
    disturbance_calc(_seg(P, IP, C_DIST), (k + 1) * dt, tf)
    for j in range(m):
        tf[j] -= G[j]
    return OK
