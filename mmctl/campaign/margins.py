"""Stability margins of a scenario under imperfect networks and sensors (issue 20,
``mmctl margins``): per impairment axis, the largest level at which a run still meets
its target, found by bisection; plus one run of a realistic combination.

The pieces (guide: ``docs/networks.md``, "Margins"):

* :data:`AXES` / :class:`Axis`: what each axis sets (``[network] delay``, ``loss``,
  ``period``; ``[sensors] counts_per_rev``, ``q_noise``) and its default search range.
  A search works on a *coordinate* that grows with the impairment from the axis'
  ``start`` (least impaired) to its ``end``; the level the user reads is
  :meth:`Axis.level` of it (the period's coordinate is the whole multiple of dt; the
  encoder's is the number of bits b, counts_per_rev = 2^b, and it *falls* from the
  finest to the coarsest: its margin is the fewest bits that still meet the target).
* :class:`Bisection`: the search of one axis, a pure state machine (no simulation):
  ``pending()`` gives the coordinates to run next, ``record(x, meets)`` takes a verdict.
  :func:`bisect` drives it with a function.
* :func:`meets_target`: a run meets its target when its status is ``"ok"``, it has no
  envelope violation (eqs. 14, 17-18: ``|E| < tan(π β / 2)``) and its max |q − q_L|
  after Ta is below the target.
* :class:`MarginSearch` (:func:`find_margins` in one call): every axis' search at
  once, one task per axis per round, submitted together (``run(tasks) -> results``,
  in the CLI :func:`mmctl.campaign.executor.run_tasks` on one Dask client), so the
  axes keep the workers busy while each bisection stays sequential. Returns a
  :class:`~mmctl.campaign.margins_result.MarginsResult`.

The axes vary one impairment of the paper's ideal loop at a time: the scenario's own
``[network]`` / ``[sensors]`` impairments, if any, are set aside (the base is the ideal
loop); its receivers' readings (``leader_prediction``, ``neighbour_prediction``) stay. The search assumes the error grows with the level (a monotone response); what it
reports is a bracket it has run: the margin meets the target, the next level above it
(``next``) does not.
"""
from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..errors import MmctlError, ParameterError
from ..sim.network_config import NETWORK_KEYS, SENSORS_KEYS
from ..sim.schema import Bad
from .margins_result import AXIS_UNITS, AxisMargin, MarginsResult, Point, Realistic

if TYPE_CHECKING:                      # the executor loads Dask: imported where a task is made
    from .executor import Task

__all__ = ["AXES", "Axis", "axis", "Bisection", "bisect", "meets_target", "point_of",
           "default_target", "find_margins", "REALISTIC", "IMPAIRMENT_SECTIONS",
           "DEFAULT_STEPS", "parse_range", "ideal_base", "MarginSearch"]

#: the sections an axis sets; the base scenario has them removed (the ideal loop)
IMPAIRMENT_SECTIONS = ("network", "sensors")

#: bisection steps per axis (after the two ends): the margin to 1/64 of the range
DEFAULT_STEPS = 6

#: the realistic combination (issue 20): 10 ms delay + 2 ms jitter, 5 % Bernoulli loss,
#: messages at 100 Hz, a 17-bit encoder (2^17 counts per revolution), q̇ differentiated
#: with a 50 Hz low-pass
REALISTIC = {"network": {"delay": 0.010, "jitter": 0.002, "loss": 0.05, "period": 0.010},
             "sensors": {"counts_per_rev": 2 ** 17, "velocity": "differentiated",
                         "velocity_cutoff": 50.0}}

#: the encoder's bits b (counts_per_rev = 2^b) a range may name
_MAX_BITS = 48


