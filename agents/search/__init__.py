"""Direct policy search: the structured semi-active law and CMA-ES over its weights.

``structured`` (the law (S1): a few physically scaled features of the measurements, one
weight each, :class:`~agents.search.structured.StructuredPolicy`), ``structured_lanes``
(its compiled lane kernel for the batch runner) and ``cmaes`` (CMA-ES on the episode J,
selected on validation, tested on the benchmark; ``python -m agents.search``, the
``train-search`` command). Shipped results are ``"kind": "structured"`` agents
(``agent:cmaes-classical``), loaded by :mod:`agents.sb3.loading`.

May import: :mod:`baselines` (the classical laws the features reuse, the lane kernels),
the wings of :mod:`mr_isolation_env` below the CLI (plant, criteria, sim, envs,
evaluation, ground_motions) and ``cma`` / SciPy inside functions. Never the agents core
(:mod:`agents.spec`, :mod:`agents.interface`, :mod:`agents.history`) nor :mod:`agents.sb3`,
torch or Stable-Baselines3: ``import agents.search`` needs NumPy, numba and the plant only.
"""
