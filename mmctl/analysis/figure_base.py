"""Drawing basics of the run and comparison figures: Agg figures, atomic PNG writes,
min/max decimation of long traces, time-bin statistics, colours and labels."""
from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..errors import ParameterError
from .metrics import atomic_write_bytes

__all__ = ["MAX_POINTS", "DPI", "save_figure", "decimate", "bin_stats"]

MAX_POINTS = 4000          # per plotted line after decimation
DPI = 110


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
