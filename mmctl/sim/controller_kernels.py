"""The controller's step on the engine's arenas: everything but the plant.

:func:`control_output` computes one period's command from the measured q, q̇ and the
nominal model's M⁻¹(q): the leader and the distributed observer's rates (eqs. 6-8),
the diagonal Ht of M⁻¹ (eq. 3), the controller (QPPC, sliding surface, basis, learner,
fault compensation: :func:`mmctl.control.step_kernels.controller_calc`), the
feed-forward (gravity / nonlinear rows from Pinocchio, or the computed-torque law
M u + C q̇ + G with the disturbance observer's â, R-6/R-11), the effort limits and the
anti-windup (R-7, R-12). :func:`control_advance` then integrates the controller's own
states over the period (observer, disturbance observer, surface integral, θ̂, γ̂1, γ̂2:
explicit Euler, γ̂ projected onto >= 0).

Two clients call these same kernels:

* :func:`controller_update`, the compiled body of
  :meth:`mmctl.sim.io_controller.Controller.update` (measurements in, torques out);
* :func:`mmctl.sim.kernels.formation_step`, the engine's fused step, which adds the
  plant (actuator faults, semi-implicit Euler), the log and the metrics between the two.

The arena layout (``X_*``, ``S_*``, ``H_*``, ``C_*``) is named in :mod:`mmctl.sim.layout`.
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
from . import layout as _layout

# this module's machine code embeds the kernels below: recompile when any changes
_jit.cache_depends_on(__file__, _cs.__file__, _ck.__file__, _irl.__file__, _mk.__file__,
                      _iac.__file__, _dob.__file__, _layout.__file__)

from .._jit import njit  # noqa: E402  (after the dependency registration)
import numpy as np  # noqa: E402
from ..control.disturbance_observer import dob_estimate, dob_rate  # noqa: E402
from ..control.step_kernels import (actuator_saturate, actuator_scale,  # noqa: E402
                                    controller_antiwindup, controller_calc,
                                    controller_integrate, mass_times)
from ..multiagent.kernels import leader_calc, observer_step  # noqa: E402
from .layout import (BAD_INPUT, C_ACT, C_BASIS, C_COMP, C_CTRL, C_DOB,  # noqa: E402
                     C_FF, C_LEADER, C_LEARNER, C_OBSERVER, C_QPPC, C_SURFACE, H_BAD,
                     H_KW, H_N, H_NJ, H_STEPS, H_TABLE, I_BETA, I_ENV, I_LEADER,
                     NON_FINITE, OK, P_DT, QPPC_DOMAIN, S_AHAT, S_FF, S_HT, S_SAT,
                     S_SCRATCH, S_TAUA, S_TAUC, S_TSAT, S_UEFF, SURFACE_DOMAIN, X_CTRL,
                     X_DOB, X_DQ, X_OBS, X_Q)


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
def leader_view(S, N):
    """The leader signal (4, N: q_L, v_0, h_0, ḣ_0) in the scratch rows of ``S``."""
    return S[S_SCRATCH:S_SCRATCH + 4].reshape(-1)[0:4 * N].reshape((4, N))


@njit
def _dob_on(IP):
    ffi = _iseg(IP, C_FF)
    ff_id = ffi[_cs.IFF_ACTIVE] != 0 and ffi[_cs.IFF_KIND] == _cs.FF_INVERSE_DYNAMICS
    return ff_id and _iseg(IP, C_DOB)[_dob.IDOB_ACTIVE] != 0


@njit
def control_output(k, P, IP, Minv, X, XD, S, W, TH, ring, wd, ist, fst, nbr):
    """The command of period k (t = k dt) into ``S[S_TAUC]`` (after the effort limits,
    before any actuator fault), the controller's state rates into ``XD`` / ``TH``, the
    leader signal into the scratch rows of ``S``. ``nbr``: the neighbours' observer
    states of a per-agent controller (``observer_agent_calc``), (0, N) otherwise. Returns (code, β, envelope); on a
    domain error ``IP[H_BAD]`` holds the flat index. ``S[S_TAUA]`` is left as scratch."""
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
    lead = leader_view(S, N)
    leader_calc(_seg(P, IP, C_LEADER), t, lead)
    observer_step(_seg(P, IP, C_OBSERVER), _iseg(IP, C_OBSERVER),
                  X[X_OBS].reshape((n, N)), X[X_OBS + 1].reshape((n, N)),
                  X[X_OBS + 2].reshape((n, N)), nbr, lead, XD[X_OBS].reshape((n, N)),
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
        return (QPPC_DOMAIN if code == _cs.CTRL_QPPC_DOMAIN else SURFACE_DOMAIN), beta, env
    tau_g = W[_cs.CW_TAUG]

    # ---- command (+ feed-forward), effort limits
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
    if dob_on:                                                  # ż = −K (â + u_eff)
        dob_rate(_seg(P, IP, C_DOB), S[S_AHAT], S[S_UEFF], XD[X_DOB])
    return OK, beta, env


@njit
def control_advance(P, IP, X, XD, S, TH):
    """Integrate the controller's states over one period (explicit Euler): the
    observer's q̂, v, h, the disturbance observer's z, and (``controller_integrate``)
    the surface integral, θ̂ and the projected γ̂1, γ̂2."""
    m = IP[H_N] * IP[H_NJ]
    dt = P[P_DT]
    for r in range(X_OBS, X_OBS + 3):
        xr = X[r]
        dr = XD[r]
        for j in range(m):
            xr[j] = xr[j] + dt * dr[j]
    if _dob_on(IP):
        xr = X[X_DOB]
        dr = XD[X_DOB]
        for j in range(m):
            xr[j] = xr[j] + dt * dr[j]
    controller_integrate(dt, X[X_CTRL:X_CTRL + _cs.CX_ROWS], XD[X_CTRL:X_CTRL + _cs.CX_ROWS],
                         TH, IP[H_KW], S[S_SCRATCH + 2:S_SCRATCH + 4])


@njit
def controller_finite(IP, X, W, TH):
    """Whether the controller's σ, γ̂1, γ̂2 and θ̂ are all finite."""
    m = IP[H_N] * IP[H_NJ]
    KW = IP[H_KW]
    sigma = W[_cs.CW_SIGMA]
    g1 = X[X_CTRL + _cs.CX_G1]
    g2 = X[X_CTRL + _cs.CX_G2]
    theta = TH[_cs.TH_THETA]
    for j in range(m):
        if not (math.isfinite(g1[j]) and math.isfinite(g2[j]) and math.isfinite(sigma[j])):
            return False
        for c in range(KW):
            if not math.isfinite(theta[j, c]):
                return False
    return True


