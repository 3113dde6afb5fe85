"""Campaigns on Dask: the table against direct runs (the oracle), resume, a diverged run,
the CLI, an external scheduler with two real worker processes, and a killed worker.

Every cluster here is started by the test and torn down by it (the embedded
LocalCluster through its context; the external scheduler and workers are subprocesses
terminated in the fixture's finally)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

distributed = pytest.importorskip("distributed")

from mmctl.analysis.metrics import compute_metrics  # noqa: E402
from mmctl.campaign import Campaign, Task, run_tasks  # noqa: E402
from mmctl.campaign.table import metric_columns  # noqa: E402
from mmctl.cli import main  # noqa: E402
from mmctl.sim.engine import simulate  # noqa: E402
from mmctl.sim.scenario import load_scenario, scenario_from_dict  # noqa: E402

SWEEP = """
scenario = "paper"
duration = 1.0
seed = 5
[[axis]]
kind = "grid"
key = "learner.lam"
values = [5.0, 20.0]
[[axis]]
kind = "random"
key = "initial.q"
distribution = "uniform"
low = [1.5, 1.5]
high = [2.5, 2.5]
samples = 2
"""
#: one run of this blows up within 10 ms (Case 1 on the raw error, docs/reproduction.md)
DIVERGING = """
scenario = "paper"
duration = 0.5
[[axis]]
kind = "grid"
key = "surface.kind"
values = ["agitsmc", "case1"]
[[axis]]
kind = "grid"
key = "surface.case1.error"
values = ["raw"]
"""
VOLATILE = ["wall_time_s", "sim_wall_time_s", "worker"]


def write(tmp_path: Path, text: str, name: str = "camp.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.fixture(scope="module")
def client():
    import warnings

    from distributed import Client, LocalCluster
    with warnings.catch_warnings():   # "port 8787 in use": its HTTP server moves, harmless
        warnings.filterwarnings("ignore", message="Port .* is already in use")
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None)
    with cluster, Client(cluster) as c:
        yield c


def oracle_row(raw: dict, duration: float) -> dict:
    """The measures of one run computed directly: simulate + compute_metrics."""
    scen = scenario_from_dict(raw)
    with np.errstate(all="ignore"):
        res = simulate(scen, duration=duration, progress=False)
        m = compute_metrics(res.traj, res.meta, Ta=scen.qppc.Ta, integrals=res.integrals)
    return {"status": res.status, "m": m}


def assert_same_integrals(m: dict, ref: dict) -> None:
    assert set(m["per_joint"]) == set(ref["per_joint"])
    for key, ref_v in ref["per_joint"].items():
        assert m["per_joint"][key] == pytest.approx(ref_v, rel=1e-12), key


@pytest.fixture(scope="module")
def embedded_sweep(tmp_path_factory, client):
    """SWEEP run once on the embedded cluster, figures included: (campaign, folder,
    table). The oracle test checks it row by row and resumes it in its folder; the
    external-scheduler test compares its own table with this one."""
    d = tmp_path_factory.mktemp("sweep")
    camp = Campaign.load(write(d, SWEEP))
    out = d / "out"
    return camp, out, camp.run(client, out_dir=out, progress=False)


def test_sweep_rows_equal_direct_runs(embedded_sweep, client):
    camp, out, df = embedded_sweep
    assert len(df) == len(camp) == 4
    assert list(df.columns[:6]) == ["run_id", "learner.lam", "initial.q[0]", "initial.q[1]",
                                    "initial.q#draw", "status"]
    for plan in camp.spec.runs:
        row = df[df.run_id == plan.run_id].iloc[0]
        o = oracle_row(plan.raw, 1.0)
        assert row["status"] == o["status"] == "ok"
        assert row["learner.lam"] == plan.values["learner.lam"]
        for j in range(2):
            for key in ("IAE", "ITAE", "ISV"):
                assert row[f"{key}_j{j + 1}"] == pytest.approx(o["m"]["per_joint"][key][j],
                                                               rel=1e-12)
        assert row["peak_abs_tau"] == pytest.approx(o["m"]["peak_abs_tau"]["overall"], rel=1e-12)
        # and the run folder's metrics.json is the same object
        saved = json.loads((out / "runs" / plan.run_id / "metrics.json").read_text())
        assert_same_integrals(saved, o["m"])
        assert (out / "runs" / plan.run_id / "COMPLETE").is_file()
        assert not (out / "runs" / plan.run_id / "trajectory.npz").exists()
        # the numba kernels were loaded once per worker (the WarmUp plugin), not per task:
        # no task paid a warm-up, and the engine found its kernels ready (a load from the
        # disk cache takes ~0.2 s, a compile ~10 s; a warm call well under 0.1 s)
        info = json.loads((out / "runs" / plan.run_id / "run.json").read_text())
        meta = json.loads((out / "runs" / plan.run_id / "meta.json").read_text())
        assert info["warm_up_s"] == 0.0 and meta["jit_load_s"] < 0.1, (info, meta["jit_load_s"])
    # files: both tables agree with the returned frame, campaign.json has seeds and versions
    pq = pd.read_parquet(out / "runs.parquet")
    pd.testing.assert_frame_equal(pq, df, check_dtype=False)
    csv = pd.read_csv(out / "runs.csv")
    assert list(csv.run_id) == list(df.run_id)
    info = json.loads((out / "campaign.json").read_text())
    assert info["campaign"]["seeds"] == {"campaign": 5, "axes": {"2": [5, 2]}}
    assert info["versions"]["dask"] and info["versions"]["mmctl"]
    assert sorted(info["run_ids"]) == sorted(df.run_id)
    for f in ("sweep_learner_lam.png", "montecarlo_ecdf.png", "montecarlo_hist.png", "report.md",
              "COMPLETE"):
        assert (out / f).is_file(), f
    assert "4 runs**: 4 ok" in (out / "report.md").read_text()

    # resume: the same campaign into the same folder runs nothing (without the figures:
    # they are drawn from the table alone, which is asserted equal; figures on a resumed
    # table: test_cli_sweep_in_process)
    stamp = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/metrics.json")}
    again = camp.run(client, out_dir=out, progress=False, plots=False)
    assert camp.last_summary["skipped"] == 4 and camp.last_summary["ran"] == 0
    pd.testing.assert_frame_equal(again.drop(columns=VOLATILE), df.drop(columns=VOLATILE))
    assert {p: p.stat().st_mtime_ns for p in stamp} == stamp
    # an interrupted run (no COMPLETE marker) is run again, and only it
    victim = camp.spec.runs[2].run_id
    (out / "runs" / victim / "COMPLETE").unlink()
    third = camp.run(client, out_dir=out, progress=False, plots=False)
    assert camp.last_summary["skipped"] == 3 and camp.last_summary["ran"] == 1
    assert (out / "runs" / victim / "COMPLETE").is_file()
    pd.testing.assert_frame_equal(third.drop(columns=VOLATILE), df.drop(columns=VOLATILE))


def test_diverged_run_is_a_row(tmp_path, client):
    camp = Campaign.load(write(tmp_path, DIVERGING))
    df = camp.run(client, out_dir=tmp_path / "out", progress=False, keep_trajectories=True)
    assert len(df) == 2
    by_kind = {scenario_from_dict(p.raw).surface.kind: p.run_id for p in camp.spec.runs}
    good = df[df.run_id == by_kind["agitsmc"]].iloc[0]
    bad = df[df.run_id == by_kind["case1"]].iloc[0]
    assert good["status"] == "ok" and good["ok"]
    o = oracle_row(camp.spec.runs[1].raw, 0.5)
    assert bad["status"] == o["status"] != "ok" and not bad["ok"]
    assert "non-finite" in bad["status"] and bad["t_end"] < 0.05
    assert camp.last_summary["stopped"] == 1 and camp.last_summary["failed"] == 0
    folder = tmp_path / "out" / "runs" / bad["run_id"]
    assert (folder / "COMPLETE").is_file() and (folder / "trajectory.npz").is_file()
    with np.load(folder / "trajectory.npz") as z:
        assert z["q"].shape[1:] == (7, 2)
    assert "Runs that did not finish (1)" in (tmp_path / "out" / "report.md").read_text()


def test_fault_campaign_rows_equal_hand_built_faults(tmp_path):
    """A faults axis against scenarios whose single fault is written by hand."""
    camp = Campaign.load(write(tmp_path, """
        scenario = "paper"
        duration = 0.6
        [[axis]]
        kind = "faults"
        arms = [3]
        joints = "all"
        onsets = [0.1]
        Phi = [0.2]
    """))
    df = camp.run(out_dir=tmp_path / "out", workers=0, progress=False)
    assert list(zip(df["fault.arm"], df["fault.joint"])) == [(3, 1), (3, 2)]
    base = load_scenario("paper")
    for _, row in df.iterrows():
        fault = dict(base.raw["faults"][0], Phi=0.2, onset=0.1, arms=[3],
                     joints=[int(row["fault.joint"])])
        scen = base.with_overrides({"faults": [fault]})
        res = simulate(scen, duration=0.6, progress=False)
        m = compute_metrics(res.traj, res.meta, Ta=scen.qppc.Ta, integrals=res.integrals)
        j = int(row["fault.joint"]) - 1
        assert row["IAE_faulty"] == pytest.approx(m["per_arm"]["IAE"][2][j], rel=1e-12)
        assert row["ISV_faulty"] == pytest.approx(m["per_arm"]["ISV"][2][j], rel=1e-12)
        assert row["IAE_j1"] == pytest.approx(m["per_joint"]["IAE"][0], rel=1e-12)
    assert (tmp_path / "out" / "faults_arms_x_joints.png").is_file()


def test_run_tasks_api_tuples_in_process():
    """The executor's plain form: (scenario, overrides, duration) tuples; workers=0."""
    seen = []
    res = run_tasks([("paper", {"learner": {"lam": 5.0}}, 0.2), Task("paper", {}, 0.2)],
                    workers=0, progress=lambda k, n, r: seen.append((k, n, r["status"])))
    assert [r["status"] for r in res] == ["ok", "ok"] and seen == [(1, 2, "ok"), (2, 2, "ok")]
    assert res[0]["run_id"] != res[1]["run_id"]
    assert res[0]["metrics"]["per_joint"] != res[1]["metrics"]["per_joint"]
    assert res[1]["metrics"]["t_end"] == pytest.approx(0.2)


