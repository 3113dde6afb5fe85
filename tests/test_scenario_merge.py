"""Scenario files that extend another one, and ``--set`` (mmctl.sim.scenario_merge).

The oracle of ``extends`` is the hand-merged full file: a short file that extends a
shipped scenario must load to exactly the scenario of the whole file edited by hand."""
from __future__ import annotations

import dataclasses
import subprocess
import sys
import tomllib

import pytest

from mmctl.errors import ScenarioError
from mmctl.sim.scenario import BUILTIN, builtin_path, load_scenario
from mmctl.sim.scenario_merge import merge_tables, parse_value


def _same_experiment(a, b):
    """Every section equal (the file's own name, source and chain aside)."""
    skip = {"name", "description", "source", "raw", "extends"}
    for f in dataclasses.fields(a):
        if f.name not in skip:
            assert getattr(a, f.name) == getattr(b, f.name), f.name
    own = ("name", "description")
    assert ({k: v for k, v in a.raw.items() if k not in own} ==
            {k: v for k, v in b.raw.items() if k not in own})


def test_extends_equals_the_hand_merged_full_file(tmp_path):
    text = builtin_path("any-arm").read_text()
    full = (text.replace('arms = ["ur5", "ur5", "ur5", "ur5"]',
                         'arms = ["ur3", "ur3", "ur3", "ur3"]')
                .replace("Ta = 5.0", "Ta = 8.0")
                .replace("a1 = 100.0", "a1 = 60.0")
                .replace('name = "any-arm"', 'name = "mine"')
                .replace('description = "4 x one URDF arm, computed-torque inner loop, '
                         'effort limits, one gain set"', 'description = ""'))
    assert full.count("ur3") == 4 and "Ta = 8.0" in full and "a1 = 60.0" in full
    (tmp_path / "full.toml").write_text(full)
    (tmp_path / "mine.toml").write_text(
        'extends = "any-arm"\n[formation]\narms = ["ur3", "ur3", "ur3", "ur3"]\n'
        '[qppc]\nTa = 8.0\n[surface.agitsmc]\na1 = 60.0\n')
    short, hand = load_scenario(tmp_path / "mine.toml"), load_scenario(tmp_path / "full.toml")
    _same_experiment(short, hand)
    # tables merged key by key: the base's other keys are still there
    assert short.qppc.beta0 == 3.0 and short.surface.params.a2 == 1.0
    assert short.name == "mine"                    # named after its own file, not inherited
    assert short.description == ""
    assert short.extends == (str(builtin_path("any-arm")),)


def test_a_list_replaces_the_whole_list_and_chains_resolve_relative_paths(tmp_path):
    sub = tmp_path / "lab"
    sub.mkdir()
    (sub / "base.toml").write_text(
        'extends = "paper"\nname = "lab-base"\n[graph]\nedges = [[1, 2], [2, 3], [3, 4], '
        '[4, 5], [5, 6], [6, 7]]\npinned = [1]\n[qppc]\nTa = 15.0\n')
    (tmp_path / "child.toml").write_text(
        'extends = "lab/base.toml"\n[graph]\nedges = [[1, 2], [1, 3], [3, 4], [4, 5], '
        '[5, 6], [6, 7]]\n[[faults]]\nPhi = 0.5\narms = [3]\n')
    s = load_scenario(tmp_path / "child.toml")
    assert s.graph.edges == ((1, 2), (1, 3), (3, 4), (4, 5), (5, 6), (6, 7))
    assert s.graph.pinned == (1,)                   # from lab/base.toml
    assert s.qppc.Ta == 15.0 and s.qppc.beta0 == load_scenario("paper").qppc.beta0
    paper = tomllib.loads(builtin_path("paper").read_text())
    assert len(paper["faults"]) >= 1
    assert len(s.faults) == 1 and s.faults[0].Phi == 0.5 and s.faults[0].arms == (2,)
    assert s.name == "child"
    assert [p.split("/")[-1] for p in s.extends] == ["base.toml", "paper.toml"]


def test_merge_tables_does_not_touch_its_arguments():
    base = {"a": {"x": 1, "y": [1, 2]}, "b": 2}
    over = {"a": {"y": [3]}, "c": {"z": 1}}
    out = merge_tables(base, over)
    assert out == {"a": {"x": 1, "y": [3]}, "b": 2, "c": {"z": 1}}
    assert base == {"a": {"x": 1, "y": [1, 2]}, "b": 2} and over == {"a": {"y": [3]},
                                                                    "c": {"z": 1}}


