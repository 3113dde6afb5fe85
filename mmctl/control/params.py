"""The parameter declarations of the control components whose kernels read them
(QPPC, the sliding surfaces, the fault compensator, the actuators): one
:func:`~mmctl._params.param` per parameter, from which the checks, the schema, the
kernel packing and slots, the resolved-scenario dump and the docs tables come
(:mod:`mmctl._params`). The learners' are in :mod:`mmctl.control.learner_params`.

They live here, apart from the component classes, so that the kernel modules
(:mod:`mmctl.control.kernels`, :mod:`mmctl.control.step_kernels`) can generate their
slot constants from them without an import cycle; each component module re-exports
its own (``from mmctl.control.qppc import QPPCParams``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .._params import OneOf, Params, Range, between, nonnegative, param, positive
from ..errors import ParameterError

__all__ = ["QPPCParams", "QPPC_EDGES", "AGITSMCParams", "Case1Params", "Case2Params",
           "Case3Params", "ERROR_READINGS", "FaultCompensationParams", "ActuatorParams",
           "ACTUATOR_MODES"]

#: laws at the QPPC domain edge (QPPCParams.edge)
QPPC_EDGES = ("stop", "saturate")
#: A-7: which error the comparison surfaces act on: the raw E = q − q̂ (as printed),
#: or QPPC's transformed error Z (so that only the surface differs from AGITSMC)
ERROR_READINGS = ("raw", "qppc")
#: [actuators] mode
ACTUATOR_MODES = ("clamp", "scale")


# ------------------------------------------------------------------------------ QPPC
@dataclass(frozen=True)
class QPPCParams(Params):
    """Performance function parameters (eq. 14; Table 3: β0 = 10, β∞ = 0.5, Ta = 20 s).

    Requires β0 > 0, β∞ > 0, β∞ < β0 and Ta > 0.

    ``edge`` is the law at the domain edge (docs/reproduction.md R-8): ``"stop"`` (the
    paper: the transform is undefined there, the simulator stops with the diagnosis)
    or ``"saturate"``: arctan(E)/β is clamped at ±(π/2 − ``edge_margin``), so Z stays
    finite (|Z| <= cot(edge_margin)) and the command bounded, a law a real controller
    can run when a disturbance or fault pushes E to the envelope.
    """

    beta0: float = param(10.0, check=positive, doc="β(0) of the performance function (eq. 14)")
    beta_inf: float = param(0.5, check=positive, doc="β∞, the final value of β (eq. 14), < beta0")
    Ta: float = param(20.0, check=positive, unit="s", doc="time at which β reaches β∞ (eq. 14)")
    edge: str = param("stop", check=OneOf(QPPC_EDGES),
                      doc="law at the domain edge: \"stop\" the run, or \"saturate\" the "
                          "transform (R-8)")
    edge_margin: float = param(
        0.5, check=between(0.0, 1.0, lo_open=True, hi_open=True), unit="rad",
        pack=lambda p: p.edge_margin if p.edge == "saturate" else 0.0,
        doc="clamp of arctan(E)/β at ±(π/2 − edge_margin) under edge = \"saturate\"")

    def check_together(self) -> None:
        if not self.beta_inf < self.beta0:
            raise ParameterError(
                f"QPPCParams.beta_inf must be < beta0 (= {self.beta0!r}), got {self.beta_inf!r}")


# -------------------------------------------------------------------------- surfaces
@dataclass(frozen=True)
class AGITSMCParams(Params):
    """Parameters of AGITSMC (eqs. 20-21; Table 3: a1 = 10, a2 = 7, b3 = 0.2, c1 = c2 = 2).

    ``gain_exponent`` (A-4): ``'2c'`` (default, the printed
    ``b1 = a1 / (2 − Et²)^(2 c1)``, so ``a1/2^(2c1) ≤ b1 < a1``) or ``'c'``
    (``b1 = a1 / (2 − Et²)^c1``, bound ``a1/2^c1``). Same for b2 with c2.

    ``input_gain``: ``'paper'`` (default, eq. 21: ``F = b2 r Ht``, which treats the
    ḃ2 Ż term as part of f) or ``'exact'`` (``F = (b2 r + (∂b2/∂e) Ż) Ht``, the true
    ∂σ̇/∂τ: b2 depends on e = q̇ − v, so ḃ2 contains q̈ and hence τ). The two agree at
    e = 0; the paper's F is always > 0, the exact one need not be.

    Requires a1, a2, c1, c2 > 0 and b3 ≥ 0. The kernel reads the powers of
    (2 − Et²) (:meth:`exponents`) in the slots of c1, c2.
    """

    a1: float = param(10.0, check=positive, doc="gain of b1 = a1 / (2 − Et²)^(2 c1) (eq. 20)")
    a2: float = param(7.0, check=positive, doc="gain of b2 = a2 / (2 − et²)^(2 c2) (eq. 20)")
    b3: float = param(0.2, check=nonnegative, doc="weight of the integral term (eq. 20)")
    c1: float = param(2.0, check=positive, pack=lambda p: p.exponents()[0],
                      doc="exponent of b1 (eq. 20)")
    c2: float = param(2.0, check=positive, pack=lambda p: p.exponents()[1],
                      doc="exponent of b2 (eq. 20)")
    gain_exponent: str = param("2c", check=OneOf(("2c", "c")),
                               doc="power of (2 − Et²): 2 c (as printed) or c (A-4)")
    input_gain: str = param("paper", check=OneOf(("paper", "exact")),
                            pack=lambda p: 1.0 if p.input_gain == "exact" else 0.0,
                            doc="F of eq. 21 as printed, or exact (with the ∂b2/∂e term)")

    def exponents(self) -> tuple[float, float]:
        """(p1, p2): the powers of (2 − Et²) in b1, b2 under ``gain_exponent``."""
        m = 2.0 if self.gain_exponent == "2c" else 1.0
        return m * float(self.c1), m * float(self.c2)


_ERROR_DOC = "error the surface acts on: raw E, or QPPC's Z (A-7)"


@dataclass(frozen=True)
class Case1Params(Params):
    """Case 1 (ref. 13, Table 4: k1 = 7, k2 = k3 = 2), read as (A-8)::

        ϑ = Ė + k1 ρ^k2 / (ρ^k2 − |E|^k2) · sig^k3(E)

    a barrier gain equal to k1 at E = 0 (and for ρ = ∞) that grows without bound as
    |E| → ρ. Requires k1, k2, k3 > 0 (the paper states k2, k3 > 1; not enforced).
    """

    k1: float = param(7.0, check=positive, doc="barrier gain at E = 0 (Table 4, A-8)")
    k2: float = param(2.0, check=positive, doc="barrier exponent (Table 4)")
    k3: float = param(2.0, check=positive, doc="exponent of sig^k3(E) (Table 4)")
    error: str = param("raw", check=OneOf(ERROR_READINGS), doc=_ERROR_DOC)


@dataclass(frozen=True)
class Case2Params(Params):
    """Case 2 (ref. 12, Table 4: k4 = 0.2, k5 = 2): ϑ = Ė + k4 ∫₀ᵗ sig^k5(E) dr.

    Requires k4, k5 > 0.
    """

    k4: float = param(0.2, check=positive, doc="gain of the integral ∫ sig^k5(E) (Table 4)")
    k5: float = param(2.0, check=positive, doc="exponent of sig^k5(E) (Table 4)")
    error: str = param("raw", check=OneOf(ERROR_READINGS), doc=_ERROR_DOC)


@dataclass(frozen=True)
class Case3Params(Params):
    """Case 3 (ref. 11, Table 4: k6 = 9, k8 = 7, k7 = k9 = 2)::

        ϑ = E + k6 sig^k7(E) + k8 sig^k9(Ė),   ∂ϑ/∂q̇ = k8 k9 |Ė|^(k9 − 1)

    ``eps`` regularises the input gain, ``∂ϑ/∂q̇ ≈ k8 k9 (Ė² + eps²)^((k9 − 1)/2)``:
    for k9 > 1 the exact gain vanishes at Ė = 0 (no control authority through F), for
    k9 < 1 it is infinite; with eps > 0 it stays positive and finite. ``eps = 0`` gives
    the exact gain and is rejected for k9 < 1 (a scenario file asks eps > 0).

    Requires k6 ≥ 0, k7, k8, k9 > 0, eps ≥ 0.
    """

    k6: float = param(9.0, check=nonnegative, doc="gain of sig^k7(E) (Table 4)")
    k7: float = param(2.0, check=positive, doc="exponent of sig^k7(E) (Table 4)")
    k8: float = param(7.0, check=positive, doc="gain of sig^k9(Ė) (Table 4)")
    k9: float = param(2.0, check=positive, doc="exponent of sig^k9(Ė) (Table 4)")
    eps: float = param(1e-3, check=nonnegative,
                       doc="regularises the input gain k8 k9 (Ė² + eps²)^((k9−1)/2) at Ė = 0")
    error: str = param("raw", check=OneOf(ERROR_READINGS), doc=_ERROR_DOC)

    def check_together(self) -> None:
        if self.k9 < 1.0 and self.eps == 0.0:
            raise ParameterError(
                f"Case3Params.eps must be > 0 when k9 < 1 (the input gain k8 k9 |Ė|^(k9-1) is "
                f"infinite at Ė = 0), got eps = {self.eps!r} with k9 = {self.k9!r}")


# ---------------------------------------------------------------------- compensation
@dataclass(frozen=True)
class FaultCompensationParams(Params):
    """Gains of eqs. 38-42 (Table 3: k11 = 0.1, k12 = 50, k21 = 0.1, k22 = 20,
    γ̂1(0) = γ̂2(0) = 0). ``boundary_floor`` >= 0 (A-6; 0 = paper) and ``enabled``
    (False: τγ = τh and the estimates are frozen). ``rate_bound`` ν (R-13): the
    gradient x = F σ α of eq. 41 becomes x / (1 + (x/ν)²); inf = the paper's law.
    ``deadzone`` δ (R-14): no adaptation (leakage only) while |σ| < δ; 0 = the paper's."""

    k11: float = param(0.1, check=positive, unit="1/s", doc="leakage of γ̂1 (eq. 41)")
    k12: float = param(50.0, check=positive, doc="γ̂1 adaptation gain (eq. 41)")
    k21: float = param(0.1, check=positive, unit="1/s", doc="leakage of γ̂2 (eq. 42)")
    k22: float = param(20.0, check=positive, doc="decaying boundary k22² e^(−2t) of ρ (eq. 38)")
    gamma1_0: float = param(0.0, check=nonnegative, pack=False, doc="γ̂1(0)")
    gamma2_0: float = param(0.0, check=nonnegative, pack=False, doc="γ̂2(0)")
    boundary_floor: float = param(0.0, check=nonnegative,
                                  doc="a fixed boundary layer of the robust term γ̂2 σ/ρ (A-6)")
    enabled: bool = param(True, ipack=True, doc="the compensation of eqs. 37-42 on/off")
    rate_bound: float = param(math.inf, check=Range(lo=0.0, lo_open=True, inf_ok=True),
                              doc="ν of the normalised γ̂1 law, |γ̂̇1 + k11 γ̂1| <= k12 ν / 2 "
                                  "(R-13); inf = the paper's law")
    deadzone: float = param(0.0, check=nonnegative,
                            doc="δ of the adaptation's dead zone: while |σ| < δ, γ̂̇1 = "
                                "−k11 γ̂1 and γ̂̇2 = −k21 γ̂2 (R-14); 0 = the paper's law")


# ------------------------------------------------------------------------- actuators
@dataclass(frozen=True)
class ActuatorParams(Params):
    """``saturate``: clamp the command at the limits; ``effort_scale`` (> 0): the
    fraction of the URDF effort limit allowed; ``antiwindup``: conditional
    integration while saturated; ``mode``: ``"clamp"`` (per joint) or ``"scale"``
    (per arm, direction-preserving). The float segment is the limits (n·N), not a
    parameter; the int segment is ``[saturate, antiwindup, mode]``, then the law code
    (:attr:`mmctl.control.actuators.Actuators.law`)."""
    saturate: bool = param(False, ipack=True,
                           doc="clamp τ_cmd at ± the effort limits (R-7)")
    effort_scale: float = param(1.0, check=between(0.0, 100.0, lo_open=True), pack=False,
                                doc="the fraction of each joint's effort limit allowed")
    antiwindup: bool = param(True, ipack=True,
                             doc="conditional integration while saturated (γ̂ may only "
                                 "decrease, s and θ̂ frozen)")
    mode: str = param("clamp", check=OneOf(ACTUATOR_MODES), ipack=True,
                      doc="\"clamp\" each joint, or \"scale\" each arm's feedback by one "
                          "factor (R-12)")
