"""Accuracy and speed against the integration sub-step count ``n_sub`` (SPEC §1.4, §9).

    python benchmarks/bench_substeps.py [--repeats 3]

For n_sub = 8, 4 (the default), 2 and 1 sub-steps per 0.005 s control step it prints

* the error against the tight reference (:mod:`mr_isolation_env.sim.reference`,
  solve_ivp) on El Centro FP-y/FN-x, first 12 s, passive-on: base-displacement and
  device-force histories, as % of their peaks (§9 asks < 1 %);
* the change of the J indices against n_sub = 16 on the 14 benchmark cases: for
  passive-off/on the largest per-case change (§9: halving the sub-step, < 0.5 %), for
  hierarchical and clipped-optimal the largest change of a 7-record mean (§9: < 1 %);
* speed, modes interleaved over ``--repeats`` (medians): the default evaluation
  table, the vector env at N = 16 and 256, one lane of the plant's kernel (serial);
* the bound on what a cheaper Bouc–Wen update could gain: the kernel with one RK4 step
  per sub-step (``w_step`` → ∞, not accurate: a lower bound on the damper's cost).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir))

from baselines.registry import policy_factory  # noqa: E402
from mr_isolation_env.evaluation.bench import machine  # noqa: E402
from mr_isolation_env.evaluation.harness import evaluate, make_env  # noqa: E402
from mr_isolation_env.ground_motions import get_record  # noqa: E402
from mr_isolation_env.sim.reference import device_forces, reference_constant_voltage  # noqa: E402
from mr_isolation_env.sim.simulation import DT, Simulator, simulate  # noqa: E402

N_SUBS = (8, 4, 2, 1)
J = [f"J{i}" for i in range(1, 10)]
POLICIES = ("passive-off", "passive-on", "hierarchical", "clipped-optimal")


def reference_errors(model) -> dict[int, tuple[float, float]]:
    g = np.ascontiguousarray(get_record("El Centro").components("FP-y/FN-x")[: int(12 / DT) + 1])
    sol = reference_constant_voltage(model, g, (len(g) - 1) * DT)
    base_ref, r_ref = sol.y[24:26].T, device_forces(model, sol.y)
    out = {}
    for n_sub in N_SUBS:
        h = simulate(model, g, lambda obs: np.ones(16), n_sub=n_sub)
        e_base = np.abs(h["base"][:, :2] - base_ref).max() / np.abs(base_ref).max()
        e_force = np.abs(-h["force"].T - r_ref).max() / np.abs(r_ref).max()
        out[n_sub] = (100 * e_base, 100 * e_force)
    return out


def j_changes() -> dict[int, dict[str, float]]:
    pols = {n: policy_factory(n) for n in POLICIES}
    ref = evaluate(pols, n_sub=16)
    out = {}
    for n_sub in N_SUBS:
        df = evaluate(pols, n_sub=n_sub)
        row = {}
        for name in POLICIES:
            a = df[df.policy == name]
            b = ref[ref.policy == name]
            if name.startswith("passive"):
                row[name] = 100 * np.abs(a[J].to_numpy() / b[J].to_numpy() - 1).max()
            else:
                ma = a.groupby("orientation")[J].mean().to_numpy()
                mb = b.groupby("orientation")[J].mean().to_numpy()
                row[name] = 100 * np.abs(ma / mb - 1).max()
        out[n_sub] = row
    return out


def speeds(repeats: int) -> dict[str, dict[int, float]]:
    import gymnasium as gym

    import mr_isolation_env  # noqa: F401

    model = make_env().building
    g = np.asarray(get_record("Kobe").components("FP-x/FN-y"))
    G = np.ascontiguousarray(np.repeat(g[:, None, :], 32, axis=1))
    cmds = np.random.default_rng(0).uniform(0, 1, (4000, 32, 16))
    pols = {n: policy_factory(n) for n in POLICIES}
    envs = {}
    for n_sub in N_SUBS:
        for n in (16, 256):
            e = gym.make_vec("MRBaseIsolation-v0", num_envs=n, vectorization_mode="vector_entry_point",
                             n_sub=n_sub)
            e.unwrapped.warm_normalisers()
            e.reset(seed=0)
            envs[n_sub, n] = e
    acts = {n: np.random.default_rng(0).uniform(0, 1, (400 if n == 256 else 3000, n, 16)).astype(np.float32)
            for n in (16, 256)}

    def kernel(n_sub: int, w_step: float | None = None) -> float:
        sim = Simulator(model, 32, n_sub=n_sub, parallel=False, **({} if w_step is None else {"w_step": w_step}))
        t = time.perf_counter()
        for k in range(4000):
            sim.step(cmds[k], G[k], G[k + 1])
        return (time.perf_counter() - t) / (4000 * 32) * 1e6

    def vec(n_sub: int, n: int) -> float:
        t = time.perf_counter()
        for a in acts[n]:
            envs[n_sub, n].step(a)
        return acts[n].shape[0] * n / (time.perf_counter() - t)

    def ev(n_sub: int) -> float:
        t = time.perf_counter()
        evaluate(pols, n_sub=n_sub)
        return time.perf_counter() - t

    figures = {"evaluate (default table), s": ev, "vector env N=16, env-steps/s": lambda s: vec(s, 16),
               "vector env N=256, env-steps/s": lambda s: vec(s, 256),
               "kernel, µs per lane-step (serial)": kernel,
               "kernel with w_step → ∞ (bound), µs per lane-step": lambda s: kernel(s, 1e9)}
    for f in figures.values():  # warm-up (compilation)
        f(4)
    res: dict[str, dict[int, list[float]]] = {k: {s: [] for s in N_SUBS} for k in figures}
    for r in range(repeats):
        for n_sub in (N_SUBS if r % 2 == 0 else N_SUBS[::-1]):
            for k, f in figures.items():
                res[k][n_sub].append(f(n_sub))
    return {k: {s: float(np.median(v)) for s, v in d.items()} for k, d in res.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    print(machine())
    model = make_env().building
    cols = "".join(f"{'n_sub ' + str(s):>12}" for s in N_SUBS)
    print(f"\n## accuracy (%)\n{'':<52}{cols}")
    ref = reference_errors(model)
    print(f"{'vs solve_ivp, base displacement history':<52}" + "".join(f"{ref[s][0]:12.3f}" for s in N_SUBS))
    print(f"{'vs solve_ivp, device force history':<52}" + "".join(f"{ref[s][1]:12.3f}" for s in N_SUBS))
    ch = j_changes()
    for name in POLICIES:
        what = "max per-case ΔJ" if name.startswith("passive") else "max Δ(7-record mean J)"
        print(f"{'vs n_sub 16, ' + name + ', ' + what:<52}" + "".join(f"{ch[s][name]:12.3f}" for s in N_SUBS))
    print(f"\n## speed (medians of {a.repeats}, interleaved)\n{'':<52}{cols}")
    for k, d in speeds(a.repeats).items():
        print(f"{k:<52}" + "".join(f"{d[s]:12,.2f}" if d[s] < 100 else f"{d[s]:12,.0f}" for s in N_SUBS))


if __name__ == "__main__":
    main()
