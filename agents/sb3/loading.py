"""Learned agents behind the common policy interface: ``sb3:PATH`` and ``agent:NAME``.

A trained run folder (written by :func:`agents.sb3.train.train`) holds ``agent.json`` (the
:class:`~agents.spec.AgentSpec`, algorithm, hyper-parameters, provenance), the model
(``best_model.zip`` — the best on the validation records — and ``model.zip``, the last)
and, when trained with normalisation, ``vecnormalize.npz`` / ``best_vecnormalize.npz``.
``sb3:DIR`` loads the best model of a run (``sb3:DIR/model.zip`` a given one, or
``sb3:DIR/checkpoints/model_N_steps.zip``); the agent is rebuilt with its observation
layout, LQG features, frame stack, action form, action repeat and observation
normalisation, so it evaluates exactly as trained. Anything that does not fit (a model
whose observation size differs from its spec, an env without the agent's fields, sensors
unlike training) is a clear ``ValueError``.

A privileged-critic run (``privileged_critic``, :mod:`agents.sb3.privileged`) loads its policy
class and Dict observation space from the spec; the deployed actor is fed
``{"actor": observation, "critic": 0}`` and needs measurements only.

Loading never unpickles (:mod:`agents.sb3.safe_files`, docs/trust.md). Runs saved before
that (a ``vecnormalize.pkl``) load only with ``allow_pickle=True`` (or the environment
variable ``MR_ISOLATION_ALLOW_PICKLE=1`` for the CLI), with a warning;
:func:`convert_pickled_run` writes their ``.npz`` once. Every defect of a run folder
(no or bad ``agent.json``, a key missing, a corrupt zip or normaliser) is a
``ValueError`` naming the file and the key.

``agent:NAME`` resolves an agent shipped in the package (``agents/shipped/NAME.json``):
either a learned SB3 run (``"kind": "sb3"``, with its files beside the JSON) or a
structured controller found by direct policy search (``"kind": "structured"``), whose
``"policy": "MODULE:CLASS"`` may name a module by its name before the agents wings
(``agents.structured``; :data:`POLICY_MODULE_ALIASES`).
"""

from __future__ import annotations

import importlib
import json
import re
from importlib import resources
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..interface import AgentInterface
from ..spec import AgentSpec
from .predict import Predictor
from .safe_files import (ALLOW_PICKLE_ENV, load_model, load_normalizer, load_pickled_normalizer,
                         normalizer_path, normalizer_state, pickle_allowed, save_normalizer)
from .zoo import algorithm_class

META = "agent.json"
#: ``"policy": "MODULE:CLASS"`` of a structured agent JSON: a module's old dotted name (before
#: ``agents/`` was split into wings, issue 27) -> where the class lives now. The shipped
#: JSONs and the result files users already have name the old module; they load unchanged.
POLICY_MODULE_ALIASES: dict[str, str] = {"agents.structured": "agents.search.structured"}
#: the environment variable that lets the CLI load old pickled runs ("1")
#: a shipped agent's name: NAME or FOLDER/NAME
_NAME = re.compile(r"[A-Za-z0-9_.-]+(/[A-Za-z0-9_.-]+)?")


def run_files(path: str | Path) -> tuple[Path, Path, Path | None]:
    """(agent.json, model zip, normaliser file or None) of ``path`` — a run folder (its
    best model, else its last) or one model zip inside it (or in its ``checkpoints/``).
    The normaliser is the ``.npz`` (:func:`agents.sb3.safe_files.normalizer_path`), else an
    old run's ``.pkl``."""
    if "\x00" in str(path):
        raise ValueError(f"no trained agent at {str(path)!r}: the path holds a NUL character")
    try:
        return _run_files(Path(path))
    except OSError as exc:  # a name too long, a permission, a loop of links
        raise ValueError(f"no readable trained agent at {path}: {exc.strerror or exc}") from None


