"""The formation in Drake: one discrete MultibodyPlant, each arm a model instance.

Construction. Each arm's URDF is rewritten by
:func:`~mmctl.plants.urdf_prep.simulator_urdf` (as for MuJoCo) and parsed into its own
model instance ``arm<i>`` (``Parser(plant, "arm<i>").AddModelsFromString``); its root
link is welded to the world at the base pose (``WeldFrames(world, base, X_WB)``:
without it the arm would float). Position limits are set to ±inf (mmctl's model has
none). Gravity as the mode says (physical: the formation's world vector; paper and
none: zero, the paper's −G added as a torque).

Integration. ``MultibodyPlant(time_step=dt)``, stepped without a Simulator: per period
the applied-generalized-force input port is fixed to τ_applied + Γ(t) (− G), the plant
computes its periodic discrete update (``EvalUniquePeriodicDiscreteUpdate``, sampled
output ports off so that the update is one discrete event) and the context
takes it. Without contact or constraints Drake's discrete solver (SAP) is
semi-implicit Euler: v⁺ = v + dt M(q)⁻¹ (τ − C(q, v) v + g(q)), q⁺ = q + dt v⁺
(joint damping, ``dynamics="urdf"``, is implicit in v⁺); the tests check it against
mmctl's Euler to 1e-10 rad over 2 s. The controller is called by the user's loop
every period, the final time included (a Simulator with a LeafSystem controller
would not evaluate it there). Only ``integrator="semi-implicit-euler"`` is offered.

Dynamics. ``"rigid"``: no ``<dynamics>`` element (no damping); ``"urdf"``: Drake
applies the URDF's joint damping (it ignores ``friction``). ``mass_error``, ``seed``:
the URDF inertials perturbed as for MuJoCo (:func:`~mmctl.plants.urdf_prep.perturb_inertials`).
"""
from __future__ import annotations

import numpy as np

from ..errors import ModelError, ParameterError
from .base import Plant, one_line, require
from .urdf_prep import root_link, simulator_urdf

__all__ = ["DrakePlant"]


