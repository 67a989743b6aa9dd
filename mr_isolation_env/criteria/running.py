"""J1–J9 accumulated step by step, and the reward integrands (SPEC §6–7), compiled.

The env and the vector env keep, per lane, the running peaks, sums of squares and
energy integrals the criteria need (no history), and get the nine per-step reward terms
from the same pass — so the reward and the reported J come from one computation.
:func:`criteria_from_running` turns the accumulators into J1–J9 exactly as
:func:`.criteria.criteria` does from a stored history (same sums, same trapezoids).

Per-step terms q_j(t) (normalised by the uncontrolled response of the same excitation):
q1..q5 = ‖V_0‖, ‖V_1‖, max_i‖d_i‖, max_f‖drift_f‖, max_f‖a_f‖ over their uncontrolled
peaks; q6 = ‖Σ F_k‖ / max‖V̂_0‖; q7, q8 = (max_i‖d_i‖ / RMS d̂)², (max_f‖a_f‖ / RMS â)²
(their time mean is J7², J8² when one point dominates); q9 = Σ_k r_k ḋ_k · dt / Ê_in
(device power over the uncontrolled input energy).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ..compiled import PARALLEL_MIN_LANES, renamed
from ..borrow import borrowed
from .indices import J_NAMES, ResponsePeaks
from ..plant.responses import OUTPUTS

# accumulator layout (per lane)
A_V0, A_V1, A_ISO, A_DRIFT, A_ACC, A_FORCE = 0, 1, 2, 3, 4, 5
A_ISO_SQ = 6     # 8 sums of ‖d_i‖²
A_ACC_SQ = 14    # 8 sums of ‖a_f‖²
A_N = 22         # samples
A_E_DEV, A_E_IN, A_P_DEV, A_P_IN = 23, 24, 25, 26
A_VG = 27        # ground velocity x, y (m/s)
A_AG = 29        # previous ground acceleration x, y
N_ACC = 31
# normaliser layout (uncontrolled peaks)
N_NORM = 8

_V0, _V1 = OUTPUTS["V0"].start, OUTPUTS["V1"].start
_ISO, _DRIFT, _AC = OUTPUTS["iso"].start, OUTPUTS["drift"].start, OUTPUTS["acc"].start
_F, _SV = OUTPUTS["force"].start, OUTPUTS["stroke_vel"].start


def normaliser(u: ResponsePeaks) -> np.ndarray:
    """Uncontrolled peaks in the layout the kernel reads."""
    return np.array([u.V0, u.V1, u.iso, u.drift, u.acc, u.iso_rms, u.acc_rms, u.input_energy])


@njit(cache=True, inline="always")
def _accumulate_lane(l, y, ag, first, acc, norm, weights, dt, terms, reward):
    """Fold lane l's sample into its accumulator (see :func:`accumulate_lanes`)."""
    a = acc[l]
    if first[l]:
        for i in range(N_ACC):
            a[i] = 0.0
    yl = y[l]
    v0 = np.sqrt(yl[_V0] * yl[_V0] + yl[_V0 + 1] * yl[_V0 + 1])
    v1 = np.sqrt(yl[_V1] * yl[_V1] + yl[_V1 + 1] * yl[_V1 + 1])
    iso2 = 0.0
    acm2 = 0.0
    dr2 = 0.0
    for i in range(8):  # squared norms; one square root of each maximum below
        di2 = yl[_ISO + i] * yl[_ISO + i] + yl[_ISO + 8 + i] * yl[_ISO + 8 + i]
        ai2 = yl[_AC + i] * yl[_AC + i] + yl[_AC + 8 + i] * yl[_AC + 8 + i]
        fi2 = yl[_DRIFT + i] * yl[_DRIFT + i] + yl[_DRIFT + 8 + i] * yl[_DRIFT + 8 + i]
        a[A_ISO_SQ + i] += di2
        a[A_ACC_SQ + i] += ai2
        iso2 = max(iso2, di2)
        acm2 = max(acm2, ai2)
        dr2 = max(dr2, fi2)
    iso = np.sqrt(iso2)
    acm = np.sqrt(acm2)
    dr = np.sqrt(dr2)
    fx = 0.0
    fy = 0.0
    power = 0.0
    for k in range(8):
        fx += yl[_F + k]
        fy += yl[_F + 8 + k]
    for k in range(16):
        power -= yl[_F + k] * yl[_SV + k]  # r ḋ with r = −F
    fs = np.sqrt(fx * fx + fy * fy)
    if first[l]:
        vgx = 0.0
        vgy = 0.0
    else:
        vgx = a[A_VG] + 0.5 * (a[A_AG] + ag[l, 0]) * dt
        vgy = a[A_VG + 1] + 0.5 * (a[A_AG + 1] + ag[l, 1]) * dt
    p_in = -(yl[_V0] * vgx + yl[_V0 + 1] * vgy)
    if not first[l]:
        a[A_E_DEV] += 0.5 * (a[A_P_DEV] + power) * dt
        a[A_E_IN] += 0.5 * (a[A_P_IN] + p_in) * dt
    a[A_P_DEV] = power
    a[A_P_IN] = p_in
    a[A_VG] = vgx
    a[A_VG + 1] = vgy
    a[A_AG] = ag[l, 0]
    a[A_AG + 1] = ag[l, 1]
    a[A_V0] = max(a[A_V0], v0)
    a[A_V1] = max(a[A_V1], v1)
    a[A_ISO] = max(a[A_ISO], iso)
    a[A_DRIFT] = max(a[A_DRIFT], dr)
    a[A_ACC] = max(a[A_ACC], acm)
    a[A_FORCE] = max(a[A_FORCE], fs)
    a[A_N] += 1.0
    nl = norm[l]
    t = terms[l]
    t[0] = v0 / nl[0]
    t[1] = v1 / nl[1]
    t[2] = iso / nl[2]
    t[3] = dr / nl[3]
    t[4] = acm / nl[4]
    t[5] = fs / nl[0]
    t[6] = iso2 / (nl[5] * nl[5])
    t[7] = acm2 / (nl[6] * nl[6])
    t[8] = power * dt / nl[7] if nl[7] > 0.0 else 0.0
    s = 0.0
    for j in range(9):
        s += weights[j] * t[j]
    reward[l] = -s


