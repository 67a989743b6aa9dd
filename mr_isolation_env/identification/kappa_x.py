"""Step (a) of the extended identification: κ_x from a large sinusoid (thesis §2.5, fig. 2.10, 2.14–2.15).

Under a sinusoid far beyond the yield stroke, the force–displacement loop of
F_e = κ_x x + κ_ẋ ẋ + κ_w w (eq. 2.10) is inclined by κ_x: the average
inclination — the least-squares slope of F over one steady cycle, in which
the ẋ- and w ≈ sgn(ẋ)-terms average out against x — is the first estimate
(thesis eq. before 2.12: κ_x = 82.8/0.4 = 207 kN/m).

It is checked on the plastic branch of the (F − κ̂_x x)–velocity plot (eq. 2.12):
within one half-cycle every velocity occurs twice, once at the displacement
side x < x_c and once at x > x_c (x_c the centre of the stroke). On the plastic
branch w̄ = ±1, so the two curves differ only by (κ_x − κ̂_x)(x_H − x_L):

* separation > 0 — under-estimation: the branches are apart (fig. 2.10 top);
* separation ≈ 0 — good estimation: one single line (fig. 2.10 middle);
* separation < 0 — over-estimation: the branches cross over (fig. 2.10 bottom).

The separation is linear in κ̂_x, so κ̂_x ← κ̂_x + separation/(x_H − x_L) drives
it to zero (one step is exact for noise-free data; a few are taken).
Forces in kN, displacements in m, velocities in m/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import not_constant, series_set
from .excitation import last_cycle

#: fraction of the stroke after each reversal excluded from the plastic branch
PLASTIC_MARGIN = 0.2
#: |relative separation| below which κ_x counts as a good estimate
GOOD_TOLERANCE = 0.01


@dataclass(frozen=True)
class Separation:
    """Plastic-branch separation of the (F − κ̂_x x)–ẋ plot for one trial κ̂_x.

    ``separation`` (kN): mean F_n(x > x_c) − F_n(x < x_c) at matched velocity;
    ``relative``: separation / mean |F_n| on the plastic branch;
    ``lever`` (m): mean x_H − x_L at matched velocity;
    ``diagnosis``: "under", "good" or "over".
    """

    kappa_x: float
    separation: float
    relative: float
    lever: float
    diagnosis: str


@dataclass(frozen=True)
class KappaXEstimate:
    """Result of :func:`estimate_kappa_x`: the final κ_x (kN/m), the average
    inclination it started from, and the plastic-branch check at the final value."""

    kappa_x: float
    initial_slope: float
    check: Separation
    iterations: int


def _cycle(x, xd, force):
    arr = series_set(min_len=10, displacement=x, velocity=xd, force=force)
    x, xd, f = arr["displacement"], arr["velocity"], arr["force"]
    not_constant("displacement", x)
    not_constant("force", f)
    sl = last_cycle(x)
    return x[sl], xd[sl], f[sl]


def plastic_branch_separation(displacement, velocity, force, kappa_x: float, *,
                              margin: float = PLASTIC_MARGIN, n_bins: int = 20,
                              tol: float = GOOD_TOLERANCE) -> Separation:
    """Signed separation of the plastic branches of F − κ̂_x·x versus ẋ (fig. 2.10).

    Uses the last complete cycle of the data; samples within ``margin``·stroke
    after a reversal (the elastic/transition part) are excluded. Velocities
    are matched in ``n_bins`` bins of |ẋ|; the small mismatch of the mean
    velocity inside a bin is removed with the branch's overall ẋ-slope.
    """
    x, xd, f = _cycle(displacement, velocity, force)
    fn = f - kappa_x * x
    x_lo, x_hi = float(np.min(x)), float(np.max(x))
    stroke, xc = x_hi - x_lo, 0.5 * (x_lo + x_hi)
    seps, levers, scales = [], [], []
    for s in (+1.0, -1.0):
        dist = (x - x_lo) if s > 0 else (x_hi - x)
        m = (s * xd > 0) & (dist >= margin * stroke)
        if m.sum() < 4 * n_bins:
            raise ValueError("too few plastic-branch samples for the κ_x check; use a longer or "
                             "finer-sampled sinusoid")
        slope = np.polyfit(xd[m], fn[m], 1)[0]
        hi, lo = m & (x > xc), m & (x <= xc)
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
    rel = sep / scale
    diag = "good" if abs(rel) <= tol else ("under" if rel > 0 else "over")
    return Separation(float(kappa_x), sep, rel, lever, diag)


def average_inclination(displacement, velocity, force) -> float:
    """Least-squares slope (kN/m) of force versus displacement over the last cycle."""
    x, _, f = _cycle(displacement, velocity, force)
    return float(np.polyfit(x, f, 1)[0])


def estimate_kappa_x(displacement, velocity, force, *, margin: float = PLASTIC_MARGIN,
                     tol: float = GOOD_TOLERANCE, max_iter: int = 6) -> KappaXEstimate:
    """κ_x (kN/m) from a large-sinusoid test (thesis §2.5 steps 1–3).

    Starts from the average inclination of the force–displacement loop and
    corrects it until the plastic branches of (F − κ_x x)–ẋ coincide.
    Raises ``ValueError`` for degenerate data (constant, too short, non-finite,
    mismatched lengths, or an amplitude that does not reach the plastic branch).
    """
    k0 = average_inclination(displacement, velocity, force)
    k = k0
    chk = plastic_branch_separation(displacement, velocity, force, k, margin=margin, tol=tol)
    it = 0
    while it < max_iter and abs(chk.relative) > 1e-12:
        if chk.lever <= 0:
            raise ValueError("plastic-branch check failed: non-positive lever arm")
        k_new = k + chk.separation / chk.lever
        it += 1
        converged = abs(k_new - k) <= 1e-12 * max(abs(k), 1.0)
        k = k_new
        chk = plastic_branch_separation(displacement, velocity, force, k, margin=margin, tol=tol)
        if converged:
            break
    if chk.diagnosis != "good":
        raise ValueError(f"κ_x did not converge: plastic branches still {chk.diagnosis}-estimated "
                         f"(relative separation {chk.relative:.3g})")
    return KappaXEstimate(float(k), k0, chk, it)
