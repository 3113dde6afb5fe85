"""Learners for the optimal sliding-mode control τh (paper Section 3.3, eqs. 22-36):
the critic-only CNNODP of the paper, an actor-critic baseline (Section 4.3.2, A-9) and
a no-learning feedback.

Common interface (``docs/architecture.md``, ``control`` contract)::

    learner.K                   number of basis features (last axis of phi, grad_phi)
    learner.n_weights           last axis of theta (K for CNNODP, 2K actor-critic, 0 none)
    learner.initial_theta()     (n, N, n_weights) zeros
    learner.control(sigma, F, grad_phi, theta) -> tau_h         (n, N)     eq. 32
    learner.theta_dot(t, sigma, tau_h, phi, theta) -> (n, N, n_weights)   eqs. 34-35
    learner.residual            last Bellman residual p (n, N)
    learner.replay_rank()       (n, N) int, Remark 7
    learner.critic_weights(theta) -> (n, N, K)

Cost. ``N(σ, τ) = Q σ² + R τ²`` with Q = R = 1 in the paper (eq. 22). The HJB
minimiser is then ``τ* = −(F/(2R)) ∇C*`` (eq. 27 for R = 1); with the split
``C* = λσ² + C⁰`` (eq. 28) the control law (32) becomes::

    τh = −(1/R) (λ F σ + ½ F ∇φᵀ θ̂)

which is the paper's law exactly for R = 1. Q only enters the residual through N.

Integral-RL residual (eq. 34) over the window ``[t1, t]``, ``t1 = t − Tw``::

    p  = ∫_{t1}^{t} e^{−w (r − t1)} N(σ(r), τ(r)) dr + Δσ + θ̂ᵀ Δφ
    Δφ = e^{−w Tw} φ(t) − φ(t1),   Δσ = λ (e^{−w Tw} σ(t)² − σ(t1)²)

i.e. ``p = ∫ + e^{−wTw} Ĉ(t) − Ĉ(t1)`` with ``Ĉ = λσ² + θ̂ᵀφ``: the eq.-33 Bellman
identity C(t1) = ∫ + e^{−wTw} C(t) evaluated with the critic. The integral uses the
trapezoid rule on samples at the engine's step ``dt`` (``M = round(Tw/dt)`` intervals;
the window's actual time span is used in e^{−w Tw}).

History protocol. ``theta_dot(t, ...)`` records its inputs as the sample at time t.
A call at a time within 1e-6·dt of the last sample *replaces* that sample (an RK
stage-1 call at the start of a step after the stage-4 call at the end of the previous
one); a call at least ``dt`` after it appends a sample; a call in between (an RK
intermediate stage) records nothing and evaluates θ̂̇ with the last recorded window
and the given θ̂. A call earlier than the last sample restarts the history (a new run).
Until the first window has filled, θ̂̇ = 0. :meth:`reset_window` clears the window
(not the replay stack), :meth:`reset` clears everything.
"""
from __future__ import annotations

from dataclasses import fields

import numpy as np

from .._checks import choice, positive_int
from .._jit import flat
from .._kdata import KernelData, ipack
from .._params import pack_params
from ..errors import ParameterError
from . import irl_kernels as _irl
from . import kernels as _k
from .basis import PaperBasis
from .iac import IdentifierActorCritic, IdentifierActorCriticParams
from .learner_params import ActorCriticParams, CNNODPParams

__all__ = [
    "CNNODPParams", "ActorCriticParams", "CNNODP", "ActorCritic", "NoLearner",
    "make_learner", "LEARNER_PARAMS", "LEARNER_CLASSES",
]


from .irl_window import IRLWindow as _IRLWindow  # noqa: E402


_NONE2 = np.zeros((0, 0))


def _norm2(dphi: np.ndarray) -> np.ndarray:
    """(1 + ΔφᵀΔφ)² over the last axis."""
    return (1.0 + np.einsum("...k,...k->...", dphi, dphi)) ** 2


