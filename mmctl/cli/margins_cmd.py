"""``mmctl margins SCENARIO``: how much delay, loss, message period, encoder coarseness
and position noise the scenario's controller takes before it misses its tracking target
(issue 20; :mod:`mmctl.campaign.margins`, ``docs/networks.md``, "Margins")."""
from __future__ import annotations

import contextlib
import dataclasses
import datetime as _dt
import os
import platform
import sys
import time
from pathlib import Path

from .._checks import MAX_WORKERS, shown
from .._io import atomic_write_json, check_out_dir, dumps_json
from ..errors import ParameterError
from . import (add_scheduler_options, add_set_option, check_scheduler, command,
               finite_number, scenario_help)

#: what a margins folder holds (a folder of only these, or with COMPLETE, is ours)
MARGINS_FILES = ("runs", "margins.json", "margins.md", "margins.png", "COMPLETE")
#: the most bisection steps one axis may take
MAX_STEPS = 30


def add_parser(sub) -> None:
    from ..campaign.margins import AXES, DEFAULT_STEPS
    p = command(
        sub, "margins", help="the largest delay, loss, period, encoder step, noise still on target",
        description="For each impairment axis alone (delay: [network] delay; loss: a "
                    "Bernoulli [network] loss rate; period: [network] period, a whole "
                    "multiple of dt; encoder: [sensors] counts_per_rev = 2^bits, the margin "
                    "being the fewest bits; noise: [sensors] q_noise with q̇ measured), find "
                    "by bisection the largest level at which a run still meets the target: "
                    "status ok, no QPPC envelope violation and max |q - q_L| after Ta below "
                    "--target. One more run tries a realistic combination (10 ms delay, 2 ms "
                    "jitter, 5 % loss, 100 Hz messages, 2^17 counts, q̇ differentiated at "
                    "50 Hz). The axes run in parallel on Dask, one run per axis per round. "
                    "Writes margins.json, margins.md, margins.png and runs/ into DIR "
                    "(default results/<name>-margins/); running it again reuses the runs "
                    "already complete.",
        examples=["mmctl margins any-arm",
                  "mmctl margins paper --target 0.06 --axes delay,loss",
                  "mmctl margins my.toml --range delay=0:0.05 --steps 8 --json"])
    p.add_argument("scenario", metavar="SCENARIO", help=scenario_help(None))
    p.add_argument("--axes", default=",".join(AXES), metavar="AXES",
                   help=f"comma-separated axes, among {', '.join(AXES)} (default: all)")
    p.add_argument("--target", type=finite_number, metavar="RAD",
                   help="the bound on max |q - q_L| after Ta (default 0.05 for a formation "
                        "of the paper's Table-2 arms, else 0.02)")
    p.add_argument("--range", action="append", default=[], metavar="AXIS=LO:HI",
                   dest="ranges",
                   help="one axis' search range in its unit (repeatable; defaults: delay=0:0.2 "
                        "s, loss=0:1, period=dt:0.2 s, encoder=4:24 bits, noise=0:0.05 rad)")
    p.add_argument("--steps", type=int, default=DEFAULT_STEPS, metavar="N",
                   help=f"bisection steps per axis after its two ends (default "
                        f"{DEFAULT_STEPS}: the margin to 1/{2 ** DEFAULT_STEPS} of the range; "
                        f"whole-number axes stop when the bracket is one apart)")
    p.add_argument("--duration", type=finite_number, metavar="S",
                   help="simulated seconds per run (default: the scenario's; must exceed Ta)")
    add_set_option(p)
    p.add_argument("--out", metavar="DIR", help="result folder (default results/<name>-margins/)")
    add_scheduler_options(p, "start an embedded LocalCluster")
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes of the embedded cluster (default: one per core; "
                        "0: run in this process)")
    p.add_argument("--force", action="store_true",
                   help="write into DIR even if it holds files mmctl did not write")
    p.add_argument("--quiet", action="store_true", help="no progress lines and no summary")
    p.add_argument("--json", action="store_true",
                   help="print the result as one JSON object (margins.json's content)")
    p.set_defaults(func=run)


def parse_axes(text: str) -> list[str]:
    """``--axes`` as a list: known names, none empty, none twice."""
    from ..campaign.margins import AXES
    names = [a.strip() for a in text.split(",")]
    for k, a in enumerate(names, start=1):
        if not a:
            raise ParameterError(f"--axes {shown(text)}: axis {k} is empty (give "
                                 f"comma-separated names among {', '.join(AXES)})")
        if a not in AXES:
            raise ParameterError(f"--axes {shown(text)}: axis {k} ({shown(a)}) is unknown "
                                 f"(known: {', '.join(AXES)})")
        if names.index(a) != k - 1:
            raise ParameterError(f"--axes {shown(text)}: axis {k} ({a}) repeats axis "
                                 f"{names.index(a) + 1}")
    return names


