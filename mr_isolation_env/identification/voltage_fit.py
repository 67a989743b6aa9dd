"""Fit the voltage functions of §2 to an identification sweep (thesis §2.6.2, eq. 2.16–2.21, Table 2.4).

Forms (kN, m, s; v the normalised voltage):

    κ_x(v) = κ_x                                   (2.16) mean of the sweep
    κ_ẋ(v) = a + b·v                               (2.17) np.polyfit
    n, ρ, σ(v) = a + b·exp(−c·v)                   (2.18–2.20)
    κ_w(v) = a₁ + b₁·v^p                     v ≤ v₁                         (2.21)
           = a₂ + b₂·sin(π(v−v₁)/L) + c₂·sin(3π(v−v₁)/L)   v₁ < v ≤ v₂
           = a₃ + b₃·v + c₃·v³ + e₃·v⁵        v > v₂

The exponential decays c (thesis: 13, 14, 14, picked among candidates, fig. 2.21)
and the κ_w exponent p and half-period L are fitted by ``scipy.optimize.least_squares``
with the linear coefficients eliminated (variable projection), or held fixed when
given. Segment limits v₁ = 0.3, v₂ = 0.7 as in the thesis; the third segment is
also fitted through the v₂ point so the two sides join.
"""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from ..plant.damper import DEFAULT_ETA, PARAMETER_NAMES, DamperParameters, voltage_functions
from .procedure import RECORD_COLUMNS

#: initial (thesis Table 2.4) decay constants c of n, ρ, σ
THESIS_DECAYS = {"n": 13.0, "rho": 14.0, "sigma": 14.0}
#: bounds of a fitted decay constant c (1/unit voltage)
DECAY_BOUNDS = (0.5, 100.0)


def check_sweep(sweep: pd.DataFrame, min_rows: int = 2) -> pd.DataFrame:
    """Validate a Table-2.3-shaped DataFrame and return it sorted by v."""
    missing = [c for c in RECORD_COLUMNS if c not in sweep.columns]
    if missing:
        raise ValueError(f"sweep lacks columns {missing}; expected {list(RECORD_COLUMNS)}")
    df = sweep.loc[:, list(RECORD_COLUMNS)].astype(float).sort_values("v").reset_index(drop=True)
    if len(df) < min_rows:
        raise ValueError(f"sweep needs at least {min_rows} voltages, got {len(df)}")
    if not np.all(np.isfinite(df.to_numpy())):
        raise ValueError("sweep has non-finite entries")
    if df["v"].duplicated().any():
        raise ValueError("sweep has repeated voltages")
    return df


def _projected_fit(basis: Callable[[float], np.ndarray], y: np.ndarray, x0: float,
                   bounds: tuple[float, float]) -> tuple[float, np.ndarray]:
    """Fit y ≈ basis(q) @ coef with one nonlinear parameter q (variable projection)."""
    def coef(q):
        return np.linalg.lstsq(basis(q), y, rcond=None)[0]

    def resid(qv):
        return basis(qv[0]) @ coef(qv[0]) - y

    x0 = float(np.clip(x0, *bounds))
    sol = least_squares(resid, [x0], bounds=bounds, x_scale="jac")
    q = float(sol.x[0])
    return q, coef(q)


def fit_exponential(v: np.ndarray, y: np.ndarray, decay: float | None = None,
                    c0: float = 13.0) -> tuple[float, float, float]:
    """(a, b, c) of y = a + b·exp(−c·v); c fitted unless ``decay`` is given."""
    def basis(c):
        return np.column_stack([np.ones_like(v), np.exp(-c * v)])

    if decay is not None:
        a, b = np.linalg.lstsq(basis(float(decay)), y, rcond=None)[0]
        return float(a), float(b), float(decay)
    if len(v) < 4:
        raise ValueError("fitting a decay constant needs ≥ 4 voltages; pass a fixed decay")
    c, (a, b) = _projected_fit(basis, y, c0, DECAY_BOUNDS)
    return float(a), float(b), c


def _segment(v, y, mask, need, name):
    if mask.sum() < need:
        raise ValueError(f"κ_w segment {name} needs ≥ {need} voltages, got {int(mask.sum())}")
    return v[mask], y[mask]


