"""The hierarchical rule (SPEC §4) compiled per lane and device, so evaluation over many
lanes is not dominated by NumPy call overhead; the inverse model is the compiled one of
:mod:`mr_isolation_env.plant.inverse`."""

from __future__ import annotations

from numba import njit

from mr_isolation_env.plant.inverse import inverse_command_scalar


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
