"""Compiled versions of the inverse model (SPEC §3) and the hierarchical rule (SPEC §4).

Same logic as :meth:`mr_isolation_env.inverse.InverseModel.command` and the four steps of
:mod:`baselines.hierarchical`, per lane and device, so evaluation over many lanes is not
dominated by NumPy call overhead. Tests check both give identical commands.
"""

from __future__ import annotations

import numpy as np
from numba import njit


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
def hierarchical_lanes(base_vel, force, stroke, stroke_vel, zeta, kx, kxd_a, kxd_b, seg, v, f_d):
    """The hierarchical rule for every lane; writes commands v (L,16) and f_d (L,2)."""
    L = force.shape[0]
    for l in range(L):
        for j in range(2):
            bv = base_vel[l, j]
            fd = -zeta if bv > 0.0 else (zeta if bv < 0.0 else 0.0)
            f_d[l, j] = fd
            f_mr = 0.0
            for i in range(8):
                f_mr += force[l, 8 * j + i]
            go = (fd - f_mr) * f_mr > 0.0
            n = 0
            for i in range(8):
                if go and force[l, 8 * j + i] * fd > 0.0:
                    n += 1
            for i in range(8):
                k = 8 * j + i
                if go and force[l, k] * fd > 0.0:
                    v[l, k] = inverse_command_scalar(-fd / n, stroke[l, k], stroke_vel[l, k],
                                                     kx, kxd_a, kxd_b, seg)
                else:
                    v[l, k] = 0.0
