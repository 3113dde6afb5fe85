"""The formation's control law as an I/O system outside the simulator.

:class:`Controller` follows ros2_control's lifecycle in Python terms::

    ctrl = Controller(load_scenario("paper"))
    q0, dq0 = ctrl.initial_state()          # (n, N) each, from the scenario
    ctrl.reset(q0, dq0, t=0.0)
    tau = ctrl.update(t, q, dq)             # once per period ctrl.dt; (n, N) torques
    ctrl.state                              # read-only named view
    snap = ctrl.snapshot(); ctrl.restore(snap)

It holds everything of the closed loop except the plant: the leader, the dynamic
distributed observer (eqs. 6-8), QPPC (eqs. 13-19), the sliding surface, the critic
basis and learner (eqs. 31-35), the adaptive fault compensation (eqs. 37-42), the
feed-forward from its own nominal model (Pinocchio), the effort limits and the
disturbance observer. Actuator faults and the disturbance Γ(t) belong to the plant.

``update`` is one call into the compiled kernels the engine runs
(:func:`mmctl.sim.controller_kernels.controller_update`: the same
``control_output`` / ``control_advance`` as :func:`mmctl.sim.kernels.formation_step`;
its fixed arrays passed as one table, :mod:`mmctl.sim.packed`), after one Pinocchio
call for M⁻¹(q) of the nominal model (eq. 3's Ht: ``computeMinverse(q)`` on the
combined model, the M⁻¹ columns alone on the batched one, the same numbers as the
engine's ABA + M⁻¹ pair) and, for the state-dependent feed-forward kinds, one for G(q)
or C(q, q̇) q̇ + G(q). A loop of
``update`` and an exact plant integration therefore gives ``simulate``'s numbers
(``tests/test_io_controller.py``). With ``[sensors]`` the controller sees only what it
is given: ``sen = ctrl.sensors(); qm, dqm = sen.measure(k, q, dq); ctrl.update(t, qm,
dqm)`` over a plant at the true state gives ``simulate``'s run with the section, whose
controller evaluates its model (M⁻¹, the feed-forward) at the measured q_m, q̇_m too
(``tests/test_sensors.py``).

Time. Period k is at t = t0 + (k − k0) dt on the grid of ``reset``'s t0; ``update`` takes
a t within half a period of the next grid point and uses the grid time. With
``allow_skips=True`` a t that is m > 1 periods after the last update is accepted: the
missed m − 1 periods hold the last command (the plant saw it) and the controller's
integrators run on over them with the rates of the last period (a zero-order hold of
the controller's own dynamics); ``state.skipped`` counts them.
"""
from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from .._jit import entry_point
from ..control import step_kernels as cs
from ..errors import DomainError, ParameterError, SimulationError
from . import layout as L
from .controller_kernels import control_advance
from .packed import CONTROLLER_SPEC, controller_update_packed, table
from .plan import Plan
from .scenario import Scenario
from .stops import raise_step_error
from .system import System, stacked_minv

__all__ = ["Controller", "ControllerState"]

#: H_STEPS of a controller: no last step (the saturated-time count runs every period)
_NO_LAST_STEP = 2 ** 62
_F64 = np.dtype(np.float64)


@dataclass(frozen=True)
class ControllerState:
    """A read-only snapshot of the controller's named state after the last update.

    Per-joint arrays are (n, N) copies; ``theta`` is (n, N, K') (the learner's
    weights); ``leader_q``/``leader_dq`` are (N,), the leader's q_L and v_0 at the last
    update; ``surface`` the sliding surface's integral state; ``dob_z`` the disturbance
    observer's z (zeros when it is off); ``envelope`` the QPPC bound on |E| and
    ``beta`` its β(t); ``status`` "ready" (reset, no update yet), "ok" or the message
    of the error that stopped it; ``k`` the period of the last update, ``t`` its time,
    ``skipped`` the periods missed under ``allow_skips``, ``saturated_s`` the seconds
    each joint spent at its effort limit."""
    t: float
    k: int
    status: str
    leader_q: np.ndarray
    leader_dq: np.ndarray
    qhat: np.ndarray
    v: np.ndarray
    h: np.ndarray
    surface: np.ndarray
    theta: np.ndarray
    gamma1: np.ndarray
    gamma2: np.ndarray
    dob_z: np.ndarray
    sigma: np.ndarray
    E: np.ndarray
    tau: np.ndarray
    envelope: float
    beta: float
    skipped: int
    saturated_s: np.ndarray


