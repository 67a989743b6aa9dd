"""A privileged (asymmetric) critic for PPO, A2C, SAC and TD3, built on SB3's own extension
points: a Dict observation, one features extractor per network, no shared extractor.

The actor sees the agent's deployable observation only (its measured fields, LQG features,
frame stack and history features: :class:`agents.interface.AgentInterface`); the critic
(PPO's value net, SAC's and TD3's Q-nets) also sees the privileged fields
:data:`CRITIC_FIELDS` — the plant's true state (``plant_state``), the running criteria
``objective_peaks`` and ``objective_rms``, ``elapsed_fraction`` and the plant draw under
``randomise`` (``plant_draw``): docs/env.md "State fields" — and, with
``reward_max_discount``, the max-reward form's running maxima y
(:mod:`mr_isolation_env.criteria.reward_forms`). A deployed policy needs measurements only.

How it is wired (``AgentSpec.privileged_critic``):

* the training env observes the critic fields too (``AgentSpec.env_config(training=True)``);
  :class:`PrivilegedInterface` appends them to the agent's observation in
  :class:`agents.sb3.vec_env.SB3VecEnv`, so the flat vector [actor | critic] is what
  ``VecNormalize`` normalises and what its saved statistics describe;
* :class:`DictObservation` (a ``VecEnvWrapper``, outermost) splits it into
  ``{"actor": …, "critic": …}`` by the spans of the two parts;
* the policies (:data:`POLICIES`) build each network's features extractor from the keys it
  may read (:class:`ObservationPart`): the actor's reads ``"actor"`` alone, the critics'
  ``"actor"`` and ``"critic"``; ``share_features_extractor`` is always False. The actor's
  output is therefore a function of ``"actor"`` alone (``tests/test_privileged_critic.py``
  checks it bit for bit);
* loading (:mod:`agents.sb3.loading`) rebuilds the policy class and the Dict space from the spec
  (never unpickled) and feeds the deployed actor ``{"actor": obs, "critic": 0}``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, MlpExtractor
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.sac.policies import SACPolicy
from stable_baselines3.td3.policies import TD3Policy
from torch import nn

from mr_isolation_env.plant.observation import OBS_BOUND, ObservationLayout

from ..history import history_size
from ..spec import CRITIC_FIELDS, AgentSpec
#: the Dict keys each network reads
ACTOR_KEYS = ("actor",)
CRITIC_KEYS = ("actor", "critic")
#: the max-reward form's running maxima the critic sees (J1–J5)
N_MAX_STATE = 5


def actor_size(spec: AgentSpec) -> int:
    """The actor's observation size of ``spec`` (as :class:`~agents.interface.AgentInterface`
    builds it: fields, LQG features, frame stack, history features)."""
    n = ObservationLayout(spec.observation).size
    frame = n + (16 if "lqg" in spec.features else 0)
    return frame * spec.frame_stack + history_size(spec.history_lags, spec.history_stats,
                                                   spec.previous_action, n, spec.action_size)


def critic_size(spec: AgentSpec) -> int:
    """The size of the critic's privileged part of ``spec``."""
    return ObservationLayout(CRITIC_FIELDS).size + (N_MAX_STATE if spec.reward_max_discount is not None else 0)


def observation_space(spec: AgentSpec) -> spaces.Dict:
    """The Dict observation space of a privileged-critic agent of ``spec``."""
    box = lambda n: spaces.Box(-OBS_BOUND, OBS_BOUND, (n,), np.float32)
    return spaces.Dict({"actor": box(actor_size(spec)), "critic": box(critic_size(spec))})


class PrivilegedInterface:
    """An :class:`~agents.interface.AgentInterface` whose observations carry the critic's
    privileged part after the agent's own: [actor (``actor_size``) | critic]. Everything
    else is the wrapped interface's. ``reward_form``: the max-reward form whose running
    maxima y (J1–J5, clipped to ±OBS_BOUND) the critic sees too (or None)."""

    def __init__(self, inner: Any, env_layout: ObservationLayout, reward_form: Any = None) -> None:
        missing = [f for f in CRITIC_FIELDS if f not in env_layout.fields]
        if missing:
            raise ValueError(f"a privileged critic needs the env to observe {missing} "
                             f"(env: {env_layout.fields})")
        sl = env_layout.slices
        self.inner = inner
        self._critic_take = np.concatenate([np.arange(sl[f].start, sl[f].stop) for f in CRITIC_FIELDS])
        self._max = reward_form if reward_form is not None and reward_form.max_discount is not None else None
        self.actor_size = inner.size
        self.critic_size = len(self._critic_take) + (N_MAX_STATE if self._max is not None else 0)
        self.size = self.actor_size + self.critic_size

    def __getattr__(self, name: str) -> Any:
        if name == "inner":  # not set yet (copy, pickle): no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)

    def _critic(self, env_obs: np.ndarray) -> np.ndarray:
        env_obs = np.atleast_2d(np.asarray(env_obs, dtype=np.float32))
        parts = [env_obs[:, self._critic_take]]
        if self._max is not None:
            parts.append(np.clip(self._max.y, -OBS_BOUND, OBS_BOUND).astype(np.float32))
        return np.concatenate(parts, axis=1)

    def observe(self, env_obs: np.ndarray, restarted: np.ndarray | None = None) -> np.ndarray:
        return np.concatenate([self.inner.observe(env_obs, restarted), self._critic(env_obs)], axis=1)

    def terminal(self, env_obs: np.ndarray) -> np.ndarray:
        return np.concatenate([self.inner.terminal(env_obs), self._critic(env_obs)], axis=1)