@dataclass(frozen=True)
class Axis:
    """One impairment axis over the range ``lo``..``hi`` of its level (the unit of
    :data:`~mmctl.campaign.margins_result.AXIS_UNITS`; the encoder's in bits)."""
    name: str
    lo: float
    hi: float

    @property
    def unit(self) -> str:
        return AXIS_UNITS[self.name]

    @property
    def integer(self) -> bool:
        """The coordinate is a whole number (period: multiples of dt; encoder: bits)."""
        return self.name in ("period", "encoder")

    def ends(self, dt: float) -> tuple[float, float]:
        """(start, end) coordinates: the least and the most impaired of the range."""
        if self.name == "period":
            return _multiple(self.lo, dt), _multiple(self.hi, dt)
        if self.name == "encoder":
            return int(self.hi), int(self.lo)
        return float(self.lo), float(self.hi)

    def level(self, x: float, dt: float) -> float:
        """The level (user units) at coordinate ``x``."""
        if self.name == "period":
            return round(int(x) * dt, 12)
        return int(x) if self.name == "encoder" else float(x)

    def overrides(self, x: float, dt: float) -> dict:
        """The scenario keys this axis sets at coordinate ``x`` (each axis alone: a
        delay without jitter, a Bernoulli loss, q_noise with q̇ measured exactly)."""
        if self.name == "delay":
            return {"network": {"delay": float(x)}}
        if self.name == "loss":
            return {"network": {"loss": float(x)}}
        if self.name == "period":
            return {"network": {"period": self.level(x, dt)}}
        if self.name == "encoder":
            return {"sensors": {"counts_per_rev": 2 ** int(x)}}
        return {"sensors": {"q_noise": float(x)}}

    def is_ideal(self, x: float) -> bool:
        """The run at ``x`` is the ideal loop itself (no delay, loss or noise; a
        message every step): the ideal run stands for it."""
        return self.name != "encoder" and x == (1 if self.name == "period" else 0.0)


def _multiple(seconds: float, dt: float) -> int:
    m = int(round(seconds / dt))
    if m < 1 or abs(seconds - m * dt) > 1e-9 * max(seconds, dt):
        raise ValueError(m)
    return m


#: the default search range of each axis (the period's low end is one step: see axis())
_DEFAULT_RANGES = {"delay": (0.0, 0.2), "loss": (0.0, 1.0), "period": (None, 0.2),
                   "encoder": (4, 24), "noise": (0.0, 0.05)}

#: the axes, in report order
AXES = tuple(_DEFAULT_RANGES)


def axis(name: str, dt: float, rng: tuple[float, float] | None = None,
         option: str = "--range") -> Axis:
    """The axis ``name`` over ``rng`` (None: its default range), checked against the
    scenario's ``dt``; a bad range is one ParameterError naming ``option``."""
    if name not in _DEFAULT_RANGES:
        raise ParameterError(f"{option}: unknown axis {name!r} (known: {', '.join(AXES)})")
    lo, hi = rng if rng is not None else _DEFAULT_RANGES[name]
    if lo is None:
        lo = dt
    if rng is None and name == "period":        # the default top: a whole multiple of dt
        hi = max(math.floor(hi / dt + 1e-9), 2) * dt
    shown = f"{option} {name}={_g(lo)}:{_g(hi)}"
    if not lo < hi:
        raise ParameterError(f"{shown}: the low end must be below the high end")
    check = {"delay": NETWORK_KEYS["delay"], "loss": NETWORK_KEYS["loss"],
             "period": NETWORK_KEYS["period"], "noise": SENSORS_KEYS["q_noise"]}.get(name)
    for end in (lo, hi):
        if name == "encoder":
            if not (float(end).is_integer() and 1 <= end <= _MAX_BITS):
                raise ParameterError(f"{shown}: {_g(end)}: the encoder's range is in bits, "
                                     f"whole numbers in 1..{_MAX_BITS}")
            continue
        try:
            check(end)
        except Bad as exc:
            raise ParameterError(f"{shown}: {_g(end)} {exc.problem}") from None
        if name == "period":
            try:
                _multiple(end, dt)
            except ValueError:
                raise ParameterError(f"{shown}: {_g(end)} s is not a whole multiple of "
                                     f"[simulation] dt = {_g(dt)} s") from None
    if name == "encoder":
        lo, hi = int(lo), int(hi)
    return Axis(name, lo, hi)


def parse_range(text: str, option: str = "--range") -> tuple[str, tuple[float, float]]:
    """``AXIS=LO:HI`` -> (axis, (lo, hi)); one ParameterError on a bad form."""
    name, eq, rest = text.partition("=")
    lo_s, colon, hi_s = rest.partition(":")
    name = name.strip()
    if not eq or not colon:
        raise ParameterError(f"{option} {text!r}: expected AXIS=LO:HI, e.g. delay=0:0.1")
    if name not in _DEFAULT_RANGES:
        raise ParameterError(f"{option} {text!r}: unknown axis {name!r} (known: "
                             f"{', '.join(AXES)})")
    try:
        lo, hi = float(lo_s), float(hi_s)
    except ValueError:
        lo = hi = math.nan
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ParameterError(f"{option} {text!r}: LO and HI must be finite numbers")
    return name, (lo, hi)


