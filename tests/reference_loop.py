"""The oracle of the engine's fused loop: the closed loop written component by
component, in numpy, calling the component classes' own methods (observer
``derivatives``, controller ``compute``, faults ``apply``, the Formation's checked
dynamics API with ABA at the full torque). This was the engine's generic path before
issue 9; the tests keep it as an independent computation of the same laws.

Issue 14's options, written independently here: the computed-torque inner loop
(τ = M(q) u + C q̇ + G with M from CRBA, the controller seeing Ht = 1), the actuator
saturation with conditional integration (numpy; per joint, or the arm's feedback scaled
by one factor found here by bisection), the [plant] model (the perturbed Formation the
System builds, its ABA at the full torque plus friction), the disturbance observer
(its own Euler steps on the class's estimate and derivative). ``integrator = "rk4"``
is one step of an explicit Runge-Kutta method given by its Butcher tableau on the
stacked first-order state (q, q̇) (:func:`explicit_rk_step`, the classical tableau),
written from the textbook, not from the engine's ``_rk4_plant``."""
from __future__ import annotations

import numpy as np

from mmctl.errors import DomainError, MmctlError, SimulationError
from mmctl.sim.engine import (LOG_KEYS_NN, System, _check_finite,  # noqa: F401
                              domain_to_simulation_error)
from mmctl.sim.plant import friction_torque