@pytest.mark.parametrize("files, msg", [
    ({"a.toml": 'extends = "b.toml"\n', "b.toml": 'extends = "a.toml"\n'}, "a cycle"),
    ({"a.toml": 'extends = "a.toml"\n'}, "a cycle"),
    ({"a.toml": 'extends = "paperr"\n'}, "unknown scenario"),
    ({"a.toml": 'extends = "missing.toml"\n'}, "not found"),
    ({"a.toml": "extends = 3\n"}, "give a shipped scenario"),
])
def test_bad_extends_is_one_line_naming_the_file(tmp_path, files, msg):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    with pytest.raises(ScenarioError) as e:
        load_scenario(tmp_path / "a.toml")
    s = str(e.value)
    assert msg in s and "\n" not in s and "extends = " in s and ".toml" in s.split(":")[0]


def test_a_bad_value_inherited_or_own_names_the_file(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "any-arm"\n[qppc]\nTa = "soon"\n')
    with pytest.raises(ScenarioError, match=r"a\.toml: \[qppc\] Ta = \"soon\": must be"):
        load_scenario(tmp_path / "a.toml")


@pytest.mark.parametrize("text, value", [
    ("10", 10), ("1.5", 1.5), ("true", True), ("case1", "case1"), ('"case1"', "case1"),
    ('["ur5"]*3', ["ur5"] * 3), ("[1, 2] * 2", [1, 2, 1, 2]), ("[[1, 2], [2, 3]]", [[1, 2], [2, 3]]),
    ("inf", float("inf")), ("{ eps = 0.1 }", {"eps": 0.1}), ("my arm.urdf", "my arm.urdf"),
])
def test_set_values_are_toml_else_text(text, value):
    assert parse_value(text) == value


@pytest.mark.parametrize("text", ["3*4", '"ur5"*4', "[]*3", "[1]*0", "[1]*100000000"])
def test_set_repetition_is_for_nonempty_lists_only(text):
    with pytest.raises(ScenarioError, match=r"\*"):
        parse_value(text)


def test_set_changes_keys_and_equals_the_edited_file(tmp_path):
    s = load_scenario("any-arm", sets=['formation.arms=["ur3"]*4', "qppc.Ta=8",
                                       "surface.agitsmc.a1=60.0", "learner.cnnodp.L=5"])
    text = (builtin_path("any-arm").read_text()
            .replace('arms = ["ur5", "ur5", "ur5", "ur5"]', 'arms = ["ur3", "ur3", "ur3", "ur3"]')
            .replace("Ta = 5.0", "Ta = 8")
            .replace("a1 = 100.0", "a1 = 60.0").replace("L = 10", "L = 5"))
    (tmp_path / "any-arm.toml").write_text(text)
    _same_experiment(s, load_scenario(tmp_path / "any-arm.toml"))
    assert s.qppc.Ta == 8.0 and s.learner.params.L == 5
    # a later --set of the same key wins
    assert load_scenario("paper", sets=["qppc.Ta=8", "qppc.Ta=9"]).qppc.Ta == 9.0


@pytest.mark.parametrize("item, msg", [
    ("qppc.Ta=abc", '--set qppc.Ta=abc: [qppc] Ta = "abc": must be a number'),
    ("qppc.Tb=1", "--set qppc.Tb=1: [qppc]: unknown key 'Tb'"),
    ("qpc.Ta=1", "--set qpc.Ta=1: unknown section 'qpc'"),
    ("surface.agitsmc.a1=[1]", "--set surface.agitsmc.a1=[1]: [surface.agitsmc] a1 = [1]"),
    ("graph.pinned=[9]", "--set graph.pinned=[9]: [graph] pinned"),
    ("qppc.Ta", "--set qppc.Ta: expected SECTION.KEY=VALUE"),
    ("qppc..Ta=1", "--set qppc..Ta=1: 'qppc..Ta' is not a dotted key"),
    ("surface.kind=case9", '--set surface.kind=case9: [surface] kind = "case9": must be one of'),
    ("qppc=3", "--set qppc=3: [qppc] = 3: must be a table"),
])
def test_bad_set_names_the_option(item, msg):
    with pytest.raises(ScenarioError) as e:
        load_scenario("paper", sets=[item])
    assert str(e.value).startswith(msg), str(e.value)
    assert "\n" not in str(e.value)


def test_a_set_that_breaks_another_key_names_the_file_and_the_options():
    with pytest.raises(ScenarioError) as e:
        load_scenario("any-arm", sets=['formation.arms=["ur5"]*2'])
    s = str(e.value)
    assert s.startswith(f"{builtin_path('any-arm')} (with --set formation.arms=")
    assert "[graph] edges" in s and "follower 3 outside 1..2" in s


def _mmctl(*args, cwd=None):
    """``python -m mmctl ARGS``: the console entry point, in a fresh process."""
    return subprocess.run([sys.executable, "-m", "mmctl", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def _mmctl_here(capfd, *args):
    """``mmctl ARGS`` through ``mmctl.cli.main`` in this process (argparse's exits
    caught): (exit code, stdout, stderr). The same parser and commands as the entry
    point (``mmctl/__main__.py`` is ``sys.exit(main())``) without the ~4 s a fresh
    interpreter takes to import them; each contract below keeps one ``_mmctl`` case."""
    from mmctl.cli import main
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    out, err = capfd.readouterr()
    return code, out, err


@pytest.mark.parametrize("cmd, fresh", [
    (("run", "any-arm", "--set", "qppc.Ta=abc"), True),
    (("robustness", "--arms", "ur5", "--set", "qppc.Ta=abc"), False),
], ids=["run", "robustness"])
def test_cli_bad_set_exits_2_before_any_work(tmp_path, capfd, cmd, fresh):
    out = tmp_path / "out"
    if fresh:
        p = _mmctl(*cmd, "--out", str(out))
        code, err = p.returncode, p.stderr
    else:
        code, _, err = _mmctl_here(capfd, *cmd, "--out", str(out))
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and '--set qppc.Ta=abc: [qppc] Ta = "abc"' in lines[0]
    assert not out.exists() and "Traceback" not in err


def test_cli_sweep_set_applies_to_the_base_scenario(tmp_path):
    camp = tmp_path / "c.toml"
    camp.write_text('scenario = "paper"\nduration = 0.01\n[[axis]]\nkind = "grid"\nkey = "qppc.beta0"\n'
                    'values = [5.0, 6.0]\n')
    from mmctl.campaign import Campaign
    c = Campaign.load(camp, sets=["qppc.Ta=12"])
    assert all(r.raw["qppc"]["Ta"] == 12 for r in c.spec.runs)
    assert c.spec.summary()["set"] == ["qppc.Ta=12"]
    assert Campaign.load(camp).spec.runs[0].run_id != c.spec.runs[0].run_id
    p = _mmctl("sweep", str(camp), "--set", "qppc.Ta=x", "--out", str(tmp_path / "o"))
    assert p.returncode == 2 and p.stderr.count("\n") == 1
    assert '--set qppc.Ta=x: [qppc] Ta = "x"' in p.stderr
    assert not (tmp_path / "o").exists()


def test_cli_scenarios_lists_every_shipped_scenario_with_its_description(capfd):
    p = _mmctl("scenarios")              # the entry point (the descriptions are UTF-8)
    assert p.returncode == 0, p.stderr
    for name in BUILTIN:
        desc = tomllib.loads(builtin_path(name).read_text())["description"]
        assert desc
        assert any(line.split()[0] == name and desc in line for line in p.stdout.splitlines())
    code, out, _ = _mmctl_here(capfd, "scenarios", "any-arm")
    assert code == 0 and out == builtin_path("any-arm").read_text()
    code, _, err = _mmctl_here(capfd, "scenarios", "nope")
    assert code == 2 and "unknown scenario 'nope'" in err


@pytest.mark.parametrize("cmd", ["run", "robustness", "sweep", "compare", "bench", "scenarios"])
def test_every_help_that_takes_a_scenario_lists_the_shipped_ones(cmd, capfd, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")  # argparse wraps to the terminal's width
    code, out, _ = _mmctl_here(capfd, cmd, "--help")
    assert code == 0
    flat = " ".join(out.split())
    assert all(name in flat for name in BUILTIN), (cmd, out)


def test_the_entry_points_help_is_the_in_process_help(capfd, monkeypatch):
    monkeypatch.setenv("COLUMNS", "80")  # both sides: the child inherits it
    p = _mmctl("run", "--help")
    assert p.returncode == 0, p.stderr
    code, out, _ = _mmctl_here(capfd, "run", "--help")
    assert code == 0 and p.stdout == out


def test_the_run_records_the_resolved_scenario_and_it_reloads_to_the_same(tmp_path):
    from mmctl.analysis.pipeline import run_and_save
    from mmctl._io import read_json
    from mmctl.sim.scenario import scenario_from_dict
    (tmp_path / "short.toml").write_text('extends = "paper"\n[qppc]\nTa = 12.0\n')
    scen = load_scenario(tmp_path / "short.toml", sets=["simulation.log_dt=0.005"])
    res, _, out = run_and_save(scen, tmp_path / "r", duration=0.02, progress=False,
                               figures=False)
    meta = read_json(out / "meta.json")            # the JSON converter: "inf" -> inf
    assert meta["extends"] == [str(builtin_path("paper"))]
    again = scenario_from_dict(meta["resolved_scenario"], source="meta.json",
                               name=meta["scenario"])
    _same_experiment(again, scen)
    assert again.qppc.Ta == 12.0 and again.simulation.log_dt == 0.005
    assert "extends" not in meta["resolved_scenario"]
