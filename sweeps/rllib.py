"""RLlib PPO on the native vector env, and its agents as policies of the harness (``rllib:RUN``).

:func:`train_rllib` trains PPO (RLlib's new API stack, torch) on
:class:`~mr_isolation_env.envs.vector_env.MRBaseIsolationVectorEnv` — each env runner
steps ``num_envs_per_env_runner`` lanes in one compiled call
(``gym_env_vectorize_mode="vector_entry_point"``) — and writes the run folder

* ``rllib.json`` — the env config, the hyper-parameters used (sections of
  ``AlgorithmConfig``), seed, iterations, env steps, wall time, the mean episode returns;
* ``checkpoint/`` — ``Algorithm.save_to_path`` (restore with ``Algorithm.from_checkpoint``);
  the policy is its RLModule, ``checkpoint/learner_group/learner/rl_module/default_policy``.

**Registration in every process.** ``gymnasium.register`` is per process, so
``config.environment("MRBaseIsolation-v0")`` fails in RLlib's remote env runners
(``NameNotFound``). :func:`register_rllib_env` registers an env *creator*
(:func:`rllib_env_creator`) under that name in Ray's registry (kept by the cluster, looked
up by every worker); :func:`ppo_config` calls it. RLlib's ``SingleAgentEnvRunner.make_env``
registers it with gymnasium as the ``vector_entry_point`` (``env_config | {"num_envs": N}``)
and calls ``gym.make_vec(..., vectorization_mode="vector_entry_point")``: the runner's env
is the native vector env (``env_runner.env.unwrapped``), never a ``SyncVectorEnv`` of singles.

**What the env runner is served** (the speed of RLlib's sampling is Python per lane-step,
so the creator keeps that work out of it, as ``agents.sb3.vec_env.SB3VecEnv`` does for SB3):

* the uncontrolled runs of the whole training pool are simulated up front
  (``warm_normalisers``), not lazily inside the first samples (2–3 s of 16 lanes' first reset);
* the policy acts in RLlib's normalised box [-1, 1]; one batched NumPy call maps all lanes
  to the commands, v = clip((a + 1)/2, 0, 1) — the map RLlib's ``normalize_actions``
  connector applies, but that one unsquashes lane by lane (``normalize_actions`` and
  ``clip_actions`` are off, since the env does it);
* the info dict reaches RLlib only at steps where an episode ends (``J``, ``peaks``,
  ``record``, ``terminated``…, :class:`EpisodeEndInfos`): RLlib turns every step's dict into
  one dict per lane and stores it in the episodes, and a remote runner pickles them all
  (leaving them out took a remote runner's 4 096-step iteration from 1.65 s to 0.99 s here);
* the env runners' modules stay in eval mode (:func:`ppo_config`'s callbacks), where RLlib's
  ``forward_exploration`` would switch them to eval and back to train at every step.

:func:`rllib_factory` (the policy name ``rllib:RUN``, RUN a run folder) turns the RLModule
into a harness policy: the observation fields it was trained on are picked out of the
evaluation env's observation, the deterministic action (the Gaussian's mean) is mapped from
RLlib's normalised [-1, 1] to the command range [0, 1] and clipped, as the env RLlib
trained on does (``normalize_actions`` in ``rllib.json``) — so ``evaluate`` scores it as
RLlib acts.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
from gymnasium.vector import VectorWrapper

from mr_isolation_env.atomic import write_text_atomic

#: the name RLlib's env runners look the creator up by (the package's gymnasium id)
ENV_NAME = "MRBaseIsolation-v0"
META = "rllib.json"
HYPERPARAMS = Path(__file__).resolve().parent / "hyperparams" / "rllib_ppo.yml"
#: training env config of the shipped hyper-parameters: out of sample, as agents.sb3.train
DEFAULT_ENV_CONFIG: dict[str, Any] = {"suite": "out-of-sample-train"}


def _creator(ctx: Mapping[str, Any]):
    """The bare env of a creator context: the vector env when RLlib asks for ``num_envs``
    lanes, else one env (:func:`rllib_env_creator` wraps it for RLlib)."""
    from mr_isolation_env.envs.env import MRBaseIsolationEnv
    from mr_isolation_env.envs.vector_env import MRBaseIsolationVectorEnv

    cfg = {k: v for k, v in dict(ctx).items() if k != "num_envs"}
    if "num_envs" in ctx:
        return MRBaseIsolationVectorEnv(num_envs=int(ctx["num_envs"]), config=cfg)
    return MRBaseIsolationEnv(cfg)


def _to_commands(a: np.ndarray) -> np.ndarray:
    """RLlib's normalised action a ∈ [-1, 1] (any shape) → commands v = clip((a + 1)/2, 0, 1)
    (float64, the dampers' command range [0, 1]); the map ``RLlibPolicy.act`` applies."""
    v = np.add(a, 1.0, dtype=np.float64)
    v *= 0.5
    return np.clip(v, 0.0, 1.0, out=v)


def _normalised_box(space):
    """The action box RLlib's module acts in: [-1, 1] of ``space``'s shape (float32)."""
    from gymnasium.spaces import Box

    return Box(-1.0, 1.0, space.shape, np.float32)


class EpisodeEndInfos(VectorWrapper):
    """The vector env's info at steps where some lane's episode ends (its ``J``, ``peaks``,
    ``record``, ``terminated`` …, every lane's keys as the env gives them), ``{}`` at the
    other steps; the reset info as it is (module docstring: why)."""

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.env.step(actions)
        return obs, reward, terminated, truncated, (info if terminated.any() or truncated.any()
                                                    else {})


def rllib_env_creator(ctx: Mapping[str, Any]):
    """The creator RLlib's env runners call (registered as ``MRBaseIsolation-v0``).

    With ``num_envs`` in ``ctx`` (RLlib's ``vector_entry_point``): the native vector env, its
    normalisers warmed, actions in [-1, 1] mapped to the commands in one call for all lanes
    (``gymnasium.wrappers.vector.TransformAction``), infos at episode ends only
    (:class:`EpisodeEndInfos`). Without: the single env with the same action map
    (``gym_env_vectorize_mode="sync"``). Module docstring: why."""
    import gymnasium as gym

    from mr_isolation_env.envs.vector_env import MRBaseIsolationVectorEnv

    env = _creator(ctx)
    box = _normalised_box(env.single_action_space if isinstance(env, MRBaseIsolationVectorEnv)
                          else env.action_space)
    if not isinstance(env, MRBaseIsolationVectorEnv):
        return gym.wrappers.TransformAction(env, _to_commands, box)
    env.warm_normalisers()
    env = gym.wrappers.vector.TransformAction(env, _to_commands, single_action_space=box)
    return EpisodeEndInfos(env)


def _eval_mode(runner: Any) -> None:
    """Leave an env runner's (inference-only) RLModule in eval mode."""
    if getattr(runner, "module", None) is not None:
        runner.module.eval()


def _env_runner_modules_in_eval_mode(algorithm: Any = None, env_runner_group: Any = None,
                                     **_: Any) -> None:
    """``on_algorithm_init`` / ``on_env_runners_recreated``: RLlib's ``forward_exploration``
    switches a module in train mode to eval mode and back at every step (a walk over all its
    torch submodules, twice); the env runners' modules only ever infer, so they stay in eval."""
    group = env_runner_group if env_runner_group is not None else algorithm.env_runner_group
    if group is not None:
        group.foreach_env_runner(_eval_mode, local_env_runner=True)


def register_rllib_env() -> None:
    """Register :func:`rllib_env_creator` as ``MRBaseIsolation-v0`` in Ray's registry (all workers)."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    from ray.tune.registry import register_env

    register_env(ENV_NAME, rllib_env_creator)


def load_rllib_hyperparams(source: str | Path | Mapping[str, Any] | None = None) -> dict[str, dict]:
    """Sections ``{method: kwargs}`` of ``AlgorithmConfig`` (``training``, ``env_runners``,
    ``rl_module``, …) from a YAML file, a dict, or None (the shipped :data:`HYPERPARAMS`)."""
    if isinstance(source, Mapping):
        data = dict(source)
        where = "hyperparams"
    else:
        import yaml

        path = Path(source) if source is not None else HYPERPARAMS
        if not path.is_file():
            raise ValueError(f"no RLlib hyper-parameter file at {path}")
        data = yaml.safe_load(path.read_text()) or {}
        where = str(path)
    from ray.rllib.algorithms.ppo import PPOConfig

    for section, kwargs in data.items():
        if section in ("environment", "api_stack") or not callable(getattr(PPOConfig, section, None)):
            raise ValueError(f"{where}: {section!r} is no AlgorithmConfig section this entry sets "
                             "(use training, env_runners, rl_module, learners, debugging, …)")
        if not isinstance(kwargs, Mapping):
            raise ValueError(f"{where}: section {section!r} must map argument names to values")
    return {k: dict(v) for k, v in data.items()}


def ppo_config(env_config: Mapping[str, Any] | None = None,
               hyperparams: str | Path | Mapping[str, Any] | None = None, seed: int = 0):
    """The ``PPOConfig``: the vector env by its registered creator (actions mapped from
    [-1, 1] by the env, so RLlib's per-lane ``normalize_actions`` / ``clip_actions`` are off),
    the env runners' modules in eval mode (callbacks ``on_algorithm_init`` and
    ``on_env_runners_recreated``; a ``callbacks`` section of ``hyperparams`` replaces them),
    then the sections of ``hyperparams`` (see :func:`load_rllib_hyperparams`), torch, ``seed``."""
    from ray.rllib.algorithms.ppo import PPOConfig

    register_rllib_env()
    cfg = (PPOConfig().environment(ENV_NAME, env_config=dict(DEFAULT_ENV_CONFIG if env_config is None
                                                              else env_config),
                                   normalize_actions=False, clip_actions=False)
           .framework("torch")
           .env_runners(gym_env_vectorize_mode="vector_entry_point")
           .callbacks(on_algorithm_init=_env_runner_modules_in_eval_mode,
                      on_env_runners_recreated=_env_runner_modules_in_eval_mode)
           .debugging(seed=int(seed)))
    for section, kwargs in load_rllib_hyperparams(hyperparams).items():
        cfg = getattr(cfg, section)(**kwargs)
    return cfg


@dataclass
class RLlibResult:
    """What :func:`train_rllib` produced (also in ``rllib.json``)."""

    folder: Path
    iterations: int
    env_steps: int
    wall_s: float
    returns: list[float | None] = field(default_factory=list)


def train_rllib(out: str | Path = "runs/rllib-ppo", iterations: int = 10,
                env_config: Mapping[str, Any] | None = None,
                hyperparams: str | Path | Mapping[str, Any] | None = None, seed: int = 0,
                address: str | None = None, torch_threads: int = 1) -> RLlibResult:
    """Train PPO for ``iterations`` (each: ``train_batch_size_per_learner`` env steps),
    save the run folder ``out`` (module docstring). Starts a local Ray (no dashboard)
    unless one runs or ``address`` / ``$RAY_ADDRESS`` names a cluster. ``torch_threads``:
    PyTorch's threads in this process, where the learner (and, with ``num_env_runners: 0``,
    the env runner) runs — 1 by default, as ``agents.sb3.train`` (a 64×64 MLP gains nothing
    from more, and loses much next to a busy core); Ray's workers run one thread each."""
    if not (isinstance(iterations, int) and iterations >= 1):
        raise ValueError(f"iterations must be a whole number ≥ 1, got {iterations!r}")
    if not (isinstance(torch_threads, int) and torch_threads >= 1):
        raise ValueError(f"torch_threads must be a whole number ≥ 1, got {torch_threads!r}")
    import ray
    import torch

    torch.set_num_threads(torch_threads)

    from .runner import init_ray

    env_cfg = dict(DEFAULT_ENV_CONFIG if env_config is None else env_config)
    from mr_isolation_env.envs.env import MRBaseIsolationEnv

    MRBaseIsolationEnv(env_cfg)  # a bad env config fails here, naming the key
    hp = load_rllib_hyperparams(hyperparams)
    started = init_ray(address)
    try:
        config = ppo_config(env_cfg, hp, seed)
        algo = config.build_algo()
        returns: list[float | None] = []
        steps = 0
        t0 = time.perf_counter()
        for _ in range(iterations):
            res = algo.train()
            runners = res.get("env_runners", {})
            ret = runners.get("episode_return_mean")
            returns.append(None if ret is None or not np.isfinite(ret) else float(ret))
            steps = int(res.get("num_env_steps_sampled_lifetime",
                                runners.get("num_env_steps_sampled_lifetime", steps)))
        wall = time.perf_counter() - t0
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        algo.save_to_path(str((out / "checkpoint").resolve()))
        algo.stop()
    finally:
        if started:
            ray.shutdown()
    meta = {"kind": "rllib", "algorithm": "PPO", "env_config": env_cfg, "hyperparams": hp,
            # the module acts in [-1, 1]; the served env maps it to commands (rllib_env_creator)
            "normalize_actions": True, "action_map": "commands = clip((a + 1) / 2, 0, 1)",
            "torch_threads": torch_threads,
            "seed": seed, "iterations": iterations, "env_steps": steps, "wall_s": round(wall, 2),
            "episode_return_mean": returns, "ray": ray.__version__}
    write_text_atomic(out / META, json.dumps(meta, indent=1, default=str))
    return RLlibResult(out, iterations, steps, round(wall, 2), returns)


