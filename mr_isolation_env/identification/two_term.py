"""The original two-term normalised Bouc–Wen model (thesis §2.3, eq. 2.3; appendix A, A.1–A.2).

    F = κ_ẋ(v)·ẋ + κ_w(v)·w          (no elastic term κ_x x)
    ẇ = ρ(v)·(ẋ − σ(v)|ẋ||w|^{n(v)−1}w + (σ(v) − 1)ẋ|w|^{n(v)})

Its voltage functions have the thesis form of eq. 2.24–2.28:

    κ_ẋ(v) = a + b·v
    κ_w(v) = a₁ + b₁·v  (v ≤ v_b),   a₂ + b₂·v  (v > v_b),   v_b = 0.5
    n, ρ, σ(v) = a + b·exp(−c·v)

:data:`THESIS_TWO_TERM` holds the thesis's own fit (eq. 2.24–2.28) against the
benchmark's black-box device. The model is simulated by :func:`simulate_two_term`,
which integrates w in the displacement domain with the §2 model's own step
(:func:`damper.advance_w_params`, sub-stepped RK4, SPEC §2), via a general kernel
:func:`simulate_bouc_wen` that takes per-sample parameter arrays. Units: kN, m, s.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
from numba import njit

from ..plant.damper import W_STEP, advance_w_params
from ._checks import as_series, positive
from .voltage_fit import THESIS_DECAYS, check_sweep, fit_exponential


@dataclass(frozen=True)
class TwoTermParameters:
    """Voltage functions of the two-term model (kN, m, s)."""

    kxd_a: float
    kxd_b: float
    kw_break: float
    kw1_a: float
    kw1_b: float
    kw2_a: float
    kw2_b: float
    n_a: float
    n_b: float
    n_c: float
    rho_a: float
    rho_b: float
    rho_c: float
    sigma_a: float
    sigma_b: float
    sigma_c: float

    def __post_init__(self) -> None:
        vals = np.array(list(asdict(self).values()), dtype=float)
        if not np.all(np.isfinite(vals)):
            raise ValueError("two-term parameters must be finite")
        f = self.voltage_functions(np.linspace(0.0, 1.0, 21))
        if np.any(f["sigma"] < 0.5):
            raise ValueError("two-term parameters: σ(v) < 1/2 somewhere on [0, 1]")
        if np.any(f["rho"] <= 0) or np.any(f["n"] <= 0):
            raise ValueError("two-term parameters: ρ(v) and n(v) must be positive on [0, 1]")

    def voltage_functions(self, v) -> dict[str, np.ndarray]:
        """κ_x (≡ 0), κ_ẋ, κ_w, ρ, n, σ at v (same keys as :func:`damper.voltage_functions`)."""
        v = np.asarray(v, dtype=float)
        kw = np.where(v <= self.kw_break, self.kw1_a + self.kw1_b * v, self.kw2_a + self.kw2_b * v)
        return {
            "kappa_x": np.zeros_like(v), "kappa_xdot": self.kxd_a + self.kxd_b * v,
            "kappa_w": kw, "rho": self.rho_a + self.rho_b * np.exp(-self.rho_c * v),
            "n": self.n_a + self.n_b * np.exp(-self.n_c * v),
            "sigma": self.sigma_a + self.sigma_b * np.exp(-self.sigma_c * v),
        }


#: thesis eq. 2.24–2.28 (the two-term model identified from the benchmark device)
THESIS_TWO_TERM = TwoTermParameters(275.47, 386.63, 0.5, 43.374, 1765.4, 824.921, 202.277,
                                    1.82, -0.5, 18.0, 629.83, 53.16, 12.0, 0.933, -0.14, 8.0)


@njit(cache=True)
def _run(d, dv, kx, kxd, kw, rho, sig, n, w0, w_step):
    m = d.shape[0]
    r = np.empty(m)
    w = np.empty(m)
    w[0] = w0
    r[0] = kx[0] * d[0] + kxd[0] * dv[0] + kw[0] * w0
    for k in range(1, m):
        # the §2 model's own w-step (damper.advance_w_params), so both kernels agree exactly
        w[k] = advance_w_params(w[k - 1], d[k] - d[k - 1], rho[k - 1], sig[k - 1], n[k - 1],
                                w_step)
        r[k] = kx[k] * d[k] + kxd[k] * dv[k] + kw[k] * w[k]
    return r, w


def simulate_bouc_wen(displacement, dt: float, voltage, functions, *, velocity=None,
                      w0: float = 0.0, w_step: float = W_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Simulate F = κ_x x + κ_ẋ ẋ + κ_w w for any voltage functions.

    ``functions(v) -> dict`` with keys kappa_x, kappa_xdot, kappa_w, rho, n, sigma
    (e.g. :meth:`TwoTermParameters.voltage_functions`). Forces use the voltage of
    the sample, the w-step from k−1 to k the mid-step voltage (as the §2 model).
    Returns (force kN, w).
    """
    d = as_series("displacement", displacement)
    dt = positive("dt", dt)
    dv = np.gradient(d, dt) if velocity is None else as_series("velocity", velocity)
    if dv.shape != d.shape:
        raise ValueError(f"mismatched lengths: displacement={len(d)}, velocity={len(dv)}")
    v = np.asarray(voltage, dtype=float)
    if v.ndim == 1 and v.shape != d.shape:
        raise ValueError(f"mismatched lengths: displacement={len(d)}, voltage={len(v)}")
    v = np.broadcast_to(v, d.shape).astype(float)
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ValueError("voltage must be finite and ≥ 0")
    f = functions(v)
    g = functions(0.5 * (v[1:] + v[:-1]))
    arrays = [np.ascontiguousarray(np.broadcast_to(f[k], d.shape), dtype=float)
              for k in ("kappa_x", "kappa_xdot", "kappa_w")]
    steps = [np.ascontiguousarray(np.broadcast_to(g[k], (len(d) - 1,)), dtype=float)
             for k in ("rho", "sigma", "n")]
    return _run(d, dv, *arrays, *steps, float(w0), float(w_step))


