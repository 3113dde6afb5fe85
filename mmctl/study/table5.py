"""Table 5 of the paper beside ours: rows, rankings, Markdown and CSV.

:func:`build_table5` turns the metrics of the surface runs into rows (ours, the
paper's, relative difference, rankings); :func:`table5_rows` does it for the study's
run summaries (a stopped row's status says when as well as why);
:func:`table5_markdown`, :func:`write_table5_md` and :func:`write_table5_csv` render
them. Paper values: :mod:`mmctl.analysis.paper_tables` (docs/equations.md section 9).
"""
from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from .._io import atomic_write_text
from ..analysis.paper_tables import METRICS, STRATEGIES, TABLE5, canonical_strategy
from ..errors import ParameterError
from .claims import by_canonical, competition_rank, pct, run_usable
from .divergence import status_with_time
from .strategies import STRATEGY_LABELS, SURFACE_STRATEGIES

__all__ = ["build_table5", "table5_rows", "rankings", "fmt", "table5_markdown",
           "write_table5_md", "write_table5_csv", "CSV_COLUMNS"]


def build_table5(metrics_by_strategy: Mapping[str, Mapping]) -> list[dict]:
    """Rows of Table 5, ours beside the paper's.

    One row per strategy (paper order first, then any other labels as given)::

        {"strategy", "label", "status", "ok",
         "ours":     {"IAE": [j1, j2, ...], "ITAE": [...], "ISV": [...]} | None,
         "paper":    {...} | None,                   # Table 5 (2 joints)
         "rel_diff": {...} | None,                   # (ours − paper) / paper
         "rank_ours": {...}, "rank_paper": {...}}    # 1 = lowest, among the rows run

    ``ours`` is ``metrics["per_joint"]`` (mean over arms). A run that did not finish has
    ``ours = None`` and its ``status`` says why; it is left out of the rankings.
    """
    ms = by_canonical(metrics_by_strategy)
    labels = {canonical_strategy(k): k for k in metrics_by_strategy}
    order = [s for s in STRATEGIES if s in ms] + [s for s in ms if s not in STRATEGIES]
    rows = []
    for s in order:
        m = ms[s]
        good, why = run_usable(m)
        ours = None
        if good:
            ours = {k: [float(x) if x is not None else math.nan for x in m["per_joint"][k]]
                    for k in METRICS}
        paper = {k: list(TABLE5[s][k]) for k in METRICS} if s in TABLE5 else None
        rel = None
        if ours is not None and paper is not None:
            rel = {k: [((o - paper[k][j]) / paper[k][j]) if (j < len(paper[k]) and math.isfinite(o))
                       else None for j, o in enumerate(ours[k])] for k in METRICS}
        rows.append({"strategy": s, "label": labels[s], "status": m.get("status", "ok") if m else why,
                     "ok": good, "ours": ours, "paper": paper, "rel_diff": rel,
                     "rank_ours": {}, "rank_paper": {}})
    # rankings per metric and joint
    nj_ours = max((len(r["ours"]["IAE"]) for r in rows if r["ours"]), default=0)
    for k in METRICS:
        for r in rows:
            r["rank_ours"][k] = [None] * nj_ours
            r["rank_paper"][k] = [None] * (2 if r["paper"] else 0)
        for j in range(nj_ours):
            rk = competition_rank({r["strategy"]: r["ours"][k][j] for r in rows if r["ours"]})
            for r in rows:
                if r["strategy"] in rk:
                    r["rank_ours"][k][j] = rk[r["strategy"]]
        ran = [r for r in rows if r["paper"] is not None]
        for j in range(2):
            rk = competition_rank({r["strategy"]: r["paper"][k][j] for r in ran})
            for r in ran:
                r["rank_paper"][k][j] = rk[r["strategy"]]
    return rows


def table5_rows(runs: Mapping[str, Mapping]) -> list[dict]:
    """:func:`build_table5` of the study's surface runs (``{strategy: run summary}``,
    :class:`mmctl.study.runner.RunSummary`), labelled as in the paper; a stopped row's
    status names the stop time."""
    ms = {STRATEGY_LABELS[s]: runs[s]["metrics"] for s in SURFACE_STRATEGIES if s in runs}
    rows = build_table5(ms) if ms else []
    # a stopped row's status says when as well as why
    for row in rows:
        if row["ours"] is None:
            key = next(s for s in SURFACE_STRATEGIES if STRATEGY_LABELS[s] == row["label"])
            row["status"] = status_with_time(runs[key])
    return rows


def rankings(rows: Sequence[Mapping], source: str = "ours") -> dict[str, list[list[str]]]:
    """``{metric: [[strategies best -> worst] per joint]}`` from :func:`build_table5` rows;
    ``source`` is "ours" or "paper"."""
    if source not in ("ours", "paper"):
        raise ParameterError(f"rankings: source must be 'ours' or 'paper', got {source!r}")
    key = "rank_ours" if source == "ours" else "rank_paper"
    out: dict[str, list[list[str]]] = {}
    for k in METRICS:
        nj = max((len(r[key].get(k, [])) for r in rows), default=0)
        out[k] = []
        for j in range(nj):
            ranked = [(r[key][k][j], r["strategy"]) for r in rows
                      if j < len(r[key].get(k, [])) and r[key][k][j] is not None]
            out[k].append([s for _, s in sorted(ranked)])
    return out


