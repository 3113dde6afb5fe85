"""The paper's figures from a run's trajectory (Figures 3, 5-9) and from several runs
(Figures 10-19), as PNG.

Everything draws on :class:`matplotlib.figure.Figure` objects with the Agg canvas (no
pyplot, no global backend switch, no GUI), so it is safe in worker processes and tests.
Long traces are reduced before plotting with a min/max decimation (each bin of samples
keeps its minimum and maximum, in time order), so chatter stays visible as a band
while the figure stays fast. Files are written atomically (temporary file + rename).

Per-run figures (:func:`save_run_figures`): ``fig03_graph``, ``fig05_angle_tracking``,
``fig06_tracking_errors``, ``fig07_control_inputs``, ``fig08_observer_errors``,
``fig09_critic_weights``. fig05-07 and fig09 add a zoom on the transient (0 .. Ta + 5 s)
beside the full horizon; fig07's torque panels are symmetric-log with the effort
limits when the run saturates and per-arm min-max bands and means per bin after Ta;
fig08 draws coinciding followers once and groups them in the legend (helpers:
:mod:`mmctl.analysis.figure_panels`; drawing basics: :mod:`mmctl.analysis.figure_base`).

Comparison figures: :mod:`mmctl.analysis.comparison_figures` (same helpers). The
comparison figures (:func:`~mmctl.analysis.comparison_figures.save_comparison_figures`,
``runs = {label: (traj, meta)}``):

* ``kind="surfaces"``: fig10/fig11 convergence from 0 s until 1.25x the latest settling
  time of the strategies (at least 10 s; joint 1 / joint 2): top, arm 1's angle q
  against the leader's q_L; bottom, the mean over arms of |E| with each settling time; fig12/fig13
  error domain 20-350 s: the band [min, max] over arms of E and, on a log scale,
  max over arms of |E| with the QPPC envelope tan(π β / 2); fig14/fig15 control inputs
  tau_cmd 20-350 s, one panel per strategy, every arm.
* ``kind="learners"``: fig16/fig17 convergence 0-20 s (the QPPC funnel), fig18/fig19
  error domain 20-350 s, CNNODP against actor-critic.
"""
from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..errors import ParameterError
from . import figure_panels as P
from .figure_base import (DPI, MAX_POINTS, _arr, _bin_width, _colors, _env_final,  # noqa: F401
                          _finite_env, _follower_labels, _legend_right, _new_figure, _plot,
                          _status_suffix, _transient_end, bin_stats, decimate, save_figure)
from .metrics import envelope_from

__all__ = [
    "fig03_graph", "fig05_angle_tracking", "fig06_tracking_errors", "fig07_control_inputs",
    "fig08_observer_errors", "fig09_critic_weights", "save_run_figures", "save_figure",
    "decimate", "RUN_FIGURES", "bin_stats",
]

_TAU_BINS = 150            # fig07 right: ~one disturbance period (2 pi / 3 s) per bin

RUN_FIGURES = ("fig03_graph", "fig05_angle_tracking", "fig06_tracking_errors",
               "fig07_control_inputs", "fig08_observer_errors", "fig09_critic_weights")
# --------------------------------------------------------------------------- per run
def _graph_layout(A: np.ndarray, b: np.ndarray):
    n = A.shape[0]
    depth = np.full(n, -1)
    frontier = [i for i in range(n) if b[i]]
    for i in frontier:
        depth[i] = 1
    d = 1
    while frontier:
        nxt = []
        for i in range(n):
            if depth[i] < 0 and any(A[i, j] and depth[j] == d for j in frontier):
                depth[i] = d + 1
                nxt.append(i)
        frontier, d = nxt, d + 1
    unreachable = depth < 0
    maxd = int(depth.max()) if (depth > 0).any() else 0
    depth = np.where(unreachable, maxd + 1, depth)
    pos = {0: (0.0, 0.0)}  # leader
    for dd in sorted(set(depth.tolist())):
        members = [i for i in range(n) if depth[i] == dd]
        m = len(members)
        for k, i in enumerate(members):
            pos[i + 1] = (float(dd), (m - 1) / 2.0 - k)
    return pos, unreachable


