"""Deterministic actions of a loaded SB3 model, on a fixed number of torch threads — shared
by :class:`agents.sb3.loading.AgentPolicy` and :class:`agents.sb3.zoo_runs.ZooPolicy`."""

from __future__ import annotations

from typing import Any

import numpy as np


def is_recurrent(model: Any) -> bool:
    """Whether ``model``'s policy carries an LSTM state (sb3-contrib RecurrentPPO)."""
    return hasattr(model.policy, "lstm_actor") or "Lstm" in type(model.policy).__name__


class Predictor:
    """``model.predict(x, deterministic=True)`` on ``torch_threads`` threads (the caller's
    setting is restored after), with the LSTM state of a recurrent policy kept per lane."""

    def __init__(self, model: Any, torch_threads: int = 1) -> None:
        self.model = model
        self.torch_threads = int(torch_threads)
        self.recurrent = is_recurrent(model)
        self.reset(1)

    def reset(self, n_lanes: int) -> None:
        """New episodes in ``n_lanes`` lanes."""
        self.state: Any = None
        self.start = np.ones(n_lanes, dtype=bool)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        import torch

        threads = torch.get_num_threads()
        if threads != self.torch_threads:
            torch.set_num_threads(self.torch_threads)
        try:
            if self.recurrent:
                a, self.state = self.model.predict(x, state=self.state, episode_start=self.start,
                                                   deterministic=True)
                self.start[:] = False
            else:
                a, _ = self.model.predict(x, deterministic=True)
        finally:
            if threads != self.torch_threads:
                torch.set_num_threads(threads)
        return np.asarray(a)
