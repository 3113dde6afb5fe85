"""The campaign table: one row per run, ``runs.parquet`` and ``runs.csv``.

Columns, in order: ``run_id``; the swept values (one column per axis key, a vector
value split into ``key[0]``, ``key[1]``…, a random axis adds ``key#draw``, a faults
axis ``fault.arm``/``fault.joint``/``fault.onset``/``fault.Phi``); ``status``
(``"ok"``, the engine's reason for a stop, or ``"failed: …"``), ``ok``, ``t_end``;
``IAE_j1``…, ``ITAE_j1``…, ``ISV_j1``… (per joint, mean over the arms as in Table 5,
from the engine's full-rate integrals); ``max_abs_tracking_error_after_Ta`` (max over
arms and joints of |q − q_L| after Ta), ``max_abs_E_after_Ta``, ``settling_time_s``
(``convergence.settling_time_s``), ``peak_abs_tau`` (max |τ_cmd|), ``tau_reversals_per_s``
(full-rate direction reversals of τ_cmd per second after Ta), ``envelope_violations``;
with a faults axis, ``IAE_faulty``, ``ISV_faulty`` and ``max_abs_tracking_error_faulty``
(the faulty arm at the faulty joint, from ``per_arm``); ``wall_time_s`` (the task on its
worker), ``sim_wall_time_s`` (the engine's loop) and
``worker``. Every metric is defined in :mod:`mmctl.analysis.metrics`. A stopped run
keeps the measures of its finite prefix (its ``status`` says it stopped); a failed run
has no measures (NaN).
"""
from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from .._io import atomic_write_bytes, atomic_write_text

__all__ = ["METRIC_COLUMNS", "row_of", "build_table", "write_table", "metric_columns"]

#: scalar measures after the per-joint integrals
METRIC_COLUMNS = ("max_abs_tracking_error_after_Ta", "max_abs_E_after_Ta", "settling_time_s",
                  "peak_abs_tau", "tau_reversals_per_s", "envelope_violations")
INTEGRALS = ("IAE", "ITAE", "ISV")
RUN_COLUMNS = ("wall_time_s", "sim_wall_time_s", "worker")
#: with a faults axis: the faulty arm's own IAE / ISV at the faulty joint, and its max
#: |q − q_L| after Ta at that joint
FAULTY_COLUMNS = ("IAE_faulty", "ISV_faulty", "max_abs_tracking_error_faulty")


def _num(v) -> float:
    if isinstance(v, bool) or v is None:
        return math.nan
    if isinstance(v, (int, float)):
        return float(v)
    if v in ("inf", "-inf"):
        return float(v)
    return math.nan


def row_of(result: Mapping, columns: Sequence[str], dof: int) -> dict:
    """The table row of one :func:`~mmctl.campaign.executor.run_tasks` result."""
    labels = result.get("labels") or {}
    row = {"run_id": result.get("run_id")}
    for c in columns:
        row[c] = labels.get(c)
    m = result.get("metrics") or {}
    row["status"] = result.get("status")
    row["ok"] = bool(result.get("ok"))
    row["t_end"] = _num(m.get("t_end"))
    pj = m.get("per_joint") or {}
    for key in INTEGRALS:
        vals = pj.get(key) or []
        for j in range(dof):
            row[f"{key}_j{j + 1}"] = _num(vals[j]) if j < len(vals) else math.nan
    row["max_abs_tracking_error_after_Ta"] = _num(
        (m.get("max_abs_tracking_error_after_Ta") or {}).get("overall"))
    row["max_abs_E_after_Ta"] = _num((m.get("max_abs_E_after_Ta") or {}).get("overall"))
    row["settling_time_s"] = _num((m.get("convergence") or {}).get("settling_time_s"))
    row["peak_abs_tau"] = _num((m.get("peak_abs_tau") or {}).get("overall"))
    row["tau_reversals_per_s"] = _num(m.get("tau_reversals_per_s"))
    row["envelope_violations"] = _num(m.get("envelope_violations"))
    if "fault.arm" in labels:
        row.update(_faulty_joint(m, labels["fault.arm"], labels["fault.joint"]))
    row["wall_time_s"] = _num(result.get("wall_time_s"))
    row["sim_wall_time_s"] = _num(result.get("sim_wall_time_s"))
    row["worker"] = result.get("worker")
    return row


def _faulty_joint(m: Mapping, arm: int, joint: int) -> dict:
    """The measures of the faulty arm and joint (1-based) of a single-fault run."""
    def at(block, *idx):
        try:
            v = block
            for i in idx:
                v = v[i]
            return _num(v)
        except (TypeError, IndexError, KeyError):
            return math.nan
    a, j = int(arm) - 1, int(joint) - 1
    per_arm = m.get("per_arm") or {}
    return {"IAE_faulty": at(per_arm.get("IAE"), a, j),
            "ISV_faulty": at(per_arm.get("ISV"), a, j),
            "max_abs_tracking_error_faulty": at(
                (m.get("max_abs_tracking_error_after_Ta") or {}).get("per_arm"), a, j)}


def metric_columns(dof: int) -> list[str]:
    """Every measure column of a table of arms with ``dof`` joints."""
    return [f"{k}_j{j + 1}" for k in INTEGRALS for j in range(dof)] + list(METRIC_COLUMNS)


def build_table(results: Sequence[Mapping], columns: Sequence[str], dof: int) -> pd.DataFrame:
    """The DataFrame of a campaign's results (column order: module docstring)."""
    rows = [row_of(r, columns, dof) for r in results]
    extra = list(FAULTY_COLUMNS) if "fault.arm" in columns else []
    order = (["run_id", *columns, "status", "ok", "t_end"] + metric_columns(dof) + extra
             + list(RUN_COLUMNS))
    df = pd.DataFrame(rows, columns=order)
    return df.infer_objects()   # swept-value columns of one type -> that dtype


def write_table(df: pd.DataFrame, out_dir: Path) -> tuple[Path, Path]:
    """``runs.parquet`` and ``runs.csv`` in ``out_dir``, each written atomically."""
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    pq = atomic_write_bytes(Path(out_dir) / "runs.parquet", buf.getvalue())
    csv = atomic_write_text(Path(out_dir) / "runs.csv", df.to_csv(index=False))
    return pq, csv
