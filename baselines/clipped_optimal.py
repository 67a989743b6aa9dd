"""Clipped-optimal control (Dyke et al. 1996), the benchmark's semi-active sample (SPEC §4).

An LQG regulator is designed on the env's own linear model (``env.unwrapped.model``),
with the 16 devices as ideal force inputs (forces on the base, kN), in discrete time at
the control period dt (exact ZOH):

* LQR: J = Σ_k zᵀQz + Fᵀ R F with
  Q = C_isoᵀ C_iso / d_ref² + C_driftᵀ C_drift / δ_ref² — base displacement at the 8
  monitored points (x and y, m) and the 16 storey drift ratios — and R = I / F_ref²;
  defaults d_ref = 1 m, δ_ref = 0.002, F_ref = 1000 kN (one device's capacity), chosen
  from a small scan (docs/baselines.md) as the setting that keeps every mean J below 1.
* Kalman filter (steady state) on the env's measurements of base displacement and
  velocity (6 channels), the ground acceleration (x, y) treated as white process noise
  of RMS ``ground_rms`` = 3 m/s², measurement noise RMS 1 mm and 1 cm/s (and 1e-4 rad,
  1e-3 rad/s); the measured device forces are known inputs of the predictor.

Clipping rule: v_i = 1 if (f_c,i − F_i)·F_i > 0 else 0, f_c = −K x̂ the desired forces and
F_i the measured forces. The design is computed from the model (``design_lqg``) with
``scipy.linalg.solve_discrete_are``; the same model and weights give the same gains.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from mr_isolation_env.plant.model import ControlModel
from mr_isolation_env.plant.observation import ObservationLayout

from .base import MeasuredPolicy, shaped_like


@dataclass(frozen=True)
class LQGDesign:
    """Discrete LQG gains: K (16×54) regulator, L (54×6) Kalman filter gain, and the
    discrete model Φ (54×54), Γ_F (54×16), C (6×54) the estimator runs on."""

    K: np.ndarray
    L: np.ndarray
    Phi: np.ndarray
    Gamma_F: np.ndarray
    C: np.ndarray

    @property
    def closed_loop_spectral_radius(self) -> float:
        return float(np.abs(np.linalg.eigvals(self.Phi - self.Gamma_F @ self.K)).max())

    @property
    def estimator_spectral_radius(self) -> float:
        A = self.Phi - self.Phi @ self.L @ self.C
        return float(np.abs(np.linalg.eigvals(A)).max())


def design_lqg(model: ControlModel, d_ref: float = 1.0, drift_ref: float = 0.002,
               force_ref: float = 1000.0, ground_rms: float = 3.0,
               noise_rms: tuple[float, float, float, float] = (1e-3, 1e-4, 1e-2, 1e-3)) -> LQGDesign:
    """LQG design from the env's model; units m, rad, s, kN (see module docstring)."""
    for name, val in (("d_ref", d_ref), ("drift_ref", drift_ref), ("force_ref", force_ref),
                      ("ground_rms", ground_rms)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be positive, got {val}")
    Phi, Gg, Gf = model.building.discretize(model.dt)
    GF = Gf @ model.P.T
    out = model.outputs
    Q = out["iso"].T @ out["iso"] / d_ref**2 + out["drift"].T @ out["drift"] / drift_ref**2
    R = np.eye(16) / force_ref**2
    X = solve_discrete_are(Phi, GF, Q, R)
    K = np.linalg.solve(R + GF.T @ X @ GF, GF.T @ X @ Phi)
    C = model.C_base
    dn, rn, vn, wn = noise_rms
    Rv = np.diag([dn**2, dn**2, rn**2, vn**2, vn**2, wn**2])
    Qw = Gg @ Gg.T * ground_rms**2
    Qw = 0.5 * (Qw + Qw.T) + 1e-12 * np.eye(len(Phi)) * np.trace(Qw) / len(Phi)
    S = solve_discrete_are(Phi.T, C.T, Qw, Rv)
    Lk = S @ C.T @ np.linalg.inv(C @ S @ C.T + Rv)
    return LQGDesign(K=K, L=Lk, Phi=Phi, Gamma_F=GF, C=C)


class ClippedOptimal(MeasuredPolicy):
    """Clipped-optimal bang-bang commands from an LQG desired force (see module docstring)."""

    name = "clipped-optimal"

    def __init__(self, model: ControlModel, layout: ObservationLayout,
                 design: LQGDesign | None = None, **weights) -> None:
        super().__init__(model, layout)
        self.design = design or design_lqg(model, **weights)
        self._x = np.zeros((1, 54))
        self.last_desired_force = np.zeros((1, 16))

    def reset(self, n_lanes: int = 1) -> None:
        self._x = np.zeros((n_lanes, 54))

    def act(self, obs: np.ndarray) -> np.ndarray:
        m = self.measurements(obs)
        d = self.design
        if self._x.shape[0] != m.force.shape[0]:
            self.reset(m.force.shape[0])
        y = np.concatenate([m.base_disp, m.base_vel], axis=1)
        x = self._x + (y - self._x @ d.C.T) @ d.L.T          # measurement update
        f_c = -x @ d.K.T                                     # desired forces on the base
        self._x = x @ d.Phi.T + m.force @ d.Gamma_F.T         # predict with the measured forces
        self.last_desired_force = f_c
        v = ((f_c - m.force) * m.force > 0).astype(float)
        return shaped_like(obs, v)
