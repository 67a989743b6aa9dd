"""The plain (reference) step kernel, batched over lanes (SPEC §1.4 and §2).

One control step of ``dt`` is ``n_sub`` sub-steps of h = dt/n_sub. In each sub-step:

1. the effective voltage follows the command exactly, u(t+h) = v_c + (u − v_c)·e^{−ηh}
   (snapped to v_c once within ``U_SNAP``, so a held command is reached exactly);
2. predictor: the base state at t+h with the device force held at its start value and
   the ground acceleration at the sub-step midpoint (linear interpolation); the end force
   from one Euler step of w over the predicted stroke (Heun's predictor);
3. corrector: the full state with the device force held at the average of the start and
   predicted end forces; w advanced over the corrected stroke by displacement-domain RK4
   (:func:`damper.advance_w_params`, ρ|Δd| ≤ w_step per RK4 step), and the end force
   evaluated at the sub-step's end voltage.

The shape parameters of w (ρ, σ, n, which vary by < 1 % over the whole voltage range) are
evaluated once per control step at the lagged voltage of the step's midpoint; κ_ẋ and κ_w
at every sub-step's end voltage.

The linear part uses the exact ZOH matrices (Φ, Γ_g, Γ_f) of the sub-step as dense
54×54 products. :mod:`.fast_kernel` computes the same scheme in modal coordinates;
this kernel is the readable reference the fast one is tested against.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..plant.damper import (
    SAT_TOL,
    _kw,
    _kxd,
    _n,
    _rho,
    _sigma,
    advance_w_from,
    advance_w_params,
    predict_w_from,
)

#: a lagged voltage this close to its command is set equal to it (normalised units)
U_SNAP = 1e-10
N_DEV = 16


@njit(cache=True, inline="always")
def ground_mid(ag0, ag1, l, j, n_sub):
    """Ground acceleration (x, y) of lane l at the midpoint of sub-step j (linear in time)."""
    frac = (j + 0.5) / n_sub
    return (ag0[l, 0] + frac * (ag1[l, 0] - ag0[l, 0]), ag0[l, 1] + frac * (ag1[l, 1] - ag0[l, 1]))


@njit(cache=True, inline="always")
def lag(u, vc, decay):
    """Exact driver-lag update with snapping (SPEC §2)."""
    x = vc + (u - vc) * decay
    if abs(x - vc) < U_SNAP:
        x = vc
    return x


@njit(cache=True, inline="always")
def start_power(w, dd, n):
    """|w|^n for a stroke dd, or −1 when w is saturated in dd's direction (not needed)."""
    if dd == 0.0 or (w >= 1.0 - SAT_TOL and dd > 0.0) or (w <= -1.0 + SAT_TOL and dd < 0.0):
        return -1.0
    aw = abs(w)
    return aw**n if aw > 0.0 else 0.0


@njit(cache=True, inline="always")
def corrected_w(w, awn, dd, rho, sig, n, w_step):
    """The corrector's w, reusing the predictor's |w|^n when it was computed."""
    if awn < 0.0:
        return advance_w_params(w, dd, rho, sig, n, w_step)
    return advance_w_from(w, awn, dd, rho, sig, n, w_step)


# The device side of one sub-step, shared by this kernel and the modal one, for lane l of
# the (L, 16) state arrays. ``cache`` (L, 16, 7) holds per device [u at the step's
# midpoint, ρ, σ, n, u at the sub-step's end, κ_ẋ, κ_w]; voltage functions are
# re-evaluated only when those voltages change. Arrays are indexed, never sliced into
# rows: a row view costs an atomic reference-count pair in compiled code, which was a third
# of the step's time when these functions took u[l], cache[l], p[k] (issue #22).
@njit(cache=True)
def devices_step_params(u, cmd, cache, p, l, decay_step_half):
    """ρ, σ, n at the lagged voltage of the control step's midpoint (p: (16, 25), one
    parameter row per device)."""
    for k in range(N_DEV):
        um = lag(u[l, k], cmd[l, k], decay_step_half)
        if um != cache[l, k, 0]:
            cache[l, k, 0] = um
            cache[l, k, 1] = _rho(um, p, k)
            cache[l, k, 2] = _sigma(um, p, k)
            cache[l, k, 3] = _n(um, p, k)


@njit(cache=True)
def devices_start(u, cmd, r, l, b0, b1, b2, cache, p, P, decay, d0, f0):
    """Sub-step start: end voltage (κ_ẋ, κ_w), strokes d0 and the force on the base f0 = −Pᵀr."""
    for i in range(3):
        f0[i] = 0.0
    for k in range(N_DEV):
        ue = lag(u[l, k], cmd[l, k], decay)
        if ue != cache[l, k, 4]:
            cache[l, k, 4] = ue
            cache[l, k, 5] = _kxd(ue, p, k)
            cache[l, k, 6] = _kw(ue, p, k)
        d0[k] = P[k, 0] * b0 + P[k, 1] * b1 + P[k, 2] * b2
        for i in range(3):
            f0[i] -= P[k, i] * r[l, k]