# ------------------------------------------------------------------------- learners
class _LearnerBase:
    name = ""

    def _init_common(self, params, shape, dt, basis, owner):
        self.params = params
        if len(tuple(shape)) != 2:
            raise ParameterError(f"{owner}.shape must be (n, N), got {shape!r}")
        self.shape = tuple(int(k) for k in shape)
        if basis is None:
            basis = PaperBasis()                              # Table 3, K = 7
        K = basis if isinstance(basis, (int, np.integer)) else basis.K
        positive_int(owner, "K", K)
        self.basis = None if isinstance(basis, (int, np.integer)) else basis
        self.K = int(K)
        self.dt = float(dt)

    @property
    def theta_shape(self) -> tuple[int, int, int]:
        return self.shape + (self.n_weights,)

    def initial_theta(self) -> np.ndarray:
        """θ̂(0) = 0, shape ``(n, N, n_weights)``."""
        return np.zeros(self.theta_shape)

    def _check(self, phi, theta):
        if np.shape(phi) != self.shape + (self.K,):
            raise ParameterError(f"{type(self).__name__}: phi must have shape "
                                 f"{self.shape + (self.K,)}, got {np.shape(phi)}")
        if np.shape(theta) != self.theta_shape:
            raise ParameterError(f"{type(self).__name__}: theta must have shape "
                                 f"{self.theta_shape}, got {np.shape(theta)}")

    def _law(self, sigma, F, grad_phi, W, off: int = 0, K: int | None = None):
        """−(1/R)(λ F σ + ½ F ∇φᵀ W[..., off:off+K])  (eq. 32, generalised by 1/R;
        :func:`mmctl.control.kernels.learner_law`)."""
        p = self.params
        sigma = np.asarray(sigma, dtype=float)
        F = np.asarray(F, dtype=float)
        grad_phi = np.asarray(grad_phi, dtype=float)
        W = np.asarray(W, dtype=float)
        K = W.shape[-1] - off if K is None else K
        if grad_phi.shape[-1] != K:
            raise ParameterError(f"{type(self).__name__}.control: grad_phi has "
                                 f"{grad_phi.shape[-1]} features, the weights {K}")
        shape = np.broadcast_shapes(sigma.shape, F.shape, grad_phi.shape[:-1], W.shape[:-1])
        m = int(np.prod(shape))
        out = np.empty(m)
        _k.learner_law(_k.LAW_CRITIC, float(p.lam), float(p.R), flat(sigma, shape), flat(F, shape),
                       flat(grad_phi, shape + (K,)).reshape(m, K),
                       flat(W, shape + W.shape[-1:]).reshape(m, W.shape[-1]), off, K, out)
        return out.reshape(shape)

    # window pass-throughs
    @property
    def ready(self) -> bool:
        """True once the first window Tw has filled (θ̂̇ ≠ 0 from then on)."""
        return self._win.ready

    @property
    def window_data(self):
        """(∫, Δσ, Δφ) of the last recorded window (eq. 34)."""
        return self._win.I, self._win.dsig, self._win.dphi

    def reset_window(self) -> None:
        """Forget the sampled window history (keep the replay stack)."""
        self._win.reset_window()

    def reset(self) -> None:
        """Forget the window history and the replay stack."""
        self._win.reset()
        self.residual = np.zeros(self.shape)

    #: (law, kernel learner kind, policy weight offset as a multiple of K)
    _kernel_codes = (_k.LAW_CRITIC, _irl.LEARN_CNNODP, 0)

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: float the declared parameters (``[lam, p0, R]``, ``pa`` for the
        actor-critic; :func:`~mmctl._params.pack_params`), int ``[law, kind, policy offset, K,
        n_weights]`` (slots ``LR_*``/``ILR_*`` of :mod:`mmctl.control.step_kernels`);
        ``memory`` the IRL window's arrays (ring, wd, ist, fst), updated in place by the
        step, so the learner holds the same history after a run as after calling
        :meth:`theta_dot` step by step (call :meth:`sync_from_kernel` after a run)."""
        p = self.params
        law, kind, off = self._kernel_codes
        win = self._win
        return KernelData(prm=pack_params(p),
                          iprm=ipack(law, kind, off * self.K, self.K, self.n_weights),
                          memory=(win.ring, win.wd, win.ist, win.fst))

    def sync_from_kernel(self) -> None:
        """Refresh the Python-side views (residuals) after the compiled step ran."""
        self._sync_residuals()


class CNNODP(_LearnerBase):
    """Critic-only neural-network optimal dynamic programming (paper eqs. 31-35).

    ``CNNODP(params, shape=(n, N), dt, basis=None)``; ``basis`` is a basis object (only
    its ``K`` is used), an integer K, or None (the Table-3 :class:`PaperBasis`, K = 7). θ̂ has shape (n, N, K) and is the engine's state.

    * :meth:`control`: eq. 32, ``τh = −(1/R)(λ F σ + ½ F ∇φᵀ θ̂)``.
    * :meth:`theta_dot`: eqs. 34-35::

        θ̂̇ = −p0 [ Δφ p / (1 + ΔφᵀΔφ)²  +  Σ_{l=1..L} Δφ_l p_l / (1 + Δφ_lᵀΔφ_l)² ]

      with p of eq. 34 on the current window and p_l = ∫_l + Δσ_l + θ̂ᵀΔφ_l recomputed
      with the current θ̂ for each of the L stored samples (FIFO, one pushed every
      ``sample_every`` s once the window is full). ``replay=False`` drops the sum.
    * :meth:`replay_rank`: rank of Z(φ̄) = [φ̄_1 … φ̄_L]ᵀ, φ̄_l = Δφ_l/(1 + Δφ_lᵀΔφ_l)²
      (Remark 7).

    All computations are vectorised over (n, N) (and the window / replay axes).
    """

    name = "cnnodp"

    def __init__(self, params: CNNODPParams | None, shape, dt: float, basis=None):
        params = CNNODPParams() if params is None else params
        if not isinstance(params, CNNODPParams):
            raise ParameterError(f"CNNODP.params must be CNNODPParams, got {params!r}")
        self._init_common(params, shape, dt, basis, "CNNODP")
        p = params
        self._win = _IRLWindow(self.shape, dt, self.K, p.Tw, p.w, p.lam, p.Q, p.R,
                               L=p.L if p.replay else 0, sample_period=p.sample_period,
                               owner="CNNODP")
        self.residual = np.zeros(self.shape)
        self.replay_residuals = np.zeros((0,) + self.shape)

    @property
    def n_weights(self) -> int:
        return self.K

    def critic_weights(self, theta) -> np.ndarray:
        return np.asarray(theta)

    def control(self, sigma, F, grad_phi, theta) -> np.ndarray:
        """τh of eq. 32 (generalised by 1/R), shape (n, N)."""
        return self._law(sigma, F, grad_phi, np.asarray(theta, dtype=float))

    def theta_dot(self, t, sigma, tau_h, phi, theta) -> np.ndarray:
        """Record (t, σ, τh, φ) and return θ̂̇ of eq. 35, shape (n, N, K)."""
        theta = np.asarray(theta, dtype=float)
        phi = np.asarray(phi, dtype=float)
        self._check(phi, theta)
        out = self._win.update(_irl.LEARN_CNNODP, t, sigma, tau_h, phi, theta,
                               self.params.p0, 0.0)
        self._sync_residuals()
        return out

    def _sync_residuals(self) -> None:
        """Copy the residuals of the last update out of the window arrays."""
        win = self._win
        self.residual = win.residual
        if win.ready and win.r_count:
            self.replay_residuals = win.replay_residuals()

    @property
    def replay_count(self) -> int:
        """Number of samples on the replay stack (≤ L)."""
        return self._win.r_count

    def replay_samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stored replay samples (∫_l, Δσ_l, Δφ_l), shapes (count, n, N) and
        (count, n, N, K), in ring-buffer order (not necessarily oldest first)."""
        return tuple(a.copy() for a in self._win.replay_arrays())

    def replay_stack(self) -> np.ndarray:
        """Z(φ̄): the stacked normalised Δφ_l, shape (n, N, count, K) (Remark 7)."""
        _, _, rP = self._win.replay_arrays()
        zb = rP / _norm2(rP)[..., None]
        return np.moveaxis(zb, 0, 2)

    def replay_rank(self, rtol: float | None = None) -> np.ndarray:
        """rank Z(φ̄) per joint, (n, N) ints (Remark 7; want L ≥ rank = K).

        Singular values below ``rtol · s_max`` (default ``max(L, K) · machine eps``)
        or below 1e-300 count as zero.
        """
        Zs = self.replay_stack()
        if Zs.shape[2] == 0:
            return np.zeros(self.shape, dtype=int)
        s = np.linalg.svd(Zs, compute_uv=False)
        if rtol is None:
            rtol = max(Zs.shape[2], Zs.shape[3]) * np.finfo(float).eps
        tol = np.maximum(s.max(axis=-1, keepdims=True) * rtol, 1e-300)
        return np.sum(s > tol, axis=-1).astype(int)


