"""A lab's own closed-form model against Pinocchio (``mmctl validate ARM --model FILE.py:NAME``).

A lab that derived M(q), C(q, dq) and G(q) of its arm by hand can check its URDF
against them (or the other way round): the object named by ``FILE.py:NAME`` (a class,
instantiated with no arguments; an instance; or, with ``FILE.py`` alone, the module
itself) provides

* ``M(q)`` -> (nv, nv), required;
* ``C(q, dq)`` -> (nv, nv), optional: the Coriolis matrix, C dq the Coriolis and
  centrifugal torque. It is compared with Pinocchio's ``computeCoriolisMatrix`` (the
  factorisation from the Christoffel symbols of M, the one with Mdot - 2C skew); ``C_dq``
  (the torque C dq, the same for every factorisation) is compared as well, so a lab whose
  C is another valid factorisation sees that its torques agree;
* ``G(q)`` -> (nv,), optional: the gravity torque in the **arm's own world gravity**
  (:attr:`ArmModel.default_gravity`: the URDF's ``<mmctl gravity="gx gy gz"/>`` element,
  else REP-103's ``0 0 -9.81``), compared with ``computeGeneralizedGravity``;
* ``params``, optional: any mapping, reported as it is (a record of what was checked).

States: the edge cases first (q = 0, every joint at +pi, at -pi, alternating +-pi/2, and
every joint at its lower and at its upper limit when both are finite; each with dq = 0,
dq = 1 and an alternating dq of +-5 rad/s), then ``n_random`` seeded states with q uniform
within the joint limits ([-pi, pi] where unbounded) and dq uniform in [-3, 3] rad/s.

Errors are relative and normwise (as :mod:`mmctl.models.validate`): the largest absolute
discrepancy over states and entries divided by the largest absolute reference entry over
all states (at least 1e-12 times the largest entry of M, so that a reference that is
zero everywhere, G of an arm in a horizontal plane, does not turn round-off into an
error); a quantity passes when that is <= ``tolerance``. Each quantity records the
state where its absolute error is largest.

Bad input (no such file, no such attribute, no ``M``, an ``M`` of the wrong shape, an
exception in the lab's code on the probe state q = 0) is a :class:`ParameterError`
naming the file and the attribute, raised by :func:`load_user_model` /
:func:`probe_user_model` before any state is evaluated.
"""
from __future__ import annotations

import importlib.util
import itertools
import math
import sys
import time
import types
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..errors import ParameterError
from .robot import ArmModel, sampling_range
from .validate import DEFAULT_TOLERANCE, check_sizes

__all__ = ["UserModel", "UserModelReport", "load_user_model", "probe_user_model",
           "user_model_states", "validate_user_model", "USER_MODEL_QUANTITIES"]

#: compared quantities, in table order (those the model provides)
USER_MODEL_QUANTITIES = ("M", "C", "C_dq", "G")
_EDGE_DQ = ("zero", "ones", "alternating 5")


@dataclass
class UserModel:
    """The lab's object and where it came from."""

    obj: Any
    label: str                         # "FILE.py:NAME" as given
    has_C: bool
    has_G: bool
    params: dict | None


def _split_spec(spec: str) -> tuple[str, str | None]:
    """``FILE.py:NAME`` -> (FILE.py, NAME); ``FILE.py`` -> (FILE.py, None)."""
    head, sep, tail = spec.rpartition(":")
    if sep and head and tail.replace(".", "_").isidentifier():
        return head, tail
    return spec, None