def _run_files(path: Path) -> tuple[Path, Path, Path | None]:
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
        if folder.name == "checkpoints" and not (folder / META).is_file():
            folder = folder.parent
    meta = folder / META
    if not meta.is_file():
        raise ValueError(f"{folder}: no {META} beside the model (it records the observation "
                         "layout, action form and normalisation the agent was trained with)")
    norm = normalizer_path(model)
    if not norm.is_file():
        legacy = norm.with_suffix(".pkl")
        if model.parent.name == "checkpoints":  # SB3's CheckpointCallback naming
            legacy = model.with_name(model.stem.replace("model_", "model_vecnormalize_", 1) + ".pkl")
        norm = legacy
    return meta, model, norm if norm.is_file() else None


class AgentPolicy:
    """A trained SB3 agent as a policy over batches: ``reset(n_lanes)``, ``act(obs)``.

    ``obs`` is the env's observation (any layout holding the agent's fields); the result
    the 16 commands in [0, 1]. Deterministic actions; recurrent agents keep their state
    per lane. The network runs on ``torch_threads`` PyTorch threads (default 1, restored
    after each call: these networks are small, and next to busy cores 2 threads evaluated
    a run 10× slower here, 58 s against 5.5 s for one record at load 8).
    """

    def __init__(self, model: Any, spec: AgentSpec, env, normalizer: Any = None,
                 name: str = "agent", torch_threads: int = 1) -> None:
        e = env.unwrapped if hasattr(env, "unwrapped") else env
        self.spec, self.model, self.name = spec, model, name
        self.torch_threads = torch_threads
        self.interface = AgentInterface(spec, e.model, e.observation_layout, env=e, resolve=policy_factory)
        space = model.observation_space
        #: a privileged critic's part, fed as zeros: the actor never reads it (agents.sb3.privileged)
        self._critic_size = int(space["critic"].shape[0]) if spec.privileged_critic else 0
        want = tuple(space["actor"].shape) if spec.privileged_critic else tuple(space.shape)
        if want != (self.interface.size,):
            raise ValueError(f"{name}: the model expects observations of shape {want}, its spec "
                             f"gives {(self.interface.size,)} (fields {self.interface.agent_layout_fields}, "
                             f"frame_stack={spec.frame_stack})")
        acts = tuple(getattr(model.action_space, "shape", ()) or ())
        if acts != (self.interface.action_size,):
            raise ValueError(f"{name}: the model acts in {acts}, its action form "
                             f"{spec.action!r} in {(self.interface.action_size,)}")
        for key in ("sensor_noise", "measurement_delay"):
            have = e.config.get(key)
            if have != getattr(spec, key):
                raise ValueError(f"{name}: trained with {key}={getattr(spec, key)!r}, the env has "
                                 f"{key}={have!r}")
        self.normalizer = normalizer
        self._predict = Predictor(model, torch_threads)
        self.reset(1)

    def reset(self, n_lanes: int = 1) -> None:
        self.interface.reset(n_lanes)
        self._held = np.zeros((n_lanes, self.interface.action_size))
        self._k = 0
        self._predict.reset(n_lanes)

    def _normalize(self, obs: np.ndarray):
        if self._critic_size:
            from .privileged import deployed_input

            return deployed_input(obs, self._critic_size, self.normalizer)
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
            a = self._predict(self._normalize(agent_obs))
            self._held = self.interface.smooth(a)
        self._k += 1
        v = self.interface.commands(self._held)
        return v[0] if single else v

    def reset_lanes(self, lanes: np.ndarray) -> None:
        """New episodes in the lanes of the bool mask ``lanes`` (as a base of another agent's
        action form): their history, filter and estimators restart; a recurrent state too.
        The action-repeat phase is shared by all lanes."""
        self.interface._clear(np.asarray(lanes, dtype=bool))
        self._predict.start[np.asarray(lanes, dtype=bool)] = True

    __call__ = act