class ActorCritic(_LearnerBase):
    """Actor-critic baseline for the same cost (Section 4.3.2, A-9).

    The synchronous online actor-critic of Vamvoudakis & Lewis, "Online actor-critic
    algorithm to solve the continuous-time infinite horizon optimal control problem",
    Automatica 46(5):878-888, 2010, in its integral-RL form (Vrabie & Lewis, Neural
    Networks 22(3):237-246, 2009; Vamvoudakis, Vrabie & Lewis, Int. J. Robust
    Nonlinear Control 24(17):2686-2710, 2014): two weight vectors per joint, critic
    Ŵc (value Ĉ = λσ² + Ŵcᵀφ) and actor Ŵa (policy), with

    * policy  τh = −(1/R)(λ F σ + ½ F ∇φᵀ Ŵa)                   (same form as eq. 32)
    * critic  dŴc/dt = −αc Δφ p / (1 + ΔφᵀΔφ)²,  p = ∫ + Δσ + ŴcᵀΔφ  (the eq.-34
      residual, normalised gradient descent, no experience replay; αc = ``p0``)
    * actor   dŴa/dt = −αa (Ŵa − Ŵc)   (αa = ``pa``)

    The actor law is VL2010 Thm. 2's ``−α2 {(F2 Ŵ2 − F1 σ̄ᵀŴ1) − ¼ D̄1 Ŵ2 m̄ᵀŴ1}``
    in its simplified form: F2 = I, the F1 term replaced by the critic weights (the
    actor is pulled toward the critic) and the ¼ D̄1 Ŵ2 m̄ᵀŴ1 cross term, which only
    serves the Lyapunov proof, dropped. (Kept with the simplified F terms, that cross
    term biases the fixed point: m̄ᵀŴc ∝ −∫N ≠ 0 at convergence; a trial on the
    scalar Riccati problem left Ŵc 4 % off.) At the fixed point Ŵa = Ŵc and p = 0,
    i.e. the same solution as CNNODP; the difference is the extra actor dynamics
    and the absence of replay.

    State layout: ``theta`` has shape (n, N, 2K), ``theta[..., :K] = Ŵc``,
    ``theta[..., K:] = Ŵa`` (:meth:`split`).
    """

    name = "actor_critic"
    _kernel_codes = (_k.LAW_CRITIC, _irl.LEARN_ACTOR_CRITIC, 1)

    def __init__(self, params: ActorCriticParams | CNNODPParams | None, shape, dt: float,
                 basis=None):
        if params is None:
            params = ActorCriticParams()
        elif isinstance(params, CNNODPParams):
            params = ActorCriticParams.from_cnnodp(params)
        if not isinstance(params, ActorCriticParams):
            raise ParameterError(f"ActorCritic.params must be ActorCriticParams, got {params!r}")
        self._init_common(params, shape, dt, basis, "ActorCritic")
        p = params
        self._win = _IRLWindow(self.shape, dt, self.K, p.Tw, p.w, p.lam, p.Q, p.R,
                               owner="ActorCritic")
        self.residual = np.zeros(self.shape)

    @property
    def n_weights(self) -> int:
        return 2 * self.K

    def split(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """(Ŵc, Ŵa) views of theta (n, N, 2K)."""
        theta = np.asarray(theta, dtype=float)
        return theta[..., :self.K], theta[..., self.K:]

    def critic_weights(self, theta) -> np.ndarray:
        return self.split(theta)[0]

    def control(self, sigma, F, grad_phi, theta) -> np.ndarray:
        return self._law(sigma, F, grad_phi, np.asarray(theta, dtype=float), off=self.K, K=self.K)

    def theta_dot(self, t, sigma, tau_h, phi, theta) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        phi = np.asarray(phi, dtype=float)
        self._check(phi, theta)
        out = self._win.update(_irl.LEARN_ACTOR_CRITIC, t, sigma, tau_h, phi, theta,
                               self.params.p0, self.params.pa)
        self._sync_residuals()
        return out

    def _sync_residuals(self) -> None:
        self.residual = self._win.residual

    def replay_rank(self, rtol: float | None = None) -> np.ndarray:
        """No replay stack: zeros (n, N)."""
        return np.zeros(self.shape, dtype=int)


class NoLearner(_LearnerBase):
    """No learning: τh = −(λ/R) F σ (the feedback part of eq. 32), no weights
    (theta has shape (n, N, 0)). Takes a :class:`CNNODPParams` (only lam, R used)."""

    name = "none"

    def __init__(self, params: CNNODPParams | ActorCriticParams | None, shape, dt: float,
                 basis=None):
        params = CNNODPParams() if params is None else params
        if not isinstance(params, (CNNODPParams, ActorCriticParams)):
            raise ParameterError(f"NoLearner.params must be CNNODPParams, got {params!r}")
        self.params = params
        if len(tuple(shape)) != 2:
            raise ParameterError(f"NoLearner.shape must be (n, N), got {shape!r}")
        self.shape = tuple(int(k) for k in shape)
        self.dt = float(dt)
        self.basis = None if basis is None or isinstance(basis, (int, np.integer)) else basis
        self.K = 0 if basis is None else int(basis if isinstance(basis, (int, np.integer))
                                             else basis.K)
        self.residual = np.zeros(self.shape)

    n_weights = 0
    ready = False
    window_data = None

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None) -> KernelData:
        """Kernel data: the parameter set's declared parameters (``lam``, ``R`` at their
        slots), ``[LAW_FEEDBACK, -1, 0, 0, 0]``, an empty window (the step calls no
        learner update)."""
        p = self.params
        m = self.shape[0] * self.shape[1]
        mem = _irl.new_window_state(m, 0, 1, 0, False, self.dt, 0.0, 0.0, 0.0, 1.0, 1.0, None)
        return KernelData(prm=pack_params(p),
                          iprm=ipack(_k.LAW_FEEDBACK, -1, 0, 0, 0), memory=mem)

    def sync_from_kernel(self) -> None:
        pass

    def critic_weights(self, theta) -> np.ndarray:
        return np.zeros(self.shape + (self.K,))

    def control(self, sigma, F, grad_phi, theta) -> np.ndarray:
        """τh = −(λ/R) F σ (kernel :func:`mmctl.control.kernels.learner_law`)."""
        p = self.params
        F = np.asarray(F, dtype=float)
        sigma = np.asarray(sigma, dtype=float)
        shape = np.broadcast_shapes(F.shape, sigma.shape)
        out = np.empty(int(np.prod(shape)))
        _k.learner_law(_k.LAW_FEEDBACK, float(p.lam), float(p.R), flat(sigma, shape),
                       flat(F, shape), _NONE2, _NONE2, 0, 0, out)
        return out.reshape(shape)

    def theta_dot(self, t, sigma, tau_h, phi, theta) -> np.ndarray:
        return np.zeros(self.theta_shape)

    def replay_rank(self, rtol: float | None = None) -> np.ndarray:
        return np.zeros(self.shape, dtype=int)

    def reset_window(self) -> None:
        pass

    def reset(self) -> None:
        pass


