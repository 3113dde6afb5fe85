"""Tests of mmctl.analysis: metrics on synthetic trajectories with known integrals,
envelope and chatter counting, figures written and non-blank, Table 5 exactly the
paper's, claim logic and rankings on constructed inputs."""
from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from mmctl import _io
from mmctl.analysis import metrics as M
from mmctl.analysis import paper_tables as P
from mmctl.errors import ParameterError
from mmctl.sim import results as rio
from mmctl.study import claims as C
from mmctl.study import learner_cost as LC
from mmctl.study import report as R
from mmctl.study import table5 as T5

EQUATIONS = Path(__file__).resolve().parents[1] / "docs" / "equations.md"
QPPC = {"beta0": 10.0, "beta_inf": 0.5, "Ta": 20.0}


def paper_beta(t, beta0, beta_inf, Ta):
    """β(t) of eq. 14 written out here (the oracle): quadratic from β0 to β∞ on [0, Ta]."""
    s = np.clip((Ta - np.asarray(t, dtype=float)) / Ta, 0.0, None)
    return (beta0 - beta_inf) * s * s + beta_inf


# --------------------------------------------------------------------------- fixtures
def make_meta(n=3, N=2, **kw):
    A = np.zeros((n, n), int)
    for i in range(1, n):
        A[i, i - 1] = 1
    if n > 2:
        A[0, n - 1] = 1
    meta = {"scenario": "synthetic", "status": "ok", "partial": False,
            "arms": [f"R-{i + 1}" for i in range(n)], "arm_names": [f"R-{i + 1}" for i in range(n)],
            "dof": N, "dt": 0.001, "log_dt": 0.01, "duration": 60.0, "qppc": dict(QPPC),
            "graph": {"adjacency": A.tolist(), "pinned": [1] + [0] * (n - 1)},
            "surface": "agitsmc", "learner": "cnnodp", "wall_time_s": 1.5}
    meta.update(kw)
    return meta


