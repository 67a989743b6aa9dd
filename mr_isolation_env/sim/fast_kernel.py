"""The fast step kernel: the scheme of :mod:`.kernel` in modal coordinates, parallel over lanes.

The 54-state plant is diagonalised once, A = V Λ V⁻¹ (27 conjugate pairs, all modes
under-damped); one mode of each pair is kept, q (27, complex) with z = 2 Re(V q). The
exact ZOH sub-step becomes q ← e^{λh} q + Γ̃_g a_g + Γ̃_f F with Γ̃ = V⁻¹ Γ, and the base
states follow from z_b = 2 Re(V_b q). Since the predictor and corrector differ only in
the device force, the corrected base state is the predicted one plus Γ_f,b ΔF. The device side
of each sub-step is literally the plain kernel's (``kernel.devices_*``), and lanes run
in parallel (numba ``prange``).

The result equals the plain kernel's to rounding (tests: within 1e-8 relative).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange
from numba.extending import register_jitable

from ..compiled import FASTMATH, renamed
from ..borrow import borrowed
from .kernel import (
    N_DEV,
    devices_correct,
    devices_predict,
    devices_start,
    devices_step_params,
    ground_mid,
)


#: scratch floats per lane besides the predicted modal state (2 per mode): the start
#: and predictor forces f0, df (3 each), the predicted base states (6), the strokes d0
#: and the powers |w|^n (16 each)
WORK_FIXED = 12 + 2 * N_DEV


@register_jitable
def work_size(n_modes: int) -> int:
    """Floats of scratch per lane that :func:`step_lanes_modal` needs (its ``work``)."""
    return 2 * n_modes + WORK_FIXED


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


def _step_lanes_modal(q, zb, w, u, r, cache, cmd, ag0, ag1, active, lam_h, Gg, Gf, Vb, Gfb,
                      P, p, decay, decay_step_half, n_sub, has_devices, w_step, work):
    """Advance every active lane one control step, in place (same scheme as kernel.step_lanes).

    q (L,27) complex modal state; zb (L,6) base states; w, u, r (L,16);
    cache (L,16,7): [u at the step's midpoint, ρ, σ, n, u at the sub-step's end, κ_ẋ, κ_w];
    work (L, :func:`work_size`) scratch (its content is not read). The lane arrays are
    :func:`..borrow.borrowed` (arguments, held by the caller), so their row views cost no
    reference counting.

    The complex products are written out in real arithmetic, operation for operation
    those numba emits for the complex expressions (e^{λh} q: (ac − bd) + i(ad + bc)); a
    complex constant times a real input (a_g, F) is the real scaling of both parts, which
    equals numba's product with the real promoted to complex (c + 0i) up to the sign of
    an exact zero. The base-state sums run mode by mode into six accumulators, each in the
    same order as a row-by-row dot product. So the results are the complex form's to the
    bit, and the mode loops are plain real arithmetic the compiler can vectorise.
    """
    L = q.shape[0]
    nm = q.shape[1]
    q, zb, w, u, r, cache = borrowed(q), borrowed(zb), borrowed(w), borrowed(u), borrowed(r), borrowed(cache)
    cmd, ag0, ag1, work = borrowed(cmd), borrowed(ag0), borrowed(ag1), borrowed(work)
    for l in prange(L):
        if not active[l]:
            continue
        # the lane's scratch: predicted modal state (Re, Im), forces, base states, strokes, |w|^n
        wl = work[l]
        qpr = wl[:nm]
        qpi = wl[nm:2 * nm]
        f0 = wl[2 * nm:2 * nm + 3]
        df = wl[2 * nm + 3:2 * nm + 6]
        bs = wl[2 * nm + 6:2 * nm + 12]
        d0 = wl[2 * nm + 12:2 * nm + 12 + N_DEV]
        awn = wl[2 * nm + 12 + N_DEV:2 * nm + 12 + 2 * N_DEV]
        for i in range(3):
            f0[i] = 0.0
            df[i] = 0.0
        if has_devices:
            devices_step_params(u, cmd, cache, p, l, decay_step_half)
        for j in range(n_sub):
            agx, agy = ground_mid(ag0, ag1, l, j, n_sub)
            if has_devices:
                devices_start(u, cmd, r, l, zb[l, 0], zb[l, 1], zb[l, 2], cache, p, P,
                              decay, d0, f0)
            f00 = f0[0]
            f01 = f0[1]
            f02 = f0[2]
            for m in range(nm):
                lr = lam_h[m].real
                li = lam_h[m].imag
                qr = q[l, m].real
                qi = q[l, m].imag
                qpr[m] = (lr * qr - li * qi + Gg[m, 0].real * agx + Gg[m, 1].real * agy
                          + Gf[m, 0].real * f00 + Gf[m, 1].real * f01 + Gf[m, 2].real * f02)
                qpi[m] = (lr * qi + li * qr + Gg[m, 0].imag * agx + Gg[m, 1].imag * agy
                          + Gf[m, 0].imag * f00 + Gf[m, 1].imag * f01 + Gf[m, 2].imag * f02)
            for i in range(6):
                bs[i] = 0.0
            for m in range(nm):
                xr = qpr[m]
                xi = qpi[m]
                for i in range(6):
                    bs[i] += Vb[i, m].real * xr - Vb[i, m].imag * xi
            for i in range(6):
                bs[i] = 2.0 * bs[i]
            if has_devices:
                devices_predict(w, r, l, d0, bs, cache, p, P, awn, df)
            d0_ = df[0]
            d1_ = df[1]
            d2_ = df[2]
            for m in range(nm):
                q[l, m] = complex(qpr[m] + Gf[m, 0].real * d0_ + Gf[m, 1].real * d1_ + Gf[m, 2].real * d2_,
                                qpi[m] + Gf[m, 0].imag * d0_ + Gf[m, 1].imag * d1_ + Gf[m, 2].imag * d2_)
            for i in range(6):
                zb[l, i] = bs[i] + Gfb[i, 0] * d0_ + Gfb[i, 1] * d1_ + Gfb[i, 2] * d2_
            if has_devices:
                devices_correct(w, r, u, l, d0, zb, l, cache, p, P, awn, w_step)


def _outputs_lanes_modal(qf, zb, r, Cb, Cm, rows_m, Dr, y):
    """y = Cb z_b + Cm q_f (rows ``rows_m``) + Dr r, for every lane.

    ``qf`` (L, 54) is the modal state q viewed as interleaved (Re, Im) floats and ``Cm``
    the matching real rows [Re C, −Im C] (see :func:`modal_output_rows`), so the
    modal part 2 Re(C q) is a plain real dot product.
    """
    L = qf.shape[0]
    ny = Cb.shape[0]
    nq = qf.shape[1]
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
            for m in range(nq):
                acc += Cm[a, m] * qf[l, m]
            y[l, rows_m[a]] += acc


def _outputs_active_lanes(qf, zb, r, Cb, Cm, rows_m, Dr, y, active):
    """:func:`outputs_lanes_modal` for the lanes where ``active`` is set, one lane at a time
    (the same compiled function on one-lane slices: the same samples to the bit); the other
    lanes' rows of ``y`` are left as they are (a frozen lane's sample does not change).
    The arrays are :func:`..borrow.borrowed` (arguments): the one-lane slices cost no
    reference counting."""
    qf, zb, r, y = borrowed(qf), borrowed(zb), borrowed(r), borrowed(y)
    for l in prange(qf.shape[0]):
        if active[l]:
            s = slice(l, l + 1)
            outputs_lanes_modal(qf[s], zb[s], r[s], Cb, Cm, rows_m, Dr, y[s])


def modal_output_rows(C: np.ndarray) -> np.ndarray:
    """Real (rows, 54) matrix R with R·q_f = 2 Re(C q) for q_f = q viewed as (Re, Im) pairs."""
    out = np.empty((C.shape[0], 2 * C.shape[1]))
    out[:, 0::2] = 2.0 * C.real
    out[:, 1::2] = -2.0 * C.imag
    return np.ascontiguousarray(out)


# one serial and one parallel build of each kernel (prange runs as range in the serial one)
step_lanes_modal = njit(cache=True)(_step_lanes_modal)
step_lanes_modal_parallel = njit(cache=True, parallel=True)(
    renamed(_step_lanes_modal, "_step_lanes_modal_parallel"))
outputs_lanes_modal = njit(cache=True, fastmath=FASTMATH)(_outputs_lanes_modal)
outputs_lanes_modal_parallel = njit(cache=True, parallel=True, fastmath=FASTMATH)(
    renamed(_outputs_lanes_modal, "_outputs_lanes_modal_parallel"))
# not fast-math themselves: they only call the output kernel, which keeps its own flags
outputs_active_lanes = njit(cache=True)(_outputs_active_lanes)
outputs_active_lanes_parallel = njit(cache=True, parallel=True)(
    renamed(_outputs_active_lanes, "_outputs_active_lanes_parallel"))
