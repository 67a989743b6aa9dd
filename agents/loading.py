"""Learned agents behind the common policy interface: ``sb3:PATH`` and ``agent:NAME``.

A trained run folder (written by :func:`agents.train.train`) holds ``agent.json`` (the
:class:`~agents.spec.AgentSpec`, algorithm, hyper-parameters, provenance), the model
(``best_model.zip`` — the best on the validation records — and ``model.zip``, the last)
and, when trained with normalisation, ``vecnormalize.pkl`` / ``best_vecnormalize.pkl``.
``sb3:DIR`` loads the best model of a run (``sb3:DIR/model.zip`` a given one); the agent
is rebuilt with its observation layout, LQG features, frame stack, action form, action
repeat and observation normalisation, so it evaluates exactly as trained. Anything that
does not fit (a model whose observation size differs from its spec, an env without the
agent's fields, sensors unlike training) is a clear ``ValueError``.

``agent:NAME`` resolves an agent shipped in the package (``agents/shipped/NAME.json``):
either a learned SB3 run (``"kind": "sb3"``, with its files beside the JSON) or a
structured controller found by direct policy search (``"kind": "structured"``).
"""

from __future__ import annotations

import importlib
import json
import pickle
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .interface import AgentInterface
from .spec import AgentSpec
from .zoo import algorithm_class

META = "agent.json"


def run_files(path: str | Path) -> tuple[Path, Path, Path | None]:
    """(agent.json, model zip, normalisation pickle or None) of ``path`` — a run folder
    (its best model, else its last) or one model zip inside it."""
    path = Path(path)
    if path.is_dir():
        folder = path
        model = next((folder / n for n in ("best_model.zip", "model.zip") if (folder / n).is_file()), None)
        if model is None:
            raise ValueError(f"{folder}: no best_model.zip or model.zip (not a training run folder)")
    else:
        if not path.is_file() and path.with_suffix(".zip").is_file():
            path = path.with_suffix(".zip")
        if not path.is_file():
            raise ValueError(f"no trained agent at {path} (give a run folder or its model zip)")
        folder, model = path.parent, path
    meta = folder / META
    if not meta.is_file():
        raise ValueError(f"{folder}: no {META} beside the model (it records the observation "
                         "layout, action form and normalisation the agent was trained with)")
    prefix = "best_" if model.name.startswith("best_") else ""
    norm = folder / f"{prefix}vecnormalize.pkl"
    return meta, model, norm if norm.is_file() else None


