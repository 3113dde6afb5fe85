"""Layer 1 (mmctl.models): Table 2, URDF generator, Pinocchio arm / formation, eq. 64."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy

from mmctl.errors import MmctlError, ModelError, ParameterError
from mmctl.models import (EXAMPLE_ROBOTS, TABLE2, ArmModel, ArmParams, ClosedFormTwoLink,
                          Formation, known_robot_names, load_arm, rod_inertia,
                          split_inverse_mass, table2_urdf_string, validate_table2)
from mmctl.models.urdf import default_urdf_dir, package_urdf_dir

REPO = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(1234)


@pytest.fixture(scope="module")
def table2_arms():
    return [ArmModel.from_table2(name) for name in TABLE2]


@pytest.fixture(scope="module")
def paper_formation(table2_arms):
    return Formation(table2_arms, gravity="paper")


def random_state(n, N=2, scale=3.0):
    return (RNG.uniform(-scale, scale, (n, N)), RNG.uniform(-scale, scale, (n, N)),
            RNG.uniform(-20, 20, (n, N)))


# ---------------------------------------------------------------------- Table 2
def test_table2_values_as_printed():
    assert list(TABLE2) == [f"R-{k}" for k in range(1, 8)]
    rows = {name: (p.J1, p.J2, p.m1, p.m2, p.r1, p.r2, p.ra1, p.ra2) for name, p in TABLE2.items()}
    assert rows["R-1"] == (0.6, 0.8, 1.5, 2.0, 1.7, 1.5, 2.2, 2.8)
    assert rows["R-3"] == (0.6, 0.7, 2.1, 2.0, 2.9, 2.3, 1.0, 0.8)
    assert rows["R-7"] == (0.9, 0.9, 2.8, 2.1, 2.6, 2.8, 2.3, 1.8)
    p = TABLE2["R-1"]
    assert p.P1 == pytest.approx(0.6 + 1.5 * 2.2 ** 2 + 2.0 * 1.7 ** 2 + 0.8 + 2.0 * 2.8 ** 2)
    assert p.P2 == pytest.approx(2.0 * 1.7 * 2.8) and p.P3 == pytest.approx(0.8 + 2.0 * 2.8 ** 2)
    assert p.com_beyond_link_end == (True, True)       # kept as printed
    assert TABLE2["R-3"].com_beyond_link_end == (False, False)


def test_armparams_validated():
    with pytest.raises(ParameterError, match=r"ArmParams\.m1.*-1"):
        ArmParams("X", 0.6, 0.8, -1.0, 2.0, 1.7, 1.5, 2.2, 2.8)


# ---------------------------------------------------------------------- URDF files
def test_committed_urdfs_are_exactly_the_generator_output():
    for folder in (default_urdf_dir(), package_urdf_dir()):
        assert sorted(p.name for p in folder.iterdir()) == sorted(f"{n}.urdf" for n in TABLE2)
        for name in TABLE2:
            assert (folder / f"{name}.urdf").read_text(encoding="utf-8") == \
                table2_urdf_string(name), f"{folder}/{name}.urdf is stale: run mmctl urdf"
    assert default_urdf_dir() == REPO / "urdf"


def test_r4_urdf_string_carries_table2_as_printed():
    """The generator's text for R-4, read with a plain XML parser (not the generator,
    not yourdfpy) against Table 2's R-4 row as printed (J1, J2, m1, m2, r1, r2, ra1, ra2
    = 0.8, 0.9, 2.0, 1.9, 2.6, 2.6, 1.3, 0.9), and Pinocchio's M(q) of that text
    against eq. 64 with P1, P2, P3 computed here from those numbers."""
    import xml.etree.ElementTree as ET
    J1, J2, m1, m2, r1, r2, ra1, ra2 = 0.8, 0.9, 2.0, 1.9, 2.6, 2.6, 1.3, 0.9
    text = table2_urdf_string("R-4")
    root = ET.fromstring(text.split("\n", 1)[1])          # past the XML declaration
    assert root.tag == "robot" and root.get("name") == "R-4"

    def xyz(el):
        return [float(x) for x in el.get("xyz").split()]
    links = {ln.get("name"): ln for ln in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name, m, ra, J in (("link1", m1, ra1, J1), ("link2", m2, ra2, J2)):
        inertial = links[name].find("inertial")
        assert float(inertial.find("mass").get("value")) == m
        assert xyz(inertial.find("origin")) == [ra, 0.0, 0.0]
        inertia = inertial.find("inertia")
        assert float(inertia.get("izz")) == J           # about the joint axis, at the COM
        assert all(float(inertia.get(k)) == 0.0 for k in ("ixy", "ixz", "iyz"))
    assert [j.get("type") for j in joints.values()] == ["continuous", "continuous", "fixed"]
    assert xyz(joints["joint1"].find("origin")) == [0.0, 0.0, 0.0]
    assert xyz(joints["joint2"].find("origin")) == [r1, 0.0, 0.0]
    assert xyz(joints["tool_joint"].find("origin")) == [r2, 0.0, 0.0]
    for j in ("joint1", "joint2"):
        assert xyz(joints[j].find("axis")) == [0.0, 0.0, 1.0]
    # the dynamics of that text are eq. 64 with the printed numbers
    model = pin.buildModelFromXML(text)
    data = model.createData()
    P1 = J1 + m1 * ra1 ** 2 + m2 * r1 ** 2 + J2 + m2 * ra2 ** 2
    P2, P3 = m2 * r1 * ra2, J2 + m2 * ra2 ** 2
    for q2 in (0.0, 0.7, -2.0, math.pi):
        cq = np.array([math.cos(0.3), math.sin(0.3), math.cos(q2), math.sin(q2)])
        assert model.nq == 4 and model.nv == 2          # continuous joints: (cos, sin)
        M = pin.crba(model, data, cq)
        M = np.triu(M) + np.triu(M, 1).T
        c = math.cos(q2)
        np.testing.assert_allclose(M, [[P1 + 2 * P2 * c, P3 + P2 * c], [P3 + P2 * c, P3]],
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", list(TABLE2))
def test_generated_urdf_geometry_and_inertia(name):
    p = TABLE2[name]
    robot = yourdfpy.URDF.load(str(REPO / "urdf" / f"{name}.urdf"), build_scene_graph=False,
                               load_meshes=False).robot
    joints = {j.name: j for j in robot.joints}
    links = {link.name: link for link in robot.links}
    for jn, x in (("joint1", 0.0), ("joint2", p.r1)):
        j = joints[jn]
        assert j.type == "continuous"
        np.testing.assert_allclose(j.axis, [0, 0, 1])
        np.testing.assert_allclose(j.origin[:3, 3], [x, 0, 0])
        np.testing.assert_allclose(j.origin[:3, :3], np.eye(3))
    for ln, m, ra, J in (("link1", p.m1, p.ra1, p.J1), ("link2", p.m2, p.ra2, p.J2)):
        inertial = links[ln].inertial
        assert inertial.mass == m
        np.testing.assert_allclose(inertial.origin[:3, 3], [ra, 0, 0])
        I = inertial.inertia
        assert I[2, 2] == J and I[1, 1] == J and 0 < I[0, 0] < J
        ev = np.linalg.eigvalsh(I)
        assert ev[0] > 0 and ev[0] + ev[1] >= ev[2]
        assert links[ln].visuals and links[ln].visuals[0].geometry.cylinder is not None


def test_rod_inertia_consistent():
    I = rod_inertia(0.7)
    a, b, c = np.linalg.eigvalsh(I)
    assert a > 0 and a + b >= c and b + c >= a and I[2, 2] == 0.7 == I[1, 1]


# ---------------------------------------------------------------------- closed form vs Pinocchio
def test_closed_form_matches_pinocchio(paper_formation, table2_arms):
    F = paper_formation
    cf = ClosedFormTwoLink(list(TABLE2.values()))
    for _ in range(20):
        q, dq, tau = random_state(F.n, scale=6.0)
        np.testing.assert_allclose(F.mass_matrix(q), cf.mass_matrix(q), rtol=0, atol=1e-11)
        np.testing.assert_allclose(F.coriolis(q, dq), cf.coriolis(q, dq), rtol=0, atol=1e-11)
        np.testing.assert_allclose(F.forward_dynamics(q, dq, tau),
                                   cf.forward_dynamics(q, dq, tau, F.paper_gravity),
                                   rtol=0, atol=1e-10)
    # a single arm (scalar parameters) agrees with the stacked one
    one = ClosedFormTwoLink(TABLE2["R-2"])
    q = np.array([0.3, math.pi])
    np.testing.assert_allclose(one.mass_matrix(q), cf.mass_matrix(np.tile(q, (7, 1)))[1])
    np.testing.assert_allclose(table2_arms[1].mass_matrix(q), one.mass_matrix(q), atol=1e-12)


def test_pinocchio_coriolis_makes_mdot_minus_2c_skew(paper_formation):
    """Pinocchio's C is the Christoffel one: dM/dt - 2C is skew-symmetric."""
    F = paper_formation
    P2 = np.array([p.P2 for p in TABLE2.values()])
    for _ in range(5):
        q, dq, _ = random_state(F.n)
        Mdot = (-P2 * np.sin(q[:, 1]) * dq[:, 1])[:, None, None] * np.array([[2.0, 1.0],
                                                                            [1.0, 0.0]])
        S = Mdot - 2.0 * F.coriolis(q, dq)
        np.testing.assert_allclose(S, -np.swapaxes(S, 1, 2), atol=1e-11)
        assert np.abs(S).max() > 1e-3            # not trivially zero


