"""Speed on an idle and on a busy machine (issue #11): every figure against single-threaded.

    python benchmarks/bench_contention.py [--repeats 3] [--competitors 1] [--fixed-eval]

Figures: the default evaluation (4 scripted policies + uncontrolled, 14 cases), the
native vector env at N = 16 and N = 256, the single env. Each is measured

* idle, and next to ``--competitors`` bounded CPU-bound processes that this script
  starts (a busy loop that ends by itself after 15 minutes at most) and stops;
* in the modes ``auto`` (the package default: serial or parallel chosen per step,
  :mod:`mr_isolation_env.compiled`), ``1 thread`` (``set_threads(1)``, the same as
  ``MR_ISOLATION_THREADS=1``) and, idle, ``fixed`` (the parallel builds wherever there
  are ≥ 8 lanes: the rule before #11). Under contention ``fixed`` is measured for the
  env figures only (the evaluation takes minutes that way; ``--fixed-eval`` adds it).

The modes are interleaved repeat by repeat, so drifting background load affects them
alike; medians are printed, with the time ratio to the single-threaded run (acceptance:
≤ 1.3 under contention) and the load average at the start and end of each phase.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np

from mr_isolation_env import compiled
from mr_isolation_env.evaluation.bench import machine

#: seconds after which a competitor ends by itself (if this script dies first)
COMPETITOR_LIMIT_S = 900
MODES = {"auto": (None, True), "1 thread": (1, True), "fixed": (None, False)}


def _load() -> str:
    with open("/proc/loadavg") as f:
        return f.read().split(" running")[0].strip()


def start_competitors(n: int) -> list[subprocess.Popen]:
    """``n`` busy-loop processes, each ending by itself after COMPETITOR_LIMIT_S."""
    code = ("import time\nend = time.monotonic() + %d\nx = 0\n"
            "while time.monotonic() < end:\n    x += 1\n" % COMPETITOR_LIMIT_S)
    procs = [subprocess.Popen([sys.executable, "-c", code]) for _ in range(n)]
    time.sleep(1.0)
    return procs


def stop_competitors(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        p.terminate()
    for p in procs:
        p.wait(timeout=10)


# -- the figures: each a (prepare → run()) pair; run() returns (seconds, units) --------
def evaluation() -> Callable[[], tuple[float, float]]:
    """The default evaluation (``mr-isolation evaluate``'s table, without rendering)."""
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir))
    from baselines.registry import POLICY_NAMES, policy_factory
    from mr_isolation_env.evaluation.harness import evaluate

    pols = {n: policy_factory(n) for n in POLICY_NAMES}

    def run() -> tuple[float, float]:
        t = time.perf_counter()
        evaluate(pols)
        return time.perf_counter() - t, 1.0
    return run


def vector_env(n: int, steps: int) -> Callable[[], tuple[float, float]]:
    """The native vector env, random actions (one env per mode, reused by its runs)."""
    import gymnasium as gym

    import mr_isolation_env  # noqa: F401

    env = gym.make_vec("MRBaseIsolation-v0", num_envs=n, vectorization_mode="vector_entry_point")
    # the uncontrolled normalisers of every case up front: a lane's first draw of a case
    # would otherwise compute it inside the timed steps of whichever mode meets it first
    getattr(env, "unwrapped", env).warm_normalisers()
    env.reset(seed=0)
    acts = np.random.default_rng(0).uniform(0, 1, (steps, n, 16)).astype(np.float32)

    def run() -> tuple[float, float]:
        t = time.perf_counter()
        for a in acts:
            env.step(a)
        return time.perf_counter() - t, float(steps * n)
    return run


def single_env(steps: int) -> Callable[[], tuple[float, float]]:
    """``gym.make`` env, random actions, resets included (serial by construction)."""
    import gymnasium as gym

    import mr_isolation_env  # noqa: F401

    env = gym.make("MRBaseIsolation-v0")
    env.reset(seed=0)
    for rec in env.unwrapped._records:  # the uncontrolled normalisers, once
        for o in env.unwrapped.config["orientations"]:
            env.reset(seed=0, options={"record": rec, "orientation": o})
    acts = np.random.default_rng(0).uniform(0, 1, (steps, 16)).astype(np.float32)

    def run() -> tuple[float, float]:
        t = time.perf_counter()
        for a in acts:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return time.perf_counter() - t, float(steps)
    return run


FIGURES = {  # name: (factory, unit, per-second figure?)
    "evaluate (default table)": (evaluation, "s", False),
    "vector env N=16": (lambda: vector_env(16, 3000), "env-steps/s", True),
    "vector env N=256": (lambda: vector_env(256, 400), "env-steps/s", True),
    "single env": (lambda: single_env(20_000), "steps/s", True),
}


def _set_mode(mode: str) -> None:
    n, adaptive = MODES[mode]
    compiled.set_threads(n, adaptive=adaptive)


def measure(phase: str, repeats: int, fixed_eval: bool) -> None:
    """Print every figure in every mode of ``phase`` (modes interleaved)."""
    for name, (factory, unit, rate) in FIGURES.items():
        modes = ["auto", "1 thread", "fixed"]
        if phase != "idle" and name.startswith("evaluate") and not fixed_eval:
            modes = ["auto", "1 thread"]
        runs = {}
        for mode in modes:  # a warm-up in each mode (compilation, caches); new objects
            _set_mode(mode)
            runs[mode] = factory()
            runs[mode]()
        times: dict[str, list[float]] = {m: [] for m in modes}
        units = 1.0
        for r in range(repeats):
            for mode in (modes if r % 2 == 0 else modes[::-1]):
                _set_mode(mode)
                t, units = runs[mode]()
                times[mode].append(t)
        ref = float(np.median(times["1 thread"]))
        parts = []
        for mode in modes:
            t = float(np.median(times[mode]))
            value = f"{units / t:,.0f} {unit}" if rate else f"{t:.2f} {unit}"
            parts.append(f"{mode}: {value} (×{t / ref:.2f})")
        print(f"{name:<26} " + "   ".join(parts), flush=True)
    compiled.set_threads(None)
    print(f"   load average at end {_load()}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--competitors", type=int, default=1)
    ap.add_argument("--fixed-eval", action="store_true",
                    help="also time the evaluation with the fixed rule under contention (slow)")
    ap.add_argument("--only", choices=("idle", "contended"), default=None)
    a = ap.parse_args()
    print(machine())
    print(f"threads (auto): {compiled.threads()}; (×r) = time relative to the 1-thread run "
          "of the same phase, medians of", a.repeats)
    if a.only != "contended":
        print(f"## idle: load average (1, 5, 15 min) at start {_load()}", flush=True)
        measure("idle", a.repeats, a.fixed_eval)
    if a.only != "idle":
        procs = start_competitors(a.competitors)
        try:
            print(f"## next to {a.competitors} CPU-bound process(es): load average at start "
                  f"{_load()}", flush=True)
            measure(f"{a.competitors} competitor(s)", a.repeats, a.fixed_eval)
        finally:
            stop_competitors(procs)


if __name__ == "__main__":
    main()
