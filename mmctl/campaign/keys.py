"""Dotted scenario keys: ``learner.lam``, ``surface.case1.k1``, ``faults[0].Phi``.

A key names one value of a scenario's parsed TOML (the ``raw`` dict of
:class:`~mmctl.sim.scenario.Scenario`): dot-separated table names, each optionally
followed by a 0-based list index in brackets (``faults[0]``: the first ``[[faults]]``
entry; ``formation.arms[2]``: the third arm). :func:`set_key` writes a value into a
copy of the raw dict, which :func:`~mmctl.sim.scenario.scenario_from_dict` then
validates exactly as it validates a file.
"""
from __future__ import annotations

import copy
import re
from typing import Any

from ..errors import ParameterError

_SEGMENT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")
_INDEX = re.compile(r"\[(\d+)\]")


class CampaignError(ParameterError):
    """A campaign file is malformed: unknown key, empty axis, a value the scenario
    rejects. Its message is one line naming the file, the axis (1-based) and the value."""


def parse_key(key: Any) -> tuple[tuple[str | int, ...], str]:
    """``"faults[0].Phi"`` -> ``(("faults", 0, "Phi"), "faults")``: the path (names and
    0-based indices) and its top-level section."""
    if not isinstance(key, str) or not key.strip():
        raise CampaignError(f"key must be a dotted scenario path such as \"learner.lam\", got {key!r}")
    path: list[str | int] = []
    for seg in key.strip().split("."):
        m = _SEGMENT.match(seg)
        if not m:
            raise CampaignError(f"malformed key {key!r} (segment {seg!r}; expected name or name[index])")
        path.append(m.group(1))
        path.extend(int(i) for i in _INDEX.findall(m.group(2)))
    return tuple(path), str(path[0])


def set_key(raw: dict, key: str, value: Any) -> None:
    """Set ``key`` to ``value`` in ``raw`` in place (missing tables are created; list
    indices must exist; a single ``[[faults]]`` table counts as a list of one)."""
    path, _ = parse_key(key)
    node: Any = raw
    for depth, part in enumerate(path[:-1]):
        nxt = path[depth + 1]
        where = _shown(path[:depth + 1])
        if isinstance(part, int):
            child = _list_item(node, part, where)
        else:
            if not isinstance(node, dict):
                raise CampaignError(f"key {key!r}: {_shown(path[:depth])} is not a table")
            child = node.get(part)
            if child is None:
                child = [] if isinstance(nxt, int) else {}
                node[part] = child
            elif isinstance(child, dict) and isinstance(nxt, int) and part == "faults":
                child = [child]                    # a lone [faults] table = a list of one
                node[part] = child
        if isinstance(nxt, int):
            if not isinstance(child, list):
                raise CampaignError(f"key {key!r}: {where} is not a list")
        elif not isinstance(child, dict):
            raise CampaignError(f"key {key!r}: {where} is a value ({child!r}), not a table")
        node = child
    last = path[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise CampaignError(f"key {key!r}: index {last} is out of range "
                            f"({_shown(path[:-1])} has {len(node) if isinstance(node, list) else 0} "
                            f"entries)")
        node[last] = copy.deepcopy(value)
    else:
        if not isinstance(node, dict):
            raise CampaignError(f"key {key!r}: {_shown(path[:-1])} is not a table")
        node[last] = copy.deepcopy(value)


def _list_item(node: Any, index: int, where: str) -> Any:
    if not isinstance(node, list) or index >= len(node):
        n = len(node) if isinstance(node, list) else 0
        raise CampaignError(f"{where}: index out of range (the scenario has {n} entries there)")
    return node[index]


def _shown(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (("." if out else "") + p)
    return out or "the scenario"