def test_validate_table2_passes():
    report = validate_table2(n_random=200, seed=3)
    assert report.passed and report.max_abs_error < 1e-9
    assert set(report.arms) == set(TABLE2)
    d = report.to_dict()
    assert d["tolerance"] == 1e-9 and set(d["arms"]["R-5"]) >= {"M", "C", "ddq"}
    assert all(a.M_min_eigenvalue > 0 and a.M_asymmetry <= 1e-12 for a in report.arms.values())
    assert "R-7" in report.format_table()
    # an impossible tolerance fails (the check is not vacuous)
    assert not validate_table2(n_random=10, tolerance=1e-30).passed


# ---------------------------------------------------------------------- formation
def test_split_inverse_mass(paper_formation):
    F = paper_formation
    q, _, _ = random_state(F.n)
    H = F.inverse_mass(q)
    Ht, HT = F.split_inverse_mass(q)
    assert Ht.shape == (F.n, 2) and HT.shape == (F.n, 2, 2)
    np.testing.assert_array_equal(np.diagonal(HT, axis1=1, axis2=2), 0.0)
    np.testing.assert_allclose(np.einsum("ni,ij->nij", Ht, np.eye(2)) + HT, H, atol=0)
    np.testing.assert_allclose(H, np.linalg.inv(F.mass_matrix(q)), rtol=1e-12, atol=1e-14)
    assert np.all(Ht > 0)
    Ht2, HT2 = split_inverse_mass(H)
    np.testing.assert_array_equal(Ht2, Ht)


