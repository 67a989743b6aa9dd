"""Hyper-parameters in RL Baselines3 Zoo's YAML format (``agents/hyperparams/<algo>.yml``).

One file per algorithm, a section per env id (``MRBaseIsolation-v0``), the keys RL Zoo
reads: ``n_envs``, ``n_timesteps``, ``policy``, ``normalize`` (bool or a dict string of
VecNormalize arguments), ``policy_kwargs`` (a Python expression string such as
``"dict(net_arch=[64, 64])"``, evaluated with ``dict`` and ``torch.nn`` only),
``noise_type``/``noise_std`` (action noise of off-policy algorithms), and the algorithm's
own arguments. ``env_wrapper``/``env_kwargs``/``frame_stack`` are RL Zoo's (``rl_zoo3
train`` applies them to single ``gym.make`` envs); ``mr-isolation train`` takes the env
side from its :class:`~agents.spec.AgentSpec` instead.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from mr_isolation_env import ENV_ID

#: spec algorithm name -> (RL Zoo algo name / file stem, SB3 class path)
ALGORITHM_CLASSES = {
    "ppo": ("ppo", "stable_baselines3:PPO"),
    "sac": ("sac", "stable_baselines3:SAC"),
    "td3": ("td3", "stable_baselines3:TD3"),
    "a2c": ("a2c", "stable_baselines3:A2C"),
    "recurrent-ppo": ("ppo_lstm", "sb3_contrib:RecurrentPPO"),
}
#: keys that describe the run or the env, not the algorithm's constructor
RUN_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_wrapper", "env_kwargs",
            "frame_stack", "noise_type", "noise_std", "callback", "vec_env_wrapper")


def algorithm_class(algorithm: str):
    """The SB3 (or sb3-contrib) class of ``algorithm``; a clear error if it is missing."""
    if algorithm not in ALGORITHM_CLASSES:
        raise ValueError(f"unknown algorithm {algorithm!r}; valid: {', '.join(ALGORITHM_CLASSES)}")
    module, _, name = ALGORITHM_CLASSES[algorithm][1].partition(":")
    try:
        mod = __import__(module, fromlist=[name])
    except ImportError as exc:
        extra = "sb3-contrib" if module == "sb3_contrib" else "the [train] extra"
        raise ValueError(f"algorithm {algorithm!r} needs {extra} (pip install {module.replace('_', '-')}): "
                         f"{exc}") from None
    return getattr(mod, name)


def hyperparams_path(algorithm: str) -> Path:
    """The shipped YAML of ``algorithm``."""
    stem = ALGORITHM_CLASSES[algorithm][0] if algorithm in ALGORITHM_CLASSES else algorithm
    return Path(str(resources.files("agents") / "hyperparams" / f"{stem}.yml"))


def load_hyperparams(source: str | Path, env_id: str = ENV_ID) -> dict[str, Any]:
    """The ``env_id`` section of a RL Zoo YAML file (a path, or an algorithm name for the
    shipped file). Raises ``ValueError`` naming the file on a missing section or bad YAML."""
    import yaml

    path = Path(source)
    if not path.suffix:
        path = hyperparams_path(str(source))
    if not path.is_file():
        raise ValueError(f"no hyper-parameter file {path}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({exc})") from None
    if env_id not in data or not isinstance(data[env_id], dict):
        raise ValueError(f"{path}: no section {env_id!r} (has {', '.join(map(str, data)) or 'none'})")
    return dict(data[env_id])


def split_hyperparams(hp: dict[str, Any], n_actions: int = 16) -> tuple[dict[str, Any], dict[str, Any]]:
    """(run settings, constructor kwargs) of a YAML section; ``policy_kwargs`` evaluated and
    ``noise_type``/``noise_std`` turned into an SB3 action-noise object."""
    import numpy as np

    run = {k: hp[k] for k in RUN_KEYS if k in hp}
    kwargs = {k: v for k, v in hp.items() if k not in RUN_KEYS}
    pk = kwargs.get("policy_kwargs")
    if isinstance(pk, str):
        import torch.nn as nn

        try:
            kwargs["policy_kwargs"] = eval(pk, {"__builtins__": {}}, {"dict": dict, "nn": nn})  # noqa: S307
        except Exception as exc:  # noqa: BLE001 - report the expression
            raise ValueError(f"policy_kwargs {pk!r}: {exc}") from None
    if "noise_type" in run:
        from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

        std = float(run.get("noise_std", 0.1))
        kinds = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}
        if run["noise_type"] not in kinds:
            raise ValueError(f"noise_type {run['noise_type']!r}; valid: {', '.join(kinds)}")
        kwargs["action_noise"] = kinds[run["noise_type"]](np.zeros(n_actions), std * np.ones(n_actions))
    for key in ("learning_rate", "clip_range"):  # RL Zoo's "lin_3e-4" schedules
        v = kwargs.get(key)
        if isinstance(v, str) and v.startswith("lin_"):
            start = float(v[4:])
            kwargs[key] = lambda progress, s=start: progress * s
    return run, kwargs
