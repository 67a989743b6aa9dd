"""Validation J against training steps, for the README's learning-curve figure.

    python benchmarks/learning_curves.py OUT.png RUN [RUN ...] [--search agents/shipped/cmaes.json]

Each RUN is a training run folder (its ``agent.json`` holds the validation learning
curve: mean J over ``out-of-sample-val``, both orientations, every ``eval_freq`` steps);
runs whose folder names differ only by a ``_sN`` seed suffix are drawn in one colour.
``--search`` adds a direct-policy-search result's curve (validation score against
simulated episode steps). The scripted controllers' validation values are drawn as
horizontal lines.
"""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path


def main(argv: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mr_isolation_env.atomic import write_atomic_with
    from mr_isolation_env.criteria.indices import J_NAMES
    from mr_isolation_env.evaluation.harness import evaluate
    from mr_isolation_env.policy_names import scripted_factories

    out, rest = Path(argv[0]), argv[1:]
    search = None
    if "--search" in rest:
        i = rest.index("--search")
        search, rest = Path(rest[i + 1]), rest[:i] + rest[i + 2:]
    shown = ("J3", "J4", "J5")
    fig, axes = plt.subplots(1, len(shown), figsize=(12, 3.6), sharex=False)
    colours: dict[str, str] = {}
    meta: dict = {"spec": {}}
    for run in map(Path, rest):
        meta = json.loads((run / "agent.json").read_text())
        curve = meta.get("learning_curve") or []
        group = re.sub(r"_s\d+$", "", run.name)
        first = group not in colours
        c = colours.setdefault(group, f"C{len(colours)}")
        for ax, j in zip(axes, shown):
            ax.plot([p["timesteps"] * meta["spec"]["action_repeat"] for p in curve], [p[j] for p in curve],
                    "o-", color=c, alpha=0.8, label=group if first else None)
    if search is not None:
        data = json.loads(search.read_text())
        pts = data.get("learning_curve_J") or []
        for ax, j in zip(axes, shown):
            if pts:
                ax.plot([p["env_steps"] for p in pts], [p[j] for p in pts], "s-", color="k",
                        label="CMA-ES structured")
    val = meta["spec"].get("val_suite") or "out-of-sample-val"
    df = evaluate(scripted_factories(), suite=val)
    means = df.groupby("policy", sort=False)[list(J_NAMES)].mean()
    for ax, j in zip(axes, shown):
        for k, (name, row) in enumerate(means.iterrows()):
            if name in ("hierarchical", "clipped-optimal"):
                ax.axhline(row[j], ls="--", color=f"C{5 + k}", label=name)
        ax.set_title(f"{j} on {val} (mean of 14 cases)")
        ax.set_xlabel("env steps (0.005 s each)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    write_atomic_with(out, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    print(out)


if __name__ == "__main__":
    main(sys.argv[1:])