class Controller:
    """The formation controller of a scenario as an I/O system (see the module doc).

    ``Controller(scenario, allow_skips=False)``; ``Controller.from_system(system)``
    reuses a built :class:`~mmctl.sim.system.System` (its nominal model, graph and
    components). ``n`` arms, ``N`` joints each, period ``dt``; ``joint_names`` (n, N)."""

    def __init__(self, scenario: Scenario, *, allow_skips: bool = False,
                 system: System | None = None):
        if not isinstance(scenario, Scenario):
            raise ParameterError(f"Controller: expected a Scenario (mmctl.load_scenario), "
                                 f"got {type(scenario).__name__}")
        self.scenario = scenario
        self.system = system if system is not None else System(scenario)
        self.allow_skips = bool(allow_skips)
        sysm = self.system
        self.n, self.N = sysm.n, sysm.N
        self.dt = float(scenario.simulation.dt)
        self.joint_names = [[str(nm) for nm in a.joint_names] for a in sysm.dynamics.arms]
        self._fingerprint = hashlib.sha256(repr(scenario).encode()).hexdigest()[:16]
        self._jit_s = 0.0
        self._plan: Plan | None = None
        q0, dq0 = self.initial_state()
        self.reset(q0, dq0, t=0.0)

    @classmethod
    def from_system(cls, system: System, *, allow_skips: bool = False) -> "Controller":
        return cls(system.scenario, allow_skips=allow_skips, system=system)

    # ------------------------------------------------------------------ lifecycle
    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The plant's q(0), q̇(0) of the scenario's ``[initial]``, (n, N) each."""
        st = self.system.initial_state()
        return (np.array(st["q"], dtype=float).reshape(self.n, self.N),
                np.array(st["dq"], dtype=float).reshape(self.n, self.N))

    def reset(self, q0, dq0, t: float = 0.0) -> None:
        """Start over at time ``t`` (the grid origin) from the measured q0, q̇0: the
        observer, surface, learner and compensator states from the scenario, the
        learner's window and replay stack emptied, the disturbance observer's z from
        q̇0. Refuses (nothing changed) a state outside the QPPC domain at t."""
        q0 = self._measurement("reset", "q0", q0)
        dq0 = self._measurement("reset", "dq0", dq0)
        t = _finite_time("reset", t)
        k0 = int(round(t / self.dt))
        if abs(t - k0 * self.dt) > 1e-9 * max(1.0, abs(t)):
            raise ParameterError(f"Controller.reset: t = {t!r} s is not a multiple of the "
                                 f"period dt = {self.dt:g} s")
        sysm = self.system
        st = sysm.initial_state()
        qhat0 = np.asarray(st["qhat"], dtype=float).reshape(self.n, self.N)
        if sysm.controller.surface.uses_qppc:
            try:        # the QPPC domain at t: |arctan(q0 - qhat0)| < pi beta(t) / 2
                sysm.qppc.transform(q0 - qhat0, np.zeros_like(q0), k0 * self.dt)
            except DomainError as exc:
                raise ParameterError(f"Controller.reset: the initial state is outside the "
                                     f"QPPC domain: arm {exc.arm + 1}, joint {exc.joint + 1}: "
                                     f"{exc}") from None
        learner = sysm.controller.learner
        if hasattr(learner, "reset"):
            learner.reset()
        plan = Plan(sysm, 0, np.zeros(0, dtype=np.int64))
        plan.IP[L.H_STEPS] = _NO_LAST_STEP
        plan.X[L.X_Q] = q0.reshape(-1)
        plan.X[L.X_DQ] = dq0.reshape(-1)
        plan.X[L.X_DOB] = sysm.dob.initial_state(plan.X[L.X_DQ])
        self._plan = plan
        self._info = np.zeros(L.I_LEADER + 4 * self.N)
        self._tau = np.zeros((self.n, self.N))
        self._k0 = k0
        self._k = k0 - 1                         # the next update is period k0
        self._skipped = 0
        self._status = "ready"
        self._shape = (self.n, self.N)
        self._tau_c = plan.S[L.S_TAUC].reshape(self.n, self.N)     # the command (a view)
        # M⁻¹(q) alone (computeMinverse(q) / the M⁻¹ columns): the same numbers as the
        # engine's ABA + M⁻¹ pair (tests/test_packed.py), at the measured q
        self._minv = stacked_minv(sysm.dynamics)
        ff = sysm.feedforward
        self._ff_dynamic = plan.ff_dynamic
        self._ff = ff
        self._bind()

    def _bind(self) -> None:
        p = self._plan
        m = self.n * self.N
        Minv0 = np.zeros((m, m) if self.system.formation is not None else (m, self.N))
        # the fixed arrays in one table argument; _keep holds them (reset rebinds all)
        self._tbl, self._keep = table((p.P, p.IP, p.X, p.XD, p.S, p.W, p.TH, p.ring, p.wd,
                                       p.ist, p.fst, p.NBR, self._info), CONTROLLER_SPEC)
        args = (0, self._tbl, Minv0, np.zeros(m), np.zeros(m))
        self._update, s1 = entry_point(controller_update_packed, args)
        self._advance, s2 = entry_point(control_advance, (p.P, p.IP, p.X, p.XD, p.S, p.TH))
        self._jit_s += s1 + s2

    def update(self, t: float, q, dq) -> np.ndarray:
        """The torques (n, N) the actuators are asked to apply over the period starting
        at ``t``, from the measured q, q̇ (n, N). Raises ParameterError (nothing changed)
        on a wrong shape, a non-finite measurement or a t that is not the next period;
        SimulationError when the control law leaves its domain or goes non-finite (the
        controller then needs a ``reset``)."""
        if self._status not in ("ready", "ok"):
            raise SimulationError(f"Controller.update: the controller stopped ({self._status}); "
                                  f"call reset() first")
        shape = self._shape
        if type(q) is np.ndarray and type(dq) is np.ndarray and q.dtype is _F64 \
                and dq.dtype is _F64 and q.shape == shape and dq.shape == shape \
                and q.flags.c_contiguous and dq.flags.c_contiguous:     # the common case
            qf = q.reshape(-1)
            dqf = dq.reshape(-1)
        else:
            qf = self._flat("q", q)
            dqf = self._flat("dq", dq)
        k = self._k + 1
        dt = self.dt
        try:
            on_time = abs(t - k * dt) <= 0.5 * dt       # False for NaN
        except TypeError:                               # not a number: refused below
            on_time = False
        if not on_time or isinstance(t, bool):
            k = self._next_period(t)
        Minv = self._minv(qf)
        if self._ff_dynamic:
            self._plan.S[L.S_FF] = self._ff.torque(self.system.dynamics, qf.reshape(self._shape),
                                                   dqf.reshape(self._shape)).reshape(-1)
        code = self._update(k, self._tbl, Minv, qf, dqf)
        if code:
            self._stop(code, k)
        self._k = k
        self._status = "ok"
        tau = self._tau_c.copy()
        self._tau = tau
        return tau

    def sensors(self, offset: int = 0):
        """A fresh :class:`~mmctl.sim.network.Sensors` for the scenario's ``[sensors]``
        (None without the section): ``qm, dqm = sensors.measure(k, q, dq)`` at step k
        (k = 0, 1, ... from the reset), then ``update(t, qm, dqm)``, reproduces
        ``simulate``'s run with the section (the same seeded draws). ``offset``: the flat
        index of this controller's first joint in a larger formation (its draws' key)."""
        from .network import Sensors
        cfg = self.scenario.sensors
        if cfg is None:
            return None
        return Sensors(cfg, self.dt, self.n * self.N, offset=offset)

    def agents(self) -> list:
        """One :class:`~mmctl.sim.agents.AgentController` per follower: this law run as
        one controller per arm, exchanging observer messages over the graph
        (:mod:`mmctl.sim.agents`)."""
        from .agents import agent_controllers
        return agent_controllers(self)

    # ------------------------------------------------------------------ checkpoints
    def snapshot(self) -> dict:
        """Everything ``restore`` needs to roll the controller back to now (copies)."""
        p = self._plan
        arrays = {name: getattr(p, name).copy() for name in _STATE_ARRAYS}
        return {"fingerprint": self._fingerprint, "arrays": arrays,
                "info": self._info.copy(), "tau": self._tau.copy(), "k": self._k,
                "k0": self._k0, "skipped": self._skipped, "status": self._status}

    def restore(self, snap: dict) -> None:
        """Roll back to a :meth:`snapshot` of this scenario's controller (refuses, with
        nothing changed, a snapshot of another scenario or a malformed one)."""
        if not isinstance(snap, dict) or "fingerprint" not in snap or "arrays" not in snap:
            raise ParameterError("Controller.restore: not a Controller.snapshot() dict")
        if snap["fingerprint"] != self._fingerprint:
            raise ParameterError(f"Controller.restore: the snapshot is of another scenario "
                                 f"(fingerprint {snap['fingerprint']}, this controller's "
                                 f"{self._fingerprint})")
        p = self._plan
        for name in _STATE_ARRAYS:
            src = snap["arrays"][name]
            dst = getattr(p, name)
            if src.shape != dst.shape:
                raise ParameterError(f"Controller.restore: array {name} has shape {src.shape}, "
                                     f"expected {dst.shape}")
        for name in _STATE_ARRAYS:              # in place: the learner shares its window
            getattr(p, name)[...] = snap["arrays"][name]
        self._info[...] = snap["info"]
        self._tau = snap["tau"].copy()
        self._k, self._k0 = int(snap["k"]), int(snap["k0"])
        self._skipped, self._status = int(snap["skipped"]), str(snap["status"])

    # ------------------------------------------------------------------ views
    @property
    def state(self) -> ControllerState:
        p = self._plan
        n, N = self.n, self.N
        X, W, S = p.X, p.W, p.S
        nn = p.nn
        KW = p.KW
        ld = self._info[L.I_LEADER:L.I_LEADER + 4 * N].reshape(4, N)
        return ControllerState(
            t=self._k * self.dt if self._k >= self._k0 else self._k0 * self.dt, k=self._k,
            status=self._status, leader_q=ld[0].copy(), leader_dq=ld[1].copy(),
            qhat=nn(X[L.X_OBS]).copy(), v=nn(X[L.X_OBS + 1]).copy(),
            h=nn(X[L.X_OBS + 2]).copy(), surface=nn(X[L.X_CTRL + cs.CX_SURF]).copy(),
            theta=p.TH[cs.TH_THETA, :, :KW].reshape(n, N, KW).copy(),
            gamma1=nn(X[L.X_CTRL + cs.CX_G1]).copy(), gamma2=nn(X[L.X_CTRL + cs.CX_G2]).copy(),
            dob_z=nn(X[L.X_DOB]).copy(), sigma=nn(W[cs.CW_SIGMA]).copy(),
            E=nn(W[cs.CW_E]).copy(), tau=self._tau.copy(),
            envelope=float(self._info[L.I_ENV]), beta=float(self._info[L.I_BETA]),
            skipped=self._skipped, saturated_s=nn(S[L.S_TSAT]).copy())

    @property
    def t(self) -> float:
        """The time of the last update (the reset time before the first)."""
        return self.state.t

    def __repr__(self) -> str:
        return (f"Controller(scenario={self.scenario.name!r}, n={self.n}, N={self.N}, "
                f"dt={self.dt:g}, k={self._k}, status={self._status!r})")

    # ------------------------------------------------------------------ internals
    def _flat(self, name: str, a) -> np.ndarray:
        """A measurement as the kernel's flat contiguous float64 (m,) (finiteness is
        checked in the kernel, naming the arm and joint)."""
        if type(a) is not np.ndarray or a.dtype != np.float64 or not a.flags.c_contiguous:
            a = np.ascontiguousarray(_real(f"Controller.update: {name}", a))
        if a.shape != self._shape:
            raise ParameterError(f"Controller.update: {name} must have shape ({self.n}, "
                                 f"{self.N}) (arms, joints), got {a.shape}")
        return a.reshape(-1)

    def _measurement(self, where: str, name: str, a) -> np.ndarray:
        a = np.array(_real(f"Controller.{where}: {name}", a), dtype=float)
        if a.shape != (self.n, self.N):
            raise ParameterError(f"Controller.{where}: {name} must have shape ({self.n}, "
                                 f"{self.N}) (arms, joints), got {a.shape}")
        bad = np.argwhere(~np.isfinite(a))
        if bad.size:
            i, j = (int(x) for x in bad[0])
            raise ParameterError(f"Controller.{where}: {name}[arm {i + 1}, joint {j + 1}] = "
                                 f"{a[i, j]!r} is not finite")
        return a

    def _next_period(self, t) -> int:
        """The period of an update at ``t`` that is not the next one: refused, or (with
        ``allow_skips``) the missed periods held."""
        t = _finite_time("update", t)
        k = self._k + 1
        dt = self.dt
        expected = k * dt
        m = int(math.floor((t - expected) / dt + 0.5))
        if not self.allow_skips or m < 1 or abs(t - (k + m) * dt) > 0.5 * dt:
            last = "reset" if self._k < self._k0 else f"the last update at {self._k * dt:.6g} s"
            raise ParameterError(
                f"Controller.update: t = {t!r} s is not the next period: expected "
                f"{expected:.6g} s ± {0.5 * dt:g} s (one period dt = {dt:g} s after {last})"
                + ("" if self.allow_skips else "; Controller(..., allow_skips=True) accepts "
                   "missed periods"))
        if self._k < self._k0:
            raise ParameterError("Controller.update: the first update after reset must be at "
                                 f"the reset time {self._k0 * dt:.6g} s, got {t!r} s")
        p = self._plan
        for _ in range(m):              # hold: the controller's integrators run on
            self._advance(p.P, p.IP, p.X, p.XD, p.S, p.TH)
        self._skipped += m
        self._k += m
        return k + m

    def _stop(self, code: int, k: int) -> None:
        p = self._plan
        t = k * self.dt
        if code == L.BAD_INPUT:
            bad = int(p.IP[L.H_BAD])
            name = "q" if bad < self.n * self.N else "dq"
            arm, jnt = divmod(bad % (self.n * self.N), self.N)
            raise ParameterError(f"Controller.update at t = {t:.6g} s: {name}[arm {arm + 1}, "
                                 f"joint {jnt + 1}] is not finite")
        try:
            raise_step_error(_PlanForStop(p, self.system), code, k)
        except SimulationError as exc:
            self._status = str(exc)
            raise


#: the controller's arrays a snapshot copies (the learner's window included)
_STATE_ARRAYS = ("X", "XD", "S", "W", "TH", "ring", "wd", "ist", "fst", "IP", "NBR")


class _PlanForStop:
    """The plan as :func:`mmctl.sim.stops.raise_step_error` reads it."""

    def __init__(self, plan: Plan, sysm: System):
        self.__dict__.update(plan.__dict__)
        self.sysm = sysm

    def nn(self, a):
        return a.reshape(self.n, self.N)

    def theta(self):
        return self.TH[cs.TH_THETA, :, :self.KW].reshape(self.n, self.N, self.KW)


def _real(what: str, a) -> np.ndarray:
    arr = np.asarray(a)
    if arr.dtype.kind not in "fiu" or arr.dtype == np.bool_:
        raise ParameterError(f"{what} must be real numbers, got dtype {arr.dtype}")
    return arr.astype(np.float64, copy=False)


def _finite_time(where: str, t) -> float:
    if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)):
        raise ParameterError(f"Controller.{where}: t must be a number of seconds, got {t!r}")
    t = float(t)
    if not math.isfinite(t):
        raise ParameterError(f"Controller.{where}: t = {t!r} is not finite")
    return t
