"""What the scripted policies share: reading the measurements out of an observation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mr_isolation_env.plant.model import ControlModel
from mr_isolation_env.plant.observation import ObservationLayout

REQUIRED_FIELDS = ("base_disp", "base_vel", "force")


@dataclass
class Measurements:
    """Physical measurements of a batch (L lanes): base displacement/velocity (L,3),
    device forces on the base (L,16, kN), device strokes and velocities (L,16)."""

    base_disp: np.ndarray
    base_vel: np.ndarray
    force: np.ndarray
    stroke: np.ndarray
    stroke_vel: np.ndarray


class MeasuredPolicy:
    """Base class: holds the env's model and observation layout, unpacks observations."""

    name = "policy"

    def __init__(self, model: ControlModel, layout: ObservationLayout) -> None:
        missing = [f for f in REQUIRED_FIELDS if f not in layout.fields]
        if missing:
            raise ValueError(f"{type(self).__name__} needs observation fields {missing}")
        self.model = model
        self.layout = layout
        self._P = np.asarray(model.P)

    @classmethod
    def from_env(cls, env, **kwargs):
        """Build from an env (uses ``env.unwrapped.model`` and its observation layout)."""
        e = env.unwrapped
        return cls(e.model, e.observation_layout, **kwargs)

    def reset(self, n_lanes: int = 1) -> None:  # noqa: D102 - stateless by default
        pass

    def reset_lanes(self, lanes: np.ndarray) -> None:
        """Clear the state of the lanes in the bool mask ``lanes`` (new episodes there)."""

    def measurements(self, obs: np.ndarray) -> Measurements:
        """The physical measurements of an observation (n,) or batch (L, n)."""
        f = self.layout.physical(np.atleast_2d(obs), REQUIRED_FIELDS)
        ub, vb = f["base_disp"], f["base_vel"]
        return Measurements(ub, vb, f["force"], ub @ self._P.T, vb @ self._P.T)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.act(obs)

    def act(self, obs: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError


def shaped_like(obs: np.ndarray, commands: np.ndarray) -> np.ndarray:
    """Return (16,) for a single observation, (L, 16) for a batch."""
    return commands[0] if np.ndim(obs) == 1 else commands
