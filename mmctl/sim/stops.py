"""How a run stops: the :class:`~mmctl.errors.SimulationError` that names the time, arm,
joint and quantity, from a compiled step's error code or a non-finite state. Shared by
the engine and the stand-alone :class:`~mmctl.sim.io_controller.Controller`."""
from __future__ import annotations

import numpy as np

from ..control import step_kernels as cs
from ..errors import DomainError, SimulationError
from . import layout as sk

__all__ = ["domain_to_simulation_error", "check_finite", "raise_step_error"]


def domain_to_simulation_error(exc: DomainError, t: float) -> SimulationError:
    """The SimulationError that stops a run on a DomainError at time t."""
    arm = exc.arm if exc.arm is not None else -1
    jnt = exc.joint if exc.joint is not None else -1
    return SimulationError(f"t = {t:.4f} s: arm {arm + 1}, joint {jnt + 1}: {exc}",
                           time=t, arm=exc.arm, joint=exc.joint, quantity=exc.quantity or "E",
                           value=exc.value)


def check_finite(t: float, context=None, **arrays) -> None:
    for name, a in arrays.items():
        if not np.isfinite(a).all():
            bad = np.argwhere(~np.isfinite(a))[0]
            arm = int(bad[0]) if a.ndim >= 1 else None
            jnt = int(bad[1]) if a.ndim >= 2 else None
            where = f"arm {arm + 1}" + (f", joint {jnt + 1}" if jnt is not None else "")
            hint = ""
            if context is not None:
                E, tau = context
                with np.errstate(invalid="ignore"):
                    hint = (f"; the step before: max |E| = {np.nanmax(np.abs(E)):.4g} rad, "
                            f"max |tau_cmd| = {np.nanmax(np.abs(tau)):.4g} N*m")
            raise SimulationError(f"t = {t:.4f} s: {name} went non-finite at {where} "
                                  f"(value {float(a[tuple(bad)])!r}){hint}", time=t, arm=arm,
                                  joint=jnt, quantity=name, value=float(a[tuple(bad)]))


def raise_step_error(plan: Plan, code: int, k: int) -> None:
    """Turn a fused-step error code into the SimulationError that names the time, arm,
    joint and quantity."""
    sysm = plan.sysm
    t = k * plan.dt
    v = plan.nn
    X, XD, S, W = plan.X, plan.XD, plan.S, plan.W
    if code == sk.NON_FINITE:
        check_finite(t + plan.dt, q=v(X[sk.X_Q]), dq=v(X[sk.X_DQ]), theta=plan.theta(),
                      gamma1=v(X[sk.X_CTRL + cs.CX_G1]), gamma2=v(X[sk.X_CTRL + cs.CX_G2]),
                      sigma=v(W[cs.CW_SIGMA]), context=(v(W[cs.CW_E]), v(S[sk.S_TAUC])))
        raise SimulationError(f"t = {t + plan.dt:.4f} s: a state went non-finite", time=t)
    # a domain error: the controller class on the same state raises the same error
    bad = int(plan.IP[sk.H_BAD])
    arm, jnt = divmod(bad, plan.N)
    try:
        sysm.controller.compute(t, v(X[sk.X_Q]), v(X[sk.X_DQ]), v(X[sk.X_OBS]), v(XD[sk.X_OBS]),
                                v(X[sk.X_OBS + 1]), v(S[sk.S_HT]),
                                v(X[sk.X_CTRL + cs.CX_SURF]), plan.theta(),
                                v(X[sk.X_CTRL + cs.CX_G1]), v(X[sk.X_CTRL + cs.CX_G2]))
    except DomainError as exc:
        raise domain_to_simulation_error(exc, t) from None
    what = "QPPC transform" if code == sk.QPPC_DOMAIN else "sliding surface"
    raise SimulationError(f"t = {t:.4f} s: arm {arm + 1}, joint {jnt + 1}: the {what} left "
                          f"its domain", time=t, arm=arm, joint=jnt, quantity="E",
                          value=float(v(W[cs.CW_E])[arm, jnt]))
