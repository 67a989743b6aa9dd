"""The best constant action of an action form: a grid search on validation (issue #18).

A learned agent acting through a form (:mod:`baselines.forms`) must beat the best it could
do *without* looking at the state: the form held at one constant value for the whole
record. This module scores a grid of constant values on a suite (default
``out-of-sample-val``, both orientations) and returns the best by the score the agent is
selected on, s = Σ_j w_j · mean J_j (the env's reward weights; SPEC §6, docs/env.md).

Grid: for a form with one or two values (``blend``/``gains`` per direction, ``modulate``
of one or two weights) every combination of ``values``; with more (per location or per
device) the same value for every group (the diagonal), said in the result. Every grid
point runs as lanes of one compiled batch (grid-major: lanes [g·n, (g+1)·n) hold point
g), ``chunk`` points per batch; the inner policies run once per step for all lanes.

    python -m agents.sb3.constant "blend:hierarchical+agent:cmaes" --values 0 0.25 0.5 0.75 1
    python -m agents.sb3.constant "gains:hierarchical" --values 0.5 1 1.5 --weights J3=1 J4=1 J5=1

The benchmark suite is refused: a control chosen on the test records would not be one.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from baselines.forms import FORM_PREFIXES, FormAdapter, _top_level, form_of, parse_form_name
from mr_isolation_env.atomic import write_text_atomic
from mr_isolation_env.criteria.indices import J_NAMES, criteria
from mr_isolation_env.sim.batch_runner import run_peaks_batch

from ..search.cmaes import CaseSet

#: the value a form name gets when given without one (its neutral, physical units)
NEUTRAL_VALUE = {"blend": "0", "gains": "1", "residual": "0", "scaled": "1"}


def form_name(pattern: str, values: Sequence[float]) -> str:
    """``pattern`` (a form name with or without ``@VALUES``) with ``values`` put in."""
    head = _head(pattern)
    kind = head.partition(":")[0]
    if kind == "modulate":
        feats = list(parse_form_name(pattern).values)
        return head + "@" + "/".join(f"{f}={v:g}" for f, v in zip(feats, values))
    return head + "@" + "/".join(f"{v:g}" for v in values)


def _head(pattern: str) -> str:
    kind = pattern.partition(":")[0]
    if kind not in FORM_PREFIXES:
        raise ValueError(f"{pattern!r} is not an action form name ({', '.join(FORM_PREFIXES)})")
    try:
        parse_form_name(pattern)
    except ValueError:
        if kind == "modulate":
            raise
        pattern = f"{pattern}@{NEUTRAL_VALUE[kind]}"
        parse_form_name(pattern)  # a bad inner part raises here
    rest = pattern.partition(":")[2]
    return kind + ":" + rest[:_top_level(rest, "@")[-1]]


def grid_points(pattern: str, values: Sequence[float]) -> tuple[list[tuple[float, ...]], str]:
    """The grid's physical value tuples and its kind (``"product"`` or ``"diagonal"``)."""
    vals = [float(v) for v in values]
    if not vals:
        raise ValueError("values: give at least one grid value")
    kind = pattern.partition(":")[0]
    if kind == "modulate":
        n = len(parse_form_name(pattern).values)
    else:
        try:  # the pattern's own values say the groups (one value: per direction)
            parsed = parse_form_name(pattern)
        except ValueError:
            parsed = parse_form_name(f"{_head(pattern)}@{NEUTRAL_VALUE[kind]}")
        form, _ = form_of(parsed)
        groups = getattr(form, "groups", None)
        n = {"direction": 2, "location": 8, "device": 16}.get(groups, 1) if groups else 1
        if kind in ("residual", "scaled"):
            n = 1
    if n <= 2:
        return [tuple(p) for p in itertools.product(vals, repeat=n)], "product"
    return [tuple([v] * n) for v in vals], "diagonal"


class _GridPolicy:
    """One form over its policies with a constant action per block of ``n`` lanes."""

    def __init__(self, adapter: FormAdapter, actions: np.ndarray, n: int) -> None:
        self.adapter = adapter
        self.lane_actions = np.repeat(actions, n, axis=0)

    def reset(self, n_lanes: int = 1) -> None:
        self.adapter.reset(n_lanes)

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.adapter.observe(obs)
        return self.adapter.commands(self.lane_actions)


def score_of(means: Mapping[str, float], weights: Mapping[str, float]) -> float:
    """s = Σ_j w_j · mean J_j."""
    return float(sum(float(w) * means[j] for j, w in weights.items()))


