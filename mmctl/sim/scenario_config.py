"""The section dataclasses of a scenario file: one frozen dataclass per plain TOML
section of the experiment itself ([simulation], [formation], [graph], [leader],
[initial], [disturbance], [feedforward]) and :class:`ComponentConfig`, the chosen
kind and parameter dataclass of a component section ([surface], [learner]).

Each checks in ``__post_init__`` what spans its own keys (the per-key checks are the
schema's, :mod:`mmctl.sim.schema`; those across sections are in
:mod:`mmctl.sim.scenario_checks`). The loader, :mod:`mmctl.sim.scenario`, builds them
from the parsed TOML into a :class:`~mmctl.sim.scenario.Scenario` (and they are
importable from there too); the components' parameter dataclasses
(``ObserverParams``, ``QPPCParams``, ...) and ``[plant]``'s
:class:`~mmctl.sim.plant.PlantConfig` live with their components.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ..errors import ScenarioError
from ..models.formation import GRAVITY_MODES

__all__ = [
    "SimulationConfig", "FormationConfig", "GraphConfig", "LeaderConfig", "InitialConfig",
    "DisturbanceConfig", "FeedforwardConfig", "ComponentConfig",
    "FEEDFORWARD_KINDS", "DISTURBANCE_SCALES", "INTEGRATORS", "DYNAMICS_BACKENDS",
]

FEEDFORWARD_KINDS = ("none", "gravity", "nonlinear", "inverse_dynamics")
#: [disturbance] scale: amplitude / bias in N·m, or fractions of each joint's effort limit
DISTURBANCE_SCALES = ("torque", "effort_limit")
INTEGRATORS = ("semi-implicit-euler", "rk4")
DYNAMICS_BACKENDS = ("auto", "combined", "batched")


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class SimulationConfig:
    """[simulation]: fixed step ``dt`` (s), logging period ``log_dt`` (s), horizon;
    ``log_arms``: the arms written to trajectory.npz ("default": all up to 64 arms, else
    16 spread from the first to the last; "all"; or a list of 1-based arms; metrics
    always cover every arm); ``dynamics``: the rigid-body backend ("auto": the combined
    Pinocchio model below 100 arms, the batched per-arm one from 100 on; "combined";
    "batched"); ``threads``: threads of the batched backend's Pinocchio calls."""
    duration: float = 350.0
    dt: float = 1e-3
    log_dt: float = 0.01
    integrator: str = "semi-implicit-euler"
    log_arms: str | tuple[int, ...] = "default"
    dynamics: str = "auto"
    threads: int = 1

    def __post_init__(self):
        la = self.log_arms
        if not (la in ("default", "all") or (isinstance(la, tuple) and la and all(
                isinstance(a, int) and not isinstance(a, bool) and a >= 1 for a in la))):
            raise ScenarioError(f"[simulation] log_arms = {la!r}: must be \"default\", \"all\" "
                                f"or a non-empty list of 1-based arm numbers")
        if self.dynamics not in DYNAMICS_BACKENDS:
            raise ScenarioError(f"[simulation] dynamics = {self.dynamics!r}: must be one of "
                                f"{', '.join(DYNAMICS_BACKENDS)}")
        if isinstance(self.threads, bool) or not isinstance(self.threads, int) or \
                not 1 <= self.threads <= 256:
            raise ScenarioError(f"[simulation] threads = {self.threads!r}: must be a whole "
                                f"number from 1 to 256")
        for name in ("duration", "dt", "log_dt"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v <= 0:
                raise ScenarioError(f"[simulation] {name} must be a number > 0, got {v!r}")
        if self.log_dt < self.dt:
            raise ScenarioError(f"[simulation] log_dt ({self.log_dt}) must be >= dt ({self.dt})")
        if self.dt > self.duration:
            raise ScenarioError(f"[simulation] dt ({self.dt}) exceeds duration ({self.duration})")
        if self.integrator not in INTEGRATORS:
            raise ScenarioError(f"[simulation] integrator must be one of {INTEGRATORS}, "
                                f"got {self.integrator!r}")

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))

    @property
    def log_every(self) -> int:
        return max(1, int(round(self.log_dt / self.dt)))


