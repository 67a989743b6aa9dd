"""Policy names → factories for the CLI and the harness's callers.

The one place (with :mod:`.cli`) that knows the scripted baselines and the learned
agents (ARCHITECTURE.md): ``"passive-off"``, ``"hierarchical"``, … come from
:mod:`baselines.registry`; ``"sb3:PATH"`` (a model saved by :mod:`agents.sb3.train`) and
``"agent:NAME"`` (an agent shipped in the package) from :mod:`agents.sb3.loading`, imported
only when such a name is asked for, so the core install works without the ``[train]``
extra; ``"rllib:RUN"`` (a run folder of :func:`sweeps.rllib.train_rllib`) from
:mod:`sweeps.rllib`, which needs the ``[ray]`` extra. Unknown names raise ``KeyError``
listing the valid ones.

Action forms at a constant value (:mod:`baselines.forms`) compose named policies into a
scripted controller; the values are the physical parameters, not the [−1, 1] action:

======================================  ==============================================
name                                    policy
======================================  ==============================================
``blend:A+B@w`` / ``@wx/wy`` / 8 values  (1 − w)·v_A + w·v_B, w in [0, 1] for both
                                        directions / per direction (x: devices 1–8,
                                        y: 9–16) / per location (devices l and l + 8)
``gains:A@g`` / ``@gx/gy`` / 8 / 16      clip(g·v_A, 0, 1), g ≥ 0 (all / direction /
                                        location / device)
``residual:A@r`` / 16 values            clip(v_A + r, 0, 1), r in [−1, 1]
``scaled:A@s`` / 16 values              s·v_A, s in [0, 1]
``modulate:A@hier=0.1/sky=-0.2``        the structured law A (e.g. ``agent:cmaes``) with
                                        the named weights θ_f offset by dθ
======================================  ==============================================

The values follow the last ``@``; blend's two policies are split at its one ``+`` (both
outside square brackets); inner names (``agent:cmaes``, ``sb3:runs/x``, another form)
resolve here, recursively. A blend's policy whose name holds ``+`` goes in square
brackets: ``blend:[sb3:runs/a+b]+hierarchical@0.5``. Commas separate policies on the command
line, so no name uses them. A neutral value (w = 0, g = 1, r = 0, s = 1, dθ = 0)
reproduces A bit for bit.
"""

from __future__ import annotations

from typing import Any, Callable

Factory = Callable[[Any], Any]
#: ``prefix:ARG`` names served by the agents package
AGENT_PREFIXES = ("sb3", "agent")


def _valid() -> str:
    from baselines.registry import scripted_names

    return ", ".join(list(scripted_names()) + ["sb3:PATH", "agent:NAME", "rllib:RUN",
                                                "blend:A+B@w", "gains:A@g", "residual:A@r", "scaled:A@s",
                                                "modulate:A@feature=dθ"])


def policy_factory(name: str) -> Factory:
    """The factory (env -> policy) for ``name``."""
    from baselines.registry import policy_factory as scripted

    try:
        return scripted(name)
    except KeyError:
        pass
    from baselines.forms import form_factory, is_form_name

    if not isinstance(name, str):
        raise KeyError(f"a policy name must be a string, got {type(name).__name__}")
    if is_form_name(name):
        return form_factory(name, policy_factory)
    prefix, sep, arg = name.partition(":")
    if sep and prefix in AGENT_PREFIXES:
        if not arg:
            raise KeyError(f"policy {name!r} names no {'model path' if prefix == 'sb3' else 'agent'}")
        try:
            from agents.sb3 import loading
        except ImportError as exc:
            raise KeyError(f"policy {name!r} needs the [train] extra "
                           f"(pip install 'mr-isolation-env[train]'): {exc}") from None
        return loading.factory(prefix, arg)
    if sep and prefix == "rllib":
        return _rllib_factory(name, arg)
    raise KeyError(f"unknown policy {name!r}; valid: {_valid()}")


def _rllib_factory(name: str, run: str) -> Factory:
    if not run:
        raise KeyError(f"policy {name!r} names no RLlib run folder")
    from sweeps.rllib import rllib_factory

    try:
        return rllib_factory(run, name=name)
    except ImportError as exc:
        raise KeyError(f"policy {name!r} needs the [ray] extra "
                       f"(pip install torch==2.13.0 'mr-isolation-env[train,ray]'): {exc}") from None
    except ValueError as exc:
        raise KeyError(str(exc)) from None


def scripted_factories() -> dict[str, Factory]:
    """The four scripted baselines in table order."""
    from baselines.registry import POLICY_NAMES, policy_factory as scripted

    return {n: scripted(n) for n in POLICY_NAMES}
