"""Issue #27 item 4: the validation score reached per decision and per hour of wall time,
before (the YAMLs as they were) and after (more lanes, a lower update-to-data ratio, larger
batches), for SAC, PPO and TD3 from scratch.

    python benchmarks/bench_throughput.py run [--arms sac-old sac-new ...] [--time-limit 450]
    python benchmarks/bench_throughput.py plot        # the figure and CSV from the saved runs

Settings (issue #27's): seed 0, the voltage action held 10 control steps (one decision =
10 × 0.005 s), observation ``base_disp,base_vel,force,ground_acc,elapsed_time`` with a frame
stack of 4, reward weights J3 = J4 = J5 = 1; trained on ``out-of-sample-train``, validated on
``out-of-sample-val`` (the score is J3 + J4 + J5 summed, lower is better; never the benchmark
suite). Each arm trains for ``--time-limit`` seconds of wall time (``train(time_limit_s=…)``,
validation included) with validation at step 0 and every ``eval_freq`` decisions.

``agent.json``'s learning curve has no wall time per point, so this script wraps
:func:`agents.sb3.train.validation_scores` (looked up by name at each validation) to stamp
each point with the wall time it started at, and subtracts the time spent validating before
it: ``train_s`` is the training proper (env + SB3) since the first validation, ``wall_s``
everything. Results: ``<runs>/<arm>/agent.json`` (the run), ``<runs>/<arm>/timing.json``
(the stamps), ``docs/figures/throughput_curves.csv`` / ``.json`` and
``docs/figures/throughput_curves.png`` (score against decisions and against training hours).
Run one arm at a time (``--arms``) on a shared machine; the load average at the start and
end of each arm is recorded.
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OBS = ("base_disp", "base_vel", "force", "ground_acc", "elapsed_time")
WEIGHTS = {"J3": 1.0, "J4": 1.0, "J5": 1.0}
#: J3 + J4 + J5 summed over out-of-sample-val (issue #27's figures for the scripted controllers)
REFERENCES = {"hierarchical": 2.405, "clipped-optimal": 3.195, "passive-on": 4.196}

_COMMON = {"policy": "MlpPolicy", "normalize": True, "gamma": 0.99,
           "policy_kwargs": "dict(net_arch=[64, 64])"}
#: the YAMLs before issue #27 item 4 (agents/hyperparams/{ppo,sac,td3}.yml at 0d9c6c2)
OLD = {
    "ppo": {**_COMMON, "n_envs": 16, "learning_rate": 3e-4, "n_steps": 256, "batch_size": 1024,
            "n_epochs": 5, "gae_lambda": 0.95, "clip_range": 0.2, "ent_coef": 0.0,
            "policy_kwargs": "dict(net_arch=[64, 64], log_std_init=-1.0)"},
    "sac": {**_COMMON, "n_envs": 4, "learning_rate": 3e-4, "buffer_size": 300_000, "batch_size": 256,
            "learning_starts": 2000, "tau": 0.005, "train_freq": 4, "gradient_steps": 1},
    "td3": {**_COMMON, "n_envs": 4, "learning_rate": 1e-3, "buffer_size": 300_000, "batch_size": 256,
            "learning_starts": 2000, "tau": 0.005, "train_freq": 4, "gradient_steps": 1,
            "noise_type": "normal", "noise_std": 0.1},
}
#: the throughput configs: what changes against OLD. ``new``: the most decisions per second
#: (SAC/TD3 one gradient step of 1 024 per 128 decisions); ``utd16``: SAC's old update-to-data
#: ratio (4 gradient steps of 256 per 64 decisions = 1/16) on 64 lanes — the shipped sac.yml
#: since 2026-12-24 and td3.yml since 2026-12-25 (``sac-old`` is sac_small.yml, ``td3-old`` td3_small.yml);
#: ``utd32``: half the gradient steps, twice the batch (2 of 512 per 64 decisions: the same samples
#: drawn per decision, half the updates)
CHANGES = {
    "ppo-new": {"n_envs": 64, "n_steps": 64, "batch_size": 4096, "n_epochs": 3},
    "sac-new": {"n_envs": 128, "train_freq": 1, "gradient_steps": 1, "batch_size": 1024,
                "learning_starts": 10_000},
    "sac-utd16": {"n_envs": 64, "train_freq": 1, "gradient_steps": 4, "batch_size": 256,
                  "learning_starts": 10_000},
    "sac-utd32": {"n_envs": 64, "train_freq": 1, "gradient_steps": 2, "batch_size": 512,
                  "learning_starts": 10_000},
    "td3-new": {"n_envs": 128, "train_freq": 1, "gradient_steps": 1, "batch_size": 1024,
                "learning_starts": 10_000},
    "td3-utd16": {"n_envs": 64, "train_freq": 1, "gradient_steps": 4, "batch_size": 256,
                  "learning_starts": 10_000},
}
#: decisions between validations per arm (~6–10 points in a 420 s run on this machine)
EVAL_FREQ = {"sac-old": 25_000, "sac-new": 100_000, "sac-utd16": 50_000, "sac-utd32": 50_000,
             "td3-old": 25_000, "td3-new": 100_000, "td3-utd16": 50_000, "ppo-old": 100_000,
             "ppo-new": 200_000}
ARMS = tuple(EVAL_FREQ)


def arm_config(arm: str) -> tuple[str, dict[str, Any]]:
    """``(algorithm, hyper-parameters)`` of an arm: OLD, with the arm's CHANGES."""
    algo = arm.split("-")[0]
    return algo, {**OLD[algo], **CHANGES.get(arm, {})}


