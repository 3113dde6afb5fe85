"""Identifier-actor-critic learner (mmctl.control.iac, A-12).

Oracles: (a) the analytic discounted Riccati value on the scalar plant of
tests/test_learners.py (σ̇ = aσ + Fτ, cost ∫e^{−wt}(σ² + τ²), C* = Pσ², P the positive
root of F²P² + (w − 2a)P − 1 = 0), learned on-policy with the same σ resets; (b) a
plant with a known drift f that the identifier must recover; finite differences of the
Bellman error for the critic and actor gradients and an independent numpy evaluation of
every law; (c) the (7, 2) interface inside a FormationController.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from mmctl.control.basis import BasisInputs, PaperBasis, SigmaBasis
from mmctl.control.compensation import FaultCompensationParams, FaultCompensator
from mmctl.control.controller import FormationController
from mmctl.control.iac import IdentifierActorCritic, IdentifierActorCriticParams, iac_flops
from mmctl.control.learners import CNNODPParams
from mmctl.control.qppc import QPPC, QPPCParams
from mmctl.control.surfaces import make_surface
from mmctl.errors import ParameterError

from scalar_plant import A, DT, FS, SIG0, T_RESET, W, riccati_P  # noqa: F401


@functools.lru_cache(maxsize=None)
def _run(T: float, lam: float = 0.0):
    """On-policy learning on σ̇ = aσ + Fτ (exact step for the frozen policy), σ reset
    to ±SIG0 every T_RESET s (the identifier re-armed: σ̂ := σ). Returns (critic weight
    history (steps, 3), |δ| 0.5 s after each reset (resets, 3), learner, final θ, max
    |f̂ − aσ| per step)."""
    F = np.array([FS])
    basis = SigmaBasis((2,))
    lr = IdentifierActorCritic(IdentifierActorCriticParams(lam=lam, w=W), F.shape, DT, basis)
    th = lr.initial_theta()
    s = np.full(F.shape, SIG0)
    nsteps, nres, nprobe = int(round(T / DT)), int(round(T_RESET / DT)), int(round(0.5 / DT))
    hist = np.empty((nsteps, 3))
    res, ferr = [], np.empty(nsteps)
    sign = 1.0
    ones = np.ones(F.shape)
    g_ones = basis.grad_sigma(BasisInputs(sigma=ones))
    for k in range(nsteps):
        t = k * DT
        if k and k % nres == 0:
            sign = -sign
            s = np.full(F.shape, sign * SIG0)
            lr.reset_window()
        inp = BasisInputs(sigma=s)
        tau = lr.control(s, F, basis.grad_sigma(inp), th)
        thd = lr.theta_dot(t, s, tau, basis.features(inp), th)
        if k % nres == nprobe:
            res.append(np.abs(lr.residual[0]))
        ferr[k] = np.abs(lr.drift_estimate - A * s).max()
        g = lr.control(ones, F, g_ones, th)                       # τ = g σ
        s = s * np.exp((A + F * g) * DT)
        th = th + DT * thd
        hist[k] = lr.critic_weights(th)[0, :, 0]
    return hist, np.array(res), lr, th, ferr


# ------------------------------------------------------------------ (a) Riccati
def test_critic_converges_to_riccati_value():
    """Same oracle and tolerance (2 %) as the actor-critic test of test_learners.py, same
    horizon (16 s): ACI has no replay and its Bellman error is only as good as the
    identifier's σ̂̇ (it settles ≈ 0.2 % off, the identifier's tracking lag)."""
    hist, res, lr, th, _ = _run(16.0)
    P = riccati_P(A, FS, W)
    np.testing.assert_allclose(hist[-1], P, rtol=0.02)
    err4 = np.abs(hist[int(4 / DT) - 1] - P)
    assert np.all(np.abs(hist[-1] - P) < 0.2 * err4)              # still converging at 4 s
    np.testing.assert_allclose(lr.actor_weights(th)[0, :, 0], P, rtol=0.02)
    assert np.all(res[-1] < 0.05 * res[0])                        # δ falls at a fixed phase
    G = lr.split(th)["Gamma"]
    assert np.all(np.isfinite(G)) and np.all(G[..., 0, 0] > 0)    # the LS gain stays PD


def test_feedback_split_converges_to_P_minus_lambda():
    """Ĉ = λσ² + Ŵcᵀφ (eq. 28): with φ = [σ²] the critic converges to P − λ."""
    lam = 0.3
    hist, _, _, _, _ = _run(16.0, lam=lam)
    np.testing.assert_allclose(hist[-1], riccati_P(A, FS, W) - lam, rtol=0.02)


# --------------------------------------------------------------- (b) identifier
def _identify(f, T=6.0, dt=1e-3, **kw):
    """Open-loop τ = sin(2t + i) on σ̇ = f(σ, t) + Fτ (two RK4 sub-steps under the held τ);
    returns (times, |f̂ − f| per step (steps, 3), |f| per step, learner, θ)."""
    F = np.array([[0.5, 1.0, 2.0]])
    lr = IdentifierActorCritic(IdentifierActorCriticParams(**kw), F.shape, dt, 1)
    th = lr.initial_theta()
    s = np.array([[1.0, -0.5, 0.3]])
    zero = np.zeros(F.shape + (1,))
    n = int(round(T / dt))
    err, mag = np.empty((n, 3)), np.empty((n, 3))
    h = dt / 2
    for k in range(n):
        t = k * dt
        tau = np.sin(2 * t + np.arange(3))[None]
        d = lr.theta_dot(t, s, tau, zero, th, F=F, grad_phi=zero)
        err[k] = np.abs(lr.drift_estimate - f(s, t))[0]
        mag[k] = np.abs(f(s, t))[0]
        np.testing.assert_allclose(lr.sigma_dot_estimate, F * tau + lr.drift_estimate, rtol=1e-12)
        th = th + dt * d
        for i in range(2):
            r = t + i * h
            g = lambda x, r: f(x, r) + F * tau                   # noqa: E731
            k1 = g(s, r)
            k2 = g(s + h / 2 * k1, r + h / 2)
            k3 = g(s + h / 2 * k2, r + h / 2)
            k4 = g(s + h * k3, r + h)
            s = s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.arange(n) * dt, err, mag, lr, th


def test_identifier_recovers_known_drift():
    """f = aσ + 0.5 sin 3t + 0.2σ³ (not in the span of ψ = [1, σ̂]): the drift estimate
    f̂ = ŵfᵀψ + μ follows f (RISE feedback) to within 3 % of max |f| after 2 s, from
    f̂(0) = 0."""
    f = lambda s, t: A * s + 0.5 * math.sin(3 * t) + 0.2 * s ** 3      # noqa: E731
    t, err, mag, lr, th = _identify(f)
    late = t >= 2.0
    assert np.all(err[late].max(axis=0) < 0.03 * mag.max(axis=0))
    assert np.all(err[0] == pytest.approx(mag[0]))                  # starts from f̂ = 0
    # σ̂ tracks σ: the identifier error is tiny once converged
    assert np.all(np.isfinite(th))


def test_identifier_gain_reduces_tracking_error():
    """The tracking lag of the RISE loop ë + kė + (kα + γ)e = ḟ̃ − β1 sgn e: for a slow
    drift the error f − f̂ = ė ≈ f̈/(kα), so 4× k cuts it about 4× (measured 0.25-0.27)."""
    f = lambda s, t: A * s + 0.5 * math.sin(3 * t)                  # noqa: E731
    _, e_lo, _, _, _ = _identify(f, T=4.0, k_id=20.0, beta1_id=0.0)
    t, e_hi, _, _, _ = _identify(f, T=4.0, k_id=80.0, beta1_id=0.0)
    late = t >= 2.0
    assert np.all(e_hi[late].max(axis=0) < 0.35 * e_lo[late].max(axis=0))


def test_identifier_drift_on_the_riccati_run():
    """In the learning run of (a) (f = aσ, σ jumping every 2 s) the drift estimate is
    within 1 % of max |aσ| = 1 by 0.5 s after each jump, at the end."""
    _, _, _, _, ferr = _run(16.0)
    nres = int(round(T_RESET / DT))
    after = np.concatenate([ferr[k + int(0.5 / DT):k + nres] for k in range(0, len(ferr), nres)])
    assert after.max() < 0.01 * abs(A) * SIG0


# ---------------------------------------------------------- laws: independent oracle
def _numpy_update(lr, sigma, tau, F, phi, grad, theta, ref):
    """Independent numpy evaluation of the module docstring's laws."""
    p, K, Kf = lr.params, lr.K, lr.Kf
    o = lr.offsets
    Wc, Wa = theta[..., :K], theta[..., K:2 * K]
    G = theta[..., o["G"]:o["G"] + K * K].reshape(theta.shape[:-1] + (K, K))
    Gam = G + p.gamma0 * np.eye(K)
    wf = theta[..., o["wf"]:o["wf"] + Kf]
    sh = ref + theta[..., o["sigma_hat"]]
    nu = theta[..., o["nu"]]
    st = sigma - sh
    psi = np.stack([(sh / p.id_scale) ** q for q in p.id_powers], axis=-1)
    fnn = np.einsum("...k,...k->...", wf, psi)
    mu = p.k_id * st + nu
    sdot = F * tau + fnn + mu
    C = p.lam * sigma ** 2 + np.einsum("...k,...k->...", Wc, phi)
    dC = 2 * p.lam * sigma + np.einsum("...k,...k->...", Wc, grad)
    delta = p.Q * sigma ** 2 + p.R * tau ** 2 + dC * sdot - p.w * C
    om = grad * sdot[..., None] - p.w * phi
    g = np.einsum("...ab,...b->...a", Gam, om)
    den = 1 + p.nu * np.einsum("...k,...k->...", om, g)
    tr = np.trace(Gam, axis1=-2, axis2=-1)
    beta = np.where(tr <= K * p.gamma_max, p.beta, 0.0)
    dWc = -p.p0 * g * (delta / den)[..., None]
    dG = p.p0 * (beta[..., None, None] * Gam - g[..., :, None] * g[..., None, :] / den[..., None, None])
    d = Wa - Wc
    dd = np.einsum("...k,...k->...", grad, d)
    ww = np.einsum("...k,...k->...", om, om)
    dWa = (-p.pa_grad * F ** 2 / (2 * p.R) * dd * delta / np.sqrt(1 + ww))[..., None] * grad \
        - p.pa * d
    dnu = (p.k_id * p.alpha_id + p.gamma_id) * st + p.beta1_id * np.sign(st)
    dwf = p.eta_f * psi * st[..., None]
    out = np.concatenate([dWc, dWa, dG.reshape(theta.shape[:-1] + (K * K,)), dwf,
                          sdot[..., None], dnu[..., None]], axis=-1)
    return out, delta, fnn + mu


