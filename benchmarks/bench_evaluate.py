"""Wall time of the full default evaluation (7 records × 2 orientations × 4 policies + uncontrolled)."""
import sys
import time

import numpy as np

from baselines.registry import POLICY_NAMES, policy_factory
from mr_isolation_env.evaluation.bench import machine
from mr_isolation_env.evaluation.harness import evaluate

if __name__ == "__main__":
    kw = {}
    if len(sys.argv) > 1:  # a structure name or path (default: the benchmark's, shipped)
        kw = {"structure": sys.argv[1]}
    pols = {n: policy_factory(n) for n in POLICY_NAMES}
    print(machine())
    t = time.perf_counter()
    evaluate(pols, **kw)
    print(f"first call (compilation/cache load included): {time.perf_counter() - t:.2f} s")
    times = []
    for _ in range(5):
        t = time.perf_counter()
        evaluate(pols, **kw)
        times.append(time.perf_counter() - t)
    print(f"evaluate: median {np.median(times):.2f} s, min {min(times):.2f} s over 5 runs")
