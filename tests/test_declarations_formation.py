"""[formation] and [graph] declared like every other section (mmctl._params): the list
checks Names, Poses and Pairs, and ``required``, give the dataclass check, the scenario
schema's check and one-line message, the resolved-scenario dump and the docs row; no
hand-written SECTION_KEYS entry is left for them."""
from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

from mmctl._params import (Names, Pairs, Params, Poses, Selection, declaration, declared,
                           param)
from mmctl.errors import ParameterError, ScenarioError
from mmctl.sim import scenario as scen_mod
from mmctl.sim import schema as sc
from mmctl.sim import schema_docs
from mmctl.sim.scenario import SECTIONS, load_scenario, scenario_from_dict
from mmctl.sim.scenario_config import FormationConfig, GraphConfig
from mmctl.sim.scenario_dump import dump_scenario, resolve_arm_values

ROOT = Path(__file__).resolve().parents[1]
PAPER = load_scenario("paper").raw
P6 = [0, 0, 0, 0, 0, 0]


def _error(override: dict) -> str:
    raw = scen_mod._deep_merge(PAPER, override)
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(raw, source="my.toml", name="paper")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("my.toml: "), msg
    return msg[len("my.toml: "):]


# ------------------------------------------------------------- one toy declaration
@dataclass(frozen=True)
class ToyNet(Params):
    """A section built the documented way with the three list checks."""
    robots: tuple[str, ...] = param((), check=Names("robot", "any name", min_len=1, max_len=3),
                                    required=True, doc="the robots")
    poses: tuple | None = param(None, check=Poses(max_len=3), unit="m, rad", doc="their poses")
    links: tuple = param((), check=Pairs("robot", rows="links", row="link", max_len=4),
                         doc="who hears whom")
    heads: tuple[int, ...] = param((1,), check=Selection("robot", words=()), doc="the heads")


def test_toy_list_declarations_give_check_schema_message_and_docs_row():
    # the dataclass check (lists stored as tuples, None = unset)
    t = ToyNet(robots=["a", "b"], poses=[P6, [1, 2, 3, 0, 0, 0]], links=[[1, 2]], heads=[2])
    assert t.robots == ("a", "b") and t.links == ((1, 2),) and t.heads == (2,)
    assert t.poses == ((0.0,) * 6, (1.0, 2.0, 3.0, 0.0, 0.0, 0.0))
    assert ToyNet(robots=["a"]).poses is None
    for kw, name in ((dict(robots=()), "robots"), (dict(robots=["a", " "]), "robots"),
                     (dict(robots=["a"] * 4), "robots"), (dict(robots=["a"], poses=[P6[:5]]), "poses"),
                     (dict(robots=["a"], poses=[[math.nan] * 6]), "poses"),
                     (dict(robots=["a"], links=[[1, 1]]), "links"),
                     (dict(robots=["a"], links=[[1, 2], [1, 2]]), "links"),
                     (dict(robots=["a"], links=[[0, 2]]), "links"),
                     (dict(robots=["a"], links=[[True, 2]]), "links"),
                     (dict(robots=["a"], heads=[1, 1]), "heads"),
                     (dict(robots=["a"], heads=()), "heads")):
        with pytest.raises(ParameterError, match=rf"^ToyNet\.{name} must be "):
            ToyNet(**kw)
    # the schema check and its one-line message, as the loader words it
    keys = scen_mod._field_keys("toy", ToyNet)

    def msg(table):
        with pytest.raises(ScenarioError) as exc:
            scen_mod._check_table(table, "[toy]", keys)
        return str(exc.value)
    assert msg({"robots": 5}) == "[toy] robots = 5: must be a list of robot names (any name), " \
                                 "not an integer"
    assert msg({"robots": []}) == "[toy] robots = []: must not be empty"
    assert msg({"robots": ["a"] * 4}) == '[toy] robots = ["a", "a", "a", "a"]: has 4 robots, ' \
                                         'the limit is 3'
    assert msg({"robots": ["a", 2]}) == "[toy] robots[2] = 2: must be a non-empty string, " \
                                        "not an integer"
    assert msg({"poses": [P6, [0, 0, 0, 0, 0, math.inf]]}) == \
        "[toy] poses[2] = [0, 0, 0, 0, 0, inf]: entry 6: must be a finite number, not inf"
    assert msg({"poses": [P6[:4]]}) == "[toy] poses[1] = [0, 0, 0, 0]: must be [x, y, z, roll, " \
                                       "pitch, yaw] (6 numbers), got 4 numbers"
    assert msg({"links": [[1, 2], [3, 3]]}) == \
        "[toy] links[2] = [3, 3]: a robot cannot receive from itself"
    assert msg({"links": [[1, 2], [2, 1], [1, 2]]}) == \
        "[toy] links[3] = [1, 2]: the same link as links[1]"
    assert msg({"links": [[1, 2]] * 5}).endswith(": has 5 links, the limit is 4")
    assert msg({"links": [[1, 2.0]]}) == "[toy] links[1] = [1, 2.0]: entry 2: must be a robot " \
                                         "number (an integer >= 1), not a float"
    assert msg({"heads": "all"}) == '[toy] heads = "all": must be a list of 1-based robot ' \
                                    'numbers, not a string'
    assert msg({"heads": [2, 2]}) == "[toy] heads[2] = 2: robot 2 is listed twice"
    assert scen_mod._check_table({"robots": ["x"], "links": [[1, 2]]}, "[toy]", keys) == \
        {"robots": ("x",), "links": ((1, 2),)}
    # the docs rows
    rows = schema_docs.param_rows("`[toy]`", "toy", ToyNet)
    assert rows[0] == "| `[toy]` | `robots` | **required** |  | a list of robot names (any " \
                      "name) | the robots |"
    assert rows[1] == "|  | `poses` | unset | m, rad | a list of [x, y, z, roll, pitch, yaw] " \
                      "poses | their poses |"
    assert rows[2] == "|  | `links` | [] |  | a list of [from, to] pairs of robot numbers | " \
                      "who hears whom |"


