"""Any URDF arm (issue 14 items 3 and 5, issue 12 item 4): every example arm in a formation,
the gripper lock rule, effort limits, URDF number checks, and the rigid-body identities."""
from __future__ import annotations

import math
import warnings

import numpy as np
import pinocchio as pin
import pytest

from mmctl.errors import MmctlError, ModelError, ParameterError
from mmctl.models import (EXAMPLE_ROBOTS, STANDARD_GRAVITY, TABLE2, ArmModel, Formation,
                          load_arm, table2_urdf_string)
from mmctl.models import identities as ident
from mmctl.models.robot import (DEFAULT_EFFORT_ACCELERATION, DEFAULT_EFFORT_GRAVITY_FACTOR,
                                ModelWarning)

RNG = np.random.default_rng(14)


# ---------------------------------------------------------------------- every arm loads
@pytest.mark.parametrize("name", list(EXAMPLE_ROBOTS))
def test_every_example_arm_builds_a_two_arm_formation(name):
    arm = load_arm(name)
    F = Formation([arm, arm], [pin.SE3.Identity(), pin.SE3(np.eye(3), np.array([1.0, 0, 0]))],
                  gravity="physical")
    n, N = F.n, F.dof
    q = RNG.uniform(-1, 1, (n, N))
    dq = RNG.uniform(-1, 1, (n, N))
    tau = RNG.uniform(-1, 1, (n, N))
    ddq, Minv = F.aba_minv(q.ravel(), dq.ravel(), tau.ravel())
    assert np.all(np.isfinite(ddq)) and np.all(np.isfinite(Minv))
    # oracle: each arm on its own, M by CRBA and h by RNEA, solved by numpy
    data = arm.model.createData()
    for i in range(n):
        M = pin.crba(arm.model, data, q[i])
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.rnea(arm.model, data, q[i], dq[i], np.zeros(N))
        ref = np.linalg.solve(M, tau[i] - h)
        np.testing.assert_allclose(ddq[i * N:(i + 1) * N], ref,
                                   atol=1e-8 * max(1.0, np.abs(ref).max()))


@pytest.mark.parametrize("name", ["z1", "so100"])
def test_frame_names_are_unique_and_links_keep_theirs(name):
    arm = load_arm(name)
    names = [f.name for f in arm.model.frames]
    assert len(names) == len(set(names))
    from lxml import etree
    root = etree.parse(str(arm.urdf_path)).getroot()
    bodies = {f.name for f in arm.model.frames if f.type == pin.FrameType.BODY}
    assert {link.get("name") for link in root.findall("link")} <= bodies
    assert arm.visual_model.ngeoms > 0          # geometry still finds its links


@pytest.mark.parametrize("name,locked,nv", [
    ("panda", ["panda_finger_joint1", "panda_finger_joint2"], 7),
    ("z1", ["jointGripper"], 6),
    ("so100", ["gripper"], 5),
    ("so101", ["gripper"], 5),
    ("ur5", [], 6),
])
def test_default_lock_rule_and_override(name, locked, nv):
    arm = load_arm(name)
    assert arm.locked_joint_names == locked and arm.nv == nv
    assert not any(("gripper" in j.lower() or "finger" in j.lower()) for j in arm.joint_names)
    full = load_arm(name, locked_joints=())
    assert full.nv == nv + len(locked) and full.locked_joint_names == []
    assert arm.total_mass == pytest.approx(full.total_mass)


def test_gripper_only_urdf_keeps_its_joint():
    text = urdf_text(jname="gripper")
    arm = ArmModel.from_urdf(text)
    assert arm.joint_names == ["gripper"] and arm.locked_joint_names == []


def test_formation_mixes_arms_with_the_same_joint_count():
    arms = [load_arm(n) for n in ("ur3", "ur5", "ur10")]
    F = Formation(arms, gravity="physical")
    q = RNG.uniform(-1, 1, (3, 6))
    M = F.mass_matrix(q)
    for i, arm in enumerate(arms):
        np.testing.assert_allclose(M[i], arm.mass_matrix(q[i]), rtol=1e-12, atol=1e-12)
    assert not np.allclose(M[0], M[2])           # three different arms


