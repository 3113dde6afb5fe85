"""mmctl.plants: MuJoCo and Drake against Pinocchio (M, bias, open-loop trajectories),
PinocchioPlant against mmctl's engine, rigid vs URDF dynamics, bad input."""
from __future__ import annotations

import sys

import numpy as np
import pinocchio as pin
import pytest

from mmctl.control.faults import ActuatorFault, FaultParams
from mmctl.errors import MmctlError, ModelError, ParameterError
from mmctl.models import load_arm
from mmctl.plants import MissingExtraError, PinocchioPlant

mujoco = pytest.importorskip("mujoco")
pytest.importorskip("pydrake")
from mmctl.plants import DrakePlant, MujocoPlant  # noqa: E402

ARMS = ("R-1", "ur5", "panda", "z1")
POSES = [pin.SE3(pin.rpy.rpyToMatrix(0.1, 0.4, 0.3), np.array([0.0, 0.3, 0.1])),
         pin.SE3(pin.rpy.rpyToMatrix(-0.2, 0.0, 1.1), np.array([1.5, -0.2, 0.0]))]
_ARM_CACHE: dict = {}


def _arm(name):
    if name not in _ARM_CACHE:
        _ARM_CACHE[name] = load_arm(name)
    return _ARM_CACHE[name]


@pytest.mark.parametrize("name", ARMS)
def test_mass_matrix_and_bias_agree_with_pinocchio(name):
    arm = _arm(name)
    N = arm.nv
    rng = np.random.default_rng(1)
    for gravity in ("paper", "physical", "none"):
        kw = dict(gravity=gravity, paper_gravity=np.full(N, 9.8))
        ref = PinocchioPlant([arm, arm], POSES, **kw).formation
        for plant in (MujocoPlant([arm, arm], POSES, **kw), DrakePlant([arm, arm], POSES, **kw)):
            assert plant.joint_names == [arm.joint_names] * 2       # panda: 7, fingers locked
            for _ in range(3):
                q, dq = rng.uniform(-np.pi, np.pi, (2, N)), rng.uniform(-2, 2, (2, N))
                Mp = pin.crba(ref.model, ref.data, q.reshape(-1))
                Mp = np.triu(Mp) + np.triu(Mp, 1).T
                hp = pin.nonLinearEffects(ref.model, ref.data, q.reshape(-1), dq.reshape(-1))
                if gravity == "paper":
                    hp = hp + 9.8
                M, h = plant.mass_matrix(q), plant.bias(q, dq)
                tag = f"{type(plant).__name__} {name} {gravity}"
                assert np.abs(M - Mp).max() <= 1e-12 * max(1.0, np.abs(Mp).max()), tag
                assert np.abs(h - hp).max() <= 1e-12 * max(1.0, np.abs(hp).max()), tag
    # physical mode really has gravity, rotated by each base (not MuJoCo's default -z
    # for the Table-2 arm, whose world gravity is -y)
    g = PinocchioPlant([arm, arm], POSES, gravity="physical").formation.world_gravity
    assert np.allclose(g, arm.default_gravity)


def _torque(k, dt, N):
    t = k * dt
    return np.stack([np.sin(2.0 * t + np.arange(N)), 0.5 * np.cos(1.3 * t - np.arange(N))])


def _run(plants, q0, dq0, steps, N):
    for p in plants:
        p.reset(q0, dq0)
    worst = [0.0] * len(plants)
    for k in range(steps):
        tau = _torque(k, plants[0].dt, N)
        out = [p.step(tau) for p in plants]
        for i in range(1, len(plants)):
            worst[i] = max(worst[i], np.abs(out[i][0] - out[0][0]).max())
    return worst, out[0]


@pytest.mark.parametrize("name, gravity", [("R-1", "paper"), ("ur5", "physical")])
def test_open_loop_agrees_with_pinocchio_plant(name, gravity):
    """2 s from the same state under the same torque, a fault (from 0.3 s) and a
    disturbance active: MuJoCo and Drake (rigid, semi-implicit Euler) follow
    PinocchioPlant to 1e-10 rad."""
    arm = _arm(name)
    N, dt = arm.nv, 0.001

    def kw():
        return dict(gravity=gravity, dt=dt, paper_gravity=np.full(N, 9.8),
                    faults=[ActuatorFault(FaultParams(Phi=0.5, onset=0.3), (2, N))],
                    disturbance=lambda t: 0.25 * np.sin(3.0 * t) * np.ones((2, N)))
    plants = [PinocchioPlant([arm, arm], POSES, **kw()),
              MujocoPlant([arm, arm], POSES, **kw()), DrakePlant([arm, arm], POSES, **kw())]
    rng = np.random.default_rng(2)
    q0, dq0 = rng.uniform(-1, 1, (2, N)), rng.uniform(-1, 1, (2, N))
    worst, (q, _) = _run(plants, q0, dq0, 2000, N)
    assert np.abs(q - q0).max() > 0.1                  # it moved
    assert all(abs(p.t - 2.0) < 1e-12 for p in plants)
    assert worst[1] <= 1e-10 and worst[2] <= 1e-10, worst
    # the fault acted: tau_applied is half the command after the onset (+ delta)
    tau = _torque(1999, dt, N)
    assert np.allclose(plants[1].tau_applied, plants[0].faults[0].apply(tau, 1.999))
    assert not np.allclose(plants[1].tau_applied, tau)


