"""mr-isolation-env: semi-active MR-damper control of the ASCE smart base-isolated benchmark.

``import mr_isolation_env`` registers ``MRBaseIsolation-v0`` with Gymnasium.
The physics modules (building, damper, model, simulation, criteria, ground_motions)
do not import Gymnasium; :mod:`.env` and :mod:`.vector_env` do.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from .policy import Policy

__version__ = "0.1.0"
ENV_ID = "MRBaseIsolation-v0"

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="mr_isolation_env.env:MRBaseIsolationEnv",
        vector_entry_point="mr_isolation_env.vector_env:MRBaseIsolationVectorEnv",
        disable_env_checker=False,
    )

__all__ = ["ENV_ID", "Policy", "__version__"]
