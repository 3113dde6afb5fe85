"""Critic bases and learners (eqs. 30-36, A-5, A-9).

The convergence tests use a scalar linear "sliding variable" plant σ̇ = a σ + F τ
with the cost ∫ e^{−w t}(σ² + τ²) dt, whose optimal value is C* = P σ², P the positive
root of the discounted Riccati equation F²P² + (w − 2a)P − 1 = 0, and τ* = −F P σ.
With the basis φ = [σ²] and λ = 0 the critic weight itself must converge to P (with
λ > 0, to P − λ). The learning is on-policy (the learner's own greedy policy drives
the plant); excitation comes from resetting σ every 2 s (the sliding-window history
is cleared at each reset so no window straddles the jump). Several (F) problems run
at once as the (n, N) entries of one learner.
"""
from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from mmctl.control.basis import BasisInputs, PaperBasis, SigmaBasis, make_basis
from mmctl.control.learners import (ActorCritic, ActorCriticParams, CNNODP, CNNODPParams,
                                    LEARNER_PARAMS, NoLearner, make_learner)
from mmctl.errors import ParameterError

from scalar_plant import A, DT, FS, SIG0, T_RESET, W, riccati_P  # noqa: F401


@functools.lru_cache(maxsize=None)
def _run(kind: str, T: float, lam: float = 0.0, replay: bool = True, p0: float = 20.0,
         pa: float = 5.0, L: int = 10, Fs=FS):
    """On-policy learning on σ̇ = a σ + F τ (exact step for the frozen policy).

    Returns (times, critic weight history (steps, n_F), residual at 0.5 s after each
    reset (resets, n_F), learner, final theta)."""
    F = np.array([Fs])
    basis = SigmaBasis((2,))
    if kind == "cnnodp":
        params = CNNODPParams(lam=lam, p0=p0, w=W, Tw=0.05, L=L, replay=replay)
    else:
        params = ActorCriticParams(lam=lam, p0=p0, pa=pa, w=W, Tw=0.05)
    lr = make_learner(kind, params, F.shape, DT, basis)
    th = lr.initial_theta()
    s = np.full(F.shape, SIG0)
    nsteps, nres, nprobe = int(round(T / DT)), int(round(T_RESET / DT)), int(round(0.5 / DT))
    hist = np.empty((nsteps, F.shape[1]))
    res = []
    sign = 1.0
    ones = np.ones(F.shape)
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
            res.append(lr.residual.copy()[0])
        g = lr.control(ones, F, basis.grad_sigma(BasisInputs(sigma=ones)), th)  # τ = g σ
        s = s * np.exp((A + F * g) * DT)
        th = th + DT * thd
        hist[k] = lr.critic_weights(th)[0, :, 0]
    return np.arange(1, nsteps + 1) * DT, hist, np.array(res), lr, th


def _time_to(hist, target, frac=0.05):
    """First time after which |θ − target| <= frac·|target| for good (inf if never)."""
    ok = np.abs(hist - target) <= frac * np.abs(target)
    out = []
    for j in range(hist.shape[1]):
        bad = np.flatnonzero(~ok[:, j])
        out.append(0.0 if bad.size == 0 else (math.inf if bad[-1] == len(ok) - 1
                                               else (bad[-1] + 1) * DT))
    return np.array(out)


# -------------------------------------------------------------------- convergence
def test_cnnodp_critic_converges_to_riccati_solution():
    t, hist, res, lr, _ = _run("cnnodp", 6.0)
    P = riccati_P(A, FS, W)
    np.testing.assert_allclose(hist[-1], P, rtol=1e-4)
    # the residual (at the same phase after each reset) falls by orders of magnitude
    assert np.all(np.abs(res[-1]) < 1e-4 * np.abs(res[0]))
    assert lr.replay_count == 10
    np.testing.assert_array_equal(lr.replay_rank(), np.ones((1, 3), dtype=int))


