"""Issue 12: every bad input gets one clean line at load; a result folder marked
COMPLETE always holds exactly one run's files."""
from __future__ import annotations

import functools
import json
import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from mmctl import _io
from mmctl._checks import MAX_REPLAY, MAX_STEPS
from mmctl.cli import main
from mmctl.errors import ParameterError, ScenarioError
from mmctl.sim.progress import Progress
from mmctl.sim.scenario import (
    _deep_merge,
    builtin_path,
    load_scenario,
    scenario_from_dict,
)

#: internal names that must never reach a user
INTERNAL = re.compile(r"\b\w+Params\b|\w+Config\b|CommGraph|SinusoidLeader|make_basis|"
                      r"make_surface|Formation\.|FaultParams")

PAPER = load_scenario("paper").raw


def _load(override: dict):
    raw = _deep_merge(PAPER, override)
    return scenario_from_dict(raw, source="my.toml", name=raw.get("name", "paper"))


def _error(override: dict) -> str:
    with pytest.raises(ScenarioError) as ei:
        _load(override)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith("my.toml: "), msg
    assert not INTERNAL.search(msg), msg
    return msg


# ------------------------------------------------------------------ scenario values
# (override, text the message must hold): the T1-T5, S1-S3 and message cases
CASES = [
    ({"initial": {"q": [math.nan, 2.0]}}, "[initial] q[1] = nan: must be a finite number"),
    ({"initial": {"v": [0.0, -math.inf]}}, "[initial] v[2] = -inf"),
    ({"formation": {"base_poses": [[0, 0, 0, 0, 0, math.inf]] * 7}},
     "[formation] base_poses[1] = [0, 0, 0, 0, 0, inf]: entry 6: must be a finite number"),
    ({"formation": {"spacing": math.nan}}, "[formation] spacing = nan"),
    ({"feedforward": {"scale": math.inf}}, "[feedforward] scale = inf"),
    ({"leader": {"amplitude": "abc"}},
     '[leader] amplitude = "abc": must be a number or a list of numbers'),
    ({"disturbance": {"amplitude": ["x", 1.0]}}, '[disturbance] amplitude[1] = "x"'),
    ({"disturbance": {"omega": "3"}}, '[disturbance] omega = "3": must be a number'),
    ({"surface": {"kind": ["case1"]}}, '[surface] kind = ["case1"]: must be one of'),
    ({"surface": "x"}, 'surface = "x": must be a table'),
    ({"faults": "all"}, 'faults = "all"'),
    ({"faults": 1}, "faults = 1"),
    ({"graph": {"pinned": 1}}, "[graph] pinned = 1"),
    ({"learner": {"basis_options": 5}}, "[learner] basis_options = 5: must be a table"),
    ({"graph": {"edges": [[1, 2, 3]]}}, "[graph] edges[1] = [1, 2, 3]"),
    ({"graph": {"edges": [[1]]}}, "[graph] edges[1] = [1]"),
    ({"graph": {"edges": ["1->2"]}}, '[graph] edges[1] = "1->2"'),
    ({"formation": {"arms": 7}}, "[formation] arms = 7: must be a list"),
    ({"disturbance": {"arms": []}}, "[disturbance] arms = []: must not be empty"),
    ({"disturbance": {"omega": {"x": 1}}}, "[disturbance] omega = {x = 1}"),
    ({"feedforward": {"scale": "x"}}, '[feedforward] scale = "x"'),
    ({"formation": {"spacing": "abc"}}, '[formation] spacing = "abc"'),
    # sizes: the message gives the limit
    ({"simulation": {"dt": 1e-300}}, f"exceeds the limit of {MAX_STEPS:,}"),
    ({"learner": {"Tw": 1e300}}, "[learner] Tw = 1e+300: must be a number of magnitude"),
    ({"learner": {"Tw": 1e4}}, "[learner] Tw = 10000.0: the IRL window Tw / dt = 1e+07 exceeds "
                               "the limit of 1,000,000"),
    ({"simulation": {"log_dt": 1e300}}, "[simulation] log_dt = 1e+300: must be a number of"),
    ({"simulation": {"log_dt": 1000.0}}, "[simulation] log_dt = 1000.0: must be <= duration"),
    ({"simulation": {"duration": 1e300}}, "[simulation] duration = 1e+300"),
    ({"learner": {"L": 10**12}}, f"[learner] L = 1000000000000: must be an integer in "
                                 f"1..{MAX_REPLAY}"),
    # S1: bools and numeric strings are not numbers
    ({"initial": {"q": [True, False]}}, "[initial] q[1] = true: must be a number, not a boolean"),
    ({"leader": {"omega": "0.08"}}, '[leader] omega = "0.08"'),
    ({"leader": {"omega": True}}, "[leader] omega = true"),
    ({"graph": {"pinned": [True, 4]}}, "[graph] pinned[1] = true"),
    ({"graph": {"pinned": [1.0, 4.0]}}, "[graph] pinned[1] = 1.0"),
    ({"feedforward": {"scale": [1.0]}}, "[feedforward] scale = [1.0]"),
    ({"surface": {"case3": {"eps": 0}}}, "[surface.case3] eps = 0: must be a number > 0"),
    ({"name": 5}, "name = 5: must be a string"),
    # S2: non-finite values that used to pass the load
    ({"initial": {"h": [math.nan, 0.0]}}, "[initial] h[1] = nan"),
    ({"disturbance": {"amplitude": [math.inf, 0.0]}}, "[disturbance] amplitude[1] = inf"),
    ({"disturbance": {"omega": math.nan}}, "[disturbance] omega = nan"),
    ({"disturbance": {"bias": [0.0, math.nan]}}, "[disturbance] bias[2] = nan"),
    # S3: the name decides the result folder
    ({"name": "../x"}, 'name = "../x": must be a plain folder name'),
    ({"name": "/tmp/x"}, 'name = "/tmp/x": must be a plain folder name'),
    ({"name": ".."}, 'name = "..": must be a plain folder name'),
    ({"name": "."}, 'name = ".": must be a plain folder name'),
    ({"name": ""}, 'name = "": must be a plain folder name'),
    ({"name": "a\\b"}, "must be a plain folder name"),
    # 1-based indices, as written
    ({"faults": [{"arms": [8]}]}, "[[faults]] #1 arms[1] = 8: arm 8 outside 1..7"),
    ({"graph": {"edges": [[-1, 2]]}}, "[graph] edges[1] = [-1, 2]"),
    ({"graph": {"edges": [[1.5, 2]]}}, "[graph] edges[1] = [1.5, 2]"),
    ({"graph": {"edges": [[1, 2], [2, 3], [1, 9]]}},
     "[graph] edges[3] = [1, 9]: follower 9 outside 1..7"),
    ({"graph": {"edges": [[1, 2], [1, 2]]}}, "[graph] edges[2] = [1, 2]: the same edge as edges[1]"),
    ({"graph": {"edges": [[2, 2]]}}, "[graph] edges[1] = [2, 2]"),
    ({"disturbance": {"arms": [9]}}, "[disturbance] arms[1] = 9: arm 9 outside 1..7"),
    ({"graph": {"edges": [[1, 2]], "pinned": [1]}}, "[graph] edges, pinned: the leader does not reach "
                                                      "follower(s) 3, 4, 5, 6, 7"),
    # shapes
    ({"initial": {"q": [[2.0], [2.0]]}}, "[initial] q[1] = [2.0]: must be a number, not a list"),
    ({"initial": {"q": [2.0, 2.0, 2.0]}}, "[initial] q = [2.0, 2.0, 2.0]: has 3 entries, the "
                                          "arms (R-1"),
    ({"formation": {"paper_gravity": [9.8]}}, "[formation] paper_gravity = [9.8]: has 1 entries"),
    ({"faults": [{"joints": [3]}]}, "[[faults]] #1 joints[1] = 3: joint 3 outside 1..2"),
    ({"formation": {"arms": ["R-1", "R-9"] + ["R-1"] * 5}}, '[formation] arms[2] = "R-9"'),
    # component range checks, reworded with the TOML key
    ({"qppc": {"beta_inf": 20.0}}, "[qppc] beta_inf = 20.0: must be < beta0"),
    ({"surface": {"agitsmc": {"a1": -1.0}}}, "[surface.agitsmc] a1 = -1.0: must be a number > 0"),
    ({"surface": {"a2": 0}}, "[surface] a2 = 0"),
    ({"learner": {"Tw": 1e-5}}, "[learner] Tw = 1e-05: must be >= [simulation] dt"),
    ({"learner": {"basis": "sigma", "basis_options": {"K": 2, "powers": [2]}}},
     "[learner] basis_options = {K = 2, powers = [2]}: give K or powers, not both"),
    ({"learner": {"basis_options": {"x": 1}}}, "[learner] basis_options = {x = 1}: unknown key"),
    ({"compensation": {"enabled": 1}}, "[compensation] enabled = 1: must be true or false"),
    ({"faults": [{"Phi": 1.5}]}, "[[faults]] #1 Phi = 1.5: must be a number > 0 and <= 1"),
    ({"observer": {"g9": 1.0}}, "[observer]: unknown key 'g9'"),
    ({"description": 3}, "description = 3: must be a string"),
    ({"simulation": {"log_arms": [9]}}, "[simulation] log_arms[1] = 9: arm 9 outside 1..7"),
    ({"formation": {"arms": ["R-1"] * 2_000_000}},
     '[formation] arms = ["R-1", "R-1", "R-1", "R-1", "R-1", "R-1", ... (2000000 entries)]'),
    ({"name": "x" * 500}, 'name = "' + "x" * 60 + '..." (500 characters)'),
    ({"surface": {"agitsmc": {"a2": 1e300}}}, "[surface.agitsmc] a2 = 1e+300: must be a number "
                                              "of magnitude at most 1e+09"),
]


