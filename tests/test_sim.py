"""Closed-loop engine, scenario files and result folders (issue 4)."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from mmctl.errors import ScenarioError
from mmctl.sim import results as rio
from mmctl.sim.engine import simulate
from mmctl.sim.scenario import builtin_path, load_scenario, scenario_from_dict
import tomllib


def _raw(name="paper"):
    return tomllib.loads(builtin_path(name).read_text())


def _scen(overrides: dict, name="paper"):
    base = load_scenario(name)
    return base.with_overrides(overrides)


# ----------------------------------------------------------------------------- scenarios
def test_builtin_scenarios_load():
    for name in ("paper", "paper-literal", "ur5-formation"):
        s = load_scenario(name)
        assert s.n >= 1 and s.simulation.dt > 0


def test_literal_scenario_is_tables_2_3_as_printed():
    s = load_scenario("paper-literal")
    assert s.formation.arms == tuple(f"R-{k}" for k in range(1, 8))
    assert s.formation.gravity == "paper" and s.formation.paper_gravity == (9.8, 9.8)
    assert s.feedforward.kind == "none"
    assert (s.observer.g1, s.observer.g2, s.observer.g3, s.observer.g4) == (5, 4, 7, 8)
    assert (s.qppc.beta0, s.qppc.beta_inf, s.qppc.Ta) == (10, 0.5, 20)
    assert s.faults[0].Phi == 0.01
    assert s.learner.params.lam == 10 and s.learner.params.L == 10


def test_unknown_key_is_named(tmp_path):
    raw = _raw()
    raw["qppc"]["betta0"] = 3.0
    with pytest.raises(ScenarioError, match="betta0"):
        scenario_from_dict(raw, source="my.toml")


def test_unknown_key_in_file_names_key_and_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(builtin_path("paper").read_text().replace("[qppc]", "[qppc]\nfoo = 1"))
    with pytest.raises(ScenarioError) as ei:
        load_scenario(p)
    assert "foo" in str(ei.value) and "bad.toml" in str(ei.value)


def test_negative_step_rejected():
    raw = _raw()
    raw["simulation"]["dt"] = -0.001
    with pytest.raises(ScenarioError, match="dt"):
        scenario_from_dict(raw)


def test_unreachable_graph_rejected():
    raw = _raw()
    raw["graph"]["edges"] = [[1, 2], [2, 3]]          # followers 5, 6, 7 cut off from 4
    raw["graph"]["pinned"] = [1, 4]
    with pytest.raises(ScenarioError, match="5"):
        scenario_from_dict(raw)


def test_bad_gain_rejected_with_field_name():
    raw = _raw()
    raw["surface"]["a1"] = -1.0
    with pytest.raises(ScenarioError, match="a1"):
        scenario_from_dict(raw)


# ----------------------------------------------------------------------------- engine
def test_observer_errors_fall():
    res = simulate(load_scenario("paper"), duration=3.0, progress=False)
    assert res.ok, res.status
    tr = res.traj
    err = np.abs(tr["qhat"] - tr["q_L"][:, None, :]).max(axis=(1, 2))
    assert err[-1] < 0.05 * err[0]


def test_error_enters_and_stays_in_short_Ta_envelope():
    scen = _scen({"qppc": {"Ta": 4.0, "beta0": 10.0, "beta_inf": 0.5}})
    res = simulate(scen, duration=7.0, progress=False)
    assert res.ok, res.status
    tr = res.traj
    after = tr["t"] >= 4.0
    env = tr["envelope"][after]
    assert np.isfinite(env).all()
    assert (np.abs(tr["E"][after]) < env[:, None, None]).all()


def _fault_scenario(enabled: bool):
    # a 50 % loss of effectiveness plus a 0.3 N*m additive fault on every joint from
    # t = 5 s, after the (short, Ta = 4 s) transient
    return _scen({"qppc": {"Ta": 4.0},
                  "faults": [{"Phi": 0.5, "delta_bias": 0.3, "delta_amp": 0.0,
                              "delta_omega": 0.0, "onset": 5.0}],
                  "compensation": {"enabled": enabled}})


def test_compensation_beats_no_compensation_under_fault():
    on = simulate(_fault_scenario(True), duration=12.0, progress=False)
    off = simulate(_fault_scenario(False), duration=12.0, progress=False)
    assert on.ok and off.ok
    late = on.traj["t"] >= 7.0
    e_on = np.abs(on.traj["E"][late]).mean()
    e_off = np.abs(off.traj["E"][late]).mean()
    assert e_on < 0.8 * e_off, (e_on, e_off)


def test_blow_up_stops_with_time_and_state():
    res = simulate(load_scenario("paper-literal"), duration=40.0, progress=False)
    assert not res.ok
    assert "t = " in res.status and "arm" in res.status
    assert res.error is not None and res.error.time is not None and res.error.time < 40.0
    assert len(res.traj["t"]) >= 1


# ----------------------------------------------------------------------------- results
def test_results_written_complete(tmp_path):
    from mmctl.analysis.pipeline import run_and_save
    res, metrics, out = run_and_save(load_scenario("paper"), tmp_path / "r", duration=1.0,
                                     progress=False, figures=False)
    assert rio.is_complete(out)
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "ok" and len(m["per_joint"]["IAE"]) == 2
    loaded = rio.load_result(out)
    assert loaded.traj["q"].shape[1:] == (7, 2) and loaded.meta["n"] == 7


def test_interrupted_write_leaves_no_half_file(tmp_path):
    """Kill a writer in the middle of a large atomic write: the target is either the
    old complete file or absent, and no COMPLETE marker is left."""
    out = tmp_path / "res"
    script = textwrap.dedent(f"""
        import numpy as np, sys
        from mmctl.sim import results as rio
        out = rio.begin({str(out)!r})
        big = {{"x": np.random.default_rng(0).standard_normal((4000, 4000))}}
        print("writing", flush=True)
        rio.atomic_save_npz(out / "trajectory.npz", big)
        rio.finish(out)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not rio.is_complete(out)
    assert not (out / "trajectory.npz").exists()
    # only hidden temporaries may remain, never a file under the final name
    assert all(p.name.startswith(".") for p in out.iterdir())