@njit(cache=True)
def devices_predict(w, r, l, d0, bs, cache, p, P, awn, df):
    """Heun predictor from the predicted base states bs (6): df = −Pᵀ (r_pred − r)/2."""
    for i in range(3):
        df[i] = 0.0
    for k in range(N_DEV):
        d1 = P[k, 0] * bs[0] + P[k, 1] * bs[1] + P[k, 2] * bs[2]
        dv1 = P[k, 0] * bs[3] + P[k, 1] * bs[4] + P[k, 2] * bs[5]
        wk = w[l, k]
        awn[k] = start_power(wk, d1 - d0[k], cache[l, k, 3])
        wp = wk if awn[k] < 0.0 else predict_w_from(wk, awn[k], d1 - d0[k], cache[l, k, 1],
                                                    cache[l, k, 2])
        rp = p[k, 0] * d1 + cache[l, k, 5] * dv1 + cache[l, k, 6] * wp
        for i in range(3):
            df[i] -= P[k, i] * 0.5 * (rp - r[l, k])


@njit(cache=True)
def devices_correct(w, r, u, l, d0, b, bl, cache, p, P, awn, w_step):
    """Corrector: w over the corrected stroke, end force and voltage, from base states
    b[bl] (6)."""
    for k in range(N_DEV):
        d1 = P[k, 0] * b[bl, 0] + P[k, 1] * b[bl, 1] + P[k, 2] * b[bl, 2]
        dv1 = P[k, 0] * b[bl, 3] + P[k, 1] * b[bl, 4] + P[k, 2] * b[bl, 5]
        w[l, k] = corrected_w(w[l, k], awn[k], d1 - d0[k], cache[l, k, 1], cache[l, k, 2],
                              cache[l, k, 3], w_step)
        r[l, k] = p[k, 0] * d1 + cache[l, k, 5] * dv1 + cache[l, k, 6] * w[l, k]
        u[l, k] = cache[l, k, 4]


@njit(cache=True)
def step_lanes(z, w, u, r, cache, cmd, ag0, ag1, active, Phi, Gg, Gf, P, p, decay,
               decay_step_half, n_sub, has_devices, w_step):
    """Advance every active lane by one control step, in place.

    z (L,54) state; w (L,16) hysteretic variables; u (L,16) effective voltages;
    r (L,16) resisting forces (kN); cache (L,16,7) voltage-function cache;
    cmd (L,16) commands in [0, 1] (checked by caller);
    ag0, ag1 (L,2) ground acceleration at the start and end of the step (m/s²).
    """
    L = z.shape[0]
    ns = z.shape[1]
    zn = np.empty(ns)
    f0 = np.zeros(3)
    df = np.zeros(3)
    bs = np.empty(6)
    b = np.empty((1, 6))
    d0 = np.empty(N_DEV)
    awn = np.empty(N_DEV)
    for l in range(L):
        if not active[l]:
            continue
        if has_devices:
            devices_step_params(u, cmd, cache, p, l, decay_step_half)
        for j in range(n_sub):
            agx, agy = ground_mid(ag0, ag1, l, j, n_sub)
            if has_devices:
                devices_start(u, cmd, r, l, z[l, 24], z[l, 25], z[l, 26], cache, p, P,
                              decay, d0, f0)
                for q in range(6):  # predictor on the 6 base states
                    row = 24 + q if q < 3 else 48 + q
                    acc = Gg[row, 0] * agx + Gg[row, 1] * agy
                    for i in range(3):
                        acc += Gf[row, i] * f0[i]
                    for c in range(ns):
                        acc += Phi[row, c] * z[l, c]
                    bs[q] = acc
                devices_predict(w, r, l, d0, bs, cache, p, P, awn, df)
            for row in range(ns):  # corrector: F_avg = f0 + df
                acc = Gg[row, 0] * agx + Gg[row, 1] * agy
                for i in range(3):
                    acc += Gf[row, i] * (f0[i] + df[i])
                for c in range(ns):
                    acc += Phi[row, c] * z[l, c]
                zn[row] = acc
            for row in range(ns):
                z[l, row] = zn[row]
            if has_devices:
                for i in range(3):
                    b[0, i] = z[l, 24 + i]
                    b[0, 3 + i] = z[l, 51 + i]
                devices_correct(w, r, u, l, d0, b, 0, cache, p, P, awn, w_step)


@njit(cache=True)
def outputs_lanes(z, r, Cz, Dr, y):
    """y[l] = Cz z[l] + Dr r[l] for every lane (response sample, see responses.OUTPUTS)."""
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


@njit(cache=True)
def clip_commands(raw, out):
    """out = raw clipped to [0, 1] (the driver saturates); returns the flat index of the
    first non-finite entry, or −1 (then ``out`` is complete)."""
    L, n = raw.shape
    for l in range(L):
        for k in range(n):
            v = raw[l, k]
            if not np.isfinite(v):
                return l * n + k
            out[l, k] = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)
    return -1
