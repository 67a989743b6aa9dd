"""The fast step kernel: the scheme of :mod:`.kernel` in modal coordinates, parallel over lanes.

The 54-state plant is diagonalised once, A = V Λ V⁻¹ (27 conjugate pairs, all modes
under-damped); one mode of each pair is kept, q (27, complex) with z = 2 Re(V q). The
exact ZOH sub-step becomes q ← e^{λh} q + Γ̃_g a_g + Γ̃_f F with Γ̃ = V⁻¹ Γ, and the base
states follow from z_b = 2 Re(V_b q). Since the predictor and corrector differ only in
the device force, the corrected base state is the predicted one plus Γ_f,b ΔF. Voltage
functions are re-evaluated only when a device's lagged voltage changes (they are cached
per lane and device), and lanes run in parallel (numba ``prange``).

The result equals the plain kernel's to rounding (tests: within 1e-8 relative).
"""

from __future__ import annotations

import types
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from .damper import _kw, _kxd, _n, _rho, _sigma, predict_w_from
from .kernel import N_DEV, corrected_w, lag, start_power


@dataclass(frozen=True)
class ModalPlant:
    """Modal matrices of one sub-step h: e^{λh} (27), Γ̃_g (27×2), Γ̃_f (27×3),
    V_b (6×27) base-state rows of V, Γ_f,b (6×3), V (54×27) for reconstructing z."""

    lam_h: np.ndarray
    Gg: np.ndarray
    Gf: np.ndarray
    Vb: np.ndarray
    Gfb: np.ndarray
    V: np.ndarray
    Vinv: np.ndarray


def modal_plant(A: np.ndarray, Phi: np.ndarray, Gg: np.ndarray, Gf: np.ndarray, h: float) -> ModalPlant:
    """Diagonalise A and transform the exact ZOH matrices of step h."""
    lam, V = np.linalg.eig(A)
    if np.any(np.abs(lam.imag) < 1e-9 * np.abs(lam)):
        raise ValueError("plant has an over-damped (real) mode; the modal kernel needs pairs")
    keep = np.flatnonzero(lam.imag > 0)
    order = keep[np.argsort(np.abs(lam[keep]))]
    Vinv = np.linalg.inv(V)
    Vk, Wk = V[:, order], Vinv[order]
    base = np.r_[24:27, 51:54]
    return ModalPlant(
        lam_h=np.ascontiguousarray(np.exp(lam[order] * h)),
        Gg=np.ascontiguousarray(Wk @ Gg), Gf=np.ascontiguousarray(Wk @ Gf),
        Vb=np.ascontiguousarray(Vk[base]), Gfb=np.ascontiguousarray(Gf[base]),
        V=np.ascontiguousarray(Vk), Vinv=np.ascontiguousarray(Wk),
    )


@njit(cache=True, inline="always")
def _base_states(Vb, q, out):
    for i in range(6):
        acc = 0.0
        for m in range(q.shape[0]):
            acc += Vb[i, m].real * q[m].real - Vb[i, m].imag * q[m].imag
        out[i] = 2.0 * acc