def fig03_graph(meta: Mapping) -> Figure:
    """Figure 3: the communication digraph, leader (node 0) and followers 1..n, from
    ``meta["graph"]`` (``adjacency[i][j] = a_ij``: follower i receives from j;
    ``pinned[i] = b_i``: i receives from the leader). Followers are placed by their hop
    distance from the leader; followers the leader does not reach are drawn in red."""
    g = meta.get("graph")
    if not g or "adjacency" not in g or "pinned" not in g:
        raise ParameterError("fig03_graph: meta has no graph {adjacency, pinned}")
    A = np.asarray(g["adjacency"], dtype=float)
    b = np.asarray(g["pinned"], dtype=float)
    n = A.shape[0]
    if A.shape != (n, n) or b.shape != (n,):
        raise ParameterError(f"fig03_graph: adjacency {A.shape} / pinned {b.shape} do not match")
    pos, unreachable = _graph_layout(A, b)
    cols = max(p[0] for p in pos.values())
    rows = max(abs(p[1]) for p in pos.values())
    fig = _new_figure(min(2.5 + 1.7 * cols, 14.0), max(4.0, 2.6 + 1.2 * rows))
    ax = fig.add_subplot()
    edge_kw = dict(arrowstyle="-|>", mutation_scale=14, shrinkA=15, shrinkB=15, lw=1.3)
    for i in range(n):          # receiver
        for j in range(n):      # sender
            if i != j and A[i, j]:
                ax.annotate("", xy=pos[i + 1], xytext=pos[j + 1],
                            arrowprops=dict(color="#4a6fa5",
                                            connectionstyle="arc3,rad=0.18", **edge_kw))
                if A[i, j] != 1:
                    mx = (pos[i + 1][0] + pos[j + 1][0]) / 2
                    my = (pos[i + 1][1] + pos[j + 1][1]) / 2
                    ax.text(mx, my, f"{A[i, j]:g}", fontsize=7, color="#4a6fa5")
        if b[i]:
            ax.annotate("", xy=pos[i + 1], xytext=pos[0],
                        arrowprops=dict(color="#c0392b", connectionstyle="arc3,rad=0.0",
                                        **{**edge_kw, "lw": 2.0}))
    ax.scatter([pos[0][0]], [pos[0][1]], s=900, c="#f5d76e", edgecolors="k", zorder=3)
    ax.text(*pos[0], "L", ha="center", va="center", fontsize=11, fontweight="bold", zorder=4)
    for i in range(n):
        face = "#f1948a" if unreachable[i] else "#aed6f1"
        ax.scatter([pos[i + 1][0]], [pos[i + 1][1]], s=900, c=face, edgecolors="k", zorder=3)
        ax.text(*pos[i + 1], str(i + 1), ha="center", va="center", fontsize=11, zorder=4)
    handles = [Line2D([], [], color="#c0392b", lw=2, marker=">", label="leader → follower i (b_i = 1)"),
               Line2D([], [], color="#4a6fa5", lw=1.3, marker=">", label="follower j → follower i (a_ij ≠ 0)"),
               Line2D([], [], ls="", marker="o", ms=10, mfc="#f5d76e", mec="k", label="leader L"),
               Line2D([], [], ls="", marker="o", ms=10, mfc="#aed6f1", mec="k", label="follower")]
    if unreachable.any():
        handles.append(Line2D([], [], ls="", marker="o", ms=10, mfc="#f1948a", mec="k",
                              label="follower not reached by the leader"))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.02), ncol=2,
              fontsize=8, frameon=False)
    ax.set_xlim(-0.6, cols + 0.6)
    ax.set_ylim(-rows - 0.6, rows + 0.6)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(f"Figure 3: communication graph, 1 leader and {n} followers "
                 "(columns: hops from the leader)", fontsize=10)
    return fig


def _joint_axes(fig: Figure, N: int, ncols: int = 1, sharex=True, width_ratios=None):
    return fig.subplots(N, ncols, sharex=sharex, squeeze=False, width_ratios=width_ratios)


def _Ta(meta: Mapping) -> float:
    return float((meta.get("qppc") or {}).get("Ta", 0.0) or 0.0)


