"""The section dataclasses of a scenario file: one frozen dataclass per plain TOML
section of the experiment itself ([simulation], [formation], [graph], [leader],
[initial], [disturbance], [feedforward]) and :class:`ComponentConfig`, the chosen
kind and parameter dataclass of a component section ([surface], [learner]).

Every section declares each key once (:mod:`mmctl._params`: default, check, unit,
one-line doc; [formation] and [graph] with the list checks ``Names``, ``Poses`` and
``Pairs``), from which the schema's check and message, the resolved-scenario dump and
the key tables of ``docs/scenarios.md`` come; ``check_together`` holds what spans
their own keys (those across sections, and what needs the arms or the file system,
are in :mod:`mmctl.sim.scenario_checks`). The loader, :mod:`mmctl.sim.scenario`,
builds them from the parsed TOML into a :class:`~mmctl.sim.scenario.Scenario` (and
they are importable from there too); the components' parameter dataclasses
(``ObserverParams``, ``QPPCParams``, ...) and ``[plant]``'s
:class:`~mmctl.sim.plant.PlantConfig` live with their components.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .._checks import MAX_ARMS, MAX_EDGES
from .._params import (Names, OneOf, Pairs, Params, Poses, Range, Selection, Vector,
                       nonnegative, param, positive)
from ..control.feedforward import FEEDFORWARD_KINDS
from ..errors import ScenarioError
from ..models.formation import GRAVITY_MODES
from .schema import toml_repr

__all__ = [
    "SimulationConfig", "FormationConfig", "GraphConfig", "LeaderConfig", "InitialConfig",
    "DisturbanceConfig", "FeedforwardConfig", "ComponentConfig",
    "FEEDFORWARD_KINDS", "DISTURBANCE_SCALES", "INTEGRATORS", "DYNAMICS_BACKENDS",
]

#: [disturbance] scale: amplitude / bias in N·m, or fractions of each joint's effort limit
DISTURBANCE_SCALES = ("torque", "effort_limit")
INTEGRATORS = ("semi-implicit-euler", "rk4")
DYNAMICS_BACKENDS = ("auto", "combined", "batched")
#: the words a per-joint vector may be instead of numbers (derived from the arm)
ARM_WORDS = ("neutral", "mid_limits")


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class SimulationConfig(Params):
    """[simulation]: fixed step ``dt`` (s), logging period ``log_dt`` (s), horizon;
    ``log_arms``: the arms written to trajectory.npz ("default": all up to 64 arms, else
    16 spread from the first to the last; "all"; or a list of 1-based arms; metrics
    always cover every arm); ``dynamics``: the rigid-body backend ("auto": the combined
    Pinocchio model below 100 arms, the batched per-arm one from 100 on; "combined";
    "batched"); ``threads``: threads of the batched backend's Pinocchio calls."""
    duration: float = param(350.0, check=positive, unit="s", doc="the simulated horizon")
    dt: float = param(1e-3, check=positive, unit="s", doc="the fixed step of the engine "
                      "and the controller's sampling period")
    log_dt: float = param(0.01, check=positive, unit="s",
                          doc="the logging period of trajectory.npz (>= dt)")
    integrator: str = param("semi-implicit-euler", check=OneOf(INTEGRATORS),
                            doc="the plant's integrator (the controller's states: explicit "
                                "Euler)")
    log_arms: str | tuple[int, ...] = param(
        "default", check=Selection("arm", words=("default", "all")),
        doc="the arms logged (\"default\": all up to 64 arms, else 16 spread); the "
            "metrics cover every arm")
    dynamics: str = param("auto", check=OneOf(DYNAMICS_BACKENDS),
                          doc="the rigid-body backend (\"auto\": combined below 100 arms, "
                              "batched from 100)")
    threads: int = param(1, check=Range(1, 256), doc="threads of the batched backend's "
                         "Pinocchio calls")

    def check_together(self) -> None:
        if self.log_dt < self.dt:
            raise ScenarioError(f"[simulation] log_dt ({self.log_dt}) must be >= dt ({self.dt})")
        if self.dt > self.duration:
            raise ScenarioError(f"[simulation] dt ({self.dt}) exceeds duration ({self.duration})")

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))

    @property
    def log_every(self) -> int:
        return max(1, int(round(self.log_dt / self.dt)))


