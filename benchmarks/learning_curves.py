"""Validation against training effort, for the README's learning-curve figure.

    python benchmarks/learning_curves.py OUT.png --runs RUN [RUN ...] --search JSON [JSON ...]

Panels 1–3: validation J3, J4, J5 (mean over the 14 ``out-of-sample-val`` cases) of SB3
training runs (each run folder's ``agent.json`` holds its learning curve) against env
steps (0.005 s each); runs whose names differ only by a ``-sN``/``_sN`` seed suffix share
a colour. Panel 4: the validation objective of CMA-ES direct policy searches (their
JSONs' ``learning_curve``: [training episodes, objective]) against training episodes.
Dashed lines: the scripted controllers on the same validation cases.
"""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path


def _args(argv: list[str]) -> tuple[Path, list[Path], list[Path]]:
    out, runs, search, cur = Path(argv[0]), [], [], None
    for a in argv[1:]:
        if a in ("--runs", "--search"):
            cur = runs if a == "--runs" else search
        else:
            cur.append(Path(a))
    return out, runs, search


def main(argv: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from agents.search.cmaes import objective
    from mr_isolation_env.atomic import write_atomic_with
    from mr_isolation_env.criteria.indices import J_NAMES
    from mr_isolation_env.evaluation.harness import evaluate
    from mr_isolation_env.policy_names import scripted_factories

    out, runs, searches = _args(argv)
    shown = ("J3", "J4", "J5")
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6))
    colours: dict[str, str] = {}
    for run in runs:
        meta = json.loads((run / "agent.json").read_text())
        group = re.sub(r"[-_]s\d+$", "", run.name)
        first = group not in colours
        c = colours.setdefault(group, f"C{len(colours)}")
        x = [p["timesteps"] * meta["spec"]["action_repeat"] for p in meta["learning_curve"]]
        for ax, j in zip(axes, shown):
            ax.plot(x, [p[j] for p in meta["learning_curve"]], "o-", color=c, alpha=0.8,
                    label=f"PPO {group}" if first else None)
    for k, path in enumerate(searches):
        curve = json.loads(path.read_text())["learning_curve"]
        axes[3].plot([p[0] for p in curve], [p[1] for p in curve], "s-", color=f"C{3 + k}",
                     alpha=0.8, label=f"CMA-ES {path.stem}")
    df = evaluate(scripted_factories(), suite="out-of-sample-val")
    means = df.groupby("policy", sort=False)[list(J_NAMES)].mean()
    for name, style in (("hierarchical", "k--"), ("clipped-optimal", "k:")):
        for ax, j in zip(axes, shown):
            ax.axhline(means.loc[name, j], color=style[0], ls=style[1:], label=name)
        axes[3].axhline(objective(means.loc[name].to_dict()), color=style[0], ls=style[1:], label=name)
    for ax, j in zip(axes, shown):
        ax.set_title(f"PPO: validation {j}")
        ax.set_xlabel("env steps (0.005 s)")
    axes[3].set_title("CMA-ES: validation objective (O1)")
    axes[3].set_xlabel("training episodes")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    write_atomic_with(out, lambda tmp: fig.savefig(tmp, format="png", dpi=100))
    print(out)


if __name__ == "__main__":
    main(sys.argv[1:])