def reference_simulate(scenario, duration):
    """(traj, integrals, status) of ``scenario`` over ``duration`` s, component by component."""
    sysm = System(scenario)
    s = scenario
    dt = s.simulation.dt
    T = float(duration)
    steps = int(round(T / dt))
    log_every = s.simulation.log_every
    n, N = sysm.n, sysm.N
    form, obs, leader, ctrl = sysm.formation, sysm.observer, sysm.leader, sysm.controller
    ff_kind, ff_scale = s.feedforward.kind, s.feedforward.scale
    rk4 = s.simulation.integrator == "rk4"
    plant, pcfg = sysm.plant, s.plant
    act = sysm.actuators
    sat_on, aw_on = act.saturate, bool(s.actuators.antiwindup)
    scale_mode = s.actuators.mode == "scale"
    dob = sysm.dob
    dob_on = dob.active and ff_kind == "inverse_dynamics"

    st = sysm.initial_state()
    q, dq, qhat, v, h = st["q"], st["dq"], st["qhat"], st["v"], st["h"]
    surf, theta, g1, g2 = st["surface"], st["theta"], st["gamma1"], st["gamma2"]
    z = dob.initial_state(dq)

    n_log = steps // log_every + 1
    log = {k: np.full((n_log, n, N), np.nan) for k in LOG_KEYS_NN}
    log["theta"] = np.full((n_log,) + theta.shape, np.nan)
    for k in ("q_L", "v_0", "h_0"):
        log[k] = np.full((n_log, N), np.nan)
    log["t"] = np.full(n_log, np.nan)
    log["beta"] = np.full(n_log, np.nan)
    log["envelope"] = np.full(n_log, np.nan)
    iae = np.zeros((n, N)); itae = np.zeros((n, N)); isv = np.zeros((n, N))
    isv_fb = np.zeros((n, N))            # ∫ (τ_cmd − feed-forward)² dt: the feedback part
    reversals = np.zeros((n, N))         # direction reversals of τ_cmd after Ta, full rate
    prev_tau = None
    prev_dtau = np.zeros((n, N))
    Ta = s.qppc.Ta

    status, err = "ok", None
    li = 0
    k = 0
    try:
        for k in range(steps + 1):
            t = k * dt
            lead = leader(t)
            qhat_dot, v_dot, h_dot = obs.derivatives(qhat, v, h, lead)
            Minv = form.inverse_mass(q)
            Ht = np.diagonal(Minv, axis1=1, axis2=2)
            if ff_kind == "inverse_dynamics":
                Ht = np.ones_like(Ht)
            try:
                out = ctrl.compute(t, q, dq, qhat, qhat_dot, v, Ht, surf, theta, g1, g2)
            except DomainError as exc:
                raise domain_to_simulation_error(exc, t) from None
            tau_cmd = out.tau_gamma
            tau_ff = np.zeros_like(tau_cmd)
            if ff_kind == "gravity":
                tau_ff = ff_scale * form.gravity(q)
            elif ff_kind == "nonlinear":
                tau_ff = ff_scale * form.nonlinear_effects(q, dq)
            elif ff_kind == "inverse_dynamics":
                M = form.mass_matrix(q)
                u = tau_cmd
                if dob_on:
                    u = u - dob.estimate(z, dq)
                tau_cmd = np.einsum("nab,nb->na", M, u)
                tau_ff = ff_scale * form.nonlinear_effects(q, dq)
            tau_cmd = tau_cmd + tau_ff
            tau_unlimited = tau_cmd
            surf_dot, g1_dot, g2_dot = out.surface_dot, out.gamma1_dot, out.gamma2_dot
            theta_dot = out.theta_dot
            if sat_on:
                lim = act.limit
                side = np.where(tau_cmd > lim, 1.0, np.where(tau_cmd < -lim, -1.0, 0.0))
                if scale_mode:
                    tau_cmd, side = _scale_to_limits(tau_cmd, tau_ff, lim, side)
                tau_cmd = np.clip(tau_cmd, -lim, lim)
                if aw_on and side.any():
                    on = side != 0
                    surf_dot = np.where(on & (surf_dot * side < 0), 0.0, surf_dot)
                    g1_dot = np.where(on & (g1_dot > 0), 0.0, g1_dot)
                    g2_dot = np.where(on & (g2_dot > 0), 0.0, g2_dot)
                    theta_dot = np.where(on[..., None], 0.0, theta_dot)
            if dob_on:                   # u_eff: the model's acceleration of the command sent
                u_eff = u + np.einsum(
                    "nab,nb->na", Minv, tau_cmd - tau_unlimited)
                z_dot = dob.derivative(z, dq, u_eff)
            tau_app = sysm.apply_faults(tau_cmd, t)
            tau_tot = tau_app + sysm.disturbance(t)

            if k % log_every == 0:
                log["t"][li] = t
                for key, val in (("q", q), ("dq", dq), ("qhat", qhat), ("v", v), ("h", h),
                                 ("E", out.E), ("e", out.e), ("sigma", out.sigma),
                                 ("tau_h", out.tau_h), ("tau_cmd", tau_cmd),
                                 ("tau_applied", tau_app), ("gamma1", g1), ("gamma2", g2)):
                    log[key][li] = val
                log["theta"][li] = theta
                log["q_L"][li], log["v_0"][li], log["h_0"][li] = lead.q, lead.v, lead.h
                log["beta"][li] = sysm.qppc.beta(t)
                log["envelope"][li] = sysm.qppc.envelope(t)
                li += 1
            if k == steps:
                break
            # full-rate metrics (rectangle rule on the held step, eq. Table 5)
            aE = np.abs(out.E)
            iae += aE * dt
            itae += t * aE * dt
            isv += tau_cmd * tau_cmd * dt
            isv_fb += out.tau_gamma * out.tau_gamma * dt
            if prev_tau is not None:
                dtau = tau_cmd - prev_tau
                if t >= Ta:
                    reversals += (dtau * prev_dtau) < 0.0
                prev_dtau = dtau
            prev_tau = tau_cmd

            # ---- integrate
            if rk4:
                q, dq = _rk4_plant(plant, q, dq, tau_app, sysm, t, dt)
            else:
                ddq = plant.forward_dynamics(q, dq, tau_tot + friction_torque(pcfg, dq))
                dq = dq + dt * ddq
                q = q + dt * dq
            if dob_on:
                z = z + dt * z_dot
            qhat = qhat + dt * qhat_dot
            v = v + dt * v_dot
            h = h + dt * h_dot
            surf = surf + dt * surf_dot
            theta = theta + dt * theta_dot
            g1, g2 = ctrl.compensator.project(g1 + dt * g1_dot, g2 + dt * g2_dot)
            _check_finite(t + dt, q=q, dq=dq, theta=theta, gamma1=g1, gamma2=g2, sigma=out.sigma,
                          context=(out.E, tau_cmd))
    except SimulationError as exc:
        status, err = str(exc), exc
    except MmctlError as exc:
        status = f"t = {k * dt:.4f} s: {exc}"
        err = SimulationError(status, time=k * dt)
    traj = {key: val[:li] for key, val in log.items()}
    t_end = (k * dt) if status != "ok" else steps * dt
    integrals = {"IAE": iae, "ITAE": itae, "ISV": isv, "ISV_feedback": isv_fb,
                 "tau_reversals_per_s": reversals / max(t_end - Ta, dt)}
    return traj, integrals, status, sysm




