"""The learning study of issue #27 in one resumable command: SB3 from scratch and over the best
law, with and without a privileged critic, nominal and under ``moderate``, at the scale of the
public PPO study on MR-damped buildings.

    python benchmarks/scale_study.py                                   # the whole study
    python benchmarks/scale_study.py --algos sac --arms scratch --plants nominal \\
        --critic both --seeds 0 1 2 --scale 0.1 --tag reduced          # a tenth of one arm

**Arms** (every combination of the options; each run a folder, skipped when done):

* ``--arms``: ``scratch`` — the voltage action (a ∈ [−1, 1]¹⁶ → v = (a + 1)/2 of 10 V, SPEC
  §3), no base controller; ``over-cmaes-classical`` — ``residual`` over
  ``agent:cmaes-classical`` (v = clip(v_A + 0.5·a, 0, 1)), whose neutral action a = 0 (SB3's
  initial mean) is the best law search found.
* ``--plants``: ``nominal``, or ``moderate`` (the env's ``randomise`` preset, a new plant
  draw at every reset; docs/robustness.md).
* ``--critic``: ``off``, ``on`` (``AgentSpec.privileged_critic``: the critic also sees the
  plant's true state and draw, the running peaks and RMS and the elapsed fraction; the actor
  measurements only) or ``both`` (the ablation).
* ``--neutral-penalty β …`` (TD3 only): the actor's loss drawn towards the neutral action
  with weight β (TD3+BC's form, :mod:`agents.sb3.neutral_penalty`); β = 0 (default) is plain
  TD3, and each β > 0 is an arm whose folders end in ``-penβ``.
* ``--algos`` × ``--seeds``; ``--decisions`` per algorithm (default 4 M PPO, 2 M SAC/TD3,
  times ``--scale``); ``--hold`` control steps per decision (default 10: 0.05 s).

Every agent observes ``base_disp, base_vel, force, ground_acc, elapsed_time`` with a frame
stack of 4 (the issue's settings) and is rewarded by the negative increment of J3 + J4 + J5
(docs/env.md); hyper-parameters are ``agents/hyperparams/<algo>.yml`` (SAC's became 64 lanes
on 2026-12-24, TD3's on 2026-12-25; the full-scale SAC runs of 2026-12-21 ran the former one,
now ``sac_small.yml``; each run's agent.json records the hyper-parameters it ran). Training is on
``out-of-sample-train``, validation on ``out-of-sample-val`` at step 0 (the agent's start) and
``--val-points`` times more, selection by the validation score s = J3 + J4 + J5, and the 14
benchmark cases are tested once, never trained or selected on.

**Controls** (validation and benchmark): hierarchical, clipped-optimal, ``agent:cmaes-classical``
and the best constant action of each arm's form (grid: ``scaled:passive-on@s``, s ∈ {0, ¼, ½,
¾, 1}, for the voltage form; ``residual:agent:cmaes-classical@r``, r ∈ {−½, −¼, 0, ¼, ½}, for
the residual). Under ``moderate`` the selected agents and the controls are evaluated on the
benchmark's 14 cases over ``--draws`` plant draws (default 20, seed 0): mean and p90 of J3–J5.

Output: ``--report`` (markdown: validation table, benchmark seed means with two-level bootstrap
intervals, paired differences, the moderate table, the targets met or not) and ``--figure``
(validation score per decision and per hour of wall time, mean and range over seeds), both
written atomically and regenerated from the run folders alone.
"""
from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Sequence

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

