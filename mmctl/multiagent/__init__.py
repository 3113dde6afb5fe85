"""Layer 2: communication graph, leader trajectory, dynamic distributed observer.

See docs/architecture.md (``multiagent`` contract) and docs/equations.md §s 2-3.
"""
from __future__ import annotations

from .._lazy import lazy_exports

#: public name -> the submodule that defines it (imported on first use)
_WHERE = {"CommGraph": "graph", "paper_default_graph": "graph",
          "PAPER_DEFAULT_EDGES": "graph", "PAPER_DEFAULT_PINNED": "graph",
          "LeaderSignal": "leader", "SinusoidLeader": "leader",
          "ObserverParams": "observer", "DistributedObserver": "observer"}

__all__ = ["CommGraph", "paper_default_graph", "PAPER_DEFAULT_EDGES", "PAPER_DEFAULT_PINNED",
           "LeaderSignal", "SinusoidLeader", "ObserverParams", "DistributedObserver"]

__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
