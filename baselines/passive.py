"""Passive policies: constant command (SPEC §4)."""

from __future__ import annotations

import numpy as np


class _Constant:
    """Constant command to all 16 devices; needs no model."""

    name = "constant"
    value = 0.0

    @classmethod
    def from_env(cls, env=None):
        return cls()

    def reset(self, n_lanes: int = 1) -> None:
        pass

    @property
    def open_loop_command(self) -> np.ndarray:
        """The 16 commands (normalised, ×10 V) :meth:`act` returns whatever it observes.

        Its presence tells the evaluation it may run this policy's lanes in one compiled
        loop without calling :meth:`act` (:mod:`mr_isolation_env.sim.open_loop`); a
        subclass whose commands depend on the observation must set it to None."""
        return np.full(16, self.value)

    def closed_loop_block(self):
        """The plant under this constant command in one compiled loop, with the sensors
        and latency of a randomised evaluation (:func:`.closed_loop.block_runner`; the
        protocol's optional hook, :func:`mr_isolation_env.policy.closed_loop_block`)."""
        from .closed_loop import block_runner

        return block_runner(self) if self.open_loop_command is not None else None

    def act(self, obs: np.ndarray) -> np.ndarray:
        shape = (16,) if np.ndim(obs) == 1 else (np.shape(obs)[0], 16)
        return np.full(shape, self.value)

    __call__ = act


class PassiveOff(_Constant):
    """v = 0 for all devices (passive-off)."""

    name = "passive-off"
    value = 0.0


class PassiveOn(_Constant):
    """v = 1 (10 V) for all devices (passive-on)."""

    name = "passive-on"
    value = 1.0