def _random_case(shape=(2, 3), K=3, seed=0, **kw):
    rng = np.random.default_rng(seed)
    lr = IdentifierActorCritic(IdentifierActorCriticParams(**kw), shape, 1e-3, K)
    sigma = rng.normal(size=shape)
    F = rng.uniform(0.2, 2.0, size=shape)
    phi, grad = rng.normal(size=shape + (K,)), rng.normal(size=shape + (K,))
    theta = 0.3 * rng.normal(size=lr.theta_shape)
    o = lr.offsets
    Gs = 0.1 * rng.normal(size=shape + (K, K))
    theta[..., o["G"]:o["G"] + K * K] = (Gs @ np.swapaxes(Gs, -1, -2)).reshape(shape + (K * K,))
    return lr, sigma, F, phi, grad, theta


@pytest.mark.parametrize("kw", [{}, {"lam": 0.7, "w": 0.3, "Q": 2.0, "R": 0.5, "beta": 0.0,
                                     "id_powers": (0, 1, 3), "id_scale": 2.0, "gamma_id": 1.5},
                                {"gamma_max": 1e-3}])
def test_update_matches_independent_formulas(kw):
    lr, sigma, F, phi, grad, theta = _random_case(**kw)
    tau = lr.control(sigma, F, grad, theta)
    Wa = lr.actor_weights(theta)
    np.testing.assert_allclose(tau, -(lr.params.lam * F * sigma
                                      + 0.5 * F * np.einsum("...k,...k->...", grad, Wa)) / lr.params.R,
                               rtol=1e-12)
    d1 = lr.theta_dot(0.0, sigma, tau, phi, theta)        # first call: σ̂ := σ
    ref = lr.identifier_reference
    np.testing.assert_allclose(ref + theta[..., lr.offsets["sigma_hat"]], sigma, rtol=1e-12)
    theta2 = theta.copy()
    theta2[..., lr.offsets["sigma_hat"]] += 0.05 * np.arange(theta.shape[1])  # σ̃ ≠ 0
    d = lr.theta_dot(1e-3, sigma, tau, phi, theta2)
    expect, delta, fhat = _numpy_update(lr, sigma, tau, F, phi, grad, theta2, ref)
    np.testing.assert_allclose(d, expect, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(lr.residual, delta, rtol=1e-12)
    np.testing.assert_allclose(lr.drift_estimate, fhat, rtol=1e-12)
    assert d1.shape == lr.theta_shape


def test_critic_and_actor_follow_the_bellman_gradient():
    """Finite differences of δ: Ŵ̇c = −ηc Γ ∂(δ²/2)/∂Ŵc / (1 + ν ωᵀΓω) with ∂δ/∂Ŵc = ω,
    and the actor's Bellman term = −ηa1 ∂(δ²/2)/∂Ŵa / √(1 + ωᵀω), δ evaluated with the
    policy τ(Ŵa) driving the identifier's σ̂̇ = Fτ + f̂."""
    lr, sigma, F, phi, grad, theta = _random_case(shape=(1, 2), K=3, seed=4, pa=1e-300)
    lr.theta_dot(0.0, sigma, lr.control(sigma, F, grad, theta), phi, theta)   # arm σ_ref
    p, K = lr.params, lr.K

    def delta_of(th):
        tau = lr.control(sigma, F, grad, th)
        lr.theta_dot(1e-3, sigma, tau, phi, th)
        return lr.residual.copy(), tau

    d0, tau0 = delta_of(theta)
    out = lr.theta_dot(1e-3, sigma, tau0, phi, theta)
    h = 1e-6
    gc, ga = np.empty(theta.shape[:-1] + (K,)), np.empty(theta.shape[:-1] + (K,))
    for k in range(K):
        for off, g in ((0, gc), (K, ga)):
            tp, tm = theta.copy(), theta.copy()
            tp[..., off + k] += h
            tm[..., off + k] -= h
            g[..., k] = (delta_of(tp)[0] - delta_of(tm)[0]) / (2 * h)
    sdot = F * tau0 + lr.drift_estimate
    om = grad * sdot[..., None] - p.w * phi
    np.testing.assert_allclose(gc, om, rtol=1e-6, atol=1e-8)
    Gam = lr.split(theta)["Gamma"]
    Go = np.einsum("...ab,...b->...a", Gam, gc)
    expect_c = -p.p0 * Go * (d0 / (1 + p.nu * np.einsum("...k,...k->...", gc, Go)))[..., None]
    np.testing.assert_allclose(out[..., :K], expect_c, rtol=1e-5, atol=1e-10)
    expect_a = -p.pa_grad * ga * (d0 / np.sqrt(1 + np.einsum("...k,...k->...", om, om)))[..., None]
    np.testing.assert_allclose(out[..., K:2 * K], expect_a, rtol=1e-5, atol=1e-10)


def test_fixed_point_at_the_riccati_value():
    """At Ŵa = Ŵc = P, a converged identifier (σ̂ = σ, f̂ = aσ exactly) and φ = [σ²]:
    δ = 0 and the critic, actor and identifier weights do not move."""
    F = np.array([FS])
    P = riccati_P(A, FS, W)
    lr = IdentifierActorCritic(IdentifierActorCriticParams(lam=0.0, w=W, beta=0.0), F.shape,
                               DT, 1)
    o = lr.offsets
    th = lr.initial_theta()
    th[..., 0] = P
    th[..., 1] = P
    th[..., o["wf"] + 1] = A                                        # ψ = [1, σ̂]
    s = np.array([[0.7, -1.3, 0.4]])
    tau = lr.control(s, F, 2 * s[..., None], th)
    d = lr.theta_dot(0.0, s, tau, (s * s)[..., None], th)
    assert np.all(np.abs(lr.residual) < 1e-12)
    assert np.all(np.abs(d[..., :2]) < 1e-12)
    assert np.all(np.abs(d[..., o["wf"]:o["wf"] + 2]) == 0)
    np.testing.assert_allclose(d[..., o["sigma_hat"]], (A - F ** 2 * P) * s, rtol=1e-12)


def test_restart_and_reset_window_reinitialise_the_identifier():
    lr, sigma, F, phi, grad, theta = _random_case(shape=(1, 2), K=2, seed=2)
    tau = lr.control(sigma, F, grad, theta)
    assert not lr.ready
    lr.theta_dot(0.5, sigma, tau, phi, theta)
    assert lr.ready
    ref0 = lr.identifier_reference
    lr.theta_dot(0.6, sigma + 1.0, tau, phi, theta)                # same run: ref kept
    np.testing.assert_array_equal(lr.identifier_reference, ref0)
    lr.theta_dot(0.1, sigma + 1.0, tau, phi, theta)                # earlier t: new run
    np.testing.assert_allclose(lr.split(theta)["sigma_hat"], sigma + 1.0, rtol=1e-12)
    lr.reset_window()
    lr.theta_dot(0.2, sigma - 2.0, tau, phi, theta)
    np.testing.assert_allclose(lr.split(theta)["sigma_hat"], sigma - 2.0, rtol=1e-12)
    lr.reset()
    assert not lr.ready and np.all(lr.residual == 0)
    with pytest.raises(ParameterError, match="needs F and grad_phi"):
        lr.theta_dot(0.0, sigma, tau, phi, theta)


# ------------------------------------------------------------ (c) shapes, controller
def test_interface_on_7x2_and_inside_a_formation_controller():
    n, N = 7, 2
    basis = PaperBasis()
    lr = IdentifierActorCritic(CNNODPParams(), (n, N), 1e-3, basis)  # a CNNODP table maps
    assert lr.name == "identifier_actor_critic" and lr.K == 7 and lr.Kf == 2
    assert lr.n_weights == 2 * 7 + 49 + 2 + 2 == lr.kernel_spec()["theta"]["n_weights"]
    # the θ̂ layout of docs/notes/iac.md: Wc | Wa | G (K²) | wf (Kf) | σ̂ − ref | ν
    assert lr.offsets == {"Wc": 0, "Wa": 7, "G": 14, "wf": 63, "sigma_hat": 65, "nu": 66}
    assert lr.kernel_spec()["theta"]["offsets"] == lr.offsets
    assert lr.initial_theta().shape == (n, N, lr.n_weights)
    np.testing.assert_allclose(lr.split(lr.initial_theta())["Gamma"], np.broadcast_to(np.eye(7), (n, N, 7, 7)))
    assert lr.replay_rank().shape == (n, N) and lr.window_data is None
    ctrl = FormationController(QPPC(QPPCParams()), make_surface("agitsmc"), basis, lr,
                               FaultCompensator(FaultCompensationParams()), effort="acceleration")
    rng = np.random.default_rng(1)
    q, dq, qh, qhd, v = (0.3 * rng.normal(size=(n, N)) for _ in range(5))
    Ht = rng.uniform(0.05, 1.5, size=(n, N))
    theta = lr.initial_theta()
    surf = np.zeros((n, N))
    g1, g2 = np.zeros((n, N)), np.zeros((n, N))
    for k in range(20):                                            # a few Euler steps
        out = ctrl.compute(k * 1e-3, q, dq, qh, qhd, v, Ht, surf, theta, g1, g2)
        for name, a in out._asdict().items():
            assert np.all(np.isfinite(a)), name
        assert out.theta_dot.shape == (n, N, lr.n_weights)
        theta = theta + 1e-3 * out.theta_dot
        dq = dq + 1e-3 * rng.normal(size=(n, N))
    # the controller's τh is the actor law with the acceleration effort (F/Ht = ∂σ/∂q̇)
    assert np.any(lr.actor_weights(theta) != 0) and np.all(np.isfinite(theta))
    spec = lr.kernel_spec()
    assert set(spec["arrays"]) == {"prm", "powers", "ist", "fst", "ref", "diag"}
    assert spec["shapes"]["theta"] == (n * N, lr.n_weights)


def test_vectorised_equals_per_entry():
    lr, sigma, F, phi, grad, theta = _random_case(shape=(3, 2), K=2, seed=9)
    tau = lr.control(sigma, F, grad, theta)
    d = [lr.theta_dot(k * 1e-3, sigma, tau, phi, theta) for k in range(2)][-1]
    for i in range(3):
        for j in range(2):
            one = IdentifierActorCritic(lr.params, (1, 1), 1e-3, 2)
            sl = (slice(i, i + 1), slice(j, j + 1))
            for k in range(2):
                dij = one.theta_dot(k * 1e-3, sigma[sl], tau[sl], phi[sl], theta[sl],
                                    F=F[sl], grad_phi=grad[sl])
            np.testing.assert_allclose(d[i, j], dij[0, 0], rtol=1e-12, atol=1e-15)


# --------------------------------------------------------------------- params, cost
@pytest.mark.parametrize("field,value", [
    ("lam", -1.0), ("p0", 0.0), ("pa", 0.0), ("pa_grad", -1.0), ("w", -0.1), ("R", 0.0),
    ("gamma0", 0.0), ("beta", -1.0), ("k_id", 0.0), ("alpha_id", -1.0), ("eta_f", math.inf),
    ("id_powers", ()), ("id_powers", (1, 1)), ("id_powers", (-1,)), ("id_scale", 0.0), ("L", 0),
])
def test_params_rejected_naming_field(field, value):
    with pytest.raises(ParameterError, match=rf"IdentifierActorCriticParams\.{field}"):
        IdentifierActorCriticParams(**{field: value})


def test_bad_power_named_with_its_1_based_index():
    with pytest.raises(ParameterError, match=r"id_powers\[3\] must be an integer >= 0, got -2"):
        IdentifierActorCriticParams(id_powers=[0, 1, -2])


def test_params_frozen_and_mapped_from_cnnodp():
    p = IdentifierActorCriticParams.from_cnnodp(CNNODPParams(lam=3.0, p0=2.0, w=0.2, R=4.0))
    assert (p.lam, p.p0, p.pa, p.w, p.R) == (3.0, 2.0, 2.0, 0.2, 4.0)
    with pytest.raises(AttributeError):
        p.lam = 1.0                                                # frozen
    with pytest.raises(ParameterError, match="must be IdentifierActorCriticParams"):
        IdentifierActorCritic({"lam": 1.0}, (1, 1), 1e-3, 1)


def test_flop_count_structure():
    """The count follows the code's loops: the critic's K×K gain makes it quadratic in K
    (second difference 2·(5 + 2) = 14: 5K² in the critic, 2K² to integrate Γ)."""
    c = [iac_flops(K)["total"] for K in (1, 2, 3, 4)]
    assert c[2] - 2 * c[1] + c[0] == 14 and c[3] - 2 * c[2] + c[1] == 14
    r = iac_flops(7, 2)
    # the docstring's hand count at K = 7, Kf = 2: 2K + 7, 5Kf + 12, 7K + 15,
    # 5K² + 7K + 7, 9K + 10 and 2 per weight (67 weights)
    assert r["terms"] == {"control": 21, "identifier": 22, "bellman": 64, "critic": 301,
                          "actor": 73, "integrate": 134}
    assert r["total"] == 615


def test_closed_loop_on_the_paper_scenario_python_path():
    """The learner swapped into the paper scenario's controller (the engine's reference
    path calls control then theta_dot and integrates θ̂ by Euler): 0.3 s run ok, θ̂
    finite, the identifier's σ̂̇ = Fτ + f̂ consistent, Γ still positive definite."""
    from mmctl.sim.engine import System, simulate
    from mmctl.sim.scenario import load_scenario
    scen = load_scenario("paper")
    sysm = System(scen)
    lr = IdentifierActorCritic(scen.learner.params, (sysm.n, sysm.N), scen.simulation.dt,
                               sysm.controller.basis)
    sysm.controller.learner = lr
    last = {}
    res = simulate(scen, duration=0.3, progress=False, system=sysm,
                   monitor=lambda k, t, view: last.__setitem__("theta", view.theta))
    assert res.ok, res.status
    assert res.traj["theta"].shape[-1] == lr.logged_weights == 2 * lr.K   # Wc, Wa logged
    th = last["theta"]
    assert th.shape == (sysm.n, sysm.N, lr.n_weights) and np.all(np.isfinite(th))
    assert np.all(np.linalg.eigvalsh(lr.split(th)["Gamma"]) > 0)
    assert np.all(np.isfinite(lr.residual)) and np.all(np.isfinite(lr.drift_estimate))


def test_cost_measurement_runs_on_recorded_inputs():
    """measure_iac_cost end to end on a short recording (structure only: speed is a
    benchmark, benchmarks/bench_iac_cost.py): every learner timed and finite, the
    counted ratios those of the two counts."""
    from mmctl.study.learner_cost import learner_flops
    from mmctl.study.iac_cost import IAC_COST_KINDS, measure_iac_cost
    r = measure_iac_cost("paper", record_s=0.06, warmup_steps=60, repeats=2, number=2, scale=2)
    assert set(r["median_s"]) == set(IAC_COST_KINDS) and all(v > 0 for v in r["median_s"].values())
    assert all(r["theta_finite"].values())
    cn = learner_flops("cnnodp", 7, r["M"], r["L"])["total"]
    assert r["ratio_flops_cnnodp_iac"] == pytest.approx(cn / iac_flops(7, 2)["total"])
    assert r["scaled"]["shape"] == [14, 2]