def test_cnnodp_with_feedback_split_converges_to_P_minus_lambda():
    """C* = λσ² + θᵀφ (eq. 28): with φ = [σ²] the weight converges to P − λ."""
    lam = 0.3
    _, hist, _, _, _ = _run("cnnodp", 6.0, lam=lam)
    P = riccati_P(A, FS, W)
    np.testing.assert_allclose(hist[-1], P - lam, rtol=2e-4)


def test_replay_converges_faster_than_no_replay():
    P = riccati_P(A, FS, W)
    _, h_rep, _, _, _ = _run("cnnodp", 10.0, replay=True)
    _, h_no, _, _, _ = _run("cnnodp", 10.0, replay=False)
    t_rep, t_no = _time_to(h_rep, P), _time_to(h_no, P)
    print("time to 5 % of P: replay", t_rep, "no replay", t_no)
    assert np.all(t_rep < 1.5)
    assert np.all(t_rep < 0.25 * t_no)
    # without replay it does still learn (F = 1, 2 reach 5 % within 10 s)
    assert np.all(np.isfinite(t_no[1:]))
    assert np.all(np.abs(h_no[-1] - P) < np.abs(0 - P))


def test_actor_critic_converges_on_the_same_problem():
    t, hist, res, lr, _ = _run("actor_critic", 16.0)
    P = riccati_P(A, FS, W)
    np.testing.assert_allclose(hist[-1], P, rtol=0.02)
    assert isinstance(lr, ActorCritic)
    assert np.all(np.abs(res[-1]) < 0.05 * np.abs(res[0]))


def test_actor_weights_track_critic():
    """dŴa/dt = −pa (Ŵa − Ŵc): at the end of the learning run Ŵa ≈ Ŵc ≈ P, and the
    law holds exactly on a filled window."""
    _, _, _, lr, th = _run("actor_critic", 16.0)
    Wc, Wa = lr.split(th)
    np.testing.assert_allclose(Wa, Wc, rtol=1e-3)
    assert lr.n_weights == 2 and lr.K == 1
    th = np.zeros((1, 3, 2))
    th[..., 0] = 1.0                                          # Wc = 1, Wa = 0
    lr2 = ActorCritic(ActorCriticParams(pa=5.0, Tw=0.004), (1, 3), 2e-3, 1)
    s = np.ones((1, 3))
    for k in range(3):                                        # fill the window
        d = lr2.theta_dot(k * 2e-3, s, s, s[..., None], th)
    np.testing.assert_allclose(d[..., 1], 5.0 * 1.0)


# -------------------------------------------------------------- residual & window
def _feed(lr, alpha, c, T, theta, t0=0.0, sig0=1.5):
    """Feed σ = sig0 e^{−α t}, τ = c σ, φ = σ² at the learner's dt."""
    n = int(round(T / lr.dt))
    for k in range(n + 1):
        t = t0 + k * lr.dt
        s = np.full(lr.shape, sig0 * math.exp(-alpha * (t - t0)))
        d = lr.theta_dot(t, s, c * s, (s * s)[..., None], theta)
    return d, t


def test_bellman_residual_matches_closed_form():
    """p = ∫_{t1}^t e^{−w(r−t1)} N dr + λ(e^{−wTw}σ(t)² − σ(t1)²) + θ(e^{−wTw}σ(t)² − σ(t1)²)
    for σ = σ0 e^{−αt}, τ = c σ, φ = σ² (eq. 34)."""
    alpha, c, lam, Q, R, w, Tw, dt = 0.8, -0.7, 0.4, 2.0, 3.0, 0.3, 0.05, 1e-4
    lr = CNNODP(CNNODPParams(lam=lam, w=w, Tw=Tw, Q=Q, R=R, replay=False), (1, 2), dt, 1)
    theta = np.array([[[0.25], [-1.0]]])
    _, t = _feed(lr, alpha, c, 0.3, theta)
    s = lambda r: 1.5 * math.exp(-alpha * r)
    t1 = t - Tw
    k = 2 * alpha + w
    integral = (Q + R * c * c) * s(t1) ** 2 * (1 - math.exp(-k * Tw)) / k
    dphi = math.exp(-w * Tw) * s(t) ** 2 - s(t1) ** 2
    expect = integral + lam * dphi + theta[0, :, 0] * dphi
    np.testing.assert_allclose(lr.residual[0], expect, rtol=1e-6)
    I, dsig, dph = lr.window_data
    np.testing.assert_allclose(dph[0, :, 0], dphi, rtol=1e-12)
    np.testing.assert_allclose(dsig[0], lam * dphi, rtol=1e-12)