def run_arm(arm: str, runs: Path, time_limit: float) -> dict[str, Any]:
    """Train one arm for ``time_limit`` s with validation stamped in wall time."""
    import agents.sb3.train as tr
    from agents.spec import AgentSpec
    from mr_isolation_env.atomic import write_text_atomic

    algo, hp = arm_config(arm)
    spec = AgentSpec(algorithm=algo, observation=OBS, frame_stack=4, action="voltage",
                     action_repeat=10, reward_weights=dict(WEIGHTS))
    stamps: list[tuple[float, float]] = []
    original = tr.validation_scores

    def stamped(*args, **kwargs):
        t = time.perf_counter()
        out = original(*args, **kwargs)
        stamps.append((t, time.perf_counter()))
        return out

    out = runs / arm
    load0 = os.getloadavg()
    tr.validation_scores = stamped
    try:
        res = tr.train(spec, 100_000_000, out=out, seed=0, hyperparams=hp,
                       eval_freq=EVAL_FREQ[arm], validate_at_start=True, time_limit_s=time_limit,
                       tensorboard=False, torch_threads=1,
                       command=f"benchmarks/bench_throughput.py run --arms {arm}")
    finally:
        tr.validation_scores = original
    load1 = os.getloadavg()
    origin, spent, points = stamps[0][0], 0.0, []
    for (t_start, t_end), p in zip(stamps, res.curve):
        points.append({"decisions": p["timesteps"], "score": p["score"],
                       "J3": p["J3"], "J4": p["J4"], "J5": p["J5"],
                       "wall_s": round(t_start - origin, 2), "train_s": round(t_start - origin - spent, 2)})
        spent += t_end - t_start
    meta = json.loads((out / "agent.json").read_text())
    timing = {"arm": arm, "algorithm": algo, "hyperparams": hp, "eval_freq": EVAL_FREQ[arm],
              "time_limit_s": time_limit, "decisions": res.timesteps, "wall_s": res.wall_s,
              "validation_s": meta["validation_s"],
              "decisions_per_s": round(res.timesteps / max(res.wall_s - meta["validation_s"], 1e-9), 1),
              "env_time_share": res.env_time_share, "load_start": load0, "load_end": load1,
              "best_score": res.best_score, "points": points}
    write_text_atomic(out / "timing.json", json.dumps(timing, indent=1))
    return timing


