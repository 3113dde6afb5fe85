"""The plant when it differs from the controller's model: ``[plant]`` (R-9 of
docs/reproduction.md).

A user's URDF is never exact. With ``[plant]`` active the controller keeps the
nominal model (its Ht, feed-forward and inverse dynamics come from the URDF) while the
engine integrates a perturbed copy:

* every link (body) of every arm gets its mass, its centre of mass (the lever from
  the joint frame) and its rotational inertia about the centre of mass each scaled by
  a factor ``1 + U(−mass_error, +mass_error)``, drawn independently per arm, link and
  quantity from ``numpy.random.default_rng(seed)`` (scaling a valid rotational
  inertia by a positive factor keeps it valid);
* a joint friction torque −(``viscous`` q̇ + ``coulomb`` tanh(q̇ / ``coulomb_velocity``))
  (N·m·s/rad, N·m, rad/s) acts on every joint. It is integrated explicitly with the
  rest of the plant (semi-implicit Euler): keep ``viscous`` · M⁻¹_jj · dt < 2.

The section is active when any of ``mass_error``, ``viscous``, ``coulomb`` is > 0; it
then costs one more ABA per step (the plant's), evaluated in Python after the fused
step.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .._params import OneOf, Params, Range, between, nonnegative, param, positive

__all__ = ["PlantConfig", "perturbed_arms", "friction_torque"]


@dataclass(frozen=True)
class PlantConfig(Params):
    """[plant]: model error of the simulated plant (see the module docstring)."""
    mass_error: float = param(0.0, check=between(0.0, 1.0, hi_open=True),
                              doc="each link's mass, lever, inertia times 1 + U(−e, e) (R-9)")
    viscous: float = param(0.0, check=nonnegative, unit="N·m·s/rad",
                           doc="viscous joint friction −viscous q̇")
    coulomb: float = param(0.0, check=nonnegative, unit="N·m",
                           doc="Coulomb joint friction −coulomb tanh(q̇ / coulomb_velocity)")
    coulomb_velocity: float = param(0.05, check=positive, unit="rad/s",
                                    doc="the velocity scale of the Coulomb term")
    seed: int = param(0, check=Range(lo=0), doc="the seed of the model-error draws")
    engine: str = param("pinocchio", check=OneOf(("pinocchio", "mujoco", "drake")),
                        doc="who integrates the plant: mmctl's engine or an outside "
                            "simulator (mmctl.plants), driven by the same controller step")
    dynamics: str = param("rigid", check=OneOf(("rigid", "urdf")),
                          doc="outside simulators: strip the URDF's <dynamics> damping and "
                              "friction (\"rigid\") or keep them (\"urdf\")")

    @property
    def active(self) -> bool:
        """Whether the engine's own plant is a perturbed copy (model error, friction)."""
        return self.mass_error > 0.0 or self.viscous > 0.0 or self.coulomb > 0.0

    @property
    def external(self) -> bool:
        """Whether an outside simulator integrates the plant."""
        return self.engine != "pinocchio"


def perturbed_model(model: pin.Model, rng: np.random.Generator, err: float) -> pin.Model:
    """A copy of ``model`` with every body's mass, lever and rotational inertia scaled
    by independent factors 1 + U(−err, err)."""
    out = pin.Model(model)
    for b in range(1, out.njoints):
        Y = out.inertias[b]
        fm, fc, fi = 1.0 + rng.uniform(-err, err, size=3)
        out.inertias[b] = pin.Inertia(Y.mass * fm, Y.lever * fc, Y.inertia * fi)
    return out


def perturbed_arms(arms, cfg: PlantConfig) -> list:
    """The plant's arms: shallow copies of ``arms`` whose ``model`` is perturbed (one
    draw per arm in formation order, even when arms share a model)."""
    rng = np.random.default_rng(cfg.seed)
    out = []
    for arm in arms:
        a = copy.copy(arm)
        a.model = perturbed_model(arm.model, rng, float(cfg.mass_error)) \
            if cfg.mass_error > 0 else arm.model
        out.append(a)
    return out


def friction_torque(cfg: PlantConfig, dq: np.ndarray) -> np.ndarray:
    """The joint friction torque −(viscous q̇ + coulomb tanh(q̇/coulomb_velocity))."""
    tau = -cfg.viscous * dq
    if cfg.coulomb > 0.0:
        tau = tau - cfg.coulomb * np.tanh(dq / cfg.coulomb_velocity)
    return tau
