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
    right = next(a for a in fig7.axes if a.get_ylabel().endswith("t ≥ Ta"))
    assert right.collections, "fig07 right panel draws the min-max band"
    band = right.collections[0].get_paths()[0].vertices[:, 1]
    assert band.max() == pytest.approx(1.0, abs=1e-3) and band.min() == pytest.approx(-1.0, abs=1e-3)
    fig8 = F.fig08_observer_errors(traj, meta)
    assert any(a.get_title().startswith("first") for a in fig8.axes[0].child_axes)
    fig10 = C.fig_convergence({"AGITSMC": (traj, meta)}, 0,
                              window=C.convergence_window({"AGITSMC": (traj, meta)}, 0))
    assert fig10.axes[1].get_yscale() == "log"


# ------------------------------------------------ issue 21: figures that tell the truth
from mmctl.analysis import figure_panels as P  # noqa: E402


def test_coincident_groups_finds_equal_curves_and_only_those():
    t = np.linspace(0.0, 10.0, 501)
    base = np.stack([np.exp(-t * k) for k in (1.0, 2.0, 3.0)], axis=1)       # 3 distinct
    y = base[:, [0, 1, 0, 2, 1, 0]][:, :, None]                              # 6 followers
    y = np.concatenate([y, -y], axis=2)
    assert P.coincident_groups(y) == [[0, 2, 5], [1, 4], [3]]
    # a difference just above the tolerance separates; round-off below it does not
    y2 = y.copy()
    y2[250, 2, 1] += 1e-7
    assert P.coincident_groups(y2) == [[0, 5], [1, 4], [2], [3]]
    y3 = y.copy()
    y3[:, 5] += 1e-13
    assert P.coincident_groups(y3) == [[0, 2, 5], [1, 4], [3]]
    meta = {"arm_names": ["R-1", "R-2", "R-3", "R-4", "R-5", "R-6"]}
    assert P.group_labels([[0, 2, 5], [1, 4], [3]], meta, hops=[1, 2, 1, 3, 2, 1]) == [
        "followers 1, 3, 6 (R-1, R-3, R-6; identical; 1 hop)",
        "followers 2, 5 (R-2, R-5; identical; 2 hops)", "follower 4 (R-4, 3 hops)"]


def _observer_traj(n=7, T=30.0):
    """Observer errors that depend only on a follower's hop distance from the leader (the
    paper graph: hops 1, 2, 3, 1, 2, 3, 4), as the distributed observer's do."""
    t = np.arange(0.0, T + 1e-9, 0.01)
    hops = [1, 2, 3, 1, 2, 3, 4]
    ep = np.stack([np.exp(-t / (0.2 * h)) * h for h in hops], axis=1)
    qhat = np.stack([ep, 0.5 * ep], axis=2)
    return {"t": t, "qhat": qhat, "v": -qhat, "q_L": np.zeros((t.size, 2)),
            "v_0": np.zeros((t.size, 2))}


def test_fig08_legend_groups_the_followers_whose_curves_coincide():
    A = [[0, 0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 1, 0, 0], [0, 1, 0, 0, 0, 0, 0],
         [0, 0, 0, 0, 0, 0, 0], [0, 1, 0, 1, 0, 0, 0], [0, 0, 0, 0, 1, 0, 0],
         [0, 0, 1, 0, 0, 1, 0]]
    meta = {"arm_names": [f"R-{k}" for k in range(1, 8)],
            "graph": {"adjacency": A, "pinned": [1, 0, 0, 1, 0, 0, 0]}}
    fig = F.fig08_observer_errors(_observer_traj(), meta)
    (legend,) = fig.legends
    texts = [x.get_text() for x in legend.get_texts()]
    assert texts == ["followers 1, 4 (R-1, R-4; identical; 1 hop)",
                     "followers 2, 5 (R-2, R-5; identical; 2 hops)",
                     "followers 3, 6 (R-3, R-6; identical; 3 hops)",
                     "follower 7 (R-7, 4 hops)"]
    assert len(fig.axes[0].get_lines()) == 4                  # one curve per group
    assert "4 distinct curves for 7 followers" in fig._suptitle.get_text()
    # followers that differ are listed one by one
    tr = _observer_traj()
    tr["qhat"][:, 3] *= 1.01
    texts = [x.get_text() for x in F.fig08_observer_errors(tr, meta).legends[0].get_texts()]
    assert "follower 1 (R-1, 1 hop)" in texts and "follower 4 (R-4, 1 hop)" in texts


def _torque_run(saturate: bool, n=3, T=120.0):
    t = np.arange(0.0, T + 1e-9, 0.01)
    spike = 700.0 * np.exp(-((t - 12.0) / 0.3) ** 2)
    tau = (9.8 + 0.3 * np.sin(3 * t) + spike)[:, None, None] * np.ones((1, n, 2))
    meta = {"qppc": {"Ta": 20.0}, "actuators": {"saturate": saturate},
            "effort_limit": [[500.0, 60.0], [800.0, 60.0], [650.0, 60.0]],
            "faults": [{"onset": 100.0}]}
    return {"t": t, "tau_cmd": tau}, meta