@njit
def controller_update(k, P, IP, Minv, q, dq, X, XD, S, W, TH, ring, wd, ist, fst, nbr, info):
    """One call of :meth:`mmctl.sim.io_controller.Controller.update`: the measured
    ``q, dq`` (flat, m) in, the command of period k in ``S[S_TAUC]``, the controller's
    states advanced to period k + 1. ``info`` receives β, the envelope and the leader
    signal of period k (``I_*``). Returns OK, a domain code (``IP[H_BAD]``: the flat
    index), BAD_INPUT (a non-finite measurement; ``IP[H_BAD]``: its index, + m for q̇)
    or NON_FINITE (a controller state went non-finite)."""
    m = IP[H_N] * IP[H_NJ]
    N = IP[H_NJ]
    xq = X[X_Q]
    xdq = X[X_DQ]
    for j in range(m):
        if not math.isfinite(q[j]):
            IP[H_BAD] = j
            return BAD_INPUT
        if not math.isfinite(dq[j]):
            IP[H_BAD] = m + j
            return BAD_INPUT
    for j in range(m):
        xq[j] = q[j]
        xdq[j] = dq[j]
    code, beta, env = control_output(k, P, IP, Minv, X, XD, S, W, TH, ring, wd, ist, fst,
                                     nbr)
    info[I_BETA] = beta
    info[I_ENV] = env
    if code != OK:
        return code
    lead = S[S_SCRATCH:S_SCRATCH + 4].reshape(-1)
    for c in range(4 * N):
        info[I_LEADER + c] = lead[c]
    control_advance(P, IP, X, XD, S, TH)
    tau_c = S[S_TAUC]
    for j in range(m):
        if not math.isfinite(tau_c[j]):
            return NON_FINITE
    if not controller_finite(IP, X, W, TH):
        return NON_FINITE
    return OK
