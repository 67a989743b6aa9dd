"""Train, select and ship the SB3 agents of issue #27 item 7: three seeds per family.

    python benchmarks/ship_sb3_agents.py [--families sac-scratch sac-over-cmaes-classical
        td3-over-cmaes-classical]
        [--seeds 0 1 2] [--workers 2] [--runs runs/shipped-sb3] [--scale 1.0] [--no-ship]

A family is one arm of ``benchmarks/scale_study.py`` (the issue's setting: observation
``base_disp,base_vel,force,ground_acc,elapsed_time`` with a frame stack of 4, hold 10,
reward J3 + J4 + J5, nominal plant, plain critic unless the family says otherwise) with one
algorithm, budget and validation interval (:data:`FAMILIES`):

* ``sac-scratch``: SAC on the voltage action, no base controller (``sac.yml``);
* ``sac-over-cmaes-classical``: SAC on the residual over ``agent:cmaes-classical``
  (neutral action a = 0 is the law), ``sac.yml``;
* ``td3-over-cmaes-classical``: TD3 on the same residual, ``td3.yml`` with the privileged
  critic and the penalty towards the neutral action β = 0.4 (TD3+BC's default;
  :mod:`agents.sb3.neutral_penalty`), 1 M decisions — the arm of
  ``scale_study.py --tag over-td3`` that validated best (docs/learning_study.md).

Each seed trains on ``out-of-sample-train`` with validation on ``out-of-sample-val`` from
step 0; its best validation point is its model. The family's agent is the seed with the
best validation score. Nothing is trained or selected on the benchmark's records: the
benchmark's 14 cases are evaluated once per selected model, after the selection, and
recorded in the shipped JSON (``benchmark_mean``, ``benchmark_cases``) so that a test can
check the package reproduces them. Ships ``agent:NAME`` (the best seed) and
``agent:NAME-sK`` for every seed into ``agents/shipped`` (:func:`agents.sb3.shipping.ship_run`),
and prints (``--report``: also writes) a markdown report for docs/agents.md: validation
start and selected score per seed, the controls' validation scores, the benchmark means over
seeds and cases with two-level bootstrap intervals beside the controls, and the paired
differences against hierarchical, clipped-optimal, ``agent:cmaes-classical`` and the best
constant action of the family's form (the grid of ``scale_study.py``, chosen on
``out-of-sample-val``; cached in ``RUNS/NAME/controls.json``). Training is resumable: a seed whose run
folder says ``done`` for the same budget is not trained again.
"""
from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

#: name -> arm of scale_study.py, algorithm, decisions per seed, validations after step 0
#: (every 50 k decisions from scratch, every 25 k over the law)
FAMILIES: dict[str, dict[str, Any]] = {
    "sac-scratch": {"arm": "scratch", "algo": "sac", "decisions": 1_200_000, "val_points": 24},
    "sac-over-cmaes-classical": {"arm": "over-cmaes-classical", "algo": "sac",
                                 "decisions": 300_000, "val_points": 12},
    "td3-over-cmaes-classical": {"arm": "over-cmaes-classical", "algo": "td3",
                                 "decisions": 1_000_000, "val_points": 20, "critic": True,
                                 "penalty": 0.4},
}
SHOWN = ("J3", "J4", "J5")
#: the controls of the report: the classical controllers and the best law
CONTROLS = ("hierarchical", "clipped-optimal", "agent:cmaes-classical")


def _benchmark(runs: dict[str, list[Path]], seeds: list[int], constants: list[str]):
    """One batched evaluation of every seed's selected model, the controls and the families'
    best constant actions on the benchmark's 14 cases (after the selection); returns the table
    and the seed labels."""
    from mr_isolation_env.evaluation.harness import evaluate
    from mr_isolation_env.policy_names import policy_factory

    labels = {name: [f"{name}-s{s}" for s in seeds] for name in runs}
    factories = {lab: policy_factory(f"sb3:{run}") for name, rs in runs.items()
                 for lab, run in zip(labels[name], rs)}
    factories.update({c: policy_factory(c) for c in (*CONTROLS, *constants)})
    return evaluate(factories), labels


