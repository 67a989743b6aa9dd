"""Learned agents: Stable-Baselines3 training on the native vector env and loading (``sb3:PATH``).

Needs the ``[train]`` extra (stable-baselines3, torch); the plant and baselines do not.
"""
