"""Identifier-actor-critic learner: the "[25, 26]" baseline of Section 4.2 (A-12).

The actor-critic-identifier (ACI) architecture of Bhasin, Kamalapurkar, Johnson,
Vamvoudakis, Lewis and Dixon, "A novel actor-critic-identifier architecture for
approximate optimal control of uncertain nonlinear systems", Automatica 49(1):82-92,
2013, adapted to this code's per-joint sliding variable the way
:class:`mmctl.control.learners.ActorCritic` adapts Vamvoudakis & Lewis (2010):

* the plant of the learner is the sliding dynamics ``σ̇ = F τ + f`` of each joint
  (F the surface's input gain, known; f the drift, unknown: everything in σ̇ the
  learner's effort τ does not explain: plant drift, the rest of the command,
  disturbances and faults);
* the cost is the paper's ``∫ e^{−w t}(Qσ² + Rτ²) dt`` (eq. 22) with the split
  ``Ĉ = λσ² + Ŵcᵀφ`` (eq. 28) and the same policy form as eq. 32 in the actor
  weights: ``τh = −(1/R)(λ F σ + ½ F ∇φᵀ Ŵa)``;
* **identifier** (ACI: a robust dynamic neural network with a RISE feedback):
  ``σ̂̇ = ŵfᵀψ(σ̂) + F τ + μ``, ``μ = kσ̃ + ν`` (σ̂(0) = σ(0), so the published
  offset −kσ̃(0) is 0),
  ``ν̇ = (kα + γ)σ̃ + β1 sgn σ̃``, ``ŵ̇f = ηf ψ(σ̂) σ̃``, σ̃ = σ − σ̂, with the
  fixed features ``ψ_k = (σ̂/s)^{p_k}`` (default ``[1, σ̂]``); the drift estimate is
  ``f̂ = ŵfᵀψ(σ̂) + μ`` and σ̂̇ = Fτ + f̂ the identifier's estimate of σ̇;
* **critic** (ACI): the continuous-time Bellman error with the identifier's
  σ̂̇ in place of the unknown σ̇,
  ``δ = Qσ² + Rτ² + (2λσ + Ŵcᵀ∇φ) σ̂̇ − w Ĉ``, regressor ``ω = ∇φ σ̂̇ − w φ``,
  normalised least squares with bounded forgetting:
  ``Ŵ̇c = −ηc Γω δ/(1 + ν ωᵀΓω)``,
  ``Γ̇ = ηc(β Γ − Γωωᵀ Γ/(1 + ν ωᵀΓω))`` (β switched off while tr Γ > K Γmax),
  Γ(0) = γ0 I;
* **actor** (ACI): gradient descent on δ²/2 through the policy plus the pull toward
  the critic, ``Ŵ̇a = −ηa1 (F²/(2R)) ∇φ∇φᵀ(Ŵa − Ŵc) δ/√(1 + ωᵀω) − ηa2 (Ŵa − Ŵc)``.

Departures from the published design (all recorded in ``docs/notes/iac.md``): the
identifier's NN has a fixed inner layer (linear in ŵf) and the plain gradient law
ŵ̇f = ηf ψ σ̃ (the published law ``Γ σ̂' V̂ᵀ x̂̇ x̃ᵀ`` follows the two-layer net's
RISE analysis; with a fixed inner layer and a bias feature it never adapts the bias);
σ̂(0) = σ(0); no projection operators; the discount w (the paper's cost has one, the ACI's has
not) enters the Bellman error as −wĈ. The fixed point is that of CNNODP and the
actor-critic: Ŵa = Ŵc and δ = 0, the discounted HJB of eq. 27 along the trajectory.

All time-varying state is in θ̂ (layout :func:`mmctl.control.iac_kernels.theta_offsets`,
integrated by the engine: θ̂ ← θ̂ + dt θ̂̇). σ̂ is stored there as its offset from a
reference σ_ref that the kernel sets, in an array the class owns, at the first call of
a run so that σ̂ = σ then (a call at an earlier time than the previous one starts a
new run; :meth:`reset_window` re-arms it); θ̂(0) = 0 thus means Γ = γ0 I, σ̂ = σ(0).
"""
from __future__ import annotations

