"""A formation: n fixed-base arms in one world, as one combined Pinocchio model.

Every arm's model is appended to an empty world with ``pin.appendModel`` at its base
pose (joint and frame names prefixed ``arm<i>/``). The arms share no joint, so the
combined mass matrix and its inverse are block diagonal, and one call of a Pinocchio
algorithm on the combined model serves all arms at once: no Python loop over arms.
Measured on the paper's formation (7 Table-2 arms, 14 joints), one
``dynamics_step`` costs about 6.5 us with the combined model against about 17 us for
seven per-arm calls (see docs/notes/models.md).

Per-arm results are returned vectorised: joint quantities ``(n, N)``, matrices
``(n, N, N)`` (N joints per arm, the same for every arm).

Gravity modes (assumption A-2 of docs/equations.md):

* ``"paper"``: the model's gravity is off and G is the constant vector of Table 3
  (``paper_gravity``, default ``(9.8, 9.8)``), added as a joint torque;
* ``"physical"``: gravity from the model, one world vector: ``world_gravity`` or else
  the arms' common ``default_gravity`` (Table-2 arms move in a vertical x-y plane:
  -y; URDF / example-robot-data arms have z up: -z). Base rotations are physical
  mountings: arm i feels ``R_i^T g`` in its base frame;
* ``"none"``: no gravity.

A Formation holds one ``pin.Data``: it is not thread-safe.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from .formation_inputs import check_formation_inputs
from ..errors import ModelError, ParameterError
from .robot import ArmModel

__all__ = ["Formation", "GRAVITY_MODES", "split_inverse_mass"]

from .formation_inputs import FORMATION_GRAVITY_MODES as GRAVITY_MODES  # noqa: E402


def split_inverse_mass(H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 3 split of H = M^-1 (..., N, N): (Ht (..., N) its diagonal, HT its off-diagonal part).

    ``Ht`` holds the diagonal entries (the diagonal matrix diag(H) of the paper, as a
    vector); ``HT = H - diag(Ht)`` has a zero diagonal, so ``diag(Ht) + HT == H``.
    """
    H = np.asarray(H, dtype=float)
    Ht = np.diagonal(H, axis1=-2, axis2=-1).copy()
    HT = H.copy()
    k = np.arange(H.shape[-1])
    HT[..., k, k] = 0.0
    return Ht, HT


