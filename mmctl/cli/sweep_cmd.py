"""``mmctl sweep CAMPAIGN.toml``: a parameter sweep / Monte-Carlo / fault campaign on Dask."""
from __future__ import annotations

import math
import os
import sys

from .._checks import MAX_RUNS, MAX_WORKERS
from .._io import check_out_dir
from ..errors import ParameterError
from . import add_scheduler_options, add_set_option, check_scheduler, command, scenario_help


def add_parser(sub) -> None:
    p = command(
        sub, "sweep", help="run a campaign: a scenario over parameter grids, random draws, faults",
        description="Expand CAMPAIGN.toml (a base scenario plus the values to sweep, "
                    "docs/campaigns.md), check every run before starting, run them on an "
                    "embedded Dask cluster (or an existing scheduler) and write runs.parquet, "
                    "runs.csv, campaign.json, runs/<id>/metrics.json, plots and report.md "
                    "into DIR (default results/campaigns/<name>/). Running the same command "
                    "again skips the runs already complete. --set changes the base "
                    "scenario (" + scenario_help(None) + ") before the sweep.",
        examples=["mmctl sweep my-campaign.toml",
                  "mmctl sweep my-campaign.toml --set qppc.Ta=10 --duration 30",
                  "mmctl sweep my-campaign.toml --scheduler tcp://HOST:8786   # more machines"])
    p.add_argument("campaign", metavar="CAMPAIGN.toml", help="the campaign file")
    add_set_option(p)
    p.add_argument("--out", metavar="DIR",
                   help="result folder (default results/campaigns/<name>/)")
    add_scheduler_options(p, "start an embedded LocalCluster")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the embedded cluster (default: one per core; "
                        "0: run in this process)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated seconds per run (default: the campaign's, else the scenario's)")
    p.add_argument("--keep-trajectories", action="store_true",
                   help="also save each run's trajectory.npz")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--force", action="store_true",
                   help="write into DIR even if it holds files mmctl did not write")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.add_argument("--max-runs", type=int, default=MAX_RUNS, metavar="N",
                   help=f"refuse a campaign of more than N runs before expanding it "
                        f"(default {MAX_RUNS:,})")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ParameterError(f"--duration must be a finite number > 0, got {args.duration}")
    if args.max_runs < 1:
        raise ParameterError(f"--max-runs must be an integer >= 1, got {args.max_runs}")
    if args.workers is not None and not 0 <= args.workers <= MAX_WORKERS:
        raise ParameterError(f"--workers must be in 0..{MAX_WORKERS}, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise ParameterError("--workers sizes the embedded cluster; with --scheduler the "
                             "cluster's own workers run the campaign")
    security = check_scheduler(args)
    from ..campaign import Campaign
    from ..campaign.runner import CAMPAIGN_FILES
    camp = Campaign.load(args.campaign, duration=args.duration, max_runs=args.max_runs,
                         sets=args.sets)
    check_out_dir(args.out if args.out is not None else camp.default_out_dir(),
                  ours=CAMPAIGN_FILES, force=args.force)
    where = (args.scheduler if args.scheduler else "one process (no Dask)" if args.workers == 0 else
             f"an embedded LocalCluster ({args.workers or os.cpu_count()} workers)")
    if not args.quiet:
        print(f"campaign {camp.name}: {len(camp)} runs of {camp.spec.duration:g} s "
              f"({' x '.join(str(len(a.points)) for a in camp.spec.axes) or '1'}), on "
              f"{where}", file=sys.stderr)
    df = camp.run(out_dir=args.out, workers=args.workers, scheduler=args.scheduler,
                  security=security,
                  keep_trajectories=args.keep_trajectories,
                  progress=False if args.quiet else None, plots=not args.no_plots,
                  force=args.force)
    s = camp.last_summary
    if not args.quiet:
        print(f"campaign {camp.name}: {s['runs']} runs: {s['ok']} ok, {s['stopped']} stopped, "
              f"{s['failed']} failed ({s['skipped']} already complete, {s['ran']} run now) in "
              f"{s['wall_time_s']:.1f} s wall")
        ok = df[df["ok"]]
        iae = [c for c in df.columns if c.startswith("IAE_j")]
        if len(ok) and iae:
            best = ok.loc[ok[iae].sum(axis=1).idxmin()]
            shown = ", ".join(f"{c} = {best[c]}" for c in camp.spec.columns)
            print(f"  lowest IAE (Σ joints {ok[iae].sum(axis=1).min():.4g}): run {best['run_id']}"
                  + (f" ({shown})" if shown else ""))
        print(f"  results: {s['out_dir']} (runs.parquet, runs.csv, report.md)")
    if s["failed"]:
        print(f"mmctl sweep: {s['failed']} run(s) FAILED (no result; rerun the same command "
              f"to retry them): see runs.csv", file=sys.stderr)
        return 1
    return 0