@dataclass(frozen=True)
class FormationConfig(Params):
    """[formation]: arm specs (Table-2 name, URDF path or example-robot-data name),
    base poses ``[x, y, z, roll, pitch, yaw]`` (m, rad; default: a row along x),
    gravity mode and the paper's constant gravity vector, locked joints for
    example-robot-data arms (e.g. grippers). Whether an arm spec names a known arm or
    an existing file is checked at load (:func:`mmctl.sim.scenario_checks.check_arms`)."""
    arms: tuple[str, ...] = param(
        (), check=Names("arm", "Table-2 names, URDF paths, robot names", min_len=1,
                        max_len=MAX_ARMS), required=True,
        doc="the followers' arms, one entry each: Table-2 names (\"R-1\"), URDF paths, or "
            "example-robot-data names (\"ur5\", \"panda\")")
    base_poses: tuple[tuple[float, ...], ...] | None = param(
        None, check=Poses(max_len=MAX_ARMS), unit="m, rad",
        doc="one base pose per arm (unset: a row along x, spacing apart)")
    gravity: str = param("paper", check=OneOf(GRAVITY_MODES),
                         doc="\"paper\": the constant vector paper_gravity; \"physical\": G(q) "
                             "from the model; \"none\" (A-2)")
    paper_gravity: tuple[float, ...] | None = param(
        None, check=Vector(scalar=False), unit="N·m",
        doc="G of Table 3, the constant joint torque of gravity = \"paper\" (unset: "
            "[9.8, 9.8])")
    locked_joints: tuple[str, ...] = param(
        (), check=Names("joint"), doc="joints locked at 0 (e.g. grippers): the Pinocchio "
                                      "reduced model")
    spacing: float | None = param(None, check=positive, unit="m",
                                  doc="the spacing of the default base row (unset: 1.25 × "
                                      "the largest reach)")

    def check_together(self) -> None:
        if self.base_poses is not None and len(self.base_poses) != len(self.arms):
            raise ScenarioError(f"[formation] base_poses = {toml_repr(self.base_poses)}: one "
                                f"pose per arm: has {len(self.base_poses)} poses, [formation] "
                                f"arms lists {len(self.arms)}")


@dataclass(frozen=True)
class GraphConfig(Params):
    """[graph]: ``edges = [[from, to], ...]`` (1-based followers; ``to`` receives from
    ``from``) and ``pinned`` (1-based followers that receive the leader). That every
    number is a follower of [formation] arms and that the leader reaches every
    follower is checked at load (:func:`mmctl.sim.scenario_checks.check_cross`)."""
    edges: tuple[tuple[int, int], ...] = param(
        (), check=Pairs("follower", max_len=MAX_EDGES),
        doc="[from, to]: follower to receives from follower from (each pair once, "
            "from ≠ to)")
    pinned: tuple[int, ...] = param(
        (), check=Selection("follower", words=()), required=True,
        doc="the followers that receive the leader; the leader must reach every follower")


@dataclass(frozen=True)
class LeaderConfig(Params):
    """[leader]: q_L(t) = amplitude * sin(omega t) + offset (Table 3), per joint.
    ``offset`` may also be derived from the (first) arm: ``"neutral"`` (its neutral
    configuration) or ``"mid_limits"`` (the middle of each joint's position limits;
    the neutral value where a joint is unbounded, or its limits span more than 2π)."""
    amplitude: tuple[float, ...] | float = param((0.3, 0.3), check=Vector(), unit="rad",
                                                 doc="A of q_L = A sin(ω t) + c (Table 3)")
    omega: float = param(0.08, check=nonnegative, unit="rad/s", doc="ω of q_L (Table 3)")
    offset: tuple[float, ...] | float | str = param(
        (0.2, -0.2), check=Vector(words=ARM_WORDS), unit="rad",
        doc="c of q_L (Table 3), or derived from the first arm")