def _g(x) -> str:
    return f"{x:g}" if isinstance(x, (int, float)) else str(x)


# --------------------------------------------------------------------------- the search
class Bisection:
    """The search of one axis between the coordinates ``start`` (least impaired) and
    ``end`` (most impaired; ``end < start`` for a coordinate that falls as the
    impairment grows, the encoder's bits).

    First both ends: if ``start`` misses the target there is no margin
    (``status = "none"``); if ``end`` still meets it the margin is ``end``, a lower
    bound only (``status = "unbounded"``). Otherwise bisect: ``good`` (meets) and
    ``bad`` (misses) close in by ``steps`` midpoints at most, or until they are
    adjacent whole numbers (``integer``). ``margin`` = ``good``, ``next`` = ``bad``."""

    def __init__(self, start: float, end: float, *, integer: bool = False,
                 steps: int = DEFAULT_STEPS):
        if start == end:
            raise ParameterError(f"a search needs two different ends, got {start!r} twice")
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
            raise ParameterError(f"steps must be an integer >= 0, got {steps!r}")
        self.start, self.end, self.integer, self.steps = start, end, integer, steps
        self.seen: dict[float, bool] = {}
        self.good = self.bad = None
        self.taken = 0
        self.status: str | None = None      # None while searching

    def pending(self) -> list[float]:
        """The coordinates to evaluate next (empty once done)."""
        if self.status is not None:
            return []
        ends = [x for x in (self.start, self.end) if x not in self.seen]
        if ends:
            return ends
        return [self._mid()]

    def _mid(self) -> float:
        g, b = self.good, self.bad
        return (g + b) // 2 if self.integer else 0.5 * (g + b)

    def record(self, x: float, meets: bool) -> None:
        """Take the verdict at ``x`` (one of :meth:`pending`)."""
        if x not in self.pending():
            raise ParameterError(f"record({x!r}): not a pending level of this search "
                                 f"({self.pending()})")
        self.seen[x] = bool(meets)
        if x in (self.start, self.end) and self.good is None:
            if self.start not in self.seen or self.end not in self.seen:
                return
            if not self.seen[self.start]:
                self.status = "none"
                return
            if self.seen[self.end]:
                self.status, self.good = "unbounded", self.end
                return
            self.good, self.bad = self.start, self.end
        else:
            self.taken += 1
            if meets:
                self.good = x
            else:
                self.bad = x
        if self.taken >= self.steps or (self.integer and abs(self.bad - self.good) <= 1):
            self.status = "ok"

    @property
    def done(self) -> bool:
        return self.status is not None

    @property
    def margin(self):
        """The last coordinate known to meet the target (None: no margin)."""
        return self.good

    @property
    def next(self):
        """The first coordinate past the margin known to miss it (None: none ran)."""
        return self.bad


def bisect(meets: Callable[[float], bool], start: float, end: float, *,
           integer: bool = False, steps: int = DEFAULT_STEPS) -> Bisection:
    """Run a :class:`Bisection` to the end with ``meets(x) -> bool``."""
    s = Bisection(start, end, integer=integer, steps=steps)
    while not s.done:
        for x in s.pending():
            s.record(x, meets(x))
    return s


# --------------------------------------------------------------------------- the runs
def meets_target(status: str, error: float | None, violations: int | None,
                 target: float) -> bool:
    """Status "ok", no envelope violation, max |q − q_L| after Ta < ``target``."""
    return (status == "ok" and not violations and error is not None
            and math.isfinite(error) and error < target)


def point_of(level: float, result: Mapping, target: float) -> Point:
    """The :class:`Point` of one executor result at ``level``."""
    m = result.get("metrics") or {}
    err = (m.get("max_abs_tracking_error_after_Ta") or {}).get("overall")
    err = float(err) if isinstance(err, (int, float)) and math.isfinite(err) else None
    viol = m.get("envelope_violations")
    status = str(result.get("status"))
    return Point(level=level, error=err, status=status,
                 envelope_violations=None if viol is None else int(viol),
                 meets=meets_target(status, err, viol, target), run_id=result.get("run_id"))