def module_path(run: str | Path) -> Path:
    """The RLModule checkpoint of a run folder (or of a checkpoint folder)."""
    run = Path(run)
    for base in (run / "checkpoint", run):
        p = base / "learner_group" / "learner" / "rl_module" / "default_policy"
        if p.is_dir():
            return p
    raise ValueError(f"{run}: no RLlib checkpoint (expected checkpoint/learner_group/learner/"
                     "rl_module/default_policy, written by sweeps.rllib.train_rllib)")


class RLlibPolicy:
    """An RLlib RLModule as a policy over batches: ``act(obs (L, n)) -> commands (L, 16)``."""

    def __init__(self, module: Any, fields: tuple[str, ...], env, normalize_actions: bool = True,
                 name: str = "rllib") -> None:
        e = env.unwrapped if hasattr(env, "unwrapped") else env
        layout = e.observation_layout
        missing = [f for f in fields if f not in layout.fields]
        if missing:
            raise ValueError(f"{name}: the env's observation lacks {missing} (env: {layout.fields})")
        sl = layout.slices
        self._cols = np.concatenate([np.arange(sl[f].start, sl[f].stop) for f in fields])
        self.module, self.name, self.normalize_actions = module, name, normalize_actions
        self._dist = module.get_inference_action_dist_cls()

    def reset(self, n_lanes: int = 1) -> None:
        """Stateless (an MLP): nothing to reset."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        import torch

        from ray.rllib.core.columns import Columns

        single = np.ndim(obs) == 1
        x = np.atleast_2d(np.asarray(obs))[:, self._cols].astype(np.float32)
        with torch.no_grad():
            out = self.module.forward_inference({Columns.OBS: torch.from_numpy(x)})
            a = self._dist.from_logits(out[Columns.ACTION_DIST_INPUTS]).to_deterministic().sample()
        a = a.numpy().astype(float)
        if self.normalize_actions:  # RLlib's unsquash from [-1, 1] to the Box [0, 1]
            a = (a + 1.0) * 0.5
        v = np.clip(a, 0.0, 1.0)
        return v[0] if single else v

    __call__ = act


def rllib_factory(run: str | Path, name: str | None = None) -> Callable[[Any], RLlibPolicy]:
    """The factory behind ``rllib:RUN``: ``factory(env) -> RLlibPolicy``, with
    ``factory.env_config`` (the observation fields and sensors it was trained with)."""
    import torch

    from ray.rllib.core.rl_module.rl_module import RLModule

    run = Path(run)
    meta_path = run / META
    if not meta_path.is_file():
        raise ValueError(f"{run}: no {META} (the env config the agent was trained with; "
                         "written by sweeps.rllib.train_rllib)")
    meta = json.loads(meta_path.read_text())
    torch.set_num_threads(1)
    module = RLModule.from_checkpoint(str(module_path(run).resolve()))
    env_cfg = meta.get("env_config") or {}
    from mr_isolation_env.envs.env import default_config

    defaults = default_config()
    fields = tuple(env_cfg.get("observation", defaults["observation"]))
    normalize = bool(meta.get("normalize_actions", True))
    label = name or f"rllib:{run}"

    def factory(env) -> RLlibPolicy:
        return RLlibPolicy(module, fields, env, normalize, name=label)

    factory.env_config = {"observation": fields,
                          **{k: env_cfg.get(k, defaults[k]) for k in ("sensor_noise", "measurement_delay")}}
    return factory


def main(argv: list[str] | None = None) -> int:
    """``python -m sweeps.rllib --out runs/rllib-ppo --iterations 50 [--seed S] [--hyperparams F]``."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m sweeps.rllib", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="runs/rllib-ppo", help="run folder")
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hyperparams", default=None, help=f"YAML (default {HYPERPARAMS.name})")
    ap.add_argument("--suite", default=DEFAULT_ENV_CONFIG["suite"], help="training suite")
    ap.add_argument("--address", default=None, help="Ray cluster (default $RAY_ADDRESS, else local)")
    ap.add_argument("--torch-threads", type=int, default=1, help="PyTorch threads of the driver (learner)")
    a = ap.parse_args(argv)
    try:
        res = train_rllib(a.out, a.iterations, {"suite": a.suite}, a.hyperparams, a.seed, a.address,
                          torch_threads=a.torch_threads)
    except ValueError as exc:
        ap.error(str(exc))
    print(f"saved {res.folder} ({res.iterations} iterations, {res.env_steps} env steps in {res.wall_s} s); "
          f"evaluate with: mr-isolation evaluate --policies rllib:{res.folder},hierarchical")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
