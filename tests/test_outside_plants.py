"""``simulate`` on an outside plant (issue 19): the same controller step, then MuJoCo's or
Drake's step. The oracle is mmctl's own engine, whose plant is Pinocchio's ABA: two
independent rigid-body codes integrating the same URDF by the same scheme must give
the same closed loop to rounding."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from mmctl import load_scenario, simulate
from mmctl.errors import MmctlError

pytest.importorskip("mujoco")
pytest.importorskip("pydrake")


_ENGINE_RUNS: dict = {}


def _engine_run(scen, duration):
    """mmctl's own engine on ``scen`` (the oracle side), once per scenario and horizon
    in this module: the ur5 formation and the paper run are the oracle of both MuJoCo
    and Drake (a result is only read)."""
    key = (repr(scen), duration)
    if key not in _ENGINE_RUNS:
        _ENGINE_RUNS[key] = simulate(scen, duration=duration)
    return _ENGINE_RUNS[key]


def _gap(scen, engine, duration, **plant):
    a = _engine_run(scen, duration)
    b = simulate(scen.with_overrides({"plant": {"engine": engine, **plant}}), duration=duration)
    assert a.status == "ok" and b.status == "ok", (a.status, b.status)
    assert b.meta["plant"]["engine"] == engine
    return float(np.abs(a.traj["q"] - b.traj["q"]).max()), a, b


@pytest.mark.parametrize("engine", ["mujoco", "drake"])
def test_paper_on_a_rigid_outside_plant_matches_the_engine(engine):
    gap, a, b = _gap(load_scenario("paper"), engine, 20.0)
    assert gap <= 1e-10
    # and the metrics the engine accumulates in the same step
    for key in ("IAE", "max_abs_tracking_error_after_Ta"):
        np.testing.assert_allclose(b.integrals[key], a.integrals[key], rtol=1e-9, atol=1e-12)


def _any_arm(arm):
    return load_scenario("any-arm").with_overrides({
        "formation": {"arms": [arm] * 4},
        "disturbance": {"amplitude": 0.01, "bias": 0.005, "onset": 6.0},
        "faults": [{"arms": [2], "joints": [1, 2], "Phi": 0.8, "onset": 8.0}]})


# z1 on MuJoCo by default through test_urdf_dynamics_are_unmodelled_and_measurably_different
# and the robustness slice (closed loop, URDF dynamics) and test_plants (rigid M, h);
# its rigid closed-loop gap, like panda's and z1's on Drake, runs with -m slow
@pytest.mark.parametrize("arm, engine", [
    ("ur5", "mujoco"), ("panda", "mujoco"), ("ur5", "drake"),
    pytest.param("z1", "mujoco", marks=pytest.mark.slow),
    pytest.param("panda", "drake", marks=pytest.mark.slow),
    pytest.param("z1", "drake", marks=pytest.mark.slow)])
def test_any_arm_on_a_rigid_outside_plant_matches_the_engine(arm, engine):
    gap, _, _ = _gap(_any_arm(arm), engine, 15.0)
    assert gap <= 1e-10


def test_rk4_on_both_sides_without_a_disturbance():
    scen = _any_arm("ur5").with_overrides({"simulation": {"integrator": "rk4"},
                                            "disturbance": {"amplitude": 0.0, "bias": 0.0}})
    gap, _, _ = _gap(scen, "mujoco", 8.0)
    assert gap <= 1e-10


def test_urdf_dynamics_are_unmodelled_and_measurably_different():
    # z1's URDF declares joint damping and friction: the controller does not know them
    scen = _any_arm("z1")
    gap, a, b = _gap(scen, "mujoco", 8.0, dynamics="urdf")
    assert gap > 1e-6
    assert b.meta["plant"]["dynamics"] == "urdf"
    # and the controller still holds the formation on it
    assert float(np.max(b.integrals["max_abs_tracking_error_after_Ta"])) < 0.02


def test_a_plant_object_and_a_joint_mismatch():
    from mmctl.plants import MujocoPlant
    from mmctl.sim.system import System
    scen = _any_arm("ur5")
    sysm = System(scen)
    other = MujocoPlant(["panda"] * 4, sysm.dynamics.base_poses, gravity="physical",
                        dt=scen.simulation.dt)
    with pytest.raises(MmctlError, match="joint names differ|joints"):
        simulate(scen, duration=0.01, system=sysm, plant=other)


def test_outside_plant_refuses_mmctl_friction_at_load():
    for key in ("viscous", "coulomb"):
        with pytest.raises(MmctlError, match=rf"\[plant\] {key} = 0.1: .*engine = \"mujoco\""):
            load_scenario("any-arm").with_overrides({"plant": {"engine": "mujoco",
                                                               key: 0.1}})
    with pytest.raises(MmctlError, match=r"\[plant\] engine = \"bullet\""):
        load_scenario("any-arm").with_overrides({"plant": {"engine": "bullet"}})


def test_cli_run_on_mujoco_records_the_plant(tmp_path, capfd):
    out = tmp_path / "r"
    p = subprocess.run([sys.executable, "-m", "mmctl", "run", "paper", "--plant", "mujoco",
                        "--duration", "1", "--out", str(out), "--no-figures", "--quiet"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    import json
    meta = json.loads((out / "meta.json").read_text())
    assert meta["plant"]["engine"] == "mujoco" and meta["plant"]["dynamics"] == "rigid"
    # the refusal through mmctl.cli.main, what the entry point above calls (argparse's
    # usage error: exit 2); a fresh interpreter would add ~4 s of imports
    from mmctl.cli import main
    with pytest.raises(SystemExit) as exc:
        main(["run", "--plant", "mujoco:soft"])
    err = capfd.readouterr().err
    assert exc.value.code == 2 and "rigid or urdf" in err.strip().splitlines()[-1], err


@pytest.mark.slow
def test_full_paper_run_on_mujoco_matches_the_engine():
    gap, _, _ = _gap(load_scenario("paper"), "mujoco", 350.0)
    assert gap <= 1e-9


def _config(q, model):
    """Pinocchio's configuration of angles q for a model whose joints may be continuous
    (nq = 2: cos, sin)."""
    out = []
    for j in range(1, model.njoints):
        th = q[model.joints[j].idx_v]
        out += [np.cos(th), np.sin(th)] if model.joints[j].nq == 2 else [th]
    return np.array(out)


@pytest.mark.parametrize("engine", ["mujoco", "drake"])
def test_mass_error_perturbs_the_outside_plant_by_the_seeded_urdf_law(engine):
    """[plant] mass_error on an outside plant: the simulator's M(q) is that of the URDF
    text perturbed per link (checked by Pinocchio on the same text), the draws are
    seeded, one per arm, and they move M by the order of the error."""
    import pinocchio as pin
    from mmctl.models import load_arm
    from mmctl.plants.urdf_prep import simulator_urdf
    from mmctl.sim.plants_factory import make_plant
    scen = load_scenario("any-arm").with_overrides({
        "formation": {"arms": ["z1"] * 4},
        "plant": {"engine": engine, "mass_error": 0.2, "seed": 3}})
    plant = make_plant(scen, engine)
    N = plant.N
    q = np.random.default_rng(0).uniform(-1.5, 1.5, (4, N))
    M = plant.mass_matrix(q)
    rng = np.random.default_rng(3)
    arm = load_arm("z1")
    blocks = []
    for i in range(4):
        model = pin.buildModelFromXML(simulator_urdf(arm, "rigid", mass_error=0.2, rng=rng))
        Mi = pin.crba(model, model.createData(), _config(q[i], model))
        blocks.append(np.triu(Mi) + np.triu(Mi, 1).T)
        np.testing.assert_allclose(M[i * N:(i + 1) * N, i * N:(i + 1) * N], blocks[-1],
                                   rtol=1e-10, atol=1e-12)
    nominal = make_plant(scen.with_overrides({"plant": {"mass_error": 0.0}}), engine)
    M0 = nominal.mass_matrix(q)
    rel = np.abs(M - M0).max() / np.abs(M0).max()
    assert 1e-3 < rel < 1.2 ** 3 - 1          # moved, by no more than the law allows
    assert np.abs(blocks[0] - blocks[1]).max() > 1e-6      # a fresh draw per arm


# ------------------------------------------------- the sim-to-sim gap (issue 19)
def test_robustness_slice_on_mujoco_with_the_urdf_dynamics_meets_the_target():
    """A slice of ``mmctl robustness --plant mujoco:urdf``: ur5 (no URDF damping) and z1
    (damping 1-2 N m s/rad and friction loss 1-2 N m on every joint, unknown to the
    controller), the hardest fault case (50 % loss + additive fault on the farthest
    arm, from 7 s) at disturbance 0.02, 7.5 s: the any-arm targets (the matrix's own
    verdict: ok, < 0.02 rad after Ta, within the limits, no chatter) hold, and z1's
    plant is not mmctl's (the URDF friction acts: its error differs from the
    engine's)."""
    from mmctl.study import robustness as rb
    plant = {"engine": "mujoco", "dynamics": "urdf"}
    tasks = [t for t in rb.cases(["ur5", "z1"], levels=(0.02,), duration=7.5, plant=plant)
             if t["fault"] == "loss50_additive_farthest"]
    rows = rb.run_cases(tasks, workers=1)
    assert [r["arm"] for r in rows] == ["ur5", "z1"]
    for r in rows:
        assert rb.verdict(r) == "ok", r
        assert r["t_end"] == pytest.approx(7.5) and r["max_abs_tracking_error_after_Ta"] < 0.02
    z1_engine = rb.run_case({**tasks[1], "plant": None})
    assert abs(z1_engine["max_abs_tracking_error_after_Ta"]
               - rows[1]["max_abs_tracking_error_after_Ta"]) > 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("model_error", [0.0, 0.2])
