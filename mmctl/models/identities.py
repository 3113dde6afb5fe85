"""Identities every rigid-body model obeys, checked on any arm (``mmctl validate ARM``).

A URDF can be wrong in ways no single algorithm notices (an inertia about the wrong
point, a sign in an axis): each check below compares two computations that share as
little code as possible, at seeded random states (q uniform within the joint limits,
[-pi, pi] where unbounded; dq uniform in [-1, 1]; tau uniform within +-effort_limit).
All Pinocchio calls use the arm's own model with its own gravity (eqs. 1-2):

``M_symmetric``            M from n RNEA calls (tau = M e_k with dq = 0, gravity off) is
                           symmetric;
``M_crba_vs_rnea``         CRBA equals that M;
``M_positive_definite``    min over states of lambda_min(M) / lambda_max(M) > 0;
``dM_dq_finite_diff``      dM/dq from Pinocchio's analytic RNEA derivatives
                           (``computeRNEADerivatives`` at dq = 0, ddq = e_j) equals
                           central differences of CRBA;
``Mdot_minus_2C_skew``     N = Mdot - 2C is skew-symmetric (Mdot = sum_k dM/dq_k dq_k,
                           C from ``computeCoriolisMatrix``);
``C_christoffel``          C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) dq_k
                           (Christoffel symbols of the first kind) equals Pinocchio's C;
``C_dq_vs_rnea``           C dq equals RNEA(q, dq, 0) - G(q);
``aba``                    ABA(q, dq, tau) equals M^-1 (tau - C dq - G) (a Cholesky solve);
``power_balance``          d/dt (1/2 dq^T M dq + U) = dq^T tau along the motion, with the
                           time derivative by central differences of Pinocchio's kinetic
                           and potential energy functions (kinematics only, no RNEA);
``free_motion_energy``     a free motion (tau = 0) integrated with classical RK4
                           (step ``FREE_MOTION_DT`` for ``FREE_MOTION_T``) keeps its total
                           energy.

Errors are relative and normwise: the largest absolute discrepancy over all states and
entries divided by the largest absolute value of the reference over all states (for
``free_motion_energy``: the drift over the kinetic energy plus the range of the
potential energy). Exact identities pass below ``tolerance`` (default 1e-9);
finite-difference ones below ``FD_TOLERANCE``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from .robot import ArmModel, sampling_range
from .validate import MAX_STATES, check_sizes

__all__ = ["IDENTITIES", "IdentityResult", "IdentityReport", "check_identities",
           "random_states", "EXACT_TOLERANCE", "FD_TOLERANCE", "FREE_MOTION_DT",
           "FREE_MOTION_T", "FREE_MOTION_RUNS", "MAX_STATES"]

EXACT_TOLERANCE = 1e-9
#: central differences (step ~1e-5) and RK4 (step 1e-4): truncation ~1e-10 relative
FD_TOLERANCE = 1e-6
FREE_MOTION_DT = 1e-4
FREE_MOTION_T = 0.05
#: free-motion integrations (from the first states)
FREE_MOTION_RUNS = 4
_FD_STEP = 1e-5
_POWER_STEP = 1e-4

IDENTITIES: dict[str, str] = {
    "M_symmetric": "M from RNEA columns is symmetric",
    "M_crba_vs_rnea": "CRBA equals M from RNEA columns",
    "M_positive_definite": "min lambda_min(M)/lambda_max(M) over states (must be > 0)",
    "dM_dq_finite_diff": "dM/dq (RNEA derivatives) vs central differences of CRBA",
    "Mdot_minus_2C_skew": "Mdot - 2C skew-symmetric",
    "C_christoffel": "C vs the Christoffel symbols of M",
    "C_dq_vs_rnea": "C dq vs RNEA(q, dq, 0) - G",
    "aba": "ABA vs M^-1 (tau - C dq - G)",
    "power_balance": "d/dt (kinetic + potential energy) vs dq^T tau",
    "free_motion_energy": "energy drift of an RK4 free motion",
}
_FD = ("dM_dq_finite_diff", "power_balance", "free_motion_energy")


@dataclass
class IdentityResult:
    error: float
    tolerance: float
    abs_error: float

    @property
    def passed(self) -> bool:
        return bool(self.error <= self.tolerance)


@dataclass
class IdentityReport:
    arm: str
    source: str
    nv: int
    n_states: int
    seed: int
    results: dict[str, IdentityResult] = field(default_factory=dict)
    min_eigenvalue_ratio: float = math.inf
    seconds: float = 0.0

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.results.values()) and self.min_eigenvalue_ratio > 0

    def to_dict(self) -> dict:
        out = {}
        for name, r in self.results.items():
            out[name] = {"error": r.error, "abs_error": r.abs_error, "tolerance": r.tolerance,
                         "passed": r.passed, "what": IDENTITIES[name]}
        out["M_positive_definite"]["min_eigenvalue_ratio"] = self.min_eigenvalue_ratio
        out["M_positive_definite"]["passed"] = self.min_eigenvalue_ratio > 0
        return {"arm": self.arm, "source": self.source, "nv": self.nv,
                "states": self.n_states, "seed": self.seed, "passed": self.passed,
                "identities": out, "seconds": self.seconds}

    def format_table(self) -> str:
        lines = [f"{self.arm}: rigid-body identities at {self.n_states} random states "
                 f"(seed {self.seed}), nv = {self.nv}", "",
                 f"  {'identity':<22}{'rel error':>11}{'tolerance':>11}  result"]
        for name, r in self.results.items():
            if name == "M_positive_definite":
                ok = self.min_eigenvalue_ratio > 0
                lines.append(f"  {name:<22}{self.min_eigenvalue_ratio:>11.2e}{'> 0':>11}  "
                             f"{'ok' if ok else 'FAIL'}   (min lambda ratio)")
                continue
            lines.append(f"  {name:<22}{r.error:>11.2e}{r.tolerance:>11.0e}  "
                         f"{'ok' if r.passed else 'FAIL'}")
        lines += ["", f"{'PASS' if self.passed else 'FAIL'}: {self.seconds:.2f} s"]
        return "\n".join(lines)


def random_states(arm: ArmModel, n: int, seed: int = 0
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, dq, tau), each (n, nv): q within the joint limits (see
    :func:`~mmctl.models.robot.sampling_range`), dq in [-1, 1], tau within +-effort_limit."""
    m = arm.model
    lo, hi = sampling_range(m)
    rng = np.random.default_rng(seed)
    q = rng.uniform(lo, hi, (n, m.nq))
    dq = rng.uniform(-1.0, 1.0, (n, m.nv))
    tau = rng.uniform(-1.0, 1.0, (n, m.nv)) * arm.effort_limit
    return q, dq, tau


