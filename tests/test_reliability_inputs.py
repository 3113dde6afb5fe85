"""Issue 22: campaigns, robustness, validate and result folders refuse bad input the way
scenario files do: one line naming the file, key or option and the value, exit 2,
before any work; and the property tests of tests/test_properties.py, extended to these
inputs (seeded and derandomised in the default profile, ``HYPOTHESIS_PROFILE=long``
for depth)."""
from __future__ import annotations

import contextlib
import io
import json
import math
import os
import shutil
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mmctl._checks import MAX_RUNS, folder_name_problem
from mmctl.campaign.spec import CampaignError, load_campaign, parse_campaign
from mmctl.cli import main
from mmctl.errors import MmctlError
from mmctl.sim.results import ResultFolderError, load_result

LONG = "x" * 300
BASE = {"scenario": "paper", "duration": 0.002}


def _cli(argv, cwd: Path) -> tuple[int, list[str]]:
    err = io.StringIO()
    here = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main(list(argv))
            except SystemExit as exc:
                rc = exc.code
    finally:
        os.chdir(here)
    return rc, [s for s in err.getvalue().strip().splitlines() if s.strip()]


class _NoWork(Exception):
    pass


def _no_work(*a, **k):
    raise _NoWork("work started before every input was checked")


@pytest.fixture
def no_work():
    """Any simulation or case run is a failure: the refusal must come first."""
    import mmctl.analysis.pipeline as pipeline
    import mmctl.campaign.runner as runner
    import mmctl.study.robustness as rb
    with mock.patch.object(rb, "run_cases", _no_work), \
            mock.patch.object(runner, "run_tasks", _no_work), \
            mock.patch.object(pipeline, "simulate", _no_work):
        yield


# ------------------------------------------------------------------ one folder-name rule
@pytest.mark.parametrize("name", ["../../escaped", "/tmp/abs", "", ".hidden", "a/b", 5, None,
                                  "a\\b", " x", "n" * 101, ".", "..", "~", ["x"]])
def test_one_folder_name_rule_for_scenarios_and_campaigns(name):
    from mmctl.sim.scenario import load_scenario, scenario_from_dict
    problem = folder_name_problem(name)
    assert problem and "must be" in problem
    raw = dict(load_scenario("paper").raw, name=name)
    with pytest.raises(MmctlError) as scen:
        scenario_from_dict(raw, source="s.toml", name=name)
    with pytest.raises(CampaignError) as camp:
        parse_campaign(dict(BASE, name=name), path="c.toml")
    for exc in (scen.value, camp.value):            # the same words, the file and the key
        assert problem in str(exc) and "name = " in str(exc) and "\n" not in str(exc)
    assert str(camp.value).startswith("c.toml: name = ")


def test_plain_names_pass_the_rule():
    for name in ("paper", "my-sweep_1", "R-1 x", "é"):
        assert folder_name_problem(name) is None
    assert parse_campaign(dict(BASE, name="my-sweep_1"), path="c.toml").name == "my-sweep_1"


# ------------------------------------------------------------------ campaigns
GRID = {"kind": "grid", "key": "learner.lam", "values": [5.0, 10.0]}
FAULTS = {"kind": "faults", "arms": [1], "joints": [1], "onsets": [1.0], "Phi": [0.5]}


