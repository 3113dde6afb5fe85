"""Issue 12 figure fixes: binned envelopes (fig06/fig07 right panels), the settling-time
window of the convergence figures (fig10/fig11) and the transient inset of fig08."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mmctl.analysis import comparison_figures as C
from mmctl.analysis import figures as F


def test_bin_stats_matches_a_brute_force_binning():
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 10.0, 1001)
    y = rng.standard_normal((t.size, 3))
    y[17, 1] = np.nan                                   # ignored, not propagated
    tc, mn, mx, mean = F.bin_stats(t, y, nbins=10)
    edges = np.linspace(0.0, 10.0, 11)
    idx = np.searchsorted(t, edges[:-1])
    for b in range(10):
        sl = slice(idx[b], idx[b + 1] if b < 9 else t.size)
        np.testing.assert_allclose(mn[b], np.nanmin(y[sl], axis=0))
        np.testing.assert_allclose(mx[b], np.nanmax(y[sl], axis=0))
        np.testing.assert_allclose(mean[b], np.nanmean(y[sl], axis=0))
        assert tc[b] == pytest.approx(0.5 * (t[sl][0] + t[sl][-1]))


def _run(decay: float, T: float = 60.0, n: int = 3, beta_inf: float = 0.5):
    """E = 2 exp(-t / decay) on every arm and joint; QPPC with Ta = 20 s."""
    t = np.arange(0.0, T + 1e-9, 0.01)
    E = np.broadcast_to(2.0 * np.exp(-t / decay)[:, None, None], (t.size, n, 2)).copy()
    meta = {"qppc": {"beta0": 10.0, "beta_inf": beta_inf, "Ta": 20.0}, "dt": 0.001,
            "log_dt": 0.01}
    traj = {"t": t, "E": E, "q": E + 0.1, "q_L": np.zeros((t.size, 2)),
            "beta": np.where(t < 20.0, 10.0 + (beta_inf - 10.0) * t / 20.0, beta_inf),
            "envelope": np.tan(np.pi * np.where(t < 20.0, 10.0 + (beta_inf - 10.0) * t / 20.0,
                                               beta_inf) / 2.0)}
    return traj, meta


def test_settling_time_matches_the_analytic_crossing():
    traj, meta = _run(decay=4.0)
    thr = C.SETTLE_BAND * math.tan(math.pi * 0.5 / 2.0)      # 0.02 tan(pi beta_inf / 2)
    expected = -4.0 * math.log(thr / 2.0)                    # 2 exp(-t/4) = thr
    ts = C.settling_time_of(traj, meta, 0)
    assert ts == pytest.approx(expected, abs=0.011)
    # the convergence window ends after the slowest run settles, not at 10 s
    slow = _run(decay=8.0)
    lo, hi = C.convergence_window({"a": (traj, meta), "b": slow}, 0)
    t_slow = -8.0 * math.log(thr / 2.0)
    assert lo == 0.0 and hi >= 1.25 * t_slow and hi <= 1.25 * t_slow + 5.0
    never = _run(decay=1e9)
    assert C.settling_time_of(*never, 0) is None
    assert C.convergence_window({"x": never}, 0) == (0.0, 10.0)


def test_transient_end_zooms_on_the_first_seconds():
    t = np.arange(0.0, 350.0, 0.01)
    err = np.exp(-t / 0.3)[:, None] * np.array([[1.0, -0.5]])
    tz = F._transient_end(t, err)
    # oracle: |err| < 1 % of its peak from t = 0.3 ln(100) on; the zoom is 1.5x that
    assert tz == pytest.approx(1.5 * 0.3 * math.log(100.0), abs=0.02)
    assert F._transient_end(t, np.sin(t)[:, None]) is None    # nothing to zoom on


def test_figures_draw_with_the_new_panels():
    traj, meta = _run(decay=4.0)
    n = 3
    T = traj["t"].size
    traj |= {"tau_cmd": np.sin(traj["t"] * 40)[:, None, None] * np.ones((1, n, 2)),
             "qhat": np.zeros((T, n, 2)), "v": np.zeros((T, n, 2)),
             "v_0": np.zeros((T, 2))}
    traj["qhat"][:, :, 0] = np.exp(-traj["t"] / 0.2)[:, None]
    fig7 = F.fig07_control_inputs(traj, meta)
    right = fig7.axes[1]
    assert right.collections, "fig07 right panel draws the min-max band"
    band = right.collections[0].get_paths()[0].vertices[:, 1]
    assert band.max() == pytest.approx(1.0, abs=1e-3) and band.min() == pytest.approx(-1.0, abs=1e-3)
    fig8 = F.fig08_observer_errors(traj, meta)
    assert any(a.get_title().startswith("first") for a in fig8.axes[0].child_axes)
    fig10 = C.fig_convergence({"AGITSMC": (traj, meta)}, 0,
                              window=C.convergence_window({"AGITSMC": (traj, meta)}, 0))
    assert fig10.axes[1].get_yscale() == "log"
