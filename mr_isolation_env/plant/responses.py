"""Layout of one response sample and the histories the criteria read (SPEC §6).

A response sample is a flat float64 vector; :data:`OUTPUTS` names its slices:

==============  ====  ======  ================================================
name            size  unit    meaning
==============  ====  ======  ================================================
``V0``          2     kN      base shear (bearings + devices), x, y
``V1``          2     kN      first-storey shear Rᵀ(C_s u̇ + K_s u), x, y
``iso``         16    m       isolator displacement at the 8 monitored points, x1–8, y1–8
``drift``       16    -       storey drift ratio of floors 1–8, x1–8, y1–8
``acc``         16    m/s²    absolute floor acceleration of floors 1–8, x1–8, y1–8
``force``       16    kN      device force on the base along its axis (= −r)
``stroke_vel``  16    m/s     device velocity ḋ
``base``        6     m, rad  base centre-of-mass displacement (x, y, θ) and velocity
``stroke``      16    m       device stroke d
==============  ====  ======  ================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import N_STATE, BuildingModel

_SIZES = (("V0", 2), ("V1", 2), ("iso", 16), ("drift", 16), ("acc", 16), ("force", 16),
          ("stroke_vel", 16), ("base", 6), ("stroke", 16))
OUTPUTS: dict[str, slice] = {}
_o = 0
for _name, _n in _SIZES:
    OUTPUTS[_name] = slice(_o, _o + _n)
    _o += _n
N_OUTPUTS = _o


def output_maps(model: BuildingModel) -> tuple[np.ndarray, np.ndarray]:
    """(C_z (N_OUTPUTS×54), D_r (N_OUTPUTS×16)) with sample = C_z z + D_r r."""
    m = model.output_matrices
    Cz = np.zeros((N_OUTPUTS, N_STATE))
    Dr = np.zeros((N_OUTPUTS, 16))
    Cz[OUTPUTS["V0"]] = m["V0_bearings"]
    if model.with_devices:
        Dr[OUTPUTS["V0"]] = model.P.T[:2]  # bearings + devices: K_b u_b + C_b u̇_b + Pᵀ r
        Dr[OUTPUTS["force"]] = -np.eye(16)
    for name in ("V1", "iso", "drift", "acc", "stroke_vel", "base", "stroke"):
        Cz[OUTPUTS[name]] = m[name]
    return np.ascontiguousarray(Cz), np.ascontiguousarray(Dr)


def xy_norm(a: np.ndarray, npoints: int) -> np.ndarray:
    """‖(x, y)‖ per point of arrays laid out x1..xP, y1..yP along the last axis."""
    return np.hypot(a[..., :npoints], a[..., npoints:2 * npoints])


@dataclass(frozen=True)
class ResponseHistory:
    """Response of one record, orientation and policy, sampled every ``dt`` (s).

    ``y`` (N, N_OUTPUTS) samples at t_k = k·dt (k = 0 is the initial rest state);
    ``ground`` (N, 2) ground acceleration (m/s²); ``voltage`` (N, 16) effective
    voltages and ``command`` (N, 16) commands applied from t_k (last row repeats);
    ``with_devices`` False for the uncontrolled building.
    """

    y: np.ndarray
    ground: np.ndarray
    dt: float
    voltage: np.ndarray
    command: np.ndarray
    with_devices: bool
    label: str = ""

    def __getitem__(self, name: str) -> np.ndarray:
        return self.y[:, OUTPUTS[name]]

    @property
    def time(self) -> np.ndarray:
        return np.arange(self.y.shape[0]) * self.dt

    @property
    def ground_velocity(self) -> np.ndarray:
        """U̇_g, cumulative trapezoid of the ground acceleration (m/s)."""
        from scipy.integrate import cumulative_trapezoid

        return cumulative_trapezoid(self.ground, dx=self.dt, axis=0, initial=0.0)
