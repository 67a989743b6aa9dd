"""Policy names → factories for the CLI and the harness's callers.

The one place (with :mod:`.cli`) that knows the scripted baselines and the learned
agents (ARCHITECTURE.md): ``"passive-off"``, ``"hierarchical"``, … come from
:mod:`baselines.registry`; ``"sb3:PATH"`` (a model saved by :mod:`agents.train`) and
``"agent:NAME"`` (an agent shipped in the package) from :mod:`agents.loading`, imported
only when such a name is asked for, so the core install works without the ``[train]``
extra. Unknown names raise ``KeyError`` listing the valid ones.
"""

from __future__ import annotations

from typing import Any, Callable

Factory = Callable[[Any], Any]
#: ``prefix:ARG`` names served by the agents package
AGENT_PREFIXES = ("sb3", "agent")


def _valid() -> str:
    from baselines.registry import scripted_names

    return ", ".join(list(scripted_names()) + ["sb3:PATH", "agent:NAME"])


def policy_factory(name: str) -> Factory:
    """The factory (env -> policy) for ``name``."""
    from baselines.registry import policy_factory as scripted

    try:
        return scripted(name)
    except KeyError:
        pass
    prefix, sep, arg = name.partition(":")
    if sep and prefix in AGENT_PREFIXES:
        if not arg:
            raise KeyError(f"policy {name!r} names no {'model path' if prefix == 'sb3' else 'agent'}")
        try:
            from agents import loading
        except ImportError as exc:
            raise KeyError(f"policy {name!r} needs the [train] extra "
                           f"(pip install 'mr-isolation-env[train]'): {exc}") from None
        return loading.factory(prefix, arg)
    raise KeyError(f"unknown policy {name!r}; valid: {_valid()}")


def scripted_factories() -> dict[str, Factory]:
    """The four scripted baselines in table order."""
    from baselines.registry import POLICY_NAMES, policy_factory as scripted

    return {n: scripted(n) for n in POLICY_NAMES}