def test_formation_mixing_joint_counts_is_one_clear_line():
    with pytest.raises(ParameterError) as exc:
        Formation([load_arm("ur5"), load_arm("ur5"), load_arm("panda")])
    msg = str(exc.value)
    assert "\n" not in msg and "'ur5' 6" in msg and "'panda' 7" in msg, msg


# ---------------------------------------------------------------------- effort limits
def test_effort_limits_from_the_urdf():
    ur5 = load_arm("ur5")
    np.testing.assert_array_equal(ur5.effort_limit, [150, 150, 150, 28, 28, 28])
    assert not ur5.effort_limit_defaulted.any()
    np.testing.assert_array_equal(ur5.model.effortLimit, ur5.effort_limit)
    panda = load_arm("panda")
    np.testing.assert_array_equal(panda.effort_limit, [87, 87, 87, 87, 12, 12, 12])
    F = Formation([load_arm("ur3"), ur5, load_arm("ur10")], gravity="physical")
    np.testing.assert_array_equal(F.effort_limit[1], [150, 150, 150, 28, 28, 28])
    np.testing.assert_array_equal(F.effort_limit[0], F.effort_limit[2])   # UR3 = UR10 file
    assert F.effort_limit.shape == F.effort_limit_defaulted.shape == (3, 6)
    np.testing.assert_array_equal(F.model.effortLimit, F.effort_limit.ravel())


@pytest.mark.parametrize("name", ["R-1", "R-5"])
def test_default_effort_limit_matches_the_closed_form(name):
    """No effort in the Table-2 URDFs: the default is 2 max|G_j| + 10 max M_jj, whose maxima
    (eq. 64 and the vertical-plane gravity) are reached at q = 0: an independent oracle."""
    p = TABLE2[name]
    arm = load_arm(name)
    assert arm.effort_limit_defaulted.all()
    g = STANDARD_GRAVITY
    gmax = np.array([g * (p.m1 * p.ra1 + p.m2 * p.r1 + p.m2 * p.ra2), g * p.m2 * p.ra2])
    mmax = np.array([p.P1 + 2 * p.P2, p.P3])
    expected = DEFAULT_EFFORT_GRAVITY_FACTOR * gmax + DEFAULT_EFFORT_ACCELERATION * mmax
    np.testing.assert_allclose(arm.effort_limit, expected, rtol=1e-12)


def test_effort_zero_or_absent_is_defaulted_and_given_effort_kept():
    text = urdf_text(jtype="revolute", limit='<limit lower="-1" upper="1" effort="0" '
                                             'velocity="1"/>')
    a = ArmModel.from_urdf(text)
    assert a.effort_limit_defaulted.tolist() == [True] and a.effort_limit[0] > 0
    b = ArmModel.from_urdf(text.replace('effort="0"', 'effort="7.5"'))
    assert b.effort_limit.tolist() == [7.5] and not b.effort_limit_defaulted.any()
    c = ArmModel.from_urdf(urdf_text())                 # continuous, no <limit> at all
    assert c.effort_limit_defaulted.all() and np.isfinite(c.effort_limit).all()


# ---------------------------------------------------------------------- URDF checks
def urdf_text(*, origin="0.5 0 0", mass="1.0", ixx="0.01", jtype="continuous", limit="",
              jname="j1", extra=""):
    return (f'<robot name="t"><link name="base"/>'
            f'<link name="l1"><inertial><origin xyz="{origin}"/><mass value="{mass}"/>'
            f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'
            f'<joint name="{jname}" type="{jtype}"><parent link="base"/><child link="l1"/>'
            f'<axis xyz="0 0 1"/>{limit}</joint>{extra}</robot>')


