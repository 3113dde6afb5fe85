"""Panels and scales that keep the run figures honest (issue 21), used by
:mod:`mmctl.analysis.figures`:

* :func:`transient_window` - the end of the zoom panel on the transient: ``Ta`` (the
  QPPC convergence time, ``meta["qppc"]["Ta"]``) plus :data:`ZOOM_AFTER_TA` seconds, or
  None when that is most of the run anyway (the full horizon then shows it);
* :func:`symlog_threshold` / :func:`set_symlog` - a symmetric-log y axis whose linear
  range is the steady-state magnitude, so a 730 N·m spike and a 10 N·m steady state
  are both readable on one axis;
* :func:`saturation_on` / :func:`draw_effort_limits` - the effort limits
  (``meta["effort_limit"]``, (n, N), already times ``effort_scale``) as dashed lines at
  ±limit when the run saturates its commands (``meta["actuators"]["saturate"]``);
* :func:`binned_envelopes` - per arm, the min-max band and the mean of each time bin;
* :func:`coincident_groups` / :func:`group_labels` - followers whose curves coincide
  (equal to ``rtol`` of the largest value), so a legend can say "followers 2, 5
  (identical)" instead of listing curves that cannot be seen.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["ZOOM_AFTER_TA", "COINCIDE_RTOL", "transient_window", "symlog_threshold",
           "set_symlog", "symlog_ticks", "saturation_on", "draw_effort_limits", "binned_envelopes",
           "coincident_groups", "group_labels", "zoom_axes_title", "mark_faults"]

#: the zoom panels run from the start to Ta + this many seconds
ZOOM_AFTER_TA = 5.0
#: curves closer than this times the largest |value| are drawn (and listed) as one
COINCIDE_RTOL = 1e-9


def transient_window(t: np.ndarray, meta: Mapping, extra: float = ZOOM_AFTER_TA
                     ) -> float | None:
    """End time of the transient zoom (``t[0]`` .. Ta + extra), or None when the run has
    no Ta (``meta["qppc"]["Ta"]`` <= 0 or absent) or the window would cover more than
    60 % of the run (nothing is squashed then)."""
    t = np.asarray(t, dtype=float)
    if t.size < 3:
        return None
    Ta = float((meta.get("qppc") or {}).get("Ta", 0.0) or 0.0)
    if not np.isfinite(Ta) or Ta <= 0:
        return None
    end = t[0] + Ta + extra
    return float(end) if end < t[0] + 0.6 * (t[-1] - t[0]) else None


def zoom_axes_title(t0: float, tz: float, Ta: float | None) -> str:
    ta = f", Ta = {Ta:g} s" if Ta else ""
    return f"transient: {t0:g}–{tz:g} s{ta}"


def symlog_threshold(t: np.ndarray, y: np.ndarray, t_from: float | None) -> float:
    """The linear range of a symlog axis for ``y`` (T, ...): the 99.5th percentile of
    |y| from ``t_from`` on (the steady state), at least 1e-6 of the peak."""
    t = np.asarray(t, dtype=float)
    a = np.abs(np.asarray(y, dtype=float)).reshape(t.size, -1)
    fin = a[np.isfinite(a)]
    if fin.size == 0:
        return 1.0
    peak = float(fin.max())
    tail = a
    if t_from is not None and (t >= t_from).sum() > 1:
        tail = a[t >= t_from]
    tail = tail[np.isfinite(tail)]
    level = float(np.percentile(tail, 99.5)) if tail.size else peak
    return max(level, 1e-6 * peak, 1e-12)


def set_symlog(ax, linthresh: float) -> None:
    """Symmetric-log y axis, linear within ±linthresh (marked by a faint band)."""
    ax.set_yscale("symlog", linthresh=linthresh, linscale=1.0)
    ax.axhspan(-linthresh, linthresh, color="0.85", alpha=0.35, lw=0, zorder=0)


def symlog_ticks(ax) -> list[float]:
    """Readable ticks for a symlog y axis once its limits are final: 0, ±linthresh and
    the powers of ten beyond it (the default locator crowds decades into the linear
    range). Returns the ticks set."""
    import math

    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    lin = float(ax.yaxis.get_transform().linthresh)
    lo, hi = ax.get_ylim()
    L = float(f"{lin:.2g}")
    ticks = [0.0]
    for sign, edge in ((1.0, hi), (-1.0, -lo)):
        if edge >= L:
            ticks.append(sign * L)
        k = math.floor(math.log10(L)) + 1
        while 10.0 ** k <= edge:
            if 10.0 ** k > 1.6 * L:
                ticks.append(sign * 10.0 ** k)
            k += 1
    ticks = sorted(ticks)
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    return ticks


def saturation_on(meta: Mapping) -> bool:
    return bool((meta.get("actuators") or {}).get("saturate", False)) \
        and meta.get("effort_limit") is not None


def draw_effort_limits(ax, meta: Mapping, joint: int, colors: Sequence) -> list:
    """Dashed lines at ±limit for every distinct limit of joint ``joint`` when the run
    saturates (one colour per arm when the arms differ, black when they share it).
    Returns the lines drawn (none when saturation is off)."""
    if not saturation_on(meta):
        return []
    lim = np.asarray(meta["effort_limit"], dtype=float)
    if lim.ndim != 2 or joint >= lim.shape[1]:
        return []
    col = lim[:, joint]
    lines = []
    shared = np.allclose(col, col[0])
    for i, u in enumerate(col[:1] if shared else col):
        if not np.isfinite(u):
            continue
        c = "k" if shared else colors[i % len(colors)]
        for sign in (1.0, -1.0):
            lines.append(ax.axhline(sign * u, color=c, ls=(0, (5, 3)), lw=1.0, alpha=0.8))
    # the values, where a symlog axis has no tick: the one shared limit, else the
    # smallest and the largest
    fin = col[np.isfinite(col)]
    shown = sorted({float(fin.min()), float(fin.max())}) if fin.size else []
    for u in shown:
        for sign, va in ((1.0, "bottom"), (-1.0, "top")):
            ax.text(0.995, sign * u, f"{sign * u:+.4g}", transform=ax.get_yaxis_transform(),
                    ha="right", va=va, fontsize=7, color="0.25")
    return lines


def binned_envelopes(ax, tc: np.ndarray, mn: np.ndarray, mx: np.ndarray, mean: np.ndarray,
                     colors: Sequence, members: Sequence[int] | None = None) -> None:
    """Per arm: the min-max band of every bin (translucent) and its mean (line)."""
    idx = range(mn.shape[1]) if members is None else members
    for i in idx:
        ax.fill_between(tc, mn[:, i], mx[:, i], color=colors[i], alpha=0.12, lw=0)
        ax.plot(tc, mean[:, i], color=colors[i], lw=1.0)


def coincident_groups(y: np.ndarray, rtol: float = COINCIDE_RTOL) -> list[list[int]]:
    """Followers whose curves coincide: ``y`` (T, n, ...) -> groups of indices (in order)
    where every member differs from the group's first by at most ``rtol`` times the
    largest finite |y| (NaN where the first is NaN counts as equal)."""
    y = np.asarray(y, dtype=float)
    n = y.shape[1]
    finite = np.abs(y[np.isfinite(y)])
    scale = float(finite.max()) if finite.size else 0.0
    tol = rtol * max(scale, 1e-300)
    groups: list[list[int]] = []
    for i in range(n):
        for g in groups:
            d = np.abs(y[:, i] - y[:, g[0]])
            same_nan = np.isnan(y[:, i]) == np.isnan(y[:, g[0]])
            if same_nan.all() and not (np.nan_to_num(d, nan=0.0) > tol).any():
                g.append(i)
                break
        else:
            groups.append([i])
    return groups


def mark_faults(ax, meta: Mapping, t: np.ndarray) -> None:
    """A thin vertical line (and "fault" at the top) at every fault onset within the
    plotted times ``t``."""
    onsets = sorted({float(f["onset"]) for f in (meta.get("faults") or [])
                     if isinstance(f, Mapping) and f.get("onset") is not None})
    t = np.asarray(t, dtype=float)
    for t0 in onsets:
        if not (t.size and t[0] <= t0 <= t[-1]):
            continue
        ax.axvline(t0, color="#8e44ad", ls="-.", lw=0.9, alpha=0.8)
        ax.text(t0, 1.0, " fault", transform=ax.get_xaxis_transform(), fontsize=7,
                color="#8e44ad", va="top", ha="left")


def group_labels(groups: Sequence[Sequence[int]], meta: Mapping,
                 hops: Sequence[int] | None = None) -> list[str]:
    """Legend texts: "follower 1 (R-1)", "followers 2, 5 (R-2, R-5; identical)", with
    ", 2 hops" when the hop distances from the leader are given and a group shares one."""
    names = list(meta.get("arm_names") or [])

    def nm(i):
        return names[i] if i < len(names) and names[i] else ""

    out = []
    for g in groups:
        hop = ""
        if hops is not None and len({hops[i] for i in g}) == 1 and hops[g[0]] is not None:
            h = hops[g[0]]
            hop = f"{h} hop{'s' if h != 1 else ''}"
        if len(g) == 1:
            inner = ", ".join(x for x in (nm(g[0]), hop) if x)
            out.append(f"follower {g[0] + 1}" + (f" ({inner})" if inner else ""))
        else:
            ids = ", ".join(str(i + 1) for i in g)
            arms = ", ".join(nm(i) for i in g if nm(i))
            inner = "; ".join(x for x in (arms, "identical", hop) if x)
            out.append(f"followers {ids} ({inner})")
    return out
