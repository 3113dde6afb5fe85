"""Run many independent simulations on Dask distributed: the one pool of mmctl.

:func:`run_tasks` is the executor every multi-run command uses (``mmctl sweep``; the
comparative study can use it with its own worker function)::

    results = run_tasks([Task("paper", {"learner": {"lam": 5.0}}, 30.0), ...],
                        client=None, workers=None, progress=None, out_dir=None)

* ``tasks``: :class:`Task` objects, or ``(scenario, overrides, duration)`` tuples, where
  ``scenario`` is a built-in name, a TOML path or a parsed scenario dict and
  ``overrides`` is ``{section: {key: value}}`` (:meth:`Scenario.with_overrides`).
* ``client``: a ``distributed.Client`` to submit to; ``None`` starts an embedded
  ``LocalCluster`` (``workers`` processes, default one per core, one thread each) for
  the call, or connects to ``scheduler="tcp://HOST:8786"`` when given (with
  ``security``, a ``distributed.security.Security`` for a ``tls://`` address:
  :mod:`.security`). ``workers=0`` runs the tasks in this process, one after the
  other (no Dask).
* ``fn``: the worker function, ``fn(task) -> dict`` (picklable, importable by the
  workers); default :func:`run_task`. With another ``fn`` the tasks are passed to it
  as they are and ``out_dir`` must be None.
* ``out_dir``: write each finished run into ``out_dir/runs/<run_id>/`` (``run.json``,
  ``meta.json``, ``metrics.json``, ``trajectory.npz`` if the task keeps trajectories,
  ``COMPLETE`` last) as it arrives, and skip runs whose folder is already complete:
  an interrupted campaign resumes where it stopped.
* ``progress``: ``None`` draws a bar on a terminal only, ``True``/``False`` force it, a
  callable ``progress(done, total, result)`` is called as each run finishes instead.
* ``raise_errors``: re-raise a task that failed for good instead of returning a
  ``failed`` result (what a caller that treats a failure as a bug wants).
* ``retries``: Dask retries of a task that raised; a task whose worker died is
  rescheduled on another worker by the scheduler itself (``distributed.scheduler.
  allowed-failures``, 3 by default), so at most the runs in flight are redone.

Returns one result per task, in task order: with the default ``fn``, a dict
(:func:`run_task`): ``run_id``,
``status`` (``"ok"``, the engine's reason for a stop, or ``"failed: ..."`` when no
result came back), ``ok``, ``complete`` (a result to keep), ``metrics``
(``compute_metrics``), ``meta``, ``labels`` (the task's), ``wall_time_s`` (the task on
its worker), ``sim_wall_time_s``, ``worker``, ``started``/``finished`` (epoch s),
``warm_up_s`` and ``skipped`` (True when read back from ``out_dir``).

Numba: the kernels are compiled with ``cache=True`` (on disk), and every worker
process warms up once (:class:`WarmUp`, a worker plugin: a few steps of the base
scenario load the cached machine code) before its first task, never per task.
"""
from __future__ import annotations

import contextlib
import copy
import json
import os
import re
import socket
import threading
import time
import uuid
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._io import staged_dir
from ..analysis.metrics import compute_metrics, write_metrics_json
from ..errors import MmctlError, ParameterError
from ..sim import results as rio
from .spec import run_id_of

__all__ = ["Task", "as_task", "run_task", "run_tasks", "warm_up", "WarmUp", "cluster_client",
           "load_run_folder", "RUNS_DIR"]

#: sub-folder of ``out_dir`` holding one folder per run
RUNS_DIR = "runs"