def _zoom(ax_full, az, t: np.ndarray, tz: float, meta: Mapping) -> np.ndarray:
    """Set up a transient zoom panel ``az`` (t[0]..tz), mark its span on the full-horizon
    panel, draw Ta on both; returns the mask of the samples it shows."""
    Ta = _Ta(meta)
    az.set_xlim(t[0], tz)
    ax_full.axvspan(t[0], tz, color="#f4d03f", alpha=0.12, lw=0, zorder=0)
    for a in (ax_full, az):
        if Ta > 0:
            a.axvline(t[0] + Ta, color="0.4", ls=":", lw=1.0)
    return t <= tz + (t[1] - t[0] if t.size > 1 else 0.0)


def _zoom_title(az, t: np.ndarray, tz: float, meta: Mapping) -> None:
    az.set_title(P.zoom_axes_title(float(t[0]), tz, _Ta(meta)) + " (dotted: Ta)", fontsize=9)


def fig05_angle_tracking(traj: Mapping, meta: Mapping) -> Figure:
    """Figure 5: joint angles of the followers q_i,s and the leader q_L,s, per joint; the
    full horizon and (right) a zoom on the transient, 0 .. Ta + 5 s."""
    t, q, qL = _arr(traj, "t", "fig05"), _arr(traj, "q", "fig05"), _arr(traj, "q_L", "fig05")
    _, n, N = q.shape
    tz = P.transient_window(t, meta)
    fig = _new_figure(14 if tz else 10, 2.6 * N + 0.8)
    axes = _joint_axes(fig, N, 2 if tz else 1, sharex="col",
                       width_ratios=(1.6, 1) if tz else None)
    cols = _colors(n)
    labels = _follower_labels(meta, n)
    handles = []
    for s in range(N):
        ax = axes[s, 0]
        panels = [(ax, t, q[:, :, s], qL[:, s])]
        if tz:
            z = _zoom(ax, axes[s, 1], t, tz, meta)
            panels.append((axes[s, 1], t[z], q[z, :, s], qL[z, s]))
        for k, (a, tt, y, yl) in enumerate(panels):
            for i in range(n):
                ln = _plot(a, tt, y[:, i], color=cols[i], lw=1.0)
                if s == 0 and k == 0:
                    handles.append(ln[0])
            ll = _plot(a, tt, yl, color="k", lw=2.0, ls="--")
            a.grid(alpha=0.3)
        if s == 0:
            handles.insert(0, ll[0])
        ax.set_ylabel(f"q_{s + 1} (rad)")
    if tz:
        _zoom_title(axes[0, 1], t, tz, meta)
        axes[-1, 1].set_xlabel("time t (s)")
    axes[-1, 0].set_xlabel("time t (s)")
    _legend_right(fig, handles, ["leader q_L"] + labels)
    fig.suptitle("Figure 5: angle tracking, leader and followers"
                 + (" (right: the transient)" if tz else "") + _status_suffix(meta), fontsize=11)
    return fig


