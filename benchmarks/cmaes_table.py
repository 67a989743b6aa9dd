"""Tables of the CMA-ES direct policy search (docs/agents.md): every seed's run and the
scripted controllers on the validation suite and on the 14 benchmark cases.

    NUMBA_NUM_THREADS=1 python benchmarks/cmaes_table.py agents/shipped/cmaes_runs/seed*.json

Per-J mean over the seeds with a 95 % Student-t interval (the seeds' benchmark means are
read from their JSON, written by ``python -m agents.search``); the scripted controllers
are evaluated now, with the defaults ``baselines`` has today.
"""

from __future__ import annotations

import json
import sys
from functools import partial

from agents.search.cmaes import t_interval
from agents.search.structured import StructuredPolicy
from baselines import POLICY_NAMES, policy_factory
from mr_isolation_env.criteria.indices import J_NAMES
from mr_isolation_env.evaluation.harness import evaluate


def _row(name: str, vals: dict[str, str]) -> str:
    return f"| {name} | " + " | ".join(vals[k] for k in J_NAMES) + " |"


def main(paths: list[str]) -> None:
    runs = [json.load(open(p)) for p in paths]
    factories = {n: policy_factory(n) for n in POLICY_NAMES}
    for r in runs:
        factories[f"cmaes seed {r['provenance']['seed']}"] = partial(StructuredPolicy.from_env,
                                                                     params=r["params"])
    head = "| policy | " + " | ".join(J_NAMES) + " |\n|---|" + "---:|" * len(J_NAMES)
    for suite in ("out-of-sample-val", "benchmark"):
        df = evaluate(factories, suite=suite)
        means = df.groupby("policy", sort=False)[list(J_NAMES)].mean()
        print(f"\n**{suite}** (mean over {len(df) // len(factories)} cases)\n")
        print(head)
        for name, row in means.iterrows():
            print(_row(name, {k: f"{row[k]:.3f}" for k in J_NAMES}))
        if suite == "benchmark" and len(runs) > 1:
            cells = {}
            for k in J_NAMES:
                m, lo, hi = t_interval([means.loc[f"cmaes seed {r['provenance']['seed']}", k]
                                        for r in runs])
                cells[k] = f"{m:.3f} [{lo:.3f}, {hi:.3f}]"
            print(_row(f"cmaes, mean of {len(runs)} seeds [95 % t]", cells))
    print("\nseed | generations | evaluations | wall (s) | val score | selected gen")
    for r in runs:
        p = r["provenance"]
        print(f"{p['seed']} | {p['generations']} | {p['evaluations']} | {p['wall_s']} | "
              f"{p['val_score']:.4f} | {p['selected_generation']}")


if __name__ == "__main__":
    main(sys.argv[1:])