@pytest.mark.parametrize("override,expected", CASES, ids=[c[1][:40] for c in CASES])
def test_bad_value_gives_one_line_naming_file_key_value(override, expected):
    assert expected in _error(override)


def test_valid_edits_load():
    """Oracle: values inside the documented ranges are accepted as they are."""
    s = _load({"leader": {"amplitude": 0.4, "omega": 0.0}, "initial": {"q": [1, 2]},
               "graph": {"pinned": [1, 4, 7]}, "faults": [{"arms": [2, 3], "joints": [2]}],
               "learner": {"basis": "sigma", "basis_options": {"K": 3}, "L": MAX_REPLAY},
               "name": "my-run_2"})
    assert s.leader.amplitude == 0.4 and s.initial.q == (1.0, 2.0)
    assert s.faults[0].arms == (1, 2) and s.faults[0].joints == (1,)
    assert s.learner.params.L == MAX_REPLAY and s.name == "my-run_2"


def test_file_encodings(tmp_path):
    text = builtin_path("paper").read_text(encoding="utf-8")
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    assert load_scenario(bom).name == "paper"
    latin = tmp_path / "latin.toml"
    latin.write_bytes(text.encode("utf-8").replace(b'description = "', b'description = "\xe9'))
    with pytest.raises(ScenarioError, match=r"latin\.toml: not a UTF-8 text file \(byte 0xe9"):
        load_scenario(latin)
    with pytest.raises(ScenarioError, match="is a directory"):
        load_scenario(tmp_path)


