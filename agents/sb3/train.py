"""Train Stable-Baselines3 agents on the native batched env, out of sample by default.

``train(AgentSpec(...), timesteps, out="runs/ppo")`` writes the run folder

* ``agent.json`` — the spec (env, observation, action form), algorithm, hyper-parameters
  (the RL Zoo YAML section used), seed, steps, wall time, throughput, the validation
  learning curve and the best validation score: everything :mod:`agents.sb3.loading` needs;
* ``best_model.zip`` (+ ``best_vecnormalize.npz``) — the model with the best validation
  score, ``model.zip`` (+ ``vecnormalize.npz``) — the last one (the normaliser's
  statistics as plain arrays, :mod:`agents.sb3.safe_files`: loading never unpickles);
* ``checkpoints/`` and ``tb/`` (TensorBoard logs, the validation J1–J9 under ``val/``).

An agent over a base law (a form with the neutral a = 0: residual, gains, modulate) starts
at that law exactly: its action-mean layer is zeroed (:mod:`.neutral_start`;
``agent.json``'s ``neutral_start``).

``agent.json`` is written when the run starts (``"status": "running"``) and updated at
every checkpoint and at the end (``"done"``). Every ``checkpoint_freq`` steps (default
50 000) the last model is saved (``model.zip`` + ``vecnormalize.npz``, and a copy in
``checkpoints/model_N_steps.zip``), so a killed run loses at most that much. Ctrl-C
(``KeyboardInterrupt``) saves the last model, marks ``agent.json`` ``"interrupted"`` and
raises :class:`TrainingInterrupted` (a ``KeyboardInterrupt`` carrying the
:class:`TrainResult`); ``mr-isolation train`` then prints where the models are and exits
with code 130. What is left loads with ``sb3:RUN``. ``time_limit_s`` (``mr-isolation train
--time-limit SECONDS``) stops the run the same way from inside, at the first step past
the limit (no signal needed, so a background job stops too): the last model is saved,
``agent.json`` says ``"interrupted"`` with ``"stopped_by": "time limit"``, and
:func:`train` returns normally (the final validation and the saves come after the limit).

SB3 collects whole rollouts: PPO/A2C/recurrent PPO ``n_steps × n_envs`` agent steps per
update, SAC/TD3 ``train_freq × n_envs``. A ``timesteps`` that is not a multiple is rounded
up to the next whole rollout (:func:`rollout_rounded`; the progress bar's total and
``agent.json``'s ``timesteps`` agree with what runs; ``requested_timesteps`` keeps the
number asked); ``log`` says so.

Training draws episodes from the spec's suites (default ``out-of-sample-train``: no
record of the benchmark's stations or events); the validation callback evaluates the
current deterministic policy on ``val_suite`` (default ``out-of-sample-val``), both
orientations, every ``eval_freq`` steps and scores it by the spec's objective weights
(Σ_j w_j · mean J_j, lower is better). The benchmark's seven records are never used.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mr_isolation_env.atomic import write_atomic_with, write_text_atomic
from mr_isolation_env.criteria.indices import J_NAMES

from ..spec import AgentSpec
from .safe_files import normalizer_from_state, normalizer_path, normalizer_state, save_normalizer
from .neutral_penalty import apply_neutral_penalty, check_neutral_penalty
from .neutral_start import start_at_neutral
from .zoo import algorithm_class, kwargs_expression, load_hyperparams, split_hyperparams

#: default steps between checkpoints of the last model: 4 s (voltage action, docs/training.md's
#: throughput) to 1.5 min (the shipped residual runs, ~540 agent steps/s) of PPO here; a
#: checkpoint (two saves of a 64×64 MLP and its normaliser) takes ~10 ms
CHECKPOINT_FREQ = 50_000


@dataclass
class TrainResult:
    """What a run produced (also in ``agent.json``): ``env_steps_per_s`` and
    ``env_time_share`` are of the training proper (validation time excluded); ``status``
    ``"done"`` or ``"interrupted"`` (Ctrl-C, see :class:`TrainingInterrupted`)."""

    folder: Path
    timesteps: int
    wall_s: float
    env_steps_per_s: float
    env_time_share: float
    best_score: float | None
    curve: list[dict[str, Any]] = field(default_factory=list)
    status: str = "done"

    def models(self) -> dict[str, Path]:
        """The model files the run left: ``{"best": …, "last": …}`` (those that exist)."""
        found = {"best": self.folder / "best_model.zip", "last": self.folder / "model.zip"}
        return {k: v for k, v in found.items() if v.is_file()}


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`train`, after the last model was saved; ``.result`` says what
    the run left (``status == "interrupted"``)."""

    def __init__(self, result: TrainResult) -> None:
        super().__init__(f"training interrupted at {result.timesteps} steps; saved in {result.folder}")
        self.result = result


