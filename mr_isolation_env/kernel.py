"""The compiled step kernel, batched over lanes (SPEC §1.4 and §2).

One control step of ``dt`` is ``n_sub`` sub-steps of h = dt/n_sub. In each sub-step:

1. the effective voltage follows the command exactly, u(t+h) = v_c + (u − v_c)·e^{−ηh};
2. predictor: the base state at t+h with the device force held at its start value,
   the ground acceleration at the sub-step midpoint (linear interpolation);
3. the hysteretic variable is advanced over the predicted stroke (displacement-domain
   RK4, :func:`damper.advance_w`, at the mid-step voltage), giving a predicted end force;
4. corrector: the full state with the device force held at the average of the start
   and predicted end forces; w and r re-evaluated on the corrected stroke.

The linear part uses the exact ZOH matrices (Φ, Γ_g, Γ_f) of the sub-step. Lanes are
independent; lanes with ``active[l] == False`` are left untouched.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange  # noqa: F401  (prange kept for future parallel builds)

from .damper import advance_w, resisting_force_scalar

_BD = (24, 25, 26)  # base displacement state indices
_BV = (51, 52, 53)  # base velocity state indices


@njit(cache=True)
def step_lanes(z, w, u, r, cmd, ag0, ag1, active, Phi, Gg, Gf, P, p, decay, decay_half,
               n_sub, has_devices, w_step):
    """Advance every active lane by one control step, in place.

    z (L,54) state; w (L,16) hysteretic variables; u (L,16) effective voltages;
    r (L,16) resisting forces (kN); cmd (L,16) commands in [0, 1] (checked by caller);
    ag0, ag1 (L,2) ground acceleration at the start and end of the step (m/s²).
    """
    L = z.shape[0]
    ns = z.shape[1]
    nd = 16
    zn = np.empty(ns)
    fgen = np.empty(3)
    bs = np.empty(6)
    d0 = np.empty(nd)
    d1 = np.empty(nd)
    dv1 = np.empty(nd)
    rp = np.empty(nd)
    um = np.empty(nd)
    for l in range(L):
        if not active[l]:
            continue
        for j in range(n_sub):
            frac = (j + 0.5) / n_sub
            agx = ag0[l, 0] + frac * (ag1[l, 0] - ag0[l, 0])
            agy = ag0[l, 1] + frac * (ag1[l, 1] - ag0[l, 1])
            if has_devices:
                for k in range(nd):
                    vc = cmd[l, k]
                    um[k] = vc + (u[l, k] - vc) * decay_half
                    u[l, k] = vc + (u[l, k] - vc) * decay
                    d0[k] = (P[k, 0] * z[l, 24] + P[k, 1] * z[l, 25] + P[k, 2] * z[l, 26])
                # generalised force on the base, F = −Pᵀ r (start of sub-step)
                for i in range(3):
                    acc = 0.0
                    for k in range(nd):
                        acc -= P[k, i] * r[l, k]
                    fgen[i] = acc
                # predictor on the 6 base states only
                for q in range(6):
                    row = _BD[q] if q < 3 else _BV[q - 3]
                    acc = Gg[row, 0] * agx + Gg[row, 1] * agy
                    for i in range(3):
                        acc += Gf[row, i] * fgen[i]
                    for c in range(ns):
                        acc += Phi[row, c] * z[l, c]
                    bs[q] = acc
                for k in range(nd):
                    d1[k] = P[k, 0] * bs[0] + P[k, 1] * bs[1] + P[k, 2] * bs[2]
                    dv1[k] = P[k, 0] * bs[3] + P[k, 1] * bs[4] + P[k, 2] * bs[5]
                    wp = advance_w(w[l, k], d1[k] - d0[k], um[k], p, w_step)
                    rp[k] = resisting_force_scalar(d1[k], dv1[k], wp, u[l, k], p)
                for i in range(3):
                    acc = 0.0
                    for k in range(nd):
                        acc -= P[k, i] * 0.5 * (r[l, k] + rp[k])
                    fgen[i] = acc
            else:
                fgen[0] = 0.0
                fgen[1] = 0.0
                fgen[2] = 0.0
            # corrector: full state
            for row in range(ns):
                acc = Gg[row, 0] * agx + Gg[row, 1] * agy
                acc += Gf[row, 0] * fgen[0] + Gf[row, 1] * fgen[1] + Gf[row, 2] * fgen[2]
                for c in range(ns):
                    acc += Phi[row, c] * z[l, c]
                zn[row] = acc
            for row in range(ns):
                z[l, row] = zn[row]
            if has_devices:
                for k in range(nd):
                    d1k = P[k, 0] * z[l, 24] + P[k, 1] * z[l, 25] + P[k, 2] * z[l, 26]
                    dv1k = P[k, 0] * z[l, 51] + P[k, 1] * z[l, 52] + P[k, 2] * z[l, 53]
                    w[l, k] = advance_w(w[l, k], d1k - d0[k], um[k], p, w_step)
                    r[l, k] = resisting_force_scalar(d1k, dv1k, w[l, k], u[l, k], p)


@njit(cache=True)
def outputs_lanes(z, r, Cz, Dr, y):
    """y[l] = Cz z[l] + Dr r[l] for every lane (response sample, see simulation.OUTPUTS)."""
    L = z.shape[0]
    ny = Cz.shape[0]
    ns = Cz.shape[1]
    nd = Dr.shape[1]
    for l in range(L):
        for i in range(ny):
            acc = 0.0
            for c in range(ns):
                acc += Cz[i, c] * z[l, c]
            for k in range(nd):
                acc += Dr[i, k] * r[l, k]
            y[l, i] = acc