@pytest.mark.parametrize("edit,expected", [
    ({"description": 5}, "description = 5: must be a string"),
    ({"axis": [dict(GRID, values=[5.0, 5.0])]}, "values[2] = 5.0 repeats values[1]"),
    ({"axis": [dict(GRID, values=[5, 5.0])]}, "values[2] = 5.0 repeats values[1]"),
    ({"axis": [GRID, dict(GRID, values=[1.0])]}, "[[axis]] #2 (key = 'learner.lam'): the same "
                                                 "key as [[axis]] #1"),
    ({"axis": [FAULTS, FAULTS]}, "[[axis]] #2 (key = 'faults'): the same key as [[axis]] #1"),
    ({"axis": [dict(FAULTS, arms=[1, 1])]}, "arms[2] = 1 repeats arms[1]"),
    ({"axis": [dict(FAULTS, onsets=[1.0, 1])]}, "onsets[2] = 1 repeats onsets[1]"),
    ({"axis": [{"kind": "random", "key": "learner.lam", "low": 1.0, "high": 2.0,
                "samples": 10**12}]}, f"exceeds the limit of {MAX_RUNS:,} runs per campaign"),
    ({"axis": [dict(GRID, key=k, values=[float(i) for i in range(1, 301)])
               for k in ("learner.lam", "qppc.beta0", "observer.g1")]},
     "300 x 300 x 300 = 27,000,000 runs exceeds the limit"),
    ({"axis": [dict(FAULTS, onsets=[1.0 + i for i in range(200)],
                    Phi=[0.01 * (i + 1) for i in range(99)], arms="all", joints="all")]},
     "arms x joints x onsets x Phi = 7 x 2 x 200 x 99 = 277,200 runs exceeds"),
    ({"axis": [dict(GRID, key="name", values=["ok", "../x"])]},
     "values[2] = '../x': name must be a plain folder name"),
    ({"duration": 1e9}, "duration = 1e+09 at dt = 0.001 s: steps (duration / dt) = 1e+12 exceeds"),
    ({"duration": 1e5}, "log samples (duration / log_dt) = 1e+07 exceeds the limit"),
    ({"axis": [dict(GRID, key="simulation.log_dt", values=[1e-9])]}, "log_dt"),
])
def test_bad_campaign_is_one_line_naming_file_axis_and_value(edit, expected):
    with pytest.raises(CampaignError) as ei:
        parse_campaign(dict(BASE, **edit), path="c.toml")
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith("c.toml: "), msg
    assert expected in msg, msg


def test_max_runs_raises_the_limit_on_purpose():
    raw = dict(BASE, axis=[dict(GRID, values=[1.0, 2.0, 3.0])])
    with pytest.raises(CampaignError, match="2 x 2 = 4 runs exceeds the limit of 2 runs"):
        parse_campaign(dict(raw, axis=[GRID, dict(GRID, key="qppc.beta0", values=[9.0, 10.0])]),
                       path="c.toml", max_runs=2)
    assert len(parse_campaign(raw, path="c.toml", max_runs=3).runs) == 3


def test_campaign_file_with_bom_and_duplicate_keys(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + b'scenario = "paper"\nduration = 0.002\n')
    assert len(load_campaign(p).runs) == 1
    p.write_text('duration = 1\nduration = 2\n')
    with pytest.raises(CampaignError, match=r"line 2.*'duration = 2' \(a key or table given "
                                            r"twice\)"):
        load_campaign(p)
    p.write_text("a = " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(CampaignError, match="nested too deeply"):
        load_campaign(p)
    with pytest.raises(CampaignError, match="component of the path is too long"):
        load_campaign(tmp_path / LONG)


@pytest.mark.parametrize("argv,expected", [
    (["--duration", "1e9"], "steps (duration / dt) = 1e+12 exceeds"),
    (["--duration", "-1e-9"], "--duration must be a finite number > 0, got -1e-09"),
    (["--max-runs", "0"], "--max-runs must be an integer >= 1"),
    (["--out", "afile"], "--out afile: exists and is not a folder"),
    (["--out", "afile/x"], "afile is a file, not a folder"),
    (["--out", LONG], "the path is too long" if len(LONG) > 4095 else "too long"),
    (["--out", ""], "--out '': give a folder name"),
])
def test_sweep_options_checked_before_any_run(argv, expected, tmp_path, no_work):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "c.toml").write_text('scenario = "paper"\nduration = 0.002\n')
    rc, err = _cli(["sweep", "c.toml", "--workers", "0", "--quiet", *argv], tmp_path)
    assert rc == 2 and len(err) == 1 and expected in err[0], err