def test_residual_vanishes_at_the_true_value_of_the_policy():
    """For the policy τ = cσ with σ = σ0 e^{−αt}, the cost-to-go is
    (Q + R c²)σ²/(w + 2α): λ + θ equal to it gives p ≈ 0 and θ̇ ≈ 0."""
    alpha, c, lam, w = 1.2, 0.5, 0.3, 0.1
    V = (1 + c * c) / (w + 2 * alpha)
    lr = CNNODP(CNNODPParams(lam=lam, w=w, replay=True), (1, 1), 1e-3, 1)
    theta = np.full((1, 1, 1), V - lam)
    d, _ = _feed(lr, alpha, c, 0.5, theta)
    assert abs(lr.residual[0, 0]) < 1e-6 * V
    assert np.all(np.abs(d) < 1e-6) and lr.replay_count > 1
    theta2 = theta + 0.1
    d2, _ = _feed(lr, alpha, c, 0.5, theta2, t0=1.0)
    assert d2[0, 0, 0] < 0 and lr.residual[0, 0] < 0   # descent pushes θ back down


def test_theta_dot_zero_until_window_fills_and_intermediate_calls():
    dt, Tw = 1e-3, 0.01
    mk = lambda: CNNODP(CNNODPParams(lam=1.0, Tw=Tw, L=3, sample_every=0.004), (2, 2), dt, 2)
    lr = mk()
    rng = np.random.default_rng(0)
    th = rng.normal(size=(2, 2, 2))
    sig = lambda t: np.array([[1.0, 2.0], [-1.0, 0.5]]) * math.cos(3 * t) + 0.1
    phi = lambda t: np.stack([sig(t) ** 2, np.sin(sig(t))], axis=-1)
    for k in range(10):                                       # M = 10 intervals: 11 samples
        assert not lr.ready
        assert np.all(lr.theta_dot(k * dt, sig(k * dt), 0.3 * sig(k * dt), phi(k * dt), th) == 0)
    d_ref = lr.theta_dot(10 * dt, sig(10 * dt), 0.3 * sig(10 * dt), phi(10 * dt), th)
    assert lr.ready and np.any(d_ref != 0)
    # an RK-like sequence of calls: intermediate times record nothing, a repeated time
    # replaces the last sample -> same θ̇ as the one-call-per-step learner
    a, b = mk(), mk()
    for k in range(40):
        t = k * dt
        da = a.theta_dot(t, sig(t), 0.3 * sig(t), phi(t), th)
        db = b.theta_dot(t, sig(t), 0.3 * sig(t), phi(t), th)
        np.testing.assert_allclose(db, da, rtol=1e-12, atol=1e-15)
        junk = 5.0 * np.ones((2, 2))
        b.theta_dot(t + dt / 2, junk, junk, phi(t) * 3, th + 1)
        b.theta_dot(t + dt / 2, junk, junk, phi(t) * 3, th + 1)
        b.theta_dot(t + dt, junk, junk, phi(t) * 3, th + 1)  # replaced at next step
    assert a.replay_count == b.replay_count == 3
    np.testing.assert_allclose(b.replay_stack(), a.replay_stack(), rtol=1e-12)
    # going back in time restarts the history
    a.theta_dot(0.0, sig(0), sig(0), phi(0), th)
    assert not a.ready and a.replay_count == 0


