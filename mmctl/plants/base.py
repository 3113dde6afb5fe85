"""The plant protocol: what a controller outside the simulator drives.

A plant holds the state (q, q̇) of a formation of n arms with N joints each and
advances it one fixed period ``dt`` at a time::

    plant.reset(q0, dq0)                 # (n, N) each; t = 0
    q, dq = plant.step(tau)              # tau: (n, N) commanded torques, held over the step

``tau`` is what the actuators are asked to apply (after the controller's effort
limits, before actuator faults). Faults and disturbances belong to the plant: at the
step's start time t the plant computes ``tau_applied = faults(tau, t)`` (each fault's
``apply(tau, t)`` in turn, paper eq. 4), adds the disturbance Γ(t) (eq. 1) and, in the
``"paper"`` gravity mode, the constant −G torque, and integrates over [t, t + dt] under
that held torque. Γ is applied by the engine: it is not part of ``tau_applied``
(:attr:`Plant.tau_applied` is the last step's faulted torque, Γ excluded).

Every plant (:class:`~mmctl.plants.PinocchioPlant`, :class:`~mmctl.plants.MujocoPlant`,
:class:`~mmctl.plants.DrakePlant`) takes the same construction arguments: the arms
(:class:`~mmctl.models.ArmModel` objects or specs for :func:`~mmctl.models.load_arm`),
base poses (``pin.SE3``), the gravity mode (``"paper" | "physical" | "none"``, as
:class:`~mmctl.models.Formation`), ``dt``, a list of faults and a disturbance callable
``disturbance(t) -> (n, N)``. docs/plants.md describes the protocol and each plant.
"""
from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..errors import MmctlError, ParameterError
from ..models import ArmModel, Formation, load_arm

__all__ = ["Plant", "MissingExtraError", "require", "load_arms", "one_line", "INTEGRATORS"]

INTEGRATORS = ("semi-implicit-euler", "rk4")


class MissingExtraError(MmctlError, ImportError):
    """An optional simulator (mujoco, drake) is not installed."""


def require(module: str, extra: str):
    """Import ``module`` or raise a one-line :class:`MissingExtraError` naming the extra."""
    import importlib
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(f"{module} is not installed: pip install 'mmctl[{extra}]'"
                                ) from None


def one_line(exc: Exception) -> str:
    """A simulator's error message on one line."""
    return " ".join(str(exc).split())


def load_arms(arms: Any) -> list[ArmModel]:
    """ArmModel objects from ArmModel objects or load_arm specs (a name or URDF path)."""
    if isinstance(arms, (ArmModel, str)):
        arms = [arms]
    return [a if isinstance(a, ArmModel) else load_arm(a) for a in arms]


