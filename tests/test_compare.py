"""The comparative study (issue 5): `mmctl compare` on short horizons.

One short study (1.5 s, three strategies, two workers) is shared by most tests; a
second one (in-process) uses a scenario made to blow up within a few steps, so every
row is "stopped". The claim and row logic is also checked on constructed inputs."""
from __future__ import annotations

import csv
import json
import math

import pytest

from mmctl import study as K
from mmctl.analysis.paper_tables import TABLE5
from mmctl.cli import main
from mmctl.errors import ParameterError
from mmctl.sim.scenario import load_scenario
from mmctl.study.table5 import table5_rows

REQUIRED_CLAIMS = {
    "max_position_error_reduction", "peak_torque_reduction", "lowest_IAE", "lowest_ITAE",
    "lowest_ISV", "cnnodp_faster", "cnnodp_smaller_error", "critic_only_half_cost",
}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("compare")
    res = K.run_comparison("paper", strategies="agitsmc,case2,actor_critic", duration=1.5,
                           out_dir=out, workers=2, literal=False, progress=False)
    return res, out


# --------------------------------------------------------------------------- the study
def test_table_has_the_requested_strategies_with_finite_values(study):
    res, out = study
    rows = res["table"]
    assert [r["strategy"] for r in rows] == ["Case 2", "AGITSMC"]     # surfaces only
    for r in rows:
        assert r["ok"] and r["status"] == "ok"
        for metric in ("IAE", "ITAE", "ISV"):
            vals = r["ours"][metric]
            assert len(vals) == 2 and all(math.isfinite(v) and v >= 0 for v in vals)
            assert all(x in (1, 2) for x in r["rank_ours"][metric])
    with open(out / "table5.csv", newline="") as fh:
        lines = list(csv.DictReader(fh))
    assert {ln["strategy"] for ln in lines} == {"Case 2", "AGITSMC"}
    assert len(lines) == 2 * 3 * 2
    assert all(math.isfinite(float(ln["ours"])) for ln in lines)
    md = (out / "table5.md").read_text()
    assert "| AGITSMC |" in md and "| Case 2 |" in md and "actor-critic" in md
    assert "not the paper's 350 s" in md          # the short horizon is said


def test_paper_values_in_the_table_are_exactly_table5(study):
    res, out = study
    for r in res["table"]:
        for metric in ("IAE", "ITAE", "ISV"):
            assert tuple(r["paper"][metric]) == TABLE5[r["strategy"]][metric]
    with open(out / "table5.csv", newline="") as fh:
        for ln in csv.DictReader(fh):
            assert float(ln["paper"]) == TABLE5[ln["strategy"]][ln["metric"]][int(ln["joint"]) - 1]


def test_claims_json_has_the_required_ids_with_booleans(study):
    _, out = study
    claims = json.loads((out / "claims.json").read_text())
    ids = {c["id"] for c in claims}
    assert REQUIRED_CLAIMS <= ids
    assert len(ids) == len(claims)                 # no duplicate ids
    for c in claims:
        assert set(c) >= {"id", "claim", "paper", "measured", "holds", "note"}
        assert isinstance(c["holds"], bool) and c["note"]
    cost = next(c for c in claims if c["id"] == "critic_only_half_cost")
    assert cost["measured"]["median_cnnodp"] > 0 and cost["measured"]["median_actor_critic"] > 0
    flops = next(c for c in claims if c["id"] == "critic_only_half_cost_flops")
    assert flops["measured"]["ratio"] == pytest.approx(909 / 450)


def test_files_figures_and_run_folders(study):
    res, out = study
    assert (out / "COMPLETE").is_file()
    for name in ("report.md", "summary.json", "table5.md", "table5.csv", "claims.json"):
        assert (out / name).is_file(), name
    pngs = sorted(p.name[:5] for p in out.glob("fig*.png"))
    assert pngs == [f"fig{k}" for k in range(10, 20)]
    for s in ("agitsmc", "case2", "actor_critic"):
        run = out / "runs" / "paper" / s
        assert (run / "COMPLETE").is_file() and (run / "metrics.json").is_file()
        assert not list(run.glob("*.png"))          # per-run figures are skipped
    meta = json.loads((out / "runs" / "paper" / "actor_critic" / "meta.json").read_text())
    assert meta["learner"] == "actor_critic" and meta["surface"] == "agitsmc"
    assert json.loads((out / "runs" / "paper" / "case2" / "meta.json").read_text())["surface"] == "case2"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["workers"] == 2 and summary["duration"] == 1.5
    report = (out / "report.md").read_text()
    assert "## Claims" in report and "CNNODP" in report and "fig19" in report
    assert not list(out.rglob("*.tmp"))


