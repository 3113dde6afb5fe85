"""The learners' parameter declarations (:mod:`mmctl._params`): CNNODP, the
actor-critic baseline and the identifier-actor-critic. Their classes are in
:mod:`mmctl.control.learners` and :mod:`mmctl.control.iac`, which re-export them.

Kernel data. The controller's step reads ``lam``, ``p0``, ``R`` (and ``pa`` for the
actor-critic) at the same slots for every kind (``LR_*`` of
:mod:`mmctl.control.step_kernels`, checked there), so every learner declares them
first, in that order. The identifier-actor-critic packs all its float parameters:
that segment is its kernel vector (``P_*`` of :mod:`mmctl.control.iac_kernels`).
"""
from __future__ import annotations

from dataclasses import dataclass

from .._checks import MAX_REPLAY
from .._params import Params, Range, nonnegative, param, positive

__all__ = ["CNNODPParams", "ActorCriticParams", "IdentifierActorCriticParams"]

_LAM = "feedback gain λ of the split C* = λσ² + C⁰ (eq. 28)"
_W = "discount w of the cost (eq. 22)"
_TW = "IRL window Tw (eq. 33)"
_Q = "weight Q of N = Qσ² + R·effort² (eq. 22)"
_R = "weight R of N = Qσ² + R·effort² (eq. 22)"


@dataclass(frozen=True)
class CNNODPParams(Params):
    """Critic-only learner parameters (Table 3: λ = 10, p0 = 1, w = 0.1, Tw = 0.05 s,
    L = 10).

    ``lam`` λ ≥ 0 (feedback gain of the split C* = λσ² + C⁰, eq. 28), ``p0`` > 0
    learning rate (eq. 35), ``w`` ≥ 0 discount (eq. 22; the paper takes w > 0),
    ``Tw`` > 0 IRL window (eq. 33), ``L`` ≥ 1 replay samples, ``replay`` on/off (the
    second sum of eq. 35), ``sample_every`` period (s) at which a window sample is
    pushed on the FIFO replay stack (``None``: every Tw), ``Q`` ≥ 0 and ``R`` > 0
    weights of N = Qσ² + Rτ² (paper: 1, 1).
    """

    lam: float = param(10.0, check=nonnegative, doc=_LAM)
    p0: float = param(1.0, check=positive, doc="learning rate p0 (eq. 35)")
    R: float = param(1.0, check=positive, doc=_R)
    w: float = param(0.1, check=nonnegative, unit="1/s", pack=False, doc=_W)
    Tw: float = param(0.05, check=positive, unit="s", pack=False, doc=_TW)
    L: int = param(10, check=Range(lo=1, hi=MAX_REPLAY), doc="replay samples (eq. 35)")
    replay: bool = param(True, doc="experience replay on/off (the second sum of eq. 35)")
    sample_every: float | None = param(None, check=positive, unit="s", pack=False,
                                       doc="period of the replay samples (default Tw)")
    Q: float = param(1.0, check=nonnegative, pack=False, doc=_Q)

    @property
    def sample_period(self) -> float:
        """Replay sampling period: ``sample_every`` or, if None, ``Tw``."""
        return float(self.Tw if self.sample_every is None else self.sample_every)


@dataclass(frozen=True)
class ActorCriticParams(Params):
    """Actor-critic baseline parameters (A-9, see :class:`ActorCritic`).

    ``lam``, ``w``, ``Tw``, ``Q``, ``R`` as in :class:`CNNODPParams`; ``p0`` > 0 the
    critic rate (α_c), ``pa`` > 0 the actor rate (α_a). The baseline has no replay,
    so it has no ``L``, ``replay`` or ``sample_every`` (a scenario that sets them
    under ``kind = 'actor_critic'`` is rejected: they would be silently ignored).
    """

    lam: float = param(10.0, check=nonnegative, doc=_LAM)
    p0: float = param(1.0, check=positive, doc="critic rate α_c")
    R: float = param(1.0, check=positive, doc=_R)
    pa: float = param(1.0, check=positive, doc="actor rate α_a")
    w: float = param(0.1, check=nonnegative, unit="1/s", pack=False, doc=_W)
    Tw: float = param(0.05, check=positive, unit="s", pack=False, doc=_TW)
    Q: float = param(1.0, check=nonnegative, pack=False, doc=_Q)

    @classmethod
    def from_cnnodp(cls, p: CNNODPParams, **kw) -> "ActorCriticParams":
        """Same λ, critic rate, w, Tw, Q, R as a CNNODP parameter set (actor rate
        ``pa`` defaults to p0)."""
        base = dict(lam=p.lam, p0=p.p0, pa=p.p0, w=p.w, Tw=p.Tw, Q=p.Q, R=p.R)
        base.update(kw)
        return cls(**base)


