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

from ..compiled import FASTMATH, renamed
from .kernel import (
    N_DEV,
    devices_correct,
    devices_predict,
    devices_start,
    devices_step_params,
    ground_mid,
)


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
        f0 = np.zeros(3)
        df = np.zeros(3)
        bs = np.empty(6)
        d0 = np.empty(N_DEV)
        awn = np.empty(N_DEV)
        if has_devices:
            devices_step_params(u[l], cmd[l], cache[l], p, decay_step_half)
        for j in range(n_sub):
            agx, agy = ground_mid(ag0, ag1, l, j, n_sub)
            if has_devices:
                devices_start(u[l], cmd[l], r[l], zb[l, 0], zb[l, 1], zb[l, 2], cache[l], p, P,
                              decay, d0, f0)
            for m in range(nm):
                qp[m] = (lam_h[m] * q[l, m] + Gg[m, 0] * agx + Gg[m, 1] * agy
                         + Gf[m, 0] * f0[0] + Gf[m, 1] * f0[1] + Gf[m, 2] * f0[2])
            _base_states(Vb, qp, bs)
            if has_devices:
                devices_predict(w[l], r[l], d0, bs, cache[l], p, P, awn, df)
            for m in range(nm):
                q[l, m] = qp[m] + Gf[m, 0] * df[0] + Gf[m, 1] * df[1] + Gf[m, 2] * df[2]
            for i in range(6):
                zb[l, i] = bs[i] + Gfb[i, 0] * df[0] + Gfb[i, 1] * df[1] + Gfb[i, 2] * df[2]
            if has_devices:
                devices_correct(w[l], r[l], u[l], d0, zb[l], cache[l], p, P, awn, w_step)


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
    lanes' rows of ``y`` are left as they are (a frozen lane's sample does not change)."""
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