def read_meta(meta_path: Path) -> tuple[dict[str, Any], AgentSpec]:
    """(agent.json as a dict, its spec); ``ValueError`` naming the file and the key."""
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{meta_path}: unreadable ({exc})") from None
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"{meta_path}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{meta_path}: expected a JSON object, got {type(meta).__name__}")
    if "spec" not in meta:
        raise ValueError(f"{meta_path}: no key 'spec' (the agent's observation, action form and "
                         f"algorithm; has {', '.join(map(str, meta)) or 'no keys'})")
    if not isinstance(meta["spec"], dict):
        raise ValueError(f"{meta_path}: key 'spec' must be an object, got {type(meta['spec']).__name__}")
    for key, kind in (("hyperparams", dict), ("normalize", bool)):
        if key in meta and meta[key] is not None and not isinstance(meta[key], kind):
            raise ValueError(f"{meta_path}: key {key!r} must be {kind.__name__}, got {type(meta[key]).__name__}")
    try:
        spec = AgentSpec.from_dict(meta["spec"])
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise ValueError(f"{meta_path}: key 'spec': {exc}") from None
    return meta, spec


def load_run(path: str | Path, allow_pickle: bool | None = None) -> tuple[Any, AgentSpec, Any, dict[str, Any]]:
    """(model, spec, normaliser or None, metadata) of a trained run or model zip.

    Never unpickles (docs/trust.md), unless ``allow_pickle`` (default: the environment
    variable ``MR_ISOLATION_ALLOW_PICKLE=1``) lets an old run's ``vecnormalize.pkl`` load,
    with a warning. Any defect is a ``ValueError`` naming the file."""
    meta_path, model_path, norm_path = run_files(path)
    meta, spec = read_meta(meta_path)
    cls = algorithm_class(spec.algorithm)
    if isinstance(meta.get("algorithm"), str) and meta["algorithm"] != cls.__name__:
        raise ValueError(f"{meta_path}: key 'algorithm' {meta['algorithm']!r} disagrees with the spec's "
                         f"algorithm {spec.algorithm!r} ({cls.__name__})")
    normalizer = None
    if norm_path is not None and norm_path.suffix == ".npz":
        normalizer = load_normalizer(norm_path)
    elif norm_path is not None:
        if not pickle_allowed(allow_pickle):
            raise ValueError(f"{norm_path}: a pickled normaliser (a run saved before pickle-free loading); "
                             "unpickling can run code from the file, so it is refused. If you trust the "
                             f"run, set {ALLOW_PICKLE_ENV}=1 (or allow_pickle=True), or convert it once: "
                             f"python -c \"from agents.sb3.loading import convert_pickled_run; "
                             f"convert_pickled_run('{meta_path.parent}')\"")
        normalizer = load_pickled_normalizer(norm_path)
        normalizer.training = False
    elif meta.get("normalize"):
        raise ValueError(f"{meta_path.parent}: trained with VecNormalize but its statistics "
                         f"({normalizer_path(model_path).name}) are missing")
    overrides = None
    if spec.privileged_critic:  # the policy class and the Dict space from the spec, never unpickled
        from .privileged import observation_space, policy_class

        overrides = {"policy_class": policy_class(spec.algorithm), "observation_space": observation_space(spec)}
    model = load_model(cls, model_path, meta, overrides=overrides)
    space = model.observation_space
    want = (sum(int(s.shape[0]) for s in space.spaces.values()),) if spec.privileged_critic else tuple(space.shape)
    if normalizer is not None and tuple(np.shape(normalizer.obs_rms.mean)) != want:
        raise ValueError(f"{norm_path}: statistics of {np.shape(normalizer.obs_rms.mean)} observations, "
                         f"the model takes {want}")
    return model, spec, normalizer, meta