def simulate_two_term(displacement, dt: float, voltage, params: TwoTermParameters = THESIS_TWO_TERM,
                      *, velocity=None, w0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Two-term model force (kN) and w under a displacement (m) / voltage history."""
    return simulate_bouc_wen(displacement, dt, voltage, params.voltage_functions,
                             velocity=velocity, w0=w0)


@dataclass(frozen=True)
class TwoTermDevice:
    """The two-term model as a device (callable like :class:`procedure.ModelDevice`)."""

    params: TwoTermParameters = THESIS_TWO_TERM

    def __call__(self, displacement, velocity, dt, voltage) -> np.ndarray:
        return simulate_two_term(displacement, dt, voltage, self.params, velocity=velocity)[0]


def fit_two_term(sweep: pd.DataFrame, *, kw_break: float = 0.5,
                 decays: dict[str, float] | None = None) -> TwoTermParameters:
    """Fit the eq. 2.24–2.28 forms to a two-term identification sweep."""
    df = check_sweep(sweep, min_rows=4)
    v = df["v"].to_numpy()
    kxd_b, kxd_a = np.polyfit(v, df["kappa_xdot"].to_numpy(), 1)
    kw = df["kappa_w"].to_numpy()
    lo, hi = v <= kw_break, v >= kw_break
    if lo.sum() < 2 or hi.sum() < 2:
        raise ValueError(f"each κ_w segment (break {kw_break}) needs ≥ 2 voltages")
    kw1_b, kw1_a = np.polyfit(v[lo], kw[lo], 1)
    kw2_b, kw2_a = np.polyfit(v[hi], kw[hi], 1)
    decays = decays or {}
    ex = {k: fit_exponential(v, df[k].to_numpy(), decays.get(k), THESIS_DECAYS[k])
          for k in ("n", "rho", "sigma")}
    return TwoTermParameters(float(kxd_a), float(kxd_b), float(kw_break), float(kw1_a),
                             float(kw1_b), float(kw2_a), float(kw2_b), *ex["n"], *ex["rho"],
                             *ex["sigma"])