import numpy as np

from .._checks import positive, positive_int
from .._jit import flat
from ..errors import ParameterError
from . import iac_kernels as _ik
from . import irl_kernels as _irl
from . import kernels as _k
from .basis import PaperBasis
from .learner_params import IdentifierActorCriticParams

__all__ = ["IdentifierActorCriticParams", "IdentifierActorCritic", "iac_flops"]


class IdentifierActorCritic:
    """Identifier-actor-critic learner (module docstring; A-12).

    ``IdentifierActorCritic(params, shape=(n, N), dt, basis=None)``; ``basis`` a basis
    object (only its K is used), an integer K, or None (Table-3 :class:`PaperBasis`).

    Interface of the other learners (``mmctl.control.learners``)::

        K, n_weights (= 2K + K² + Kf + 2), initial_theta() (zeros: Γ = γ0 I, σ̂ = 0),
        control(sigma, F, grad_phi, theta) -> τh (n, N)       (actor weights)
        theta_dot(t, sigma, tau_h, phi, theta, F=None, grad_phi=None) -> (n, N, nw)
        residual (δ of the last call), replay_rank() (zeros), critic_weights(theta),
        reset(), reset_window(), ready, window_data (None)

    ``theta_dot`` needs F and ∇φ (the identifier and the Bellman error use them); when
    not given it takes those of the last :meth:`control` call (the controller calls
    control then theta_dot with the same step's values). :meth:`kernel_spec` documents
    the one kernel call per step the fused engine must make.
    """

    name = "identifier_actor_critic"

    def __init__(self, params: IdentifierActorCriticParams | None, shape, dt: float,
                 basis=None):
        if params is None:
            params = IdentifierActorCriticParams()
        elif not isinstance(params, IdentifierActorCriticParams) and all(
                hasattr(params, a) for a in ("lam", "p0", "w", "Tw", "L", "Q", "R")):
            params = IdentifierActorCriticParams.from_cnnodp(params)   # a CNNODP table
        if not isinstance(params, IdentifierActorCriticParams):
            raise ParameterError("IdentifierActorCritic.params must be "
                                 f"IdentifierActorCriticParams, got {params!r}")
        self.params = params
        if len(tuple(shape)) != 2:
            raise ParameterError(f"IdentifierActorCritic.shape must be (n, N), got {shape!r}")
        self.shape = tuple(int(k) for k in shape)
        positive("IdentifierActorCritic", "dt", dt)
        self.dt = float(dt)
        if basis is None:
            basis = PaperBasis()
        K = basis if isinstance(basis, (int, np.integer)) else basis.K
        positive_int("IdentifierActorCritic", "K", K)
        self.basis = None if isinstance(basis, (int, np.integer)) else basis
        self.K = int(K)
        self.Kf = len(params.id_powers)
        self.m = self.shape[0] * self.shape[1]
        self.offsets = _ik.theta_offsets(self.K, self.Kf)
        (self._prm, self._powers, self._ist, fst, ref,
         self._diag) = _ik.new_iac_state(self.m, self.K, self.Kf, _ik.kernel_vector(params, dt),
                                         np.array(params.id_powers, dtype=float))
        # fst and ref in one buffer (the engine's learner memory has one float array)
        self._memf = np.concatenate([fst, ref])
        self._fst = self._memf[:_ik.FS_SIZE]
        self._ref = self._memf[_ik.FS_SIZE:]
        self._last_F = None
        self._last_grad = None
        self.residual = np.zeros(self.shape)

    # ------------------------------------------------------------------ shapes
    @property
    def n_weights(self) -> int:
        return _ik.n_weights(self.K, self.Kf)

    @property
    def theta_shape(self) -> tuple[int, int, int]:
        return self.shape + (self.n_weights,)

    def initial_theta(self) -> np.ndarray:
        """θ̂(0) = 0 (n, N, n_weights): Ŵc = Ŵa = ŵf = 0, Γ = γ0 I, σ̂ = ν = 0."""
        return np.zeros(self.theta_shape)

    def split(self, theta) -> dict:
        """Views of the θ̂ blocks: Wc, Wa (n, N, K), Gamma (n, N, K, K) (a copy, γ0 I
        added), wf (n, N, Kf), sigma_hat (σ̂ = σ_ref + θ̂ block, a copy), nu (n, N)."""
        theta = np.asarray(theta, dtype=float)
        o, K, Kf = self.offsets, self.K, self.Kf
        G = theta[..., o["G"]:o["G"] + K * K].reshape(theta.shape[:-1] + (K, K))
        return {"Wc": theta[..., :K], "Wa": theta[..., K:2 * K],
                "Gamma": G + self.params.gamma0 * np.eye(K),
                "wf": theta[..., o["wf"]:o["wf"] + Kf],
                "sigma_hat": theta[..., o["sigma_hat"]] + self._ref.reshape(self.shape),
                "nu": theta[..., o["nu"]]}

    def critic_weights(self, theta) -> np.ndarray:
        return np.asarray(theta, dtype=float)[..., :self.K]

    def actor_weights(self, theta) -> np.ndarray:
        return np.asarray(theta, dtype=float)[..., self.K:2 * self.K]

    # ------------------------------------------------------------------ laws
    def control(self, sigma, F, grad_phi, theta) -> np.ndarray:
        """τh = −(1/R)(λFσ + ½F∇φᵀŴa) (eq. 32 in the actor weights), shape (n, N)."""
        p = self.params
        theta = np.asarray(theta, dtype=float)
        if theta.shape[-1] != self.n_weights:
            raise ParameterError(f"IdentifierActorCritic.control: theta has {theta.shape[-1]} "
                                 f"weights, expected {self.n_weights}")
        sigma = np.asarray(sigma, dtype=float)
        F = np.asarray(F, dtype=float)
        grad_phi = np.asarray(grad_phi, dtype=float)
        K = self.K
        if grad_phi.shape[-1] != K:
            raise ParameterError(f"IdentifierActorCritic.control: grad_phi has "
                                 f"{grad_phi.shape[-1]} features, the weights {K}")
        shape = np.broadcast_shapes(sigma.shape, F.shape, grad_phi.shape[:-1], theta.shape[:-1])
        m = int(np.prod(shape))
        out = np.empty(m)
        _k.learner_law(_k.LAW_CRITIC, float(p.lam), float(p.R), flat(sigma, shape),
                       flat(F, shape), flat(grad_phi, shape + (K,)).reshape(m, K),
                       flat(theta, shape + (self.n_weights,)).reshape(m, self.n_weights),
                       K, K, out)
        if shape == self.shape:
            self._last_F, self._last_grad = F.copy(), grad_phi.copy()
        return out.reshape(shape)

    def theta_dot(self, t, sigma, tau_h, phi, theta, F=None, grad_phi=None) -> np.ndarray:
        """θ̂̇ (n, N, n_weights) of the identifier, critic and actor at time t
        (kernel :func:`mmctl.control.iac_kernels.iac_update`). ``F`` and ``grad_phi``
        default to those of the last :meth:`control` call."""
        if F is None:
            F = self._last_F
        if grad_phi is None:
            grad_phi = self._last_grad
        if F is None or grad_phi is None:
            raise ParameterError("IdentifierActorCritic.theta_dot needs F and grad_phi "
                                 "(give them, or call control first)")
        theta = np.asarray(theta, dtype=float)
        phi = np.asarray(phi, dtype=float)
        kk = self.shape + (self.K,)
        for nm, a, want in (("phi", phi, kk), ("grad_phi", np.asarray(grad_phi), kk),
                            ("theta", theta, self.theta_shape)):
            if np.shape(a) != want:
                raise ParameterError(f"IdentifierActorCritic: {nm} must have shape {want}, "
                                     f"got {np.shape(a)}")
        m, K, nw = self.m, self.K, self.n_weights
        out = np.empty((m, nw))
        _ik.iac_update(float(t), flat(sigma, self.shape), flat(tau_h, self.shape),
                       flat(F, self.shape), flat(phi, kk).reshape(m, K),
                       flat(grad_phi, kk).reshape(m, K), flat(theta, theta.shape).reshape(m, nw),
                       self._prm, self._powers, self._ist, self._fst, self._ref, self._diag, out)
        self.residual = self._diag[:, _ik.D_DELTA].reshape(self.shape).copy()
        return out.reshape(self.theta_shape)

    # ------------------------------------------------------------------ diagnostics
    def _d(self, col: int) -> np.ndarray:
        return self._diag[:, col].reshape(self.shape).copy()

    @property
    def drift_estimate(self) -> np.ndarray:
        """f̂ = ŵfᵀψ(σ̂) + μ of the last call (n, N): the identifier's estimate of σ̇ − Fτ."""
        return self._d(_ik.D_FHAT)

    @property
    def drift_nn(self) -> np.ndarray:
        """The NN part ŵfᵀψ(σ̂) of the drift estimate (n, N)."""
        return self._d(_ik.D_FNN)

    @property
    def sigma_dot_estimate(self) -> np.ndarray:
        """σ̂̇ = Fτ + f̂ of the last call (n, N)."""
        return self._d(_ik.D_SIGDOT)

    @property
    def identifier_reference(self) -> np.ndarray:
        """σ_ref (n, N): σ̂ = σ_ref + θ̂[..., offsets['sigma_hat']]."""
        return self._ref.reshape(self.shape).copy()

    @property
    def ready(self) -> bool:
        """True once the identifier has started (the first call of a run)."""
        return bool(self._ist[_ik.IS_CALLS] > 0)

    window_data = None

    def replay_rank(self, rtol: float | None = None) -> np.ndarray:
        """No replay stack: zeros (n, N)."""
        return np.zeros(self.shape, dtype=int)

    def reset_window(self) -> None:
        """Re-arm the identifier: the next call sets σ̂ := σ (a run restarted from a new
        state; the critic, actor and identifier weights are kept)."""
        _ik.iac_reset(self._ist, self._fst)

    def reset(self) -> None:
        """Forget everything the learner holds outside θ̂."""
        _ik.iac_reset(self._ist, self._fst)
        self._ref[:] = 0.0
        self._diag[:] = 0.0
        self._last_F = self._last_grad = None
        self.residual = np.zeros(self.shape)

    # ------------------------------------------------------------------ engine wiring
    #: θ̂ columns the engine logs: the critic and actor weights (the least-squares gain,
    #: the identifier weights and states stay in the learner, 263 MB over a 350 s log)
    @property
    def logged_weights(self) -> int:
        return 2 * self.K

    def kernel_data(self, n: int | None = None, N: int | None = None,
                    dt: float | None = None):
        """Kernel data: float ``[kernel vector (P_SIZE: the declared parameters, then the
        step tolerance, ``iac_kernels.P_*``), powers (Kf)]``,
        int ``[LAW_CRITIC, LEARN_IAC, K (the actor's offset), K, n_weights]`` (slots
        ``LR_*``/``ILR_*`` of :mod:`mmctl.control.step_kernels`); memory ``(diag (1, m, D),
        unused, ist, [fst | ref])``, the arrays this class owns, updated in place."""
        from .._kdata import KernelData, ipack, pack
        p = self.params
        return KernelData(prm=pack(self._prm, self._powers),
                          iprm=ipack(_k.LAW_CRITIC, _irl.LEARN_IAC, self.K, self.K,
                                     self.n_weights),
                          memory=(self._diag.reshape(1, self.m, _ik.D_SIZE),
                                  np.zeros((1, 1, 1)), self._ist, self._memf))

    def sync_from_kernel(self) -> None:
        """Refresh the residual view after the compiled step ran."""
        self.residual = self._diag[:, _ik.D_DELTA].reshape(self.shape).copy()

    def kernel_spec(self) -> dict:
        """What the fused engine must call per control step for this learner.

        Returns a dict: ``control`` and ``update`` (the kernel calls as text),
        ``arrays`` (the owned arrays to preallocate / pass, by name: this learner's
        own, which the kernel updates in place), ``theta`` (n_weights and the block
        offsets) and ``integrate`` (how θ̂ advances).
        """
        m, K, nw = self.m, self.K, self.n_weights
        return {
            "control": ("mmctl.control.kernels.learner_law(LAW_CRITIC, lam, R, sigma, G, "
                        f"grad, theta, off={K}, K={K}, out=tau_or_effort)  # G = F "
                        "(effort = torque) or dsigma_dqdot (effort = acceleration)"),
            "update": ("mmctl.control.iac_kernels.iac_update(t, sigma, effort, G, phi, grad, "
                       "theta, prm, powers, ist, fst, ref, diag, theta_dot)  # after the "
                       "control, same sigma, G, grad, theta; effort = what learner_law "
                       "returned"),
            "shapes": {"sigma": (m,), "effort": (m,), "G": (m,), "phi": (m, K),
                       "grad": (m, K), "theta": (m, nw), "theta_dot": (m, nw)},
            "arrays": {"prm": self._prm, "powers": self._powers, "ist": self._ist,
                       "fst": self._fst, "ref": self._ref, "diag": self._diag},
            "theta": {"n_weights": nw, "offsets": dict(self.offsets), "initial": 0.0},
            "integrate": "theta <- theta + dt * theta_dot (explicit Euler, all n_weights)",
            "once_per_step": ("one call per control step; a call at an earlier t than the "
                              "previous one re-captures the identifier reference (new run)"),
        }


