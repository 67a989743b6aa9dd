"""RLlib PPO against SB3 PPO on the same env: env steps per second of training (docs/scale.md).

    python benchmarks/bench_rllib.py [--rounds 5] [--baseline bea0a22] [--no-baseline]

Contenders, matched: 16 lanes of the native vector env on ``out-of-sample-train``, 256-step
rollouts (4 096 env steps an iteration), 5 epochs of 1 024-sample minibatches, a 64×64 tanh
MLP, one PyTorch thread in this process (``torch.set_num_threads(1)``) and one in each Ray
worker (``sweeps.runner.WORKER_ENV``):

* ``sb3`` — SB3 PPO built as ``agents.sb3.train`` builds it (``ppo_small.yml``, the 16-lane PPO that ``rllib_ppo.yml`` mirrors; VecNormalize);
* ``rllib`` / ``rllib, 1 remote runner`` — ``sweeps.rllib.ppo_config`` of this tree, the env
  runner in this process (``num_env_runners: 0``, the shipped setting) or in one Ray actor;
* ``BASE`` / ``BASE, local runner`` — ``sweeps/rllib.py`` and ``rllib_ppo.yml`` of the
  revision ``--baseline`` (``git archive``; imported as its own package, over this tree's
  env), with its shipped remote runner, and with the runner in this process.

All are built first (not timed: Ray's start, the env runners' processes, the kernels' load,
the normalisers' warm-up), then each does one warm-up iteration (timed apart: it holds the
first reset), then ``--rounds`` rounds in which every contender runs one iteration of
4 096 env steps in turn (interleaved, so load changes hit them alike). Printed: the median
env steps/s of each over the rounds, its ratio to SB3's median, the median over the rounds
of its ratio to SB3's iteration of the same round, and the load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
os.environ.setdefault("MR_ISOLATION_THREADS", "1")

ROOT = Path(__file__).resolve().parents[1]
STEPS = 4096  # env steps an iteration: 16 lanes x 256 (SB3 n_steps, RLlib rollout_fragment_length)


def sb3_contender():
    """SB3 PPO as agents.sb3.train builds it; returns ``iterate() -> env steps`` (one rollout + update)."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from agents.spec import AgentSpec
    from agents.sb3.vec_env import SB3VecEnv
    from agents.sb3.zoo import algorithm_class, load_hyperparams, split_hyperparams

    spec = AgentSpec(algorithm="ppo", val_suite=None)
    run, kwargs = split_hyperparams(load_hyperparams("ppo_small"), n_actions=spec.action_size)
    n = int(run["n_envs"])
    env = VecNormalize(VecMonitor(SB3VecEnv(n, spec=spec, seed=0)), gamma=float(kwargs.get("gamma", 0.99)))
    model = algorithm_class("ppo")(run.get("policy", "MlpPolicy"), env, seed=0, device="cpu", **kwargs)
    assert n * model.n_steps == STEPS, (n, model.n_steps)

    def iterate() -> int:
        before = model.num_timesteps
        model.learn(STEPS, reset_num_timesteps=False)
        return model.num_timesteps - before

    return iterate


def rllib_contender(module, runners: int):
    """An RLlib PPO of ``module`` (a ``sweeps.rllib`` of some revision) with ``runners`` remote
    env runners; returns ``iterate() -> env steps`` (one ``algo.train()``)."""
    hp = module.load_rllib_hyperparams()
    hp["env_runners"]["num_env_runners"] = runners
    lanes, frag = hp["env_runners"]["num_envs_per_env_runner"], hp["env_runners"]["rollout_fragment_length"]
    assert lanes * frag == STEPS == hp["training"]["train_batch_size_per_learner"], hp
    algo = module.ppo_config(None, hp, 0).build_algo()  # registers this module's creator, then builds
    state = {"steps": 0}

    def iterate() -> int:
        res = algo.train()
        now = int(res.get("num_env_steps_sampled_lifetime")
                  or res["env_runners"]["num_env_steps_sampled_lifetime"])
        done, state["steps"] = now - state["steps"], now
        return done

    return iterate


def baseline_module(rev: str, where: Path):
    """``sweeps/rllib.py`` (+ its YAML) of ``rev`` as the package ``sweeps_<rev>`` under ``where``."""
    name = f"sweeps_{rev}"
    pkg = where / name
    pkg.mkdir(parents=True)
    files = ["sweeps/__init__.py", "sweeps/rllib.py", "sweeps/hyperparams/rllib_ppo.yml"]
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, *files],
                         check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(pkg), "--strip-components=1"], input=tar, check=True)
    sys.path.insert(0, str(where))
    import importlib

    return importlib.import_module(f"{name}.rllib")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--baseline", default="bea0a22", help="revision of sweeps/rllib.py to compare with")
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--remote", action=argparse.BooleanOptionalAction, default=True,
                    help="also this tree with one remote env runner")
    a = ap.parse_args(argv)

    import torch

    torch.set_num_threads(1)
    import ray

    import sweeps.rllib as current
    from mr_isolation_env.evaluation.bench import machine
    from sweeps.runner import WORKER_ENV

    print(machine())
    print("load average at start:", os.getloadavg())
    tmp = Path(tempfile.mkdtemp(prefix="bench_rllib_"))
    base = None if a.no_baseline else baseline_module(a.baseline, tmp)
    env_vars = dict(WORKER_ENV, PYTHONPATH=os.pathsep.join([str(tmp), os.environ.get("PYTHONPATH", "")]))
    # logical CPUs for the remote runners (idle between their samples: one works at a time)
    ray.init(num_cpus=4, include_dashboard=False, log_to_driver=False, runtime_env={"env_vars": env_vars})
    plan = [("sb3", lambda: sb3_contender())]
    plan.append(("rllib", lambda: rllib_contender(current, 0)))
    if a.remote:
        plan.append(("rllib, 1 remote runner", lambda: rllib_contender(current, 1)))
    if base is not None:
        plan.append((f"{a.baseline} (1 remote runner, shipped)", lambda: rllib_contender(base, 1)))
        plan.append((f"{a.baseline}, local runner", lambda: rllib_contender(base, 0)))
    contenders, built, first = {}, {}, {}
    for name, make in plan:  # sequential builds: each registers its own creator right before
        t = time.perf_counter()
        contenders[name] = make()
        built[name] = time.perf_counter() - t
    for name, it in contenders.items():
        t = time.perf_counter()
        n = it()
        first[name] = n / (time.perf_counter() - t)
    rates: dict[str, list[float]] = {k: [] for k in contenders}
    for _ in range(a.rounds):
        for name, it in contenders.items():
            t = time.perf_counter()
            n = it()
            dt = time.perf_counter() - t
            assert n == STEPS, (name, n)
            rates[name].append(n / dt)
    print("load average at end:", os.getloadavg())
    sb3 = statistics.median(rates["sb3"])
    print(f"{'contender':<38} {'build s':>8} {'1st it/s':>9} {'median env steps/s':>19} "
          f"{'range':>15} {'x SB3':>6} {'round x SB3':>12}")
    for name, r in rates.items():
        med = statistics.median(r)
        paired = statistics.median(x / y for x, y in zip(r, rates["sb3"]))  # same round: same load
        print(f"{name:<38} {built[name]:>8.1f} {first[name]:>9.0f} {med:>19.0f} "
              f"{min(r):>7.0f}-{max(r):<7.0f} {med / sb3:>6.2f} {paired:>12.2f}")
    ray.shutdown()


if __name__ == "__main__":
    main()