@pytest.mark.parametrize("integrator", ["semi-implicit-euler", "rk4"])
def test_disturbance_and_fault_on_one_arm_only(integrator):
    """Γ and a fault on arm 3 from t = 1 s: the other arms are bit-identical to the run
    without them (each arm's plant and controller see only the shared observer), and
    arm 3 is identical until the onset and different after it."""
    calm = {"disturbance": {"amplitude": [0.0, 0.0]}, "faults": []}
    hit = {"disturbance": {"amplitude": [0.5, 0.5], "arms": [3], "onset": 1.0},
           "faults": [{"Phi": 0.7, "onset": 1.0, "arms": [3]}]}
    calm["simulation"] = hit["simulation"] = {"integrator": integrator}
    a = simulate(_scen(calm), duration=2.0, progress=False)
    b = simulate(_scen(hit), duration=2.0, progress=False)
    assert a.ok and b.ok
    others = [0, 1, 3, 4, 5, 6]
    np.testing.assert_array_equal(a.traj["q"][:, others], b.traj["q"][:, others])
    before = a.traj["t"] <= 1.0 + 1e-9
    np.testing.assert_array_equal(a.traj["q"][before, 2], b.traj["q"][before, 2])
    assert np.abs(a.traj["q"][~before, 2] - b.traj["q"][~before, 2]).max() > 1e-4


def test_disturbance_arm_out_of_range_rejected():
    raw = _raw()
    raw["disturbance"]["arms"] = [9]
    with pytest.raises(ScenarioError, match="arm 9"):
        scenario_from_dict(raw)


def _check_folder_invariants(out: Path) -> None:
    """Every file under its final name is complete; COMPLETE implies all of them."""
    names = {p.name for p in out.iterdir() if not p.name.startswith(".")}
    if "meta.json" in names:
        json.loads((out / "meta.json").read_text())
    if "metrics.json" in names:
        json.loads((out / "metrics.json").read_text())
    if "trajectory.npz" in names:
        with np.load(out / "trajectory.npz") as z:
            assert z["q"].ndim == 3 and np.isfinite(z["t"]).all()
    for png in (n for n in names if n.endswith(".png")):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert (out / png).read_bytes()[-8:-4] == b"IEND"
    if "COMPLETE" in names:
        assert {"meta.json", "metrics.json", "trajectory.npz"} <= names


@pytest.mark.parametrize("delay", [1.5] + [pytest.param(d, marks=pytest.mark.slow)
                                           for d in (2.5, 3.5, 4.5)])
def test_killed_run_leaves_only_complete_files(tmp_path, delay):
    """Kill `mmctl run` at several moments (during start-up, the simulation and the
    writing of results and figures) over a folder holding a previous complete result:
    whatever is left is complete, file by file, and COMPLETE only marks a whole set."""
    out = tmp_path / "res"
    first = subprocess.run([sys.executable, "-m", "mmctl", "run", "paper", "--duration", "1",
                            "--out", str(out), "--quiet"], capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    proc = subprocess.Popen([sys.executable, "-m", "mmctl", "run", "paper", "--duration",
                             "40", "--out", str(out), "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(delay)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _check_folder_invariants(out)