def convert_pickled_run(folder: str | Path) -> list[Path]:
    """Write the ``.npz`` of every pickled normaliser of a run you trust (its
    ``*vecnormalize*.pkl``, checkpoints included); returns the files written. The pickles
    stay (delete them once the run loads without ``allow_pickle``). An RL Zoo run folder:
    :func:`agents.sb3.zoo_runs.convert_zoo_run`."""
    from . import zoo_runs

    if zoo_runs.is_zoo_path(folder):
        return zoo_runs.convert_zoo_run(folder)
    folder = Path(folder)
    written = []
    for pkl in sorted([*folder.glob("*vecnormalize*.pkl"), *folder.glob("checkpoints/*vecnormalize*.pkl")]):
        norm = load_pickled_normalizer(pkl)
        if pkl.parent.name == "checkpoints":
            dest = normalizer_path(pkl.with_name(pkl.stem.replace("model_vecnormalize_", "model_", 1) + ".zip"))
        else:
            dest = pkl.with_suffix(".npz")
        save_normalizer(normalizer_state(norm), dest)
        written.append(dest)
    return written


def sb3_factory(path: str | Path, name: str | None = None) -> Callable[[Any], AgentPolicy]:
    """The factory behind ``sb3:PATH``: ``factory(env) -> AgentPolicy``, with
    ``factory.env_config`` (what the agent needs of the evaluation env). An RL Zoo run
    folder (or a zip in it) loads through :func:`agents.sb3.zoo_runs.zoo_factory`."""
    from . import zoo_runs

    if zoo_runs.is_zoo_path(path):
        return zoo_runs.zoo_factory(path, name=name)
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
    if not (isinstance(name, str) and len(name) <= 200 and _NAME.fullmatch(name) and ".." not in name):
        shown = repr(name[:80] + ("…" if len(name) > 80 else "")) if isinstance(name, str) else repr(name)
        raise KeyError(f"agent name {shown}: NAME or FOLDER/NAME (letters, digits, '-', '_', '.'); "
                       f"shipped: {', '.join(shipped_names())}")
    path = shipped_dir() / f"{name}.json"
    if not path.is_file() or name not in shipped_names():
        raise KeyError(f"no shipped agent {name!r}; shipped: {', '.join(shipped_names()) or 'none'}")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    kind = data.get("kind") if isinstance(data, dict) else None
    if kind == "sb3":
        run = data.get("run")
        if not (isinstance(run, str) and run and ".." not in run and "/" not in run and "\\" not in run):
            raise ValueError(f"{path}: key 'run' must name a folder beside it, got {run!r}")
        return sb3_factory(shipped_dir() / run, name=f"agent:{name}")
    if kind == "structured":
        policy, params = data.get("policy"), data.get("params")
        module, _, cls_name = policy.partition(":") if isinstance(policy, str) else ("", "", "")
        if not (module.startswith(("agents.", "baselines.")) and cls_name.isidentifier()):
            raise ValueError(f"{path}: key 'policy' must be 'agents.MODULE:CLASS' or "
                             f"'baselines.MODULE:CLASS', got {policy!r}")
        if not isinstance(params, dict):
            raise ValueError(f"{path}: key 'params' must be an object, got {type(params).__name__}")
        try:
            mod = importlib.import_module(POLICY_MODULE_ALIASES.get(module, module))
            cls = getattr(mod, cls_name)
        except (ImportError, AttributeError) as exc:
            raise ValueError(f"{path}: key 'policy' {policy!r}: {exc}") from None
        check = getattr(mod, "validate_params", None)
        if callable(check):
            try:
                check(params)
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{path}: key 'params': {exc}") from None

        def factory(env):
            return cls.from_env(env, params)

        factory.env_config = dict(data.get("env_config") or {})
        return factory
    raise ValueError(f"{path}: unknown agent kind {kind!r} (expected 'sb3' or 'structured')")


def policy_factory(name: str) -> Callable[[Any], Any]:
    """Any policy name but ``rllib:RUN`` (scripted, ``sb3:``, ``agent:``, form names over
    them; the grammar of :mod:`mr_isolation_env.policy_names`): the bases of action forms."""
    from baselines.forms import form_factory, is_form_name
    from baselines.registry import policy_factory as scripted

    if is_form_name(name):
        return form_factory(name, policy_factory)
    prefix, sep, arg = name.partition(":") if isinstance(name, str) else ("", "", "")
    if sep and prefix in ("sb3", "agent") and arg:
        return factory(prefix, arg)
    return scripted(name)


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