def plot(runs: Path, figures: Path, arms: list[str] | None = None) -> None:
    """The figure, JSON and CSV of ``arms``: each arm's ``<runs>/<arm>/timing.json``, or, for
    an arm with no run folder here, its record in the existing ``throughput_curves.json``
    (so that the figure can grow by one arm without rerunning the others). ``None``: every
    arm that has one or the other; an arm asked for that has neither is an error naming it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mr_isolation_env.atomic import write_atomic_with, write_text_atomic

    kept_path = figures / "throughput_curves.json"
    kept = {t["arm"]: t for t in json.loads(kept_path.read_text())} if kept_path.is_file() else {}
    if arms is None:
        arms = [a for a in ARMS if (runs / a / "timing.json").is_file() or a in kept]
        if not arms:
            raise SystemExit(f"bench_throughput plot: nothing to plot: no {runs}/<arm>/timing.json "
                             f"and no {kept_path}; run an arm first")
    local = {a: runs / a / "timing.json" for a in arms}
    missing = [a for a in arms if not local[a].is_file() and a not in kept]
    if missing:
        raise SystemExit(f"bench_throughput plot: no run of arm(s) {', '.join(missing)}: neither "
                         f"{runs}/<arm>/timing.json nor a record in {kept_path}; run them first")
    found = [json.loads(local[a].read_text()) if local[a].is_file() else kept[a]
             for a in arms]
    algos = sorted({t["algorithm"] for t in found}, key=["sac", "td3", "ppo"].index)
    fig, axes = plt.subplots(len(algos), 2, figsize=(11, 3.4 * len(algos)), squeeze=False)
    for row, algo in zip(axes, algos):
        for t in (t for t in found if t["algorithm"] == algo):
            style = "s--" if t["arm"].endswith("old") else "o-"
            label = f"{t['arm']} ({t['decisions_per_s']:,.0f} dec/s)"
            row[0].plot([p["decisions"] / 1e6 for p in t["points"]], [p["score"] for p in t["points"]],
                        style, label=label)
            row[1].plot([p["train_s"] / 3600 for p in t["points"]], [p["score"] for p in t["points"]],
                        style, label=label)
        for ax, xl in zip(row, ("decisions (millions; 1 decision = 10 × 0.005 s)",
                                "training wall time (hours, validation excluded)")):
            for (name, v), ls in zip(REFERENCES.items(), ("--", ":", "-.")):
                ax.axhline(v, color="k", ls=ls, lw=0.8, label=name)
            ax.set_xlabel(xl)
            ax.set_ylabel("validation J3+J4+J5 (lower is better)")
            ax.set_title(f"{algo.upper()} from scratch, hold 10, seed 0")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    figures.mkdir(parents=True, exist_ok=True)
    write_atomic_with(figures / "throughput_curves.png", lambda tmp: fig.savefig(tmp, format="png", dpi=100))
    write_text_atomic(figures / "throughput_curves.json", json.dumps(found, indent=1))
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["arm", "decisions", "train_s", "wall_s", "score", "J3", "J4", "J5"])
    for t in found:
        for p in t["points"]:
            w.writerow([t["arm"], p["decisions"], p["train_s"], p["wall_s"], p["score"],
                        p["J3"], p["J4"], p["J5"]])
    write_text_atomic(figures / "throughput_curves.csv", buf.getvalue())
    print(figures / "throughput_curves.png")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("what", choices=("run", "plot"))
    ap.add_argument("--arms", nargs="+", choices=ARMS,
                    help="default: every arm (run), every arm with a run or a record (plot)")
    ap.add_argument("--time-limit", type=float, default=420.0, help="seconds of wall time per arm")
    ap.add_argument("--runs", type=Path, default=ROOT / "runs" / "throughput")
    ap.add_argument("--figures", type=Path, default=ROOT / "docs" / "figures")
    ap.add_argument("--redo", action="store_true", help="rerun arms that already have timing.json")
    a = ap.parse_args(argv)
    os.environ.setdefault("MR_ISOLATION_THREADS", "1")
    if a.what == "run":
        for arm in a.arms or ARMS:
            if (a.runs / arm / "timing.json").is_file() and not a.redo:
                print(f"{arm}: done already ({a.runs / arm})")
                continue
            t = run_arm(arm, a.runs, a.time_limit)
            print(f"{arm}: {t['decisions']:,} decisions, {t['decisions_per_s']:,.0f} dec/s, "
                  f"best {t['best_score']:.4f}, load {t['load_start'][0]:.2f}→{t['load_end'][0]:.2f}",
                  flush=True)
    else:
        plot(a.runs, a.figures, a.arms)


if __name__ == "__main__":
    main()
