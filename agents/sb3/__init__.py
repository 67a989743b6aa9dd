"""Stable-Baselines3 agents: training, the vec-env adapter, policies, run files and loading.

``train`` (:func:`~agents.sb3.train.train`: SB3 on the native vector env, validation,
checkpoints, ``agent.json``), ``vec_env`` (:class:`~agents.sb3.vec_env.SB3VecEnv`, the
agent's interface over the vector env), ``privileged`` (the asymmetric critic: Dict
observations, features extractors, policy classes), ``predict`` (batched deterministic
actions), ``zoo`` (RL Zoo hyper-parameter YAMLs, algorithm classes) and ``zoo_runs``
(RL Zoo run folders), ``safe_files`` (pickle-free normalisers and model zips,
docs/trust.md), ``constant`` (the best constant action of an action form, the yardstick
of a form agent; ``python -m agents.sb3.constant``), ``shipping`` (a run into the package
as ``agent:NAME``) and ``loading``, the front door: ``sb3:PATH`` runs, ``agent:NAME``
(learned and structured shipped agents) and policy names over them
(:func:`~agents.sb3.loading.policy_factory`, the bases of action forms). The loader and
the base policies of a training env resolve each other's names (an agent over
``agent:NAME``), so the front door lives in this wing.

May import: the agents core (:mod:`agents.spec`, :mod:`agents.interface`,
:mod:`agents.history`), :mod:`agents.search` (the constant grid's case set),
:mod:`baselines` and the wings of :mod:`mr_isolation_env` below the CLI; torch,
Stable-Baselines3, sb3-contrib, PyYAML and TensorBoard (the ``[train]`` extra) inside
functions or in the modules that need them (``privileged``, ``vec_env``). Never the CLI.
``import agents.sb3`` and ``import agents.sb3.loading`` import no torch (``agent:NAME`` of a
structured agent works without the extra).
"""
