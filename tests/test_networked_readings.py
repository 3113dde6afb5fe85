"""The readings that restore the targets over a real network (issue 20, docs/reproduction.md).

* R-14, the dead zone of the fault compensator's adaptation (eqs. 41-42): inside
  |σ| < δ both estimates only leak, outside it the law is the paper's;
* ``[sensors] velocity = "observer"``: a second-order kinematic observer of the
  measured q, checked against SciPy's zero-order-hold discretisation of the continuous
  observer;
* the shipped ``paper-networked.toml`` and ``any-arm-networked.toml``: the targets hold
  under the realistic combination, and the mechanism of docs/reproduction.md is there
  (A-4 "c" without R-14 leaves the QPPC domain; paper.toml's "2c" misses 0.05 rad at Ta).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from mmctl import load_scenario, simulate
from mmctl.control.compensation import FaultCompensator
from mmctl.control.params import FaultCompensationParams
from mmctl.errors import ScenarioError
from mmctl.sim.network import Sensors
from mmctl.sim.network_config import SensorsConfig

DT = 1e-3


# ------------------------------------------------------------------ R-14 dead zone
def test_the_dead_zone_leaves_only_the_leakage_inside_and_the_paper_law_outside():
    rng = np.random.default_rng(3)
    m = 400
    sigma = rng.uniform(-0.1, 0.1, m)
    F, alpha = rng.uniform(0.1, 2.0, m), rng.normal(size=m)
    g1, g2 = rng.uniform(0.0, 3.0, m), rng.uniform(0.0, 1.0, m)
    kw = dict(k11=0.1, k12=50.0, k21=0.1, k22=20.0, boundary_floor=0.01)
    dz = FaultCompensator(FaultCompensationParams(**kw, deadzone=0.05))
    d1 = dz.derivatives(sigma, F, alpha, 30.0, g1, g2)
    # oracle, eqs. 41-42 written out: ρ² = σ² + (k22 e^(−t))² + floor²
    rho = np.sqrt(sigma ** 2 + (20.0 * math.exp(-30.0)) ** 2 + 0.01 ** 2)
    paper1 = -0.1 * g1 - 50.0 * F * sigma * alpha
    paper2 = -0.1 * g2 + F * sigma ** 2 / rho
    inside = np.abs(sigma) < 0.05
    assert 50 < inside.sum() < m - 50
    # outside: the paper's law; inside: γ̂̇1 = −k11 γ̂1, γ̂̇2 = −k21 γ̂2
    assert np.allclose(d1[0][~inside], paper1[~inside], rtol=1e-13, atol=0)
    assert np.allclose(d1[1][~inside], paper2[~inside], rtol=1e-13, atol=0)
    assert np.allclose(d1[0][inside], -0.1 * g1[inside], rtol=1e-15, atol=0)
    assert np.allclose(d1[1][inside], -0.1 * g2[inside], rtol=1e-15, atol=0)


def test_a_negative_dead_zone_is_refused_in_one_line():
    with pytest.raises(ScenarioError, match=r"\[compensation\] deadzone = -0\.1"):
        load_scenario("paper").with_overrides({"compensation": {"deadzone": -0.1}})


# ------------------------------------------------------------ velocity observer
def _observer_response(q: np.ndarray, fc: float) -> np.ndarray:
    sen = Sensors(SensorsConfig(velocity="observer", velocity_cutoff=fc), DT, 1)
    return np.array([sen.measure(k, [qk], [0.0])[1][0] for k, qk in enumerate(q)])


def test_the_velocity_observer_is_the_zoh_discretised_kinematic_observer():
    fc = 20.0
    w = 2 * math.pi * fc
    t = np.arange(3000) * DT
    q = 0.4 * np.sin(2 * math.pi * 1.5 * t) + 0.1 * t
    # oracle: x' = A x + B q, A = [[-2w, 1], [-w², 0]], B = [2w, w²], ZOH by SciPy;
    # the estimate at step k is the state before the sample q_k is taken in (causal)
    A = np.array([[-2 * w, 1.0], [-w * w, 0.0]])
    B = np.array([[2 * w], [w * w]])
    Ad, Bd, *_ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), DT, method="zoh")
    x = np.array([q[0], 0.0])
    ref = np.empty_like(q)
    for k, qk in enumerate(q):
        ref[k] = x[1]
        x = Ad @ x + Bd[:, 0] * qk
    y = _observer_response(q, fc)
    assert np.abs(y - ref).max() <= 1e-10 * np.abs(ref).max()


def test_a_velocity_observer_without_a_cutoff_is_refused_in_one_line():
    with pytest.raises(ScenarioError, match=r'velocity = "observer": needs velocity_cutoff'):
        SensorsConfig(velocity="observer")


# -------------------------------------------------------------- shipped readings
def _after_ta(res) -> float:
    return res.metrics["max_abs_tracking_error_after_Ta"]["overall"]


def test_paper_networked_holds_the_target_and_each_reading_is_needed():
    # 30 s: past Ta = 20 s and past the 23.4 s at which "c" without R-14 stops
    net = load_scenario("paper-networked").with_overrides({"simulation": {"duration": 30.0}})
    assert net.network is not None and net.sensors is not None
    assert net.sensors.counts_per_rev == 2 ** 17 and net.network.loss == 0.05
    res = simulate(net, progress=False)
    assert res.ok, res.status
    assert res.metrics["envelope_violations"] == 0
    assert _after_ta(res) < 0.05                                   # measured 0.0022
    # without R-14 the adaptation drifts on the encoders' σ noise: out of the QPPC domain
    bare = simulate(net.with_overrides({"compensation": {"deadzone": 0.0}}), progress=False)
    assert not bare.ok and "QPPC" in bare.status
    # paper.toml's A-4 reading ("2c") misses at Ta, with or without the network
    ideal = simulate(load_scenario("paper"), duration=30.0, progress=False)
    assert ideal.ok and 0.05 < _after_ta(ideal) < 0.06              # 0.0514 at t = Ta


@pytest.mark.parametrize("arm", ["ur5", pytest.param("panda", marks=pytest.mark.slow),
                                 pytest.param("z1", marks=pytest.mark.slow)])
def test_any_arm_networked_holds_its_target(arm):
    s = load_scenario("any-arm-networked").with_overrides({"formation": {"arms": [arm] * 4}})
    res = simulate(s, progress=False)
    assert res.ok, res.status
    assert res.metrics["envelope_violations"] == 0
    assert _after_ta(res) < 0.02                                   # measured 0.0010