class _Acc:
    """Running max of |a - b| and of |b| (normwise relative error)."""

    def __init__(self):
        self.err = 0.0
        self.ref = 0.0

    def add(self, a, b, floor: float = 0.0):
        """Compare a with the reference b; ``floor``: the quantity's natural scale, for
        states where b vanishes (dM/dq at a symmetric pose)."""
        self.err = max(self.err, float(np.max(np.abs(np.asarray(a) - np.asarray(b)))))
        self.ref = max(self.ref, float(np.max(np.abs(np.asarray(b)))), floor)

    def result(self, tol: float) -> IdentityResult:
        rel = self.err / self.ref if self.ref > 0 else self.err
        return IdentityResult(error=rel, tolerance=tol, abs_error=self.err)


def _sym(M: np.ndarray) -> np.ndarray:
    return np.triu(M) + np.triu(M, 1).T


def _energy(model, data, q, dq) -> float:
    return float(pin.computeKineticEnergy(model, data, q, dq)
                 + pin.computePotentialEnergy(model, data, q))


def _rk4_free_motion(model, data, q, dq, dt, steps) -> tuple[float, float, float]:
    """(max |E - E0|, max kinetic energy, range of potential energy) along an RK4 run."""
    zero = np.zeros(model.nv)

    def f(x, v):
        return v, pin.aba(model, data, x, v, zero)

    E0 = _energy(model, data, q, dq)
    drift, kmax, umin, umax = 0.0, 0.0, math.inf, -math.inf
    for _ in range(steps):
        k1q, k1v = f(q, dq)
        k2q, k2v = f(q + 0.5 * dt * k1q, dq + 0.5 * dt * k1v)
        k3q, k3v = f(q + 0.5 * dt * k2q, dq + 0.5 * dt * k2v)
        k4q, k4v = f(q + dt * k3q, dq + dt * k3v)
        q = q + dt / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
        dq = dq + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        K = float(pin.computeKineticEnergy(model, data, q, dq))
        U = float(pin.computePotentialEnergy(model, data, q))
        drift = max(drift, abs(K + U - E0))
        kmax, umin, umax = max(kmax, K), min(umin, U), max(umax, U)
    return drift, kmax, umax - umin


