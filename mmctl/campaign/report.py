"""``report.md`` of a campaign: what was run, how it went, the plots, the extremes."""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from .._io import atomic_write_text
from .plots import measures
from .spec import CampaignSpec

__all__ = ["write_report"]

_SHOW = ("IAE", "ITAE", "ISV", "max_abs_tracking_error_after_Ta", "settling_time_s",
         "peak_abs_tau", "tau_reversals_per_s")


def _cell(v) -> str:
    if isinstance(v, float):
        return "—" if v != v else f"{v:.4g}"
    return str(v).replace("|", "\\|")


def _md_table(df: pd.DataFrame, cols) -> list[str]:
    cols = [c for c in cols if c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        lines.append("| " + " | ".join(_cell(r[c]) for c in cols) + " |")
    return lines


def write_report(path: Path, spec: CampaignSpec, df: pd.DataFrame, summary: dict,
                 figures: list[Path], info: dict) -> Path:
    """Write the Markdown report next to the table and plots."""
    d = measures(df)
    s = summary
    lines = [f"# Campaign `{spec.name}`", ""]
    if spec.description:
        lines += [spec.description, ""]
    lines += [f"Base scenario `{spec.scenario_spec}` ({spec.base.source}), {spec.duration:g} s "
              f"per run, seed {spec.seed}; executor: {info.get('executor')}.", "",
              f"**{s['runs']} runs**: {s['ok']} ok, {s['stopped']} stopped, {s['failed']} failed; "
              f"{s['skipped']} were already complete (resumed), {s['ran']} ran now, in "
              f"{s['wall_time_s']:.1f} s wall"
              + (f" (mean {s['mean_task_wall_s']:.2f} s per run on its worker)."
                 if s.get("mean_task_wall_s") else "."), "", "## Axes", ""]
    for ax in spec.axes:
        head = f"{ax.index}. `{ax.kind}`" + (f" `{ax.key}`" if ax.key else "")
        vals = [p.columns for p in ax.points]
        shown = ", ".join(json.dumps(v) for v in vals[:6]) + (" …" if len(vals) > 6 else "")
        seed = f", seed sequence {list(ax.seed)}" if ax.seed else ""
        lines.append(f"{head}: {len(ax.points)} points{seed}: {shown}")
    if not spec.axes:
        lines.append("(no axes: one run of the base scenario)")
    lines += ["", "Files: `runs.parquet`, `runs.csv` (one row per run), `campaign.json` (the "
              "campaign, seeds, versions), `runs/<run_id>/` (metrics.json, meta.json, run.json).",
              ""]
    if figures:
        lines += ["## Plots", ""]
        for f in figures:
            lines += [f"![{f.stem}]({f.name})", ""]
    ok = d[d["ok"].astype(bool)]
    key_cols = ["run_id", *spec.columns]
    if len(ok):
        lines += ["## Extremes (ok runs, by IAE summed over joints)", ""]
        shown = pd.concat([ok.nsmallest(3, "IAE"), ok.nlargest(3, "IAE")]).drop_duplicates("run_id")
        lines += _md_table(shown, [*key_cols, *_SHOW]) + [""]
        lines += ["## Statistics over the ok runs", ""]
        desc = ok[list(_SHOW)].describe(percentiles=[0.1, 0.5, 0.9]).T.reset_index()
        desc = desc.rename(columns={"index": "measure"})
        lines += _md_table(desc, ["measure", "count", "mean", "std", "min", "10%", "50%", "90%",
                                  "max"]) + [""]
    bad = d[~d["ok"].astype(bool)]
    if len(bad):
        lines += [f"## Runs that did not finish ({len(bad)})", ""]
        lines += _md_table(bad.head(50), [*key_cols, "status", "t_end"])
        if len(bad) > 50:
            lines.append(f"… and {len(bad) - 50} more (see runs.csv)")
        lines.append("")
    return atomic_write_text(path, "\n".join(lines) + "\n")
