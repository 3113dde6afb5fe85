"""The controller's step on the engine's arenas: everything but the plant.

:func:`control_output` computes one period's command from the measured q, q̇ and the
nominal model's M⁻¹(q): the leader and the distributed observer's rates (eqs. 6-8),
the input gain Ht (eq. 3: the diagonal of M⁻¹, or 1 for the computed-torque loop;
:func:`mmctl.control.feedforward.feedforward_ht`), the controller (QPPC, sliding
surface, basis, learner, fault compensation:
:func:`mmctl.control.step_kernels.controller_calc`), the disturbance observer's
correction u − â (R-11, :func:`mmctl.control.disturbance_observer.dob_correct`), the
feed-forward (:func:`mmctl.control.feedforward.feedforward_apply`: none, + the
gravity / nonlinear row from Pinocchio, or the computed-torque law M u + C q̇ + G,
R-1/R-6), the effort limits and the anti-windup
(:func:`mmctl.control.step_kernels.actuators_limit`, ``actuators_windup``: R-7,
R-12) and the disturbance observer's rate (``dob_advance``). Each of these is a
component's kernel called unconditionally on its own segment; it selects its own
law (a no-op law when the component is off) from its own int segment. :func:`control_advance` then integrates the controller's own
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
from ..control import feedforward as _ff
from ..control import iac_kernels as _iac
from ..control import irl_kernels as _irl
from ..control import kernels as _ck
from ..control import step_kernels as _cs
from ..multiagent import kernels as _mk
from . import layout as _layout

# this module's machine code embeds the kernels below: recompile when any changes
_jit.cache_depends_on(__file__, _cs.__file__, _ck.__file__, _irl.__file__, _mk.__file__,
                      _iac.__file__, _dob.__file__, _ff.__file__, _layout.__file__, _jit.__file__)

from .._jit import njit, view  # noqa: E402  (after the dependency registration)
from ..control.disturbance_observer import (dob_advance, dob_correct,  # noqa: E402
                                            dob_integrate)
from ..control.feedforward import feedforward_apply, feedforward_ht  # noqa: E402
from ..control.step_kernels import (actuators_limit, actuators_windup,  # noqa: E402
                                    controller_calc, controller_integrate)
from ..control.step_kernels import minv_entry as _minv  # noqa: E402,F401 (sim.kernels)
from ..multiagent.kernels import leader_calc, observer_step  # noqa: E402
from .layout import (BAD_INPUT, C_ACT, C_BASIS, C_COMP, C_CTRL, C_DOB,  # noqa: E402
                     C_FF, C_LEADER, C_LEARNER, C_OBSERVER, C_QPPC, C_SURFACE, H_BAD,
                     H_KW, H_N, H_NJ, H_STEPS, H_TABLE, I_BETA, I_ENV, I_LEADER,
                     NON_FINITE, OK, P_DT, QPPC_DOMAIN, S_AHAT, S_FF, S_HT, S_SAT,
                     S_SCRATCH, S_TAUC, S_TAUU, S_TSAT, S_UEFF, SURFACE_DOMAIN, X_CTRL,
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
def leader_view(S, N):
    """The leader signal (4, N: q_L, v_0, h_0, ḣ_0) in the scratch rows of ``S``."""
    return view(S[S_SCRATCH], (4, N))       # the rows are contiguous: their first 4N


@njit
def control_output(k, P, IP, Minv, X, XD, S, W, TH, ring, wd, ist, fst, nbr):
    """The command of period k (t = k dt) into ``S[S_TAUC]`` (after the effort limits,
    before any actuator fault), the controller's state rates into ``XD`` / ``TH``, the
    leader signal into the scratch rows of ``S``. ``nbr``: the neighbours' observer
    states of a per-agent controller (``observer_agent_calc``), (0, N) otherwise. Returns (code, β, envelope); on a
    domain error ``IP[H_BAD]`` holds the flat index. ``S[S_TAUA]`` is left as scratch.

    A sequence of component calls, each on its own segment, each selecting its own
    law from its own data (no branch here on a component's kind or flags): leader,
    observer, the feed-forward's input gain Ht, the controller, the disturbance
    observer's correction, the feed-forward's command, the actuators' limits and
    anti-windup, the disturbance observer's rate."""
    n = IP[H_N]
    N = IP[H_NJ]
    dt = P[P_DT]
    t = k * dt
    q = X[X_Q]
    dq = X[X_DQ]
    Ht = S[S_HT]
    ffi = _iseg(IP, C_FF)

    # ---- leader and observer (eqs. 6-8)
    lead = leader_view(S, N)
    leader_calc(_seg(P, IP, C_LEADER), t, lead)
    observer_step(_seg(P, IP, C_OBSERVER), _iseg(IP, C_OBSERVER),
                  view(X[X_OBS], (n, N)), view(X[X_OBS + 1], (n, N)),
                  view(X[X_OBS + 2], (n, N)), nbr, lead, view(XD[X_OBS], (n, N)),
                  view(XD[X_OBS + 1], (n, N)), view(XD[X_OBS + 2], (n, N)))
    feedforward_ht(ffi, Minv, Ht, n, N)                         # eq. 3 diagonal, or 1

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

    # ---- command: disturbance-observer correction, feed-forward, effort limits
    dobs = _seg(P, IP, C_DOB)
    dobi = _iseg(IP, C_DOB)
    dob_correct(dobs, dobi, X[X_DOB], dq, W[_cs.CW_TAUG], S[S_AHAT], S[S_UEFF])
    feedforward_apply(ffi, Minv, S[S_UEFF], S[S_FF], S[S_TAUU], n, N)
    sat = S[S_SAT]
    aci = _iseg(IP, C_ACT)
    nsat = actuators_limit(_seg(P, IP, C_ACT), aci, S[S_TAUU], S[S_FF], N, sat,
                           S[S_TAUC])
    actuators_windup(aci, sat, nsat, XD[X_CTRL:X_CTRL + _cs.CX_ROWS], TH, IP[H_KW])
    dob_advance(dobs, dobi, Minv, S[S_TAUU], S[S_TAUC], nsat, S[S_AHAT], S[S_UEFF],
                XD[X_DOB], n, N)
    if nsat > 0 and k < IP[H_STEPS]:                            # the saturated time
        tsat = S[S_TSAT]
        for j in range(n * N):
            if sat[j] != 0.0:
                tsat[j] += dt
    return OK, beta, env


@njit
def control_advance(P, IP, X, XD, S, TH):
    """Integrate the controller's states over one period (explicit Euler): the
    observer's q̂, v, h, the disturbance observer's z (its own law), and
    (``controller_integrate``) the surface integral, θ̂ and the projected γ̂1, γ̂2."""
    m = IP[H_N] * IP[H_NJ]
    dt = P[P_DT]
    for r in range(X_OBS, X_OBS + 3):
        xr = X[r]
        dr = XD[r]
        for j in range(m):
            xr[j] = xr[j] + dt * dr[j]
    dob_integrate(_iseg(IP, C_DOB), dt, X[X_DOB], XD[X_DOB])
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
    lead = view(S[S_SCRATCH], (4 * N,))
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
