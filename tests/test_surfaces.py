"""Sliding surfaces (eqs. 20-21, Section 4.3.1): gains, parameters and σ̇ = F τ + f.

The σ̇ check integrates a small 2-link plant written here (eq. 64 mass matrix, its
Coriolis matrix, constant gravity, a disturbance), with a smooth known observer
signal q̂(t), v(t), and differentiates σ along the simulated trajectory.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pytest

from mmctl.control.surfaces import (AGITSMC, AGITSMCParams, Case1Params,
                                    Case2Params, Case3Params, Case3Surface, SurfaceOutput,
                                    make_surface, sig, SURFACE_PARAMS)
from mmctl.errors import DomainError, ParameterError


# ------------------------------------------------------------------ test-side QPPC
class _QP(NamedTuple):
    Z: np.ndarray
    Zdot: np.ndarray
    r: np.ndarray
    R: np.ndarray
    beta: float
    beta_dot: float


B0, BINF, TA = 3.0, 0.5, 2.5


def _beta(t):
    if t >= TA:
        return BINF, 0.0
    s = (TA - t) / TA
    return (B0 - BINF) * s * s + BINF, -2.0 / TA * (B0 - BINF) * s


def _qppc(E, Edot, t):
    """docs/equations.md §4, written independently of mmctl.control.qppc."""
    b, bd = _beta(t)
    a = np.arctan(E)
    Z = np.tan(a / b)
    S = 1.0 + Z ** 2
    r = S / (b * (1.0 + E ** 2))
    R = S * a * bd / b ** 2
    return _QP(Z, r * Edot - R, r, R, b, bd)


def _rho(t):
    b, _ = _beta(t)
    return math.tan(math.pi * b / 2) if b < 1 else math.inf


# --------------------------------------------------------------------- test plant
ARMS = np.array([[0.6, 0.8, 1.5, 2.0, 1.7, 1.5, 2.2, 2.8],      # J1 J2 m1 m2 r1 r2 ra1 ra2
                 [0.9, 0.9, 2.8, 2.1, 2.6, 2.8, 2.3, 1.8]])


def _MC(q, dq):
    J1, J2, m1, m2, r1, _, ra1, ra2 = ARMS.T[:, :, None]
    J1, J2, m1, m2, r1, ra1, ra2 = (x[:, 0] for x in (J1, J2, m1, m2, r1, ra1, ra2))
    P1 = J1 + m1 * ra1 ** 2 + m2 * r1 ** 2 + J2 + m2 * ra2 ** 2
    P2 = m2 * r1 * ra2
    P3 = J2 + m2 * ra2 ** 2
    c2, s2 = np.cos(q[:, 1]), np.sin(q[:, 1])
    M = np.empty((2, 2, 2))
    M[:, 0, 0] = P1 + 2 * P2 * c2
    M[:, 0, 1] = M[:, 1, 0] = P3 + P2 * c2
    M[:, 1, 1] = P3
    C = np.empty((2, 2, 2))
    C[:, 0, 0] = -P2 * s2 * dq[:, 1]
    C[:, 0, 1] = -P2 * s2 * (dq[:, 0] + dq[:, 1])
    C[:, 1, 0] = P2 * s2 * dq[:, 0]
    C[:, 1, 1] = 0.0
    return M, C


def _qdd(q, dq, tau, t):
    M, C = _MC(q, dq)
    rhs = tau + 0.25 * np.sin(3 * t) - np.einsum("ijk,ik->ij", C, dq) - 9.8
    return np.linalg.solve(M, rhs[..., None])[..., 0]


def _Ht(q):
    M, _ = _MC(q, np.zeros_like(q))
    return np.diagonal(np.linalg.inv(M), axis1=1, axis2=2).copy()


def _obs(t):
    """Known smooth observer signals q̂(t), q̂̇(t), v(t), (2, 2)."""
    w = np.array([[0.8, 0.5], [0.6, 0.9]])
    ph = np.array([[0.0, 1.0], [0.5, -0.3]])
    qh = 0.3 * np.sin(w * t + ph) + np.array([0.2, -0.2])
    qhd = 0.3 * w * np.cos(w * t + ph)
    v = qhd + 0.15 * np.sin(1.3 * t + ph)
    return qh, qhd, v


def _eval(surface, t, q, dq, s_int):
    qh, qhd, v = _obs(t)
    E, Ed, e = q - qh, dq - qhd, dq - v
    qp = _qppc(E, Ed, t) if surface.uses_qppc else None
    return surface.evaluate(E, Ed, e, _Ht(q), qp, t, s_int, rho=_rho(t))


def _rhs(surface, tau):
    def f(t, x):
        q, dq, s = x
        out = _eval(surface, t, q, dq, s)
        return (dq, _qdd(q, dq, tau, t), out.state_dot)
    return f


def _rk4(f, t, x, h):
    add = lambda x, k, c: tuple(a + c * b for a, b in zip(x, k))
    k1 = f(t, x)
    k2 = f(t + h / 2, add(x, k1, h / 2))
    k3 = f(t + h / 2, add(x, k2, h / 2))
    k4 = f(t + h, add(x, k3, h))
    return tuple(a + h / 6 * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4))


def _sigma_dot_fd(surface, t, x, tau, h=2e-4):
    """σ̇ by a central difference along the plant trajectory through x at time t under
    the constant torque tau (RK4 forward and backward by h)."""
    f = _rhs(surface, tau)
    xp = _rk4(f, t, x, h)
    xm = _rk4(f, t, x, -h)
    sp = _eval(surface, t + h, *xp).sigma
    sm = _eval(surface, t - h, *xm).sigma
    return (sp - sm) / (2 * h)


def _trajectory_points(surface, tau0, times=(0.5, 1.0, 1.6), dt=5e-3):
    """States (t, x) along a trajectory from a fixed initial state under tau0."""
    qh0, qhd0, _ = _obs(0.0)
    x = (qh0 + np.array([[0.4, -0.3], [-0.5, 0.35]]), qhd0 + 0.2, np.zeros((2, 2)))
    f = _rhs(surface, tau0)
    pts, t = [], 0.0
    for tk in times:
        while t < tk - 1e-12:
            x = _rk4(f, t, x, dt)
            t += dt
        pts.append((t, x))
    return pts


TAU0 = 9.8 + np.array([[0.5, -0.3], [0.4, -0.6]])     # near gravity: bounded drift

SURFACES = {
    "agitsmc-exact": lambda: make_surface("agitsmc", input_gain="exact"),
    "agitsmc-exact-c": lambda: make_surface("agitsmc", input_gain="exact", gain_exponent="c"),
    "case1": lambda: make_surface("case1"),
    "case2": lambda: make_surface("case2"),
    "case3-exact": lambda: make_surface("case3", eps=0.0),
    # A-7, the reading paper.toml uses: the cases act on QPPC's (Z, Ż), ∂Ż/∂q̇ = r
    "case1-qppc": lambda: make_surface("case1", error="qppc"),
    "case2-qppc": lambda: make_surface("case2", error="qppc"),
    "case3-exact-qppc": lambda: make_surface("case3", eps=0.0, error="qppc"),
}


@pytest.mark.parametrize("name", list(SURFACES))
def test_sigma_dot_is_affine_in_tau_with_slope_F(name):
    """Along a simulated trajectory: σ̇(τ) = F τ + f, with f = σ̇ at the same state and
    the joint's own torque set to 0 (other joints' torques enter f through the
    off-diagonal part of M⁻¹, eq. 3); checked for two different torques."""
    surface = SURFACES[name]()
    pts = _trajectory_points(surface, TAU0)
    for t, x in pts:
        out = _eval(surface, t, *x)
        assert isinstance(out, SurfaceOutput)
        for a in out:
            assert a.shape == (2, 2) and np.all(np.isfinite(a))
        np.testing.assert_allclose(out.dsigma_dqdot * _Ht(x[0]), out.F, rtol=1e-12)
        for s in range(2):
            for scale in (1.0, -2.5):                       # two torques per joint
                tau = TAU0.copy()
                tau[:, s] *= scale
                tau0s = tau.copy()
                tau0s[:, s] = 0.0
                sd = _sigma_dot_fd(surface, t, x, tau)[:, s]
                f = _sigma_dot_fd(surface, t, x, tau0s)[:, s]
                pred = out.F[:, s] * tau[:, s] + f
                np.testing.assert_allclose(sd, pred, rtol=2e-5, atol=2e-5 * np.abs(sd).max(),
                                           err_msg=f"{name} t={t} joint {s}")


def test_agitsmc_paper_F_misses_the_db2_de_term():
    """The paper's F = b2 r Ht (eq. 21) differs from the measured slope ∂σ̇/∂τ by
    exactly (∂b2/∂e) Ż Ht (b2 depends on e = q̇ − v); 'exact' includes it."""
    paper = make_surface("agitsmc")
    exact = make_surface("agitsmc", input_gain="exact")
    (t, x), = _trajectory_points(paper, TAU0, times=(1.2,))
    q, dq, s_int = x
    op, oe = _eval(paper, t, *x), _eval(exact, t, *x)
    np.testing.assert_array_equal(op.sigma, oe.sigma)
    qh, qhd, v = _obs(t)
    E, Ed, e = q - qh, dq - qhd, dq - v
    qp = _qppc(E, Ed, t)
    b1, b2 = paper.adaptive_gains(E, e)
    np.testing.assert_allclose(op.F, b2 * qp.r * _Ht(q), rtol=1e-12)
    # slope measured by finite differences in τ_s
    delta = 3.0
    for s in range(2):
        tb = TAU0.copy()
        tb[:, s] += delta
        slope = (_sigma_dot_fd(paper, t, x, tb) - _sigma_dot_fd(paper, t, x, TAU0))[:, s] / delta
        np.testing.assert_allclose(slope, oe.F[:, s], rtol=2e-5)
        h = 1e-6
        db2 = (paper.adaptive_gains(E, e + h)[1] - paper.adaptive_gains(E, e - h)[1]) / (2 * h)
        np.testing.assert_allclose(slope - op.F[:, s], (db2 * qp.Zdot * _Ht(q))[:, s],
                                   rtol=1e-4)
        assert np.all(np.abs(slope - op.F[:, s]) > 1e-3 * np.abs(slope))   # really differs


@pytest.mark.parametrize("reading,mult", [("2c", 2.0), ("c", 1.0)])
def test_adaptive_gains_bounds(reading, mult):
    """a/2^(2c) <= b < a (A-4 '2c'; a/2^c for 'c'); minimal at 0, growing with |error|."""
    rng = np.random.default_rng(1)
    p = AGITSMCParams(a1=10.0, a2=7.0, c1=2.0, c2=1.5, gain_exponent=reading)
    surf = AGITSMC(p)
    for scale in (0.1, 1.0, 10.0, 1e4):
        E = rng.normal(scale=scale, size=(7, 2))
        e = rng.normal(scale=scale, size=(7, 2))
        b1, b2 = surf.adaptive_gains(E, e)
        assert np.all(b1 >= p.a1 / 2 ** (mult * p.c1) - 1e-12) and np.all(b1 <= p.a1)
        assert np.all(b2 >= p.a2 / 2 ** (mult * p.c2) - 1e-12) and np.all(b2 <= p.a2)
    b1, b2 = surf.adaptive_gains(np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(b1, p.a1 / 2 ** (mult * p.c1))
    np.testing.assert_allclose(b2, p.a2 / 2 ** (mult * p.c2))
    x = np.linspace(0, 50, 200)
    b1, b2 = surf.adaptive_gains(x, x)
    assert np.all(np.diff(b1) > 0) and np.all(np.diff(b2) > 0)
    assert b1[-1] > 0.9 * p.a1


def test_agitsmc_value_and_integral():
    surf = make_surface("agitsmc")
    E = np.array([[0.3, -0.2]])
    e = np.array([[0.1, 0.4]])
    qp = _qppc(E, np.array([[0.2, -0.1]]), 1.0)
    st = np.array([[0.5, -1.0]])
    out = surf.evaluate(E, np.array([[0.2, -0.1]]), e, np.array([[0.5, 0.7]]), qp, 1.0, st)
    b1, b2 = surf.adaptive_gains(E, e)
    u = b1 * qp.Z + b2 * qp.Zdot
    np.testing.assert_allclose(out.state_dot, u)
    np.testing.assert_allclose(out.sigma, u + 0.2 * st)
    np.testing.assert_allclose(out.F, b2 * qp.r * np.array([[0.5, 0.7]]))
    assert surf.uses_qppc and surf.has_integral
    with pytest.raises(ParameterError, match="QPPC output"):
        surf.evaluate(E, E, e, E, None, 1.0, st)


def test_case_surfaces_values():
    E = np.array([[0.5, -0.8]])
    Ed = np.array([[-0.3, 0.0]])
    Ht = np.array([[0.4, 0.9]])
    z = np.zeros((1, 2))
    c1 = make_surface("case1")
    out = c1.evaluate(E, Ed, z, Ht, None, 0.0, z, rho=2.0)
    np.testing.assert_allclose(out.sigma, Ed + 7 * 4 / (4 - E ** 2) * sig(E, 2))
    np.testing.assert_allclose(out.F, Ht)
    # rho = inf (beta >= 1) -> plain gain k1; rho from qppc_out.beta when not given
    out = c1.evaluate(E, Ed, z, Ht, None, 0.0, z, rho=math.inf)
    np.testing.assert_allclose(out.sigma, Ed + 7 * sig(E, 2))
    qp = _QP(z, z, z, z, 0.5, 0.0)                              # envelope tan(pi/4) = 1
    out = c1.evaluate(E * 0.5, Ed, z, Ht, qp, 0.0, z)
    np.testing.assert_allclose(out.sigma, Ed + 7 / (1 - (E * 0.5) ** 2) * sig(E * 0.5, 2))
    with pytest.raises(DomainError) as ei:
        c1.evaluate(E, Ed, z, Ht, None, 3.0, z, rho=np.array([[1.0, 0.7]]))
    assert ei.value.arm == 0 and ei.value.joint == 1 and ei.value.time == 3.0
    assert not c1.uses_qppc and not c1.has_integral

    c2 = make_surface("case2")
    st = np.array([[1.0, -2.0]])
    out = c2.evaluate(E, Ed, z, Ht, None, 0.0, st)
    np.testing.assert_allclose(out.sigma, Ed + 0.2 * st)
    np.testing.assert_allclose(out.state_dot, sig(E, 2))
    np.testing.assert_allclose(out.F, Ht)

    c3 = make_surface("case3", eps=0.0)
    out = c3.evaluate(E, Ed, z, Ht, None, 0.0, z)
    np.testing.assert_allclose(out.sigma, E + 9 * sig(E, 2) + 7 * sig(Ed, 2))
    np.testing.assert_allclose(out.F, 14 * np.abs(Ed) * Ht)
    assert out.F[0, 1] == 0.0                                  # F -> 0 at Ė = 0 (exact)


def test_case3_gain_regularised_at_zero_velocity_error():
    """Default eps keeps F > 0 and finite at Ė = 0, for k9 > 1 and k9 < 1."""
    z = np.zeros((2, 2))
    Ht = np.full((2, 2), 0.5)
    for k9 in (2.0, 0.5):
        out = Case3Surface(Case3Params(k9=k9)).evaluate(z, z, z, Ht, None, 0.0, z)
        assert np.all(np.isfinite(out.F)) and np.all(out.F > 0)
        np.testing.assert_allclose(out.dsigma_dqdot, 7 * k9 * 1e-3 ** (k9 - 1))
    with pytest.raises(ParameterError, match="Case3Params.eps"):
        Case3Params(k9=0.5, eps=0.0)


@pytest.mark.parametrize("cls,field,value", [
    (AGITSMCParams, "a1", -1.0), (AGITSMCParams, "a2", 0.0), (AGITSMCParams, "b3", -0.2),
    (AGITSMCParams, "c1", 0.0), (AGITSMCParams, "c2", -2.0), (AGITSMCParams, "c1", math.nan),
    (AGITSMCParams, "gain_exponent", "3c"), (AGITSMCParams, "input_gain", "approx"),
    (Case1Params, "k1", -7.0), (Case1Params, "k2", 0.0), (Case1Params, "k3", -2.0),
    (Case2Params, "k4", -0.2), (Case2Params, "k5", 0.0),
    (Case3Params, "k6", -9.0), (Case3Params, "k7", 0.0), (Case3Params, "k8", 0.0),
    (Case3Params, "k9", -2.0), (Case3Params, "eps", -1e-3),
])
def test_params_rejected_naming_field(cls, field, value):
    with pytest.raises(ParameterError, match=rf"{cls.__name__}\.{field}"):
        cls(**{field: value})


def test_params_frozen_and_factory():
    p = AGITSMCParams()
    with pytest.raises(Exception):
        p.a1 = 3.0                                             # frozen
    assert (p.a1, p.a2, p.b3, p.c1, p.c2) == (10.0, 7.0, 0.2, 2.0, 2.0)
    assert (Case1Params().k1, Case1Params().k2, Case1Params().k3) == (7.0, 2.0, 2.0)
    assert (Case2Params().k4, Case2Params().k5) == (0.2, 2.0)
    c3 = Case3Params()
    assert (c3.k6, c3.k7, c3.k8, c3.k9) == (9.0, 2.0, 7.0, 2.0)
    assert set(SURFACE_PARAMS) == {"agitsmc", "case1", "case2", "case3"}
    for kind in SURFACE_PARAMS:
        s = make_surface(kind)
        assert s.name == kind
        assert isinstance(make_surface(kind, SURFACE_PARAMS[kind]()).params, SURFACE_PARAMS[kind])
    assert make_surface("agitsmc", AGITSMCParams(a1=3.0), c1=1.0).params == AGITSMCParams(a1=3.0, c1=1.0)
    assert make_surface("case2", {"k4": 0.5}).params.k4 == 0.5
    with pytest.raises(ParameterError, match="kind"):
        make_surface("case4")
    with pytest.raises(ParameterError, match="unknown field"):
        make_surface("case1", k9=3.0)
    with pytest.raises(ParameterError):
        make_surface("case1", AGITSMCParams())
