"""Hyper-parameters in RL Baselines3 Zoo's YAML format (``agents/hyperparams/<algo>.yml``).

One file per algorithm, a section per env id (``MRBaseIsolation-v0``), the keys RL Zoo
reads: ``n_envs``, ``n_timesteps``, ``policy``, ``normalize`` (bool or a dict string of
VecNormalize arguments), ``policy_kwargs`` (an expression string such as
``"dict(net_arch=[64, 64])"``, read by :func:`kwargs_expression`: literals, ``dict(...)``
and ``nn.<Module>`` / ``th.optim.<Optimizer>`` names only, never ``eval``),
``noise_type``/``noise_std`` (action noise of off-policy algorithms), and the algorithm's
own arguments. ``privileged_critic: true`` (ours) trains with the privileged critic of :mod:`agents.sb3.privileged`
(as ``AgentSpec.privileged_critic``); ``neutral_penalty: β`` (ours, TD3/DDPG) draws the actor's loss
towards the neutral action a = 0 (:mod:`agents.sb3.neutral_penalty`). ``env_wrapper``/``env_kwargs``/``frame_stack`` are RL Zoo's (``rl_zoo3
train`` applies them to single ``gym.make`` envs); ``mr-isolation train`` takes the env
side from its :class:`~agents.spec.AgentSpec` instead.
"""

from __future__ import annotations

import ast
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
            "frame_stack", "noise_type", "noise_std", "callback", "vec_env_wrapper",
            "privileged_critic", "neutral_penalty")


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
        kwargs["policy_kwargs"] = kwargs_expression(pk, "policy_kwargs")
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


#: module prefixes a kwargs expression may name classes of (``nn.ReLU``, ``th.optim.Adam``)
_CLASS_PREFIXES = {("nn",): "torch.nn", ("th", "nn"): "torch.nn", ("torch", "nn"): "torch.nn",
                   ("th", "optim"): "torch.optim", ("torch", "optim"): "torch.optim"}


def kwargs_expression(text: str, name: str = "policy_kwargs") -> Any:
    """The value of an RL Zoo kwargs string such as ``"dict(net_arch=[64, 64],
    activation_fn=nn.Tanh)"``, read without ``eval``: literals (numbers, strings, True/False/
    None, lists, tuples, ``{...}``), ``dict(key=value, ...)`` and classes of ``torch.nn`` /
    ``torch.optim`` (``nn.X``, ``th.optim.X``). Anything else (a call, a name, an attribute
    chain) is a ``ValueError`` naming ``name`` and the offending part — so a hyper-parameter
    string in a YAML file or an ``agent.json`` can never run code."""
    if not isinstance(text, str):
        raise ValueError(f"{name}: expected an expression string, got {type(text).__name__}")
    try:
        return _node_value(ast.parse(text.strip(), mode="eval").body, text, name)
    except SyntaxError as exc:
        raise ValueError(f"{name} {text!r}: not an expression ({exc.msg})") from None
    except (RecursionError, MemoryError):
        raise ValueError(f"{name}: expression nested too deeply") from None
    except ValueError as exc:  # ast.parse on a NUL byte, or ours
        if str(exc).startswith(name):
            raise
        raise ValueError(f"{name} {text!r}: not an expression ({exc})") from None


def _node_value(node: ast.AST, text: str, name: str) -> Any:
    def bad(what: str) -> ValueError:
        return ValueError(f"{name} {text!r}: {what} is not allowed (literals, dict(...), nn.<Module>, "
                          "th.optim.<Optimizer> only)")

    if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool, type(None))):
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
        v = _node_value(node.operand, text, name)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise bad("a sign before a non-number")
        return -v if isinstance(node.op, ast.USub) else v
    if isinstance(node, (ast.List, ast.Tuple)):
        items = [_node_value(e, text, name) for e in node.elts]
        return items if isinstance(node, ast.List) else tuple(items)
    if isinstance(node, ast.Dict):
        if any(k is None for k in node.keys):
            raise bad("'**' unpacking")
        return {_node_value(k, text, name): _node_value(v, text, name) for k, v in zip(node.keys, node.values)}
    if isinstance(node, ast.Call):
        if not (isinstance(node.func, ast.Name) and node.func.id == "dict") or node.args or \
                any(k.arg is None for k in node.keywords):
            raise bad(f"the call {ast.unparse(node.func)}(...)")
        return {k.arg: _node_value(k.value, text, name) for k in node.keywords}
    if isinstance(node, ast.Attribute):
        parts, base = [node.attr], node.value
        while isinstance(base, ast.Attribute):
            parts.insert(0, base.attr)
            base = base.value
        if isinstance(base, ast.Name):
            module = _CLASS_PREFIXES.get((base.id, *parts[:-1]))
            if module is not None:
                return _torch_class(module, parts[-1], text, name)
        raise bad(f"the name {ast.unparse(node)}")
    raise bad(f"{type(node).__name__} {ast.unparse(node)!r}")


def _torch_class(module: str, attr: str, text: str, name: str) -> type:
    import importlib

    import torch

    mod = importlib.import_module(module)
    cls = getattr(mod, attr, None) if not attr.startswith("_") else None
    base = torch.nn.Module if module == "torch.nn" else torch.optim.Optimizer
    if not (isinstance(cls, type) and issubclass(cls, base)):
        raise ValueError(f"{name} {text!r}: {module}.{attr} is not a {base.__module__}.{base.__name__} class")
    return cls
