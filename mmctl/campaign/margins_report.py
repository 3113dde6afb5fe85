"""``margins.md`` and ``margins.png`` of ``mmctl margins`` (a
:class:`~mmctl.campaign.margins_result.MarginsResult`).

The figure has one panel per axis: max |q − q_L| after Ta (eqs. 1-2's tracking error,
measured on the true state) against the axis' level, the target as a horizontal line,
the margin as a vertical one; a level whose run missed the target for another reason
(it stopped, or left the QPPC envelope, eqs. 14 and 17-18) is drawn as a cross, at
the top of the panel when it has no value (it stopped before Ta). The
encoder's panel runs from the finest to the coarsest (bits fall to the right), so in
every panel the impairment grows to the right.
"""
from __future__ import annotations

import io
from pathlib import Path

from matplotlib.figure import Figure

from .._io import atomic_write_bytes, atomic_write_text
from .margins_result import AxisMargin, MarginsResult

__all__ = ["write_markdown", "save_figure", "margin_text", "fmt"]


def fmt(x, digits: int = 4) -> str:
    """A number for the tables ("—" for None)."""
    if x is None:
        return "—"
    if isinstance(x, int):
        return str(x)
    return f"{x:.{digits}g}"


def _cell(text: str) -> str:
    return (text or "").replace("|", "\\|")


def margin_text(a: AxisMargin) -> str:
    """The margin as the tables write it: a number, ">= top" (unbounded: the encoder's
    "<= fewest"), or "none"."""
    if a.status == "none":
        return "none"
    if a.status == "unbounded":
        return f"{'<=' if a.direction == 'min' else '>='} {fmt(a.margin)}"
    return fmt(a.margin)


def write_markdown(res: MarginsResult, path: Path, figure: str | None = "margins.png") -> Path:
    """The report: the command's settings, one row per axis, the realistic run, then
    every evaluated level."""
    r = res.realistic
    lines = [f"# Margins of `{res.scenario}`", "",
             f"Target: max |q − q_L| after Ta < {res.target:g} rad ({res.target_rule}), "
             f"status ok and no envelope violation. Runs of {res.duration:g} s "
             f"(dt = {res.dt:g} s), {res.steps} bisection steps per axis at most.", ""]
    if res.dropped_sections:
        lines += [f"The scenario's own {', '.join(f'[{s}]' for s in res.dropped_sections)} "
                  f"section(s) were set aside: each axis varies one impairment of the ideal "
                  f"loop.", ""]
    i = res.ideal
    lines += [f"Ideal loop: max |q − q_L| after Ta = {fmt(i.error)} rad, status {i.status} "
              f"({'meets' if i.meets else 'misses'} the target).", "",
              "| axis | margin | unit | runs | error at margin (rad) | first miss | note |",
              "|---|---|---|---|---|---|---|"]
    for a in res.axes:
        lines.append(f"| {a.axis} | {margin_text(a)} | {a.unit} | {a.runs} | "
                     f"{fmt(a.error_at_margin)} | {fmt(a.next)} | {_cell(a.note)} |")
    combo = "; ".join(f"[{s}] " + ", ".join(f"{k} = {v:g}" if isinstance(v, (int, float))
                                             else f"{k} = {v!r}" for k, v in keys.items())
                      for s, keys in r.overrides.items())
    lines += ["", f"Realistic combination ({combo}): max |q − q_L| after Ta = "
                  f"{fmt(r.error)} rad, status {r.status}, envelope violations "
                  f"{fmt(r.envelope_violations)}: **{'meets' if r.meets else 'misses'}** the "
                  f"target.", ""]
    if figure:
        lines += [f"![error against each axis' level]({figure})", ""]
    lines += ["## Every evaluated level", "",
              "| axis | level | unit | max abs(q − q_L) after Ta (rad) | status | "
              "envelope violations | meets |", "|---|---|---|---|---|---|---|"]
    for a in res.axes:
        for p in a.points:
            lines.append(f"| {a.axis} | {fmt(p.level, 6)}{' (ideal run)' if p.ideal else ''} | "
                         f"{a.unit} | {fmt(p.error)} | {_cell(p.status[:80])} | "
                         f"{fmt(p.envelope_violations)} | {'yes' if p.meets else 'no'} |")
    m = dict(res.meta)
    if m:
        lines += ["", "Run: " + ", ".join(f"{k} {v}" for k, v in m.items()
                                          if k in ("date", "command", "executor", "wall_s",
                                                   "machine")), ""]
    return atomic_write_text(path, "\n".join(lines) + "\n")


def save_figure(res: MarginsResult, path: Path) -> Path:
    """``margins.png``: one panel per axis (module docstring)."""
    n = max(len(res.axes), 1)
    fig = Figure(figsize=(3.6 * n, 3.4), layout="constrained")
    axs = fig.subplots(1, n, squeeze=False)[0]
    for ax, a in zip(axs, res.axes):
        pts = a.points
        top = max([p.error for p in pts if p.error is not None] + [res.target]) * 1.15
        xs = [p.level for p in pts]
        ys = [p.error if p.error is not None else top / 1.08 for p in pts]   # no value: on top
        ax.plot(xs, ys, color="0.6", lw=0.8, zorder=1)
        for p, y in zip(pts, ys):
            plain = p.status == "ok" and not p.envelope_violations and p.error is not None
            ax.scatter([p.level], [y], zorder=2, s=22, marker="o" if plain else "x",
                       color="tab:green" if p.meets else "tab:red")
        ax.axhline(res.target, color="k", ls="--", lw=0.9, label=f"target {res.target:g} rad")
        if a.margin is not None:
            ax.axvline(a.margin, color="tab:blue", lw=0.9,
                       label=f"margin {margin_text(a)} {a.unit}")
        if a.direction == "min":
            ax.invert_xaxis()
        ax.set_xlabel(f"{a.axis} ({a.unit})")
        ax.set_ylabel("max |q − q_L| after Ta (rad)")
        known = [p.error for p in pts if p.error is not None and p.error > 0] + [res.target]
        if max(known) / min(known) > 20:           # errors over decades: a log axis
            ax.set_yscale("log")
            ax.set_ylim(bottom=min(known) / 1.5, top=top * 1.5)
        else:
            ax.set_ylim(bottom=0.0, top=top)
        ax.set_title(a.axis + ("" if a.status == "ok" else f" ({a.status})"), fontsize=10)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{res.scenario}: margins (green meets, red misses; x: stopped or out "
                 f"of the envelope)", fontsize=10)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    return atomic_write_bytes(path, buf.getvalue())