@dataclass(frozen=True)
class Task:
    """One run: a scenario (built-in name, TOML path or parsed dict), overrides
    ``{section: {key: value}}`` merged into it, the horizon (None: the scenario's).

    ``run_id``: the content address (default: :func:`~mmctl.campaign.spec.run_id_of`
    of the resolved scenario dict and horizon); ``labels``: returned with the result
    and written to ``run.json`` (the campaign puts the swept values there);
    ``keep_trajectories``: also return (and save) the logged trajectory."""
    scenario: str | dict
    overrides: Mapping = field(default_factory=dict)
    duration: float | None = None
    run_id: str | None = None
    labels: Mapping = field(default_factory=dict)
    keep_trajectories: bool = False
    source: str = "<campaign>"
    name: str | None = None

    def resolved(self) -> dict:
        """The scenario dict with the overrides merged (what the run id hashes)."""
        if isinstance(self.scenario, dict) and not self.overrides:
            return copy.deepcopy(self.scenario)
        return copy.deepcopy(self.scenario_object().raw)

    def scenario_object(self):
        """The validated :class:`~mmctl.sim.scenario.Scenario` of this task."""
        from ..sim.scenario import load_scenario, scenario_from_dict
        if isinstance(self.scenario, dict):
            base = scenario_from_dict(self.scenario, source=self.source, name=self.name)
        else:
            base = load_scenario(self.scenario)
        return base.with_overrides(dict(self.overrides)) if self.overrides else base

    def horizon(self) -> float:
        if self.duration is not None:
            return float(self.duration)
        return float(self.scenario_object().simulation.duration)

    def with_id(self) -> "Task":
        """This task with its ``run_id`` (and horizon) filled in."""
        if self.run_id is not None and self.duration is not None:
            return self
        T = self.horizon()
        rid = self.run_id or run_id_of(self.resolved(), T)
        return Task(self.scenario, self.overrides, T, rid, self.labels, self.keep_trajectories,
                    self.source, self.name)


def as_task(t: Any) -> Task:
    """A :class:`Task` from a Task, a ``(scenario, overrides, duration)`` tuple or a
    dict of Task fields, with its run id filled in."""
    if isinstance(t, Task):
        return t.with_id()
    if isinstance(t, (tuple, list)) and 1 <= len(t) <= 3:
        return Task(*t).with_id()
    if isinstance(t, Mapping):
        return Task(**t).with_id()
    raise ParameterError(f"a task must be a Task or (scenario, overrides, duration), got {t!r}")


# --------------------------------------------------------------------------- worker side
_WARM_LOCK = threading.Lock()
_WARM: dict[str, float] = {}


def warm_up(scenario: str | dict | None = None) -> float:
    """Load the cached numba kernels into this process once (a few steps of
    ``scenario``, default the paper's); returns the seconds it took (0 if already
    warm)."""
    with _WARM_LOCK:
        if "done" in _WARM:
            return 0.0
        t0 = time.perf_counter()
        from ..sim.engine import simulate
        from ..sim.scenario import load_scenario, scenario_from_dict
        try:
            scen = scenario_from_dict(scenario, source="<warm-up>") if isinstance(scenario, dict) \
                else load_scenario(scenario or "paper")
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore", RuntimeWarning)
                simulate(scen, duration=5 * scen.simulation.dt, progress=False)
        except MmctlError:  # a scenario that cannot start: its own task will say why
            pass
        _WARM["done"] = time.perf_counter() - t0
        return _WARM["done"]


try:  # the plugin base class only exists with distributed installed
    from distributed import WorkerPlugin as _WorkerPlugin
except ImportError:  # pragma: no cover
    _WorkerPlugin = object


class WarmUp(_WorkerPlugin):
    """Worker plugin: :func:`warm_up` once per worker process, off the event loop,
    when the worker starts (or joins later, e.g. a restarted one)."""
    name = "mmctl-warm-up"

    def __init__(self, scenario: str | dict | None = None):
        self.scenario = scenario

    async def setup(self, worker):
        import asyncio
        await asyncio.get_running_loop().run_in_executor(None, warm_up, self.scenario)