@njit(cache=True)
def accumulate_lanes(y, ag, first, active, acc, norm, weights, dt, terms, reward):
    """Fold samples y (L, N_OUTPUTS) with ground acceleration ag (L, 2) into acc (L, N_ACC).

    ``first[l]`` starts lane l afresh (its t = 0 sample); terms (L, 9) and reward (L,)
    receive the step's integrands and −Σ w_j q_j.
    """
    y, ag, acc, norm, terms = borrowed(y), borrowed(ag), borrowed(acc), borrowed(norm), borrowed(terms)
    for l in range(y.shape[0]):
        if active[l]:
            _accumulate_lane(l, y, ag, first, acc, norm, weights, dt, terms, reward)


def peaks_from_running(a: np.ndarray) -> ResponsePeaks:
    """The :class:`ResponsePeaks` of one lane's accumulator."""
    n = a[A_N]
    return ResponsePeaks(
        V0=float(a[A_V0]), V1=float(a[A_V1]), iso=float(a[A_ISO]), drift=float(a[A_DRIFT]),
        acc=float(a[A_ACC]), iso_rms=float(np.sqrt(a[A_ISO_SQ:A_ISO_SQ + 8].max() / n)),
        acc_rms=float(np.sqrt(a[A_ACC_SQ:A_ACC_SQ + 8].max() / n)),
        device_force=float(a[A_FORCE]), device_energy=float(a[A_E_DEV]),
        input_energy=float(a[A_E_IN]))


def criteria_from_running(a: np.ndarray, uncontrolled: ResponsePeaks) -> dict[str, float]:
    """J1–J9 from one lane's accumulator (equals :func:`.criteria.criteria` on the history)."""
    from .indices import criteria

    return criteria(peaks_from_running(a), uncontrolled)


assert len(J_NAMES) == 9


def _observe_lanes(y, ag, u, first, active, acc, norm, weights, dt, terms, reward,
                   src, inv_scale, bound, obs):
    """accumulate_lanes, then the scaled, clipped observation of every lane (see
    :func:`.observation.source_index`); returns True if any sample is non-finite. The
    lane arrays are :func:`..borrow.borrowed` (arguments): row views cost no
    reference counting."""
    y, ag, u, acc, norm, terms = borrowed(y), borrowed(ag), borrowed(u), borrowed(acc), borrowed(norm), borrowed(terms)
    obs = borrowed(obs)
    nbad = 0
    for l in prange(y.shape[0]):
        if active[l]:
            _accumulate_lane(l, y, ag, first, acc, norm, weights, dt, terms, reward)
        for i in range(src.shape[0]):
            s = src[i]
            if s >= 0:
                v = y[l, s]
            elif s > -10:
                v = ag[l, -1 - s]
            else:
                v = u[l, -10 - s]
            v *= inv_scale[i]
            if not np.isfinite(v):
                nbad += 1
            obs[l, i] = min(bound, max(-bound, v))
        for i in range(y.shape[1]):
            if not np.isfinite(y[l, i]):
                nbad += 1
    return nbad > 0


# one serial and one parallel build (prange runs as range in the serial one)
observe_lanes = njit(cache=True)(_observe_lanes)
observe_lanes_parallel = njit(cache=True, parallel=True)(
    renamed(_observe_lanes, "_observe_lanes_parallel"))


def observe_kernel(n_lanes: int, parallel: bool | None = None):
    """The build of :func:`observe_lanes` to call: the parallel one if ``parallel`` (the
    simulator's choice for the current step, :attr:`.sim.simulation.Simulator.parallel`);
    with ``parallel=None``, the fixed rule (parallel from
    :data:`.compiled.PARALLEL_MIN_LANES` lanes)."""
    if parallel is None:
        parallel = n_lanes >= PARALLEL_MIN_LANES
    return observe_lanes_parallel if parallel else observe_lanes