# --------------------------------------------------------------------------- stopped runs
def test_a_strategy_that_blows_up_gets_a_stopped_row(tmp_path, capsys):
    # λ = 1e9 makes the explicit step unstable (loop gain λ (∂σ/∂q̇)² dt ≈ 1e2 even at
    # t = 0, where QPPC's r ≈ 0.024): every run stops within milliseconds
    scen = load_scenario("paper").with_overrides({"learner": {"lam": 1e9}})
    res = K.run_comparison(scen, strategies=["agitsmc", "case2"], duration=0.5,
                           out_dir=tmp_path, workers=1, literal=False, progress=True,
                           figures=False, measure_cost=False)
    err = capsys.readouterr().err
    assert err.count("STOPPED") == 2 and "[2/2]" in err
    for r in res["table"]:
        assert r["ours"] is None and not r["ok"]
        assert r["status"].startswith("t = ") and "non-finite" in r["status"]
        assert r["paper"] is not None
    runs = res["readings"]["paper"]["runs"]
    for s in ("agitsmc", "case2"):
        st = runs[s]["stop"]
        assert st["time"] < 0.1 and st["trace"], st     # full-rate trace of the divergence
    md = (tmp_path / "table5.md").read_text()
    assert md.count("stopped: t = ") >= 2 * 3
    claims = {c["id"]: c for c in res["claims"]}
    assert claims["lowest_IAE"]["holds"] is False
    assert claims["lowest_IAE"]["note"].startswith("not evaluable")
    assert claims["critic_only_half_cost"]["note"].startswith("not evaluable")
    with open(tmp_path / "table5.csv", newline="") as fh:
        assert all(ln["ours"] == "" for ln in csv.DictReader(fh))
    # issue 12: a run that stopped before Ta has no "after Ta" measures: null / n/a, not 0
    for s in ("agitsmc", "case2"):
        m = json.loads((tmp_path / "runs" / "paper" / s / "metrics.json").read_text())
        assert m["t_end"] < m["Ta"]
        assert m["tau_reversals_per_s"] is None and m["tau_reversals_per_s_max"] is None
        assert m["envelope_violations"] is None and m["max_abs_E_after_Ta"]["overall"] is None
    rows = [ln for ln in (tmp_path / "report.md").read_text().splitlines()
            if ln.startswith("| AGITSMC |") or ln.startswith("| Case 2 |")]
    run_rows = [ln for ln in rows if "engine (full rate)" in ln]
    assert len(run_rows) == 2
    for ln in run_rows:
        cells = [c.strip() for c in ln.strip("|").split(" | ")]
        assert cells[3:7] == ["n/a", cells[4], "n/a", "n/a"], ln   # max E, peak, viol., rev.
        assert cells[4] not in ("n/a", "0", "0.0000")              # the peak torque exists


def _metrics(iae, status="ok", settle=5.0, mean_last=0.01, maxE=0.1, peak=20.0):
    pa = [[maxE, maxE], [maxE, maxE]]
    return {"status": status, "partial": status != "ok",
            "per_joint": {"IAE": list(iae), "ITAE": [10 * x for x in iae], "ISV": [40.0, 45.0]},
            "max_abs_E_after_Ta": {"per_arm": pa, "overall": maxE},
            "max_abs_tracking_error_after_Ta": {"per_arm": pa, "overall": maxE},
            "peak_abs_tau": {"per_arm": [[peak] * 2] * 2, "overall": peak,
                             "after_Ta": {"per_arm": [[peak] * 2] * 2}},
            "convergence": {"settling_time_s": settle, "mean_abs_E_last_window": mean_last,
                            "threshold": 0.02, "band": 0.02, "window_used_s": 100.0}}


def test_row_builder_on_a_constructed_failed_run():
    runs = {"agitsmc": {"ok": True, "status": "ok", "metrics": _metrics([3.0, 2.0])},
            "case3": {"ok": False, "status": "gamma1 went non-finite at arm 2, joint 1",
                      "stop": {"time": 0.005},
                      "metrics": _metrics([1.0, 1.0], status="gamma1 went non-finite")}}
    rows = table5_rows(runs)
    assert [r["strategy"] for r in rows] == ["Case 3", "AGITSMC"]
    bad = rows[0]
    assert bad["ours"] is None and bad["rank_ours"]["IAE"] == [None, None]
    assert bad["status"] == "t = 0.0050 s: gamma1 went non-finite at arm 2, joint 1"
    assert tuple(bad["paper"]["IAE"]) == TABLE5["Case 3"]["IAE"]
    assert rows[1]["rank_ours"]["IAE"] == [1, 1]


