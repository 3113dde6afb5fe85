"""The paper's published numbers: Table 5 and the headline claims.

Values copied from docs/equations.md section 9 (itself copied from the paper's Table 5):
IAE = ∫₀³⁵⁰ |E| dt, ITAE = ∫₀³⁵⁰ t |E| dt, ISV = ∫₀³⁵⁰ τ² dt, averaged over the seven
arms, per joint.
"""
from __future__ import annotations

import re

__all__ = ["TABLE5", "STRATEGIES", "METRICS", "PROPOSED", "BASELINES", "HEADLINE",
           "canonical_strategy", "paper_value", "paper_ranking"]

#: Table 5 metric names, in the paper's column order
METRICS: tuple[str, ...] = ("IAE", "ITAE", "ISV")

#: Table 5 rows in the paper's order
STRATEGIES: tuple[str, ...] = ("Case 1", "Case 2", "Case 3", "AGITSMC")
PROPOSED = "AGITSMC"
BASELINES: tuple[str, ...] = ("Case 1", "Case 2", "Case 3")

#: strategy -> metric -> (joint 1, joint 2)
TABLE5: dict[str, dict[str, tuple[float, float]]] = {
    "Case 1": {"IAE": (3.8499, 2.8982), "ITAE": (108.4324, 102.3203), "ISV": (43.3315, 48.9875)},
    "Case 2": {"IAE": (4.8416, 3.3159), "ITAE": (156.3586, 124.0548), "ISV": (45.3231, 51.1957)},
    "Case 3": {"IAE": (4.5843, 3.1525), "ITAE": (133.4075, 114.3752), "ISV": (49.8185, 53.9525)},
    "AGITSMC": {"IAE": (3.6090, 2.7152), "ITAE": (96.6866, 95.7613), "ISV": (41.5689, 46.5755)},
}

#: The headline claims with the paper's figures (abstract; Section 4.2)
HEADLINE: dict[str, dict] = {
    "max_position_error_reduction": {
        "value": 0.25, "text": "Compared with existing sliding mode control methods, the proposed "
        "method reduces the maximum position error by up to 25%", "where": "Abstract"},
    "peak_torque_reduction": {
        "value": 0.165, "text": "... and the peak control torque by up to 16.5%",
        "where": "Abstract"},
    "critic_only_cost_ratio": {
        "value": 0.5, "text": "the critic-only strategy ... is approximately one-half the "
        "computation of the actor-critic strategy [22,23,24]", "where": "Section 4.2"},
    "identifier_actor_critic_cost_ratio": {
        "value": 1.0 / 3.0, "text": "... and one-third of the identifier-actor-critic "
        "strategy [25,26]", "where": "Section 4.2"},
    "lowest_indices": {
        "value": None, "text": "both the IAE and ITAE indicators of the proposed AGITSMC are "
        "minimized ... the ISV indicator of the AGITSMC is minimized", "where": "Section 4.3.1, Table 5"},
    "cnnodp_faster": {
        "value": None, "text": "the CNNODP strategy converges significantly faster",
        "where": "Section 4.3.2, Figures 16-17"},
    "cnnodp_smaller_error": {
        "value": None, "text": "the convergence error of the CNNODP strategy is significantly "
        "smaller", "where": "Section 4.3.2, Figures 18-19"},
}

_ALIASES = {
    "agitsmc": "AGITSMC", "proposed": "AGITSMC",
    "case1": "Case 1", "case2": "Case 2", "case3": "Case 3",
}


def canonical_strategy(label: str) -> str:
    """Map a run label ("agitsmc", "case_1", "Case 1", "case1") to Table 5's row name;
    other labels are returned unchanged."""
    key = re.sub(r"[\s_\-]+", "", str(label)).lower()
    return _ALIASES.get(key, str(label))


def paper_value(strategy: str, metric: str, joint: int) -> float | None:
    """Table 5 entry (joint is 0-based) or ``None`` if the paper has no such entry."""
    row = TABLE5.get(canonical_strategy(strategy))
    if row is None or metric not in row or not 0 <= joint < len(row[metric]):
        return None
    return row[metric][joint]


def paper_ranking(metric: str, joint: int, strategies=STRATEGIES) -> list[str]:
    """The paper's strategies ordered best (lowest) to worst on one Table 5 cell,
    restricted to ``strategies`` (labels canonicalised; those not in the paper dropped)."""
    names = [canonical_strategy(s) for s in strategies]
    names = [s for s in names if s in TABLE5]
    return sorted(names, key=lambda s: TABLE5[s][metric][joint])
