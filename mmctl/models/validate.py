"""Pinocchio against the closed-form model of eq. 64, for the Table-2 arms (``mmctl validate``).

For every arm, at ``n_random`` random states plus a grid of edge cases (q2 = 0, +-pi,
+-pi/2; q1 = 0, pi/2, -pi, 2; zero, moderate and large velocities, 30 rad/s), the
formation of the Table-2 arms (one combined Pinocchio model, as the simulator uses it)
is compared with :class:`ClosedFormTwoLink`:

* ``M``    CRBA against eq. 64;
* ``C``    Pinocchio's Coriolis matrix against eq. 64;
* ``ddq``  ABA with paper gravity and an extra joint torque, ABA without gravity, and
  ``dynamics_step``'s ddq, against ``M^-1 (tau + tau_ext - C dq - G)`` from eq. 64;
* ``Minv`` ``computeMinverse`` (as returned by ``dynamics_step``) against ``inv(M)``;
* ``G``    physical-mode gravity torque against the vertical-plane closed form;
* and M's symmetry (max |M - M^T|) and positive definiteness (min eigenvalue).

Errors are absolute (max over states and entries) and relative (normwise: that maximum
divided by the largest absolute reference entry over all states, so that states where
the reference is exactly zero, e.g. C at rest, do not divide by zero).
The check passes when every absolute error and the asymmetry are <= ``tolerance`` and
every M is positive definite.
"""
from __future__ import annotations

import itertools
import math
import os
import time
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from .. import _checks
from .._checks import DEFAULT_TOLERANCE, MAX_STATES, toml_error
from ..errors import ModelError, ParameterError
from .closed_form import ClosedFormTwoLink
from .formation import Formation
from .robot import STANDARD_GRAVITY, ArmModel
from .table2 import TABLE2, ArmParams, get_params

__all__ = ["QUANTITIES", "ArmValidation", "ValidationReport", "validation_states",
           "validate_table2", "DEFAULT_TOLERANCE", "MAX_STATES", "PARAM_KEYS",
           "load_params_file", "ClosedFormReport", "validate_closed_form",
           "CLOSED_FORM_QUANTITIES", "check_planar_two_link", "check_sizes"]

#: compared quantities, in table order
QUANTITIES = ("M", "C", "ddq", "Minv", "G")


@dataclass
class ArmValidation:
    """Result for one arm: ``abs_error[q]`` and ``rel_error[q]`` for q in QUANTITIES."""

    name: str
    n_states: int
    abs_error: dict[str, float] = field(default_factory=dict)
    rel_error: dict[str, float] = field(default_factory=dict)
    M_asymmetry: float = 0.0
    M_min_eigenvalue: float = math.inf

    def max_abs_error(self) -> float:
        return max([*self.abs_error.values(), self.M_asymmetry])

    def passed(self, tolerance: float) -> bool:
        return self.max_abs_error() <= tolerance and self.M_min_eigenvalue > 0


@dataclass
class ValidationReport:
    tolerance: float
    n_random: int
    n_edge: int
    seed: int
    arms: dict[str, ArmValidation]
    seconds: float = 0.0

    @property
    def max_abs_error(self) -> float:
        return max(a.max_abs_error() for a in self.arms.values())

    @property
    def passed(self) -> bool:
        return all(a.passed(self.tolerance) for a in self.arms.values())

    def to_dict(self) -> dict:
        """The ``mmctl validate --json`` object."""
        return {
            "tolerance": self.tolerance,
            "max_abs_error": self.max_abs_error,
            "passed": self.passed,
            "states_per_arm": self.n_random + self.n_edge,
            "arms": {
                name: {**{q: a.abs_error[q] for q in QUANTITIES},
                       "M_asymmetry": a.M_asymmetry, "M_min_eigenvalue": a.M_min_eigenvalue}
                for name, a in self.arms.items()},
        }

    def format_table(self) -> str:
        lines = [
            f"Pinocchio vs closed form (eq. 64): {self.n_random} random + {self.n_edge} edge "
            f"states per arm (seed {self.seed}), tolerance {self.tolerance:g}",
            "",
            "arm   " + "".join(f"{q + ' abs':>11}{q + ' rel':>11}" for q in QUANTITIES)
            + f"{'|M-M^T|':>10}{'min eig M':>11}",
        ]
        for name, a in self.arms.items():
            lines.append(f"{name:<6}" + "".join(
                f"{a.abs_error[q]:>11.2e}{a.rel_error[q]:>11.2e}" for q in QUANTITIES)
                + f"{a.M_asymmetry:>10.1e}{a.M_min_eigenvalue:>11.4g}")
        verdict = "PASS" if self.passed else "FAIL"
        lines += ["", f"{verdict}: max abs error {self.max_abs_error:.3e} "
                      f"({'<=' if self.passed else '>'} {self.tolerance:g}); "
                      f"every M symmetric positive definite: "
                      f"{all(a.M_min_eigenvalue > 0 for a in self.arms.values())}; "
                      f"{self.seconds:.2f} s"]
        return "\n".join(lines)