def run_task(task: Task) -> dict:
    """Worker function: build the scenario, simulate, compute its metrics. A run that
    stops (blow-up, domain error) is a result with its status; an error mmctl raises
    on purpose is a result with ``complete = False``; anything else raises (and Dask
    retries it)."""
    warm_s = warm_up(task.scenario if isinstance(task.scenario, dict) else None)
    started = time.time()
    t0 = time.perf_counter()
    base = {"run_id": task.run_id, "labels": dict(task.labels), "worker": _worker_name(),
            "started": started, "warm_up_s": warm_s, "skipped": False}
    from ..sim.engine import simulate
    try:
        scen = task.scenario_object()
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            # a diverging run overflows before the engine stops it; its status says so
            warnings.simplefilter("ignore", RuntimeWarning)
            res = simulate(scen, duration=task.duration, progress=False)
            metrics = res.metrics or compute_metrics(res.traj, res.meta, Ta=scen.qppc.Ta,
                                                     integrals=res.integrals)
    except MmctlError as exc:
        return {**base, "status": f"failed: {exc}", "ok": False, "complete": False,
                "metrics": None, "meta": None, "traj": None, "sim_wall_time_s": None,
                "finished": time.time(), "wall_time_s": time.perf_counter() - t0}
    return {**base, "status": res.status, "ok": res.ok, "complete": True, "metrics": metrics,
            "meta": res.meta, "traj": res.traj if task.keep_trajectories else None,
            "sim_wall_time_s": res.wall_time_s, "finished": time.time(),
            "wall_time_s": time.perf_counter() - t0}


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


# --------------------------------------------------------------------------- run folders
#: the files of a run folder (``_io.check_out_dir``: a folder holding only these is ours)
RUN_FOLDER_FILES = ("run.json", "meta.json", "metrics.json", "trajectory.npz", "scenario.toml",
                    rio.MARKER)


def write_run_folder(folder: Path, result: Mapping, task: Task) -> None:
    """One run's folder as one unit (:func:`mmctl._io.staged_dir`: written beside it,
    ``COMPLETE`` last, swapped in by renames), so a folder holding ``COMPLETE`` holds
    exactly this run's files; ``scenario.toml`` is the run's fully resolved scenario
    (:mod:`mmctl.sim.scenario_dump`), ``meta.json`` carries the versions."""
    from ..sim.scenario_dump import dump_scenario, provenance
    with staged_dir(folder, ours=RUN_FOLDER_FILES) as tmp:
        if result.get("traj") is not None:
            rio.atomic_save_npz(tmp / "trajectory.npz", result["traj"])
        if result.get("meta") is not None:
            rio.atomic_write_json(tmp / "meta.json", {**result["meta"], **provenance()})
        if result.get("complete"):              # the fully resolved scenario of the run
            rio.atomic_write_text(tmp / "scenario.toml", dump_scenario(
                task.scenario_object(), duration=task.horizon()))
        write_metrics_json(tmp / "metrics.json", result["metrics"])
        info = {k: v for k, v in result.items() if k not in ("metrics", "meta", "traj")}
        info.update(duration=task.duration, scenario=task.resolved(),
                    trajectories=result.get("traj") is not None)
        rio.atomic_write_json(tmp / "run.json", info)


def load_run_folder(folder: Path, *, need_trajectory: bool = False) -> dict | None:
    """The result stored in a complete run folder, or None if there is none (no
    COMPLETE marker, unreadable, or no trajectory when one is needed)."""
    folder = Path(folder)
    if not rio.is_complete(folder) or (need_trajectory and not (folder / "trajectory.npz").is_file()):
        return None
    try:
        info = json.loads((folder / "run.json").read_text(encoding="utf-8"))
        metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))
        meta_p = folder / "meta.json"
        meta = json.loads(meta_p.read_text(encoding="utf-8")) if meta_p.is_file() else None
    except (OSError, ValueError):
        return None
    info.pop("scenario", None)
    info.pop("duration", None)
    info.pop("trajectories", None)
    return {**info, "metrics": metrics, "meta": meta, "traj": None, "skipped": True}


# --------------------------------------------------------------------------- clusters
#: embedded workers: no statistical profiler sampling the running simulation every 10 ms
_WORKER_CONFIG = {"distributed.worker.profile.enabled": False}


