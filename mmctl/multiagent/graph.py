"""Leader-follower communication digraph (paper Section 2.2).

Conventions (docs/equations.md §2):

* ``adjacency[i, j] = a_ij = 1`` means follower ``i`` *receives* from follower ``j``
  (information flows along the directed edge ``j -> i``).
* ``d_i = sum_j a_ij`` (in-degree), ``D = diag(d)``, Laplacian ``L = D - A``.
* ``pinned[i] = b_i = 1`` means follower ``i`` receives from the leader; ``B = diag(b)``.
* information matrix ``𝓗 = L + B``.

The leader must reach every follower through directed paths; then ``𝓗`` is
nonsingular and all its eigenvalues have positive real part (Lemma 3's premise).

Indices in the Python API are 0-based; human-readable names in messages are 1-based
as in the paper (``follower 5`` is index 4).
"""
from __future__ import annotations

from collections import deque
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from ..errors import GraphError, ParameterError

__all__ = ["CommGraph", "paper_default_graph", "PAPER_DEFAULT_EDGES", "PAPER_DEFAULT_PINNED",
           "GRAPHS", "graph_edges"]


def _name(i: int) -> str:
    return f"follower {i + 1}"


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _as_binary_array(value: Any, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise GraphError(f"CommGraph.{what} must be a numeric 0/1 array, got {value!r}") from exc
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(k) for k in np.argwhere(~np.isfinite(arr))[0])
        raise GraphError(f"CommGraph.{what} must be finite, entry {bad} is {arr[bad]!r}")
    nonbin = (arr != 0.0) & (arr != 1.0)
    if np.any(nonbin):
        bad = tuple(int(k) for k in np.argwhere(nonbin)[0])
        raise GraphError(f"CommGraph.{what} must be binary (0 or 1), entry {bad} is {arr[bad]!r}")
    return arr


