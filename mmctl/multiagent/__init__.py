"""Layer 2: communication graph, leader trajectory, dynamic distributed observer.

See docs/architecture.md (``multiagent`` contract) and docs/equations.md §s 2-3.
"""
from .graph import PAPER_DEFAULT_EDGES, PAPER_DEFAULT_PINNED, CommGraph, paper_default_graph
from .leader import LeaderSignal, SinusoidLeader
from .observer import DistributedObserver, ObserverParams

__all__ = ["CommGraph", "paper_default_graph", "PAPER_DEFAULT_EDGES", "PAPER_DEFAULT_PINNED",
           "LeaderSignal", "SinusoidLeader", "ObserverParams", "DistributedObserver"]
