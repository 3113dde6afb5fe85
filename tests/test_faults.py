"""Tests of mmctl.control.faults (eq. 4) and mmctl.control.compensation (eqs. 37-42)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mmctl.control.compensation import FaultCompensationParams, FaultCompensator
from mmctl.control.faults import ActuatorFault, FaultParams, NoFault
from mmctl.errors import ParameterError

TABLE3_COMP = dict(k11=0.1, k12=50.0, k21=0.1, k22=20.0)


# ------------------------------------------------------------------------ fault model
@pytest.mark.parametrize("kwargs, field", [
    (dict(Phi=0.0), "Phi"), (dict(Phi=1.5), "Phi"), (dict(Phi=-0.1), "Phi"),
    (dict(Phi=float("nan")), "Phi"), (dict(onset=-1.0), "onset"),
    (dict(delta_amp=float("inf")), "delta_amp"), (dict(delta_omega="fast"), "delta_omega"),
    (dict(arms=[-1]), "arms"), (dict(joints=[0.5]), "joints"), (dict(arms=[[0, 1]]), "arms"),
])
def test_fault_params_rejected(kwargs, field):
    with pytest.raises(ParameterError, match=f"FaultParams.{field}"):
        FaultParams(**kwargs)


def test_fault_params_table3_readings():
    lit, loss = FaultParams.table3("literal"), FaultParams.table3("loss", onset=5.0)
    assert lit.Phi == 0.01 and loss.Phi == 0.99 and loss.onset == 5.0
    assert (lit.delta_bias, lit.delta_amp, lit.delta_omega) == (0.05, 0.05, 0.8)
    with pytest.raises(ParameterError, match="reading"):
        FaultParams.table3("half")
    assert hash(FaultParams(arms=[0, 2])) == hash(FaultParams(arms=(0, 2)))   # frozen, hashable


def test_fault_apply_entries_and_onset():
    p = FaultParams(Phi=0.3, delta_bias=0.05, delta_amp=0.05, delta_omega=0.8, onset=2.0,
                    arms=[0, 2], joints=[True, False])
    f = ActuatorFault(p, (3, 2))
    tau = np.arange(6.0).reshape(3, 2) - 2.0
    np.testing.assert_array_equal(f.apply(tau, 1.999), tau)          # before the onset
    t = 3.0
    d = 0.05 + 0.05 * math.sin(0.8 * t)
    expected = tau.copy()
    expected[0, 0] = 0.3 * tau[0, 0] + d
    expected[2, 0] = 0.3 * tau[2, 0] + d
    np.testing.assert_allclose(f.apply(tau, t), expected)
    np.testing.assert_allclose(f.effectiveness(t), [[0.3, 1], [1, 1], [0.3, 1]])
    np.testing.assert_allclose(f.additive(t), [[d, 0], [0, 0], [d, 0]])
    np.testing.assert_allclose(f.apply(tau, t), f.effectiveness(t) * tau + f.additive(t))
    np.testing.assert_array_equal(f.effectiveness(1.0), np.ones((3, 2)))
    # all entries by default; shape taken from the first call
    g = ActuatorFault(FaultParams(Phi=0.5, delta_bias=0.0, delta_amp=0.0))
    np.testing.assert_allclose(g.apply(tau, 0.0), 0.5 * tau)
    with pytest.raises(ParameterError, match="shape"):
        g.apply(np.zeros((2, 2)), 0.0)
    with pytest.raises(ParameterError, match="arms index 3"):
        ActuatorFault(FaultParams(arms=[3]), (3, 2))
    with pytest.raises(ParameterError, match="joints mask"):
        ActuatorFault(FaultParams(joints=[True, False, True]), (3, 2))
    nf = NoFault()
    np.testing.assert_array_equal(nf.apply(tau, 10.0), tau)
    np.testing.assert_array_equal(nf.effectiveness(10.0), np.ones((3, 2)))


# ------------------------------------------------------------------- compensator
@pytest.mark.parametrize("kwargs, field", [
    (dict(k11=0.0), "k11"), (dict(k12=-50.0), "k12"), (dict(k21=float("nan")), "k21"),
    (dict(k22=0.0), "k22"), (dict(gamma1_0=-0.1), "gamma1_0"), (dict(gamma2_0=-1.0), "gamma2_0"),
    (dict(boundary_floor=-0.01), "boundary_floor"), (dict(enabled="yes"), "enabled"),
])
def test_compensation_params_rejected(kwargs, field):
    with pytest.raises(ParameterError, match=f"FaultCompensationParams.{field}"):
        FaultCompensationParams(**kwargs)


def test_command_and_derivatives_formulas():
    c = FaultCompensator(FaultCompensationParams(**TABLE3_COMP))
    rng = np.random.default_rng(1)
    tau_h, sigma, F = rng.normal(size=(3, 2)), rng.normal(size=(3, 2)), rng.uniform(0.1, 2, (3, 2))
    g1, g2 = rng.uniform(0, 3, (3, 2)), rng.uniform(0, 3, (3, 2))
    t = 0.7
    rho = np.sqrt(sigma ** 2 + 20.0 ** 2 * np.exp(-2 * t))
    alpha = tau_h - g2 * sigma / rho                                       # eq. 38
    tg, al = c.command(tau_h, sigma, F, t, g1, g2)
    np.testing.assert_allclose(al, alpha)
    np.testing.assert_allclose(tg, (g1 + 1) * alpha)                       # eq. 39
    d1, d2 = c.derivatives(sigma, F, al, t, g1, g2)
    np.testing.assert_allclose(d1, -0.1 * g1 - 50.0 * F * sigma * alpha)  # eq. 41
    np.testing.assert_allclose(d2, -0.1 * g2 + F * sigma ** 2 / rho)       # eq. 42
    # A-6 floor: widens the boundary layer for good
    cf = FaultCompensator(FaultCompensationParams(**TABLE3_COMP, boundary_floor=0.1))
    s = np.array([[1e-3]])
    assert abs(c.robust_term(s, 40.0)[0, 0]) == pytest.approx(1.0, abs=1e-6)     # ~ sign(σ)
    assert cf.robust_term(s, 40.0)[0, 0] == pytest.approx(1e-3 / math.sqrt(1e-6 + 0.01))
    # σ = 0 once k22² e^{-2t} has underflowed: no NaN
    z = c.robust_term(np.zeros((1, 1)), 800.0)
    assert z[0, 0] == 0.0
    # disabled: pass-through and frozen estimates
    off = FaultCompensator(FaultCompensationParams(enabled=False))
    tg, al = off.command(tau_h, sigma, F, t, g1, g2)
    np.testing.assert_array_equal(tg, tau_h)
    for d in off.derivatives(sigma, F, al, t, g1, g2):
        np.testing.assert_array_equal(d, np.zeros((3, 2)))
    p1, p2 = c.project(np.array([-1.0, 2.0]), np.array([0.5, -1e-9]))
    np.testing.assert_array_equal(p1, [0.0, 2.0])
    np.testing.assert_array_equal(p2, [0.5, 0.0])
    i1, i2 = FaultCompensator(FaultCompensationParams(gamma1_0=0.5, gamma2_0=0.2)).initial_state((2, 3))
    assert i1.shape == (2, 3) and np.all(i1 == 0.5) and np.all(i2 == 0.2)


def test_lyapunov_steps_1_to_3_inequality():
    """Section 3.5 steps 1-3 with the implemented laws: for σ̇ = F(Φ τγ + δ) + f,
    V = ½σ² + γ1/(2 k12) γ̃1² + ½ γ̃2² (γ̃1 = γ̂1 − 1/γ1, γ̃2 = γ̂2 − γ2) satisfies
    V̇ <= (1+γ1) F σ τh + σ f + F γ2 k22 e^{-t} − (k11 γ1/k12) γ̃1 γ̂1 − k21 γ̃2 γ̂2
    whenever σ α <= 0, Φ >= γ1, |δ| <= γ2, γ̂ >= 0 (eq. 52 before Young's inequality)."""
    p = FaultCompensationParams(**TABLE3_COMP)
    c = FaultCompensator(p)
    rng = np.random.default_rng(7)
    shape = (20000,)
    sigma = rng.normal(size=shape) * rng.choice([1e-3, 1e-1, 1, 10], size=shape)
    F = rng.uniform(0.05, 5, shape)
    gam1 = rng.uniform(0.01, 1, shape)                    # lower bound of Φ
    gam2 = rng.uniform(0, 1, shape)                       # bound of |δ|
    # half the samples sit on the worst case Φ = γ1, δ = γ2 sign(σ), where the bound is tight
    worst = rng.random(shape) < 0.5
    Phi = np.where(worst, gam1, rng.uniform(gam1, 1.0))
    delta = np.where(worst, gam2 * np.sign(sigma), rng.uniform(-gam2, gam2))
    f = rng.normal(size=shape) * 3
    g1h, g2h = rng.uniform(0, 5, shape), rng.uniform(0, 2, shape)
    tau_h = -rng.uniform(0, 20, shape) * F * sigma + rng.normal(size=shape) * 0.1
    for t in (0.0, 0.3, 1.0, 2.5, 5.0):
        tg, al = c.command(tau_h, sigma, F, t, g1h, g2h)
        keep = sigma * al <= 0
        assert keep.mean() > 0.8
        d1, d2 = c.derivatives(sigma, F, al, t, g1h, g2h)
        sig_dot = F * (Phi * tg + delta) + f
        Vdot = sigma * sig_dot + gam1 / p.k12 * (g1h - 1 / gam1) * d1 + (g2h - gam2) * d2
        bound = ((1 + gam1) * F * sigma * tau_h + sigma * f + F * gam2 * p.k22 * np.exp(-t)
                 - p.k11 * gam1 / p.k12 * (g1h - 1 / gam1) * g1h - p.k21 * (g2h - gam2) * g2h)
        slack = bound - Vdot
        assert np.all(slack[keep] >= -1e-9 * (1 + np.abs(bound[keep])))
        # the check discriminates: flipping the sign of any one law breaks it
        rt = c.robust_term(sigma, t)
        flips = {
            "gamma1 law": (tg, d1 + 2 * p.k12 * F * sigma * al, d2),
            "gamma2 law": (tg, d1, d2 - 2 * F * sigma * rt),
            "alpha": ((g1h + 1) * (tau_h + g2h * rt), d1, d2),
        }
        for name, (tg_f, d1_f, d2_f) in flips.items():
            Vf = (sigma * (F * (Phi * tg_f + delta) + f)
                  + gam1 / p.k12 * (g1h - 1 / gam1) * d1_f + (g2h - gam2) * d2_f)
            assert np.any((bound - Vf)[keep] < -1e-6), name


def _run(enabled, Phi, *, T=20.0, dt=1e-3, lam=10.0, c=2.0, shape=(2, 2), project=False,
         destabilise=0.0):
    """Double integrators x'' = Φ τγ + δ + d(t) tracking x_r = sin(0.5 t + φ) with the
    sliding variable σ = ė + c e (F = 1), τh = −λ F σ (+ destabilise·σ), explicit Euler."""
    comp = FaultCompensator(FaultCompensationParams(**TABLE3_COMP, enabled=enabled))
    fault = ActuatorFault(FaultParams(Phi=Phi, delta_bias=0.05, delta_amp=0.05, delta_omega=0.8),
                          shape)
    x, xd = np.zeros(shape), np.zeros(shape)
    g1, g2 = comp.initial_state(shape)
    ph = np.arange(np.prod(shape)).reshape(shape)
    steps = int(round(T / dt))
    err = np.empty((steps,) + shape)
    gmin = np.inf
    for k in range(steps):
        t = k * dt
        e = x - np.sin(0.5 * t + ph)
        ed = xd - 0.5 * np.cos(0.5 * t + ph)
        sigma, F = ed + c * e, 1.0
        tau_h = -lam * F * sigma + destabilise * sigma
        tg, al = comp.command(tau_h, sigma, F, t, g1, g2)
        d1, d2 = comp.derivatives(sigma, F, al, t, g1, g2)
        xdd = fault.apply(tg, t) + np.sin(1.3 * t) + 0.5
        x, xd = x + dt * xd, xd + dt * xdd
        g1, g2 = g1 + dt * d1, g2 + dt * d2
        if project:
            g1, g2 = comp.project(g1, g2)
        gmin = min(gmin, g1.min(), g2.min())
        err[k] = e
    tail = err[steps // 2:]
    return float(np.sqrt(np.mean(tail ** 2))), float(np.abs(tail).max()), gmin


def test_estimates_stay_nonnegative_without_projection():
    # τh = −λFσ gives σα <= 0, so eq. 41 keeps γ̂1 >= 0 and eq. 42 keeps γ̂2 >= 0 by
    # themselves (no projection here); a wrong sign in either law drives them negative
    _, _, gmin = _run(True, 0.1, T=8.0)
    assert gmin >= 0.0


def test_gamma1_can_go_negative_when_tau_h_aids_sigma_and_project_fixes_it():
    # a τh component along σ (as a critic term may give) makes σα > 0 somewhere
    c = FaultCompensator(FaultCompensationParams(**TABLE3_COMP))
    sigma = np.array([[0.5]])
    tg, al = c.command(np.array([[2.0]]), sigma, 1.0, 1.0, np.zeros((1, 1)), np.zeros((1, 1)))
    d1, _ = c.derivatives(sigma, 1.0, al, 1.0, np.zeros((1, 1)), np.zeros((1, 1)))
    assert d1[0, 0] < 0                       # unprojected Euler step would give γ̂1 < 0
    g1, _ = c.project(1e-3 * d1, np.zeros((1, 1)))
    assert g1[0, 0] == 0.0


def test_compensation_tracks_better_under_loss_of_effectiveness():
    # 10 s, the tail 5-10 s: compensated/uncompensated 0.033 (RMS) and 0.040 (max) here,
    # 0.032 and 0.035 over 10-20 s of a 20 s run; the bound is 0.2 either way
    rms_off, max_off, _ = _run(False, 0.1, T=10.0, project=True)
    rms_on, max_on, gmin = _run(True, 0.1, T=10.0, project=True)
    print(f"Phi=0.1: RMS e uncompensated {rms_off:.4f}, compensated {rms_on:.4f}; "
          f"max {max_off:.4f} vs {max_on:.4f}")
    assert gmin >= 0.0
    assert rms_on < 0.2 * rms_off
    assert max_on < 0.2 * max_off
    # healthy actuators (Φ = 1, δ only): compensation must not make tracking worse
    rms_off1, _, _ = _run(False, 1.0, T=10.0, project=True)
    rms_on1, _, _ = _run(True, 1.0, T=10.0, project=True)
    assert rms_on1 <= rms_off1