class Formation:
    """n arms at base poses, their dynamics vectorised over the formation.

    Parameters
    ----------
    arms : list[ArmModel]
        same number of joints N each (the same or different robots)
    base_poses : list[pin.SE3] | None
        world pose of each arm's base (None: all at the identity; the dynamics do not
        depend on the base translation)
    gravity : "paper" | "physical" | "none"
    world_gravity : (3,) | None
        physical mode only: the world gravity vector; by default the arms'
        ``default_gravity`` (which must then agree)
    paper_gravity : (N,) or (n, N)
        the constant G of the paper mode (Table 3: [9.8, 9.8]); ignored (and stored as
        zeros if its shape does not fit) in the other modes
    """

    def __init__(self, arms: Sequence[ArmModel], base_poses: Sequence[Any] | None = None,
                 gravity: str = "paper", paper_gravity: Any = (9.8, 9.8), *,
                 world_gravity: Any = None):
        arms = list(arms) if not isinstance(arms, ArmModel) else [arms]
        inp = check_formation_inputs("Formation", arms, base_poses, gravity, paper_gravity,
                                     world_gravity)
        arms, n, N = inp.arms, inp.n, inp.dof
        self.arms: list[ArmModel] = arms
        self.base_poses: list[pin.SE3] = inp.base_poses
        self.gravity_mode: str = gravity
        self.n: int = n
        self.dof: int = N
        self._shape = (n, N)
        self.paper_gravity = inp.paper_gravity

        self.model: pin.Model = self._combine(None)[0]
        self.model.name = "formation"
        self.world_gravity = inp.world_gravity
        self.model.gravity = pin.Motion(self.world_gravity, np.zeros(3))
        self.data: pin.Data = self.model.createData()
        self._check_layout()

        # block index arrays into the (nN, nN) combined matrices
        base = (np.arange(n) * N)[:, None, None]
        a = np.arange(N)[None, :, None]
        b = np.arange(N)[None, None, :]
        nv = n * N
        # flat (C-order) indices of arm i's block entries: direct, and mirrored from the
        # upper triangle (CRBA / computeMinverse only guarantee the upper one)
        self._blk = (base + a) * nv + (base + b)                            # (n, N, N)
        self._sym_blk = (base + np.minimum(a, b)) * nv + (base + np.maximum(a, b))
        self._paper = gravity == "paper"
        self._tau_buf = np.empty(self._shape)
        self._zeros = np.zeros(self._shape)
        self._geometry: dict[str, pin.GeometryModel] = {}

    # ------------------------------------------------------------------ building
    @staticmethod
    def prefix(i: int) -> str:
        """Name prefix of arm i's joints, frames and geometries in the combined model."""
        return f"arm{i}/"

    def _combine(self, kind: pin.GeometryType | None):
        model = pin.Model()
        geom = pin.GeometryModel() if kind is not None else None
        for i, (arm, pose) in enumerate(zip(self.arms, self.base_poses)):
            mi = pin.Model(arm.model)
            for j in range(1, mi.njoints):
                mi.names[j] = self.prefix(i) + mi.names[j]
            for frame in mi.frames:
                frame.name = self.prefix(i) + frame.name
            if kind is None:
                model = pin.appendModel(model, mi, 0, pose)
            else:
                src = arm.visual_model if kind == pin.GeometryType.VISUAL else arm.collision_model
                gi = src.copy()
                for obj in gi.geometryObjects:
                    obj.name = self.prefix(i) + obj.name
                model, geom = pin.appendModel(model, mi, geom, gi, 0, pose)
        return model, geom

    def _check_layout(self) -> None:
        """Arm i's joints must be the combined velocity indices i*N .. i*N+N-1, in order."""
        for i, arm in enumerate(self.arms):
            for s, jname in enumerate(arm.joint_names):
                jid = self.model.getJointId(self.prefix(i) + jname)
                if self.model.idx_vs[jid] != i * self.dof + s or self.model.nvs[jid] != 1:
                    raise ModelError(f"Formation: unexpected joint layout for "
                                     f"{self.prefix(i) + jname}")  # pragma: no cover

    def _geometry_model(self, kind: pin.GeometryType) -> pin.GeometryModel:
        key = kind.name
        if key not in self._geometry:
            self._geometry[key] = self._combine(kind)[1]
        return self._geometry[key]

    @property
    def visual_model(self) -> pin.GeometryModel:
        """Combined visual geometry (names prefixed ``arm<i>/``), built on first access."""
        return self._geometry_model(pin.GeometryType.VISUAL)

    @property
    def collision_model(self) -> pin.GeometryModel:
        return self._geometry_model(pin.GeometryType.COLLISION)

    @property
    def effort_limit(self) -> np.ndarray:
        """(n, N) per-joint effort bounds, ``ArmModel.effort_limit`` of each arm."""
        return np.stack([arm.effort_limit for arm in self.arms])

    @property
    def effort_limit_defaulted(self) -> np.ndarray:
        """(n, N) bool: True where the URDF gave no effort (mmctl's default is used)."""
        return np.stack([arm.effort_limit_defaulted for arm in self.arms])

    @property
    def joint_names(self) -> list[list[str]]:
        """Per arm, its joint names (without prefix)."""
        return [arm.joint_names for arm in self.arms]

    # ------------------------------------------------------------------ helpers
    def _flat(self, x: Any, name: str) -> np.ndarray:
        a = np.asarray(x, dtype=float)
        if a.shape != self._shape:
            raise ParameterError(f"Formation: {name} must have shape {self._shape}, "
                                 f"got {a.shape}")
        return a.reshape(-1)

    def _effective_tau(self, tau: Any, tau_ext: Any) -> np.ndarray:
        """tau (+ tau_ext) (- paper G), flat, in a preallocated buffer."""
        t = np.asarray(tau, dtype=float)
        if t.shape != self._shape:
            raise ParameterError(f"Formation: tau must have shape {self._shape}, got {t.shape}")
        buf = self._tau_buf
        if tau_ext is None:
            if self._paper:
                np.subtract(t, self.paper_gravity, out=buf)
            else:
                buf[...] = t
        else:
            e = np.asarray(tau_ext, dtype=float)
            if e.shape != self._shape:
                raise ParameterError(f"Formation: tau_ext must have shape {self._shape}, "
                                     f"got {e.shape}")
            np.add(t, e, out=buf)
            if self._paper:
                buf -= self.paper_gravity
        return buf.reshape(-1)

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: Any) -> np.ndarray:
        """M_i(q_i) (n, N, N) by CRBA (eq. 1)."""
        M = pin.crba(self.model, self.data, self._flat(q, "q"))
        return np.take(M, self._sym_blk)

    def inverse_mass(self, q: Any) -> np.ndarray:
        """H_i = M_i^-1 (n, N, N) by ``pin.computeMinverse`` (eq. 2)."""
        Minv = pin.computeMinverse(self.model, self.data, self._flat(q, "q"))
        return np.take(Minv, self._sym_blk)

    def split_inverse_mass(self, q: Any) -> tuple[np.ndarray, np.ndarray]:
        """(Ht (n, N), HT (n, N, N)): diagonal and off-diagonal parts of M^-1 (eq. 3)."""
        return split_inverse_mass(self.inverse_mass(q))


    def coriolis(self, q: Any, dq: Any) -> np.ndarray:
        """C_i(q_i, dq_i) (n, N, N), Pinocchio's Coriolis matrix: C dq = Coriolis/centrifugal."""
        C = pin.computeCoriolisMatrix(self.model, self.data, self._flat(q, "q"),
                                      self._flat(dq, "dq"))
        return np.take(C, self._blk)

    def gravity(self, q: Any) -> np.ndarray:
        """G_i(q_i) (n, N): the paper's constant, the model's gravity torque, or zeros."""
        qf = self._flat(q, "q")
        if self.gravity_mode == "paper":
            return self.paper_gravity.copy()
        if self.gravity_mode == "none":
            return np.zeros(self._shape)
        return pin.computeGeneralizedGravity(self.model, self.data, qf).reshape(self._shape)

    def nonlinear_effects(self, q: Any, dq: Any) -> np.ndarray:
        """C_i dq_i + G_i (n, N) (RNEA with zero acceleration, plus paper G)."""
        h = pin.nonLinearEffects(self.model, self.data, self._flat(q, "q"),
                                 self._flat(dq, "dq")).reshape(self._shape)
        if self._paper:
            h = h + self.paper_gravity
        return h

    def forward_dynamics(self, q: Any, dq: Any, tau: Any, tau_ext: Any = None) -> np.ndarray:
        """ddq (n, N) = M^-1 (tau + tau_ext - C dq - G) by ABA (eqs. 1-2).

        ``tau_ext``: extra joint torque (disturbance Gamma, fault torque), or None.
        """
        return pin.aba(self.model, self.data, self._flat(q, "q"), self._flat(dq, "dq"),
                       self._effective_tau(tau, tau_ext),
                       pin.Convention.WORLD).reshape(self._shape)

    def dynamics_step(self, q: Any, dq: Any, tau: Any, tau_ext: Any = None
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(ddq (n, N), H = M^-1 (n, N, N)) in one pass: what the engine calls per step.

        One ABA on the combined model (world convention) followed by
        ``pin.computeMinverse(model, data)``, which reuses ABA's factorisation.
        Both arrays are freshly allocated (safe to keep).
        """
        model, data = self.model, self.data
        ddq = pin.aba(model, data, self._flat(q, "q"), self._flat(dq, "dq"),
                      self._effective_tau(tau, tau_ext), pin.Convention.WORLD)
        Minv = pin.computeMinverse(model, data)
        return ddq.reshape(self._shape), np.take(Minv, self._sym_blk)

    def aba_minv(self, q_flat: np.ndarray, dq_flat: np.ndarray, tau_flat: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Raw Pinocchio outputs for one step, for hot loops: ``(ddq (nv,), Minv (nv, nv))``.

        ``ddq = ABA(q, dq, tau_flat)`` on the combined model (``tau_flat`` is the full
        joint torque: in paper gravity mode subtract ``paper_gravity`` yourself), then
        ``computeMinverse(model, data)`` reusing ABA's factorisation: the pair costs
        one ABA plus a back-substitution. ``Minv`` is the full (block diagonal) matrix;
        only its upper triangle is guaranteed. The ABA must use ``Convention.WORLD``:
        with the default ``LOCAL`` convention Pinocchio 4.1's ``computeMinverse(model,
        data)`` silently returns a wrong matrix (docs/notes/models.md). No shape checks,
        no copies beyond Pinocchio's own: inputs must be contiguous float64 (nv,).
        Since ABA is affine in the torque, ``ddq + Minv @ u`` is ABA at ``tau + u``.
        """
        model, data = self.model, self.data
        ddq = pin.aba(model, data, q_flat, dq_flat, tau_flat, pin.Convention.WORLD)
        return ddq, pin.computeMinverse(model, data)

    def minv_flat(self, q_flat: np.ndarray) -> np.ndarray:
        """Hot loops: M⁻¹(q) (nv, nv) alone, ``pin.computeMinverse(model, data, q)`` (eq. 2;
        only the upper triangle is guaranteed). What the engine's controller step reads
        at the measured q under ``[sensors]``; inputs as :meth:`aba_minv`."""
        return pin.computeMinverse(self.model, self.data, q_flat)

    def aba_flat(self, q_flat: np.ndarray, dq_flat: np.ndarray, tau_flat: np.ndarray
                 ) -> np.ndarray:
        """Hot loops: ABA(q, q̇, τ) (nv,) alone (world convention, as :meth:`aba_minv`):
        the plant's acceleration at the full joint torque (eqs. 1-2)."""
        return pin.aba(self.model, self.data, q_flat, dq_flat, tau_flat, pin.Convention.WORLD)

    def neutral(self) -> np.ndarray:
        """Zero configuration (n, N)."""
        return np.zeros(self._shape)

    def __repr__(self) -> str:
        return (f"Formation(n={self.n}, dof={self.dof}, gravity={self.gravity_mode!r}, "
                f"arms={[a.name for a in self.arms]})")
