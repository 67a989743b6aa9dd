"""The agent's view of the env and its effect on it, batched over lanes — one object used
in training (inside :class:`agents.sb3.vec_env.SB3VecEnv`) and in evaluation (inside
:class:`agents.sb3.loading.AgentPolicy`), so an agent is evaluated exactly as it was trained.

``observe(env_obs, restarted)`` maps the env's observation (L, n_env) — whatever layout
the env has, as long as it holds the agent's fields — to the agent's (L, n_agent): its
fields in its order, the optional LQG features, a frame stack, the optional history features
(:mod:`agents.history`: lags, running peak and RMS, the previous action). ``commands(action)`` maps
the agent's action in [−1, 1] (L, ``action_size``) to the 16 normalised commands through
the action form (:mod:`agents.spec`, :mod:`baselines.forms`) over the spec's ``base``
(and ``target``) policies, stepped in ``observe``. ``smooth(action)`` is the optional
first-order action filter (``action_smoothing``), once per agent step. Lanes that start a
new episode (``restarted``) have their history, filter and the policies' estimator
state cleared.

The base policies are resolved by name with ``resolve`` (name -> factory(env) -> policy;
:func:`agents.sb3.loading.policy_factory` in training and evaluation, so ``agent:NAME``,
``sb3:PATH`` and form names work); without it, scripted names and forms over them.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from baselines import forms
from mr_isolation_env.plant.model import ControlModel
from mr_isolation_env.plant.observation import ObservationLayout

from .history import History
from .spec import AgentSpec

#: scale of the LQG desired-force features (kN)
LQG_FORCE_SCALE_KN = 1000.0


def _base_policy(name: str, model: ControlModel, layout: ObservationLayout):
    """The scripted controller ``name`` (its defaults) on the env's model and layout."""
    from baselines import ClippedOptimal, Hierarchical

    return {"hierarchical": Hierarchical, "clipped-optimal": ClippedOptimal}[name](model, layout)


class _EnvView:
    """What a policy factory reads of an env (``unwrapped.model``, ``.observation_layout``,
    ``.config``), for an interface built from a model and layout alone."""

    def __init__(self, model: ControlModel, layout: ObservationLayout) -> None:
        self.model, self.observation_layout = model, layout
        self.config = {"sensor_noise": 0.0, "measurement_delay": 0}
        self.unwrapped = self


def scripted_resolver(name: str) -> Callable[[Any], Any]:
    """Scripted policy names and form names over them (no learned agents)."""
    from baselines.forms import form_factory, is_form_name
    from baselines.registry import policy_factory

    return form_factory(name, scripted_resolver) if is_form_name(name) else policy_factory(name)


def make_form(spec: AgentSpec) -> forms.Form:
    """The action form a spec names, with its parameters."""
    a = spec.action
    if a == "voltage":
        return forms.Voltage()
    if a == "residual":
        return forms.Residual(spec.residual_scale)
    if a == "scaled":
        return forms.Scaled()
    if a == "blend":
        return forms.Blend(spec.groups or "direction")
    if a == "gains":
        return forms.Gains(spec.groups or "direction", spec.gain_range)
    return forms.Modulate(spec.modulate, spec.modulate_scale)