# ------------------------------------------------------------------ robustness
@pytest.mark.parametrize("argv,expected", [
    (["--arms", ""], "--arms '': give comma-separated arm names"),
    (["--arms", "R-1,R-1"], "--arms 'R-1,R-1': arm 2 ('R-1') repeats arm 1"),
    (["--arms", ",".join(["R-1"] * 1000)], "arm 2 ('R-1') repeats arm 1"),
    (["--arms", "empty.urdf"], "--arms: arm 1 ('empty.urdf'): empty.urdf: malformed XML"),
    (["--arms", "R-1,garbage.urdf"], "--arms: arm 2 ('garbage.urdf'): garbage.urdf: malformed"),
    (["--arms", LONG], "component of the path is too long"),
    (["--arms", "R-1", "--out", "afile"], "--out afile: exists and is not a folder"),
    (["--arms", "R-1", "--out", "afile/sub"], "afile is a file, not a folder"),
    (["--arms", "R-1", "--out", "/proc/x/y"], "--out /proc/x/y: cannot create it"),
    (["--arms", "R-1", "--out", LONG], "component of the path is too long"),
    (["--arms", "R-1", "--out", ""], "--out '': give a folder name"),
    (["--arms", "R-1", "--duration", "1e6"], "--duration = 1e+06 at dt = 0.0005 s: steps"),
    (["--arms", "R-1", "--duration", "-inf"], "expected a finite number, got '-inf'"),
    (["--arms", "R-1", "--model-error", "-1e-9"], "--model-error -1e-09: must be >= 0 and < 1"),
    (["--arms", "R-1", "--scenario", "paper"], "--scenario paper: robustness swaps in a 4-arm "
                                                "formation of each arm"),
    (["--arms", "R-1", "--max-runs", "5"], "1 arms x 3 faults x 4 levels = 12 cases exceeds "
                                            "the limit of 5"),
    (["--arms", "R-1", "--workers", "0"], "--workers 0: must be in 1..256"),
])
def test_robustness_checks_every_input_before_any_case(argv, expected, tmp_path, no_work):
    (tmp_path / "empty.urdf").write_text("")
    (tmp_path / "garbage.urdf").write_bytes(b"\x00\x01garbage")
    (tmp_path / "afile").write_text("x")
    rc, err = _cli(["robustness", *argv], tmp_path)
    assert rc == 2 and len(err) == 1 and expected in err[0], err
    assert not (tmp_path / "results").exists()


def test_robustness_valid_input_reaches_the_cases(tmp_path):
    seen = {}

    def fake(tasks, workers=1, progress=None):
        seen["tasks"] = tasks
        raise _NoWork
    import mmctl.study.robustness as rb
    with mock.patch.object(rb, "run_cases", fake), pytest.raises(_NoWork):
        _cli(["robustness", "--arms", "R-1,R-2", "--out", "o", "--"], tmp_path)
    assert [t["arm"] for t in seen["tasks"]].count("R-2") == 12 and len(seen["tasks"]) == 24


# ------------------------------------------------------------------ validate and paths
@pytest.mark.parametrize("argv,expected", [
    (["validate", "arm.urdf/"], "ends with '/' but arm.urdf is a file"),
    (["validate", LONG + ".urdf"], "component of the path is too long"),
    (["validate", "/".join([LONG] * 20)], "the path is too long"),
    (["validate", "arm.urdf", "--params", "dup.toml"], "dup.toml: invalid TOML: Cannot overwrite "
                                                       "a value (at line 2, column 7): 'J1 = 2'"),
    (["validate", "arm.urdf", "--params", "deep.toml"], "deep.toml: invalid TOML: nested too "
                                                        "deeply"),
    (["validate", "R-1", "--tolerance", "-1e-9"], "--tolerance must be a finite number > 0"),
    (["view", "r", "--out", LONG + ".html"], "component of the path is too long"),
    (["run", "--duration", "-inf"], "expected a finite number, got '-inf'"),
])
def test_paths_and_values_refused_in_one_line(argv, expected, tmp_path, no_work):
    shutil.copy(Path(__file__).parents[1] / "urdf" / "R-1.urdf", tmp_path / "arm.urdf")
    (tmp_path / "dup.toml").write_text("J1 = 1\nJ1 = 2\n")
    (tmp_path / "deep.toml").write_text("J1 = " + "[" * 3000 + "]" * 3000 + "\n")
    (tmp_path / "r").mkdir()
    rc, err = _cli(argv, tmp_path)
    assert rc == 2 and len(err) == 1 and expected in err[0], err


