"""The formation in MuJoCo: one MjModel holding every arm.

Construction. Each arm's URDF is rewritten by :func:`~mmctl.plants.urdf_prep.simulator_urdf`
(no geometry, locked joints fixed, no joint range, ``dynamics="rigid"``: no
``<dynamics>``), parsed by ``mujoco.MjSpec.from_string`` (MuJoCo's own URDF reader)
and attached to one world spec with ``MjSpec.attach(child, prefix="arm<i>/",
frame=...)`` at a frame carrying the arm's base pose (translation and rotation). One
compiled MjModel then steps every arm at once (one ``mj_step``), and names stay those
of :class:`~mmctl.models.Formation` (``arm<i>/<joint>``). Attaching specs keeps each
arm's URDF reading untouched by the others and needs no hand-written MJCF.

Options. ``opt.timestep = dt``; ``opt.gravity`` as the mode says (paper and none:
zero; physical: the formation's world gravity vector, not MuJoCo's default −z and
not the URDF's ``<mmctl gravity>`` element, which MuJoCo ignores); in the paper mode
the constant −G torque is added to the applied force. Contacts and joint limits are
disabled, and so is MuJoCo's auto-reset (on a bad acceleration it would silently
restart from qpos0; the engine's finite check stops the run instead).
``integrator="semi-implicit-euler"``: ``mjINT_EULER``, MuJoCo's
semi-implicit Euler (``q̇ += dt q̈`` then ``q += dt q̇``: the engine's order; with
zero damping its implicit-damping correction is a no-op); ``"rk4"``: ``mjINT_RK4``
(MuJoCo holds ``qfrc_applied`` over the four stages, so Γ is held at the step's
start: equal to Pinocchio's RK4 only without a disturbance).

Dynamics. ``"rigid"`` (the like-for-like check): no damping, friction loss or
armature in the MjModel and the constraint solver off. ``"urdf"``: MuJoCo applies the
URDF's ``<dynamics damping friction>`` (panda, z1, xarm7: damping 1–10, friction
loss 1) as unmodelled dynamics the controller does not know; the constraint solver
stays on for the friction loss (contacts and limits still off).

Model error. ``mass_error`` > 0 (``[plant] mass_error``): each arm's URDF inertials
are perturbed before MuJoCo reads them (:func:`~mmctl.plants.urdf_prep.perturb_inertials`,
``numpy.random.default_rng(seed)``, one draw per arm in formation order, three per
URDF link), the law of mmctl's own perturbed plant applied per URDF link.

Torque. No URDF declares actuators: τ_applied + Γ(t) (− G) goes into
``qfrc_applied`` at each joint's dof address, found by name.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..errors import ModelError, ParameterError
from .base import Plant, one_line, require
from .urdf_prep import simulator_urdf

__all__ = ["MujocoPlant"]


class MujocoPlant(Plant):
    """The formation as one MjModel (module docstring). Arguments as
    :class:`~mmctl.plants.Plant`, plus ``dynamics = "rigid" | "urdf"``."""

    def __init__(self, arms, base_poses=None, *, dynamics: str = "rigid",
                 mass_error: float = 0.0, seed: int = 0, **kw):
        mujoco = require("mujoco", "mujoco")
        super().__init__(arms, base_poses, **kw)
        rng = self._urdf_options(dynamics, mass_error, seed)
        self._mj = mujoco
        world = mujoco.MjSpec()
        world.modelname = "formation"
        for i, (arm, pose) in enumerate(zip(self.arms, self.base_poses)):
            try:
                spec = mujoco.MjSpec.from_string(simulator_urdf(
                    arm, dynamics, mass_error=self.mass_error, rng=rng))
            except Exception as exc:
                raise ModelError(f"{arm.source}: MuJoCo cannot read it: {one_line(exc)}"
                                 ) from None
            quat = pin.Quaternion(pose.rotation).coeffs()         # x, y, z, w
            frame = world.worldbody.add_frame(pos=pose.translation.tolist(),
                                              quat=[quat[3], quat[0], quat[1], quat[2]])
            world.attach(spec, prefix=self.formation.prefix(i), frame=frame)
        opt = world.option
        opt.timestep = self.dt
        opt.gravity = (self.formation.world_gravity if self.gravity_mode == "physical"
                       else np.zeros(3))
        opt.integrator = (mujoco.mjtIntegrator.mjINT_EULER
                          if self.integrator == "semi-implicit-euler"
                          else mujoco.mjtIntegrator.mjINT_RK4)
        bits = mujoco.mjtDisableBit
        # no auto-reset: a diverging state must reach the engine's finite check, not
        # be silently replaced by qpos0 (MuJoCo resets on a bad or > 1e10 qacc)
        off = bits.mjDSBL_CONTACT | bits.mjDSBL_LIMIT | bits.mjDSBL_AUTORESET
        if dynamics == "rigid":
            off |= bits.mjDSBL_CONSTRAINT
        opt.disableflags = int(off)
        try:
            self.model = world.compile()
        except Exception as exc:
            src = ", ".join(a.source for a in self.arms)
            raise ModelError(f"{src}: MuJoCo cannot compile the formation: "
                             f"{one_line(exc)}") from None
        m = self.model
        if dynamics == "rigid":           # nothing but the rigid bodies
            m.dof_damping[:] = 0.0
            m.dof_frictionloss[:] = 0.0
            m.dof_armature[:] = 0.0
            m.jnt_stiffness[:] = 0.0
        self.data = mujoco.MjData(m)
        self._spec = world
        names = [[self.formation.prefix(i) + j for j in arm.joint_names]
                 for i, arm in enumerate(self.arms)]
        self._check_layout(names)

    def _check_layout(self, names) -> None:
        m, mj = self.model, self._mj
        have = [m.joint(k).name for k in range(m.njnt)]
        want = [j for arm in names for j in arm]
        if sorted(have) != sorted(want):
            raise ParameterError(f"MujocoPlant: the MjModel's joints differ from mmctl's: "
                                 f"MuJoCo {have}, mmctl {want}")
        ids = [mj.mj_name2id(m, mj.mjtObj.mjOBJ_JOINT, j) for j in want]
        self._qadr = np.array([m.jnt_qposadr[i] for i in ids])
        self._vadr = np.array([m.jnt_dofadr[i] for i in ids])
        if m.nq != len(want) or m.nv != len(want):
            raise ParameterError(f"MujocoPlant: MuJoCo has nq = {m.nq}, nv = {m.nv}, "
                                 f"mmctl {len(want)} joints")      # pragma: no cover
        #: MuJoCo's joint names in mmctl's order, per arm (checked against mmctl's)
        self.mujoco_joint_names = names

    def _reset(self, q0, dq0):
        d = self.data
        self._mj.mj_resetData(self.model, d)
        d.qpos[self._qadr] = q0.reshape(-1)
        d.qvel[self._vadr] = dq0.reshape(-1)
        d.time = self._t
        self._mj.mj_forward(self.model, d)
        # the step's arrays, fetched once (each attribute access makes a new view); the
        # joints in mmctl's order are usually MuJoCo's own: then plain slices
        self._qpos, self._qvel, self._qfrc = d.qpos, d.qvel, d.qfrc_applied
        ident = np.arange(self._qadr.size)
        self._identity = bool(np.array_equal(self._qadr, ident)
                              and np.array_equal(self._vadr, ident))

    def state(self):
        d = self.data
        return (d.qpos[self._qadr].reshape(self._shape).copy(),
                d.qvel[self._vadr].reshape(self._shape).copy())

    def _advance(self, t, tau_a):
        total = (tau_a + self.gamma(t) + self.gravity_torque).reshape(-1)
        q, dq = np.empty(total.size), np.empty(total.size)
        self._advance_total(total, q, dq)
        return q.reshape(self._shape), dq.reshape(self._shape)

    def _advance_total(self, total, q_out, dq_out):
        if self._identity:
            self._qfrc[:] = total
            self._mj.mj_step(self.model, self.data)
            q_out[:] = self._qpos
            dq_out[:] = self._qvel
            return
        self._qfrc[self._vadr] = total
        self._mj.mj_step(self.model, self.data)
        np.take(self._qpos, self._qadr, out=q_out)
        np.take(self._qvel, self._vadr, out=dq_out)

    def total_stepper(self, tau_applied, hold, q_out, dq_out):
        """The engine's fast path (:meth:`Plant.total_stepper`) with nothing but the
        sum into ``qfrc_applied``, ``mj_step`` and the copies out, when the joints are
        in MuJoCo's own order (else the generic path)."""
        if not (self._ready and self._identity):
            return super().total_stepper(tau_applied, hold, q_out, dq_out)
        mj_step, m, d = self._mj.mj_step, self.model, self.data
        qfrc, qpos, qvel, add = self._qfrc, self._qpos, self._qvel, np.add

        def advance() -> None:
            add(tau_applied, hold, out=qfrc)
            mj_step(m, d)
            q_out[:] = qpos
            dq_out[:] = qvel
            self._k += 1
        return advance

    # ------------------------------------------------------------------ checks
    def mass_matrix(self, q) -> np.ndarray:
        """MuJoCo's M(q) (n N, n N) in mmctl's joint order (dense)."""
        return self._at(q, np.zeros_like(np.asarray(q, dtype=float)))[0]

    def bias(self, q, dq) -> np.ndarray:
        """MuJoCo's bias force C(q, q̇) q̇ + g(q) (n N,) in mmctl's order, plus the
        paper mode's constant G: the h of M q̈ + h = τ."""
        return self._at(q, dq)[1]

    def _at(self, q, dq):
        mj, m = self._mj, self.model
        d = mj.MjData(m)
        d.qpos[self._qadr] = self._check(q, "q").reshape(-1)
        d.qvel[self._vadr] = self._check(dq, "dq").reshape(-1)
        mj.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mj.mj_fullM(m, d, M)
        v = self._vadr
        return M[np.ix_(v, v)], d.qfrc_bias[v] - self.gravity_torque.reshape(-1)
