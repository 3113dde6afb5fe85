"""Numba kernels of the identifier-actor-critic learner (:mod:`mmctl.control.iac`).

One kernel, :func:`iac_update`, evaluates the identifier, the Bellman error, the
least-squares critic and the actor of one control step for all m = n*N joints and
writes θ̂̇; the control law is :func:`mmctl.control.kernels.learner_law` with the actor
weights (``off = K``), called by the caller, not here (this module calls no kernel of
another file; its parameter slots are generated from the declaration in
:mod:`mmctl.control.learner_params`, registered with ``_jit.cache_depends_on``).

Conventions as in :mod:`mmctl.control.kernels`: joints flattened (j = i*N + s),
per-joint rows of 2-D arrays, outputs into caller-provided arrays, no allocation.

θ̂ layout per joint (``nw = 2K + K² + Kf + 2``, offsets :func:`theta_offsets`)::

    [0, K)            Ŵc    critic weights   (Ĉ = λσ² + Ŵcᵀφ)
    [K, 2K)           Ŵa    actor weights    (τh = −(1/R)(λFσ + ½F∇φᵀŴa))
    [2K, 2K+K²)       G     Γ − γ0 I, the critic's least-squares gain, row-major
    [OW, OW+Kf)       ŵf    identifier weights (f̂_NN = ŵfᵀψ(σ̂))
    OS = OW+Kf        σ̂ − σ_ref  identifier state, offset from the owned reference ref
    OS+1              ν     RISE integral state

Parameter vector ``prm`` (layout P_*), owned integer state ``ist`` (IS_*), owned float
state ``fst`` (FS_*), owned per-joint reference ``ref`` (m,) (σ̂ = ref + θ̂[OS]; set so
that σ̂ = σ at the identifier's (re)start), and the per-joint diagnostics ``diag`` (m, D_SIZE).
"""
from __future__ import annotations

import math

import numpy as np

from .. import _jit
from . import learner_params as _lp

# the P_* slots are generated from the declaration: recompile when it changes
_jit.cache_depends_on(__file__, _lp.__file__)

from .._jit import njit  # noqa: E402  (after the dependency registration)
from .._kdata import Layout  # noqa: E402
from .._params import pack_params, slots  # noqa: E402
from .learner_params import IdentifierActorCriticParams  # noqa: E402

__all__ = ["iac_update", "iac_reset", "new_iac_state", "theta_offsets", "n_weights",
           "P_SIZE", "IS_SIZE", "FS_SIZE", "D_SIZE", "D_DELTA", "D_FHAT", "D_SIGDOT",
           "D_MU", "D_FNN"]

# parameter vector: the declared float parameters of IdentifierActorCriticParams in
# declaration order (mmctl._params.pack_params), then the step tolerance
_P = slots(IdentifierActorCriticParams)
(P_LAM, P_Q, P_R, P_W, P_ETA_C, P_NU, P_BETA, P_GMAX, P_GAMMA0, P_ETA_A1, P_ETA_A2,
 P_K_ID, P_ALPHA_ID, P_GAMMA_ID, P_BETA1_ID, P_ETA_F, P_ID_SCALE) = _P(
    "lam", "Q", "R", "w", "p0", "nu", "beta", "gamma_max", "gamma0", "pa_grad", "pa",
    "k_id", "alpha_id", "gamma_id", "beta1_id", "eta_f", "id_scale")
P_TOL = _P.size
P_SIZE = _P.size + 1               # then the Kf identifier powers


def kernel_vector(params, dt: float) -> np.ndarray:
    """The kernel's parameter vector (layout ``P_*``) of an
    :class:`~mmctl.control.learner_params.IdentifierActorCriticParams` at step ``dt``."""
    return np.concatenate([pack_params(params), [1e-6 * dt]])


# integer state: capture the reference at the next call; number of calls so far
_IS = Layout("IAC int state", ("armed", "calls"))
IS_ARMED, IS_CALLS = _IS("armed", "calls")
IS_SIZE = _IS.size
# float state: time of the last call
FS_LAST_T = 0
FS_SIZE = 1
# diagnostics per joint: Bellman error δ, drift estimate f̂ = f̂_NN + μ, σ̂̇, μ, f̂_NN
_D = Layout("IAC diagnostics", ("delta", "fhat", "sigdot", "mu", "fnn"))
D_DELTA, D_FHAT, D_SIGDOT, D_MU, D_FNN = _D("delta", "fhat", "sigdot", "mu", "fnn")
D_SIZE = _D.size


