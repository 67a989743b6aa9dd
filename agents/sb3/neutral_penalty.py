"""A penalty towards the neutral action in TD3's actor loss (hyper-parameter ``neutral_penalty``).

Over a base law (a form whose neutral action a = 0 is the law: ``residual``, ``gains``,
``modulate``; :mod:`.neutral_start`), SAC's actor left the law as soon as it followed its
critic, and validation got worse (docs/learning_study.md, the anchor study). This is the
remedy of TD3+BC (Fujimoto & Gu, "A Minimalist Approach to Offline Reinforcement Learning",
NeurIPS 2021) with the behaviour action replaced by the neutral one. TD3's actor loss

    L(φ) = − mean_B Q₁(s, π_φ(s))

becomes

    L(φ) = − mean_B [ Q₁(s, π_φ(s)) − β · mean_B|Q₁(s, π_φ(s))| · (1/n) Σ_j π_φ(s)_j² ],

with β = ``neutral_penalty`` ≥ 0 (dimensionless; the batch's mean |Q₁| is held constant in
the gradient, so the trade-off does not depend on the reward's scale). It is TD3+BC's
λ·Q − (π − a)² with λ = α / mean|Q|, divided by λ, for α = 1/β: their default α = 2.5 is
β = 0.4. The actions are SB3's, in [−1, 1]¹⁶ (after ``RescaleAction``), where 0 is the
neutral action. β = 0 is TD3 unchanged.

Only the actor's loss changes: the critic's targets and loss, the exploration noise and the
deployed policy are TD3's. It is wired through the one place TD3 (and DDPG, which trains
with TD3's ``train``) reads the critic for the actor: ``critic.q1_forward`` (stable-baselines3
2.x, ``td3/td3.py``; the critic's loss calls ``critic(obs, actions)``). The penalised
``q1_forward`` is set on the model's critic instance, so nothing about it is saved: a trained
model loads and acts as a plain TD3 model. SAC's actor reads the critic through the same
``forward`` as its loss, so it has no such seam; the option is TD3's (and DDPG's) only.
"""

from __future__ import annotations

import math
from typing import Any

#: the algorithms whose actor loss reads ``critic.q1_forward`` alone
ALGORITHMS = ("td3", "ddpg")


def check_neutral_penalty(beta: Any, algorithm: str) -> float:
    """``beta`` as a float, or a ``ValueError`` naming ``neutral_penalty``."""
    if isinstance(beta, bool) or not isinstance(beta, (int, float)) or not math.isfinite(beta) \
            or beta < 0:
        raise ValueError(f"neutral_penalty must be a finite number ≥ 0, got {beta!r}")
    if beta > 0 and algorithm.lower() not in ALGORITHMS:
        raise ValueError(f"neutral_penalty is for {', '.join(a.upper() for a in ALGORITHMS)} only "
                         f"(the actor loss reads critic.q1_forward); got algorithm {algorithm!r}")
    return float(beta)


def apply_neutral_penalty(model: Any, beta: float) -> None:
    """Make ``model``'s (a TD3 or DDPG) actor loss the penalised one of the module docstring.
    A no-op for β = 0."""
    if beta == 0:
        return
    critic = model.critic
    plain = critic.q1_forward

    def q1_penalised(obs: Any, actions: Any) -> Any:
        q = plain(obs, actions)
        penalty = (actions ** 2).mean(dim=1, keepdim=True)
        return q - beta * q.abs().mean().detach() * penalty

    critic.q1_forward = q1_penalised