def fit_kappa_w(v: np.ndarray, kw: np.ndarray, limits: tuple[float, float] = (0.3, 0.7),
                exponent: float | None = None, half_period: float | None = 0.8) -> np.ndarray:
    """Coefficients [v1, v2, a1, b1, p, a2, b2, c2, L, a3, b3, c3, e3] of the piecewise κ_w (2.21)."""
    v1, v2 = map(float, limits)
    if not 0 < v1 < v2:
        raise ValueError(f"κ_w segment limits must satisfy 0 < v1 < v2, got {limits}")
    s1v, s1y = _segment(v, kw, v <= v1, 2 if exponent is not None else 3, "v ≤ v1")

    def b1(p):
        return np.column_stack([np.ones_like(s1v), np.maximum(s1v, 0.0) ** p])

    if exponent is None:
        p, (a1, bb1) = _projected_fit(b1, s1y, 1.15, (0.2, 5.0))
    else:
        p = float(exponent)
        a1, bb1 = np.linalg.lstsq(b1(p), s1y, rcond=None)[0]
    s2v, s2y = _segment(v, kw, (v > v1) & (v <= v2), 3 if half_period is not None else 4,
                        "v1 < v ≤ v2")

    def b2(L):
        ph = np.pi * (s2v - v1) / L
        return np.column_stack([np.ones_like(s2v), np.sin(ph), np.sin(3.0 * ph)])

    if half_period is None:
        L, (a2, bb2, c2) = _projected_fit(b2, s2y, 0.8, (0.2, 5.0))
    else:
        L = float(half_period)
        a2, bb2, c2 = np.linalg.lstsq(b2(L), s2y, rcond=None)[0]
    s3v, s3y = _segment(v, kw, v >= v2, 4, "v > v2 (with v2)")
    a3, bb3, c3, e3 = np.linalg.lstsq(np.column_stack([np.ones_like(s3v), s3v, s3v**3, s3v**5]),
                                      s3y, rcond=None)[0]
    return np.array([v1, v2, a1, bb1, p, a2, bb2, c2, L, a3, bb3, c3, e3], dtype=float)


def fit_voltage_functions(sweep: pd.DataFrame, *, decays: Mapping[str, float] | None = None,
                          kw_limits: tuple[float, float] = (0.3, 0.7),
                          kw_exponent: float | None = None, kw_half_period: float | None = 0.8,
                          eta: float = DEFAULT_ETA) -> DamperParameters:
    """Fit the §2 voltage functions to ``sweep`` (columns v, kappa_x, …, sigma).

    ``decays``: fixed c for any of "n", "rho", "sigma" (others fitted, starting
    from thesis 13/14/14); ``kw_exponent``: fixed p of the first κ_w segment
    (fitted by default, thesis 1.15); ``kw_half_period``: L of the second
    segment (thesis 0.8; ``None`` fits it). Returns a :class:`DamperParameters`
    the damper model accepts (raises ``ValueError`` if σ(v) < ½ somewhere).
    """
    df = check_sweep(sweep, min_rows=9)
    decays = dict(decays or {})
    unknown = set(decays) - set(THESIS_DECAYS)
    if unknown:
        raise ValueError(f"decays may only fix {sorted(THESIS_DECAYS)}, got {sorted(unknown)}")
    v = df["v"].to_numpy()
    p = np.empty(len(PARAMETER_NAMES))
    p[0] = df["kappa_x"].mean()
    p[2], p[1] = np.polyfit(v, df["kappa_xdot"].to_numpy(), 1)
    for name, sl in (("n", slice(3, 6)), ("rho", slice(6, 9)), ("sigma", slice(9, 12))):
        p[sl] = fit_exponential(v, df[name].to_numpy(), decays.get(name), THESIS_DECAYS[name])
    p[12:] = fit_kappa_w(v, df["kappa_w"].to_numpy(), kw_limits, kw_exponent, kw_half_period)
    return DamperParameters(p, eta)


def fit_residuals(sweep: pd.DataFrame, params: DamperParameters) -> pd.DataFrame:
    """Relative residuals (fitted/identified − 1) per voltage and parameter."""
    df = check_sweep(sweep)
    fv = voltage_functions(df["v"].to_numpy(), params)
    out = pd.DataFrame({"v": df["v"]})
    for c in RECORD_COLUMNS[1:]:
        out[c] = np.asarray(fv[c], dtype=float) / df[c].to_numpy() - 1.0
    return out