@pytest.mark.parametrize("kw,pattern", [
    (dict(origin="nan 0 0"), r"link 'l1' <inertial><origin> <origin xyz='nan 0 0'>: non-finite"),
    (dict(origin="0 inf 0"), r"<origin xyz='0 inf 0'>: non-finite"),
    (dict(origin="1e400 0 0"), r"<origin xyz='1e400 0 0'>: non-finite"),
    (dict(mass="nan"), r"<mass value='nan'>: non-finite"),
    (dict(ixx="-inf"), r"<inertia ixx='-inf'>: non-finite"),
    (dict(origin="1 0"), r"<origin xyz='1 0'>: expected 3 numbers, got 2"),
    (dict(origin="a b c"), r"<origin xyz='a b c'>: not 3 numbers"),
    (dict(jtype="revolute", limit='<limit lower="1" upper="-1" effort="1" velocity="1"/>'),
     r"joint 'j1' <limit lower='1' upper='-1'>: lower > upper"),
    (dict(jtype="prismatic", limit='<limit lower="0.5" upper="0.1" effort="1" velocity="1"/>'),
     r"joint 'j1' <limit lower='0.5' upper='0.1'>: lower > upper"),
    (dict(jtype="revolute", limit='<limit lower="-1" upper="1" effort="-3" velocity="1"/>'),
     r"joint 'j1' <limit effort='-3'>: must be >= 0"),
    (dict(jtype="revolute", limit='<limit lower="-1" upper="nan" effort="1" velocity="1"/>'),
     r"joint 'j1' <limit> <limit upper='nan'>: non-finite"),
    (dict(extra='<material name="m"><color rgba="1 0 0"/></material>'),
     r"material 'm' <color> <color rgba='1 0 0'>: expected 4 numbers"),
    (dict(extra='<gazebo reference="l1" mu1="nan"/>'), r"<gazebo mu1='nan'>: non-finite"),
    (dict(extra='<mmctl gravity="0 0 nan"/>'), r"<mmctl gravity='0 0 nan'>: non-finite"),
    (dict(extra='<mmctl gravity="0 -9.81"/>'), r"<mmctl gravity='0 -9.81'>: expected 3"),
])
def test_bad_numbers_are_one_line_naming_file_element_value(tmp_path, kw, pattern):
    path = tmp_path / "arm.urdf"
    path.write_text(urdf_text(**kw))
    with pytest.raises(ModelError, match=pattern) as exc:
        load_arm(str(path))
    assert str(exc.value).startswith(f"{path}: ") and "\n" not in str(exc.value)


def test_nan_inertial_origin_no_longer_drops_the_inertia():
    """Issue 12 U1: R-1 with a nan COM used to load with 2 kg instead of 3.5 kg."""
    good = table2_urdf_string("R-1")
    assert load_arm(good).total_mass == pytest.approx(3.5)
    bad = good.replace('<origin xyz="2.2 0.0 0.0"', '<origin xyz="nan 0.0 0.0"', 1)
    assert bad != good
    with pytest.raises(ModelError, match=r"link 'link1' <inertial><origin>.*non-finite"):
        load_arm(bad)


def test_massless_link_with_a_child_joint_warns_once():
    text = ('<robot name="w"><link name="base"/><link name="mid"/>'
            '<link name="tip"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" '
            'iyy="1" iyz="0" izz="1"/></inertial></link>'
            '<joint name="a" type="fixed"><parent link="base"/><child link="mid"/></joint>'
            '<joint name="b" type="continuous"><parent link="mid"/><child link="tip"/>'
            '<axis xyz="0 0 1"/></joint></robot>')
    with pytest.warns(ModelWarning, match=r"link 'mid' has no <inertial> but carries a child"):
        ArmModel.from_urdf(text)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelWarning)
        load_arm("ur5")                              # the example arms are clean
        load_arm("R-1")


def test_joint_moving_no_inertia_is_a_clear_error():
    text = urdf_text().replace('<mass value="1.0"/>', '<mass value="0"/>').replace(
        'ixx="0.01" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"',
        'ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"')
    with pytest.raises(ModelError, match=r"not positive definite \(joints moving no inertia: j1\)"):
        ArmModel.from_urdf(text)


def test_large_valid_file_loads(tmp_path):
    """A 12 MB comment is past libxml2's default 10 MB text limit (huge_tree lifts it)."""
    text = table2_urdf_string("R-3")
    big = text.replace("<robot name=\"R-3\">",
                       "<robot name=\"R-3\">\n<!-- " + "x" * 12_000_000 + " -->", 1)
    path = tmp_path / "big.urdf"
    path.write_text(big)
    arm = load_arm(str(path))
    np.testing.assert_allclose(arm.mass_matrix([0.3, -0.2]),
                               load_arm("R-3").mass_matrix([0.3, -0.2]), rtol=1e-14)