def _ship(name: str, runs: list[Path], seeds: list[int], labels: list[str], df, family: dict[str, Any],
          command: str) -> None:
    """Ship every seed (``agent:NAME-sK``) and the family's best by validation (``agent:NAME``)."""
    from agents.sb3.loading import shipped_dir
    from agents.sb3.shipping import ship_run
    from mr_isolation_env.atomic import write_text_atomic
    from mr_isolation_env.criteria.indices import J_NAMES

    metas = [json.loads((r / "agent.json").read_text()) for r in runs]
    scores = [m["best"]["score"] for m in metas]
    best = min(range(len(runs)), key=lambda i: scores[i])
    for i, (run, seed, meta, label) in enumerate(zip(runs, seeds, metas, labels)):
        rows = df[df.policy == label]
        cases = [{"record": r.record, "orientation": r.orientation,
                  **{j: round(float(getattr(r, j)), 6) for j in J_NAMES}} for r in rows.itertuples()]
        mean = {j: round(float(rows[j].mean()), 6) for j in J_NAMES}
        at = meta["best"]["timesteps"]
        note = (f"issue #27 item 7: {family['algo'].upper()} {name}, seed {seed} of {seeds}, "
                f"{meta['timesteps']:,} decisions; selected at {at:,} decisions by validation "
                f"(out-of-sample-val, J3+J4+J5 = {scores[i]:.4f}; 0 = the untrained start)")
        ship_run(run, label, note,
                 extra={"benchmark_mean": mean, "benchmark_cases": cases, "family_command": command})
    entry = json.loads((shipped_dir() / f"{labels[best]}.json").read_text())
    entry["note"] = (f"the best of seeds {seeds} by validation score (out-of-sample-val): seed "
                     f"{seeds[best]}; " + entry["note"])
    write_text_atomic(shipped_dir() / f"{name}.json", json.dumps(entry, indent=1, default=str))


def report(runs: dict[str, list[Path]], seeds: list[int], labels: dict[str, list[str]], df,
           controls: dict[str, dict[str, Any]]) -> str:
    """Markdown: validation per seed and of the controls, benchmark means [95 %] and paired
    differences; ``controls`` maps a family to its ``scale_study.validation_controls``."""
    from mr_isolation_env.evaluation.comparison import paired_comparison, seed_summary, summary_markdown
    from scale_study import control_lines, paired_rows

    lines = ["| agent | seed | validation start | selected (at decisions) |", "|---|---:|---:|---:|"]
    for name, rs in runs.items():
        for seed, run in zip(seeds, rs):
            m = json.loads((run / "agent.json").read_text())
            lines.append(f"| {name} | {seed} | {m['learning_curve'][0]['score']:.3f} | "
                         f"{m['best']['score']:.3f} ({m['best']['timesteps']:,}) |")
    lines += ["", *control_lines(controls)]
    consts = [v["best_constant"]["name"] for v in controls.values()]
    lines += ["", "Benchmark, 14 cases, mean over seeds and cases [95 % bootstrap]:", "",
              summary_markdown(seed_summary(df, labels), df, (*CONTROLS, *dict.fromkeys(consts))).rstrip(), "",
              "Paired differences agent − controller, mean [95 % bootstrap], cases lower:", "",
              "| agent | controller | " + " | ".join(SHOWN) + " |", "|---|---|" + "---:|" * len(SHOWN)]
    for name in runs:
        lines += paired_rows(paired_comparison(df, {name: labels[name]},
                                               (*CONTROLS, controls[name]["best_constant"]["name"])))
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--families", nargs="+", default=list(FAMILIES), choices=list(FAMILIES))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--runs", type=Path, default=ROOT / "runs" / "shipped-sb3")
    ap.add_argument("--scale", type=float, default=1.0, help="budget factor (smoke tests)")
    ap.add_argument("--no-ship", action="store_true", help="train only")
    ap.add_argument("--report", type=Path, help="also write the markdown report here")
    a = ap.parse_args(argv)
    if a.workers < 1 or not a.scale > 0 or len(set(a.seeds)) != len(a.seeds):
        ap.error("--workers ≥ 1, --scale > 0 and distinct --seeds")
    command = "python benchmarks/ship_sb3_agents.py " + " ".join(argv if argv is not None else sys.argv[1:])
    from scale_study import _train_one, job_of

    jobs, runs = [], {}
    for name in a.families:
        f = FAMILIES[name]
        decisions = max(1, int(f["decisions"] * a.scale))
        runs[name] = [a.runs / name / f"s{s}" for s in a.seeds]
        jobs += [job_of(f["arm"], "nominal", f.get("critic", False), f["algo"], s, 10, decisions,
                        f["val_points"], command, out=r, penalty=f.get("penalty", 0.0))
                 for s, r in zip(a.seeds, runs[name])]
    with ProcessPoolExecutor(max_workers=a.workers) as pool:
        for t in pool.map(_train_one, jobs):
            print(json.dumps(t), file=sys.stderr, flush=True)
    if a.no_ship:
        return 0
    from scale_study import validation_controls

    controls = {name: validation_controls(a.runs / name / "controls.json", FAMILIES[name]["arm"])
                for name in a.families}
    df, labels = _benchmark(runs, a.seeds, sorted({v["best_constant"]["name"] for v in controls.values()}))
    for name in a.families:
        _ship(name, runs[name], a.seeds, labels[name], df, FAMILIES[name], command)
    text = report(runs, a.seeds, labels, df, controls)
    if a.report is not None:
        from mr_isolation_env.atomic import write_text_atomic

        write_text_atomic(a.report, text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