@dataclass(frozen=True)
class FormationConfig:
    """[formation]: arm specs (Table-2 name, URDF path or example-robot-data name),
    base poses ``[x, y, z, roll, pitch, yaw]`` (m, rad; default: a row along x),
    gravity mode and the paper's constant gravity vector, locked joints for
    example-robot-data arms (e.g. grippers)."""
    arms: tuple[str, ...] = ()
    base_poses: tuple[tuple[float, ...], ...] | None = None
    gravity: str = "paper"
    paper_gravity: tuple[float, ...] | None = None
    locked_joints: tuple[str, ...] = ()
    spacing: float | None = None

    def __post_init__(self):
        if not self.arms:
            raise ScenarioError("[formation] arms must list at least one arm")
        if self.gravity not in GRAVITY_MODES:
            raise ScenarioError(f"[formation] gravity must be one of {GRAVITY_MODES}, "
                                f"got {self.gravity!r}")
        if self.base_poses is not None:
            if len(self.base_poses) != len(self.arms):
                raise ScenarioError(f"[formation] base_poses has {len(self.base_poses)} entries "
                                    f"for {len(self.arms)} arms")
            for k, p in enumerate(self.base_poses):
                if len(p) != 6:
                    raise ScenarioError(f"[formation] base_poses[{k}] must be [x, y, z, roll, "
                                        f"pitch, yaw], got {list(p)!r}")


@dataclass(frozen=True)
class GraphConfig:
    """[graph]: ``edges = [[from, to], ...]`` (1-based followers; ``to`` receives from
    ``from``) and ``pinned`` (1-based followers that receive the leader)."""
    edges: tuple[tuple[int, int], ...] = ()
    pinned: tuple[int, ...] = ()


@dataclass(frozen=True)
class LeaderConfig:
    """[leader]: q_L(t) = amplitude * sin(omega t) + offset (Table 3), per joint.
    ``offset`` may also be derived from the (first) arm: ``"neutral"`` (its neutral
    configuration) or ``"mid_limits"`` (the middle of each joint's position limits;
    the neutral value where a joint is unbounded, or its limits span more than 2π)."""
    amplitude: tuple[float, ...] | float = (0.3, 0.3)
    omega: float = 0.08
    offset: tuple[float, ...] | float | str = (0.2, -0.2)


@dataclass(frozen=True)
class InitialConfig:
    """[initial]: per-joint initial states, the same for every follower (Table 3).
    ``q`` and ``qhat`` may also be ``"neutral"``, ``"mid_limits"`` (as the leader's
    offset) or ``"leader"`` (q_L(0)); ``q_error`` (default 0) is added to ``q``."""
    q: tuple[float, ...] | float | str = (2.0, 2.0)
    dq: tuple[float, ...] | float = (0.0, 0.0)
    qhat: tuple[float, ...] | float | str = (0.2, 0.2)
    v: tuple[float, ...] | float = (0.0, 0.0)
    h: tuple[float, ...] | float = (0.0, 0.0)
    q_error: tuple[float, ...] | float = 0.0


@dataclass(frozen=True)
class DisturbanceConfig:
    """[disturbance]: Γ_i = amplitude * sin(omega t + phase) + bias (Table 3: phase 0),
    per joint, from ``onset`` (s) on the arms listed in ``arms`` (1-based, or "all");
    ``phase`` in rad (one number for every arm and joint). ``scale``: ``"torque"``
    (amplitude and bias in N·m) or ``"effort_limit"`` (fractions of each joint's effort
    limit, ``ArmModel.effort_limit``)."""
    amplitude: tuple[float, ...] | float = (0.25, 0.25)
    omega: float = 3.0
    bias: tuple[float, ...] | float = (0.0, 0.0)
    onset: float = 0.0
    arms: str | tuple[int, ...] = "all"
    phase: float = 0.0
    scale: str = "torque"

    def __post_init__(self):
        if not isinstance(self.onset, (int, float)) or isinstance(self.onset, bool) \
                or not math.isfinite(self.onset) or self.onset < 0:
            raise ScenarioError(f"[disturbance] onset must be a number >= 0, got {self.onset!r}")
        if self.arms != "all" and not (isinstance(self.arms, tuple) and all(
                isinstance(a, int) and not isinstance(a, bool) and a >= 1 for a in self.arms)):
            raise ScenarioError(f"[disturbance] arms must be \"all\" or a list of 1-based arm "
                                f"indices, got {self.arms!r}")


@dataclass(frozen=True)
class FeedforwardConfig:
    """[feedforward]: model terms the controller adds to its command. ``none`` is the
    paper; ``gravity`` adds G(q); ``nonlinear`` adds C(q, q̇) q̇ + G(q), all from
    Pinocchio; ``inverse_dynamics`` is the computed-torque inner loop
    τ = M(q) u + C(q, q̇) q̇ + G(q), the stack designing u in acceleration units (R-6).
    ``scale`` multiplies the model term C q̇ + G / G (1.0 = exact model)."""
    kind: str = "none"
    scale: float = 1.0

    def __post_init__(self):
        if self.kind not in FEEDFORWARD_KINDS:
            raise ScenarioError(f"[feedforward] kind must be one of {FEEDFORWARD_KINDS}, "
                                f"got {self.kind!r}")


@dataclass(frozen=True)
class ComponentConfig:
    """A component chosen by ``kind`` with its validated parameter dataclass."""
    kind: str
    params: Any
    options: dict = field(default_factory=dict)
