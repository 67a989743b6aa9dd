"""Env-steps per second of the native vector env (vector_entry_point), N = 256."""
import sys

from mr_isolation_env.bench import machine, vector_steps_per_second

if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 256
    print(machine())
    print(f"vector env N={n}: {vector_steps_per_second(n, 400, repeats=5):,.0f} env-steps/s (median of 5)")
