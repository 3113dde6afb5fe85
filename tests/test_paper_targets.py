"""The paper scenario, full 350 s horizon, against the targets of docs/reproduction.md,
and against its recorded metrics (the regression contract of tests/test_regression.py).

With the numba fast path the full run takes ~5 s, so this is part of the default
suite: a change that breaks the defended reading fails here. The one run serves both
(in one file: pytest-xdist's --dist loadfile keeps a file on one worker).
"""
from __future__ import annotations

import numpy as np
import pytest

from mmctl.analysis.metrics import compute_metrics
from mmctl.sim.engine import simulate
from mmctl.sim.scenario import load_scenario

from test_regression import BASELINE, assert_matches_the_record


@pytest.fixture(scope="module")
def paper_scenario_run():
    scen = load_scenario("paper")
    res = simulate(scen, progress=False)
    m = compute_metrics(res.traj, res.meta, Ta=scen.qppc.Ta, integrals=res.integrals)
    return scen, res, m


@pytest.fixture(scope="module")
def paper_run(paper_scenario_run):
    _, res, m = paper_scenario_run
    return res, m


def test_paper_run_matches_the_recorded_metrics(paper_scenario_run):
    """tests/test_regression.py's contract on this run: every recorded metric of
    ``BASELINE["paper"]`` within 1e-9 relative (the metrics recomputed by the contract)."""
    scen, res, _ = paper_scenario_run
    assert_matches_the_record(res, scen, BASELINE["paper"])


def test_full_paper_run_finishes_inside_the_envelope(paper_run):
    res, m = paper_run
    assert res.ok, res.status
    assert res.traj["t"][-1] == pytest.approx(350.0)
    assert m["envelope_violations"] == 0


def test_tracking_error_after_50s_below_target(paper_run):
    res, _ = paper_run
    tr = res.traj
    late = tr["t"] >= 50.0
    err = np.abs(tr["q"][late] - tr["q_L"][late][:, None, :])
    assert err.max() < 0.05                     # the target
    assert err.max() < 0.02                     # what we measure (0.0075 rad), with margin


def test_no_limit_cycle_after_the_fault(paper_run):
    """The error band after the fault (100 s) does not grow over the run."""
    res, _ = paper_run
    tr = res.traj
    err = np.abs(tr["q"] - tr["q_L"][:, None, :]).max(axis=(1, 2))
    w1 = (tr["t"] >= 110) & (tr["t"] < 200)
    w2 = tr["t"] >= 260
    assert err[w2].max() < 1.5 * err[w1].max()


def test_no_chatter_at_the_step_rate(paper_run):
    _, m = paper_run
    assert m["tau_reversals_per_s_max"] < 5.0   # measured ~1/s; the paper's layer: ~50-190/s


def test_observer_converged(paper_run):
    _, m = paper_run
    assert m["final_observer_error"]["max_position"] < 1e-6