def iac_flops(K: int = 7, Kf: int = 2) -> dict:
    """Floating-point operations per joint and control step of the identifier-actor-
    critic as implemented (counted by hand from :func:`iac_kernels.iac_update` and
    ``learner_law``, plus the Euler update of θ̂), with the conventions of
    :func:`mmctl.analysis.compare.learner_flops`: every written +, −, ×, ÷, unary minus,
    ``**``, sqrt counts 1; copies, comparisons, sign tests count 0; per-step scalars
    shared by all joints (kα + γ, 1/s, K·Γmax, ηc β) are not counted.

    * ``control`` (eq. 32 with Ŵa): 2K + 7 (as CNNODP);
    * ``identifier``: σ̂ = σ_ref + θ̂ (1), x = σ̂/s (1), σ̃ (1), ŵfᵀψ with ψ_k = x^p_k
      (3Kf), μ = kσ̃ + ν (2), f̂ (1), σ̂̇ = Fτ + f̂ (2), ν̇ (3), ηf σ̃ (1) and ŵ̇f (2Kf):
      5Kf + 12;
    * ``bellman``: Ŵcᵀφ and Ŵcᵀ∇φ (4K), + λσ² (3), + 2λσ (3), δ = Qσ² + Rτ² + ∂Ĉ σ̂̇ − wĈ
      (9), ω = ∇φ σ̂̇ − wφ (3K): 7K + 15;
    * ``critic`` (least squares): g = Γω with Γ = γ0 I + G (2K² + K), tr G (K), the
      forgetting test K·γ0 + tr (2), ωᵀg (2K), 1 + ν ωᵀg (2), ηc/den (1), Ġ: c2 g_a (K)
      and c1 Γ_ab − (c2 g_a) g_b (3K², + K for the diagonal's γ0), Ŵ̇c = (−c2 δ) g (2 + K):
      5K² + 7K + 7;
    * ``actor``: ωᵀω (2K), ∇φᵀ(Ŵa − Ŵc) (3K), the coefficient −ηa1 F²/(2R) · dd · δ/√(1 + ωᵀω)
      (10), Ŵ̇a = ca ∇φ − ηa2 (Ŵa − Ŵc) (4K): 9K + 10;
    * ``integrate``: θ̂ ← θ̂ + dt θ̂̇, 2 per weight: 2(2K + K² + Kf + 2).
    """
    positive_int("iac_flops", "K", K)
    positive_int("iac_flops", "Kf", Kf)
    terms = {
        "control": 2 * K + 7,
        "identifier": 5 * Kf + 12,
        "bellman": 7 * K + 15,
        "critic": 5 * K * K + 7 * K + 7,
        "actor": 9 * K + 10,
        "integrate": 2 * _ik.n_weights(K, Kf),
    }
    return {"kind": "identifier_actor_critic", "K": K, "Kf": Kf, "terms": terms,
            "total": int(sum(terms.values()))}
