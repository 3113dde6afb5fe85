"""The comparison figures of Section 4.3 (Figures 10-19) from several runs, as PNG
(helpers shared with the per-run figures of :mod:`mmctl.analysis.figures`).

``runs = {label: (traj, meta)}``:

* ``kind="surfaces"``: fig10/fig11 convergence from 0 s until 1.25x the latest settling
  time of the strategies (at least 10 s; joint 1 / joint 2); fig12/fig13 error domain
  20-350 s; fig14/fig15 control inputs tau_cmd 20-350 s, one panel per strategy.
* ``kind="learners"``: fig16/fig17 convergence 0-20 s, fig18/fig19 error domain
  20-350 s, CNNODP against actor-critic.
"""
from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..errors import ParameterError
from .figures import (DPI, _colors, _finite_env, _follower_labels, _legend_right, _new_figure, _plot, decimate, save_figure)
from .metrics import envelope_from
from .paper_tables import canonical_strategy

__all__ = ["fig_convergence", "fig_error_domain", "fig_control_inputs",
           "save_comparison_figures", "COMPARISON_FIGURES", "settling_time_of",
           "convergence_window"]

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