def validation_states(n_random: int, n_arms: int, seed: int = 0
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """(q, dq, tau, tau_ext) each (S, n_arms, 2), and the number of edge states.

    Random states: q uniform in [-2 pi, 2 pi], dq in [-5, 5] rad/s, tau in [-50, 50] N m,
    tau_ext in [-1, 1] N m, independent per arm. Edge states (the same for every arm)
    first: the grid q1 in {0, pi/2, -pi, 2}, q2 in {0, pi, -pi, pi/2, -pi/2, 2},
    dq in {(0, 0), (1, -1), (30, -30), (-30, 30)}, with tau = (10, -10).
    """
    rng = np.random.default_rng(seed)
    grid = list(itertools.product((0.0, math.pi / 2, -math.pi, 2.0),
                                  (0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2, 2.0),
                                  ((0.0, 0.0), (1.0, -1.0), (30.0, -30.0), (-30.0, 30.0))))
    e = len(grid)
    qe = np.array([[q1, q2] for q1, q2, _ in grid])
    dqe = np.array([dq for _, _, dq in grid])
    shape = (n_random, n_arms, 2)
    q = np.concatenate([np.broadcast_to(qe[:, None], (e, n_arms, 2)),
                        rng.uniform(-2 * math.pi, 2 * math.pi, shape)])
    dq = np.concatenate([np.broadcast_to(dqe[:, None], (e, n_arms, 2)),
                         rng.uniform(-5.0, 5.0, shape)])
    tau = np.concatenate([np.broadcast_to([10.0, -10.0], (e, n_arms, 2)),
                          rng.uniform(-50.0, 50.0, shape)])
    tau_ext = np.concatenate([np.zeros((e, n_arms, 2)), rng.uniform(-1.0, 1.0, shape)])
    return q, dq, tau, tau_ext, e


def check_sizes(n_states: int, seed: int, tolerance: float, minimum: int = 0) -> None:
    """``--states`` within 0..MAX_STATES, ``--seed`` >= 0, ``--tolerance`` > 0."""
    _checks.positive_int("", "--states", n_states, minimum=minimum)
    if n_states > MAX_STATES:
        raise ParameterError(f"--states {n_states} exceeds the limit {MAX_STATES}")
    _checks.positive_int("", "--seed", seed, minimum=0)
    _checks.positive("", "--tolerance", tolerance)


def _errors(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per (state, arm): max-abs error, and the reference's max-abs value."""
    axes = tuple(range(2, a.ndim))
    return np.abs(a - b).max(axis=axes), np.abs(b).max(axis=axes)


def validate_table2(n_random: int = 1000, seed: int = 0,
                    tolerance: float = DEFAULT_TOLERANCE,
                    names: Sequence[str] | None = None) -> ValidationReport:
    """Compare Pinocchio and eq. 64 for the Table-2 arms (all, or ``names``)."""
    check_sizes(n_random, seed, tolerance)
    names = list(TABLE2) if names is None else list(names)
    params = [get_params(n) for n in names]
    t0 = time.perf_counter()
    arms = [ArmModel.from_table2(p.name) for p in params]
    n = len(arms)
    paper = Formation(arms, gravity="paper")
    none = Formation(arms, gravity="none")
    phys = Formation(arms, gravity="physical")
    cf = ClosedFormTwoLink(params)
    q, dq, tau, tau_ext, n_edge = validation_states(n_random, n, seed)
    S = q.shape[0]

    M = np.empty((S, n, 2, 2))
    C = np.empty((S, n, 2, 2))
    Minv = np.empty((S, n, 2, 2))
    G = np.empty((S, n, 2))
    dd_paper = np.empty((S, n, 2))
    dd_none = np.empty((S, n, 2))
    dd_step = np.empty((S, n, 2))
    for s in range(S):
        M[s] = paper.mass_matrix(q[s])
        C[s] = paper.coriolis(q[s], dq[s])
        G[s] = phys.gravity(q[s])
        dd_paper[s] = paper.forward_dynamics(q[s], dq[s], tau[s], tau_ext[s])
        dd_none[s] = none.forward_dynamics(q[s], dq[s], tau[s])
        dd_step[s], Minv[s] = paper.dynamics_step(q[s], dq[s], tau[s] + tau_ext[s])

    M_cf = cf.mass_matrix(q)
    C_cf = cf.coriolis(q, dq)
    G_cf = cf.gravity_physical(q, STANDARD_GRAVITY)
    Gp = paper.paper_gravity
    dd_paper_cf = cf.forward_dynamics(q, dq, tau + tau_ext, Gp)
    dd_none_cf = cf.forward_dynamics(q, dq, tau)
    Minv_cf = np.linalg.inv(M_cf)

    e = {"M": _errors(M, M_cf), "C": _errors(C, C_cf), "Minv": _errors(Minv, Minv_cf),
         "G": _errors(G, G_cf)}
    dds = [_errors(dd_paper, dd_paper_cf), _errors(dd_none, dd_none_cf),
           _errors(dd_step, dd_paper_cf)]
    e["ddq"] = (np.maximum.reduce([d[0] for d in dds]), np.maximum.reduce([d[1] for d in dds]))
    asym = np.abs(M - np.swapaxes(M, -1, -2)).max(axis=(2, 3))
    min_eig = np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, -1, -2)))[..., 0]

    results = {}
    for i, name in enumerate(names):
        results[name] = ArmValidation(
            name=name, n_states=S,
            abs_error={k: float(e[k][0][:, i].max()) for k in QUANTITIES},
            rel_error={k: float(e[k][0][:, i].max() / max(e[k][1][:, i].max(), 1e-300))
                       for k in QUANTITIES},
            M_asymmetry=float(asym[:, i].max()),
            M_min_eigenvalue=float(min_eig[:, i].min()))
    return ValidationReport(tolerance=float(tolerance), n_random=n_random, n_edge=n_edge,
                            seed=seed, arms=results, seconds=time.perf_counter() - t0)


