"""Scripted policy names → factories (``"hierarchical"``, ``"clipped-optimal"``, …).

A factory takes an env and returns a policy. Learned agents (``sb3:PATH``,
``agent:NAME``) are resolved above this package, in :mod:`mr_isolation_env.policy_names`,
so the baselines never import the agents.
"""

from __future__ import annotations

from functools import partial
from typing import Any, Callable

from .clipped_optimal import ClippedOptimal
from .hierarchical import Hierarchical
from .passive import PassiveOff, PassiveOn

Factory = Callable[[Any], Any]

_FACTORIES: dict[str, Factory] = {
    "hierarchical": Hierarchical.from_env,
    "clipped-optimal": ClippedOptimal.from_env,
    "passive-on": PassiveOn.from_env,
    "passive-off": PassiveOff.from_env,
    # thesis eq. 4.2 read literally: f_d from the base velocity relative to the ground,
    # ζ = 4000 kN (the setting of the independent implementation; docs/fidelity.md)
    "hierarchical-relative": partial(Hierarchical.from_env, velocity="relative", zeta=4000.0),
}
#: the scripted baselines in table order
POLICY_NAMES = ("passive-off", "passive-on", "hierarchical", "clipped-optimal")


def register_policy(name: str, factory: Factory) -> None:
    """Add a named policy factory (env -> policy)."""
    _FACTORIES[name] = factory


def scripted_names() -> tuple[str, ...]:
    """Every registered scripted policy name."""
    return tuple(_FACTORIES)


def policy_factory(name: str) -> Factory:
    """The factory for a scripted ``name``; unknown names raise ``KeyError`` listing the valid ones."""
    if name in _FACTORIES:
        return _FACTORIES[name]
    raise KeyError(f"unknown policy {name!r}; valid: {', '.join(_FACTORIES)}")


def make_policy(name: str, env) -> Any:
    """Resolve ``name`` and build the policy for ``env``."""
    return policy_factory(name)(env)
