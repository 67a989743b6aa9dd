"""Seconds to simulate the 7 records × 2 orientations under passive-on, one lane each (serial)
and all 14 as one batch."""
import time

import numpy as np

from mr_isolation_env.evaluation.bench import machine
from mr_isolation_env.ground_motions import ORIENTATIONS, load_suite
from mr_isolation_env.plant.model import BuildingModel
from mr_isolation_env.sim.simulation import simulate, simulate_batch

if __name__ == "__main__":
    print(machine())
    m = BuildingModel()
    grounds = [np.ascontiguousarray(r.components(o)) for o in ORIENTATIONS for r in load_suite("benchmark")]

    def on(obs):
        return np.ones(np.shape(obs)[:-1] + (16,))

    simulate(m, grounds[0][:200], on)
    for label, fn in (("one record at a time", lambda: [simulate(m, g, on) for g in grounds]),
                      ("one batch of 14 lanes", lambda: simulate_batch(m, grounds, on))):
        times = []
        for _ in range(3):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        print(f"passive-on, 14 cases, {label}: median {np.median(times):.2f} s")
