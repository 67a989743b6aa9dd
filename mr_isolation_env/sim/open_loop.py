"""Open-loop lanes (a constant command per lane) run whole records in one compiled call.

A lane whose policy ignores the observation — passive-off, passive-on, the uncontrolled
building — needs no Python between its steps. :func:`run_open_loop_peaks` runs each such
lane through its record in a compiled loop over lanes (numba ``prange``: one parallel
region per block of :data:`BLOCK_STEPS` steps, not one per step), calling the same compiled
functions in the same order as :func:`.batch_runner.run_peaks_batch`'s Python loop —
:func:`.fast_kernel.outputs_lanes_modal`, :func:`..criteria.running.accumulate_lanes`
(the running J of :func:`~..criteria.running.observe_lanes` without the observation,
which nothing reads), :func:`.fast_kernel.step_lanes_modal` — on one-lane slices of the
same arrays. Lanes are independent, so the peaks equal the Python loop's bit for bit
(``tests/test_open_loop.py``). A lane past its record's end is not stepped, sampled or
accumulated (the loop freezes it and skips its accumulation too).
"""

from __future__ import annotations

from typing import Callable

import numba
import numpy as np
from numba import njit, prange

from ..compiled import renamed, threads, use_threads
from ..criteria.indices import ResponsePeaks
from ..criteria.running import N_ACC, accumulate_lanes, peaks_from_running
from ..plant.damper import W_STEP
from ..plant.model import N_DEVICES, BuildingModel
from .fast_kernel import outputs_lanes_modal, step_lanes_modal, work_size
from .kernel import clip_commands
from .simulation import DT, N_SUB, Simulator, padded_grounds

#: control steps per compiled call (the progress callback is told after each block)
BLOCK_STEPS = 500


def _open_loop_lanes(k0, k1, lengths, G, cmd, q, qf, zb, w, u, r, cache, y, acc, norm, weights,
                     dt, terms, reward, lam_h, Gg, Gf, Vb, Gfb, P, p, decay, decay_step_half,
                     n_sub, has_devices, w_step, Cb, Cm, rows_m, Dr, bad_at):
    """Samples k0 ≤ k < min(k1, n_l) of every lane l (n_l = ``lengths[l]``): the response
    sample k, folded into the lane's running J, then (k < n_l − 1) the step to k + 1 under
    the lane's command ``cmd[l]``. ``G`` (n_max, L, 2) ground, m/s²; the state arrays are
    the :class:`~.simulation.Simulator`'s, ``qf`` its q as (Re, Im) floats. ``bad_at[l]``
    receives the first sample k with a non-finite response (left as is otherwise)."""
    L = lengths.shape[0]
    for l in prange(L):
        n = lengths[l]
        if bad_at[l] >= 0 or k0 >= n:
            continue
        one = np.ones(1, dtype=np.bool_)
        first = np.zeros(1, dtype=np.bool_)
        work = np.empty((1, work_size(q.shape[1])))  # the step's scratch, one lane
        s = slice(l, l + 1)
        for k in range(k0, min(k1, n)):
            outputs_lanes_modal(qf[s], zb[s], r[s], Cb, Cm, rows_m, Dr, y[s])
            first[0] = k == 0
            accumulate_lanes(y[s], G[k, s], first, one, acc[s], norm[s], weights, dt, terms[s],
                             reward[s])
            finite = True
            for i in range(y.shape[1]):
                if not np.isfinite(y[l, i]):
                    finite = False
            if not finite:
                bad_at[l] = k
                break
            if k == n - 1:
                break
            step_lanes_modal(q[s], zb[s], w[s], u[s], r[s], cache[s], cmd[s], G[k, s], G[k + 1, s],
                             one, lam_h, Gg, Gf, Vb, Gfb, P, p, decay, decay_step_half, n_sub,
                             has_devices, w_step, work)


open_loop_lanes = njit(cache=True)(_open_loop_lanes)
open_loop_lanes_parallel = njit(cache=True, parallel=True)(
    renamed(_open_loop_lanes, "_open_loop_lanes_parallel"))


def run_open_loop_peaks(model: BuildingModel, grounds: list[np.ndarray], commands: np.ndarray | None,
                        *, dt: float = DT, n_sub: int = N_SUB, w_step: float = W_STEP,
                        progress: Callable[[int], None] | None = None) -> list[ResponsePeaks]:
    """Peaks of every lane (one record each) under a constant command per lane.

    ``commands`` (L, 16) or (16,) in [0, 1] (clipped; non-finite raises ``ValueError``),
    ``None``: zero (the uncontrolled building, or devices at 0 V). The result equals
    :func:`.batch_runner.run_peaks_batch` with a policy returning these commands whatever
    it observes, bit for bit. ``progress(n)`` is told the steps done after every block of
    :data:`BLOCK_STEPS` (n_max − 1 in all, as ``run_peaks_batch``).
    """
    G, lengths = padded_grounds(grounds, "run_open_loop_peaks")
    n_max, L = G.shape[:2]
    cmd = np.zeros((L, N_DEVICES))
    if commands is not None:
        c = np.ascontiguousarray(np.broadcast_to(np.asarray(commands, dtype=np.float64), (L, N_DEVICES)))
        if clip_commands(c, cmd) >= 0:  # clipped as a policy's commands are (policy_commands)
            raise ValueError("commands must be finite (normalised voltages in [0, 1])")
    sim = Simulator(model, L, dt, n_sub, w_step)
    m = sim._modal
    acc = np.zeros((L, N_ACC))
    norm = np.ones((L, 8))
    terms = np.zeros((L, 9))
    reward = np.zeros(L)
    weights = np.zeros(9)
    bad_at = np.full(L, -1, dtype=np.int64)
    lengths = lengths.astype(np.int64)
    parallel = threads() > 1 and L > 1
    kernel = open_loop_lanes_parallel if parallel else open_loop_lanes
    if parallel:
        use_threads(threads())
    for k0 in range(0, n_max, BLOCK_STEPS):
        k1 = min(k0 + BLOCK_STEPS, n_max)
        # lanes handed out one at a time: records end at different steps, and a thread
        # held up by another process does not hold up the lanes it has not started
        with numba.parallel_chunksize(1 if parallel else 0):
            kernel(k0, k1, lengths, G, cmd, sim._q, sim._qf, sim._zb, sim.w, sim.u, sim.r,
                   sim._cache, sim._y, acc, norm, weights, dt, terms, reward, m.lam_h, m.Gg, m.Gf,
                   m.Vb, m.Gfb, sim._P, sim._p, sim._decay, sim._decay_step_half, sim.n_sub,
                   sim.model.with_devices, sim.w_step, sim._Cb, sim._Cm, sim._rows_m, sim._Dr,
                   bad_at)
        if np.any(bad_at >= 0):
            sim.check_finite()
            raise FloatingPointError(f"non-finite response at step {int(bad_at[bad_at >= 0].min())}")
        if progress is not None and min(k1, n_max - 1) > k0:
            progress(min(k1, n_max - 1) - k0)
    return [peaks_from_running(acc[i]) for i in range(L)]