def _check_options(args) -> tuple[list[str], dict]:
    from ..campaign.margins import parse_range
    if args.target is not None and not args.target > 0:
        raise ParameterError(f"--target {args.target:g}: must be > 0 (rad)")
    if not 0 <= args.steps <= MAX_STEPS:
        raise ParameterError(f"--steps {args.steps}: must be in 0..{MAX_STEPS}")
    if args.workers is not None and not 0 <= args.workers <= MAX_WORKERS:
        raise ParameterError(f"--workers {args.workers}: must be in 0..{MAX_WORKERS}")
    if args.workers is not None and args.scheduler:
        raise ParameterError("--workers sizes the embedded cluster; with --scheduler the "
                             "cluster's own workers run the search")
    if args.duration is not None and not args.duration > 0:
        raise ParameterError(f"--duration {args.duration:g}: must be > 0 (s)")
    names = parse_axes(args.axes)
    ranges: dict = {}
    for text in args.ranges:
        name, rng = parse_range(text)
        if name not in names:
            raise ParameterError(f"--range {text!r}: axis {name} is not among --axes "
                                 f"{args.axes}")
        if name in ranges:
            raise ParameterError(f"--range {text!r}: a second range for {name}")
        ranges[name] = rng
    return names, ranges


def run(args) -> int:
    from ..campaign import margins as mg
    from ..campaign.executor import cluster_client, run_tasks
    from ..campaign.margins_report import margin_text, save_figure, write_markdown
    from ..campaign.runner import package_versions
    from ..sim import results as rio
    from ..sim.scenario import horizon_steps, load_scenario
    names, ranges = _check_options(args)
    scen = load_scenario(args.scenario, sets=args.sets)   # bad file / --set: one line, exit 2
    dt = float(scen.simulation.dt)
    axes = [mg.axis(n, dt, ranges.get(n)) for n in names]
    if args.duration is not None:
        if not args.duration > scen.qppc.Ta:
            raise ParameterError(f"--duration {args.duration:g}: must exceed Ta = "
                                 f"{scen.qppc.Ta:g} s (the target is measured after Ta)")
        horizon_steps(scen, args.duration)
    target, rule = ((args.target, "--target") if args.target is not None
                    else mg.default_target(scen))
    out = check_out_dir(args.out if args.out is not None else
                        Path("results") / f"{scen.name}-margins",
                        ours=MARGINS_FILES, force=args.force)
    search = mg.MarginSearch(scen, axes, target=target, duration=args.duration,
                             steps=args.steps, target_rule=rule)   # every kind of run checked
    security = check_scheduler(args)
    where = (args.scheduler if args.scheduler else "one process (no Dask)" if args.workers == 0
             else f"an embedded LocalCluster ({args.workers or os.cpu_count()} workers)")
    say = (lambda line: None) if args.quiet else (lambda line: print(line, file=sys.stderr))
    say(f"margins of {scen.name}: axes {', '.join(names)}, target {target:g} rad "
        f"({rule}), runs of {args.duration or scen.simulation.duration:g} s, on {where}")

    def progress(rnd: int, lines: list[str]) -> None:
        for line in lines:
            say(f"  round {rnd}: {line}")

    t0 = time.perf_counter()
    started = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    meta = {"date": started, "set": list(args.sets), "executor": where,
            "machine": f"{platform.node()} ({os.cpu_count()} cores, {platform.machine()})",
            "versions": package_versions()}
    with contextlib.ExitStack() as stack:
        client = None

        def run_batch(batch):
            nonlocal client
            if args.workers == 0 and not args.scheduler:
                return run_tasks(batch, workers=0, out_dir=out, progress=False)
            if client is None:                 # started after every check passed
                client = stack.enter_context(cluster_client(
                    workers=args.workers, scheduler=args.scheduler, security=security))
            return run_tasks(batch, client=client, out_dir=out, progress=False)

        rio.begin(out)
        res = search.run(run_batch, progress=progress, meta=meta)
    wall = time.perf_counter() - t0
    res = dataclasses.replace(res, meta={**res.meta, "wall_s": round(wall, 1)})
    atomic_write_json(out / "margins.json", res.to_json())
    save_figure(res, out / "margins.png")
    write_markdown(res, out / "margins.md")
    rio.finish(out)
    if args.json:
        print(dumps_json(res.to_json(), indent=None))
    elif not args.quiet:
        for a in res.axes:
            unit = "" if a.margin is None else a.unit
            print(f"{a.axis:8s} margin {margin_text(a):>10s} {unit:5s} ({a.runs} runs)"
                  + (f"  {a.note}" if a.status != "ok" else ""))
        r = res.realistic
        err = "n/a" if r.error is None else f"{r.error:.4g}"
        verdict = "meets" if r.meets else "misses"
        print(f"realistic: max |q - q_L| after Ta = {err} rad, status {r.status}: {verdict} "
              f"the target ({wall:.1f} s); {out / 'margins.md'}")
    failed = [p.status for a in res.axes for p in a.points if not p.ideal]
    failed = [s for s in failed + [res.ideal.status, res.realistic.status]
              if s.startswith("failed")]
    if failed:
        print(f"mmctl margins: {len(failed)} run(s) FAILED (no result, counted as a miss; "
              f"rerun the same command to retry them): {failed[0][:200]}", file=sys.stderr)
        return 1
    return 0

