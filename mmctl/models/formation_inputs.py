"""The inputs of a formation's dynamics, checked once for every backend.

``Formation`` (the combined model) and ``ArmBatch`` (batched per model group) take the
same inputs: arms with the same joint count, base poses, a gravity mode (assumption A-2
of docs/equations.md), the paper's constant G and a world gravity vector.
:func:`check_formation_inputs` validates them and returns them normalised; its errors
are one-line :class:`mmctl.errors.ParameterError` naming the owner (``"ArmBatch"``,
``"Formation"``), the parameter, the value and 1-based arm numbers.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .. import _checks
from ..errors import ParameterError
from .robot import ArmModel

__all__ = ["FormationInputs", "check_formation_inputs", "as_se3", "as_state",
           "FORMATION_GRAVITY_MODES"]

FORMATION_GRAVITY_MODES = ("paper", "physical", "none")


@dataclass(frozen=True)
class FormationInputs:
    """Checked inputs: ``paper_gravity`` (n, N) (zeros outside the paper mode when its
    shape does not fit), ``world_gravity`` (3,) (zeros outside the physical mode)."""
    arms: list[ArmModel]
    base_poses: list[pin.SE3]
    gravity: str
    paper_gravity: np.ndarray
    world_gravity: np.ndarray

    @property
    def n(self) -> int:
        return len(self.arms)

    @property
    def dof(self) -> int:
        return self.arms[0].nv


def as_se3(pose: Any, k: int, owner: str = "Formation") -> pin.SE3:
    """A copy of base pose k (a ``pin.SE3`` or a 4x4 homogeneous matrix), checked rigid."""
    if isinstance(pose, pin.SE3):
        return pin.SE3(pose)
    T = np.asarray(pose, dtype=float)
    where = f"{owner}.base_poses[{k}] (arm {k + 1})"
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ParameterError(f"{where} must be a pin.SE3 or a finite 4x4 homogeneous "
                             f"matrix, got shape {T.shape}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) <= 0 \
            or not np.allclose(T[3], [0, 0, 0, 1]):
        raise ParameterError(f"{where} is not a rigid transform (rotation not orthonormal "
                             f"or last row not [0 0 0 1])")
    return pin.SE3(R.copy(), T[:3, 3].copy())


def as_state(owner: str, name: str, x: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``x`` as a float array of the given (n, N) shape, or a one-line ParameterError."""
    a = np.asarray(x, dtype=float)
    if a.shape != shape:
        raise ParameterError(f"{owner}: {name} must have shape {shape}, got {a.shape}")
    return a


def check_formation_inputs(owner: str, arms: Sequence[ArmModel] | ArmModel,
                           base_poses: Sequence[Any] | None, gravity: str,
                           paper_gravity: Any, world_gravity: Any) -> FormationInputs:
    """Validate and normalise a formation's inputs (see the module docstring)."""
    arms = [arms] if isinstance(arms, ArmModel) else list(arms)
    if not arms:
        raise ParameterError(f"{owner}.arms must hold at least one ArmModel, got []")
    for k, arm in enumerate(arms):
        if not isinstance(arm, ArmModel):
            raise ParameterError(f"{owner}.arms[{k}] (arm {k + 1}) must be an ArmModel, "
                                 f"got {type(arm).__name__}")
    N = arms[0].nv
    bad = next((k for k, arm in enumerate(arms) if arm.nv != N), None)
    if bad is not None:
        counts: dict[str, int] = {}
        for arm in arms:
            counts.setdefault(arm.name, arm.nv)
        listed = ", ".join(f"{name!r} {nv}" for name, nv in counts.items())
        raise ParameterError(
            f"{owner}.arms: a formation needs the same number of joints on every arm, got "
            f"{listed} joints (arm {bad + 1} {arms[bad].name!r} has {arms[bad].nv}; lock "
            f"joints with locked_joints to match them)")
    for k, arm in enumerate(arms):
        if arm.model.nq != arm.nv:
            raise ParameterError(f"{owner}.arms: arm {k + 1} {arm.name!r} has nq = "
                                 f"{arm.model.nq} != nv = {arm.nv} (a joint with a "
                                 f"quaternion or a continuous joint: not supported)")
    _checks.choice(owner, "gravity", gravity, FORMATION_GRAVITY_MODES)
    n = len(arms)
    if base_poses is None:
        poses = [pin.SE3.Identity() for _ in arms]
    else:
        base_poses = list(base_poses)
        if len(base_poses) != n:
            raise ParameterError(f"{owner}.base_poses must have one pose per arm ({n}), "
                                 f"got {len(base_poses)}")
        poses = [as_se3(p, k, owner) for k, p in enumerate(base_poses)]
    try:
        G = np.asarray(paper_gravity, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{owner}.paper_gravity must be numbers, "
                             f"got {paper_gravity!r}") from None
    if G.shape == (N,):
        G = np.broadcast_to(G, (n, N)).copy()
    if G.shape != (n, N) or not np.all(np.isfinite(G)):
        if gravity == "paper":
            raise ParameterError(f"{owner}.paper_gravity must be finite with shape ({N},) "
                                 f"or ({n}, {N}), got {paper_gravity!r}")
        G = np.zeros((n, N))  # unused outside the paper mode
    G.setflags(write=False)
    return FormationInputs(arms, poses, gravity, G,
                           _world_gravity(owner, arms, gravity, world_gravity))


def _world_gravity(owner: str, arms: list[ArmModel], gravity: str,
                   world_gravity: Any) -> np.ndarray:
    """The physical mode's world gravity: given, or the arms' common default."""
    if gravity != "physical":
        return np.zeros(3)
    if world_gravity is not None:
        try:
            g = np.asarray(world_gravity, dtype=float)
        except (TypeError, ValueError):
            g = np.zeros(0)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise ParameterError(f"{owner}.world_gravity must be 3 finite numbers, "
                                 f"got {world_gravity!r}")
        return g.copy()
    g0 = arms[0].default_gravity
    for k, arm in enumerate(arms):
        if not np.allclose(arm.default_gravity, g0, atol=1e-12):
            raise ParameterError(
                f"{owner}.gravity='physical' needs one world gravity, but arm 1 "
                f"{arms[0].name!r} has default_gravity {g0.tolist()} and arm {k + 1} "
                f"{arm.name!r} {arm.default_gravity.tolist()}; pass world_gravity=...")
    return np.array(g0, dtype=float)
