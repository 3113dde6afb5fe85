"""The components of the controller step that select their own law (issue 18): the
feed-forward (feedforward_ht / feedforward_apply), the actuators (actuators_limit) and
the disturbance observer (dob_correct / dob_advance / dob_integrate), each checked
against an independent computation (numpy's inverse of M⁻¹, the observer's Python
methods, a clamp written here); and the named layouts (mmctl._kdata.Layout) and the
declared vector / selection checks (mmctl._params) against the schema's checkers."""
from __future__ import annotations

import numpy as np
import pytest

from mmctl._kdata import Layout
from mmctl.control import feedforward as ff
from mmctl.control import step_kernels as cs
from mmctl.control.actuators import Actuators
from mmctl.control.disturbance_observer import (DisturbanceObserver, DisturbanceObserverParams,
                                                dob_advance, dob_correct, dob_integrate)
from mmctl.control.feedforward import FeedForward
from mmctl.control.params import ActuatorParams

n, N = 2, 3
m = n * N


def _spd_blocks(rng):
    """Per-arm M⁻¹ blocks stacked (m, N), symmetric positive definite, and the dense
    block-diagonal (m, m) matrix."""
    blocks, dense = [], np.zeros((m, m))
    for i in range(n):
        A = rng.normal(size=(N, N))
        B = A @ A.T + N * np.eye(N)
        blocks.append(B)
        dense[i * N:(i + 1) * N, i * N:(i + 1) * N] = B
    return np.vstack(blocks), dense


@pytest.mark.parametrize("kind", ["none", "gravity", "nonlinear", "inverse_dynamics"])
def test_feedforward_laws(kind):
    rng = np.random.default_rng(1)
    stacked, dense = _spd_blocks(rng)
    kd = FeedForward(kind).kernel_data()
    u, row = rng.normal(size=m), rng.normal(size=m)
    for Minv in (stacked, dense):
        Ht = np.full(m, np.nan)
        ff.feedforward_ht(kd.iprm, Minv, Ht, n, N)
        out = np.full(m, np.nan)
        ff.feedforward_apply(kd.iprm, Minv, u, row, out, n, N)
        if kind == "inverse_dynamics":
            np.testing.assert_array_equal(Ht, 1.0)
            np.testing.assert_allclose(out, np.linalg.solve(dense, u) + row, rtol=1e-12)
        else:
            np.testing.assert_array_equal(Ht, np.diag(dense))
            np.testing.assert_array_equal(out, u if kind == "none" else u + row)


@pytest.mark.parametrize("saturate, mode", [(False, "clamp"), (True, "clamp"), (True, "scale")])
def test_actuators_limit_selects_its_law(saturate, mode):
    rng = np.random.default_rng(2)
    limit = rng.uniform(0.5, 1.5, size=(n, N))
    act = Actuators(ActuatorParams(saturate=saturate, mode=mode), limit)
    kd = act.kernel_data()
    tau_u = 3.0 * rng.normal(size=m)
    ffrow = np.zeros(m)
    tau_c, sat = np.full(m, np.nan), np.zeros(m)
    nsat = cs.actuators_limit(kd.prm, kd.iprm, tau_u.copy(), ffrow, N, sat, tau_c)
    lim = limit.reshape(-1)
    if not saturate:
        np.testing.assert_array_equal(tau_c, tau_u)
        assert nsat == 0 and not sat.any()
    elif mode == "clamp":
        np.testing.assert_array_equal(tau_c, np.clip(tau_u, -lim, lim))
        assert nsat == int(np.sum(np.abs(tau_u) > lim))
    else:               # one factor per arm, every joint within its limit, direction kept
        for i in range(n):
            a, b = tau_u[i * N:(i + 1) * N], tau_c[i * N:(i + 1) * N]
            alpha = b / a
            np.testing.assert_allclose(alpha, alpha[0], rtol=1e-12)
            assert 0.0 < alpha[0] <= 1.0
            assert np.all(np.abs(b) <= lim[i * N:(i + 1) * N] * (1 + 1e-12))


