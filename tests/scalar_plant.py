"""The scalar learning problem the learner tests share: σ̇ = A σ + F τ with the
discounted cost ∫ e^{−W t} (σ² + τ²) dt, whose value is P σ² with P the positive root
of the discounted Riccati equation (the analytic oracle of every learner)."""
from __future__ import annotations

import numpy as np

A = -0.5
W = 0.1
FS = (0.5, 1.0, 2.0)
DT = 2e-3
SIG0 = 2.0
T_RESET = 2.0


def riccati_P(a, F, w):
    """P of the discounted scalar Riccati equation 2aP − wP − F²P² + 1 = 0 (P > 0)."""
    F = np.asarray(F, dtype=float)
    return (-(w - 2 * a) + np.sqrt((w - 2 * a) ** 2 + 4 * F ** 2)) / (2 * F ** 2)