def default_target(scen) -> tuple[float, str]:
    """(target in rad, the rule): 0.05 for a formation of the paper's Table-2 arms (its
    Section-4 bound), 0.02 for any other arm (any-arm's, docs/reproduction.md)."""
    from ..models.table2 import TABLE2
    if all(a in TABLE2 for a in scen.formation.arms):
        return 0.05, "paper arms (Table 2): 0.05 rad"
    return 0.02, "URDF arms (any-arm): 0.02 rad"


#: keys of the impairment sections that are readings of the receiver, not impairments:
#: kept on every run (with an ideal network they change nothing, docs/networks.md)
READING_KEYS = {"network": ("leader_prediction", "neighbour_prediction")}


def ideal_base(raw: Mapping) -> tuple[dict, list[str]]:
    """The scenario dict without its [network] / [sensors] impairments (the ideal loop;
    the receivers' readings, :data:`READING_KEYS`, stay), and the names of the sections
    whose impairments were removed."""
    base = copy.deepcopy(dict(raw))
    dropped = []
    for sec in IMPAIRMENT_SECTIONS:
        table = base.pop(sec, None)
        if table is None:
            continue
        dropped.append(sec)
        kept = {k: table[k] for k in READING_KEYS.get(sec, ()) if k in table}
        if kept:
            base[sec] = kept
    return base, dropped


class MarginSearch:
    """Every axis' search of one scenario (a loaded
    :class:`~mmctl.sim.scenario.Scenario`) against ``target`` (rad). Building it checks
    every kind of run it will make (the ideal, the realistic combination, both ends of
    each axis): a bad one is one ParameterError before any run. :meth:`run` does the
    search."""

    def __init__(self, scen, axes: Sequence[Axis], *, target: float,
                 duration: float | None = None, steps: int = DEFAULT_STEPS,
                 target_rule: str = "--target"):
        if not (isinstance(target, (int, float)) and math.isfinite(target) and target > 0):
            raise ParameterError(f"--target must be a finite number > 0 (rad), got {target!r}")
        self.scen, self.axes, self.target, self.steps = scen, list(axes), float(target), steps
        self.target_rule = target_rule
        self.dt = float(scen.simulation.dt)
        self.base, self.dropped = ideal_base(scen.raw)
        self.horizon = float(duration) if duration is not None else \
            float(scen.simulation.duration)
        self.ideal_task = self._task({}, {"margins": "ideal"})
        self.realistic_task = self._task(REALISTIC, {"margins": "realistic"},
                                         "the realistic combination (100 Hz messages, "
                                         "10 ms delay)")
        for ax in self.axes:
            Bisection(*ax.ends(self.dt), integer=ax.integer, steps=steps)   # checks steps
            for x in ax.ends(self.dt):
                if not ax.is_ideal(x):
                    self._task(ax.overrides(x, self.dt), {},
                               f"axis {ax.name} at {_g(ax.level(x, self.dt))} {ax.unit}")

    def _task(self, over: Mapping, label: dict, what: str = "") -> Task:
        from .executor import Task
        try:
            return Task(self.base, copy.deepcopy(dict(over)), self.horizon, labels=label,
                        source=self.scen.source, name=self.scen.name).with_id()
        except MmctlError as exc:
            if not what:
                raise
            raise ParameterError(f"{what}: {exc}") from None

    def run(self, run: Callable, *, progress: Callable | None = None,
            meta: Mapping | None = None) -> MarginsResult:
        """Search. ``run(tasks) -> results`` runs a list of
        :class:`~mmctl.campaign.executor.Task` (results as
        :func:`~mmctl.campaign.executor.run_task` gives them, in order); it is called
        once per round with one task per unfinished axis (the first round also holds
        the ideal and the realistic runs). ``progress(round, lines)`` is told each
        round's verdicts."""
        dt, target = self.dt, self.target
        searches = {ax.name: Bisection(*ax.ends(dt), integer=ax.integer, steps=self.steps)
                    for ax in self.axes}
        points: dict[str, dict[float, Point]] = {ax.name: {} for ax in self.axes}
        by_name = {ax.name: ax for ax in self.axes}
        ideal = realistic = None
        rnd = 0
        while True:
            batch, keys = [], []
            if rnd == 0:
                batch += [self.ideal_task, self.realistic_task]
                keys += [("ideal", None), ("realistic", None)]
            for name, s in searches.items():
                ax = by_name[name]
                for x in s.pending():
                    if ax.is_ideal(x):
                        continue               # the ideal run stands for it
                    batch.append(self._task(ax.overrides(x, dt),
                                            {"margins": name, "level": ax.level(x, dt)}))
                    keys.append((name, x))
            if not batch:
                break
            lines = []
            for (name, x), res in zip(keys, run(batch)):
                if name in ("ideal", "realistic"):
                    p = point_of(0.0, res, target)
                    ideal, realistic = (p, realistic) if name == "ideal" else (ideal, p)
                    lines.append(f"{name}: {_verdict(p, target)}")
                    continue
                ax = by_name[name]
                p = point_of(ax.level(x, dt), res, target)
                points[name][x] = p
                searches[name].record(x, p.meets)
                lines.append(f"{name} {_g(p.level)} {ax.unit}: {_verdict(p, target)}")
            for name, s in searches.items():   # ends that are the ideal run itself
                ax = by_name[name]
                for x in s.pending():
                    if ax.is_ideal(x):
                        points[name][x] = dataclasses.replace(ideal, level=ax.level(x, dt),
                                                              ideal=True)
                        s.record(x, ideal.meets)
            if progress is not None:
                progress(rnd + 1, lines)
            rnd += 1
        margins = tuple(_axis_margin(by_name[n], searches[n], points[n], dt, target)
                        for n in searches)
        real = Realistic(status=realistic.status, error=realistic.error,
                         envelope_violations=realistic.envelope_violations,
                         meets=realistic.meets, run_id=realistic.run_id,
                         overrides=copy.deepcopy(REALISTIC))
        return MarginsResult(scenario=self.scen.name, source=self.scen.source, target=target,
                             target_rule=self.target_rule, duration=self.horizon, dt=dt,
                             steps=self.steps, axes=margins, ideal=ideal, realistic=real,
                             dropped_sections=tuple(self.dropped), meta=dict(meta or {}))


