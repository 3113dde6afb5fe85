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

__all__ = [
    "fig03_graph", "fig05_angle_tracking", "fig06_tracking_errors", "fig07_control_inputs",
    "fig08_observer_errors", "fig09_critic_weights", "save_run_figures", "save_figure",
    "decimate", "RUN_FIGURES", "bin_stats",
]

MAX_POINTS = 4000          # per plotted line after decimation
_TAU_BINS = 60             # fig07 right: bins longer than the disturbance period (2 pi / 3 s)
DPI = 110

RUN_FIGURES = ("fig03_graph", "fig05_angle_tracking", "fig06_tracking_errors",
               "fig07_control_inputs", "fig08_observer_errors", "fig09_critic_weights")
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