def test_mujoco_rk4_agrees_with_pinocchio_rk4():
    arm = _arm("R-1")
    kw = dict(gravity="paper", dt=0.001, integrator="rk4",
              faults=[ActuatorFault(FaultParams(Phi=0.5, onset=0.3), (2, 2))])
    plants = [PinocchioPlant([arm, arm], POSES, **kw), MujocoPlant([arm, arm], POSES, **kw)]
    euler = PinocchioPlant([arm, arm], POSES, **{**kw, "integrator": "semi-implicit-euler"})
    q0, dq0 = np.full((2, 2), 0.5), np.zeros((2, 2))
    worst, (q, _) = _run(plants + [euler], q0, dq0, 2000, 2)
    assert worst[1] <= 1e-10
    assert worst[2] > 1e-6                     # RK4 is not the Euler trajectory


@pytest.mark.parametrize("integrator, duration", [("semi-implicit-euler", 2.0), ("rk4", 0.5)])
def test_pinocchio_plant_reproduces_the_engine(integrator, duration):
    """Replaying the engine's logged tau_cmd (every step logged) through PinocchioPlant
    with the scenario's faults and disturbance gives its logged q, dq and tau_applied."""
    from mmctl.sim.engine import System, simulate
    from mmctl.sim.scenario import load_scenario
    s = load_scenario("paper").with_overrides({
        "simulation": {"log_dt": 0.001, "integrator": integrator},
        "faults": [{"Phi": 0.5, "onset": 0.2, "arms": "all", "joints": "all"}]})
    sysm = System(s)
    r = simulate(s, duration=duration, system=sysm, progress=False)
    assert r.status == "ok"
    tr = r.traj
    dyn = sysm.dynamics
    plant = PinocchioPlant(dyn.arms, dyn.base_poses, gravity=s.formation.gravity,
                           paper_gravity=dyn.paper_gravity, dt=s.simulation.dt,
                           faults=sysm.faults, disturbance=sysm.disturbance,
                           integrator=integrator)
    plant.check_joint_names(dyn.joint_names)
    plant.reset(tr["q"][0], tr["dq"][0])
    steps = tr["q"].shape[0] - 1
    assert steps == round(duration / s.simulation.dt)
    err = 0.0
    for k in range(steps):
        q, dq = plant.step(tr["tau_cmd"][k])
        assert np.abs(plant.tau_applied - tr["tau_applied"][k]).max() <= 1e-12, k
        err = max(err, np.abs(q - tr["q"][k + 1]).max(), np.abs(dq - tr["dq"][k + 1]).max())
    assert err <= 1e-12
    assert not np.allclose(tr["tau_applied"][-1], tr["tau_cmd"][-1])     # fault active


@pytest.mark.parametrize("name, damping, friction, gap", [
    ("panda", 0.003, 0.0, 1e-5),          # panda.urdf: damping 0.003, friction 0
    ("z1", 1.0, 1.0, 1e-2)])              # z1.urdf: damping 1-2, friction 1-2
def test_urdf_dynamics_keep_damping_and_rigid_strips_it(name, damping, friction, gap):
    arm = _arm(name)
    N = arm.nv
    kw = dict(gravity="physical", dt=0.001)
    rigid = MujocoPlant([arm], None, dynamics="rigid", **kw)
    urdf = MujocoPlant([arm], None, dynamics="urdf", **kw)
    m = rigid.model
    assert not m.dof_damping.any() and not m.dof_frictionloss.any() \
        and not m.dof_armature.any()
    assert urdf.model.dof_damping.min() >= damping
    assert urdf.model.dof_frictionloss.min() >= friction
    d_rigid, d_urdf = (DrakePlant([arm], None, dynamics=k, **kw) for k in ("rigid", "urdf"))
    dr = [d_rigid.plant.GetJointByName(j).default_damping() for j in arm.joint_names]
    du = [d_urdf.plant.GetJointByName(j).default_damping() for j in arm.joint_names]
    assert dr == [0.0] * N and min(du) >= damping
    q0, dq0 = np.zeros((1, N)), np.full((1, N), 0.5)
    out = []
    for p in (rigid, urdf, d_rigid, d_urdf):
        p.reset(q0, dq0)
        for _ in range(300):
            q, dq = p.step(np.zeros((1, N)))
        out.append(dq)
    assert np.abs(out[0] - out[2]).max() <= 1e-10          # rigid: the same model
    assert np.abs(out[1] - out[0]).max() > gap             # MuJoCo's damping (+ friction)
    assert np.abs(out[3] - out[2]).max() > gap             # Drake's damping