@pytest.mark.parametrize("mode", ["paper", "physical", "none"])
def test_aba_equals_minv_times_generalised_forces(table2_arms, mode):
    F = Formation(table2_arms, gravity=mode)
    for _ in range(5):
        q, dq, tau = random_state(F.n)
        tau_ext = RNG.uniform(-1, 1, q.shape)
        H, C, G = F.inverse_mass(q), F.coriolis(q, dq), F.gravity(q)
        ref = np.einsum("nij,nj->ni", H, tau + tau_ext - np.einsum("nij,nj->ni", C, dq) - G)
        np.testing.assert_allclose(F.forward_dynamics(q, dq, tau, tau_ext), ref, atol=1e-10)
        ddq, Minv = F.dynamics_step(q, dq, tau + tau_ext)
        np.testing.assert_allclose(ddq, ref, atol=1e-10)
        np.testing.assert_allclose(Minv, H, atol=1e-12)
        np.testing.assert_allclose(F.nonlinear_effects(q, dq),
                                   np.einsum("nij,nj->ni", C, dq) + G, atol=1e-10)


def test_gravity_modes(table2_arms):
    q, _, _ = random_state(7)
    np.testing.assert_array_equal(Formation(table2_arms).gravity(q), np.full((7, 2), 9.8))
    np.testing.assert_array_equal(Formation(table2_arms, gravity="none").gravity(q), 0.0)
    phys = Formation(table2_arms, gravity="physical")
    np.testing.assert_allclose(phys.world_gravity, [0, -9.81, 0])
    cf = ClosedFormTwoLink(list(TABLE2.values()))
    np.testing.assert_allclose(phys.gravity(q), cf.gravity_physical(q, 9.81), atol=1e-11)
    custom = Formation(table2_arms[:2], paper_gravity=[[1.0, 2.0], [3.0, 4.0]])
    np.testing.assert_array_equal(custom.gravity(q[:2]), [[1, 2], [3, 4]])


