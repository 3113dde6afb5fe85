"""The study's Markdown and JSON writers: claims.json, table5.md, report.md, and the
provenance recorded in summary.json.

Every file is written atomically (:mod:`mmctl._io`). A value a run cannot measure
(``null`` in metrics.json, e.g. a measure "after Ta" of a run that stopped before
Ta) is printed "n/a", never 0.
"""
from __future__ import annotations

import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._io import atomic_write_text, dumps_json
from ..analysis.paper_tables import METRICS
from ..errors import ParameterError
from .claims import CLAIM_KEYS, get_path
from .divergence import COMMON_MARGIN_S, stopped_text
from .strategies import CNNODP_LABEL, STRATEGIES, STRATEGY_LABELS, build_scenario
from .table5 import fmt, table5_markdown
from .montecarlo import mc_markdown

__all__ = ["provenance", "learner_table_markdown", "write_claims_json", "write_report_md",
           "write_study_table5_md", "write_study_report", "horizon_note", "stopped_section",
           "md_cell", "md_rows", "md_metrics", "fmt_na", "claims_table"]


def provenance() -> dict:
    """Best-effort code provenance: the git commit of the mmctl checkout and whether
    its tracked files differ from it (None outside a git checkout)."""
    import subprocess
    root = Path(__file__).resolve().parents[2]
    info: dict[str, Any] = {"git_commit": None, "git_dirty": None}
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode == 0:
            info["git_commit"] = head.stdout.strip()
            st = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=10)
            info["git_dirty"] = bool(st.stdout.strip()) if st.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        pass
    info["python"] = sys.version.split()[0]
    info["numpy"] = np.__version__
    return info