OBSERVATION = ("base_disp", "base_vel", "force", "ground_acc", "elapsed_time")
WEIGHTS = {"J3": 1.0, "J4": 1.0, "J5": 1.0}
SHOWN = ("J3", "J4", "J5")
DECISIONS = {"ppo": 4e6, "sac": 2e6, "td3": 2e6, "a2c": 4e6}
BEST_LAW = "agent:cmaes-classical"
CLASSICAL = ("hierarchical", "clipped-optimal")
#: arm -> (AgentSpec fields, constant-grid pattern, grid values)
ARMS: dict[str, tuple[dict[str, Any], str, tuple[float, ...]]] = {
    "scratch": ({"action": "voltage"}, "scaled:passive-on", (0.0, 0.25, 0.5, 0.75, 1.0)),
    "over-cmaes-classical": ({"action": "residual", "base": BEST_LAW, "residual_scale": 0.5},
                             f"residual:{BEST_LAW}", (-0.5, -0.25, 0.0, 0.25, 0.5)),
}
PLANTS: dict[str, dict[str, Any]] = {"nominal": {}, "moderate": {"randomise": "moderate"}}


def spec_of(arm: str, plant: str, critic: bool, algo: str, hold: int):
    """The agent of one arm (module docstring)."""
    from agents.spec import AgentSpec

    fields, _, _ = ARMS[arm]
    return AgentSpec(algorithm=algo, observation=OBSERVATION, frame_stack=4, action_repeat=hold,
                     reward_weights=dict(WEIGHTS), privileged_critic=critic,
                     env_extra=dict(PLANTS[plant]), **fields)


def job_of(arm: str, plant: str, critic: bool, algo: str, seed: int, hold: int, decisions: int,
           val_points: int, command: str, out: Path | None = None, time_limit: float | None = None,
           penalty: float = 0.0) -> dict[str, Any]:
    """One training job for :func:`_train_one` (picklable; ``out``: its run folder, set later
    by :func:`run_dir` where None)."""
    return {"arm": arm, "plant": plant, "critic": critic, "algo": algo, "seed": seed, "hold": hold,
            "decisions": decisions, "val_points": val_points, "time_limit": time_limit,
            "command": command, "penalty": penalty, "out": None if out is None else str(out)}


def run_dir(runs: Path, job: dict[str, Any]) -> Path:
    critic = "critic" if job["critic"] else "plain"
    pen = f"-pen{job['penalty']:g}" if job.get("penalty") else ""
    return (runs / f"{job['arm']}-{job['plant']}-{critic}-hold{job['hold']}{pen}"
            / f"{job['algo']}-s{job['seed']}")


def _is_done(out: Path, decisions: int) -> bool:
    meta = out / "agent.json"
    if not meta.is_file():
        return False
    m = json.loads(meta.read_text())
    return m.get("status") in ("done", "interrupted") and m.get("requested_timesteps") == decisions