def test_size_limits_for_duration_override():
    from mmctl.sim.scenario import horizon_steps
    s = load_scenario("paper")
    assert horizon_steps(s, 2.0) == 2000
    with pytest.raises(ScenarioError, match=f"exceeds the limit of {MAX_STEPS:,}"):
        horizon_steps(s, 1e12)
    with pytest.raises(ScenarioError, match="shorter than one step"):
        horizon_steps(s, 1e-4)
    with pytest.raises(ScenarioError, match="finite"):
        horizon_steps(s, math.inf)


# ------------------------------------------------------------------ CLI arguments
@pytest.mark.parametrize("argv,expected", [
    (["--bogus"], "unknown option '--bogus'"),
    ([], "give a COMMAND"),
    (["run", "--bogus"], "unknown option '--bogus'"),
    (["run", "--duration", "inf"], "expected a finite number"),
    (["run", "--duration", "nan"], "expected a finite number"),
    (["run", "--duration", "0.0001"], "shorter than one step ([simulation] dt = 0.001 s)"),
    (["run", "--duration", "1e12"], "exceeds the limit"),
    (["run", "--out", ""], "--out '': give a folder name"),
    (["compare", "--duration", "-1"], "must be a finite number > 0"),
    (["view", "/nonexistent/x"], "does not exist"),
    (["view", ".", "--out", ""], "--out '': give a file name"),
    (["compare", "--out", ""], "--out '': give a folder name"),
    (["urdf", "--out", ""], "--out '': give a folder name"),
    (["run", "--out", "a\x00b"], "contains a NUL character"),
])
def test_cli_bad_arguments_exit_2_with_one_line(argv, expected, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    try:
        rc = main(argv)
    except SystemExit as exc:       # argparse usage errors
        rc = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert expected in err[-1], err
    assert not (tmp_path / "results").exists()     # nothing was written


def test_cli_out_paths_checked_before_the_run(tmp_path, capsys, monkeypatch):
    import mmctl.analysis.pipeline as pipeline

    def no_run(*a, **k):
        raise AssertionError("simulate() was called before --out was checked")
    monkeypatch.setattr(pipeline, "simulate", no_run)
    afile = tmp_path / "afile"
    afile.write_text("x")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    for out, expected in ((afile, "exists and is not a folder"),
                          (afile / "sub", "is a file, not a folder"),
                          (tmp_path / ("x" * 250), "the name is too long"),
                          (tmp_path / "mine", "holds files mmctl did not write")):
        assert main(["run", "--out", str(out), "--quiet"]) == 2
        assert expected in capsys.readouterr().err
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"
    assert main(["run", str(tmp_path), "--quiet"]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_broken_pipe_exits_quietly():
    p = subprocess.Popen([sys.executable, "-m", "mmctl", "model", "R-1"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()                                   # the reader is gone at once
    rc = p.wait(timeout=120)
    err = p.stderr.read().decode()
    assert rc == 141 and err == "", err


# ------------------------------------------------------------------ result folders
def _write_run(folder: Path, run_id: str, n_files: int = 5) -> None:
    for k in range(n_files):
        _io.atomic_write_text(folder / f"fig{k:02d}_x.png", run_id)
    _io.atomic_write_json(folder / "meta.json", {"run": run_id})


def _run_ids(folder: Path) -> set[str]:
    ids = {json.loads((folder / "meta.json").read_text())["run"]}
    ids |= {p.read_text() for p in folder.glob("fig*.png")}
    return ids


def test_staged_dir_replaces_the_whole_folder(tmp_path):
    d = tmp_path / "D"
    with _io.staged_dir(d) as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".D.staging-")
        _write_run(tmp, "A", n_files=5)
    with _io.staged_dir(d) as tmp:
        _write_run(tmp, "B", n_files=2)            # fewer files than run A (R1)
    assert _run_ids(d) == {"B"} and len(list(d.glob("fig*"))) == 2
    assert (d / _io.MARKER).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]    # no leftovers
    with pytest.raises(RuntimeError):
        with _io.staged_dir(d) as tmp:
            _write_run(tmp, "C")
            raise RuntimeError("boom")
    assert _run_ids(d) == {"B"}                     # a failed write keeps the old run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]


def test_staged_dir_refuses_foreign_folders_unless_forced(tmp_path):
    d = tmp_path / "docs"
    d.mkdir()
    (d / "README.md").write_text("mine")
    with pytest.raises(ParameterError, match="holds files mmctl did not write"):
        with _io.staged_dir(d):
            pass
    assert (d / "README.md").read_text() == "mine"
    with _io.staged_dir(d, force=True) as tmp:
        _write_run(tmp, "A")
    assert not (d / "README.md").exists() and _run_ids(d) == {"A"}


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_staging_folders_of_dead_writers_are_removed(tmp_path):
    d = tmp_path / "D"
    dead = _dead_pid()
    stale = [tmp_path / f".D.staging-{dead}-abc", tmp_path / f".D.old-{dead}-xyz"]
    live = tmp_path / f".D.staging-{os.getpid()}-live"
    for p in (*stale, live):
        p.mkdir()
        (p / "big.npz").write_bytes(b"0" * 1000)
    with _io.staged_dir(d) as tmp:
        _write_run(tmp, "A")
    assert not any(p.exists() for p in stale)
    assert live.exists()                             # a live writer's folder is kept


_WRITER = textwrap.dedent("""
    import sys, numpy as np
    from mmctl import _io
    d, run_id, big = sys.argv[1], sys.argv[2], int(sys.argv[3])
    with _io.staged_dir(d) as tmp:
        for k in range(4):
            _io.atomic_write_text(tmp / f"fig{k:02d}_x.png", run_id)
        _io.atomic_write_json(tmp / "meta.json", {"run": run_id})
        print("writing", flush=True)
        if big:
            x = np.random.default_rng(0).standard_normal((3000, 3000))
            _io.atomic_save_npz(tmp / "trajectory.npz", {"x": x})
""")


def test_killed_save_leaves_the_old_run_and_no_stale_files(tmp_path):
    """SIGKILL during the save: the folder is still the old complete run; the next
    save removes the killed writer's staging folder and swaps in a whole new run."""
    d = tmp_path / "D"
    subprocess.run([sys.executable, "-c", _WRITER, str(d), "old", "0"], check=True,
                   stdout=subprocess.DEVNULL)
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(d), "killed", "1"],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    time.sleep(0.3)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert _run_ids(d) == {"old"} and (d / _io.MARKER).is_file()
    assert any(".staging-" in p.name for p in tmp_path.iterdir())    # what the kill left
    subprocess.run([sys.executable, "-c", _WRITER, str(d), "new", "0"], check=True,
                   stdout=subprocess.DEVNULL)
    assert _run_ids(d) == {"new"} and (d / _io.MARKER).is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]
    assert not any(p.name.startswith(".") for p in d.iterdir())