def check_identities(arm: ArmModel, n_states: int = 200, seed: int = 0,
                     tolerance: float = EXACT_TOLERANCE) -> IdentityReport:
    """Check :data:`IDENTITIES` on ``arm`` at ``n_states`` seeded random states."""
    check_sizes(n_states, seed, tolerance, minimum=1)
    t0 = time.perf_counter()
    model = arm.model
    data = model.createData()
    flat = pin.Model(model)                     # the same arm with gravity off
    flat.gravity = pin.Motion.Zero()
    fdata = flat.createData()
    nv = model.nv
    eye = np.eye(nv)
    zero = np.zeros(nv)
    q_all, dq_all, tau_all = random_states(arm, n_states, seed)
    acc = {k: _Acc() for k in IDENTITIES if k not in ("M_positive_definite",
                                                      "free_motion_energy")}
    min_ratio = math.inf
    for q, dq, tau in zip(q_all, dq_all, tau_all):
        # M by RNEA columns (tau = M a at dq = 0 without gravity) and by CRBA
        M_rnea = np.column_stack([pin.rnea(flat, fdata, q, zero, eye[j]) for j in range(nv)])
        acc["M_symmetric"].add(M_rnea, M_rnea.T)
        M = _sym(pin.crba(model, data, q).copy())
        acc["M_crba_vs_rnea"].add(M, M_rnea)
        eig = np.linalg.eigvalsh(M)
        min_ratio = min(min_ratio, float(eig[0] / eig[-1]) if eig[-1] > 0 else -math.inf)
        # dM/dq: D[i, j, k] = d M_ij / d q_k, analytic (RNEA derivatives) and numeric
        D = np.empty((nv, nv, nv))
        for j in range(nv):
            dtau_dq, _, _ = pin.computeRNEADerivatives(flat, fdata, q, zero, eye[j])
            D[:, j, :] = dtau_dq
        D_fd = np.empty_like(D)
        for k in range(nv):
            h = _FD_STEP
            Mp = _sym(pin.crba(flat, fdata, q + h * eye[k]).copy())
            Mm = _sym(pin.crba(flat, fdata, q - h * eye[k]).copy())
            D_fd[:, :, k] = (Mp - Mm) / (2 * h)
        mscale = float(np.max(np.abs(M)))
        vscale = float(np.max(np.abs(dq)))
        acc["dM_dq_finite_diff"].add(D_fd, D, floor=mscale)
        # Coriolis: skew-symmetry and Christoffel symbols
        C = pin.computeCoriolisMatrix(model, data, q, dq).copy()
        Mdot = D @ dq
        N = Mdot - 2.0 * C
        acc["Mdot_minus_2C_skew"].add(N + N.T, 0.0 * N, floor=max(float(np.max(np.abs(Mdot))),
                                                                  mscale * vscale))
        Gamma = 0.5 * (D + np.swapaxes(D, 1, 2) - np.transpose(D, (2, 0, 1)))
        # Gamma[i, j, k] = 1/2 (D_ijk + D_ikj - D_jki)
        C_chr = Gamma @ dq
        acc["C_christoffel"].add(C, C_chr, floor=mscale * vscale)
        G = pin.computeGeneralizedGravity(model, data, q).copy()
        h_rnea = pin.rnea(model, data, q, dq, zero).copy()
        acc["C_dq_vs_rnea"].add(C @ dq, h_rnea - G, floor=mscale * vscale ** 2)
        # forward dynamics
        ddq = pin.aba(model, data, q, dq, tau).copy()
        L = np.linalg.cholesky(M)
        ref = np.linalg.solve(L.T, np.linalg.solve(L, tau - C @ dq - G))
        acc["aba"].add(ddq, ref)
        # power balance: dE/dt along (dq, ddq), fourth-order central differences (the
        # energy is quadratic in the velocity, so the step only has to resolve q)
        s = _POWER_STEP / max(1.0, vscale)

        def E(t):
            return _energy(model, data, q + t * dq, dq + t * ddq)

        dE = (E(-2 * s) - 8 * E(-s) + 8 * E(s) - E(2 * s)) / (12 * s)
        acc["power_balance"].add(dE, float(dq @ tau), floor=abs(float(dq @ G)))
    results = {}
    for name in IDENTITIES:
        tol = FD_TOLERANCE if name in _FD else tolerance
        if name == "M_positive_definite":
            results[name] = IdentityResult(error=max(0.0, -min_ratio), tolerance=0.0,
                                           abs_error=max(0.0, -min_ratio))
        elif name == "free_motion_energy":
            steps = int(round(FREE_MOTION_T / FREE_MOTION_DT))
            drift, scale = 0.0, 0.0
            for q, dq in list(zip(q_all, dq_all))[:FREE_MOTION_RUNS]:
                d, kmax, urange = _rk4_free_motion(model, data, q, dq, FREE_MOTION_DT, steps)
                drift, scale = max(drift, d), max(scale, kmax + urange)
            results[name] = IdentityResult(error=drift / scale if scale > 0 else drift,
                                           tolerance=tol, abs_error=drift)
        else:
            results[name] = acc[name].result(tol)
    return IdentityReport(arm=arm.name, source=arm.source, nv=nv, n_states=n_states,
                          seed=seed, results=results, min_eigenvalue_ratio=min_ratio,
                          seconds=time.perf_counter() - t0)