def test_a_trailing_double_dash_is_accepted(tmp_path):
    rc, err = _cli(["validate", "R-1", "--states", "2", "--"], tmp_path)
    assert rc == 0, err


# ------------------------------------------------------------------ result folders
@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    from mmctl.analysis.pipeline import run_and_save
    from mmctl.sim.scenario import load_scenario
    _, _, out = run_and_save(load_scenario("paper"), tmp_path_factory.mktemp("r") / "run",
                             duration=0.05, progress=False, figures=False)
    return out


def _corrupt(src: Path, dst: Path, meta=None, arrays=None, meta_text=None, metrics_text=None):
    shutil.copytree(src, dst)
    if meta is not None or meta_text is not None:
        m = json.loads((dst / "meta.json").read_text())
        if meta:
            m.update(meta)
        (dst / "meta.json").write_text(meta_text if meta_text is not None else json.dumps(m))
    if metrics_text is not None:
        (dst / "metrics.json").write_text(metrics_text)
    if arrays:
        with np.load(dst / "trajectory.npz") as z:
            tr = {k: z[k] for k in z.files}
        for k, fn in arrays.items():
            tr[k] = fn(tr[k])
        np.savez_compressed(dst / "trajectory.npz", **tr)
    return dst


@pytest.mark.parametrize("kw,file,expected", [
    (dict(meta={"arms": 5}), "meta.json", "arms = 5: must be a non-empty list of arm names"),
    (dict(meta={"base_poses": None}), "meta.json", "base_poses = null: must be a list of base"),
    (dict(meta={"base_poses": 7}), "meta.json", "base_poses = 7"),
    (dict(meta={"locked_joints": 3}), "meta.json", "locked_joints = 3: must be a list of joint"),
    (dict(meta={"arms": ["R-1"] * 3}), "meta.json", "arms lists 3 arms but base_poses 7 poses"),
    (dict(meta={"dof": "2"}), "meta.json", 'dof = "2": must be an integer'),
    (dict(meta_text="[" * 100000 + "]" * 100000), "meta.json", "nested too deeply"),
    (dict(metrics_text='{"a": ' + "[" * 100 + "]" * 100 + "}"), "metrics.json",
     "nested 101 levels deep, at most 64"),
    (dict(meta_text='{"arms": NaN}'), "meta.json", "arms = NaN: must be a non-empty list of arm names"),
    (dict(arrays={"q": lambda a: a.astype(complex)}), "trajectory.npz",
     "q must hold real numbers (floats), got dtype complex128"),
    (dict(arrays={"q": lambda a: a > 0}), "trajectory.npz", "q must hold real numbers"),
    (dict(arrays={"t": lambda a: np.full_like(a, np.nan)}), "trajectory.npz",
     "t has no finite value (all 6 samples"),
    (dict(arrays={"t": lambda a: a[::-1].copy()}), "trajectory.npz",
     "t must be strictly increasing, but t[2] = 0.04 s follows t[1] = 0.05 s"),
    (dict(arrays={"t": lambda a: np.r_[a[:1], np.nan, a[2:]]}), "trajectory.npz",
     "t[2] = nan: non-finite before the last finite sample"),
])
def test_corrupted_result_folder_is_one_line_naming_file_and_key(kw, file, expected, tmp_path,
                                                                  run_folder):
    d = _corrupt(run_folder, tmp_path / "bad", **kw)
    with pytest.raises(ResultFolderError) as ei:
        load_result(d)
    msg = str(ei.value)
    assert "\n" not in msg and str(d / file) in msg and expected in msg, msg
    rc, err = _cli(["view", str(d), "--out", str(tmp_path / "v.html"), "--quiet"], tmp_path)
    assert rc == 2 and len(err) == 1 and expected in err[0], err


