"""Scripted policies: passive-off/on, hierarchical (thesis ch. 4), clipped-optimal (LQG).

Every policy maps the env's observation (or a batch of them) to 16 commands in [0, 1]
and is built from an env (``Policy.from_env(env)``) or from its model and observation
layout — never from the simulator's hidden state.
"""

from .clipped_optimal import ClippedOptimal, LQGDesign, design_lqg
from .hierarchical import Hierarchical
from .passive import PassiveOff, PassiveOn
from .registry import POLICY_NAMES, make_policy, policy_factory, register_policy, scripted_names

__all__ = ["ClippedOptimal", "Hierarchical", "LQGDesign", "POLICY_NAMES", "PassiveOff",
           "PassiveOn", "design_lqg", "make_policy", "policy_factory", "register_policy",
           "scripted_names"]