def test_formation_mass_matrix_block_diagonal(table2_arms):
    poses = [pin.SE3(pin.utils.rotate("z", 0.3 * k), np.array([5.0 * k, 1.0, 0.0]))
             for k in range(7)]
    F = Formation(table2_arms, poses, gravity="physical")
    q, _, _ = random_state(7)
    full = pin.crba(F.model, F.data, q.reshape(-1))
    full = np.triu(full) + np.triu(full, 1).T
    mask = np.kron(np.eye(7), np.ones((2, 2))).astype(bool)
    assert np.all(full[~mask] == 0.0)
    blocks = F.mass_matrix(q)
    for i, arm in enumerate(table2_arms):
        np.testing.assert_allclose(blocks[i], arm.mass_matrix(q[i]), atol=1e-12)
        np.testing.assert_array_equal(blocks[i], full[2 * i:2 * i + 2, 2 * i:2 * i + 2])


def test_dynamics_step_returns_fresh_arrays(paper_formation):
    F = paper_formation
    q, dq, tau = random_state(F.n)
    a, Ha = F.dynamics_step(q, dq, tau)
    a0, Ha0 = a.copy(), Ha.copy()
    F.dynamics_step(q + 1, dq, tau)
    np.testing.assert_array_equal(a, a0)
    np.testing.assert_array_equal(Ha, Ha0)
    assert a.shape == (7, 2) and Ha.shape == (7, 2, 2)


def test_physical_gravity_is_one_world_vector():
    r1, dp = ArmModel.from_table2("R-1"), load_arm("double_pendulum")
    with pytest.raises(ParameterError, match="one world gravity.*world_gravity"):
        Formation([r1, dp], gravity="physical")
    # R-1 mounted with its x-y plane vertical in a z-up world (base y -> world z)
    up = pin.SE3(pin.utils.rotate("x", math.pi / 2), np.array([0.0, 3.0, 0.0]))
    F = Formation([r1, dp], [up, pin.SE3.Identity()], gravity="physical",
                  world_gravity=(0, 0, -9.81))
    np.testing.assert_allclose(F.world_gravity, [0, 0, -9.81])
    q = np.array([[0.4, -0.2], [0.1, 0.3]])
    G = F.gravity(q)
    cf = ClosedFormTwoLink(TABLE2["R-1"])
    np.testing.assert_allclose(G[0], cf.gravity_physical(q[0]), atol=1e-11)
    dpm = dp.model
    np.testing.assert_allclose(G[1], pin.computeGeneralizedGravity(dpm, dpm.createData(), q[1]),
                               atol=1e-12)
    # a base rotated about z inside the vertical plane: gravity acts at q1 + angle
    tilt = pin.SE3(pin.utils.rotate("z", 0.5), np.zeros(3))
    Ft = Formation([r1], [tilt], gravity="physical")
    np.testing.assert_allclose(Ft.gravity(q[:1])[0], cf.gravity_physical(q[0] + [0.5, 0]),
                               atol=1e-11)


