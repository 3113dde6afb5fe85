"""``mmctl margins`` (issue 20): the bisection against synthetic monotone responses with
known thresholds (the oracle: the threshold itself), the bracket rules, the result's
JSON round trip and its checks, the one-line refusals, and one short real run whose
every margin is checked against the runs it reports (the margin's run meets the target,
the next level the search ran does not)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mmctl.campaign import margins as mg
from mmctl.campaign.margins_result import AxisMargin, MarginsResult, Point
from mmctl.cli import main
from mmctl.errors import ParameterError
from mmctl.sim.scenario import load_scenario


# --------------------------------------------------------------------------- bisection
@pytest.mark.parametrize("theta", [0.0137, 0.05, 0.0999, 0.1731, 0.19999])
@pytest.mark.parametrize("steps", [1, 4, 6, 9])
def test_bisection_brackets_a_known_threshold(theta, steps):
    seen = []

    def meets(x):                       # monotone: meets below the threshold
        seen.append(x)
        return x < theta
    s = mg.bisect(meets, 0.0, 0.2, steps=steps)
    assert s.status == "ok"
    assert s.margin < theta <= s.next                      # the threshold is bracketed
    assert s.next - s.margin == pytest.approx(0.2 / 2 ** steps, rel=1e-12)
    assert len(seen) == 2 + steps and len(set(seen)) == len(seen)    # no level twice


@pytest.mark.parametrize("theta", [5, 9, 13, 17, 24])
def test_integer_bisection_falling_coordinate_finds_the_fewest_bits(theta):
    # the encoder: bits fall from 24 (finest) to 4; meets with at least theta bits
    s = mg.bisect(lambda b: b >= theta, 24, 4, integer=True, steps=30)
    if theta == 24:                      # only the finest meets: margin 24, next 23
        assert (s.margin, s.next) == (24, 23)
    else:
        assert (s.margin, s.next) == (theta, theta - 1)
    assert len(s.seen) <= 2 + math.ceil(math.log2(20))


@pytest.mark.parametrize("theta", [1, 2, 37, 250, 399])
def test_integer_bisection_rising_coordinate(theta):
    s = mg.bisect(lambda m: m <= theta, 1, 400, integer=True, steps=30)
    assert (s.margin, s.next) == (theta, theta + 1)
    assert len(s.seen) <= 2 + math.ceil(math.log2(399))


def test_bracket_rules():
    # the start misses: no margin, nothing run past the ends
    s = mg.bisect(lambda x: False, 0.0, 1.0)
    assert (s.status, s.margin, len(s.seen)) == ("none", None, 2)
    # the top still meets: margin = top, not bounded, no next
    s = mg.bisect(lambda x: True, 0.0, 1.0)
    assert (s.status, s.margin, s.next, len(s.seen)) == ("unbounded", 1.0, None, 2)
    # no steps: the bracket is the two ends
    s = mg.bisect(lambda x: x < 0.3, 0.0, 1.0, steps=0)
    assert (s.status, s.margin, s.next) == ("ok", 0.0, 1.0)
    # adjacent whole numbers: done after the ends
    s = mg.bisect(lambda b: b >= 8, 8, 7, integer=True)
    assert (s.status, s.margin, s.next, len(s.seen)) == ("ok", 8, 7, 2)
    # a verdict for a level that is not pending is refused
    s = mg.Bisection(0.0, 1.0)
    with pytest.raises(ParameterError, match="not a pending level"):
        s.record(0.5, True)


def test_meets_target_needs_status_envelope_and_bound():
    assert mg.meets_target("ok", 0.01, 0, 0.02)
    assert not mg.meets_target("ok", 0.02, 0, 0.02)              # strict bound
    assert not mg.meets_target("ok", 0.01, 3, 0.02)              # left the envelope
    assert not mg.meets_target("blew up at t = 3 s", 0.01, 0, 0.02)
    assert not mg.meets_target("ok", None, 0, 0.02)
    assert not mg.meets_target("ok", math.nan, 0, 0.02)


# --------------------------------------------------------------------------- the driver
#: a synthetic response per axis: error(level), monotone, and its threshold at 0.01 rad
_RESP = {"delay": (lambda d: 0.001 + 0.1 * d, 0.09),
         "loss": (lambda p: 0.001 + 0.009 * p / 0.7, 0.7),
         "period": (lambda T: 0.001 + 0.2 * T, 0.045),
         "encoder": (lambda b: 0.001 + 0.0089 * 2.0 ** (9 - b), 9),   # meets from 9 bits
         "noise": (lambda s: 0.001 + s, 0.009)}


def _fake_run(calls):
    """A ``run`` for find_margins: the error of _RESP at the level each task sets."""
    def run(tasks):
        calls.append(tasks)
        out = []
        for t in tasks:
            ov = t.overrides
            net, sen = ov.get("network", {}), ov.get("sensors", {})
            if "jitter" in net:                                  # the realistic run
                err = 0.004
            elif "delay" in net:
                err = _RESP["delay"][0](net["delay"])
            elif "loss" in net:
                err = _RESP["loss"][0](net["loss"])
            elif "period" in net:
                err = _RESP["period"][0](net["period"])
            elif "counts_per_rev" in sen:
                err = _RESP["encoder"][0](math.log2(sen["counts_per_rev"]))
            elif "q_noise" in sen:
                err = _RESP["noise"][0](sen["q_noise"])
            else:
                err = 0.001                                      # the ideal run
            out.append({"run_id": t.run_id, "status": "ok",
                        "metrics": {"max_abs_tracking_error_after_Ta": {"overall": err},
                                    "envelope_violations": 0}})
        return out
    return run


@pytest.fixture(scope="module")
def any_arm():
    return load_scenario("any-arm")


def test_find_margins_on_synthetic_responses(any_arm):
    dt = any_arm.simulation.dt
    axes = [mg.axis(n, dt) for n in mg.AXES]
    calls = []
    res = mg.find_margins(any_arm, axes, target=0.01, run=_fake_run(calls), duration=6.0)
    for a in res.axes:
        theta = _RESP[a.axis][1]
        assert a.status == "ok", a
        if a.axis == "encoder":                 # the fewest bits: exact
            assert (a.margin, a.next) == (theta, theta - 1)
        else:                                   # the threshold within the bracket
            assert a.margin < theta <= a.next + 1e-12
        at = {p.level: p for p in a.points}
        assert at[a.margin].meets and not at[a.next].meets
    # the axes run together: round 1 = ideal + realistic + the ends; later rounds one
    # task per unfinished axis, never two of one axis
    assert len(calls[0]) == 2 + len(axes) + 1          # + the encoder's finest end
    for batch in calls[1:]:
        names = [t.labels["margins"] for t in batch]
        assert len(names) == len(set(names)) <= len(axes)
    assert res.realistic.error == 0.004 and res.realistic.meets


def test_result_json_round_trip_and_checks(any_arm, tmp_path):
    dt = any_arm.simulation.dt
    axes = [mg.axis("delay", dt), mg.axis("encoder", dt),
            mg.axis("noise", dt, (0.0, 0.005))]              # noise: the top still meets
    res = mg.find_margins(any_arm, axes, target=0.01, run=_fake_run([]), duration=6.0)
    assert res.axis("noise").status == "unbounded" and not res.axis("noise").bounded
    text = json.dumps(res.to_json())
    back = MarginsResult.from_json(json.loads(text))
    assert back == res
    d = json.loads(text)
    assert {"axis", "margin", "unit", "runs"} <= set(d["axes"][0])
    assert {"status", "max_abs_tracking_error_after_Ta"} <= set(d["realistic"])
    # a margin that is not a level meeting the target is refused in one line
    d["axes"][0]["margin"] = d["axes"][0]["next"]
    with pytest.raises(ParameterError,
                       match=r"^margins.json: axes\[1\]: axis .delay.: margin") as e:
        MarginsResult.from_json(d)
    assert "\n" not in str(e.value)
    d = json.loads(text)
    del d["axes"][1]["points"][0]["meets"]
    with pytest.raises(ParameterError, match=r"missing key 'meets'"):
        MarginsResult.from_json(d)


def test_start_that_misses_gives_no_margin(any_arm):
    def run(tasks):       # every run misses
        return [{"run_id": t.run_id, "status": "ok", "metrics": {
            "max_abs_tracking_error_after_Ta": {"overall": 0.2}, "envelope_violations": 0}}
            for t in tasks]
    res = mg.find_margins(any_arm, [mg.axis("delay", any_arm.simulation.dt)], target=0.05,
                          run=run, duration=6.0)
    a = res.axes[0]
    assert (a.status, a.margin, a.runs) == ("none", None, 2)
    assert a.note.startswith("none: the ideal run misses the target")


def test_default_target_rule(any_arm):
    assert mg.default_target(load_scenario("paper"))[0] == 0.05
    assert mg.default_target(any_arm)[0] == 0.02


# --------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("argv, msg", [
    (["--axes", "delay,jitter"], "axis 2 ('jitter') is unknown"),
    (["--axes", "delay,,loss"], "axis 2 is empty"),
    (["--axes", "loss,loss"], "axis 2 (loss) repeats axis 1"),
    (["--target", "0"], "--target 0: must be > 0"),
    (["--range", "delay=0.1:0.05"], "the low end must be below the high end"),
    (["--range", "delay:0:1"], "expected AXIS=LO:HI"),
    (["--range", "loss=0:1.5"], "1.5 must be"),
    (["--range", "period=0.0007:0.1"], "is not a whole multiple of [simulation] dt"),
    (["--range", "encoder=4.5:20"], "whole numbers in 1..48"),
    (["--axes", "delay", "--range", "loss=0:0.5"], "axis loss is not among --axes"),
    (["--duration", "3"], "must exceed Ta = 5 s"),
    (["--steps", "-1"], "--steps -1: must be in 0..30"),
    (["--set", "simulation.dt=0.0003"], "the realistic combination (100 Hz messages"),
])
def test_bad_input_is_one_line(argv, msg, capsys, tmp_path):
    rc = main(["margins", "any-arm", "--out", str(tmp_path / "o"), "--workers", "0", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert msg in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()                 # refused before any work


# --------------------------------------------------------------------------- a real run
_TINY = """extends = "any-arm"
name = "tiny"
[simulation]
duration = 3.0
[formation]
arms = ["ur5", "ur5"]
[graph]
edges = [[1, 2]]
pinned = [1]
[qppc]
Ta = 2.0
"""


def test_cli_short_run(tmp_path, capsys):
    scen = tmp_path / "tiny.toml"
    scen.write_text(_TINY)
    out = tmp_path / "m"
    argv = ["margins", str(scen), "--workers", "0", "--axes", "delay,encoder", "--target",
            "0.008", "--range", "delay=0:0.4", "--range", "encoder=4:12", "--steps", "3",
            "--out", str(out), "--json"]
    assert main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    for f in ("margins.json", "margins.md", "margins.png", "COMPLETE"):
        assert (out / f).is_file(), f
    res = MarginsResult.from_json(json.loads((out / "margins.json").read_text()))
    assert [a["axis"] for a in printed["axes"]] == ["delay", "encoder"]
    assert {"axis", "margin", "unit", "runs"} <= set(printed["axes"][0])
    assert {"status", "max_abs_tracking_error_after_Ta"} <= set(printed["realistic"])
    for a in res.axes:
        assert a.status == "ok", a.note          # the ranges above bracket the threshold
        at = {p.level: p for p in a.points}
        # the margin's own run (its metrics.json, read back) meets; the next one misses
        for level, want in ((a.margin, True), (a.next, False)):
            p = at[level]
            m = json.loads((out / "runs" / p.run_id / "metrics.json").read_text())
            err = m["max_abs_tracking_error_after_Ta"]["overall"]
            assert (err < 0.008 and m["envelope_violations"] == 0) == want, (a.axis, level)
            assert p.error == err
    md = (out / "margins.md").read_text()
    assert "| delay |" in md and "| encoder |" in md
    # each run folder holds one complete run; the same command again reuses every run
    runs = sorted(p.name for p in (out / "runs").iterdir())
    assert all((out / "runs" / r / "COMPLETE").is_file() for r in runs)
    assert main(argv) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["axes"] == printed["axes"]
    assert sorted(p.name for p in (out / "runs").iterdir()) == runs
    assert np.isfinite(again["realistic"]["max_abs_tracking_error_after_Ta"])