class AgentInterface:
    """Observation and action mapping of one :class:`AgentSpec` on an env's layout."""

    def __init__(self, spec: AgentSpec, model: ControlModel, env_layout: ObservationLayout,
                 env: Any = None, resolve: Callable[[str], Callable[[Any], Any]] | None = None) -> None:
        self.spec = spec
        self.env_layout = env_layout
        missing = [f for f in spec.observation if f not in env_layout.fields]
        if missing:
            raise ValueError(f"the env's observation lacks the agent's field(s) {missing} "
                             f"(env: {env_layout.fields}; agent: {spec.observation})")
        sl = env_layout.slices
        self._take = np.concatenate([np.arange(sl[f].start, sl[f].stop) for f in spec.observation])
        view = env if env is not None else _EnvView(model, env_layout)
        policies = [_resolve_policy(field, name, resolve or scripted_resolver, view)
                    for field, name in (("base", spec.base), ("target", spec.target)) if name is not None]
        self.form = make_form(spec)
        try:
            self.adapter = forms.FormAdapter(self.form, policies)
        except ValueError as exc:
            raise ValueError(f"action={spec.action!r} over base={spec.base!r}: {exc}") from None
        self.base = policies[0] if policies else None
        self.action_size = self.form.size
        # the clipped-optimal LQG estimator of the ``lqg`` features, stepped compiled (its twin)
        self._lqg = (_base_policy("clipped-optimal", model, env_layout).lane_kernel()
                     if "lqg" in spec.features else None)
        self.frame_size = len(self._take) + (16 if self._lqg is not None else 0)
        # deployable history features of the measured fields (agents.history), after the stack
        self.history = History(spec.history_lags, spec.history_stats, spec.previous_action,
                               len(self._take), self.form.size)
        self.size = self.frame_size * spec.frame_stack + self.history.size
        self._frames = np.zeros((1, spec.frame_stack, self.frame_size))
        self._held = np.zeros((1, 16))
        self._age = np.zeros(1, dtype=np.int64)
        self._a_prev = np.zeros((1, self.action_size))
        self._a_fresh = np.ones(1, dtype=bool)

    def neutral_action(self) -> np.ndarray:
        """The action (``action_size``,) that reproduces the base policy exactly."""
        return self.form.neutral()

    @property
    def agent_layout_fields(self) -> tuple[str, ...]:
        return self.spec.observation + (("lqg_force",) if self._lqg is not None else ())

    def reset(self, n_lanes: int) -> None:
        """Fresh state for ``n_lanes`` lanes."""
        self._frames = np.zeros((n_lanes, self.spec.frame_stack, self.frame_size))
        self._held = np.zeros((n_lanes, 16))
        self._age = np.zeros(n_lanes, dtype=np.int64)
        self._a_prev = np.zeros((n_lanes, self.action_size))
        self._a_fresh = np.ones(n_lanes, dtype=bool)
        self.history.reset(n_lanes)
        self.adapter.reset(n_lanes)
        if self._lqg is not None:
            self._lqg.reset(n_lanes)

    def _clear(self, lanes: np.ndarray) -> None:
        self._frames[lanes] = 0.0
        self._age[lanes] = 0
        self._a_fresh[lanes] = True
        self.history.clear(lanes)
        self.adapter.reset_lanes(lanes)
        if self._lqg is not None:
            self._lqg.reset_lanes(lanes)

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
        if self.adapter.policies:
            self.adapter.observe(env_obs)
        frame = np.concatenate(parts, axis=1)
        if self.spec.frame_stack > 1:
            self._frames[:, :-1] = self._frames[:, 1:]
            fresh = self._age == 0
            if np.any(fresh):  # a new episode's history starts as copies of its first frame
                self._frames[fresh] = frame[fresh, None, :]
        self._frames[:, -1] = frame
        self._age += 1
        out = self._frames.reshape(L, -1).astype(np.float32)
        if self.history.size:
            out = np.concatenate([out, self.history.observe(parts[0])], axis=1)
        return out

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
        out = frames.reshape(env_obs.shape[0], -1).astype(np.float32)
        if self.history.size:
            out = np.concatenate([out, self.history.peek(parts[0])], axis=1)
        return out

    def smooth(self, action: np.ndarray) -> np.ndarray:
        """The filtered action (L, action_size), a_eff = α·a_prev,eff + (1 − α)·a with
        α = ``action_smoothing`` (a new episode's first action passes unfiltered); call once
        per agent step. α = 0: the action itself (clipped to [−1, 1])."""
        a = np.clip(np.asarray(action, dtype=float).reshape(-1, self.action_size), -1.0, 1.0)
        alpha = self.spec.action_smoothing
        if alpha == 0.0:
            return a
        if self._a_prev.shape[0] != a.shape[0]:
            self._a_prev = np.zeros_like(a)
            self._a_fresh = np.ones(a.shape[0], dtype=bool)
        out = np.where(self._a_fresh[:, None], a, alpha * self._a_prev + (1.0 - alpha) * a)
        self._a_prev = out
        self._a_fresh[:] = False
        return out

    def commands(self, action: np.ndarray) -> np.ndarray:
        """Normalised commands (L, 16) in [0, 1] from agent actions in [−1, 1] (L, action_size),
        using the policies' outputs of the last :meth:`observe`. The action is also the
        history's previous action (``previous_action``)."""
        self.history.note_action(action)
        return self.adapter.commands(action)


def _resolve_policy(field: str, name: str, resolve: Callable[[str], Callable[[Any], Any]], env: Any):
    """The policy ``name`` (the spec's ``field``) built on ``env``; ``ValueError`` naming the field."""
    try:
        return resolve(name)(env)
    except KeyError as exc:
        raise ValueError(f"{field}: {exc.args[0] if exc.args else exc}") from None
    except ValueError as exc:
        raise ValueError(f"{field} {name!r}: {exc}") from None