def _open_in(dir_fd: int, path: str, flags: int) -> int:
    return os.open(path, flags, dir_fd=dir_fd)


def test_two_writers_a_reader_never_sees_two_runs(tmp_path):
    """Two processes keep saving into the same folder; a reader holding the folder
    open (one inode) never sees COMPLETE beside files of two runs."""
    d = tmp_path / "D"
    loop = _WRITER.replace("with _io.staged_dir(d) as tmp:",
                           "for _ in range(25):\n  with _io.staged_dir(d) as tmp:")
    loop = loop.replace("\n        ", "\n          ").replace('print("writing", flush=True)',
                                                            "pass")
    writers = [subprocess.Popen([sys.executable, "-c", loop, str(d), rid, "0"])
               for rid in ("A", "B")]
    seen_complete = 0
    try:
        while any(w.poll() is None for w in writers):
            try:
                fd = os.open(d, os.O_RDONLY)
            except FileNotFoundError:
                continue
            try:
                names = os.listdir(fd)
                # a folder set aside never comes back: if D is still this inode, the
                # listing was of the live D (the set-aside one is emptied afterwards)
                if os.stat(d).st_ino != os.fstat(fd).st_ino:
                    continue
                if _io.MARKER in names:
                    ids = set()
                    for n in names:
                        if n.startswith("fig") or n == "meta.json":
                            with open(n, opener=functools.partial(_open_in, fd)) as fh:
                                text = fh.read()
                            ids.add(json.loads(text)["run"] if n == "meta.json" else text)
                    assert len(ids) == 1, (names, ids)
                    assert len([n for n in names if n.startswith("fig")]) == 4
                    seen_complete += 1
            except FileNotFoundError:
                pass
            finally:
                os.close(fd)
    finally:
        for w in writers:
            w.wait(timeout=120)
    assert all(w.returncode == 0 for w in writers)
    assert seen_complete > 0
    assert _run_ids(d) <= {"A", "B"} and len(_run_ids(d)) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]