def constant_grid(pattern: str, values: Sequence[float], *, suite: str = "out-of-sample-val",
                  records: Sequence[str] | None = None, weights: Mapping[str, float] | None = None,
                  chunk: int = 12, cases: CaseSet | None = None) -> dict[str, Any]:
    """Score every constant value of the form ``pattern`` on ``suite`` (module docstring).

    ``weights``: the score's J weights (default: the env's reward weights); ``cases``: an
    already built :class:`~agents.search.cmaes.CaseSet` (reused across calls). Returns a dict
    with every grid point (values, mean J1–J9, score) and ``best``.
    """
    from mr_isolation_env.envs.env import DEFAULT_REWARD_WEIGHTS
    from .loading import policy_factory

    if suite == "benchmark":
        raise ValueError("suite: 'benchmark' holds the test records; choose the constant on "
                         "validation records (e.g. 'out-of-sample-val')")
    w = dict(DEFAULT_REWARD_WEIGHTS if weights is None else weights)
    bad = [j for j in w if j not in J_NAMES]
    if bad:
        raise ValueError(f"weights: unknown index {bad}; valid: {', '.join(J_NAMES)}")
    if not isinstance(chunk, int) or chunk < 1:
        raise ValueError(f"chunk must be a whole number ≥ 1, got {chunk!r}")
    points, grid_kind = grid_points(pattern, values)
    t0 = time.perf_counter()
    cs = cases or CaseSet(suite, records)
    n = len(cs)
    rows = []
    for start in range(0, len(points), chunk):
        block = points[start:start + chunk]
        forms = [form_of(parse_form_name(form_name(pattern, p))) for p in block]
        form = forms[0][0]
        actions = np.array([a for _, a in forms])
        inner = parse_form_name(form_name(pattern, block[0])).inner
        adapter = FormAdapter(form, [policy_factory(name)(cs.env) for name in inner])
        policy = _GridPolicy(adapter, actions, n)
        policy.reset(len(block) * n)
        peaks = run_peaks_batch(cs.env.building, cs.grounds * len(block), policy.act,
                                sensors=cs.env.sensors, rng=cs.env.np_random)
        for g, p in enumerate(block):
            J = np.array([[criteria(peaks[g * n + c], cs.unc[c])[j] for j in J_NAMES] for c in range(n)])
            means = {j: float(v) for j, v in zip(J_NAMES, J.mean(axis=0))}
            rows.append({"values": list(p), "name": form_name(pattern, p), "J": means,
                         "score": score_of(means, w)})
    best = min(rows, key=lambda r: r["score"])
    return {"form": _head(pattern), "grid": grid_kind, "suite": suite,
            "records": list(records) if records else None, "cases": n, "weights": w,
            "points": rows, "best": best, "wall_s": round(time.perf_counter() - t0, 1)}


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents.sb3.constant", description=__doc__.split("\n")[0])
    ap.add_argument("form", help="a form name, e.g. 'blend:hierarchical+agent:cmaes'")
    ap.add_argument("--values", type=float, nargs="+", required=True, help="grid values (physical)")
    ap.add_argument("--suite", default="out-of-sample-val")
    ap.add_argument("--records", nargs="+", default=None)
    ap.add_argument("--weights", nargs="+", default=None, help="J weights, e.g. J3=1 J4=1 J5=1")
    ap.add_argument("--out", type=Path, default=None, help="write the result JSON here (atomically)")
    a = ap.parse_args(argv)
    weights = None
    if a.weights:
        weights = {}
        for item in a.weights:
            j, eq, v = item.partition("=")
            if not eq:
                ap.error(f"--weights: {item!r} is not J=w")
            weights[j] = float(v)
    try:
        res = constant_grid(a.form, a.values, suite=a.suite, records=a.records, weights=weights)
    except (ValueError, KeyError) as exc:
        ap.error(str(exc.args[0] if exc.args else exc))
    for r in sorted(res["points"], key=lambda r: r["score"])[:10]:
        print(f"{r['name']:50s} score {r['score']:.4f}  J3/J4/J5 "
              + "/".join(f"{r['J'][j]:.3f}" for j in ("J3", "J4", "J5")))
    print(f"best: {res['best']['name']}  ({len(res['points'])} points, {res['wall_s']} s)")
    if a.out:
        write_text_atomic(a.out, json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
