"""Loading learned policies behind the common policy interface (``sb3:PATH``, ``agent:NAME``).

``SB3Policy`` loads a Stable-Baselines3 model saved by :mod:`agents.train` (PPO, SAC,
TD3, A2C, DDPG) and maps its actions back to commands in [0, 1] (models trained on
``RescaleAction(env, -1, 1)`` or :class:`agents.vec_env.SB3VecEnv` act in [−1, 1]).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

ALGORITHMS = ("PPO", "SAC", "TD3", "A2C", "DDPG")


def load_model(path: str | Path):
    """Load an SB3 model zip; the algorithm comes from the sidecar JSON or is tried in turn."""
    import stable_baselines3 as sb3

    path = Path(path)
    if not path.exists() and path.with_suffix(".zip").exists():
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise FileNotFoundError(f"no SB3 model at {path}")
    meta = path.with_suffix(".json")
    algos = ALGORITHMS
    if meta.is_file():
        algos = (json.loads(meta.read_text()).get("algorithm", "PPO").upper(),) + ALGORITHMS
    errors = []
    for name in dict.fromkeys(algos):
        try:
            return getattr(sb3, name).load(path, device="cpu")
        except Exception as exc:  # noqa: BLE001 - try the next algorithm
            errors.append(f"{name}: {exc}")
    raise ValueError(f"{path}: not a loadable SB3 model ({'; '.join(errors)})")


class SB3Policy:
    """A trained SB3 model as a policy: ``act(obs) -> commands`` (deterministic)."""

    def __init__(self, model: Any, name: str = "sb3") -> None:
        self.model = model
        self.name = name
        low = np.asarray(model.action_space.low, dtype=float)
        high = np.asarray(model.action_space.high, dtype=float)
        self._low, self._span = low, high - low

    @classmethod
    def load(cls, path: str | Path) -> "SB3Policy":
        return cls(load_model(path), name=f"sb3:{path}")

    def reset(self, n_lanes: int = 1) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        a, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        return np.clip((np.asarray(a, dtype=float) - self._low) / self._span, 0.0, 1.0)

    __call__ = act


def factory(prefix: str, arg: str):
    """The factory behind ``sb3:PATH`` (see :mod:`mr_isolation_env.policy_names`)."""
    if prefix != "sb3":
        raise KeyError(f"unknown agent prefix {prefix!r}")
    policy = SB3Policy.load(arg)

    def make(env=None) -> SB3Policy:
        return policy

    return make