def test_formation_bad_parameters(table2_arms):
    ur5 = load_arm("ur5")
    with pytest.raises(ParameterError, match="same number of joints"):
        Formation([table2_arms[0], ur5])
    with pytest.raises(ParameterError, match="gravity"):
        Formation(table2_arms, gravity="moon")
    with pytest.raises(ParameterError, match="base_poses"):
        Formation(table2_arms, base_poses=[pin.SE3.Identity()])
    with pytest.raises(ParameterError, match="paper_gravity"):
        Formation(table2_arms, paper_gravity=(9.8, 9.8, 9.8))
    with pytest.raises(ParameterError, match="world_gravity"):
        Formation(table2_arms, gravity="physical", world_gravity=(0, 1))
    with pytest.raises(ParameterError, match="at least one"):
        Formation([])
    F = Formation(table2_arms)
    with pytest.raises(ParameterError, match=r"q must have shape \(7, 2\)"):
        F.mass_matrix(np.zeros((2, 7)))


def test_formation_visual_model_is_prefixed(table2_arms):
    F = Formation(table2_arms[:2])
    names = [g.name for g in F.visual_model.geometryObjects]
    assert len(names) == 2 * table2_arms[0].visual_model.ngeoms
    assert all(n.startswith(("arm0/", "arm1/")) for n in names)


