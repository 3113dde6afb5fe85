"""The paper's figures from a run's trajectory (Figures 3, 5-9) and from several runs
(Figures 10-19), as PNG.

Everything draws on :class:`matplotlib.figure.Figure` objects with the Agg canvas (no
pyplot, no global backend switch, no GUI), so it is safe in worker processes and tests.
Long traces are reduced before plotting with a min/max decimation (each bin of samples
keeps its minimum and maximum, in time order), so chatter stays visible as a band
while the figure stays fast. Files are written atomically (temporary file + rename).

Per-run figures (:func:`save_run_figures`): ``fig03_graph``, ``fig05_angle_tracking``,
``fig06_tracking_errors``, ``fig07_control_inputs``, ``fig08_observer_errors``,
``fig09_critic_weights``.

Comparison figures (:func:`save_comparison_figures`, ``runs = {label: (traj, meta)}``):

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

import io
import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from ..errors import ParameterError
from .metrics import atomic_write_bytes, envelope_from
from .paper_tables import canonical_strategy

__all__ = [
    "fig03_graph", "fig05_angle_tracking", "fig06_tracking_errors", "fig07_control_inputs",
    "fig08_observer_errors", "fig09_critic_weights", "save_run_figures", "save_figure",
    "fig_convergence", "fig_error_domain", "fig_control_inputs", "save_comparison_figures",
    "decimate", "RUN_FIGURES", "COMPARISON_FIGURES", "bin_stats", "settling_time_of",
    "convergence_window",
]

MAX_POINTS = 4000          # per plotted line after decimation
_TAU_BINS = 60             # fig07 right: bins longer than the disturbance period (2 pi / 3 s)
DPI = 110

RUN_FIGURES = ("fig03_graph", "fig05_angle_tracking", "fig06_tracking_errors",
               "fig07_control_inputs", "fig08_observer_errors", "fig09_critic_weights")
COMPARISON_FIGURES = {
    "surfaces": ("fig10_convergence_joint1", "fig11_convergence_joint2",
                 "fig12_error_domain_joint1", "fig13_error_domain_joint2",
                 "fig14_control_inputs_joint1", "fig15_control_inputs_joint2"),
    "learners": ("fig16_learner_convergence_joint1", "fig17_learner_convergence_joint2",
                 "fig18_learner_error_domain_joint1", "fig19_learner_error_domain_joint2"),
}

_STRATEGY_COLORS = {"AGITSMC": "#d62728", "Case 1": "#1f77b4", "Case 2": "#2ca02c",
                    "Case 3": "#ff7f0e", "CNNODP": "#d62728", "actor-critic": "#1f77b4"}
_LEARNER_ALIASES = {"cnnodp": "CNNODP", "criticonly": "CNNODP", "actorcritic": "actor-critic",
                    "ac": "actor-critic"}


# --------------------------------------------------------------------------- helpers
def _new_figure(w: float, h: float) -> Figure:
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | os.PathLike, *, dpi: int = DPI) -> Path:
    """Render ``fig`` to PNG and write it to ``path`` atomically."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return atomic_write_bytes(path, buf.getvalue())


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """Min/max decimation along axis 0: ``y`` (T, ...) -> at most ~``max_points`` samples.

    Each bin of consecutive samples is replaced by its minimum and maximum, in the
    order they occur, with their own times (per trailing entry). Traces with NaN fall
    back to plain striding. Returns (t_out, y_out) with t_out of shape y_out.shape[0]
    (or, for per-entry times, the shape of y_out)."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    T = t.shape[0]
    if T <= max_points or max_points < 4:
        return t, y
    nb = max_points // 2
    b = int(math.ceil(T / nb))
    if not np.all(np.isfinite(y)):
        return t[::b], y[::b]
    pad = nb * b - T
    if pad:
        y = np.concatenate([y, np.repeat(y[-1:], pad, axis=0)], axis=0)
        t = np.concatenate([t, np.repeat(t[-1:], pad)])
    yb = y.reshape((nb, b) + y.shape[1:])
    tb = t.reshape(nb, b)
    imin, imax = np.argmin(yb, axis=1), np.argmax(yb, axis=1)
    first = np.minimum(imin, imax)
    second = np.maximum(imin, imax)
    y1 = np.take_along_axis(yb, first[:, None], axis=1)[:, 0]
    y2 = np.take_along_axis(yb, second[:, None], axis=1)[:, 0]
    tt = tb.reshape((nb, b) + (1,) * (y.ndim - 1))
    tt = np.broadcast_to(tt, yb.shape)
    t1 = np.take_along_axis(tt, first[:, None], axis=1)[:, 0]
    t2 = np.take_along_axis(tt, second[:, None], axis=1)[:, 0]
    yo = np.stack([y1, y2], axis=1).reshape((2 * nb,) + y.shape[1:])
    to = np.stack([t1, t2], axis=1).reshape((2 * nb,) + y.shape[1:])
    return to, yo


def _plot(ax, t, y, **kw):
    """Plot y (T,) or (T, m) against t after decimation."""
    td, yd = decimate(t, y)
    if yd.ndim == 1:
        return ax.plot(td, yd, **kw)
    lines = []
    for k in range(yd.shape[1]):
        tk = td[:, k] if td.ndim == 2 else td
        lines += ax.plot(tk, yd[:, k], **kw)
    return lines


def bin_stats(t: np.ndarray, y: np.ndarray, nbins: int = 300):
    """Per time bin (``nbins`` equal bins over ``[t[0], t[-1]]``) of ``y`` (T,) or
    (T, m): the bin centres and the NaN-ignoring minimum, maximum and mean. Empty bins
    are dropped. This is the envelope the right panels of Figures 6-7 draw: chatter
    becomes a readable band, the trend a line."""
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.size == 0:
        e = np.empty((0,) + y.shape[1:])
        return np.empty(0), e, e, e
    edges = np.linspace(t[0], t[-1], max(1, int(nbins)) + 1)
    start = np.unique(np.searchsorted(t, edges[:-1], side="left"))
    start = start[start < t.size]
    stop = np.append(start[1:], t.size)
    tc = 0.5 * (t[start] + t[stop - 1])
    mn = np.fmin.reduceat(y, start, axis=0)
    mx = np.fmax.reduceat(y, start, axis=0)
    ok = np.isfinite(y)
    cnt = np.add.reduceat(ok.astype(float), start, axis=0)
    tot = np.add.reduceat(np.where(ok, y, 0.0), start, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)
    return tc, mn, mx, mean


def _bin_width(t: np.ndarray, nbins: int = 300) -> str:
    """The width of the bins of :func:`bin_stats` as text ("1.2 s bin")."""
    t = np.asarray(t, dtype=float)
    w = (t[-1] - t[0]) / nbins if t.size > 1 else 0.0
    return f"{w:.2g} s bin"


def _colors(n: int) -> list:
    from matplotlib import colormaps
    if n <= 10:
        cmap = colormaps["tab10"]
        return [cmap(i) for i in range(n)]
    cmap = colormaps["viridis"]
    return [cmap(i / max(n - 1, 1)) for i in range(n)]


def _arr(traj: Mapping, key: str, fig: str) -> np.ndarray:
    if key not in traj:
        raise ParameterError(f"{fig}: trajectory has no array {key!r}")
    return np.asarray(traj[key], dtype=float)


def _follower_labels(meta: Mapping, n: int) -> list[str]:
    names = list(meta.get("arm_names") or [])
    return [f"follower {i + 1}" + (f" ({names[i]})" if i < len(names) and names[i] else "")
            for i in range(n)]


def _status_suffix(meta: Mapping) -> str:
    st = meta.get("status", "ok")
    if st == "ok" and not meta.get("partial", False):
        return ""
    st = str(st)
    return f"\n[partial run: {st[:90]}{'…' if len(st) > 90 else ''}]"


def _legend_right(fig: Figure, handles, labels, ncol: int = 1):
    fig.legend(handles, labels, loc="outside right upper", fontsize=8, ncol=ncol, frameon=False)


def _finite_env(env: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(env), env, np.nan)


def _env_final(env: np.ndarray) -> float | None:
    f = env[np.isfinite(env)]
    return float(f[-1]) if f.size else None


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


def _joint_axes(fig: Figure, N: int, ncols: int = 1, sharex=True):
    axes = fig.subplots(N, ncols, sharex=sharex, squeeze=False)
    return axes


def fig05_angle_tracking(traj: Mapping, meta: Mapping) -> Figure:
    """Figure 5: joint angles of the followers q_i,s and the leader q_L,s, per joint."""
    t, q, qL = _arr(traj, "t", "fig05"), _arr(traj, "q", "fig05"), _arr(traj, "q_L", "fig05")
    _, n, N = q.shape
    fig = _new_figure(10, 2.6 * N + 0.8)
    axes = _joint_axes(fig, N)[:, 0]
    cols = _colors(n)
    labels = _follower_labels(meta, n)
    handles = []
    for s, ax in enumerate(axes):
        for i in range(n):
            ln = _plot(ax, t, q[:, i, s], color=cols[i], lw=1.0)
            if s == 0:
                handles.append(ln[0])
        ll = _plot(ax, t, qL[:, s], color="k", lw=2.0, ls="--")
        if s == 0:
            handles.insert(0, ll[0])
        ax.set_ylabel(f"q_{s + 1} (rad)")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time t (s)")
    _legend_right(fig, handles, ["leader q_L"] + labels)
    fig.suptitle("Figure 5: angle tracking, leader and followers" + _status_suffix(meta), fontsize=11)
    return fig


def fig06_tracking_errors(traj: Mapping, meta: Mapping) -> Figure:
    """Figure 6: angle errors E = q − q̂ per joint with the QPPC envelope ±tan(π β / 2)
    (drawn once β < 1); left linear, right |E| on a log scale."""
    t, E = _arr(traj, "t", "fig06"), _arr(traj, "E", "fig06")
    env = _finite_env(envelope_from(traj, meta))
    _, n, N = E.shape
    fig = _new_figure(12, 2.7 * N + 0.8)
    axes = _joint_axes(fig, N, 2)
    cols = _colors(n)
    labels = _follower_labels(meta, n)
    handles = []
    ef = _env_final(env)
    emax = float(np.nanmax(np.abs(E))) if E.size else 1.0
    for s in range(N):
        ax, axl = axes[s, 0], axes[s, 1]
        tc, _, amp, _ = bin_stats(t, np.abs(E[:, :, s]))
        for i in range(n):
            ln = _plot(ax, t, E[:, i, s], color=cols[i], lw=0.9)
            axl.plot(tc, amp[:, i] + 1e-300, color=cols[i], lw=1.0)   # upper envelope
            if s == 0:
                handles.append(ln[0])
        le = ax.plot(t, env, color="r", ls="--", lw=1.4)
        ax.plot(t, -env, color="r", ls="--", lw=1.4)
        axl.plot(t, env, color="r", ls="--", lw=1.4)
        if s == 0:
            handles.insert(0, le[0])
        ylim = max(1.05 * emax, 1.5 * ef if ef else 0.0, 1e-6)
        ax.set_ylim(-ylim, ylim)
        axl.set_yscale("log")
        pos = amp[np.isfinite(amp) & (amp > 0)]
        if pos.size:
            axl.set_ylim(max(float(np.min(pos)), 1e-12) / 2,
                         max(float(pos.max()), ef or 0) * 2)
        ax.set_ylabel(f"E_{s + 1} (rad)")
        axl.set_ylabel(f"max |E_{s + 1}| per {_bin_width(t)} (rad)")
        for a in (ax, axl):
            a.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time t (s)")
    axes[-1, 1].set_xlabel("time t (s)")
    _legend_right(fig, handles, ["QPPC envelope ±tan(πβ/2)"] + labels)
    fig.suptitle("Figure 6: tracking errors E = q − q̂ and the QPPC envelope (right: max |E| "
                 "per bin)" + _status_suffix(meta), fontsize=11)
    return fig


def fig07_control_inputs(traj: Mapping, meta: Mapping, *, key: str = "tau_cmd") -> Figure:
    """Figure 7: commanded torques (``tau_cmd``) per joint; right column zooms on t >= Ta."""
    t, tau = _arr(traj, "t", "fig07"), _arr(traj, key, "fig07")
    _, n, N = tau.shape
    Ta = float((meta.get("qppc") or {}).get("Ta", 0.0))
    fig = _new_figure(12, 2.7 * N + 0.8)
    axes = _joint_axes(fig, N, 2, sharex="col")
    cols = _colors(n)
    labels = _follower_labels(meta, n)
    after = t >= Ta
    handles = []
    for s in range(N):
        ax, az = axes[s, 0], axes[s, 1]
        if after.sum() > 1:
            tc, mn, mx, mean = bin_stats(t[after], tau[after, :, s], _TAU_BINS)
            band = az.fill_between(tc, np.nanmin(mn, axis=1), np.nanmax(mx, axis=1),
                                   color="0.6", alpha=0.35, lw=0)
            for i in range(n):
                az.plot(tc, mean[:, i], color=cols[i], lw=1.0)
        for i in range(n):
            ln = _plot(ax, t, tau[:, i, s], color=cols[i], lw=0.8)
            if s == 0:
                handles.append(ln[0])
        if s == 0 and after.sum() > 1:
            handles.append(band)
        ax.set_ylabel(f"τ_{s + 1} (N·m)")
        az.set_ylabel(f"τ_{s + 1} (N·m), t ≥ Ta")
        for a in (ax, az):
            a.grid(alpha=0.3)
        if after.sum() <= 1:
            az.text(0.5, 0.5, "no samples after Ta", transform=az.transAxes, ha="center")
    axes[-1, 0].set_xlabel("time t (s)")
    axes[-1, 1].set_xlabel("time t (s)")
    bw = _bin_width(t[after], _TAU_BINS) if after.sum() > 1 else "bin"
    _legend_right(fig, handles, labels + ([f"right: min-max per {bw},\nall arms; lines: "
                                           f"mean per bin"]
                                          if len(handles) > len(labels) else []))
    fig.suptitle(f"Figure 7: control inputs (commanded torque {key}); right: t ≥ Ta = {Ta:g} s, "
                 f"binned" + _status_suffix(meta), fontsize=11)
    return fig


def fig08_observer_errors(traj: Mapping, meta: Mapping) -> Figure:
    """Figure 8: observer errors q̂ − q_L (top row) and v − v_0 (bottom row), per joint."""
    t = _arr(traj, "t", "fig08")
    qhat, v = _arr(traj, "qhat", "fig08"), _arr(traj, "v", "fig08")
    qL, v0 = _arr(traj, "q_L", "fig08"), _arr(traj, "v_0", "fig08")
    _, n, N = qhat.shape
    ep, ev = qhat - qL[:, None, :], v - v0[:, None, :]
    fig = _new_figure(5 * N + 2, 6)
    axes = fig.subplots(2, N, sharex=True, squeeze=False)
    cols = _colors(n)
    labels = _follower_labels(meta, n)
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
        for i in range(n):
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
    fig.suptitle("Figure 8: observer errors (position q̂ − q_L, velocity v − v_0)"
                 + (", insets: the transient" if tz is not None else "") + _status_suffix(meta),
                 fontsize=11)
    return fig


def _transient_end(t: np.ndarray, err: np.ndarray, frac: float = 0.01) -> float | None:
    """End of the initial transient of ``err`` (T, m): 1.5x the last time any |entry|
    exceeds ``frac`` of its peak, or None when that is not much shorter than the run
    (then no zoom is needed)."""
    t = np.asarray(t, dtype=float)
    a = np.abs(np.asarray(err, dtype=float))
    if t.size < 3 or not np.isfinite(a).any():
        return None
    peak = np.nanmax(a, axis=0)
    over = np.flatnonzero(np.any(a > frac * np.where(peak > 0, peak, np.inf), axis=1))
    k = int(over[-1]) if over.size else 0
    span = t[-1] - t[0]
    tz = t[0] + max(1.5 * (t[k] - t[0]), 20 * (t[1] - t[0]))
    return float(tz) if tz < t[0] + 0.2 * span else None


def fig09_critic_weights(traj: Mapping, meta: Mapping, *, arm: int = 0) -> Figure:
    """Figure 9: critic weights θ̂ of one arm (default arm 1), one panel per joint."""
    t, th = _arr(traj, "t", "fig09"), _arr(traj, "theta", "fig09")
    if th.ndim != 4:
        raise ParameterError(f"fig09: theta must be (T, n, N, K), got {th.shape}")
    _, n, N, K = th.shape
    if not 0 <= arm < n:
        raise ParameterError(f"fig09: arm {arm} out of range 0..{n - 1}")
    fig = _new_figure(10, 2.6 * N + 0.8)
    axes = _joint_axes(fig, N)[:, 0]
    cols = _colors(K)
    handles = []
    for s, ax in enumerate(axes):
        if K == 0:
            ax.text(0.5, 0.5, "no critic weights (K = 0)", transform=ax.transAxes, ha="center")
        for k in range(K):
            ln = _plot(ax, t, th[:, arm, s, k], color=cols[k], lw=1.1)
            if s == 0:
                handles.append(ln[0])
        ax.set_ylabel(f"θ̂ (joint {s + 1})")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time t (s)")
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


# --------------------------------------------------------------------------- comparisons
def _label(label: str) -> str:
    c = canonical_strategy(label)
    key = c.replace("-", "").replace("_", "").replace(" ", "").lower()
    return _LEARNER_ALIASES.get(key, c)


def _style(label: str, k: int) -> dict:
    name = _label(label)
    color = _STRATEGY_COLORS.get(name)
    if color is None:
        color = _colors(10)[(k + 4) % 10]
    proposed = name in ("AGITSMC", "CNNODP")
    return {"color": color, "lw": 1.8 if proposed else 1.1, "zorder": 3 if proposed else 2}


def _window(t: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return (t >= lo) & (t <= hi)


def _check_runs(runs: Mapping[str, tuple], joint: int, what: str):
    if not runs:
        raise ParameterError(f"{what}: no runs given")
    for label, pair in runs.items():
        if not (isinstance(pair, (tuple, list)) and len(pair) == 2):
            raise ParameterError(f"{what}: runs[{label!r}] must be (traj, meta)")
        E = np.asarray(pair[0]["E"])
        if E.ndim != 3 or not 0 <= joint < E.shape[2]:
            raise ParameterError(f"{what}: run {label!r} has no joint {joint + 1} (E shape {E.shape})")


def _legend_label(label: str, meta: Mapping, traj: Mapping | None = None) -> str:
    st = meta.get("status", "ok")
    if st == "ok" and not meta.get("partial", False):
        return label
    t_end = meta.get("t_end")
    if t_end is None and traj is not None and len(traj["t"]):
        t_end = float(np.asarray(traj["t"])[-1])
    return f"{label} (stopped at t = {t_end:.4g} s)" if t_end is not None else f"{label} (stopped)"


#: fraction of the final QPPC envelope tan(π β∞ / 2) that counts as "settled" (the
#: settling time of the metrics, docs/metrics)
SETTLE_BAND = 0.02


def settling_time_of(traj: Mapping, meta: Mapping, joint: int | None = None) -> float | None:
    """First logged time after which |E| stays below ``SETTLE_BAND`` x the final QPPC
    envelope on every arm (of ``joint``, or of every joint) until the end; None if the
    run never settles (or stopped)."""
    t = np.asarray(traj["t"], dtype=float)
    E = np.asarray(traj["E"], dtype=float)
    if t.size < 2:
        return None
    E = E[:, :, joint] if joint is not None else E.reshape(t.size, -1)
    env = _finite_env(envelope_from(traj, meta))
    fin = env[np.isfinite(env)]
    if not fin.size:
        return None
    inside = np.all(np.abs(E.reshape(t.size, -1)) < SETTLE_BAND * float(fin[-1]), axis=1)
    if not inside[-1]:
        return None
    out = np.flatnonzero(~inside)
    return float(t[0 if out.size == 0 else int(out[-1]) + 1])


def convergence_window(runs: Mapping[str, tuple], joint: int | None = None, *,
                       minimum: float = 10.0, margin: float = 1.25) -> tuple[float, float]:
    """The window of a convergence figure: from 0 to ``margin`` x the latest settling
    time (of ``joint``, or of all joints) among the runs that settle, rounded up to 5 s,
    at least ``minimum`` s and at most the longest run."""
    ends, settle = [], []
    for traj, meta in runs.values():
        t = np.asarray(traj["t"], dtype=float)
        if t.size:
            ends.append(float(t[-1]))
        ts = settling_time_of(traj, meta, joint)
        if ts is not None:
            settle.append(ts)
    hi = max([minimum] + [5.0 * math.ceil(margin * x / 5.0) for x in settle])
    if ends:
        hi = min(hi, max(ends))
    return (0.0, float(hi))


def fig_convergence(runs: Mapping[str, tuple], joint: int, *, window=(0.0, 10.0),
                    fig_no: int | None = None, what: str = "strategies") -> Figure:
    """Convergence over ``window``: top, arm 1's q_{1,s} of each run and the leader's q_L;
    bottom, the mean over arms of |E_{i,s}| of each run (log scale) with each run's
    settling time (:func:`settling_time_of`) marked."""
    _check_runs(runs, joint, "fig_convergence")
    fig = _new_figure(11.5, 6.2)
    ax, ae = fig.subplots(2, 1, sharex=True)
    lo, hi = window
    leader_drawn = False
    for k, (label, (traj, meta)) in enumerate(runs.items()):
        t = np.asarray(traj["t"], dtype=float)
        w = _window(t, lo, hi)
        st = _style(label, k)
        lab = _legend_label(label, meta, traj)
        if w.sum() < 2:
            continue
        _plot(ax, t[w], np.asarray(traj["q"], dtype=float)[w, 0, joint], label=lab, **st)
        _plot(ae, t[w], np.mean(np.abs(np.asarray(traj["E"], dtype=float)[w, :, joint]), axis=1)
              + 1e-300, label=lab, **st)
        ts = settling_time_of(traj, meta, joint)
        if ts is not None and lo <= ts <= hi:
            ae.axvline(ts, color=st["color"], ls=":", lw=1.2)
            ae.annotate(f"{ts:.3g} s", (ts, 1.0), xycoords=("data", "axes fraction"),
                        color=st["color"], fontsize=7, ha="left", va="top", rotation=90)
        if not leader_drawn and "q_L" in traj:
            _plot(ax, t[w], np.asarray(traj["q_L"], dtype=float)[w, joint], color="k", ls="--",
                  lw=1.5, label="leader q_L", zorder=1)
            leader_drawn = True
    if any(ln.get_linestyle() == ":" for ln in ae.lines):
        ax.plot([], [], color="0.3", ls=":", lw=1.2, label="settling time (below)")
    ax.set_ylabel(f"q_1,{joint + 1} of arm 1 (rad)")
    ae.set_ylabel(f"mean over arms |E_{joint + 1}| (rad)")
    if ae.lines:
        ae.set_yscale("log")
    _finish_two_panels(fig, ax, ae, ax, (lo, hi), fig_no,
                       f"convergence from {lo:.3g} to {hi:.3g} s for the {len(runs)} {what}, "
                       f"joint {joint + 1}")
    return fig


def _finish_two_panels(fig, top, bottom, legend_from, window, fig_no, title) -> None:
    """Common finish of the two-panel comparison figures: x label, grid, limits, the
    legend (taken from ``legend_from``) or a "no samples" note, and the title."""
    bottom.set_xlabel("time t (s)")
    for a in (top, bottom):
        a.grid(alpha=0.3)
        a.set_xlim(*window)
    if top.lines:
        h, lab = legend_from.get_legend_handles_labels()
        _legend_right(fig, h, lab)
    else:
        top.text(0.5, 0.5, "no samples in the window", transform=top.transAxes, ha="center")
    head = f"Figure {fig_no}: " if fig_no else ""
    fig.suptitle(f"{head}{title}", fontsize=11)


def fig_error_domain(runs: Mapping[str, tuple], joint: int, *, window=(20.0, 350.0),
                     fig_no: int | None = None, what: str = "strategies") -> Figure:
    """Error domain over ``window``: top, the band [min, max] over arms of E_{i,s} of each
    run (zoomed on the data); bottom, max over arms of |E_{i,s}| on a log scale with the
    QPPC envelope tan(π β / 2)."""
    _check_runs(runs, joint, "fig_error_domain")
    fig = _new_figure(11.5, 6.2)
    ax, al = fig.subplots(2, 1, sharex=True)
    lo, hi = window
    env_drawn = False
    low = math.inf
    for k, (label, (traj, meta)) in enumerate(runs.items()):
        t = np.asarray(traj["t"], dtype=float)
        w = _window(t, lo, hi)
        if w.sum() < 2:
            continue
        st = _style(label, k)
        lab = _legend_label(label, meta, traj)
        E = np.asarray(traj["E"], dtype=float)[w, :, joint]
        lo_b, hi_b = np.min(E, axis=1), np.max(E, axis=1)
        td, band = decimate(t[w], np.stack([lo_b, hi_b], axis=1))
        tdl = td[:, 0] if td.ndim == 2 else td
        ax.fill_between(tdl, band[:, 0], band[:, 1], color=st["color"], alpha=0.18, lw=0)
        _plot(ax, t[w], np.stack([lo_b, hi_b], axis=1), color=st["color"], lw=0.8,
              zorder=st["zorder"])
        amax = np.max(np.abs(E), axis=1)
        _plot(al, t[w], amax + 1e-300, label=lab, **st)
        pos = amax[np.isfinite(amax) & (amax > 0)]
        if pos.size:
            low = min(low, float(np.percentile(pos, 2)))
        if not env_drawn:
            env = _finite_env(envelope_from(traj, meta))[w]
            if np.isfinite(env).any():
                al.plot(t[w], env, color="k", ls="--", lw=1.4, label="QPPC envelope tan(πβ/2)")
                env_drawn = True
    ax.set_ylabel(f"E_{joint + 1}: [min, max] over arms (rad)")
    al.set_ylabel(f"max over arms |E_{joint + 1}| (rad)")
    al.set_yscale("log")
    if math.isfinite(low):
        al.set_ylim(bottom=max(low / 2, 1e-12))
    _finish_two_panels(fig, ax, al, al, (lo, hi), fig_no,
                       f"error convergence domain, {lo:g}-{hi:g} s, {len(runs)} {what}, "
                       f"joint {joint + 1}")
    return fig


def fig_control_inputs(runs: Mapping[str, tuple], joint: int, *, window=(20.0, 350.0),
                       fig_no: int | None = None, key: str = "tau_cmd",
                       what: str = "strategies") -> Figure:
    """Control inputs (``tau_cmd``) over ``window``: one panel per run (shared axes),
    every arm's torque of the joint."""
    _check_runs(runs, joint, "fig_control_inputs")
    m = len(runs)
    fig = _new_figure(10, 1.9 * m + 1.2)
    axes = fig.subplots(m, 1, sharex=True, sharey=True, squeeze=False)[:, 0]
    lo, hi = window
    handles, labels = [], []
    for k, (ax, (label, (traj, meta))) in enumerate(zip(axes, runs.items())):
        t = np.asarray(traj["t"], dtype=float)
        w = _window(t, lo, hi)
        tau = np.asarray(traj[key], dtype=float)
        n = tau.shape[1]
        cols = _colors(n)
        if w.sum() >= 2:
            for i in range(n):
                ln = _plot(ax, t[w], tau[w, i, joint], color=cols[i], lw=0.7)
                if k == 0:
                    handles.append(ln[0])
        else:
            ax.text(0.5, 0.5, "no samples in the window", transform=ax.transAxes, ha="center")
        if k == 0:
            labels = _follower_labels(meta, n)
        ax.set_ylabel("τ (N·m)")
        ax.set_title(_legend_label(label, meta, traj), fontsize=9, loc="left", color=_style(label, k)["color"])
        ax.grid(alpha=0.3)
        ax.set_xlim(lo, hi)
    axes[-1].set_xlabel("time t (s)")
    if handles:
        _legend_right(fig, handles, labels)
    head = f"Figure {fig_no}: " if fig_no else ""
    fig.suptitle(f"{head}control inputs ({key}) in {lo:g}-{hi:g} s, {m} {what}, joint {joint + 1}",
                 fontsize=11)
    return fig


