"""Issue 18's fast paths give the numbers of the plain ones: the table-argument steps
(mmctl.sim.packed) against the same kernels called with every array, the controller's
M⁻¹-only Pinocchio calls against the ABA + M⁻¹ pair and an independent inverse of the
mass matrix, and the IRL window integral against a trapezoid summed in numpy."""
from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from mmctl.control.learner_params import CNNODPParams
from mmctl.control.learners import CNNODP
from mmctl.sim import kernels as sk
from mmctl.sim import packed
from mmctl.sim.bench import tiled_scenario
from mmctl.sim.jit_step import compiled_packed_step, compiled_step
from mmctl.sim.network import attach
from mmctl.sim.plan import Plan
from mmctl.sim.scenario import load_scenario
from mmctl.sim.system import System, stacked_aba_minv, stacked_minv

_ARRAYS = ("X", "XD", "S", "W", "TH", "ring", "wd", "ist", "fst", "IP", "LOG")


def _run(plan, use_table: bool, steps: int):
    sysm = plan.sysm
    aba = stacked_aba_minv(sysm.dynamics)
    X, S = plan.X, plan.S
    qf, dqf, tauf = X[sk.X_Q], X[sk.X_DQ], S[sk.S_TAUF]
    if use_table:
        step, tbl, keep, _ = compiled_packed_step(plan, announce=False)
    else:
        step, _ = compiled_step(plan, announce=False)
    for k in range(steps):
        ddq0, Minv = aba(qf, dqf, tauf)
        code = (step(k, tbl, ddq0, Minv) if use_table
                else step(*plan.args(k, ddq0, Minv)))
        assert code == 0
    out = {name: getattr(plan, name).copy() for name in _ARRAYS}
    out["LOG"] = out["LOG"][:int(plan.IP[sk.H_LI])]        # the rows written (np.empty)
    return out


@pytest.mark.parametrize("arms", [7, 120])
def test_table_step_equals_the_step_called_with_every_array(arms):
    """Bit for bit, over 150 steps (the learner's window fills at 51): the combined
    model's dense M⁻¹ at 7 arms, the batched backend's blocks at 120."""
    scen = load_scenario("paper")
    if arms != 7:
        scen = tiled_scenario(scen, arms)
    sysm = System(scen)
    out = []
    for use_table in (False, True):
        plan = Plan(sysm, 200, np.arange(min(arms, 7)))
        attach(plan)
        out.append(_run(plan, use_table, 150))
    for name in _ARRAYS:
        np.testing.assert_array_equal(out[1][name], out[0][name], err_msg=name)
    assert np.abs(out[0]["TH"]).max() > 0          # the learner did move θ̂
    assert len(out[0]["LOG"]) > 1


def test_table_refuses_arrays_the_kernel_would_misread():
    good = [np.zeros(3), np.zeros(2, dtype=np.int64)]
    spec = (("f", 1), ("i", 1))
    T, keep = packed.table(good, spec)
    assert T[0] == good[0].ctypes.data and T[1] == 3 and T[5] == 2 and keep[1] is good[1]
    bad_cases = [
        [np.zeros(6)[::2], good[1]],                  # not contiguous
        [np.zeros(3, dtype=np.float32), good[1]],     # wrong dtype
        [np.zeros((3, 1)), good[1]],                  # wrong dimension
        [good[0]],                                    # missing argument
    ]
    for arrays in bad_cases:
        with pytest.raises(ValueError, match="packed table"):
            packed.table(arrays, spec)


def test_controller_minv_alone_equals_the_engine_pair_and_the_inverse_mass_matrix():
    rng = np.random.default_rng(4)
    for arms in (7, 120):
        scen = load_scenario("paper")
        if arms != 7:
            scen = tiled_scenario(scen, arms)
        dyn = System(scen).dynamics
        m = dyn.n * dyn.dof
        q = rng.uniform(-2, 2, m)
        dq = rng.uniform(-1, 1, m)
        pair = stacked_aba_minv(dyn)(q, dq, rng.normal(size=m))[1].copy()
        alone = np.array(stacked_minv(dyn)(q))
        if arms == 7:                       # dense (nv, nv), upper triangle meaningful
            iu = np.triu_indices(m)
            np.testing.assert_array_equal(alone[iu], pair[iu])
            M = pin.crba(dyn.model, pin.Data(dyn.model), q)
            ref = np.linalg.inv(np.triu(M) + np.triu(M, 1).T)
            np.testing.assert_allclose(alone[iu], ref[iu], rtol=1e-10, atol=1e-12)
        else:                               # stacked per-arm blocks (nv, N)
            np.testing.assert_array_equal(alone, pair)
            blocks = alone.reshape(dyn.n, dyn.dof, dyn.dof)
            ref = np.linalg.inv(dyn.mass_matrix(q.reshape(dyn.n, dyn.dof)))
            np.testing.assert_allclose(blocks, ref, rtol=1e-10, atol=1e-12)