def fmt(x: float | None) -> str:
    """A number for a Markdown cell: 4 decimals in [1e-3, 1e6), else 4 significant
    digits; "—" for None or a non-finite value."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    ax = abs(x)
    return f"{x:.4f}" if (ax == 0 or 1e-3 <= ax < 1e6) else f"{x:.4g}"


def _fmt_paper(x: float | None) -> str:
    return "—" if x is None else f"{x:.4f}"


def table5_markdown(rows: Sequence[Mapping]) -> str:
    """Table 5 as Markdown: one table per index (ours | paper | relative difference per
    joint, ranks ours/paper), then the rankings."""
    lines: list[str] = []
    nj = max([len(r["ours"]["IAE"]) for r in rows if r["ours"]] + [2])
    for k in METRICS:
        lines.append(f"### {k}")
        lines.append("")
        head = ["strategy"]
        for j in range(nj):
            head += [f"j{j + 1} ours", f"j{j + 1} paper", f"j{j + 1} rel. diff", f"j{j + 1} rank ours/paper"]
        lines.append("| " + " | ".join(head) + " |")
        lines.append("|" + "---|" * len(head))
        for r in rows:
            cells = [r["strategy"]]
            for j in range(nj):
                if r["ours"] is None:
                    o = f"stopped: {r['status']}" if j == 0 else "—"
                    d, ro = "—", "—"
                else:
                    o = fmt(r["ours"][k][j]) if j < len(r["ours"][k]) else "—"
                    dv = r["rel_diff"][k][j] if (r["rel_diff"] and j < len(r["rel_diff"][k])) else None
                    d = pct(dv)
                    rv = r["rank_ours"][k][j] if j < len(r["rank_ours"][k]) else None
                    ro = str(rv) if rv is not None else "—"
                p = _fmt_paper(r["paper"][k][j]) if (r["paper"] and j < len(r["paper"][k])) else "—"
                rp = (str(r["rank_paper"][k][j])
                      if (r["paper"] and j < len(r["rank_paper"][k]) and r["rank_paper"][k][j] is not None)
                      else "—")
                cells += [o, p, d, f"{ro}/{rp}"]
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    ours, paper = rankings(rows, "ours"), rankings(rows, "paper")
    lines.append("### Rankings (lowest first)")
    lines.append("")
    lines.append("| index | joint | ours | paper |")
    lines.append("|---|---|---|---|")
    for k in METRICS:
        for j in range(max(len(ours[k]), len(paper[k]))):
            o = " < ".join(ours[k][j]) if j < len(ours[k]) else "—"
            p = " < ".join(paper[k][j]) if j < len(paper[k]) else "—"
            lines.append(f"| {k} | {j + 1} | {o} | {p} |")
    lines.append("")
    lines.append("Relative difference = (ours − paper) / paper. Ours: mean over the arms of "
                 "∫|E|dt, ∫t|E|dt, ∫τ_cmd²dt per joint over the whole run.")
    return "\n".join(lines) + "\n"


def write_table5_md(rows: Sequence[Mapping], path: str | os.PathLike, *,
                    title: str = "Table 5: performance indices, ours beside the paper's",
                    preamble: str | None = None) -> Path:
    """Write :func:`table5_markdown` (with a title) to ``path`` atomically."""
    text = f"# {title}\n\n" + (preamble.rstrip() + "\n\n" if preamble else "") + table5_markdown(rows)
    return atomic_write_text(path, text)


CSV_COLUMNS = ("strategy", "label", "status", "metric", "joint", "ours", "paper", "rel_diff",
               "rank_ours", "rank_paper")


def write_table5_csv(rows: Sequence[Mapping], path: str | os.PathLike) -> Path:
    """Long-format CSV, one line per (strategy, metric, joint): columns
    ``strategy,label,status,metric,joint,ours,paper,rel_diff,rank_ours,rank_paper``
    (joint 1-based; empty cell = not available)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)

    def cell(x):
        if x is None or (isinstance(x, float) and not math.isfinite(x)):
            return ""
        return repr(float(x)) if isinstance(x, float) else str(x)

    for r in rows:
        nj = max(len(r["ours"]["IAE"]) if r["ours"] else 0, 2 if r["paper"] else 0)
        for k in METRICS:
            for j in range(nj):
                def at(d, key=k, jj=j):
                    return d[key][jj] if (d and key in d and jj < len(d[key])) else None
                w.writerow([r["strategy"], r["label"], r["status"], k, j + 1,
                            cell(at(r["ours"])), cell(at(r["paper"])), cell(at(r["rel_diff"])),
                            cell(at(r["rank_ours"])), cell(at(r["rank_paper"]))])
    return atomic_write_text(path, buf.getvalue())