def test_view_bounds_frames_and_names_meta_for_a_bad_arm(tmp_path, run_folder):
    d = _corrupt(run_folder, tmp_path / "long", arrays={"t": lambda a: a * 1e9})
    rc, err = _cli(["view", str(d), "--out", str(tmp_path / "v.html"), "--quiet"], tmp_path)
    assert rc == 2 and len(err) == 1 and "frames, more than the limit of 100,000" in err[0], err
    d = _corrupt(run_folder, tmp_path / "arm", meta={"arms": ["nope"] * 7})
    rc, err = _cli(["view", str(d), "--out", str(tmp_path / "v.html"), "--quiet"], tmp_path)
    assert rc == 2 and len(err) == 1 and f"{d / 'meta.json'}: arms" in err[0] \
        and "nope" in err[0], err


# ------------------------------------------------------------------ property tests
_weird = st.one_of(
    st.text(max_size=4), st.booleans(), st.none(), st.just(math.nan), st.just(-math.inf),
    st.integers(-3, 10**13), st.floats(-1e12, 1e12, allow_nan=False),
    st.lists(st.one_of(st.integers(-2, 9), st.floats(-10, 10), st.text(max_size=2)), max_size=5),
    st.sampled_from(["all", "../x", "", ".h", "learner.lam", "faults", "name"]),
    st.dictionaries(st.sampled_from(["kind", "key", "values"]), st.integers(0, 2), max_size=2))
_AXES = [dict(GRID), dict(FAULTS),
         {"kind": "random", "key": "qppc.beta0", "distribution": "uniform", "low": 9.0,
          "high": 11.0, "samples": 3},
         {"kind": "random", "key": "surface.kind", "distribution": "choice",
          "values": ["agitsmc", "case1"], "samples": 2}]
_AXIS_FIELDS = ["kind", "key", "values", "samples", "low", "high", "distribution", "arms",
                "joints", "onsets", "Phi"]


@st.composite
def campaign_dicts(draw):
    raw = dict(BASE)
    raw["axis"] = [dict(a) for a in draw(st.lists(st.sampled_from(_AXES), max_size=3))]
    for _ in range(draw(st.integers(1, 3))):
        where = draw(st.sampled_from(["top", "axis"]))
        if where == "top" or not raw["axis"]:
            raw[draw(st.sampled_from(["name", "description", "duration", "seed",
                                      "scenario"]))] = draw(_weird)
        else:
            ax = draw(st.sampled_from(raw["axis"]))
            ax[draw(st.sampled_from(_AXIS_FIELDS))] = draw(_weird)
    return raw


