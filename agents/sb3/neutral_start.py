"""An agent over a base law starts at the law: its actor's deterministic action is 0 exactly.

The action forms with a neutral action a = 0 (``residual``, ``gains``, ``modulate``;
:mod:`baselines.forms`) reproduce their base policy's commands bit for bit there. SB3 does
not start there: PPO's and A2C's mean layer is initialised orthogonally with gain 0.01
(actions of order 10⁻²), SAC's and TD3's with PyTorch's default uniform (actions of order
10⁻¹ after the tanh) — a SAC residual over ``agent:cmaes-classical`` started at validation
J3 + J4 + J5 = 2.500 against the law's 2.174 (issue 27, benchmarks/scale_study.py), i.e. it
had to learn its way back to its own base first. :func:`start_at_neutral` zeroes the weights
and bias of the layer that outputs the action mean (PPO, A2C, recurrent PPO: ``action_net``;
SAC: ``actor.mu``; TD3: the last linear layer of ``actor.mu``, and its target copy), so the
first decision is the base law's; the gradients of those weights (hidden activations ×
the advantage or Q gradient) are not zero, so learning starts from there. Exploration
noise (PPO/SAC's state-independent ``log_std``, TD3's action noise) is unchanged.

Forms whose neutral action is ±1 (``blend`` −1, ``scaled`` +1) are left as SB3 makes them:
a tanh-squashed mean cannot sit at ±1, and a Gaussian centred on the bound would have half
its samples clipped.
"""

from __future__ import annotations

from typing import Any

#: the action forms whose neutral action is a = 0
ZERO_NEUTRAL_FORMS = ("residual", "gains", "modulate")


def _mean_layers(model: Any) -> list[Any]:
    import torch.nn as nn

    policy = model.policy
    if hasattr(policy, "action_net"):  # PPO, A2C, recurrent PPO (and the privileged policy)
        return [policy.action_net]
    out = []
    for actor in (getattr(model, "actor", None), getattr(model, "actor_target", None)):
        mu = getattr(actor, "mu", None)
        if isinstance(mu, nn.Linear):  # SAC
            out.append(mu)
        elif isinstance(mu, nn.Sequential):  # TD3: Linear …, Linear, Tanh
            out.append([m for m in mu if isinstance(m, nn.Linear)][-1])
    if not out:
        raise TypeError(f"start_at_neutral: no action-mean layer found on {type(policy).__name__}")
    return out


def start_at_neutral(model: Any, action_form: str) -> bool:
    """Zero the action-mean layer of ``model`` when ``action_form`` has the neutral a = 0;
    returns whether it did (module docstring)."""
    if action_form not in ZERO_NEUTRAL_FORMS:
        return False
    import torch

    with torch.no_grad():
        for layer in _mean_layers(model):
            layer.weight.zero_()
            if layer.bias is not None:
                layer.bias.zero_()
    return True
