"""The study under Monte-Carlo (issue 13): paired, seeded draws; the interval formulas
against scipy's own; claim fractions and rankings against direct counts over the
per-draw runs; the JSON fields; the disturbance phase.

One short study (N = 3 draws, 0.6 s, three strategies, in-process) is shared."""
from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from scipy import stats

from mmctl.cli import main
from mmctl.errors import ParameterError
from mmctl.sim.scenario import load_scenario
from mmctl.study import montecarlo as MC
from mmctl.study.claims import build_claims
from mmctl.study.strategies import scenario_spec

STRATS = ("agitsmc", "case2", "actor_critic")
N = 3


@pytest.fixture(scope="module")
def spec():
    return scenario_spec("paper")[0]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    from mmctl.study.compare import run_comparison
    out = tmp_path_factory.mktemp("mc") / "study"
    res = run_comparison("paper", strategies=",".join(STRATS), duration=0.6, out_dir=out,
                         workers=1, literal=False, progress=False, figures=False,
                         measure_cost=False, monte_carlo=N, seed=7)
    return res, out


# --------------------------------------------------------------------------- draws
def test_draws_are_paired_every_strategy_gets_the_same_scenario(spec):
    draws = MC.draw_overrides(spec, 4, seed=1)
    tasks = MC.mc_tasks(spec, draws, ("agitsmc", "case1", "actor_critic",
                                      "identifier_actor_critic"), 2.0)
    assert len(tasks) == 16
    by_draw: dict[int, list] = {}
    for t in tasks:
        by_draw.setdefault(t.labels["draw"], []).append(t.scenario_object())
    seen = []
    for d, scens in by_draw.items():
        first = scens[0]
        for s in scens[1:]:            # same plant state, disturbance and fault
            assert s.initial == first.initial
            assert s.disturbance == first.disturbance
            assert s.raw["faults"] == first.raw["faults"]
        kinds = [(s.surface.kind, s.learner.kind) for s in scens]
        assert kinds == [("agitsmc", "cnnodp"), ("case1", "cnnodp"), ("agitsmc", "actor_critic"),
                         ("agitsmc", "identifier_actor_critic")]
        seen.append((first.initial.q, first.disturbance.phase))
    assert len(set(seen)) == 4         # the draws differ from each other


def test_drawn_values_lie_in_the_documented_ranges(spec):
    base = load_scenario("paper")
    f0 = base.raw["faults"][0]
    loss0 = 1 - f0["Phi"]
    for d in MC.draw_overrides(spec, 40, seed=0):
        v = d["values"]
        assert np.all(np.abs(np.subtract(v["initial.q"], base.initial.q)) <= 0.5)
        assert np.all(np.abs(np.subtract(v["initial.dq"], base.initial.dq)) <= 0.2)
        ratio = np.divide(v["disturbance.amplitude"], base.disturbance.amplitude)
        assert np.all((ratio >= 0.5) & (ratio <= 1.5))
        assert 0 <= v["disturbance.phase"] < 2 * math.pi
        assert 1 <= v["fault.arm"] <= base.n
        assert 0.5 * f0["onset"] <= v["fault.onset"] <= 1.5 * f0["onset"]
        assert loss0 / 5 <= 1 - v["fault.Phi"] <= 5 * loss0
        (fault,) = d["overrides"]["faults"]
        assert fault["arms"] == [v["fault.arm"]] and fault["joints"] == f0["joints"]
        assert fault["delta_amp"] == f0["delta_amp"]


def test_draws_are_reproducible_and_do_not_depend_on_n(spec):
    a = MC.draw_overrides(spec, 5, seed=3)
    assert a == MC.draw_overrides(spec, 5, seed=3)
    assert MC.draw_overrides(spec, 2, seed=3) == a[:2]
    assert [d["seed"] for d in a] == [[3, i] for i in range(5)]
    b = MC.draw_overrides(spec, 5, seed=4)
    assert all(x["values"] != y["values"] for x, y in zip(a, b))
    # the recorded seed regenerates the draw: child i of SeedSequence(seed), first number
    # drawn is q's offset
    rng = np.random.default_rng(np.random.SeedSequence(3).spawn(5)[2])
    q0 = np.asarray(load_scenario("paper").initial.q)
    assert np.allclose(a[2]["values"]["initial.q"], q0 + rng.uniform(-0.5, 0.5, size=q0.shape))