#: values of every TOML type, valid and not, for the list checks
_SAMPLES = [None, 1, 1.5, True, "x", "", [], [""], ["a"], ["a", "b"], [" "], [1], [[1, 2]],
            [[1, 2], [2, 1]], [[1, 1]], [[1, 2], [1, 2]], [[0, 1]], [[1, 2, 3]], [[1]],
            [[1, True]], [[1.0, 2]], [P6], [P6, P6], [P6[:5]], [[math.nan] * 6],
            [[1e300] + P6[1:]], [P6 + [0]], [["a"] + P6[1:]], [1, 2], [1, 1], [0], [2, 3],
            [[P6]], "all"]


@pytest.mark.parametrize("section, key", [("formation", "arms"), ("formation", "base_poses"),
                                          ("formation", "locked_joints"), ("graph", "edges"),
                                          ("graph", "pinned"), ("formation", "paper_gravity")])
def test_the_file_check_accepts_what_the_declaration_holds(section, key):
    """Oracle: the schema's checker (the file) and the dataclass check (Python) are the
    same declaration: a value the file accepts is one the dataclass holds (the file is
    stricter only on magnitude, and on None, which a file cannot write)."""
    cls = SECTIONS[section]
    p = declaration(cls, key)
    f = next(f for f in dataclasses.fields(cls) if f.name == key)
    chk = sc.checker_for_field(section, f)
    for v in _SAMPLES:
        try:
            clean = chk(v)
        except sc.Bad:
            clean = None
        if clean is not None:
            assert p.check.holds(clean), (key, v, clean)
        elif v is not None and p.check.holds(v):
            flat = [x for r in v for x in (r if isinstance(r, list) else [r])]
            assert any(isinstance(x, float) and not abs(x) <= sc.MAX_MAGNITUDE for x in flat), \
                (key, v)


# ------------------------------------------------------- the package's two sections
def test_formation_and_graph_checks_come_from_the_declarations():
    assert "formation" not in sc.SECTION_KEYS and "graph" not in sc.SECTION_KEYS
    for section in ("formation", "graph"):
        cls = SECTIONS[section]
        for f in dataclasses.fields(cls):
            got = sc.checker_for_field(section, f)
            assert got == sc.checker_for_param(declaration(cls, f.name)), (section, f.name)
    assert [p.name for p in declared(FormationConfig) if p.required] == ["arms"]
    assert [p.name for p in declared(GraphConfig) if p.required] == ["pinned"]


