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
    (("validate", "--states", "-3"), "n_random"),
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