def test_bad_monte_carlo_arguments_are_one_line(spec, tmp_path, capsys):
    with pytest.raises(ParameterError, match="integer >= 1"):
        MC.draw_overrides(spec, 0)
    with pytest.raises(ParameterError, match="seed"):
        MC.draw_overrides(spec, 3, seed=-1)
    nofault = scenario_spec(load_scenario("paper").with_overrides({"faults": []}))[0]
    with pytest.raises(ParameterError, match=r"\[\[faults\]\]"):
        MC.draw_overrides(nofault, 3)
    for argv in (["--monte-carlo", "0"], ["--monte-carlo", "2", "--seed", "-3"]):
        rc = main(["compare", *argv, "--out", str(tmp_path / "x"), "--quiet"])
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "x").exists()


# --------------------------------------------------------------------------- intervals
@pytest.mark.parametrize("x", [[1.0, 2.0], [3.5, 3.1, 4.2, 2.9, 3.3], list(range(50))])
def test_t_interval_matches_scipy(x):
    r = MC.t_interval(x)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=np.mean(x), scale=stats.sem(x))
    assert r["n"] == len(x) and r["mean"] == pytest.approx(np.mean(x))
    assert (r["lo"], r["hi"]) == pytest.approx((lo, hi), rel=1e-12)
    r90 = MC.t_interval(x, 0.90)
    assert r90["hi"] - r90["lo"] < r["hi"] - r["lo"]


def test_t_interval_ignores_missing_values_and_handles_small_n():
    assert MC.t_interval([2.0, None, math.nan, 4.0])["n"] == 2
    assert MC.t_interval([5.0]) == {"n": 1, "mean": 5.0, "sd": None, "lo": None, "hi": None}
    assert MC.t_interval([])["mean"] is None


@pytest.mark.parametrize("k,n", [(0, 3), (3, 3), (1, 2), (17, 50), (49, 50), (0, 50)])
def test_wilson_interval_matches_scipy(k, n):
    ref = stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
    assert MC.wilson_interval(k, n) == pytest.approx((ref.low, ref.high), abs=1e-12)
    assert MC.wilson_interval(0, 0) is None


def test_verdict():
    assert MC.mc_verdict(MC.wilson_interval(45, 50)) == "holds"
    assert MC.mc_verdict(MC.wilson_interval(5, 50)) == "does not hold"
    assert MC.mc_verdict(MC.wilson_interval(2, 3)) == "undecided"


# --------------------------------------------------------------------------- aggregates
def _m(iae, status="ok"):
    return {"status": status, "partial": status != "ok",
            "per_joint": {"IAE": list(iae), "ITAE": [2 * x for x in iae],
                          "ISV": [10 - x for x in iae]}}


def test_fractions_count_the_draws_where_a_claim_holds():
    rng = np.random.default_rng(0)
    holds = rng.random((20, 3)) < 0.6
    per_draw = [[{"id": f"c{j}", "holds": bool(h[j]), "note": "x"} for j in range(3)]
                + [{"id": "critic_only_half_cost", "holds": False, "note": "not evaluable"}]
                for h in holds]
    f = MC.claim_fractions(per_draw)
    assert list(f) == ["c0", "c1", "c2"]                  # cost claims: no fraction
    for j in range(3):
        assert f[f"c{j}"]["k"] == int(holds[:, j].sum()) and f[f"c{j}"]["n"] == 20
        assert f[f"c{j}"]["fraction"] == holds[:, j].mean()


