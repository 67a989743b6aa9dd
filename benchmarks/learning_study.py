"""The learning study of issue #18 in one command: SB3 agents on the recommended action form
against their start, the best constant action of the form and the classical controllers.

    python benchmarks/learning_study.py                       # PPO, SAC, TD3 × seeds 0 1 2
    python benchmarks/learning_study.py --algos td3 --seeds 0 1 --steps 1e6 --tag eor-truncate \\
        --end-of-record truncate                              # one arm of the end-of-record study

What it does (every step skips what its run folder already holds, so it resumes):

1. **Train** each (algorithm, seed) with :func:`agents.sb3.train.train` on ``out-of-sample-train``
   (the spec: :func:`study_spec`; hyper-parameters ``agents/hyperparams/<algo>_blend.yml``),
   validating on ``out-of-sample-val`` every ``--eval-every`` env steps *and at step 0* (the
   agent's start), keeping the best model by the validation score. ``--workers`` runs in
   parallel (one process per run, one torch and one numba thread each).
2. **Controls on validation**: the best constant action of the form (grid search,
   :mod:`agents.sb3.constant`), the form's neutral (its base policy) and both classical
   controllers.
3. **Test** once on the 14 benchmark cases: each seed's selected model, the best constant,
   the classical controllers; seed means with two-level bootstrap intervals and paired
   differences (:mod:`mr_isolation_env.evaluation.comparison`).
4. **Write** the figure (validation J3/J4/J5 against env steps, mean and range over seeds,
   the controls as lines) and a markdown report, both atomically.

Env steps are control steps of 0.005 s (an agent step holds its action ``action_repeat``
of them). The score everything is selected on is the training reward's weighting,
s = (J3 + J4 + J5)/3.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Sequence

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

#: the score of selection and of the training reward: (J3 + J4 + J5)/3
WEIGHTS = {"J3": 1 / 3, "J4": 1 / 3, "J5": 1 / 3}
SHOWN = ("J3", "J4", "J5")
#: the recommended form: per-direction blend between the thesis controller and agent:cmaes
#: (``--base``/``--target`` choose others; the module-level names are the defaults)
BASE, TARGET = "hierarchical", "agent:cmaes"
FORM = f"blend:{BASE}+{TARGET}"
#: the constant-action grid (blend weights w per direction)
GRID = (0.0, 0.25, 0.5, 0.75, 1.0)
CLASSICAL = ("hierarchical", "clipped-optimal")


def study_spec(algo: str, end_of_record: str = "truncate", time_field: bool = True,
               action_repeat: int = 100, base: str = BASE, target: str = TARGET):
    """The agent of the study: blend (per direction) of hierarchical and agent:cmaes, held
    ``action_repeat`` control steps (100: 0.5 s), observing the base states and device forces
    (+ ``elapsed_time`` when ``time_field``), rewarded by the negative increment of
    (J3 + J4 + J5)/3 (docs/env.md), the record's end as ``end_of_record`` says."""
    from agents.spec import AgentSpec

    obs = ("base_disp", "base_vel", "force") + (("elapsed_time",) if time_field else ())
    return AgentSpec(algorithm=algo, observation=obs, action="blend", base=base, target=target,
                     action_repeat=action_repeat, reward_weights=dict(WEIGHTS),
                     env_extra={"end_of_record": end_of_record})


def _train_one(job: dict[str, Any]) -> dict[str, Any]:
    os.environ.setdefault("MR_ISOLATION_THREADS", "1")
    from agents.sb3.train import train

    out = Path(job["out"])
    meta = out / "agent.json"
    if meta.is_file() and json.loads(meta.read_text()).get("status") == "done":
        return {"out": str(out), "skipped": True}
    spec = study_spec(job["algo"], job["end_of_record"], job["time_field"], job["action_repeat"],
                      job["base"], job["target"])
    hp = ROOT / "agents" / "hyperparams" / f"{job['algo']}_blend.yml"
    t0 = time.perf_counter()
    res = train(spec, int(job["steps"] / spec.action_repeat), out=out, seed=job["seed"],
                hyperparams=hp, eval_freq=max(1, int(job["eval_every"] / spec.action_repeat)),
                tensorboard=False, command=job["command"], validate_at_start=True)
    return {"out": str(out), "wall_s": round(time.perf_counter() - t0, 1),
            "env_steps_per_s": res.env_steps_per_s, "env_time_share": res.env_time_share}