def objective_weights(spec: AgentSpec) -> np.ndarray:
    from mr_isolation_env.envs.env import DEFAULT_REWARD_WEIGHTS

    w = spec.reward_weights or DEFAULT_REWARD_WEIGHTS
    return np.array([float(w.get(j, 0.0)) for j in J_NAMES])


def validation_scores(policy_factory, spec: AgentSpec, suite: str, records=None) -> dict[str, float]:
    """Mean J1–J9 of a policy over ``suite`` (both orientations) and its score Σ w_j J_j."""
    from mr_isolation_env.evaluation.harness import evaluate

    df = evaluate({"agent": policy_factory}, suite=suite, records=records)
    means = df[list(J_NAMES)].mean()
    out = {j: float(means[j]) for j in J_NAMES}
    out["score"] = float(objective_weights(spec) @ means.to_numpy())
    return out


def _save_zip(model, tmp: str) -> None:
    """SB3 appends ``.zip`` to names without it; save there, then move onto ``tmp``."""
    model.save(tmp + ".zip")
    os.replace(tmp + ".zip", tmp)


def save_model(model, path: Path, norm_state: dict | None) -> None:
    """``path`` (a model zip) and its normaliser (:func:`agents.sb3.safe_files.normalizer_path`),
    both atomically; the normaliser first, so a model file never lacks its statistics."""
    if norm_state is not None:
        save_normalizer(norm_state, normalizer_path(path))
    write_atomic_with(path, lambda tmp: _save_zip(model, tmp))


def _norm_state(model) -> dict | None:
    norm = model.get_vec_normalize_env()
    return normalizer_state(norm) if norm is not None else None


def _callbacks(spec: AgentSpec, out: Path, eval_freq: int, checkpoint_freq: int, n_envs: int,
               curve: list, best: dict, timing: dict, verbose: int, on_checkpoint,
               validate_at_start: bool = False):
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    from .loading import AgentPolicy

    class Validation(BaseCallback):
        """Validation J every ``eval_freq`` steps; keeps the best model by the J score."""

        def __init__(self) -> None:
            super().__init__(verbose)
            self._next = eval_freq

        def _evaluate(self) -> None:
            state = _norm_state(self.model)  # a frozen copy of the statistics
            stats = normalizer_from_state(state) if state is not None else None

            def make(env, model=self.model):
                return AgentPolicy(model, spec, env, stats, name="validation")

            make.env_config = spec.env_config(training=False)
            t0 = time.perf_counter()
            # wall time (s) since training began, earlier validations included (wall_s) and
            # excluded (train_s): the score per hour of wall time (issue 27)
            elapsed = t0 - timing.get("start", t0)
            clock = {"wall_s": round(elapsed, 2), "train_s": round(elapsed - timing["validation_s"], 2)}
            scores = validation_scores(make, spec, spec.val_suite, spec.val_records)
            timing["validation_s"] += time.perf_counter() - t0
            entry = {"timesteps": int(self.num_timesteps), **clock, **scores}
            curve.append(entry)
            for j in (*J_NAMES, "score"):
                self.logger.record(f"val/{j}", scores[j])
            if best.get("score") is None or scores["score"] < best["score"]:
                best.update(entry)
                save_model(self.model, out / "best_model.zip", state)

        def _on_training_start(self) -> None:
            if validate_at_start and spec.val_suite:  # the agent's start, before any update
                self._evaluate()

        def _on_step(self) -> bool:
            if spec.val_suite and self.num_timesteps >= self._next:
                self._next += eval_freq
                self._evaluate()
            return True

        def _on_training_end(self) -> None:
            if spec.val_suite and (not curve or curve[-1]["timesteps"] != self.num_timesteps):
                self._evaluate()

    class Checkpoint(BaseCallback):
        """Every ``checkpoint_freq`` steps: the last model (``model.zip`` + normaliser), a
        copy in ``checkpoints/``, and ``agent.json`` updated."""

        def __init__(self) -> None:
            super().__init__(verbose)
            self._next = checkpoint_freq

        def _on_step(self) -> bool:
            if self.num_timesteps >= self._next:
                self._next += checkpoint_freq
                n = int(self.num_timesteps)
                state = _norm_state(self.model)
                (out / "checkpoints").mkdir(exist_ok=True)
                save_model(self.model, out / "checkpoints" / f"model_{n}_steps.zip", state)
                save_model(self.model, out / "model.zip", state)
                on_checkpoint(n)
            return True

    cbs = [Validation()]
    if checkpoint_freq > 0:
        cbs.append(Checkpoint())
    return CallbackList(cbs)


