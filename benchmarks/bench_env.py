"""Steps per second of gym.make("MRBaseIsolation-v0") under random actions.

    python benchmarks/bench_env.py              # the benchmark structure and records (shipped)
    python benchmarks/bench_env.py published    # the 'published' reconstruction
"""
import sys

from mr_isolation_env.evaluation.bench import env_steps_per_second, machine

if __name__ == "__main__":
    cfg = {"structure": sys.argv[1] if len(sys.argv) > 1 else "benchmark"}
    print(machine(), cfg)
    print(f"gym.make env: {env_steps_per_second(20_000, repeats=5, config=cfg):,.0f} steps/s (median of 5)")
