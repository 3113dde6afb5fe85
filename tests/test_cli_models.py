"""`mmctl urdf`, `mmctl validate`, `mmctl model` through the real dispatcher."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

import mmctl.cli as cli
from mmctl.models import TABLE2, table2_urdf_string

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def mmctl(monkeypatch, capsys):
    """Run ``mmctl ARGS`` in-process; only this layer's sub-commands are registered."""
    monkeypatch.setattr(cli, "COMMANDS", ("urdf", "validate", "model"))

    def run(*argv):
        code = cli.main(list(argv))
        out, err = capsys.readouterr()
        return code, out, err
    return run


def test_validate_json(mmctl):
    code, out, err = mmctl("validate", "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["tolerance"] == 1e-9
    assert 0 <= report["max_abs_error"] < 1e-9
    assert report["states_per_arm"] >= 1000
    assert set(report["arms"]) == set(TABLE2)
    for arm in report["arms"].values():
        assert {"M", "C", "ddq"} <= set(arm) and max(arm["M"], arm["C"], arm["ddq"]) < 1e-9


def test_validate_table_and_failure_exit(mmctl):
    code, out, _ = mmctl("validate", "--states", "50")
    assert code == 0 and "PASS" in out and "R-7" in out and "ddq abs" in out
    code, out, _ = mmctl("validate", "--states", "20", "--tolerance", "1e-300")
    assert code == 1 and "FAIL" in out


def test_urdf_regenerates_committed_files(mmctl, tmp_path):
    code, out, _ = mmctl("urdf", "--out", str(tmp_path))
    assert code == 0 and len(out.split()) == 7
    for name in TABLE2:
        text = (tmp_path / f"{name}.urdf").read_text(encoding="utf-8")
        assert text == (REPO / "urdf" / f"{name}.urdf").read_text(encoding="utf-8")
        assert text == table2_urdf_string(name)
    assert mmctl("urdf", "--check", "--out", str(REPO / "urdf"))[0] == 0
    (tmp_path / "R-3.urdf").write_text("stale")
    code, out, _ = mmctl("urdf", "--check", "--out", str(tmp_path))
    assert code == 1 and "R-3.urdf" in out


def test_model_json(mmctl):
    code, out, _ = mmctl("model", "R-1", "--json")
    assert code == 0
    d = json.loads(out)
    assert {"name", "nq", "nv", "joint_names", "mass_matrix_neutral"} <= set(d)
    p = TABLE2["R-1"]
    assert d["name"] == "R-1" and d["nq"] == d["nv"] == 2
    assert d["joint_names"] == ["joint1", "joint2"]
    M = d["mass_matrix_neutral"]
    assert M[0][0] == pytest.approx(p.P1 + 2 * p.P2) and M[1][1] == pytest.approx(p.P3)
    assert M[0][1] == pytest.approx(p.P3 + p.P2) == M[1][0]


def test_model_text_and_locks(mmctl):
    code, out, _ = mmctl("model", "panda", "--lock", "panda_finger_joint1",
                         "--lock", "panda_finger_joint2=0.01")
    assert code == 0 and "nv = 7" in out and "panda_joint7" in out
    table = out.split("\n  #  joint", 1)[1]
    assert "locked: panda_finger_joint1, panda_finger_joint2" in out
    assert "panda_finger_joint" not in table
    code, out, _ = mmctl("model", "panda", "--all-joints")
    assert code == 0 and "nv = 9" in out and "locked:" not in out
    code, out, _ = mmctl("model", str(REPO / "urdf" / "R-5.urdf"))
    assert code == 0 and "joint2" in out and "revolute z" in out


@pytest.mark.parametrize("argv,pattern", [
    (("model", "nosuchbot"), "unknown robot 'nosuchbot'.*known names: R-1"),
    (("model", "missing/arm.urdf"), "URDF file not found: missing/arm.urdf"),
    (("model", "ur5", "--lock", "nope"), "cannot lock joint 'nope'"),
    (("model", "ur5", "--lock", "elbow_joint=x"), "--lock 'elbow_joint=x'"),
    (("validate", "--states", "-3"), r"--states must be an integer >= 0, got -3"),
    (("validate", "--states", "1e10"), r"--states 1e10 exceeds the limit 100000"),
    (("validate", "--states", "abc"), r"--states 'abc' is not a number"),
    (("validate", "--seed", "-1"), r"--seed must be an integer >= 0, got -1"),
    (("validate", "ur5", "--states", "0"), r"--states must be an integer >= 1, got 0"),
    (("validate", "--params", "x.toml"), r"--params needs ARM"),
    (("validate", "R-1", "--params", "missing.toml"), r"--params file not found: missing\.toml"),
    (("validate", "ur5", "--params", str(REPO / "pyproject.toml")), r"unknown key"),
    (("validate", "nosuchbot"), "unknown robot 'nosuchbot'"),
    (("model", ""), r"robot '' is empty: give a Table-2 name"),
    (("model", "   "), r"robot '   ' is empty"),
])
def test_cli_errors_are_one_line(mmctl, argv, pattern):
    import re
    code, out, err = mmctl(*argv)
    assert code == 2
    assert err.startswith(f"mmctl {argv[0]}: error: ") and "Traceback" not in err
    assert re.search(pattern, err), err


def test_cli_bad_urdf_files(mmctl, tmp_path):
    cases = {
        "malformed.urdf": ("<robot name='x'><link name='a'>", "malformed XML at line"),
        "floating.urdf": ("<robot name='x'><link name='a'/><link name='b'/><joint name='f' "
                          "type='floating'><parent link='a'/><child link='b'/></joint></robot>",
                          "joint 'f' has type='floating': a floating base"),
        "negmass.urdf": ("<robot name='x'><link name='a'/><link name='b'><inertial>"
                         "<mass value='-2'/><inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' "
                         "izz='1'/></inertial></link><joint name='j' type='continuous'>"
                         "<parent link='a'/><child link='b'/><axis xyz='0 0 1'/></joint>"
                         "</robot>", "link 'b' <inertial> <mass value=-2>"),
        "fixed.urdf": ("<robot name='x'><link name='a'/><link name='b'/><joint name='j' "
                       "type='fixed'><parent link='a'/><child link='b'/></joint></robot>",
                       "no actuated joint"),
    }
    for fname, (text, message) in cases.items():
        path = tmp_path / fname
        path.write_text(text)
        code, _, err = mmctl("model", str(path))
        assert code == 2 and str(path) in err and message in err, err


# ---------------------------------------------------------------------- validate ARM
def test_validate_arm_json_reports_every_identity(mmctl):
    code, out, err = mmctl("validate", "ur3", "--json", "--states", "40")
    assert code == 0, err
    d = json.loads(out)
    assert d["arm"] == "ur3" and d["nv"] == 6 and d["states"] == 40 and d["passed"]
    from mmctl.models.identities import IDENTITIES
    assert set(d["identities"]) == set(IDENTITIES)
    for name, entry in d["identities"].items():
        assert {"error", "tolerance", "passed"} <= set(entry), name
        assert entry["passed"] and entry["error"] <= entry["tolerance"], (name, entry)
    assert d["identities"]["M_positive_definite"]["min_eigenvalue_ratio"] > 0
    assert "closed_form" not in d


def test_validate_params_file_checks_a_labs_urdf(mmctl, tmp_path):
    """A lab's 2-link URDF (here R-4's file under another name) against its own table:
    the right table passes, a table with one wrong entry fails with exit 1."""
    urdf = tmp_path / "my_arm.urdf"
    urdf.write_text(table2_urdf_string("R-4"))
    p = TABLE2["R-4"]
    keys = ("J1", "J2", "m1", "m2", "r1", "r2", "ra1", "ra2")
    good = tmp_path / "good.toml"
    good.write_text("".join(f"{k} = {getattr(p, k)!r}\n" for k in keys))
    code, out, err = mmctl("validate", str(urdf), "--params", str(good), "--json",
                           "--states", "30")
    assert code == 0, err
    d = json.loads(out)
    cf = d["closed_form"]
    assert cf["passed"] and set(cf["quantities"]) == {"M", "C", "Minv", "ddq"}
    assert all(q["error"] < 1e-12 for q in cf["quantities"].values())
    bad = tmp_path / "bad.toml"
    bad.write_text(good.read_text().replace(f"m2 = {p.m2!r}", f"m2 = {p.m2 * 1.01!r}"))
    code, out, _ = mmctl("validate", str(urdf), "--params", str(bad), "--states", "30")
    assert code == 1 and "FAIL" in out
    # r2 does not enter the dynamics (docs/notes/models.md): a wrong r2 still passes
    r2 = tmp_path / "r2.toml"
    r2.write_text(good.read_text().replace(f"r2 = {p.r2!r}", "r2 = 9.0"))
    assert mmctl("validate", str(urdf), "--params", str(r2), "--states", "30")[0] == 0


@pytest.mark.parametrize("text,pattern", [
    ("J1 = 1\n", r"missing keys J2, m1"),
    ("J1 = 1\nJ2 = 1\nm1 = 1\nm2 = 1\nr1 = 1\nr2 = 1\nra1 = 1\nra2 = 'x'\n",
     r"ra2 = 'x' is not a number"),
    ("J1 = 1\nJ2 = 1\nm1 = -1\nm2 = 1\nr1 = 1\nr2 = 1\nra1 = 1\nra2 = 1\n",
     r"m1 = -1 must be a finite number > 0"),
    ("J1 = 1\nJ2 = 1\nm1 = true\nm2 = 1\nr1 = 1\nr2 = 1\nra1 = 1\nra2 = 1\n",
     r"m1 = True is not a number"),
    ("J1 = nan\nJ2 = 1\nm1 = 1\nm2 = 1\nr1 = 1\nr2 = 1\nra1 = 1\nra2 = 1\n",
     r"J1 = nan must be a finite number > 0"),
    ("J1 = 1\nJ3 = 1\n", r"unknown key 'J3'"),
    ("J1 = = 1\n", r"invalid TOML"),
])
def test_validate_bad_params_file_is_one_line(mmctl, tmp_path, text, pattern):
    import re
    f = tmp_path / "p.toml"
    f.write_text(text)
    code, out, err = mmctl("validate", "R-1", "--params", str(f))
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert str(f) in err and re.search(pattern, err), err


def test_validate_params_needs_a_planar_two_link_arm(mmctl, tmp_path):
    f = tmp_path / "p.toml"
    f.write_text("".join(f"{k} = 1.0\n" for k in ("J1", "J2", "m1", "m2", "r1", "r2",
                                                  "ra1", "ra2")))
    code, _, err = mmctl("validate", "ur5", "--params", str(f))
    assert code == 2 and "needs a 2-joint planar arm; 'ur5' has 6 joints" in err


def test_model_json_reports_effort_and_gravity(mmctl):
    code, out, _ = mmctl("model", "double_pendulum", "--json")
    d = json.loads(out)
    assert code == 0 and d["effort_limit_defaulted"] == [True, True]   # effort="0" in file
    assert all(e > 0 for e in d["effort_limit"]) and d["locked_joints"] == []
    code, out, _ = mmctl("model", "ur5", "--json")
    d = json.loads(out)
    assert d["effort_limit"] == [150, 150, 150, 28, 28, 28] and not any(d["effort_limit_defaulted"])
    code, out, _ = mmctl("model", "double_pendulum")
    assert code == 0 and "* effort not given in the URDF" in out


def test_model_same_file_same_gravity(mmctl):
    """Issue 12: `mmctl model R-1` and `mmctl model mmctl/urdf/R-1.urdf` describe one model."""
    by_name = json.loads(mmctl("model", "R-1", "--json")[1])
    by_path = json.loads(mmctl("model", str(REPO / "mmctl" / "urdf" / "R-1.urdf"), "--json")[1])
    assert by_name["default_gravity"] == by_path["default_gravity"] == [0.0, -9.81, 0.0]
    for key in ("mass_matrix_neutral", "effort_limit", "total_mass"):
        assert by_name[key] == by_path[key], key


def test_model_warns_on_a_massless_link_with_a_child_joint(mmctl, tmp_path):
    inertial = ("<inertial><mass value='1'/><inertia ixx='1' ixy='0' ixz='0' iyy='1' iyz='0' "
                "izz='1'/></inertial>")
    f = tmp_path / "m.urdf"
    f.write_text(
        "<robot name='m'><link name='base'/><link name='mid'/>"
        f"<link name='tip'>{inertial}</link>"
        "<joint name='a' type='fixed'><parent link='base'/><child link='mid'/></joint>"
        "<joint name='b' type='continuous'><parent link='mid'/><child link='tip'/>"
        "<axis xyz='0 0 1'/></joint></robot>")
    code, out, err = mmctl("model", str(f))
    assert code == 0 and "nv = 1" in out
    assert err.strip() == (f"mmctl model: warning: {f}: link 'mid' has no <inertial> but "
                           f"carries a child joint; it is taken as massless")


def test_validate_params_on_a_third_party_urdf(mmctl, tmp_path):
    """example-robot-data's double_pendulum_simple against its own row, read off the file
    by hand: axes along x, joint 2 at 0.1 m along z from joint 1 (the x offset is along the
    axis), centres of mass at 0.05 m and 0.1 m, J = ixx about each centre of mass."""
    f = tmp_path / "dp.toml"
    f.write_text("J1 = 0.000177083\nJ2 = 0.001015625\nm1 = 0.2\nm2 = 0.3\n"
                 "r1 = 0.1\nr2 = 0.2\nra1 = 0.05\nra2 = 0.1\n")
    code, out, err = mmctl("validate", "double_pendulum_simple", "--params", str(f), "--json",
                           "--states", "30")
    assert code == 0, err
    q = json.loads(out)["closed_form"]["quantities"]
    assert all(v["error"] < 1e-12 for v in q.values()), q
    f.write_text(f.read_text().replace("ra2 = 0.1", "ra2 = 0.12"))
    code, out, _ = mmctl("validate", "double_pendulum_simple", "--params", str(f), "--json",
                         "--states", "30")
    assert code == 1 and json.loads(out)["closed_form"]["quantities"]["M"]["error"] > 1e-3


# ------------------------------------------------------------- validate ARM --model
EXAMPLES = REPO / "examples"
THREE_LINK = EXAMPLES / "three_link.urdf"
CLOSED_FORM = EXAMPLES / "closed_form_3link.py"


def _example_module():
    import importlib.util
    spec = importlib.util.spec_from_file_location("closed_form_3link_test", CLOSED_FORM)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_three_link_urdf_is_the_examples_output():
    assert THREE_LINK.read_text(encoding="utf-8") == _example_module().urdf()


def test_validate_model_hand_derived_3link_agrees_with_pinocchio(mmctl):
    """The oracle: M, C, G derived by hand (examples/closed_form_3link.py) against
    Pinocchio's CRBA, Coriolis matrix and gravity of the URDF, edge states included."""
    code, out, err = mmctl("validate", str(THREE_LINK), "--model",
                           f"{CLOSED_FORM}:ThreeLinkPlanar", "--json", "--states", "200")
    assert code == 0, err
    d = json.loads(out)
    um = d["user_model"]
    assert d["passed"] and um["passed"] and um["nv"] == 3
    assert um["gravity"] == [0.0, -9.81, 0.0]            # the file's <mmctl gravity>
    assert set(um["quantities"]) == {"M", "C", "C_dq", "G"} and um["not_provided"] == []
    assert um["edge_states"] == 18 and um["states"] == 218   # 6 q's (limits finite) x 3 dq
    for name, q in um["quantities"].items():
        assert q["error"] < 1e-12 and q["tolerance"] == 1e-9 and q["passed"], (name, q)
        assert len(q["worst_state"]["q"]) == 3 and len(q["worst_state"]["dq"]) == 3
    assert um["params"]["m3"] == 1.0
    # the text table says the same
    code, out, _ = mmctl("validate", str(THREE_LINK), "--model",
                         f"{CLOSED_FORM}:ThreeLinkPlanar", "--states", "20")
    assert code == 0 and out.rstrip().endswith("PASS") and "G " in out


@pytest.mark.parametrize("change,failing", [
    ("m3=1.05", {"M", "C", "C_dq", "G"}),     # a link mass 5 % off: every quantity
    ("I1=0.071", {"M"}),                      # joint 1's inertia: M11 only (not in C, G)
    ("g=9.80665", {"G"}),                     # another gravity: G only
])
def test_validate_model_catches_a_wrong_model(mmctl, tmp_path, change, failing):
    wrong = tmp_path / "wrong.py"
    wrong.write_text(
        "import importlib.util\n"
        f"spec = importlib.util.spec_from_file_location('cf3', {str(CLOSED_FORM)!r})\n"
        "cf3 = importlib.util.module_from_spec(spec)\n"
        "spec.loader.exec_module(cf3)\n"
        f"model = cf3.ThreeLinkPlanar({change})\n")
    code, out, err = mmctl("validate", str(THREE_LINK), "--model", f"{wrong}:model",
                           "--json", "--states", "50")
    assert code == 1, err
    um = json.loads(out)["user_model"]
    assert not um["passed"]
    bad = {k for k, q in um["quantities"].items() if not q["passed"]}
    assert bad == failing, um["quantities"]
    for k in bad:
        q = um["quantities"][k]
        assert q["error"] > 1e-4 and q["abs_error"] == q["worst_state"]["abs_error"]


def test_validate_model_with_only_M_checks_M(mmctl, tmp_path):
    """A module-level M (no class), C and G absent: M is checked, the rest reported as
    not provided; R-2's eq.-64 mass matrix written out."""
    p = TABLE2["R-2"]
    f = tmp_path / "m_only.py"
    f.write_text("import numpy as np\n"
                 f"P1, P2, P3 = {p.P1!r}, {p.P2!r}, {p.P3!r}\n"
                 "def M(q):\n"
                 "    c = np.cos(q[1])\n"
                 "    return [[P1 + 2 * P2 * c, P3 + P2 * c], [P3 + P2 * c, P3]]\n")
    code, out, err = mmctl("validate", "R-2", "--model", str(f), "--json", "--states", "30")
    assert code == 0, err
    um = json.loads(out)["user_model"]
    assert set(um["quantities"]) == {"M"} and um["not_provided"] == ["C", "G"]
    assert um["quantities"]["M"]["error"] < 1e-12


@pytest.mark.parametrize("body,spec_tail,pattern", [
    (None, ":X", r"--model .*nothere\.py:X: file not found"),
    ("class A:\n    pass\n", ":B", r"has no attribute 'B' \(it defines: A\)"),
    ("class A:\n    pass\n", ":A", r"A has no callable M\(q\)"),
    ("import numpy as np\nclass A:\n    def M(self, q):\n        return np.eye(2)\n", ":A",
     r"M\(q\) has shape \(2, 2\), expected \(3, 3\) \(the arm has 3 joints\)"),
    ("import numpy as np\nclass A:\n    def M(self, q):\n        return np.eye(3)\n"
     "    def G(self, q):\n        return np.zeros((3, 1))\n", ":A",
     r"G\(q\) has shape \(3, 1\), expected \(3,\)"),
    ("class A:\n    def M(self, q):\n        raise KeyError('m9')\n", ":A",
     r"M\(q\) raised KeyError: 'm9'"),
    ("class A:\n    def __init__(self, x):\n        pass\n", ":A", r"A\(\) \(no arguments\) raised"),
    ("def M(q)\n    return 1\n", ":M", r"line 1: syntax error"),
    ("raise RuntimeError('no licence')\n", ":M", r"importing .* raised RuntimeError: no licence"),
])
def test_validate_bad_model_is_one_line(mmctl, tmp_path, body, spec_tail, pattern):
    import re
    f = tmp_path / ("nothere.py" if body is None else "lab.py")
    if body is not None:
        f.write_text(body)
    code, out, err = mmctl("validate", str(THREE_LINK), "--model", f"{f}{spec_tail}")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith("mmctl validate: error: --model ") and "Traceback" not in err
    assert re.search(pattern, err), err


def test_validate_model_needs_arm(mmctl):
    code, out, err = mmctl("validate", "--model", f"{CLOSED_FORM}:ThreeLinkPlanar")
    assert code == 2 and "--model needs ARM" in err