def n_weights(K: int, Kf: int) -> int:
    """Length of θ̂ per joint: 2K + K² + Kf + 2."""
    return 2 * K + K * K + Kf + 2


def theta_offsets(K: int, Kf: int) -> dict:
    """Offsets of the θ̂ blocks (see the module docstring)."""
    OG = 2 * K
    OW = OG + K * K
    OS = OW + Kf
    return {"Wc": 0, "Wa": K, "G": OG, "wf": OW, "sigma_hat": OS, "nu": OS + 1}


@njit
def iac_reset(ist, fst):
    """Re-arm the identifier: the next call sets σ̂ := σ (ref = σ − θ̂[OS])."""
    ist[IS_ARMED] = 1
    ist[IS_CALLS] = 0
    fst[FS_LAST_T] = -math.inf


@njit
def iac_update(t, sigma, tau, F, phi, grad, theta, prm, powers, ist, fst, ref, diag, out):
    """θ̂̇ of the identifier-actor-critic into ``out`` (m, nw); δ, f̂, σ̂̇, μ, f̂_NN into
    ``diag``. ``tau`` is the effort the learner's cost weighs (τh, or u_h = Ht τh) and
    ``F`` the matching input gain (F, or ∂σ/∂q̇), exactly as given to ``learner_law``.

    Identifier (RISE-type dynamic NN of Bhasin et al. 2013, per joint, ψ_k = (σ̂/s)^p_k)::

        σ̂ = σ_ref + θ̂[OS],   σ̃ = σ − σ̂,   μ = k σ̃ + ν
        f̂ = ŵfᵀψ(σ̂) + μ,   σ̂̇ = F τ + f̂
        ν̇ = (k α + γ) σ̃ + β1 sgn(σ̃),   ŵ̇f = ηf ψ(σ̂) σ̃

    Bellman error (continuous-time, discounted, with the identifier's σ̂̇)::

        δ = Qσ² + Rτ² + (2λσ + Ŵcᵀ∇φ) σ̂̇ − w (λσ² + Ŵcᵀφ),   ω = ∇φ σ̂̇ − w φ

    Critic (normalised least squares with bounded forgetting), Γ = γ0 I + G::

        Ŵ̇c = −ηc Γω δ / (1 + ν ωᵀΓω)
        Ġ  = ηc (β' Γ − Γωωᵀ Γ / (1 + ν ωᵀΓω)),   β' = β while tr Γ ≤ K Γmax, else 0

    Actor (gradient of δ²/2 in Ŵa through τ, plus the pull toward the critic)::

        Ŵ̇a = −ηa1 (F²/(2R)) ∇φ ∇φᵀ(Ŵa − Ŵc) δ / √(1 + ωᵀω) − ηa2 (Ŵa − Ŵc)

    The identifier state is stored as its offset from ``ref`` (σ_ref). A call earlier
    than the last one by more than tol (a new run) or the first call after
    :func:`iac_reset` sets ``ref = σ − θ̂[OS]``, i.e. σ̂ := σ (the identifier starts at
    the measured state, σ̃(0) = 0, so the RISE offset −kσ̃(0) of the published μ is 0).
    """
    m = sigma.shape[0]
    K = phi.shape[1]
    Kf = powers.shape[0]
    OG = 2 * K
    OW = OG + K * K
    OS = OW + Kf
    tol = prm[P_TOL]
    if t < fst[FS_LAST_T] - tol:
        ist[IS_ARMED] = 1
    if ist[IS_ARMED] != 0:                            # σ̂ := σ (the measured state)
        for j in range(m):
            ref[j] = sigma[j] - theta[j, OS]
        ist[IS_ARMED] = 0
    fst[FS_LAST_T] = t
    ist[IS_CALLS] += 1
    lam = prm[P_LAM]
    Q = prm[P_Q]
    R = prm[P_R]
    w = prm[P_W]
    eta_c = prm[P_ETA_C]
    nu_c = prm[P_NU]
    beta = prm[P_BETA]
    gcap = prm[P_GMAX] * K
    g0 = prm[P_GAMMA0]
    eta_a1 = prm[P_ETA_A1]
    eta_a2 = prm[P_ETA_A2]
    k_id = prm[P_K_ID]
    k_nu = k_id * prm[P_ALPHA_ID] + prm[P_GAMMA_ID]
    beta1 = prm[P_BETA1_ID]
    eta_f = prm[P_ETA_F]
    iscale = 1.0 / prm[P_ID_SCALE]
    for j in range(m):
        s = sigma[j]
        u = tau[j]
        # ---- identifier
        sh = ref[j] + theta[j, OS]                    # σ̂
        x = sh * iscale
        st = s - sh                                   # σ̃
        fnn = 0.0
        for i in range(Kf):
            fnn += theta[j, OW + i] * x ** powers[i]
        mu = k_id * st + theta[j, OS + 1]
        fh = fnn + mu
        sdot = F[j] * u + fh                          # σ̂̇
        sg = 1.0 if st > 0.0 else (-1.0 if st < 0.0 else 0.0)
        out[j, OS] = sdot
        out[j, OS + 1] = k_nu * st + beta1 * sg
        es = eta_f * st
        for i in range(Kf):
            out[j, OW + i] = es * x ** powers[i]
        # ---- Bellman error
        cval = 0.0
        cgrad = 0.0
        for k in range(K):
            cval += theta[j, k] * phi[j, k]
            cgrad += theta[j, k] * grad[j, k]
        cval += lam * (s * s)
        cgrad += 2.0 * lam * s
        delta = Q * (s * s) + R * (u * u) + cgrad * sdot - w * cval
        # ---- critic: ω (in out[j, K:2K] as scratch), g = Γω (in out[j, :K])
        for k in range(K):
            out[j, K + k] = grad[j, k] * sdot - w * phi[j, k]
        tr = 0.0
        for a in range(K):
            acc = g0 * out[j, K + a]
            for b in range(K):
                acc += theta[j, OG + a * K + b] * out[j, K + b]
            out[j, a] = acc
            tr += theta[j, OG + a * K + a]
        wgw = 0.0
        ww = 0.0
        for k in range(K):
            wgw += out[j, K + k] * out[j, k]
            ww += out[j, K + k] * out[j, K + k]
        den = 1.0 + nu_c * wgw
        c2 = eta_c / den
        c1 = eta_c * beta if (K * g0 + tr) <= gcap else 0.0
        for a in range(K):
            ga = c2 * out[j, a]
            for b in range(K):
                gam = theta[j, OG + a * K + b]
                if a == b:
                    gam += g0
                out[j, OG + a * K + b] = c1 * gam - ga * out[j, b]
        # ---- actor: ∇φᵀ(Ŵa − Ŵc)
        dd = 0.0
        for k in range(K):
            dd += grad[j, k] * (theta[j, K + k] - theta[j, k])
        ca = -eta_a1 * (F[j] * F[j]) / (2.0 * R) * dd * delta / math.sqrt(1.0 + ww)
        cd = -c2 * delta
        for k in range(K):
            out[j, k] = cd * out[j, k]                # Ŵ̇c (overwrites g)
            out[j, K + k] = ca * grad[j, k] - eta_a2 * (theta[j, K + k] - theta[j, k])
        diag[j, D_DELTA] = delta
        diag[j, D_FHAT] = fh
        diag[j, D_SIGDOT] = sdot
        diag[j, D_MU] = mu
        diag[j, D_FNN] = fnn


def new_iac_state(m: int, K: int, Kf: int, params: np.ndarray, powers: np.ndarray):
    """Allocate the owned arrays (prm, powers, ist, fst, ref, diag) for m joints."""
    prm = np.ascontiguousarray(params, dtype=np.float64)
    pw = np.ascontiguousarray(powers, dtype=np.float64)
    if prm.shape != (P_SIZE,) or pw.shape != (Kf,):
        raise ValueError("new_iac_state: parameter vector or powers of the wrong size")
    ist = np.zeros(IS_SIZE, dtype=np.int64)
    fst = np.zeros(FS_SIZE)
    ref = np.zeros(m)
    diag = np.zeros((m, D_SIZE))
    iac_reset(ist, fst)
    return prm, pw, ist, fst, ref, diag