def make_traj(n=3, N=2, duration=60.0, log_dt=0.01, K=7, scale=1.0, seed=0, chatter=0.0):
    """A plausible run: E decays from 1.8 rad to a small oscillation, torques settle."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration + 1e-9, log_dt)
    T = t.size
    qL = np.stack([0.3 * np.sin(0.08 * t) + 0.2, 0.3 * np.sin(0.08 * t) - 0.2][:N], axis=1)
    v0 = np.stack([0.024 * np.cos(0.08 * t)] * N, axis=1)
    h0 = np.stack([-0.00192 * np.sin(0.08 * t)] * N, axis=1)
    arm = 1.0 + 0.1 * np.arange(n)[None, :, None]
    E = scale * arm * (1.8 * np.exp(-t / 2.0)[:, None, None]
                       + 0.002 * np.sin(0.5 * t[:, None] + np.arange(N))[:, None, :])
    obs = 0.2 * np.exp(-t / 1.0)[:, None, None] * np.ones((1, n, N))
    qhat = qL[:, None, :] + obs
    q = qhat + E
    v = v0[:, None, :] + 0.5 * obs
    tau = scale * (9.8 + 20 * np.exp(-t)[:, None, None] * arm
                   + 0.3 * np.sin(0.7 * t)[:, None, None]) * np.ones((1, n, N))
    if chatter:
        tau = tau + chatter * (-1.0) ** np.arange(T)[:, None, None]
    beta = paper_beta(t, **QPPC)
    env = np.where(beta < 1, np.tan(np.pi * np.minimum(beta, 1) / 2), np.inf)
    theta = (1 - np.exp(-t / 5.0))[:, None, None, None] * rng.normal(size=(1, n, N, K))
    z = np.zeros((T, n, N))
    return {"t": t, "q": q, "dq": z, "qhat": qhat, "v": v, "h": z, "E": E, "e": z,
            "sigma": E, "tau_h": tau, "tau_cmd": tau, "tau_applied": tau, "theta": theta,
            "gamma1": z, "gamma2": z, "beta": beta, "envelope": env,
            "q_L": qL, "v_0": v0, "h_0": h0}


def const_traj(T=1001, duration=10.0, n=2, N=2, E0=0.5, tau0=3.0):
    t = np.linspace(0.0, duration, T)
    E = np.full((T, n, N), E0)
    return {"t": t, "E": E, "q": E.copy(), "tau_cmd": np.full((T, n, N), tau0),
            "beta": np.full(T, 0.5), "envelope": np.full(T, 1.0)}


# --------------------------------------------------------------------------- metrics
def test_constant_error_integrals_are_exact():
    tr = const_traj(E0=0.5, tau0=3.0, duration=10.0)
    m = M.compute_metrics(tr, {"scenario": "c"}, Ta=2.0)
    assert m["integrals_source"].startswith("trapezoid")
    for j in range(2):
        assert m["per_joint"]["IAE"][j] == pytest.approx(5.0, rel=1e-12)
        assert m["per_joint"]["ITAE"][j] == pytest.approx(0.5 * 100 / 2, rel=1e-12)
        assert m["per_joint"]["ISV"][j] == pytest.approx(9.0 * 10, rel=1e-12)
    assert np.shape(m["per_arm"]["IAE"]) == (2, 2)


def test_sine_error_integrals_match_analytic():
    k = 3  # full periods
    t = np.linspace(0.0, 2 * np.pi * k, 200001)
    E = np.sin(t)[:, None, None] * np.array([1.0, 2.0])[None, None, :] * np.ones((1, 2, 1))
    E[:, 1, :] *= 3.0  # arm 2 three times larger
    tr = {"t": t, "E": E, "q": E, "tau_cmd": E, "beta": np.full(t.size, 0.5)}
    m = M.compute_metrics(tr, {}, Ta=0.0)
    # ∫|sin| over k periods = 4k; ∫ t|sin t| over 2k half periods = pi (2k)^2; ∫ sin^2 = pi k
    iae = 4 * k * np.array([[1, 2], [3, 6]])
    itae = np.pi * (2 * k) ** 2 * np.array([[1, 2], [3, 6]])
    isv = np.pi * k * np.array([[1, 4], [9, 36]])
    np.testing.assert_allclose(m["per_arm"]["IAE"], iae, rtol=1e-6)
    np.testing.assert_allclose(m["per_arm"]["ITAE"], itae, rtol=1e-6)
    np.testing.assert_allclose(m["per_arm"]["ISV"], isv, rtol=1e-6)
    np.testing.assert_allclose(m["per_joint"]["IAE"], iae.mean(axis=0), rtol=1e-6)


def test_engine_integrals_are_used_as_given():
    tr = const_traj()
    given = {"IAE": np.array([[1.0, 2.0], [3.0, 4.0]]), "ITAE": np.ones((2, 2)),
             "ISV": np.full((2, 2), 7.0)}
    m = M.compute_metrics(tr, {}, Ta=1.0, integrals=given)
    assert m["integrals_source"].startswith("engine")
    assert m["per_joint"]["IAE"] == [2.0, 3.0]
    assert m["per_arm"]["ISV"] == [[7.0, 7.0], [7.0, 7.0]]
    with pytest.raises(ParameterError, match="IAE"):
        M.compute_metrics(tr, {}, Ta=1.0, integrals={"IAE": np.ones((3, 2)), "ITAE": 0, "ISV": 0})


def test_full_metrics_object_is_strict_json_with_expected_fields():
    tr, meta = make_traj(), make_meta()
    m = M.compute_metrics(tr, meta, Ta=20.0)
    text = json.dumps(m, allow_nan=False)  # strictly serialisable
    assert json.loads(text) == m
    for key in ("scenario", "duration", "dt", "arms", "dof", "wall_time_s", "per_joint", "per_arm",
                "max_abs_E_after_Ta", "max_abs_tracking_error_after_Ta", "peak_abs_tau",
                "envelope_violations", "final_observer_error", "theta_final",
                "tau_sign_changes_per_s", "status"):
        assert key in m, key
    assert m["status"] == "ok" and m["wall_time_s"] == 1.5 and m["dof"] == 2
    assert m["arms"] == 3 and m["arm_specs"] == ["R-1", "R-2", "R-3"]
    assert len(m["per_joint"]["IAE"]) == 2 and np.shape(m["per_arm"]["ITAE"]) == (3, 2)
    assert np.shape(m["theta_final"]) == (3, 2, 7)
    after = tr["t"] >= 20.0
    np.testing.assert_allclose(m["max_abs_E_after_Ta"]["per_arm"],
                               np.abs(tr["E"][after]).max(axis=0))
    track = np.abs(tr["q"] - tr["q_L"][:, None, :])[after].max(axis=0)
    np.testing.assert_allclose(m["max_abs_tracking_error_after_Ta"]["per_joint"], track.max(axis=0))
    assert m["max_abs_tracking_error_after_Ta"]["overall"] == pytest.approx(track.max())
    assert m["peak_abs_tau"]["overall"] == pytest.approx(np.abs(tr["tau_cmd"]).max())
    assert m["peak_abs_tau"]["after_Ta"]["overall"] < m["peak_abs_tau"]["overall"]
    ep = np.abs(tr["qhat"][-1] - tr["q_L"][-1])
    np.testing.assert_allclose(m["final_observer_error"]["position"], ep)
    assert m["envelope_violations"] == 0
    assert m["tau_sign_changes_per_s"] == 0.0
    conv = m["convergence"]
    assert conv["threshold"] == pytest.approx(0.02)
    # |E| <= 1.3*(1.8 exp(-t/2) + 0.002) < 0.02 once exp(-t/2) < (0.02/1.2 - 0.002)/1.8 (arm 3)
    assert 8.0 < conv["settling_time_s"] < 12.0


def test_envelope_violations_counted_only_once_beta_below_one():
    t = np.linspace(0.0, 30.0, 3001)
    beta = paper_beta(t, **QPPC)
    E = np.full((t.size, 2, 2), 0.1)
    E[:100, :, :] = 5.0                       # t < 1 s: beta > 1, unconstrained
    E[2500, 0, 1] = 1.0                       # |E| == envelope (1 rad at beta_inf) counts
    E[2600:2603, 1, 0] = -2.0                 # three samples outside on arm 2 joint 1
    tr = {"t": t, "E": E, "q": E, "tau_cmd": E, "beta": beta}
    m = M.compute_metrics(tr, {"qppc": QPPC}, Ta=20.0)
    assert m["envelope_violations"] == 4
    assert m["envelope_violations_detail"]["per_arm"] == [[0, 1], [3, 0]]
    assert m["envelope_violations_detail"]["first_time"] == pytest.approx(t[2500])
    # the envelope may also come from meta only (no beta, no envelope arrays)
    tr2 = {"t": t, "E": E, "q": E, "tau_cmd": E}
    assert M.compute_metrics(tr2, {"qppc": QPPC})["envelope_violations"] == 4


def test_sign_change_rate():
    t = np.linspace(0.0, 10.0, 10001)
    f = 2.0
    x = np.sin(2 * np.pi * f * t + 0.1)[:, None, None] * np.ones((1, 2, 2))
    r = M.sign_change_rate(t, x)
    np.testing.assert_allclose(r, 2 * f, rtol=0.01)
    # zeros are skipped: + 0 0 - counts once
    y = np.array([1.0, 0.0, 0.0, -1.0, -1.0, 0.0, -2.0])
    assert M.sign_change_rate(np.arange(7.0), y) == pytest.approx(1 / 6)
    # chatter at the log rate: every sample flips
    tr, meta = make_traj(duration=30.0, chatter=15.0), make_meta()
    m = M.compute_metrics(tr, meta, Ta=20.0)
    assert m["tau_sign_changes_per_s"] == pytest.approx(100.0, rel=0.01)
    assert m["tau_sign_changes_detail"]["max_measurable_per_s"] == pytest.approx(100.0)


def test_partial_run_uses_finite_prefix_and_json_nulls():
    tr, meta = make_traj(duration=30.0), make_meta(status="t = 25 s: q went non-finite", partial=True)
    k = np.searchsorted(tr["t"], 25.0)
    tr["q"][k:] = np.nan
    tr["E"][k + 5:] = np.inf
    m = M.compute_metrics(tr, meta, Ta=20.0)
    assert m["samples_used"] == k and m["nonfinite_from_t"] == pytest.approx(tr["t"][k])
    assert m["status"].startswith("t = 25") and m["partial"] is True
    assert np.isfinite(m["max_abs_E_after_Ta"]["overall"])
    json.dumps(m, allow_nan=False)
    # no sample after Ta: quantities are null
    m2 = M.compute_metrics(make_traj(duration=5.0), make_meta(), Ta=20.0)
    assert m2["max_abs_E_after_Ta"]["overall"] is None and m2["tau_sign_changes_per_s"] is None
    assert _io.to_jsonable([np.nan, np.inf, -np.inf, np.float32(1.5)]) == [None, "inf", "-inf", 1.5]


def test_settling_time_definition():
    t = np.arange(10.0)
    E = np.array([5, 0.01, 0.01, 3, 0.01, 0.01, 0.01, 0.01, 0.01, 0.01])[:, None, None]
    assert M.settling_time(t, E, 0.02) == 4.0
    E2 = E.copy()
    E2[-1] = 1
    assert M.settling_time(t, E2, 0.02) is None
    assert M.settling_time(t, np.zeros((10, 1, 1)), 0.02) == 0.0


def test_missing_arrays_are_named():
    tr = const_traj()
    del tr["tau_cmd"]
    with pytest.raises(ParameterError, match="tau_cmd"):
        M.compute_metrics(tr, {}, Ta=1.0)


def test_write_metrics_and_load_result(tmp_path):
    tr, meta = make_traj(duration=5.0), make_meta()
    np.savez(tmp_path / "trajectory.npz", **tr)
    (tmp_path / "meta.json").write_text(json.dumps(meta))
    res = rio.load_result(tmp_path)
    assert res.scenario is None and res.metrics == {} and res.integrals == {}
    m = M.compute_metrics(res.traj, res.meta, Ta=2.0)
    M.write_metrics_json(tmp_path / "metrics.json", m)
    assert json.loads((tmp_path / "metrics.json").read_text())["scenario"] == "synthetic"
    assert not list(tmp_path.glob(".*tmp"))
    # metrics.json read back: the same numbers, "inf" back to inf
    again = rio.load_result(tmp_path)
    assert again.metrics["per_joint"] == m["per_joint"]
    with pytest.raises(rio.ResultFolderError, match="does not exist"):
        rio.load_result(tmp_path / "nowhere")


# --------------------------------------------------------------------------- figures
def _nonblank(path: Path, min_kb: float = 15.0) -> None:
    import matplotlib.image as mpimg
    assert path.is_file(), path
    assert path.stat().st_size > min_kb * 1024, (path, path.stat().st_size)
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300
    assert float(np.var(img[..., :3])) > 1e-3, path


def test_run_figures_written_and_not_blank(tmp_path):
    from mmctl.analysis.figures import RUN_FIGURES, save_run_figures
    tr, meta = make_traj(n=7, duration=60.0), make_meta(n=7)
    paths = save_run_figures(tr, meta, tmp_path, dpi=70)
    assert [p.stem for p in paths] == list(RUN_FIGURES)
    for p in paths:
        _nonblank(p)
    assert not list(tmp_path.glob(".*tmp"))


def test_comparison_figures_written_and_not_blank(tmp_path):
    from mmctl.analysis.comparison_figures import COMPARISON_FIGURES, save_comparison_figures
    runs = {lab: (make_traj(duration=40.0, scale=s, seed=k, chatter=0.5 * k), make_meta())
            for k, (lab, s) in enumerate([("AGITSMC", 1.0), ("Case 1", 1.1),
                                          ("Case 2", 1.2), ("Case 3", 1.3)])}
    paths = save_comparison_figures(runs, tmp_path, kind="surfaces", dpi=60)
    assert [p.stem for p in paths] == list(COMPARISON_FIGURES["surfaces"])
    learners = {"CNNODP": runs["AGITSMC"], "actor-critic": runs["Case 1"]}
    paths += save_comparison_figures(learners, tmp_path, kind="learners", dpi=60)
    assert len(paths) == 10
    for p in paths:
        _nonblank(p, min_kb=10.0)
    with pytest.raises(ParameterError, match="kind"):
        save_comparison_figures(runs, tmp_path, kind="nope")


def test_decimate_keeps_extremes():
    from mmctl.analysis.figures import decimate
    t = np.linspace(0, 1, 100001)
    y = np.sin(40 * t) + 0.5 * (-1.0) ** np.arange(t.size)
    td, yd = decimate(t, y, 2000)
    assert yd.size <= 2002 and td.shape == yd.shape
    assert yd.max() == pytest.approx(y.max()) and yd.min() == pytest.approx(y.min())
    assert np.all(np.diff(td) >= 0)


# --------------------------------------------------------------------------- Table 5
def test_table5_is_exactly_the_papers():
    expected = {
        "Case 1": (3.8499, 2.8982, 108.4324, 102.3203, 43.3315, 48.9875),
        "Case 2": (4.8416, 3.3159, 156.3586, 124.0548, 45.3231, 51.1957),
        "Case 3": (4.5843, 3.1525, 133.4075, 114.3752, 49.8185, 53.9525),
        "AGITSMC": (3.6090, 2.7152, 96.6866, 95.7613, 41.5689, 46.5755),
    }
    if True:  # parse the table in docs/equations.md itself (part of the repository)
        rows = re.findall(r"^\| (Case \d|AGITSMC) \|(.*)\|$", EQUATIONS.read_text(), flags=re.M)
        parsed = {name: tuple(float(x) for x in rest.split("|")) for name, rest in rows}
        assert not rows or parsed == expected
    for s, vals in expected.items():
        got = P.TABLE5[s]
        assert got["IAE"] + got["ITAE"] + got["ISV"] == vals
    assert P.STRATEGIES == ("Case 1", "Case 2", "Case 3", "AGITSMC")
    assert P.HEADLINE["max_position_error_reduction"]["value"] == 0.25
    assert P.HEADLINE["peak_torque_reduction"]["value"] == 0.165
    assert P.HEADLINE["critic_only_cost_ratio"]["value"] == 0.5
    assert [P.canonical_strategy(x) for x in ("agitsmc", "case_1", "Case 2", "case3", "foo")] == \
        ["AGITSMC", "Case 1", "Case 2", "Case 3", "foo"]


def fake_metrics(per_joint=None, max_E=None, peak=None, status="ok", settle=None, mean_last=None):
    return {"status": status, "partial": status != "ok",
            "per_joint": per_joint or {"IAE": [1.0, 1.0], "ITAE": [1.0, 1.0], "ISV": [1.0, 1.0]},
            "max_abs_E_after_Ta": {"per_arm": max_E},
            "peak_abs_tau": {"per_arm": peak, "after_Ta": {"per_arm": peak}},
            "convergence": {"band": 0.02, "threshold": 0.02, "settling_time_s": settle,
                            "window_s": 100.0, "window_used_s": 100.0,
                            "mean_abs_E_last_window": mean_last}}


def table_metrics(order=("AGITSMC", "Case 1", "Case 3", "Case 2")):
    """Per-joint indices that rank the strategies in ``order`` (best first) on joint 1 and
    reversed on joint 2 for ISV."""
    out = {}
    for r, s in enumerate(order):
        v = 1.0 + r
        out[s] = fake_metrics(per_joint={"IAE": [v, v], "ITAE": [10 * v, 10 * v],
                                         "ISV": [v, 5.0 - v]})
    return out


def test_build_table5_paper_values_rel_diff_and_rankings(tmp_path):
    ms = table_metrics()
    ms["case_2"] = ms.pop("Case 2")                     # labels are canonicalised
    rows = T5.build_table5(ms)
    assert [r["strategy"] for r in rows] == ["Case 1", "Case 2", "Case 3", "AGITSMC"]
    by = {r["strategy"]: r for r in rows}
    for s in P.STRATEGIES:
        assert by[s]["paper"] == {k: list(P.TABLE5[s][k]) for k in P.METRICS}
    assert by["AGITSMC"]["rel_diff"]["IAE"][0] == pytest.approx((1.0 - 3.6090) / 3.6090)
    ours, paper = T5.rankings(rows, "ours"), T5.rankings(rows, "paper")
    assert ours["IAE"][0] == ["AGITSMC", "Case 1", "Case 3", "Case 2"]
    assert ours["ISV"][1] == ["Case 2", "Case 3", "Case 1", "AGITSMC"]
    assert paper["IAE"][0] == ["AGITSMC", "Case 1", "Case 3", "Case 2"]
    assert paper["ISV"][0] == ["AGITSMC", "Case 1", "Case 2", "Case 3"]
    assert by["Case 3"]["rank_paper"]["ISV"] == [4, 4]
    assert by["AGITSMC"]["rank_ours"]["ISV"] == [1, 4]
    # a stopped run: no numbers, status shown, left out of our ranking
    ms["Case 3"] = fake_metrics(status="t = 3.2 s: arm 2, joint 1: left the QPPC domain")
    rows = T5.build_table5(ms)
    by = {r["strategy"]: r for r in rows}
    assert by["Case 3"]["ours"] is None and "QPPC" in by["Case 3"]["status"]
    assert T5.rankings(rows)["IAE"][0] == ["AGITSMC", "Case 1", "Case 2"]
    # writers
    T5.write_table5_csv(rows, tmp_path / "table5.csv")
    T5.write_table5_md(rows, tmp_path / "table5.md")
    lines = list(csv.DictReader((tmp_path / "table5.csv").open()))
    assert len(lines) == 4 * 3 * 2
    cell = [x for x in lines if x["strategy"] == "Case 2" and x["metric"] == "ITAE" and x["joint"] == "2"][0]
    assert float(cell["paper"]) == 124.0548 and cell["label"] == "case_2"
    md = (tmp_path / "table5.md").read_text()
    assert "156.3586" in md and "96.6866" in md and "stopped: t = 3.2 s" in md
    assert "AGITSMC < Case 1 < Case 2" in md


def test_max_position_error_claim_holds_and_fails():
    base = np.array([[0.10, 0.08], [0.12, 0.09]])
    ms = {"AGITSMC": fake_metrics(max_E=(0.7 * base).tolist()),
          "Case 1": fake_metrics(max_E=base.tolist()),
          "Case 2": fake_metrics(max_E=(1.2 * base).tolist()),
          "Case 3": fake_metrics(max_E=(1.1 * base).tolist())}
    c = C.claim_max_position_error_reduction(ms)
    assert set(c) == {"id", "claim", "paper", "measured", "holds", "note"}
    assert c["holds"] is True
    assert c["measured"]["max"] == pytest.approx(1 - 0.7 / 1.2)
    assert c["measured"]["max_case"] == "Case 2"
    np.testing.assert_allclose(c["measured"]["per_case"]["Case 1"]["per_arm_joint"], 0.3)
    assert c["measured"]["per_case"]["Case 3"]["formation"] == pytest.approx(1 - 0.7 / 1.1)
    json.dumps(c, allow_nan=False)
    # AGITSMC worse than Case 1 at formation level -> fails even if it beats the others
    ms["Case 1"] = fake_metrics(max_E=(0.6 * base).tolist())
    c = C.claim_max_position_error_reduction(ms)
    assert c["holds"] is False and "Case 1" in c["note"]
    # better everywhere but by only 5 %: below half of 25 % -> fails
    ms2 = {"AGITSMC": fake_metrics(max_E=(0.95 * base).tolist()),
           "Case 1": fake_metrics(max_E=base.tolist())}
    assert C.claim_max_position_error_reduction(ms2, baselines=["Case 1"])["holds"] is False
    # proposed run stopped -> not evaluable, does not hold
    ms2["AGITSMC"] = fake_metrics(status="diverged")
    c = C.claim_max_position_error_reduction(ms2)
    assert c["holds"] is False and c["note"].startswith("not evaluable")


def test_reduction_claims_from_real_metrics():
    meta = make_meta()
    ms = {lab: M.compute_metrics(make_traj(duration=30.0, scale=sc), meta, Ta=20.0)
          for lab, sc in (("agitsmc", 1.0), ("case1", 1.25), ("case2", 1.5), ("case3", 2.0))}
    c = C.claim_max_position_error_reduction(ms)
    assert c["holds"] and c["measured"]["max"] == pytest.approx(0.5)
    assert c["measured"]["max_case"] == "Case 3"
    c = C.claim_peak_torque_reduction(ms)
    assert c["holds"] and c["measured"]["per_case"]["Case 1"]["formation"] == pytest.approx(0.2)
    short = {k: M.compute_metrics(make_traj(duration=10.0), meta, Ta=20.0) for k in ("AGITSMC", "Case 1")}
    c = C.claim_max_position_error_reduction(short)
    assert not c["holds"] and "no sample after Ta" in c["note"]


def test_peak_torque_claim():
    base = np.array([[40.0, 30.0]])
    ms = {"AGITSMC": fake_metrics(peak=(0.8 * base).tolist()),
          "Case 1": fake_metrics(peak=base.tolist()),
          "Case 2": fake_metrics(peak=(0.9 * base).tolist())}
    c = C.claim_peak_torque_reduction(ms)
    assert c["holds"] is True and c["paper"]["value"] == 0.165
    assert c["measured"]["max"] == pytest.approx(0.2)
    assert "Case 3" in c["note"]                    # not run: said so
    ms["Case 2"] = fake_metrics(peak=(0.79 * base).tolist())
    assert C.claim_peak_torque_reduction(ms)["holds"] is False
    assert C.claim_peak_torque_reduction(ms, window="after_Ta")["id"] == "peak_torque_reduction_after_Ta"


def test_lowest_indices_claims():
    ms = table_metrics(("AGITSMC", "Case 1", "Case 3", "Case 2"))
    cl = {c["id"]: c for c in C.claims_lowest_indices(ms)}
    assert cl["lowest_IAE"]["holds"] and cl["lowest_ITAE"]["holds"]
    assert cl["lowest_ISV"]["holds"] is False              # joint 2 reversed
    assert "joint 2" in cl["lowest_ISV"]["note"]
    assert cl["lowest_ISV"]["measured"]["proposed_rank"] == [1, 4]
    ms = table_metrics(("Case 1", "AGITSMC", "Case 3", "Case 2"))
    assert not any(c["holds"] for c in C.claims_lowest_indices(ms))
    # a tie is not "lowest"
    ms = table_metrics(("AGITSMC", "Case 1"))
    ms["Case 1"]["per_joint"] = ms["AGITSMC"]["per_joint"]
    assert not C.claims_lowest_indices(ms)[0]["holds"]


def test_learner_claims():
    cn = fake_metrics(settle=12.0, mean_last=0.001)
    ac = fake_metrics(settle=20.0, mean_last=0.002)
    assert C.claim_cnnodp_faster(cn, ac)["holds"] is True
    assert C.claim_cnnodp_smaller_error(cn, ac)["holds"] is True
    assert C.claim_cnnodp_faster(ac, cn)["holds"] is False
    assert C.claim_cnnodp_smaller_error(ac, cn)["holds"] is False
    # within the 5 % margin: not "faster"
    assert C.claim_cnnodp_faster(fake_metrics(settle=19.5), ac)["holds"] is False
    # actor-critic never settles, CNNODP does
    assert C.claim_cnnodp_faster(cn, fake_metrics(settle=None))["holds"] is True
    assert C.claim_cnnodp_faster(fake_metrics(settle=None), ac)["holds"] is False
    c = C.claim_cnnodp_faster(cn, fake_metrics(status="stopped"))
    assert c["holds"] is False and c["note"].startswith("not evaluable")


def test_learner_claims_from_real_metrics():
    meta = make_meta()
    fast = M.compute_metrics(make_traj(duration=150.0, scale=0.5), meta, Ta=20.0)
    slow = M.compute_metrics(make_traj(duration=150.0, scale=1.0), meta, Ta=20.0)
    assert fast["convergence"]["settling_time_s"] < slow["convergence"]["settling_time_s"]
    assert C.claim_cnnodp_faster(fast, slow)["holds"]
    assert C.claim_cnnodp_smaller_error(fast, slow)["holds"]
    assert not C.claim_cnnodp_smaller_error(slow, fast)["holds"]


def test_cost_ratio_claim():
    c = C.claim_critic_cost_ratio([1.0, 1.1, 0.9, 5.0, 0.95], [2.0, 2.1, 1.9])
    assert c["holds"] is True and c["measured"]["ratio"] == pytest.approx(1.0 / 2.0)
    assert C.claim_critic_cost_ratio([1.8], [2.0])["holds"] is False
    assert C.claim_critic_cost_ratio([0.5], [2.0])["holds"] is False      # 0.25: far less than half
    assert C.claim_critic_cost_ratio([], [2.0])["holds"] is False
    times = LC.measure_step_cost(lambda: sum(range(100)), repeats=3, number=5)
    assert len(times) == 3 and all(x > 0 for x in times)


def test_claims_json_and_report(tmp_path):
    ms = table_metrics()
    for k, s in enumerate(["AGITSMC", "Case 1", "Case 3", "Case 2"]):
        ms[s]["max_abs_E_after_Ta"]["per_arm"] = [[0.1 * (1 + 0.3 * k)] * 2]
        ms[s]["peak_abs_tau"]["per_arm"] = [[10 * (1 + 0.1 * k)] * 2]
    claims = [C.claim_max_position_error_reduction(ms), C.claim_peak_torque_reduction(ms),
              *C.claims_lowest_indices(ms), C.claim_critic_cost_ratio([1.0], [1.05])]
    R.write_claims_json(claims, tmp_path / "claims.json")
    back = json.loads((tmp_path / "claims.json").read_text())
    assert [c["id"] for c in back] == ["max_position_error_reduction", "peak_torque_reduction",
                                       "lowest_IAE", "lowest_ITAE", "lowest_ISV", "critic_only_half_cost"]
    assert all(set(c) == set(C.CLAIM_KEYS) for c in back)
    rows = T5.build_table5(ms)
    fig = tmp_path / "fig10_convergence_joint1.png"
    fig.write_bytes(b"x")
    R.write_report_md(tmp_path / "report.md", table_rows=rows, claims=back, runs=ms,
                      what_was_run="Four surfaces, 350 s.", discussion="Because.",
                      figures=[fig])
    rep = (tmp_path / "report.md").read_text()
    assert "Four surfaces" in rep and "### Claims that hold" in rep
    assert "critic_only_half_cost" in rep.split("do not hold")[1]
    assert "(fig10_convergence_joint1.png)" in rep and "108.4324" in rep
    with pytest.raises(ParameterError):
        R.write_claims_json([{"id": "x"}], tmp_path / "bad.json")
