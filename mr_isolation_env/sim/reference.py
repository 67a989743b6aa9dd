"""A tight reference solution of the whole plant under constant commands (SPEC §9).

:func:`reference_constant_voltage` integrates the 54 plant states, the 16 Bouc–Wen
variables w and the 16 lagged voltages u as one ODE with ``scipy.integrate.solve_ivp``
(DOP853, rtol 1e-9, atol 1e-11, steps ≤ 0.005 s), the ground acceleration interpolated
linearly between samples. It is slow (~15 s for 12 s of record) and independent of the
sub-stepped scheme (§1.4, §2): no displacement-domain RK4, no predictor–corrector, no
modal basis. The tests and ``benchmarks/bench_substeps.py`` measure the scheme against it.
"""

from __future__ import annotations

import numpy as np

from ..plant.damper import kappa_w
from ..plant.model import BuildingModel
from .simulation import DT


def device_forces(model: BuildingModel, y: np.ndarray) -> np.ndarray:
    """Resisting forces r (16, T) in kN of the reference's states ``y`` (86, T), eq. 2.16."""
    P, p = model.P, model.damper.values
    d, dv = P @ y[24:27], P @ y[51:54]
    w, u = y[54:70], y[70:86]
    kw = kappa_w(u, p)
    return p[0] * d + (p[1] + p[2] * u) * dv + kw * w


def reference_constant_voltage(model: BuildingModel, ground: np.ndarray, t_end: float,
                               command: float = 1.0):
    """solve_ivp solution (``scipy`` OdeResult, sampled every 0.005 s up to ``t_end`` s)
    of the building under ``ground`` (N, 2) m/s² with every device commanded ``command``
    (normalised voltage, 1 = passive-on). States: z (54), w (16), u (16)."""
    A, Bg, Bf = model.continuous
    P = model.P
    p = model.damper.values
    eta = model.damper.eta
    t_g = np.arange(len(ground)) * DT
    from scipy.integrate import solve_ivp

    def params(u):
        kxd = p[1] + p[2] * u
        n = p[3] + p[4] * np.exp(-p[5] * u)
        rho = p[6] + p[7] * np.exp(-p[8] * u)
        sig = p[9] + p[10] * np.exp(-p[11] * u)
        kw = kappa_w(u, p)
        return kxd, n, rho, sig, kw

    def rhs(t, x):
        z, w, u = x[:54], x[54:70], x[70:86]
        d, dv = P @ z[24:27], P @ z[51:54]
        kxd, n, rho, sig, kw = params(u)
        r = p[0] * d + kxd * dv + kw * w
        ag = np.array([np.interp(t, t_g, ground[:, 0]), np.interp(t, t_g, ground[:, 1])])
        dz = A @ z + Bg @ ag + Bf @ (-P.T @ r)
        aw = np.abs(w)
        dw = rho * (dv - sig * np.abs(dv) * aw ** (n - 1) * w + (sig - 1) * dv * aw**n)
        du = -eta * (u - command)
        return np.concatenate([dz, dw, du])

    t_eval = np.arange(0, t_end + DT / 2, DT)
    return solve_ivp(rhs, (0, t_eval[-1]), np.zeros(86), method="DOP853", t_eval=t_eval,
                     rtol=1e-9, atol=1e-11, max_step=DT)
