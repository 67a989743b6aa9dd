"""The benchmark's evaluation criteria J1–J9 (SPEC §6, thesis appendix B).

``indices`` computes them from whole response histories (or their peaks and RMS
accumulators); ``running`` keeps the same quantities step by step inside the compiled
kernels, so the reward and the reported J come from one computation.

May import: :mod:`~mr_isolation_env.plant` (the output layout) and
:mod:`mr_isolation_env.compiled`. Never the simulator, the envs or a policy.
"""
