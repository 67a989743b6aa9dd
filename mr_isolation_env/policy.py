"""The policy protocol shared by scripted baselines and learned agents (ARCHITECTURE.md).

A policy maps the observation the agents see (a float32 vector, or a batch (L, n) of
them) to 16 normalised commands in [0, 1] (or (L, 16)). It may be built from an env
with ``from_env(env)``, taking the env's :class:`~.model.ControlModel` and observation
layout — never the simulator's hidden state.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Policy(Protocol):
    """``reset()`` at the start of each episode; ``act(observation) -> commands``."""

    name: str

    def reset(self) -> None: ...

    def act(self, observation: np.ndarray) -> np.ndarray: ...
