"""Regression guard of the engine refactor (issue 9): while ``paper.toml`` is
unchanged, every metric of the 350 s paper run and of the ``mmctl compare`` runs
equals the numbers recorded before the refactor (``tests/data/regression/``,
produced by ``mmctl run`` / ``mmctl compare`` at commit 88279e9) to 1e-9 relative.

The oracle is the recorded output of the previous engine (two independent
implementations of the loop, generic and fused, agreed to 4e-14 then)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from mmctl.analysis.metrics import compute_metrics
from mmctl.sim.engine import simulate
from mmctl.sim.scenario import load_scenario

BASELINE = json.loads((Path(__file__).parent / "data" / "regression" /
                       "metrics_baseline.json").read_text())
RTOL = 1e-9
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


#: measures defined only after Ta, which the recorded engine reported as 0 for a run
#: that stopped before Ta and which now say n/a (None), as issue 12 asks
NA_BEFORE_TA = {".envelope_violations", ".tau_reversals_per_s", ".tau_reversals_per_s_max"}


def assert_same_metrics(new: dict, old: dict) -> None:
    new_leaves = dict(_leaves(json.loads(json.dumps(new))))
    stopped_before_ta = (old.get("t_end") is not None and old.get("Ta") is not None
                         and old["t_end"] < old["Ta"])
    bad = []
    for path, ov in _leaves(old):
        assert path in new_leaves, f"metric {path} disappeared"
        nv = new_leaves[path]
        if stopped_before_ta and path in NA_BEFORE_TA and ov == 0 and nv is None:
            continue
        if isinstance(ov, float) and isinstance(nv, (int, float)) and not isinstance(nv, bool):
            if not (math.isclose(nv, ov, rel_tol=RTOL, abs_tol=1e-12)):
                bad.append(f"{path}: {nv!r} != {ov!r}")
        elif nv != ov:
            bad.append(f"{path}: {nv!r} != {ov!r}")
    assert not bad, "metrics changed:\n" + "\n".join(bad[:20])




def test_paper_run_matches_the_recorded_metrics():
    scen = load_scenario("paper")
    res = simulate(scen, progress=False)
    assert res.status == "ok"
    m = compute_metrics(res.traj, res.meta, Ta=scen.qppc.Ta, integrals=res.integrals)
    assert_same_metrics(m, BASELINE["paper"])


STRATEGY_OVERRIDES = {
    "agitsmc": {"surface": {"kind": "agitsmc"}, "learner": {"kind": "cnnodp"}},
    "case1": {"surface": {"kind": "case1"}, "learner": {"kind": "cnnodp"}},
    "case2": {"surface": {"kind": "case2"}, "learner": {"kind": "cnnodp"}},
    "case3": {"surface": {"kind": "case3"}, "learner": {"kind": "cnnodp"}},
    "actor_critic": {"surface": {"kind": "agitsmc"}, "learner": {"kind": "actor_critic"}},
}


@pytest.mark.slow
@pytest.mark.parametrize("reading", ["paper", "paper-literal"])
@pytest.mark.parametrize("strategy", sorted(STRATEGY_OVERRIDES))
def test_compare_runs_match_the_recorded_metrics(reading, strategy):
    scen = load_scenario(reading).with_overrides(STRATEGY_OVERRIDES[strategy])
    res = simulate(scen, progress=False)
    m = compute_metrics(res.traj, res.meta, Ta=scen.qppc.Ta, integrals=res.integrals)
    assert_same_metrics(m, BASELINE[f"compare/{reading}/{strategy}"])
