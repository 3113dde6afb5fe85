"""The paper's closed-form two-link model (eq. 64), independent of Pinocchio.

Used only to validate the Pinocchio model layer (``mmctl validate``); the rest of
mmctl reads dynamics from :class:`mmctl.models.Formation`.

    P1 = J1 + m1 ra1^2 + m2 r1^2 + J2 + m2 ra2^2,  P2 = m2 r1 ra2,  P3 = J2 + m2 ra2^2
    M  = [[P1 + 2 P2 cos q2,  P3 + P2 cos q2],
          [P3 + P2 cos q2,    P3           ]]
    C  = [[-P2 sin q2 dq2,  -P2 sin q2 (dq1 + dq2)],
          [ P2 sin q2 dq1,   0                   ]]

The extracted text lost its minus signs and prints the (1,1) and (2,1) velocity
factors swapped; the reading above (docs/equations.md, section 1) is the standard
Christoffel-symbol Coriolis matrix of this arm (dM/dt - 2C skew-symmetric), and it is
the one a URDF with the Table-2 geometry reproduces.

``gravity_physical`` is not in the paper: it is the gravity torque of the same arm
moving in a vertical plane with gravity ``-g`` along the base y axis (the convention of
the "physical" gravity mode), written out for validation:

    G1 = g ((m1 ra1 + m2 r1) cos q1 + m2 ra2 cos(q1 + q2)),  G2 = g m2 ra2 cos(q1 + q2).

All methods broadcast over leading axes: ``q`` (..., 2) -> M (..., 2, 2). With a
sequence of ArmParams the parameters have shape (n,) and ``q`` is (n, 2) or
(..., n, 2).
"""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ParameterError
from .table2 import ArmParams

__all__ = ["ClosedFormTwoLink"]


class ClosedFormTwoLink:
    """Eq. 64 for one arm or a stack of arms (each an :class:`ArmParams`)."""

    def __init__(self, params: ArmParams | Sequence[ArmParams]):
        single = isinstance(params, ArmParams)
        plist = [params] if single else list(params)
        if not plist or not all(isinstance(p, ArmParams) for p in plist):
            raise ParameterError("ClosedFormTwoLink needs an ArmParams or a non-empty "
                                 "sequence of ArmParams")
        self.params = params
        self.single = single

        def arr(attr: str) -> np.ndarray | float:
            a = np.array([getattr(p, attr) for p in plist], dtype=float)
            return float(a[0]) if single else a

        self.P1, self.P2, self.P3 = arr("P1"), arr("P2"), arr("P3")
        self.m1, self.m2 = arr("m1"), arr("m2")
        self.r1, self.ra1, self.ra2 = arr("r1"), arr("ra1"), arr("ra2")

    @staticmethod
    def _split(x: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
        a = np.asarray(x, dtype=float)
        if a.shape[-1:] != (2,):
            raise ParameterError(f"ClosedFormTwoLink: {name} must end in an axis of "
                                 f"length 2, got shape {a.shape}")
        return a[..., 0], a[..., 1]

    def mass_matrix(self, q: Any) -> np.ndarray:
        """M(q) (..., 2, 2) (eq. 64)."""
        _, q2 = self._split(q, "q")
        c = np.cos(q2)
        m12 = self.P3 + self.P2 * c
        m11 = self.P1 + 2.0 * self.P2 * c
        m22 = np.broadcast_to(self.P3, m11.shape)
        return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)

    def coriolis(self, q: Any, dq: Any) -> np.ndarray:
        """C(q, dq) (..., 2, 2) (eq. 64), C dq the Coriolis/centrifugal torque."""
        _, q2 = self._split(q, "q")
        dq1, dq2 = self._split(dq, "dq")
        h = self.P2 * np.sin(q2)
        c11 = -h * dq2
        c12 = -h * (dq1 + dq2)
        c21 = h * dq1
        c22 = np.zeros_like(c11)
        return np.stack([np.stack([c11, c12], -1), np.stack([c21, c22], -1)], -2)

    def gravity_physical(self, q: Any, g: float = 9.81) -> np.ndarray:
        """Gravity torque (..., 2) in a vertical plane, gravity -g along base y (not eq. 64)."""
        q1, q2 = self._split(q, "q")
        c1, c12 = np.cos(q1), np.cos(q1 + q2)
        g2 = g * self.m2 * self.ra2 * c12
        g1 = g * (self.m1 * self.ra1 + self.m2 * self.r1) * c1 + g2
        return np.stack([g1, g2], -1)

    def forward_dynamics(self, q: Any, dq: Any, tau: Any, G: Any = 0.0) -> np.ndarray:
        """ddq = M^-1 (tau - C dq - G) (eqs. 1-2), by a 2x2 solve."""
        M = self.mass_matrix(q)
        C = self.coriolis(q, dq)
        rhs = (np.asarray(tau, dtype=float) - np.einsum("...ij,...j->...i", C, dq)
               - np.asarray(G, dtype=float))
        return np.linalg.solve(M, rhs[..., None])[..., 0]