def _train_one(job: dict[str, Any]) -> dict[str, Any]:
    os.environ.setdefault("MR_ISOLATION_THREADS", "1")
    from agents.sb3.train import train

    out = Path(job["out"])
    if _is_done(out, job["decisions"]):
        return {"out": str(out), "skipped": True}
    spec = spec_of(job["arm"], job["plant"], job["critic"], job["algo"], job["hold"])
    hp = None
    if job.get("penalty"):  # the algorithm's YAML with TD3's neutral_penalty (agents.sb3.neutral_penalty)
        from agents.sb3.zoo import load_hyperparams

        hp = {**load_hyperparams(job["algo"]), "neutral_penalty": job["penalty"]}
    t0 = time.perf_counter()
    res = train(spec, job["decisions"], out=out, seed=job["seed"], hyperparams=hp,
                eval_freq=max(1, job["decisions"] // job["val_points"]), tensorboard=False,
                command=job["command"], validate_at_start=True, time_limit_s=job["time_limit"])
    return {"out": str(out), "wall_s": round(time.perf_counter() - t0, 1),
            "env_steps_per_s": res.env_steps_per_s}


def curve_of(run: Path) -> list[dict[str, Any]]:
    """A run's validation curve (agent.json), each point with its decisions and, where the run
    recorded it, the wall time (s) since training began."""
    meta = json.loads((run / "agent.json").read_text())
    return [{**p, "decisions": p["timesteps"]} for p in meta["learning_curve"]]


def validation_controls(cache: Path, arm: str) -> dict[str, Any]:
    """The controls' validation J (mean over ``out-of-sample-val``), cached in ``cache``."""
    if cache.is_file():
        return json.loads(cache.read_text())
    from agents.sb3.constant import constant_grid, score_of
    from agents.search.cmaes import CaseSet
    from mr_isolation_env.atomic import write_text_atomic
    from mr_isolation_env.criteria.indices import J_NAMES
    from mr_isolation_env.evaluation.harness import evaluate
    from mr_isolation_env.policy_names import policy_factory

    _, pattern, values = ARMS[arm]
    grid = constant_grid(pattern, values, weights=WEIGHTS, cases=CaseSet("out-of-sample-val"))
    names = (*CLASSICAL, BEST_LAW)
    df = evaluate({n: policy_factory(n) for n in names}, suite="out-of-sample-val")
    out = {"best_constant": grid["best"], "grid": grid["points"], "controls": {}}
    for n in names:
        means = df[df.policy == n][list(J_NAMES)].mean()
        out["controls"][n] = {"J": {j: float(means[j]) for j in J_NAMES},
                              "score": score_of({j: float(means[j]) for j in J_NAMES}, WEIGHTS)}
    write_text_atomic(cache, json.dumps(out, indent=1) + "\n")
    return out


def _evaluate_cached(cache: Path, factories_of, names: Sequence[str], robust: dict | None):
    import pandas as pd

    from mr_isolation_env.atomic import write_text_atomic

    if cache.is_file():
        df = pd.read_csv(cache)
        if set(names) <= set(df["policy"]):
            return df
    if robust is None:
        from mr_isolation_env.evaluation.harness import evaluate

        df = evaluate(factories_of(names), suite="benchmark")
    else:
        from mr_isolation_env.evaluation.robustness import evaluate_robustness

        df = evaluate_robustness(factories_of(names), **robust)
    write_text_atomic(cache, df.to_csv(index=False))
    return df


def _factories(labels: dict[str, str]):
    from mr_isolation_env.policy_names import policy_factory

    return lambda names: {n: policy_factory(labels.get(n, n)) for n in names}


def moderate_table(df, groups: dict[str, list[str]], controls: Sequence[str]) -> list[str]:
    """Mean and p90 over (draw, case) of J3–J5 under ``moderate``: per controller, and per
    agent group the mean over seeds with the seeds' range."""
    import numpy as np

    def stats(p: str) -> dict[str, tuple[float, float]]:
        g = df[df.policy == p]
        return {j: (float(g[j].mean()), float(np.percentile(g[j], 90))) for j in SHOWN}

    lines = ["| policy | " + " | ".join(f"{j} mean | {j} p90" for j in SHOWN) + " |",
             "|---|" + "---:|" * (2 * len(SHOWN))]
    for c in controls:
        s = stats(c)
        lines.append(f"| {c} | " + " | ".join(f"{s[j][0]:.3f} | {s[j][1]:.3f}" for j in SHOWN) + " |")
    for g, members in groups.items():
        per = [stats(m) for m in members]
        cells = []
        for j in SHOWN:
            for k in (0, 1):
                v = np.array([s[j][k] for s in per])
                cells.append(f"{v.mean():.3f} [{v.min():.3f}, {v.max():.3f}]")
        lines.append(f"| {g} ({len(members)} seeds) | " + " | ".join(cells) + " |")
    return lines


def figure(path: Path, curves: dict[str, list[list[dict]]], controls: dict[str, dict]) -> None:
    """Validation score against decisions and against wall hours, per arm (mean, range)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from mr_isolation_env.atomic import write_atomic_with

    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2))
    for c, (arm, runs) in enumerate(curves.items()):
        runs = [r for r in runs if r]
        if not runs:
            continue
        n = min(len(r) for r in runs)
        Y = np.array([[p["score"] for p in r[:n]] for r in runs])
        for ax, key, scale in ((axes[0], "decisions", 1.0), (axes[1], "wall_s", 1 / 3600)):
            if not all(key in p for r in runs for p in r[:n]):
                continue
            X = np.array([[p[key] * scale for p in r[:n]] for r in runs]).mean(axis=0)
            ax.plot(X, Y.mean(axis=0), "o-", ms=3, color=f"C{c}", label=f"{arm} ({len(runs)} seeds)")
            ax.fill_between(X, Y.min(axis=0), Y.max(axis=0), color=f"C{c}", alpha=0.2)
    first = next(iter(controls.values()), None)
    for ax in axes:
        if first is not None:
            for (name, v), ls in zip(first["controls"].items(), ("--", ":", "-.")):
                ax.axhline(v["score"], color="k", ls=ls, lw=1, label=name)
        for arm, v in controls.items():  # each form's best constant action (grey, dotted)
            best = v["best_constant"]
            ax.axhline(best["score"], color="0.5", ls=(0, (1, 3)), lw=1.2,
                       label=f"best constant of {arm}: {best['name']}")
        ax.set_ylabel("validation J3 + J4 + J5 (14 cases)")
        ax.grid(alpha=0.3)
    axes[0].set_xlabel("decisions")
    axes[1].set_xlabel("wall time (h), validation included")
    axes[0].legend(fontsize=7)
    fig.suptitle("issue #27 study: the first point of every curve is the agent's start", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=100))


def control_lines(controls: dict[str, dict[str, Any]]) -> list[str]:
    """One markdown bullet per arm: its best constant and the controls' validation scores
    (``controls``: arm -> :func:`validation_controls`)."""
    out = []
    for arm, v in controls.items():
        b = v["best_constant"]
        out.append(f"* {arm}: best constant `{b['name']}` s = {b['score']:.3f}; " + "; ".join(
            f"{n} s = {c['score']:.3f}" for n, c in v["controls"].items()))
    return out


def paired_rows(pc) -> list[str]:
    """Markdown rows ``| agent | controller | J3 | J4 | J5 |`` of a
    :func:`~mr_isolation_env.evaluation.comparison.paired_comparison` table: mean difference
    [95 % interval] and cases where the agent is lower."""
    rows = []
    for (agent, ctrl), g in pc.groupby(["agent", "controller"], sort=False):
        g = g.set_index("J")
        rows.append(f"| {agent} | {ctrl} | " + " | ".join(
            f"{g.loc[j, 'mean_diff']:+.3f} [{g.loc[j, 'low']:+.3f}, {g.loc[j, 'high']:+.3f}] "
            f"{int(g.loc[j, 'wins'])}/{int(g.loc[j, 'cases'])}" for j in SHOWN) + " |")
    return rows


def report(groups: dict[str, list[Path]], curves, controls, bench, moderate, command: str,
           figure_path: Path) -> str:
    """The markdown report (module docstring), every verdict computed from the tables."""
    import numpy as np

    from mr_isolation_env.evaluation.comparison import paired_comparison, seed_summary, summary_markdown

    labels = {g: [f"{g}/s{i}" for i in range(len(rs))] for g, rs in groups.items() if rs}
    arm_of = {g: g.split("/")[0].split("-nominal")[0].split("-moderate")[0] for g in groups}
    lines = ["# Learning study at scale (issue #27)", "",
             f"Produced by `{command}` ({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}).",
             f"Figure: [{figure_path.name}](figures/{figure_path.name}).", "",
             "Score s = J3 + J4 + J5, mean J over `out-of-sample-val` (14 cases); lower is better.", "",
             "## Validation: start, selected, controls", "",
             "| group | seed | decisions | start s | selected s (at decisions) | wall (h) |",
             "|---|---:|---:|---:|---:|---:|"]
    for g, cs in curves.items():
        for i, c in enumerate(cs):
            if not c:
                continue
            sel = min(c, key=lambda p: p["score"])
            m = json.loads((groups[g][i] / "agent.json").read_text())
            lines.append(f"| {g} | {i} | {c[-1]['decisions']:,} | {c[0]['score']:.3f} | "
                         f"{sel['score']:.3f} ({sel['decisions']:,}) | {m.get('wall_s', 0) / 3600:.2f} |")
    lines += [""]
    lines += control_lines(controls)
    if bench is None:
        return "\n".join(lines) + "\n"
    consts = sorted({v["best_constant"]["name"] for v in controls.values()})
    ctrls = [*CLASSICAL, BEST_LAW, *consts]
    summary = seed_summary(bench, labels)
    lines += ["", "## Benchmark (14 cases; tested once, never trained or selected on)", "",
              summary_markdown(summary, bench, ctrls).rstrip(), "",
              "Paired differences agent − controller, mean over cases [95 % bootstrap] and cases lower:", "",
              "| group | controller | " + " | ".join(SHOWN) + " |", "|---|---|" + "---:|" * len(SHOWN)]
    pc = paired_comparison(bench, labels, [*CLASSICAL, BEST_LAW])
    lines += paired_rows(pc)
    lines += ["", "## Targets (computed from the tables)", ""]
    mean_of = {p: bench[bench.policy == p][list(SHOWN)].mean() for p in ctrls}
    for g, members in labels.items():
        agent_means = np.array([bench[bench.policy == m][list(SHOWN)].mean().to_numpy() for m in members])
        after0 = all(min(c, key=lambda p: p["score"])["decisions"] > 0 for c in curves[g] if c)
        if arm_of[g] == "scratch":
            for ctrl in CLASSICAL:
                below = bool((agent_means.mean(axis=0) < mean_of[ctrl].to_numpy()).all())
                lines.append(f"* {g}: selected after step 0 in every seed: {'yes' if after0 else 'no'}; "
                             f"seed-mean J3, J4, J5 each below {ctrl}'s: {'yes' if below else 'no'} ("
                             + ", ".join(f"{j} {a:.3f} vs {b:.3f}" for j, a, b in
                                         zip(SHOWN, agent_means.mean(axis=0), mean_of[ctrl])) + ")")
        else:
            pa = pc[(pc.agent == g) & (pc.controller == BEST_LAW)].set_index("J")
            clear = all(pa.loc[j, "high"] < 0 for j in SHOWN)
            lines.append(f"* {g}: below {BEST_LAW} on J3, J4 and J5 with paired intervals clear of zero: "
                         f"{'yes' if clear else 'no'} (" + ", ".join(
                             f"{j} {pa.loc[j, 'mean_diff']:+.3f} [{pa.loc[j, 'low']:+.3f}, {pa.loc[j, 'high']:+.3f}]"
                             for j in SHOWN) + ")")
    if moderate is not None:
        df, draws = moderate
        mlabels = {g: m for g, m in labels.items() if "-moderate-" in g}
        lines += ["", f"## Under `moderate` ({draws} plant draws, seed 0, the 14 benchmark cases)", "",
                  *moderate_table(df, mlabels, [*CLASSICAL, BEST_LAW]), ""]
        for g, members in mlabels.items():
            ok = []
            for j in SHOWN:
                for stat in ("mean", "p90"):
                    f = (lambda x: x.mean()) if stat == "mean" else (lambda x: np.percentile(x, 90))
                    best = min(f(df[df.policy == c][j]) for c in CLASSICAL)
                    agent = np.mean([f(df[df.policy == m][j]) for m in members])
                    ok.append(agent <= best)
            lines.append(f"* {g}: mean and p90 of J3–J5 at or below the best classical controller's "
                         f"(per index): {sum(ok)}/{len(ok)} {'(met)' if all(ok) else '(not met)'}")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--algos", nargs="+", default=["ppo", "sac", "td3"])
    ap.add_argument("--arms", nargs="+", default=list(ARMS), choices=list(ARMS))
    ap.add_argument("--plants", nargs="+", default=list(PLANTS), choices=list(PLANTS))
    ap.add_argument("--critic", choices=("off", "on", "both"), default="both")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--hold", type=int, nargs="+", default=[10], help="control steps per decision")
    ap.add_argument("--scale", type=float, default=1.0, help="times the default decisions per run")
    ap.add_argument("--val-points", type=int, default=20, help="validations after step 0, per run")
    ap.add_argument("--time-limit", type=float, default=None, help="seconds per run (then saved, 'interrupted')")
    ap.add_argument("--draws", type=int, default=20, help="plant draws of the moderate evaluation")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs-dir", type=Path, default=ROOT / "runs" / "scale_study")
    ap.add_argument("--tag", default="main")
    ap.add_argument("--figure", type=Path, default=ROOT / "docs" / "figures" / "learning_study_scale.png")
    ap.add_argument("--report", type=Path, default=ROOT / "docs" / "learning_study_scale.md")
    ap.add_argument("--no-benchmark", action="store_true", help="stop after validation")
    ap.add_argument("--neutral-penalty", type=float, nargs="+", default=[0.0],
                    help="TD3's penalty towards the neutral action β, one arm per value "
                         "(agents.sb3.neutral_penalty; 0: none); the run folders of β > 0 get "
                         "a '-penβ' suffix")
    a = ap.parse_args(argv)
    if a.scale <= 0 or a.val_points < 1 or a.workers < 1 or any(h < 1 for h in a.hold):
        ap.error("--scale must be > 0, --val-points, --workers and --hold ≥ 1")
    from agents.sb3.neutral_penalty import check_neutral_penalty

    try:
        for algo, beta in itertools.product(a.algos, a.neutral_penalty):
            check_neutral_penalty(beta, algo)
    except ValueError as e:
        ap.error(f"--neutral-penalty: {e}")
    command = "python benchmarks/scale_study.py " + " ".join(sys.argv[1:] if argv is None else argv)
    runs = a.runs_dir / a.tag
    critics = {"off": [False], "on": [True], "both": [False, True]}[a.critic]
    jobs = [job_of(arm, plant, critic, algo, s, h, int(DECISIONS[algo] * a.scale), a.val_points,
                   command, time_limit=a.time_limit, penalty=beta)
            for arm, plant, critic, h, algo, s, beta in itertools.product(
                a.arms, a.plants, critics, a.hold, a.algos, a.seeds, a.neutral_penalty)]
    for j in jobs:
        j["out"] = str(run_dir(runs, j))
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        for t in pool.map(_train_one, jobs):
            print(json.dumps(t), flush=True)
    groups: dict[str, list[Path]] = {}
    for j in jobs:
        out = Path(j["out"])
        groups.setdefault(f"{out.parent.name}/{j['algo']}", []).append(out)
    curves = {g: [curve_of(r) for r in rs] for g, rs in groups.items()}
    controls = {arm: validation_controls(a.runs_dir / f"validation_controls_{arm}.json", arm) for arm in a.arms}
    figure(a.figure, curves, controls)
    labels = {f"{g}/s{i}": f"sb3:{r}" for g, rs in groups.items() for i, r in enumerate(rs)}
    bench = moderate = None
    if not a.no_benchmark:
        names = [*CLASSICAL, BEST_LAW, *sorted({v["best_constant"]["name"] for v in controls.values()}),
                 *labels]
        bench = _evaluate_cached(runs / "benchmark.csv", _factories(labels), names, None)
        mod = [n for n in labels if "-moderate-" in n]
        if mod:
            names = [*CLASSICAL, BEST_LAW, *mod]
            df = _evaluate_cached(runs / f"moderate_{a.draws}.csv", _factories(labels), names,
                                  {"randomise": "moderate", "draws": a.draws, "seed": 0})
            moderate = (df, a.draws)
    from mr_isolation_env.atomic import write_text_atomic

    text = report(groups, curves, controls, bench, moderate, command, a.figure)
    write_text_atomic(a.report, text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