def test_every_formation_and_graph_key_has_its_docs_row():
    text = (ROOT / "docs" / "scenarios.md").read_text(encoding="utf-8")
    block = text[text.index(schema_docs.BEGIN):text.index(schema_docs.END)]
    for section in ("formation", "graph"):
        cls = SECTIONS[section]
        fields = {f.name: f for f in dataclasses.fields(cls)}
        rows = schema_docs.param_rows(f"`[{section}]`", section, cls)
        assert len(rows) == len(fields)
        for row, p in zip(rows, declared(cls)):
            assert row in block, row
            accepted = sc.checker_for_field(section, fields[p.name]).describe()
            cells = [c.strip() for c in row.split(" | ")]
            assert cells[1] == f"`{p.name}`" and cells[3] == p.unit and cells[4] == accepted
            assert cells[2] == ("**required**" if p.required else
                                "unset" if p.default is None else sc.toml_repr(p.default))
    assert "| `[graph]` | `edges` | [] |  | a list of [from, to] pairs of follower numbers |" \
        in block
    assert "| `[formation]` | `arms` | **required** |" in block


@pytest.mark.parametrize("name", ["paper", "ur5-formation"])
def test_every_formation_and_graph_key_is_in_the_dump(name):
    s = load_scenario(name)
    text = dump_scenario(s)
    d = tomllib.loads(text)
    lines = text.splitlines()
    for section in ("formation", "graph"):
        for p in declared(SECTIONS[section]):
            value = getattr(getattr(s, section), p.name)
            if p.name in d[section]:
                note = "; ".join(x for x in (p.unit, p.doc) if x)
                assert any(ln.startswith(f"{p.name} = ") and ln.endswith(f"  # {note}")
                           for ln in lines), p.name
            else:
                assert value is None and f"# {p.name}: unset (its default applies)" in text
    assert d["graph"]["edges"] == [list(e) for e in s.graph.edges]
    assert d["graph"]["pinned"] == list(s.graph.pinned)


def test_dump_load_round_trip_gives_the_same_formation_and_graph():
    s = load_scenario("paper").with_overrides({
        "formation": {"gravity": "physical", "spacing": 3.5, "locked_joints": [],
                      "base_poses": [[1.5 * k, 0.25, 0, 0, 0, 0.1 * k] for k in range(7)],
                      "paper_gravity": [9.0, 8.5]},
        "graph": {"edges": [[1, 2], [2, 3], [3, 7], [7, 6], [4, 5], [5, 6], [6, 4]],
                  "pinned": [4, 1]}})
    text = dump_scenario(s)
    s2 = scenario_from_dict(tomllib.loads(text), source="dumped.toml")
    assert s2.formation == s.formation and s2.graph == s.graph
    assert dump_scenario(s2) == text
    # unset keys: the dump writes what they resolved to, the reload holds those numbers
    p = load_scenario("paper")
    r = resolve_arm_values(p)
    p2 = scenario_from_dict(tomllib.loads(dump_scenario(p)), source="dumped.toml")
    want = dataclasses.replace(p.formation, **{k: v for (sec, k), v in r.items()
                                               if sec == "formation"})
    assert p2.formation == want and p2.graph == p.graph
    assert isinstance(p2.formation.base_poses[0], tuple)


