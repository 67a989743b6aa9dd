"""The scripted controllers compiled per lane (numba), beside their NumPy references.

Each function steps L lanes in one call, with the same arithmetic in the same order as
the reference classes (:class:`~baselines.hierarchical.Hierarchical`,
:class:`~baselines.hierarchical.AbsoluteVelocityObserver`,
:class:`~baselines.clipped_optimal.ClippedOptimal`, ``agents.search.structured.StructuredPolicy``)
except that matrix products are plain loops (the reference's go through BLAS): one step's
commands agree to ~1e-15 (``tests/test_compiled_controllers.py`` checks 1e-12). The
inverse model is the compiled one of :mod:`mr_isolation_env.plant.inverse`.

Observations arrive as the policy sees them (float32 or float64, (L, n), scaled); a field
is unscaled as :meth:`ObservationLayout.physical` does it: ``float64(obs[l, i]) · scale[i]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mr_isolation_env.plant.inverse import inverse_command_scalar

#: feature order of the structured law (agents.search.structured.FEATURES) as kernel codes
F_BIAS, F_STROKE, F_VELOCITY, F_AWAY, F_AWAY_STROKE, F_SKY, F_SKY_VELOCITY, F_ABS_VELOCITY, \
    F_FORCE, F_LQG, F_LQG_FORCE, F_HIER, F_ELAPSED, F_PEAK_STROKE = range(14)
#: velocity sources of the hierarchical rule (baselines.hierarchical.VELOCITIES)
V_RELATIVE, V_ABSOLUTE, V_ESTIMATED = 0, 1, 2
#: columns of the measurement rows written by :func:`measure_lane`
M_DISP, M_VEL, M_FORCE, M_STROKE, M_STROKE_VEL, M_SIZE = 0, 3, 6, 22, 38, 54


@njit(cache=True)
def hierarchical_lane(l, base_vel, force, stroke, stroke_vel, zeta, kx, kxd_a, kxd_b, seg, v, f_d):
    """The hierarchical rule (SPEC §4, thesis eq. 4.3/4.4) for lane ``l``: commands v[l]
    (16) and desired forces f_d[l] (2, kN) from ẋ₀ = base_vel[l] (m/s), device forces
    (kN), strokes (m) and stroke velocities (m/s)."""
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


@njit(cache=True)
def hierarchical_lanes(base_vel, force, stroke, stroke_vel, zeta, kx, kxd_a, kxd_b, seg, v, f_d):
    """The hierarchical rule for every lane; writes commands v (L,16) and f_d (L,2)."""
    for l in range(force.shape[0]):
        hierarchical_lane(l, base_vel, force, stroke, stroke_vel, zeta, kx, kxd_a, kxd_b, seg, v, f_d)


@njit(cache=True)
def measure_lane(l, obs, idx, scale, P, m):
    """Lane ``l``'s measurements into the row ``m[l]`` (:data:`M_SIZE` columns): base
    displacement u_b (m, rad) at :data:`M_DISP`, velocity u̇_b at :data:`M_VEL`, device
    forces F (kN) at :data:`M_FORCE`, strokes d = P u_b (m) at :data:`M_STROKE` and
    stroke velocities ḋ = P u̇_b at :data:`M_STROKE_VEL` (16 each). ``idx``/``scale``
    (22,): where base_disp, base_vel and force lie in ``obs`` and their scales."""
    for i in range(22):
        m[l, i] = np.float64(obs[l, idx[i]]) * scale[i]
    for k in range(16):
        d = 0.0
        dv = 0.0
        for j in range(3):
            d += m[l, j] * P[k, j]
            dv += m[l, 3 + j] * P[k, j]
        m[l, 22 + k] = d
        m[l, 38 + k] = dv



@njit(cache=True)
def observer_lane(l, m, PhiT, G0T, G1T, KbT, CbT, P, x, prev, fresh, tmp, vabs):
    """One step of the absolute-velocity observer (``AbsoluteVelocityObserver.update``) in
    lane ``l``: F_b = −(K_b u_b + C_b u̇_b) + Pᵀ F, x ← Φ x + G0 F_b,prev + G1 F_b (x = 0 on
    a fresh lane), F_b,prev ← F_b; writes the absolute base velocity vabs[l] (3, m/s, rad/s)."""
    n = x.shape[1]
    fb = np.empty(3)
    for j in range(3):
        s = 0.0
        for i in range(3):
            s += m[l, M_DISP + i] * KbT[i, j]
        t = 0.0
        for i in range(3):
            t += m[l, M_VEL + i] * CbT[i, j]
        f = 0.0
        for k in range(16):
            f += m[l, M_FORCE + k] * P[k, j]
        fb[j] = -(s + t) + f
    if fresh[l]:
        for i in range(n):
            x[l, i] = 0.0
        fresh[l] = False
    else:
        for i in range(n):
            tmp[i] = 0.0
        for r in range(n):
            xr = x[l, r]
            for i in range(n):
                tmp[i] += xr * PhiT[r, i]
        for i in range(n):
            a = 0.0
            for j in range(3):
                a += prev[l, j] * G0T[j, i]
            b = 0.0
            for j in range(3):
                b += fb[j] * G1T[j, i]
            x[l, i] = (tmp[i] + a) + b
    for j in range(3):
        prev[l, j] = fb[j]
        vabs[l, j] = x[l, n - 3 + j]


@njit(cache=True)
def kalman_lane(l, y, m, C, LkT, KT, PhiT, GFT, x, tmp, acc, f_c):
    """One step of the clipped-optimal LQG estimator (``ClippedOptimal.act``) in lane ``l``:
    x ← x + L (y − C x) (measurement update), f_c = −K x (desired forces, kN), then
    x ← Φ x + Γ_F F with the measured forces F. ``y`` (L, n_y) the lane's measurements;
    the gains come transposed (Lᵀ, Kᵀ, Φᵀ, Γ_Fᵀ) so every product runs along rows (the
    sums keep their order: term r = 0, 1, … as in a dot product); ``tmp``, ``acc`` (n,)
    scratch."""
    n = x.shape[1]
    ny = C.shape[0]
    nk = KT.shape[1]
    innov = np.empty(ny)
    for r in range(ny):
        s = 0.0
        for i in range(n):
            s += x[l, i] * C[r, i]
        innov[r] = y[l, r] - s
    for i in range(n):
        acc[i] = 0.0
    for r in range(ny):
        e = innov[r]
        for i in range(n):
            acc[i] += e * LkT[r, i]
    for i in range(n):
        tmp[i] = x[l, i] + acc[i]
    for k in range(nk):
        f_c[l, k] = 0.0
    for i in range(n):
        t = tmp[i]
        for k in range(nk):
            f_c[l, k] += t * KT[i, k]
    for k in range(nk):
        f_c[l, k] = -f_c[l, k]
    for i in range(n):
        acc[i] = 0.0
    for r in range(n):
        t = tmp[r]
        for i in range(n):
            acc[i] += t * PhiT[r, i]
    for i in range(n):
        x[l, i] = acc[i]
    for i in range(n):
        acc[i] = 0.0
    for k in range(16):
        F = m[l, M_FORCE + k]
        for i in range(n):
            acc[i] += F * GFT[k, i]
    for i in range(n):
        x[l, i] += acc[i]


@njit(cache=True)
def hierarchical_step(obs, idx, scale, P, mode, gain, dt, ag_idx, ag_scale, vg, prev_ag, vfresh,
                      PhiT, G0T, G1T, KbT, CbT, x, prev, fresh, zeta, kx, kxd_a, kxd_b, seg,
                      m, vd, v, f_d):
    """``Hierarchical.act`` for every lane: measurements, ẋ₀ (``mode``: :data:`V_RELATIVE`,
    :data:`V_ABSOLUTE` — plus ``gain`` × the trapezoid integral of the ground acceleration
    at ``ag_idx`` — or :data:`V_ESTIMATED`, the observer), the rule; writes v (L, 16),
    f_d (L, 2)."""
    L = obs.shape[0]
    tmp = np.empty(x.shape[1])
    for l in range(L):
        measure_lane(l, obs, idx, scale, P, m)
        for j in range(3):
            vd[l, j] = m[l, M_VEL + j]
        if mode == V_ABSOLUTE:
            for j in range(2):
                ag = np.float64(obs[l, ag_idx[j]]) * ag_scale[j]
                g = vg[l, j] + 0.5 * dt * (ag + prev_ag[l, j])
                if vfresh[l]:
                    g = 0.0
                vg[l, j] = g
                prev_ag[l, j] = ag
                vd[l, j] += gain * g
            vfresh[l] = False
        elif mode == V_ESTIMATED:
            observer_lane(l, m, PhiT, G0T, G1T, KbT, CbT, P, x, prev, fresh, tmp, vd)
    hierarchical_lanes(vd, m[:, M_FORCE:M_FORCE + 16], m[:, M_STROKE:M_STROKE + 16],
                       m[:, M_STROKE_VEL:M_STROKE_VEL + 16], zeta, kx, kxd_a, kxd_b, seg, v, f_d)


@njit(cache=True)
def clipped_optimal_step(obs, idx, scale, P, y_idx, y_scale, C, LkT, KT, PhiT, GFT, x, m, y, f_c, v):
    """``ClippedOptimal.act`` for every lane: measurements, the Kalman update, f_c = −K x̂,
    the prediction with the measured forces and the clipping v = H((f_c − F)·F); writes
    v (L, 16) and f_c (L, 16, kN). ``y_idx``/``y_scale``: the estimator's measurements;
    gains as :func:`kalman_lane` takes them."""
    L = obs.shape[0]
    tmp = np.empty(x.shape[1])
    acc = np.empty(x.shape[1])
    for l in range(L):
        measure_lane(l, obs, idx, scale, P, m)
        for r in range(y_idx.shape[0]):
            y[l, r] = np.float64(obs[l, y_idx[r]]) * y_scale[r]
        kalman_lane(l, y, m, C, LkT, KT, PhiT, GFT, x, tmp, acc, f_c)
        for k in range(16):
            F = m[l, M_FORCE + k]
            v[l, k] = 1.0 if (f_c[l, k] - F) * F > 0.0 else 0.0


@njit(cache=True)
def structured_features(obs, idx, scale, P, used, ds, vs, fs, dt, elapsed_scale, lqg_cap,
                        steps, peak, PhiT, G0T, G1T, KbT, CbT, xo, prev, fresh, zeta, kx,
                        kxd_a, kxd_b, seg, C, LkT, KT, PhikT, GFT, xk, m, vabs, hv, hfd, f_c, phi):
    """``StructuredPolicy.features`` for every lane: phi[l, f, i] (L, 14, 16) for the used
    features f (``used`` (14,) bool; the observer runs when ``used[F_SKY…F_HIER]`` any,
    the Kalman filter when ``used[F_LQG]`` or ``used[F_LQG_FORCE]``); advances the
    law's clock ``steps`` (L,), running peaks ``peak`` (L, 16, m) and the estimators."""
    L = obs.shape[0]
    tmpo = np.empty(xo.shape[1])
    tmpk = np.empty(xk.shape[1])
    acck = np.empty(xk.shape[1])
    need_va = used[F_SKY] or used[F_SKY_VELOCITY] or used[F_ABS_VELOCITY] or used[F_HIER]
    need_lqg = used[F_LQG] or used[F_LQG_FORCE]
    for l in range(L):
        measure_lane(l, obs, idx, scale, P, m)
        el = min(steps[l] * dt / elapsed_scale, 1.0)
        for i in range(16):
            d = m[l, M_STROKE + i]
            dd = m[l, M_STROKE_VEL + i]
            F = m[l, M_FORCE + i]
            ad = abs(d) / ds
            phi[l, F_BIAS, i] = 1.0
            phi[l, F_STROKE, i] = ad
            phi[l, F_VELOCITY, i] = abs(dd) / vs
            p = d * dd
            s = 1.0 if p > 0.0 else (-1.0 if p < 0.0 else (p if p != p else 0.0))
            phi[l, F_AWAY, i] = s
            phi[l, F_AWAY_STROKE, i] = s * ad
            phi[l, F_FORCE, i] = abs(F) / fs
            phi[l, F_ELAPSED, i] = el
            if used[F_PEAK_STROKE]:
                a = abs(d)
                pk = peak[l, i]
                pk = pk if pk >= a else a
                peak[l, i] = pk
                phi[l, F_PEAK_STROKE, i] = a / max(pk, ds)
        steps[l] += 1.0
        if need_va:
            observer_lane(l, m, PhiT, G0T, G1T, KbT, CbT, P, xo, prev, fresh, tmpo, vabs)
            for i in range(16):
                va = 0.0
                for j in range(3):
                    va += vabs[l, j] * P[i, j]
                F = m[l, M_FORCE + i]
                gate = 1.0 if F * va < 0.0 else 0.0
                phi[l, F_SKY, i] = gate
                phi[l, F_SKY_VELOCITY, i] = gate * abs(va) / vs
                phi[l, F_ABS_VELOCITY, i] = abs(va) / vs
            if used[F_HIER]:
                hierarchical_lane(l, vabs, m[:, M_FORCE:M_FORCE + 16], m[:, M_STROKE:M_STROKE + 16],
                                  m[:, M_STROKE_VEL:M_STROKE_VEL + 16], zeta, kx, kxd_a, kxd_b,
                                  seg, hv, hfd)
                for i in range(16):
                    phi[l, F_HIER, i] = hv[l, i]
        if need_lqg:
            kalman_lane(l, m, m, C, LkT, KT, PhikT, GFT, xk, tmpk, acck, f_c)
            for i in range(16):
                F = m[l, M_FORCE + i]
                gate = 1.0 if (f_c[l, i] - F) * F > 0.0 else 0.0
                phi[l, F_LQG, i] = gate
                phi[l, F_LQG_FORCE, i] = gate * min(abs(f_c[l, i]) / fs, lqg_cap)


@njit(cache=True)
def structured_combine(theta, offsets, has_offsets, used, phi, out):
    """The law (S1): out[l, i] = clip(Σ_f (θ[l, f] + offsets[l, f])·phi[l, f, i], 0, 1)
    over the used features in order (``has_offsets`` False: θ alone)."""
    L = out.shape[0]
    for l in range(L):
        for i in range(16):
            out[l, i] = 0.0
        for f in range(used.shape[0]):
            if used[f]:
                t = theta[l, f] + offsets[l, f] if has_offsets else theta[l, f]
                for i in range(16):
                    out[l, i] += t * phi[l, f, i]
        for i in range(16):
            z = out[l, i]
            out[l, i] = min(max(z, 0.0), 1.0) if z == z else z