@dataclass(frozen=True)
class InitialConfig(Params):
    """[initial]: per-joint initial states, the same for every follower (Table 3).
    ``q`` and ``qhat`` may also be ``"neutral"``, ``"mid_limits"`` (as the leader's
    offset) or ``"leader"`` (q_L(0)); ``q_error`` (default 0) is added to ``q``."""
    q: tuple[float, ...] | float | str = param(
        (2.0, 2.0), check=Vector(words=ARM_WORDS + ("leader",)), unit="rad",
        doc="the joints' q(0) (Table 3), or derived from the arm or q_L(0)")
    dq: tuple[float, ...] | float = param((0.0, 0.0), check=Vector(), unit="rad/s",
                                          doc="the joints' q̇(0)")
    qhat: tuple[float, ...] | float | str = param(
        (0.2, 0.2), check=Vector(words=ARM_WORDS + ("leader",)), unit="rad",
        doc="the observer's q̂(0) (eq. 6)")
    v: tuple[float, ...] | float = param((0.0, 0.0), check=Vector(), unit="rad/s",
                                         doc="the observer's v(0) (eq. 7)")
    h: tuple[float, ...] | float = param((0.0, 0.0), check=Vector(),
                                         doc="the observer's h(0) (eq. 8)")
    q_error: tuple[float, ...] | float = param(0.0, check=Vector(), unit="rad",
                                               doc="added to q(0)")


@dataclass(frozen=True)
class DisturbanceConfig(Params):
    """[disturbance]: Γ_i = amplitude * sin(omega t + phase) + bias (Table 3: phase 0),
    per joint, from ``onset`` (s) on the arms listed in ``arms`` (1-based, or "all");
    ``phase`` in rad (one number for every arm and joint). ``scale``: ``"torque"``
    (amplitude and bias in N·m) or ``"effort_limit"`` (fractions of each joint's effort
    limit, ``ArmModel.effort_limit``)."""
    amplitude: tuple[float, ...] | float = param((0.25, 0.25), check=Vector(), unit="N·m",
                                                 doc="the amplitude of Γ (eq. 1, Table 3)")
    omega: float = param(3.0, unit="rad/s", doc="the angular frequency of Γ")
    bias: tuple[float, ...] | float = param((0.0, 0.0), check=Vector(), unit="N·m",
                                            doc="the constant part of Γ")
    onset: float = param(0.0, check=nonnegative, unit="s", doc="Γ = 0 before this time")
    arms: str | tuple[int, ...] = param("all", check=Selection("arm"),
                                        doc="the arms Γ acts on")
    phase: float = param(0.0, unit="rad", doc="the phase of the sine (Table 3: 0)")
    scale: str = param("torque", check=OneOf(DISTURBANCE_SCALES),
                       doc="amplitude and bias in N·m, or fractions of each joint's effort "
                           "limit")


@dataclass(frozen=True)
class FeedforwardConfig(Params):
    """[feedforward]: model terms the controller adds to its command. ``none`` is the
    paper; ``gravity`` adds G(q); ``nonlinear`` adds C(q, q̇) q̇ + G(q), all from
    Pinocchio; ``inverse_dynamics`` is the computed-torque inner loop
    τ = M(q) u + C(q, q̇) q̇ + G(q), the stack designing u in acceleration units (R-6).
    ``scale`` multiplies the model term C q̇ + G / G (1.0 = exact model)."""
    kind: str = param("none", check=OneOf(FEEDFORWARD_KINDS),
                      doc="the model term added: none (the paper), G, C q̇ + G (R-1), or "
                          "the computed-torque loop (R-6)")
    scale: float = param(1.0, check=nonnegative, doc="times the model term (1: the exact "
                         "model)")


@dataclass(frozen=True)
class ComponentConfig:
    """A component chosen by ``kind`` with its validated parameter dataclass."""
    kind: str
    params: Any
    options: dict = field(default_factory=dict)
