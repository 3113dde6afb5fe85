"""The result of ``mmctl margins`` (:func:`mmctl.campaign.margins.find_margins`): one
validated type, :class:`MarginsResult`, with :meth:`~MarginsResult.to_json` /
:meth:`~MarginsResult.from_json` (``margins.json``).

Its JSON (the shape ``mmctl margins --json`` prints)::

    {"scenario", "target", "axes": [{"axis", "margin", "unit", "runs", "bounded",
      "status", "next", "error_at_margin", "range", "direction", "note", "points"}],
     "realistic": {"status", "max_abs_tracking_error_after_Ta", "meets", ...},
     "ideal": {...}, ...}

``margin`` is the largest level that meets the target (the encoder's: the fewest bits,
``direction = "min"``), null when even the least impaired level misses it
(``status = "none"``); ``bounded = false`` (``status = "unbounded"``) when the top of the
range still meets it: the margin is then only known to be at least that. ``next`` is
the level just past the margin that the search ran and that misses the target.
"""
from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from ..errors import ParameterError

__all__ = ["AXIS_UNITS", "Point", "AxisMargin", "Realistic", "MarginsResult", "STATUSES"]

#: each axis' level unit (the loss rate is a fraction of the messages)
AXIS_UNITS = {"delay": "s", "loss": "rate", "period": "s", "encoder": "bits", "noise": "rad"}
#: an axis' outcome: a bracket found, the top still meets, the start already misses
STATUSES = ("ok", "unbounded", "none")


def _bad(where: str, what: str) -> ParameterError:
    return ParameterError(f"{where}: {what}")


@contextlib.contextmanager
def _within(where: str):
    """Prefix ``where`` to a ParameterError raised inside (once)."""
    try:
        yield
    except ParameterError as exc:
        msg = str(exc)
        raise ParameterError(msg if msg.startswith(where) else f"{where}: {msg}") from None


def _num(x, where: str, key: str, *, optional: bool = False) -> float | None:
    if x is None and optional:
        return None
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise _bad(where, f"{key} must be a finite number{' or null' if optional else ''}, "
                          f"got {x!r}")
    return x


def _get(d: Mapping, key: str, where: str):
    if not isinstance(d, Mapping):
        raise _bad(where, f"expected an object, got {type(d).__name__}")
    if key not in d:
        raise _bad(where, f"missing key {key!r}")
    return d[key]


@dataclass(frozen=True)
class Point:
    """One evaluated level: max |q − q_L| after Ta (None: no value, e.g. a run that
    stopped before Ta), the run's status, its envelope violations, the verdict;
    ``ideal``: the ideal run stood for this level."""
    level: float
    error: float | None
    status: str
    envelope_violations: int | None
    meets: bool
    run_id: str | None = None
    ideal: bool = False

    def __post_init__(self):
        w = "point"
        _num(self.level, w, "level")
        _num(self.error, w, "error", optional=True)
        if not isinstance(self.status, str) or not isinstance(self.meets, bool):
            raise _bad(w, f"status must be a string and meets a boolean, got "
                          f"{self.status!r}, {self.meets!r}")
        if self.meets and (self.status != "ok" or self.error is None
                           or self.envelope_violations):
            raise _bad(w, f"level {self.level:g} cannot meet the target with status "
                          f"{self.status!r}, error {self.error}, "
                          f"{self.envelope_violations} envelope violations")

    def to_json(self) -> dict:
        return {"level": self.level, "max_abs_tracking_error_after_Ta": self.error,
                "status": self.status, "envelope_violations": self.envelope_violations,
                "meets": self.meets, "run_id": self.run_id, "ideal": self.ideal}

    @classmethod
    def from_json(cls, d: Mapping, where: str = "point") -> "Point":
        viol = d.get("envelope_violations") if isinstance(d, Mapping) else None
        if viol is not None and (isinstance(viol, bool) or not isinstance(viol, int)):
            raise _bad(where, f"envelope_violations must be an integer or null, got {viol!r}")
        with _within(where):
            return cls(level=_get(d, "level", where),
                       error=_get(d, "max_abs_tracking_error_after_Ta", where),
                       status=_get(d, "status", where), envelope_violations=viol,
                       meets=_get(d, "meets", where), run_id=d.get("run_id"),
                       ideal=bool(d.get("ideal", False)))