# ---------------------------------------------------------------------- any URDF arm
@pytest.mark.parametrize("name,locked,nv", [
    ("ur5", (), 6),
    ("panda", ("panda_finger_joint1", "panda_finger_joint2"), 7),
    ("double_pendulum", (), 2),
    ("kinova", (), 6),
    ("xarm7", (), 7),
])
def test_example_robot_data_arms(name, locked, nv):
    arm = ArmModel.from_example_robot_data(name, locked_joints=locked)
    assert arm.nq == arm.nv == nv and len(arm.joint_names) == nv
    assert not set(locked) & set(arm.joint_names)
    np.testing.assert_allclose(arm.default_gravity, [0, 0, -9.81])
    data = arm.create_data()
    for _ in range(5):
        q = RNG.uniform(-2, 2, nv)
        M = pin.crba(arm.model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.allclose(M, M.T)
        assert np.linalg.eigvalsh(M)[0] > 0
    F = Formation([arm, arm], gravity="physical")
    q = RNG.uniform(-1, 1, (2, nv))
    dq = RNG.uniform(-1, 1, (2, nv))
    ddq, H = F.dynamics_step(q, dq, np.zeros((2, nv)))
    ref = -np.einsum("nij,nj->ni", H, F.nonlinear_effects(q, dq))
    np.testing.assert_allclose(ddq, ref, atol=1e-8 * max(1.0, np.abs(ref).max()))


def test_locking_keeps_mass_and_uses_reduced_model():
    full = load_arm("panda", locked_joints=())
    reduced = load_arm("panda", locked_joints={"panda_finger_joint1": 0.02,
                                               "panda_finger_joint2": 0.02})
    assert full.nv == 9 and reduced.nv == 7
    assert reduced.total_mass == pytest.approx(full.total_mass)
    # the default rule locks the fingers (at 0): same joints as the explicit lock
    default = load_arm("panda")
    assert default.joint_names == reduced.joint_names
    assert default.locked_joint_names == ["panda_finger_joint1", "panda_finger_joint2"]


def test_continuous_joints_become_one_angle():
    arm = load_arm("double_pendulum_continuous")
    assert arm.nq == arm.nv == 2
    assert np.all(np.isinf(arm.model.lowerPositionLimit)) and \
        np.all(np.isinf(arm.model.upperPositionLimit))
    r1 = load_arm("R-1")
    assert r1.nq == r1.nv == 2 and r1.joint_names == ["joint1", "joint2"]
    assert r1.urdf_path == package_urdf_dir() / "R-1.urdf"
    np.testing.assert_allclose(r1.default_gravity, [0, -9.81, 0])


def test_load_arm_from_path_and_string(tmp_path):
    by_path = load_arm(str(REPO / "urdf" / "R-2.urdf"))
    by_xml = ArmModel.from_urdf(table2_urdf_string("R-2"), name="mine")
    assert by_xml.name == "mine" and by_xml.urdf_path is None
    np.testing.assert_allclose(by_path.mass_matrix([0.1, 0.2]), by_xml.mass_matrix([0.1, 0.2]))
    assert load_arm(REPO / "urdf" / "R-2.urdf").nv == 2           # a Path works too
    assert by_path.visual_model.ngeoms == 5


# ---------------------------------------------------------------------- bad input
GOOD_LINK = ('<link name="l1"><inertial><origin xyz="1 0 0"/><mass value="{mass}"/>'
             '<inertia ixx="{ixx}" ixy="{ixy}" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>')


def urdf(mass=1.0, ixx=0.01, ixy=0.0, jtype="continuous", extra=""):
    return (f'<robot name="t"><link name="base"/>{GOOD_LINK.format(mass=mass, ixx=ixx, ixy=ixy)}'
            f'<joint name="j1" type="{jtype}"><parent link="base"/><child link="l1"/>'
            f'<axis xyz="0 0 1"/></joint>{extra}</robot>')


def test_minimal_urdf_loads():
    arm = ArmModel.from_urdf(urdf())
    assert arm.nv == 1 and arm.name == "t"


@pytest.mark.parametrize("text,pattern", [
    (urdf(mass=-1.0), r"link 'l1' <inertial> <mass value=-1>: mass must be > 0"),
    (urdf(mass=0.0), r"link 'l1' <inertial> <mass value=0>: mass must be > 0"),
    (urdf(ixx=-0.5), r"link 'l1' <inertial> <inertia ixx=-0\.5 .*not positive definite"),
    (urdf(ixy=2.0), r"link 'l1' <inertial> <inertia .*ixy=2 .*not positive definite"),
    (urdf(ixx=3.0), r"link 'l1' <inertial> <inertia>: .*triangle inequality"),
    (urdf(mass="abc"), r"link 'l1' <inertial> <mass value='abc'> is not a number"),
    (urdf(jtype="floating"), r"joint 'j1' has type='floating': a floating base"),
    (urdf(jtype="planar"), r"joint 'j1' has type='planar': a floating base"),
    (urdf(jtype="fixed"), r"no actuated joint"),
    (urdf(jtype="revolute"), r"joint 'j1' \(type revolute\) has no <limit>"),
    (urdf(jtype="spherical"), r"unsupported type='spherical'"),
    ('<robot name="t"><link name="a"/>', r"<URDF string>: malformed XML at line"),
    ('<robot name="t"><link name="a"/><link name="b"/></robot>', r"one root link, found 2"),
    ('<sdf/>', r"root element is <sdf>, expected <robot>"),
    (urdf().replace('<mass value="1.0"/>', ""), r"link 'l1' <inertial> has no <mass> element"),
    (urdf().replace('ixy="0.0" ', ""), r"<inertia> has no 'ixy' attribute"),
    (urdf().replace('<child link="l1"/>', '<child link="zz"/>'), r"<child link='zz'> names no"),
])
def test_bad_urdf_raises_model_error(text, pattern):
    with pytest.raises(ModelError, match=pattern):
        ArmModel.from_urdf(text)


def test_bad_file_and_names(tmp_path):
    with pytest.raises(ModelError, match=r"URDF file not found: .*missing\.urdf"):
        ArmModel.from_urdf(tmp_path / "missing.urdf")
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ModelError, match=rf"{bad}: malformed XML at line 1"):
        load_arm(str(bad))
    with pytest.raises(ModelError, match=r"unknown robot 'ur55'.*known names: R-1, .*ur5, .*panda"):
        load_arm("ur55")
    with pytest.raises(ModelError, match=r"unknown Table-2 arm 'R-9'; known: R-1, R-2"):
        ArmModel.from_table2("R-9")
    with pytest.raises(ModelError, match=r"unknown example-robot-data arm 'solo12'; known: .*ur5"):
        ArmModel.from_example_robot_data("solo12")
    with pytest.raises(ModelError, match=r"cannot lock joint 'gripper'.*joints: shoulder_pan_joint"):
        load_arm("ur5", locked_joints=["gripper"])
    with pytest.raises(ModelError, match=r"no actuated joint left"):
        load_arm("R-1", locked_joints=["joint1", "joint2"])
    assert issubclass(ModelError, MmctlError)
    assert set(TABLE2) | set(EXAMPLE_ROBOTS) == set(known_robot_names())