@settings(max_examples=max(10, settings.default.max_examples // 3), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(campaign_dicts())
def test_campaign_spec_is_a_clean_error_or_a_sound_campaign(raw):
    try:
        spec = parse_campaign(raw, path="c.toml", max_runs=50)
    except CampaignError as exc:
        msg = str(exc)
        assert "\n" not in msg and msg.startswith("c.toml: ") and "Traceback" not in msg, msg
        return
    assert folder_name_problem(spec.name) is None
    assert isinstance(spec.description, str) and 0 < len(spec.runs) <= 50
    keys = [a.key or a.kind for a in spec.axes]
    assert len(keys) == len(set(keys))                       # no two axes on one key
    for a in spec.axes:
        if a.kind != "random":                               # grid / faults: each point once
            assert len({json.dumps(p.settings, sort_keys=True) for p in a.points}) == len(a.points)


_arm_token = st.sampled_from(["R-1", "R-2", "", " ", "nope", "R-1", "empty.urdf", LONG, "a,b"])


@settings(max_examples=max(10, settings.default.max_examples // 5), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(arms=st.lists(_arm_token, max_size=4),
       extra=st.lists(st.sampled_from([["--duration", "1e6"], ["--duration", "-1e-9"],
                                       ["--model-error", "-1e-9"], ["--out", ""],
                                       ["--out", "afile"], ["--workers", "0"],
                                       ["--max-runs", "13"], ["--json"], ["--"]]), max_size=2))
def test_robustness_arguments_are_refused_or_reach_the_cases(arms, extra, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rb")
    (tmp / "empty.urdf").write_text("")
    (tmp / "afile").write_text("x")
    argv = ["robustness", "--arms", ",".join(arms), "--out", "o"] + [a for e in extra for a in e]
    import mmctl.study.robustness as rb
    with mock.patch.object(rb, "run_cases", _no_work):
        try:
            rc, err = _cli(argv, tmp)
        except _NoWork:                              # every check passed: a sound matrix
            names = [a.strip() for a in ",".join(arms).split(",")]
            assert len(names) == len(set(names)) and all(a in ("R-1", "R-2") for a in names)
            return
    assert rc == 2 and len(err) == 1 and err[0].startswith("mmctl robustness"), (argv, err)


@settings(max_examples=max(10, settings.default.max_examples // 5), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(arm=st.sampled_from(["R-1", "arm.urdf/", LONG, "empty.urdf", "nope", "", "dir"]),
       opts=st.lists(st.sampled_from([["--states", "-1"], ["--states", "1e400"],
                                      ["--seed", "-1"], ["--tolerance", "-1e-9"],
                                      ["--tolerance", "nan"], ["--params", "dup.toml"],
                                      ["--params", LONG], ["--"]]), min_size=1, max_size=3))
def test_validate_arguments_give_one_line(arm, opts, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("va")
    shutil.copy(Path(__file__).parents[1] / "urdf" / "R-1.urdf", tmp / "arm.urdf")
    (tmp / "empty.urdf").write_text("")
    (tmp / "dup.toml").write_text("J1 = 1\nJ1 = 2\n")
    (tmp / "dir").mkdir()
    argv = ["validate", arm, "--states", "-1"] + [a for o in opts for a in o]
    rc, err = _cli(argv, tmp)
    assert rc == 2 and len(err) == 1 and err[0].startswith("mmctl validate"), (argv, err)


_meta_keys = ["arms", "base_poses", "locked_joints", "dof", "n", "log_arms", "status", "t_end",
              "partial", "scenario"]
_array_edits = {"complex": lambda a: a.astype(complex), "bool": lambda a: a != 0,
                "reverse": lambda a: a[::-1].copy(), "flat": lambda a: a.reshape(-1),
                "nan": lambda a: np.full_like(a, np.nan), "short": lambda a: a[:2]}


@settings(max_examples=max(10, settings.default.max_examples // 5), deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(edit=st.one_of(st.tuples(st.just("meta"), st.sampled_from(_meta_keys), _weird),
                      st.tuples(st.just("array"), st.sampled_from(["t", "q", "q_L"]),
                                st.sampled_from(sorted(_array_edits)))))
def test_result_folder_is_a_clean_error_or_a_sound_result(edit, run_folder, tmp_path_factory):
    d = tmp_path_factory.mktemp("res") / "r"
    kind, key, what = edit
    if kind == "meta":
        _corrupt(run_folder, d, meta={key: what})
    else:
        _corrupt(run_folder, d, arrays={key: _array_edits[what]})
    try:
        res = load_result(d)
    except ResultFolderError as exc:
        msg = str(exc)
        assert "\n" not in msg and str(d) in msg and key in msg, msg
        return
    t = res.traj["t"]
    assert t.dtype.kind == "f" and np.all(np.diff(t[np.isfinite(t)]) > 0)
    for a in res.traj.values():
        assert a.dtype.kind in "fiu"
    arms = res.meta.get("arms")
    assert arms is None or (isinstance(arms, list) and all(isinstance(x, str) for x in arms))
