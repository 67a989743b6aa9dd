"""RL Baselines3 Zoo run folders as ``sb3:`` agents: evaluated as the zoo trained them.

``rl_zoo3 train --algo ALGO --env MRBaseIsolation-v0 --gym-packages mr_isolation_env -f logs``
writes a run folder ``logs/ALGO/MRBaseIsolation-v0_N/`` holding the last model
``MRBaseIsolation-v0.zip``, ``best_model.zip`` (with ``--eval-freq``), checkpoints
``rl_model_K_steps.zip`` (with ``--save-freq``; ``rl_model_vecnormalize_K_steps.pkl``
beside them) and the subfolder ``MRBaseIsolation-v0/`` with ``config.yml`` (the
hyper-parameters), ``args.yml`` (the command line) and, when normalised,
``vecnormalize.pkl``. ``sb3:PATH`` accepts (:func:`find_run`):

* the run folder — its last model ``MRBaseIsolation-v0.zip`` (what ``rl_zoo3.enjoy`` loads
  by default; else ``best_model.zip``);
* the algorithm folder ``logs/ALGO`` when it holds one run (several: an error naming them);
* the subfolder ``MRBaseIsolation-v0/`` of a run (its run);
* a model zip inside the run folder (``best_model.zip``, a checkpoint).

The agent's view is rebuilt from the run's files: the env config of ``env_kwargs``
(``config.yml``'s, else ``args.yml``'s — the rule of rl_zoo3's ``ExperimentManager``) gives
the observation fields, ``sensor_noise`` and ``measurement_delay`` the evaluation env must
share; ``env_wrapper`` the map from the model's action to the env's commands; ``normalize``
whether the observation statistics are needed; ``args.yml``'s ``algo`` the class.

Actions. The zoo trains on ``gym.make``'s env, whose action space is the env's own
``Box(0, 1, (16,))``, wrapped by ``env_wrapper`` (the shipped ``agents/hyperparams``
YAMLs use ``RescaleAction(-1, 1)``). SB3's ``predict`` puts the action in the model's
action space — clipped there (PPO, A2C) or squashed by tanh and rescaled to it (SAC,
TD3) — so the model is loaded with that space (its bounds are checked against the zip),
and the wrappers' own ``action()`` (real Gymnasium wrappers on a stub env) map it to the
commands, clipped to [0, 1] as the env clips them. Wrappers that change the observation
(and ``frame_stack``, ``vec_env_wrapper``) are refused: their view cannot be rebuilt here.

Files are read without running code from them (docs/trust.md): the YAML with a
``SafeLoader`` that also builds ``!!python/object/apply:collections.OrderedDict`` and
``!!python/tuple`` (plain data that rl_zoo3's ``yaml.dump`` writes); any other tag is a
``ValueError`` naming the file and the tag; ``policy_kwargs`` / ``normalize`` strings by
:func:`agents.sb3.zoo.kwargs_expression`; the model zip by :func:`agents.sb3.safe_files.load_model`.
``vecnormalize.pkl`` is a pickle: refused unless ``allow_pickle`` (or
``MR_ISOLATION_ALLOW_PICKLE=1``); :func:`convert_zoo_run` (also behind
:func:`agents.sb3.loading.convert_pickled_run`) writes ``vecnormalize.npz`` beside it once.
As in ``rl_zoo3.enjoy --load-best``, ``best_model.zip`` is evaluated with the run's one
``vecnormalize`` (the statistics at the end of training: the zoo keeps no other).
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mr_isolation_env import ENV_ID

from .predict import Predictor
from .safe_files import (ALLOW_PICKLE_ENV, load_model, load_normalizer, load_pickled_normalizer,
                         normalizer_state, pickle_allowed, save_normalizer)
from .zoo import ALGORITHM_CLASSES, algorithm_class, kwargs_expression

#: rl_zoo3's algorithm names -> the spec's (agents.sb3.zoo.ALGORITHM_CLASSES)
ZOO_ALGOS = {zoo: spec for spec, (zoo, _) in ALGORITHM_CLASSES.items()}
LAST_MODEL = f"{ENV_ID}.zip"
#: action wrappers whose map is rebuilt (kwargs each takes), and wrappers that change nothing
#: the policy sees or does
ACTION_WRAPPERS = {"gymnasium.wrappers.RescaleAction": ("min_action", "max_action"),
                   "gymnasium.wrappers.ClipAction": ()}
NEUTRAL_WRAPPERS = ("gymnasium.wrappers.TimeLimit", "gymnasium.wrappers.RecordEpisodeStatistics",
                    "mr_isolation_env.envs.wrappers.EpisodeCriteriaOnTruncation")
#: the opt-in to unpickle a normaliser: the same variable as :mod:`agents.sb3.loading`'s
_CHECKPOINT = re.compile(r"rl_model_(\d+)_steps")
_RUN_NAME = re.compile(r".+-v\d+_\d+")


# -- YAML without unsafe tags ----------------------------------------------------------
class _Refused(Exception):
    pass


def read_yaml(path: Path) -> Any:
    """A zoo YAML file as plain data; ``ValueError`` naming the file (and a refused tag)."""
    import yaml

    class Loader(yaml.SafeLoader):
        pass

    def odict(loader, node):
        args = loader.construct_sequence(node, deep=True) if isinstance(node, yaml.SequenceNode) else None
        pairs = args[0] if args and len(args) == 1 else None
        if not (isinstance(pairs, list) and all(isinstance(p, list) and len(p) == 2 for p in pairs)):
            raise _Refused(f"tag {node.tag} with arguments other than one list of [key, value] pairs")
        return {k: v for k, v in pairs}

    def refuse(loader, node):
        raise _Refused(f"tag {node.tag} (only collections.OrderedDict and python/tuple are read; "
                       "other tags could run code)")

    Loader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", odict)
    Loader.add_constructor("tag:yaml.org,2002:python/tuple",
                           lambda loader, node: tuple(loader.construct_sequence(node, deep=True)))
    Loader.add_constructor(None, refuse)  # any tag without a constructor above or in SafeLoader
    try:
        return yaml.load(path.read_text(encoding="utf-8"), Loader=Loader)  # noqa: S506 - safe subclass
    except _Refused as exc:
        raise ValueError(f"{path}: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: unreadable ({exc})") from None
    except (yaml.YAMLError, RecursionError, TypeError) as exc:  # TypeError: an unhashable key
        raise ValueError(f"{path}: not valid YAML ({exc})") from None


# -- the run's files ---------------------------------------------------------------------
def _is_run(folder: Path) -> bool:
    """A zoo run folder: no agent.json, and a params subfolder, the last model or a run name."""
    if not folder.is_dir() or (folder / "agent.json").is_file():
        return False
    return ((folder / LAST_MODEL).is_file() or bool(_RUN_NAME.fullmatch(folder.name))
            or any((d / n).is_file() for d in folder.iterdir() if d.is_dir()
                   for n in ("config.yml", "args.yml")))


def _locate(path: Path) -> tuple[Path, Path | None] | None:
    """(run folder, model zip asked for or None) of ``path``, None if it is no zoo path."""
    if path.suffix == ".zip" or (not path.exists() and path.with_suffix(".zip").is_file()):
        zip_path = path.with_suffix(".zip")
        return (zip_path.parent, zip_path) if _is_run(zip_path.parent) else None
    if not path.is_dir() or (path / "agent.json").is_file():
        return None
    if _is_run(path):
        return path, None
    if any((path / n).is_file() for n in ("config.yml", "args.yml")) and _is_run(path.parent):
        return path.parent, None
    runs = sorted(d for d in path.iterdir() if _is_run(d))
    if len(runs) > 1:
        raise ValueError(f"{path}: holds {len(runs)} RL Zoo runs ({', '.join(d.name for d in runs)}); "
                         "name one of them")
    return (runs[0], None) if runs else None


def is_zoo_path(path: str | Path) -> bool:
    """True if ``path`` names an RL Zoo run (see module docstring), not one of ours."""
    if "\x00" in str(path):
        return False
    try:
        return _locate(Path(path)) is not None
    except OSError:
        return False


@dataclass(frozen=True)
class ZooRun:
    """What a zoo run folder says about its agent (see module docstring)."""

    folder: Path
    model: Path
    algorithm: str
    hyperparams: dict[str, Any]
    observation: tuple[str, ...]
    sensor_noise: float
    measurement_delay: int
    wrappers: tuple[tuple[str, dict[str, Any]], ...]
    normalize: bool
    normalizer: Path | None

    def env_config(self) -> dict[str, Any]:
        """What the evaluation env must share with training (as AgentSpec.env_config)."""
        return {"observation": self.observation, "sensor_noise": self.sensor_noise,
                "measurement_delay": self.measurement_delay}


def find_run(path: str | Path) -> ZooRun:
    """The zoo run behind ``path``; ``ValueError`` naming what is missing or unsupported."""
    located = _locate(Path(path))
    if located is None:
        raise ValueError(f"{path}: not an RL Zoo run folder (no {ENV_ID}/config.yml, {LAST_MODEL})")
    folder, model = located
    params = folder / ENV_ID
    if not params.is_dir():
        others = [d.name for d in folder.iterdir() if d.is_dir() and (d / "config.yml").is_file()]
        if others:
            raise ValueError(f"{folder}: an RL Zoo run of {others[0]!r}; only {ENV_ID} runs evaluate here")
        raise ValueError(f"{folder}: no subfolder {ENV_ID}/ (rl_zoo3 writes config.yml, args.yml "
                         "and vecnormalize.pkl there)")
    config_path, args_path = params / "config.yml", params / "args.yml"
    if not config_path.is_file():
        raise ValueError(f"{params}: no config.yml (the run's hyper-parameters, env_kwargs and "
                         "normalisation)")
    hp = _mapping(read_yaml(config_path), config_path)
    args = _mapping(read_yaml(args_path), args_path) if args_path.is_file() else {}
    env_id = args.get("env", ENV_ID)
    if env_id != ENV_ID:
        raise ValueError(f"{args_path}: env {env_id!r}; only {ENV_ID} runs evaluate here")
    algo = args.get("algo") if args_path.is_file() else folder.parent.name
    if algo not in ZOO_ALGOS:
        where = args_path if args_path.is_file() else f"{folder} (no args.yml; its folder name)"
        raise ValueError(f"{where}: algo {algo!r} is not one of {', '.join(ZOO_ALGOS)}")
    if model is None:
        model = next((folder / n for n in (LAST_MODEL, "best_model.zip") if (folder / n).is_file()), None)
        if model is None:
            raise ValueError(f"{folder}: no {LAST_MODEL} or best_model.zip (training not finished?)")
    elif not model.is_file():
        raise ValueError(f"no model zip {model}")
    env_kwargs = hp.get("env_kwargs") if hp.get("env_kwargs") is not None else args.get("env_kwargs")
    cfg = _env_config(env_kwargs or {}, config_path if "env_kwargs" in hp else args_path)
    for key in ("frame_stack", "vec_env_wrapper"):
        if hp.get(key):
            raise ValueError(f"{config_path}: {key} {hp[key]!r} is not supported here (the agent's view "
                             "could not be rebuilt)")
    norm = _normalize_flag(hp.get("normalize", False), config_path)
    return ZooRun(folder=folder, model=model, algorithm=ZOO_ALGOS[algo], hyperparams=hp,
                  observation=cfg["observation"], sensor_noise=cfg["sensor_noise"],
                  measurement_delay=cfg["measurement_delay"],
                  wrappers=_wrappers(hp.get("env_wrapper"), config_path),
                  normalize=norm, normalizer=_normalizer_file(folder, model) if norm else None)


def _mapping(data: Any, path: Path) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of keys, got {type(data).__name__}")
    return data


def _env_config(env_kwargs: Any, source: Path) -> dict[str, Any]:
    """The env config ``gym.make(ENV_ID, **env_kwargs)`` trained on (its checked fields)."""
    from mr_isolation_env.envs.env import default_config
    from mr_isolation_env.plant.observation import ObservationLayout

    if not isinstance(env_kwargs, dict):
        raise ValueError(f"{source}: env_kwargs must be a mapping, got {type(env_kwargs).__name__}")
    inner = env_kwargs.get("config") or {}
    if not isinstance(inner, dict):
        raise ValueError(f"{source}: env_kwargs.config must be a mapping, got {type(inner).__name__}")
    cfg = default_config()
    given = {**inner, **{k: v for k, v in env_kwargs.items() if k not in ("config", "render_mode")}}
    unknown = sorted(map(str, set(given) - set(cfg)))
    if unknown:
        raise ValueError(f"{source}: env_kwargs: unknown env config key(s) {unknown}")
    cfg.update(given)
    obs = cfg["observation"]
    obs = (obs,) if isinstance(obs, str) else obs
    try:
        cfg["observation"] = ObservationLayout(tuple(obs)).fields
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source}: env_kwargs observation: {exc}") from None
    return cfg


def _normalize_flag(value: Any, source: Path) -> bool:
    """Whether the observation is normalised (``normalize``: bool, dict or a dict string)."""
    if isinstance(value, str):
        value = kwargs_expression(value, f"{source}: normalize")
    if isinstance(value, dict):
        return bool(value.get("norm_obs", True))
    if not isinstance(value, bool):
        raise ValueError(f"{source}: normalize must be true/false or a dict, got {value!r}")
    return value


def _wrappers(value: Any, source: Path) -> tuple[tuple[str, dict[str, Any]], ...]:
    items = [] if value is None else value if isinstance(value, list) else [value]
    out = []
    for item in items:
        name, kwargs = (next(iter(item.items())) if isinstance(item, dict) and len(item) == 1
                        else (item, {}))
        kwargs = kwargs or {}
        if not isinstance(name, str):
            raise ValueError(f"{source}: env_wrapper entry {item!r} is not a wrapper name")
        if name in NEUTRAL_WRAPPERS:
            continue
        if name not in ACTION_WRAPPERS or not isinstance(kwargs, dict):
            raise ValueError(f"{source}: env_wrapper {name!r} is not supported (known: "
                             f"{', '.join([*ACTION_WRAPPERS, *NEUTRAL_WRAPPERS])})")
        bad = sorted(set(kwargs) - set(ACTION_WRAPPERS[name]))
        if bad:
            raise ValueError(f"{source}: env_wrapper {name}: unknown argument(s) {bad}")
        out.append((name, dict(kwargs)))
    return tuple(out)


def _normalizer_file(folder: Path, model: Path) -> Path:
    """The run's normaliser file (a checkpoint's own, else the run's; .npz before .pkl)."""
    m = _CHECKPOINT.fullmatch(model.stem)
    stems = [folder / f"rl_model_vecnormalize_{m.group(1)}_steps"] if m else []
    stems.append(folder / ENV_ID / "vecnormalize")
    for stem in stems:
        for suffix in (".npz", ".pkl"):
            if stem.with_suffix(suffix).is_file():
                return stem.with_suffix(suffix)
    raise ValueError(f"{folder}: config.yml has normalize on, but {folder / ENV_ID / 'vecnormalize.pkl'} "
                     "(the observation statistics) is missing")


