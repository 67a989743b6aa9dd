"""A small demo of issue 27's privileged critic: SAC with and without it, same seed and budget.

    python benchmarks/privileged_critic_demo.py --decisions 20000 --out /tmp/priv_demo

Trains on ``out-of-sample-train`` (the issue's settings: voltage action, hold 10, observation
base_disp, base_vel, force, ground_acc, elapsed_time, frame stack 4, weights J3 = J4 = J5 = 1),
validates at the start and at the end on ``out-of-sample-val`` (never the benchmark's records)
and prints decisions/s (training proper, validation excluded), the env's share of the time and
the validation score (J3 + J4 + J5 mean over the 14 cases) of each arm. One seed: a throughput
and plumbing check, not a verdict on the critic (that is the study's, with seeds).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents.spec import AgentSpec
from agents.sb3.train import train


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decisions", type=int, default=20_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/privileged_demo")
    args = ap.parse_args()
    rows = []
    for privileged in (False, True):
        spec = AgentSpec(algorithm="sac", action_repeat=10, frame_stack=4,
                         observation=("base_disp", "base_vel", "force", "ground_acc", "elapsed_time"),
                         reward_weights={"J3": 1.0, "J4": 1.0, "J5": 1.0}, privileged_critic=privileged)
        out = Path(args.out) / ("privileged" if privileged else "plain")
        res = train(spec, args.decisions, out=out, seed=args.seed, eval_freq=10 ** 9,
                    checkpoint_freq=0, tensorboard=False, validate_at_start=True)
        learning = res.wall_s - json.loads((out / "agent.json").read_text())["validation_s"]
        rows.append((privileged, res.timesteps / learning, res.env_time_share,
                     res.curve[0]["score"], res.curve[-1]["score"]))
    print("| SAC | decisions/s | env share | val score at 0 | val score at end |")
    print("|---|---:|---:|---:|---:|")
    for privileged, dps, share, s0, s1 in rows:
        print(f"| {'privileged critic' if privileged else 'plain'} | {dps:.0f} | {share:.2f} | {s0:.3f} | {s1:.3f} |")


if __name__ == "__main__":
    main()