class DictObservation(VecEnvWrapper):
    """Splits a VecEnv's flat observations [actor | critic] into ``{"actor", "critic"}``
    (``terminal_observation`` in the infos too)."""

    def __init__(self, venv: VecEnv, actor_size: int) -> None:
        n = int(venv.observation_space.shape[0])
        if not 0 < actor_size < n:
            raise ValueError(f"actor_size {actor_size} must split observations of {n} values")
        self.actor_size = int(actor_size)
        box = lambda k: spaces.Box(-OBS_BOUND, OBS_BOUND, (k,), np.float32)
        super().__init__(venv, observation_space=spaces.Dict({"actor": box(actor_size),
                                                              "critic": box(n - actor_size)}))

    def split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        obs = np.asarray(obs)
        return {"actor": obs[..., :self.actor_size], "critic": obs[..., self.actor_size:]}

    def reset(self):
        return self.split(self.venv.reset())

    def step_wait(self):
        obs, reward, done, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = self.split(info["terminal_observation"])
        return self.split(obs), reward, done, infos


class ObservationPart(BaseFeaturesExtractor):
    """The features of one network: the named keys of the Dict observation, concatenated
    (no weights). The actor's reads :data:`ACTOR_KEYS`, the critics' :data:`CRITIC_KEYS`."""

    def __init__(self, observation_space: spaces.Dict, keys: tuple[str, ...] = ACTOR_KEYS) -> None:
        keys = tuple(keys)
        dim = sum(int(np.prod(observation_space[k].shape)) for k in keys)
        super().__init__(observation_space, dim)
        self.keys = keys

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        return th.cat([th.flatten(observations[k], start_dim=1) for k in self.keys], dim=1)


class _SplitMlpExtractor(MlpExtractor):
    """SB3's MlpExtractor with a policy net on ``pi_dim`` inputs and a value net on ``vf_dim``."""

    def __init__(self, pi_dim: int, vf_dim: int, net_arch, activation_fn, device) -> None:
        super().__init__(pi_dim, net_arch, activation_fn, device)
        layers: list[nn.Module] = []
        last = vf_dim
        for n in (net_arch.get("vf", []) if isinstance(net_arch, dict) else net_arch):
            layers += [nn.Linear(last, n), activation_fn()]
            last = n
        self.value_net = nn.Sequential(*layers).to(get_device(device))
        self.latent_dim_vf = last


def _actor_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """The policy's kwargs with the actor's extractor and no sharing (others refused)."""
    bad = [k for k in ("features_extractor_class", "features_extractor_kwargs") if kwargs.get(k) is not None]
    bad += ["share_features_extractor"] if kwargs.get("share_features_extractor") else []
    if bad:
        raise ValueError(f"policy_kwargs {bad}: a privileged critic builds its own features "
                         "extractors (one per network, never shared)")
    return {**kwargs, "share_features_extractor": False, "features_extractor_class": ObservationPart,
            "features_extractor_kwargs": {"keys": ACTOR_KEYS}}


class PrivilegedActorCriticPolicy(ActorCriticPolicy):
    """PPO's / A2C's policy: the actor (``pi``) on ``"actor"``, the value net on both parts."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **_actor_kwargs(kwargs))

    def _build_mlp_extractor(self) -> None:
        self.vf_features_extractor = ObservationPart(self.observation_space, CRITIC_KEYS)
        self.mlp_extractor = _SplitMlpExtractor(self.features_dim, self.vf_features_extractor.features_dim,
                                                self.net_arch, self.activation_fn, self.device)


class _PartsActorCritic:
    """``make_actor`` / ``make_critic`` of an off-policy SB3 policy (SAC, TD3): the actor (and
    its target) on ``"actor"``, the Q-nets (and their targets) on both parts."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **_actor_kwargs(kwargs))

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None):
        if features_extractor is None:
            features_extractor = ObservationPart(self.observation_space, ACTOR_KEYS)
        return super().make_actor(features_extractor)

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None):
        if features_extractor is None:
            features_extractor = ObservationPart(self.observation_space, CRITIC_KEYS)
        return super().make_critic(features_extractor)


class PrivilegedSACPolicy(_PartsActorCritic, SACPolicy):
    """SAC's policy: the actor on ``"actor"``, the Q-nets (and their targets) on both parts."""


class PrivilegedTD3Policy(_PartsActorCritic, TD3Policy):
    """TD3's policy: the actor (and its target) on ``"actor"``, the Q-nets on both parts."""


#: the policy class of each algorithm with a privileged critic
POLICIES = {"ppo": PrivilegedActorCriticPolicy, "a2c": PrivilegedActorCriticPolicy,
            "sac": PrivilegedSACPolicy, "td3": PrivilegedTD3Policy}


def policy_class(algorithm: str) -> type:
    """The privileged-critic policy class of ``algorithm`` (``ValueError`` if there is none)."""
    if algorithm not in POLICIES:
        raise ValueError(f"privileged_critic: no privileged policy for {algorithm!r}; "
                         f"valid: {', '.join(POLICIES)}")
    return POLICIES[algorithm]


def deployed_input(actor_obs: np.ndarray, critic_size: int, normalizer: Any = None) -> dict[str, np.ndarray]:
    """What a deployed actor is fed: ``{"actor": the (normalised) observation, "critic": 0}``.
    The normaliser's statistics cover [actor | critic]; its actor part is applied (the
    arithmetic is element-wise, so padding the critic part and cutting it off is exact)."""
    x = np.atleast_2d(np.asarray(actor_obs, dtype=np.float32))
    n = x.shape[1]
    zeros = np.zeros((x.shape[0], critic_size), dtype=np.float32)
    if normalizer is not None:
        x = np.asarray(normalizer.normalize_obs(np.concatenate([x, zeros], axis=1)), dtype=np.float32)[:, :n]
    return {"actor": x, "critic": zeros}