def _scale_to_limits(tau, ff, lim, side):
    """Per arm, the largest α in [0, 1] (bisection, 60 halvings) with every joint of
    ff + α (τ − ff) within its limit, joints whose feed-forward alone exceeds the limit
    left out; (the scaled command, the side of the cut on every joint of a cut arm)."""
    fb = tau - ff
    out, side = tau.copy(), side.copy()
    for i in range(tau.shape[0]):
        use = np.abs(ff[i]) < lim[i]
        def fits(a):
            return np.all(np.abs(ff[i][use] + a * fb[i][use]) <= lim[i][use])
        if fits(1.0):
            continue
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if fits(mid) else (lo, mid)
        out[i] = ff[i] + lo * fb[i]
        side[i] = np.where(fb[i] != 0, np.sign(fb[i]), 0.0)
    return out, np.where(np.abs(out) > lim, np.sign(out), side)


#: the classical fourth-order Runge-Kutta method (Kutta 1901) as its Butcher tableau
#: (c, A, b), written from the textbook and not from the engine's ``_rk4_plant``:
#: y' = f(t, y) -> y + h sum_i b_i k_i, k_i = f(t + c_i h, y + h sum_j A_ij k_j)
RK4_C = np.array([0.0, 0.5, 0.5, 1.0])
RK4_A = np.array([[0.0, 0.0, 0.0, 0.0],
                  [0.5, 0.0, 0.0, 0.0],
                  [0.0, 0.5, 0.0, 0.0],
                  [0.0, 0.0, 1.0, 0.0]])
RK4_B = np.array([1.0, 2.0, 2.0, 1.0]) / 6.0


def explicit_rk_step(f, t, y, h, c=RK4_C, A=RK4_A, b=RK4_B):
    """One step of the explicit Runge-Kutta method (c, A, b) on y' = f(t, y)."""
    k = np.zeros((len(b),) + y.shape)
    for i in range(len(b)):
        k[i] = f(t + c[i] * h, y + h * np.tensordot(A[i, :i], k[:i], axes=1))
    return y + h * np.tensordot(b, k, axes=1)


def _rk4_plant(form, q, dq, tau_app, sysm, t, dt):
    """The plant as the first-order system y = (q, q̇), y' = (q̇, q̈(t, q, q̇)) under the
    held applied torque, one classical RK4 step of :func:`explicit_rk_step`."""
    n, N = q.shape

    def f(tt, y):
        qq, vv = y[0], y[1]
        tau = tau_app + sysm.disturbance(tt) + friction_torque(sysm.scenario.plant, vv)
        return np.stack([vv, form.forward_dynamics(qq, vv, tau)])
    y = explicit_rk_step(f, t, np.stack([q, dq]), dt)
    assert y.shape == (2, n, N)
    return y[0], y[1]