@dataclass(frozen=True)
class AxisMargin:
    """One axis' outcome (module docstring): ``range`` (lo, hi) in the axis' unit,
    ``margin``, ``next``, ``status`` (:data:`STATUSES`), ``note`` (why, in words), the
    evaluated ``points`` in level order."""
    axis: str
    range: tuple[float, float]
    margin: float | None
    next: float | None
    status: str
    note: str = ""
    points: tuple[Point, ...] = field(default_factory=tuple)

    def __post_init__(self):
        w = f"axis {self.axis!r}"
        if self.axis not in AXIS_UNITS:
            raise _bad("axis", f"unknown axis {self.axis!r} (known: {', '.join(AXIS_UNITS)})")
        if self.status not in STATUSES:
            raise _bad(w, f"status must be one of {', '.join(STATUSES)}, got {self.status!r}")
        lo, hi = (_num(v, w, "range") for v in self.range)
        if not lo < hi:
            raise _bad(w, f"range {list(self.range)}: the low end must be below the high end")
        levels = [p.level for p in self.points]
        if len(set(levels)) != len(levels) or levels != sorted(levels):
            raise _bad(w, "points must have distinct levels, in increasing order")
        at = {p.level: p for p in self.points}
        top = lo if self.axis == "encoder" else hi         # the most impaired end
        if self.status == "none":
            if self.margin is not None:
                raise _bad(w, f"status 'none' has no margin, got {self.margin!r}")
            return
        if self.margin not in at or not at[self.margin].meets:
            raise _bad(w, f"margin {self.margin!r} is not an evaluated level that meets "
                          f"the target")
        if self.status == "unbounded":
            if self.margin != top or self.next is not None:
                raise _bad(w, f"status 'unbounded' means margin = the top of the range "
                              f"({top:g}) and no next level")
            return
        if self.next not in at or at[self.next].meets:
            raise _bad(w, f"next {self.next!r} is not an evaluated level that misses the "
                          f"target")
        if (self.next - self.margin) * (-1 if self.axis == "encoder" else 1) <= 0:
            raise _bad(w, f"next {self.next!r} must be past the margin {self.margin!r}")

    @property
    def unit(self) -> str:
        return AXIS_UNITS[self.axis]

    @property
    def direction(self) -> str:
        """"max" (the largest level that meets the target) or "min" (the encoder: the
        fewest bits)."""
        return "min" if self.axis == "encoder" else "max"

    @property
    def bounded(self) -> bool:
        return self.status != "unbounded"

    @property
    def runs(self) -> int:
        """Levels evaluated (the ideal run counted where it stood for level 0)."""
        return len(self.points)

    @property
    def error_at_margin(self) -> float | None:
        return next((p.error for p in self.points if p.level == self.margin), None) \
            if self.margin is not None else None

    def to_json(self) -> dict:
        return {"axis": self.axis, "margin": self.margin, "unit": self.unit,
                "runs": self.runs, "bounded": self.bounded, "status": self.status,
                "next": self.next, "error_at_margin": self.error_at_margin,
                "range": list(self.range), "direction": self.direction, "note": self.note,
                "points": [p.to_json() for p in self.points]}

    @classmethod
    def from_json(cls, d: Mapping, where: str = "axis") -> "AxisMargin":
        rng = _get(d, "range", where)
        pts = _get(d, "points", where)
        if not (isinstance(rng, list) and len(rng) == 2) or not isinstance(pts, list):
            raise _bad(where, "range must be [lo, hi] and points a list")
        with _within(where):
            out = cls(axis=_get(d, "axis", where), range=tuple(rng),
                      margin=_get(d, "margin", where), next=d.get("next"),
                      status=_get(d, "status", where), note=d.get("note", ""),
                      points=tuple(Point.from_json(p, f"{where} point {k}")
                                   for k, p in enumerate(pts, start=1)))
        if d.get("runs", out.runs) != out.runs or d.get("unit", out.unit) != out.unit:
            raise _bad(where, f"runs / unit ({d.get('runs')!r}, {d.get('unit')!r}) do not "
                              f"match the points ({out.runs}, {out.unit!r})")
        return out