_POINT_MASS = """<?xml version="1.0"?>
<robot name="pointmass">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.5 0 0"/><mass value="1.0"/>
    <inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.5 0 0"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="continuous"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/>{mimic}</joint>
</robot>
"""


def test_a_urdf_mujoco_cannot_compile_names_file_and_body(tmp_path):
    path = tmp_path / "pointmass.urdf"           # a point mass: mmctl and Drake accept it
    path.write_text(_POINT_MASS.format(i="0", mimic=""))
    DrakePlant([str(path)], gravity="none")
    with pytest.raises(ModelError) as exc:
        MujocoPlant([str(path)], gravity="none")
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg and "l1" in msg and "MuJoCo" in msg


def test_a_urdf_drake_cannot_parse_names_file_and_joint(tmp_path):
    path = tmp_path / "mimic.urdf"              # a mimic of no joint: Drake refuses it
    path.write_text(_POINT_MASS.format(i="0.01", mimic='<mimic joint="nosuch"/>'))
    MujocoPlant([str(path)], gravity="none")
    with pytest.raises(ModelError) as exc:
        DrakePlant([str(path)], gravity="none")
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg and "j2" in msg and "nosuch" in msg


def test_joint_names_differing_from_the_controllers_are_one_line():
    arm = _arm("R-1")
    plant = MujocoPlant([arm, arm], POSES)
    with pytest.raises(ParameterError, match=r"step\(\) before reset"):
        plant.step(np.zeros((2, 2)))
    plant.reset(np.zeros((2, 2)), np.zeros((2, 2)))
    plant.check_joint_names(["joint1", "joint2"])
    plant.check_joint_names([["joint1", "joint2"]] * 2)
    for bad in (["joint2", "joint1"], ["joint1", "joint2", "joint3"]):
        with pytest.raises(ParameterError) as exc:
            plant.check_joint_names(bad)
        msg = str(exc.value)
        assert "\n" not in msg and str(bad[:2])[1:-1] in msg and "'joint1', 'joint2'" in msg
    with pytest.raises(ParameterError, match=r"tau must have shape \(2, 2\)"):
        plant.step(np.zeros(4))


@pytest.mark.parametrize("module, cls, extra", [("mujoco", "MujocoPlant", "mujoco"),
                                                ("pydrake", "DrakePlant", "drake")])
def test_missing_simulator_names_the_extra(monkeypatch, module, cls, extra):
    import mmctl.plants as plants
    monkeypatch.setitem(sys.modules, module, None)         # import now fails
    with pytest.raises(MissingExtraError) as exc:
        getattr(plants, cls)(["R-1"])
    assert isinstance(exc.value, MmctlError)
    assert str(exc.value) == f"{module} is not installed: pip install 'mmctl[{extra}]'"


def test_factory_builds_the_scenarios_plant_in_each_simulator():
    """make_plant(paper): the same 7 arms, joints, faults and Γ in every simulator; one
    step from the scenario's initial state agrees to 1e-12."""
    from mmctl.sim.engine import System
    from mmctl.sim.plants_factory import make_plant
    from mmctl.sim.scenario import load_scenario
    s = load_scenario("paper").with_overrides({"faults": [{"Phi": 0.5, "onset": 0.0}]})
    sysm = System(s)
    plants = [make_plant(s, k, system=sysm) for k in ("pinocchio", "mujoco", "drake")]
    st = sysm.initial_state()
    tau = np.linspace(-1, 1, 14).reshape(7, 2)
    out = []
    for p in plants:
        assert (p.n, p.N, p.dt) == (7, 2, 0.001)
        p.check_joint_names(sysm.dynamics.joint_names)
        p.reset(st["q"], st["dq"])
        for _ in range(10):
            q, dq = p.step(tau)
        out.append(dq)
    assert np.abs(out[1] - out[0]).max() <= 1e-12 and np.abs(out[2] - out[0]).max() <= 1e-12
    assert np.abs(out[0] - st["dq"]).max() > 1e-3
    with pytest.raises(ParameterError, match="plant kind must be one of"):
        make_plant(s, "bullet", system=sysm)