@contextlib.contextmanager
def cluster_client(client=None, *, workers: int | None = None, scheduler: str | None = None,
                   security=None):
    """A ``distributed.Client``: ``client`` itself if given (left open), one connected
    to ``scheduler`` (with ``security``: a ``distributed.security.Security``, None for
    Dask's configured defaults), or one on a new embedded ``LocalCluster`` of
    ``workers`` processes (default ``os.cpu_count()``) with one thread each and no
    dashboard, on 127.0.0.1; what this opens it closes."""
    if client is not None:
        yield client
        return
    import logging

    import dask
    from distributed import Client, LocalCluster
    if scheduler is not None:
        try:
            c = Client(scheduler, timeout="20s", security=security)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            raise ParameterError(_connect_error(scheduler, exc)) from None
        try:
            yield c
        finally:
            c.close()
        return
    n = workers if workers is not None else (os.cpu_count() or 1)
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ParameterError(f"workers must be an integer >= 1, got {workers!r}")
    with warnings.catch_warnings(), dask.config.set(_WORKER_CONFIG):
        # "port 8787 in use": the scheduler's HTTP server moves to a free port, harmless
        warnings.filterwarnings("ignore", message="Port .* is already in use")
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    try:
        c = Client(cluster)
        try:
            yield c
        finally:
            c.close()
    finally:
        cluster.close()


def _connect_error(scheduler: str, exc: BaseException) -> str:
    """One line for a failed connection; a refused TLS handshake says so."""
    text = " ".join(str(exc).split())
    if "SSL" in text or "TLS expects" in text:
        m = re.search(r"\bSSL\w*Error\b", text)     # SSLError, SSLEOFError, ...
        reason = text[m.start():] if m else text
        return (f"the Dask scheduler {scheduler!r} refused the TLS connection ({reason}): "
                f"the client's certificate (--security FILE, or Dask's TLS settings) must "
                f"be signed by the cluster's CA")
    return f"cannot reach the Dask scheduler {scheduler!r}: {type(exc).__name__}: {text}"


def _register_warm_up(client, scenario) -> None:
    plugin = WarmUp(scenario)
    register = getattr(client, "register_plugin", None) or client.register_worker_plugin
    register(plugin, name=WarmUp.name)


# --------------------------------------------------------------------------- executor
def run_tasks(tasks: Sequence, *, client=None, workers: int | None = None,
              scheduler: str | None = None, security=None,
              progress: bool | Callable | None = None,
              out_dir: str | os.PathLike | None = None, fn: Callable | None = None,
              retries: int = 2, label: str = "runs", raise_errors: bool = False) -> list[dict]:
    """Run ``tasks`` and return their results in order (module docstring).
    ``raise_errors``: re-raise the first task that fails for good (after cancelling the
    others) instead of returning it as a ``failed`` result. ``security``: the
    ``distributed.security.Security`` of a ``tls://`` ``scheduler`` (:mod:`.security`)."""
    if fn is not None and out_dir is not None:
        raise ParameterError("run_tasks: out_dir only works with the default worker function")
    items = [as_task(t) for t in tasks] if fn is None else list(tasks)
    fn = fn or run_task
    results: list[dict | None] = [None] * len(items)
    out = Path(out_dir) if out_dir is not None else None
    todo = []
    for i, t in enumerate(items):
        if out is not None:
            got = load_run_folder(out / RUNS_DIR / t.run_id, need_trajectory=t.keep_trajectories)
            if got is not None:
                got["labels"] = dict(t.labels)
                results[i] = got
                continue
        todo.append(i)
    report = _Reporter(len(todo), progress, label)

    def finish(i: int, r: dict) -> None:
        if out is not None and r.get("complete"):
            write_run_folder(out / RUNS_DIR / items[i].run_id, r, items[i])
        if isinstance(r, Mapping):
            r = dict(r)
            if out is not None:
                r.pop("traj", None)          # saved; do not keep every trajectory in memory
        results[i] = r
        report.done(r)

    try:
        if todo and workers == 0 and client is None and scheduler is None:
            for i in todo:
                try:
                    r = fn(items[i])
                except Exception as exc:
                    if raise_errors:
                        raise
                    r = _failed(items[i], exc)
                finish(i, r)
        elif todo:
            _run_on_dask(items, todo, fn, finish, client=client, workers=workers,
                         scheduler=scheduler, security=security, retries=retries,
                         raise_errors=raise_errors)
    finally:
        report.close()
    return results  # type: ignore[return-value]