def _step_lanes_modal(q, zb, w, u, r, cache, cmd, ag0, ag1, active, lam_h, Gg, Gf, Vb, Gfb,
                      P, p, decay, decay_step_half, n_sub, has_devices, w_step):
    """Advance every active lane one control step, in place (same scheme as kernel.step_lanes).

    q (L,27) complex modal state; zb (L,6) base states; w, u, r (L,16);
    cache (L,16,7): [u at the step's midpoint, ρ, σ, n, u at the sub-step's end, κ_ẋ, κ_w].
    """
    L = q.shape[0]
    nm = q.shape[1]
    for l in prange(L):
        if not active[l]:
            continue
        qp = np.empty(nm, dtype=np.complex128)
        f0 = np.empty(3)
        df = np.empty(3)
        bs = np.empty(6)
        d0 = np.empty(N_DEV)
        d1 = np.empty(N_DEV)
        dv1 = np.empty(N_DEV)
        rp = np.empty(N_DEV)
        awn = np.empty(N_DEV)
        if has_devices:
            for k in range(N_DEV):
                c = cache[l, k]
                um = lag(u[l, k], cmd[l, k], decay_step_half)
                if um != c[0]:
                    c[0] = um
                    c[1] = _rho(um, p)
                    c[2] = _sigma(um, p)
                    c[3] = _n(um, p)
        for j in range(n_sub):
            frac = (j + 0.5) / n_sub
            agx = ag0[l, 0] + frac * (ag1[l, 0] - ag0[l, 0])
            agy = ag0[l, 1] + frac * (ag1[l, 1] - ag0[l, 1])
            for i in range(3):
                f0[i] = 0.0
                df[i] = 0.0
            if has_devices:
                for k in range(N_DEV):
                    c = cache[l, k]
                    ue = lag(u[l, k], cmd[l, k], decay)
                    if ue != c[4]:
                        c[4] = ue
                        c[5] = _kxd(ue, p)
                        c[6] = _kw(ue, p)
                    d0[k] = P[k, 0] * zb[l, 0] + P[k, 1] * zb[l, 1] + P[k, 2] * zb[l, 2]
                    for i in range(3):
                        f0[i] -= P[k, i] * r[l, k]
            for m in range(nm):
                qp[m] = (lam_h[m] * q[l, m] + Gg[m, 0] * agx + Gg[m, 1] * agy
                         + Gf[m, 0] * f0[0] + Gf[m, 1] * f0[1] + Gf[m, 2] * f0[2])
            _base_states(Vb, qp, bs)
            if has_devices:
                for k in range(N_DEV):
                    c = cache[l, k]
                    d1[k] = P[k, 0] * bs[0] + P[k, 1] * bs[1] + P[k, 2] * bs[2]
                    dv1[k] = P[k, 0] * bs[3] + P[k, 1] * bs[4] + P[k, 2] * bs[5]
                    awn[k] = start_power(w[l, k], d1[k] - d0[k], c[3])
                    wp = w[l, k] if awn[k] < 0.0 else predict_w_from(w[l, k], awn[k], d1[k] - d0[k],
                                                                     c[1], c[2])
                    rp[k] = p[0] * d1[k] + c[5] * dv1[k] + c[6] * wp
                for k in range(N_DEV):
                    for i in range(3):
                        df[i] -= P[k, i] * 0.5 * (rp[k] - r[l, k])
            for m in range(nm):
                q[l, m] = qp[m] + Gf[m, 0] * df[0] + Gf[m, 1] * df[1] + Gf[m, 2] * df[2]
            for i in range(6):
                zb[l, i] = bs[i] + Gfb[i, 0] * df[0] + Gfb[i, 1] * df[1] + Gfb[i, 2] * df[2]
            if has_devices:
                for k in range(N_DEV):
                    c = cache[l, k]
                    d1k = P[k, 0] * zb[l, 0] + P[k, 1] * zb[l, 1] + P[k, 2] * zb[l, 2]
                    dv1k = P[k, 0] * zb[l, 3] + P[k, 1] * zb[l, 4] + P[k, 2] * zb[l, 5]
                    w[l, k] = corrected_w(w[l, k], awn[k], d1k - d0[k], c[1], c[2], c[3], w_step)
                    r[l, k] = p[0] * d1k + c[5] * dv1k + c[6] * w[l, k]
                    u[l, k] = c[4]


def _outputs_lanes_modal(q, zb, r, Cb, Cm, rows_m, Dr, y):
    """y = Cb z_b + 2 Re(Cm q) (rows ``rows_m``) + Dr r, for every lane."""
    L = q.shape[0]
    ny = Cb.shape[0]
    nm = q.shape[1]
    for l in prange(L):
        for i in range(ny):
            acc = 0.0
            for c in range(6):
                acc += Cb[i, c] * zb[l, c]
            for k in range(N_DEV):
                acc += Dr[i, k] * r[l, k]
            y[l, i] = acc
        for a in range(rows_m.shape[0]):
            acc = 0.0
            for m in range(nm):
                acc += Cm[a, m].real * q[l, m].real - Cm[a, m].imag * q[l, m].imag
            y[l, rows_m[a]] += 2.0 * acc


def _renamed(f, name: str):
    """A copy of ``f`` under another name, so numba caches its two builds separately."""
    g = types.FunctionType(f.__code__, f.__globals__, name, f.__defaults__, f.__closure__)
    g.__qualname__ = name
    g.__doc__ = f.__doc__
    return g


# one serial and one parallel build of each kernel (prange runs as range in the serial one)
step_lanes_modal = njit(cache=True)(_step_lanes_modal)
step_lanes_modal_parallel = njit(cache=True, parallel=True)(
    _renamed(_step_lanes_modal, "_step_lanes_modal_parallel"))
outputs_lanes_modal = njit(cache=True)(_outputs_lanes_modal)
outputs_lanes_modal_parallel = njit(cache=True, parallel=True)(
    _renamed(_outputs_lanes_modal, "_outputs_lanes_modal_parallel"))
#: lanes from which the parallel builds are used
PARALLEL_MIN_LANES = 8
