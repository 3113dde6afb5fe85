"""Regression contract (issues 9 and 18): while ``paper.toml`` is unchanged, the 350 s
paper run and the ``mmctl compare`` runs give the numbers recorded in
``tests/data/regression/metrics_baseline.json`` (produced by ``mmctl run`` /
``mmctl compare`` at commit 88279e9; two independent implementations of the loop,
generic and fused, agreed to 4e-14 then), by tolerance:

* a run that reached its end matches every recorded metric within 1e-9 relative;
* a run that stopped matches the stop reason (the quantity that went non-finite, or
  the domain left), the arm and the joint, and its stop time within 1 %. Its
  integrals are not compared: they are those of a diverging state (an earlier round
  moved a literal run's IAE from 1.28e223 to 1.27e212 by writing products instead of
  ``pow``), which no tolerance should hold against a run that stops where it did.

A run that reached its end then and stops now (or the reverse) fails.

The paper run's check is in tests/test_paper_targets.py (the same contract, on the one
full run that file's targets use); the compare runs' are here (``slow``)."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import pytest

from mmctl.analysis.metrics import compute_metrics
from mmctl.sim.engine import simulate
from mmctl.sim.scenario import load_scenario

BASELINE = json.loads((Path(__file__).parent / "data" / "regression" /
                       "metrics_baseline.json").read_text())
#: relative tolerance on every metric of a run that reached its end
RTOL = 1e-9
#: relative tolerance on the stop time of a run that stopped
STOP_RTOL = 0.01
#: bookkeeping fields that are not results of the simulation
SKIP = {"wall_time_s", "arm_specs", "scenario", "integrals_source", "source"}


def _leaves(x, path=""):
    if isinstance(x, dict):
        for k, v in x.items():
            if k not in SKIP:
                yield from _leaves(v, f"{path}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path, x


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def metric_differences(new: dict, old: dict, rtol: float = RTOL) -> list[str]:
    """Every recorded metric of ``old`` that ``new`` lacks or differs from by more than
    ``rtol`` relative (numbers; both non-finite alike is a match), or is not equal to
    (strings, booleans, None)."""
    new_leaves = dict(_leaves(json.loads(json.dumps(new))))
    bad = []
    for path, ov in _leaves(old):
        if path not in new_leaves:
            bad.append(f"{path}: disappeared (recorded {ov!r})")
            continue
        nv = new_leaves[path]
        if _is_number(ov) and _is_number(nv):
            ov, nv = float(ov), float(nv)
            if math.isnan(ov) or math.isnan(nv):
                ok = math.isnan(ov) and math.isnan(nv)
            else:
                ok = nv == ov or abs(nv - ov) <= rtol * abs(ov)
            if not ok:
                bad.append(f"{path}: {nv!r} != {ov!r}")
        elif nv != ov or isinstance(nv, bool) != isinstance(ov, bool):
            bad.append(f"{path}: {nv!r} != {ov!r}")
    return bad


#: the stop messages of mmctl.sim.stops: "t = T s: QTY went non-finite at arm A[, joint
#: J] (...)" and "t = T s: arm A, joint J: WHAT" (a domain left)
_NON_FINITE = re.compile(r"^t = (?P<t>[-+0-9.eE]+) s: (?P<qty>\w+) went non-finite at "
                         r"arm (?P<arm>-?\d+)(?:, joint (?P<joint>-?\d+))?")
_DOMAIN = re.compile(r"^t = (?P<t>[-+0-9.eE]+) s: arm (?P<arm>-?\d+), joint "
                     r"(?P<joint>-?\d+): (?P<what>.*)$", re.S)


def parse_stop(status: str) -> dict:
    """(reason, arm, joint, time) of a stop message; arm and joint 1-based."""
    m = _NON_FINITE.match(status)
    if m:
        j = m.group("joint")
        return {"reason": f"{m.group('qty')} went non-finite", "arm": int(m.group("arm")),
                "joint": None if j is None else int(j), "time": float(m.group("t"))}
    m = _DOMAIN.match(status)
    if m:
        what = re.split(r" at t =| \(|;|:", m.group("what"))[0].strip()   # no numbers
        return {"reason": what, "arm": int(m.group("arm")),
                "joint": int(m.group("joint")), "time": float(m.group("t"))}
    raise AssertionError(f"not a stop message of mmctl.sim.stops: {status!r}")


def stop_differences(res, recorded: dict) -> list[str]:
    """How the stop of ``res`` differs from the recorded stop (reason, arm, joint from
    the message; time within STOP_RTOL); also checks that the message agrees with the
    error's own fields."""
    old = parse_stop(recorded["status"])
    new = parse_stop(res.status)
    err = res.error
    bad = []
    assert err is not None, "a stopped run carries its SimulationError"
    # the message and the error's fields say the same (0-based fields)
    if err.arm is not None:
        assert new["arm"] == err.arm + 1, (res.status, err.arm)
    if err.joint is not None:
        assert new["joint"] == err.joint + 1, (res.status, err.joint)
    for k in ("reason", "arm", "joint"):
        if new[k] != old[k]:
            bad.append(f"stop {k}: {new[k]!r} != recorded {old[k]!r}")
    if not abs(new["time"] - old["time"]) <= STOP_RTOL * abs(old["time"]):
        bad.append(f"stop time: {new['time']!r} s != recorded {old['time']!r} s "
                   f"(beyond {STOP_RTOL:.0%})")
    return bad


