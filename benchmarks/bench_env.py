"""Steps per second of gym.make("MRBaseIsolation-v0") under random actions."""
from mr_isolation_env.bench import env_steps_per_second, machine

if __name__ == "__main__":
    print(machine())
    print(f"gym.make env: {env_steps_per_second(20_000, repeats=5):,.0f} steps/s (median of 5)")