def _run_on_dask(items, todo, fn, finish, *, client, workers, scheduler, security, retries,
                 raise_errors) -> None:
    from distributed import as_completed
    first = items[todo[0]]
    warm_scenario = first.scenario if isinstance(first, Task) else None
    if isinstance(warm_scenario, dict) and first.overrides:
        warm_scenario = first.resolved()
    with cluster_client(client, workers=workers, scheduler=scheduler, security=security) as c:
        _register_warm_up(c, warm_scenario)
        token = uuid.uuid4().hex[:8]
        futures = {}
        for i in todo:
            rid = getattr(items[i], "run_id", None) or str(i)
            fut = c.submit(fn, items[i], key=f"mmctl-run-{rid}-{token}-{i}", pure=False,
                           retries=retries)
            futures[fut] = i
        try:
            # on this client's loop: by default as_completed takes default_client(), which
            # is whichever client a caller has entered (`with Client(...)`), not c
            for fut in as_completed(list(futures), loop=c.loop):
                i = futures[fut]
                finish(i, _result_of(fut, items[i], raise_errors=raise_errors))
                fut.release()
        except BaseException:
            c.cancel(list(futures), force=True)
            raise


def _result_of(fut, task, attempts: int = 6, *, raise_errors: bool = False) -> dict:
    """The result of a finished future. An error of the task itself (it raised on
    every retry, or the workers running it kept dying: ``KilledWorker``) gives a
    ``failed`` result; an error fetching a result that exists (its worker died just
    after it finished: the scheduler recomputes it) is retried."""
    for attempt in range(attempts):
        try:
            return fut.result()
        except Exception as exc:
            if fut.status == "error" or attempt == attempts - 1:
                if raise_errors:
                    raise
                return _failed(task, exc)
            time.sleep(0.5 * (attempt + 1))
    raise AssertionError("unreachable")  # pragma: no cover


def _failed(task, exc: BaseException) -> dict:
    return {"run_id": getattr(task, "run_id", None), "labels": dict(getattr(task, "labels", {})),
            "status": f"failed: {type(exc).__name__}: {exc}".split("\n")[0], "ok": False,
            "complete": False, "metrics": None, "meta": None, "traj": None,
            "sim_wall_time_s": None, "wall_time_s": None, "worker": None, "started": None,
            "finished": None, "warm_up_s": None, "skipped": False}


class _Reporter:
    """Progress: a bar on a terminal (counts of ok / stopped / failed runs), or a
    callback per finished run."""

    def __init__(self, total: int, progress, label: str):
        from ..sim.progress import Progress
        self.total, self.k, self.label = total, 0, label
        self.counts = {"ok": 0, "stopped": 0, "failed": 0}
        self.callback = progress if callable(progress) else None
        self.bar = None
        if self.callback is None and total:
            self.bar = Progress(total, enabled=progress, label=label)

    def done(self, r) -> None:
        self.k += 1
        info = r if isinstance(r, Mapping) else {"ok": True}   # a custom fn's result: ok
        kind = "ok" if info.get("ok") else ("stopped" if info.get("complete", True) else "failed")
        self.counts[kind] += 1
        if self.callback is not None:
            self.callback(self.k, self.total, r)
        elif self.bar is not None:
            c = self.counts
            self.bar.label = (f"{self.label} {self.k}/{self.total} ({c['ok']} ok, "
                              f"{c['stopped']} stopped, {c['failed']} failed)")
            self.bar.update(self.k)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
