"""The evaluation harness: J tables over suites of records, figures, speed figures.

``harness`` (:func:`evaluate` -> DataFrame, rendering of tables), ``figures`` (the
thesis's figures 5.6–5.14 for one record), ``bench`` (``mr-isolation bench``).

May import every wing below it (plant, sim, criteria, envs, ground_motions). It takes
policies as factories (env -> policy), never by name: names are resolved in
:mod:`mr_isolation_env.policy_names`, above it.
"""
