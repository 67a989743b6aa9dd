"""Direct policy search: CMA-ES on the episode J of the structured controller
(:mod:`agents.search.structured`), trained out of sample, selected on validation, tested on the
benchmark.

* **Search space** — the feature weights θ of law (S1) in :mod:`agents.search.structured`
  (``features``: a subset of :data:`agents.search.structured.FEATURES`, the others fixed at
  ``x0``); start ``x0`` = the hierarchical controller (θ_hier = 1, others 0) unless given.
* **Objective** (lower is better), on a set of (record, orientation) cases:

      r_k = mean_cases J_k / t_k,  k ∈ {3, 4, 5}
      f(θ) = max_k r_k + λ · mean_k r_k,  λ = 0.5

  a minimax (the largest ratio counts) plus a smooth mean that keeps the search moving
  when one index dominates. The references t_k (``objective``):

  - ``"classical"`` (the default, O2): t_k = min over {hierarchical, clipped-optimal} of
    that controller's mean J_k *on the same cases* (the generation's minibatch, the
    validation set), so f < 1.5 means every one of J3, J4, J5 is below both classical
    controllers there — the moonshot of issue #18 — with no fixed number in it;
  - ``"targets"`` (O1, issue #13, the shipped ``agent:cmaes``): the fixed targets
    t = (0.55, 0.85, 0.90).
* **Per generation** — ``batch_records`` records drawn from ``train_suite`` (both
  orientations each, the same draw for every member) and the whole population run as
  one compiled batch (member-major lanes, :meth:`StructuredPolicy.population`).
* **Selection** — every ``val_every`` generations, and at the end, the CMA-ES mean is
  scored by (O1) on every case of ``val_suite``; the best of these checkpoints is the
  result (``val_score``). The benchmark is never seen by the search; :func:`main` tests
  the selected parameters on it afterwards and records the means in the JSON.

Command line (see docs/agents.md)::

    python -m agents.search --seeds 0 1 2 --generations 40 --out agents/shipped/cmaes.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from mr_isolation_env.atomic import write_text_atomic
from mr_isolation_env.criteria.indices import J_NAMES, criteria
from mr_isolation_env.evaluation.harness import _cases, make_env
from mr_isolation_env.plant.observation import Sensors
from mr_isolation_env.matrix_exp import on_disk
from mr_isolation_env.plant.uncertainty import PlantDraw, draw, perturbed_building, resolve
from mr_isolation_env.sim.actuators import Actuators
from mr_isolation_env.sim.batch_runner import run_peaks_batch

from .structured import FEATURES, OBSERVATION_FIELDS, StructuredPolicy, default_params, validate_params

#: targets of (O1): mean J3, J4, J5 (issue #13)
TARGETS: dict[str, float] = {"J3": 0.55, "J4": 0.85, "J5": 0.90}
#: weight λ of the mean in (O1) and (O2)
MEAN_WEIGHT = 0.5
#: the objectives' references (module docstring)
OBJECTIVES = ("classical", "targets")
#: the controllers whose per-index best is the reference of (O2)
CLASSICAL = ("hierarchical", "clipped-optimal")
#: the indices the objectives score
SCORED = ("J3", "J4", "J5")
ORIENTATIONS2 = ("FP-x/FN-y", "FP-y/FN-x")
POLICY_PATH = "agents.search.structured:StructuredPolicy"
#: training records are cut at 60 s (the two longer ones, Imperial Valley / Delta 100 s and
#: Denali 90 s, keep every uncontrolled peak: measured, docs/agents.md); saves ~40 % of a
#: generation that draws them. Validation and test use whole records.
TRAIN_MAX_DURATION_S = 60.0


def objective(J: Mapping[str, float] | np.ndarray, targets: Mapping[str, float] = TARGETS,
              mean_weight: float = MEAN_WEIGHT) -> float:
    """(O1) of the mean criteria: ``J`` a mapping {"J3": mean, …} or an array (cases, 9)."""
    if isinstance(J, np.ndarray):
        J = dict(zip(J_NAMES, np.atleast_2d(J).mean(axis=0)))
    r = np.array([J[k] / t for k, t in targets.items()])
    return float(r.max() + mean_weight * r.mean())


def classical_targets(reference: np.ndarray) -> dict[str, float]:
    """(O2)'s references from the classical controllers' J (P, cases, 9) on the scored
    cases: per index the lowest of the controllers' case means."""
    means = np.asarray(reference).mean(axis=1)  # (P, 9)
    return {k: float(means[:, J_NAMES.index(k)].min()) for k in SCORED}