def rollout_rounded(model, total: int) -> int:
    """``total`` agent steps rounded up to what ``model.learn`` runs: a whole number of
    rollouts (on-policy: ``n_steps × n_envs``; off-policy with a step ``train_freq``:
    ``train_freq × n_envs``; a train_freq in episodes: unchanged)."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
    from stable_baselines3.common.type_aliases import TrainFrequencyUnit

    chunk = 1
    if isinstance(model, OnPolicyAlgorithm):
        chunk = int(model.n_steps) * int(model.n_envs)
    elif isinstance(model, OffPolicyAlgorithm) and model.train_freq.unit == TrainFrequencyUnit.STEP:
        chunk = int(model.train_freq.frequency) * int(model.n_envs)
    return -(-int(total) // chunk) * chunk


def _time_limit_callback(limit_s: float, t0: float, flag: dict):
    from stable_baselines3.common.callbacks import BaseCallback

    class TimeLimit(BaseCallback):
        """Stop learning at the first step past ``limit_s`` seconds of wall time."""

        def _on_step(self) -> bool:
            if time.perf_counter() - t0 > limit_s:
                flag["stopped_by"] = "time limit"
                return False
            return True

    return TimeLimit()


class _NoInterrupt:
    """Ctrl-C held off while the last model is saved (main thread only)."""

    def __enter__(self):
        self._old = None
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


def train(spec: AgentSpec, timesteps: int | None = None, *, out: str | Path = "runs/ppo",
          seed: int = 0, n_envs: int | None = None, hyperparams: str | Path | dict | None = None,
          eval_freq: int = 100_000, checkpoint_freq: int = CHECKPOINT_FREQ, progress_bar: bool = False,
          tensorboard: bool = True, device: str = "cpu", verbose: int = 0,
          command: str | None = None, torch_threads: int = 1,
          validate_at_start: bool = False, time_limit_s: float | None = None,
          log=None) -> TrainResult:
    """Train and save an agent (see module docstring); returns what the run produced.

    ``timesteps``: agent steps over all lanes (default: the YAML's ``n_timesteps``);
    ``hyperparams``: a RL Zoo YAML path, a dict (one section), or None (the shipped file
    of the spec's algorithm); ``torch_threads``: PyTorch's intra-op threads (default 1:
    the networks are small, and next to a busy core two threads trained PPO 4.7× slower
    than one here — benchmarks/bench_training.py); ``checkpoint_freq``: steps between
    saves of the last model (0: only at the end); ``validate_at_start``: validate the
    untrained agent too (the learning curve's first point, at 0 steps); ``time_limit_s``:
    stop after this many seconds of wall time, save, mark ``agent.json`` ``"interrupted"``
    and return (``status == "interrupted"``); ``log(message)``: where the rounding of
    ``timesteps`` to whole rollouts is said (None: nowhere). Ctrl-C saves the last model
    and raises :class:`TrainingInterrupted`.
    """
    import torch

    if not (isinstance(torch_threads, int) and torch_threads >= 1):
        raise ValueError(f"torch_threads must be a whole number ≥ 1, got {torch_threads!r}")
    torch.set_num_threads(torch_threads)
    from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor, VecNormalize

    from .vec_env import SB3VecEnv, TimedVecEnv

    cls = algorithm_class(spec.algorithm)
    hp = dict(hyperparams) if isinstance(hyperparams, dict) else \
        load_hyperparams(hyperparams if hyperparams is not None else spec.algorithm)
    run, kwargs = split_hyperparams(hp, n_actions=spec.action_size)
    if run.get("privileged_critic") and not spec.privileged_critic:  # the YAML key (agents.sb3.zoo)
        spec = dataclasses.replace(spec, privileged_critic=True)
    penalty = check_neutral_penalty(run.get("neutral_penalty", 0.0), spec.algorithm)
    total = int(timesteps if timesteps is not None else float(run.get("n_timesteps", 1e6)))
    if total < 1:
        raise ValueError(f"timesteps must be ≥ 1, got {total}")
    if eval_freq < 1:
        raise ValueError(f"eval_freq must be ≥ 1 step, got {eval_freq}")
    if time_limit_s is not None and not (isinstance(time_limit_s, (int, float))
                                         and not isinstance(time_limit_s, bool)
                                         and 0 < time_limit_s < float("inf")):
        raise ValueError(f"time_limit_s must be a finite number of seconds > 0, got {time_limit_s!r}")
    if not (isinstance(checkpoint_freq, int) and checkpoint_freq >= 0):
        raise ValueError(f"checkpoint_freq must be a whole number ≥ 0 steps, got {checkpoint_freq!r}")
    n = int(n_envs or run.get("n_envs", 8))
    if n < 1:
        raise ValueError(f"n_envs must be ≥ 1, got {n}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = SB3VecEnv(n, spec=spec, seed=seed)
    timer = TimedVecEnv(base)
    env = VecCheckNan(VecMonitor(timer), raise_exception=True)
    policy = run.get("policy", "MlpPolicy")
    if spec.privileged_critic:  # {"actor", "critic"} observations, one extractor per network
        from .privileged import DictObservation, policy_class

        env = DictObservation(env, base.interface.actor_size)
        policy = policy_class(spec.algorithm)
    norm_kwargs = run.get("normalize", spec.normalize)
    if isinstance(norm_kwargs, str):
        norm_kwargs = kwargs_expression(norm_kwargs, "normalize")
    use_norm = bool(norm_kwargs) and spec.normalize
    if use_norm:
        env = VecNormalize(env, **(norm_kwargs if isinstance(norm_kwargs, dict) else {}),
                           gamma=float(kwargs.get("gamma", 0.99)))
    tb = None
    if tensorboard:
        try:
            import tensorboard  # noqa: F401

            tb = str(out / "tb")
        except ImportError:
            tb = None
    model = cls(policy, env, seed=seed, device=device, verbose=verbose,
                tensorboard_log=tb, **kwargs)
    neutral = start_at_neutral(model, spec.action)  # over a base law: start at the law
    apply_neutral_penalty(model, penalty)  # TD3's actor loss drawn towards a = 0 (β = 0: none)
    curve: list[dict[str, Any]] = []
    best: dict[str, Any] = {}
    timing = {"validation_s": 0.0}
    requested, total = total, rollout_rounded(model, total)
    if total != requested and log is not None:
        log(f"{cls.__name__} trains whole rollouts of {rollout_rounded(model, 1):,} steps (all "
            f"{n} lanes): {requested:,} steps asked, {total:,} trained")
    stop: dict[str, str] = {}
    t0 = timing["start"] = time.perf_counter()

    def result(status: str) -> TrainResult:
        wall = time.perf_counter() - t0
        env_steps = int(model.num_timesteps) * spec.action_repeat
        learning = max(wall - timing["validation_s"], 1e-9)  # training proper, validation excluded
        res = TrainResult(out, int(model.num_timesteps), round(wall, 2), round(env_steps / learning, 1),
                          round(timer.seconds / learning, 3), best.get("score"), curve, status)
        meta = {"spec": spec.to_dict(), "algorithm": cls.__name__, "hyperparams": hp, "seed": seed,
                "n_envs": n, "status": status, "timesteps": res.timesteps, "env_steps": env_steps,
                "wall_s": res.wall_s, "validation_s": round(timing["validation_s"], 2),
                "env_steps_per_s": res.env_steps_per_s, "env_time_share": res.env_time_share,
                "normalize": use_norm, "checkpoint_freq": checkpoint_freq, "best": best,
                "learning_curve": curve, "command": command, "requested_timesteps": requested,
                "time_limit_s": time_limit_s, "neutral_start": neutral, **stop}
        write_text_atomic(out / "agent.json", json.dumps(meta, indent=1, default=str))
        return res

    result("running")  # a run folder loads from its first saved model on
    callbacks = _callbacks(spec, out, eval_freq, checkpoint_freq, n, curve, best, timing, verbose,
                           lambda steps: result("running"), validate_at_start)
    if time_limit_s is not None:
        callbacks.callbacks.insert(0, _time_limit_callback(float(time_limit_s), t0, stop))
    try:
        model.learn(total_timesteps=total, callback=callbacks, progress_bar=progress_bar,
                    tb_log_name=spec.algorithm)
    except KeyboardInterrupt:
        with _NoInterrupt():
            save_model(model, out / "model.zip", normalizer_state(env) if use_norm else None)
            res = result("interrupted")
            env.close()
        raise TrainingInterrupted(res) from None
    save_model(model, out / "model.zip", normalizer_state(env) if use_norm else None)
    res = result("interrupted" if stop else "done")
    env.close()
    return res