def test_one_file_one_model_whatever_its_name(tmp_path):
    by_name = load_arm("R-2")
    copy = tmp_path / "renamed.urdf"
    copy.write_text(table2_urdf_string("R-2"))
    by_path = load_arm(str(copy))
    np.testing.assert_array_equal(by_name.default_gravity, by_path.default_gravity)
    np.testing.assert_array_equal(by_name.effort_limit, by_path.effort_limit)
    q = np.array([0.4, -1.1])
    F1 = Formation([by_name], gravity="physical")
    F2 = Formation([by_path], gravity="physical")
    np.testing.assert_allclose(F1.gravity(q[None]), F2.gravity(q[None]), rtol=1e-14)
    assert abs(F1.gravity(q[None])).max() > 1.0      # the planar arm really feels gravity
    # an explicit default_gravity still wins
    flat = ArmModel.from_urdf(copy, default_gravity=(0, 0, -9.81))
    np.testing.assert_array_equal(flat.default_gravity, [0, 0, -9.81])


@pytest.mark.parametrize("spec", ["", "   "])
def test_empty_robot_name(spec):
    with pytest.raises(ModelError, match=r"is empty: give a Table-2 name"):
        load_arm(spec)


# ---------------------------------------------------------------------- identities
@pytest.mark.parametrize("name", ["R-1", "ur3", "panda", "so100", "double_pendulum"])
def test_identities_hold_on_real_arms(name):
    report = ident.check_identities(load_arm(name), n_states=15, seed=3)
    assert report.passed, report.format_table()
    assert report.min_eigenvalue_ratio > 0
    assert set(report.results) == set(ident.IDENTITIES)


def test_identities_catch_a_wrong_coriolis_matrix(monkeypatch):
    """A C off by a symmetric term breaks the skew-symmetry, the Christoffel and RNEA
    comparisons and the ABA reference, but not the checks that do not use C."""
    real = pin.computeCoriolisMatrix

    def wrong(model, data, q, dq):
        C = real(model, data, q, dq).copy()
        return C + 1e-3 * np.abs(C).max() * np.eye(len(q))

    monkeypatch.setattr(ident.pin, "computeCoriolisMatrix", wrong)
    report = ident.check_identities(load_arm("ur5"), n_states=5)
    failed = {k for k, r in report.results.items() if not r.passed}
    assert {"Mdot_minus_2C_skew", "C_christoffel", "C_dq_vs_rnea", "aba"} <= failed
    assert not {"M_crba_vs_rnea", "dM_dq_finite_diff", "power_balance"} & failed
    assert not report.passed


def test_identities_catch_a_wrong_forward_dynamics(monkeypatch):
    real = pin.aba

    def wrong(model, data, q, dq, tau, *args):
        return real(model, data, q, dq, tau, *args) * (1 + 1e-4)

    monkeypatch.setattr(ident.pin, "aba", wrong)
    report = ident.check_identities(load_arm("R-2"), n_states=5)
    failed = {k for k, r in report.results.items() if not r.passed}
    assert {"aba", "power_balance"} <= failed and "C_christoffel" not in failed


def test_identities_catch_an_inconsistent_potential_energy(monkeypatch):
    """Gravity torque and potential energy disagree (a gravity vector changed between them):
    the energy checks see it, the algebraic ones do not."""
    real = pin.computePotentialEnergy

    def wrong(model, data, q):
        return 1.05 * real(model, data, q)

    monkeypatch.setattr(ident.pin, "computePotentialEnergy", wrong)
    report = ident.check_identities(load_arm("ur5"), n_states=5)
    failed = {k for k, r in report.results.items() if not r.passed}
    assert {"power_balance", "free_motion_energy"} <= failed
    assert "aba" not in failed and "C_christoffel" not in failed


@pytest.mark.parametrize("kw,pattern", [
    (dict(n_states=0), r"--states must be an integer >= 1"),
    (dict(n_states=10 ** 7), r"--states 10000000 exceeds the limit 100000"),
    (dict(seed=-1), r"--seed must be an integer >= 0, got -1"),
    (dict(tolerance=math.nan), r"--tolerance must be a finite number > 0"),
])
def test_identity_arguments_checked(kw, pattern):
    with pytest.raises(MmctlError, match=pattern):
        ident.check_identities(load_arm("R-1"), **kw)