class CommGraph:
    """Communication digraph of n followers plus one leader (Section 2.2).

    Parameters
    ----------
    adjacency : (n, n) array of 0/1, ``adjacency[i, j] = 1``: i receives from j.
        No self-loops (zero diagonal).
    pinned : (n,) array of 0/1, ``pinned[i] = 1``: i receives from the leader.

    Raises :class:`mmctl.errors.GraphError` (a ``ParameterError``) for a non-square,
    non-binary or non-finite matrix, a self-loop, a ``pinned`` of the wrong length,
    or a leader that does not reach every follower; in the last case the message
    names the unreachable followers (``follower 5 (index 4)``) and the exception
    carries ``unreachable`` (tuple of 0-based indices).

    Attributes (read-only numpy arrays): ``n``, ``adjacency`` (A), ``pinned`` (b),
    ``degree`` (d), ``laplacian`` (L = D - A), ``B`` (diag b), ``info_matrix``
    (𝓗 = L + B), ``hops`` (directed hop distance from the leader; pinned = 1).
    """

    def __init__(self, adjacency: Any, pinned: Any):
        A = _as_binary_array(adjacency, "adjacency")
        if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] < 1:
            raise GraphError(
                f"CommGraph.adjacency must be a non-empty square (n, n) matrix, got shape {A.shape}")
        n = A.shape[0]
        loops = np.flatnonzero(np.diag(A))
        if loops.size:
            names = ", ".join(f"{_name(int(i))} (index {int(i)})" for i in loops)
            raise GraphError(f"CommGraph.adjacency has self-loops (nonzero diagonal) at {names}")
        b = _as_binary_array(pinned, "pinned")
        if b.shape != (n,):
            raise GraphError(
                f"CommGraph.pinned must have shape ({n},) to match the {n}x{n} adjacency, "
                f"got shape {b.shape}")
        hops = self._hops(A, b)
        unreachable = np.flatnonzero(hops < 0)
        if unreachable.size:
            names = ", ".join(f"{_name(int(i))} (index {int(i)})" for i in unreachable)
            err = GraphError(
                f"CommGraph: the leader does not reach {names}: no directed path from the leader "
                f"(pinned followers: {[int(i) + 1 for i in np.flatnonzero(b)] or 'none'}, 1-based); "
                "pin one of them or add an edge from a reachable follower")
            err.unreachable = tuple(int(i) for i in unreachable)
            raise err
        self._n = n
        self._A = _readonly(A)
        self._b = _readonly(b)
        self._d = _readonly(A.sum(axis=1))
        self._L = _readonly(np.diag(self._d) - A)
        self._B = _readonly(np.diag(b))
        self._H = _readonly(self._L + self._B)
        self._hops_arr = _readonly(hops)

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_edges(cls, n: int, edges: Iterable[Sequence[int]] = (),
                   pinned: Iterable[int] | np.ndarray = ()) -> "CommGraph":
        """Build from 0-based edges ``(j, i)`` meaning *i receives from j* (edge j -> i).

        ``pinned`` is an iterable of 0-based indices of the followers that receive from
        the leader (a boolean numpy mask of length n is also accepted). Duplicate edges
        are rejected, as are indices outside ``0..n-1``.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise GraphError(f"CommGraph.n must be an integer >= 1, got {n!r}")
        A = np.zeros((n, n))
        for e in edges:
            try:
                j, i = (int(x) for x in e)
            except (TypeError, ValueError) as exc:
                raise GraphError(f"CommGraph edge must be a pair (j, i) of ints, got {e!r}") from exc
            for k in (j, i):
                if not 0 <= k < n:
                    raise GraphError(f"CommGraph edge {tuple(e)!r}: index {k} outside 0..{n - 1}")
            if A[i, j]:
                raise GraphError(f"CommGraph edge {tuple(e)!r} given twice")
            A[i, j] = 1.0  # self-loop (i == j) is caught by __init__
        b = np.zeros(n)
        p = np.asarray(list(pinned) if not isinstance(pinned, np.ndarray) else pinned)
        if p.dtype == bool:
            if p.shape != (n,):
                raise GraphError(f"CommGraph.pinned mask must have shape ({n},), got {p.shape}")
            b[p] = 1.0
        else:
            for k in p.ravel():
                if not float(k).is_integer() or not 0 <= int(k) < n:
                    raise GraphError(f"CommGraph.pinned index {k!r} outside 0..{n - 1}")
                b[int(k)] = 1.0
        return cls(A, b)

    @staticmethod
    def _hops(A: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Directed hop distance from the leader (leader -> pinned = 1); -1 if unreachable."""
        n = A.shape[0]
        hops = np.full(n, -1, dtype=int)
        queue = deque()
        for i in np.flatnonzero(b):
            hops[i] = 1
            queue.append(int(i))
        while queue:
            j = queue.popleft()
            for i in np.flatnonzero(A[:, j]):  # followers that receive from j
                if hops[i] < 0:
                    hops[i] = hops[j] + 1
                    queue.append(int(i))
        return hops

    # ---------------------------------------------------------------- properties
    @property
    def n(self) -> int:
        return self._n

    @property
    def adjacency(self) -> np.ndarray:
        return self._A

    @property
    def pinned(self) -> np.ndarray:
        return self._b

    @property
    def degree(self) -> np.ndarray:
        return self._d

    @property
    def laplacian(self) -> np.ndarray:
        return self._L

    @property
    def B(self) -> np.ndarray:
        return self._B

    @property
    def info_matrix(self) -> np.ndarray:
        return self._H

    @property
    def hops(self) -> np.ndarray:
        return self._hops_arr

    @property
    def edges(self) -> list[tuple[int, int]]:
        """0-based edges ``(j, i)`` (i receives from j), sorted by receiver then sender."""
        return [(int(j), int(i)) for i, j in np.argwhere(self._A)]

    def neighbors(self, i: int) -> list[int]:
        """0-based indices j with a_ij = 1 (the followers i receives from)."""
        return [int(j) for j in np.flatnonzero(self._A[i])]

    # ----------------------------------------------------------------- scenario I/O
    def to_dict(self) -> dict[str, Any]:
        """Plain-data form for scenario files (1-based, like the paper's names).

        ``{"n": 7, "index_base": 1, "edges": [[sender, receiver], ...], "pinned": [1, 4]}``
        """
        return {
            "n": self._n,
            "index_base": 1,
            "edges": [[j + 1, i + 1] for j, i in self.edges],
            "pinned": [int(i) + 1 for i in np.flatnonzero(self._b)],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "CommGraph":
        """Inverse of :meth:`to_dict`.

        Accepts either ``{"n", "edges", "pinned", "index_base"}`` (edges are
        ``[sender, receiver]`` pairs, ``pinned`` a list of follower numbers;
        ``index_base`` is 1 (default, the paper's numbering) or 0), or
        ``{"adjacency": (n, n) 0/1 rows, "pinned": (n,) 0/1 mask}``.
        Unknown keys are rejected.
        """
        if not isinstance(data, Mapping):
            raise GraphError(f"CommGraph.from_dict expects a mapping, got {type(data).__name__}")
        if "adjacency" in data:
            extra = set(data) - {"adjacency", "pinned"}
            if extra:
                raise GraphError(f"CommGraph.from_dict: unknown key(s) {sorted(extra)}")
            if "pinned" not in data:
                raise GraphError("CommGraph.from_dict: missing key 'pinned'")
            return cls(data["adjacency"], data["pinned"])
        extra = set(data) - {"n", "edges", "pinned", "index_base"}
        if extra:
            raise GraphError(f"CommGraph.from_dict: unknown key(s) {sorted(extra)}")
        for key in ("n", "pinned"):
            if key not in data:
                raise GraphError(f"CommGraph.from_dict: missing key {key!r}")
        base = data.get("index_base", 1)
        if base not in (0, 1) or isinstance(base, bool):
            raise GraphError(f"CommGraph.index_base must be 0 or 1, got {base!r}")
        try:
            edges = [(int(e[0]) - base, int(e[1]) - base) for e in data.get("edges", [])]
            pinned = [int(k) - base for k in data["pinned"]]
            for e in data.get("edges", []):
                if len(e) != 2:
                    raise ValueError(e)
        except (TypeError, ValueError, IndexError) as exc:
            raise GraphError(f"CommGraph.from_dict: edges must be [sender, receiver] pairs and "
                             f"pinned a list of ints, got edges={data.get('edges')!r}, "
                             f"pinned={data['pinned']!r}") from exc
        return cls.from_edges(data["n"], edges, pinned)

    # ----------------------------------------------------------------- misc
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CommGraph):
            return NotImplemented
        return np.array_equal(self._A, other._A) and np.array_equal(self._b, other._b)

    def __hash__(self) -> int:
        return hash((self._A.tobytes(), self._b.tobytes()))

    def __repr__(self) -> str:
        pins = [int(i) + 1 for i in np.flatnonzero(self._b)]
        edges = [(j + 1, i + 1) for j, i in self.edges]
        return f"CommGraph(n={self._n}, pinned={pins}, edges(sender->receiver, 1-based)={edges})"


