"""Learned agents, in two wings over a shared core (docs/architecture.md, "The agents wings").

The core, here at the top level: ``spec`` (:class:`~agents.spec.AgentSpec`: a learned
agent's observation, action form, history features, critic and reward), ``interface``
(the agent's view of the env and its effect on it, the same object in training and in
evaluation) and ``history`` (the deployable measurement-history features). The wings:

* :mod:`agents.search` — direct policy search: the structured law, its compiled lanes and
  CMA-ES over its weights (``python -m agents.search``); needs no torch.
* :mod:`agents.sb3` — Stable-Baselines3: training on the native vector env, the vec-env
  adapter, the privileged critic's policies and extractors, pickle-free run files, the RL
  Zoo, the constant-action grid of a form, shipping, and the front door that resolves
  ``sb3:PATH`` and ``agent:NAME`` (:mod:`agents.sb3.loading`).

Direction: search ← core ← sb3 (each may import the ones to its left, never the others).
May import (the core): :mod:`baselines`, the wings of :mod:`mr_isolation_env` below the
CLI, and :mod:`agents.search` (the ``modulate`` action form of a spec names the
structured law's features, :data:`agents.search.structured.FEATURES`). Never
:mod:`agents.sb3`, torch or Stable-Baselines3: ``import agents.spec`` stays light.
Shipped data: ``hyperparams/`` (RL Zoo YAMLs), ``shipped/`` (``agent:NAME`` JSONs and runs).
"""