def test_claim_logic_on_constructed_inputs():
    good = {"agitsmc": _metrics([3.0, 2.0], settle=4.0, mean_last=0.005, maxE=0.08, peak=18.0),
            "case1": _metrics([3.5, 2.5], maxE=0.1, peak=21.0),
            "actor_critic": _metrics([3.2, 2.1], settle=9.0, mean_last=0.01)}
    costs_half = {"samples_s": {"cnnodp": [1.0, 1.1, 0.9], "actor_critic": [2.0, 2.1, 1.9]},
                  "what": "x", "shape": [7, 2], "recorded_steps": 10, "K": 7, "L": 10,
                  "repeats": 3, "number": 1, "ratio_flops": 0.5,
                  "flops_per_joint_step": {"cnnodp": {"total": 100, "terms": {"replay": 0}},
                                           "actor_critic": {"total": 200, "terms": {}}}}
    c = {x["id"]: x for x in K.build_claims(good, costs_half)}
    for cid in ("max_position_error_reduction", "peak_torque_reduction", "lowest_IAE",
                "lowest_ITAE", "cnnodp_faster", "cnnodp_smaller_error", "critic_only_half_cost",
                "critic_only_half_cost_flops"):
        assert c[cid]["holds"] is True, (cid, c[cid]["note"])
    assert c["lowest_ISV"]["holds"] is False        # a tie (same ISV) is not "lowest"
    assert c["identifier_actor_critic_third_cost"]["holds"] is False
    # a claim that should fail does fail
    worse = dict(good, agitsmc=_metrics([4.0, 2.0], settle=9.5, mean_last=0.02, maxE=0.12, peak=25.0))
    costs_same = dict(costs_half, samples_s={"cnnodp": [2.0], "actor_critic": [2.0]})
    c = {x["id"]: x for x in K.build_claims(worse, costs_same)}
    for cid in ("max_position_error_reduction", "peak_torque_reduction", "lowest_IAE",
                "cnnodp_faster", "cnnodp_smaller_error", "critic_only_half_cost"):
        assert c[cid]["holds"] is False, cid


def test_learner_flops_count():
    cn, ac = K.learner_flops("cnnodp", 7, 50, 10), K.learner_flops("actor_critic", 7, 50, 10)
    # 2K+7 + 6M+2K+11 + 7K+6, + L(6K+6)+2K + 2K (CNNODP) or + 3K + 4K (actor-critic)
    assert cn["total"] == 21 + 325 + 55 + 494 + 14 == 909
    assert ac["total"] == 21 + 325 + 55 + 21 + 28 == 450
    assert K.learner_flops("cnnodp", 7, 50, 0)["total"] == 909 - cn["terms"]["replay"]
    with pytest.raises(ParameterError):
        K.learner_flops("none")


# --------------------------------------------------------------------------- names, CLI
def test_strategy_names():
    assert K.parse_strategies(None) == K.STRATEGIES
    assert K.parse_strategies("Case 2, agitsmc,actor-critic,case_2") == ("agitsmc", "case2", "actor_critic")
    assert K.strategy_overrides("actor_critic") == {"surface": {"kind": "agitsmc"},
                                                    "learner": {"kind": "actor_critic"}}
    with pytest.raises(ParameterError, match=r"'case4'.*agitsmc, case1, case2, case3, actor_critic"):
        K.parse_strategies("agitsmc,case4")
    with pytest.raises(ParameterError):
        K.run_comparison(strategies="nope", out_dir="/nonexistent/never-written")


def test_cli_rejects_an_unknown_strategy(capsys, tmp_path):
    rc = main(["compare", "--strategies", "agitsmc,bogus", "--out", str(tmp_path / "x"), "--quiet"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "'bogus'" in err and "actor_critic" in err
    assert not (tmp_path / "x").exists()
    assert main(["compare", "--duration", "-1", "--out", str(tmp_path / "y")]) == 2


def test_a_rerun_with_fewer_strategies_leaves_no_old_run_folder(tmp_path):
    """Issue 12 R1 for compare: the study folder is one study, staged and swapped in."""
    from mmctl.study.compare import run_comparison
    out = tmp_path / "cmp"
    kw = dict(duration=0.2, out_dir=out, workers=1, literal=False, progress=False,
              figures=False, measure_cost=False)
    run_comparison("paper", strategies="agitsmc,case2", **kw)
    assert (out / "runs" / "paper" / "case2").is_dir()
    run_comparison("paper", strategies="agitsmc", **kw)
    assert (out / "COMPLETE").is_file()
    assert sorted(p.name for p in (out / "runs" / "paper").iterdir()) == ["agitsmc"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no staging left