def test_update_law_eq35_and_fifo_replay():
    """θ̇ = −p0 [Δφ p/(1+ΔφᵀΔφ)² + Σ_l Δφ_l p_l/(1+Δφ_lᵀΔφ_l)²], p_l with the current θ;
    the stack holds the window data of the last L sampling instants (every
    sample_every s)."""
    dt, Tw, L, every, p0 = 1e-3, 0.005, 3, 0.004, 2.5
    lr = CNNODP(CNNODPParams(lam=0.7, p0=p0, Tw=Tw, L=L, sample_every=every), (2, 1), dt, 2)
    rng = np.random.default_rng(11)
    seen = {}
    for k in range(30):
        t = k * dt
        s = np.array([[math.sin(5 * t) + 1.2], [math.cos(7 * t)]])
        ph = np.stack([s ** 2, s * math.exp(-t)], axis=-1)
        th = rng.normal(size=(2, 1, 2))
        d = lr.theta_dot(t, s, -0.4 * s, ph, th)
        if lr.ready:
            seen[round(t / dt)] = tuple(x.copy() for x in lr.window_data)
    I, dsig, dphi = lr.window_data
    p = I + dsig + np.einsum("ijk,ijk->ij", th, dphi)
    np.testing.assert_allclose(lr.residual, p, rtol=1e-12)
    expect = -p0 * dphi * (p / (1 + (dphi ** 2).sum(-1)) ** 2)[..., None]
    rI, rS, rP = lr.replay_samples()
    for l in range(rI.shape[0]):
        pl = rI[l] + rS[l] + np.einsum("ijk,ijk->ij", th, rP[l])
        expect -= p0 * rP[l] * (pl / (1 + (rP[l] ** 2).sum(-1)) ** 2)[..., None]
    np.testing.assert_allclose(d, expect, rtol=1e-12)
    # FIFO: stored at steps 5, 9, 13, 17, 21, 25, 29 -> the last three remain
    assert rI.shape[0] == L
    stored = sorted(range(5, 30, 4))[-L:]
    for k in stored:
        assert any(np.allclose(rI[l], seen[k][0], rtol=1e-14) and
                   np.allclose(rP[l], seen[k][2], rtol=1e-14) for l in range(L)), k


def test_vectorised_equals_per_entry():
    rng = np.random.default_rng(3)
    n, N, K, dt = 3, 2, 3, 1e-3
    p = CNNODPParams(lam=0.5, Tw=0.005, L=4, sample_every=0.002)
    big = CNNODP(p, (n, N), dt, K)
    small = [[CNNODP(p, (1, 1), dt, K) for _ in range(N)] for _ in range(n)]
    th = rng.normal(size=(n, N, K))
    for k in range(30):
        s = rng.normal(size=(n, N))
        u = rng.normal(size=(n, N))
        ph = rng.normal(size=(n, N, K))
        d = big.theta_dot(k * dt, s, u, ph, th)
        for i in range(n):
            for j in range(N):
                dij = small[i][j].theta_dot(k * dt, s[i:i + 1, j:j + 1], u[i:i + 1, j:j + 1],
                                            ph[i:i + 1, j:j + 1], th[i:i + 1, j:j + 1])
                np.testing.assert_allclose(d[i, j], dij[0, 0], rtol=1e-12, atol=1e-14)
    assert big.replay_rank().shape == (n, N)


# ------------------------------------------------------------------ replay rank
def test_replay_rank():
    dt = 1e-3
    p = CNNODPParams(Tw=0.01, L=6, sample_every=0.01)
    lr = CNNODP(p, (1, 3), dt, 2)
    np.testing.assert_array_equal(lr.replay_rank(), np.zeros((1, 3), dtype=int))
    th = np.zeros((1, 3, 2))
    for k in range(80):
        t = k * dt
        s = np.array([[math.exp(-2 * t), math.exp(-2 * t), 0.0]])
        # entry 0: [σ², σ⁴] (independent), entry 1: [σ², 2σ²] (parallel), entry 2: σ ≡ 0
        phi = np.stack([s ** 2, np.array([[1.0, 0.0, 1.0]]) * s ** 4
                        + np.array([[0.0, 2.0, 0.0]]) * s ** 2], axis=-1)
        lr.theta_dot(t, s, -s, phi, th)
    assert lr.replay_count == 6
    np.testing.assert_array_equal(lr.replay_rank(), [[2, 1, 0]])
    assert lr.replay_stack().shape == (1, 3, 6, 2)
    lr1 = CNNODP(CNNODPParams(Tw=0.01, L=1), (1, 3), dt, 2)   # L = 1 -> rank <= 1
    for k in range(80):
        t = k * dt
        s = np.full((1, 3), math.exp(-2 * t))
        lr1.theta_dot(t, s, -s, np.stack([s ** 2, s ** 4], axis=-1), th)
    np.testing.assert_array_equal(lr1.replay_rank(), np.ones((1, 3), dtype=int))
    off = CNNODP(CNNODPParams(Tw=0.01, replay=False), (1, 1), dt, 1)
    for k in range(30):
        off.theta_dot(k * dt, np.ones((1, 1)), np.ones((1, 1)), np.ones((1, 1, 1)), np.zeros((1, 1, 1)))
    assert off.replay_count == 0 and off.replay_rank()[0, 0] == 0


