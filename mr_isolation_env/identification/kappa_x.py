"""Step (a) of the extended identification: κ_x from a large sinusoid (thesis §2.5, fig. 2.10, 2.14–2.15).

Under a sinusoid far beyond the yield stroke, the force–displacement loop of
F_e = κ_x x + κ_ẋ ẋ + κ_w w (eq. 2.10) is inclined by κ_x. The first estimate
is the loop's average inclination — the least-squares slope of F on x over the
steady cycles, in which the ẋ- and w ≈ sgn(ẋ)-terms average out against x
(the thesis reads κ_x = 82.8/0.4 = 207 kN/m off the loop's main diameter).

It is checked on the plastic branch of the (F − κ̂_x x)–velocity plot (eq. 2.12):
within one half-cycle every velocity occurs twice, once on the side x < x_c
and once on x > x_c (x_c the centre of the stroke). On the plastic branch
w̄ = ±1, so the two curves differ only by (κ_x − κ̂_x)(x_H − x_L):

* separation > 0 — under-estimation: the branches lie apart (fig. 2.10 top);
* separation ≈ 0 — good estimation: a single line (fig. 2.10 middle);
* separation < 0 — over-estimation: the branches have crossed over (fig. 2.10 bottom).

The final κ_x is the value that makes the plastic branches one straight line
in the least-squares sense, i.e. the regression F = κ_x x + κ_ẋ ẋ + κ_w s
(s = ±1 the stroke direction) over all plastic samples of the steady cycles;
it zeroes the separation up to sampling/noise. Units: kN, m, s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import not_constant, series_set
from .excitation import plastic_samples, reversals

#: fraction of the stroke after each reversal excluded from the plastic branch
PLASTIC_MARGIN = 0.2
#: half-length of the main-diameter chord as a fraction of the half stroke (thesis: 0.2/0.5)
CHORD_FRACTION = 0.4
#: least (plastic-branch start − transition length)/transition length of the sinusoid
MIN_TRANSITION_RATIO = 8.0
#: largest RMS residual of a plastic-branch regression, as a fraction of κ_w
MAX_PLASTIC_RESIDUAL = 0.1
#: relative gap |κ̂_x/implied − 1| below which κ̂_x counts as a good estimate
GOOD_TOLERANCE = 0.01


@dataclass(frozen=True)
class Separation:
    """Plastic-branch separation of the (F − κ̂_x x)–ẋ plot for one trial κ̂_x.

    ``separation`` (kN): mean F_n(x > x_c) − F_n(x < x_c) at matched velocity;
    ``relative``: separation / mean |F_n| on the plastic branch;
    ``lever`` (m): mean x_H − x_L at matched velocity;
    ``implied_kappa_x`` (kN/m): κ̂_x + separation/lever, the value that closes the gap;
    ``diagnosis``: "under", "good" or "over" (good: |κ̂_x/implied − 1| ≤ tol).
    """

    kappa_x: float
    separation: float
    relative: float
    lever: float
    implied_kappa_x: float
    diagnosis: str


@dataclass(frozen=True)
class KappaXEstimate:
    """Result of :func:`estimate_kappa_x`: the final κ_x (kN/m), the average
    inclination it started from, and the plastic-branch check at the final value."""

    kappa_x: float
    initial_slope: float
    check: Separation


def _steady(x, xd, force, margin):
    arr = series_set(min_len=10, displacement=x, velocity=xd, force=force)
    x, xd, f = arr["displacement"], arr["velocity"], arr["force"]
    not_constant("displacement", x)
    not_constant("force", f)
    mask, s = plastic_samples(x, margin, xd)
    if mask.sum() < 50:
        raise ValueError(f"only {int(mask.sum())} plastic-branch samples; use a longer or "
                         "finer-sampled sinusoid")
    return x, xd, f, mask, s


def plastic_branch_separation(displacement, velocity, force, kappa_x: float, *,
                              margin: float = PLASTIC_MARGIN, n_bins: int = 20,
                              tol: float = GOOD_TOLERANCE) -> Separation:
    """Signed separation of the plastic branches of F − κ̂_x·x versus ẋ (fig. 2.10).

    Uses all steady cycles of the data; samples within ``margin``·stroke after
    a reversal (the elastic/transition part) are excluded. Velocities
    are matched in ``n_bins`` bins of |ẋ|; the small mismatch of the mean
    velocity inside a bin is removed with the branch's overall ẋ-slope.
    """
    x, xd, f, plastic, s_dir = _steady(displacement, velocity, force, margin)
    fn = f - kappa_x * x
    x_lo, x_hi = float(np.min(x)), float(np.max(x))
    xc = 0.5 * (x_lo + x_hi)
    seps, levers, scales = [], [], []
    for s in (+1.0, -1.0):
        m = plastic & (s_dir == s)
        if m.sum() < 4 * n_bins:
            raise ValueError("too few plastic-branch samples for the κ_x check; use a longer or "
                             "finer-sampled sinusoid")
        slope = np.polyfit(xd[m], fn[m], 1)[0]
        hi, lo = m & (x > xc), m & (x <= xc)
        if hi.sum() == 0 or lo.sum() == 0:
            raise ValueError("the plastic branch does not extend to both sides of the stroke "
                             "centre; the sinusoid amplitude is too small for the κ_x check")
        sp_h, sp_l = np.abs(xd[hi]), np.abs(xd[lo])
        a, b = max(sp_h.min(), sp_l.min()), min(sp_h.max(), sp_l.max())
        if not b > a:
            raise ValueError("the two sides of the plastic branch share no velocity range; the "
                             "sinusoid amplitude is too small for the κ_x check")
        edges = np.linspace(a, b, n_bins + 1)
        ih = np.digitize(sp_h, edges) - 1
        il = np.digitize(sp_l, edges) - 1
        sb, lb = [], []
        for k in range(n_bins):
            jh, jl = ih == k, il == k
            if jh.any() and jl.any():
                d_f = fn[hi][jh].mean() - fn[lo][jl].mean()
                d_v = xd[hi][jh].mean() - xd[lo][jl].mean()
                sb.append(d_f - slope * d_v)
                lb.append(x[hi][jh].mean() - x[lo][jl].mean())
        seps.append(np.mean(sb))
        levers.append(np.mean(lb))
        scales.append(np.mean(np.abs(fn[m])))
    sep, lever, scale = float(np.mean(seps)), float(np.mean(levers)), float(np.mean(scales))
    implied = float(kappa_x) + sep / lever
    good = abs(implied - kappa_x) <= tol * max(abs(implied), 1e-300)
    diag = "good" if good else ("under" if sep > 0 else "over")
    return Separation(float(kappa_x), sep, sep / scale, lever, implied, diag)


def transition_length(displacement: np.ndarray, w: np.ndarray) -> float:
    """Median stroke (m) from a reversal until w changes sign (the 'yield' stroke ≈ 1/ρ).

    Positions are local means over ±1 % of the half-cycle, so displacement noise
    (and the noise-biased extreme a reversal detector picks) does not inflate it.
    """
    rev = reversals(displacement)
    x = np.asarray(displacement, dtype=float)
    out = []
    for j in range(1, len(rev) - 1):
        i0, i1 = int(rev[j]), int(rev[j + 1])
        k = max(1, (i1 - i0) // 100)
        s_new = 1.0 if x[i1] > x[i0] else -1.0
        hit = np.flatnonzero(s_new * w[i0:i1] > 0)
        ic = i0 + int(hit[0]) if hit.size else i1
        x0 = x[max(0, i0 - k):i0 + k + 1].mean()
        xc = x[max(0, ic - k):ic + k + 1].mean()
        out.append(max(s_new * (xc - x0), 0.0))
    if not out:
        raise ValueError("need at least one complete cycle after the first reversal")
    return max(float(np.median(out)), 1e-12)


def check_plastic_fit(residual: np.ndarray, kappa_w: float, what: str,
                      tol: float = MAX_PLASTIC_RESIDUAL) -> None:
    """Raise ``ValueError`` unless the plastic-branch regression is a straight line:
    κ_w > 0 and RMS(residual) ≤ ``tol``·κ_w (w̄ = ±1 holds on the branch)."""
    if not kappa_w > 0:
        raise ValueError(f"{what}: plastic-branch intercept κ_w = {kappa_w:.4g} kN is not positive; "
                         "the amplitude is too small to reach the plastic branch (or the device "
                         "shows no hysteretic force)")
    rms = float(np.sqrt(np.mean(residual**2)))
    if rms > tol * kappa_w:
        raise ValueError(f"{what}: the plastic branch is not a straight line (RMS residual "
                         f"{rms:.3g} kN = {rms / kappa_w:.1%} of κ_w); the amplitude is too small "
                         "to reach the plastic branch w̄ ≈ ±1, or the measurement noise is too "
                         "large")


def average_inclination(displacement, velocity, force, *, margin: float = PLASTIC_MARGIN,
                        chord: float = CHORD_FRACTION) -> float:
    """Slope (kN/m) of the loop's main diameter (thesis §2.6.1: κ_x = 82.8/0.4).

    On every steady plastic half-cycle the force is read (by interpolation) at
    x_c ± chord·(half stroke) and the chord slope ΔF/Δx is averaged; under a
    sinusoid both ends of a chord share one velocity, so the viscous and
    hysteretic terms cancel.
    """
    x, xd, f, mask, s = _steady(displacement, velocity, force, margin)
    xc, half = 0.5 * (np.max(x) + np.min(x)), 0.5 * np.ptp(x)
    lo, hi = xc - chord * half, xc + chord * half
    edges = np.flatnonzero(np.diff(mask.astype(np.int8)) != 0) + 1
    slopes = []
    for seg in np.split(np.arange(len(x)), edges):
        if not mask[seg[0]] or len(seg) < 4:
            continue
        xs, fs = x[seg], f[seg]
        if xs.min() > lo or xs.max() < hi:
            continue
        order = np.argsort(xs)
        f_lo, f_hi = np.interp([lo, hi], xs[order], fs[order])
        slopes.append((f_hi - f_lo) / (hi - lo))
    if not slopes:
        raise ValueError("no steady plastic half-cycle spans the main-diameter chord; the sinusoid "
                         "amplitude is too small to reach the plastic branch")
    return float(np.median(slopes))


def estimate_kappa_x(displacement, velocity, force, *, margin: float = PLASTIC_MARGIN,
                     tol: float = GOOD_TOLERANCE) -> KappaXEstimate:
    """κ_x (kN/m) from a large-sinusoid test (thesis §2.5 steps 1–3).

    Average inclination first, then the plastic-branch line condition solved by
    least squares, then the separation check at the result (``check``). Raises
    ``ValueError`` for degenerate data (constant, too short, non-finite,
    mismatched lengths, or an amplitude that does not reach the plastic branch).
    """
    k0 = average_inclination(displacement, velocity, force, margin=margin)
    x, xd, f, m, s = _steady(displacement, velocity, force, margin)
    design = np.column_stack([x[m], xd[m], s[m]])
    coef, *_ = np.linalg.lstsq(design, f[m], rcond=None)
    k, kw = float(coef[0]), float(coef[2])
    check_plastic_fit(f[m] - design @ coef, kw, "sinusoid")
    w_est = (f - k * x - coef[1] * xd) / kw
    d0 = transition_length(x, w_est)
    ratio = (margin * float(np.ptp(x)) - d0) / d0
    if ratio < MIN_TRANSITION_RATIO:
        raise ValueError(f"sinusoid amplitude too small: the plastic branch starts only {ratio:.3g} "
                         f"transition lengths ({d0 * 1e3:.3g} mm) beyond w = 0, need "
                         f"{MIN_TRANSITION_RATIO}")
    chk = plastic_branch_separation(displacement, velocity, force, k, margin=margin, tol=tol)
    return KappaXEstimate(k, k0, chk)