def _hlines(ax) -> set[float]:
    out = set()
    for ln in ax.get_lines():
        y = np.asarray(ln.get_ydata(), dtype=float)
        x = np.asarray(ln.get_xdata(), dtype=float)
        if y.size == 2 and y[0] == y[1] and tuple(x) == (0.0, 1.0):   # an axhline
            out.add(round(float(y[0]), 9))
    return out


def test_fig07_draws_the_effort_limits_only_when_saturation_is_on():
    traj, meta = _torque_run(saturate=True)
    fig = F.fig07_control_inputs(traj, meta)
    full_1, zoom_1, _, full_2 = fig.axes[:4]
    # joint 1: every arm's own limit, both signs, on the full and the zoom panel
    want = {500.0, -500.0, 800.0, -800.0, 650.0, -650.0}
    assert want <= _hlines(full_1) and want <= _hlines(zoom_1)
    assert {60.0, -60.0} <= _hlines(full_2)                   # joint 2: one shared limit
    texts = [x.get_text() for x in fig.legends[0].get_texts()]
    assert any(s.startswith("effort limits ±u_max (saturation on") for s in texts)
    traj, meta = _torque_run(saturate=False)
    fig = F.fig07_control_inputs(traj, meta)
    assert not ({500.0, 60.0} & _hlines(fig.axes[0]))
    assert "no saturation: effort limits not applied" in fig._suptitle.get_text()


def test_fig07_symlog_is_linear_over_the_steady_state_and_keeps_the_spike():
    traj, meta = _torque_run(saturate=False)
    fig = F.fig07_control_inputs(traj, meta)
    full, zoom, right = fig.axes[:3]
    for ax in (full, zoom):
        assert ax.get_yscale() == "symlog"
        lin = ax.yaxis.get_transform().linthresh
        assert 9.8 < lin < 10.2                       # the steady-state magnitude
        assert ax.get_ylim()[1] > 700.0               # the spike is on the axis
    assert zoom.get_xlim() == pytest.approx((0.0, 25.0))      # 0 .. Ta + 5 s
    assert right.get_yscale() == "linear"
    # the binned panel: per arm a min-max band and a mean line
    band = right.collections[0].get_paths()[0].vertices[:, 1]
    assert band.max() == pytest.approx(10.1, abs=0.01) and band.min() == pytest.approx(9.5, abs=0.01)
    means = [ln for ln in right.get_lines() if np.asarray(ln.get_xdata()).size > 2]
    assert len(means) == 3 and all(abs(np.mean(ln.get_ydata()) - 9.8) < 0.05 for ln in means)


def test_transient_zoom_panels_on_fig05_06_09():
    traj, meta = _run(decay=4.0, T=120.0)
    n = 3
    T = traj["t"].size
    traj["theta"] = np.zeros((T, n, 2, 4))
    for fn, ncols in ((F.fig05_angle_tracking, 2), (F.fig06_tracking_errors, 3),
                      (F.fig09_critic_weights, 2)):
        fig = fn(traj, meta)
        assert len(fig.axes) == 2 * ncols, fn.__name__
        zoom = fig.axes[1]
        assert zoom.get_xlim() == pytest.approx((0.0, 25.0)), fn.__name__
        assert fig.axes[0].get_xlim()[1] >= 119.0             # the full horizon is kept
    # a run not much longer than Ta + 5 s needs no zoom
    traj, meta = _run(decay=4.0, T=30.0)
    assert P.transient_window(traj["t"], meta) is None
    assert len(F.fig05_angle_tracking(traj, meta).axes) == 2


def test_fault_onsets_are_marked_only_within_the_run():
    traj, meta = _torque_run(saturate=False, T=120.0)
    right = F.fig07_control_inputs(traj, meta).axes[2]
    assert any(np.allclose(ln.get_xdata(), 100.0) for ln in right.get_lines())
    short = {k: v[:5001] for k, v in traj.items()}            # 0-50 s: onset after the end
    right = F.fig07_control_inputs(short, meta).axes[-1]
    assert right.get_xlim()[1] < 60.0
    assert not any(np.allclose(ln.get_xdata(), 100.0) for ln in right.get_lines())


def test_symlog_ticks_are_zero_the_threshold_and_decades_beyond_it():
    traj, meta = _torque_run(saturate=False)
    ax = F.fig07_control_inputs(traj, meta).axes[0]
    ticks = list(ax.get_yticks())
    lin = ax.yaxis.get_transform().linthresh
    L = float(f"{lin:.2g}")
    assert 0.0 in ticks and L in ticks and 100.0 in ticks
    # nothing crowded into the linear range, and every tick on the axis
    assert all(abs(v) >= L or v == 0.0 for v in ticks)
    lo, hi = ax.get_ylim()
    assert all(lo <= v <= hi for v in ticks)
