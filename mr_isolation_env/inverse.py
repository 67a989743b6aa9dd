"""Inverse model of the MR damper with passivity and limitation constraints (SPEC §3, thesis ch. 3).

Simplified forward model (w ≈ sgn ḋ, κ_w piecewise linear in v, thesis eq. 3.4–3.6):

    r ≈ κ_x d + (κ_ẋa + κ_ẋb v) ḋ + (κ_wa + κ_wb v) sgn(ḋ)

inverted per segment (thesis eq. 3.7):

    v = (r* − κ_x d − κ_ẋa ḋ − κ_wa sgn ḋ) / (κ_ẋb ḋ + κ_wb sgn ḋ)

Each segment's candidate is kept only if it lies inside that segment. Constraints
(thesis §3.4): passivity — a device can only resist its own motion, so r*·ḋ ≤ 0 gives
v = 0; limitation — below the v = 0 surface v = 0, above the v = 1 surface v = 1.
ḋ = 0 exactly gives v = 0. Forces in kN, d in m, ḋ in m/s; v normalised (1 = 10 V).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class InverseModel:
    """Coefficients of the simplified model: κ_x (kN/m), κ_ẋa, κ_ẋb (kN·s/m) and the
    κ_w segments (v_low, v_high, κ_wa kN, κ_wb kN) of thesis Table 3.1."""

    kx: float = 207.0
    kxd_a: float = 89.64
    kxd_b: float = 292.0
    segments: tuple[tuple[float, float, float, float], ...] = field(default=(
        (0.0, 0.52, 65.20, 1720.8),
        (0.52, 0.9, 902.1, 109.10),
        (0.9, 1.0, 349.1, 715.30),
    ))

    def kappa_w(self, v: np.ndarray) -> np.ndarray:
        """Piecewise-linear κ_w(v) (kN) of the simplified model."""
        v = np.asarray(v, dtype=float)
        out = np.zeros_like(v)
        for lo, hi, a, b in reversed(self.segments):
            out = np.where(v <= hi, a + b * v, out)
        return out

    def force(self, v: np.ndarray, d: np.ndarray, dv: np.ndarray) -> np.ndarray:
        """Simplified forward model r(v, d, ḋ) (kN)."""
        v = np.asarray(v, dtype=float)
        return self.kx * d + (self.kxd_a + self.kxd_b * v) * dv + self.kappa_w(v) * np.sign(dv)

    def command(self, r_star: np.ndarray, d: np.ndarray, dv: np.ndarray) -> np.ndarray:
        """Command v ∈ [0, 1] that makes the simplified model give resisting force r* (kN)."""
        r_star, d, dv = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (r_star, d, dv)))
        s = np.sign(dv)
        base = r_star - self.kx * d - self.kxd_a * dv
        v = np.full(r_star.shape, np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            for lo, hi, a, b in self.segments:
                cand = (base - a * s) / (self.kxd_b * dv + b * s)
                ok = np.isnan(v) & (cand >= lo) & (cand <= hi)
                v = np.where(ok, cand, v)
        # limitation: outside the realisable range → the nearer surface
        r0 = self.force(0.0, d, dv)
        r1 = self.force(1.0, d, dv)
        below = s * r_star <= s * r0
        above = s * r_star >= s * r1
        v = np.where(below, 0.0, np.where(above, 1.0, v))
        # a target between two segments' ends (the table is not exactly continuous):
        # take the segment boundary whose force is nearest
        gap = np.isnan(v)
        if gap.any():
            bounds = np.array(sorted({lo for lo, *_ in self.segments} | {hi for _, hi, *_ in self.segments}))
            f = np.stack([self.force(b, d, dv) for b in bounds])
            v = np.where(gap, bounds[np.argmin(np.abs(f - r_star), axis=0)], v)
        # passivity (and ḋ = 0): the device cannot push
        v = np.where((r_star * dv <= 0) | (dv == 0), 0.0, v)
        return np.clip(v, 0.0, 1.0)


THESIS_INVERSE = InverseModel()


def inverse_command(r_star: np.ndarray, d: np.ndarray, dv: np.ndarray,
                    model: InverseModel = THESIS_INVERSE) -> np.ndarray:
    """Vectorised inverse model with passivity and limitation (SPEC §3)."""
    return model.command(r_star, d, dv)
