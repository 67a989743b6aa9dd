"""Training throughput: env steps per second during SB3 training, and the share of it in the env.

    python benchmarks/bench_training.py [timesteps] [algo] [hyperparams]

``hyperparams``: a RL Zoo YAML path or a shipped file's stem (``ppo_small``: the PPO
configuration before issue #27's throughput defaults); default the algorithm's shipped file.

Trains on ``out-of-sample-train`` with the shipped hyper-parameters, no validation (so the
figures are of the training proper), and prints the env steps per second, the share of
wall time spent stepping the env (the rest is SB3: rollout bookkeeping, the policy's
forward passes and the gradient updates) and the same for the residual action form over
the hierarchical controller with LQG features (the scripted controller and the Kalman
filter run inside the env side).
"""
import os
import sys
import tempfile

from agents.spec import AgentSpec
from agents.sb3.train import train
from mr_isolation_env.evaluation.bench import machine

if __name__ == "__main__":
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 200_000
    algo = sys.argv[2] if len(sys.argv) > 2 else "ppo"
    hyperparams = sys.argv[3] if len(sys.argv) > 3 else None
    if hyperparams is not None:  # a bad name fails here, before any training, without a traceback
        from agents.sb3.zoo import load_hyperparams

        try:
            load_hyperparams(hyperparams)
        except (ValueError, OSError) as e:
            sys.exit(f"bench_training.py: hyperparams {hyperparams!r}: {e}")
    print(machine())
    print(f"hyperparams: {hyperparams or algo}; load average {os.getloadavg()[0]:.2f}")
    for label, kw in (("voltage (default observation)", {}),
                      ("residual over hierarchical + lqg features, repeat 4",
                       {"action": "residual", "base": "hierarchical", "features": ("lqg",),
                        "action_repeat": 4})):
        with tempfile.TemporaryDirectory() as out:
            res = train(AgentSpec(algorithm=algo, val_suite=None, **kw), steps, out=out, seed=0,
                        tensorboard=False, hyperparams=hyperparams)
        print(f"{algo} {label}: {res.timesteps} agent steps in {res.wall_s:.1f} s, "
              f"{res.env_steps_per_s:,.0f} env steps/s, {100 * res.env_time_share:.0f} % of the time in the env, "
              f"load {os.getloadavg()[0]:.2f}")
