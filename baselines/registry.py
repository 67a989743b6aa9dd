"""Policy names → factories (``"hierarchical"``, ``"clipped-optimal"``, …, ``"sb3:PATH"``).

A factory takes an env and returns a policy. Learned agents register a prefix handler
(``"sb3"``, filled by :mod:`agents.policy`), so ``"sb3:runs/ppo.zip"`` resolves here.
"""

from __future__ import annotations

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
}
_PREFIXES: dict[str, Callable[[str], Factory]] = {}
#: the scripted baselines in table order
POLICY_NAMES = ("passive-off", "passive-on", "hierarchical", "clipped-optimal")


def register_policy(name: str, factory: Factory) -> None:
    """Add a named policy factory (env -> policy)."""
    _FACTORIES[name] = factory


def register_prefix(prefix: str, handler: Callable[[str], Factory]) -> None:
    """Add a ``prefix:ARG`` handler returning a factory (e.g. ``sb3:PATH``)."""
    _PREFIXES[prefix] = handler


def _valid() -> str:
    return ", ".join(list(_FACTORIES) + [f"{p}:PATH" for p in sorted(set(_PREFIXES) | {"sb3"})])


def policy_factory(name: str) -> Factory:
    """The factory for ``name``; unknown names raise ``KeyError`` listing the valid ones."""
    if name in _FACTORIES:
        return _FACTORIES[name]
    prefix, sep, arg = name.partition(":")
    if sep:
        if prefix == "sb3" and prefix not in _PREFIXES:
            try:
                import agents.policy  # noqa: F401  (registers the sb3 prefix)
            except ImportError as exc:
                raise KeyError(f"policy {name!r} needs the [train] extra: {exc}") from exc
        if prefix in _PREFIXES:
            return _PREFIXES[prefix](arg)
    raise KeyError(f"unknown policy {name!r}; valid: {_valid()}")


def make_policy(name: str, env) -> Any:
    """Resolve ``name`` and build the policy for ``env``."""
    return policy_factory(name)(env)