# --------------------------------------------------------------- control laws
def test_control_law_eq32_and_R_generalisation():
    rng = np.random.default_rng(5)
    s, F = rng.normal(size=(2, 2)), rng.uniform(0.1, 2, size=(2, 2))
    g, th = rng.normal(size=(2, 2, 7)), rng.normal(size=(2, 2, 7))
    lr = CNNODP(CNNODPParams(lam=10.0), (2, 2), 1e-3, PaperBasis())
    expect = -10.0 * F * s - 0.5 * F * np.einsum("ijk,ijk->ij", g, th)
    np.testing.assert_allclose(lr.control(s, F, g, th), expect, rtol=1e-12)
    lr2 = CNNODP(CNNODPParams(lam=10.0, R=2.0), (2, 2), 1e-3, 7)
    np.testing.assert_allclose(lr2.control(s, F, g, th), expect / 2.0, rtol=1e-12)
    ac = ActorCritic(ActorCriticParams(lam=10.0), (2, 2), 1e-3, 7)
    th2 = np.concatenate([rng.normal(size=(2, 2, 7)), th], axis=-1)   # actor = th
    np.testing.assert_allclose(ac.control(s, F, g, th2), expect, rtol=1e-12)
    assert ac.initial_theta().shape == (2, 2, 14)
    no = make_learner("none", None, (2, 2), 1e-3, PaperBasis())
    assert isinstance(no, NoLearner) and no.initial_theta().shape == (2, 2, 0)
    np.testing.assert_allclose(no.control(s, F, g, no.initial_theta()), -10.0 * F * s)
    assert no.theta_dot(0.0, s, s, g, no.initial_theta()).shape == (2, 2, 0)


# ---------------------------------------------------------------------- bases
def test_paper_basis_features_and_chain_rule_gradient():
    rng = np.random.default_rng(7)
    q, dq, qh, qhd = (rng.normal(size=(3, 2)) for _ in range(4))
    b = make_basis("paper")
    inp = BasisInputs(q, dq, qh, qhd, None)
    phi = b.features(inp)
    assert b.K == 7 and phi.shape == (3, 2, 7)
    np.testing.assert_allclose(phi[..., 0], 0.1 * q * dq)
    np.testing.assert_allclose(phi[..., 6], qhd * qhd)
    h = 1e-6
    fd = (b.features(BasisInputs(q, dq + h, qh, qhd)) - b.features(BasisInputs(q, dq - h, qh, qhd))) / (2 * h)
    np.testing.assert_allclose(b.grad_dq(inp), fd, atol=1e-8)
    d = rng.uniform(1.0, 3.0, size=(3, 2))
    np.testing.assert_allclose(b.grad_sigma(inp, d), fd / d[..., None], rtol=1e-5, atol=1e-8)
    # finite where ∂σ/∂q̇ -> 0 (A-5 regularisation), and F·∇φ -> Ht ∂φ/∂q̇
    g0 = b.grad_sigma(inp, np.zeros((3, 2)))
    assert np.all(g0 == 0)
    assert np.all(np.isfinite(b.grad_sigma(inp, np.full((3, 2), 1e-12))))
    Ht = 0.4
    np.testing.assert_allclose((d * Ht)[..., None] * b.grad_sigma(inp, d), Ht * b.grad_dq(inp),
                               rtol=1e-5, atol=1e-9)
    with pytest.raises(ParameterError, match="BasisInputs.qhat"):
        b.features(BasisInputs(q, dq, None, qhd))