def test_table_and_rankings_count_a_stopped_run_and_leave_it_out_of_the_means():
    per_draw = [{"agitsmc": _m([1.0, 2.0]), "case1": _m([2.0, 1.0])},
                {"agitsmc": _m([3.0, 2.0]), "case1": _m([9.0, 9.0], status="non-finite")},
                {"agitsmc": _m([2.0, 5.0]), "case1": None}]
    rows = {r["strategy"]: r for r in MC.mc_table5(per_draw, ["agitsmc", "case1"])}
    assert (rows["agitsmc"]["n_ok"], rows["agitsmc"]["n_stopped"]) == (3, 0)
    assert (rows["case1"]["n_ok"], rows["case1"]["n_stopped"]) == (1, 2)
    assert rows["agitsmc"]["stats"]["IAE"][0]["mean"] == pytest.approx(2.0)
    assert rows["case1"]["stats"]["IAE"][0]["mean"] == 2.0        # the stopped 9.0 is out
    rk = MC.ranking_frequencies(per_draw, ["agitsmc", "case1"])
    assert rk["IAE"][0] == {"agitsmc": {"1": 3, "2": 0, "stopped": 0},
                            "case1": {"1": 0, "2": 1, "stopped": 2}}
    assert rk["IAE"][1]["agitsmc"] == {"1": 2, "2": 1, "stopped": 0}   # joint 2: 2 > 1 once
    assert rk["ISV"][0]["case1"]["1"] == 1                              # 10 - x reverses


# --------------------------------------------------------------------------- the study
def _runs(out):
    """{(draw, strategy): metrics} read back from the run folders (run.json labels)."""
    got = {}
    for d in (out / MC.MC_FOLDER / "runs").iterdir():
        info = json.loads((d / "run.json").read_text())
        got[(info["labels"]["draw"], info["labels"]["strategy"])] = \
            json.loads((d / "metrics.json").read_text())
    return got