def test_window_integral_is_the_discounted_trapezoid_of_the_samples():
    """∫ of eq. 34 = Σ (t_i − t_{i−1}) (N_i e^{−w(t_i − t1)} + N_{i−1} e^{−w(t_{i−1} − t1)}) / 2
    over the window's samples, N = Qσ² + Rτ², summed here in numpy."""
    dt, Tw, w, Q, R = 1e-3, 0.02, 2.0, 1.5, 0.7
    lr = CNNODP(CNNODPParams(lam=0.5, w=w, Tw=Tw, Q=Q, R=R, replay=False), (2, 3), dt, 2)
    rng = np.random.default_rng(7)
    theta = rng.normal(size=(2, 3, 2))
    hist = []
    for k in range(60):
        t = k * dt
        s = rng.normal(size=(2, 3))
        tau = rng.normal(size=(2, 3))
        lr.theta_dot(t, s, tau, np.stack([s ** 2, np.sin(s)], axis=-1), theta)
        hist.append((t, Q * s * s + R * tau * tau))
    M = int(round(Tw / dt))
    win = hist[-(M + 1):]
    ts = np.array([h[0] for h in win])
    Ns = np.array([h[1] for h in win])
    wts = np.exp(-w * (ts - ts[0]))[:, None, None]
    expect = np.sum(np.diff(ts)[:, None, None] * 0.5 * (Ns[1:] * wts[1:] + Ns[:-1] * wts[:-1]),
                    axis=0)
    I, _, _ = lr.window_data
    np.testing.assert_allclose(I, expect, rtol=1e-13)
    assert math.isfinite(float(I.sum())) and np.all(I > 0)


@pytest.mark.parametrize("k0", [0, 63_900, 127_950, 255_980])
def test_window_weights_are_the_exp_of_each_offset_across_binades(k0):
    """The window's weights, kept from step to step per sample age (irl_record's
    cache), equal math.exp(−w (t_i − t1)) of that step's offsets bit for bit, also as
    t = k dt crosses a power of two (0.064 .. 0.256 s, 64 s, 128 s, 256 s), where the
    offsets change in their last bits; and a reset empties the cache."""
    from mmctl.control import irl_kernels as irl
    m, K, cap, w, dt = 3, 2, 21, 0.7, 1e-3
    ring, wd, ist, fst = irl.new_window_state(m, K, cap, 4, True, dt, 1e-6 * dt, w, 1.0,
                                              1.0, 1.0, 5 * dt)
    rng = np.random.default_rng(k0)
    times, wts0 = fst[irl.FW_SIZE:irl.FW_SIZE + cap], irl.FW_SIZE + cap
    checked = 0
    for k in range(k0, k0 + 400):
        irl.irl_record(k * dt, rng.normal(size=m), rng.normal(size=m),
                       rng.normal(size=(m, K)), ring, wd, ist, fst)
        if ist[irl.IW_COUNT] < cap:
            continue
        o = (ist[irl.IW_HEAD] + 1) % cap
        order = [(o + i) % cap for i in range(cap)]
        expect = [math.exp(-w * (times[i] - times[o])) for i in order]
        assert fst[wts0:wts0 + cap].tolist() == expect, k
        checked += 1
    assert checked == 400 - cap + 1
    c0 = fst.size - 4 * cap                              # the cache: then emptied by reset
    assert np.isfinite(fst[c0:c0 + cap]).all()
    irl.irl_reset(ist, fst, wd)
    assert np.isnan(fst[c0:c0 + cap]).all() and np.isnan(fst[c0 + 2 * cap:c0 + 3 * cap]).all()


def test_view_is_reshape_without_the_helper_call():
    """``_jit.view`` / ``iview`` (the kernels' reshape of a row) against numpy's reshape
    of the same elements, and writes through the view land in the array."""
    from numba import njit

    from mmctl._jit import iview, view

    @njit
    def rows(X, r, n, N):
        v = view(X[r], (n, N))
        v[n - 1, N - 1] = -1.0
        return v.copy()

    @njit
    def irows(a, o, n, N):
        return iview(a[o:], (n, N)).copy()

    X = np.arange(40.0).reshape(4, 10)
    expected = np.arange(20.0, 30.0).reshape(5, 2)
    expected[4, 1] = -1.0
    np.testing.assert_array_equal(rows(X, 2, 5, 2), expected)
    assert X[2, 9] == -1.0 and X[2, 8] == 28.0 and X[3, 0] == 30.0
    a = np.arange(30, dtype=np.int64)
    np.testing.assert_array_equal(irows(a, 6, 4, 6), a[6:30].reshape(4, 6))
