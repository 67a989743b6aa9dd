"""The plant: the physics of the smart base-isolated benchmark building with its MR dampers.

``building`` (the benchmark's superstructure, bearings, devices geometry; SPEC §1),
``model`` (the 54-state linear system and its discretisation, §1.4), ``damper`` (the
extended normalised Bouc–Wen model and driver lag, §2), ``inverse`` (the simplified
inverse model, §3), ``responses`` (the output rows behind J1–J9, §6) and ``observation``
(the sensors: what a controller measures, §7).

May import: NumPy, SciPy, numba and :mod:`mr_isolation_env.compiled`. Never Gymnasium,
the simulator, the envs, a policy or the evaluation.
"""
