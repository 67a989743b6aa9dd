"""Reward forms for the peak criteria beside the objective increment (issue 27), in NumPy.

Built on the env's objective reward r_t = −(W(t) − W(t−1)) (:mod:`.objective`, the default,
unchanged) and its per-step terms q_j(t) (``info["terms"]``, :mod:`.running`), over lanes;
nothing here changes the env or its J. Applied in training by
:class:`agents.sb3.vec_env.SB3VecEnv` (``AgentSpec.reward_energy``, ``reward_max_discount``);
any loop over the env can apply :class:`RewardForms` to the env's reward and terms.

**Dissipated energy** (``energy`` = λ_E ≥ 0): a dense bonus for the energy the MR dampers
dissipate,

    r_t ← r_t + λ_E · q9(t),   q9(t) = Σ_k r_k(t) ḋ_k(t) · Δt / Ê_in,

r_k the resisting force (kN), ḋ_k the device velocity (m/s), Δt = 0.005 s, so Σ_k r_k ḋ_k Δt
is the energy (kN·m) dissipated over the step, normalised by Ê_in, the input energy of the
uncontrolled building on the same record (kN·m; the J9 normaliser, SPEC §6). Over an episode
of samples 1…T (the reset sample has q9(0) = 0, the building at rest):

    Σ_t r_t = −Σ_j w_j J_j + λ_E · (E_dev(T) + P(T)·Δt/2) / Ê_in,

E_dev the trapezoidal dissipated energy of J9 (J9 = E_dev / E_in) and P(T) = Σ_k r_k ḋ_k at
the last sample (the step-sum is the rectangle rule, the J9 energy the trapezoid).

**Max-reward form** (``max_discount`` = γ in (0, 1], after Veviurko, Böhmer & de Weerdt,
"To the max: reinventing reward in reinforcement learning", ICML 2024): the state augmented by
the running maxima y_j of the peak terms q_j (J1–J5: J_j = max_t q_j(t)), the peak part of the
objective increment replaced by the increment of the γ-scaled running maximum,

    M_j(t) = max(y_j(t), q_j(t)),  r_t ← r_t + Σ_{j≤5} w_j (m_j(t) − m_j(t−1)) − Σ_{j≤5} w_j (M_j(t) − y_j(t)),
    y_j(t+1) = M_j(t) / γ,  y_j(1) = 0,

with m_j(t) = max_{s≤t} q_j(s) = J_j(t) the env's running peak (so the first sum takes the
env's peak increments back out). The discounted sum telescopes, γ^t (M_j(t) − y_j(t)) =
γ^t M_j(t) − γ^{t−1} M_j(t−1), so for every criterion

    Σ_{t=1..T} γ^{t−1} (M_j(t) − y_j(t)) = max_{1≤t≤T} γ^{t−1} q_j(t),

the discounted max (a return equal to the max, the max-reward objective); with γ = 1 it is
J_j itself, and the episode's undiscounted return is exactly −Σ_j w_j J_j again (the form
equals the objective reward then, to rounding). y (:attr:`RewardForms.y`) is the augmented
state: a critic sees it (``agents.sb3.privileged``). The γ here is per control step (0.005 s);
t counts the steps from the episode's first (t = 1). The stroke-limit charge of a terminated
episode stays as the env gives it.
"""

from __future__ import annotations

import numpy as np

from .indices import TERM_NAMES

#: the peak criteria (J1–J5) the max-reward form applies to
N_PEAK = 5


def terms_array(terms: dict) -> np.ndarray:
    """``info["terms"]`` of a vector env (name -> (L,) arrays) as (L, 9) in :data:`TERM_NAMES` order."""
    return np.stack([np.asarray(terms[n], dtype=float) for n in TERM_NAMES], axis=1)


class RewardForms:
    """The dissipated-energy bonus and the max-reward form over ``n_lanes`` lanes (module
    docstring); ``weights``: the objective's w (9,) (J1..J9)."""

    def __init__(self, n_lanes: int, weights: np.ndarray, energy: float = 0.0,
                 max_discount: float | None = None) -> None:
        if not (np.isfinite(energy) and energy >= 0):
            raise ValueError(f"energy weight λ_E must be ≥ 0, got {energy!r}")
        if max_discount is not None and not (0 < max_discount <= 1):
            raise ValueError(f"max_discount γ must be in (0, 1], got {max_discount!r}")
        self.weights = np.asarray(weights, dtype=float).reshape(9)
        self.energy, self.max_discount = float(energy), max_discount
        self.reset(n_lanes)

    def reset(self, n_lanes: int) -> None:
        """New episodes in ``n_lanes`` lanes: y = m = 0."""
        self.y = np.zeros((int(n_lanes), N_PEAK))  # the γ-scaled running maxima (augmented state)
        self._m = np.zeros((int(n_lanes), N_PEAK))  # the env's running peaks m_j(t) = J_j(t)

    def clear(self, lanes: np.ndarray) -> None:
        """New episodes in the lanes of the bool mask ``lanes``."""
        self.y[lanes] = 0.0
        self._m[lanes] = 0.0

    def step(self, reward: np.ndarray, terms: np.ndarray) -> np.ndarray:
        """The reward (L,) of one control step from the env's objective reward (L,) and its
        terms (L, 9); advances y and m."""
        r = np.asarray(reward, dtype=float).copy()
        q = np.asarray(terms, dtype=float)
        if self.energy:
            r += self.energy * q[:, 8]
        if self.max_discount is not None:
            w = self.weights[:N_PEAK]
            qp = q[:, :N_PEAK]
            m_new = np.maximum(self._m, qp)
            big = np.maximum(self.y, qp)
            r += (m_new - self._m) @ w - (big - self.y) @ w
            self._m = m_new
            self.y = big / self.max_discount
        return r