class AgentPolicy:
    """A trained SB3 agent as a policy over batches: ``reset(n_lanes)``, ``act(obs)``.

    ``obs`` is the env's observation (any layout holding the agent's fields); the result
    the 16 commands in [0, 1]. Deterministic actions; recurrent agents keep their state
    per lane.
    """

    def __init__(self, model: Any, spec: AgentSpec, env, normalizer: Any = None,
                 name: str = "agent") -> None:
        e = env.unwrapped if hasattr(env, "unwrapped") else env
        self.spec, self.model, self.name = spec, model, name
        self.interface = AgentInterface(spec, e.model, e.observation_layout)
        want = tuple(model.observation_space.shape)
        if want != (self.interface.size,):
            raise ValueError(f"{name}: the model expects observations of shape {want}, its spec "
                             f"gives {(self.interface.size,)} (fields {self.interface.agent_layout_fields}, "
                             f"frame_stack={spec.frame_stack})")
        for key in ("sensor_noise", "measurement_delay"):
            have = e.config.get(key)
            if have != getattr(spec, key):
                raise ValueError(f"{name}: trained with {key}={getattr(spec, key)!r}, the env has "
                                 f"{key}={have!r}")
        self.normalizer = normalizer
        self._recurrent = hasattr(model.policy, "lstm_actor") or "Lstm" in type(model.policy).__name__
        self.reset(1)

    def reset(self, n_lanes: int = 1) -> None:
        self.interface.reset(n_lanes)
        self._held = np.zeros((n_lanes, 16))
        self._k = 0
        self._state = None
        self._start = np.ones(n_lanes, dtype=bool)

    def _normalize(self, obs: np.ndarray) -> np.ndarray:
        if self.normalizer is None:
            return obs
        return np.asarray(self.normalizer.normalize_obs(obs), dtype=np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        single = np.ndim(obs) == 1
        env_obs = np.atleast_2d(obs)
        if env_obs.shape[0] != self._held.shape[0]:
            self.reset(env_obs.shape[0])
        agent_obs = self.interface.observe(env_obs)
        if self._k % self.spec.action_repeat == 0:
            x = self._normalize(agent_obs)
            if self._recurrent:
                a, self._state = self.model.predict(x, state=self._state, episode_start=self._start,
                                                    deterministic=True)
                self._start[:] = False
            else:
                a, _ = self.model.predict(x, deterministic=True)
            self._held = np.asarray(a, dtype=float).reshape(-1, 16)
        self._k += 1
        v = self.interface.commands(self._held)
        return v[0] if single else v

    __call__ = act


def load_run(path: str | Path) -> tuple[Any, AgentSpec, Any, dict[str, Any]]:
    """(model, spec, normaliser or None, metadata) of a trained run or model zip."""
    meta_path, model_path, norm_path = run_files(path)
    meta = json.loads(meta_path.read_text())
    spec = AgentSpec.from_dict(meta["spec"])
    cls = algorithm_class(spec.algorithm)
    try:
        model = cls.load(model_path, device="cpu")
    except Exception as exc:  # noqa: BLE001 - SB3 raises several types for a bad zip
        raise ValueError(f"{model_path}: not a loadable {cls.__name__} model ({exc})") from None
    normalizer = None
    if norm_path is not None:
        with open(norm_path, "rb") as f:
            normalizer = pickle.load(f)
        normalizer.training = False
    elif meta.get("normalize"):
        raise ValueError(f"{meta_path.parent}: trained with VecNormalize but its statistics "
                         f"({'best_' if model_path.name.startswith('best_') else ''}vecnormalize.pkl) are missing")
    return model, spec, normalizer, meta


def sb3_factory(path: str | Path, name: str | None = None) -> Callable[[Any], AgentPolicy]:
    """The factory behind ``sb3:PATH``: ``factory(env) -> AgentPolicy``, with
    ``factory.env_config`` (what the agent needs of the evaluation env)."""
    model, spec, normalizer, _ = load_run(path)
    label = name or f"sb3:{path}"

    def factory(env) -> AgentPolicy:
        return AgentPolicy(model, spec, env, normalizer, name=label)

    factory.env_config = spec.env_config(training=False)
    factory.spec = spec
    return factory


def shipped_dir() -> Path:
    return Path(str(resources.files("agents") / "shipped"))


def shipped_names() -> list[str]:
    """Names of the shipped agents: ``agents/shipped/NAME.json`` and, for per-seed runs kept
    beside a shipped agent, ``agents/shipped/FOLDER/NAME.json`` as ``FOLDER/NAME``."""
    folder = shipped_dir()
    if not folder.is_dir():
        return []
    names = [p.stem for p in folder.glob("*.json")]
    names += [f"{p.parent.name}/{p.stem}" for p in folder.glob("*/*.json") if p.name != META]
    return sorted(names)


def agent_factory(name: str) -> Callable[[Any], Any]:
    """The factory behind ``agent:NAME`` (an agent shipped in ``agents/shipped``)."""
    if ".." in name or name.startswith("/") or name.count("/") > 1:
        raise KeyError(f"agent name {name!r}: NAME or FOLDER/NAME; shipped: {', '.join(shipped_names())}")
    path = shipped_dir() / f"{name}.json"
    if not path.is_file() or name not in shipped_names():
        raise KeyError(f"no shipped agent {name!r}; shipped: {', '.join(shipped_names()) or 'none'}")
    data = json.loads(path.read_text())
    kind = data.get("kind")
    if kind == "sb3":
        return sb3_factory(shipped_dir() / data["run"], name=f"agent:{name}")
    if kind == "structured":
        module, _, cls_name = data["policy"].partition(":")
        cls = getattr(importlib.import_module(module), cls_name)
        params = data["params"]

        def factory(env):
            return cls.from_env(env, params)

        factory.env_config = dict(data.get("env_config") or {})
        return factory
    raise ValueError(f"{path}: unknown agent kind {kind!r} (expected 'sb3' or 'structured')")


def factory(prefix: str, arg: str) -> Callable[[Any], Any]:
    """``sb3:PATH`` or ``agent:NAME`` (see :mod:`mr_isolation_env.policy_names`)."""
    if prefix == "sb3":
        try:
            return sb3_factory(arg)
        except ValueError as exc:
            raise KeyError(str(exc)) from None
    if prefix == "agent":
        return agent_factory(arg)
    raise KeyError(f"unknown agent prefix {prefix!r}")
