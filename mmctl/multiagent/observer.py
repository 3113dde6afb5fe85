"""Dynamic distributed observer (paper eqs. 6-8, Lemma 3).

Per follower i and joint s (docs/equations.md §3)::

    q̂̇_i = v_i − g1 [Σ_j a_ij (q̂_i − q̂_j) + b_i (q̂_i − q_L)]                         (6)
    v̇_i = h_i − g2 [Σ_j a_ij (q̂_i − q̂_j) + b_i (q̂_i − q_L)]
              − g3 [Σ_j a_ij (v_i − v_j) + b_i (v_i − v_0)]                           (7)
    ḣ_i = −(g4/(b_i + d_i)) [Σ_j a_ij (h_i − h_j) + b_i (h_i − h_0)]
              + (1/(b_i + d_i)) [Σ_j a_ij ḣ_j + b_i ḣ_0]                              (8)

Stacked over followers (columns = joints) the bracket of (6)-(7) is
``𝓗 X − b q_Lᵀ`` because ``L 1 = 0``, so the laws are one matrix product each.
Law (8) is implicit in the neighbours' ḣ_j; stacked it is the linear system
``𝓗 ḣ = −g4 𝓗 (h − 1 h_0ᵀ) + b ḣ_0ᵀ`` (``h_law='coupled'``, solved with an LU of 𝓗
factorised once), whose unique solution is ``ḣ_i = ḣ_0 − g4 (h_i − h_0)``
(``h_law='closed'``) because ``𝓗 1 = b``.

Locality. Laws (6)-(7) are local: row i uses rows j with a_ij = 1, itself and, only if
b_i = 1, the leader's q_L, v_0. In (8) no follower's ḣ_i depends on another
follower's state (closed form: only h_i), but for an unpinned follower it depends on
the leader's h_0 and ḣ_0: eq. 8 is an algebraic loop over the neighbours' ḣ_j, and
resolving that loop (what the coupled form does, and what instantaneous multi-hop
exchange of ḣ_j would do) carries h_0, ḣ_0 to every follower. That is a property of
the paper's law, not of either implementation; see
docs/notes/multiagent_qppc_faults.md ("observer locality").

Observation errors ``Ep = q̂ − q_L``, ``Ev = v − v_0``, ``Eh = h − h_0`` obey the linear
system (per joint)::

    d/dt [Ep; Ev; Eh] = [[−g1 𝓗, I, 0], [−g2 𝓗, −g3 𝓗, I], [0, 0, −g4 I]] [Ep; Ev; Eh]

(:meth:`DistributedObserver.error_system_matrix`), Hurwitz for g1..g4 > 0 when the
eigenvalues μ of 𝓗 have positive real part (each μ gives the roots of
λ² + (g1+g3) μ λ + g1 g3 μ² + g2 μ = 0, plus λ = −g4).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import lu_factor

from ..errors import ParameterError
from .graph import CommGraph
from .._kdata import KernelData, ipack, pack
from .._params import pack_params
from .kernels import OBS_FORMATION, observer_calc
from .leader import LeaderSignal
from .params import H_LAWS, ObserverParams  # noqa: F401

__all__ = ["ObserverParams", "DistributedObserver"]

class DistributedObserver:
    """Eqs. 6-8 for n followers (``graph.n``) and any number N of joints.

    Dynamic state (owned by the engine): ``qhat``, ``v``, ``h``, each (n, N).
    Paper initial state (Section 4.1): q̂(0) = 0.2, v(0) = h(0) = 0.
    """

    def __init__(self, params: ObserverParams, graph: CommGraph):
        if not isinstance(params, ObserverParams):
            raise ParameterError(f"DistributedObserver.params must be ObserverParams, got {params!r}")
        if not isinstance(graph, CommGraph):
            raise ParameterError(f"DistributedObserver.graph must be a CommGraph, got {graph!r}")
        self.params = params
        self.graph = graph
        self._H = np.asarray(graph.info_matrix, dtype=float)
        self._b = np.asarray(graph.pinned, dtype=float)[:, None]  # (n, 1)
        self._lu = lu_factor(self._H) if params.h_law == "coupled" else None
        self._kd = self.kernel_data()

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """The observer's kernel data (layout: ``mmctl.multiagent.kernels`` OB_*/IOB_*):
        gains, pinning vector and the information matrix in CSR form (O(edges)), plus
        the dense LU factors of 𝓗 for the coupled ḣ form only."""
        H = self._H
        n = H.shape[0]
        rows, cols = np.nonzero(H)                  # row-major: columns increasing
        ptr = np.zeros(n + 1, dtype=np.int64)
        np.add.at(ptr, rows + 1, 1)
        ptr = np.cumsum(ptr)
        p = self.params
        if self._lu is not None:
            lu, piv = self._lu
            lu_flat, piv = np.ascontiguousarray(lu).ravel(), np.asarray(piv, dtype=np.int64)
        else:
            lu_flat, piv = np.zeros(0), np.arange(n, dtype=np.int64)
        prm = pack(pack_params(p), self._b[:, 0], H[rows, cols], lu_flat)
        iprm = ipack(n, int(self._lu is not None), rows.size, ptr, cols, piv, OBS_FORMATION)
        return KernelData(prm=prm, iprm=iprm)

    @property
    def n(self) -> int:
        return self.graph.n

    def _check(self, name: str, x: np.ndarray, N: int) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n, N):
            raise ParameterError(
                f"DistributedObserver.derivatives: {name} must have shape ({self.n}, {N}), "
                f"got {x.shape}")
        return x

    def derivatives(self, qhat: np.ndarray, v: np.ndarray, h: np.ndarray,
                    leader: LeaderSignal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(qhat_dot, v_dot, h_dot)``, each (n, N): eqs. 6, 7, 8.

        ``leader`` holds q_L, v_0, h_0, ḣ_0 as (N,) arrays. Row i of each output uses
        only rows j with a_ij = 1, row i itself and, if b_i = 1, the leader.
        """
        qL = np.asarray(leader.q, dtype=float)
        N = qL.shape[0]
        qhat, v, h = (np.ascontiguousarray(self._check(k, x, N))
                      for k, x in (("qhat", qhat), ("v", v), ("h", h)))
        lead = np.empty((4, N))
        lead[0] = qL
        lead[1] = leader.v
        lead[2] = leader.h
        lead[3] = leader.jerk
        # Σ_j a_ij (x_i − x_j) + b_i (x_i − x_L)  ==  (𝓗 x − b x_Lᵀ)_i   (L 1 = 0);
        # eq. 8 resolved (h_law 'closed') or solved with the LU of 𝓗 ('coupled')
        qhat_dot, v_dot, h_dot = (np.empty((self.n, N)) for _ in range(3))
        observer_calc(self._kd.prm, self._kd.iprm, qhat, v, h, lead, qhat_dot, v_dot, h_dot)
        return qhat_dot, v_dot, h_dot

    def errors(self, qhat: np.ndarray, v: np.ndarray, h: np.ndarray,
               leader: LeaderSignal) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Observation errors (Ep, Ev, Eh) = (q̂ − q_L, v − v_0, h − h_0), each (n, N)."""
        return (np.asarray(qhat) - np.asarray(leader.q)[None, :],
                np.asarray(v) - np.asarray(leader.v)[None, :],
                np.asarray(h) - np.asarray(leader.h)[None, :])

    def error_system_matrix(self) -> np.ndarray:
        """(3n, 3n) matrix M of the linear error dynamics d/dt[Ep; Ev; Eh] = M [Ep; Ev; Eh]
        (the same for every joint); its eigenvalues set the exponential rate of Lemma 3."""
        g, H, n = self.params, self._H, self.n
        I, Z = np.eye(n), np.zeros((n, n))
        return np.block([[-g.g1 * H, I, Z],
                         [-g.g2 * H, -g.g3 * H, I],
                         [Z, Z, -g.g4 * I]])