def test_view_warns_without_complete(tmp_path, capsys):
    from mmctl.analysis.pipeline import run_and_save
    _, _, out = run_and_save(load_scenario("paper"), tmp_path / "r", duration=0.05,
                             progress=False, figures=False)
    (out / _io.MARKER).unlink()
    assert main(["view", str(out), "--snapshot", "0", "--quiet",
                 "--out", str(tmp_path / "v.html")]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "COMPLETE" in err and len(err.strip().splitlines()) == 1


def test_run_summary_lists_the_files(tmp_path, capsys):
    assert main(["run", "--duration", "0.05", "--no-figures", "--html",
                 "--out", str(tmp_path / "r")]) == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if "results:" in s)
    for f in ("formation.html", "meta.json", "metrics.json", "trajectory.npz"):
        assert f in line


# ------------------------------------------------------------------ progress
def test_progress_eta_from_the_rate_after_start():
    import io
    p = Progress(100, enabled=True, stream=io.StringIO())
    assert p.eta(0) is None and "ETA     --" in p.line(0)       # no rate yet: never nan
    p.start()                              # after a warm-up: the reference is now
    t0 = p._t0
    # oracle: 50 steps in 5 s = 10 steps/s, 50 steps left -> 5 s
    assert p.eta(50, now=t0 + 5.0) == pytest.approx(5.0)
    assert "5.0s elapsed" in p.line(50, now=t0 + 5.0)
    p.start(k=20)                          # restarted at step 20
    assert p.eta(60, now=p._t0 + 4.0) == pytest.approx(4.0)    # 40 left at 10/s
    assert "nan" not in p.line(100, now=p._t0)