def _curves(run: Path) -> list[dict[str, Any]]:
    meta = json.loads((run / "agent.json").read_text())
    k = meta["spec"]["action_repeat"]
    return [{**p, "env_steps": p["timesteps"] * k} for p in meta["learning_curve"]]


def _validation_controls(cache: Path, form: str) -> dict[str, Any]:
    """Best constant (grid) and the classical controllers on validation, cached in ``cache``."""
    if cache.is_file() and json.loads(cache.read_text()).get("form") == form:
        return json.loads(cache.read_text())
    from agents.sb3.constant import constant_grid, score_of
    from agents.search.cmaes import CaseSet
    from mr_isolation_env.atomic import write_text_atomic

    cases = CaseSet("out-of-sample-val")
    grid = constant_grid(form, GRID, weights=WEIGHTS, cases=cases)
    ref = cases.reference()
    from mr_isolation_env.criteria.indices import J_NAMES

    classical = {}
    for p, name in enumerate(CLASSICAL):
        means = {j: float(v) for j, v in zip(J_NAMES, ref[p].mean(axis=0))}
        classical[name] = {"J": means, "score": score_of(means, WEIGHTS)}
    out = {"form": form, "best_constant": grid["best"], "grid": grid["points"], "classical": classical}
    write_text_atomic(cache, json.dumps(out, indent=1) + "\n")
    return out


def _benchmark(runs: dict[str, list[Path]], best_name: str, cache: Path):
    """The 14 benchmark cases: every run's selected model, the best constant, the classics."""
    import pandas as pd

    from mr_isolation_env.atomic import write_text_atomic
    from mr_isolation_env.evaluation.harness import evaluate
    from mr_isolation_env.policy_names import policy_factory

    names = {f"{algo}/s{i}": f"sb3:{r}" for algo, rs in runs.items() for i, r in enumerate(rs)}
    if cache.is_file():
        df = pd.read_csv(cache)
        if set(names) | {best_name, *CLASSICAL} <= set(df["policy"]):
            return df
    factories = {n: policy_factory(n) for n in (*CLASSICAL, best_name)}
    factories.update({label: policy_factory(name) for label, name in names.items()})
    df = evaluate(factories, suite="benchmark")
    write_text_atomic(cache, df.to_csv(index=False))
    return df


def _figure(path: Path, curves: dict[str, list[list[dict]]], controls: dict[str, Any], form: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from mr_isolation_env.atomic import write_atomic_with

    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    for c, (algo, runs) in enumerate(curves.items()):
        if not runs:
            continue
        n = min(len(r) for r in runs)
        x = np.array([p["env_steps"] for p in runs[0][:n]])
        for ax, j in zip(axes, SHOWN):
            Y = np.array([[p[j] for p in r[:n]] for r in runs])
            ax.plot(x, Y.mean(axis=0), "o-", color=f"C{c}", ms=3, label=f"{algo.upper()} ({len(runs)} seeds)")
            ax.fill_between(x, Y.min(axis=0), Y.max(axis=0), color=f"C{c}", alpha=0.2)
    best = controls["best_constant"]
    for ax, j in zip(axes, SHOWN):
        ax.axhline(best["J"][j], color="C3", ls="-.", label=f"best constant ({best['name'].split('@')[1]})")
        ax.axhline(controls["classical"]["hierarchical"]["J"][j], color="k", ls="--",
                   label="hierarchical")
        ax.axhline(controls["classical"]["clipped-optimal"]["J"][j], color="k", ls=":", label="clipped-optimal")
        ax.set_title(f"validation {j} (14 cases)")
        ax.set_xlabel("env steps (0.005 s)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{form}, per direction, hold 0.5 s; the first point of each curve is the agent's start",
                 fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=100))


