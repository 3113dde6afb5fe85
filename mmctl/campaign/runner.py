"""A campaign end to end: expand, run on Dask, tabulate, plot, report.

``Campaign.load(path).run(client=None, out_dir=...)`` returns the runs table (a pandas
DataFrame) and writes, in ``out_dir`` (default ``results/campaigns/<name>/``):

* ``campaign.json`` — the campaign file, its axes with every point (random draws
  included), the seeds, the run ids, the package versions (written at the start and
  again at the end, with the counts and wall time);
* ``runs/<run_id>/`` — each run's ``metrics.json``, ``meta.json``, ``run.json`` (its
  swept values, status, worker, times and the resolved scenario) and, with
  ``keep_trajectories``, ``trajectory.npz``; ``COMPLETE`` last;
* ``runs.parquet`` / ``runs.csv`` — :mod:`.table`;
* the plots of :mod:`.plots` and ``report.md`` (:mod:`.report`);
* ``COMPLETE`` once all of it is written.

Rerunning into the same ``out_dir`` skips every run whose folder is complete (runs are
content-addressed by the resolved scenario and horizon), so an interrupted campaign
resumes; runs that failed (no result) are retried.
"""
from __future__ import annotations

import datetime as _dt
import os
import sys
import time
from importlib import metadata
from pathlib import Path

import pandas as pd

from .._checks import MAX_RUNS
from .._io import atomic_write_json, check_out_dir
from ..sim import results as rio
from .executor import RUNS_DIR, Task, run_tasks
from .spec import CampaignSpec, load_campaign, parse_campaign
from .table import build_table, write_table

__all__ = ["Campaign", "package_versions"]

#: what a campaign folder holds (a folder of only these, or with COMPLETE, is ours)
CAMPAIGN_FILES = ("runs", "runs.parquet", "runs.csv", "campaign.json", "report.md", "*.png",
                  rio.MARKER)

_PACKAGES = ("mmctl", "numpy", "scipy", "numba", "pin", "dask", "distributed", "pandas",
             "pyarrow", "matplotlib")


def package_versions() -> dict:
    """Versions of Python and of the packages a run depends on."""
    out = {"python": sys.version.split()[0]}
    for p in _PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    return out