#: A-3 choice for Figure 3 (0-based (sender, receiver) edges). Two chains from the two
#: pinned followers (1 -> 2 -> 3 and 4 -> 5 -> 6, 1-based), follower 7 hearing both
#: chain ends (3 -> 7, 6 -> 7), and a bidirectional cross link 2 <-> 5 between the
#: chains. Hops from the leader: f1, f4: 1; f2, f5: 2; f3, f6: 3; f7: 4.
PAPER_DEFAULT_EDGES: tuple[tuple[int, int], ...] = (
    (0, 1), (1, 2),      # 1 -> 2 -> 3
    (3, 4), (4, 5),      # 4 -> 5 -> 6
    (2, 6), (5, 6),      # 3 -> 7, 6 -> 7
    (1, 4), (4, 1),      # cross link 2 <-> 5
)
#: followers 1 and 4 (1-based) receive from the leader
PAPER_DEFAULT_PINNED: tuple[int, ...] = (0, 3)


def paper_default_graph() -> CommGraph:
    """The 7-follower digraph chosen for Figure 3 (ambiguity A-3; the figure is lost).

    Leader pins followers 1 and 4 only (1-based). Edges (sender -> receiver):
    1->2, 2->3, 4->5, 5->6, 3->7, 6->7 and the cross link 2<->5. Followers 2, 5 are
    2 hops from the leader, 3, 6 are 3 hops and 7 is 4 hops, so most followers see the
    leader only through the observer chain. The 2<->5 link adds a directed cycle (so
    𝓗 is not triangular in any ordering) and follower 7 has two in-neighbours.
    See docs/notes/multiagent_qppc_faults.md (A-3).
    """
    return CommGraph.from_edges(7, PAPER_DEFAULT_EDGES, PAPER_DEFAULT_PINNED)


#: the graph kinds of :func:`graph_edges`
GRAPHS = ("chain", "tree", "ring")


def graph_edges(n: int, kind: str) -> tuple[list[list[int]], list[int]]:
    """``mmctl bench --arms N --graph KIND``'s formations: 1-based ``(edges [from, to],
    pinned)`` of a chain (1 → 2 → … → n), a binary tree
    (k → 2k, 2k+1) or a ring (the chain closed n → 1), the leader pinned to arm 1."""
    if kind not in GRAPHS:
        raise ParameterError(f"--graph must be one of {', '.join(GRAPHS)}, got {kind!r}")
    if kind == "chain":
        edges = [[i, i + 1] for i in range(1, n)]
    elif kind == "tree":
        edges = [[(i // 2), i] for i in range(2, n + 1)]
    else:
        edges = [[i, i + 1] for i in range(1, n)] + ([[n, 1]] if n > 2 else [])
    return edges, [1]