#: scenario registry: kind -> parameter dataclass (used by mmctl.sim.scenario)
LEARNER_PARAMS: dict[str, type] = {
    "cnnodp": CNNODPParams, "actor_critic": ActorCriticParams, "none": CNNODPParams,
}
LEARNER_CLASSES: dict[str, type] = {
    "cnnodp": CNNODP, "actor_critic": ActorCritic, "none": NoLearner,
}


# the identifier-actor-critic baseline (mmctl.control.iac, A-12)
LEARNER_PARAMS["identifier_actor_critic"] = IdentifierActorCriticParams
LEARNER_CLASSES["identifier_actor_critic"] = IdentifierActorCritic


def make_learner(kind: str, params=None, shape=(1, 1), dt: float = 1e-3, basis=None):
    """Build a learner: kind in {'cnnodp', 'actor_critic', 'none'}.

    ``params``: the kind's dataclass, a dict of its fields, or None (Table 3
    defaults). A :class:`CNNODPParams` is also accepted for 'actor_critic' (mapped by
    :meth:`ActorCriticParams.from_cnnodp`) so a comparison changes only ``kind``.
    """
    choice("make_learner", "kind", kind, tuple(LEARNER_CLASSES))
    cls = LEARNER_PARAMS[kind]
    if isinstance(params, dict):
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(params) - names)
        if unknown:
            raise ParameterError(f"{cls.__name__}: unknown field(s) {', '.join(unknown)}")
        params = cls(**params)
    return LEARNER_CLASSES[kind](params, shape, dt, basis)
