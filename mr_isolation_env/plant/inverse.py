"""Inverse model of the MR damper with passivity and limitation constraints (SPEC §3, thesis ch. 3).

Simplified forward model (w ≈ sgn ḋ, κ_w piecewise linear in v, thesis eq. 3.4–3.6):

    r ≈ κ_x d + (κ_ẋa + κ_ẋb v) ḋ + (κ_wa + κ_wb v) sgn(ḋ)

inverted per segment (thesis eq. 3.7):

    v = (r* − κ_x d − κ_ẋa ḋ − κ_wa sgn ḋ) / (κ_ẋb ḋ + κ_wb sgn ḋ)

Each segment's candidate is kept only if it lies inside that segment. Constraints
(thesis §3.4): passivity — a device can only resist its own motion, so r*·ḋ ≤ 0 gives
v = 0; limitation — below the v = 0 surface v = 0, above the v = 1 surface v = 1.
ḋ = 0 exactly gives v = 0. Forces in kN, d in m, ḋ in m/s; v normalised (1 = 10 V).

One compiled implementation (:func:`inverse_command_scalar`) serves both the vectorised
API and the compiled hierarchical controller.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit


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

    @property
    def table(self) -> np.ndarray:
        """The κ_w segments as a (k, 4) array (v_low, v_high, κ_wa, κ_wb)."""
        return np.array(self.segments, dtype=float)

    def command(self, r_star: np.ndarray, d: np.ndarray, dv: np.ndarray) -> np.ndarray:
        """Command v ∈ [0, 1] that makes the simplified model give resisting force r* (kN)."""
        b = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (r_star, d, dv)))
        shape = b[0].shape
        r_star, d, dv = (np.ascontiguousarray(a).ravel() for a in b)
        out = np.empty(r_star.shape)
        _commands(r_star, d, dv, self.kx, self.kxd_a, self.kxd_b, self.table, out)
        return out.reshape(shape)


@njit(cache=True)
def _simplified_force(v, d, dv, kx, kxd_a, kxd_b, seg):
    """r(v) of the simplified model with the piecewise-linear κ_w table ``seg`` (k×4)."""
    kw = seg[seg.shape[0] - 1, 2] + seg[seg.shape[0] - 1, 3] * v
    for i in range(seg.shape[0]):
        if v <= seg[i, 1]:
            kw = seg[i, 2] + seg[i, 3] * v
            break
    s = 1.0 if dv > 0.0 else (-1.0 if dv < 0.0 else 0.0)
    return kx * d + (kxd_a + kxd_b * v) * dv + kw * s


@njit(cache=True)
def inverse_command_scalar(r_star, d, dv, kx, kxd_a, kxd_b, seg):
    """Command in [0, 1] for resisting force r* (kN) with passivity and limitation."""
    if dv == 0.0 or r_star * dv <= 0.0:
        return 0.0
    s = 1.0 if dv > 0.0 else -1.0
    r0 = _simplified_force(0.0, d, dv, kx, kxd_a, kxd_b, seg)
    r1 = _simplified_force(1.0, d, dv, kx, kxd_a, kxd_b, seg)
    if s * r_star <= s * r0:
        return 0.0
    if s * r_star >= s * r1:
        return 1.0
    base = r_star - kx * d - kxd_a * dv
    for i in range(seg.shape[0]):
        den = kxd_b * dv + seg[i, 3] * s
        if den != 0.0:
            cand = (base - seg[i, 2] * s) / den
            if seg[i, 0] <= cand <= seg[i, 1]:
                return min(1.0, max(0.0, cand))
    # between two segments' ends: the boundary whose force is nearest
    best, err = 0.0, np.inf
    for i in range(seg.shape[0]):
        for b in (seg[i, 0], seg[i, 1]):
            e = abs(_simplified_force(b, d, dv, kx, kxd_a, kxd_b, seg) - r_star)
            if e < err:
                best, err = b, e
    return min(1.0, max(0.0, best))



@njit(cache=True)
def _commands(r_star, d, dv, kx, kxd_a, kxd_b, seg, out):
    for i in range(r_star.shape[0]):
        out[i] = inverse_command_scalar(r_star[i], d[i], dv[i], kx, kxd_a, kxd_b, seg)


THESIS_INVERSE = InverseModel()


def inverse_command(r_star: np.ndarray, d: np.ndarray, dv: np.ndarray,
                    model: InverseModel = THESIS_INVERSE) -> np.ndarray:
    """Vectorised inverse model with passivity and limitation (SPEC §3)."""
    return model.command(r_star, d, dv)