class CaseSet:
    """The (record, orientation) cases of a suite with their uncontrolled peaks cached.

    ``records``: names (default: the whole suite); ``intensity``: record scale factor;
    ``max_duration_s``: records are cut to their first ``max_duration_s`` seconds (s; None:
    whole records) — the uncontrolled normaliser is computed on the same cut record.
    :meth:`run` simulates a population on a subset of the cases in one batch.
    """

    def __init__(self, suite: str, records: Sequence[str] | None = None,
                 orientations: Sequence[str] = ORIENTATIONS2, intensity: float = 1.0,
                 max_duration_s: float | None = None) -> None:
        if max_duration_s is not None and not (max_duration_s > 0):
            raise ValueError(f"max_duration_s must be positive seconds or None, got {max_duration_s}")
        self.suite = suite
        self.env = make_env(suite=suite)
        self.cases = _cases(suite, None, records, orientations)
        n_max = None if max_duration_s is None else int(round(max_duration_s / self.env.model.dt)) + 1
        self.grounds = [np.ascontiguousarray(r.components(o, intensity)[:n_max]) for r, o in self.cases]
        self.unc = run_peaks_batch(self.env.building.uncontrolled(), self.grounds, None)
        names = list(dict.fromkeys(r.name for r, _ in self.cases))
        self.record_names = names
        self._by_record = {n: [i for i, (r, _) in enumerate(self.cases) if r.name == n] for n in names}

    def __len__(self) -> int:
        return len(self.cases)

    def reference(self, idx: Sequence[int] | None = None) -> np.ndarray:
        """J1–J9 (len(CLASSICAL), len(idx), 9) of the classical controllers (default
        settings, nominal plant) on cases ``idx``; computed once for every case, cached."""
        if getattr(self, "_reference", None) is None:
            from baselines.registry import policy_factory

            out = np.empty((len(CLASSICAL), len(self.cases), len(J_NAMES)))
            for p, name in enumerate(CLASSICAL):
                policy = policy_factory(name)(self.env)
                policy = policy.lane_kernel() if hasattr(policy, "lane_kernel") else policy
                policy.reset(len(self.cases))
                peaks = run_peaks_batch(self.env.building, self.grounds, policy,
                                        sensors=self.env.sensors, rng=self.env.np_random)
                for c, (h, u) in enumerate(zip(peaks, self.unc)):
                    Jd = criteria(h, u)
                    out[p, c] = [Jd[k] for k in J_NAMES]
            self._reference = out
        idx = list(range(len(self.cases))) if idx is None else list(idx)
        return self._reference[:, idx]

    def indices(self, record_names: Sequence[str]) -> list[int]:
        """Case indices of the given records (every orientation)."""
        return [i for n in record_names for i in self._by_record[n]]

    def run(self, thetas: np.ndarray, params: Mapping[str, Any] | None = None,
            idx: Sequence[int] | None = None, plant: PlantDraw | None = None) -> np.ndarray:
        """J1–J9 (M, len(idx), 9) of the M weight vectors ``thetas`` on cases ``idx``;
        ``plant``: a draw of the uncertain plant (:mod:`mr_isolation_env.plant.uncertainty`)
        the cases run on, J normalised by that perturbed building's uncontrolled response
        (the policies are still designed on the nominal model)."""
        idx = list(range(len(self.cases))) if idx is None else list(idx)
        thetas = np.atleast_2d(thetas)
        M, n = thetas.shape[0], len(idx)
        policy = StructuredPolicy.population(self.env, thetas, params).lane_kernel()  # compiled
        policy.reset(M * n)
        grounds = [self.grounds[i] for i in idx] * M
        building, sensors, actuators, unc = self.env.building, self.env.sensors, None, self.unc
        if plant is not None:
            building = perturbed_building(building, plant)
            sensors = Sensors(sensors.layout, sensors.noise + plant.sensor_noise,
                              sensors.delay_steps + plant.measurement_delay)
            actuators = Actuators(M * n, plant.latency)
        with on_disk(plant is None):  # a drawn plant's matrices stay in memory (matrix_exp.py)
            if plant is not None:
                unc = dict(zip(idx, run_peaks_batch(building.uncontrolled(), grounds[:n], None)))
            peaks = run_peaks_batch(building, grounds, policy, sensors=sensors,
                                    rng=self.env.np_random, actuators=actuators)
        J = np.empty((M, n, len(J_NAMES)))
        for m in range(M):
            for c, i in enumerate(idx):
                Jd = criteria(peaks[m * n + c], unc[i])
                J[m, c] = [Jd[k] for k in J_NAMES]
        return J