def test_progress_without_start_does_not_count_the_warm_up():
    """A loop that draws after its first step (which compiled the JIT) gets an ETA
    from the rate after that step, without calling start()."""
    import io
    p = Progress(100, enabled=True, stream=io.StringIO())
    p._t_origin = p._t0 = p._t0 - 100.0            # 100 s of warm-up before the loop
    p.update(0)                                      # the first draw: the reference
    ref = p._t0
    assert ref > p._t_origin + 99.0
    assert p.eta(50, now=ref + 5.0) == pytest.approx(5.0)          # not 105 s of history
    assert "105.0s elapsed" in p.line(50, now=ref + 5.0)           # wall time since the start


def test_a_registered_key_checker_refines_the_check(monkeypatch):
    """The schema is data: one entry changes what a key accepts (the documented way to
    add or refine a key)."""
    from mmctl.sim import schema
    assert _load({"qppc": {"Ta": 200.0}}).qppc.Ta == 200.0
    monkeypatch.setitem(schema.SECTION_KEYS, "qppc", {"Ta": schema.Number(lo=0.0, hi=100.0)})
    assert "[qppc] Ta = 200.0: must be a number >= 0 and <= 100" in _error({"qppc": {"Ta": 200.0}})


def test_per_joint_vectors_checked_against_urdf_arms_before_the_run(tmp_path):
    """For arms whose joint count is known only from the model (UR5: 6), the check runs
    when the system is built, before any step, and names the file and key."""
    from mmctl.analysis.pipeline import run_and_save
    raw = _deep_merge(load_scenario("ur5-formation").raw, {"initial": {"q": [0.1, 0.2]}})
    # against the other per-joint vectors of the file: at load
    with pytest.raises(ScenarioError, match=r"^ur5\.toml: \[initial\] q = \[0\.1, 0\.2\]: has 2 "
                                            r"entries but \[leader\] amplitude has 6"):
        scenario_from_dict(raw, source="ur5.toml", name="ur5")
    # all consistent with each other but not with the UR5: when the system is built
    all2 = {k: [0.0, 0.0] for k in ("q", "dq", "qhat", "v", "h")}
    raw2 = _deep_merge(load_scenario("ur5-formation").raw,
                       {"initial": all2, "leader": {"amplitude": 0.3, "offset": 0.0},
                        "disturbance": {"amplitude": 0.1, "bias": 0.0}})
    s2 = scenario_from_dict(raw2, source="ur5.toml", name="ur5")
    with pytest.raises(ScenarioError, match=r"^ur5\.toml: \[initial\] q = \[0\.0, 0\.0\]: has 2 "
                                            r"entries, the arms have 6 joints$"):
        run_and_save(s2, tmp_path / "r", duration=0.01, progress=False, figures=False)
    assert not (tmp_path / "r").exists()


def test_arms_with_different_joint_counts_named_1_based(tmp_path):
    from mmctl.analysis.pipeline import build_system
    raw = _deep_merge(PAPER, {"formation": {"arms": ["R-1", "R-2", "R-3", "ur5", "R-5", "R-6",
                                                     "R-7"]}})
    s = scenario_from_dict(raw, source="mix.toml", name="mix")
    with pytest.raises(ScenarioError, match=r'^mix\.toml: \[formation\] arms\[4\] = "ur5" has 6 '
                                            r'joints, arms\[1\] = "R-1" has 2'):
        build_system(s)