def find_margins(scen, axes: Sequence[Axis], *, target: float, run: Callable,
                 duration: float | None = None, steps: int = DEFAULT_STEPS,
                 target_rule: str = "--target", progress: Callable | None = None,
                 meta: Mapping | None = None) -> MarginsResult:
    """:class:`MarginSearch` built and run in one call."""
    return MarginSearch(scen, axes, target=target, duration=duration, steps=steps,
                        target_rule=target_rule).run(run, progress=progress, meta=meta)


def _verdict(p: Point, target: float) -> str:
    err = "n/a" if p.error is None else f"{p.error:.4g}"
    why = "meets" if p.meets else "misses"
    extra = "" if p.status == "ok" else f", stopped: {p.status[:60]}"
    if p.envelope_violations:
        extra += f", {p.envelope_violations} envelope violations"
    return f"max |q - q_L| after Ta = {err} rad ({why} {target:g}{extra})"


def _axis_margin(ax: Axis, s: Bisection, pts: dict, dt: float, target: float) -> AxisMargin:
    level = lambda x: None if x is None else ax.level(x, dt)       # noqa: E731
    if s.status == "none":
        start = pts[s.start]
        what = ("the ideal run" if start.ideal else
                f"the least impaired level ({_g(start.level)} {ax.unit})")
        err = "n/a" if start.error is None else f"{start.error:.4g} rad"
        note = (f"none: {what} misses the target (max |q - q_L| after Ta = {err}, target "
                f"{target:g}; status {start.status[:60]})")
    elif s.status == "unbounded":
        note = f">= {_g(level(s.end))} {ax.unit}: the top of the range still meets the target"
    else:
        note = ""
    ordered = tuple(sorted(pts.values(), key=lambda p: p.level))
    return AxisMargin(axis=ax.name, range=(ax.lo, ax.hi), margin=level(s.margin),
                      next=level(s.next), status=s.status, note=note, points=ordered)
