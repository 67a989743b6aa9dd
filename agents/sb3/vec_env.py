"""A Stable-Baselines3 ``VecEnv`` over the native batched env (SB3 does not consume
Gymnasium vector envs).

All lanes step in one call of the compiled kernel. The agent's observation and action
go through one :class:`agents.interface.AgentInterface` (observation fields, LQG
features, frame stack; action form over a scripted controller), the same object the
loaded policy uses in evaluation. Actions arrive in [−1, 1] (SB3's convention, as from
``gymnasium.wrappers.RescaleAction(env, -1, 1)``). With ``action_repeat`` = k one agent
step is k control steps (0.005 s each) and its reward is their sum. Episodes reset in the
same step (SB3's convention): the last observation goes to
``infos[i]["terminal_observation"]``, with ``TimeLimit.truncated``, the episode's ``J``
(J1–J9; charged, with ``terminated`` naming the reason, when the stroke limit ended it) and
``record`` beside it. ``TimeLimit.truncated`` follows the env's ``end_of_record``: True
at the record's end under ``"truncate"`` (the default; SB3 bootstraps the value past it),
False under ``"terminate"`` (docs/env.md "End of the record"). A lane whose episode ends inside a repeat starts its
next episode with the rest of that repeat (at most k − 1 steps of 0.005 s).

The action space is Box(−1, 1, (``interface.action_size``,)): the form's size (16 for
voltage/residual/scaled, 2 or 8 for blend, 2/8/16 for gains, one per modulated weight).
``action_smoothing`` filters each agent action once (before its repeats);
``action_rate_penalty`` c subtracts c·mean((a_t − a_t−1)²) of the raw (clipped) agent
actions from each agent step's reward, not on an episode's first step (:mod:`agents.spec`).
The base policies are resolved with :func:`agents.sb3.loading.policy_factory` and stepped
through their compiled twins where they have one (:class:`baselines.forms.FormAdapter`,
``lane_kernel()``: hierarchical, clipped-optimal, the structured law — one numba call per
policy and step for all lanes; issue #28), the LQG features too.

Issue 27: with ``privileged_critic`` the observation is [actor | critic]
(:class:`agents.sb3.privileged.PrivilegedInterface`; :func:`agents.sb3.train.train` splits it into a
Dict); ``reward_energy`` / ``reward_max_discount`` apply
:class:`mr_isolation_env.criteria.reward_forms.RewardForms` to each control step's reward.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvWrapper

from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.envs.vector_env import MRBaseIsolationVectorEnv
from mr_isolation_env.plant.observation import OBS_BOUND

from mr_isolation_env.criteria.reward_forms import RewardForms, terms_array

from ..interface import AgentInterface
from ..spec import AgentSpec
from .loading import policy_factory
from .privileged import PrivilegedInterface


class SB3VecEnv(VecEnv):
    """``num_envs`` MR base-isolation lanes as an SB3 VecEnv (see module docstring).

    ``spec`` defines the agent's interface; ``config`` (an env config) overrides the env
    the spec implies (or, without a spec, is the env's whole config with the plain
    ``"voltage"`` action form).
    """

    def __init__(self, num_envs: int = 8, config: dict[str, Any] | None = None,
                 spec: AgentSpec | None = None, seed: int | None = None) -> None:
        # without a spec: the plain voltage action on the env ``config`` describes as a whole
        self.agent_spec = spec or AgentSpec(observation=tuple((config or {}).get(
            "observation", ("base_disp", "base_vel", "force"))))
        cfg = self.agent_spec.env_config(training=True) if spec is not None else {}
        cfg.update(config or {})
        self.venv = MRBaseIsolationVectorEnv(num_envs, cfg, autoreset_mode=AutoresetMode.SAME_STEP)
        self.venv.warm_normalisers()  # the uncontrolled runs of the whole pool, batched, up front
        self.interface = AgentInterface(self.agent_spec, self.venv.model, self.venv.observation_layout,
                                        env=self.venv, resolve=policy_factory)
        # issue 27: the reward forms (criteria.reward_forms) and the privileged critic's part
        sp = self.agent_spec
        self.reward_forms = None
        if sp.reward_energy or sp.reward_max_discount is not None:
            self.reward_forms = RewardForms(num_envs, self.venv.objective_weights, sp.reward_energy,
                                            sp.reward_max_discount)
        if sp.privileged_critic:  # observations [actor | critic] (agents.sb3.privileged)
            self.interface = PrivilegedInterface(self.interface, self.venv.observation_layout,
                                                 self.reward_forms)
        n_act = self.interface.action_size
        obs_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (self.interface.size,), np.float32)
        super().__init__(num_envs, obs_space, spaces.Box(-1.0, 1.0, (n_act,), np.float32))
        self._actions = np.zeros((num_envs, n_act))
        self._prev_actions = np.zeros((num_envs, n_act))
        self._has_prev = np.zeros(num_envs, dtype=bool)
        self._seed = seed
        self.render_mode = None

    @property
    def model(self):
        """The plant's :class:`~mr_isolation_env.plant.model.ControlModel`."""
        return self.venv.model

    def to_commands(self, actions: np.ndarray) -> np.ndarray:
        """Agent actions in [−1, 1] → normalised commands in [0, 1] (the action form)."""
        return self.interface.commands(actions)

    def reset(self):
        # SB3's ``seed()`` fills ``_seeds``; until then they are None and the constructor's seed holds
        seeds = getattr(self, "_seeds", None)
        seed = seeds[0] if seeds and seeds[0] is not None else self._seed
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._seed = None
        self.interface.reset(self.num_envs)
        if self.reward_forms is not None:
            self.reward_forms.reset(self.num_envs)
        self._has_prev[:] = False
        return self.interface.observe(obs)

    def step_async(self, actions: np.ndarray) -> None:
        a = np.clip(np.asarray(actions, dtype=float).reshape(self.num_envs, -1), -1.0, 1.0)
        if a.shape[1] != self.interface.action_size:  # checked before anything changes
            raise ValueError(f"actions of {a.shape[1]} values per lane; the "
                             f"{self.agent_spec.action!r} form takes {self.interface.action_size}")
        self._actions = a

    def rate_penalty(self, actions: np.ndarray) -> np.ndarray:
        """c·mean((a_t − a_t−1)²) per lane (0 on an episode's first agent step); advances
        the stored previous actions."""
        c = self.agent_spec.action_rate_penalty
        pen = np.zeros(self.num_envs)
        if c > 0.0:
            pen = np.where(self._has_prev, c * np.mean((actions - self._prev_actions) ** 2, axis=1), 0.0)
        self._prev_actions = actions.copy()
        self._has_prev[:] = True
        return pen

    def step_wait(self):
        L = self.num_envs
        reward = np.zeros(L)
        dones = np.zeros(L, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(L)]
        reward -= self.rate_penalty(self._actions)
        applied = self.interface.smooth(self._actions)
        for _ in range(self.agent_spec.action_repeat):
            cmd = self.interface.commands(applied)
            obs, rew, term, trunc, info = self.venv.step(cmd)
            if self.reward_forms is not None:
                rew = self.reward_forms.step(rew, terms_array(info["terms"]))
            live = ~dones
            reward[live] += rew[live]
            ended = (term | trunc) & live
            restarted = term | trunc
            if ended.any():
                final = self.interface.terminal(info["final_obs"])
                for i in np.flatnonzero(ended):
                    infos[i] = {"terminal_observation": final[i],
                                "TimeLimit.truncated": bool(trunc[i] and not term[i]),
                                "J": {j: float(info["J"][j][i]) for j in J_NAMES},
                                "record": info["record"][i]}
                    if term[i] and "terminated" in info and info["_terminated"][i]:
                        # the stroke limit: the charged J (mr_isolation_env.envs.termination)
                        infos[i]["terminated"] = info["terminated"][i]
            if self.reward_forms is not None and restarted.any():
                self.reward_forms.clear(restarted)
            agent_obs = self.interface.observe(obs, restarted=restarted if restarted.any() else None)
            dones |= ended
        self._has_prev[dones] = False
        return agent_obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        return [getattr(self.venv, method_name)(*method_args, **method_kwargs)
                for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs


class TimedVecEnv(VecEnvWrapper):
    """Pass-through wrapper adding up the seconds spent in the wrapped env's steps
    (``seconds``): the env's share of the training time."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.seconds = 0.0

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        t = time.perf_counter()
        res = self.venv.step_wait()
        self.seconds += time.perf_counter() - t
        return res