def fig06_tracking_errors(traj: Mapping, meta: Mapping) -> Figure:
    """Figure 6: angle errors E = q − q̂ per joint with the QPPC envelope ±tan(π β / 2)
    (drawn once β < 1); left linear, middle a zoom on the transient (0 .. Ta + 5 s),
    right |E| per time bin on a log scale."""
    t, E = _arr(traj, "t", "fig06"), _arr(traj, "E", "fig06")
    env = _finite_env(envelope_from(traj, meta))
    _, n, N = E.shape
    tz = P.transient_window(t, meta)
    fig = _new_figure(16 if tz else 12, 2.7 * N + 0.8)
    axes = _joint_axes(fig, N, 3 if tz else 2, sharex="col")
    cols = _colors(n)
    labels = _follower_labels(meta, n)
    handles = []
    ef = _env_final(env)
    emax = float(np.nanmax(np.abs(E))) if E.size else 1.0
    ylim = max(1.05 * emax, 1.5 * ef if ef else 0.0, 1e-6)
    for s in range(N):
        ax, axl = axes[s, 0], axes[s, -1]
        tc, _, amp, _ = bin_stats(t, np.abs(E[:, :, s]))
        panels = [(ax, t, E[:, :, s], env)]
        if tz:
            z = _zoom(ax, axes[s, 1], t, tz, meta)
            panels.append((axes[s, 1], t[z], E[z, :, s], env[z]))
        for k, (a, tt, y, en) in enumerate(panels):
            for i in range(n):
                ln = _plot(a, tt, y[:, i], color=cols[i], lw=0.9)
                if s == 0 and k == 0:
                    handles.append(ln[0])
            le = a.plot(tt, en, color="r", ls="--", lw=1.4)
            a.plot(tt, -en, color="r", ls="--", lw=1.4)
            a.set_ylim(-ylim, ylim)
            a.grid(alpha=0.3)
        _, _, _, mean_abs = bin_stats(t, np.abs(E[:, :, s]))
        for i in range(n):
            axl.plot(tc, amp[:, i] + 1e-300, color=cols[i], lw=1.0)   # upper envelope
            axl.plot(tc, mean_abs[:, i] + 1e-300, color=cols[i], lw=0.6, alpha=0.45)
        axl.plot(t, env, color="r", ls="--", lw=1.4)
        P.mark_faults(axl, meta, t)
        if s == 0:
            handles.insert(0, le[0])
        axl.set_yscale("log")
        pos = amp[np.isfinite(amp) & (amp > 0)]
        if pos.size:
            axl.set_ylim(max(float(np.min(pos)), 1e-12) / 2,
                         max(float(pos.max()), ef or 0) * 2)
        ax.set_ylabel(f"E_{s + 1} (rad)")
        axl.set_ylabel(f"|E_{s + 1}| (rad) per {_bin_width(t)}\nmax; faint: mean", fontsize=9)
        axl.grid(alpha=0.3)
    if tz:
        _zoom_title(axes[0, 1], t, tz, meta)
    for a in axes[-1]:
        a.set_xlabel("time t (s)")
    _legend_right(fig, handles, ["QPPC envelope ±tan(πβ/2)"] + labels)
    fig.suptitle("Figure 6: tracking errors E = q − q̂ and the QPPC envelope ("
                 + ("middle: the transient; " if tz else "") + "right: max and mean |E| per bin)"
                 + _status_suffix(meta), fontsize=11)
    return fig


def fig07_control_inputs(traj: Mapping, meta: Mapping, *, key: str = "tau_cmd") -> Figure:
    """Figure 7: commanded torques (``tau_cmd``) per joint. Left, the full horizon and
    (middle) the transient 0 .. Ta + 5 s on a symmetric-log axis, linear within the
    steady-state magnitude (shaded), with the effort limits (dashed) when the run
    saturates; right, t >= Ta per time bin: each arm's min-max band and mean."""
    t, tau = _arr(traj, "t", "fig07"), _arr(traj, key, "fig07")
    _, n, N = tau.shape
    Ta = _Ta(meta)
    tz = P.transient_window(t, meta)
    ncol = 3 if tz else 2
    fig = _new_figure(16 if tz else 12, 2.8 * N + 1.0)
    axes = _joint_axes(fig, N, ncol, sharex="col")
    cols = _colors(n)
    labels = _follower_labels(meta, n)
    after = t >= Ta
    steady_from = tz if tz else (t[0] + Ta if Ta > 0 else None)
    handles, extra, extra_labels = [], [], []
    for s in range(N):
        ax, az = axes[s, 0], axes[s, -1]
        lin = P.symlog_threshold(t, tau[:, :, s], steady_from)
        panels = [(ax, t, tau[:, :, s])]
        if tz:
            z = _zoom(ax, axes[s, 1], t, tz, meta)
            panels.append((axes[s, 1], t[z], tau[z, :, s]))
        for k, (a, tt, y) in enumerate(panels):
            for i in range(n):
                ln = _plot(a, tt, y[:, i], color=cols[i], lw=0.8)
                if s == 0 and k == 0:
                    handles.append(ln[0])
            P.set_symlog(a, lin)
            lim = P.draw_effort_limits(a, meta, s, cols)
            P.symlog_ticks(a)
            if lim and s == 0 and k == 0:
                extra.append(Line2D([], [], color="k", ls=(0, (5, 3)), lw=1.0))
                extra_labels.append("effort limits ±u_max (saturation on;\n"
                                    + ("all arms)" if len(lim) == 2 else "each arm's colour)"))
            a.grid(alpha=0.3)
        ax.set_ylabel(f"τ_{s + 1} (N·m), symlog: linear within ±{lin:.3g}")
        if after.sum() > 1:
            tc, mn, mx, mean = bin_stats(t[after], tau[after, :, s], _TAU_BINS)
            P.binned_envelopes(az, tc, mn, mx, mean, cols)
            P.mark_faults(az, meta, tc)
        else:
            az.text(0.5, 0.5, "no samples after Ta", transform=az.transAxes, ha="center")
        az.set_ylabel(f"τ_{s + 1} (N·m), t ≥ Ta")
        az.grid(alpha=0.3)
    if tz:
        _zoom_title(axes[0, 1], t, tz, meta)
    for a in axes[-1]:
        a.set_xlabel("time t (s)")
    if after.sum() > 1:
        from matplotlib.patches import Patch
        bw = _bin_width(t[after], _TAU_BINS)
        extra.append(Patch(color="0.5", alpha=0.35, lw=0))
        extra_labels.append(f"right: per arm, min–max band\nand mean (line) per {bw}")
    _legend_right(fig, handles + extra, labels + extra_labels)
    sat = ("effort limits dashed" if P.saturation_on(meta)
           else "no saturation: effort limits not applied")
    fig.suptitle(f"Figure 7: control inputs (commanded torque {key}); right: t ≥ Ta = "
                 f"{Ta:g} s, binned\n({sat})" + _status_suffix(meta), fontsize=11)
    return fig