class DrakePlant(Plant):
    """The formation as one discrete MultibodyPlant (module docstring). Arguments as
    :class:`~mmctl.plants.Plant`, plus ``dynamics = "rigid" | "urdf"``."""

    def __init__(self, arms, base_poses=None, *, dynamics: str = "rigid",
                 mass_error: float = 0.0, seed: int = 0, **kw):
        require("pydrake", "drake")
        from pydrake.math import RigidTransform, RotationMatrix
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant
        super().__init__(arms, base_poses, **kw)
        if self.integrator != "semi-implicit-euler":
            raise ParameterError(f"DrakePlant: integrator must be semi-implicit-euler "
                                 f"(a discrete MultibodyPlant), got {self.integrator!r}")
        rng = self._urdf_options(dynamics, mass_error, seed)
        plant = MultibodyPlant(time_step=self.dt)
        instances = []
        for i, (arm, pose) in enumerate(zip(self.arms, self.base_poses)):
            urdf = simulator_urdf(arm, dynamics, mass_error=self.mass_error, rng=rng)
            try:
                (inst,) = Parser(plant, f"arm{i}").AddModelsFromString(urdf, "urdf")
                base = plant.GetBodyByName(root_link(urdf), inst)
                plant.WeldFrames(plant.world_frame(), base.body_frame(),
                                 RigidTransform(RotationMatrix(pose.rotation),
                                                np.asarray(pose.translation)))
            except Exception as exc:
                raise ModelError(f"{arm.source}: Drake cannot read it: {one_line(exc)}"
                                 ) from None
            instances.append(inst)
        plant.SetUseSampledOutputPorts(False)       # the update: one periodic discrete event
        g = self.formation.world_gravity if self.gravity_mode == "physical" else np.zeros(3)
        plant.mutable_gravity_field().set_gravity_vector(np.asarray(g, dtype=float))
        try:
            plant.Finalize()
        except Exception as exc:
            src = ", ".join(a.source for a in self.arms)
            raise ModelError(f"{src}: Drake cannot build the formation: {one_line(exc)}"
                             ) from None
        self.plant = plant
        want, qadr, vadr = [], [], []
        for i, (arm, inst) in enumerate(zip(self.arms, instances)):
            for name in arm.joint_names:
                want.append(f"arm{i}/{name}")
                if not plant.HasJointNamed(name, inst):
                    raise ParameterError(f"DrakePlant: Drake's model has no joint {name!r} "
                                         f"in arm {i + 1}; mmctl: {arm.joint_names}")
                j = plant.GetJointByName(name, inst)
                j.set_position_limits([-np.inf], [np.inf])
                qadr.append(j.position_start())
                vadr.append(j.velocity_start())
        if plant.num_positions() != len(want) or plant.num_velocities() != len(want):
            raise ParameterError(f"DrakePlant: Drake has {plant.num_positions()} positions "
                                 f"and {plant.num_velocities()} velocities, mmctl "
                                 f"{len(want)} joints")
        self._qadr, self._vadr = np.array(qadr), np.array(vadr)
        self.context = plant.CreateDefaultContext()
        self._port = plant.get_applied_generalized_force_input_port()
        self._port.FixValue(self.context, np.zeros(plant.num_velocities()))
        self._nq = plant.num_positions()
        self._tau = np.zeros(plant.num_velocities())

    def _reset(self, q0, dq0):
        p, c = self.plant, self.context
        q = np.zeros(p.num_positions())
        v = np.zeros(p.num_velocities())
        q[self._qadr], v[self._vadr] = q0.reshape(-1), dq0.reshape(-1)
        p.SetPositions(c, q)
        p.SetVelocities(c, v)
        c.SetTime(self._t)

    def state(self):
        x = self.plant.GetPositionsAndVelocities(self.context)
        return (x[self._qadr].reshape(self._shape).copy(),
                x[self._nq + self._vadr].reshape(self._shape).copy())

    def _advance(self, t, tau_a):
        total = (tau_a + self.gamma(t) + self.gravity_torque).reshape(-1)
        q, dq = np.empty(total.size), np.empty(total.size)
        self._advance_total(total, q, dq)
        return q.reshape(self._shape), dq.reshape(self._shape)

    def _advance_total(self, total, q_out, dq_out):
        self._tau[self._vadr] = total
        self._port.FixValue(self.context, self._tau)
        nxt = self.plant.EvalUniquePeriodicDiscreteUpdate(self.context)
        self.context.SetDiscreteState(nxt.get_vector().value())
        self.context.SetTime(self._t + self.dt)
        x = self.plant.GetPositionsAndVelocities(self.context)
        np.take(x, self._qadr, out=q_out)
        np.take(x, self._nq + self._vadr, out=dq_out)

    # ------------------------------------------------------------------ checks
    def mass_matrix(self, q) -> np.ndarray:
        """Drake's M(q) (n N, n N) in mmctl's joint order."""
        self._set(q, np.zeros(self._shape))
        v = self._vadr
        return self.plant.CalcMassMatrix(self._ctx2)[np.ix_(v, v)]

    def bias(self, q, dq) -> np.ndarray:
        """C(q, q̇) q̇ − τ_g(q) (+ the paper mode's G) (n N,): the h of M q̈ + h = τ."""
        self._set(q, dq)
        p, c = self.plant, self._ctx2
        h = p.CalcBiasTerm(c) - p.CalcGravityGeneralizedForces(c)
        return h[self._vadr] - self.gravity_torque.reshape(-1)

    def _set(self, q, dq):
        if not hasattr(self, "_ctx2"):
            self._ctx2 = self.plant.CreateDefaultContext()
        p = self.plant
        qq = np.zeros(p.num_positions())
        vv = np.zeros(p.num_velocities())
        qq[self._qadr] = self._check(q, "q").reshape(-1)
        vv[self._vadr] = self._check(dq, "dq").reshape(-1)
        p.SetPositions(self._ctx2, qq)
        p.SetVelocities(self._ctx2, vv)
