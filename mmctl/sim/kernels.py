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
from ..control import feedforward as _ff
from ..control import iac_kernels as _iac
from ..control import irl_kernels as _irl
from ..control import kernels as _ck
from ..control import step_kernels as _cs
from ..multiagent import kernels as _mk
from . import controller_kernels as _ctk
from . import layout as _layout
from . import network_kernels as _nk

# this module's cached machine code embeds the kernels below (the composed control step
# and, through it, the law kernels): recompile when any of them changes
_jit.cache_depends_on(__file__, _cs.__file__, _ck.__file__, _irl.__file__, _mk.__file__,
                      _iac.__file__, _dob.__file__, _ff.__file__, _ctk.__file__,
                      _layout.__file__, _nk.__file__)

from .._jit import njit, view  # noqa: E402  (after the dependency registration)
from ..control.step_kernels import faults_calc  # noqa: E402
from ..multiagent.kernels import leader_calc  # noqa: E402
from .controller_kernels import (_iseg, _minv, _seg, control_advance,  # noqa: E402
                                 control_output, leader_view)
from .network_kernels import (NI_ACTIVE, SI_ACTIVE, SX_TAU, network_step,  # noqa: E402
                              sensors_measure, sensors_restore, sensors_swap)

from .layout import *  # noqa: E402,F401,F403  (the arena layout, named once)
from .layout import (BLK_W, BLK_X, LOG_BLOCK, LOG_ROW, P_TA,  # noqa: E402
                     C_DIST, C_FAULTS, DS_AMP,
                     DS_OMEGA, DS_ONSET, H_KW, H_KWLOG, H_LI, H_LOG_EVERY, H_ML,
                     H_PLANT_EULER, H_SIZE, H_STEPS, N_LOGGED, NON_FINITE, OK, P_DT,
                     S_G, S_IAE, S_ISV, S_ISVFB, S_ITAE, S_MAXE, S_MAXTRK, S_PDTAU,
                     S_PEAK, S_PEAKTA, S_PTAU, S_REV, S_TAUA, S_TAUC, S_TAUF,
                     X_CTRL, X_DQ, X_OBS, X_Q)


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
def formation_step(k, P, IP, ddq0, Minv, X, XD, S, W, TH, ring, wd, ist, fst, nbr, LOG,
                   NETF, NETI, NRING, SENF, SENI, SENX):
    """One engine step k (t = k dt); returns OK or an error code (IP[H_BAD]: the flat
    index for the domain errors). Leaves the states at step k+1 (unless k is the last
    step or an error occurred before the integration).

    The controller step (:func:`~mmctl.sim.controller_kernels.control_output`, then
    :func:`~mmctl.sim.controller_kernels.control_advance`: the kernels
    :class:`~mmctl.sim.io_controller.Controller` runs) around the plant step (actuator
    faults, semi-implicit Euler), the log and the metrics. Issue 20 (each skipped when
    its section is absent): the network moves the observers' messages and the leader's
    signal to the pinned followers first
    (:func:`~mmctl.sim.network_kernels.network_step`: ``nbr`` then holds what each
    receiver holds, read by the observer's OBS_NETWORK law), and the controller sees
    the sensors' q, q̇ of step k (measured before the call, rows ``SX_QM``, ``SX_DQM``
    of ``SENX``: :func:`~mmctl.sim.network_kernels.sensors_measure`; ``Minv`` is then
    the nominal model's M⁻¹ at the measured q) while the plant, the log and the metrics
    keep the true ones; the step then leaves the plant's total torque τ_applied + Γ − G
    in ``SENX[SX_TAU]`` for :func:`plant_step_measured`."""
    n = IP[H_N]
    N = IP[H_NJ]
    m = n * N
    dt = P[P_DT]
    t = k * dt
    q = X[X_Q]
    dq = X[X_DQ]

    # ---- the network: every receiver's held messages of step k (issue 20)
    if NETI[NI_ACTIVE] != 0:                                    # (the leader's signal of
        lead = leader_view(S, N)                                # step k for its edges)
        leader_calc(_seg(P, IP, C_LEADER), t, lead)
        network_step(k, NETF, NETI, NRING, view(X[X_OBS], (n, N)),
                     view(X[X_OBS + 1], (n, N)), lead, nbr)
    sensed = SENI[SI_ACTIVE] != 0
    if sensed:                                                  # the controller's q, q̇
        sensors_swap(SENX, q, dq)

    # ---- the controller: the command of this period (after the effort limits)
    code, beta, env = control_output(k, P, IP, Minv, X, XD, S, W, TH, ring, wd, ist, fst,
                                     nbr)
    if sensed:                                                  # the plant's true state
        sensors_restore(SENX, q, dq)
    if code != OK:
        return code
    lead = leader_view(S, N)
    tau_g = W[_cs.CW_TAUG]
    tau_c = S[S_TAUC]
    tau_a = S[S_TAUA]

    # ---- the plant's actuators: faults (eq. 4)
    for j in range(m):
        tau_a[j] = tau_c[j]
    faults_calc(_seg(P, IP, C_FAULTS), _iseg(IP, C_FAULTS), t, tau_a)

    # ---- full-rate extremes, every step including the last: max |E| and max |q − q_L|
    #      after Ta, peak |τ_cmd| over the run and after Ta (metrics of arms not logged)
    Ta = P[P_TA]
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
        for c in range(N_LOGGED):                               # layout.LOG_FIELDS
            blk = LOG_BLOCK[c]
            if blk == BLK_X:
                src = X[LOG_ROW[c]]
            elif blk == BLK_W:
                src = W[LOG_ROW[c]]
            else:
                src = S[LOG_ROW[c]]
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
    control_advance(P, IP, X, XD, S, TH)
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
    if sensed:                                                  # the plant's torque of
        tot = SENX[SX_TAU]                                      # this step (ABA's input)
        for j in range(m):
            tot[j] = tau_a[j] + tf[j]
    disturbance_calc(_seg(P, IP, C_DIST), (k + 1) * dt, tf)
    for j in range(m):
        tf[j] -= G[j]
    return OK


@njit
def plant_step_measured(k, dt, ddq, q, dq, SENF, SENI, SENX):
    """The plant's step of the engine with ``[sensors]`` (the fused step having left it
    alone): semi-implicit Euler from ``ddq`` = ABA(q, q̇, τ_applied + Γ − G) at the true
    state (eqs. 1-2), then the measurement of step k + 1 into ``SENX`` (the next
    controller step's q_m, q̇_m, from which the engine evaluates the nominal model).
    Returns OK or NON_FINITE (q or q̇)."""
    m = q.shape[0]
    finite = True
    for j in range(m):
        dq[j] = dq[j] + dt * ddq[j]
        q[j] = q[j] + dt * dq[j]
        if not (math.isfinite(q[j]) and math.isfinite(dq[j])):
            finite = False
    if not finite:
        return NON_FINITE
    sensors_measure(k + 1, dt, SENF, SENI, SENX, q, dq)
    return OK
