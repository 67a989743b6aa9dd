"""Train Stable-Baselines3 agents on the native batched env (:class:`agents.vec_env.SB3VecEnv`).

``train("ppo", total_timesteps=…, out="runs/ppo")`` writes ``runs/ppo.zip`` (the SB3
model) and ``runs/ppo.json`` (algorithm, env config, hyperparameters, observation
layout, steps, wall time), so ``mr-isolation evaluate --policies sb3:runs/ppo.zip``
compares it with the baselines. Hyperparameters default to ``agents/hyperparams/<algo>.json``.
"""

from __future__ import annotations

import json
import time
from importlib import resources
from pathlib import Path
from typing import Any

ALGOS = {"ppo": "PPO", "sac": "SAC", "td3": "TD3", "a2c": "A2C"}


def default_hyperparams(algorithm: str) -> dict[str, Any]:
    """The shipped hyperparameters for ``algorithm`` (ppo, sac)."""
    name = f"{algorithm.lower()}.json"
    path = resources.files("agents") / "hyperparams" / name
    if not path.is_file():
        raise FileNotFoundError(f"no shipped hyperparameters for {algorithm!r} (have ppo, sac)")
    return json.loads(path.read_text())


def train(algorithm: str = "ppo", total_timesteps: int = 200_000, *, out: str | Path = "runs/ppo",
          n_envs: int | None = None, seed: int = 0, config: dict[str, Any] | None = None,
          hyperparams: dict[str, Any] | None = None, device: str = "auto",
          verbose: int = 0) -> Path:
    """Train and save an agent; returns the path of the model zip."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor

    from .vec_env import SB3VecEnv

    algo = ALGOS.get(algorithm.lower())
    if algo is None:
        raise ValueError(f"unknown algorithm {algorithm!r}; valid: {', '.join(ALGOS)}")
    if total_timesteps < 1:
        raise ValueError(f"total_timesteps must be ≥ 1, got {total_timesteps}")
    hp = dict(default_hyperparams(algorithm) if hyperparams is None else hyperparams)
    hp.pop("algorithm", None)
    n = int(n_envs or hp.pop("n_envs", 8))
    hp.pop("n_envs", None)
    policy = hp.pop("policy", "MlpPolicy")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    env = VecCheckNan(VecMonitor(SB3VecEnv(n, config, seed=seed)), raise_exception=True)
    model = getattr(sb3, algo)(policy, env, seed=seed, device=device, verbose=verbose, **hp)
    t0 = time.perf_counter()
    model.learn(total_timesteps=total_timesteps)
    wall = time.perf_counter() - t0
    zip_path = out.with_suffix(".zip")
    from mr_isolation_env.atomic import write_atomic_with

    write_atomic_with(zip_path, lambda tmp: _save_zip(model, tmp))
    venv = env.venv.venv if hasattr(env.venv, "venv") else env
    meta = {"algorithm": algo, "total_timesteps": int(model.num_timesteps), "n_envs": n,
            "seed": seed, "hyperparams": hp, "policy": policy, "wall_s": round(wall, 2),
            "config": _jsonable(venv.venv.config if hasattr(venv, "venv") else config or {}),
            "observation": list(venv.venv.observation_layout.fields) if hasattr(venv, "venv") else None}
    from mr_isolation_env.evaluation.harness import write_atomic

    write_atomic(out.with_suffix(".json"), json.dumps(meta, indent=1))
    env.close()
    return zip_path


def _save_zip(model, tmp: str) -> None:
    """SB3 appends ``.zip`` to names without it; save there, then move onto ``tmp``."""
    import os

    model.save(tmp + ".zip")
    os.replace(tmp + ".zip", tmp)


def _jsonable(cfg: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(cfg, default=str))
