"""mr-isolation-env: semi-active MR-damper control of the ASCE smart base-isolated benchmark.

``import mr_isolation_env`` registers ``MRBaseIsolation-v0`` with Gymnasium. The small
public API (imported lazily, so ``import mr_isolation_env`` stays cheap)::

    from mr_isolation_env import (MRBaseIsolationEnv, MRBaseIsolationVectorEnv, evaluate,
                                  BuildingModel, load_suite, get_record, Policy)

The package is grouped into wings (``docs/architecture.md``), each importing only the
ones before it: ``plant`` ← ``criteria`` ← ``sim`` ← ``envs`` ← ``evaluation`` ← ``cli``;
``ground_motions`` and ``identification`` stand beside the plant. Only ``envs`` (and
what builds on it) imports Gymnasium.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from gymnasium.envs.registration import register, registry

from .policy import Policy

__version__ = "0.1.0"
ENV_ID = "MRBaseIsolation-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="mr_isolation_env.envs.env:MRBaseIsolationEnv",
        vector_entry_point="mr_isolation_env.envs.vector_env:MRBaseIsolationVectorEnv",
        disable_env_checker=False,
    )

#: public name -> module that defines it (loaded on first access, PEP 562)
_LAZY = {
    "MRBaseIsolationEnv": "mr_isolation_env.envs.env",
    "MRBaseIsolationVectorEnv": "mr_isolation_env.envs.vector_env",
    "evaluate": "mr_isolation_env.evaluation.harness",
    "BuildingModel": "mr_isolation_env.plant.model",
    "load_suite": "mr_isolation_env.ground_motions",
    "get_record": "mr_isolation_env.ground_motions",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'mr_isolation_env' has no attribute {name!r}")


__all__ = ["ENV_ID", "Policy", "__version__", *_LAZY]