def fig08_observer_errors(traj: Mapping, meta: Mapping) -> Figure:
    """Figure 8: observer errors q̂ − q_L (top row) and v − v_0 (bottom row), per joint.
    Followers whose curves coincide (:func:`figure_panels.coincident_groups`: the
    distributed observer's error depends on the hop distance) are drawn once and listed
    together in the legend."""
    t = _arr(traj, "t", "fig08")
    qhat, v = _arr(traj, "qhat", "fig08"), _arr(traj, "v", "fig08")
    qL, v0 = _arr(traj, "q_L", "fig08"), _arr(traj, "v_0", "fig08")
    _, n, N = qhat.shape
    ep, ev = qhat - qL[:, None, :], v - v0[:, None, :]
    groups = P.coincident_groups(np.concatenate([ep, ev], axis=2))
    hops = None
    g = meta.get("graph") or {}
    if "adjacency" in g and "pinned" in g and np.shape(g["pinned"]) == (n,):
        pos, unreached = _graph_layout(np.asarray(g["adjacency"], dtype=float),
                                       np.asarray(g["pinned"], dtype=float))
        hops = [None if unreached[i] else int(pos[i + 1][0]) for i in range(n)]
    fig = _new_figure(5 * N + 3, 6)
    axes = fig.subplots(2, N, sharex=True, squeeze=False)
    cols = _colors(n)
    labels = P.group_labels(groups, meta, hops)
    handles = []
    tz = _transient_end(t, np.concatenate([ep.reshape(len(t), -1), ev.reshape(len(t), -1)],
                                          axis=1))
    for s in range(N):
        insets = []
        for row in (0, 1):
            if tz is not None:
                ins = axes[row, s].inset_axes([0.35, 0.3, 0.6, 0.6])
                ins.set_xlim(t[0], tz)
                ins.grid(alpha=0.3)
                ins.tick_params(labelsize=7)
                ins.set_title(f"first {tz - t[0]:.2g} s", fontsize=7, pad=2)
                insets.append(ins)
        zoom = t <= tz if tz is not None else None
        for g in groups:
            i = g[0]
            ln = _plot(axes[0, s], t, ep[:, i, s], color=cols[i], lw=0.9)
            _plot(axes[1, s], t, ev[:, i, s], color=cols[i], lw=0.9)
            for ins, y in zip(insets, (ep, ev)):
                ins.plot(t[zoom], y[zoom, i, s], color=cols[i], lw=0.9)
            if s == 0:
                handles.append(ln[0])
        axes[0, s].set_ylabel(f"q̂_{s + 1} − q_L,{s + 1} (rad)")
        axes[1, s].set_ylabel(f"v_{s + 1} − v_0,{s + 1} (rad/s)")
        axes[0, s].set_title(f"joint {s + 1}", fontsize=10)
        axes[1, s].set_xlabel("time t (s)")
        for a in axes[:, s]:
            a.grid(alpha=0.3)
    _legend_right(fig, handles, labels)
    same = n - len(groups)
    note = (f"\n{len(groups)} distinct curves for {n} followers (identical ones drawn once, "
            f"grouped in the legend)" if same else "")
    fig.suptitle("Figure 8: observer errors (position q̂ − q_L, velocity v − v_0)"
                 + (", insets: the transient" if tz is not None else "") + note
                 + _status_suffix(meta), fontsize=11)
    return fig