def test_run_tasks_custom_function_keeps_order(client):
    """Another worker function (as the comparative study would pass): tasks go to it as
    they are, results come back in task order whatever the completion order."""
    words = ["a" * n for n in (5, 1, 4, 2, 3)]
    seen = []
    out = run_tasks(words, client=client, fn=len, progress=lambda k, n, r: seen.append(r))
    assert out == [5, 1, 4, 2, 3] and sorted(seen) == [1, 2, 3, 4, 5]
    from mmctl.errors import ParameterError
    with pytest.raises(ParameterError, match="out_dir"):
        run_tasks(words, client=client, fn=len, out_dir="x")
    # a task that raises (after its retries) is a failed result, or raised on demand
    got = run_tasks(["7", "x"], client=client, fn=int, retries=1)
    assert got[0] == 7 and got[1]["status"].startswith("failed: ValueError")
    assert got[1]["complete"] is False
    with pytest.raises(ValueError):
        run_tasks(["7", "x"], client=client, fn=int, retries=0, raise_errors=True)
    got = run_tasks(["x"], workers=0, fn=int)
    assert got[0]["status"].startswith("failed: ValueError")
    with pytest.raises(ValueError):
        run_tasks(["x"], workers=0, fn=int, raise_errors=True)


def test_cli_sweep_in_process(tmp_path, capsys):
    p = write(tmp_path, DIVERGING.replace("0.5", "0.3"))
    out = tmp_path / "cli"
    assert main(["sweep", str(p), "--out", str(out), "--workers", "0", "--no-plots"]) == 0
    cap = capsys.readouterr()
    assert "2 runs: 1 ok, 1 stopped, 0 failed" in cap.out, cap.out
    df = pd.read_csv(out / "runs.csv")
    assert len(df) == 2 and sorted(df.ok) == [False, True]
    assert main(["sweep", str(p), "--out", str(out), "--workers", "0", "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    assert json.loads((out / "campaign.json").read_text())["summary"]["skipped"] == 2
    # a folder with someone else's files is refused before anything runs
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    assert main(["sweep", str(p), "--out", str(other), "--workers", "0", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "files mmctl did not write" in err and err.count("\n") == 1
    assert sorted(x.name for x in other.iterdir()) == ["notes.txt"]


# --------------------------------------------------------------------------- external cluster
def _dask_cli() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "dask"]


@pytest.fixture(scope="module")
def external(tmp_path_factory):
    """A scheduler and two workers, each a real `dask` process on 127.0.0.1, stopped in
    the finally; should the test process itself be killed, the scheduler ends itself
    after 5 idle minutes and the workers 30 s after losing it."""
    from distributed import Client
    d = tmp_path_factory.mktemp("dask")
    sched_file = d / "scheduler.json"
    procs = []
    env = dict(os.environ, MPLBACKEND="Agg")
    try:
        procs.append(subprocess.Popen(
            _dask_cli() + ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                           "--scheduler-file", str(sched_file), "--idle-timeout", "300s"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        deadline = time.time() + 60
        while not sched_file.is_file() and time.time() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        workers = []
        for _ in range(2):
            w = subprocess.Popen(
                _dask_cli() + ["worker", address, "--nthreads", "1", "--no-nanny",
                               "--no-dashboard", "--host", "127.0.0.1", "--death-timeout", "30"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
            procs.append(w)
            workers.append(w)
        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=90)
        yield {"address": address, "workers": workers}
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_external_scheduler_gives_the_embedded_table(tmp_path, embedded_sweep, external):
    camp = Campaign.load(write(tmp_path, SWEEP))
    _, _, emb = embedded_sweep                  # the same campaign on the embedded cluster
    ext = camp.run(scheduler=external["address"], out_dir=tmp_path / "ext", progress=False,
                   plots=False)                 # only the table is compared
    assert camp.last_summary["ran"] == 4
    pd.testing.assert_frame_equal(ext.drop(columns=VOLATILE), emb.drop(columns=VOLATILE))
    pids = {int(w.rsplit(":", 1)[1]) for w in ext["worker"]}
    assert pids <= {p.pid for p in external["workers"]}   # ran on the external workers


def test_killed_worker_campaign_completes(tmp_path, external):
    # 8 runs of 12 s (~0.3 s of work each) on 2 workers; the first result triggers a
    # SIGKILL of one worker, which is busy with its next run at that moment
    camp = Campaign.load(write(tmp_path, SWEEP.replace("duration = 1.0", "duration = 12.0")
                               .replace("samples = 2", "samples = 4")))
    assert len(camp) == 8
    victim = external["workers"][1]
    state = {}

    def on_result(k, total, r):
        if "killed_at" not in state:
            os.kill(victim.pid, signal.SIGKILL)
            victim.wait(timeout=20)
            state["killed_at"] = k
    ext = run_tasks(camp.tasks(), scheduler=external["address"], out_dir=tmp_path / "kill",
                    progress=on_result)
    assert state["killed_at"] == 1 and victim.poll() is not None
    assert len(ext) == 8 and all(r["status"] == "ok" for r in ext), [r["status"] for r in ext]
    survivor = external["workers"][0].pid
    after = [r for r in ext if r["worker"].endswith(f":{survivor}")]
    assert len(after) >= 8 - 2          # at most the first result and the one in flight elsewhere
    # the results equal a direct computation (no half-run or corrupted run slipped in)
    for r, plan in zip(ext, camp.spec.runs):
        o = oracle_row(plan.raw, 12.0)
        assert_same_integrals(r["metrics"], o["m"])
        assert (tmp_path / "kill" / "runs" / plan.run_id / "COMPLETE").is_file()


def test_table_columns():
    assert metric_columns(2)[:3] == ["IAE_j1", "IAE_j2", "ITAE_j1"]