def _report(runs: dict[str, list[Path]], curves, controls, df, timings, figure: Path,
            command: str, form: str) -> str:
    import numpy as np

    from mr_isolation_env.evaluation.comparison import paired_comparison, seed_summary, summary_markdown

    best_name = controls["best_constant"]["name"]
    groups = {algo: [f"{algo}/s{i}" for i in range(len(rs))] for algo, rs in runs.items() if rs}
    lines = [f"# Learning study: SB3 on `{form}`", "",
             f"Produced by `{command}` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}).",
             f"Figure: [{figure.name}](figures/{figure.name}).", "",
             "## Validation (`out-of-sample-val`, 14 cases): start, selected, controls", "",
             "| agent | seed | start J3/J4/J5 | selected J3/J4/J5 (env steps) | score start → selected |",
             "|---|---:|---|---|---|"]
    for algo, cs in curves.items():
        for i, c in enumerate(cs):
            s0 = c[0]
            sel = min(c, key=lambda p: p["score"])
            lines.append(f"| {algo} | {i} | " + "/".join(f"{s0[j]:.3f}" for j in SHOWN)
                         + " | " + "/".join(f"{sel[j]:.3f}" for j in SHOWN) + f" ({sel['env_steps']:,})"
                         + f" | {s0['score']:.4f} → {sel['score']:.4f} |")
    b = controls["best_constant"]
    lines += ["", f"Best constant of the form (grid w ∈ {list(GRID)} per direction, {len(controls['grid'])} points): "
              f"`{b['name']}`, J3/J4/J5 " + "/".join(f"{b['J'][j]:.3f}" for j in SHOWN) + f", score {b['score']:.4f}."]
    for name, v in controls["classical"].items():
        lines.append(f"{name}: J3/J4/J5 " + "/".join(f"{v['J'][j]:.3f}" for j in SHOWN) + f", score {v['score']:.4f}.")
    lines += ["", "Improvement of the validation score over the start, per algorithm (mean over seeds, "
              "and the seed-to-seed range of the selected score):", ""]
    for algo, cs in curves.items():
        if not cs:
            continue
        gain = np.array([c[0]["score"] - min(p["score"] for p in c) for c in cs])
        sel = np.array([min(p["score"] for p in c) for c in cs])
        lines.append(f"* {algo}: start − selected = {gain.mean():+.4f} (seeds {', '.join(f'{g:+.4f}' for g in gain)}); "
                     f"selected score range {sel.min():.4f}–{sel.max():.4f} (width {sel.max() - sel.min():.4f}); "
                     f"best constant {b['score']:.4f}")
    lines += ["", "Training throughput (per run, from its agent.json: env steps/s of training proper, "
              "share of that time in the env, wall time with validation):", ""]
    for algo, rs in runs.items():
        for r in rs:
            m = json.loads((r / "agent.json").read_text())
            lines.append(f"* {r.name}: {m.get('env_steps_per_s')} env steps/s, env share "
                         f"{m.get('env_time_share')}, wall {m.get('wall_s')} s")
    controllers = [*CLASSICAL, best_name]
    summary = seed_summary(df, groups)
    lines += ["", "## Benchmark (14 cases; tested once, never trained or selected on)", "",
              summary_markdown(summary, df, controllers).rstrip(), "",
              "Paired differences agent − controller (mean over cases [95 % bootstrap], cases lower):", "",
              "| agent | controller | " + " | ".join(SHOWN) + " |", "|---|---|" + "---:|" * len(SHOWN)]
    pc = paired_comparison(df, groups, controllers)
    for (agent, ctrl), g in pc.groupby(["agent", "controller"], sort=False):
        g = g.set_index("J")
        lines.append(f"| {agent} | {ctrl} | " + " | ".join(
            f"{g.loc[j, 'mean_diff']:+.3f} [{g.loc[j, 'low']:+.3f}, {g.loc[j, 'high']:+.3f}] {int(g.loc[j, 'wins'])}/{int(g.loc[j, 'cases'])}"
            for j in SHOWN) + " |")
    lines += ["", "## Verdict (computed from the tables above)", ""]
    for algo, cs in curves.items():
        if not cs:
            continue
        sel = np.array([min(p["score"] for p in c) for c in cs])
        gain = np.array([c[0]["score"] for c in cs]) - sel
        pa = pc[pc.agent == algo].set_index(["controller", "J"])
        clear = {c: all(pa.loc[(c, j), "high"] < 0 for j in SHOWN) for c in controllers}
        lines.append(f"* {algo}: validation gain over the start {gain.mean():+.4f} against a seed-to-seed "
                     f"range of {sel.max() - sel.min():.4f} ({'larger' if gain.mean() > sel.max() - sel.min() else 'not larger'}); "
                     f"selected validation score {'below' if sel.mean() < b['score'] else 'not below'} the best constant "
                     f"({sel.mean():.4f} against {b['score']:.4f}); on the benchmark J3, J4 and J5 all below, "
                     "intervals clear of zero: " + ", ".join(f"{c} {'yes' if v else 'no'}" for c, v in clear.items()))
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--algos", nargs="+", default=["ppo", "sac", "td3"])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--steps", type=float, default=2e6, help="env steps (0.005 s) per run")
    ap.add_argument("--eval-every", type=float, default=2e5, help="env steps between validations")
    ap.add_argument("--action-repeat", type=int, default=100)
    ap.add_argument("--end-of-record", choices=("truncate", "terminate"), default="truncate")
    ap.add_argument("--base", default=BASE, help="the blend's policy at w = 0")
    ap.add_argument("--target", default=TARGET, help="the blend's policy at w = 1")
    ap.add_argument("--no-time", action="store_true", help="leave elapsed_time out of the observation")
    ap.add_argument("--runs-dir", type=Path, default=ROOT / "runs" / "study")
    ap.add_argument("--tag", default="main", help="sub-folder of this arm under --runs-dir")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" / "learning_study.png")
    ap.add_argument("--report", type=Path, default=ROOT / "docs" / "learning_study.md")
    ap.add_argument("--no-benchmark", action="store_true", help="stop after validation (no test)")
    a = ap.parse_args(argv)
    command = "python benchmarks/learning_study.py " + " ".join(sys.argv[1:] if argv is None else argv)
    arm = a.runs_dir / a.tag
    jobs = [{"algo": algo, "seed": s, "steps": a.steps, "eval_every": a.eval_every,
             "end_of_record": a.end_of_record, "time_field": not a.no_time,
             "action_repeat": a.action_repeat, "out": str(arm / f"{algo}-s{s}"), "command": command,
             "base": a.base, "target": a.target}
            for algo in a.algos for s in a.seeds]
    with ProcessPoolExecutor(max_workers=max(1, a.workers)) as pool:
        timings = [t for t in pool.map(_train_one, jobs) if not t.get("skipped")]
    runs = {algo: [arm / f"{algo}-s{s}" for s in a.seeds] for algo in a.algos}
    curves = {algo: [_curves(r) for r in rs] for algo, rs in runs.items()}
    os.environ.setdefault("MR_ISOLATION_THREADS", "1") if a.workers > 1 else None
    form = f"blend:{a.base}+{a.target}"
    slug = "" if form == FORM else "_" + "".join(c if c.isalnum() else "-" for c in form)
    controls = _validation_controls(a.runs_dir / f"validation_controls{slug}.json", form)
    _figure(a.figure, curves, controls, form)
    if a.no_benchmark:
        for algo, cs in curves.items():
            for i, c in enumerate(cs):
                print(algo, i, "start", round(c[0]["score"], 4), "selected", round(min(p["score"] for p in c), 4))
        print("best constant", controls["best_constant"]["name"], round(controls["best_constant"]["score"], 4))
        return 0
    df = _benchmark(runs, controls["best_constant"]["name"], arm / "benchmark.csv")
    from mr_isolation_env.atomic import write_text_atomic

    text = _report(runs, curves, controls, df, timings, a.figure, command, form)
    write_text_atomic(a.report, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