def fig09_critic_weights(traj: Mapping, meta: Mapping, *, arm: int = 0) -> Figure:
    """Figure 9: critic weights θ̂ of one arm (default arm 1), one panel per joint; right,
    a zoom on the transient (0 .. Ta + 5 s) where they move."""
    t, th = _arr(traj, "t", "fig09"), _arr(traj, "theta", "fig09")
    if th.ndim != 4:
        raise ParameterError(f"fig09: theta must be (T, n, N, K), got {th.shape}")
    _, n, N, K = th.shape
    if not 0 <= arm < n:
        raise ParameterError(f"fig09: arm {arm} out of range 0..{n - 1}")
    tz = P.transient_window(t, meta) if K else None
    fig = _new_figure(14 if tz else 10, 2.6 * N + 0.8)
    axes = _joint_axes(fig, N, 2 if tz else 1, sharex="col",
                       width_ratios=(1.6, 1) if tz else None)
    cols = _colors(K)
    handles = []
    for s in range(N):
        ax = axes[s, 0]
        if K == 0:
            ax.text(0.5, 0.5, "no critic weights (K = 0)", transform=ax.transAxes, ha="center")
        panels = [(ax, t, th[:, arm, s])]
        if tz:
            z = _zoom(ax, axes[s, 1], t, tz, meta)
            panels.append((axes[s, 1], t[z], th[z, arm, s]))
        for j, (a, tt, y) in enumerate(panels):
            for k in range(K):
                ln = _plot(a, tt, y[:, k], color=cols[k], lw=1.1)
                if s == 0 and j == 0:
                    handles.append(ln[0])
            a.grid(alpha=0.3)
        ax.set_ylabel(f"θ̂ (joint {s + 1})")
    if tz:
        _zoom_title(axes[0, 1], t, tz, meta)
        axes[-1, 1].set_xlabel("time t (s)")
    axes[-1, 0].set_xlabel("time t (s)")
    if handles:
        _legend_right(fig, handles, [f"θ̂_{k + 1}" for k in range(K)])
    name = _follower_labels(meta, n)[arm]
    fig.suptitle(f"Figure 9: critic weights θ̂ of {name} (learner: {meta.get('learner', '?')})"
                 + _status_suffix(meta), fontsize=11)
    return fig


def save_run_figures(traj: Mapping, meta: Mapping, out_dir: str | os.PathLike, *,
                     dpi: int = DPI) -> list[Path]:
    """Write fig03 (if meta has a graph) and fig05-fig09 of one run into ``out_dir`` as
    ``figNN_name.png``. Returns the paths written."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    makers = [("fig05_angle_tracking", fig05_angle_tracking),
              ("fig06_tracking_errors", fig06_tracking_errors),
              ("fig07_control_inputs", fig07_control_inputs),
              ("fig08_observer_errors", fig08_observer_errors),
              ("fig09_critic_weights", fig09_critic_weights)]
    written = []
    if meta.get("graph"):
        written.append(save_figure(fig03_graph(meta), out / "fig03_graph.png", dpi=dpi))
    for name, fn in makers:
        written.append(save_figure(fn(traj, meta), out / f"{name}.png", dpi=dpi))
    return written