def load_user_model(spec: str) -> UserModel:
    """Import ``FILE.py[:NAME]`` and return the object providing ``M`` (and C, G)."""
    if not isinstance(spec, str) or not spec.strip():
        raise ParameterError("--model is empty: give FILE.py:NAME (a class or object with "
                             "M(q), optionally C(q, dq) and G(q))")
    file, attr = _split_spec(spec.strip())
    path = Path(file).expanduser()
    if not path.exists():
        raise ParameterError(f"--model {spec}: file not found: {file}")
    if not path.is_file():
        raise ParameterError(f"--model {spec}: {file} is not a file")
    name = f"_mmctl_user_model_{abs(hash(str(path.resolve())))}"
    try:
        mspec = importlib.util.spec_from_file_location(name, path)
        if mspec is None or mspec.loader is None:
            raise ParameterError(f"--model {spec}: {file} is not a Python file")
        module = importlib.util.module_from_spec(mspec)
        sys.modules[name] = module          # dataclasses & co. look their module up
        try:
            mspec.loader.exec_module(module)
        finally:
            sys.modules.pop(name, None)
    except ParameterError:
        raise
    except SyntaxError as exc:
        raise ParameterError(f"--model {spec}: {file} line {exc.lineno}: syntax error: "
                             f"{exc.msg}") from None
    except Exception as exc:  # the lab's module failed while importing
        raise ParameterError(f"--model {spec}: importing {file} raised "
                             f"{type(exc).__name__}: {_one_line(exc)}") from None
    obj: Any = module
    if attr is not None:
        for part in attr.split("."):
            if not hasattr(obj, part):
                known = sorted(k for k, v in vars(module).items() if not k.startswith("_")
                               and not isinstance(v, types.ModuleType)
                               and type(v).__name__ != "_Feature")   # __future__
                raise ParameterError(f"--model {spec}: {file} has no attribute {attr!r} "
                                     f"(it defines: {', '.join(known) or 'nothing'})")
            obj = getattr(obj, part)
        if isinstance(obj, type):
            try:
                obj = obj()
            except Exception as exc:
                raise ParameterError(f"--model {spec}: {attr}() (no arguments) raised "
                                     f"{type(exc).__name__}: {_one_line(exc)}") from None
    if not callable(getattr(obj, "M", None)):
        raise ParameterError(f"--model {spec}: {attr or file} has no callable M(q) "
                             f"(the mass matrix; C(q, dq) and G(q) are optional)")
    for opt in ("C", "G"):
        if hasattr(obj, opt) and not callable(getattr(obj, opt)):
            raise ParameterError(f"--model {spec}: {opt} is not callable")
    params = getattr(obj, "params", None)
    if params is not None and not isinstance(params, Mapping):
        params = {"value": repr(params)}
    return UserModel(obj=obj, label=spec, has_C=hasattr(obj, "C"), has_G=hasattr(obj, "G"),
                     params=None if params is None else {str(k): _plain(v)
                                                         for k, v in params.items()})


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:200] or "(no message)"


def _plain(v: Any) -> Any:
    """A JSON-friendly copy of a params value."""
    if isinstance(v, (bool, int, str)) or v is None:
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else repr(v)
    try:
        a = np.asarray(v, dtype=float)
        return a.tolist() if a.ndim else float(a)
    except (TypeError, ValueError):
        return repr(v)


def _call(um: UserModel, what: str, *args, shape: tuple[int, ...]) -> np.ndarray:
    """One call of the lab's M / C / G, its result checked to be ``shape`` and finite."""
    sig = {"M": "M(q)", "C": "C(q, dq)", "G": "G(q)"}[what]
    try:
        out = getattr(um.obj, what)(*args)
    except Exception as exc:
        raise ParameterError(f"--model {um.label}: {sig} raised {type(exc).__name__}: "
                             f"{_one_line(exc)}") from None
    try:
        a = np.asarray(out, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"--model {um.label}: {sig} returned {type(out).__name__}, "
                             f"not an array of numbers") from None
    if a.shape != shape:
        raise ParameterError(f"--model {um.label}: {sig} has shape {a.shape}, expected "
                             f"{shape} (the arm has {shape[0]} joints)")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"--model {um.label}: {sig} is not finite at "
                             f"q = {np.round(args[0], 6).tolist()}")
    return a


