"""Between the controller's commands and the plant: latency and device faults.

:class:`Actuators` holds the commands for ``latency`` whole control steps (a
sensor-to-actuator latency: the command computed at t_k reaches the drivers at
t_{k+latency}; 0 V before the first one arrives) and then applies the faults of a
:class:`~mr_isolation_env.plant.faults.FaultScenario`: a stuck device's command is
replaced by 0 or 1 from the fault's onset step on; a disconnected device has its force
functions zeroed in the simulator at the onset (:meth:`.simulation.Simulator.disconnect`).
All lanes share the step index (the batched runner and the single env).
"""

from __future__ import annotations

import numpy as np

from ..plant.faults import FaultScenario


class Actuators:
    """Latency (steps ≥ 0) and faults between commands and plant for ``n_lanes`` lanes."""

    def __init__(self, n_lanes: int, latency: int = 0, scenario: FaultScenario | None = None,
                 dt: float = 0.005) -> None:
        if int(latency) != latency or latency < 0:
            raise ValueError(f"latency must be a whole number of steps ≥ 0, got {latency}")
        self.latency = int(latency)
        self.scenario = scenario
        faults = scenario.faults if scenario is not None else ()
        # a fault acts on the commands held over [t_k, t_k+1] with t_k ≥ onset
        self._faults = [(int(np.ceil(f.onset_s / dt - 1e-9)), np.array(f.devices), f.mode)
                        for f in faults]
        self._buf = np.zeros((self.latency + 1, int(n_lanes), 16))
        self._out = np.zeros((int(n_lanes), 16))
        self._done: set[int] = set()

    @property
    def faults(self) -> bool:
        """True when a fault acts (stuck or disconnected devices), not only a latency."""
        return bool(self._faults)

    @property
    def passthrough(self) -> bool:
        """True when commands reach the plant unchanged."""
        return self.latency == 0 and not self._faults

    def reset(self, sim=None) -> None:
        """New episode: empty latency buffer, the simulator's devices reconnected."""
        self._buf[:] = 0.0
        if self._done and sim is not None:
            sim.reconnect()
        self._done = set()

    def apply(self, cmd: np.ndarray, k: int, sim) -> np.ndarray:
        """The commands (L, 16) that reach the drivers over [t_k, t_k+1]."""
        if self.latency:
            self._buf[k % (self.latency + 1)] = cmd
            out = self._out
            out[:] = self._buf[(k - self.latency) % (self.latency + 1)] if k >= self.latency else 0.0
        else:
            out = self._out
            out[:] = cmd
        for i, (k_on, devs, mode) in enumerate(self._faults):
            if k < k_on:
                continue
            if mode == "stuck-off":
                out[:, devs] = 0.0
            elif mode == "stuck-on":
                out[:, devs] = 1.0
            elif i not in self._done:
                sim.disconnect(devs)
            self._done.add(i)
        return out