def test_full_matrix_on_mujoco_with_the_urdf_dynamics(model_error):
    """``mmctl robustness --plant mujoco:urdf [--model-error 0.2]``: the claims of
    docs/reproduction.md "The sim-to-sim gap" (19 arms x 3 fault cases x 4 levels, 15 s;
    ≈ 20 min on 2 shared workers, benchmarks/README.md): every arm loads in MuJoCo
    (kinova too), every case at levels <= 0.02 meets the any-arm target (status ok,
    < 0.02 rad after Ta, within the limits, < 50 reversals/s; under 20 % model error the
    0.05 rad bound, in fact < 0.02 too), and every run at 0.05 reaches its end."""
    from mmctl.study import robustness as rb
    rows = rb.run_cases(rb.cases(rb.default_arms(), model_error=model_error,
                                 plant={"engine": "mujoco", "dynamics": "urdf"}), workers=2)
    assert len(rows) == 19 * 3 * 4
    for r in rows:
        assert r["status"] == "ok", r                     # no load error, no stop
        assert r["peak_tau_over_limit"] <= 1.0 + 1e-9, r
        if r["disturbance"] <= rb.TARGET_LEVEL:
            assert rb.verdict(r) == "ok", r
            assert r["max_abs_tracking_error_after_Ta"] < 0.02, r
            assert r["reversals_per_s"] < 10, r
