"""Issue 14, the readings R-11 (disturbance observer), R-12 (direction-preserving
effort limits) and R-13 (the rate-bounded adaptive law), each against an oracle of
its own:

* R-11: the discrete observer is exactly the first-order filter
  â_{k+1} = â_k + K dt (a_k − â_k) of the lumped acceleration a (an identity of its
  equations); in a run, â tracks M⁻¹(τ_applied − τ_cmd + Γ) computed independently
  from the logged torques and Pinocchio's M⁻¹; off changes no bit; the scenario checks;
* R-12: ``mode = "scale"`` keeps the feedback's direction, stays within the limits and
  is the largest such scaling (Hypothesis; the class and a direct kernel call agree), and on
  R-1 it removes the coupling divergence that the per-joint clamp causes;
* R-13: the normalised γ̂1 law against its closed form, its bound k12 ν / 2, ν = ∞
  bit-equal to eq. 41, and the one-step jump it removes on so100 at the fault onset.
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mmctl.control import step_kernels as cs
from mmctl.control.actuators import ActuatorParams, Actuators
from mmctl.control.disturbance_observer import DisturbanceObserver, DisturbanceObserverParams
from mmctl.errors import ParameterError, ScenarioError
from mmctl.models import load_arm
from mmctl.sim.engine import simulate
from mmctl.sim.scenario import load_scenario


# ------------------------------------------------------------ R-11 the observer
def test_observer_is_a_first_order_filter_of_the_lumped_acceleration():
    K, dt = 300.0, 5e-4
    obs = DisturbanceObserver(DisturbanceObserverParams(bandwidth=K))
    rng = np.random.default_rng(0)
    steps = 4000
    a = np.cumsum(rng.normal(0, 50.0, (steps, 3)), axis=0)      # a rough disturbance
    u = rng.normal(0, 5.0, (steps, 3))
    dq = rng.normal(0, 1.0, 3)
    z = obs.initial_state(dq)
    filt = np.zeros(3)
    for k in range(steps):
        ahat = obs.estimate(z, dq)
        np.testing.assert_allclose(ahat, filt, rtol=1e-9, atol=1e-9 * (1 + np.abs(filt).max()))
        z = z + dt * obs.derivative(z, dq, u[k])               # Euler, as the engine
        dq = dq + dt * (u[k] + a[k])                            # the plant q̈ = u + a
        filt = filt + K * dt * (a[k] - filt)                    # the filter, by itself
    # and a constant disturbance is found to its value with the time constant 1/K
    z, dq, dt = obs.initial_state(np.zeros(1)), np.zeros(1), 1e-5
    for k in range(int(round(5.0 / (K * dt)))):                 # 5 time constants
        z = z + dt * obs.derivative(z, dq, np.zeros(1))
        dq = dq + dt * 7.0
    assert obs.estimate(z, dq)[0] == pytest.approx(7.0 * (1 - np.exp(-5.0)), rel=2e-3)


@pytest.fixture(scope="module")
def dob_run():
    """ur5 x 4, computed torque + observer, a 20 % loss and a bias torque on arm 2."""
    scen = load_scenario("any-arm").with_overrides({
        "simulation": {"log_dt": 0.0005},
        "disturbance": {"scale": "torque", "amplitude": 0.0, "bias": 2.0, "arms": [2]},
        "faults": [{"Phi": 0.8, "delta_bias": 1.0, "delta_amp": 0.0, "delta_omega": 0.8,
                    "onset": 0.2, "arms": [2], "joints": "all"}]})
    seen = []
    res = simulate(scen, duration=0.6, progress=False,
                   monitor=lambda k, t, v: seen.append(v.disturbance_estimate[1]))
    return scen, res, np.array(seen)


def test_observer_tracks_the_acceleration_the_model_does_not_predict(dob_run):
    scen, res, ahat = dob_run
    assert res.ok, res.status
    tr = res.traj
    arm = load_arm("ur5")
    mdl = arm.model
    data = mdl.createData()
    import pinocchio as pin
    mdl.gravity = pin.Motion(np.array([0, 0, -9.81]), np.zeros(3))
    K, dt = scen.disturbance_observer.bandwidth, scen.simulation.dt
    filt = np.zeros(mdl.nv)
    errs = []
    for k in range(tr["t"].size - 1):
        q = tr["q"][k, 1]
        Minv = pin.computeMinverse(mdl, data, q)
        Minv = np.triu(Minv) + np.triu(Minv, 1).T
        a = Minv @ (tr["tau_applied"][k, 1] - tr["tau_cmd"][k, 1] + 2.0)
        np.testing.assert_allclose(ahat[k], filt, rtol=1e-7, atol=1e-7 * (1 + np.abs(filt).max()))
        filt = filt + K * dt * (a - filt)
        errs.append(np.abs(ahat[k] - a).max() / np.abs(a).max())
    # after 10 time constants of each step (the bias at 0, the fault at 0.2 s) it is there
    t = tr["t"][:-1]
    late = (t > 10 / K) & ((t < 0.2) | (t > 0.2 + 10 / K))
    assert np.max(np.asarray(errs)[late]) < 0.02
    assert np.abs(ahat).max() > 10.0                           # a real disturbance


def test_observer_off_estimates_nothing():
    base = load_scenario("any-arm").with_overrides({
        "formation": {"arms": ["panda"] * 4}, "disturbance_observer": {"bandwidth": 0.0},
        "disturbance": {"amplitude": 0.02}})
    seen = []
    res = simulate(base, duration=0.05, progress=False,
                   monitor=lambda k, t, v: seen.append(v.disturbance_estimate))
    assert res.ok and not np.any(seen)


@pytest.mark.parametrize("over, expect", [
    ({"disturbance_observer": {"bandwidth": 100.0}, "feedforward": {"kind": "nonlinear"}},
     r"\[disturbance_observer\] bandwidth = 100\.0: needs \[feedforward\] kind = "
     r"\"inverse_dynamics\""),
    ({"disturbance_observer": {"bandwidth": 2000.0}},
     r"\[disturbance_observer\] bandwidth = 2000\.0: times \[simulation\] dt"),
    ({"disturbance_observer": {"bandwidth": -1.0}}, r"\[disturbance_observer\] bandwidth"),
    ({"disturbance_observer": {"bandwidth": True}}, r"\[disturbance_observer\] bandwidth"),
    ({"actuators": {"mode": "squash"}}, r"\[actuators\] mode = \"squash\""),
])
def test_bad_observer_and_mode_keys_are_one_line(over, expect):
    with pytest.raises(ScenarioError, match=expect) as ei:
        load_scenario("any-arm").with_overrides(over)
    assert "\n" not in str(ei.value)


def test_observer_params_are_checked():
    with pytest.raises(ParameterError):
        DisturbanceObserverParams(bandwidth=float("nan"))
    with pytest.raises(ParameterError):
        ActuatorParams(mode="both")


# ------------------------------------------------- R-12 direction-preserving limits
def _scale_kernel(tau, ff, lim):
    n, N = tau.shape
    out = tau.reshape(-1).copy()
    sat = np.zeros(n * N)
    cs.actuator_scale(lim.reshape(-1).copy(), out, ff.reshape(-1).copy(), N, sat)
    return out.reshape(n, N), sat.reshape(n, N)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 3), st.integers(1, 6), st.integers(0, 2 ** 32 - 1))
def test_scaling_keeps_the_direction_within_the_limits_and_is_largest(n, N, seed):
    rng = np.random.default_rng(seed)
    lim = rng.uniform(0.5, 50.0, (n, N))
    ff = rng.uniform(-1.2, 1.2, (n, N)) * lim                  # some joints over on ff alone
    tau = ff + rng.normal(0, 1, (n, N)) * lim * rng.uniform(0.1, 5.0)
    act = Actuators(ActuatorParams(saturate=True, mode="scale"), lim)
    out, side = act.apply(tau, ff)
    kout, ksat = _scale_kernel(tau, ff, lim)
    np.testing.assert_allclose(kout, out, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(ksat, side)
    assert np.all(np.abs(out) <= lim * (1 + 1e-12))
    for i in range(n):
        ok = np.abs(ff[i]) < lim[i]                              # joints that take part
        fb, fb_out = tau[i] - ff[i], out[i] - ff[i]
        if not ok.any():
            continue
        # one factor alpha for every taking-part joint: fb_out = alpha fb, 0 <= alpha <= 1
        j = np.argmax(np.abs(fb) * ok)
        alpha = fb_out[j] / fb[j] if fb[j] != 0 else 1.0
        assert -1e-12 <= alpha <= 1 + 1e-12
        np.testing.assert_allclose(fb_out[ok], alpha * fb[ok], rtol=1e-9, atol=1e-9 * lim.max())
        if alpha < 1 - 1e-9:                                     # largest: one joint binds
            assert np.any(np.isclose(np.abs(out[i][ok]), lim[i][ok], rtol=1e-9))


def test_scaling_within_limits_is_the_command_itself():
    lim = np.full((2, 3), 10.0)
    tau = np.array([[1.0, -9.0, 3.0], [0.0, 9.99, -2.0]])
    out, side = Actuators(ActuatorParams(saturate=True, mode="scale"), lim).apply(tau, tau / 2)
    np.testing.assert_array_equal(out, tau)
    assert not side.any()


def test_scale_mode_keeps_the_acceleration_direction_that_the_clamp_turns_on_r1():
    """R-1 under any-arm.toml (docs/reproduction.md R-12), its limits halved so that the
    0.2 rad initial error asks more than they give. With the stack's command u = τh
    (compensation and observer off, nominal plant, no disturbance), scaling gives q̈ = α u with α < 1 on
    every limited step; the per-joint clamp turns q̈ away from u (the elbow's coupling
    drives the shoulder against its command). With the full stack the scaled run
    tracks where the clamped one chatters with a larger error."""
    scen = load_scenario("any-arm").with_overrides({"formation": {"arms": ["R-1"] * 4}})
    bare = scen.with_overrides({"simulation": {"log_dt": 0.0005},
                                "actuators": {"effort_scale": 0.5},
                                "compensation": {"enabled": False},
                                "disturbance_observer": {"bandwidth": 0.0}})
    dt = scen.simulation.dt
    from mmctl.sim.engine import System
    lim = System(bare).actuators.limit[0]
    cos = {}
    for mode in ("scale", "clamp"):
        r = simulate(bare.with_overrides({"actuators": {"mode": mode}}), duration=0.5,
                     progress=False)
        tr = r.traj
        u, tau = tr["tau_h"][:-1, 0], tr["tau_cmd"][:-1, 0]
        qdd = np.diff(tr["dq"][:, 0], axis=0) / dt
        limited = np.any(np.abs(tau) >= lim * (1 - 1e-12), axis=1)
        assert limited.sum() > 10, mode                     # the limits bind
        c = np.einsum("ka,ka->k", qdd, u) / (np.linalg.norm(qdd, axis=1)
                                             * np.linalg.norm(u, axis=1))
        cos[mode] = c[limited]
        if mode == "scale":
            alpha = np.einsum("ka,ka->k", qdd, u) / np.einsum("ka,ka->k", u, u)
            assert np.all(alpha[limited] < 1.0) and np.all(alpha[limited] > 0.0)
            np.testing.assert_allclose(qdd[limited], alpha[limited, None] * u[limited],
                                       rtol=1e-6, atol=1e-6 * np.abs(u).max())
    assert np.all(cos["scale"] > 1 - 1e-9)                  # the direction kept
    assert np.min(cos["clamp"]) < 0.5                       # turned by > 60 degrees
    with np.errstate(all="ignore"):
        good = simulate(scen, duration=8.0, progress=False)
        bad = simulate(scen.with_overrides({"actuators": {"mode": "clamp"}}), duration=8.0,
                       progress=False)
    assert good.ok
    e_good = np.max(good.integrals["max_abs_tracking_error_after_Ta"])
    assert e_good < 0.005
    assert not bad.ok or (np.max(bad.integrals["max_abs_tracking_error_after_Ta"]) > 5 * e_good
                          and np.max(bad.integrals["tau_reversals_per_s"]) > 50)


# ----------------------------------------------------- R-13 the rate-bounded γ̂1 law
@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.floats(0.01, 1e4))
def test_rate_bound_is_the_normalised_law_and_bounds_the_rate(seed, nu):
    from mmctl.control.compensation import FaultCompensationParams, FaultCompensator
    rng = np.random.default_rng(seed)
    shape = (3, 4)
    sigma, F, alpha = (rng.normal(0, s, shape) for s in (10.0, 3.0, 100.0))
    g1, g2 = rng.uniform(0, 50, shape), rng.uniform(0, 5, shape)
    paper = FaultCompensator(FaultCompensationParams(k12=50.0))
    bounded = FaultCompensator(FaultCompensationParams(k12=50.0, rate_bound=nu))
    d1p, d2p = paper.derivatives(sigma, F, alpha, 1.0, g1, g2)
    d1b, d2b = bounded.derivatives(sigma, F, alpha, 1.0, g1, g2)
    x = F * sigma * alpha
    np.testing.assert_allclose(d1b, -0.1 * g1 - 50.0 * x / (1 + (x / nu) ** 2), rtol=1e-12,
                               atol=1e-9)
    assert np.all(np.abs(d1b + 0.1 * g1) <= 50.0 * nu / 2 * (1 + 1e-12))
    np.testing.assert_array_equal(d2b, d2p)                    # γ̂2's law untouched
    np.testing.assert_array_equal(d1p, -0.1 * g1 - 50.0 * F * sigma * alpha)   # eq. 41


def test_rate_bound_removes_the_one_step_jump_at_the_fault_onset():
    """so100 at 5 % of its limits with the 50 % loss + δ on arm 4 (docs/reproduction.md
    R-13): with the paper's law γ̂1 of the wrist roll jumps by > 100 in one 0.5 ms step
    after the onset; with ν = 100 no step exceeds k12 ν / 2 dt = 1.25."""
    from mmctl.study.robustness import scenario_for
    task = {"arm": "so100", "fault": "loss50_additive_farthest", "disturbance": 0.05,
            "duration": None, "model_error": 0.0, "scenario": "any-arm"}
    base = scenario_for(task).with_overrides({"simulation": {"log_dt": 0.0005}})
    onset = 7.0
    jumps = {}
    for nu in (float("inf"), 100.0):
        sc = base.with_overrides({"compensation": {"rate_bound": nu}})
        with np.errstate(all="ignore"):
            r = simulate(sc, duration=onset + 0.01, progress=False)
        g1 = r.traj["gamma1"][:, 3]
        t = r.traj["t"]
        k = (t >= onset - 0.001)
        jumps[nu] = np.max(np.diff(g1[k], axis=0))
    assert jumps[float("inf")] > 100.0
    assert jumps[100.0] <= 50.0 * 100.0 / 2 * 0.0005 * (1 + 1e-9)
