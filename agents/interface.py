"""The agent's view of the env and its effect on it, batched over lanes — one object used
in training (inside :class:`agents.vec_env.SB3VecEnv`) and in evaluation (inside
:class:`agents.loading.AgentPolicy`), so an agent is evaluated exactly as it was trained.

``observe(env_obs, restarted)`` maps the env's observation (L, n_env) — whatever layout
the env has, as long as it holds the agent's fields — to the agent's (L, n_agent): its
fields in its order, the optional LQG features, a frame stack. ``commands(action,
env_obs)`` maps the agent's action in [−1, 1] to the 16 normalised commands through the
action form (:mod:`agents.spec`). Lanes that start a new episode (``restarted``) have
their history and the base controller's estimator state cleared.
"""

from __future__ import annotations

import numpy as np

from mr_isolation_env.plant.model import ControlModel
from mr_isolation_env.plant.observation import ObservationLayout

from .spec import AgentSpec

#: scale of the LQG desired-force features (kN)
LQG_FORCE_SCALE_KN = 1000.0


def _base_policy(name: str, model: ControlModel, layout: ObservationLayout):
    """The scripted controller ``name`` (its defaults) on the env's model and layout."""
    from baselines import ClippedOptimal, Hierarchical

    return {"hierarchical": Hierarchical, "clipped-optimal": ClippedOptimal}[name](model, layout)


class AgentInterface:
    """Observation and action mapping of one :class:`AgentSpec` on an env's layout."""

    def __init__(self, spec: AgentSpec, model: ControlModel, env_layout: ObservationLayout) -> None:
        self.spec = spec
        self.env_layout = env_layout
        missing = [f for f in spec.observation if f not in env_layout.fields]
        if missing:
            raise ValueError(f"the env's observation lacks the agent's field(s) {missing} "
                             f"(env: {env_layout.fields}; agent: {spec.observation})")
        sl = env_layout.slices
        self._take = np.concatenate([np.arange(sl[f].start, sl[f].stop) for f in spec.observation])
        self.base = _base_policy(spec.base, model, env_layout) if spec.base else None
        self._lqg = _base_policy("clipped-optimal", model, env_layout) if "lqg" in spec.features else None
        self.frame_size = len(self._take) + (16 if self._lqg is not None else 0)
        self.size = self.frame_size * spec.frame_stack
        self._frames = np.zeros((1, spec.frame_stack, self.frame_size))
        self._held = np.zeros((1, 16))
        self._age = np.zeros(1, dtype=np.int64)
        self._base_cmd = np.zeros((1, 16))

    @property
    def agent_layout_fields(self) -> tuple[str, ...]:
        return self.spec.observation + (("lqg_force",) if self._lqg is not None else ())

    def reset(self, n_lanes: int) -> None:
        """Fresh state for ``n_lanes`` lanes."""
        self._frames = np.zeros((n_lanes, self.spec.frame_stack, self.frame_size))
        self._held = np.zeros((n_lanes, 16))
        self._age = np.zeros(n_lanes, dtype=np.int64)
        self._base_cmd = np.zeros((n_lanes, 16))
        for p in (self.base, self._lqg):
            if p is not None:
                p.reset(n_lanes)

    def _clear(self, lanes: np.ndarray) -> None:
        self._frames[lanes] = 0.0
        self._age[lanes] = 0
        for p in (self.base, self._lqg):
            if p is not None:
                p.reset_lanes(lanes)

    def observe(self, env_obs: np.ndarray, restarted: np.ndarray | None = None) -> np.ndarray:
        """Agent observations (L, size) float32 from env observations (L, n_env); call once
        per env step, in order (it advances the history and the estimators)."""
        env_obs = np.atleast_2d(np.asarray(env_obs, dtype=np.float32))
        L = env_obs.shape[0]
        if self._frames.shape[0] != L:
            self.reset(L)
        if restarted is not None and np.any(restarted):
            self._clear(np.asarray(restarted, dtype=bool))
        parts = [env_obs[:, self._take]]
        if self._lqg is not None:
            self._lqg.act(env_obs)
            parts.append((self._lqg.last_desired_force / LQG_FORCE_SCALE_KN).astype(np.float32))
        if self.base is not None:
            self._base_cmd = np.asarray(self.base.act(env_obs), dtype=float).reshape(L, 16)
        frame = np.concatenate(parts, axis=1)
        if self.spec.frame_stack > 1:
            self._frames[:, :-1] = self._frames[:, 1:]
            fresh = self._age == 0
            if np.any(fresh):  # a new episode's history starts as copies of its first frame
                self._frames[fresh] = frame[fresh, None, :]
        self._frames[:, -1] = frame
        self._age += 1
        return self._frames.reshape(L, -1).astype(np.float32)

    def terminal(self, env_obs: np.ndarray) -> np.ndarray:
        """The agent observation an episode ends on (for SB3's ``terminal_observation``),
        without advancing any state: the history shifted by the final frame; the LQG
        features there are those of the step before (the estimator is not stepped)."""
        env_obs = np.atleast_2d(np.asarray(env_obs, dtype=np.float32))
        parts = [env_obs[:, self._take]]
        if self._lqg is not None:
            parts.append((self._lqg.last_desired_force / LQG_FORCE_SCALE_KN).astype(np.float32))
        frames = self._frames.copy()
        frames[:, :-1] = frames[:, 1:]
        frames[:, -1] = np.concatenate(parts, axis=1)
        return frames.reshape(env_obs.shape[0], -1).astype(np.float32)

    def commands(self, action: np.ndarray) -> np.ndarray:
        """Normalised commands (L, 16) in [0, 1] from agent actions in [−1, 1], using the base
        controller's command of the last :meth:`observe`."""
        a = np.clip(np.asarray(action, dtype=float).reshape(-1, 16), -1.0, 1.0)
        s = self.spec
        if s.action == "voltage":
            return 0.5 * (a + 1.0)
        if s.action == "residual":
            return np.clip(self._base_cmd + s.residual_scale * a, 0.0, 1.0)
        return self._base_cmd * 0.5 * (a + 1.0)  # "scaled"