def assert_matches_the_record(res, scen, recorded: dict) -> None:
    """The contract (module docstring) for one run against its recorded metrics."""
    if recorded["status"] == "ok":
        assert res.status == "ok", f"recorded run reached its end, this one: {res.status}"
        m = compute_metrics(res.traj, res.meta, Ta=scen.qppc.Ta, integrals=res.integrals)
        bad = metric_differences(m, recorded)
        assert not bad, f"{len(bad)} metric(s) changed:\n" + "\n".join(bad[:20])
    else:
        assert res.status != "ok", f"recorded run stopped ({recorded['status']}), this one " \
                                   f"reached its end"
        bad = stop_differences(res, recorded)
        assert not bad, "the stop changed:\n" + "\n".join(bad) + \
            f"\nnow:      {res.status}\nrecorded: {recorded['status']}"


# the 350 s paper run against BASELINE["paper"]: test_paper_targets.py, on the run its
# targets are checked on (test_paper_run_matches_the_recorded_metrics)


STRATEGY_OVERRIDES = {
    "agitsmc": {"surface": {"kind": "agitsmc"}, "learner": {"kind": "cnnodp"}},
    "case1": {"surface": {"kind": "case1"}, "learner": {"kind": "cnnodp"}},
    "case2": {"surface": {"kind": "case2"}, "learner": {"kind": "cnnodp"}},
    "case3": {"surface": {"kind": "case3"}, "learner": {"kind": "cnnodp"}},
    "actor_critic": {"surface": {"kind": "agitsmc"}, "learner": {"kind": "actor_critic"}},
}


def test_the_baseline_covers_every_compare_run_and_both_outcomes():
    keys = {"paper"} | {f"compare/{r}/{s}" for r in ("paper", "paper-literal")
                        for s in STRATEGY_OVERRIDES}
    assert set(BASELINE) == keys
    stopped = [k for k, v in BASELINE.items() if v["status"] != "ok"]
    assert stopped and len(stopped) < len(BASELINE)          # both branches are exercised
    for k in stopped:                                          # every recorded stop parses
        parse_stop(BASELINE[k]["status"])


# ---------------------------------------------------------------- the contract itself
class _Res:
    """A stand-in result for checking the contract's verdicts without a run."""

    def __init__(self, status, error=None, t_end=None):
        self.status, self.error = status, error
        self.meta = {"t_end": t_end}


def _err(arm, joint):
    from mmctl.errors import SimulationError
    return SimulationError("x", arm=arm, joint=joint)


def test_the_metric_contract_is_relative_and_complete():
    old = {"a": 1.0e212, "b": [2.0, -3.0], "c": "ok", "d": None, "e": 0.0, "f": True,
           "arm_specs": ["ignored"]}
    same = {"a": 1.0e212 * (1 + 5e-10), "b": [2.0, -3.0 * (1 - 5e-10)], "c": "ok",
            "d": None, "e": 0.0, "f": True}
    assert metric_differences(same, old) == []
    assert len(metric_differences({**same, "a": 1.0e212 * (1 + 2e-9)}, old)) == 1
    assert len(metric_differences({**same, "e": 1e-300}, old)) == 1    # relative: 0 is 0
    assert len(metric_differences({**same, "b": [2.0]}, old)) == 1      # one disappeared
    assert len(metric_differences({**same, "d": 0.0}, old)) == 1        # n/a is not 0
    assert len(metric_differences({**same, "f": 1}, old)) == 1          # a flag is not 1


def test_the_stop_contract_compares_reason_arm_joint_and_time():
    rec = {"status": "t = 15.3420 s: q went non-finite at arm 3, joint 1 (value nan); "
                     "the step before: max |E| = 9.241e+226 rad", "t_end": 15.34}
    assert parse_stop(rec["status"]) == {"reason": "q went non-finite", "arm": 3,
                                         "joint": 1, "time": 15.342}
    # the blown-up numbers after the stop do not matter; 1 % on the time does
    ok = _Res("t = 15.4000 s: q went non-finite at arm 3, joint 1 (value inf); the step "
              "before: max |E| = 1.27e+212 rad", _err(2, 0), 15.4)
    assert stop_differences(ok, rec) == []
    for status, arm, joint, t in (
            ("t = 15.9000 s: q went non-finite at arm 3, joint 1 (value nan)", 2, 0, 15.9),
            ("t = 15.3420 s: dq went non-finite at arm 3, joint 1 (value nan)", 2, 0, 15.34),
            ("t = 15.3420 s: q went non-finite at arm 4, joint 1 (value nan)", 3, 0, 15.34),
            ("t = 15.3420 s: q went non-finite at arm 3, joint 2 (value nan)", 2, 1, 15.34),
            ("t = 15.3420 s: arm 3, joint 1: the QPPC transform left its domain", 2, 0,
             15.34)):
        assert len(stop_differences(_Res(status, _err(arm, joint), t), rec)) >= 1, status
    dom = ("t = 0.5000 s: arm 2, joint 1: QPPC transform left its domain at t = 0.5 s (arm "
           "index 1, joint index 0, 0-based): E = 3.1, |arctan E| = 1.26 >= pi*beta/2 = 1.2")
    assert parse_stop(dom) == {"reason": "QPPC transform left its domain", "arm": 2,
                               "joint": 1, "time": 0.5}
    with pytest.raises(AssertionError, match="not a stop message"):
        parse_stop("ok")


@pytest.mark.slow
@pytest.mark.parametrize("reading", ["paper", "paper-literal"])
@pytest.mark.parametrize("strategy", sorted(STRATEGY_OVERRIDES))
def test_compare_runs_match_the_recorded_metrics(reading, strategy):
    scen = load_scenario(reading).with_overrides(STRATEGY_OVERRIDES[strategy])
    res = simulate(scen, progress=False)
    assert_matches_the_record(res, scen, BASELINE[f"compare/{reading}/{strategy}"])