def test_study_runs_every_strategy_on_every_draw_and_records_the_seed(study):
    res, out = study
    mc = res["monte_carlo"]
    runs = _runs(out)
    assert set(runs) == {(d, s) for d in range(1, N + 1) for s in STRATS}
    draws = json.loads((out / MC.MC_FOLDER / "draws.json").read_text())
    assert draws["seed"] == 7 and [d["seed"] for d in draws["draws"]] == [[7, i] for i in range(N)]
    assert draws["draws"] == json.loads(json.dumps(MC.draw_overrides(scenario_spec("paper")[0], N, 7)))
    # the run folders hold the drawn scenario
    for d in (out / MC.MC_FOLDER / "runs").iterdir():
        info = json.loads((d / "run.json").read_text())
        drawn = draws["draws"][info["labels"]["draw"] - 1]["overrides"]
        assert info["scenario"]["disturbance"]["phase"] == drawn["disturbance"]["phase"]
        assert info["scenario"]["faults"] == drawn["faults"]
    assert len(mc["runs"]) == N * len(STRATS) and len(mc["stopped"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["monte_carlo"]["n"] == N and summary["monte_carlo"]["seed"] == 7


def test_study_fractions_table_and_rankings_equal_direct_counts(study):
    res, out = study
    runs = _runs(out)
    mcj = json.loads((out / "montecarlo.json").read_text())
    per_draw = [build_claims({s: runs[(d, s)] for s in STRATS}) for d in range(1, N + 1)]
    for cid, f in mcj["fractions"].items():
        k = sum(next(c for c in cl if c["id"] == cid)["holds"] for cl in per_draw)
        assert f["k"] == k and f["n"] == N
        assert [mcj["per_draw_claims"][i][cid] for i in range(N)] == \
            [next(c for c in cl if c["id"] == cid)["holds"] for cl in per_draw]
    # Table 5 cells: the mean over the draws of the runs' per-joint values
    with open(out / "table5_mc.csv", newline="") as fh:
        lines = list(csv.DictReader(fh))
    assert {ln["strategy"] for ln in lines} == set(STRATS)
    for ln in lines:
        vals = [runs[(d, ln["strategy"])]["per_joint"][ln["metric"]][int(ln["joint"]) - 1]
                for d in range(1, N + 1)]
        assert float(ln["mean"]) == pytest.approx(np.mean(vals), rel=1e-12)
        lo, hi = stats.t.interval(0.95, N - 1, loc=np.mean(vals), scale=stats.sem(vals))
        assert (float(ln["ci_lo"]), float(ln["ci_hi"])) == pytest.approx((lo, hi), rel=1e-9)
    # rankings: order the two surfaces per draw directly
    for metric, joints in mcj["rankings"].items():
        for j, counts in enumerate(joints):
            first = sum(runs[(d, "agitsmc")]["per_joint"][metric][j]
                        < runs[(d, "case2")]["per_joint"][metric][j] for d in range(1, N + 1))
            assert counts["agitsmc"]["1"] == first and counts["case2"]["2"] == first
            assert sum(counts["case2"].values()) == N


def test_claims_json_gains_the_monte_carlo_fields(study):
    res, out = study
    claims = json.loads((out / "claims.json").read_text())
    fr = json.loads((out / "montecarlo.json").read_text())["fractions"]
    for c in claims:
        assert {"mc_fraction", "mc_ci", "mc_n"} <= set(c)
        if c["id"] in MC.COST_CLAIMS:
            assert c["mc_fraction"] is None and c["mc_ci"] is None and c["mc_n"] == 0
        else:
            assert c["mc_n"] == N and c["mc_fraction"] == fr[c["id"]]["k"] / N
            lo, hi = c["mc_ci"]
            assert lo <= c["mc_fraction"] <= hi
            assert (lo, hi) == pytest.approx(MC.wilson_interval(fr[c["id"]]["k"], N))
    report = (out / "report.md").read_text()
    assert "| claim | single run | Monte-Carlo" in report and "## Monte-Carlo" in report
    rows = [ln for ln in report.splitlines() if ln.startswith("| **")]
    assert len(rows) == len(claims)
    for c, ln in zip(claims, rows):
        assert ln.startswith(f"| **{c['id']}** |")
        if c["mc_n"]:
            assert f" {round(c['mc_fraction'] * N)} / {N} (" in ln


# --------------------------------------------------------------------------- phase
def test_disturbance_phase_shifts_the_sine():
    from mmctl.sim.disturbance import Disturbance
    amp, bias = np.array([[0.25, 0.5]]), np.array([[0.1, 0.0]])
    t = np.linspace(0.0, 4.0, 9)
    d0 = Disturbance(amp, 3.0, bias, 0.0)
    dq = Disturbance(amp, 3.0, bias, 0.0, phase=math.pi / 2)
    for tt in t:
        assert np.array_equal(d0(tt), amp * np.sin(3.0 * tt) + bias)
        assert np.allclose(dq(tt), amp * np.cos(3.0 * tt) + bias, atol=1e-15)
    scen = load_scenario("paper").with_overrides({"disturbance": {"phase": 1.0}})
    assert scen.disturbance.phase == 1.0 and load_scenario("paper").disturbance.phase == 0.0


def test_a_bad_phase_is_one_line(tmp_path, capsys):
    from mmctl.sim.scenario import builtin_path
    text = builtin_path("paper").read_text()
    p = tmp_path / "bad.toml"
    p.write_text(text.replace("omega = 3.0\n", 'omega = 3.0\nphase = "pi"\n', 1))
    assert main(["run", str(p), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "[disturbance] phase" in err and "bad.toml" in err and len(err.splitlines()) == 1


def test_cli_rerun_with_the_seed_reproduces_the_draws_and_the_runs(study, tmp_path, capsys):
    """The same seed through the CLI, fewer draws and strategies: its draws are the first
    ones of the study's, and the overlapping runs have the same id and metrics."""
    _, out = study
    rc = main(["compare", "--monte-carlo", "2", "--seed", "7", "--duration", "0.6",
               "--strategies", "agitsmc,case2", "--no-literal", "--workers", "1",
               "--out", str(tmp_path / "cli")])
    assert rc == 0
    assert "Monte-Carlo: 2 draws (seed 7), 4 runs, 0 stopped" in capsys.readouterr().out
    mine = json.loads((tmp_path / "cli" / MC.MC_FOLDER / "draws.json").read_text())
    theirs = json.loads((out / MC.MC_FOLDER / "draws.json").read_text())
    assert mine["draws"] == theirs["draws"][:2]
    a, b = _runs(tmp_path / "cli"), _runs(out)
    assert set(a) == {(d, s) for d in (1, 2) for s in ("agitsmc", "case2")}
    for key, m in a.items():
        assert m["per_joint"] == b[key]["per_joint"]
        assert m["peak_abs_tau"] == b[key]["peak_abs_tau"]
    ids = lambda p: {json.loads(f.read_text())["run_id"]                     # noqa: E731
                     for f in (p / MC.MC_FOLDER / "runs").glob("*/run.json")}
    assert ids(tmp_path / "cli") <= ids(out)
