"""The Gymnasium environments: ``MRBaseIsolation-v0`` and its native vector env.

``env`` (:class:`MRBaseIsolationEnv`, an orchestrator over the simulator, the
observation and the running criteria), ``vector_env`` (N lanes in one compiled call)
and ``rendering`` (plan view and figure helpers).

May import: :mod:`~mr_isolation_env.plant`, :mod:`~mr_isolation_env.sim`,
:mod:`~mr_isolation_env.criteria`, :mod:`~mr_isolation_env.ground_motions`, Gymnasium.
Never a policy, the agents or the evaluation.
"""