def fmt_na(x) -> str:
    """A measured value for a Markdown cell: "n/a" when the run could not measure it
    (None: e.g. a measure after Ta of a run that stopped before Ta), never 0."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if isinstance(x, bool) or isinstance(x, int):
        return str(x)
    return fmt(x)


def md_cell(text: str) -> str:
    """Text safe inside a Markdown table cell (the engine's status may hold "|E|")."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def md_rows(rows: Sequence[Mapping]) -> list[dict]:
    """Copies of Table-5 rows with the status escaped for Markdown."""
    return [dict(r, status=md_cell(r["status"])) for r in rows]


def md_metrics(m: Mapping) -> dict:
    """A copy of a metrics dict with the status escaped for Markdown."""
    return dict(m, status=md_cell(m.get("status", "ok")))


def horizon_note(duration: float) -> str:
    """One sentence on the simulated horizon (and whether Table 5 is comparable)."""
    if abs(duration - 350.0) < 1e-9:
        return "Horizon: 0-350 s, the paper's."
    return (f"Horizon: 0-{duration:g} s, not the paper's 350 s: the integrals are not "
            "comparable with Table 5's (a quick look only).")


def learner_table_markdown(runs: Mapping[str, Mapping]) -> str:
    """CNNODP (the ``agitsmc`` run) beside the actor-critic: IAE, ITAE, ISV per joint,
    settling time into 2 % of the final envelope, mean |E| over the last 100 s, max |E|
    after Ta. ``runs`` maps strategy -> run summary (from the workers)."""
    rows = [(CNNODP_LABEL, runs.get("agitsmc")), ("actor-critic", runs.get("actor_critic"))]
    if "identifier_actor_critic" in runs:
        rows.append((STRATEGY_LABELS["identifier_actor_critic"], runs["identifier_actor_critic"]))
    lines = ["| learner | status | IAE j1, j2 | ITAE j1, j2 | ISV j1, j2 | settling time (s) "
             "| mean abs E last window (rad) | max abs E after Ta (rad) |",
             "|---|---|---|---|---|---|---|---|"]
    for label, r in rows:
        if r is None:
            lines.append(f"| {label} | not run | — | — | — | — | — | — |")
            continue
        m = r["metrics"]
        if not r["ok"]:
            lines.append(f"| {label} | {md_cell(stopped_text(r))} | — | — | — | — | — | — |")
            continue
        pj = m.get("per_joint", {})
        conv = m.get("convergence", {}) or {}
        cells = [label, "ok"] + [", ".join(fmt(x) for x in pj.get(k, [])) for k in METRICS]
        ts = conv.get("settling_time_s")
        cells += ["never (within the run)" if ts is None else fmt(ts),
                  fmt_na(conv.get("mean_abs_E_last_window")),
                  fmt_na((m.get("max_abs_E_after_Ta") or {}).get("overall"))]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _trace_text(trace: Sequence[Mapping]) -> str:
    return "; ".join(
        f"t = {r['t']:.3f} s: |E| {r['max_abs_E']:.3g}, |σ| {r['max_abs_sigma']:.3g} "
        f"(arm {r['argmax_sigma']['arm']}, joint {r['argmax_sigma']['joint']}), "
        f"|τ_cmd| {r['max_abs_tau_cmd']:.3g}, γ̂1 {r['max_abs_gamma1']:.3g}"
        for r in trace)


def stopped_section(runs: Mapping[str, Mapping]) -> list[str]:
    L = []
    for s in STRATEGIES:
        r = runs.get(s)
        if r is None or r["ok"]:
            continue
        st = r["stop"] or {}
        lg = st.get("logged", {})
        growth = "; ".join(
            f"{name} logged sample t = {v['t']:.4g} s: max |σ| {v.get('max_abs_sigma', math.nan):.3g}, "
            f"max |τ_cmd| {v.get('max_abs_tau_cmd', math.nan):.3g}, "
            f"max |γ̂1| {v.get('max_abs_gamma1', math.nan):.3g}"
            for name, v in lg.items()) or "no finite logged sample"
        L.append(f"- **{STRATEGY_LABELS[s]}** (surface {r['surface']}, learner {r['learner']}): "
                 f"{stopped_text(r)}. {growth}.")
        if st.get("trace"):
            L.append(f"  Last finite steps (re-run logged at every step; maxima over arms and "
                     f"joints): {_trace_text(st['trace'])}.")
    return L


def write_claims_json(claims: Sequence[Mapping], path: str | os.PathLike) -> Path:
    """Write the claims list as strict JSON (NaN -> null), atomically."""
    for c in claims:
        missing = [k for k in CLAIM_KEYS if k not in c]
        if missing:
            raise ParameterError(f"claim {c.get('id')!r} lacks {', '.join(missing)}")
    return atomic_write_text(path, dumps_json(list(claims)) + "\n")


def write_report_md(path: str | os.PathLike, *, table_rows: Sequence[Mapping],
                    claims: Sequence[Mapping], runs: Mapping[str, Mapping] | None = None,
                    title: str = "Comparative study (Section 4.3)",
                    what_was_run: str | None = None, discussion: str | None = None,
                    figures: Sequence[str | os.PathLike] = (),
                    literal_table_rows: Sequence[Mapping] | None = None,
                    literal_note: str | None = None, monte_carlo: str | None = None) -> Path:
    """A short report a reader can follow: what was run, Table 5, the claims that hold
    and those that do not (with their notes), optional discussion, the figures, and the
    literal reading's table if given. ``runs`` maps label -> metrics dict."""
    L: list[str] = [f"# {title}", ""]
    L += ["## What was run", ""]
    if what_was_run:
        L += [what_was_run.rstrip(), ""]
    if runs:
        L += ["| run | status | simulated (s) | max abs E after Ta (rad) | peak abs tau (Nm) "
              "| envelope violations | tau reversals /s (full rate) | integrals |",
              "|---|---|---|---|---|---|---|---|"]
        for label, m in runs.items():
            rev = m.get("tau_reversals_per_s")
            if "tau_reversals_per_s" not in m:
                rev = m.get("tau_sign_changes_per_s")
            L.append("| " + " | ".join([
                str(label), str(m.get("status", "ok")), fmt_na(m.get("t_end")),
                fmt_na(get_path(m, ("max_abs_E_after_Ta", "overall"))),
                fmt_na(get_path(m, ("peak_abs_tau", "overall"))),
                fmt_na(m.get("envelope_violations")), fmt_na(rev),
                str(m.get("integrals_source", "—"))]) + " |")
        L.append("")
    L += ["## Table 5", "", table5_markdown(table_rows).replace("### ", "#### ")]
    held = [c for c in claims if c["holds"]]
    failed = [c for c in claims if not c["holds"]]
    L += ["## Claims", "",
          f"{len(held)} of {len(claims)} claims hold in our runs (details in `claims.json`).", ""]
    L += claims_table(claims) + [""]
    L += ["### Claims that hold", ""]
    L += [f"- **{c['id']}** — {c['claim']}. {c['note']}" for c in held] or ["- none"]
    L += ["", "### Claims that do not hold (or cannot be evaluated)", ""]
    L += [f"- **{c['id']}** — {c['claim']}. {c['note']}" for c in failed] or ["- none"]
    L.append("")
    if monte_carlo:
        L += ["## Monte-Carlo", "", monte_carlo.rstrip(), ""]
    if discussion:
        L += ["## Why we think so", "", discussion.rstrip(), ""]
    if literal_table_rows is not None:
        L += ["## The literal reading", ""]
        if literal_note:
            L += [literal_note.rstrip(), ""]
        L += [table5_markdown(literal_table_rows).replace("### ", "#### ")]
    if figures:
        L += ["## Figures", ""]
        base = Path(path).parent
        for f in figures:
            f = Path(f)
            try:
                rel = f.relative_to(base)
            except ValueError:
                rel = f
            L.append(f"- [{f.name}]({rel.as_posix()})")
        L.append("")
    return atomic_write_text(path, "\n".join(L).rstrip() + "\n")


def claims_table(claims: Sequence[Mapping]) -> list[str]:
    """Markdown lines: one row per claim, its single-run verdict and, when the claims
    carry Monte-Carlo fields (``mc_fraction``, ``mc_ci``, ``mc_n``), the Monte-Carlo
    verdict beside it."""
    mc = any("mc_n" in c for c in claims)
    if mc:
        L = ["| claim | single run | Monte-Carlo: holds in (fraction, 95 % Wilson CI) "
             "| Monte-Carlo verdict |", "|---|---|---|---|"]
    else:
        L = ["| claim | single run |", "|---|---|"]
    for c in claims:
        single = "holds" if c["holds"] else (
            "not evaluable" if str(c.get("note", "")).startswith("not evaluable") else "does not hold")
        row = [f"**{c['id']}**", single]
        if mc:
            if c.get("mc_fraction") is None:
                row += ["— (does not depend on a draw)", "n/a"]
            else:
                lo, hi = c["mc_ci"]
                k = round(c["mc_fraction"] * c["mc_n"])
                row += [f"{k} / {c['mc_n']} ({c['mc_fraction']:.2f}, [{lo:.2f}, {hi:.2f}])",
                        str(c.get("mc_verdict", ""))]
        L.append("| " + " | ".join(row) + " |")
    return L


def _case_errors(readings) -> str:
    """Which error the comparison surfaces act on, per reading (A-7)."""
    words = {"raw": "the raw error E", "qppc": "QPPC's transformed error Z"}
    parts = []
    for name, spec in readings:
        alts = build_scenario(spec).surface.options.get("alternatives", {})
        errs = sorted({dict(alts.get(c, {})).get("error", "raw") for c in ("case1", "case2", "case3")})
        parts.append(f"`{name}`: " + " / ".join(words.get(e, e) for e in errs))
    return "; ".join(parts)


def _what_was_run(readings, runs_by_reading, T, workers, wall) -> str:
    names = ", ".join(f"`{r}`" for r, _ in readings)
    lines = [
        f"Scenario readings: {names}. {horizon_note(T)} dt and every gain as in the "
        "scenario files; nothing was tuned.",
        "",
        "- Surfaces (Section 4.3.1, Table 4): AGITSMC, Case 1, Case 2, Case 3 — each run "
        "changes `[surface] kind` only; learner CNNODP, observer, fault compensation, "
        "faults and feed-forward as in the scenario; each case has its own input gain F "
        f"(A-7: the cases act on {_case_errors(readings)}).",
        "- Learners (Section 4.3.2): CNNODP (the AGITSMC run) and the actor-critic baseline "
        "(A-9, Vamvoudakis & Lewis 2010 in integral-RL form) on the AGITSMC surface — "
        "`[learner] kind` only; same λ, p0 (= actor rate pa), w, Tw, Q, R.",
        f"- {sum(len(v) for v in runs_by_reading.values())} independent runs on {workers} "
        f"worker process(es), {wall:.0f} s wall in all; run folders under `runs/<reading>/<strategy>/`.",
    ]
    return "\n".join(lines)


def _runs_table(runs_by_reading) -> str:
    L = ["| reading | strategy | status | simulated (s) | wall (s) |", "|---|---|---|---|---|"]
    for reading, runs in runs_by_reading.items():
        for s, r in runs.items():
            st = "ok" if r["ok"] else md_cell(stopped_text(r))
            L.append(f"| {reading} | {STRATEGY_LABELS[s]} | {st} | {fmt(r['t_end'])} | "
                     f"{r['wall_time_s']:.1f} |")
    return "\n".join(L) + "\n"


def write_study_table5_md(path: Path, summary, readings, T) -> Path:
    """``table5.md`` of a study: the main reading's Table 5, the learner comparison and
    the literal reading's table."""
    main_name = readings[0][0]
    main = summary[main_name]
    L = ["# Table 5: performance indices, ours beside the paper's", "",
         f"Reading `{main_name}`. {horizon_note(T)} Ours: per joint, mean over the seven "
         "arms of IAE = ∫|E|dt, ITAE = ∫t|E|dt, ISV = ∫τ_cmd²dt (engine accumulators at "
         "full rate). Paper: Table 5 as printed (docs/equations.md section 9). Ranks: 1 = lowest, "
         "among the strategies run; a stopped strategy has no numbers and no rank.", ""]
    if main["table"]:
        L.append(table5_markdown(md_rows(main["table"])))
    else:
        L += ["No surface strategy was run.", ""]
    L += ["## Learner comparison (Section 4.3.2; not in Table 5)", "",
          learner_table_markdown(main["runs"]), ""]
    for reading, _ in readings[1:]:
        L += [f"## The literal reading (`{reading}`)", ""]
        L.append(table5_markdown(md_rows(summary[reading]["table"])) if summary[reading]["table"]
                 else "No surface strategy was run.\n")
        L += ["", learner_table_markdown(summary[reading]["runs"]), ""]
    return atomic_write_text(path, "\n".join(L).rstrip() + "\n")


def _split_table(split: Mapping[str, Any], T: float) -> list[str]:
    L = ["| run | IAE before Ta (j1, j2) | IAE after Ta | ISV before Ta | ISV after Ta "
         "| RMS τ_cmd after Ta (N·m) |", "|---|---|---|---|---|---|"]
    for s in STRATEGIES:
        if s not in split:
            continue
        r = split[s]
        if r is None:
            L.append(f"| {STRATEGY_LABELS[s]} | — | — | — | — | — |")
            continue
        f = lambda xs: ", ".join(fmt(x) for x in xs) if xs is not None else "—"  # noqa: E731
        upto = "" if r["t_end"] >= T - 0.05 else f" (0-{r['t_end']:.4g} s)"
        L.append(f"| {STRATEGY_LABELS[s]}{upto} | {f(r['IAE']['before_Ta'])} | "
                 f"{f(r['IAE']['after_Ta'])} | {f(r['ISV']['before_Ta'])} | {f(r['ISV']['after_Ta'])} | "
                 f"{f(r['rms_tau_after_Ta'])} |")
    return L


def write_study_report(path: Path, summary, readings, T, costs, cost_error, fig_files,
                       analysis=None, *, workers, wall, mc=None) -> Path:
    """``report.md`` of a study: what was run, the runs, Table 5, the claims, the
    discussion (stopped runs, integral split, common horizon, learners, learner cost),
    the literal reading and the figures."""
    main_name = readings[0][0]
    main = summary[main_name]
    runs_by_reading = {r: summary[r]["runs"] for r, _ in readings}
    disc: list[str] = []
    stopped = stopped_section(main["runs"])
    if stopped:
        disc += [f"Stopped runs of `{main_name}` (left out of every comparison; the engine "
                 "stops at the first non-finite state or QPPC domain exit and keeps the "
                 "partial trajectory):", ""] + stopped + [""]
    analysis = analysis or {}
    split = analysis.get("integrals_split") or {}
    if split:
        disc += ["Where the integrals accumulate (logged samples, trapezoid, mean over arms; "
                 "a stopped run up to its last finite sample):", ""] + _split_table(split, T) + [""]
    ch = analysis.get("common_horizon") or {}
    if ch:
        disc += ["AGITSMC against the stopped cases over their common horizon, up to "
                 f"{COMMON_MARGIN_S:g} s before the case's last finite sample (not a claim: what "
                 "the case did while it ran; logged samples):", "",
                 "| case | common horizon (s) | max abs E after Ta, AGITSMC / case (rad) "
                 "| reduction | peak abs τ_cmd, AGITSMC / case (N·m) | reduction "
                 "| IAE AGITSMC / case (j1; j2) | ISV AGITSMC / case (j1; j2) |",
                 "|---|---|---|---|---|---|---|---|"]
        for s_, r in ch.items():
            A, B = r["AGITSMC"], r[STRATEGY_LABELS[s_]]
            pct = lambda x: "—" if x is None else f"{100 * x:+.1f} %"  # noqa: E731
            disc.append(
                f"| {STRATEGY_LABELS[s_]} | 0-{r['t_common']:.4g} | {fmt(A['max_abs_E_after_Ta'])} / "
                f"{fmt(B['max_abs_E_after_Ta'])} | {pct(r['reduction']['max_abs_E_after_Ta'])} | "
                f"{fmt(A['peak_abs_tau'])} / {fmt(B['peak_abs_tau'])} | "
                f"{pct(r['reduction']['peak_abs_tau'])} | "
                + "; ".join(f"{fmt(x)} / {fmt(y)}" for x, y in zip(A["IAE"], B["IAE"])) + " | "
                + "; ".join(f"{fmt(x)} / {fmt(y)}" for x, y in zip(A["ISV"], B["ISV"])) + " |")
        disc.append("")
    disc += ["Learner comparison (CNNODP = the AGITSMC run):", "",
             learner_table_markdown(main["runs"])]
    ld = analysis.get("learner_difference")
    if ld:
        disc += [f"The two learner runs differ by at most {ld['max_abs_dE']:.3g} rad in E "
                 f"(max |E| {ld['max_abs_E_cnnodp']:.3g} rad) and {ld['max_abs_dtau']:.3g} N·m in "
                 f"τ_cmd over 0-{ld['t_end']:g} s (in Figures 16-19 the curves may lie on top of "
                 f"each other). Final largest |weight|: CNNODP θ̂ {ld['final_max_abs_theta_cnnodp']:.3g}; "
                 f"actor-critic Ŵc {ld['final_max_abs_Wc_actor_critic']:.3g}, "
                 f"Ŵa {ld['final_max_abs_Wa_actor_critic']:.3g}.", ""]
    if costs is not None:
        fc = costs["flops_per_joint_step"]
        disc += [f"Learner cost per control step (all {costs['shape'][0]} × {costs['shape'][1]} "
                 f"joints in one vectorised call, identical recorded inputs): median "
                 f"{1e6 * costs['median_s']['cnnodp']:.1f} µs CNNODP vs "
                 f"{1e6 * costs['median_s']['actor_critic']:.1f} µs actor-critic "
                 f"(ratio {costs['ratio_time']:.3g}); operation count per joint "
                 f"{fc['cnnodp']['total']} vs {fc['actor_critic']['total']} flops (ratio "
                 f"{costs['ratio_flops']:.3g}). The critic-only learner has one weight vector "
                 f"instead of two, but its experience replay (eq. 35, L = {costs['L']}) "
                 f"re-evaluates L stored residuals every step.", ""]
    elif cost_error:
        disc += [f"Learner cost not measured: {cost_error}.", ""]
    disc += [f"Runs: see the table above and `summary.json`. {horizon_note(T)}"]
    lit_rows, lit_note = None, None
    if len(readings) > 1:
        lit = readings[1][0]
        lit_rows = md_rows(summary[lit]["table"])
        held = sum(c["holds"] for c in summary[lit]["claims"])
        parts = [f"The same strategies on `{lit}` (Tables 2-3 as printed). "
                 f"{held} of {len(summary[lit]['claims'])} claims hold there "
                 f"(`claims_{lit}.json`)."]
        st = stopped_section(summary[lit]["runs"])
        if st:
            parts += ["", "Stopped runs:", ""] + st
        parts += ["", learner_table_markdown(summary[lit]["runs"])]
        lit_note = "\n".join(parts)
    what = _what_was_run(readings, runs_by_reading, T, workers, wall) + "\n\n" + \
        _runs_table(runs_by_reading)
    return write_report_md(
        path, table_rows=md_rows(main["table"]), claims=main["claims"],
        runs={STRATEGY_LABELS[s]: md_metrics(r["metrics"]) for s, r in main["runs"].items()},
        title=f"Comparative study (Section 4.3): `{main_name}`",
        what_was_run=what, discussion="\n".join(disc), figures=fig_files,
        literal_table_rows=lit_rows, literal_note=lit_note,
        monte_carlo=None if mc is None else mc_markdown(mc))
