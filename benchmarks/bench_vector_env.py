"""Env-steps per second of the native vector env (vector_entry_point), N = 256.

    python benchmarks/bench_vector_env.py [N] [structure: benchmark (default) | published | path]
"""
import sys

from mr_isolation_env.evaluation.bench import machine, vector_steps_per_second

if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 256
    cfg = {"structure": sys.argv[2] if len(sys.argv) > 2 else "benchmark"}
    print(machine(), cfg)
    print(f"vector env N={n}: {vector_steps_per_second(n, 400, repeats=5, config=cfg):,.0f} env-steps/s (median of 5)")