class Plant(abc.ABC):
    """A formation's dynamics, stepped one period ``dt`` at a time (module docstring).

    Subclasses implement :meth:`_reset` and :meth:`_advance`; this base class owns the
    time, the shape checks, the faults and the disturbance, and the joint names.
    """

    def __init__(self, arms: Any, base_poses: Sequence[Any] | None = None, *,
                 gravity: str = "paper", paper_gravity: Any = (9.8, 9.8),
                 world_gravity: Any = None, dt: float = 0.001, faults: Sequence[Any] = (),
                 disturbance: Callable[[float], Any] | None = None,
                 integrator: str = "semi-implicit-euler"):
        name = type(self).__name__
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not np.isfinite(dt) \
                or dt <= 0:
            raise ParameterError(f"{name}: dt must be a finite number of seconds > 0, "
                                 f"got {dt!r}")
        if integrator not in INTEGRATORS:
            raise ParameterError(f"{name}: integrator must be one of {', '.join(INTEGRATORS)}"
                                 f", got {integrator!r}")
        for k, f in enumerate(faults):
            if not callable(getattr(f, "apply", None)):
                raise ParameterError(f"{name}: faults[{k}] has no apply(tau, t) method: {f!r}")
        if disturbance is not None and not callable(disturbance):
            raise ParameterError(f"{name}: disturbance must be callable(t) -> (n, N), "
                                 f"got {disturbance!r}")
        #: the combined Pinocchio model: checks the inputs, resolves the gravity mode
        #: (world_gravity, paper_gravity) and is the reference the others agree with
        self.formation = Formation(load_arms(arms), base_poses, gravity=gravity,
                                   paper_gravity=paper_gravity, world_gravity=world_gravity)
        self.arms = self.formation.arms
        self.base_poses = self.formation.base_poses
        self.gravity_mode = gravity
        self.integrator = integrator
        self.faults = list(faults)
        self.disturbance = disturbance
        self._dt = float(dt)
        self._shape = (self.formation.n, self.formation.dof)
        self._zeros = np.zeros(self._shape)
        #: the constant torque of the paper mode (−G), zeros in the other modes
        self.gravity_torque = (-np.asarray(self.formation.paper_gravity, dtype=float)
                               if gravity == "paper" else self._zeros.copy())
        self._t = self._t0 = 0.0
        self._k = 0
        self._ready = False
        self.tau_applied = self._zeros.copy()

    # ------------------------------------------------------------------ protocol
    @property
    def t(self) -> float:
        """Time of the current state (s): k dt after k steps since :meth:`reset`."""
        return self._t0 + self._k * self._dt

    @property
    def dt(self) -> float:
        return self._dt

    @property
    def n(self) -> int:
        return self._shape[0]

    @property
    def N(self) -> int:
        return self._shape[1]

    @property
    def joint_names(self) -> list[list[str]]:
        """Per arm, the names of its N joints as this plant orders them (no prefix)."""
        return [list(a.joint_names) for a in self.arms]

    def reset(self, q0: Any, dq0: Any, t: float = 0.0) -> None:
        """Set the state (q0, dq0), each (n, N), and the time t."""
        q0, dq0 = self._check(q0, "q0"), self._check(dq0, "dq0")
        self._t, self._k, self._t0 = float(t), 0, float(t)
        self.tau_applied = self._zeros.copy()
        self._reset(q0, dq0)
        self._ready = True

    def step(self, tau: Any) -> tuple[np.ndarray, np.ndarray]:
        """Advance one period dt under the held commanded torque ``tau`` (n, N); return
        the new (q, q̇), each (n, N) (fresh arrays)."""
        if not self._ready:
            raise ParameterError(f"{type(self).__name__}: step() before reset(q0, dq0)")
        tau = self._check(tau, "tau")
        t = self.t
        tau_a = tau
        for f in self.faults:
            tau_a = f.apply(tau_a, t)
        self.tau_applied = np.array(tau_a, dtype=float).reshape(self._shape)
        q, dq = self._advance(t, self.tau_applied)
        self._k += 1
        self._t = self._t0 + self._k * self._dt
        return q, dq

    def _urdf_options(self, dynamics: str, mass_error: Any, seed: int) -> np.random.Generator:
        """Check and keep the options of a plant built from the arms' URDF text (MuJoCo,
        Drake): ``dynamics`` (``urdf_prep.DYNAMICS``) and ``[plant] mass_error``; returns
        the generator of the inertial draws (one per arm, formation order)."""
        from .urdf_prep import DYNAMICS
        name = type(self).__name__
        if dynamics not in DYNAMICS:
            raise ParameterError(f"{name}: dynamics must be one of {', '.join(DYNAMICS)}, "
                                 f"got {dynamics!r}")
        if isinstance(mass_error, bool) or not isinstance(mass_error, (int, float)) \
                or not 0.0 <= mass_error < 1.0:
            raise ParameterError(f"{name}: mass_error must be a number >= 0 and < 1, "
                                 f"got {mass_error!r}")
        self.dynamics = dynamics
        #: [plant] mass_error on this plant: its URDF inertials perturbed (urdf_prep)
        self.mass_error = float(mass_error)
        return np.random.default_rng(seed)

    @property
    def supports_total(self) -> bool:
        """Whether the plant takes the engine's fast path (:meth:`step_total`): its
        simulator holds one total generalized force over the step (the subclass
        implements ``_advance_total``)."""
        return type(self)._advance_total is not Plant._advance_total

    def step_total(self, total: np.ndarray, q_out: np.ndarray, dq_out: np.ndarray) -> None:
        """The engine's fast path: advance one period under the total generalized force
        ``total`` (n N,) = τ_applied + Γ(t) (− G in the paper mode), already summed by
        the engine's compiled step (the same fault and disturbance kernels), and write
        the new q, q̇ into ``q_out``, ``dq_out`` (n N,). Same numbers as :meth:`step`
        for a plant that holds Γ(t) over the step (``supports_total``)."""
        if not self.supports_total:
            raise ParameterError(f"{type(self).__name__}: no step_total fast path (its "
                                 f"simulator does not hold one total force over a step); "
                                 f"use step(tau)")
        if not self._ready:
            raise ParameterError(f"{type(self).__name__}: step_total() before reset(q0, dq0)")
        self._advance_total(total, q_out, dq_out)
        self._k += 1
        self._t = self._t0 + self._k * self._dt

    def _advance_total(self, total, q_out, dq_out) -> None:
        """Integrate one period under ``total`` into ``q_out``, ``dq_out`` (the subclasses
        whose simulator holds one force over a step; see :attr:`supports_total`)."""

    def total_stepper(self, tau_applied: np.ndarray, hold: np.ndarray, q_out: np.ndarray,
                      dq_out: np.ndarray):
        """The engine's fast path as one closure ``advance()``: :meth:`step_total` under
        ``tau_applied + hold`` (both (n N,), read at each call), writing ``q_out``,
        ``dq_out``. Subclasses may return a leaner closure with the same effect."""
        total = np.empty_like(tau_applied)

        def advance() -> None:
            np.add(tau_applied, hold, out=total)
            self.step_total(total, q_out, dq_out)
        return advance

    @property
    def q(self) -> np.ndarray:
        return self.state()[0]

    @property
    def dq(self) -> np.ndarray:
        return self.state()[1]

    @abc.abstractmethod
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The current (q, q̇), each (n, N) (copies)."""

    @abc.abstractmethod
    def _reset(self, q0: np.ndarray, dq0: np.ndarray) -> None:
        """Load the state into the simulator."""

    @abc.abstractmethod
    def _advance(self, t: float, tau_applied: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Integrate [t, t + dt] under tau_applied + Γ + (−G paper); return (q, q̇)."""

    # ------------------------------------------------------------------ helpers
    def gamma(self, t: float) -> np.ndarray:
        """The disturbance Γ(t) (n, N) (zeros without one)."""
        if self.disturbance is None:
            return self._zeros
        g = np.asarray(self.disturbance(t), dtype=float)
        if g.shape != self._shape:
            raise ParameterError(f"{type(self).__name__}: disturbance({t:g}) has shape "
                                 f"{g.shape}, expected {self._shape}")
        return g

    def _check(self, x: Any, what: str) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.shape != self._shape:
            raise ParameterError(f"{type(self).__name__}: {what} must have shape "
                                 f"{self._shape} (arms, joints), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"{type(self).__name__}: {what} has a non-finite entry")
        return a

    def check_joint_names(self, expected: Any) -> None:
        """Raise a one-line ParameterError unless ``expected`` (per-arm lists, or one
        list for every arm) names this plant's joints in this plant's order."""
        exp = [list(e) for e in expected] if expected and not isinstance(expected[0], str) \
            else [list(expected)] * self.n
        have = self.joint_names
        if exp != have:
            raise ParameterError(f"{type(self).__name__}: joint names differ from the "
                                 f"controller's: plant {have}, controller {exp}")
