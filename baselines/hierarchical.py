"""The thesis's hierarchical semi-active controller (SPEC §4, thesis ch. 4, fig. 4.3).

Per direction (x and y separately, the 8 devices of that direction), every control instant:

1. desired total force on the base f_d = −ζ·sgn(ẋ_0), ẋ_0 the base centre-of-mass
   velocity in that direction (f_d = 0 when ẋ_0 = 0); ζ = 4000 kN by default;
2. F_i the measured force of device i on the base, f_MR = Σ F_i; go on only if
   (f_d − f_MR)·f_MR > 0, otherwise all 8 commands are 0;
3. L = {i : F_i·f_d > 0}, N = |L|;
4. for i ∈ L the required resisting force r* = −f_d/N and the command from the inverse
   model (SPEC §3) with the device's own stroke and velocity; v_i = 0 for i ∉ L.
"""

from __future__ import annotations

import numpy as np

from mr_isolation_env.plant.inverse import THESIS_INVERSE, InverseModel
from mr_isolation_env.plant.model import ControlModel
from mr_isolation_env.plant.observation import ObservationLayout

from .base import MeasuredPolicy, shaped_like
from .kernels import hierarchical_lanes

#: default desired-force amplitude ζ (kN), SPEC §4
DEFAULT_ZETA_KN = 4000.0


def hierarchical_commands(base_vel: np.ndarray, force: np.ndarray, stroke: np.ndarray,
                          stroke_vel: np.ndarray, zeta: float = DEFAULT_ZETA_KN,
                          inverse: InverseModel = THESIS_INVERSE) -> tuple[np.ndarray, np.ndarray]:
    """The four steps above for a batch: returns (commands (L,16), desired forces (L,2) kN).

    Compiled (:func:`baselines.kernels.hierarchical_lanes`); the inverse model's table
    comes from ``inverse``.

    ``base_vel`` (L,3) m/s; ``force`` (L,16) kN on the base; ``stroke``, ``stroke_vel``
    (L,16) m, m/s; device order x1–8, y1–8.
    """
    force = np.ascontiguousarray(force, dtype=float)
    L = force.shape[0]
    v = np.zeros((L, 16))
    f_d = np.zeros((L, 2))
    seg = inverse.table
    hierarchical_lanes(np.ascontiguousarray(base_vel, dtype=float), force,
                       np.ascontiguousarray(stroke, dtype=float),
                       np.ascontiguousarray(stroke_vel, dtype=float), float(zeta),
                       inverse.kx, inverse.kxd_a, inverse.kxd_b, seg, v, f_d)
    return v, f_d


class Hierarchical(MeasuredPolicy):
    """Hierarchical controller of thesis ch. 4 with ζ (kN) and the inverse-model table."""

    name = "hierarchical"

    def __init__(self, model: ControlModel, layout: ObservationLayout,
                 zeta: float = DEFAULT_ZETA_KN, inverse: InverseModel = THESIS_INVERSE) -> None:
        super().__init__(model, layout)
        if not (np.isfinite(zeta) and zeta > 0):
            raise ValueError(f"zeta must be a positive force (kN), got {zeta}")
        self.zeta = float(zeta)
        self.inverse = inverse
        self.last_desired_force = np.zeros((1, 2))

    def act(self, obs: np.ndarray) -> np.ndarray:
        m = self.measurements(obs)
        v, self.last_desired_force = hierarchical_commands(
            m.base_vel, m.force, m.stroke, m.stroke_vel, self.zeta, self.inverse)
        return shaped_like(obs, v)