class Campaign:
    """A validated campaign: ``Campaign.load(path)``; ``len(c)`` runs; ``c.run()``."""

    def __init__(self, spec: CampaignSpec):
        self.spec = spec

    @classmethod
    def load(cls, path: str | os.PathLike, *, duration: float | None = None,
             max_runs: int = MAX_RUNS, sets=()) -> "Campaign":
        """Read and validate a campaign file (every run resolved and checked; more than
        ``max_runs`` runs refused before anything is expanded; ``sets``: ``--set
        SECTION.KEY=VALUE`` options for its base scenario)."""
        return cls(load_campaign(path, duration=duration, max_runs=max_runs, sets=sets))

    @classmethod
    def from_dict(cls, raw: dict, *, path: str = "<campaign>",
                  duration: float | None = None, max_runs: int = MAX_RUNS,
                  sets=()) -> "Campaign":
        """A campaign from an already parsed TOML dict (``path`` names it in errors and
        resolves a relative ``scenario`` path)."""
        return cls(parse_campaign(raw, path=path, duration=duration, max_runs=max_runs,
                                  sets=sets))

    def __len__(self) -> int:
        return len(self.spec.runs)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def dof(self) -> int:
        """Joints per arm of the base scenario's formation."""
        return self.spec.dof

    def with_duration(self, duration: float) -> "Campaign":
        """The same campaign on another horizon (new run ids)."""
        return Campaign(parse_campaign(self.spec.raw, path=self.spec.path, duration=duration,
                                       max_runs=self.spec.max_runs, sets=self.spec.sets))

    def tasks(self, *, keep_trajectories: bool = False) -> list[Task]:
        """One :class:`~mmctl.campaign.executor.Task` per run (the resolved scenario
        dict, the horizon, the run id, the swept values as labels)."""
        base = self.spec.base
        return [Task(r.raw, {}, r.duration, r.run_id, r.values, keep_trajectories,
                     base.source, base.name) for r in self.spec.runs]

    def default_out_dir(self) -> Path:
        return Path("results") / "campaigns" / self.name

    def run(self, client=None, *, out_dir: str | os.PathLike | None = None,
            duration: float | None = None, workers: int | None = None,
            scheduler: str | None = None, security=None, keep_trajectories: bool = False,
            progress=None, plots: bool = True, force: bool = False) -> pd.DataFrame:
        """Run every run not already complete in ``out_dir`` and return the table.

        ``client``: a ``distributed.Client`` (None: an embedded LocalCluster of
        ``workers`` processes, or ``scheduler`` when given; ``workers=0``: in this
        process); ``security``: the ``distributed.security.Security`` of a ``tls://``
        ``scheduler`` (:mod:`.security`). ``duration`` overrides the horizon. ``progress``: see
        :func:`~mmctl.campaign.executor.run_tasks`. Writes the files of the module
        docstring; ``plots=False`` skips the figures. ``out_dir`` is checked first: a
        folder holding files mmctl did not write is refused unless ``force``."""
        if duration is not None:
            return self.with_duration(duration).run(
                client, out_dir=out_dir, workers=workers, scheduler=scheduler,
                security=security, keep_trajectories=keep_trajectories, progress=progress, plots=plots,
                force=force)
        t0 = time.perf_counter()
        started = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        out = check_out_dir(Path(out_dir) if out_dir is not None else self.default_out_dir(),
                            ours=CAMPAIGN_FILES, force=force)
        out = rio.begin(out)
        tasks = self.tasks(keep_trajectories=keep_trajectories)
        info = self._info(started, workers, scheduler, client)
        atomic_write_json(out / "campaign.json", info)
        results = run_tasks(tasks, client=client, workers=workers, scheduler=scheduler,
                            security=security, progress=progress, out_dir=out, label=f"sweep {self.name}")
        df = build_table(results, self.spec.columns, self.dof)
        write_table(df, out)
        wall = time.perf_counter() - t0
        figures = []
        if plots:
            from .plots import save_campaign_plots
            figures = save_campaign_plots(df, self.spec, out)
        from .report import write_report
        summary = summarize(results, wall)
        write_report(out / "report.md", self.spec, df, summary, figures, info)
        info.update(finished=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                    summary=summary, figures=[str(p.relative_to(out)) for p in figures])
        atomic_write_json(out / "campaign.json", info)
        rio.finish(out)
        self.last_summary = {**summary, "out_dir": str(out)}
        return df

    def _info(self, started: str, workers, scheduler, client) -> dict:
        where = ("client " + str(getattr(client, "scheduler", "") or "given") if client is not None
                 else f"scheduler {scheduler}" if scheduler else
                 "in-process" if workers == 0 else
                 f"LocalCluster, {workers or os.cpu_count()} worker processes")
        return {"campaign": self.spec.summary(), "versions": package_versions(),
                "started": started, "executor": where, "runs_dir": RUNS_DIR,
                "run_ids": [r.run_id for r in self.spec.runs]}


def summarize(results, wall: float) -> dict:
    """Counts (ok / stopped / failed / skipped), wall time, mean task wall."""
    ok = sum(1 for r in results if r.get("ok"))
    stopped = sum(1 for r in results if r.get("complete") is not False and not r.get("ok"))
    failed = sum(1 for r in results if r.get("complete") is False)
    skipped = sum(1 for r in results if r.get("skipped"))
    walls = [r["wall_time_s"] for r in results if not r.get("skipped")
             and isinstance(r.get("wall_time_s"), (int, float))]
    return {"runs": len(results), "ok": ok, "stopped": stopped, "failed": failed,
            "skipped": skipped, "ran": len(results) - skipped, "wall_time_s": wall,
            "mean_task_wall_s": (sum(walls) / len(walls)) if walls else None}
