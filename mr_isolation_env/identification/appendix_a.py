"""Step (b): the normalised Bouc–Wen identification of appendix A on F_n (thesis §2.6.1, Table 2.2).

Input: one steady T-wave response (fig. A.1) of F_n = F_e − κ_x·x (eq. 2.12/2.13),
i.e. F_n = κ_ẋ ẋ + κ_w w̄ with the limit cycle w̄(x) (fig. A.2). On the loading
phase [0, T⁺] the normalised flow (A.2) reads, in the displacement domain,

    dw̄/dx = ρ (1 − w̄ⁿ)                    for w̄ ≥ 0,
    dw̄/dx = ρ (1 + (2σ − 1) (−w̄)ⁿ)         for w̄ < 0,

from which the appendix's closed-form steps follow (numbers as in Table 2.2):

1. plastic branch (w̄ ≈ ±1) regression F_n = κ_ẋ ẋ ± κ_w          (eq. 2.14)
2. θ(x) = F_n − κ_ẋ ẋ on the loading phase                          (A.6 / 2.15)
3. x_*: the zero of θ;  a = θ′(x_*) (= κ_w ρ)                        (A.7)
4. n = log[(θ′(x_*2) − a)/(θ′(x_*1) − a)] / log[θ(x_*2)/θ(x_*1)]     (A.8)
5. b = (a − θ′(x_*2)) / θ(x_*2)ⁿ                                    (A.9)
6. κ_w = (a/b)^{1/n},  ρ = a/κ_w,  w̄ = θ/κ_w                       (A.10–A.12)

The plastic-branch regression of step 1 already gives κ_w (thesis Table 2.2
step 2: κ_ẋ = 89.643, κ_w = 54.652 — the same value A.10 returns). For exact
data the two agree to round-off; under measurement noise (A.10) inherits the
noise of two numerical derivatives, so by default the regression value is
carried into (A.11)–(A.12) and (A.10) is kept as the consistency check.
7. σ = ½ [ (w̄′(x_*3)/ρ − 1) / (−w̄(x_*3))ⁿ + 1 ]   at x_*3 < x_*       (A.13)

(A.13) is implemented in the form that follows from (A.2) on the branch
w̄ < 0 written above; the excerpt's typeset fraction is garbled.

Step 1 uses the plastic parts of every steady half-cycle (loading and, by the
loop's symmetry, unloading with −κ_w); the other steps use the last steady
loading phase. Derivatives θ′ are read off local cubic least-squares fits (``np.polyfit``)
over a window of ± ``window`` × (transition length) around each point, which
is exact to O(h³) on clean data and tolerant of measurement noise.

Design points (:class:`DesignPoints`) are chosen by default relative to the
regression κ_w instead of fixed metres, so one setting serves every voltage:
x_*1 where θ = 0.5·κ_w (the transition, > x_*), x_*2 at 90 % of the way from x_*
to X_max (the plastic region near the largest displacement, as in the thesis),
x_*3 where w̄ = −0.9 (close to the smallest displacement, < x_*).
Units: kN, m, s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import not_constant, series_set
from .excitation import last_loading_phase, plastic_samples
from .kappa_x import check_plastic_fit

#: fraction of the stroke from X_min after which the loading branch counts as plastic
PLASTIC_FRACTION = 0.3
#: derivative-fit window suited to noisy data (see DesignPoints.window)
NOISY_WINDOW = 0.3
#: least ρ·(x_p − x_*), x_p the start of the regressed plastic branch, for which w̄ is
#: saturated there (1 − w̄ ≲ e^{−n·8} ≈ 1e-5)
MIN_REACH = 8.0


@dataclass(frozen=True)
class DesignPoints:
    """Design parameters of appendix A.

    ``w1``: θ(x_*1)/κ_w (0 < w1 < 1); ``x2_fraction``: x_*2 = x_* + f·(X_max − x_*);
    ``w3``: −w̄(x_*3) (0 < w3 < 1); ``x1, x2, x3`` (m): explicit points that
    override the relative ones (thesis: −0.0245, 0.0211, −0.024961 m);
    ``window``: half-width of the local derivative fits as a fraction of the
    transition length (x where θ = +κ_w/2 minus x where θ = −κ_w/2); 0.05 keeps
    the bias from the |w|ⁿ kink at x_* below 3e-4 on clean data, ≈ 0.3 averages
    measurement noise (:data:`NOISY_WINDOW`).
    """

    w1: float = 0.5
    x2_fraction: float = 0.9
    w3: float = 0.9
    x1: float | None = None
    x2: float | None = None
    x3: float | None = None
    window: float = 0.05
    degree: int = 3


@dataclass(frozen=True)
class AppendixAResult:
    """Intermediate and final values of the appendix-A steps (kN, m, s)."""

    kappa_xdot: float
    kappa_w_regression: float
    x_star: float
    a: float
    x1: float
    x2: float
    x3: float
    n: float
    b: float
    kappa_w: float
    kappa_w_a10: float
    rho: float
    sigma: float
    x_min: float
    x_max: float
    reach: float
    x: np.ndarray
    velocity: np.ndarray
    f_n: np.ndarray
    theta: np.ndarray

    @property
    def w_bar(self) -> np.ndarray:
        """w̄(x) = θ/κ_w on the loading phase (A.12)."""
        return self.theta / self.kappa_w


def local_fit(x: np.ndarray, y: np.ndarray, x0: float, half_width: float,
              degree: int = 3) -> tuple[float, float]:
    """Value and derivative at ``x0`` of a least-squares polynomial fitted to the
    samples with |x − x0| ≤ ``half_width`` (widened to the 3·(degree+1) nearest)."""
    d = np.abs(x - x0)
    sel = d <= half_width
    need = 3 * (degree + 1)
    if sel.sum() < need:
        sel = np.zeros_like(sel)
        sel[np.argsort(d)[:need]] = True
    h = max(float(d[sel].max()), 1e-300)
    c = np.polyfit((x[sel] - x0) / h, y[sel], degree)
    return float(c[-1]), float(c[-2] / h)


def _crossing(x: np.ndarray, y: np.ndarray, level: float, start: int, what: str) -> float:
    """x where y first rises through ``level`` at or after index ``start`` (linear interpolation)."""
    above = np.flatnonzero(y[start:] > level)
    if above.size == 0:
        raise ValueError(f"{what}: the loading branch never reaches that level; the amplitude is too "
                         "small to reach the plastic branch")
    k = start + int(above[0])
    if k == 0:
        raise ValueError(f"{what}: the loading branch starts above that level; the amplitude is too "
                         "small to reach the plastic branch w̄ ≈ −1 before reversing")
    y0, y1 = y[k - 1], y[k]
    return float(x[k - 1] + (level - y0) * (x[k] - x[k - 1]) / (y1 - y0))


def _refine(x, y, x0, level, h, degree):
    """Two Newton steps on the local fit for y(x) = level."""
    for _ in range(2):
        val, der = local_fit(x, y, x0, h, degree)
        if der <= 0:
            break
        x0 = x0 - (val - level) / der
    return x0


def appendix_a_steps(displacement, velocity, f_n, *, design: DesignPoints = DesignPoints(),
                     plastic_fraction: float = PLASTIC_FRACTION, min_reach: float = MIN_REACH,
                     kappa_w_source: str = "regression") -> AppendixAResult:
    """Run the appendix-A steps on a steady T-wave response (last loading phase used).

    ``f_n`` is F − κ_x x for the extended model, or F itself for the original
    two-term model. ``kappa_w_source``: "regression" (default) carries the
    plastic-branch κ_w (eq. 2.14) into (A.11)–(A.12), "a10" the value of (A.10);
    both are returned. Raises ``ValueError`` naming the problem for degenerate data
    (constant or non-finite signals, mismatched lengths, an amplitude too small to
    reach the plastic branch, or steps whose logarithms/roots do not exist).
    """
    if kappa_w_source not in ("regression", "a10"):
        raise ValueError(f"kappa_w_source must be 'regression' or 'a10', got {kappa_w_source!r}")
    arr = series_set(min_len=20, displacement=displacement, velocity=velocity, f_n=f_n)
    x_all = arr["displacement"]
    not_constant("displacement", x_all)
    not_constant("force", arr["f_n"])
    sl = last_loading_phase(x_all)
    x, xd, fn = x_all[sl], arr["velocity"][sl], arr["f_n"][sl]
    if len(x) < 50:
        raise ValueError(f"loading phase has only {len(x)} samples; sample the T-wave more finely")
    x_min, x_max = float(x[0]), float(x[-1])
    # step 1: plastic-branch regression (eq. 2.14) over all steady half-cycles:
    # F_n = κ_ẋ ẋ + κ_w s, s = +1 loading / −1 unloading (w̄ = ±1 there)
    xd_all, fn_all = arr["velocity"], arr["f_n"]
    plastic, s_dir = plastic_samples(x_all, plastic_fraction, xd_all)
    if plastic.sum() < 10 or np.ptp(xd_all[plastic & (s_dir > 0)]) <= 1e-9 * np.max(np.abs(xd_all)):
        raise ValueError("the velocity does not vary on the plastic branch; κ_ẋ cannot be regressed "
                         "(use a T-wave with non-constant loading velocity)")
    design_matrix = np.column_stack([xd_all[plastic], s_dir[plastic]])
    coef, *_ = np.linalg.lstsq(design_matrix, fn_all[plastic], rcond=None)
    kxd, kw_reg = float(coef[0]), float(coef[1])
    check_plastic_fit(fn_all[plastic] - design_matrix @ coef, kw_reg, "T-wave")
    # step 2: θ on the loading phase (A.6)
    theta = fn - kxd * xd
    if theta[0] > -0.5 * kw_reg:
        raise ValueError("θ does not start on the plastic branch w̄ ≈ −1 at the reversal; the "
                         "amplitude is too small to reach the plastic branch")
    x_lo = _crossing(x, theta, -0.5 * kw_reg, 0, "θ = −κ_w/2")
    k_lo = int(np.searchsorted(np.maximum.accumulate(x), x_lo))
    x_hi = _crossing(x, theta, 0.5 * kw_reg, k_lo, "θ = +κ_w/2")
    h = design.window * (x_hi - x_lo)
    deg = design.degree
    # step 3: zero x_* and slope a (A.7)
    x_star = _refine(x, theta, _crossing(x, theta, 0.0, k_lo, "θ = 0"), 0.0, h, deg)
    a = local_fit(x, theta, x_star, h, deg)[1]
    if not a > 0:
        raise ValueError(f"θ′(x_*) = {a:.4g} kN/m is not positive")
    # design points x_*2 > x_*1 > x_*
    k_star = int(np.searchsorted(np.maximum.accumulate(x), x_star))
    x1 = design.x1 if design.x1 is not None else _refine(
        x, theta, _crossing(x, theta, design.w1 * kw_reg, k_star, "θ(x_*1)"), design.w1 * kw_reg,
        h, deg)
    x2 = design.x2 if design.x2 is not None else x_star + design.x2_fraction * (x_max - x_star)
    if not x_star < x1 < x2 <= x_max:
        raise ValueError(f"design points must satisfy x_* < x_*1 < x_*2 ≤ X_max; got "
                         f"x_*={x_star:.6g}, x_*1={x1:.6g}, x_*2={x2:.6g}, X_max={x_max:.6g} m")
    th1, d1 = local_fit(x, theta, x1, h, deg)
    th2, d2 = local_fit(x, theta, x2, h, deg)
    # step 4: n (A.8)
    num, den = (d2 - a) / (d1 - a), th2 / th1
    if not (num > 0 and den > 0 and den != 1.0):
        raise ValueError(f"(A.8) undefined: (θ′2 − a)/(θ′1 − a) = {num:.4g}, θ2/θ1 = {den:.4g}; "
                         "choose other design points or a larger amplitude")
    n = float(np.log(num) / np.log(den))
    # steps 5–6: b, κ_w, ρ (A.9–A.11)
    b = (a - d2) / th2**n
    if not (np.isfinite(n) and n > 0 and b > 0):
        raise ValueError(f"(A.8)–(A.9) gave n = {n:.4g}, b = {b:.4g}; the loop is not a normalised "
                         "Bouc–Wen limit cycle")
    kw_a10 = float((a / b) ** (1.0 / n))
    kw = kw_reg if kappa_w_source == "regression" else kw_a10
    rho = a / kw  # (A.11)
    reach = rho * (x_min + plastic_fraction * (x_max - x_min) - x_star)
    if reach < min_reach:
        raise ValueError(f"amplitude too small: ρ·(x_plastic − x_*) = {reach:.3g} < {min_reach}, "
                         "w̄ is not saturated where the plastic branch is regressed (increase the "
                         "T-wave amplitude)")
    w_bar = theta / kw  # (A.12)
    # step 7: σ at x_*3 < x_* (A.13)
    x3 = design.x3 if design.x3 is not None else _refine(
        x, w_bar, _crossing(x, w_bar, -design.w3, 0, "w̄(x_*3)"), -design.w3, h, deg)
    if not x_min <= x3 < x_star:
        raise ValueError(f"design point x_*3 = {x3:.6g} m must satisfy X_min ≤ x_*3 < x_* = "
                         f"{x_star:.6g} m")
    w3, dw3 = local_fit(x, w_bar, x3, h, deg)
    if not w3 < 0:
        raise ValueError(f"w̄(x_*3) = {w3:.4g} must be negative (x_*3 < x_*)")
    sigma = 0.5 * ((dw3 / rho - 1.0) / (-w3) ** n + 1.0)
    if not all(np.isfinite(v) for v in (kw, kw_a10, rho, sigma)):
        raise ValueError("appendix-A steps produced non-finite parameters")
    return AppendixAResult(kxd, kw_reg, float(x_star), float(a), float(x1), float(x2), float(x3),
                           n, float(b), kw, kw_a10, float(rho), float(sigma), x_min, x_max,
                           float(reach), x, xd, fn, theta)
