"""Campaign plots, chosen by the campaign's axes (matplotlib ``Figure``, Agg, PNG).

* two or more scalar grid axes: a **heat map** over the first two (each cell the mean
  over the runs of the other axes);
* one scalar grid axis: a **line with bands** (median over the other axes' runs, the
  10-90 % band and the min-max band);
* a random axis: **ECDFs** and **histograms** of each measure (Monte-Carlo);
* a faults axis: an **arms x joints matrix** (the faulty joint's worst max |q − q_L|
  after Ta and mean IAE over the faults of that arm and joint).

Only the runs with status ``ok`` enter a statistic; a cell or point with stopped or
failed runs says how many. The measures: IAE, ITAE, ISV summed over the joints (mean
over the arms per joint, Table 5), max |q − q_L| after Ta, and (Monte-Carlo) settling
time and peak |τ|.
"""
from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .._io import atomic_write_bytes
from .spec import CampaignSpec

__all__ = ["save_campaign_plots", "measures", "MEASURES", "heatmap_figure", "sweep_figure",
           "ecdf_figure", "histogram_figure", "fault_matrix_figure"]

#: (column of :func:`measures`, label)
MEASURES = (("IAE", "IAE (Σ joints)"), ("ITAE", "ITAE (Σ joints)"), ("ISV", "ISV (Σ joints)"),
            ("max_abs_tracking_error_after_Ta", "max |q − q_L| after Ta (rad)"),
            ("settling_time_s", "settling time (s)"), ("peak_abs_tau", "peak |τ| (N m)"))
_MAIN = MEASURES[:4]