@pytest.mark.parametrize("K, inner", [(0.0, True), (30.0, True), (30.0, False)])
def test_dob_kernels_follow_the_observer_equations(K, inner):
    rng = np.random.default_rng(3)
    stacked, dense = _spd_blocks(rng)
    dob = DisturbanceObserver(DisturbanceObserverParams(bandwidth=K), inner_loop=inner)
    kd = dob.kernel_data()
    on = K > 0 and inner
    z, dq, u = rng.normal(size=m), rng.normal(size=m), rng.normal(size=m)
    ahat, ueff = np.zeros(m), np.full(m, np.nan)
    dob_correct(kd.prm, kd.iprm, z, dq, u, ahat, ueff)
    a_ref = dob.estimate(z, dq)
    np.testing.assert_allclose(ueff, u - a_ref if on else u, rtol=1e-14)
    tau_u = rng.normal(size=m)
    tau_c = np.clip(tau_u, -0.3, 0.3)
    zdot = np.zeros(m)
    ueff0 = ueff.copy()
    dob_advance(kd.prm, kd.iprm, stacked, tau_u, tau_c, 1, ahat, ueff, zdot, n, N)
    if on:    # a clamped command is not read as a disturbance: u_eff += M⁻¹ (τc − τu)
        u_ref = ueff0 + dense @ (tau_c - tau_u)
        np.testing.assert_allclose(ueff, u_ref, rtol=1e-12)
        np.testing.assert_allclose(zdot, dob.derivative(z, dq, u_ref), rtol=1e-12)
    else:
        np.testing.assert_array_equal(zdot, 0.0)
    z1 = z.copy()
    dob_integrate(kd.iprm, 0.01, z1, zdot + 1.0)
    np.testing.assert_array_equal(z1, z + 0.01 * (zdot + 1.0) if on else z)


def test_layout_numbers_follow_the_declared_order():
    L = Layout("toy", ("a", ("blk", 3), "b", ("none", 0), "c"), start=2)
    assert L("a", "blk", "b", "none", "c") == (2, 3, 6, 7, 7)
    assert L.size == 8 and L.span("blk") == (3, 3) and L.names[-1] == "c"
    with pytest.raises(AttributeError, match="declared: a, blk"):
        L.d
    with pytest.raises(ValueError, match="twice"):
        Layout("toy", ("a", "a"))
    for hidden in ("size", "names", "span", "_x"):     # a name may not hide an attribute
        with pytest.raises(ValueError, match="would hide"):
            Layout("toy", ("a", hidden))
    # the engine's rows: every row of every layout belongs to exactly one name
    from mmctl.sim import layout as sl
    for lay in (sl.SROWS, sl.XROWS, sl.HEADER, sl.COMPONENTS, cs.CW, cs.CX):
        owner = np.zeros(lay.size, dtype=int)
        for name in lay.names:
            first, count = lay.span(name)
            owner[first:first + count] += 1
        assert np.all(owner == 1), lay


VALUES = [1.0, -2, [1.0, 2.0], [], ["x"], "neutral", "mid", True, [True], [1, 1], [0], [1, 3],
          "all", "default", float("nan"), [float("inf")], {"a": 1}, None]


def test_declared_vector_and_selection_checks_agree_with_the_schema():
    """The same declaration checked two ways: by the dataclass (mmctl._params) and by
    the scenario schema built from it (mmctl.sim.schema.checker_for_param)."""
    from mmctl._params import Selection, Vector, declaration
    from mmctl.sim import schema as sc
    from mmctl.sim.scenario_config import InitialConfig, SimulationConfig
    for cls, key in ((InitialConfig, "q"), (InitialConfig, "dq"), (SimulationConfig, "log_arms")):
        p = declaration(cls, key)
        assert isinstance(p.check, (Vector, Selection))
        check = sc.checker_for_param(p)
        for v in VALUES:
            try:
                check(v)
                file_ok = True
            except sc.Bad:
                file_ok = False
            assert p.check.holds(v) == file_ok, (cls.__name__, key, v)