# -- loading -------------------------------------------------------------------------------
def _load_pickled(path: Path) -> Any:
    """An opted-in ``vecnormalize.pkl`` (frozen), with a warning: unpickling runs code."""
    return load_pickled_normalizer(path, "an RL Zoo normaliser")


def action_chain(wrappers: tuple[tuple[str, dict[str, Any]], ...], n_obs: int) -> list[Any]:
    """The zoo's action wrappers on a stub of the env's spaces, outermost last."""
    import gymnasium as gym
    from gymnasium import spaces, wrappers as gw

    from mr_isolation_env.plant.observation import OBS_BOUND

    class Stub(gym.Env):
        action_space = spaces.Box(0.0, 1.0, (16,), np.float32)
        observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (n_obs,), np.float32)

    env, chain = Stub(), []
    for name, kwargs in wrappers:
        try:
            with warnings.catch_warnings():  # float64 bounds cast to the Box's float32, as in training
                warnings.simplefilter("ignore", UserWarning)
                env = getattr(gw, name.rpartition(".")[2])(env, **kwargs)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"env_wrapper {name} {kwargs}: {exc}") from None
        chain.append(env)
    return chain or [env]


def _space_bounds(zip_path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """The model's action bounds as its zip's plain JSON states them (None if absent)."""
    import json
    import zipfile

    try:
        with zipfile.ZipFile(zip_path) as archive:
            entry = json.loads(archive.read("data").decode("utf-8")).get("action_space", {})
        return tuple(np.array(entry[k].strip("[]").split(), dtype=float) for k in ("low", "high"))
    except Exception:  # noqa: BLE001 - load_model reports a bad zip with its own message
        return None


def load_zoo_run(path: str | Path, allow_pickle: bool | None = None) -> tuple[Any, ZooRun, Any, list[Any]]:
    """(model, run, normaliser or None, action wrapper chain) of a zoo run; ``ValueError``
    naming the file on any defect. Never unpickles unless ``allow_pickle`` (default: the
    environment variable ``MR_ISOLATION_ALLOW_PICKLE=1``)."""
    run = find_run(path)
    cls = algorithm_class(run.algorithm)
    policy = run.hyperparams.get("policy", "MlpPolicy")
    if policy not in getattr(cls, "policy_aliases", {}):
        raise ValueError(f"{run.folder / ENV_ID / 'config.yml'}: policy {policy!r} is not one of "
                         f"{cls.__name__}'s: {', '.join(cls.policy_aliases)}")
    normalizer = None
    if run.normalizer is not None and run.normalizer.suffix == ".npz":
        normalizer = load_normalizer(run.normalizer)
    elif run.normalizer is not None:
        allowed = pickle_allowed(allow_pickle)
        if not allowed:
            raise ValueError(f"{run.normalizer}: RL Zoo saves the observation statistics pickled; "
                             "unpickling can run code from the file, so it is refused. If you trust "
                             f"the run, set {ALLOW_PICKLE_ENV}=1 (or allow_pickle=True), or convert it "
                             "once: python -c \"from agents.sb3.loading import convert_pickled_run; "
                             f"convert_pickled_run('{run.folder}')\" (writes vecnormalize.npz beside it)")
        normalizer = _load_pickled(run.normalizer)
    from mr_isolation_env.plant.observation import ObservationLayout

    n_obs = ObservationLayout(run.observation).size
    chain = action_chain(run.wrappers, n_obs)
    space = chain[-1].action_space
    bounds = _space_bounds(run.model)
    if bounds is not None and not (bounds[0].shape == space.low.shape and np.allclose(bounds[0], space.low)
                                   and np.allclose(bounds[1], space.high)):
        raise ValueError(f"{run.model}: the model acts in [{bounds[0].min()}, {bounds[1].max()}], the "
                         f"env_wrapper of config.yml gives [{space.low.min()}, {space.high.max()}]")
    overrides: dict[str, Any] = {"action_space": space}
    if run.algorithm in ("sac", "td3"):
        overrides["buffer_size"] = 1  # no replay buffer is needed to act (as rl_zoo3.enjoy)
    model = load_model(cls, run.model, {"hyperparams": run.hyperparams}, overrides=overrides)
    if tuple(model.observation_space.shape) != (n_obs,):
        raise ValueError(f"{run.model}: the model takes observations of shape "
                         f"{tuple(model.observation_space.shape)}, env_kwargs' observation "
                         f"{run.observation} gives ({n_obs},)")
    if normalizer is not None and tuple(np.shape(normalizer.obs_rms.mean)) != (n_obs,):
        raise ValueError(f"{run.normalizer}: statistics of {np.shape(normalizer.obs_rms.mean)} "
                         f"observations, the model takes ({n_obs},)")
    return model, run, normalizer, chain


class ZooPolicy:
    """A zoo-trained agent as a policy over batches: ``reset(n_lanes)``, ``act(obs)`` -> the
    16 commands in [0, 1]: its fields of the env's observation, the run's normaliser,
    ``model.predict`` (deterministic; recurrent state per lane), the zoo's action wrappers."""

    def __init__(self, model: Any, run: ZooRun, env, normalizer: Any, chain: list[Any],
                 name: str = "zoo", torch_threads: int = 1) -> None:
        from mr_isolation_env.plant.observation import ObservationLayout

        e = env.unwrapped if hasattr(env, "unwrapped") else env
        self.model, self.run, self.normalizer, self.name = model, run, normalizer, name
        self.torch_threads = torch_threads
        layout = e.observation_layout
        missing = [f for f in run.observation if f not in layout.fields]
        if missing:
            raise ValueError(f"{name}: the env's observation lacks the agent's field(s) {missing}")
        for key in ("sensor_noise", "measurement_delay"):
            if e.config.get(key) != getattr(run, key):
                raise ValueError(f"{name}: trained with {key}={getattr(run, key)!r}, the env has "
                                 f"{key}={e.config.get(key)!r}")
        own = ObservationLayout(run.observation).slices
        self._take = np.empty(ObservationLayout(run.observation).size, dtype=np.intp)
        for f in run.observation:
            self._take[own[f]] = np.arange(layout.slices[f].start, layout.slices[f].stop)
        self._actions = [w for w in reversed(chain) if hasattr(w, "action") and callable(w.action)]
        self._predict = Predictor(model, torch_threads)
        self.reset(1)

    def reset(self, n_lanes: int = 1) -> None:
        self._predict.reset(n_lanes)

    def observe(self, obs: np.ndarray) -> np.ndarray:
        """The model's (normalised) observation of env observations (L, n_env)."""
        x = np.atleast_2d(np.asarray(obs, dtype=np.float32))[:, self._take]
        return x if self.normalizer is None else np.asarray(self.normalizer.normalize_obs(x), np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        single = np.ndim(obs) == 1
        x = self.observe(obs)
        if x.shape[0] != self._predict.start.shape[0]:
            self.reset(x.shape[0])
        a = self._predict(x).reshape(-1, 16)
        for wrapper in self._actions:
            a = wrapper.action(a)
        v = np.clip(np.asarray(a, dtype=float), 0.0, 1.0)
        return v[0] if single else v

    __call__ = act


def zoo_factory(path: str | Path, name: str | None = None,
                allow_pickle: bool | None = None) -> Callable[[Any], ZooPolicy]:
    """The factory behind ``sb3:ZOO_RUN``: ``factory(env) -> ZooPolicy``, with
    ``factory.env_config`` (what the agent needs of the evaluation env)."""
    model, run, normalizer, chain = load_zoo_run(path, allow_pickle)
    label = name or f"sb3:{path}"

    def factory(env) -> ZooPolicy:
        return ZooPolicy(model, run, env, normalizer, chain, name=label)

    factory.env_config = run.env_config()
    factory.run = run
    return factory


def convert_zoo_run(path: str | Path) -> list[Path]:
    """Write ``vecnormalize.npz`` beside every pickled normaliser of a zoo run you trust
    (``MRBaseIsolation-v0/vecnormalize.pkl``, checkpoints' ``rl_model_vecnormalize_K_steps.pkl``);
    returns the files written. The pickles stay (rl_zoo3 reads them)."""
    located = _locate(Path(path))
    if located is None:
        raise ValueError(f"{path}: not an RL Zoo run folder")
    folder = located[0]
    written = []
    pickles = [*folder.glob("rl_model_vecnormalize_*_steps.pkl"), *folder.glob(f"{ENV_ID}/vecnormalize.pkl")]
    for pkl in sorted(pickles):
        dest = pkl.with_suffix(".npz")
        save_normalizer(normalizer_state(_load_pickled(pkl)), dest)
        written.append(dest)
    return written