@dataclass(frozen=True)
class IdentifierActorCriticParams(Params):
    """Identifier-actor-critic parameters (A-12, see :class:`IdentifierActorCritic`).

    Shared with :class:`~mmctl.control.learners.CNNODPParams`: ``lam`` λ ≥ 0,
    ``p0`` > 0 the critic rate ηc, ``w`` ≥ 0 discount, ``Q`` ≥ 0, ``R`` > 0; ``Tw``
    and ``L`` are accepted here and ignored (no IRL window, no replay) so that a
    CNNODPParams maps; a scenario that sets them for this kind is refused at load.

    Critic: ``gamma0`` > 0 Γ(0) = γ0 I, ``beta`` ≥ 0 forgetting factor, ``gamma_max``
    > 0 the forgetting stops while tr Γ > K·gamma_max, ``nu`` ≥ 0 normalisation.
    Actor: ``pa`` > 0 the pull ηa2 toward the critic, ``pa_grad`` ≥ 0 the Bellman
    gradient rate ηa1. Identifier: ``k_id`` > 0, ``alpha_id`` > 0, ``gamma_id`` ≥ 0,
    ``beta1_id`` ≥ 0 (RISE gains k, α, γ, β1), ``eta_f`` ≥ 0 weight rate, features
    ``(σ̂/id_scale)^p`` for ``p`` in ``id_powers`` (distinct integers ≥ 0).
    """

    lam: float = param(10.0, check=nonnegative, doc=_LAM)
    p0: float = param(1.0, check=positive, doc="critic rate ηc")
    R: float = param(1.0, check=positive, doc=_R)
    pa: float = param(1.0, check=positive, doc="actor pull ηa2 toward the critic")
    pa_grad: float = param(1.0, check=nonnegative, doc="actor Bellman-gradient rate ηa1")
    w: float = param(0.1, check=nonnegative, unit="1/s", doc=_W)
    Q: float = param(1.0, check=nonnegative, doc=_Q)
    gamma0: float = param(1.0, check=positive, doc="critic gain Γ(0) = γ0 I")
    beta: float = param(0.5, check=nonnegative, doc="critic forgetting factor")
    gamma_max: float = param(10.0, check=positive,
                             doc="forgetting stops while tr Γ > K gamma_max")
    nu: float = param(1.0, check=nonnegative, doc="critic normalisation ν")
    k_id: float = param(50.0, check=positive, doc="identifier RISE gain k")
    alpha_id: float = param(10.0, check=positive, doc="identifier RISE gain α")
    gamma_id: float = param(0.0, check=nonnegative, doc="identifier RISE gain γ")
    beta1_id: float = param(0.1, check=nonnegative, doc="identifier RISE gain β1")
    eta_f: float = param(10.0, check=nonnegative, doc="identifier weight rate ηf")
    id_powers: tuple[int, ...] = param((0, 1), check=Range(lo=0),
                                       doc="identifier features (σ̂/id_scale)^p, distinct")
    id_scale: float = param(1.0, check=positive, doc="scale of the identifier features")
    Tw: float = param(0.05, check=positive, unit="s", pack=False,
                      doc="refused in a scenario file (no IRL window); accepted in Python to map a CNNODP set")
    L: int = param(10, check=Range(lo=1, hi=MAX_REPLAY), doc="refused in a scenario file (no replay); accepted in Python to map a CNNODP set")

    def check_together(self) -> None:
        from ..errors import ParameterError
        if len(set(self.id_powers)) != len(self.id_powers):
            raise ParameterError(f"IdentifierActorCriticParams.id_powers must be distinct, "
                                 f"got {self.id_powers!r}")

    @classmethod
    def from_cnnodp(cls, p, **kw) -> "IdentifierActorCriticParams":
        """Same λ, critic rate, w, Q, R (and the ignored Tw, L) as a CNNODP parameter
        set; the actor pull ``pa`` defaults to p0."""
        base = dict(lam=p.lam, p0=p.p0, pa=p.p0, w=p.w, Tw=p.Tw, Q=p.Q, R=p.R, L=p.L)
        base.update(kw)
        return cls(**base)
