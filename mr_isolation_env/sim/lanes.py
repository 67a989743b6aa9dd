"""One plant per lane: the native vector env under plant uncertainty or device faults.

:class:`PlantLanes` has the part of :class:`.simulation.Simulator`'s interface the vector
env uses (``step``, ``outputs``, ``reset``, ``u``, ``r``, ``parallel``, ``check_finite``)
over L single-lane simulators, so each lane can step its own perturbed building
(:mod:`mr_isolation_env.plant.uncertainty`), latency and faults (:class:`.actuators.Actuators`,
with the lane's own step count). Lanes are stepped one by one (serial kernels): slower
than the one batched call of a nominal vector env, the price of per-lane constants.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from ..plant.faults import FaultScenario
from ..plant.model import N_DEVICES, BuildingModel
from ..plant.responses import N_OUTPUTS
from ..matrix_exp import on_disk
from ..plant.uncertainty import PlantDraw, draw, perturbed_building
from .actuators import Actuators
from .simulation import DT, N_SUB, Simulator


class PlantLanes:
    """L lanes, lane l on plant ``buildings[l]`` (see module docstring)."""

    parallel = False

    def __init__(self, plant: BuildingModel, n_lanes: int, widths: Mapping[str, float] | None,
                 scenario: FaultScenario | None, dt: float = DT, n_sub: int = N_SUB) -> None:
        self.plant, self.widths, self.scenario = plant, widths, scenario
        self.dt, self.n_sub, self.n_lanes = float(dt), int(n_sub), int(n_lanes)
        L = self.n_lanes
        self.buildings: list[BuildingModel] = [plant] * L
        #: each lane's current draw (None: the configured plant)
        self.draws: list[PlantDraw | None] = [None] * L
        self.sims = [Simulator(plant, 1, dt, n_sub, parallel=False) for _ in range(L)]
        self.acts = [Actuators(1, 0, scenario, dt) for _ in range(L)]
        self.k = np.zeros(L, dtype=np.int64)
        self.u = np.zeros((L, N_DEVICES))
        self.r = np.zeros((L, N_DEVICES))
        self._y = np.zeros((L, N_OUTPUTS))

    def redraw(self, lane: int, rng: np.random.Generator) -> BuildingModel:
        """A new plant draw for ``lane`` (no-op without ``widths``); returns the lane's plant."""
        if self.widths is not None:
            d = draw(self.widths, rng)
            b = perturbed_building(self.plant, d)
            self.draws[lane], self.buildings[lane] = d, b
            with on_disk(False):  # this draw's matrices: memory only (mr_isolation_env/matrix_exp.py)
                self.sims[lane] = Simulator(b, 1, self.dt, self.n_sub, parallel=False)
            self.acts[lane] = Actuators(1, d.latency, self.scenario, self.dt)
        return self.buildings[lane]

    def reset(self, lanes: np.ndarray | None = None) -> None:
        """Put ``lanes`` (bool mask; all by default) at rest, devices reconnected."""
        idx = range(self.n_lanes) if lanes is None else np.flatnonzero(lanes)
        for l in idx:
            self.sims[l].reset()
            self.acts[l].reset(self.sims[l])
            self.k[l] = 0
            self.u[l] = 0.0
            self.r[l] = 0.0

    def step(self, commands: np.ndarray, ag0: np.ndarray, ag1: np.ndarray,
             active: np.ndarray | None = None) -> None:
        """One control step of every active lane, each through its own latency and faults."""
        idx = range(self.n_lanes) if active is None else np.flatnonzero(active)
        for l in idx:
            sim, act = self.sims[l], self.acts[l]
            c = commands[l:l + 1]
            if not act.passthrough:
                c = act.apply(c, int(self.k[l]), sim)
            sim.step(np.ascontiguousarray(c), ag0[l:l + 1], ag1[l:l + 1])
            self.u[l] = sim.u[0]
            self.r[l] = sim.r[0]
            self.k[l] += 1

    def outputs(self) -> np.ndarray:
        """Current response samples (L, N_OUTPUTS)."""
        for l, sim in enumerate(self.sims):
            self._y[l] = sim.outputs()[0]
        return self._y

    def check_finite(self) -> None:
        for l, sim in enumerate(self.sims):
            try:
                sim.check_finite()
            except FloatingPointError as e:
                raise FloatingPointError(f"lane {l}: {e}") from None
