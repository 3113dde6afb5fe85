"""Property tests (Hypothesis): mutate every key of the shipped scenarios, and throw
argument lists at the CLI. The property: a clean error (an MmctlError, one line,
naming the file and the key) or a valid load -- never another exception, never an
accepted non-finite or wrong-type value. A few valid edits also run for 20 ms.

Profiles (tests/conftest.py): the default keeps this file well under a minute;
``HYPOTHESIS_PROFILE=long`` runs many more examples.
"""
from __future__ import annotations

import contextlib
import copy
import dataclasses
import io
import math
import os
import re
import tempfile

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mmctl.cli import main
from mmctl.errors import MmctlError
from mmctl.sim.scenario import BUILTIN, load_scenario, scenario_from_dict

INTERNAL = re.compile(r"\b\w+Params\b|\w+Config\b|CommGraph|SinusoidLeader|make_basis|"
                      r"make_surface|Formation\.|FaultParams|Traceback")

RAW = {name: load_scenario(name).raw for name in BUILTIN}


def _leaves(tree, path=()):
    """(path, value) of every key of a parsed TOML file; a list of tables (faults)
    contributes its entries' keys, a list of values is one leaf."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(tree, list) and tree and all(isinstance(x, dict) for x in tree):
        for i, x in enumerate(tree):
            yield from _leaves(x, path + (i,))
    else:
        yield path, tree


LEAVES = [(name, path, value) for name, raw in RAW.items() for path, value in _leaves(raw)]
#: keys that take a number or a list of numbers (one per joint)
SCALAR_OR_LIST = {"amplitude", "offset", "q", "dq", "qhat", "v", "h", "bias", "q_error"}
#: keys that take "all" or a list of indices
SELECTIONS = {"arms", "joints"}
#: per-joint vectors that also take a word derived from the arm (R-6..R-10: "neutral",
#: "mid_limits", "leader"): a string, a number or a list are all of their kinds
VECTOR_OR_WORD = {"offset", "q", "qhat"}

_weird = st.one_of(
    st.text(max_size=6), st.booleans(), st.just(math.nan), st.just(math.inf),
    st.just(-math.inf), st.integers(-10**20, 10**20),
    st.floats(allow_nan=False, allow_infinity=False, width=64),
    st.dictionaries(st.sampled_from(["x", "kind", "a1"]), st.integers(0, 3), max_size=2),
    st.lists(st.one_of(st.integers(-3, 12), st.floats(-1e3, 1e3), st.booleans(),
                       st.text(max_size=3), st.just(math.nan)), max_size=8),
    st.lists(st.lists(st.integers(-2, 9), max_size=3), max_size=4),
)


@st.composite
def mutations(draw):
    name, path, value = draw(st.sampled_from(LEAVES))
    how = draw(st.sampled_from(["weird", "scale", "nonfinite_entry", "resize", "negate",
                                "delete", "section"]))
    if how == "delete":
        return name, path, value, _DELETE
    if how == "section" and len(path) > 1:          # the whole table (or [[faults]] list)
        top = path[:1]
        return name, top, RAW[name][top[0]], draw(_weird)
    if how == "weird" or not isinstance(value, (int, float, list)) or isinstance(value, bool):
        new = draw(_weird)
    elif how == "scale" and isinstance(value, (int, float)):
        new = type(value)(value * draw(st.sampled_from([0, 0.5, 2, 1e6, 1e300, -1])))
    elif how == "nonfinite_entry" and isinstance(value, list) and value:
        new = copy.deepcopy(value)
        new[draw(st.integers(0, len(new) - 1))] = draw(st.sampled_from([math.nan, math.inf]))
    elif how == "resize" and isinstance(value, list):
        new = value[:-1] if draw(st.booleans()) else value + value[-1:]
    elif how == "negate" and isinstance(value, (int, float)):
        new = -value
    else:
        new = draw(_weird)
    return name, path, value, new


_DELETE = object()      # the mutation "remove this key" (its default applies)


def _set(raw, path, value):
    raw = copy.deepcopy(raw)
    node = raw
    for k in path[:-1]:
        node = node[k]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return raw


def _category(v):
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, (int, float)):
        return "number"
    return type(v).__name__


def _has_nonfinite(v) -> bool:
    if isinstance(v, float):
        return not math.isfinite(v)
    if isinstance(v, (list, tuple)):
        return any(_has_nonfinite(x) for x in v)
    if isinstance(v, dict):
        return any(_has_nonfinite(x) for x in v.values())
    return False


#: keys whose documented value may be +inf ("unbounded": the paper's law, R-13)
INF_OK = {"rate_bound"}


def _must_fail(key, old, new) -> bool:
    """The edit that no valid scenario can hold: a non-finite number (but +inf where
    documented), or a change of kind (bool / number / string / list / table) other
    than the documented ones."""
    if key in INF_OK and isinstance(new, float) and new == math.inf:
        return False
    if _has_nonfinite(new):
        return True
    a, b = _category(old), _category(new)
    if a == b:
        return False
    allowed = set()
    if key in SCALAR_OR_LIST:
        allowed |= {("list", "number"), ("number", "list")}
    if key in SELECTIONS:
        allowed |= {("list", "str"), ("str", "list")}
    if key in VECTOR_OR_WORD:
        allowed |= {("str", "number"), ("str", "list"), ("number", "str"), ("list", "str")}
    return (a, b) not in allowed


def _all_values_finite_and_typed(obj, where="scenario"):
    """Walk the loaded scenario: every number finite, no bool where a number is."""
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            if f.name == "raw":
                continue
            v = getattr(obj, f.name)
            ann = str(f.type)
            if ann in ("float", "int") and (isinstance(v, bool) or isinstance(v, str)):
                raise AssertionError(f"{where}.{f.name} = {v!r} accepted as a number")
            if f.name in INF_OK and v == math.inf:
                continue
            _all_values_finite_and_typed(v, f"{where}.{f.name}")
    elif isinstance(obj, float):
        assert math.isfinite(obj), where
    elif isinstance(obj, (list, tuple)):
        for x in obj:
            _all_values_finite_and_typed(x, where)
    elif isinstance(obj, dict):
        for k, x in obj.items():
            if k != "alternatives":
                _all_values_finite_and_typed(x, f"{where}.{k}")


@settings(suppress_health_check=[HealthCheck.too_slow])
@given(mutations())
def test_mutated_scenario_is_a_clean_error_or_a_valid_load(m):
    name, path, old, new = m
    raw = _set(RAW[name], path, new)
    key = next(k for k in reversed(path) if isinstance(k, str))
    try:
        scen = scenario_from_dict(raw, source=f"{name}.toml", name=raw.get("name", name))
    except MmctlError as exc:
        msg = str(exc)
        assert "\n" not in msg, msg
        assert msg.startswith(f"{name}.toml: "), msg
        if new is _DELETE:      # a default fills in: the message names what it clashes with
            assert re.search(r"\[[\w.]+\]|name =", msg), (path, msg)
        else:
            assert key in msg, (path, new, msg)
        assert not INTERNAL.search(msg), msg
        return
    if new is not _DELETE:
        assert not _must_fail(key, old, new), f"accepted {path} = {new!r}"
    _all_values_finite_and_typed(scen)


#: gains whose small changes keep a valid, well-posed paper scenario
GAINS = [p for n, p, v in LEAVES if n == "paper" and p[0] in ("observer", "qppc", "surface",
                                                              "compensation", "learner")
         and isinstance(v, float) and v > 0]


@settings(max_examples=max(3, settings.default.max_examples // 40), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(GAINS), st.floats(0.8, 1.25))
def test_valid_edit_loads_and_a_short_run_is_ok(path, factor):
    from mmctl.sim.engine import simulate
    raw = RAW["paper"]
    node = raw
    for k in path:
        node = node[k]
    edited = _set(raw, path, node * factor)
    try:
        scen = scenario_from_dict(edited, source="paper.toml", name="paper")
    except MmctlError as exc:           # only a cross-key rule may refuse (e.g. beta_inf < beta0)
        assert path[-1] in str(exc) or "beta" in str(exc), str(exc)
        return
    res = simulate(scen, duration=0.02, progress=False)
    assert res.status == "ok", res.status
    assert len(res.traj["t"]) == 3              # 0, 10, 20 ms at log_dt = 10 ms


# ------------------------------------------------------------------ CLI argument lists
_value = st.one_of(st.sampled_from(["", "nan", "inf", "-1", "0", "1e12", "abc", "-", "--",
                                    "0.0001", "/proc/x", "\x00", "é"]),
                   st.text(max_size=5))
_cheap_bad = {   # per command: options whose bad values make it stop before real work
    "run": ["--duration", "--out"], "compare": ["--duration", "--workers", "--strategies"],
    "bench": ["--duration", "--path"], "view": ["--fps", "--snapshot", "--out"],
    "validate": ["--states", "--seed", "--tolerance"], "model": ["--lock"],
    "urdf": ["--out"],
    # no campaign file exists in the temporary folder: a sweep never starts a run
    "sweep": ["--duration", "--out", "--max-runs", "--workers"],
}


@st.composite
def argv_lists(draw):
    cmd = draw(st.sampled_from(list(_cheap_bad) + ["--bogus", ""]))
    argv = [cmd] if cmd else []
    opts = _cheap_bad.get(cmd, [])
    for _ in range(draw(st.integers(0, 3))):
        if opts and draw(st.booleans()):
            argv += [draw(st.sampled_from(opts)), draw(_value)]
        else:
            argv.append(draw(st.sampled_from(["--bogus", "-x", "paper", "R-1", "nope.toml",
                                              "--quiet", "--json"])))
    return argv


def _is_cheap(argv) -> bool:
    """Skip argument lists that could start real work (a full run, a study)."""
    cmd = argv[0] if argv else ""
    if cmd in ("run", "compare", "bench"):
        return "--duration" in argv and argv[argv.index("--duration") + 1:][:1] != [] and \
            argv[argv.index("--duration") + 1] in ("", "nan", "inf", "-1", "0", "1e12", "abc",
                                                   "-", "--", "\x00", "é", "0.0001")
    if cmd == "validate":
        return "--states" in argv or "--bogus" in argv or "-x" in argv
    if cmd == "urdf":
        return "--bogus" in argv or "-x" in argv or "--out" in argv
    return True


@settings(deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                HealthCheck.filter_too_much])
@given(argv=argv_lists())
def test_cli_argument_lists_give_a_clean_exit(argv):
    assume(_is_cheap(argv))
    err = io.StringIO()
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    rc = main(argv)
                except SystemExit as exc:           # argparse usage errors and --help
                    rc = exc.code
        finally:
            os.chdir(here)
    text = err.getvalue()
    assert rc in (0, 1, 2), (argv, rc, text)
    assert "Traceback" not in text, (argv, text)
    if rc == 2:
        last = text.strip().splitlines()[-1]
        assert last.startswith("mmctl"), (argv, text)