# --------------------------------------------------------- the one-line messages
CASES = [
    # Names: [formation] arms, locked_joints
    ({"formation": {"arms": 7}}, "[formation] arms = 7: must be a list of arm names (Table-2 "
                                 "names, URDF paths, robot names), not an integer"),
    ({"formation": {"arms": []}}, "[formation] arms = []: must not be empty"),
    ({"formation": {"arms": ["R-1", ""] + ["R-1"] * 5}},
     '[formation] arms[2] = "": must be a non-empty string'),
    ({"formation": {"arms": ["R-1"] * 6 + [["R-1"]]}},
     '[formation] arms[7] = ["R-1"]: must be a non-empty string, not a list'),
    ({"formation": {"locked_joints": ["finger", 3]}},
     "[formation] locked_joints[2] = 3: must be a non-empty string, not an integer"),
    ({"formation": {"locked_joints": "finger"}},
     '[formation] locked_joints = "finger": must be a list of joint names, not a string'),
    # Poses: [formation] base_poses
    ({"formation": {"base_poses": [P6] * 6 + [[0, 0, 0, 0, 0]]}},
     "[formation] base_poses[7] = [0, 0, 0, 0, 0]: must be [x, y, z, roll, pitch, yaw] "
     "(6 numbers), got 5 numbers"),
    ({"formation": {"base_poses": [P6, [0, 0, math.nan, 0, 0, 0]] + [P6] * 5}},
     "[formation] base_poses[2] = [0, 0, nan, 0, 0, 0]: entry 3: must be a finite number, "
     "not nan"),
    ({"formation": {"base_poses": [P6] * 3}},
     "[formation] base_poses = [[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, "
     "0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]: one pose per arm: has 3 poses, [formation] arms "
     "lists 7"),
    ({"formation": {"base_poses": "row"}},
     '[formation] base_poses = "row": must be a list of [x, y, z, roll, pitch, yaw] poses, '
     'not a string'),
    # OneOf, Vector, Range of [formation]
    ({"formation": {"gravity": "moon"}},
     '[formation] gravity = "moon": must be one of "paper", "physical", "none"'),
    ({"formation": {"paper_gravity": 9.8}},
     "[formation] paper_gravity = 9.8: must be a list of numbers, not a float"),
    ({"formation": {"spacing": 0}}, "[formation] spacing = 0: must be a number > 0"),
    # Pairs: [graph] edges
    ({"graph": {"edges": [[1, 2], [2, 3], [4, 4]]}},
     "[graph] edges[3] = [4, 4]: a follower cannot receive from itself"),
    ({"graph": {"edges": [[1, 2], [2, 3], [1, 2]]}},
     "[graph] edges[3] = [1, 2]: the same edge as edges[1]"),
    ({"graph": {"edges": [[1, 2], [2, 3, 4]]}},
     "[graph] edges[2] = [2, 3, 4]: must be a pair [from, to] of follower numbers, got 3 "
     "numbers"),
    ({"graph": {"edges": [[1, 2], [0, 3]]}},
     "[graph] edges[2] = [0, 3]: entry 1: must be a follower number (an integer >= 1)"),
    ({"graph": {"edges": {"from": 1}}},
     "[graph] edges = {from = 1}: must be a list of [from, to] pairs of follower numbers, "
     "not a table"),
    ({"graph": {"edges": [[1, 2], [2, 8]]}},
     "[graph] edges[2] = [2, 8]: follower 8 outside 1..7 ([formation] arms lists 7)"),
    # Selection without words: [graph] pinned
    ({"graph": {"pinned": "all"}},
     '[graph] pinned = "all": must be a list of 1-based follower numbers, not a string'),
    ({"graph": {"pinned": [4, 1, 4]}}, "[graph] pinned[3] = 4: follower 4 is listed twice"),
    ({"graph": {"pinned": [1, 0]}},
     "[graph] pinned[2] = 0: must be a follower number (an integer >= 1)"),
    ({"graph": {"pinned": [1, 8]}},
     "[graph] pinned[2] = 8: follower 8 outside 1..7 ([formation] arms lists 7)"),
]


@pytest.mark.parametrize("override, expected", CASES, ids=[c[1][:48] for c in CASES])
def test_a_bad_formation_or_graph_value_is_one_exact_line(override, expected):
    assert _error(override) == expected


@pytest.mark.parametrize("section, key, expected", [
    ("formation", "arms", "[formation] arms is required: give a list of arm names (Table-2 "
                          "names, URDF paths, robot names)"),
    ("graph", "pinned", "[graph] pinned is required: give a list of 1-based follower numbers"),
])
def test_a_missing_required_key_is_named(section, key, expected):
    raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in PAPER.items()}
    del raw[section][key]
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(raw, source="my.toml", name="paper")
    assert str(exc.value) == f"my.toml: {expected}"
    raw.pop(section)                                    # the whole section missing
    with pytest.raises(ScenarioError, match=r"^my\.toml: \[" + section + r"\] " + key +
                       " is required"):
        scenario_from_dict(raw, source="my.toml", name="paper")


def test_the_cli_reports_a_bad_edge_in_one_line_exit_2(tmp_path, capsys):
    from mmctl.cli import main
    f = tmp_path / "my.toml"
    f.write_text('extends = "paper"\n[graph]\nedges = [[1, 2], [3, 3]]\n', encoding="utf-8")
    assert main(["run", str(f), "--duration", "0.01", "--out", str(tmp_path / "o"),
                 "--quiet", "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"mmctl run: error: {f}: [graph] edges[2] = [3, 3]: a follower cannot "
                   f"receive from itself"]
    assert not (tmp_path / "o").exists()