# ----------------------------------------------------------------------------------
# a lab's own 2-link arm: its URDF against eq. 64 with its own parameter table
# ----------------------------------------------------------------------------------
#: the keys of a ``--params`` file (Table 2's columns)
PARAM_KEYS = ("J1", "J2", "m1", "m2", "r1", "r2", "ra1", "ra2")
#: compared quantities of :func:`validate_closed_form` (gravity off: G depends on how
#: the arm is mounted, and the identities' power balance covers it)
CLOSED_FORM_QUANTITIES = ("M", "C", "Minv", "ddq")


def load_params_file(path: str | os.PathLike) -> ArmParams:
    """The :class:`ArmParams` of a TOML file holding J1, J2, m1, m2, r1, r2, ra1, ra2.

    Keys at the top level, as in Table 2 (SI units), each a finite number > 0; an
    optional ``name`` string. Anything else is a :class:`ParameterError` naming the
    file, the key and the value.
    """
    p = Path(path)
    label = str(p)
    try:
        text = p.read_bytes()
    except FileNotFoundError:
        raise ParameterError(f"--params file not found: {label}") from None
    except IsADirectoryError:
        raise ParameterError(f"--params {label}: is a folder, not a TOML file") from None
    except OSError as exc:
        raise ParameterError(f"--params {label}: cannot read it: {exc.strerror or exc}") \
            from None
    try:
        doc = tomllib.loads(text.decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{label}: not UTF-8 text (byte {exc.start + 1})") from None
    except RecursionError:
        raise ParameterError(f"{label}: invalid TOML: nested too deeply") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{label}: invalid TOML: "
                             f"{toml_error(exc, text.decode('utf-8-sig'))}") from None
    unknown = [k for k in doc if k not in PARAM_KEYS and k != "name"]
    if unknown:
        raise ParameterError(f"{label}: unknown key {unknown[0]!r} (expected "
                             f"{', '.join(PARAM_KEYS)} and optionally name)")
    missing = [k for k in PARAM_KEYS if k not in doc]
    if missing:
        raise ParameterError(f"{label}: missing key{'s' if len(missing) > 1 else ''} "
                             f"{', '.join(missing)} (a Table-2 row: {', '.join(PARAM_KEYS)})")
    values = {}
    for key in PARAM_KEYS:
        v = doc[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ParameterError(f"{label}: {key} = {v!r} is not a number")
        if not math.isfinite(v) or v <= 0:
            raise ParameterError(f"{label}: {key} = {v!r} must be a finite number > 0")
        values[key] = float(v)
    name = doc.get("name", p.stem)
    if not isinstance(name, str) or not name.strip():
        raise ParameterError(f"{label}: name = {name!r} must be a non-empty string")
    return ArmParams(name=name, **values)


def check_planar_two_link(arm: ArmModel) -> None:
    """Eq. 64 needs two revolute joints with parallel axes."""
    m = arm.model
    if m.nv != 2:
        raise ModelError(f"{arm.source}: the eq.-64 check needs a 2-joint planar arm; "
                         f"{arm.name!r} has {m.nv} joints ({', '.join(arm.joint_names)})")
    data = m.createData()
    J = pin.computeJointJacobians(m, data, pin.neutral(m))
    if np.linalg.norm(J[3:, 0]) < 0.5 or np.linalg.norm(J[3:, 1]) < 0.5:
        raise ModelError(f"{arm.source}: the eq.-64 check needs two revolute joints; "
                         f"{arm.name!r} has a prismatic joint")
    if np.linalg.norm(np.cross(J[3:, 0], J[3:, 1])) > 1e-9:
        raise ModelError(f"{arm.source}: the eq.-64 check needs parallel joint axes (a "
                         f"planar arm); {arm.name!r} has axes {J[3:, 0].round(6).tolist()} "
                         f"and {J[3:, 1].round(6).tolist()}")


@dataclass
class ClosedFormReport:
    """A 2-link arm's Pinocchio model against eq. 64 with a parameter table."""

    arm: str
    params: ArmParams
    params_source: str
    tolerance: float
    n_states: int
    seed: int
    rel_error: dict[str, float] = field(default_factory=dict)
    abs_error: dict[str, float] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return all(self.rel_error[q] <= self.tolerance for q in CLOSED_FORM_QUANTITIES)

    def to_dict(self) -> dict:
        return {"params_source": self.params_source,
                "params": {k: getattr(self.params, k) for k in PARAM_KEYS},
                "states": self.n_states, "tolerance": self.tolerance, "passed": self.passed,
                "quantities": {q: {"error": self.rel_error[q], "abs_error": self.abs_error[q],
                                   "tolerance": self.tolerance,
                                   "passed": self.rel_error[q] <= self.tolerance}
                               for q in CLOSED_FORM_QUANTITIES}}

    def format_table(self) -> str:
        p = self.params
        lines = [f"{self.arm} against eq. 64 with {self.params_source}: "
                 + " ".join(f"{k}={getattr(p, k):g}" for k in PARAM_KEYS),
                 f"  {'quantity':<10}{'rel error':>11}{'abs error':>11}{'tolerance':>11}  result"]
        for q in CLOSED_FORM_QUANTITIES:
            ok = self.rel_error[q] <= self.tolerance
            lines.append(f"  {q:<10}{self.rel_error[q]:>11.2e}{self.abs_error[q]:>11.2e}"
                         f"{self.tolerance:>11.0e}  {'ok' if ok else 'FAIL'}")
        return "\n".join(lines)


def validate_closed_form(arm: ArmModel, params: ArmParams, n_random: int = 1000,
                         seed: int = 0, tolerance: float = DEFAULT_TOLERANCE,
                         params_source: str = "its parameter table") -> ClosedFormReport:
    """Compare a 2-link planar arm's M, C, M^-1 and ddq (gravity off) with eq. 64.

    States as :func:`validation_states` (edge grid plus ``n_random`` random ones);
    errors are relative (normwise, see the module docstring).
    """
    check_sizes(n_random, seed, tolerance)
    check_planar_two_link(arm)
    model = pin.Model(arm.model)
    model.gravity = pin.Motion.Zero()
    data = model.createData()
    cf = ClosedFormTwoLink(params)
    q, dq, tau, _, _ = validation_states(n_random, 1, seed)
    q, dq, tau = q[:, 0], dq[:, 0], tau[:, 0]
    S = q.shape[0]
    M = np.empty((S, 2, 2))
    C = np.empty((S, 2, 2))
    Minv = np.empty((S, 2, 2))
    dd = np.empty((S, 2))
    for s in range(S):
        M[s] = pin.crba(model, data, q[s])
        M[s] = np.triu(M[s]) + np.triu(M[s], 1).T
        C[s] = pin.computeCoriolisMatrix(model, data, q[s], dq[s])
        dd[s] = pin.aba(model, data, q[s], dq[s], tau[s], pin.Convention.WORLD)
        Minv[s] = pin.computeMinverse(model, data)
        Minv[s] = np.triu(Minv[s]) + np.triu(Minv[s], 1).T
    M_cf = cf.mass_matrix(q)
    pairs = {"M": (M, M_cf), "C": (C, cf.coriolis(q, dq)), "Minv": (Minv, np.linalg.inv(M_cf)),
             "ddq": (dd, cf.forward_dynamics(q, dq, tau))}
    report = ClosedFormReport(arm=arm.name, params=params, params_source=params_source,
                              tolerance=float(tolerance), n_states=S, seed=seed)
    for name, (a, b) in pairs.items():
        err = float(np.abs(a - b).max())
        report.abs_error[name] = err
        report.rel_error[name] = err / max(float(np.abs(b).max()), 1e-300)
    return report
