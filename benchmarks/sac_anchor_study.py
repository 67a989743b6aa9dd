"""Exploratory: SAC over ``agent:cmaes-classical`` with the actor anchored at the law.

    python benchmarks/sac_anchor_study.py [--decisions 600000] [--warmup 100000]
        [--actor-lr-factor 0.1] [--seed 0] [--val-every 50000] [--out runs/sac-anchor]

Issue #27's full-scale SAC runs over the law (docs/learning_study_scale_sac.md) sit a hair
below the law at 200 k decisions and break as soon as SAC's entropy coefficient α falls
and the actor follows the critic (docs/learning_study.md). This script tests the first of
the remedies named there, on the same arm (``benchmarks/scale_study.py``'s
``over-cmaes-classical``, nominal plant, plain critic, hold 10, ``sac_small.yml`` — the
``sac.yml`` of those runs, before the 64-lane default):

* **critic warm-up**: for the first ``--warmup`` decisions the actor's and α's learning
  rates are 0 — the behaviour policy is the law plus SAC's initial exploration noise and
  the critic alone learns its Q;
* **a slower actor** afterwards: the actor's learning rate is ``--actor-lr-factor`` × the
  critic's (3e-4); α is tuned as usual.

Both act through ``SAC._update_learning_rate`` (patched in this process only; SB3 sets
every optimiser's rate from one schedule at each ``train`` call). Validation on
``out-of-sample-val`` from step 0, the score J3 + J4 + J5 (lower is better); the law
scores 2.174 there. Never the benchmark's records. The run folder is a normal
``agents.sb3.train`` run (agent.json holds the curve).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def anchor(warmup: int, factor: float) -> None:
    """Patch SAC so the actor (and α) learn at rate 0 before ``warmup`` decisions and the
    actor at ``factor`` × the schedule's rate after."""
    from stable_baselines3 import SAC

    original = SAC._update_learning_rate

    def update(self, optimizers):
        original(self, optimizers)
        frozen = self.num_timesteps < warmup
        for group in self.actor.optimizer.param_groups:
            group["lr"] = 0.0 if frozen else group["lr"] * factor
        if frozen and self.ent_coef_optimizer is not None:
            for group in self.ent_coef_optimizer.param_groups:
                group["lr"] = 0.0

    SAC._update_learning_rate = update


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--decisions", type=int, default=600_000)
    ap.add_argument("--warmup", type=int, default=100_000)
    ap.add_argument("--actor-lr-factor", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--val-every", type=int, default=50_000)
    ap.add_argument("--time-limit", type=float, default=None, help="seconds")
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "sac-anchor")
    a = ap.parse_args(argv)
    if a.decisions < 1 or a.warmup < 0 or not a.actor_lr_factor >= 0 or a.val_every < 1:
        ap.error("--decisions and --val-every must be ≥ 1, --warmup and --actor-lr-factor ≥ 0")
    import os

    os.environ.setdefault("MR_ISOLATION_THREADS", "1")
    from agents.sb3.train import TrainingInterrupted, train
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from scale_study import spec_of

    anchor(a.warmup, a.actor_lr_factor)
    spec = spec_of("over-cmaes-classical", "nominal", False, "sac", 10)
    out = a.out / f"w{a.warmup}-f{a.actor_lr_factor:g}-s{a.seed}"
    try:
        res = train(spec, a.decisions, out=out, seed=a.seed, eval_freq=a.val_every,
                    hyperparams="sac_small",
                    tensorboard=False, validate_at_start=True, time_limit_s=a.time_limit,
                    command=" ".join(["python", "benchmarks/sac_anchor_study.py",
                                      *(argv if argv is not None else sys.argv[1:])]))
    except TrainingInterrupted as stop:  # Ctrl-C: the run is saved; report its curve
        res = stop.result
    print(json.dumps({"out": str(out), "status": res.status, "wall_s": res.wall_s,
                      "curve": [(p["timesteps"], round(p["score"], 4)) for p in res.curve]}))


if __name__ == "__main__":
    main()