def save_comparison_figures(runs: Mapping[str, tuple], out_dir: str | os.PathLike,
                            kind: str = "surfaces", *, dpi: int = DPI,
                            conv_window: tuple[float, float] | None = None,
                            domain_window: tuple[float, float] = (20.0, 350.0)) -> list[Path]:
    """Write the comparison figures of several runs ``{label: (traj, meta)}``.

    ``kind="surfaces"``: fig10-fig15 (convergence from 0 s until after the latest
    settling time, :func:`convergence_window`, at least 10 s; error domain and control inputs
    20-350 s, joints 1 and 2); ``kind="learners"``: fig16-fig19 (convergence 0-20 s,
    error domain 20-350 s). Only the joints the runs have are drawn (joint 1 -> the even
    figure number of each pair, joint 2 -> the odd one)."""
    if kind not in COMPARISON_FIGURES:
        raise ParameterError(f"save_comparison_figures: kind must be 'surfaces' or 'learners', got {kind!r}")
    if not runs:
        raise ParameterError("save_comparison_figures: no runs given")
    N = min(np.asarray(tr["E"]).shape[2] for tr, _ in runs.values())
    joints = list(range(min(N, 2)))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = COMPARISON_FIGURES[kind]
    written = []
    if kind == "surfaces":
        for j in joints:
            cw = conv_window or convergence_window(runs, j)
            written.append(save_figure(fig_convergence(runs, j, window=cw, fig_no=10 + j),
                                       out / f"{names[j]}.png", dpi=dpi))
        for j in joints:
            written.append(save_figure(fig_error_domain(runs, j, window=domain_window, fig_no=12 + j),
                                       out / f"{names[2 + j]}.png", dpi=dpi))
        for j in joints:
            written.append(save_figure(fig_control_inputs(runs, j, window=domain_window, fig_no=14 + j),
                                       out / f"{names[4 + j]}.png", dpi=dpi))
    else:
        cw = conv_window or (0.0, 20.0)
        for j in joints:
            written.append(save_figure(fig_convergence(runs, j, window=cw, fig_no=16 + j,
                                                       what="learners"),
                                       out / f"{names[j]}.png", dpi=dpi))
        for j in joints:
            written.append(save_figure(fig_error_domain(runs, j, window=domain_window, fig_no=18 + j,
                                                        what="learners"),
                                       out / f"{names[2 + j]}.png", dpi=dpi))
    return written