def probe_user_model(um: UserModel, arm: ArmModel) -> None:
    """Call M (and C, G) once at q = 0, dq = 1: shapes and finiteness, before any work."""
    nv = arm.nv
    q, dq = np.zeros(nv), np.ones(nv)
    _call(um, "M", q.copy(), shape=(nv, nv))
    if um.has_C:
        _call(um, "C", q.copy(), dq.copy(), shape=(nv, nv))
    if um.has_G:
        _call(um, "G", q.copy(), shape=(nv,))


def user_model_states(arm: ArmModel, n_random: int, seed: int = 0
                      ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(q (S, nv), dq (S, nv), names of the edge states); edge states first."""
    nv = arm.nv
    lo_m = np.array(arm.model.lowerPositionLimit, dtype=float)
    hi_m = np.array(arm.model.upperPositionLimit, dtype=float)
    alt = np.where(np.arange(nv) % 2 == 0, 1.0, -1.0)
    qs: list[tuple[str, np.ndarray]] = [("q = 0", np.zeros(nv)), ("q = +pi", np.full(nv, math.pi)),
                                        ("q = -pi", np.full(nv, -math.pi)),
                                        ("q = +-pi/2", alt * math.pi / 2)]
    bounded = np.isfinite(lo_m) & np.isfinite(hi_m) & (lo_m < hi_m)
    if bounded.any():
        qs.append(("q = lower limits", np.where(bounded, lo_m, 0.0)))
        qs.append(("q = upper limits", np.where(bounded, hi_m, 0.0)))
    dqs = {"zero": np.zeros(nv), "ones": np.ones(nv), "alternating 5": 5.0 * alt}
    names, q_e, dq_e = [], [], []
    for (qn, q), dn in itertools.product(qs, _EDGE_DQ):
        names.append(f"{qn}, dq {dn}")
        q_e.append(q)
        dq_e.append(dqs[dn])
    lo, hi = sampling_range(arm.model)
    rng = np.random.default_rng(seed)
    q = np.vstack([np.array(q_e), rng.uniform(lo, hi, (n_random, nv))])
    dq = np.vstack([np.array(dq_e), rng.uniform(-3.0, 3.0, (n_random, nv))])
    return q, dq, names


@dataclass
class UserModelReport:
    """The lab's model against Pinocchio, per quantity."""

    arm: str
    model: str
    nv: int
    gravity: list[float]
    tolerance: float
    n_states: int
    n_edge: int
    seed: int
    params: dict | None = None
    rel_error: dict[str, float] = field(default_factory=dict)
    abs_error: dict[str, float] = field(default_factory=dict)
    worst: dict[str, dict] = field(default_factory=dict)
    not_provided: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def ok(self, q: str) -> bool:
        return self.rel_error[q] <= self.tolerance

    @property
    def passed(self) -> bool:
        return all(self.ok(q) for q in self.rel_error)

    def to_dict(self) -> dict:
        return {"model": self.model, "arm": self.arm, "nv": self.nv, "gravity": self.gravity,
                "states": self.n_states, "edge_states": self.n_edge, "seed": self.seed,
                "tolerance": self.tolerance, "passed": self.passed, "params": self.params,
                "not_provided": self.not_provided,
                "quantities": {q: {"error": self.rel_error[q], "abs_error": self.abs_error[q],
                                   "tolerance": self.tolerance, "passed": self.ok(q),
                                   "worst_state": self.worst[q]}
                               for q in self.rel_error}}

    def format_table(self) -> str:
        g = " ".join(f"{x:g}" for x in self.gravity)
        lines = [f"{self.arm} against {self.model}: {self.n_states} states "
                 f"({self.n_edge} edge cases, seed {self.seed}), world gravity ({g}) m/s^2",
                 f"  {'quantity':<10}{'rel error':>11}{'abs error':>11}{'tolerance':>11}"
                 f"  result  worst state"]
        for q in self.rel_error:
            w = self.worst[q]
            where = w.get("name") or f"q = {_short(w['q'])}"
            lines.append(f"  {q:<10}{self.rel_error[q]:>11.2e}{self.abs_error[q]:>11.2e}"
                         f"{self.tolerance:>11.0e}  {'ok' if self.ok(q) else 'FAIL':<6}  {where}")
        if self.not_provided:
            lines.append(f"  not provided by the model (not checked): "
                         f"{', '.join(self.not_provided)}")
        if "C" in self.rel_error and not self.ok("C") and self.ok("C_dq"):
            lines.append("  note: C dq agrees but C does not: the model's C is another "
                         "factorisation than the Christoffel one (Pinocchio's)")
        return "\n".join(lines)


def _short(v) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"


def validate_user_model(arm: ArmModel, um: UserModel, n_random: int = 1000, seed: int = 0,
                        tolerance: float = DEFAULT_TOLERANCE) -> UserModelReport:
    """Compare the lab's M (and C, C dq, G) with Pinocchio at the states of
    :func:`user_model_states` (see the module docstring)."""
    check_sizes(n_random, seed, tolerance)
    probe_user_model(um, arm)
    t0 = time.perf_counter()
    model = arm.model                       # its gravity is the arm's own
    data = model.createData()
    q, dq, edge_names = user_model_states(arm, n_random, seed)
    S, nv = q.shape
    ref: dict[str, np.ndarray] = {"M": np.empty((S, nv, nv))}
    mine: dict[str, np.ndarray] = {"M": np.empty((S, nv, nv))}
    if um.has_C:
        for k, shape in (("C", (S, nv, nv)), ("C_dq", (S, nv))):
            ref[k], mine[k] = np.empty(shape), np.empty(shape)
    if um.has_G:
        ref["G"], mine["G"] = np.empty((S, nv)), np.empty((S, nv))
    for s in range(S):
        M = pin.crba(model, data, q[s])
        ref["M"][s] = np.triu(M) + np.triu(M, 1).T
        mine["M"][s] = _call(um, "M", q[s].copy(), shape=(nv, nv))
        if um.has_C:
            ref["C"][s] = pin.computeCoriolisMatrix(model, data, q[s], dq[s])
            mine["C"][s] = _call(um, "C", q[s].copy(), dq[s].copy(), shape=(nv, nv))
            ref["C_dq"][s] = ref["C"][s] @ dq[s]
            mine["C_dq"][s] = mine["C"][s] @ dq[s]
        if um.has_G:
            ref["G"][s] = pin.computeGeneralizedGravity(model, data, q[s])
            mine["G"][s] = _call(um, "G", q[s].copy(), shape=(nv,))
    g = np.asarray(model.gravity.linear, dtype=float)
    report = UserModelReport(arm=arm.name, model=um.label, nv=nv,
                             gravity=[float(x) for x in g], tolerance=float(tolerance),
                             n_states=S, n_edge=len(edge_names), seed=seed, params=um.params,
                             not_provided=[k for k, has in (("C", um.has_C), ("G", um.has_G))
                                           if not has])
    # a reference that is zero everywhere (G of an arm moving in a horizontal plane) is
    # measured against the mass matrix's scale: round-off in it is not an error of 100 %
    floor = 1e-12 * max(1.0, float(np.abs(ref["M"]).max()))
    for k in USER_MODEL_QUANTITIES:
        if k not in ref:
            continue
        diff = np.abs(mine[k] - ref[k]).reshape(S, -1).max(axis=1)
        worst = int(np.argmax(diff))
        err = float(diff[worst])
        report.abs_error[k] = err
        report.rel_error[k] = err / max(float(np.abs(ref[k]).max()), floor)
        report.worst[k] = {"index": worst, "name": edge_names[worst] if worst < len(edge_names)
                           else None, "q": q[worst].tolist(), "dq": dq[worst].tolist(),
                           "abs_error": err}
    report.seconds = time.perf_counter() - t0
    return report
