"""The run result type (mmctl.sim.results.SimulationResult), its one loader, and the one
JSON converter (mmctl._io.to_jsonable / from_jsonable)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mmctl import _io
from mmctl.analysis import metrics as M
from mmctl.errors import MmctlError
from mmctl.sim import results as rio
from mmctl.sim.results import INTEGRAL_SHAPES, TRAJ_SHAPES, ResultError, SimulationResult


def synthetic(T=11, n=3, N=2, K=4, logged=None):
    """Arrays of every documented name with the documented shapes (zeros/ones)."""
    m = n if logged is None else len(logged)
    dims = {"T": T, "n": m, "N": N, "K": K}
    traj = {k: np.ones(tuple(dims[a] for a in axes)) for k, axes in TRAJ_SHAPES.items()}
    traj["t"] = np.linspace(0.0, 1.0, T)
    integrals = {k: np.zeros((n, N)) for k in INTEGRAL_SHAPES}
    meta = {"scenario": "synthetic", "status": "ok", "n": n, "dof": N,
            "arms": ["R-1"] * n, "qppc": {"beta0": 10.0, "beta_inf": 0.5, "Ta": 20.0}}
    if logged is not None:
        meta["log_arms"] = list(logged)
    return traj, integrals, meta


def test_architecture_names_are_the_ones_checked():
    # docs/architecture.md lists the arrays; the validator must know exactly those
    assert set(TRAJ_SHAPES) == {"t", "q", "dq", "qhat", "v", "h", "E", "e", "sigma", "tau_h",
                                "tau_cmd", "tau_applied", "gamma1", "gamma2", "theta", "beta",
                                "envelope", "q_L", "v_0", "h_0"}
    assert set(INTEGRAL_SHAPES) == {"IAE", "ITAE", "ISV", "ISV_feedback", "tau_reversals_per_s",
                                    "max_abs_E_after_Ta", "max_abs_tracking_error_after_Ta",
                                    "peak_abs_tau", "peak_abs_tau_after_Ta"}


def test_a_well_formed_result_passes_and_a_wrong_shape_is_named():
    traj, ig, meta = synthetic()
    r = SimulationResult(scenario=None, traj=traj, integrals=ig, meta=meta)
    assert r.ok and r.T == 11 and list(r.logged_arms) == [0, 1, 2]
    bad = dict(traj, E=np.ones((11, 3, 3)))
    with pytest.raises(ResultError, match=r"E must have shape \(T=11, n=3, N=2\), got \(11, 3, 3\)"):
        SimulationResult(scenario=None, traj=bad, integrals=ig, meta=meta)
    with pytest.raises(ResultError, match="unknown trajectory array 'Q'"):
        SimulationResult(scenario=None, traj=dict(traj, Q=traj["q"]), integrals=ig, meta=meta)
    with pytest.raises(ResultError, match="IAE must have shape"):
        SimulationResult(scenario=None, traj=traj, integrals=dict(ig, IAE=np.zeros((2, 2))),
                         meta=meta)
    with pytest.raises(ResultError, match="theta must have shape"):
        SimulationResult(scenario=None, traj=dict(traj, theta=np.ones((11, 3, 2))), integrals=ig,
                         meta=meta)
    with pytest.raises(ResultError, match="t must have shape"):
        SimulationResult(scenario=None, traj=dict(traj, t=np.ones((11, 1))), integrals=ig,
                         meta=meta)
    assert issubclass(ResultError, MmctlError)


def test_an_engine_result_must_hold_every_name():
    traj, ig, meta = synthetic()
    del traj["gamma2"]
    SimulationResult(scenario=None, traj=traj, integrals=ig, meta=meta)   # loaded: a subset is fine
    with pytest.raises(ResultError, match="missing gamma2"):
        SimulationResult(scenario=object(), traj=traj, integrals=ig, meta=meta)


def test_log_arms_selects_the_arm_axis_of_the_logged_arrays():
    traj, ig, meta = synthetic(n=5, logged=[2, 5])                       # 1-based
    r = SimulationResult(scenario=None, traj=traj, integrals=ig, meta=meta)
    assert list(r.logged_arms) == [1, 4]
    assert r.integrals["IAE"].shape == (5, 2)                            # all arms
    with pytest.raises(ResultError, match=r"n=2"):
        SimulationResult(scenario=None, traj=dict(traj, q=np.ones((11, 5, 2))), integrals=ig,
                         meta=meta)
    for sel in ([0, 1], [6], [2, 2], [], [1.5]):
        with pytest.raises(ResultError, match="log_arms"):
            SimulationResult(scenario=None, traj=traj, integrals=ig, meta=dict(meta, log_arms=sel))


def test_json_converter_round_trip():
    obj = {"a": np.array([1.0, np.nan, np.inf, -np.inf]), "b": (np.int64(3), np.bool_(True)),
           "c": {"d": np.float32(0.5)}, 4: None}
    j = _io.to_jsonable(obj)
    assert j == {"a": [1.0, None, "inf", "-inf"], "b": [3, True], "c": {"d": 0.5}, "4": None}
    text = _io.dumps_json(obj)
    assert "NaN" not in text and "Infinity" not in text
    back = _io.from_jsonable(json.loads(text))
    assert back["a"][:2] == [1.0, None] and back["a"][2] == math.inf and back["a"][3] == -math.inf
    with pytest.raises(TypeError):
        _io.to_jsonable({"x": object()})


def test_save_and_load_a_folder_gives_the_same_result(tmp_path):
    traj, ig, meta = synthetic()
    meta["fault_end"] = math.inf                                        # survives the round trip
    rio.atomic_save_npz(tmp_path / "trajectory.npz", traj)
    rio.atomic_write_json(tmp_path / "meta.json", meta)
    m = M.compute_metrics(traj, meta, integrals=ig)
    M.write_metrics_json(tmp_path / "metrics.json", m)
    r = rio.load_result(tmp_path, require=("t", "q", "E"))
    assert r.scenario is None and r.error is None and r.folder == tmp_path and r.integrals == {}
    assert r.meta["fault_end"] == math.inf and r.meta["qppc"] == meta["qppc"]
    assert r.metrics["per_arm"]["IAE"] == ig["IAE"].tolist()
    for k, a in traj.items():
        np.testing.assert_array_equal(r.traj[k], a)
    with pytest.raises(rio.ResultFolderError, match="has no 'nope' array"):
        rio.load_result(tmp_path, require=("nope",))
    (tmp_path / "meta.json").write_text(json.dumps(dict(meta, dof=3)))
    with pytest.raises(rio.ResultFolderError, match=r"trajectory.npz: q must have shape"):
        rio.load_result(tmp_path)


def test_metrics_beta_and_envelope_come_from_the_qppc_component():
    from mmctl.control.qppc import QPPC, QPPCParams
    meta = {"qppc": {"beta0": 10.0, "beta_inf": 0.5, "Ta": 20.0}}
    t = np.linspace(0.0, 30.0, 301)
    env = M.envelope_from({"t": t}, meta)
    q = QPPC(QPPCParams(10.0, 0.5, 20.0))
    assert np.array_equal(env, np.array([q.envelope(x) for x in t]))
    # the oracle: eq. 14 written out, envelope tan(pi beta / 2) once beta < 1
    s = np.clip((20.0 - t) / 20.0, 0.0, None)
    beta = 9.5 * s * s + 0.5
    with np.errstate(over="ignore"):
        want = np.where(beta < 1, np.tan(np.pi * beta / 2), np.inf)
    np.testing.assert_allclose(env, want, rtol=1e-12)
    assert M.beta_inf_of({"t": t}, meta) == 0.5


def test_a_run_that_stopped_before_Ta_has_na_not_zero():
    traj, ig, meta = synthetic(T=50)
    traj["t"] = np.linspace(0.0, 4.9, 50)
    traj["beta"] = 10.0 * np.ones(50)
    traj["envelope"] = np.full(50, np.inf)
    meta.update(status="t = 4.9 s: q went non-finite", partial=True, t_end=4.9)
    m = M.compute_metrics(traj, meta, integrals=ig)
    assert m["tau_reversals_per_s"] is None and m["tau_reversals_per_s_max"] is None
    assert m["envelope_violations"] is None and m["envelope_violations_detail"]["samples_checked"] == 0
    assert m["max_abs_E_after_Ta"]["overall"] is None and m["tau_sign_changes_per_s"] is None
    # the same run reaching past Ta measures them (0 reversals is then a real 0)
    traj2, ig2, meta2 = synthetic(T=50)
    traj2["t"] = np.linspace(0.0, 49.0, 50)
    traj2["envelope"] = np.ones(50) * 2.0
    traj2["beta"] = np.full(50, 0.5)
    m2 = M.compute_metrics(traj2, dict(meta2, t_end=49.0), integrals=ig2)
    assert m2["tau_reversals_per_s"] == 0.0 and m2["envelope_violations"] == 0


@pytest.mark.parametrize("integrator", ["semi-implicit-euler", "rk4"])
def test_the_engine_output_is_a_valid_result_and_loads_back_equal(tmp_path, integrator):
    from mmctl.analysis.pipeline import save_result
    from mmctl.sim.engine import simulate
    from mmctl.sim.scenario import load_scenario
    scen = load_scenario("paper").with_overrides({"simulation": {"integrator": integrator}})
    res = simulate(scen, duration=0.05, progress=False)
    checked = SimulationResult(scenario=res.scenario, traj=res.traj, integrals=res.integrals,
                               meta=res.meta, status=res.status, wall_time_s=res.wall_time_s,
                               error=res.error)
    assert checked.traj["theta"].shape[:3] == (checked.T, 7, 2)
    metrics = save_result(res, tmp_path / "r", figures=False)
    back = rio.load_result(tmp_path / "r")
    assert set(back.traj) == set(TRAJ_SHAPES) and back.status == res.status
    for k, a in res.traj.items():
        np.testing.assert_array_equal(back.traj[k], a)
    assert back.metrics == json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert back.metrics["per_joint"] == metrics["per_joint"]


def test_the_viewer_draws_the_logged_arms_at_their_own_bases(tmp_path):
    from mmctl.viz import meshcat_html as mh
    t = np.linspace(0.0, 1.0, 11)
    q = np.zeros((11, 2, 2))
    meta = {"scenario": "sub", "status": "ok", "arms": ["R-1", "R-2", "R-3"], "n": 3, "dof": 2,
            "base_poses": [[8.0 * k, 0, 0, 0, 0, 0] for k in range(3)], "log_arms": [1, 3]}
    rio.atomic_save_npz(tmp_path / "trajectory.npz", {"t": t, "q": q})
    rio.atomic_write_json(tmp_path / "meta.json", meta)
    html = mh.render_run_html(tmp_path, snapshot_time=0.5).read_text()
    tf = {c["path"]: np.array(c["matrix"]).reshape(4, 4).T
          for c in mh.read_scene_commands(html) if c["type"] == "set_transform"}
    bases = sorted(p for p in tf if p.count("/") == 3 and p.startswith("/meshcat/formation/arm"))
    assert bases == ["/meshcat/formation/arm0_R-1", "/meshcat/formation/arm1_R-3"]
    assert np.allclose(tf[bases[1]][:3, 3], [16.0, 0, 0])      # arm 3's base, not arm 2's


# ------------------------------------------------- issue 21: the result object's API
def _random_result(T=7, n=6, N=3, K=4, logged=(2, 5, 6), seed=0):
    rng = np.random.default_rng(seed)
    traj, ig, meta = synthetic(T=T, n=n, N=N, K=K, logged=logged)
    traj = {k: (a if k == "t" else rng.normal(size=a.shape)) for k, a in traj.items()}
    traj["q"][3, 1, 2] = np.nan                      # a non-finite sample survives as is
    return SimulationResult(scenario=None, traj=traj, integrals=ig, meta=meta)


def test_to_dataframe_pivots_back_to_the_arrays_exactly():
    r = _random_result()
    df = r.to_dataframe()
    assert list(df.columns) == ["t", "arm", "joint", "signal", "value"]
    t = r.traj["t"]
    expected_rows = sum(a.size for k, a in r.traj.items() if k != "t")
    assert len(df) == expected_rows
    for name, a in r.traj.items():
        if name == "t":
            continue
        parts = [(f"theta_{k + 1}", a[..., k]) for k in range(a.shape[-1])] \
            if name == "theta" else [(name, a)]
        for label, arr in parts:
            sub = df[df["signal"] == label]
            it = np.searchsorted(t, sub["t"].to_numpy())
            assert np.array_equal(t[it], sub["t"].to_numpy())
            back = np.full(arr.shape, -1e300)
            if arr.ndim == 3:                           # arm numbers are 1-based, logged ones
                pos = {a_id: p for p, a_id in enumerate(r.logged_arm_ids)}
                ia = np.array([pos[a_id] for a_id in sub["arm"]])
                back[it, ia, sub["joint"].to_numpy() - 1] = sub["value"].to_numpy()
            elif arr.ndim == 2:
                assert (sub["arm"] == 0).all()
                back[it, sub["joint"].to_numpy() - 1] = sub["value"].to_numpy()
            else:
                assert (sub["arm"] == 0).all() and (sub["joint"] == 0).all()
                back[it] = sub["value"].to_numpy()
            np.testing.assert_array_equal(back, arr)    # every cell, nan where nan
    assert set(df.loc[df["signal"] == "q", "arm"]) == {2, 5, 6}


def test_to_dataframe_filters_signals_and_names_an_unknown_one():
    r = _random_result()
    df = r.to_dataframe(["E", "theta"])
    assert set(df["signal"].unique()) == {"E", "theta_1", "theta_2", "theta_3", "theta_4"}
    assert len(df) == r.traj["E"].size + r.traj["theta"].size
    one = r.to_dataframe("tau_cmd")
    np.testing.assert_array_equal(one["value"].to_numpy(), r.traj["tau_cmd"].reshape(-1))
    assert len(r.to_dataframe(["theta_2"])) == r.traj["theta"][..., 1].size
    with pytest.raises(ResultError, match="unknown signal 'tau'"):
        r.to_dataframe(["tau"])


def test_logged_arm_ids_are_one_based_and_match_meta():
    r = _random_result(logged=(2, 5, 6))
    assert list(r.logged_arm_ids) == [2, 5, 6] == r.meta["log_arms"]
    assert list(r.logged_arms) == [1, 4, 5]             # 0-based positions, for indexing
    traj, ig, meta = synthetic(n=4)
    full = SimulationResult(scenario=None, traj=traj, integrals=ig, meta=meta)
    assert list(full.logged_arm_ids) == [1, 2, 3, 4]


def test_repr_is_short_and_says_what_the_result_is():
    r = _random_result()
    text = repr(r)
    assert len(text) <= 400, len(text)
    for part in ("scenario='synthetic'", "status='ok'", "t_end=1.0", "13 arrays (7, 3, 3)",
                 "theta (7, 3, 3, 4)"):
        assert part in text, (part, text)
    long = SimulationResult(scenario=None, traj=r.traj, integrals={}, meta=r.meta,
                            status="t = 3.0 s: " + "x" * 500)
    assert len(repr(long)) <= 400


def test_simulate_fills_the_metrics_that_metrics_json_holds(tmp_path):
    from mmctl.analysis.pipeline import save_result
    from mmctl.sim.engine import simulate
    from mmctl.sim.scenario import load_scenario
    scen = load_scenario("paper", sets=["simulation.log_dt=0.005"])
    res = simulate(scen, duration=0.05, progress=False)
    assert res.metrics and res.metrics["status"] == "ok" and res.metrics["arms"] == 7
    # the same dict compute_metrics gives, and the very content of metrics.json
    assert res.metrics == M.compute_metrics(res.traj, res.meta, Ta=scen.qppc.Ta,
                                            integrals=res.integrals)
    save_result(res, tmp_path / "r", figures=False)
    on_disk = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert json.loads(_io.dumps_json(res.metrics)) == on_disk
    back = rio.load_result(tmp_path / "r")
    assert json.loads(_io.dumps_json(back.metrics)) == on_disk
    assert len(repr(res)) <= 400 and "scenario='paper'" in repr(res)


def test_a_trajectory_whose_headers_lie_or_that_is_too_large_is_refused_before_reading(
        tmp_path, monkeypatch):
    import io
    import zipfile
    traj, ig, meta = synthetic()
    rio.atomic_save_npz(tmp_path / "trajectory.npz", traj)
    rio.atomic_write_json(tmp_path / "meta.json", meta)
    total = sum(a.nbytes for a in traj.values())
    assert rio.load_result(tmp_path).ok                                   # as written: fine
    # the archive's own arrays, counted from their headers: over a limit one byte short
    monkeypatch.setenv("MMCTL_MAX_TRAJECTORY_BYTES", str(total - 1))
    with pytest.raises(rio.ResultFolderError, match=r"trajectory.npz: its arrays take .* "
                                                    r"MMCTL_MAX_TRAJECTORY_BYTES"):
        rio.load_result(tmp_path)
    monkeypatch.setenv("MMCTL_MAX_TRAJECTORY_BYTES", str(total))
    assert rio.load_result(tmp_path).ok
    # a header that declares 10^10 doubles over 16 bytes: a zip bomb's shape, refused
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False,
                                               "shape": (10 ** 10,)})
    with zipfile.ZipFile(tmp_path / "trajectory.npz", "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("t.npy", buf.getvalue() + b"\0" * 16)
    with pytest.raises(rio.ResultFolderError, match=r"t.npy declares \(10000000000,\) "
                                                    r"float64 .* a corrupt file"):
        rio.load_result(tmp_path)