@dataclass(frozen=True)
class Realistic:
    """The realistic combination's one run (``overrides``: the sections it set)."""
    status: str
    error: float | None
    envelope_violations: int | None
    meets: bool
    run_id: str | None = None
    overrides: Mapping = field(default_factory=dict)

    def to_json(self) -> dict:
        return {"status": self.status, "max_abs_tracking_error_after_Ta": self.error,
                "envelope_violations": self.envelope_violations, "meets": self.meets,
                "run_id": self.run_id, "combination": dict(self.overrides)}

    @classmethod
    def from_json(cls, d: Mapping, where: str = "realistic") -> "Realistic":
        if not isinstance(d, Mapping):
            raise _bad(where, f"expected an object, got {type(d).__name__}")
        p = Point.from_json({**d, "level": 0.0}, where)
        combo = d.get("combination", {})
        if not isinstance(combo, dict):
            raise _bad(where, f"combination must be an object, got {combo!r}")
        return cls(p.status, p.error, p.envelope_violations, p.meets, p.run_id, combo)


@dataclass(frozen=True)
class MarginsResult:
    """Every axis' margin of one scenario against one target (rad), the ideal run
    and the realistic combination; ``dropped_sections``: the scenario's own [network]
    / [sensors] sections set aside; ``meta``: where and when it ran."""
    scenario: str
    source: str
    target: float
    target_rule: str
    duration: float
    dt: float
    steps: int
    axes: tuple[AxisMargin, ...]
    ideal: Point
    realistic: Realistic
    dropped_sections: tuple[str, ...] = ()
    meta: Mapping = field(default_factory=dict)

    def __post_init__(self):
        w = "margins"
        if _num(self.target, w, "target") <= 0:
            raise _bad(w, f"target must be > 0 (rad), got {self.target!r}")
        names = [a.axis for a in self.axes]
        if len(set(names)) != len(names):
            raise _bad(w, f"an axis appears twice: {names}")

    def axis(self, name: str) -> AxisMargin:
        for a in self.axes:
            if a.axis == name:
                return a
        raise KeyError(name)

    def to_json(self) -> dict:
        return {"scenario": self.scenario, "source": self.source, "target": self.target,
                "target_rule": self.target_rule, "duration": self.duration, "dt": self.dt,
                "steps": self.steps, "axes": [a.to_json() for a in self.axes],
                "ideal": self.ideal.to_json(), "realistic": self.realistic.to_json(),
                "dropped_sections": list(self.dropped_sections), "meta": dict(self.meta)}

    @classmethod
    def from_json(cls, d: Mapping, where: str = "margins.json") -> "MarginsResult":
        axes = _get(d, "axes", where)
        if not isinstance(axes, list):
            raise _bad(where, "axes must be a list")
        with _within(where):
            return cls(scenario=_get(d, "scenario", where), source=d.get("source", ""),
                       target=_get(d, "target", where), target_rule=d.get("target_rule", ""),
                       duration=_get(d, "duration", where), dt=_get(d, "dt", where),
                       steps=_get(d, "steps", where),
                       axes=tuple(AxisMargin.from_json(a, f"axes[{k}]")
                                  for k, a in enumerate(axes, start=1)),
                       ideal=Point.from_json(_get(d, "ideal", where), "ideal"),
                       realistic=Realistic.from_json(_get(d, "realistic", where)),
                       dropped_sections=tuple(d.get("dropped_sections", ())),
                       meta=d.get("meta", {}))
