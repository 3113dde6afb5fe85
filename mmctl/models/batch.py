"""A formation's dynamics batched over arms: build and step cost linear in arms (issue 10).

:class:`ArmBatch` is a drop-in backend for the dynamics methods of
:class:`mmctl.models.formation.Formation`, without its combined model. The arms are
dynamically independent, so they are grouped by identical Pinocchio model (the same
``ArmModel.model`` object or an equal one, ``pin.Model.__eq__``), and each group keeps
one ``pin.ModelPool`` (one model/data per thread). Every quantity is one batched call of
Pinocchio's parallel algorithms (``pin.abaInParallel``, ``pin.rneaInParallel``) per
group and per term: the per-step Python loop runs over model groups, never over arms
(the tiled Table-2 formation has 7 groups whatever its size). No combined model and no
(nN x nN) matrix is ever formed, so build time, memory and step cost are linear in n.

Per arm i (eqs. 1-2 of docs/equations.md), with M_i, C_i, G_i its mass matrix, Coriolis
matrix and gravity torque:

* ``M_i^-1`` (eq. 2), ``minv_method="aba"`` (the default, Pinocchio only): column k
  is ``ABA(q_i, 0, e_k)`` on the arm's model with gravity off (ABA is affine in the
  torque: ``ABA(q, v, tau) = M^-1 (tau - C v - G)``, so with v = 0 and G = 0 it is
  ``M^-1 tau``). One ``abaInParallel`` of batch n*N (each arm's q repeated N times,
  v = 0, unit torques) gives every block; it is fused with the step's
  ``ABA(q, dq, tau)`` into one call of batch n*(N+1) when the group's model gravity
  is off. Pinocchio has no parallel ``computeMinverse`` / ``crba``. Two alternatives,
  measured in benchmarks/README.md ("Batched dynamics"): ``"rnea_inv"`` (ABA for ddq,
  ``numpy.linalg.inv`` of M by RNEA columns) and ``"rnea"`` (one RNEA call of batch
  n*(N+1) gives C dq (+ G) and the M columns; ``M^-1 = inv(M)``,
  ``ddq = M^-1 (tau - C dq - G)``), about 1.3x faster for 2 joints and 1.8x for 6.
* ``M_i`` (eq. 1): column k is ``RNEA(q_i, 0, e_k)`` with gravity off.
* Gravity modes as in :class:`Formation`: ``"paper"`` (model gravity off, the constant
  G of Table 3 added as a joint torque), ``"physical"`` (one world vector g; arm i feels
  ``R_i^T g`` in its base frame), ``"none"``. In physical mode, a group whose arms all
  feel the same base-frame gravity keeps a second pool with that gravity set; a group
  whose arms feel different ones (differently rotated bases) uses the linearity of G in
  g: ``G_i(q) = sum_a g_ia G(q; e_a)``, three batched RNEAs on unit-gravity models, and
  runs ABA with gravity off on ``tau - G_i(q)``.

Results are vectorised like Formation's: joint quantities (n, N), matrices (n, N, N).
:meth:`ArmBatch.aba_minv` is the hot-loop entry point (preallocated buffers).
An ArmBatch holds Pinocchio data and scratch buffers: it is not thread-safe.
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from .. import _checks
from ..errors import ParameterError
from .formation import split_inverse_mass
from .formation_inputs import as_state, check_formation_inputs
from .robot import ArmModel

__all__ = ["ArmBatch", "MINV_METHODS", "MIN_PARALLEL_BATCH"]

#: how :meth:`ArmBatch.aba_minv` / :meth:`ArmBatch.inverse_mass` get M^-1
MINV_METHODS = ("aba", "rnea_inv", "rnea")

#: a parallel call uses more than one thread only with at least this many columns per
#: thread: tiny batches gain little (1.3x at 10 columns on an idle machine) and lose
#: the most when the other core is busy (benchmarks/README.md, "Batched dynamics")
MIN_PARALLEL_BATCH = 16

_OWNER = "ArmBatch"


def _zero_gravity(model: pin.Model) -> pin.Model:
    m = pin.Model(model)
    m.gravity = pin.Motion.Zero()
    return m


def _with_gravity(model: pin.Model, g: np.ndarray) -> pin.Model:
    m = pin.Model(model)
    m.gravity = pin.Motion(np.asarray(g, dtype=float), np.zeros(3))
    return m


class _Group:
    """Arms ``idx`` sharing one model: pools and batched Pinocchio calls on (m, N) rows.

    Arrays handed to Pinocchio are C-ordered (batch, N) buffers passed transposed, i.e.
    (N, batch) Fortran-ordered, the column-major layout Pinocchio's batch algorithms
    take; outputs are written in place. A call uses ``threads`` threads only when its
    batch has at least ``MIN_PARALLEL_BATCH`` columns per thread.
    """

    def __init__(self, model: pin.Model, idx: np.ndarray, g_base: np.ndarray | None,
                 threads: int):
        self.idx = idx
        self.m = m = len(idx)
        self.N = N = model.nv
        self.threads = threads
        self.pool0 = pin.ModelPool(_zero_gravity(model), threads)
        # gravity: None (off), "shared" (one base-frame vector: its own pool) or "basis"
        self.kind: str | None = None
        if g_base is not None and np.any(g_base != 0.0):
            if np.all(g_base == g_base[0]):
                self.kind = "shared"
                self.pool_g = pin.ModelPool(_with_gravity(model, g_base[0]), threads)
            else:
                self.kind = "basis"
                self.g_base = np.ascontiguousarray(g_base)              # (m, 3)
                self.pools_e = [pin.ModelPool(_with_gravity(model, e), threads)
                                for e in np.eye(3)]
                self._gb = np.empty((3, m, N))
        # unit torques / accelerations: row i*N + k is e_k (arm i's column k)
        self.units = np.ascontiguousarray(np.tile(np.eye(N), (m, 1)))
        self.zeros = np.zeros((m, N))
        self.zeros_big = np.zeros((m * N, N))

    def bind(self, Q: np.ndarray, V: np.ndarray, T: np.ndarray, A: np.ndarray) -> None:
        """Attach the group's block of the step buffers, (m (N + 1), N) each.

        Rows [0, m) are the arms' (q, dq, tau) and their ABA; rows [m, m + mN) the M^-1
        columns: q repeated, v = 0, unit torques, and row m + i*N + k = M_i^-1 e_k.
        """
        self.Q, self.V, self.T, self.A = Q, V, T, A
        V[self.m:] = 0.0
        T[self.m:] = self.units
        self.Mbig = np.empty((self.m * self.N, self.N))
        self.Acc = np.zeros_like(Q)                     # RNEA accelerations: 0; units
        self.Acc[self.m:] = self.units

    # ------------------------------------------------------------------ primitives
    def _nth(self, batch: int) -> int:
        return self.threads if batch >= MIN_PARALLEL_BATCH * self.threads else 1

    def _aba(self, pool, Q, V, T, out) -> None:
        pin.abaInParallel(self._nth(len(Q)), pool, Q.T, V.T, T.T, out.T)

    def _rnea(self, pool, Q, V, A, out) -> None:
        pin.rneaInParallel(self._nth(len(Q)), pool, Q.T, V.T, A.T, out.T)

    def gravity(self, Q: np.ndarray) -> np.ndarray:
        """G_i(q_i) (m, N) from the model gravity (zeros when it is off)."""
        out = np.zeros((self.m, self.N))
        if self.kind == "shared":
            self._rnea(self.pool_g, Q, self.zeros, self.zeros, out)
        elif self.kind == "basis":
            self._gravity_basis(Q, out)
        return out

    def _gravity_basis(self, Q: np.ndarray, out: np.ndarray) -> None:
        """G_i = sum_a g_ia G(q_i; e_a): three RNEAs on unit-gravity models."""
        gb = self._gb
        for a in range(3):
            self._rnea(self.pools_e[a], Q, self.zeros, self.zeros, gb[a])
        np.einsum("ma,amj->mj", self.g_base, gb, out=out)

    def rnea(self, Q, V, A) -> np.ndarray:
        """RNEA_i(q, v, a) (m, N) with the model gravity: M a + C v + G."""
        out = np.empty((self.m, self.N))
        if self.kind == "shared":
            self._rnea(self.pool_g, Q, V, A, out)
        else:
            self._rnea(self.pool0, Q, V, A, out)
            if self.kind == "basis":
                out += self.gravity(Q)
        return out

    def aba(self, Q, V, T) -> np.ndarray:
        """ABA_i(q, v, tau) (m, N) with the model gravity: M^-1 (tau - C v - G)."""
        out = np.empty((self.m, self.N))
        if self.kind == "shared":
            self._aba(self.pool_g, Q, V, T, out)
        elif self.kind == "basis":
            self._aba(self.pool0, Q, V, np.ascontiguousarray(T - self.gravity(Q)), out)
        else:
            self._aba(self.pool0, Q, V, T, out)
        return out

    def _columns(self, algo, Q) -> np.ndarray:
        """(m, N, N) whose [i, :, k] is algo(q_i, 0, e_k) with gravity off."""
        Qrep = np.repeat(Q, self.N, axis=0)
        out = np.empty((self.m * self.N, self.N))
        algo(self.pool0, Qrep, self.zeros_big, self.units, out)
        return out.reshape(self.m, self.N, self.N).transpose(0, 2, 1).copy()

    def mass(self, Q) -> np.ndarray:
        """M_i (m, N, N): column k = RNEA(q_i, 0, e_k) with gravity off (eq. 1)."""
        return self._columns(self._rnea, Q)

    def minv(self, Q, method: str) -> np.ndarray:
        """M_i^-1 (m, N, N), by ABA columns or by inverting the RNEA mass matrix (eq. 2)."""
        if method != "aba":
            return np.linalg.inv(self.mass(Q))
        return self._columns(self._aba, Q)

    # ------------------------------------------------------------------ hot step
    def step(self, method: str) -> None:
        """Fill ``A[:m]`` with ABA(q, dq, tau) and ``A[m:]`` with the M^-1 columns.

        The bound buffers already hold the inputs (see :meth:`bind`). Methods:

        * ``"aba"``: ABA(q, dq, tau) and ABA(q, 0, e_k), fused into one call of batch
          m (N + 1) when the pool's gravity is off;
        * ``"rnea_inv"``: ABA(q, dq, tau), and M^-1 = inv(M) with M by RNEA(q, 0, e_k);
        * ``"rnea"``: one RNEA call gives C dq (+ G) and the M columns, then
          M^-1 = inv(M) and ddq = M^-1 (tau - C dq - G).
        """
        m, N = self.m, self.N
        Q, V, T, A = self.Q, self.V, self.T, self.A
        shared = self.kind == "shared"
        if self.kind == "basis":                    # tau - G_i(q_i), then gravity off
            self._gravity_basis(Q[:m], A[:m])
            np.subtract(T[:m], A[:m], out=T[:m])
        if method == "rnea":
            if shared:
                self._rnea(self.pool_g, Q[:m], V[:m], self.Acc[:m], A[:m])
                self._rnea(self.pool0, Q[m:], V[m:], self.Acc[m:], A[m:])
            else:
                self._rnea(self.pool0, Q, V, self.Acc, A)
            Minv = np.linalg.inv(A[m:].reshape(m, N, N))
            np.einsum("mij,mj->mi", Minv, T[:m] - A[:m], out=A[:m])
            A[m:].reshape(m, N, N)[...] = Minv
        elif method == "rnea_inv":
            self._aba(self.pool_g if shared else self.pool0, Q[:m], V[:m], T[:m], A[:m])
            self._rnea(self.pool0, Q[m:], V[m:], T[m:], self.Mbig)
            A[m:].reshape(m, N, N)[...] = np.linalg.inv(self.Mbig.reshape(m, N, N))
        elif shared:
            self._aba(self.pool_g, Q[:m], V[:m], T[:m], A[:m])
            self._aba(self.pool0, Q[m:], V[m:], T[m:], A[m:])
        else:
            self._aba(self.pool0, Q, V, T, A)                   # fused: batch m(N+1)

    def step_aba(self) -> None:
        """Fill ``A[:m]`` with ABA(q, dq, tau) alone (rows [0, m) of the bound buffers)."""
        m = self.m
        Q, V, T, A = self.Q, self.V, self.T, self.A
        if self.kind == "basis":
            self._gravity_basis(Q[:m], A[:m])
            np.subtract(T[:m], A[:m], out=T[:m])
        self._aba(self.pool_g if self.kind == "shared" else self.pool0, Q[:m], V[:m], T[:m],
                  A[:m])

    def step_minv(self, Qc: np.ndarray, Ac: np.ndarray) -> None:
        """``Ac`` (m N, N) = the M^-1 columns ABA(q_i, 0, e_k) of ``Qc`` (q repeated N times)."""
        self._aba(self.pool0, Qc, self.zeros_big, self.units, Ac)


class ArmBatch:
    """n arms at base poses, their dynamics batched per model group (no combined model).

    Parameters (as :class:`mmctl.models.formation.Formation`)
    ----------
    arms : list[ArmModel]
        same number of joints N each (the same or different robots)
    base_poses : list[pin.SE3| 4x4] | None
        world pose of each arm's base (None: identity); only the rotation matters, and
        only in physical gravity mode
    gravity : "paper" | "physical" | "none"
    paper_gravity : (N,) or (n, N)
        the constant G of the paper mode (Table 3: [9.8, 9.8])
    world_gravity : (3,) | None
        physical mode only; by default the arms' common ``default_gravity``
    threads : int >= 1
        ``num_threads`` of the Pinocchio parallel calls
    minv_method : "aba" | "rnea_inv" | "rnea"
        how :meth:`aba_minv` gets (ddq, M^-1) (see :meth:`_Group.step`): ABA for both
        (default, Pinocchio only), ABA + inv(M by RNEA), or RNEA only + inv
    """

    def __init__(self, arms: Sequence[ArmModel], base_poses: Sequence[Any] | None = None,
                 gravity: str = "paper", paper_gravity: Any = (9.8, 9.8), *,
                 world_gravity: Any = None, threads: int = 1, minv_method: str = "aba"):
        _checks.choice(_OWNER, "minv_method", minv_method, MINV_METHODS)
        _checks.positive_int(_OWNER, "threads", threads)
        inp = check_formation_inputs(_OWNER, arms, base_poses, gravity, paper_gravity,
                                     world_gravity)
        self.arms: list[ArmModel] = inp.arms
        self.base_poses: list[pin.SE3] = inp.base_poses
        self.gravity_mode: str = gravity
        self.n: int = inp.n
        self.dof: int = inp.dof
        self.threads: int = int(threads)
        self.minv_method: str = minv_method
        self._shape = (self.n, self.dof)
        self.paper_gravity: np.ndarray = inp.paper_gravity
        self.world_gravity: np.ndarray = inp.world_gravity
        self._paper = gravity == "paper"
        poses = self.base_poses
        if gravity == "physical":
            R = np.stack([p.rotation for p in poses])                 # (n, 3, 3)
            g_base = np.einsum("nab,a->nb", R, self.world_gravity)    # R_i^T g
        else:
            g_base = None
        self.groups: list[_Group] = [
            _Group(model, idx, None if g_base is None else g_base[idx], self.threads)
            for model, idx in self._group_arms()]
        self._in_order = len(self.groups) == 1          # one group holding 0..n-1 in order
        self._alloc_step()

    # ------------------------------------------------------------------ building
    def _group_arms(self) -> list[tuple[pin.Model, np.ndarray]]:
        """(model, arm indices) per distinct model, in order of first appearance."""
        by_id: dict[int, int] = {}
        models: list[pin.Model] = []
        members: list[list[int]] = []
        for i, arm in enumerate(self.arms):
            g = by_id.get(id(arm.model))
            if g is None:
                g = next((j for j, mj in enumerate(models) if mj == arm.model), None)
                if g is None:
                    g = len(models)
                    models.append(arm.model)
                    members.append([])
                by_id[id(arm.model)] = g
            members[g].append(i)
        return [(mdl, np.asarray(ix, dtype=np.intp)) for mdl, ix in zip(models, members)]

    def _alloc_step(self) -> None:
        """Step buffers: one block of m (N + 1) rows per group (see :meth:`_Group.bind`).

        ``_src[r]``: the arm whose q fills row r (every row of a block holds one arm's q);
        ``_arm_rows[i]``: arm i's row; ``_col_rows[i*N + k]``: the row of M_i^-1 e_k.
        """
        n, N = self._shape
        rows = n * (N + 1)
        self._Q, self._V, self._T, self._A = (np.zeros((rows, N)) for _ in range(4))
        src = np.empty(rows, dtype=np.intp)
        arm_rows = np.empty(n, dtype=np.intp)
        col_rows = np.empty(n * N, dtype=np.intp)
        r0 = 0
        for grp in self.groups:
            m = grp.m
            blk = slice(r0, r0 + m * (N + 1))
            grp.bind(self._Q[blk], self._V[blk], self._T[blk], self._A[blk])
            src[r0:r0 + m] = grp.idx
            src[r0 + m:blk.stop] = np.repeat(grp.idx, N)
            arm_rows[grp.idx] = r0 + np.arange(m)
            col_rows[(grp.idx[:, None] * N + np.arange(N)).reshape(-1)] = \
                r0 + m + np.arange(m * N)
            r0 = blk.stop
        self._src, self._arm_rows, self._col_rows = src, arm_rows, col_rows
        self._ddq = np.empty(n * N)
        self._minv = np.empty((n, N, N))
        # minv_flat's buffers: the column rows of every group, in group order
        self._Qc, self._Ac = np.zeros((n * N, N)), np.zeros((n * N, N))
        self._csrc = np.concatenate([np.repeat(g.idx, N) for g in self.groups])
        order = np.concatenate([(g.idx[:, None] * N + np.arange(N)).reshape(-1)
                                for g in self.groups])
        self._ccol = np.empty(n * N, dtype=np.intp)
        self._ccol[order] = np.arange(n * N)
        self._minv_c = np.empty((n, N, N))

    @property
    def joint_names(self) -> list[list[str]]:
        """Per arm, its joint names."""
        return [arm.joint_names for arm in self.arms]

    # ------------------------------------------------------------------ helpers
    def _arr(self, x: Any, name: str) -> np.ndarray:
        return as_state(_OWNER, name, x, self._shape)

    def _per_group(self, fn, *arrays: np.ndarray, tail: tuple[int, ...] = ()) -> np.ndarray:
        """Apply ``fn(group, *rows)`` per group and scatter into an (n, N, *tail) result."""
        if self._in_order:
            return fn(self.groups[0], *(np.ascontiguousarray(a) for a in arrays))
        out = np.empty(self._shape + tail)
        for grp in self.groups:
            out[grp.idx] = fn(grp, *(np.ascontiguousarray(a[grp.idx]) for a in arrays))
        return out

    def _effective_tau(self, tau: Any, tau_ext: Any) -> np.ndarray:
        """tau (+ tau_ext) (- paper G), (n, N)."""
        t = self._arr(tau, "tau")
        if tau_ext is not None:
            t = t + self._arr(tau_ext, "tau_ext")
        return t - self.paper_gravity if self._paper else t

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q: Any) -> np.ndarray:
        """M_i(q_i) (n, N, N) by RNEA columns with gravity off (eq. 1)."""
        return self._per_group(_Group.mass, self._arr(q, "q"), tail=(self.dof,))

    def inverse_mass(self, q: Any) -> np.ndarray:
        """H_i = M_i^-1 (n, N, N) by ABA columns (eq. 2), or as ``minv_method`` says."""
        return self._per_group(lambda g, Q: g.minv(Q, self.minv_method), self._arr(q, "q"),
                               tail=(self.dof,))

    def split_inverse_mass(self, q: Any) -> tuple[np.ndarray, np.ndarray]:
        """(Ht (n, N), HT (n, N, N)): diagonal and off-diagonal parts of M^-1 (eq. 3)."""
        return split_inverse_mass(self.inverse_mass(q))


    def gravity(self, q: Any) -> np.ndarray:
        """G_i(q_i) (n, N): the paper's constant, the model's gravity torque, or zeros."""
        qa = self._arr(q, "q")
        if self.gravity_mode == "paper":
            return self.paper_gravity.copy()
        if self.gravity_mode == "none":
            return np.zeros(self._shape)
        return self._per_group(_Group.gravity, qa)

    def nonlinear_effects(self, q: Any, dq: Any) -> np.ndarray:
        """C_i dq_i + G_i (n, N) (RNEA with zero acceleration, plus paper G)."""
        qa, va = self._arr(q, "q"), self._arr(dq, "dq")
        return self.inverse_dynamics(qa, va, np.zeros(self._shape))

    def inverse_dynamics(self, q: Any, dq: Any, ddq: Any) -> np.ndarray:
        """tau_i = M_i ddq_i + C_i dq_i + G_i (n, N) by RNEA (eq. 1), plus paper G."""
        tau = self._per_group(_Group.rnea, self._arr(q, "q"), self._arr(dq, "dq"),
                              self._arr(ddq, "ddq"))
        if self._paper:
            tau = tau + self.paper_gravity
        return tau

    def forward_dynamics(self, q: Any, dq: Any, tau: Any, tau_ext: Any = None) -> np.ndarray:
        """ddq (n, N) = M^-1 (tau + tau_ext - C dq - G) by ABA (eqs. 1-2)."""
        qa, va = self._arr(q, "q"), self._arr(dq, "dq")
        return self._per_group(_Group.aba, qa, va, self._effective_tau(tau, tau_ext))

    def dynamics_step(self, q: Any, dq: Any, tau: Any, tau_ext: Any = None
                      ) -> tuple[np.ndarray, np.ndarray]:
        """(ddq (n, N), H = M^-1 (n, N, N)), checked and freshly allocated."""
        qa, va = self._arr(q, "q"), self._arr(dq, "dq")
        t = np.ascontiguousarray(self._effective_tau(tau, tau_ext)).reshape(-1)
        ddq, Minv = self.aba_minv(np.ascontiguousarray(qa).reshape(-1),
                                  np.ascontiguousarray(va).reshape(-1), t)
        return ddq.reshape(self._shape).copy(), Minv.copy()

    def aba_minv(self, q_flat: np.ndarray, dq_flat: np.ndarray, tau_flat: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        """One step for hot loops: ``(ddq_free (nN,), Minv (n, N, N))``.

        ``ddq_free = ABA(q, dq, tau_flat)`` per arm (``tau_flat`` is the full joint
        torque: in paper gravity mode subtract ``paper_gravity`` yourself, as with
        :meth:`Formation.aba_minv`) and the per-arm blocks M_i^-1. Since ABA is affine
        in the torque, ``ddq_free + Minv @ u`` (per arm) is ABA at ``tau + u``.
        Inputs are flat (nN,) float arrays, arm-major; only their sizes are checked.
        Both outputs are preallocated buffers, overwritten by the next call: copy them
        to keep them. ``Minv[i, k]`` is M_i^-1 e_k (its column k; M_i^-1 is symmetric
        up to rounding).
        """
        n, N = self._shape
        nv = n * N
        if q_flat.size != nv or dq_flat.size != nv or tau_flat.size != nv:
            raise ParameterError(f"{_OWNER}.aba_minv: q, dq, tau must have {nv} entries, got "
                                 f"{q_flat.size}, {dq_flat.size}, {tau_flat.size}")
        q2, v2, t2 = (np.reshape(x, self._shape) for x in (q_flat, dq_flat, tau_flat))
        np.take(q2, self._src, axis=0, out=self._Q)
        rows = self._arm_rows
        self._V[rows] = v2
        self._T[rows] = t2
        method = self.minv_method
        for grp in self.groups:
            grp.step(method)
        np.take(self._A, rows, axis=0, out=self._ddq.reshape(n, N))
        np.take(self._A, self._col_rows, axis=0, out=self._minv.reshape(n * N, N))
        return self._ddq, self._minv

    def minv_flat(self, q_flat: np.ndarray) -> np.ndarray:
        """Hot loops: M_i^-1(q_i) (n, N, N) alone, as :meth:`aba_minv` returns them (its
        ABA columns bit for bit; inv(M) for the RNEA methods) in a buffer the next call
        overwrites: the engine's controller model at the measured q (``[sensors]``)."""
        n, N = self._shape
        if q_flat.size != n * N:
            raise ParameterError(f"{_OWNER}.minv_flat: q must have {n * N} entries, got "
                                 f"{q_flat.size}")
        q2 = np.reshape(q_flat, self._shape)
        out = self._minv_c.reshape(n * N, N)
        if self.minv_method != "aba":
            out[...] = self._per_group(lambda g, Q: np.linalg.inv(g.mass(Q)), q2,
                                       tail=(N,)).reshape(n * N, N)
            return self._minv_c
        np.take(q2, self._csrc, axis=0, out=self._Qc)
        r0 = 0
        for grp in self.groups:
            blk = slice(r0, r0 + grp.m * N)
            grp.step_minv(self._Qc[blk], self._Ac[blk])
            r0 = blk.stop
        np.take(self._Ac, self._ccol, axis=0, out=out)
        return self._minv_c

    def aba_flat(self, q_flat: np.ndarray, dq_flat: np.ndarray, tau_flat: np.ndarray
                 ) -> np.ndarray:
        """Hot loops: ABA(q, dq, tau) (nN,) alone, the rows of :meth:`aba_minv`'s
        ``ddq_free`` (same inputs, same buffer: overwritten by the next call)."""
        n, N = self._shape
        nv = n * N
        if q_flat.size != nv or dq_flat.size != nv or tau_flat.size != nv:
            raise ParameterError(f"{_OWNER}.aba_flat: q, dq, tau must have {nv} entries, got "
                                 f"{q_flat.size}, {dq_flat.size}, {tau_flat.size}")
        rows = self._arm_rows
        self._Q[rows] = np.reshape(q_flat, self._shape)
        self._V[rows] = np.reshape(dq_flat, self._shape)
        self._T[rows] = np.reshape(tau_flat, self._shape)
        for grp in self.groups:
            grp.step_aba()
        np.take(self._A, rows, axis=0, out=self._ddq.reshape(n, N))
        return self._ddq

    def neutral(self) -> np.ndarray:
        """Zero configuration (n, N)."""
        return np.zeros(self._shape)

    def __repr__(self) -> str:
        return (f"ArmBatch(n={self.n}, dof={self.dof}, gravity={self.gravity_mode!r}, "
                f"groups={len(self.groups)}, threads={self.threads})")