def _means(J: np.ndarray) -> dict[str, float]:
    return {k: float(v) for k, v in zip(J_NAMES, J.mean(axis=0))}


def search(*, seed: int = 0, generations: int = 40, popsize: int = 10, batch_records: int = 8,
           sigma0: float = 0.25, features: Sequence[str] = FEATURES,
           x0: Mapping[str, float] | None = None, params: Mapping[str, Any] | None = None,
           train_suite: str = "out-of-sample-train", val_suite: str = "out-of-sample-val",
           train_records: Sequence[str] | None = None, val_records: Sequence[str] | None = None,
           val_every: int = 4, time_limit_s: float | None = None, bound: float = 5.0,
           train_max_duration_s: float | None = TRAIN_MAX_DURATION_S,
           out: str | Path | None = None, command: str | None = None,
           log: Callable[[str], None] | None = print,
           randomise: str | Mapping[str, Any] | None = None, train_draws: int = 1,
           val_draws: int = 3, objective_form: str = "classical",
           progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """CMA-ES on (O1) over ``features``; returns (and writes to ``out``) the result JSON.

    ``seed``: CMA-ES and minibatch seed; ``generations``: at most this many generations
    (``time_limit_s`` stops earlier); ``popsize``: CMA-ES population; ``batch_records``:
    training records per generation (0 or ≥ the suite: all); ``sigma0``: initial step
    size (in units of θ); ``x0``: start weights (default θ_hier = 1); ``params``: the
    fixed settings of the policy (scales, LQG, ζ); ``bound``: |θ| ≤ bound;
    ``train_max_duration_s``: training records cut to this length (s; validation and test
    always use whole records). ``randomise``: a plant-uncertainty preset or dict
    (docs/robustness.md): each generation runs the population on ``train_draws`` new
    plant draws (the same for every member), and validation on ``val_draws`` fixed draws
    (drawn once from ``seed + 10_000``); the objective is then taken over draws × cases.
    ``objective_form``: ``"classical"`` (O2, references: the classical controllers on the
    same cases, nominal plant) or ``"targets"`` (O1, the fixed targets). ``progress(gen,
    generations)`` after each generation (a time limit may stop before the last).
    """
    import cma

    if objective_form not in OBJECTIVES:
        raise ValueError(f"objective_form: {objective_form!r} is not one of {', '.join(OBJECTIVES)}")
    feats = list(features)
    bad = [f for f in feats if f not in FEATURES]
    if bad or not feats:
        raise ValueError(f"features must be a non-empty subset of {FEATURES}, got {feats}")
    for name, v, lo in (("generations", generations, 1), ("popsize", popsize, 2),
                        ("val_every", val_every, 1)):
        if int(v) != v or v < lo:
            raise ValueError(f"{name} must be an integer ≥ {lo}, got {v!r}")
    if not (sigma0 > 0 and math.isfinite(sigma0)):
        raise ValueError(f"sigma0 must be positive, got {sigma0}")
    base = validate_params(params or {})
    start = dict(x0) if x0 is not None else {"hier": 1.0}
    base["weights"] = validate_params({"weights": start})["weights"]
    full0 = np.array([base["weights"][f] for f in FEATURES])
    pos = [FEATURES.index(f) for f in feats]

    def full(x: np.ndarray) -> np.ndarray:
        t = full0.copy()
        t[pos] = x
        return t

    t0 = time.perf_counter()
    say = log or (lambda s: None)
    train = CaseSet(train_suite, train_records, max_duration_s=train_max_duration_s)
    val = CaseSet(val_suite, val_records)
    rng = np.random.default_rng(seed)
    widths = resolve(randomise)
    for name, v in (("train_draws", train_draws), ("val_draws", val_draws)):
        if int(v) != v or v < 1:
            raise ValueError(f"{name} must be an integer ≥ 1, got {v!r}")
    plant_rng = np.random.default_rng([seed, 7])
    val_rng = np.random.default_rng(seed + 10_000)
    val_plants = [None] if widths is None else [draw(widths, val_rng) for _ in range(int(val_draws))]

    def run_on(cases: CaseSet, thetas, idx, plants):
        return np.concatenate([cases.run(thetas, base, idx, plant=p) for p in plants], axis=1)

    def targets_of(cases: CaseSet, idx) -> dict[str, float]:
        if objective_form == "targets":
            return TARGETS
        return classical_targets(cases.reference(idx))

    n_rec = len(train.record_names)
    k = n_rec if batch_records <= 0 or batch_records >= n_rec else int(batch_records)
    opts = {"seed": int(seed) + 1, "popsize": int(popsize), "verbose": -9,
            "bounds": [-bound, bound]}
    es = cma.CMAEvolutionStrategy(full0[pos].tolist(), sigma0, opts)
    evaluations, val_evaluations = 0, 0
    curve: list[list[float]] = []
    best: dict[str, Any] = {"val_score": math.inf}

    def validate(gen: int) -> None:
        nonlocal val_evaluations, best
        theta = full(np.asarray(es.mean))
        Jv = run_on(val, theta[None], None, val_plants)[0]
        val_evaluations += len(val) * len(val_plants)
        s = objective(Jv, val_targets)
        curve.append([evaluations, s])
        say(f"gen {gen:3d}  evals {evaluations:6d}  val {s:.4f}  J3/J4/J5 "
            + "/".join(f"{Jv[:, j].mean():.3f}" for j in (2, 3, 4))
            + f"  sigma {es.sigma:.3f}  {time.perf_counter() - t0:.0f} s")
        if s < best["val_score"]:
            best = {"val_score": s, "theta": theta, "generation": gen, "val_J": _means(Jv)}

    val_targets = targets_of(val, None)
    say(f"objective {objective_form}: validation references "
        + "/".join(f"{val_targets[k]:.3f}" for k in SCORED))
    validate(0)
    gen = 0
    for gen in range(1, generations + 1):
        names = rng.choice(train.record_names, size=k, replace=False)
        idx = train.indices(list(names))
        X = es.ask()
        plants = ([None] if widths is None else
                  [draw(widths, plant_rng) for _ in range(int(train_draws))])
        J = run_on(train, np.array([full(np.asarray(x)) for x in X]), idx, plants)
        tk = targets_of(train, idx)
        f = [objective(J[m], tk) for m in range(len(X))]
        es.tell(X, f)
        evaluations += len(X) * len(idx) * len(plants)
        elapsed = time.perf_counter() - t0
        last = gen == generations or (time_limit_s is not None and elapsed > time_limit_s)
        if gen % val_every == 0 or last:
            validate(gen)
        if progress is not None:
            progress(gen, generations)
        if last:
            break
    wall = time.perf_counter() - t0
    result_params = dict(base)
    result_params["weights"] = {f: float(v) for f, v in zip(FEATURES, best["theta"])}
    result = {
        "kind": "structured",
        "policy": POLICY_PATH,
        "params": result_params,
        "env_config": {"observation": list(OBSERVATION_FIELDS)},
        "objective": ({"form": "max_k r_k + lambda*mean_k r_k, r_k = mean J_k / target_k",
                       "targets": TARGETS, "lambda": MEAN_WEIGHT} if objective_form == "targets" else
                      {"form": "max_k r_k + lambda*mean_k r_k, r_k = mean J_k / min over "
                               "classical controllers of their mean J_k on the same cases",
                       "reference": list(CLASSICAL), "indices": list(SCORED),
                       "validation_references": {k: round(v, 5) for k, v in val_targets.items()},
                       "lambda": MEAN_WEIGHT}),
        "provenance": {
            "command": command or "agents.search.cmaes.search(...)",
            "seed": int(seed), "evaluations": int(evaluations),
            "val_evaluations": int(val_evaluations), "generations": int(gen),
            "selected_generation": int(best["generation"]), "popsize": int(popsize),
            "batch_records": int(k), "sigma0": float(sigma0), "features": feats,
            "x0": {f: float(full0[FEATURES.index(f)]) for f in feats},
            "wall_s": round(wall, 1), "train_suite": train_suite, "val_suite": val_suite,
            "train_max_duration_s": train_max_duration_s,
            "train_records": list(train_records) if train_records else None,
            "val_records": list(val_records) if val_records else None,
            "val_score": float(best["val_score"]),
            "randomise": randomise if widths is not None else None,
            "train_draws": int(train_draws) if widths is not None else None,
            "val_draws": int(val_draws) if widths is not None else None,
            "objective_form": objective_form,
        },
        "validation": {k2: round(v, 5) for k2, v in best["val_J"].items()},
        "learning_curve": [[int(e), round(float(s), 5)] for e, s in curve],
    }
    if out is not None:
        write_result(out, result)
    return result


def write_result(path: str | Path, result: Mapping[str, Any]) -> Path:
    """Write a result JSON atomically (compact, sorted within params)."""
    return write_text_atomic(path, json.dumps(result, indent=1) + "\n")


def load_result(path: str | Path) -> dict[str, Any]:
    """Read a result JSON; ``ValueError`` if it is not a structured-policy result."""
    data = json.loads(Path(path).read_text())
    if data.get("kind") != "structured" or "params" not in data:
        raise ValueError(f"{path} is not a structured-policy result (kind 'structured' with params)")
    validate_params(data["params"])
    return data


def policy_from_result(env, data: Mapping[str, Any]) -> StructuredPolicy:
    """The policy of a result JSON (already loaded) for ``env``."""
    return StructuredPolicy.from_env(env, data["params"])


def benchmark_means(params: Mapping[str, Any]) -> tuple[dict[str, float], np.ndarray]:
    """Final test: mean J1–J9 over the 14 benchmark cases and the (14, 9) table."""
    bench = CaseSet("benchmark")
    theta = np.array([[validate_params(params)["weights"][f] for f in FEATURES]])
    J = bench.run(theta, params)[0]
    return _means(J), J


def t_interval(x: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """Mean and Student-t interval of ``x`` (over seeds)."""
    from scipy import stats

    x = np.asarray(x, dtype=float)
    m = float(x.mean())
    if len(x) < 2:
        return m, m, m
    h = float(stats.t.ppf(0.5 + level / 2, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return m, m - h, m + h


def main(argv: Sequence[str] | None = None, progress: Callable[[int, int], None] | None = None) -> int:
    """Run the search for several seeds, ship the best by validation, test on the benchmark;
    ``progress(done, total)`` in generations over all seeds."""
    ap = argparse.ArgumentParser(prog="python -m agents.search", description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--generations", type=int, default=40)
    ap.add_argument("--popsize", type=int, default=10)
    ap.add_argument("--batch-records", type=int, default=8)
    ap.add_argument("--sigma0", type=float, default=0.25)
    ap.add_argument("--features", nargs="+", default=list(FEATURES))
    ap.add_argument("--val-every", type=int, default=4)
    ap.add_argument("--time-limit", type=float, default=None, help="seconds per seed")
    ap.add_argument("--train-suite", default="out-of-sample-train")
    ap.add_argument("--val-suite", default="out-of-sample-val")
    ap.add_argument("--runs-dir", default=None, help="folder for every seed's JSON")
    ap.add_argument("--out", default=None, help="the shipped JSON (best seed by validation)")
    ap.add_argument("--randomise", default=None, help="plant-uncertainty preset (docs/robustness.md)")
    ap.add_argument("--train-draws", type=int, default=1, help="plant draws per generation")
    ap.add_argument("--val-draws", type=int, default=3, help="fixed plant draws of the validation")
    ap.add_argument("--x0-from", default=None, help="start from the weights of this result JSON")
    ap.add_argument("--objective", choices=OBJECTIVES, default="classical",
                    help="classical: J3/J4/J5 relative to the best classical controller on the same "
                         "cases (O2); targets: the fixed targets 0.55/0.85/0.90 (O1)")
    ap.add_argument("--combine", nargs="+", default=None, metavar="JSON",
                    help="no search: combine the result JSONs of seeds run apart into --out")
    a = ap.parse_args(argv)
    if a.combine:
        if not a.out:
            ap.error("--combine needs --out")
        best = combine_seeds([json.loads(Path(f).read_text()) for f in a.combine])
        write_result(a.out, best)
        print(f"shipped seed {best['provenance']['seed']} (best validation) to {a.out}")
        return 0
    start = load_result(a.x0_from)["params"] if a.x0_from else None  # its weights and settings
    command = "python -m agents.search " + " ".join(sys.argv[1:] if argv is None else argv)
    results = []
    total = len(a.seeds) * a.generations
    for i, s in enumerate(a.seeds):
        seed_progress = None if progress is None else \
            (lambda g, _n, i=i: progress(i * a.generations + g, total))
        r = search(seed=s, progress=seed_progress, generations=a.generations, popsize=a.popsize,
                   batch_records=a.batch_records, sigma0=a.sigma0, features=a.features,
                   val_every=a.val_every, time_limit_s=a.time_limit, train_suite=a.train_suite,
                   val_suite=a.val_suite, command=command, randomise=a.randomise,
                   train_draws=a.train_draws, val_draws=a.val_draws,
                   x0=start["weights"] if start else None, objective_form=a.objective,
                   params={k: v for k, v in start.items() if k != "weights"} if start else None)
        # final test only: the benchmark never enters the search or the selection
        bm, _ = benchmark_means(r["params"])
        r["benchmark"] = {k: round(v, 5) for k, v in bm.items()}
        results.append(r)
        if progress is not None:
            progress((i + 1) * a.generations, total)
        print(f"seed {s}: val {r['provenance']['val_score']:.4f}  benchmark J3/J4/J5 "
              f"{bm['J3']:.3f}/{bm['J4']:.3f}/{bm['J5']:.3f}  wall {r['provenance']['wall_s']} s",
              flush=True)
        if a.runs_dir:
            Path(a.runs_dir).mkdir(parents=True, exist_ok=True)
            write_result(Path(a.runs_dir) / f"seed{s}.json", r)
    best = combine_seeds(results)
    if a.out:
        write_result(a.out, best)
        print(f"shipped seed {best['provenance']['seed']} (best validation) to {a.out}")
    return 0


def combine_seeds(results: Sequence[Mapping[str, Any]], log: Callable[[str], None] | None = print) -> dict[str, Any]:
    """The seed with the best validation score, with every seed's validation score and
    benchmark means beside it (``"seeds"``) when there are several; ``log`` gets the
    per-index mean and t-interval over seeds."""
    if not results:
        raise ValueError("no search results to combine")
    seeds = [r["provenance"]["seed"] for r in results]
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds repeat among the results: {seeds}")
    missing = [r["provenance"]["seed"] for r in results if "benchmark" not in r]
    if missing:
        raise ValueError(f"results of seed(s) {missing} have no benchmark means (run through main)")
    best = dict(min(results, key=lambda r: r["provenance"]["val_score"]))
    if len(results) > 1:
        best["seeds"] = {"seeds": seeds,
                         "val_score": [r["provenance"]["val_score"] for r in results],
                         "benchmark": {k: [r["benchmark"][k] for r in results] for k in J_NAMES}}
        for k in J_NAMES:
            m, lo, hi = t_interval(best["seeds"]["benchmark"][k])
            if log:
                log(f"{k}: mean {m:.3f}  95% t-interval [{lo:.3f}, {hi:.3f}]")
    return best


if __name__ == "__main__":
    raise SystemExit(main())