def measures(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with ``IAE``, ``ITAE``, ``ISV``: the per-joint columns summed."""
    out = df.copy()
    for key in ("IAE", "ITAE", "ISV"):
        cols = [c for c in df.columns if re.fullmatch(rf"{key}_j\d+", c)]
        out[key] = df[cols].sum(axis=1, min_count=1) if cols else np.nan
    return out


def _scalar_grid_columns(spec: CampaignSpec) -> list[str]:
    cols = []
    for ax in spec.axes:
        if ax.kind == "grid" and len(ax.columns) == 1 and all(
                isinstance(p.columns[ax.columns[0]], (int, float))
                and not isinstance(p.columns[ax.columns[0]], bool) for p in ax.points):
            cols.append(ax.columns[0])
    return cols


def _save(fig: Figure, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return atomic_write_bytes(path, buf.getvalue())


def _slug(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", s).strip("_")


def _not_ok(df: pd.DataFrame) -> int:
    return int((~df["ok"].astype(bool)).sum())


# --------------------------------------------------------------------------- figures
def heatmap_figure(df: pd.DataFrame, x: str, y: str, title: str = "") -> Figure:
    """Mean of each main measure over the ok runs of each (x, y) cell."""
    d = measures(df)
    xs, ys = sorted(d[x].dropna().unique()), sorted(d[y].dropna().unique())
    fig = Figure(figsize=(4.2 * len(_MAIN), 3.8), layout="constrained")
    for ax, (col, label) in zip(fig.subplots(1, len(_MAIN)), _MAIN):
        grid = np.full((len(ys), len(xs)), np.nan)
        bad = np.zeros((len(ys), len(xs)), int)
        for i, yv in enumerate(ys):
            for j, xv in enumerate(xs):
                cell = d[(d[x] == xv) & (d[y] == yv)]
                ok = cell[cell["ok"].astype(bool)]
                bad[i, j] = len(cell) - len(ok)
                if len(ok) and ok[col].notna().any():
                    grid[i, j] = ok[col].mean()
        im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        fig.colorbar(im, ax=ax, shrink=0.85)
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        ax.set_title(label, fontsize=9)
        finite = grid[np.isfinite(grid)]
        mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
        for i in range(len(ys)):
            for j in range(len(xs)):
                txt = f"{grid[i, j]:.3g}" if np.isfinite(grid[i, j]) else "—"
                if bad[i, j]:
                    txt += f"\n{bad[i, j]} stopped"
                ax.text(j, i, txt, ha="center", va="center", fontsize=7,
                        color="w" if not np.isfinite(grid[i, j]) or grid[i, j] < mid else "k")
    fig.suptitle(title or f"mean over the other axes' runs ({len(df)} runs)", fontsize=10)
    return fig


def sweep_figure(df: pd.DataFrame, x: str, title: str = "") -> Figure:
    """Median line over the ok runs at each value of ``x``, 10-90 % and min-max bands."""
    d = measures(df)
    xs = sorted(d[x].dropna().unique())
    fig = Figure(figsize=(4.2 * len(_MAIN), 3.6), layout="constrained")
    for ax, (col, label) in zip(fig.subplots(1, len(_MAIN)), _MAIN):
        stats = []
        for xv in xs:
            v = d[(d[x] == xv) & d["ok"].astype(bool)][col].dropna().to_numpy(float)
            stats.append(np.percentile(v, [0, 10, 50, 90, 100]) if v.size else [np.nan] * 5)
        s = np.asarray(stats, dtype=float).reshape(len(xs), 5)
        ax.fill_between(xs, s[:, 0], s[:, 4], alpha=0.15, color="C0", label="min-max")
        ax.fill_between(xs, s[:, 1], s[:, 3], alpha=0.35, color="C0", label="10-90 %")
        ax.plot(xs, s[:, 2], "o-", color="C0", label="median")
        for xv in xs:
            n_bad = _not_ok(d[d[x] == xv])
            if n_bad:
                ax.annotate(f"{n_bad} stopped", (xv, np.nanmax(s[:, 4])), fontsize=7,
                            ha="center", color="C3")
        ax.set_xlabel(x)
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
    fig.axes[0].legend(fontsize=7)
    fig.suptitle(title or f"{x}: {len(df)} runs", fontsize=10)
    return fig


def _panels_per_measure(df: pd.DataFrame, draw, ylabel: str, title: str) -> Figure:
    """One panel per measure of :data:`MEASURES`; ``draw(ax, values)`` gets the
    measure's finite values over the ok runs."""
    d = measures(df)
    ok = d[d["ok"].astype(bool)]
    fig = Figure(figsize=(4.0 * 3, 3.2 * 2), layout="constrained")
    for ax, (col, label) in zip(fig.subplots(2, 3).ravel(), MEASURES):
        v = ok[col].dropna().to_numpy(float)
        if v.size:
            draw(ax, v)
        else:
            ax.text(0.5, 0.5, "not measured in these runs\n(e.g. no sample after Ta)",
                    transform=ax.transAxes, ha="center", va="center", fontsize=8, color="0.4")
        ax.set_xlabel(label, fontsize=8)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    fig.suptitle(title.format(ok=len(ok), bad=_not_ok(d)), fontsize=10)
    return fig


def ecdf_figure(df: pd.DataFrame, title: str = "") -> Figure:
    """Empirical CDF of each measure over the ok runs."""
    def draw(ax, v):
        v = np.sort(v)
        ax.step(v, np.arange(1, v.size + 1) / v.size, where="post")
        ax.set_ylim(0, 1.02)
    return _panels_per_measure(df, draw, "fraction of runs",
                               title or "ECDFs over {ok} ok runs ({bad} stopped/failed)")


def histogram_figure(df: pd.DataFrame, title: str = "") -> Figure:
    """Histogram of each measure over the ok runs."""
    def draw(ax, v):
        ax.hist(v, bins=min(30, max(5, int(np.sqrt(v.size)) + 1)), color="C1", alpha=0.8)
    return _panels_per_measure(df, draw, "runs", title or "histograms over {ok} ok runs")


def fault_matrix_figure(df: pd.DataFrame, n_arms: int, dof: int, title: str = "") -> Figure:
    """Arms x joints: over the runs with a fault on that arm and joint, the worst max
    |q − q_L| after Ta and the mean IAE *of that arm and joint* (stopped runs counted in
    the cell)."""
    d = measures(df)
    panels = (("max_abs_tracking_error_faulty", "max",
               "faulty joint: worst max |q − q_L| after Ta (rad)"),
              ("IAE_faulty", "mean", "faulty joint: mean IAE"))
    fig = Figure(figsize=(2 * (2.4 + 1.1 * dof), 1.6 + 0.42 * n_arms), layout="constrained")
    for ax, (col, how, label) in zip(fig.subplots(1, 2), panels):
        grid = np.full((n_arms, dof), np.nan)
        bad = np.zeros((n_arms, dof), int)
        for a in range(n_arms):
            for j in range(dof):
                cell = d[(d["fault.arm"] == a + 1) & (d["fault.joint"] == j + 1)]
                ok = cell[cell["ok"].astype(bool)][col].dropna()
                bad[a, j] = _not_ok(cell)
                if len(ok):
                    grid[a, j] = ok.max() if how == "max" else ok.mean()
        im = ax.imshow(grid, aspect="auto", cmap="magma_r")
        fig.colorbar(im, ax=ax, shrink=0.85)
        ax.set_xticks(range(dof), [f"joint {j + 1}" for j in range(dof)])
        ax.set_yticks(range(n_arms), [f"arm {a + 1}" for a in range(n_arms)])
        ax.set_title(label, fontsize=9)
        for a in range(n_arms):
            for j in range(dof):
                txt = f"{grid[a, j]:.3g}" if np.isfinite(grid[a, j]) else "—"
                if bad[a, j]:
                    txt += f" ({bad[a, j]} stopped)"
                ax.text(j, a, txt, ha="center", va="center", fontsize=7, color="c")
    fig.suptitle(title or "single-fault campaign: faulty arm x faulty joint", fontsize=10)
    return fig


# --------------------------------------------------------------------------- all
def save_campaign_plots(df: pd.DataFrame, spec: CampaignSpec, out_dir: Path) -> list[Path]:
    """The plots the campaign's axes call for (module docstring), as PNGs in
    ``out_dir``; returns their paths."""
    out = Path(out_dir)
    files = []
    if df.empty:
        return files
    grid = _scalar_grid_columns(spec)
    if len(grid) >= 2:
        files.append(_save(heatmap_figure(df, grid[0], grid[1]),
                           out / f"heatmap_{_slug(grid[0])}_x_{_slug(grid[1])}.png"))
    elif len(grid) == 1:
        files.append(_save(sweep_figure(df, grid[0]), out / f"sweep_{_slug(grid[0])}.png"))
    if any(a.kind == "random" for a in spec.axes):
        files.append(_save(ecdf_figure(df), out / "montecarlo_ecdf.png"))
        files.append(_save(histogram_figure(df), out / "montecarlo_hist.png"))
    if any(a.kind == "faults" for a in spec.axes):
        files.append(_save(fault_matrix_figure(df, spec.base.n, spec.dof),
                           out / "faults_arms_x_joints.png"))
    return files
