"""A Stable-Baselines3 ``VecEnv`` over the native batched env (SB3 does not consume
Gymnasium vector envs).

All lanes step in one call of the compiled kernel. Actions arrive in [−1, 1] (as from
``gymnasium.wrappers.RescaleAction(env, -1, 1)``, the convention for SB3 agents) and are
mapped to the normalised commands [0, 1] in one place (:meth:`SB3VecEnv.to_commands`);
pass ``rescale=False`` to act in [0, 1] directly. Episodes reset in the same step (SB3's
convention): the last observation goes to ``infos[i]["terminal_observation"]``, with
``TimeLimit.truncated`` and the episode's ``J`` (J1–J9) beside it.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.envs.vector_env import MRBaseIsolationVectorEnv


class SB3VecEnv(VecEnv):
    """``num_envs`` MR base-isolation lanes as an SB3 VecEnv (see module docstring)."""

    def __init__(self, num_envs: int = 8, config: dict[str, Any] | None = None,
                 rescale: bool = True, seed: int | None = None) -> None:
        self.venv = MRBaseIsolationVectorEnv(num_envs, config, autoreset_mode=AutoresetMode.SAME_STEP)
        self.rescale = bool(rescale)
        act = spaces.Box(-1.0, 1.0, (16,), np.float32) if rescale else self.venv.single_action_space
        super().__init__(num_envs, self.venv.single_observation_space, act)
        self._actions = np.zeros((num_envs, 16))
        self._seed = seed
        self.render_mode = None

    @property
    def model(self):
        """The plant's :class:`~mr_isolation_env.model.ControlModel`."""
        return self.venv.model

    def to_commands(self, actions: np.ndarray) -> np.ndarray:
        """Agent actions → normalised commands in [0, 1]."""
        a = np.asarray(actions, dtype=float).reshape(self.num_envs, 16)
        return 0.5 * (a + 1.0) if self.rescale else a

    def reset(self):
        seed = self._seeds[0] if getattr(self, "_seeds", None) else self._seed
        obs, _ = self.venv.reset(seed=seed)
        self._reset_seeds()
        self._seed = None
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = self.to_commands(actions)

    def step_wait(self):
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        dones = term | trunc
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            infos[i] = {"terminal_observation": info["final_obs"][i],
                        "TimeLimit.truncated": bool(trunc[i] and not term[i]),
                        "J": {j: float(info[j][i]) for j in J_NAMES},
                        "record": info["record"][i]}
        return obs, rew.astype(np.float32), dones, infos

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