def test_sigma_basis():
    b = make_basis("sigma", K=3)
    assert b.powers == (2, 4, 6) and b.K == 3
    s = np.array([[0.5, -1.2]])
    inp = BasisInputs(sigma=s)
    np.testing.assert_allclose(b.features(inp), np.stack([s ** 2, s ** 4, s ** 6], -1))
    h = 1e-6
    fd = (b.features(BasisInputs(sigma=s + h)) - b.features(BasisInputs(sigma=s - h))) / (2 * h)
    np.testing.assert_allclose(b.grad_sigma(inp, None), fd, rtol=1e-6)
    bs = make_basis("sigma", powers=[2, 3], scale=2.0)
    np.testing.assert_allclose(bs.features(inp), np.stack([(s / 2) ** 2, (s / 2) ** 3], -1))
    for bad in ({"powers": ()}, {"powers": (0,)}, {"powers": (2, 2)}, {"scale": -1.0}):
        with pytest.raises(ParameterError, match="SigmaBasis"):
            SigmaBasis(**bad)
    with pytest.raises(ParameterError):
        make_basis("rbf")
    with pytest.raises(ParameterError, match="PaperBasis.eps"):
        PaperBasis(eps=0.0)


# --------------------------------------------------------------------- params
@pytest.mark.parametrize("field,value", [
    ("lam", -1.0), ("p0", 0.0), ("w", -0.1), ("Tw", 0.0), ("L", 0), ("L", 2.5),
    ("replay", 1), ("sample_every", 0.0), ("Q", -1.0), ("R", 0.0), ("p0", math.inf),
])
def test_cnnodp_params_rejected_naming_field(field, value):
    with pytest.raises(ParameterError, match=rf"CNNODPParams\.{field}"):
        CNNODPParams(**{field: value})


@pytest.mark.parametrize("field,value", [("pa", 0.0), ("p0", -1.0), ("R", 0.0), ("lam", -2.0)])
def test_actor_critic_params_rejected_naming_field(field, value):
    with pytest.raises(ParameterError, match=rf"ActorCriticParams\.{field}"):
        ActorCriticParams(**{field: value})


def test_defaults_factory_and_shapes():
    p = CNNODPParams()
    assert (p.lam, p.p0, p.w, p.Tw, p.L, p.replay, p.Q, p.R) == (10.0, 1.0, 0.1, 0.05, 10, True, 1.0, 1.0)
    assert p.sample_period == 0.05
    assert set(LEARNER_PARAMS) == {"cnnodp", "actor_critic", "none", "identifier_actor_critic"}
    lr = make_learner("cnnodp", {"L": 5}, (7, 2), 1e-3, PaperBasis())
    assert lr.K == 7 and lr.initial_theta().shape == (7, 2, 7) and lr.params.L == 5
    ac = make_learner("actor_critic", CNNODPParams(p0=3.0), (7, 2), 1e-3, PaperBasis())
    assert ac.params.p0 == 3.0 and ac.initial_theta().shape == (7, 2, 14)
    with pytest.raises(ParameterError, match="kind"):
        make_learner("sarsa", None, (7, 2), 1e-3, PaperBasis())
    with pytest.raises(ParameterError, match="Tw"):
        CNNODP(CNNODPParams(Tw=1e-4), (1, 1), 1e-3, 1)
    with pytest.raises(ParameterError, match="unknown"):
        make_learner("cnnodp", {"gamma": 1.0}, (1, 1), 1e-3, 1)
    with pytest.raises(ParameterError, match="phi must have shape"):
        lr.theta_dot(0.0, np.zeros((7, 2)), np.zeros((7, 2)), np.zeros((7, 2, 3)), lr.initial_theta())
